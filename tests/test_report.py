"""The sweep report on hand-made episode files, and the paper's Table II transcription."""

import csv
import math
import re
from pathlib import Path

import numpy as np
import pytest

from dart_drake.cli import main
from dart_drake.episode import EpisodeLog
from dart_drake.evaluation.paper_table import TABLE_II, paper_cell, table_ii_path
from dart_drake.evaluation.report import build_report, figure_config, load_summaries
from dart_drake.evaluation.sweep import EpisodeResult, episode_id, write_result
from dart_drake.scenario import ConfigError

ROOT = Path(__file__).resolve().parent.parent
PAPER_TABLE_TEX = Path(__file__).resolve().parent / "data" / "dart_paper_table_ii.tex"


def _log(goal, n, method, status="ok") -> EpisodeLog:
    t = 0.002 * np.arange(n)
    s = np.linspace(0.0, 1.0, n)[:, None]
    X = np.zeros((n, 8))
    X[:, :2] = s * np.asarray(goal)[None, :]
    return EpisodeLog(t=t, object_state=X, goal=np.asarray(goal, dtype=float),
                      u=np.full((n, 2), 0.1), tilt=np.zeros((n, 2)), tau=np.zeros((n, 0)),
                      mpc_status=np.zeros((n, 5)), parameters=np.zeros((n, 3)),
                      status=status, reason="", method=method, station="gimbal",
                      wall_time_s=1.0, scenario_yaml="")


def _episode(episodes, method, shape, mass, friction, index, goal, status="ok",
             n=51, **metrics):
    name = episode_id(method, shape, mass, friction, index)
    summary = {"episode_id": name, "method": method, "object": shape, "mass": mass,
               "friction": friction, "goal_index": index, "goal": list(goal), "seed": 0,
               "status": status, "station": "gimbal", "duration": 0.1,
               "episode_wall_time_s": 2.0}
    npz = None
    if status == "error":
        summary.update(error="RuntimeError: boom", traceback="Traceback ...")
    else:
        path = episodes / f".{name}.build.npz"
        _log(goal, n, method, status).save(path)
        npz = path.read_bytes()
        path.unlink()
        summary["npz"] = f"{name}.npz"
        summary.update(metrics)
    write_result(episodes, EpisodeResult(summary=summary, npz=npz))


@pytest.fixture
def sweep_dir(tmp_path):
    episodes = tmp_path / "episodes"
    episodes.mkdir()
    cube = ("cube", 1.0, 0.2)
    for i, (settle, e_ss, ok) in enumerate([(1.0, 0.001, True), (2.0, 0.002, True),
                                            (3.0, 0.003, False)]):
        _episode(episodes, "pmpc", *cube, i, (0.1 - 0.01 * i, 0.0), settling_time_s=settle,
                 steady_state_error_m=e_ss, control_effort=None, success=ok,
                 settling_time_5mm_s=[1.5, 2.5, None][i])
    # A drop counts against the success rate but not in the means; an error counts apart.
    _episode(episodes, "pmpc", *cube, 3, (0.0, 0.09), status="dropped", n=30,
             settling_time_s=0.1, steady_state_error_m=0.5, success=False)
    _episode(episodes, "pmpc", *cube, 4, (0.0, -0.1), status="error")
    _episode(episodes, "rmpc", *cube, 0, (0.1, 0.0), settling_time_s=None,
             steady_state_error_m=0.02, success=False)
    _episode(episodes, "pmpc", "cube", 1.5, 0.2, 0, (0.1, 0.0), settling_time_s=4.0,
             steady_state_error_m=0.004, success=True)
    _episode(episodes, "rmpc", "cylinder", 2.0, 0.05, 0, (-0.1, 0.0), settling_time_s=5.0,
             steady_state_error_m=0.005, success=True)
    return tmp_path


def _csv_rows(path):
    with open(path) as f:
        return {(r["object"], float(r["mass_kg"]), float(r["friction"])): r
                for r in csv.DictReader(f)}


