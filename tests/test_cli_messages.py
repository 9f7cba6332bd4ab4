"""The command line for a new user: usage, help with units and defaults, one bench
subcommand per benchmark, and one clear line (exit status 2) for each kind of bad input.

Everything here runs in-process and stops before any episode is simulated.
"""

import numpy as np
import pytest

from dart_drake.cli import main
from dart_drake.scenario import DumpScenario, ListPresets, LoadScenario


def _error_line(capsys, argv) -> str:
    """Runs the CLI; asserts exit status 2 and one stderr line; returns it."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def _stdout(capsys, argv, code=0) -> str:
    assert main(argv) == code
    return capsys.readouterr().out


# ------------------------------------------------------------------ usage, version, help
def test_bare_command_prints_usage_and_the_commands(capsys):
    out = _stdout(capsys, [])
    assert out.startswith("usage: dart-drake")
    for command in ("run", "scenario", "diagram", "plot", "bench", "train", "sweep",
                    "report"):
        assert f"\n    {command} " in out
    assert "examples:" in out


def test_version(capsys):
    from importlib.metadata import version

    import dart_drake
    out = _stdout(capsys, ["--version"])
    assert out.startswith(f"dart-drake {dart_drake.__version__} (drake ")
    assert dart_drake.__version__ == version("dart_drake")


def test_run_help_gives_units_defaults_and_ranges(capsys):
    out = " ".join(_stdout(capsys, ["run", "--help"]).split())
    for text in ("object mass, kg, > 0 (default: the scenario's, 1.0)",
                 ">= 0 (default: the scenario's, 0.1",
                 "in the tray frame, m", "|x| <= 0.175, |y| <= 0.125",
                 "(default: the scenario's, 0.1 0;", "simulated seconds, > 0",
                 "(default: results/run)", "summary.json", "cube 5 cm edge",
                 "sphere r 2.5 cm", "(default: pmpc)", "random seed",
                 "only with --method lmpc", "until Ctrl-C"):
        assert text in out, text
    for name in ListPresets():  # every shipped preset, not two of seven
        assert name in out, name


def test_bench_subcommands_each_have_their_own_options(capsys):
    bench = _stdout(capsys, ["bench"])
    for name in ("station", "contact", "mpc", "sweep", "robustness", "train"):
        assert f"\n    {name}" in bench
    robustness = _stdout(capsys, ["bench", "robustness", "--help"])
    assert "--conditions" in robustness and "--seconds" not in robustness
    mpc = _stdout(capsys, ["bench", "mpc", "--help"])
    assert "--seconds" in mpc and "--conditions" not in mpc and "--duration" not in mpc
    line = _error_line(capsys, ["bench", "station", "--duration", "3"])
    assert "unrecognized arguments: --duration 3" in line
    line = _error_line(capsys, ["bench", "robustness", "--seconds", "3"])
    assert "--seconds" in line
    assert "'robustnes'" in _error_line(capsys, ["bench", "robustnes"])
    line = _error_line(capsys, ["bench", "contact", "--approximations", "sap,tamsi"])
    assert "--approximations: 'tamsi' is not one of sap, similar, lagged" in line


def test_scenario_group_usage(capsys):
    out = _stdout(capsys, ["scenario"])
    assert "show" in out and "list" in out


# ------------------------------------------------------------------ scenario show / list
def test_scenario_show_prints_the_effective_scenario_with_overlays_and_flags(
        capsys, tmp_path):
    mine = tmp_path / "mine.yaml"
    mine.write_text("object: {mass: 2.0}\ngoal: [0.1, 0.08]\nduration: 4\n")
    out = _stdout(capsys, ["scenario", "show", "--scenario", str(mine), "--scenario-text",
                           "{mpc: {horizon: 20}}", "--object", "sphere", "--seed", "3"])
    assert out.startswith("# The effective scenario of: --scenario ")
    shown = LoadScenario(data=out)
    expected = LoadScenario("default")
    expected.object.shape, expected.object.size = "sphere", 0.025
    expected.object.mass, expected.goal, expected.duration, expected.seed = (
        2.0, [0.1, 0.08], 4.0, 3)
    expected.mpc.horizon = 20
    assert DumpScenario(shown) == DumpScenario(expected)
    # The file kept default.yaml's tuning (the 4.9 vs 2.4 mm).
    assert shown.impedance_qp.integral_gain == 10.0 and shown.rls.p0 == 0.1


def test_scenario_show_writes_a_file_that_loads_back(capsys, tmp_path):
    target = tmp_path / "effective.yaml"
    out = _stdout(capsys, ["scenario", "show", "--scenario", "unknown_friction", "--station",
                           "gimbal", "--out", str(target)])
    assert out.strip() == f"wrote {target}"
    expected = LoadScenario("unknown_friction", scenario_text="station: gimbal")
    assert DumpScenario(LoadScenario(target)) == DumpScenario(expected)


def test_scenario_text_and_the_object_flag_are_the_same_overlay(capsys):
    a = _stdout(capsys, ["scenario", "show", "--object", "cylinder"])
    b = _stdout(capsys, ["scenario", "show", "--scenario-text", "object: {shape: cylinder}"])
    assert a.splitlines()[2:] == b.splitlines()[2:]
    s = LoadScenario(data=a)
    assert (s.object.shape, s.object.size, s.object.length) == ("cylinder", 0.025, 0.05)


def test_scenario_list_names_every_preset_with_its_purpose(capsys):
    out = _stdout(capsys, ["scenario", "list"])
    for name, purpose in ListPresets().items():
        assert f"{name}  " in out and purpose in out


# ------------------------------------------------------------------ bad input, one line each
def test_a_text_file_as_policy(capsys, tmp_path):
    text = tmp_path / "policy.txt"
    text.write_text("not a policy\n")
    line = _error_line(capsys, ["run", "--method", "lmpc", "--policy", str(text),
                                "--out", str(tmp_path / "o")])
    assert "is not a policy file" in line and str(text) in line
    assert "KeyError" not in line
    assert not (tmp_path / "o").exists()


def test_a_policy_that_is_not_there_names_the_flag_or_the_field(capsys, tmp_path):
    """--policy, or the scenario's ppo_adapter.policy, naming no file: one line with the
    flag or field and the value, before anything is written."""
    out = tmp_path / "o"
    line = _error_line(capsys, ["run", "--method", "lmpc", "--policy", "gone.pt",
                                "--out", str(out)])
    assert line.startswith("dart-drake: error: --policy 'gone.pt': no such policy file"), line
    missing = tmp_path / "gone.pt"
    line = _error_line(capsys, ["run", "--method", "lmpc", "--scenario-text",
                                f"{{ppo_adapter: {{policy: {missing}}}}}", "--out", str(out)])
    assert f"ppo_adapter.policy '{missing}': no such policy file" in line, line
    preset = tmp_path / "mine.yaml"
    preset.write_text("ppo_adapter: {policy: package://dart_drake/policies/v0/gone.pt}\n")
    line = _error_line(capsys, ["run", "--method", "lmpc", "--scenario", str(preset),
                                "--out", str(out)])
    assert "ppo_adapter.policy 'package://dart_drake/policies/v0/gone.pt'" in line, line
    line = _error_line(capsys, ["sweep", "--quick", "--methods", "lmpc", "--scenario",
                                str(preset), "--out", str(out)])
    assert "ppo_adapter.policy 'package://dart_drake/policies/v0/gone.pt'" in line, line
    assert not out.exists()


def test_policy_overrides_the_presets_and_a_misfit_names_each_setting(capsys, tmp_path):
    """--policy replaces the policy lmpc_v4 names: lmpc_v1's does not fit lmpc_v4's adapter,
    and the one line says which settings differ, with both values."""
    line = _error_line(capsys, ["run", "--method", "lmpc", "--scenario", "lmpc_v4",
                                "--station", "gimbal", "--policy",
                                "assets/policies/lmpc_v1/lmpc_policy.pt",
                                "--out", str(tmp_path / "o")])
    assert "lmpc_v1/lmpc_policy.pt" in line
    assert "ppo_adapter.prediction_error false (adapter true)" in line
    assert ('ppo_adapter.adapted ["drive_scale_x", "drive_scale_y", "mu_x", "mu_y"] '
            '(adapter ["mu_x", "mu_y"])') in line
    assert "leak" not in line  # both 0.0


def test_a_policy_with_a_method_that_takes_none(capsys, tmp_path):
    line = _error_line(capsys, ["run", "--method", "rmpc", "--policy",
                                "assets/policies/lmpc_policy.pt", "--out", str(tmp_path)])
    assert "--policy" in line and "only used by --method lmpc" in line and "rmpc" in line
    line = _error_line(capsys, ["bench", "robustness", "--methods", "pmpc", "--policy",
                                "x.pt"])
    assert "only used by --method lmpc" in line


def test_a_misspelt_preset_lists_the_presets(capsys):
    line = _error_line(capsys, ["run", "--scenario", "defualt"])
    assert "did you mean 'default'?" in line
    for name in ListPresets():
        assert name in line


@pytest.mark.parametrize("text, needle", [
    ("object: {mass: heavy}", "object.mass must be a number, got 'heavy'"),
    ("mpc: {horizn: 12}", "unknown key mpc.horizn; did you mean mpc.horizon?"),
    ("object: {shape: cube, colour: red}", "unknown key object.colour"),
])
def test_bad_values_and_keys_in_a_file_name_their_block(text, needle, capsys, tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text(text + "\n")
    line = _error_line(capsys, ["run", "--scenario", str(path), "--out", str(tmp_path / "o")])
    assert needle in line and str(path) in line


@pytest.mark.parametrize("text, needle", [
    ("{object: {mass: heavy}}", "--scenario-text: object.mass must be a number"),
    ("{mpc: {horizn: 12}}", "--scenario-text: unknown key mpc.horizn"),
    ("{object: {shape: cube", "cannot load scenario --scenario-text"),
    ("[1, 2]", "must be a YAML mapping"),
    ("base: paper", "base is only for scenario files"),
    ("{goal: [0.3, 0.0]}", "goal [0.3, 0.0] is off the area"),
])
def test_bad_scenario_text(text, needle, capsys, tmp_path):
    line = _error_line(capsys, ["run", "--scenario-text", text, "--out", str(tmp_path)])
    assert needle in line


def test_every_simulating_command_takes_scenario_text(capsys, tmp_path):
    bad = "{mpc: {horizn: 1}}"
    for argv in (["run"], ["scenario", "show"], ["diagram", "--out", str(tmp_path / "d.dot")],
                 ["bench", "station"], ["bench", "contact"], ["bench", "mpc"],
                 ["bench", "sweep"],
                 ["bench", "robustness"], ["bench", "train"],
                 ["train", "--out", str(tmp_path / "t")],
                 ["sweep", "--out", str(tmp_path / "s")]):
        line = _error_line(capsys, argv + ["--scenario-text", bad])
        assert "unknown key mpc.horizn" in line, argv


def test_an_unwritable_record_path_is_reported_before_running(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    line = _error_line(capsys, ["run", "--station", "gimbal", "--out", str(tmp_path / "o"),
                                "--record", str(blocker / "replay.html")])
    assert "--record" in line and "not writable" in line
    assert not (tmp_path / "o").exists()  # Nothing ran.


def test_diagram_without_graphviz_says_what_it_skipped(capsys, tmp_path, monkeypatch):
    import dart_drake.evaluation.inspection as inspection
    monkeypatch.setattr(inspection.shutil, "which", lambda name: None)
    out = _stdout(capsys, ["diagram", "--method", "none", "--station", "gimbal", "--out",
                           str(tmp_path / "d.dot")])
    assert f"wrote {tmp_path / 'd.dot'}" in out
    assert "skipped SVG, PNG" in out and "apt-get install graphviz" in out
    assert (tmp_path / "d.dot").read_text().startswith("digraph")
    # A rendering asked for without Graphviz: an error, and no DOT text in a .png.
    line = _error_line(capsys, ["diagram", "--out", str(tmp_path / "d.png")])
    assert "rendering PNG needs Graphviz" in line and "d.dot" in line
    assert not (tmp_path / "d.png").exists()
    line = _error_line(capsys, ["diagram", "--out", str(tmp_path / "d.txt")])
    assert "must end in one of .dot, .gv, .svg, .png, .pdf" in line


def test_diagram_renders_the_format_its_out_file_names(capsys, tmp_path, monkeypatch):
    import dart_drake.evaluation.inspection as inspection
    calls = []

    def fake_dot(argv, check):
        calls.append(argv)
        open(argv[-1], "w").write("rendered")

    monkeypatch.setattr(inspection.shutil, "which", lambda name: "/usr/bin/dot")
    monkeypatch.setattr(inspection.subprocess, "run", fake_dot)
    out = _stdout(capsys, ["diagram", "--method", "none", "--station", "gimbal", "--out",
                           str(tmp_path / "d.png")])
    assert calls == [["/usr/bin/dot", "-Tpng", str(tmp_path / "d.dot"), "-o",
                      str(tmp_path / "d.png")]]
    assert (tmp_path / "d.dot").read_text().startswith("digraph")
    assert f"wrote {tmp_path / 'd.png'}" in out


def test_plot_of_a_missing_or_foreign_file(capsys, tmp_path):
    line = _error_line(capsys, ["plot", str(tmp_path / "nope.npz")])
    assert "not found" in line
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, x=np.zeros(3))
    line = _error_line(capsys, ["plot", str(foreign)])
    assert "is not an episode log" in line


@pytest.mark.parametrize("workers", ["2,4", "1,4,2", "1,x"])
def test_bench_train_names_bad_worker_counts_before_running(workers, capsys):
    line = _error_line(capsys, ["bench", "train", "--workers", workers])
    assert "--workers" in line and (workers in line or "'x'" in line)
