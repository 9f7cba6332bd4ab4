"""The robustness suite (`dart-drake bench robustness`): each method under disturbances.

For each method (pmpc, rmpc; lmpc when the policy the scenario names exists, else "n/a")
and each condition, one closed-loop episode of the scenario (default: the 1 kg, mu 0.1 cube
to the 0.1 m goal) is run and its steady-state error and settling time are reported
(`dart_drake.metrics`, on the true object position):

* ``nominal``: nothing changed (the reference row);
* ``noise_1mm``: Gaussian noise of sigma 1 mm on the measured p_TO (x and y);
* ``delay_20ms``: the measured state arrives 20 ms late;
* ``push``: an impulse giving the object 0.2 m/s along the tray's y axis, mid-episode
  (`ObjectPush`); the metrics are taken from the push on, so the settling time is the
  recovery time, and ``peak_error_m`` is the largest error after the push;
* ``mass_x0.5``, ``mass_x1.5``, ``friction_x0.5``, ``friction_x1.5``: the MPC's nominal
  model has half or 1.5 times the true mass or friction;
* ``goal_sequence``: five goals, 12 s each (60 s); the steady-state error is the mean over
  the goals, the settling time the longest;
* ``long_run``: 120 s with the goal changing every 20-25 s; also reports whether every
  signal stayed bounded (finite, |u| <= u_max, the object on the tray) and, on dual_arm,
  the largest weld gap of the right grasp (`WeldGapSensor`). In the default conditions on
  dual_arm only (the gimbal's 120 s run is a test, ``tests/test_reliability.py``).

``quick`` shortens every episode (single goal 2 s, sequence 7.5 s, long run 10 s): a smoke
run of the whole pipeline, not a measurement.
"""

import dataclasses as dc
import math

import numpy as np

from dart_drake.episode import episode_summary, goal_segment_metrics, run_episode
from dart_drake.metrics import compute_metrics
from dart_drake.names import METHODS, PAPER_METHODS
from dart_drake.scenario import ConfigError, DumpScenario, LoadScenario, Scenario

CONDITIONS = ("nominal", "noise_1mm", "delay_20ms", "push", "mass_x0.5", "mass_x1.5",
              "friction_x0.5", "friction_x1.5", "goal_sequence", "long_run")
#: The five goals of ``goal_sequence`` (m, tray frame), visited in order.
GOAL_SEQUENCE = ((0.1, 0.0), (0.0, 0.08), (-0.1, 0.0), (0.0, -0.08), (0.07, 0.07))
#: ``long_run``: (fraction of the episode at which each goal starts, goal).
LONG_RUN_GOALS = ((0.0, (0.1, 0.0)), (25 / 120, (-0.08, 0.05)), (45 / 120, (0.05, -0.08)),
                  (70 / 120, (-0.1, -0.05)), (95 / 120, (0.0, 0.0)))
PUSH_SPEED = 0.2  # m/s given to the object by the push
NOISE_SIGMA = 0.001  # m
DELAY = 0.02  # s


@dc.dataclass
class RobustnessDurations:
    """Episode lengths (s) of the suite's conditions.

    Attributes:
        single: every single-goal condition (the push comes at half of it).
        sequence: ``goal_sequence`` (five equal stretches).
        long_run: ``long_run``.
    """

    single: float = 10.0
    sequence: float = 60.0
    long_run: float = 120.0

    @staticmethod
    def quick() -> "RobustnessDurations":
        return RobustnessDurations(single=2.0, sequence=7.5, long_run=10.0)


def default_conditions(station: str) -> tuple[str, ...]:
    """All conditions; ``long_run`` only on dual_arm (the gimbal's is a test)."""
    if station == "dual_arm":
        return CONDITIONS
    return tuple(c for c in CONDITIONS if c != "long_run")


def _copy(scenario: Scenario) -> Scenario:
    return LoadScenario(data=DumpScenario(scenario))


