"""One episode: run it (`run_episode`), watch it (`EpisodeMonitor`), keep it (`EpisodeLog`)
and sum it up (`episode_summary`).

`run_episode` simulates a `MakeClosedLoop` diagram for ``scenario.duration`` seconds under
an `EpisodeMonitor` that ends it early when the object is lost, and returns the loop's
500 Hz logs as an `EpisodeLog` (saved and loaded as one .npz file). `episode_summary`
turns a log into the metrics of `dart_drake.metrics` and the fault counts.
"""

import dataclasses as dc
import itertools
import json
import math
import time
from pathlib import Path
from types import MappingProxyType

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus

from dart_drake.closed_loop import ClosedLoop, MakeClosedLoop
from dart_drake.controllers import nominal_model_config
from dart_drake.files import json_safe
from dart_drake.metrics import compute_metrics
from dart_drake.scenario import (
    ConfigError,
    DumpScenario,
    LoadScenario,
    Scenario,
    resting_height,
)
from dart_drake.systems import impedance_qp as qp
from dart_drake.systems import mpc
from dart_drake.systems.friction_rls import DIAGNOSTIC_NAMES as IDENTIFIER_NAMES

# The EpisodeLog columns that hold wall-clock figures (solve times, ms): the only entries
# two runs of the same scenario and seed may differ in (see `run_episode`).
WALL_CLOCK_COLUMNS = MappingProxyType({"mpc_status": mpc.status_index("solve_time_ms"),
                                       "qp_status": qp.status_index("solve_time_ms")})