def test_table_has_means_spreads_success_and_the_paper_column(sweep_dir):
    files = build_report(sweep_dir)
    assert {f.name for f in files} >= {"table.md", "table.csv", "fig3_error_tilt.png",
                                        "fig4_paths.png"}
    rows = _csv_rows(sweep_dir / "table.csv")
    assert list(rows) == [("cube", 1.0, 0.2), ("cube", 1.5, 0.2), ("cylinder", 2.0, 0.05)]
    cube = rows[("cube", 1.0, 0.2)]
    assert float(cube["pmpc_settling_time_s_mean"]) == pytest.approx(2.0)
    assert float(cube["pmpc_settling_time_s_std"]) == pytest.approx(math.sqrt(2 / 3))
    assert cube["pmpc_settling_time_s_n"] == "3"
    assert float(cube["pmpc_steady_state_error_m_mean"]) == pytest.approx(0.002)
    assert float(cube["pmpc_settling_time_s_paper"]) == 7.43
    assert float(cube["pmpc_success_rate"]) == pytest.approx(0.5)  # 2 of 4 finished
    assert (cube["pmpc_episodes"], cube["pmpc_errors"]) == ("4", "1")
    assert cube["pmpc_control_effort_mean"] == "" and cube["pmpc_control_effort_n"] == "0"
    assert cube["rmpc_settling_time_s_mean"] == ""  # never settled
    assert float(cube["rmpc_steady_state_error_m_mean"]) == pytest.approx(0.02)
    assert cube["lmpc_episodes"] == "0" and float(cube["lmpc_settling_time_s_paper"]) == 2.57
    assert rows[("cube", 1.5, 0.2)]["pmpc_settling_time_s_paper"] == ""  # not in the paper

    table = (sweep_dir / "table.md").read_text()
    # mean ± std [95 % bootstrap interval of the mean]: of 1, 2, 3 s, the interval spans
    # all three (a resample of three 1 s has probability 1/27 > 2.5 %).
    assert ("| cube | 1 | 0.2 | 2.00 ± 0.82 [1.00, 3.00] | 7.43 | n/a | 17.02 | n/a | 2.57 |"
            in table)
    assert (float(cube["pmpc_settling_time_s_ci_low"]),
            float(cube["pmpc_settling_time_s_ci_high"])) == (1.0, 3.0)
    assert "| cube | 1 | 0.2 | 50% (2/4) +1 error | 0% (0/1) | n/a |" in table
    assert "| cylinder | 2 | 0.05 | n/a | 4.66 | 5.00 ± 0.00 [5.00, 5.00] | 15.82 |" in table
    # The 5 mm band has no paper column; a cell says how many episodes reached it.
    assert "## Settling time, ours: into a 5 mm band (s)" in table
    assert "## Settling time, the paper's: into 1.01 x the episode's own e_ss (s)" in table
    assert ("| cube | 1 | 0.2 | 2.00 ± 0.50 [1.50, 2.50] (2 of 3) | - | n/a | - | n/a | - |"
            in table)
    assert cube["pmpc_settling_time_5mm_s_n"] == "2"
    assert cube["pmpc_settling_time_5mm_s_paper"] == ""


def test_figures_fall_back_to_present_configurations_and_show_missing_as_na(sweep_dir):
    summaries = load_summaries(sweep_dir)
    assert figure_config(summaries, "cube") == (1.0, 0.2)
    assert figure_config(summaries, "cylinder") == (2.0, 0.05)
    assert figure_config(summaries, "sphere") is None
    files = build_report(sweep_dir)
    names = {f.name for f in files}
    for metric in ("settling_time_s", "steady_state_error_m", "control_effort",
                   "settling_time_5mm_s", "steady_command_rate_rms", "success_rate"):
        assert f"overview_{metric}.png" in names
    assert all(f.stat().st_size > 1000 for f in files)


