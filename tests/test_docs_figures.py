"""The figures committed under docs/ are what the project's commands print from the committed
data: each sweep's table is what `dart-drake report` gives from its episode files, and the
figures docs/mpc.md quotes are the ones in the files it names."""

import dataclasses as dc
import json
import re
from pathlib import Path

import pytest

from dart_drake.cli import main
from dart_drake.evaluation.report import check_report
from dart_drake.scenario import DumpScenario, LoadScenario

ROOT = Path(__file__).resolve().parent.parent
SWEEPS = sorted(p.parent for p in (ROOT / "docs").rglob("table.md")
                if (p.parent / "episodes").is_dir())


#: The servo limits' development and held-out sweeps (docs/mpc.md, "The servo's rate limit").
SERVO_SWEEPS = [f"docs/mpc/servo_{name}" for name in (
    "dev_precision_limits", "dev_precision_limits_rest", "dev_precision_s5",
    "dev_precision_s5_rest", "dev_adaptive_s5", "dev_adaptive_s5_rest", "precision_5775",
    "precision_5775_before", "adaptive_5775", "adaptive_5775_before")]


PULSE_SWEEPS = [f"docs/mpc/pulse_{name}" for name in (
    "precision_base", "precision_motion", "precision_s6", "precision_motion_s6",
    "precision_motion_s7", "adaptive_base", "adaptive_motion", "adaptive_s6",
    "adaptive_motion_s6", "precision_motion_sized", "adaptive_motion_sized",
    "precision_motion_sized_2523abf")]

HEADING_SWEEPS = [f"docs/mpc/heading_{name}" for name in (
    "cylinders_base", "cylinders_on", "precision_on", "adaptive_on")]

#: The pulse gate's options on the heading's development sets (docs/mpc.md, "A pulse that
#: lost"): each against the sweep of the same goals without them, and the episodes that differ.
GATE_SWEEPS = {
    "docs/mpc/gate_lost_cylinders": ("docs/mpc/heading_cylinders_on", set()),
    "docs/mpc/gate_lost_precision": ("docs/mpc/heading_precision_on", set()),
    "docs/mpc/gate_both_cylinders": ("docs/mpc/heading_cylinders_on",
                                     {"pmpc-cylinder-m2-mu0.1-g03"}),
    "docs/mpc/gate_both_precision": ("docs/mpc/heading_precision_on",
                                     {"pmpc-cylinder-m2-mu0.25-g00"}),
}

#: Development sweeps of the floor's release and the gate (docs/rmpc.md, "A floor the
#: sliding contradicts"): each against its base, and the episodes that differ.
FLOOR_SWEEPS = {
    "docs/rmpc/floor_release_8176": ("docs/rmpc/floor_base_8176", set()),
    "docs/rmpc/floor_all_8176": ("docs/rmpc/floor_base_8176",
                                 {"rmpc-cube-m1-mu0.2-g07", "rmpc-cylinder-m1-mu0.1-g05",
                                  "rmpc-cylinder-m1-mu0.2-g04", "rmpc-cylinder-m2-mu0.2-g05"}),
    "docs/rmpc/floor_lmpc_all_8176": ("docs/rmpc/floor_lmpc_base_8176",
                                      {"lmpc-cylinder-m1-mu0.2-g08"}),
}

#: A continued pulse's record and length (docs/mpc.md, "A continued pulse"): each against the
#: sweep of the same goals before the change, and the episodes that differ.
CONTINUED_SWEEPS = {
    "docs/mpc/continued_on_4560": ("docs/mpc/continued_off_4560", {
        "lmpc-cube-m1-mu0.25-g02", "lmpc-cube-m2-mu0.2-g02", "pmpc-cylinder-m1-mu0.2-g00",
        "pmpc-cylinder-m1-mu0.25-g00", "rmpc-cylinder-m1-mu0.25-g00",
        "rmpc-cylinder-m2-mu0.1-g00"}),
    "docs/mpc/continued_u8_4560": ("docs/mpc/continued_on_4560", {
        "lmpc-cube-m1-mu0.25-g00", "lmpc-cube-m1-mu0.25-g02", "lmpc-cylinder-m1-mu0.2-g00",
        "pmpc-cylinder-m1-mu0.2-g00", "rmpc-cube-m1-mu0.25-g01"}),
    "docs/mpc/continued_u8_1241": ("docs/mpc/continued_u4_1241", {
        "lmpc-cube-m1-mu0.25-g01", "lmpc-cylinder-m1-mu0.2-g02", "rmpc-cube-m1-mu0.1-g02",
        "rmpc-cube-m1-mu0.25-g01"}),
}


