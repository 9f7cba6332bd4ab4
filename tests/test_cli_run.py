"""`dart-drake run` tells what it does and writes: the start line, progress, the metrics
with units, ``wrote`` lines, summary.json always; the replay's camera and goal marker;
Meshcat kept serving until Ctrl-C; `dart-drake plot`. Short gimbal episodes."""

import base64
import json
import re
import signal
import subprocess
import sys

import numpy as np
import pytest

from dart_drake.cli import main
from dart_drake.episode import EpisodeLog, run_episode
from dart_drake.evaluation.run_report import run_and_report
from dart_drake.scenario import LoadScenario


def _recorded_commands(html_file) -> bytes:
    text = html_file.read_text()
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", text)
    return b"".join(base64.b64decode(blob) for blob in blobs)


def test_run_says_what_it_runs_shows_progress_and_what_it_wrote(tmp_path, capsys):
    out_dir = tmp_path / "out"
    rc = main(["run", "--station", "gimbal", "--object", "sphere", "--goal", "0.06", "0.04",
               "--duration", "0.6", "--out", str(out_dir)])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    lines = captured.out.splitlines()
    assert lines[0] == (f"PMPC on gimbal: sphere (r 2.5 cm, 1 kg, mu 0.1), goal (0.060, "
                        f"0.040) m, 0.6 s simulated, seed 0 -> {out_dir}")
    # Progress on stderr: at each tenth of the episode (not a terminal), ending at 100 %.
    progress = [line for line in captured.err.splitlines() if line.startswith("run: [")]
    assert 5 <= len(progress) <= 11, progress
    assert "0.60/0.60 s simulated (100 %)" in progress[-1]
    assert "x real time, ETA" in progress[0]
    # The metrics with units; the gimbal's missing effort says why.
    text = captured.out
    assert re.search(r"steady_state_error_m: [0-9.e-]+ m \([0-9.]+ mm\)", text)
    assert re.search(r"mpc_solve_ms_median: [0-9.]+ ms", text)
    assert "control_effort: n/a (the gimbal station has no joint torques)" in text
    # summary.json without --json, and a wrote line per file, each of which exists.
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["object"] == "sphere"
    wrote = [line.removeprefix("wrote ") for line in lines if line.startswith("wrote ")]
    assert wrote == [str(out_dir / name) for name in ("episode.npz", "summary.json",
                                                      "error.png", "tilt.png", "path.png")]
    assert all((out_dir / name).stat().st_size > 0 for name in
               ("episode.npz", "error.png", "tilt.png", "path.png"))


def test_a_preset_runs_its_own_policy_and_policy_overrides_it(tmp_path, capsys):
    """`run --scenario lmpc_v4 --method lmpc` runs lmpc_v4's policy (not the default one,
    which that adapter refuses); `--policy` puts another file in its place, and the
    episode's scenario records which one ran."""
    import shutil
    argv = ["run", "--scenario", "lmpc_v4", "--method", "lmpc", "--station", "gimbal",
            "--duration", "0.2"]
    out = tmp_path / "v4"
    assert main(argv + ["--out", str(out)]) == 0
    url = "package://dart_drake/policies/lmpc_v4/lmpc_policy.pt"
    assert capsys.readouterr().out.splitlines()[0].endswith(f"policy {url} -> {out}")
    log = EpisodeLog.load(out / "episode.npz")
    assert LoadScenario(data=log.scenario_yaml).ppo_adapter.policy == url
    copy = tmp_path / "copy.pt"
    from dart_drake.controllers import policy_file
    shutil.copyfile(policy_file(LoadScenario("lmpc_v4")), copy)
    out = tmp_path / "copy"
    assert main(argv + ["--policy", str(copy), "--out", str(out)]) == 0
    log = EpisodeLog.load(out / "episode.npz")
    assert LoadScenario(data=log.scenario_yaml).ppo_adapter.policy == str(copy)


def test_progress_and_reporting_leave_the_episode_unchanged(tmp_path):
    # run_and_report runs the closed loop inside a diagram with the progress system beside
    # it: the log must be run_episode's, array for array.
    scenario = LoadScenario("default", scenario_text="{station: gimbal, duration: 0.4, "
                                                     "goal: [0.08, -0.05], seed: 3}")
    run_and_report(scenario, "pmpc", tmp_path, out=lambda line: None)
    saved = EpisodeLog.load(tmp_path / "episode.npz").reproducible_arrays()
    direct = run_episode(scenario, "pmpc").reproducible_arrays()
    assert saved.keys() == direct.keys()
    for key in direct:
        assert np.array_equal(saved[key], direct[key]), key


def test_record_frames_the_station_and_marks_the_goal(tmp_path, capsys):
    html = tmp_path / "replay.html"
    text = ("{station: gimbal, duration: 0.5, goal: [0.05, 0.0], "
            "goals: [[0.25, -0.05, 0.03]]}")
    assert main(["run", "--scenario-text", text, "--out", str(tmp_path / "o"), "--record",
                 str(html)]) == 0
    assert f"wrote {html}" in capsys.readouterr().out
    commands = _recorded_commands(html)
    # The camera is set (pose and field of view), and a goal marker sits under the tray.
    assert b"/Cameras/default/rotated/<object>" in commands and b"fov" in commands
    marker = b"/drake/visualizer/tray/tray/goal"
    assert commands.count(marker + b"/disc") >= 1 and commands.count(marker + b"/pole") >= 1
    # The animation moves the marker at the goal change (keyframes on its path).
    animation = commands[commands.index(b"set_animation"):]
    assert marker in animation


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _block_sigint():
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})


