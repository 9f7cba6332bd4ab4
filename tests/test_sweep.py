"""`dart-drake sweep`: goals, episode files, failures, resume after a kill, Ray = local."""

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from dart_drake.cli import main
from dart_drake.episode import EpisodeLog
from dart_drake.evaluation.sweep import (
    TIMING_KEYS,
    SweepConfig,
    episode_id,
    plan_episodes,
    run_sweep,
    run_sweep_episode,
)
from dart_drake.files import read_json
from dart_drake.metrics import command_rate_rms
from dart_drake.scenario import ConfigError, LoadScenario, reachable_half_extents

FIGURES = ("fig3_error_tilt.png", "fig4_paths.png", "overview_settling_time_s.png",
           "overview_steady_state_error_m.png", "overview_control_effort.png",
           "overview_steady_command_rate_rms.png", "overview_success_rate.png")


def _tiny(out, **overrides) -> SweepConfig:
    """A sweep of a few 0.3 s gimbal episodes."""
    values = {"methods": ["pmpc"], "objects": ["cube"], "masses": [1.0], "frictions": [0.2],
              "goals": 2, "duration": 0.3, "station": "gimbal", "workers": 1, "out": str(out)}
    values.update(overrides)
    return SweepConfig(**values)


def _goals(tasks) -> dict:
    return {(t.shape, t.mass, t.friction, t.goal_index): t.goal for t in tasks}


# ------------------------------------------------------------------------------ goals
def test_goals_are_reproducible_identical_across_methods_and_on_the_tray(tmp_path):
    config = SweepConfig(methods=["pmpc", "rmpc"], masses=[1.0, 2.0],
                         frictions=[0.05, 0.2], goals=12, station="gimbal",
                         out=str(tmp_path))
    tasks = plan_episodes(config)
    assert len(tasks) == 2 * 3 * 2 * 2 * 12
    assert len({t.episode_id for t in tasks}) == len(tasks)
    by_cell = {}
    for t in tasks:
        by_cell.setdefault((t.shape, t.mass, t.friction, t.goal_index), set()).add(
            (t.goal, t.seed))
    assert all(len(v) == 1 for v in by_cell.values()), "methods must share goals"
    assert _goals(plan_episodes(config)) == _goals(tasks)

    goals = np.array([t.goal for t in tasks if t.method == "pmpc"])
    radii = np.hypot(goals[:, 0], goals[:, 1])
    assert radii.min() >= 0.08 and radii.max() <= 0.12
    assert radii.max() - radii.min() > 0.03  # a range, not one radius
    angles = np.arctan2(goals[:, 1], goals[:, 0])
    quadrant_counts = np.histogram(angles, bins=4, range=(-math.pi, math.pi))[0]
    assert quadrant_counts.min() >= 0.15 * len(goals), quadrant_counts
    for t in tasks[::2]:  # one method: both share the scenario text
        scenario = LoadScenario(data=t.scenario_yaml)
        hx, hy = reachable_half_extents(scenario)
        assert abs(t.goal[0]) <= hx and abs(t.goal[1]) <= hy
        assert list(scenario.goal) == list(t.goal)
        assert scenario.object.shape == t.shape and scenario.object.mass == t.mass
        assert scenario.station == "gimbal"

    # Another seed, other goals; more methods, configurations and goals change no goal.
    other = _goals(plan_episodes(SweepConfig(**{**vars(config), "seed": 1})))
    assert all(other[k] != v for k, v in _goals(tasks).items())
    bigger = plan_episodes(SweepConfig(**{**vars(config), "methods": ["lmpc", "pmpc"],
                                          "masses": [0.5, 1.0, 2.0], "goals": 14}))
    shared = _goals(bigger)
    assert all(shared[k] == v for k, v in _goals(tasks).items())