#: Contact dissipation (docs/simulation.md, "Contact dissipation"): each sweep without it
#: against the same goals with Drake's default.
DISSIPATION_SWEEPS = {
    "docs/simulation/dissipation_d0_4560": "docs/mpc/continued_u8_4560",
    "docs/simulation/dissipation_d0_1241": "docs/mpc/continued_u8_1241",
    "docs/simulation/dissipation_sphere_d0_4560": "docs/simulation/dissipation_sphere_4560",
}

#: The same pairing for the goals at the tray's short-side edges (docs/mpc.md).
EDGE_SWEEPS = {"docs/mpc/edge_goals_9158": "docs/mpc/edge_goals_9158_d50"}


def test_docs_hold_the_committed_sweeps():
    names = {p.relative_to(ROOT).as_posix() for p in SWEEPS}
    assert {"docs/results/sweep", "docs/mpc/precision", "docs/mpc/precision_6060",
            "docs/mpc/precision_8383", "docs/mpc/precision_hold0", "docs/mpc/precision_it3",
            "docs/mpc/precision_tanh", "docs/mpc/adaptive", "docs/mpc/adaptive_before",
            "docs/mpc/precision_qru02", "docs/rmpc/before", "docs/rmpc/friction",
            "docs/rmpc/heldout_7331", "docs/rmpc/given", "docs/lmpc/dev_clone",
            "docs/lmpc/dev_ppo", "docs/lmpc/heldout_7331",
            "docs/lmpc/heldout_9091", "docs/results/table2",
            "docs/results/table2_lagged", "docs/mpc/precision_lagged",
            "docs/mpc/precision_lagged_rest", "docs/rmpc/given_6161",
            "docs/mpc/adaptive_lagged", "docs/mpc/adaptive_lagged_rest",
            "docs/rmpc/tray_fixed_9411", "docs/rmpc/tray_accel_9411",
            "docs/rmpc/rest_before_9411", "docs/rmpc/rest_caution_9411",
            "docs/results/table2_rest", "docs/results/table2_heading",
            "docs/results/table2_7465", "docs/lmpc/heldout_1686", *SERVO_SWEEPS,
            *PULSE_SWEEPS, *HEADING_SWEEPS, *GATE_SWEEPS, *FLOOR_SWEEPS,
            *CONTINUED_SWEEPS, "docs/mpc/continued_off_4560",
            "docs/mpc/continued_u4_1241", *DISSIPATION_SWEEPS,
            "docs/simulation/dissipation_sphere_4560", *EDGE_SWEEPS,
            "docs/mpc/edge_goals_9158_d50", "docs/lmpc/heldout_2448"} <= names


_SUMMARY_FIELDS = ("steady_state_error_m", "final_error_m", "settling_time_5mm_s",
                   "settling_time_2pct_s", "control_effort", "steady_command_rate_rms")


@pytest.mark.parametrize("sweep", sorted(GATE_SWEEPS) + sorted(FLOOR_SWEEPS)
                         + sorted(CONTINUED_SWEEPS))
def test_the_options_change_only_the_episodes_docs_name(sweep):
    """The same goals with and without the options: the summaries are equal, field for
    field, except in the episodes docs/mpc.md (the gate, a continued pulse) and docs/rmpc.md
    (the floor's release) name, which differ."""
    base, changed = {**GATE_SWEEPS, **FLOOR_SWEEPS, **CONTINUED_SWEEPS}[sweep]
    ours = {p.stem: json.loads(p.read_text()) for p in (ROOT / sweep / "episodes").glob("*.json")}
    theirs = {p.stem: json.loads(p.read_text())
              for p in (ROOT / base / "episodes").glob("*.json")}
    assert ours.keys() == theirs.keys() and len(ours) in (24, 40, 108, 120)
    differ = {k for k in ours
              if any(ours[k][f] != theirs[k][f] for f in _SUMMARY_FIELDS)}
    assert differ == changed


