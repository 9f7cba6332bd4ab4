"""The robustness suite: conditions applied to the scenario, and `bench robustness --quick`."""

import json

import numpy as np
import pytest
from replicas import check_each, run_replicas

from dart_drake.cli import main
from dart_drake.evaluation.robustness import (
    CONDITIONS,
    GOAL_SEQUENCE,
    TABLE_COLUMNS,
    RobustnessDurations,
    condition_scenario,
    default_conditions,
    evaluate,
    lmpc_available,
)
from dart_drake.scenario import ConfigError, DumpScenario, LoadScenario


def test_each_condition_changes_only_what_it_names():
    base = LoadScenario("default")
    base.station = "gimbal"
    text = DumpScenario(base)
    d = RobustnessDurations()
    s = {c: condition_scenario(base, c, d) for c in CONDITIONS}
    assert DumpScenario(base) == text  # The base is not touched.
    assert s["noise_1mm"].estimator.position_noise == 0.001
    assert s["delay_20ms"].estimator.delay_steps * s["delay_20ms"].plant_config.time_step \
        == pytest.approx(0.02)
    assert s["push"].push.time == 5.0 and s["push"].push.impulse == [0.0, 0.2, 0.0]
    assert (s["mass_x0.5"].model.mass_scale, s["friction_x1.5"].model.friction_scale) == (
        0.5, 1.5)
    seq = s["goal_sequence"]
    assert seq.duration == 60.0 and [g[1:] for g in seq.goals] == [list(g) for g in
                                                                   GOAL_SEQUENCE]
    assert np.allclose(np.diff([g[0] for g in seq.goals]), 12.0)
    long = s["long_run"]
    assert long.duration == 120.0
    assert all(20.0 <= dt <= 30.0 for dt in np.diff([g[0] for g in long.goals]))
    assert DumpScenario(s["nominal"]).replace("duration: 10.0", "duration: 20.0") == text
    assert "long_run" not in default_conditions("gimbal")
    assert "long_run" in default_conditions("dual_arm")
    with pytest.raises(ConfigError, match="'wind'"):
        condition_scenario(base, "wind", d)


def test_lmpc_is_na_when_the_scenarios_policy_is_not_there(tmp_path):
    """LMPC runs the policy the scenario names; without that file its rows are n/a, saying
    which field and value; a policy passed to the suite replaces the scenario's."""
    from dart_drake.evaluation.robustness import run_robustness
    base = LoadScenario("lmpc_v4", scenario_text=f"{{station: gimbal, ppo_adapter: "
                                                  f"{{policy: {tmp_path / 'gone.pt'}}}}}")
    assert lmpc_available(LoadScenario("lmpc_v4")) and not lmpc_available(base)
    result = run_robustness(base, methods=["lmpc"], conditions=["nominal"])
    (row,) = result["rows"]
    assert row["status"] == "n/a"
    assert f"ppo_adapter.policy '{tmp_path / 'gone.pt'}'" in row["reason"]
    result = run_robustness(base, methods=["lmpc"], conditions=["nominal"],
                            durations=RobustnessDurations(single=0.1),
                            policy=str(tmp_path / "also_gone.pt"))
    assert "also_gone.pt" in result["rows"][0]["reason"]


@pytest.mark.slow  # 25-50 s of the default run; CI runs it with the slow tests
def test_quick_bench_prints_the_table_and_writes_json(tmp_path, capsys):
    out = tmp_path / "robustness.json"
    rc = main(["bench", "robustness", "--quick", "--conditions", "push,goal_sequence",
               "--methods", "pmpc", "lmpc", "--duration", "1.0", "--sequence-duration", "2.5",
               "--json", str(out)])
    assert rc == 0
    printed = capsys.readouterr().out.strip().splitlines()
    assert printed[0].split() == [w for h in TABLE_COLUMNS for w in h.split()]
    rows = [line.split() for line in printed[2:6]]
    assert [(r[0], r[1]) for r in rows] == [("push", "pmpc"), ("push", "lmpc"),
                                            ("goal_sequence", "pmpc"),
                                            ("goal_sequence", "lmpc")]
    data = json.loads(out.read_text())
    assert data["quick"] is True and data["station"] == "gimbal"
    assert data["durations"] == {"single": 1.0, "sequence": 2.5, "long_run": 10.0}
    by_key = {(r["condition"], r["method"]): r for r in data["rows"]}
    push = by_key[("push", "pmpc")]
    assert push["status"] == "ok"
    for key in ("steady_state_error_m", "settling_time_s", "final_error_m", "peak_error_m",
                "mpc_fallbacks"):
        assert key in push, key
    sequence = by_key[("goal_sequence", "pmpc")]
    assert sequence["goals"] == 5 and "goals_reached" in sequence
    # The repository ships a policy: LMPC runs, keeps the cube through the push and is
    # back within 2 cm of the goal 0.5 s after it (measured: 2.9 mm; PMPC 9.7 mm).
    lmpc = by_key[("push", "lmpc")]
    assert lmpc_available()
    assert lmpc["status"] == "ok", lmpc
    assert lmpc["final_error_m"] <= 0.02, lmpc
    assert data["table"].splitlines()[:6] == printed[:6]


def test_the_quick_push_keeps_the_object_on_the_tray_on_every_replica():
    """The outcome the quick bench above asserts (PMPC keeps the object on the tray through
    the push: a push row with status ok), on each replica of its scenario."""
    base = LoadScenario("default")
    base.station = "gimbal"
    durations = RobustnessDurations(single=1.0, sequence=2.5, long_run=10.0)
    s = condition_scenario(base, "push", durations)
    runs = run_replicas(s, "pmpc")

    def kept(run):
        row = evaluate(run.scenario, "push", run.log)
        assert row["status"] == "ok", row
        # Recovering: half the push's deviation is gone 0.5 s after it (measured: a
        # 4.1 cm peak, 9.7 mm at the end).
        assert row["final_error_m"] <= 0.5 * row["peak_error_m"], row

    check_each(runs, kept)
