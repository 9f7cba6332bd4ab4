"""The closed loop: station -> ObjectStateEstimator -> TrayTiltMpc -> station.

`MakeClosedLoop(scenario, method)` wires the station (whose input is the tilt command: on
``dual_arm`` the `DualArmImpedanceQp` inside it turns that into joint torques) with the
estimator, the MPC and the method's parameter source:

* ``pmpc``: constant nominal physics parameters;
* ``rmpc``: a `ResidualObjectTrayModel` in the MPC with z from the `RlsEstimator`;
* ``lmpc``: psi from the `PpoParameterAdapter` running a trained policy.

`run_episode(...) -> EpisodeLog` simulates one episode and returns the 500 Hz logs.
"""

import dataclasses as dc
import json
import math
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from dart_drake.objects import ConfigError
from dart_drake.scenario import DumpScenario, Scenario
from dart_drake.station import MakeTrayStation
from dart_drake.systems.object_state import ObjectStateEstimator

METHODS = ("pmpc", "rmpc", "lmpc")


def nominal_model_config(scenario: Scenario):
    """The MPC's physics model configuration: the object's spec with the scenario's model
    settings and mismatch factors applied (``scenario.model``)."""
    from dart_drake.dynamics.physics import PhysicsModelConfig
    obj = scenario.object
    m = scenario.model
    fields = {f.name for f in dc.fields(PhysicsModelConfig)}
    base = {k: v for k, v in dc.asdict(m).items() if k in fields}
    base.update(shape=obj.shape, mass=obj.mass * m.mass_scale,
                friction=obj.friction * m.friction_scale)
    if obj.shape == "cube":
        base["cube_edge"] = obj.size
    elif obj.shape == "sphere":
        base["sphere_radius"] = obj.size
    else:
        base.update(cylinder_radius=obj.size, cylinder_length=obj.length)
    return PhysicsModelConfig(**base)


def MakeMpcModel(scenario: Scenario, method: str):
    """The object model the MPC optimizes over, for `method`."""
    from dart_drake.dynamics.physics import PhysicsObjectTrayModel
    nominal = PhysicsObjectTrayModel(nominal_model_config(scenario))
    if method == "pmpc":
        return nominal
    if method == "rmpc":
        from dart_drake.dynamics.residual import ResidualObjectTrayModel
        return ResidualObjectTrayModel(nominal, scenario.rls_model)
    if method == "lmpc":
        from dart_drake.dynamics.learned import LearnedObjectTrayModel
        return LearnedObjectTrayModel(nominal_model_config(scenario), scenario.learned_model)
    raise ConfigError(f"method must be one of {METHODS}, got {method!r}")


@dc.dataclass
class ClosedLoop:
    """A built closed loop and handles into it."""

    diagram: object
    station: object
    station_info: object
    mpc: object
    model: object
    estimator: object
    parameter_source: object
    loggers: dict
    method: str
    scenario: Scenario