def test_steady_command_rate_per_cell_and_old_summaries_without_it(tmp_path):
    """Summaries written before `steady_command_rate_rms` existed lack it: their cells say
    n/a (or how many of the cell's episodes have it), the report does not fail."""
    episodes = tmp_path / "episodes"
    episodes.mkdir()
    cube = ("cube", 1.0, 0.2)
    for i, rate in enumerate([0.01, 0.04, None]):  # goal 2: an old summary
        extra = {} if rate is None else {"steady_command_rate_rms": rate}
        _episode(episodes, "pmpc", *cube, i, (0.1, 0.0), settling_time_s=1.0,
                 steady_state_error_m=0.001, success=True, **extra)
    _episode(episodes, "rmpc", *cube, 0, (0.1, 0.0), settling_time_s=1.0,
             steady_state_error_m=0.001, success=True)  # old only
    _episode(episodes, "lmpc", *cube, 0, (0.1, 0.0), settling_time_s=1.0,
             steady_state_error_m=0.001, success=True, steady_command_rate_rms=None)  # nan
    build_report(tmp_path)
    table = (tmp_path / "table.md").read_text()
    section = table[table.index("## Tilt command rate RMS, last 20 % (rad/s)"):]
    assert section.splitlines()[4] == (
        "| cube | 1 | 0.2 | 0.025 ± 0.015 [0.010, 0.040] (2 of 3) | - | n/a | - | n/a | - |")
    row = _csv_rows(tmp_path / "table.csv")[cube]
    assert float(row["pmpc_steady_command_rate_rms_mean"]) == pytest.approx(0.025)
    assert float(row["pmpc_steady_command_rate_rms_std"]) == pytest.approx(0.015)
    assert row["pmpc_steady_command_rate_rms_n"] == "2"
    for method in ("rmpc", "lmpc"):
        assert row[f"{method}_steady_command_rate_rms_mean"] == ""

    # A sweep with no summary that has it (e.g. the committed one) still reports.
    for path in episodes.glob("*.json"):
        text = path.read_text()
        path.write_text(re.sub(r'\s*"steady_command_rate_rms": [^,\n]*,?', "", text))
    build_report(tmp_path)
    row = _csv_rows(tmp_path / "table.csv")[cube]
    assert row["pmpc_steady_command_rate_rms_n"] == "0" and row["pmpc_episodes"] == "3"
    assert float(row["pmpc_settling_time_s_mean"]) == 1.0
    assert (tmp_path / "figures" / "overview_steady_command_rate_rms.png").exists()


COMMITTED_SWEEP = ROOT / "docs" / "results" / "sweep"


@pytest.mark.skipif(not (COMMITTED_SWEEP / "episodes").is_dir(), reason="no committed sweep")
def test_the_committed_sweep_still_reports_with_the_command_rate_missing(tmp_path):
    from dart_drake.evaluation.report import load_runs, render_table
    summaries = load_summaries(COMMITTED_SWEEP)
    table = render_table(summaries, load_runs(COMMITTED_SWEEP))[0]
    committed = (COMMITTED_SWEEP / "table.md").read_text()
    assert set(committed.splitlines()) <= set(table.splitlines())
    section = table[table.index("## Tilt command rate RMS"):].split("\n## ")[0]
    rows = [line for line in section.splitlines() if line.startswith("| ") and
            not line.startswith("| Object")]
    assert len(rows) == 18
    if not any("steady_command_rate_rms" in s for s in summaries):
        assert all(row.split(" | ")[3:] == ["n/a", "-", "n/a", "-", "n/a", "- |"]
                   for row in rows), rows


def test_short_goal_is_the_closest_goal_most_methods_ran(sweep_dir):
    from dart_drake.evaluation.report import _short_goal
    summaries = load_summaries(sweep_dir)
    # Goal 0 is the only one both methods finished; goal 2 (0.08 m) is closer but PMPC only.
    assert _short_goal(summaries, "cube", (1.0, 0.2))[0] == 0


def test_report_of_a_directory_without_episodes_is_a_config_error(tmp_path, capsys):
    with pytest.raises(ConfigError, match="episode"):
        build_report(tmp_path)
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "nothing" in capsys.readouterr().err


