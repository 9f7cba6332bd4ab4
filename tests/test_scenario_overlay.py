"""Scenario layers: a user's file starts from default.yaml, `--scenario-text` overlays, the
shape-size rule, and errors that name the block of a bad key."""

import dataclasses as dc

import pytest

from dart_drake.grid import SHAPE_SIZES
from dart_drake.scenario import (
    ApplyScenarioText,
    ConfigError,
    DumpScenario,
    ListPresets,
    LoadScenario,
    Scenario,
    ScenarioOverlay,
    scenarios_dir,
)


def _file(tmp_path, text, name="mine.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_file_without_base_starts_from_the_default_preset(tmp_path):
    # The file: before, it started from the dataclass defaults (integral gain 0,
    # rls.p0 1000, no leak) and ended 2x further from the goal than the same flags.
    mine = LoadScenario(_file(tmp_path, "object: {mass: 2.0}\ngoal: [0.1, 0.08]\n"
                                        "duration: 4\n"))
    expected = LoadScenario("default")
    expected.object.mass, expected.goal, expected.duration = 2.0, [0.1, 0.08], 4.0
    assert DumpScenario(mine) == DumpScenario(expected)
    assert (mine.impedance_qp.integral_gain, mine.rls.p0, mine.ppo_adapter.step_bound,
            mine.ppo_adapter.identifier) == (10.0, 0.1, 0.5, True)
    # Text through the API follows the same rule.
    assert DumpScenario(LoadScenario(data="object: {mass: 2.0}\ngoal: [0.1, 0.08]\n"
                                          "duration: 4\n")) == DumpScenario(expected)


def test_base_empty_starts_from_the_dataclass_defaults(tmp_path):
    s = LoadScenario(_file(tmp_path, 'base: ""\nduration: 3.0\n'))
    expected = Scenario(duration=3.0)
    assert DumpScenario(s) == DumpScenario(expected)
    assert s.impedance_qp.integral_gain != LoadScenario("default").impedance_qp.integral_gain


def test_paper_preset_keeps_the_dataclass_defaults_it_was_written_on():
    paper = LoadScenario("paper")
    assert paper.impedance_qp.integral_gain == 0.0
    assert paper.rls.p0 == Scenario().rls.p0 != LoadScenario("default").rls.p0


def test_a_dump_loads_back_exactly_whatever_the_default_holds():
    # A dump says base: '' (every value is in it), so the default preset's tuning never
    # leaks into a logged or archived scenario.
    s = LoadScenario("unknown_friction")
    s.impedance_qp = dc.replace(s.impedance_qp, integral_gain=0.0)
    text = DumpScenario(s)
    assert "base: ''" in text
    assert DumpScenario(LoadScenario(data=text)) == text


def test_a_user_file_runs_lmpc_with_the_shipped_policy(tmp_path):
    # Before, it failed with "obs_dim 58 but the adapter's observation has 50 entries".
    from dart_drake.closed_loop import MakeClosedLoop
    s = LoadScenario(_file(tmp_path, "station: gimbal\nobject: {mass: 2.0}\n"))
    loop = MakeClosedLoop(s, "lmpc")
    assert loop.parameter_source.adapted_names == ("mu_x", "mu_y")


def test_a_policy_path_is_taken_from_its_file_and_an_overlays_from_the_working_dir(
        tmp_path, monkeypatch):
    """ppo_adapter.policy: a relative path in a file is the file's neighbour (as base is),
    in an overlay the working directory's; it is stored absolute, so a dump handed to a
    worker elsewhere names the same file. URLs and absolute paths are kept as given."""
    folder = tmp_path / "runs"
    folder.mkdir()
    path = _file(folder, "ppo_adapter: {policy: v9/policy.pt}\n")
    monkeypatch.chdir(tmp_path)
    s = LoadScenario(path)
    assert s.ppo_adapter.policy == str(folder / "v9" / "policy.pt")
    assert DumpScenario(LoadScenario(data=DumpScenario(s))) == DumpScenario(s)
    child = _file(tmp_path, "base: runs/mine.yaml\n", "child.yaml")  # inherited as is
    assert LoadScenario(child).ppo_adapter.policy == str(folder / "v9" / "policy.pt")
    overlaid = LoadScenario(path, scenario_text="{ppo_adapter: {policy: other.pt}}")
    assert overlaid.ppo_adapter.policy == str(tmp_path / "other.pt")
    for value in ("package://dart_drake/policies/lmpc_v4/lmpc_policy.pt", "/abs/p.pt"):
        text = ScenarioOverlay({"ppo_adapter": {"policy": value}})
        assert LoadScenario(path, scenario_text=text).ppo_adapter.policy == value
    with pytest.raises(ConfigError, match="ppo_adapter: PpoAdapterConfig.policy must name"):
        LoadScenario(scenario_text="{ppo_adapter: {policy: ''}}")


def test_a_policy_that_is_not_there_names_the_field_and_the_value(tmp_path):
    from dart_drake.closed_loop import MakeClosedLoop
    from dart_drake.controllers import policy_file
    for value, needle in ((str(tmp_path / "gone.pt"), "no such policy file"),
                          ("package://dart_drake/policies/gone.pt", "no such policy file"),
                          ("package://elsewhere/p.pt", "only package://dart_drake/")):
        s = LoadScenario(scenario_text=ScenarioOverlay({"ppo_adapter": {"policy": value},
                                                        "station": "gimbal"}))
        with pytest.raises(ConfigError, match=f"^ppo_adapter.policy '{value}': {needle}"):
            policy_file(s)
        with pytest.raises(ConfigError, match=f"^ppo_adapter.policy '{value}'"):
            MakeClosedLoop(s, "lmpc")
        MakeClosedLoop(s, "pmpc")  # Only LMPC needs it.


def test_overlays_apply_in_order_after_the_file(tmp_path):
    path = _file(tmp_path, "base: paper\nduration: 3.0\nobject: {mass: 2.0}\n")
    s = LoadScenario(path, scenario_text=["{object: {mass: 3.0}, seed: 4}",
                                          "object: {friction: 0.2}\nseed: 5"])
    assert (s.object.mass, s.object.friction, s.seed, s.duration) == (3.0, 0.2, 5, 3.0)
    assert s.impedance_qp.integral_gain == 0.0  # still the paper's
    assert LoadScenario(path, scenario_text="{}").object.mass == 2.0
    with pytest.raises(ConfigError, match=r"--scenario-text #2: unknown key sed; did you "
                                          r"mean seed\?"):
        LoadScenario(path, scenario_text=["seed: 1", "sed: 2"])


def test_apply_scenario_text_copies_and_validates():
    s = LoadScenario("default")
    t = ApplyScenarioText(s, "{object: {mass: 2.5}, goal: [0.05, -0.02]}")
    assert (t.object.mass, t.goal) == (2.5, [0.05, -0.02])
    assert (s.object.mass, s.goal) == (1.0, [0.1, 0.0])  # the input is untouched
    with pytest.raises(ConfigError, match=r"object\.mass must be > 0, got -1"):
        ApplyScenarioText(s, "object: {mass: -1}")
    with pytest.raises(ConfigError, match=r"base is only for scenario files"):
        ApplyScenarioText(s, "base: paper")
    with pytest.raises(ConfigError, match=r"must be a YAML mapping"):
        ApplyScenarioText(s, "[1, 2]")


@pytest.mark.parametrize("shape", ["cylinder", "sphere"])
def test_changing_the_shape_resets_its_size_in_overlays_and_files(shape, tmp_path):
    size, length = SHAPE_SIZES[shape]
    s = ApplyScenarioText(LoadScenario("default"), f"object: {{shape: {shape}}}")
    assert (s.object.size, s.object.length) == (size, length)
    s = LoadScenario(_file(tmp_path, f"object: {{shape: {shape}, mass: 2.0}}\n"))
    assert (s.object.shape, s.object.size, s.object.length) == (shape, size, length)
    # A size given with the shape is kept; so is the size when the shape does not change.
    s = ApplyScenarioText(LoadScenario("default"), f"object: {{shape: {shape}, size: 0.03}}")
    assert (s.object.size, s.object.length) == (0.03, length)
    big = ApplyScenarioText(LoadScenario("default"), "object: {size: 0.07}")
    assert ApplyScenarioText(big, "object: {shape: cube, mass: 2}").object.size == 0.07
    back = ApplyScenarioText(s, "object: {shape: cube}")
    assert (back.object.size, back.object.length) == SHAPE_SIZES["cube"]


@pytest.mark.parametrize("text, message", [
    ("mpc: {horizn: 12}", r"unknown key mpc\.horizn; did you mean mpc\.horizon\?"),
    ("objekt: {mass: 1}", r"unknown key objekt; did you mean object\?"),
    ("plant_config: {time_stp: 0.001}", r"unknown key plant_config\.time_stp"),
    ("object: {mass: heavy}", r"object\.mass must be a number, got 'heavy'"),
    ("mpc: {horizon: 2.5}", r"mpc\.horizon must be an integer, got 2\.5"),
    ("rls: {clip_to_bounds: 3}", r"rls\.clip_to_bounds must be true or false, got 3"),
    ("goal: 0.1", r"goal must be a list, got 0\.1"),
    ("goals: [[0, 0.1, y]]", r"goals\[0\]\[2\] must be a number, got 'y'"),
    ("object: 3", r"object must be a mapping"),
])
def test_bad_keys_and_types_name_their_block(text, message):
    with pytest.raises(ConfigError, match=r"scenario <string>: " + message):
        LoadScenario(data=text)


def test_a_typo_assigned_in_python_is_rejected_by_validate():
    s = LoadScenario("default")
    s.object.mas = 3.0
    with pytest.raises(ConfigError, match=r"object\.mas is not a field of object "
                                          r"\(ObjectConfig\); did you mean object\.mass\?"):
        s.validate()
    s = Scenario()
    s.duraton = 3.0
    with pytest.raises(ConfigError, match=r"duraton is not a field of Scenario"):
        s.validate()


def test_a_missing_preset_lists_the_presets_and_suggests_one():
    with pytest.raises(ConfigError) as error:
        LoadScenario("defualt")
    message = str(error.value)
    assert "did you mean 'default'?" in message
    for name in ("default", "paper", "unknown_friction", "lmpc_v1", "lmpc_v4"):
        assert name in message


def test_list_presets_names_every_shipped_file_with_its_purpose():
    presets = ListPresets()
    assert list(presets)[0] == "default"
    assert set(presets) == {p.stem for p in scenarios_dir().glob("*.yaml")}
    assert len(presets) >= 7
    assert "Table I" in presets["paper"]
    for name in presets:
        LoadScenario(name)  # each loads


def test_scenario_overlay_text_round_trips_numbers_and_non_finite_values():
    text = ScenarioOverlay({"object": {"mass": 2.0, "friction": float("inf")},
                            "goal": [0.1, -0.05], "station": "gimbal"})
    with pytest.raises(ConfigError, match=r"object\.friction must be finite, got inf"):
        ApplyScenarioText(Scenario(), text)
    s = ApplyScenarioText(Scenario(), ScenarioOverlay({"object": {"mass": 2.0},
                                                       "goal": [0.1, -0.05]}))
    assert (s.object.mass, s.goal) == (2.0, [0.1, -0.05])
    assert ScenarioOverlay({}) == "{}"


def test_training_and_the_sweep_give_each_shape_the_grids_size():
    import numpy as np

    from dart_drake.evaluation.sweep import SweepConfig, plan_episodes
    from dart_drake.rl.env import TrainingEnvConfig, randomized_scenario
    base = LoadScenario("default")
    rng = np.random.default_rng(0)
    seen = {}
    for _ in range(30):
        obj = randomized_scenario(base, TrainingEnvConfig(), rng).object
        seen[obj.shape] = (obj.size, obj.length)
    tasks = plan_episodes(SweepConfig.create(quick=True, methods=["pmpc"]), base)
    for task in tasks:
        obj = LoadScenario(data=task.scenario_yaml).object
        assert (obj.size, obj.length) == SHAPE_SIZES[obj.shape]
    assert seen == SHAPE_SIZES and {t.shape for t in tasks} == set(SHAPE_SIZES)


def test_layer_sets_names_the_keys_a_layer_sets():
    from dart_drake.scenario import LayerSets
    text = "mpc: {horizon: 20}\nppo_adapter:\n  leak: 0.0\n"
    assert LayerSets(text, "mpc.horizon") and LayerSets(text, "ppo_adapter.leak")
    assert LayerSets(text, "mpc")
    assert not LayerSets(text, "ppo_adapter.policy") and not LayerSets(text, "mpc.horizon.x")
    assert not LayerSets("", "mpc")
    with pytest.raises(ConfigError, match="YAML mapping"):
        LayerSets("- 1\n- 2\n", "mpc")