@dc.dataclass
class EpisodeLog:
    """Everything one episode produced, sampled at the plant rate (500 Hz by default).

    Attributes:
        t: sample times (n,), s (simulation time).
        object_state: the estimator's X (n, 8) (noisy and delayed if so configured).
        goal: goal p_TO (2,): the goal in force at the end of the episode.
        u: the MPC's tilt command (n, 2), rad.
        tilt: the tray's measured roll, pitch (n, 2), rad.
        tau: both arms' joint torques (n, 14) (gimbal: empty (n, 0)).
        mpc_status: the MPC's status port (n, k).
        parameters: the model parameters fed to the MPC (n, p).
        status: "ok" | "dropped" | "failed".
        reason: why the episode ended early ("" if it ran to the end).
        method, station: what ran.
        wall_time_s: wall-clock time of the simulation.
        scenario_yaml: the scenario, as YAML.
        goals: the goal in force at each sample (n, 2) (a goal sequence changes it).
        true_object_state: the true X (n, 8) when the estimate is noisy or delayed, else
            empty (n, 0): `p_TO_true` then is the estimate itself.
        qp_status: dual_arm: the impedance QP's status port (n, 4); gimbal: (n, 0).
        weld_gap: dual_arm: the right grasp weld's [distance m, angle rad] (n, 2);
            gimbal: (n, 0).
        identifier: the friction identifier's diagnostics (n, 7: `FrictionRlsEstimator`'s
            ``DIAGNOSTIC_NAMES``) when the method has one (RMPC with ``friction_rls``, LMPC
            with ``ppo_adapter.identifier``), else (n, 0): what it estimates, beside what
            the plan uses (``parameters``).
        object_heading: cylinders: the heading of the cylinder's axis on the tray (n, 1),
            rad (`ObjectHeadingSensor`; the model has it along the tray's x), else (n, 0).

    Logs saved before the last six fields existed load with them empty.
    """

    t: np.ndarray
    object_state: np.ndarray
    goal: np.ndarray
    u: np.ndarray
    tilt: np.ndarray
    tau: np.ndarray
    mpc_status: np.ndarray
    parameters: np.ndarray
    status: str
    reason: str
    method: str
    station: str
    wall_time_s: float
    scenario_yaml: str
    goals: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 2)))
    true_object_state: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 0)))
    qp_status: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 0)))
    weld_gap: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 0)))
    identifier: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 0)))
    object_heading: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 0)))

    @property
    def p_TO(self) -> np.ndarray:
        return self.object_state[:, :2]

    def reproducible_arrays(self) -> dict[str, np.ndarray]:
        """Copies of the log's arrays, by field name, with the wall-clock columns zeroed.

        Two runs of the same scenario and seed give equal dicts (see `run_episode`).
        """
        out = {}
        for field in dc.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, np.ndarray):
                value = value.copy()
                column = WALL_CLOCK_COLUMNS.get(field.name)
                if column is not None and value.size:
                    value[:, column] = 0.0
                out[field.name] = value
        return out

    @property
    def p_TO_true(self) -> np.ndarray:
        """The true p_TO (n, 2): the estimate when it is exact."""
        if self.true_object_state.size:
            return self.true_object_state[:, :2]
        return self.p_TO

    @property
    def goal_per_sample(self) -> np.ndarray:
        """The goal at each sample (n, 2) (from logs without `goals`: `goal` throughout)."""
        if len(self.goals) == len(self.t):
            return self.goals
        return np.tile(self.goal, (len(self.t), 1))

    def fault_counts(self) -> dict:
        """How often each safety mechanism acted during the episode.

        mpc_failures: failed MPC updates (solver failure, time limit, rejected input);
        mpc_fallbacks: updates that replayed the shifted previous plan (status 1);
        mpc_safe_holds: updates that commanded a level tray (status 2);
        mpc_limit_stops: MPC solves that stopped at Ipopt's iteration or time limit (their
            iterate is not applied; it warm-starts the next solve);
        qp_failures: dual_arm QP steps that held gravity compensation (status 2);
        qp_rejected_commands: dual_arm QP steps whose tilt command was non-finite (status 1).
        """
        counts = {"mpc_failures": 0, "mpc_fallbacks": 0, "mpc_safe_holds": 0,
                  "mpc_limit_stops": 0}
        status = self.mpc_status
        if status.size:
            # The status is held between updates: take each update (num_solves step) once.
            solves = status[:, mpc.status_index("num_solves")]
            updates = np.r_[True, np.diff(solves) > 0] & (solves > 0)
            codes = status[updates, mpc.status_index("status_code")]
            counts.update(mpc_failures=int(status[-1, mpc.status_index("total_failures")]),
                          mpc_fallbacks=int(np.sum(codes == mpc.STATUS_FALLBACK)),
                          mpc_safe_holds=int(np.sum(codes == mpc.STATUS_SAFE)))
            if status.shape[1] > mpc.status_index("limit_stops"):  # logs before the field
                counts["mpc_limit_stops"] = int(status[-1, mpc.status_index("limit_stops")])
        if self.qp_status.size:
            counter = self.qp_status[:, qp.status_index("steps")]
            steps = np.r_[True, np.diff(counter) > 0] & (counter > 0)
            codes = self.qp_status[steps, qp.status_index("status_code")]
            counts.update(qp_failures=int(np.sum(codes == qp.STATUS_SAFE)),
                          qp_rejected_commands=int(np.sum(codes == qp.STATUS_FALLBACK)))
        return counts

    @property
    def sim_time_s(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    # The signals `thinned` keeps: what the sweep report's figures and the metrics read, and
    # the model parameters (what the model card reads of an adapter: RMPC's and LMPC's mu).
    THIN_SIGNALS = ("object_state", "u", "tilt", "goals", "true_object_state", "weld_gap",
                    "parameters", "identifier", "object_heading")

    def thinned(self, rate_hz: float) -> "EpisodeLog":
        """A compact copy for archiving: samples at `rate_hz` (every k-th sample, k =
        round(1 / (dt rate_hz)) >= 1, and always the last one), only `THIN_SIGNALS` (the
        others become empty (n, 0) arrays: `tau`, `mpc_status`, `qp_status`), in float32
        (the times in float64).

        A thinned sweep log is ~2 % of the full one; the episode's summary (metrics, fault
        counts) must be computed from the full log first.

        Raises:
            ConfigError: `rate_hz` is not finite and > 0.
        """
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ConfigError(f"log rate must be finite and > 0 Hz, got {rate_hz!r}")
        n = len(self.t)
        dt = float(np.median(np.diff(self.t))) if n > 1 else 1.0
        every = max(1, round(1.0 / (dt * rate_hz)))
        keep = np.arange(0, n, every)
        if n and keep[-1] != n - 1:
            keep = np.r_[keep, n - 1]

        def rows(a):
            return np.asarray(a, dtype=np.float32)[keep] if len(a) == n else \
                np.asarray(a, dtype=np.float32)

        arrays = {k: rows(getattr(self, k)) for k in self.THIN_SIGNALS}
        arrays["t"] = np.asarray(self.t, dtype=float)[keep]
        empty = {k: np.zeros((len(keep), 0), np.float32)
                 for k in ("tau", "mpc_status", "qp_status")}
        return dc.replace(self, goal=np.asarray(self.goal, np.float32), **arrays, **empty)

    def save(self, path) -> None:
        """Writes the log as one .npz file (atomically: a temp file, then a rename)."""
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp.npz")
        arrays = {k: getattr(self, k) for k in ("t", "object_state", "goal", "u", "tilt",
                                                "tau", "mpc_status", "parameters", "goals",
                                                "true_object_state", "qp_status",
                                                "weld_gap", "identifier",
                                                "object_heading")}
        meta = {k: getattr(self, k) for k in ("status", "reason", "method", "station",
                                              "wall_time_s", "scenario_yaml")}
        np.savez_compressed(tmp, meta=np.array(json.dumps(meta)), **arrays)
        tmp.replace(path)

    @classmethod
    def load(cls, path) -> "EpisodeLog":
        with np.load(Path(path), allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            arrays = {k: data[k] for k in data.files if k != "meta"}
        return cls(**arrays, **meta)


class EpisodeMonitor:
    """Ends the episode when the state turns non-finite (status "failed") or the object
    leaves the tray or loses contact with it (status "dropped").

    The on-tray checks use the true poses from the station (``tray_pose``,
    ``object_pose``), not the estimate, which may be noisy or delayed: the object has left
    the tray when its centre of mass is past a tray edge, and has lost contact when its
    height over the tray surface (along the tray normal) differs from its resting height
    by more than ``scenario.monitor.lift_off_height``.

    Use: ``simulator.set_monitor(EpisodeMonitor(loop, simulator.get_mutable_context()))``
    (`run_episode` and the training env do); then ``status`` and ``reason`` say how the
    episode ended.
    """

    def __init__(self, loop: ClosedLoop, root_context):
        self.loop = loop
        self.context = loop.estimator.GetMyContextFromRoot(root_context)
        self.port = loop.estimator.GetOutputPort("object_state")
        self.station_context = loop.station.GetMyContextFromRoot(root_context)
        self.tray_pose = loop.station.GetOutputPort("tray_pose")
        self.object_pose = loop.station.GetOutputPort("object_pose")
        s = loop.scenario
        self.limits = s.tray.half_extents()
        self._limit_x, self._limit_y = float(self.limits[0]), float(self.limits[1])
        self.rest_height = resting_height(s)
        self.lift_off_height = s.monitor.lift_off_height
        self.status, self.reason = "ok", ""

    def _end(self, status, reason):
        self.status, self.reason = status, reason
        return EventStatus.ReachedTermination(self.loop.estimator, reason)

    def __call__(self, root_context):
        # Runs after every plant step: scalar checks (math.isfinite) over small arrays.
        x = self.port.Eval(self.context)
        if not all(map(math.isfinite, x)):
            return self._end("failed", f"non-finite object state {x.tolist()}")
        X_WT = self.tray_pose.Eval(self.station_context)
        p_WO = self.object_pose.Eval(self.station_context).translation()
        p_TO = X_WT.rotation().inverse() @ (p_WO - X_WT.translation())
        px, py, pz = p_TO.tolist()
        if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)):
            return self._end("failed", f"non-finite plant state: p_TO = {p_TO.tolist()}")
        if abs(px) > self._limit_x or abs(py) > self._limit_y:
            return self._end("dropped", f"object left the tray at p_TO = ({px:.3f}, "
                                        f"{py:.3f}) m")
        lift = pz - self.rest_height
        if abs(lift) > self.lift_off_height:
            return self._end("dropped", f"object lost contact with the tray: its centre of "
                                        f"mass is {1e3 * lift:+.1f} mm off its resting height "
                                        f"at p_TO = ({px:.3f}, {py:.3f}) m")
        return EventStatus.Succeeded()