# From REFERENCE.md ("Paper Table II, LMPC column"), friction 0.05, 0.1, 0.2 per triple.
REFERENCE_LMPC = {
    ("cube", 1.0): [(3.89, 0.0066), (3.47, 0.0075), (2.57, 0.016)],
    ("cube", 2.0): [(4.85, 0.0059), (4.91, 0.0055), (3.86, 0.0117)],
    ("cylinder", 1.0): [(4.02, 0.0030), (4.22, 0.0026), (4.74, 0.0044)],
    ("cylinder", 2.0): [(3.22, 0.0044), (2.93, 0.0044), (4.12, 0.0041)],
    ("sphere", 1.0): [(1.48, 0.0166), (1.21, 0.0207), (1.39, 0.0223)],
    ("sphere", 2.0): [(1.34, 0.0304), (1.20, 0.0301), (0.82, 0.0262)],
}


def test_paper_table_matches_reference_lmpc_column():
    assert len(TABLE_II) == 54
    for (shape, mass), triple in REFERENCE_LMPC.items():
        for friction, (settling, error) in zip((0.05, 0.1, 0.2), triple):
            cell = paper_cell(shape, mass, friction, "lmpc")
            assert (cell.settling_time_s, cell.steady_state_error_m) == (settling, error)
    pmpc = [c.settling_time_s for (_, _, _, m), c in TABLE_II.items() if m == "pmpc"]
    rmpc = [c.settling_time_s for (_, _, _, m), c in TABLE_II.items() if m == "rmpc"]
    assert (min(pmpc), max(pmpc)) == (4.12, 7.43)  # REFERENCE.md: "4.1-7.4 s"
    assert (min(rmpc), max(rmpc)) == (10.83, 21.70)  # "10.8-21.7 s"


def test_paper_table_matches_every_number_of_the_latex_source():
    """assets/paper/table_ii.csv, what the report reads, against the LaTeX of the paper's
    Table II (tests/data/dart_paper_table_ii.tex, a verbatim copy)."""
    tex = PAPER_TABLE_TEX.read_text()
    block = tex[tex.index(r"\multirow{6}{*}{Cube}"):tex.index(r"\label{tab:performance_metrics}")]
    block = re.sub(r"\\multirow\{\d+\}\{\*\}\{[^}]*\}", "", block)
    block = block[:block.index(r"\end{tabular}")]
    numbers = [float(x) for x in re.findall(r"\d+\.\d+", block)]
    assert len(numbers) == 18 * 10  # friction + 9 values per row
    rows = [numbers[i:i + 10] for i in range(0, len(numbers), 10)]
    keys = [(shape, mass, friction) for shape in ("cube", "cylinder", "sphere")
            for mass in (1.0, 2.0) for friction in (0.05, 0.1, 0.2)]
    assert table_ii_path().is_file() and len(TABLE_II) == 54
    for (shape, mass, friction), row in zip(keys, rows):
        assert row[0] == friction
        for i, method in enumerate(("pmpc", "rmpc", "lmpc")):
            cell = paper_cell(shape, mass, friction, method)
            assert (cell.settling_time_s, cell.steady_state_error_m,
                    cell.control_effort) == (row[1 + i], row[4 + i], row[7 + i]), (
                shape, mass, friction, method)


def test_fig3_bands_put_full_and_thinned_logs_on_one_time_grid():
    from dart_drake.evaluation.report import _common_grid, _on_grid
    full = _log([0.1, 0.0], 501, "pmpc")                  # 1 s at 500 Hz
    thin = _log([0.1, 0.0], 1001, "pmpc").thinned(10.0)   # 2 s at 10 Hz
    grid = _common_grid([full, thin])
    np.testing.assert_allclose(grid, 0.1 * np.arange(21), atol=1e-9)
    rows = _on_grid(grid, [full, thin], lambda log: log.p_TO[:, 0])
    np.testing.assert_allclose(rows[0, :11], 0.1 * grid[:11], atol=1e-6)
    assert np.all(np.isnan(rows[0, 11:]))  # the first episode ended (dropped) at 1 s
    np.testing.assert_allclose(rows[1], 0.05 * grid, atol=1e-6)


