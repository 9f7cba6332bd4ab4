"""The sweep's report (`dart-drake report DIR`), rebuilt from ``DIR/episodes/`` alone.

* ``DIR/table.md`` and ``DIR/table.csv``: the analogue of the paper's Table II. One row per
  configuration (object, mass, friction); per method the settling time, steady-state error
  and control effort as mean +- std over the goals, beside the paper's own number
  (`dart_drake.evaluation.paper_table`), our metrics without a paper number (settling into
  5 mm, the steady command rate), and the success rate. Means and spreads are over
  the episodes that ran to the end (status "ok") and whose metric is finite; the success
  rate is over every finished episode (a dropped or failed episode is a failure); episodes
  that raised (status "error") are no result and are only counted. Missing methods and
  metrics (e.g. the control effort on the gimbal station, which has no arms, or the
  steady command rate in summaries written before it existed) are "n/a". Then the per-method
  rows, where their misses are (`misses_section`), the ranking beside the paper's, the
  friction at the end (adaptive methods) and where the sweep's time went.
* ``DIR/figures/fig3_error_tilt.png``: the Fig. 3 analogue, mean +- std over the goals of the
  position error and of the tilt command's magnitude vs time, cube and cylinder, per method.
* ``DIR/figures/fig4_paths.png``: the Fig. 4 analogue, the object's path on the tray for each
  shape and method at the configuration's shortest goal that the most methods ran.
* ``DIR/figures/overview_<metric>.png``: one plot per metric over every configuration.

Both figures use the paper's configuration, 1 kg and mu 0.2, when the sweep has it for that
shape, otherwise the shape's configuration with the most episodes (named in the title).
"""

import csv
import dataclasses as dc
import io
import json
import math
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from dart_drake.evaluation.paper_table import paper_cell  # noqa: E402
from dart_drake.evaluation.stats import RESAMPLES, SEED, bootstrap_interval  # noqa: E402
from dart_drake.files import read_json  # noqa: E402
from dart_drake.names import METHODS, PAPER_METHODS, SHAPES  # noqa: E402
from dart_drake.scenario import ConfigError, LoadScenario, TrayConfig  # noqa: E402

METHOD_COLORS = {"pmpc": "C0", "rmpc": "C1", "lmpc": "C2", "pmpc_nominal": "C7"}
# (summary key, title, number format, PaperCell attribute)
METRICS = (
    ("settling_time_s", "Settling time, the paper's: into 1.01 x the episode's own e_ss (s)",
     "{:.2f}", "settling_time_s"),
    ("steady_state_error_m", "Steady-state error (m)", "{:.4f}", "steady_state_error_m"),
    ("control_effort", "Control effort", "{:.1f}", "control_effort"),
    # Not in the paper: its settling time's band is 1 % of the episode's own e_ss, so a
    # sub-millimetre e_ss makes any creep count as unsettled; a fixed band reads plainly.
    ("settling_time_5mm_s", "Settling time, ours: into a 5 mm band (s)", "{:.2f}", None),
    # Not in the paper: chatter of the tilt command at rest (`metrics.command_rate_rms`).
    ("steady_command_rate_rms", "Tilt command rate RMS, last 20 % (rad/s)", "{:.3f}", None),
)
#: Where each method's parameter source keeps the friction it plans with (the episode
#: log's ``parameters`` columns): RMPC's physics parameters, LMPC's psi (mu_x, mu_y).
FRICTION_COLUMNS = {"rmpc": [0], "lmpc": [2, 3]}
#: Identification bound of issue 17 (target 3): the adapted friction within 25 %.
IDENTIFICATION_TOLERANCE = 0.25
FIGURE_CONFIG = (1.0, 0.2)  # the paper's Fig. 4 configuration (mass kg, friction)
FIG3_SHAPES = ("cube", "cylinder")
NA = "n/a"


@dc.dataclass
class CellStats:
    """One (configuration, method) cell.

    Attributes:
        finished: episodes with a result (ok, dropped, failed).
        errors: episodes that raised.
        ok: episodes that ran to the end.
        successes: finished episodes with final error <= 1 cm.
        metrics: summary key -> (mean, std, n, low, high) over the ok episodes with a
            finite value; [low, high] is the 95 % bootstrap interval of the mean
            (`stats.bootstrap_interval`).
    """

    finished: int = 0
    errors: int = 0
    ok: int = 0
    successes: int = 0
    metrics: dict = dc.field(default_factory=dict)

    @property
    def success_rate(self) -> float:
        return self.successes / self.finished if self.finished else math.nan


def load_summaries(out_dir) -> list[dict]:
    """Every readable episode summary in ``out_dir/episodes`` (sorted by id)."""
    episodes = Path(out_dir) / "episodes"
    if not episodes.is_dir():
        raise ConfigError(f"no episode directory {str(episodes)!r}: not a sweep directory")
    summaries = []
    for path in sorted(episodes.glob("*.json")):
        if path.name.startswith("."):
            continue
        summary = read_json(path)
        if summary is not None and "episode_id" in summary:
            summaries.append(summary)
    return summaries


