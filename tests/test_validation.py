"""Bad input at every boundary: a typed error naming the field and the value (Python API
and scenario YAML), or one line on stderr and exit status 2 (command line).

Kinds already covered elsewhere, not repeated here:

* scenario YAML: unknown top-level key, unknown object, mass <= 0, friction < 0, goal off
  the tray, NaN goal, unknown station, wrong type, broken syntax, missing file
  (tests/test_scenario.py::test_bad_yaml_names_the_bad_value, ::test_missing_file_...);
* CLI: mass <= 0, friction < 0, goal off the tray / NaN, missing scenario file, missing
  policy file, negative duration (tests/test_cli.py::test_bad_input_exits_2_with_one_line),
  broken YAML file, unknown YAML key, unwritable results directory (tests/test_cli.py);
* policy files through the Python API: missing, corrupt, mismatched, pickled objects
  (tests/test_ppo_adapter.py::test_missing_corrupt_and_mismatched_files_raise,
  ::test_loading_is_weights_only).
"""

import dataclasses as dc
import math

import numpy as np
import pytest

from dart_drake.cli import main
from dart_drake.closed_loop import MakeClosedLoop
from dart_drake.evaluation.run_report import run_and_report
from dart_drake.objects import ObjectConfig
from dart_drake.scenario import ConfigError, LoadScenario, Scenario
from dart_drake.systems.faults import MpcFaultConfig


def _gimbal(**object_fields) -> Scenario:
    s = Scenario(station="gimbal")
    s.object = dc.replace(s.object, **object_fields)
    return s