def test_method_summary_counts_lost_episodes_as_infinite_error():
    from dart_drake.evaluation.report import method_summary
    rows = [
        {"method": "pmpc", "status": "ok", "steady_state_error_m": 0.001, "final_error_m": 0.001,
         "settling_time_5mm_s": 0.8, "steady_command_rate_rms": 1e-6},
        {"method": "pmpc", "status": "ok", "steady_state_error_m": 0.003, "final_error_m": 0.012,
         "settling_time_5mm_s": None, "steady_command_rate_rms": 0.5},
        {"method": "pmpc", "status": "dropped", "steady_state_error_m": 0.0005,
         "final_error_m": 0.0005, "settling_time_5mm_s": 0.5},
        {"method": "rmpc", "status": "ok", "steady_state_error_m": 0.002, "final_error_m": 0.002,
         "settling_time_5mm_s": 2.0},
    ]
    out = method_summary(rows)
    assert out["pmpc"] == {"episodes": 3, "kept": 2, "success": 1, "ess_median_mm": 3.0,
                           "ess_within_2mm": 1, "settling_5mm_median_s": math.inf,
                           "settling_5mm_within_2s": 1, "steady_command_rate_max": 0.5}
    assert out["rmpc"]["ess_within_2mm"] == 1 and out["rmpc"]["settling_5mm_within_2s"] == 1
    assert math.isnan(out["rmpc"]["steady_command_rate_max"])


def test_misses_section_lists_each_configuration_outside_the_marks_with_exact_counts():
    """Lost, outside 2 mm and later than 2 s are counted apart (the last two over the kept
    episodes); a configuration meeting both marks everywhere is not listed; the counts add
    up to the per-method row's."""
    from dart_drake.evaluation.report import method_summary, misses_section, misses_summary

    def row(method, shape, ess, t5, status="ok", mu=0.2):
        return {"method": method, "object": shape, "mass": 1.0, "friction": mu,
                "status": status, "steady_state_error_m": ess, "final_error_m": ess,
                "settling_time_5mm_s": t5}
    rows = [row("pmpc", "cube", 0.001, 0.8), row("pmpc", "cube", 0.0019, 1.9),  # both met
            row("pmpc", "cylinder", 0.003, 0.9), row("pmpc", "cylinder", 0.001, 2.5),
            row("pmpc", "cylinder", 0.0005, None),  # never inside 5 mm
            row("rmpc", "cube", 0.0001, 0.5, status="dropped"),
            row("rmpc", "cube", 0.001, 1.0)]
    out = misses_summary(rows)
    assert set(out) == {("pmpc", ("cylinder", 1.0, 0.2)), ("rmpc", ("cube", 1.0, 0.2))}
    cyl = out[("pmpc", ("cylinder", 1.0, 0.2))]
    assert (cyl["episodes"], cyl["lost"], cyl["outside_2mm"], cyl["later_2s"]) == (3, 0, 1, 2)
    assert cyl["worst_ess_mm"] == pytest.approx(3.0) and cyl["latest_t5_s"] == math.inf
    cube = out[("rmpc", ("cube", 1.0, 0.2))]
    assert (cube["lost"], cube["outside_2mm"], cube["later_2s"]) == (1, 0, 0)
    assert cube["worst_ess_mm"] == pytest.approx(1.0)  # over the kept one only
    per_method = method_summary(rows)["pmpc"]
    assert per_method["episodes"] - per_method["ess_within_2mm"] == sum(
        r["lost"] + r["outside_2mm"] for (m, _), r in out.items() if m == "pmpc")
    lines = misses_section(rows)
    assert "| PMPC | cylinder | 1 | 0.2 | 3 | 0 | 1 | 2 | 3.00 | inf |" in lines
    assert "| RMPC | cube | 1 | 0.2 | 2 | 1 | 0 | 0 | 1.00 | 1.00 |" in lines
    assert not any(line.startswith("| PMPC | cube") for line in lines)
    assert misses_section(rows[:2])[-1] == "None."


def test_bootstrap_interval_is_reproducible_and_covers_the_mean():
    from dart_drake.evaluation.stats import bootstrap_interval
    values = np.random.default_rng(5).normal(2.0, 1.0, size=20)
    low, high = bootstrap_interval(values)
    assert (low, high) == bootstrap_interval(values)  # a fixed resampling seed
    assert low < values.mean() < high
    # About +-1.96 sigma / sqrt(n) wide (0.44 here); a percentile bootstrap is a bit narrower.
    assert 0.6 * 2 * 1.96 / math.sqrt(20) < high - low < 1.2 * 2 * 1.96 / math.sqrt(20)
    assert bootstrap_interval([0.3]) == (0.3, 0.3)
    assert all(math.isnan(v) for v in bootstrap_interval([]))
    m_low, m_high = bootstrap_interval(values, np.median)
    assert m_low < np.median(values) < m_high