def config_key(summary: dict) -> tuple:
    return (summary["object"], float(summary["mass"]), float(summary["friction"]))


def _config_order(key) -> tuple:
    shape, mass, friction = key
    return (SHAPES.index(shape) if shape in SHAPES else len(SHAPES), shape, mass, friction)


def configurations(summaries) -> list[tuple]:
    """The configurations present, in Table II's order."""
    return sorted({config_key(s) for s in summaries}, key=_config_order)


def aggregate(summaries) -> dict:
    """(shape, mass, friction) -> method -> CellStats."""
    values = {}
    cells = {}
    for s in summaries:
        key, method = config_key(s), s["method"]
        cell = cells.setdefault(key, {}).setdefault(method, CellStats())
        if s.get("status") == "error":
            cell.errors += 1
            continue
        cell.finished += 1
        cell.successes += bool(s.get("success"))
        if s.get("status") != "ok":
            continue
        cell.ok += 1
        for name, *_ in METRICS:
            v = s.get(name)
            if v is not None and math.isfinite(v):
                values.setdefault((key, method, name), []).append(float(v))
    for (key, method, name), vs in values.items():
        cells[key][method].metrics[name] = (float(np.mean(vs)), float(np.std(vs)), len(vs),
                                            *bootstrap_interval(vs))
    return cells


def report_methods(summaries) -> list[str]:
    """The methods the report shows, in `METHODS` order: the paper's three (their columns
    stay, n/a, when the sweep did not run them), and pmpc_nominal when the sweep ran it."""
    present = {s.get("method", "") for s in summaries}
    return ([m for m in METHODS if m in PAPER_METHODS or m in present]
            + sorted(present - set(METHODS)))


def _methods(cells) -> list[str]:
    present = {m for per_method in cells.values() for m in per_method}
    return report_methods([{"method": m} for m in present])


def _mean_std(cell: CellStats | None, name: str, fmt: str) -> str:
    if cell is None or name not in cell.metrics:
        return NA
    mean, std, n, low, high = cell.metrics[name]
    text = f"{fmt.format(mean)} ± {fmt.format(std)} [{fmt.format(low)}, {fmt.format(high)}]"
    # Some episodes ran to the end without a finite value (e.g. never inside the band).
    return text + (f" ({n} of {cell.ok})" if n < cell.ok else "")


def _paper(key, method: str, attr: str | None) -> str:
    if attr is None:
        return "-"
    cell = paper_cell(*key, method)
    return f"{getattr(cell, attr):g}" if cell is not None else NA


def _success(cell: CellStats | None) -> str:
    if cell is None or (cell.finished == 0 and cell.errors == 0):
        return NA
    text = (f"{100 * cell.success_rate:.0f}% ({cell.successes}/{cell.finished})"
            if cell.finished else NA)
    return text + (f" +{cell.errors} error{'s' if cell.errors > 1 else ''}"
                   if cell.errors else "")


def _row_label(key) -> list[str]:
    shape, mass, friction = key
    return [shape, f"{mass:g}", f"{friction:g}"]


def _provenance(summaries) -> str:
    finished = [s for s in summaries if s.get("status") != "error"]
    stations = sorted({s.get("station", "?") for s in finished}) or ["?"]
    durations = sorted({s.get("duration") for s in finished if s.get("duration")})
    by_status = {}
    for s in summaries:
        by_status[s.get("status", "?")] = by_status.get(s.get("status", "?"), 0) + 1
    wall = sum(s.get("episode_wall_time_s") or 0.0 for s in summaries)
    counts = ", ".join(f"{n} {k}" for k, n in sorted(by_status.items()))
    return (f"{len(summaries)} episodes ({counts}); station {', '.join(stations)}; "
            f"episode duration {', '.join(f'{d:g}' for d in durations) or '?'} s; "
            f"summed episode wall time {wall / 3600:.2f} h.")


def load_runs(out_dir) -> list[dict]:
    """The sweep invocations recorded in ``out_dir/runs.jsonl`` (none if it is missing)."""
    path = Path(out_dir) / "runs.jsonl"
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def write_table(out_dir, summaries) -> list[Path]:
    """Writes ``table.md`` and ``table.csv``; returns their paths."""
    out_dir = Path(out_dir)
    paths = [out_dir / "table.md", out_dir / "table.csv"]
    for path, text in zip(paths, render_table(summaries, load_runs(out_dir),
                                              out_dir / "episodes"), strict=True):
        path.write_text(text, newline="")
    return paths