def _dissipation_free(scenario_yaml: Path) -> tuple:
    """A sweep's base scenario with the two dissipation fields unset, and their values."""
    s = LoadScenario(scenario_yaml)
    values = [s.object.hunt_crossley_dissipation, s.tray.hunt_crossley_dissipation]
    return DumpScenario(dc.replace(
        s, object=dc.replace(s.object, hunt_crossley_dissipation=None),
        tray=dc.replace(s.tray, hunt_crossley_dissipation=None))), values


@pytest.mark.parametrize("sweep", sorted(DISSIPATION_SWEEPS) + sorted(EDGE_SWEEPS))
def test_the_dissipation_pairs_differ_in_the_dissipation_alone(sweep):
    """Each pair of docs/simulation.md (and docs/mpc.md's edge goals) runs the same goals on
    the same scenario but for the contact's dissipation (unset, Drake's 50 s/m, against 0 on
    both materials)."""
    base = {**DISSIPATION_SWEEPS, **EDGE_SWEEPS}[sweep]
    ours, ours_values = _dissipation_free(ROOT / sweep / "base_scenario.yaml")
    theirs, theirs_values = _dissipation_free(ROOT / base / "base_scenario.yaml")
    assert ours == theirs
    assert ours_values == [0.0, 0.0] and theirs_values == [None, None]
    stems = {p.stem for p in (ROOT / sweep / "episodes").glob("*.json")}
    assert stems == {p.stem for p in (ROOT / base / "episodes").glob("*.json")}
    assert len(stems) in (54, 72, 108)