def test_time_section_splits_each_methods_wall_time():
    from dart_drake.evaluation.report import time_section, time_summary
    rows = [
        {"method": "pmpc", "episode_wall_time_s": 10.0, "build_time_s": 2.0,
         "wall_time_s": 7.0, "mpc_solve_s_total": 3.0},
        {"method": "pmpc", "episode_wall_time_s": 30.0, "build_time_s": 2.0,
         "wall_time_s": 27.0, "mpc_solve_s_total": 9.0},
        {"method": "rmpc", "episode_wall_time_s": 20.0, "build_time_s": 1.0,
         "wall_time_s": 18.0},  # written before mpc_solve_s_total existed
        {"method": "rmpc", "status": "error"},  # no time recorded: not counted
    ]
    out = time_summary(rows)
    assert out["pmpc"]["episodes"] == 2 and out["pmpc"]["median_s"] == 20.0
    assert out["pmpc"]["total_h"] == pytest.approx(40.0 / 3600)
    for key, share in (("build_share", 0.1), ("mpc_share", 0.3),
                       ("simulation_rest_share", 0.55), ("other_share", 0.05)):
        assert out["pmpc"][key] == pytest.approx(share), key
    assert out["rmpc"]["episodes"] == 1 and math.isnan(out["rmpc"]["mpc_share"])
    assert out["rmpc"]["build_share"] == pytest.approx(0.05)
    lines = time_section(rows, runs=[{"wall_time_s": 1800.0, "workers": 2, "ran": 3}])
    assert "The sweep ran 3 episodes in 1 invocation (`runs.jsonl`): 0.50 h of wall time " \
           "with 2 worker(s), 600.0 s per episode." in lines
    assert "| PMPC | 2 | 0.01 | 20.0 | 10 % | 30 % | 55 % | 5 % |" in lines
    assert "| RMPC | 1 | 0.01 | 20.0 | 5 % | n/a | n/a | 5 % |" in lines
    assert not any("The sweep ran" in line for line in time_section(rows))


def _cell(**metrics):
    from dart_drake.evaluation.report import CellStats
    # metric -> (mean, low, high): std 0, n 4.
    return CellStats(finished=4, ok=4, successes=4, metrics={
        name: (mean, 0.0, 4, low, high) for name, (mean, low, high) in metrics.items()})