def _cli_error(capsys, argv) -> str:
    """Runs the CLI in-process; asserts exit status 2 and one stderr line; returns it."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def _yaml_file(tmp_path, text):
    path = tmp_path / "scenario.yaml"
    path.write_text(text)
    return str(path)


# ------------------------------------------------------------------ unknown object / method
def test_unknown_object():
    with pytest.raises(ValueError, match=r"object\.shape .*'pyramid'"):
        ObjectConfig(shape="pyramid").validate()  # below the scenario: a ValueError
    with pytest.raises(ConfigError, match=r"object\.shape .*'pyramid'"):
        MakeClosedLoop(_gimbal(shape="pyramid"))


def test_unknown_object_on_the_command_line(capsys):
    line = _cli_error(capsys, ["run", "--object", "pyramid"])
    assert "--object" in line and "'pyramid'" in line


def test_unknown_method(capsys):
    with pytest.raises(ConfigError, match=r"method .*'nmpc'"):
        MakeClosedLoop(_gimbal(), "nmpc")
    line = _cli_error(capsys, ["run", "--method", "nmpc"])
    assert "--method" in line and "'nmpc'" in line


def test_unknown_subcommand_and_bench(capsys):
    assert "'fly'" in _cli_error(capsys, ["fly"])
    assert "'robustnes'" in _cli_error(capsys, ["bench", "robustnes"])
    assert "'zz'" in _cli_error(capsys, ["bench", "robustness", "--conditions", "push,zz"])


# ------------------------------------------------------------------ physical values
@pytest.mark.parametrize("field, value, needle", [
    ("mass", 0.0, r"object\.mass must be > 0, got 0\.0"),
    ("mass", -1.0, r"object\.mass must be > 0, got -1\.0"),
    ("friction", -0.1, r"object\.friction must be >= 0, got -0\.1"),
    ("size", 0.0, r"object\.size must be > 0, got 0\.0"),
    ("length", -0.05, r"object\.length must be > 0, got -0\.05"),
])
def test_mass_friction_and_sizes_through_the_python_api(field, value, needle):
    with pytest.raises(ConfigError, match=needle):
        MakeClosedLoop(_gimbal(**{field: value}))


@pytest.mark.parametrize("text, needle", [
    ("object: {size: 0}", r"object\.size must be > 0, got 0\.0"),
    ("object: {shape: cylinder, length: -0.1}", r"object\.length must be > 0, got -0\.1"),
    ("tray: {size: [0.4, 0.0, 0.01]}", r"tray\.size must be 3 positive numbers"),
])
def test_sizes_in_yaml(text, needle):
    with pytest.raises(ConfigError, match=needle):
        LoadScenario(data=text)


def test_sizes_on_the_command_line(tmp_path, capsys):
    line = _cli_error(capsys, ["run", "--scenario", _yaml_file(tmp_path, "object: {size: -1}"),
                               "--out", str(tmp_path / "o")])
    assert "object.size" in line and "-1" in line


# ------------------------------------------------------------------ goals
def test_goal_outside_the_reachable_area():
    s = _gimbal()
    s.goal = [0.19, 0.0]  # On the tray, but the 5 cm cube's footprint would hang over.
    with pytest.raises(ConfigError, match=r"goal \[0\.19, 0\.0\] is off the area"):
        MakeClosedLoop(s)
    s = _gimbal()
    s.goals = [[0.0, 0.1, 0.0], [5.0, 0.0, 0.2]]
    with pytest.raises(ConfigError, match=r"goals\[1\] \[0\.0, 0\.2\] is off the area"):
        s.validate()


@pytest.mark.parametrize("text, needle", [
    ("goals: [[0, 0.1, 0.0], [0, 0.0, 0.1]]", r"goals\[1\] time"),
    ("goals: [[-1, 0.1, 0.0]]", r"goals\[0\] time"),
    ("goals: [[1, 0.1]]", r"goals\[0\] must be \(t, x, y\)"),
    ("goals: [[1, 0.1, .nan]]", r"goals must be finite"),
])
def test_malformed_goal_sequence(text, needle):
    with pytest.raises(ConfigError, match=needle):
        LoadScenario(data=text)


# ------------------------------------------------------------------ tilt bound
@pytest.mark.parametrize("u_max", [math.pi / 2, 2.0, -2.0])
def test_u_max_of_a_quarter_turn_or_more(u_max, tmp_path, capsys):
    s = _gimbal()
    s.mpc = dc.replace(s.mpc, u_max=u_max)
    with pytest.raises(ConfigError, match=rf"mpc\.u_max must be in \(0, pi/2\), got {u_max!r}"):
        s.validate()
    with pytest.raises(ConfigError, match=r"mpc\.u_max"):
        LoadScenario(data=f"mpc: {{u_max: {u_max!r}}}")
    line = _cli_error(capsys, ["run", "--scenario",
                               _yaml_file(tmp_path, f"mpc: {{u_max: {u_max!r}}}"),
                               "--out", str(tmp_path / "o")])
    assert "mpc.u_max" in line


def test_other_sub_configs_are_checked_with_their_name():
    s = _gimbal()
    s.mpc = dc.replace(s.mpc, horizon=0)
    with pytest.raises(ConfigError, match=r"mpc: .*horizon .*0"):
        s.validate()
    s = _gimbal()
    s.faults = MpcFaultConfig(failure_fraction=1.5)
    with pytest.raises(ConfigError, match=r"faults\.failure_fraction .*1\.5"):
        s.validate()
    with pytest.raises(ConfigError, match=r"estimator\.delay_steps .*-1"):
        LoadScenario(data="estimator: {delay_steps: -1}")


# ------------------------------------------------------------------ non-finite numbers
@pytest.mark.parametrize("text, needle", [
    ("object: {mass: .inf}", r"object\.mass must be finite, got inf"),
    ("impedance_qp: {translational_stiffness: .nan}",
     r"impedance_qp\.translational_stiffness must be finite, got nan"),
    ("gimbal: {kp: .inf}", r"gimbal\.kp must be finite"),
    ("push: {impulse: [0, .nan, 0]}", r"push\.impulse must be finite"),
    ("plant_config: {time_step: .nan}", r"plant_config\.time_step must be finite"),
])
def test_non_finite_numbers_in_yaml(text, needle):
    with pytest.raises(ConfigError, match=needle):
        LoadScenario(data=text)


def test_non_finite_numbers_through_the_api_and_cli(tmp_path, capsys):
    s = _gimbal()
    s.tilt_shaper = dc.replace(s.tilt_shaper, rate_limit=float("nan"))
    with pytest.raises(ConfigError, match=r"tilt_shaper\.rate_limit must be finite, got nan"):
        MakeClosedLoop(s)
    line = _cli_error(capsys, ["run", "--friction", "inf", "--out", str(tmp_path / "o")])
    assert "object.friction" in line and "inf" in line


# ------------------------------------------------------------------ unknown YAML keys
def test_unknown_nested_yaml_key(tmp_path, capsys):
    with pytest.raises(ConfigError, match="colour"):
        LoadScenario(data="object: {shape: cube, colour: red}")
    line = _cli_error(capsys, ["run", "--scenario",
                               _yaml_file(tmp_path, "mpc: {horizn: 12}\n"),
                               "--out", str(tmp_path / "o")])
    assert "horizn" in line


def test_broken_yaml_syntax_is_one_line(tmp_path, capsys):
    path = _yaml_file(tmp_path, "object: {shape: cube\nmass: [")
    with pytest.raises(ConfigError, match="cannot load scenario"):
        LoadScenario(path)
    assert "scenario.yaml" in _cli_error(capsys, ["run", "--scenario", path])


# ------------------------------------------------------------------ policy files
def test_corrupt_policy_file_on_the_command_line(tmp_path, capsys):
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(np.random.default_rng(0).bytes(2048))
    line = _cli_error(capsys, ["run", "--station", "gimbal", "--method", "lmpc", "--policy",
                               str(corrupt), "--duration", "0.1", "--out",
                               str(tmp_path / "o")])
    assert str(corrupt) in line and "safe" in line


def test_missing_policy_through_the_api_is_reported_before_building(tmp_path):
    from dart_drake.systems.policy import PolicyError
    missing = tmp_path / "nope.pt"
    with pytest.raises(PolicyError, match=f"{missing}.*not found"):
        MakeClosedLoop(_gimbal(), "lmpc", policy=missing)


# ------------------------------------------------------------------ results directory
def test_unwritable_results_directory_through_the_api(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(ConfigError, match=rf"results directory '{blocker}/sub' is not "
                                          "writable"):
        run_and_report(_gimbal(), "pmpc", blocker / "sub")


def test_unwritable_json_file_is_reported_before_running(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    line = _cli_error(capsys, ["run", "--station", "gimbal", "--out", str(tmp_path / "o"),
                               "--json", str(blocker / "summary.json")])
    assert "--json" in line and "not writable" in line
    assert not (tmp_path / "o").exists()  # Nothing ran.
    line = _cli_error(capsys, ["bench", "robustness", "--json",
                               str(blocker / "robustness.json")])
    assert "not writable" in line


def test_a_scenario_is_validated_once_when_loaded_and_once_when_built(monkeypatch):
    """LoadScenario checks its result (not each base on the way); MakeClosedLoop checks its
    scenario once (its station does not repeat it)."""
    calls = []
    validate = Scenario.validate
    monkeypatch.setattr(Scenario, "validate", lambda self: calls.append(1) or validate(self))
    s = LoadScenario("unknown_friction", scenario_text="{station: gimbal, duration: 0.1}")
    assert len(calls) == 1  # unknown_friction has base: default
    MakeClosedLoop(s, "pmpc")
    assert len(calls) == 2
    s.object.mass = -1.0
    with pytest.raises(ConfigError, match=r"object\.mass"):
        MakeClosedLoop(s, "pmpc")