def _logged(logger, context):
    log = logger.FindLog(context)
    data = log.data().T.copy()
    return log.sample_times().copy(), data


def run_episode(scenario: Scenario, method: str = "pmpc", meshcat=None, policy=None,
                loop: ClosedLoop | None = None, realtime: bool | None = None,
                observer=None) -> EpisodeLog:
    """Simulates one episode of ``scenario.duration`` seconds.

    ``realtime`` paces the simulation at real time (default: when ``meshcat`` is given, so
    a live view runs at the speed of the real thing; a recording needs no pacing).
    ``observer(root_context)``, if given, is called after every step the episode goes on
    from (a measurement that reads the plant, e.g. `benchmarks.bench_identifier`'s).

    The episode ends early with status "dropped" when the object leaves the tray or loses
    contact with it, and "failed" when the state turns non-finite (or the simulator
    throws); see `EpisodeMonitor`. With the same scenario (and seed) the returned log is
    the same array for array, except the wall-clock entries (``wall_time_s``, the
    ``solve_time_ms`` columns of ``mpc_status`` and ``qp_status``: `WALL_CLOCK_COLUMNS`), as
    long as no MPC solve hits its wall-clock limit ``mpc.ipopt_max_cpu_time``.
    """
    loop = loop or MakeClosedLoop(scenario, method, meshcat=meshcat, policy=policy)
    simulator = Simulator(loop.diagram)
    root = simulator.get_mutable_context()
    monitor = EpisodeMonitor(loop, root)
    if observer is None:
        simulator.set_monitor(monitor)
    else:
        def observed(context):
            status = monitor(context)
            if status.severity() == EventStatus.Severity.kSucceeded:
                observer(context)
            return status
        simulator.set_monitor(observed)
    if (meshcat is not None) if realtime is None else realtime:
        simulator.set_target_realtime_rate(1.0)
    start = time.perf_counter()
    try:
        simulator.Initialize()
        simulator.AdvanceTo(scenario.duration)
    except RuntimeError as e:
        monitor.status, monitor.reason = "failed", f"simulation error: {e}"
    wall = time.perf_counter() - start
    t, X = _logged(loop.loggers["object_state"], root)
    n = len(t)

    def take(name, cols):
        if name not in loop.loggers:
            return np.zeros((n, cols))
        _, data = _logged(loop.loggers[name], root)
        return data[:n]

    tilt = X[:, 4:6] if n else np.zeros((0, 2))
    tau = take("joint_torques", 14) if scenario.station == "dual_arm" else np.zeros((n, 0))
    goals = take("goal", 2)
    dual = scenario.station == "dual_arm"
    return EpisodeLog(
        t=t, object_state=X,
        goal=goals[-1].copy() if n else np.asarray(scenario.goal, dtype=float),
        u=take("tilt_command", 2), tilt=tilt, tau=tau,
        mpc_status=take("mpc_status", 7), parameters=take("parameters",
                                                          loop.model.num_parameters()),
        status=monitor.status, reason=monitor.reason, method=method,
        station=scenario.station, wall_time_s=wall, scenario_yaml=DumpScenario(scenario),
        goals=goals, true_object_state=take("true_object_state", 0),
        qp_status=take("qp_status", 4) if dual else np.zeros((n, 0)),
        weld_gap=take("weld_gap", 2) if dual else np.zeros((n, 0)),
        identifier=take("identifier", 0), object_heading=take("object_heading", 0))