def render_table(summaries, runs=(), episodes_dir=None) -> tuple[str, str]:
    """The text of ``table.md`` and of ``table.csv`` for `summaries` (and the sweep's
    invocations `runs`, `load_runs`, for the time section; with `episodes_dir`, the
    friction section, `friction_section`, from the episode logs)."""
    cells = aggregate(summaries)
    keys = configurations(summaries)
    methods = _methods(cells)
    lines = ["# Table II analogue", "",
             _provenance(summaries), "",
             ("Ours: mean ± std [95 % bootstrap interval of the mean] over the goals "
              "(episodes that ran to the end, finite values; percentile bootstrap, "
              f"{RESAMPLES} resamples, seed {SEED}). Paper: Table II of the DART paper "
              "(MuJoCo, dual arm; means only; its control effort weights are unpublished, ours are "
              "`dart_drake.metrics.EFFORT_WEIGHTS`)."), ""]
    header = ["Object", "Mass (kg)", "Friction"]
    for name, title, fmt, attr in METRICS:
        lines += [f"## {title}", ""]
        cols = header + [c for m in methods for c in (m.upper(), f"{m.upper()} (paper)")]
        lines += ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        for key in keys:
            row = _row_label(key)
            for m in methods:
                row += [_mean_std(cells[key].get(m), name, fmt), _paper(key, m, attr)]
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
    lines += ["## Success rate (final error <= 1 cm)", "",
              "| " + " | ".join(header + [m.upper() for m in methods]) + " |",
              "|" + "---|" * (len(header) + len(methods))]
    for key in keys:
        lines.append("| " + " | ".join(_row_label(key) + [_success(cells[key].get(m))
                                                          for m in methods]) + " |")
    lines += ["", "## Per method, all configurations", "",
              ("Lost or failed episodes count as an infinite error and as never inside 5 mm; "
               "the steady command rate is the largest over the episodes."), "",
              METHOD_TABLE_HEADER, "|" + "---|" * 9]
    lines += method_rows(summaries)
    lines += misses_section(summaries)
    lines += ranking_section(cells, keys)
    if episodes_dir is not None:
        lines += friction_section(summaries, episodes_dir)
    lines += ["", *time_section(summaries, runs)]
    md = "\n".join(lines) + "\n"

    fields = ["object", "mass_kg", "friction"]
    for m in methods:
        for name, *_ in METRICS:
            fields += [f"{m}_{name}_{s}"
                       for s in ("mean", "std", "ci_low", "ci_high", "n", "paper")]
        fields += [f"{m}_success_rate", f"{m}_episodes", f"{m}_errors"]
    with io.StringIO(newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        for key in keys:
            row = dict(zip(fields[:3], key))
            for m in methods:
                cell = cells[key].get(m)
                paper = paper_cell(*key, m)
                for name, _, _, attr in METRICS:
                    mean, std, n, low, high = (cell.metrics.get(name, ("", "", 0, "", ""))
                                               if cell else ("", "", 0, "", ""))
                    row.update({f"{m}_{name}_mean": mean, f"{m}_{name}_std": std,
                                f"{m}_{name}_ci_low": low, f"{m}_{name}_ci_high": high,
                                f"{m}_{name}_n": n,
                                f"{m}_{name}_paper": getattr(paper, attr)
                                if paper and attr else ""})
                row[f"{m}_success_rate"] = (cell.success_rate if cell and cell.finished
                                            else "")
                row[f"{m}_episodes"] = cell.finished if cell else 0
                row[f"{m}_errors"] = cell.errors if cell else 0
            writer.writerow(row)
        return md, f.getvalue()


def ranking_summary(cells, keys) -> dict:
    """Per metric with a paper number, how our ranking of the paper's methods compares with
    the paper's, over the configurations where every one of them has our mean and a paper
    number (at least two methods).

    Returns metric -> {``methods``, ``configurations``, ``best_ours`` and ``best_paper``
    (method -> configurations where it has the lowest mean / paper number), ``ties_ours``
    (configurations whose lowest mean is shared: identical episodes), ``separated`` (of
    each method's best configurations, those where its 95 % interval lies below every
    other method's; never with a single goal, whose interval is a point), ``same_best``,
    ``same_order`` (the whole order agrees; ties never do)}; empty when fewer than two of
    the paper's methods ran.
    """
    present = {m for per_method in cells.values() for m in per_method}
    methods = [m for m in PAPER_METHODS if m in present]
    if len(methods) < 2:
        return {}
    out = {}
    for name, _, _, attr in METRICS:
        if attr is None:
            continue
        row = {"methods": methods, "configurations": 0, "ties_ours": 0, "same_best": 0,
               "same_order": 0, "best_ours": dict.fromkeys(methods, 0),
               "best_paper": dict.fromkeys(methods, 0),
               "separated": dict.fromkeys(methods, 0)}
        for key in keys:
            ours, paper = {}, {}
            for m in methods:
                cell, cited = cells[key].get(m), paper_cell(*key, m)
                if cell is not None and name in cell.metrics and cited is not None:
                    ours[m], paper[m] = cell.metrics[name], getattr(cited, attr)
            if len(ours) < len(methods):
                continue
            row["configurations"] += 1
            order_paper = sorted(methods, key=lambda m: paper[m])
            row["best_paper"][order_paper[0]] += 1
            means = {m: ours[m][0] for m in methods}
            low = min(means.values())
            if sum(v == low for v in means.values()) > 1:
                row["ties_ours"] += 1
                continue
            order_ours = sorted(methods, key=lambda m: means[m])
            best = order_ours[0]
            row["best_ours"][best] += 1
            row["separated"][best] += all(ours[m][2] >= 2 for m in methods) and all(
                ours[best][4] < ours[m][3] for m in methods if m != best)
            row["same_best"] += best == order_paper[0]
            row["same_order"] += order_ours == order_paper
        out[name] = row
    return out


def ranking_section(cells, keys) -> list[str]:
    """The ``## Ranking beside the paper's`` lines of ``table.md`` (`ranking_summary`);
    none when fewer than two of the paper's methods ran."""
    summary = ranking_summary(cells, keys)
    if not summary:
        return []
    methods = next(iter(summary.values()))["methods"]
    names = " / ".join(m.upper() for m in methods)
    titles = {name: title for name, title, *_ in METRICS}
    lines = ["", "## Ranking beside the paper's", "",
             (f"Per configuration, which of {names} has the lowest value: our mean over the "
              "goals (episodes that ran to the end, as in the tables above) and the paper's "
              "number. Separated: our best's 95 % interval lies below every other method's (two "
              "goals or more). "
              "Tied: identical means (the same episodes: e.g. spheres, whose model has no "
              "friction to adapt)."), "",
             f"| Metric | Configurations | Lowest, ours ({names}) | Of which separated | "
             f"Tied, ours | Lowest, paper ({names}) | Same lowest | Same order |",
             "|" + "---|" * 8]
    for name, row in summary.items():
        count = lambda d: " / ".join(str(d[m]) for m in methods)  # noqa: E731
        lines.append(f"| {titles[name]} | {row['configurations']} | "
                     f"{count(row['best_ours'])} | {count(row['separated'])} | "
                     f"{row['ties_ours']} | {count(row['best_paper'])} | "
                     f"{row['same_best']} | {row['same_order']} |")
    return lines


def time_summary(summaries) -> dict:
    """Per method, where the episodes' wall time went: ``episodes`` (with a time), the
    summed ``total_h`` and the ``median_s`` per episode (build, simulation and writing the
    files), and the shares of the total in building the diagram, the MPC's solves, the rest
    of the simulation (plant, QP, estimator, loggers) and the rest (saving, summaries);
    nan where the files predate a figure (``mpc_solve_s_total``)."""
    out = {}
    found = {s.get("method", "") for s in summaries}
    for m in [m for m in METHODS if m in found] + sorted(found - set(METHODS)):
        rows = [s for s in summaries if s.get("method") == m and s.get("episode_wall_time_s")]
        total = sum(s["episode_wall_time_s"] for s in rows)
        build, sim, mpc = (sum(s[key] for s in rows)
                           if rows and all(s.get(key) is not None for s in rows) else math.nan
                           for key in ("build_time_s", "wall_time_s", "mpc_solve_s_total"))
        parts = np.array([build, mpc, sim - mpc, total - build - sim])
        shares = parts / total if total > 0 else np.full(4, math.nan)
        out[m] = {"episodes": len(rows), "total_h": total / 3600.0,
                  "median_s": (float(np.median([s["episode_wall_time_s"] for s in rows]))
                               if rows else math.nan),
                  **dict(zip(("build_share", "mpc_share", "simulation_rest_share",
                              "other_share"), map(float, shares), strict=True))}
    return out


def time_section(summaries, runs=()) -> list[str]:
    """The ``## Time`` lines of ``table.md``: `time_summary` per method, and the sweep's
    invocations (their wall time and workers) when `runs` are known."""
    lines = ["## Time", ""]
    if runs:
        wall = sum(r.get("wall_time_s") or 0.0 for r in runs)
        workers = sorted({r.get("workers") for r in runs if r.get("workers")})
        ran = sum(r.get("ran") or 0 for r in runs)
        lines += [f"The sweep ran {ran} episodes in {len(runs)} invocation"
                  f"{'s' if len(runs) > 1 else ''} (`runs.jsonl`): {wall / 3600:.2f} h of wall "
                  f"time with {', '.join(map(str, workers)) or '?'} worker(s), "
                  f"{wall / ran:.1f} s per episode." if ran else
                  f"`runs.jsonl`: {len(runs)} invocations, no episode run.", ""]
    lines += ["Per episode, over the episodes that recorded their wall time (on the machine "
              "that ran them): building the diagram, the MPC's solves, the rest of the "
              "simulation (plant, QP, estimator, loggers), the rest (saving the files).", "",
              "| Method | Episodes | Summed wall time (h) | Median per episode (s) | Build | "
              "MPC solves | Rest of simulation | Other |", "|" + "---|" * 8]
    pct = lambda x: NA if math.isnan(x) else f"{100 * x:.0f} %"  # noqa: E731
    for m, row in time_summary(summaries).items():
        lines.append(f"| {m.upper()} | {row['episodes']} | {row['total_h']:.2f} | "
                     f"{_number(row['median_s'], '.1f')} | {pct(row['build_share'])} | "
                     f"{pct(row['mpc_share'])} | {pct(row['simulation_rest_share'])} | "
                     f"{pct(row['other_share'])} |")
    return lines


def _number(value: float, fmt: str) -> str:
    return NA if math.isnan(value) else format(value, fmt)


#: The header of the per-method table (`method_rows`).
METHOD_TABLE_HEADER = ("| Method | Episodes | Kept on tray | Success | Median e_ss (mm) | "
                       "e_ss <= 2 mm | Median time into 5 mm (s) | Into 5 mm within 2 s | "
                       "Max steady command rate (rad/s) |")


def method_rows(summaries) -> list[str]:
    """The rows of the per-method table of ``table.md`` (`method_summary`), one per method,
    as README, docs and the model card quote them."""
    return [f"| {m.upper()} | {row['episodes']} | {row['kept']} | {row['success']} | "
            f"{row['ess_median_mm']:.2f} | {row['ess_within_2mm']} | "
            f"{row['settling_5mm_median_s']:.2f} | {row['settling_5mm_within_2s']} | "
            f"{_number(row['steady_command_rate_max'], '.3g')} |"
            for m, row in method_summary(summaries).items()]


def method_summary(summaries) -> dict:
    """Per method over every episode of the sweep (errors included): episodes, kept on the
    tray (status ok), success (final error <= 1 cm), the median steady-state error in mm and
    the median time into 5 mm in s (a lost episode counts as infinite, one never inside
    5 mm too), how many are within 2 mm / inside 5 mm within 2 s, and the largest steady
    command rate (rad/s)."""
    out = {}
    found = {s.get("method", "") for s in summaries}
    for m in [m for m in METHODS if m in found] + sorted(found - set(METHODS)):
        rows = [s for s in summaries if s.get("method") == m]
        kept = [s.get("status") == "ok" for s in rows]
        ess = np.array([1e3 * s["steady_state_error_m"]
                        if k and s.get("steady_state_error_m") is not None else np.inf
                        for s, k in zip(rows, kept)])
        t5 = np.array([s["settling_time_5mm_s"]
                       if k and s.get("settling_time_5mm_s") is not None else np.inf
                       for s, k in zip(rows, kept)])
        rates = [s["steady_command_rate_rms"] for s in rows
                 if s.get("steady_command_rate_rms") is not None]
        out[m] = {"episodes": len(rows), "kept": int(sum(kept)),
                  "success": int(sum(bool(k and s.get("final_error_m") is not None
                                          and s["final_error_m"] <= 0.01)
                                     for s, k in zip(rows, kept))),
                  "ess_median_mm": float(np.median(ess)) if len(ess) else math.nan,
                  "ess_within_2mm": int(np.sum(ess <= 2.0)),
                  "settling_5mm_median_s": float(np.median(t5)) if len(t5) else math.nan,
                  "settling_5mm_within_2s": int(np.sum(t5 <= 2.0)),
                  "steady_command_rate_max": float(max(rates)) if rates else math.nan}
    return out


def misses_summary(summaries) -> dict:
    """Per (method, configuration key) with an episode outside the per-method marks
    (`method_summary`'s): episodes, lost (status not ok: dropped, failed or an error), kept
    but ending outside 2 mm, kept but not inside 5 mm within 2 s (later, or never), the
    largest e_ss of the kept (mm) and the latest time into 5 mm of the kept (s; inf: one
    never got inside 5 mm). Configurations where every episode meets both marks are left
    out."""
    groups: dict = {}
    for s in summaries:
        groups.setdefault((s.get("method", ""), config_key(s)), []).append(s)
    order = {m: i for i, m in enumerate(METHODS)}
    out = {}
    for (m, key), rows in sorted(groups.items(), key=lambda item: (
            order.get(item[0][0], len(order)), item[0][0], _config_order(item[0][1]))):
        kept = [s for s in rows if s.get("status") == "ok"]
        ess = [1e3 * s["steady_state_error_m"] if s.get("steady_state_error_m") is not None
               else math.inf for s in kept]
        t5 = [s["settling_time_5mm_s"] if s.get("settling_time_5mm_s") is not None
              else math.inf for s in kept]
        lost = len(rows) - len(kept)
        outside = sum(e > 2.0 for e in ess)
        later = sum(t > 2.0 for t in t5)
        if lost or outside or later:
            out[(m, key)] = {"episodes": len(rows), "lost": lost, "outside_2mm": outside,
                             "later_2s": later,
                             "worst_ess_mm": max(ess) if ess else math.nan,
                             "latest_t5_s": max(t5) if t5 else math.nan}
    return out


def misses_section(summaries) -> list[str]:
    """The ``table.md`` section of `misses_summary`: where the per-method rows' misses are."""
    rows = misses_summary(summaries)
    lines = ["", "## Episodes outside the marks, per configuration", "",
             ("Per method and configuration with an episode lost, or kept and ending outside "
              "2 mm (e_ss), or kept and not inside 5 mm within 2 s; the largest e_ss and the "
              "latest time into 5 mm are over the kept episodes (inf: one never got inside "
              "5 mm). The configurations not listed meet both marks in every episode."), ""]
    if not rows:
        return lines + ["None."]
    lines += ["| Method | Object | Mass (kg) | Friction | Episodes | Lost | e_ss > 2 mm | "
              "Into 5 mm later than 2 s | Largest e_ss (mm) | Latest into 5 mm (s) |",
              "|" + "---|" * 10]
    for (m, key), r in rows.items():
        lines.append("| " + " | ".join(
            [m.upper(), *_row_label(key), str(r["episodes"]), str(r["lost"]),
             str(r["outside_2mm"]), str(r["later_2s"]), f"{r['worst_ess_mm']:.2f}",
             f"{r['latest_t5_s']:.2f}"]) + " |")
    return lines


def final_friction(summary: dict, episodes_dir) -> float | None:
    """The friction `summary`'s method planned with at the end of its episode (the last
    logged ``parameters`` row, `FRICTION_COLUMNS`); None for another method or without a
    log."""
    columns = FRICTION_COLUMNS.get(summary.get("method"))
    path = Path(episodes_dir) / f"{summary.get('episode_id')}.npz"
    if columns is None or not path.exists():
        return None
    with np.load(path, allow_pickle=False) as log:
        psi = np.asarray(log["parameters"], dtype=float) if "parameters" in log.files else None
    if psi is None or psi.ndim != 2 or psi.shape[0] == 0 or psi.shape[1] <= max(columns):
        return None
    return float(np.mean(psi[-1, columns]))


def friction_summary(summaries, episodes_dir) -> dict:
    """Per adaptive method (`FRICTION_COLUMNS`) and shape (spheres left out: friction does
    not enter their model), over the episodes that ran to the end: how many, how many
    planned at the end with a friction within `IDENTIFICATION_TOLERANCE` of the object's
    (`final_friction`), the median and largest |planned / mu - 1|, and the same count for
    the friction identifier's own estimate (``identifier_mu_estimate``; summaries written
    before it was logged have none)."""
    out = {}
    for m in [m for m in METHODS if m in FRICTION_COLUMNS]:
        for shape in [s for s in SHAPES if s != "sphere"]:
            rows = [s for s in summaries if s.get("method") == m and s.get("object") == shape
                    and s.get("status") == "ok" and s.get("friction")]
            finals = [(final_friction(s, episodes_dir), s["friction"]) for s in rows]
            errors = [f / mu - 1.0 for f, mu in finals if f is not None]
            estimates = [s["identifier_mu_estimate"] / s["friction"] - 1.0 for s in rows
                         if s.get("identifier_mu_estimate") is not None]
            if not errors:
                continue
            abs_errors = np.abs(errors)
            out[(m, shape)] = {
                "episodes": len(errors),
                "planned_within": int(np.sum(abs_errors <= IDENTIFICATION_TOLERANCE)),
                "planned_median_abs_error": float(np.median(abs_errors)),
                "planned_max_abs_error": float(np.max(abs_errors)),
                "estimates": len(estimates),
                "estimate_within": int(np.sum(np.abs(estimates) <= IDENTIFICATION_TOLERANCE)),
            }
    return out


def friction_section(summaries, episodes_dir) -> list[str]:
    """The ``table.md`` section of `friction_summary` (none without an adaptive method)."""
    rows = friction_summary(summaries, episodes_dir)
    if not rows:
        return []
    tol = f"{IDENTIFICATION_TOLERANCE:.0%}"
    lines = ["", "## Friction at the end", "",
             (f"The friction the model plans with at the end of each episode that ran to the "
              f"end (RMPC: its physics model's mu; LMPC: the mean of psi's mu_x and mu_y) and "
              f"the friction identifier's estimate, against the object's friction mu; within: "
              f"|value / mu - 1| <= {tol}."), "",
             f"| Method | Object | Episodes | Planned within {tol} | Median abs error of the "
             f"planned | Largest | Estimate within {tol} |",
             "|" + "---|" * 7]
    for (m, shape), r in rows.items():
        estimate = f"{r['estimate_within']} of {r['estimates']}" if r["estimates"] else NA
        lines.append(f"| {m.upper()} | {shape} | {r['episodes']} | {r['planned_within']} | "
                     f"{r['planned_median_abs_error']:.1%} | {r['planned_max_abs_error']:.1%} "
                     f"| {estimate} |")
    return lines


# ------------------------------------------------------------------------------ figures
def _finished(summaries):
    return [s for s in summaries if s.get("status") != "error" and s.get("npz")]


def figure_config(summaries, shape: str):
    """(mass, friction) shown for `shape`: the paper's 1 kg, 0.2 if present, else the
    configuration with the most finished episodes; None if the shape never ran."""
    counts = {}
    for s in _finished(summaries):
        if s["object"] == shape:
            key = config_key(s)[1:]
            counts[key] = counts.get(key, 0) + 1
    if not counts:
        return None
    for key in counts:
        if all(abs(a - b) < 1e-9 for a, b in zip(key, FIGURE_CONFIG)):
            return key
    return max(sorted(counts), key=lambda k: counts[k])


def _episodes_of(summaries, shape, config, method):
    return [s for s in _finished(summaries) if s["object"] == shape
            and s["method"] == method and config_key(s)[1:] == config]


def _load_log(out_dir: Path, summary: dict):
    from dart_drake.episode import EpisodeLog
    try:
        return EpisodeLog.load(out_dir / "episodes" / summary["npz"])
    except (OSError, ValueError, KeyError):
        return None


def _common_grid(logs) -> np.ndarray:
    """Sample times shared by `logs`: from 0 to the longest episode's end, at the coarsest
    log's sample period (a sweep may mix full and thinned logs)."""
    period = max(float(np.median(np.diff(log.t))) if len(log.t) > 1 else 0.0
                 for log in logs) or 1.0
    end = max(float(log.t[-1]) for log in logs)
    return np.arange(0.0, end + 0.5 * period, period)


def _on_grid(t_grid: np.ndarray, logs, signal) -> np.ndarray:
    """signal(log) of each log interpolated onto `t_grid` (rows), NaN past each log's end
    (dropped episodes end early)."""
    out = np.full((len(logs), len(t_grid)), np.nan)
    for i, log in enumerate(logs):
        t = np.asarray(log.t, float)
        inside = t_grid <= t[-1] + 1e-9
        out[i, inside] = np.interp(t_grid[inside], t, np.asarray(signal(log), float))
    return out


def _mean_std_band(ax, t, rows, color, label):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns past a drop
        mean, std = np.nanmean(rows, axis=0), np.nanstd(rows, axis=0)
    ax.plot(t, mean, color=color, lw=1.3, label=label)
    ax.fill_between(t, mean - std, mean + std, color=color, alpha=0.25, lw=0)


def _na(ax, text=NA):
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center",
            color="0.4", fontsize=11)