def condition_scenario(base: Scenario, condition: str,
                       durations: RobustnessDurations) -> Scenario:
    """`base` with `condition` applied (a deep copy; `base` is not changed)."""
    s = _copy(base)
    s.duration = durations.single
    dt = s.plant_config.time_step
    if condition == "nominal":
        pass
    elif condition == "noise_1mm":
        s.estimator.position_noise = NOISE_SIGMA
    elif condition == "delay_20ms":
        s.estimator.delay_steps = round(DELAY / dt)
    elif condition == "push":
        s.push.time = 0.5 * durations.single
        s.push.impulse = [0.0, PUSH_SPEED * s.object.mass, 0.0]
    elif condition.startswith(("mass_x", "friction_x")):
        name, scale = condition.split("_x")
        setattr(s.model, f"{name}_scale", float(scale))
    elif condition == "goal_sequence":
        s.duration = durations.sequence
        step = durations.sequence / len(GOAL_SEQUENCE)
        s.goal = list(GOAL_SEQUENCE[0])
        s.goals = [[i * step, *g] for i, g in enumerate(GOAL_SEQUENCE)]
    elif condition == "long_run":
        s.duration = durations.long_run
        s.goal = list(LONG_RUN_GOALS[0][1])
        s.goals = [[f * durations.long_run, *g] for f, g in LONG_RUN_GOALS]
    else:
        raise ConfigError(f"condition must be one of {CONDITIONS}, got {condition!r}")
    return s  # Validated where the episode is built (`MakeClosedLoop`).


def lmpc_available(scenario: Scenario | None = None) -> bool:
    """Whether LMPC can run with `scenario` (default: the default preset): the policy file
    its ``ppo_adapter.policy`` names exists."""
    from dart_drake.controllers import policy_file
    try:
        policy_file(scenario if scenario is not None else LoadScenario("default"))
    except ConfigError:
        return False
    return True


def _bounded(log, scenario: Scenario) -> bool:
    """Finite signals, |u| <= u_max, and the episode not ended early."""
    arrays = (log.object_state, log.u, log.tau, log.true_object_state)
    finite = all(np.all(np.isfinite(a)) for a in arrays)
    u_ok = bool(np.all(np.abs(log.u) <= scenario.mpc.u_max + 1e-9))
    return finite and u_ok and log.status == "ok"


def evaluate(scenario: Scenario, condition: str, log) -> dict:
    """The suite's figures for one episode of `condition`."""
    summary = episode_summary(log)
    row = {"status": log.status, "reason": log.reason,
           "mpc_fallbacks": summary.get("mpc_fallbacks", 0),
           "mpc_safe_holds": summary.get("mpc_safe_holds", 0),
           "mpc_solve_ms_median": summary.get("mpc_solve_ms_median"),
           "realtime_factor": summary.get("realtime_factor"),
           "sim_time_s": log.sim_time_s}
    for key in ("qp_failures", "weld_gap_max_m"):
        if key in summary:
            row[key] = summary[key]
    segments = goal_segment_metrics(log)
    if condition in ("goal_sequence", "long_run") and segments:
        row["steady_state_error_m"] = float(np.mean([g["steady_state_error_m"]
                                                     for g in segments]))
        row["settling_time_s"] = float(max(g["settling_time_s"] for g in segments))
        row["final_error_m"] = segments[-1]["final_error_m"]
        row["goals_reached"] = int(sum(g["final_error_m"] <= 0.01 for g in segments))
        row["goals"] = len(scenario.goals)  # Fewer segments if the episode ended early.
    elif condition == "push" and log.sim_time_s > scenario.push.time + 0.1:
        a = int(np.searchsorted(log.t, scenario.push.time))
        p = log.p_TO_true[a:]
        metrics = compute_metrics(log.t[a:], p, log.goal)
        row.update(steady_state_error_m=metrics.steady_state_error_m,
                   settling_time_s=metrics.settling_time_s,
                   final_error_m=metrics.final_error_m,
                   peak_error_m=float(np.max(np.linalg.norm(p - log.goal, axis=1))))
    else:
        for key in ("steady_state_error_m", "settling_time_s", "final_error_m"):
            row[key] = summary.get(key)
    if condition == "long_run":
        row["bounded"] = _bounded(log, scenario)
        row["max_abs_u_rad"] = float(np.max(np.abs(log.u))) if log.u.size else 0.0
    return row