def model_record(scenario: Scenario, method: str) -> dict:
    """What `method`'s MPC model was given of the object (every episode file records it):
    ``model_protocol``, ``model_friction`` and ``model_mass`` of its physics part
    (`controllers.nominal_model_config`; for rmpc and lmpc the model they start from)."""
    config = nominal_model_config(scenario, method)
    return {"model_protocol": scenario.model.protocol, "model_friction": config.friction,
            "model_mass": config.mass}


def episode_summary(log: EpisodeLog) -> dict:
    """The metrics and run figures `dart-drake run --json` writes.

    The metrics are taken on the true object position (`EpisodeLog.p_TO_true`) against the
    final goal, over the samples since the goal last changed; with a goal sequence,
    ``goal_segments`` lists each goal's metrics. ``steady_command_rate_rms`` (rad/s) is the
    tilt command's chatter over the same window as e_ss (`metrics.command_rate_rms`). The
    fault counts are `EpisodeLog.fault_counts`; `model_record` says what the MPC's model
    was given; dual_arm adds ``weld_gap_max_m``; a method with a friction identifier adds
    its final ``identifier_mu_estimate``, ``identifier_mu_std`` and ``identifier_mu_planned``;
    a cylinder adds ``object_heading_deg``, its axis' final heading on the tray (degrees from
    the tray's x, which the MPC's model assumes).
    """
    summary = {"status": log.status, "reason": log.reason, "method": log.method,
               "station": log.station, "sim_time_s": log.sim_time_s,
               "wall_time_s": log.wall_time_s,
               "realtime_factor": log.sim_time_s / log.wall_time_s if log.wall_time_s else 0.0,
               "goal": log.goal.tolist()}
    segments = goal_segment_metrics(log)
    if segments:
        last = segments[-1]
        summary.update({k: v for k, v in last.items() if k not in ("goal", "t_start")})
        if len(segments) > 1:
            summary["goal_segments"] = segments
    solve_ms = (log.mpc_status[:, mpc.status_index("solve_time_ms")] if log.mpc_status.size
                else np.array([]))
    # The status port holds the last solve's time between solves: take each solve once.
    if log.mpc_status.size:
        counts = log.mpc_status[:, mpc.status_index("num_solves")]
        first = np.r_[True, np.diff(counts) > 0] & (counts > 0)
        solve_ms = solve_ms[first]
    summary["mpc_solve_s_total"] = float(np.sum(solve_ms)) / 1e3
    summary["mpc_solve_ms_median"] = float(np.median(solve_ms)) if len(solve_ms) else math.nan
    summary["mpc_solve_ms_p99"] = (float(np.percentile(solve_ms, 99)) if len(solve_ms)
                                   else math.nan)
    summary.update(log.fault_counts())
    if log.scenario_yaml and log.method:
        try:
            summary.update(model_record(LoadScenario(data=log.scenario_yaml), log.method))
        except ConfigError:
            pass  # A log of an older version (renamed settings): its model is not known.
    if log.weld_gap.size:
        summary["weld_gap_max_m"] = float(np.max(log.weld_gap[:, 0]))
    if log.object_heading.size:
        summary["object_heading_deg"] = math.degrees(float(log.object_heading[-1, 0]))
    if log.identifier.size:
        final = dict(zip(IDENTIFIER_NAMES, log.identifier[-1].tolist(), strict=True))
        summary.update({f"identifier_{k}": final[k]
                        for k in ("mu_estimate", "mu_std", "mu_planned")})
    return json_safe(summary)


