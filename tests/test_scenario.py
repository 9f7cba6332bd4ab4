"""Scenario loading, dumping and validation."""

import numpy as np
import pytest

from dart_drake.scenario import (
    ConfigError,
    DumpScenario,
    LoadScenario,
    Scenario,
    reachable_half_extents,
    scenarios_dir,
)


@pytest.mark.parametrize("name", ["default", "paper"])
def test_presets_load_and_round_trip(name):
    scenario = LoadScenario(name)
    text = DumpScenario(scenario)
    again = LoadScenario(data=text)
    assert DumpScenario(again) == text


def test_paper_preset_has_table_one_values():
    s = LoadScenario("paper")
    assert s.plant_config.time_step == 0.002
    assert s.impedance_qp.translational_stiffness == 5000.0
    assert s.impedance_qp.rotational_stiffness == 50.0
    assert s.impedance_qp.null_stiffness == 7.0
    assert s.tilt_shaper.max_tilt == 0.6
    assert s.plant_config.discrete_contact_approximation == "lagged"


def test_arm_bases_are_1_4_m_apart_and_facing():
    s = Scenario()
    X_WL = s.left_base.GetDeterministicValue()
    X_WR = s.right_base.GetDeterministicValue()
    assert abs(X_WR.translation()[0] - X_WL.translation()[0]) == pytest.approx(1.4)
    # Each base's x axis points at the other.
    assert X_WL.rotation().matrix()[:, 0] @ [1, 0, 0] == pytest.approx(1.0)
    assert X_WR.rotation().matrix()[:, 0] @ [1, 0, 0] == pytest.approx(-1.0)


@pytest.mark.parametrize("text, needle", [
    ("foo: 1", "foo"),
    ("object: {shape: pyramid}", "object.shape"),
    ("object: {mass: 0}", "object.mass"),
    ("object: {mass: -2}", "object.mass"),
    ("object: {friction: -0.1}", "object.friction"),
    ("goal: [0.5, 0.0]", "goal"),
    ("goal: [.nan, 0.0]", "goal"),
    ("station: robot", "station"),
    ("object: {mass: [1, 2]}", "mass"),
    ("goal: [0.1", "cannot load"),
])
def test_bad_yaml_names_the_bad_value(text, needle):
    with pytest.raises(ConfigError, match=needle):
        LoadScenario(data=text)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        LoadScenario(tmp_path / "nope.yaml")


def test_a_folder_named_like_a_preset_does_not_shadow_it(tmp_path, monkeypatch):
    (tmp_path / "paper").mkdir()  # e.g. a run's output folder
    monkeypatch.chdir(tmp_path)
    assert (DumpScenario(LoadScenario("paper"))
            == DumpScenario(LoadScenario(scenarios_dir() / "paper.yaml")))
    with pytest.raises(ConfigError, match="not found"):
        LoadScenario(tmp_path / "paper")  # A folder is not a scenario file.


def test_reachable_area_accounts_for_the_footprint():
    s = Scenario()
    hx, hy = reachable_half_extents(s)
    assert hx == pytest.approx(0.2 - 0.025)
    assert hy == pytest.approx(0.15 - 0.025)
    s.object.initial_yaw = np.pi / 4  # the cube's footprint grows to its half diagonal
    hx, hy = reachable_half_extents(s)
    assert hy == pytest.approx(0.15 - 0.025 * 2**0.5)
    # Every paper goal (radius <= 0.12 m) is on the tray for every shape at yaw 0.
    for shape, size in (("cube", 0.05), ("cylinder", 0.025), ("sphere", 0.025)):
        s = Scenario()
        s.object.shape, s.object.size = shape, size
        assert min(reachable_half_extents(s)) >= 0.12