def test_ranking_counts_the_lowest_method_ours_and_the_papers_per_configuration():
    from dart_drake.evaluation.report import ranking_section, ranking_summary
    st = "settling_time_s"
    cells = {
        # Ours: PMPC lowest, its interval below both others'. Paper: LMPC < PMPC < RMPC.
        ("cube", 1.0, 0.05): {"pmpc": _cell(**{st: (1.0, 0.9, 1.1)}),
                              "rmpc": _cell(**{st: (2.0, 1.8, 2.2)}),
                              "lmpc": _cell(**{st: (1.5, 1.2, 1.8)})},
        # Ours: LMPC < PMPC < RMPC, the paper's order; LMPC's interval overlaps PMPC's.
        ("cube", 1.0, 0.1): {"pmpc": _cell(**{st: (1.2, 1.0, 1.4)}),
                             "rmpc": _cell(**{st: (3.0, 2.0, 4.0)}),
                             "lmpc": _cell(**{st: (1.0, 0.5, 1.5)})},
        # Identical episodes: a tie, in no order.
        ("sphere", 1.0, 0.2): {m: _cell(**{st: (5.0, 4.0, 6.0)})
                               for m in ("pmpc", "rmpc", "lmpc")},
        # RMPC has no value: not compared.
        ("cylinder", 1.0, 0.1): {"pmpc": _cell(**{st: (1.0, 0.9, 1.1)}),
                                 "rmpc": _cell(),
                                 "lmpc": _cell(**{st: (2.0, 1.9, 2.1)})},
    }
    keys = list(cells)
    summary = ranking_summary(cells, keys)
    assert set(summary) == {"settling_time_s", "steady_state_error_m", "control_effort"}
    row = summary["settling_time_s"]
    assert row["methods"] == ["pmpc", "rmpc", "lmpc"] and row["configurations"] == 3
    assert row["best_ours"] == {"pmpc": 1, "rmpc": 0, "lmpc": 1}
    assert row["separated"] == {"pmpc": 1, "rmpc": 0, "lmpc": 0}
    assert row["ties_ours"] == 1
    assert row["best_paper"] == {"pmpc": 0, "rmpc": 0, "lmpc": 3}
    assert (row["same_best"], row["same_order"]) == (1, 1)
    assert summary["steady_state_error_m"]["configurations"] == 0
    lines = ranking_section(cells, keys)
    assert lines[1] == "## Ranking beside the paper's"
    assert ("| Settling time, the paper's: into 1.01 x the episode's own e_ss (s) | 3 | "
            "1 / 0 / 1 | 1 / 0 / 0 | 1 | 0 / 0 / 3 | 1 | 1 |") in lines
    # One of the paper's methods (pmpc_nominal is not one): no ranking.
    one = {k: {"pmpc": v["pmpc"], "pmpc_nominal": v["lmpc"]} for k, v in cells.items()}
    assert ranking_summary(one, keys) == {} and ranking_section(one, keys) == []


def test_friction_section_counts_the_planned_friction_at_the_end(tmp_path):
    """`friction_summary` reads each adaptive episode's last ``parameters`` row (RMPC's mu,
    LMPC's mean of mu_x, mu_y) against the object's friction; spheres, other methods and
    episodes that did not run to the end are left out."""
    import numpy as np

    from dart_drake.evaluation.report import friction_section, friction_summary

    def episode(episode_id, method, shape, mu, last, status="ok", estimate=None):
        columns = 10 if method == "lmpc" else 6
        parameters = np.zeros((3, columns))
        parameters[-1, [2, 3] if method == "lmpc" else [0]] = last
        np.savez(tmp_path / f"{episode_id}.npz", parameters=parameters)
        summary = {"episode_id": episode_id, "method": method, "object": shape,
                   "friction": mu, "status": status}
        if estimate is not None:
            summary["identifier_mu_estimate"] = estimate
        return summary

    summaries = [
        episode("l0", "lmpc", "cube", 0.2, [0.14, 0.16], estimate=0.19),  # 25 % low: in
        episode("l1", "lmpc", "cube", 0.2, [0.1, 0.1], estimate=0.1),     # 50 % low
        episode("l2", "lmpc", "cube", 0.2, [0.2, 0.2], status="dropped"),
        episode("l3", "lmpc", "sphere", 0.2, [0.0, 0.0]),
        episode("r0", "rmpc", "cylinder", 0.05, 0.06),                    # 20 % high
        episode("p0", "pmpc", "cube", 0.05, 0.05),
    ]
    rows = friction_summary(summaries, tmp_path)
    assert set(rows) == {("lmpc", "cube"), ("rmpc", "cylinder")}
    lmpc = rows[("lmpc", "cube")]
    assert (lmpc["episodes"], lmpc["planned_within"]) == (2, 1)
    assert lmpc["planned_median_abs_error"] == pytest.approx(0.375)
    assert lmpc["planned_max_abs_error"] == pytest.approx(0.5)
    assert (lmpc["estimates"], lmpc["estimate_within"]) == (2, 1)
    rmpc = rows[("rmpc", "cylinder")]
    assert (rmpc["episodes"], rmpc["planned_within"], rmpc["estimates"]) == (1, 1, 0)
    text = "\n".join(friction_section(summaries, tmp_path))
    assert "| LMPC | cube | 2 | 1 | 37.5% | 50.0% | 1 of 2 |" in text
    assert "| RMPC | cylinder | 1 | 1 | 20.0% | 20.0% | n/a |" in text
    assert friction_section(summaries[-1:], tmp_path) == []