def test_goal_angles_fix_the_directions_and_keep_the_sampled_radii_and_seeds(tmp_path):
    angles = [82.0, 98.0, 262.0, 278.0]
    values = {"methods": ["pmpc", "rmpc"], "objects": ["cube", "cylinder"],
              "masses": [2.0], "frictions": [0.1, 0.25], "radius": [0.1, 0.12],
              "station": "gimbal", "out": str(tmp_path)}
    fixed = plan_episodes(SweepConfig.create(goal_angles=angles, **values))
    sampled = plan_episodes(SweepConfig(goals=4, **values))
    assert [t.episode_id for t in fixed] == [t.episode_id for t in sampled]
    for f, s in zip(fixed, sampled, strict=True):
        assert f.seed == s.seed
        assert math.hypot(*f.goal) == pytest.approx(math.hypot(*s.goal), abs=1e-15)
        direction = math.degrees(math.atan2(f.goal[1], f.goal[0])) % 360.0
        assert direction == pytest.approx(angles[f.goal_index], abs=1e-9)
        assert list(LoadScenario(data=f.scenario_yaml).goal) == list(f.goal)
    assert len({t.goal for t in fixed}) == 2 * 2 * 4  # radii differ per configuration


def test_goal_angles_may_reach_past_the_inscribed_circle_but_not_off_the_tray(tmp_path):
    base = {"methods": ["pmpc"], "objects": ["cube"], "masses": [1.0], "frictions": [0.1],
            "station": "gimbal", "out": str(tmp_path)}
    task = plan_episodes(SweepConfig(goals=1, **base))[0]
    hx, hy = reachable_half_extents(LoadScenario(data=task.scenario_yaml))
    assert hx > hy + 0.03  # the tray's long side is x
    along_x = plan_episodes(SweepConfig.create(goal_angles=[0.0, 180.0],
                                               radius=[hx - 1e-3] * 2, **base))
    assert [round(t.goal[0], 9) for t in along_x] == [round(hx - 1e-3, 9),
                                                      round(-(hx - 1e-3), 9)]
    with pytest.raises(ConfigError, match="--goal-angles 90 at --radius max"):
        plan_episodes(SweepConfig.create(goal_angles=[0.0, 90.0], radius=[hx - 1e-3] * 2,
                                         **base))
    with pytest.raises(ConfigError, match="--radius max"):
        plan_episodes(SweepConfig(goals=1, radius=[hx - 1e-3] * 2, **base))


def test_episode_ids_are_stable_file_names():
    assert episode_id("pmpc", "cube", 1.0, 0.05, 7) == "pmpc-cube-m1-mu0.05-g07"
    assert episode_id("lmpc", "sphere", 2.0, 0.1, 19) == "lmpc-sphere-m2-mu0.1-g19"