def _config_title(shape, config) -> str:
    if config is None:
        return f"{shape}: n/a"
    return f"{shape}, {config[0]:g} kg, mu {config[1]:g}"


def plot_fig3(out_dir, summaries) -> Path:
    """Mean +- std position error and tilt command magnitude vs time (cube, cylinder)."""
    out_dir = Path(out_dir)
    fig, axes = plt.subplots(2, len(FIG3_SHAPES), figsize=(11, 6.5), sharex="col",
                             squeeze=False)
    for col, shape in enumerate(FIG3_SHAPES):
        config = figure_config(summaries, shape)
        err_ax, tilt_ax = axes[0, col], axes[1, col]
        err_ax.set_title(_config_title(shape, config))
        drawn = False
        for method in report_methods(summaries):
            logs = [log for s in (_episodes_of(summaries, shape, config, method)
                                  if config else [])
                    if (log := _load_log(out_dir, s)) is not None and len(log.t)]
            if not logs:
                continue
            drawn = True
            t = _common_grid(logs)
            err = _on_grid(t, logs, lambda log: 1e3 * np.linalg.norm(
                log.p_TO - log.goal[None, :], axis=1))
            tilt = _on_grid(t, logs, lambda log: np.linalg.norm(log.u, axis=1))
            label = f"{method.upper()} (n={len(logs)})"
            _mean_std_band(err_ax, t, err, METHOD_COLORS[method], label)
            _mean_std_band(tilt_ax, t, tilt, METHOD_COLORS[method], label)
        if not drawn:
            _na(err_ax)
            _na(tilt_ax)
        else:
            err_ax.legend(fontsize=8)
        err_ax.set_ylabel("|p_ref - p| [mm]")
        tilt_ax.set_ylabel("|u| (tilt command) [rad]")
        tilt_ax.set_xlabel("time [s]")
    fig.suptitle("Position error and tilt command, mean ± std over goals")
    fig.tight_layout()
    path = out_dir / "figures" / "fig3_error_tilt.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _short_goal(summaries, shape, config):
    """The goal index the most methods finished; among those, the one closest to the
    centre. Returns (index, goal) or None."""
    by_index = {}
    for method in report_methods(summaries):
        for s in _episodes_of(summaries, shape, config, method):
            by_index.setdefault(s["goal_index"], (s["goal"], set()))[1].add(method)
    if not by_index:
        return None
    best = min(by_index.items(),
               key=lambda kv: (-len(kv[1][1]), float(np.hypot(*kv[1][0])), kv[0]))
    return best[0], best[1][0]