def MakeClosedLoop(scenario: Scenario, method: str = "pmpc", meshcat=None,
                   policy=None, *, external_action: bool = False,
                   reward=None) -> ClosedLoop:
    """Builds the closed-loop Diagram for `method` on ``scenario.station``.

    Args:
        scenario: the scenario (validated here).
        method: "pmpc" | "rmpc" | "lmpc".
        meshcat: optional Meshcat for visualization.
        policy: LMPC only: a policy file path (default: the shipped policy).
        external_action: LMPC only: the adapter takes its action from an exported
            ``action`` input (training) and exports its ``observation``.
        reward: optional (RewardConfig, period): adds a `TrayReward` with an exported
            ``reward`` output (training).
    """
    if method not in METHODS:
        raise ConfigError(f"method must be one of {METHODS}, got {method!r}")
    scenario.validate()
    from dart_drake.systems.mpc import TrayTiltMpc
    builder = DiagramBuilder()
    station, info = MakeTrayStation(scenario, meshcat, return_info=True)
    builder.AddNamedSystem("station", station)
    estimator_config = dc.replace(scenario.estimator,
                                  period=scenario.plant_config.time_step)
    estimator = builder.AddNamedSystem("object_state_estimator",
                                       ObjectStateEstimator(estimator_config))
    for name in ("tray_pose", "tray_spatial_velocity", "object_pose",
                 "object_spatial_velocity"):
        builder.Connect(station.GetOutputPort(name), estimator.GetInputPort(name))
    model = MakeMpcModel(scenario, method)
    mpc = builder.AddNamedSystem("mpc", TrayTiltMpc(model, scenario.mpc))
    builder.Connect(estimator.GetOutputPort("object_state"), mpc.GetInputPort("object_state"))
    goal = builder.AddNamedSystem("goal", ConstantVectorSource(np.asarray(scenario.goal)))
    builder.Connect(goal.get_output_port(0), mpc.GetInputPort("goal"))
    builder.Connect(mpc.GetOutputPort("tilt_command"), station.GetInputPort("tilt_command"))

    if method == "pmpc":
        source = builder.AddNamedSystem(
            "nominal_parameters", ConstantVectorSource(model.nominal_parameters()))
        builder.Connect(source.get_output_port(0), mpc.GetInputPort("parameters"))
    elif method == "rmpc":
        from dart_drake.systems.rls import RlsEstimator
        source = builder.AddNamedSystem("rls", RlsEstimator(model, scenario.rls))
        builder.Connect(estimator.GetOutputPort("object_state"),
                        source.GetInputPort("object_state"))
        builder.Connect(mpc.GetOutputPort("tilt_command"), source.GetInputPort("tilt_command"))
        builder.Connect(source.GetOutputPort("parameters"), mpc.GetInputPort("parameters"))
    else:
        from dart_drake.systems.ppo_adapter import PpoParameterAdapter, load_policy
        adapter_config = dc.replace(scenario.ppo_adapter,
                                    period=scenario.plant_config.time_step,
                                    use_external_action=external_action)
        source = builder.AddNamedSystem("ppo_adapter", PpoParameterAdapter(
            model, adapter_config, None if external_action else load_policy(policy)))
        if external_action:
            builder.ExportInput(source.GetInputPort("action"), "action")
            builder.ExportOutput(source.GetOutputPort("observation"), "observation")
        builder.Connect(estimator.GetOutputPort("object_state"),
                        source.GetInputPort("object_state"))
        builder.Connect(goal.get_output_port(0), source.GetInputPort("goal"))
        builder.Connect(mpc.GetOutputPort("tilt_command"), source.GetInputPort("tilt_command"))
        builder.Connect(source.GetOutputPort("parameters"), mpc.GetInputPort("parameters"))

    if reward is not None:
        from dart_drake.rl.env import TrayReward
        reward_config, period = reward
        tray = scenario.tray.size
        reward_system = builder.AddNamedSystem("reward", TrayReward(
            reward_config, period, (tray[0] / 2, tray[1] / 2)))
        builder.Connect(estimator.GetOutputPort("object_state"),
                        reward_system.GetInputPort("object_state"))
        builder.Connect(goal.get_output_port(0), reward_system.GetInputPort("goal"))
        builder.Connect(mpc.GetOutputPort("tilt_command"),
                        reward_system.GetInputPort("tilt_command"))
        builder.ExportOutput(reward_system.GetOutputPort("reward"), "reward")
    builder.ExportOutput(estimator.GetOutputPort("object_state"), "object_state")
    builder.ExportOutput(mpc.GetOutputPort("tilt_command"), "tilt_command")

    dt = scenario.plant_config.time_step
    loggers = {
        "object_state": LogVectorOutput(estimator.GetOutputPort("object_state"), builder, dt),
        "tilt_command": LogVectorOutput(mpc.GetOutputPort("tilt_command"), builder, dt),
        "mpc_status": LogVectorOutput(mpc.GetOutputPort("status"), builder, dt),
        "tilt_reference": LogVectorOutput(station.GetOutputPort("tilt_reference"), builder,
                                          dt),
        "parameters": LogVectorOutput(source.get_output_port(0), builder, dt),
    }
    if scenario.station == "dual_arm":
        loggers["joint_torques"] = LogVectorOutput(station.GetOutputPort("joint_torques"),
                                                   builder, dt)
        loggers["qp_status"] = LogVectorOutput(station.GetOutputPort("qp_status"), builder, dt)
    for name, logger in loggers.items():
        logger.set_name(f"log_{name}")
    diagram = builder.Build()
    diagram.set_name(f"closed_loop_{method}")
    return ClosedLoop(diagram=diagram, station=station, station_info=info, mpc=mpc,
                      model=model, estimator=estimator, parameter_source=source,
                      loggers=loggers, method=method, scenario=scenario)