@pytest.mark.parametrize("inherited", [None, _ignore_sigint, _block_sigint],
                         ids=["default", "sigint-ignored", "sigint-blocked"])
def test_keep_serving_waits_for_ctrl_c(tmp_path, inherited):
    """Ctrl-C ends it, also when its parent started it with SIGINT ignored or blocked."""
    argv = [sys.executable, "-m", "dart_drake.cli", "run", "--station", "gimbal",
            "--duration", "0.3", "--keep-serving", "--out", str(tmp_path)]
    process = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, stdin=subprocess.DEVNULL, preexec_fn=inherited)
    lines = []
    try:
        for line in process.stdout:
            lines.append(line)
            if "press Ctrl-C to exit" in line:
                break
        assert (tmp_path / "summary.json").exists()  # written before it waits
        assert process.poll() is None  # still serving
        process.send_signal(signal.SIGINT)
        rest, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    out = "".join(lines) + rest
    assert process.returncode == 0, err
    assert re.search(r"Meshcat: http://\S+ \(open it in a browser", out)
    assert re.search(r"Meshcat keeps serving at http://\S+", out)
    assert "Meshcat closed" in out


def test_plot_redraws_a_saved_episode(tmp_path, capsys):
    scenario = LoadScenario("default", scenario_text="{station: gimbal, duration: 0.3}")
    log = run_episode(scenario, "pmpc")
    log.save(tmp_path / "episode.npz")
    assert main(["plot", str(tmp_path / "episode.npz"), "--out", str(tmp_path / "plots")]) == 0
    out = capsys.readouterr().out
    for name in ("error.png", "tilt.png", "path.png"):
        assert f"wrote {tmp_path / 'plots' / name}" in out
        assert (tmp_path / "plots" / name).stat().st_size > 10_000


def test_sweep_takes_scenario_text_through_a_file_its_workers_load(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", "--quick", "--methods", "pmpc", "--objects", "cube", "--duration",
                 "0.4", "--scenario-text", "{monitor: {lift_off_height: 0.02}}", "--out",
                 str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"wrote {out / 'base_scenario.yaml'}" in printed
    assert LoadScenario(out / "base_scenario.yaml").monitor.lift_off_height == 0.02
    # The sweep's own record of its scenario, and its one episode, carry the overlay.
    assert LoadScenario(out / "scenario.yaml").monitor.lift_off_height == 0.02
    [episode] = (out / "episodes").glob("*.json")
    assert json.loads(episode.read_text())["status"] == "ok"


def test_run_measures_the_contact_in_a_window_and_refuses_a_bad_one(tmp_path, capsys):
    """--contact-window: the summary and the printed metrics hold the simulated contact's
    friction while the object slid (the gimbal's contact obeys Coulomb's law: ~1); an
    empty or reversed window is bad input, said in one line, before anything runs."""
    out_dir = tmp_path / "out"
    argv = ["run", "--station", "gimbal", "--object", "cube", "--friction", "0.2", "--goal",
            "0.1", "0.0", "--duration", "0.6"]
    assert main(argv + ["--contact-window", "0", "0.6", "--out", str(out_dir)]) == 0
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["contact_window_s"] == [0.0, 0.6]
    assert summary["contact_sliding_samples"] > 50
    assert summary["contact_friction_per_mu"] == pytest.approx(1.0, abs=0.05)
    printed = capsys.readouterr().out
    assert (f"contact_friction_per_mu: {summary['contact_friction_per_mu']:.3f} (the "
            f"contact's tangential force over mu times its normal force, "
            f"{summary['contact_sliding_samples']} sliding samples in 0-0.6 s") in printed
    # The cube starts at rest: its first slide is one from stiction, and part of all.
    assert 0 < summary["contact_breakaway_samples"] < summary["contact_sliding_samples"]
    assert summary["contact_friction_per_mu_breakaway"] == pytest.approx(1.0, abs=0.05)
    assert (f"contact_friction_per_mu_breakaway: "
            f"{summary['contact_friction_per_mu_breakaway']:.3f} (the same over the "
            f"{summary['contact_breakaway_samples']} of them within 0.1 s of the object's "
            f"last rest") in printed
    for window in (["0.5", "0.5"], ["0.6", "0.1"], ["-1", "1"], ["0", "nan"]):
        bad = tmp_path / "bad"
        assert main(argv + ["--contact-window", *window, "--out", str(bad)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [f"dart-drake: error: --contact-window must be T0 T1 with 0 <= T0 < "
                       f"T1 (s), got {float(window[0]):g} {float(window[1]):g}"]
        assert not bad.exists()
    sphere = ["run", "--station", "gimbal", "--object", "sphere", "--contact-window", "0", "1",
              "--out", str(tmp_path / "sphere")]
    assert main(sphere) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "dart-drake: error: --contact-window measures a sliding contact, and a sphere "
        "(object.shape: sphere) rolls without slipping: use a cube or a cylinder"]