def _tray_half_extents(out_dir) -> tuple[float, float]:
    """The tray of the sweep's scenario (``scenario.yaml``), else the default tray."""
    path = Path(out_dir) / "scenario.yaml"
    if path.is_file():
        try:
            return LoadScenario(data=path.read_text()).tray.half_extents()
        except ConfigError:  # A manifest with keys that no longer exist.
            pass
    return TrayConfig().half_extents()


def plot_fig4(out_dir, summaries) -> Path:
    """The object's path on the tray per shape and method at a short goal."""
    out_dir = Path(out_dir)
    fig, axes = plt.subplots(1, len(SHAPES), figsize=(13, 4.2), squeeze=False)
    hx, hy = _tray_half_extents(out_dir)
    for ax, shape in zip(axes[0], SHAPES):
        ax.add_patch(Rectangle((-hx, -hy), 2 * hx, 2 * hy, fill=False, color="0.3"))
        ax.set_aspect("equal")
        ax.set_xlim(-hx - 0.02, hx + 0.02)
        ax.set_ylim(-hy - 0.02, hy + 0.02)
        ax.set_xlabel("x_T [m]")
        ax.set_ylabel("y_T [m]")
        config = figure_config(summaries, shape)
        choice = _short_goal(summaries, shape, config) if config else None
        ax.set_title(_config_title(shape, config))
        if choice is None:
            _na(ax)
            continue
        index, goal = choice
        for method in report_methods(summaries):
            match = [s for s in _episodes_of(summaries, shape, config, method)
                     if s["goal_index"] == index]
            log = _load_log(out_dir, match[0]) if match else None
            if log is None or not len(log.t):
                ax.plot([], [], color=METHOD_COLORS[method], label=f"{method.upper()}: n/a")
                continue
            ax.plot(log.p_TO[:, 0], log.p_TO[:, 1], color=METHOD_COLORS[method], lw=1.3,
                    label=f"{method.upper()} ({match[0]['status']})")
        ax.plot(0.0, 0.0, "o", color="0.2", ms=4)
        ax.plot(goal[0], goal[1], "*", ms=13, color="C3", label=f"goal {index}")
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("Object paths on the tray (start: centre)")
    fig.tight_layout()
    path = out_dir / "figures" / "fig4_paths.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_overviews(out_dir, summaries) -> list[Path]:
    """One grouped bar plot per metric over every configuration, with the paper's values."""
    out_dir = Path(out_dir)
    cells = aggregate(summaries)
    keys = configurations(summaries)
    x = np.arange(len(keys))
    methods = report_methods(summaries)
    width = 0.8 / len(methods)
    labels = [f"{k[0]}\n{k[1]:g} kg\nmu {k[2]:g}" for k in keys]
    paths = []
    panels = [(name, title, attr) for name, title, _, attr in METRICS]
    panels.append(("success_rate", "Success rate (final error <= 1 cm)", None))
    for name, title, attr in panels:
        fig, ax = plt.subplots(figsize=(max(6.0, 0.75 * len(keys) + 2), 4.2))
        any_ours = False
        for i, method in enumerate(methods):
            offset = (i - (len(methods) - 1) / 2) * width
            means, stds = np.full(len(keys), np.nan), np.zeros(len(keys))
            for j, key in enumerate(keys):
                cell = cells[key].get(method)
                if cell is None:
                    continue
                if name == "success_rate":
                    means[j] = cell.success_rate
                elif name in cell.metrics:
                    means[j], stds[j] = cell.metrics[name][:2]
            if np.any(np.isfinite(means)):
                any_ours = True
                ax.bar(x + offset, np.nan_to_num(means), width, yerr=stds,
                       color=METHOD_COLORS[method], label=method.upper(), capsize=2)
            if attr is not None:
                paper = [getattr(c, attr) if (c := paper_cell(*key, method)) else np.nan
                         for key in keys]
                ax.plot(x + offset, paper, "D", ms=5, mfc=METHOD_COLORS[method], mec="k",
                        ls="none", zorder=3, label=f"{method.upper()} (paper)")
        if not any_ours:
            _na(ax, f"{NA}: no episode has this metric")
        ax.set_xticks(x, labels, fontsize=7)
        ax.set_title(title)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        paths.append(out_dir / "figures" / f"overview_{name}.png")
        fig.savefig(paths[-1], dpi=120)
        plt.close(fig)
    return paths