def goal_segment_metrics(log: EpisodeLog) -> list[dict]:
    """Metrics (`compute_metrics`, on the true position) of each stretch of constant goal.

    Each entry: the metrics, ``goal`` and ``t_start`` (s); settling times are measured from
    ``t_start``; the command rate is over the scenario's MPC period (`_command_period`).
    Samples with a non-finite position are left out; a stretch with fewer than two finite
    samples is skipped.
    """
    period = _command_period(log)
    goals, p = log.goal_per_sample, log.p_TO_true
    n = min(len(log.t), len(goals), len(p))
    if n < 2:
        return []
    change = np.nonzero(np.any(np.diff(goals[:n], axis=0) != 0, axis=1))[0] + 1
    bounds = np.r_[0, change, n]
    segments = []
    for a, b in itertools.pairwise(bounds):
        finite = np.all(np.isfinite(p[a:b]), axis=1)
        if finite.sum() < 2:
            continue
        tau = log.tau[a:b][finite] if log.tau.shape[1] else None
        metrics = compute_metrics(log.t[a:b][finite], p[a:b][finite], goals[a], tau,
                                  log.u[a:b][finite], period)
        segments.append({"goal": goals[a].tolist(), "t_start": float(log.t[a]),
                         **metrics.as_dict()})
    return segments


def _command_period(log: EpisodeLog) -> float | None:
    """The MPC's re-solve period (s) of the scenario in `log`; None if it has none."""
    if not log.scenario_yaml:
        return None
    try:
        return LoadScenario(data=log.scenario_yaml).mpc.resolved_period()
    except ConfigError:  # A log from a scenario with keys that no longer exist.
        return None