@pytest.mark.parametrize("sweep", SWEEPS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_committed_sweep_table_is_what_its_episode_files_give(sweep):
    assert check_report(sweep) == []


def test_report_check_fails_on_an_edited_table(tmp_path, capsys):
    sweep = ROOT / "docs" / "mpc" / "precision"
    copy = tmp_path / "sweep"
    (copy / "episodes").mkdir(parents=True)
    for f in (sweep / "episodes").glob("*.json"):
        (copy / "episodes" / f.name).write_text(f.read_text())
    for name in ("table.md", "table.csv", "runs.jsonl"):
        (copy / name).write_bytes((sweep / name).read_bytes())
    assert main(["report", str(copy), "--check"]) == 0
    md = (copy / "table.md").read_text()
    (copy / "table.md").write_text(md.replace("| PMPC | 24 | 24 |", "| PMPC | 24 | 23 |"))
    assert main(["report", str(copy), "--check"]) == 1
    err = capsys.readouterr().err
    assert "table.md: line" in err and "table.csv" not in err
    assert not (copy / "figures").exists()  # --check writes nothing


def _method_rows(table_md: Path) -> list[str]:
    text = table_md.read_text()
    section = text[text.index("## Per method, all configurations"):].split("\n## ")[0]
    return [line for line in section.splitlines()
            if line.startswith(("| PMPC", "| RMPC", "| LMPC"))]


#: `run:key` = value quotes a figure of these files; other runs name
#: docs/mpc/bench_mpc_dual_arm_<run>.json.
BENCH_FILES = {"train": "docs/lmpc/bench_train.json",
               "train2": "docs/lmpc/bench_train_run2.json",
               "train3": "docs/lmpc/bench_train_run3.json",
               **{f"train_{run}": f"docs/lmpc/bench_train_speed_{run}.json"
                  for run in ("after1", "before1", "after2", "before2")},
               "train_avx2_a": "docs/lmpc/bench_train_avx2_a.json",
               "train_avx2_b": "docs/lmpc/bench_train_avx2_b.json",
               "sweep_local": "docs/results/bench_sweep_local.json",
               "sweep_ray": "docs/results/bench_sweep_ray.json",
               "contact": "docs/simulation/bench_contact.json",
               "identifier": "docs/simulation/bench_identifier.json",
               "identifier_4560": "docs/simulation/bench_identifier_breakaway_4560.json",
               "identifier_4560_d0":
                   "docs/simulation/bench_identifier_breakaway_4560_d0.json",
               "identifier_cube": "docs/simulation/bench_identifier_cube_m2_mu005.json",
               "identifier_cube_gimbal":
                   "docs/simulation/bench_identifier_cube_m2_mu005_gimbal.json",
               "identifier_1ms": "docs/simulation/bench_identifier_1ms.json",
               "identifier_cube_1ms": "docs/simulation/bench_identifier_cube_m2_mu005_1ms.json"}


def _quoted_bench_figures(doc: str) -> list[tuple[str, str, str]]:
    """(run, key, value) of each `key` = value (run "") and `run:key` = value quoted: the
    latter is a figure of `BENCH_FILES`[run] or docs/mpc/bench_mpc_dual_arm_<run>.json."""
    return re.findall(r"`(?:(\w+):)?(\w+)` =\s+([-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?)", doc)


@pytest.mark.parametrize("doc, sweeps, min_quoted", [
    ("docs/mpc.md", ["docs/mpc/precision", "docs/mpc/precision_6060",
                     "docs/mpc/precision_8383", "docs/mpc/precision_hold0",
                     "docs/mpc/precision_tanh", "docs/mpc/precision_qru02",
                     "docs/mpc/precision_it3", "docs/mpc/adaptive",
                     "docs/mpc/adaptive_before", "docs/mpc/precision_numba",
                     "docs/mpc/adaptive_numba", "docs/mpc/precision_lagged",
                     "docs/mpc/precision_lagged_rest", "docs/mpc/adaptive_lagged",
                     "docs/mpc/adaptive_lagged_rest"] + SERVO_SWEEPS + PULSE_SWEEPS
     + HEADING_SWEEPS + sorted(GATE_SWEEPS) + sorted(CONTINUED_SWEEPS)
     + ["docs/mpc/continued_off_4560", "docs/mpc/continued_u4_1241",
        "docs/mpc/edge_goals_9158", "docs/mpc/edge_goals_9158_d50"], 8),
    ("README.md", ["docs/results/table2_7465", "docs/lmpc/heldout_2448",
                   "docs/rmpc/given_6161"], 8),
    ("docs/results/README.md", ["docs/results/sweep", "docs/results/table2",
                                "docs/results/table2_lagged", "docs/results/table2_rest",
                                "docs/results/table2_heading", "docs/results/table2_7465"], 4),
    ("docs/lmpc.md", ["docs/lmpc/dev_clone", "docs/lmpc/dev_ppo", "docs/lmpc/heldout_7331",
                      "docs/lmpc/heldout_9091", "docs/lmpc/heldout_6978",
                      "docs/results/table2", "docs/results/table2_lagged",
                      "docs/results/table2_rest", "docs/lmpc/heldout_1686",
                      "docs/results/table2_heading", "docs/results/table2_7465",
                      "docs/lmpc/heldout_2448"], 3),
    ("docs/lmpc/card_development.md", ["docs/lmpc/dev_clone", "docs/lmpc/dev_ppo"], 0),
    ("assets/policies/MODEL_CARD.md", ["docs/results/table2_7465"], 0),
    ("docs/simulation.md", ["docs/mpc/continued_u8_4560", "docs/mpc/continued_u8_1241",
                            *DISSIPATION_SWEEPS, "docs/simulation/dissipation_sphere_4560"],
     20),
    ("docs/rmpc.md", ["docs/rmpc/before", "docs/rmpc/friction", "docs/rmpc/heldout_7331",
                      "docs/rmpc/given", "docs/rmpc/given_6161", "docs/rmpc/tray_fixed_9411",
                      "docs/rmpc/tray_accel_9411", "docs/rmpc/rest_before_9411",
                      "docs/rmpc/rest_caution_9411", "docs/rmpc/floor_base_8176",
                      "docs/rmpc/floor_release_8176", "docs/rmpc/floor_all_8176",
                      "docs/rmpc/floor_lmpc_base_8176", "docs/rmpc/floor_lmpc_all_8176"], 0),
])
def test_docs_quote_the_committed_sweeps_and_benchmark(doc, sweeps, min_quoted):
    """Each per-method row of the named sweeps appears verbatim, and each `key` = value
    figure is the committed `bench mpc` JSON's (`run:key`: that run's), to the digits
    quoted."""
    doc = (ROOT / doc).read_text()
    for sweep in sweeps:
        rows = _method_rows(ROOT / sweep / "table.md")
        assert rows and all(row in doc for row in rows), sweep
    quoted = _quoted_bench_figures(doc)
    assert len(quoted) >= min_quoted
    for run, key, text in quoted:
        name = (BENCH_FILES.get(run) or f"docs/mpc/bench_mpc_dual_arm_{run}.json" if run
                else "docs/mpc/bench_mpc_dual_arm.json")
        value = json.loads((ROOT / name).read_text())[key]
        mantissa = text.lstrip("-+").split("e")[0].replace(".", "").lstrip("0")
        assert float(f"{value:.{max(len(mantissa), 1)}g}") == pytest.approx(float(text)), key


def _friction_rows(table_md: Path) -> list[str]:
    text = table_md.read_text()
    if "## Friction at the end" not in text:
        return []
    section = text[text.index("## Friction at the end"):].split("\n## ")[0]
    return [line for line in section.splitlines() if line.startswith(("| RMPC", "| LMPC"))]


@pytest.mark.parametrize(("doc", "sweeps"), [
    ("docs/rmpc.md", ["docs/rmpc/rest_before_9411", "docs/rmpc/rest_caution_9411"]),
    ("docs/results/README.md", ["docs/results/table2_rest", "docs/results/table2_heading",
                                "docs/results/table2_7465"]),
    ("docs/lmpc.md", ["docs/lmpc/heldout_1686", "docs/lmpc/heldout_2448"]),
])
def test_docs_quote_the_friction_sections_of_the_sweeps(doc, sweeps):
    """The friction rows (`report.friction_section`) a doc quotes are the sweep's."""
    text = (ROOT / doc).read_text()
    for sweep in sweeps:
        rows = _friction_rows(ROOT / sweep / "table.md")
        assert rows and all(row in text for row in rows), sweep


def _section_rows(table_md: Path, heading: str) -> list[str]:
    text = table_md.read_text()
    section = text[text.index(f"## {heading}"):].split("\n## ")[0]
    return [line for line in section.splitlines()
            if line.startswith("| ") and not line.startswith("| Metric |")
            and not line.startswith("| Method |")]


@pytest.mark.parametrize("sweep", ["table2_rest", "table2_heading", "table2_7465"])
@pytest.mark.parametrize("heading", ["Ranking beside the paper's", "Time"])
def test_the_results_page_quotes_table_ii_ranking_and_time_as_the_report_prints_them(
        heading, sweep):
    """docs/results/README.md's Table II with the defaults up to 71a7e82: its ranking and time rows
    are the report's, as is the sentence on the sweep's wall time."""
    doc = (ROOT / "docs" / "results" / "README.md").read_text()
    table = ROOT / "docs" / "results" / sweep / "table.md"
    rows = _section_rows(table, heading)
    assert rows and all(row in doc for row in rows), heading
    if heading == "Time":
        line = next(line for line in table.read_text().splitlines()
                    if line.startswith("The sweep ran"))
        assert line in doc


def _misses_rows(table_md: Path) -> list[str]:
    text = table_md.read_text()
    section = text[text.index("## Episodes outside the marks"):].split("\n## ")[0]
    return [line for line in section.splitlines()
            if line.startswith(("| PMPC |", "| RMPC |", "| LMPC |"))]


@pytest.mark.parametrize(("doc", "sweep"), [
    ("docs/results/README.md", "docs/results/table2_rest"),
    ("docs/results/README.md", "docs/results/table2_heading"),
    ("docs/results/README.md", "docs/results/table2_7465"),
    ("docs/lmpc.md", "docs/lmpc/heldout_1686"),
    ("docs/lmpc.md", "docs/lmpc/heldout_2448"),
    ("docs/mpc.md", "docs/mpc/heading_cylinders_base"),
    ("docs/mpc.md", "docs/mpc/heading_cylinders_on"),
    ("docs/mpc.md", "docs/mpc/heading_precision_on"),
    ("docs/mpc.md", "docs/mpc/gate_lost_cylinders"),
    ("docs/mpc.md", "docs/mpc/gate_lost_precision"),
    ("docs/mpc.md", "docs/mpc/gate_both_precision"),
    ("docs/mpc.md", "docs/mpc/continued_u8_4560"),
    ("docs/mpc.md", "docs/mpc/continued_u8_1241"),
    ("docs/mpc.md", "docs/mpc/edge_goals_9158"),
    ("docs/mpc.md", "docs/mpc/edge_goals_9158_d50"),
    ("docs/simulation.md", "docs/simulation/dissipation_d0_4560"),
    ("docs/simulation.md", "docs/simulation/dissipation_d0_1241"),
])
def test_docs_quote_where_the_misses_are_as_the_report_prints_them(doc, sweep):
    """The "Episodes outside the marks" rows of PMPC, RMPC and LMPC a doc quotes are the
    sweep's (`report.misses_section`)."""
    rows = _misses_rows(ROOT / sweep / "table.md")
    text = (ROOT / doc).read_text()
    assert rows and all(row in text for row in rows), sweep