def check_report(out_dir) -> list[str]:
    """Which committed tables of `out_dir` differ from what its episode files give now.

    Returns one line per file that is missing or differs (empty when all match); writes
    nothing. The sweep directories under ``docs/`` are checked by the tests with this.

    Raises:
        ConfigError: `out_dir` has no episode files.
    """
    out_dir = Path(out_dir)
    summaries = _sweep_summaries(out_dir)
    problems = []
    for name, text in zip(("table.md", "table.csv"),
                          render_table(summaries, load_runs(out_dir), out_dir / "episodes"),
                          strict=True):
        path = out_dir / name
        if not path.is_file():
            problems.append(f"{path}: missing (run `dart-drake report {out_dir}`)")
        elif (committed := _read_exact(path)) != text:
            old, new = committed.splitlines(), text.splitlines()
            first = next((i for i, (a, b) in enumerate(zip(old, new)) if a != b),
                         min(len(old), len(new)))
            problems.append(f"{path}: line {first + 1} differs from what the episode files "
                            f"give (run `dart-drake report {out_dir}`)")
    return problems


def _sweep_summaries(out_dir: Path) -> list[dict]:
    summaries = load_summaries(out_dir)
    if not summaries:
        raise ConfigError(f"no episode results in {str(out_dir / 'episodes')!r}")
    return summaries


def _read_exact(path: Path) -> str:
    with open(path, newline="") as f:
        return f.read()


def build_report(out_dir) -> list[Path]:
    """Rebuilds table.md, table.csv and figures/ from ``out_dir/episodes``.

    Raises:
        ConfigError: `out_dir` has no episode files.
    """
    out_dir = Path(out_dir)
    summaries = _sweep_summaries(out_dir)
    (out_dir / "figures").mkdir(parents=True, exist_ok=True)
    files = write_table(out_dir, summaries)
    files.append(plot_fig3(out_dir, summaries))
    files.append(plot_fig4(out_dir, summaries))
    files += plot_overviews(out_dir, summaries)
    return files
