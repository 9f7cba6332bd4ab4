"""The contact materials' Hunt & Crossley dissipation (`object.hunt_crossley_dissipation`,
`tray.hunt_crossley_dissipation`): set where given, Drake's default where not (the
dataclasses), 0 in the presets, bad values refused in one line."""

import numpy as np
import pytest

from dart_drake.cli import main
from dart_drake.closed_loop import MakeClosedLoop
from dart_drake.episode import run_episode
from dart_drake.scenario import ConfigError, LoadScenario


def _gimbal(text: str = "", duration: float = 0.4, base: str = ""):
    """A short gimbal episode's scenario: from the dataclass defaults (``base`` "", where
    the dissipation is unset) or from a preset."""
    extra = f", {text}" if text else ""
    source = {"filename": base} if base else {"data": 'base: ""'}
    return LoadScenario(**source, scenario_text=(
        f"{{station: gimbal, duration: {duration}, goal: [0.1, 0.0], "
        f"object: {{shape: cube, friction: 0.2}}{extra}}}"))


def _dissipations(scenario) -> dict:
    """{geometry name: its proximity properties' hunt_crossley_dissipation, or None}."""
    loop = MakeClosedLoop(scenario, "pmpc")
    plant = loop.station_info.plant
    inspector = loop.station.GetSubsystemByName("scene_graph").model_inspector()
    values = {}
    for geometry in inspector.GetAllGeometryIds():
        props = inspector.GetProximityProperties(geometry)
        if props is None:
            continue
        name = inspector.GetName(geometry)
        values[name] = props.GetPropertyOrDefault("material", "hunt_crossley_dissipation",
                                                  None)
    assert plant.is_finalized() and values
    return values


def test_unset_leaves_drakes_default_and_set_values_reach_every_contact_geometry():
    assert set(_dissipations(_gimbal()).values()) == {None}
    for preset in ("default", "paper", "unknown_friction", "lmpc_v10"):
        assert set(_dissipations(_gimbal(base=preset)).values()) == {0.0}, preset
    values = _dissipations(_gimbal("object: {shape: cube, friction: 0.2, "
                                   "hunt_crossley_dissipation: 7.5}, "
                                   "tray: {hunt_crossley_dissipation: 2.0}"))
    tray = {name: d for name, d in values.items() if "tray" in name}
    others = {name: d for name, d in values.items() if "tray" not in name}
    assert tray and set(tray.values()) == {2.0}
    assert others and set(others.values()) == {7.5}


def test_drakes_default_is_fifty_and_another_value_changes_the_episode():
    """Unset, the episode is the one with 50 s/m set on both materials, step for step
    (what the docstrings call Drake's default); with 0 the contact differs."""
    unset = run_episode(_gimbal(), "pmpc")
    fifty = run_episode(_gimbal("object: {shape: cube, friction: 0.2, "
                                "hunt_crossley_dissipation: 50}, "
                                "tray: {hunt_crossley_dissipation: 50}"), "pmpc")
    zero = run_episode(_gimbal("object: {shape: cube, friction: 0.2, "
                               "hunt_crossley_dissipation: 0}, "
                               "tray: {hunt_crossley_dissipation: 0}"), "pmpc")
    np.testing.assert_array_equal(unset.object_state, fifty.object_state)
    assert not np.array_equal(unset.object_state, zero.object_state)
    preset = run_episode(_gimbal("object: {shape: cube, friction: 0.2}", base="default"),
                         "pmpc")
    assert not np.array_equal(preset.object_state, unset.object_state)


@pytest.mark.parametrize(("field", "value"), [
    ("object", "-1"), ("object", "true"), ("tray", "-0.5"), ("tray", "abc")])
def test_a_bad_dissipation_is_one_line_naming_the_field(field, value, tmp_path, capsys):
    text = (f"{{object: {{hunt_crossley_dissipation: {value}}}}}" if field == "object"
            else f"{{tray: {{hunt_crossley_dissipation: {value}}}}}")
    out = tmp_path / "out"
    assert main(["run", "--scenario-text", text, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{field}.hunt_crossley_dissipation" in err[0], err
    assert not out.exists()
    with pytest.raises(ConfigError, match=f"{field}.hunt_crossley_dissipation"):
        LoadScenario("default", scenario_text=text).validate()