@dc.dataclass
class EpisodeLog:
    """Everything one episode produced, sampled at the plant rate (500 Hz by default).

    Attributes:
        t: sample times (n,), s (simulation time).
        object_state: the estimator's X (n, 8).
        goal: goal p_TO (2,).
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

    @property
    def p_TO(self) -> np.ndarray:
        return self.object_state[:, :2]

    @property
    def sim_time_s(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    def save(self, path) -> None:
        """Writes the log as one .npz file (atomically: a temp file, then a rename)."""
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp.npz")
        arrays = {k: getattr(self, k) for k in ("t", "object_state", "goal", "u", "tilt",
                                                "tau", "mpc_status", "parameters")}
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


class _EpisodeMonitor:
    """Ends the episode when the object leaves the tray or the state is non-finite."""

    def __init__(self, loop: ClosedLoop, root_context):
        self.loop = loop
        self.context = loop.estimator.GetMyContextFromRoot(root_context)
        self.port = loop.estimator.GetOutputPort("object_state")
        hx, hy = loop.scenario.tray.size[0] / 2, loop.scenario.tray.size[1] / 2
        self.limits = (hx, hy)
        self.status, self.reason = "ok", ""

    def __call__(self, root_context):
        x = self.port.Eval(self.context)
        if not np.all(np.isfinite(x)):
            self.status, self.reason = "failed", f"non-finite object state {x.tolist()}"
            return EventStatus.ReachedTermination(self.loop.estimator, self.reason)
        if abs(x[0]) > self.limits[0] or abs(x[1]) > self.limits[1]:
            self.status = "dropped"
            self.reason = f"object left the tray at p_TO = ({x[0]:.3f}, {x[1]:.3f}) m"
            return EventStatus.ReachedTermination(self.loop.estimator, self.reason)
        return EventStatus.Succeeded()


def _logged(logger, context):
    log = logger.FindLog(context)
    data = log.data().T.copy()
    return log.sample_times().copy(), data


def run_episode(scenario: Scenario, method: str = "pmpc", meshcat=None, policy=None,
                loop: ClosedLoop | None = None) -> EpisodeLog:
    """Simulates one episode of ``scenario.duration`` seconds.

    The episode ends early with status "dropped" when the object leaves the tray and
    "failed" when the state turns non-finite (or the simulator throws).
    """
    loop = loop or MakeClosedLoop(scenario, method, meshcat=meshcat, policy=policy)
    simulator = Simulator(loop.diagram)
    root = simulator.get_mutable_context()
    monitor = _EpisodeMonitor(loop, root)
    simulator.set_monitor(monitor)
    if meshcat is not None:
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
    return EpisodeLog(
        t=t, object_state=X, goal=np.asarray(scenario.goal, dtype=float),
        u=take("tilt_command", 2), tilt=tilt, tau=tau,
        mpc_status=take("mpc_status", 5), parameters=take("parameters",
                                                          loop.model.num_parameters()),
        status=monitor.status, reason=monitor.reason, method=method,
        station=scenario.station, wall_time_s=wall, scenario_yaml=DumpScenario(scenario))


def episode_summary(log: EpisodeLog) -> dict:
    """The metrics and run figures `dart-drake run --json` writes."""
    from dart_drake.evaluation.metrics import compute_metrics
    summary = {"status": log.status, "reason": log.reason, "method": log.method,
               "station": log.station, "sim_time_s": log.sim_time_s,
               "wall_time_s": log.wall_time_s,
               "realtime_factor": log.sim_time_s / log.wall_time_s if log.wall_time_s else 0.0,
               "goal": log.goal.tolist()}
    finite = np.all(np.isfinite(log.p_TO), axis=1)
    if finite.sum() >= 2:
        tau = log.tau[finite] if log.tau.shape[1] else None
        metrics = compute_metrics(log.t[finite], log.p_TO[finite], log.goal, tau)
        summary.update(metrics.as_dict())
    solve_ms = log.mpc_status[:, 1] if log.mpc_status.size else np.array([])
    # The status port holds the last solve's time between solves: take each solve once.
    if log.mpc_status.size:
        counts = log.mpc_status[:, 4]
        first = np.r_[True, np.diff(counts) > 0] & (counts > 0)
        solve_ms = solve_ms[first]
    summary["mpc_solve_ms_median"] = float(np.median(solve_ms)) if len(solve_ms) else math.nan
    summary["mpc_solve_ms_p99"] = (float(np.percentile(solve_ms, 99)) if len(solve_ms)
                                   else math.nan)
    summary["mpc_failures"] = int(log.mpc_status[-1, 3]) if log.mpc_status.size else 0
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in summary.items()}


def run_and_report(scenario: Scenario, method: str, out_dir: Path, meshcat: bool = False,
                   record: str | None = None, policy=None) -> dict:
    """`dart-drake run`: one episode, printed metrics, PNG plots, optional HTML replay."""
    from dart_drake.evaluation.plots import plot_episode
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / ".write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise ConfigError(f"results directory {str(out_dir)!r} is not writable: {e}") from e
    mc = None
    if meshcat or record:
        from pydrake.geometry import StartMeshcat
        mc = StartMeshcat()
        if record:
            mc.StartRecording()
    log = run_episode(scenario, method, meshcat=mc, policy=policy)
    summary = episode_summary(log)
    summary.update(object=scenario.object.shape, mass=scenario.object.mass,
                   friction=scenario.object.friction, seed=scenario.seed,
                   duration=scenario.duration)
    log.save(out_dir / "episode.npz")
    summary["plots"] = [str(p) for p in plot_episode(log, out_dir)]
    if record and mc is not None:
        mc.StopRecording()
        mc.PublishRecording()
        Path(record).parent.mkdir(parents=True, exist_ok=True)
        Path(record).write_text(mc.StaticHtml())
        summary["record"] = str(record)
    for key in ("status", "settling_time_s", "steady_state_error_m", "final_error_m",
                "control_effort", "settling_time_5mm_s", "mpc_solve_ms_median",
                "mpc_solve_ms_p99", "realtime_factor"):
        value = summary.get(key)
        print(f"{key:>24s}: {value:.4g}" if isinstance(value, float) else
              f"{key:>24s}: {value}")
    return summary