def run_robustness(scenario: Scenario, methods=None, conditions=None,
                   durations: RobustnessDurations | None = None, policy=None,
                   progress=None) -> dict:
    """Runs the suite on ``scenario.station``.

    Args:
        scenario: the base scenario.
        methods: subset of METHODS (default the paper's three, `PAPER_METHODS`); lmpc
            is reported n/a when the policy file is missing (`lmpc_available`).
        conditions: subset of CONDITIONS (default `default_conditions(station)`).
        durations: episode lengths (default `RobustnessDurations()`).
        policy: LMPC policy file instead of the scenario's ``ppo_adapter.policy``.
        progress: optional callable(str) told about each episode as it starts.

    Returns:
        {"station", "durations", "rows": [{"condition", "method", ...figures}]}; an n/a
        row has status "n/a" and the reason.
    """
    methods = tuple(methods or PAPER_METHODS)
    conditions = tuple(conditions or default_conditions(scenario.station))
    for m in methods:
        if m not in METHODS:
            raise ConfigError(f"methods must be among {METHODS}, got {m!r}")
    for c in conditions:
        if c not in CONDITIONS:
            raise ConfigError(f"conditions must be among {CONDITIONS}, got {c!r}")
    durations = durations or RobustnessDurations()
    if policy is not None:
        scenario = dc.replace(scenario, ppo_adapter=dc.replace(scenario.ppo_adapter,
                                                               policy=str(policy)))
    for name in ("single", "sequence", "long_run"):
        value = getattr(durations, name)
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"durations.{name} must be > 0, got {value!r}")
    rows = []
    for condition in conditions:
        s = condition_scenario(scenario, condition, durations)
        for method in methods:
            row = {"condition": condition, "method": method}
            if method == "lmpc" and not lmpc_available(s):
                row.update(status="n/a", reason=f"no LMPC policy: ppo_adapter.policy "
                                                 f"{s.ppo_adapter.policy!r} names no file")
                rows.append(row)
                continue
            if progress:
                progress(f"{condition} / {method}: {s.duration:g} s on {s.station}")
            log = run_episode(s, method)
            row.update(evaluate(s, condition, log))
            rows.append(row)
    return {"station": scenario.station, "durations": dc.asdict(durations), "rows": rows}


def _fmt(value, scale=1.0, digits=2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "inf" if isinstance(value, float) and value == math.inf else "-"
    return f"{value * scale:.{digits}f}"


TABLE_COLUMNS = ("condition", "method", "status", "e_ss [mm]", "t_settle [s]",
                 "final [mm]", "fallbacks", "notes")


def format_table(result: dict) -> str:
    """The suite's rows as a fixed-width text table (one line per condition and method)."""
    lines = []
    for row in result["rows"]:
        notes = []
        if row.get("status") == "n/a":
            notes.append(row.get("reason", ""))
        elif row.get("status") != "ok":
            notes.append(row.get("reason", "")[:60])
        if "peak_error_m" in row:
            notes.append(f"peak {_fmt(row['peak_error_m'], 1e3, 1)} mm after the push")
        if "goals" in row:
            notes.append(f"{row['goals_reached']}/{row['goals']} goals within 1 cm")
        if "bounded" in row:
            notes.append("bounded" if row["bounded"] else "NOT bounded")
        if "weld_gap_max_m" in row:
            notes.append(f"weld gap <= {_fmt(row['weld_gap_max_m'], 1e3, 3)} mm")
        if row.get("mpc_safe_holds"):
            notes.append(f"{row['mpc_safe_holds']} safe holds")
        lines.append((row["condition"], row["method"], row.get("status", ""),
                      _fmt(row.get("steady_state_error_m"), 1e3),
                      _fmt(row.get("settling_time_s")),
                      _fmt(row.get("final_error_m"), 1e3),
                      str(row.get("mpc_fallbacks", "-")), "; ".join(notes)))
    widths = [max(len(h), *(len(r[i]) for r in lines)) if lines else len(h)
              for i, h in enumerate(TABLE_COLUMNS)]
    out = ["  ".join(h.ljust(w) for h, w in zip(TABLE_COLUMNS, widths)).rstrip(),
           "  ".join("-" * w for w in widths)]
    out += ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in lines]
    d = result.get("durations", {})
    out.append(f"station {result['station']}; episodes {d.get('single')} s (push at half), "
               f"goal sequence {d.get('sequence')} s, long run {d.get('long_run')} s; "
               "errors on the true position; push rows measured from the push")
    return "\n".join(out)