@pytest.mark.parametrize("argv, needle", [
    (["--methods", "pmpc,nmpc"], "'nmpc'"),
    (["--objects", "cube,pyramid"], "'pyramid'"),
    (["--masses", "1,0"], "--masses"),
    (["--masses", "1,heavy"], "'heavy'"),
    (["--frictions", "-0.1"], "-0.1"),
    (["--radius", "0.08", "0.2"], "0.2"),
    (["--radius", "0.12", "0.08"], "--radius"),
    (["--goals", "0"], "--goals"),
    (["--goal-angles", "82,left"], "'left'"),
    (["--goal-angles", "0,nan"], "--goal-angles: each angle must be finite"),
    (["--goal-angles", "0,90", "--goals", "3"], "--goals 3 with 2 --goal-angles"),
    (["--goal-angles", "90", "--radius", "0.16", "0.16"], "--goal-angles 90 at --radius"),
    (["--duration", "-1"], "--duration"),
    (["--workers", "0"], "--workers"),
    (["--methods", "pmpc,lmpc", "--policy", "gone.pt"], "--policy 'gone.pt': no such policy"),
])
def test_bad_input_exits_2_with_one_line_naming_it(argv, needle, capsys, tmp_path):
    assert main(["sweep", "--quick", "--out", str(tmp_path / "s")] + argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not (tmp_path / "s").exists()


def test_unwritable_or_incompatible_directory_is_a_config_error(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["sweep", "--quick", "--out", str(blocker / "sub")]) == 2
    assert "not writable" in capsys.readouterr().err
    out = tmp_path / "s"
    out.mkdir()
    run_dir = _tiny(out)
    from dart_drake.evaluation.sweep import _write_manifest, base_scenario
    from dart_drake.scenario import DumpScenario
    _write_manifest(out, run_dir, DumpScenario(base_scenario(run_dir)))
    argv = ["sweep", "--station", "gimbal", "--methods", "pmpc", "--objects", "cube",
            "--masses", "1", "--frictions", "0.2", "--goals", "2", "--out", str(out)]
    assert main(argv + ["--duration", "0.5"]) == 2
    assert "duration" in capsys.readouterr().err
    assert main(argv + ["--duration", "0.3", "--seed", "4"]) == 2
    assert "seed" in capsys.readouterr().err
    assert main(argv[:-4] + ["--goal-angles", "0,90", "--out", str(out),
                             "--duration", "0.3"]) == 2
    assert "goal_angles" in capsys.readouterr().err


def test_a_manifest_from_before_a_new_setting_still_matches_its_scenario(tmp_path):
    """A scenario.yaml written before a setting existed lacks it; read back it gets the
    setting's default, which its episodes ran with: the sweep resumes. A changed value, or a
    key that no longer exists, is another scenario."""
    from dart_drake.evaluation.sweep import _check_resumable, _same_scenario, _write_manifest
    from dart_drake.scenario import DumpScenario
    scenario = LoadScenario("lmpc_v1")
    assert scenario.ppo_adapter.leak == 0.0
    text = DumpScenario(scenario)
    older = "\n".join(line for line in text.splitlines() if "leak:" not in line) + "\n"
    assert older != text and _same_scenario(older, text)
    assert not _same_scenario(older.replace("step_bound: 0.1", "step_bound: 0.2"), text)
    assert not _same_scenario(older.replace("step_bound:", "step_size:"), text)
    # The default's leak is 0.1: a manifest without it is not the default scenario.
    assert not _same_scenario(older, DumpScenario(LoadScenario("default")))
    # Written before scenarios named their policy: the resuming command's policy stands (the
    # files do not record which --policy ran); a manifest that names one must match it.
    unnamed = "\n".join(line for line in text.splitlines() if "policy:" not in line) + "\n"
    assert unnamed != text and _same_scenario(unnamed, text)
    assert not _same_scenario(unnamed.replace("step_bound: 0.1", "step_bound: 0.2"), text)
    v4 = DumpScenario(LoadScenario("lmpc_v4"))
    v4_policy = next(line for line in v4.splitlines() if "policy:" in line)
    v1_policy = next(line for line in text.splitlines() if "policy:" in line)
    assert v4_policy != v1_policy
    assert not _same_scenario(text.replace(v1_policy, v4_policy), text)
    out = tmp_path / "s"
    out.mkdir()
    config = _tiny(out)
    _write_manifest(out, config, older)
    _check_resumable(out, config, text)  # resumes
    with pytest.raises(ConfigError, match="another scenario"):
        _check_resumable(out, config, DumpScenario(LoadScenario("default")))


# ------------------------------------------------------------------------------ sweeps
def test_quick_sweep_writes_episodes_table_and_figures_and_records_failures(tmp_path):
    out = tmp_path / "quick"
    # LMPC with a policy its adapter refuses (lmpc_v1's, for the default preset's adapter)
    # fails in every episode; the PMPC episodes must complete.
    assert main(["sweep", "--quick", "--methods", "pmpc,lmpc", "--duration", "0.3",
                 "--workers", "2", "--policy", "assets/policies/lmpc_v1/lmpc_policy.pt",
                 "--out", str(out)]) == 0
    episodes = out / "episodes"
    for shape in ("cube", "cylinder", "sphere"):
        name = episode_id("pmpc", shape, 1.0, 0.2, 0)
        summary = read_json(episodes / f"{name}.json")
        assert summary["status"] == "ok" and summary["object"] == shape
        assert summary["station"] == "gimbal" and summary["duration"] == 0.3
        log = EpisodeLog.load(episodes / f"{name}.npz")
        assert len(log.t) == 151 and log.goal.tolist() == summary["goal"]
        failed = read_json(episodes / f"{episode_id('lmpc', shape, 1.0, 0.2, 0)}.json")
        assert failed["status"] == "error" and "PolicyError" in failed["error"]
        assert "lmpc_v1" in failed["error"] and "Traceback" in failed["traceback"]
        assert not (episodes / f"{episode_id('lmpc', shape, 1.0, 0.2, 0)}.npz").exists()
    assert not list(episodes.glob(".*")), "no temporary files left"
    manifest = (out / "sweep.yaml").read_text()
    assert "quick: true" in manifest and "station: gimbal" in manifest
    # The scenario every episode ran records the policy --policy named.
    policy = LoadScenario(out / "scenario.yaml").ppo_adapter.policy
    assert policy.endswith("assets/policies/lmpc_v1/lmpc_policy.pt") and policy.startswith("/")
    for f in FIGURES:
        assert (out / "figures" / f).stat().st_size > 1000, f
    table = (out / "table.md").read_text()
    assert "| cube | 1 | 0.2 |" in table and "n/a +1 error" in table
    assert "| 7.43 |" in table  # the paper's PMPC settling time, cube 1 kg mu 0.2

    # `dart-drake report` rebuilds the same table from the episode files alone.
    (out / "table.md").unlink()
    for f in FIGURES:
        (out / "figures" / f).unlink()
    assert main(["report", str(out)]) == 0
    assert (out / "table.md").read_text() == table
    assert all((out / "figures" / f).exists() for f in FIGURES)


def test_killed_sweep_resumes_exactly_the_missing_episodes(tmp_path):
    out = tmp_path / "killed"
    config = _tiny(out, goals=4, duration=0.4)
    argv = [sys.executable, "-m", "dart_drake.cli", "sweep", "--station", "gimbal",
            "--methods", "pmpc", "--objects", "cube", "--masses", "1", "--frictions", "0.2",
            "--goals", "4", "--duration", "0.4", "--workers", "1", "--out", str(out)]
    process = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
    episodes = out / "episodes"
    deadline = time.monotonic() + 240
    try:
        while not list(episodes.glob("*.json")) and time.monotonic() < deadline:
            assert process.poll() is None, "the sweep ended before it could be killed"
            time.sleep(0.05)
    finally:
        os.killpg(process.pid, signal.SIGKILL)  # the sweep and its worker process
        process.wait()
    finished = {p.stem: p.stat().st_mtime_ns for p in episodes.glob("*.json")}
    planned = {t.episode_id for t in plan_episodes(config)}
    assert finished and set(finished) < planned
    missing = sorted(planned - set(finished))
    # What a kill between writing an npz and its JSON, or mid-write, leaves behind.
    (episodes / f"{missing[-1]}.npz").write_bytes(b"partial")
    (episodes / f".{missing[0]}.json.123.tmp").write_text("{")

    # In two pieces: `max_episodes` first, then the rest (episodes run in plan order).
    first = run_sweep(SweepConfig(**{**vars(config), "max_episodes": 1}), report=False,
                      progress=False)
    assert first.ran == missing[:1] and sorted(first.skipped) == sorted(finished)
    result = run_sweep(config, report=False, progress=False)
    assert sorted(result.ran) == missing[1:]
    assert sorted(result.skipped) == sorted(set(finished) | set(missing[:1]))
    for name, mtime in finished.items():
        assert (episodes / f"{name}.json").stat().st_mtime_ns == mtime
    for name in planned:
        assert read_json(episodes / f"{name}.json")["status"] == "ok"
        EpisodeLog.load(episodes / f"{name}.npz")
    again = run_sweep(config, report=False, progress=False)
    assert again.ran == [] and sorted(again.skipped) == sorted(planned)
    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert [r["ran"] for r in runs[-3:]] == [1, len(missing) - 1, 0]
    # Each invocation records when it ran and the code it ran (this checkout's commit).
    from dart_drake.rl.provenance import git_state
    assert all(r["started"] <= r["finished"] for r in runs)
    assert {r["git_commit"] for r in runs} == {git_state()["git_commit"]}


def test_an_invocation_records_the_commit_it_started_from(tmp_path, monkeypatch):
    """The code a sweep runs is the checkout at its start: a commit made while it runs is
    not recorded as its code, and the record says that the checkout changed."""
    import dart_drake.evaluation.sweep as sweep_module
    states = iter([{"git_commit": "a" * 40, "git_dirty": False},
                   {"git_commit": "b" * 40, "git_dirty": False}])
    monkeypatch.setattr(sweep_module, "git_state", lambda: next(states))
    out = tmp_path / "sweep"
    run_sweep(_tiny(out, goals=1), report=False, progress=False)
    (record,) = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert (record["git_commit"], record["git_dirty"]) == ("a" * 40, False)
    assert record["git_changed_during_run"] is True
    from dart_drake.rl.provenance import machine
    assert record["machine"] == machine()  # the BLAS kernel the episodes ran with


def _journal(out, pid, **fields):
    import socket
    record = {"started": "2026-12-18T16:08:00+00:00", "finished": "2026-12-18T16:11:00+00:00",
              "wall_time_s": 180.0, "ran": 16, "skipped": 0, "errors": 0, "pending": 40,
              "interrupted": True, "backend": "local", "workers": 2, "argv": ["sweep"],
              "pid": pid, "host": socket.gethostname(), **fields}
    (out / "running.json").write_text(json.dumps(record))


def test_a_killed_invocation_is_recorded_by_the_next(tmp_path):
    """A sweep killed outright leaves its journal (running.json: its record so far); the
    next invocation appends it to runs.jsonl as killed, and the report counts it."""
    out = tmp_path / "sweep"
    run_sweep(_tiny(out, goals=1), report=False, progress=False)
    assert not (out / "running.json").exists()  # removed at a normal end
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    _journal(out, dead.pid)
    run_sweep(_tiny(out, goals=1), report=False, progress=False)
    first, killed, last = (json.loads(line) for line in
                           (out / "runs.jsonl").read_text().splitlines())
    assert killed["killed"] is True and killed["ran"] == 16 and killed["wall_time_s"] == 180.0
    assert "pid" not in killed and "host" not in killed
    assert "killed" not in first and "killed" not in last and last["skipped"] == 1
    assert not (out / "running.json").exists()
    from dart_drake.evaluation.report import load_runs, time_section
    text = "\n".join(time_section([], load_runs(out)))
    assert "in 3 invocations" in text and f"ran {1 + 16 + 0} episodes" in text


def test_a_live_journal_stops_a_second_sweep_in_the_directory(tmp_path):
    out = tmp_path / "sweep"
    run_sweep(_tiny(out, goals=1), report=False, progress=False)
    _journal(out, os.getppid())  # a process that is alive
    with pytest.raises(ConfigError, match=r"another sweep \(pid \d+, started 2026-12-18"):
        run_sweep(_tiny(out, goals=2), report=False, progress=False)
    assert (out / "running.json").exists()  # nothing of the other sweep's is touched
    assert len((out / "runs.jsonl").read_text().splitlines()) == 1
    # The command line stops before it writes its scenario or manifest there.
    manifest = (out / "sweep.yaml").read_text()
    code = main(["sweep", "--methods", "pmpc", "--objects", "cube", "--masses", "1",
                 "--frictions", "0.2", "--goals", "3", "--station", "gimbal",
                 "--duration", "0.3", "--scenario-text", "{seed: 7}", "--out", str(out)])
    assert code == 2
    assert not (out / "base_scenario.yaml").exists()
    assert (out / "sweep.yaml").read_text() == manifest


def test_resuming_with_another_overlay_leaves_the_directory_as_it_was(tmp_path, capsys):
    """A second sweep with another --scenario-text stops with one line (exit 2) before it
    writes its base_scenario.yaml: the first sweep's file, the one its episodes and
    scenario.yaml come from, stays."""
    out = tmp_path / "sweep"
    argv = ["sweep", "--methods", "pmpc", "--objects", "cube", "--masses", "1", "--frictions",
            "0.2", "--goals", "1", "--station", "gimbal", "--duration", "0.3", "--out", str(out)]
    assert main([*argv, "--scenario-text", "{monitor: {lift_off_height: 0.02}}"]) == 0
    before = {name: (out / name).read_text()
              for name in ("base_scenario.yaml", "scenario.yaml", "sweep.yaml")}
    capsys.readouterr()
    assert main([*argv, "--scenario-text", "{monitor: {lift_off_height: 0.03}}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds a sweep of another scenario" in err[0], err
    assert "0.03" in err[0], err
    assert {name: (out / name).read_text() for name in before} == before
    # The same overlay resumes: nothing to run, and the file is the same.
    assert main([*argv, "--scenario-text", "{monitor: {lift_off_height: 0.02}}"]) == 0
    assert "0 episodes run" in capsys.readouterr().out
    assert (out / "base_scenario.yaml").read_text() == before["base_scenario.yaml"]


def _crash_in_goal_0(task):
    """A worker function whose process dies in goal 0 (a native crash)."""
    if task.goal_index == 0:
        os._exit(3)
    return run_sweep_episode(task)


def test_a_dying_worker_is_recorded_and_the_rest_complete(tmp_path):
    config = _tiny(tmp_path / "crash", goals=2)
    result = run_sweep(config, report=False, progress=False, episode_fn=_crash_in_goal_0)
    crashed, fine = (episode_id("pmpc", "cube", 1.0, 0.2, i) for i in (0, 1))
    assert result.errors == [crashed] and sorted(result.ran) == [crashed, fine]
    episodes = tmp_path / "crash" / "episodes"
    assert "worker process died" in read_json(episodes / f"{crashed}.json")["error"]
    assert read_json(episodes / f"{fine}.json")["status"] == "ok"


def _comparable(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in TIMING_KEYS}


@pytest.mark.slow  # 25-50 s of the default run; CI runs it with the slow tests
def test_ray_backend_gives_the_same_episodes_as_local(tmp_path):
    pytest.importorskip("ray", reason="the Ray backend needs `pip install 'ray==2.61.*'`")
    # Ipopt's CPU-time limit makes a solve's outcome depend on the machine's load; without
    # it the episodes are deterministic, so both backends must agree exactly.
    scenario = tmp_path / "deterministic.yaml"
    scenario.write_text("mpc: {ipopt_max_cpu_time: 1000.0, ipopt_max_cpu_time_cold: 1000.0}\n")
    results = {}
    for backend in ("local", "ray"):
        config = _tiny(tmp_path / backend, methods=["pmpc", "rmpc"], goals=1, workers=2,
                       duration=0.15, backend=backend, scenario=str(scenario))
        run = run_sweep(config, report=False, progress=False)
        assert len(run.ran) == 2 and not run.errors
        results[backend] = tmp_path / backend / "episodes"
    names = sorted(p.stem for p in results["local"].glob("*.json"))
    assert names == sorted(p.stem for p in results["ray"].glob("*.json"))
    for name in names:
        local, ray = (read_json(results[b] / f"{name}.json") for b in ("local", "ray"))
        assert _comparable(local) == _comparable(ray)
        a, b = (EpisodeLog.load(results[k] / f"{name}.npz") for k in ("local", "ray"))
        for field in ("t", "object_state", "goal", "u", "tilt", "tau", "parameters"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        solve_time_column = 1
        np.testing.assert_array_equal(np.delete(a.mpc_status, solve_time_column, axis=1),
                                      np.delete(b.mpc_status, solve_time_column, axis=1))


def test_thinned_logs_keep_the_metrics_of_the_full_log_and_the_report_reads_them(tmp_path):
    scenario = tmp_path / "deterministic.yaml"
    scenario.write_text("mpc: {ipopt_max_cpu_time: 1000.0, ipopt_max_cpu_time_cold: 1000.0}\n")
    runs = {}
    for rate in (0.0, 10.0):
        out = tmp_path / f"rate{rate:g}"
        config = _tiny(out, goals=1, duration=0.5, log_rate_hz=rate, scenario=str(scenario))
        run = run_sweep(config, report=True, progress=False)
        assert not run.errors and len(run.ran) == 1
        runs[rate] = out / "episodes" / f"{run.ran[0]}"
    full, thin = (read_json(runs[r].parent / f"{runs[r].name}.json") for r in (0.0, 10.0))
    assert full["log_rate_hz"] == 0.0 and thin["log_rate_hz"] == 10.0
    # The summary's metrics come from the full log in both cases.
    assert {k: v for k, v in _comparable(thin).items() if k != "log_rate_hz"} == \
        {k: v for k, v in _comparable(full).items() if k != "log_rate_hz"}
    full_log, thin_log = (EpisodeLog.load(runs[r].parent / f"{runs[r].name}.npz")
                          for r in (0.0, 10.0))
    assert len(full_log.t) == 251 and thin_log.t.tolist() == pytest.approx(
        [0.1 * i for i in range(6)])
    np.testing.assert_allclose(thin_log.p_TO, full_log.p_TO[::50], rtol=1e-6, atol=1e-9)
    # The command rate, too, is the full log's (over the MPC's 0.05 s period), in the
    # summary and in the report's table.
    rate = command_rate_rms(full_log.t, full_log.u, 0.05)
    assert math.isfinite(rate) and thin["steady_command_rate_rms"] == rate
    with open(tmp_path / "rate10" / "table.csv") as f:
        row = next(csv.DictReader(f))
    assert float(row["pmpc_steady_command_rate_rms_mean"]) == pytest.approx(rate, rel=1e-12)
    assert thin_log.tau.shape == (6, 0) and thin_log.object_state.dtype == np.float32
    sizes = {r: (path.parent / f"{path.name}.npz").stat().st_size for r, path in runs.items()}
    # The arrays shrink 50x; both files carry the same scenario text.
    assert sizes[10.0] < sizes[0.0] / 5 + len(full_log.scenario_yaml)
    for f in FIGURES:
        assert (tmp_path / "rate10" / "figures" / f).stat().st_size > 1000, f
    with pytest.raises(ConfigError, match="--log-rate"):
        run_sweep(_tiny(tmp_path / "bad", log_rate_hz=-1.0), progress=False)


def _spawned_workers(pid: int) -> list[int]:
    """The multiprocessing workers whose parent is `pid` (Linux /proc)."""
    workers = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                cmdline = f.read()
        except (OSError, ValueError, IndexError):
            continue
        if ppid == pid and b"spawn_main" in cmdline:
            workers.append(int(entry))
    return workers


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("how", ["sigterm", "sigkill"])
def test_a_stopped_sweep_leaves_no_worker_running(tmp_path, how):
    out = tmp_path / how
    argv = [sys.executable, "-m", "dart_drake.cli", "sweep", "--station", "gimbal",
            "--methods", "pmpc", "--objects", "cube", "--masses", "1", "--frictions", "0.2",
            "--goals", "6", "--duration", "3", "--workers", "2", "--out", str(out)]
    process = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               start_new_session=True)
    workers = []
    try:
        deadline = time.monotonic() + 240
        while len(workers := _spawned_workers(process.pid)) < 2:
            assert process.poll() is None and time.monotonic() < deadline
            time.sleep(0.1)
        time.sleep(1.0)  # inside their first episodes
        process.send_signal(signal.SIGTERM if how == "sigterm" else signal.SIGKILL)
        code = process.wait(timeout=30)
        deadline = time.monotonic() + 15
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [w for w in workers if _alive(w)], "orphaned workers keep running"
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
        for w in workers:  # even if the test failed: no orphan outlives it
            if _alive(w):
                os.kill(w, signal.SIGKILL)
    if how == "sigterm":
        assert code == 130 and b"interrupted" in process.stderr.read()
        record = json.loads((out / "runs.jsonl").read_text().splitlines()[-1])
        assert record["interrupted"] is True and record["pending"] == 6
    else:
        assert code == -signal.SIGKILL
    # Whatever finished is a complete result; the rest runs on the next invocation.
    finished = [p.stem for p in (out / "episodes").glob("*.json")]
    assert all(read_json(out / "episodes" / f"{n}.json")["status"] == "ok" for n in finished)
    assert len(finished) < 6


def test_git_state_is_the_commit_of_the_checkout_the_package_runs_from(tmp_path):
    """The provenance the sweep records: this checkout's HEAD (asked of git directly), and
    "unknown" for a copy of the package outside any checkout."""
    import re
    import shutil
    import subprocess
    from pathlib import Path

    from dart_drake.rl.provenance import git_state
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], check=True,
                              capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not run from a git checkout")
    state = git_state()
    assert re.fullmatch(r"[0-9a-f]{40}", state["git_commit"]) and state["git_commit"] == head
    assert state["git_dirty"] in (True, False)
    copy = tmp_path / "dart_drake"
    copy.mkdir()
    shutil.copyfile(root / "dart_drake" / "__init__.py", copy / "__init__.py")
    assert git_state(copy) == {"git_commit": "unknown", "git_dirty": None}


# ------------------------------------------------------------------------------ bench
def _bench_relations(result: dict, counts) -> None:
    """What `bench sweep`'s figures must satisfy among themselves."""
    from dart_drake.evaluation.sweep import FULL_SWEEP_EPISODES
    first = counts[0]
    label = {n: f"{n}_worker{'s' if n > 1 else ''}" for n in counts}
    rates = {n: result[f"episodes_per_min_{label[n]}"] for n in counts}
    assert all(math.isfinite(r) and r > 0 for r in rates.values())
    assert result["projected_episode_wall_s"] > 0
    serial_h = FULL_SWEEP_EPISODES * result["projected_episode_wall_s"] / 3600.0
    for n in counts:
        speedup = rates[n] / rates[first]
        assert result[f"projected_full_sweep_h_{label[n]}"] == pytest.approx(
            serial_h / speedup, rel=1e-12)
        if n != first:
            assert result[f"scaling_efficiency_{label[n]}"] == pytest.approx(
                speedup * first / n, rel=1e-12)
    assert f"scaling_efficiency_{label[first]}" not in result


def test_bench_sweep_times_each_worker_count_and_projects_the_full_sweep(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "sweep", "--station", "gimbal", "--seconds", "0.3", "--episodes",
                 "2", "--workers", "1,2", "--json", str(out)]) == 0
    result = read_json(out)
    assert result["backend"] == "local" and result["worker_counts"] == "1,2"
    assert result["statuses_1_worker"] == "ok:2" and result["station"] == "gimbal"
    _bench_relations(result, (1, 2))
    assert "scaling_efficiency_2_workers" in capsys.readouterr().out


@pytest.mark.parametrize("argv, needle", [
    (["--workers", "2,1"], "--workers must be increasing whole numbers >= 1, got 2,1"),
    (["--workers", "0"], "--workers must be increasing whole numbers >= 1, got 0"),
    (["--workers", "1,1"], "--workers must be increasing whole numbers >= 1, got 1,1"),
    (["--workers", "1,two"], "--workers: 'two' is not a number"),
    (["--seconds", "0"], "bench sweep needs --seconds > 0"),
])
def test_bench_sweep_bad_input_is_one_line_and_exit_2(argv, needle, capsys):
    assert main(["bench", "sweep", "--station", "gimbal", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]


def _max_overlap(intervals) -> int:
    events = sorted([(s, 1) for _, s, _ in intervals] + [(e, -1) for _, _, e in intervals],
                    key=lambda x: (x[0], x[1]))
    running = peak = 0
    for _, step in events:
        running += step
        peak = max(peak, running)
    return peak


@pytest.mark.slow  # a local Ray starts in 5-15 s
def test_ray_backend_runs_at_most_workers_tasks_on_a_larger_local_ray_and_bench_scales():
    pytest.importorskip("ray", reason="the Ray backend needs `pip install 'ray==2.61.*'`")
    from dart_drake.evaluation.sweep import _run_ray, bench_sweep
    from dart_drake.ray_cluster import ray_session
    from dart_drake.scenario import LoadScenario, ScenarioOverlay

    def sleep_and_time(task):  # Nested: Ray's workers get it by value, not by module.
        start = time.monotonic()  # One host: one monotonic clock.
        time.sleep(0.4)
        return task, start, time.monotonic()

    with ray_session("", 2) as ray:
        # The local Ray's workers run at the driver's priority, not Ray's nice 15.
        assert ray.get(ray.remote(lambda: os.nice(0)).remote()) == os.nice(0)
        for workers, expected in ((1, 1), (2, 2)):
            results = []
            _run_ray(list(range(4)), workers, "", sleep_and_time, results.append)
            assert sorted(r[0] for r in results) == [0, 1, 2, 3]
            assert _max_overlap(results) == expected, workers
        # The bench on the caller's Ray: it is reused, not restarted.
        scenario = LoadScenario("default", scenario_text=[ScenarioOverlay(
            {"station": "gimbal"})])
        result = bench_sweep(scenario, seconds=0.3, episodes=2, backend="ray")
    assert result["backend"] == "ray" and result["statuses_1_worker"] == "ok:2"
    assert result["ray_start_s"] < 1.0  # already up
    _bench_relations(result, (1, 2))
