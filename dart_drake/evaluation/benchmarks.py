"""Benchmarks that print figures (`dart-drake bench ...`). Not tests: they measure."""

import dataclasses as dc
import time

import numpy as np
from pydrake.systems.analysis import Simulator

from dart_drake.scenario import Scenario


def _timed_updates(system, context, n: int) -> np.ndarray:
    """Wall time (ms) of `n` evaluations of the system's periodic discrete update.

    Each call first fixes the system's input ports (on a copy of `context`) to their
    current values, which invalidates the cached update, so every call really computes it.
    """
    inputs = []
    for i in range(system.num_input_ports()):
        port = system.get_input_port(i)
        inputs.append((port, port.Eval(context).copy()))
    state = context.get_discrete_state()
    context = system.CreateDefaultContext()
    context.SetDiscreteState(state)
    times = np.empty(n)
    for i in range(n):
        for port, value in inputs:
            port.FixValue(context, value)
        start = time.perf_counter()
        system.EvalUniquePeriodicDiscreteUpdate(context)
        times[i] = (time.perf_counter() - start) * 1e3
    return times


def _realtime_factor(diagram, seconds: float, command=(0.0, 0.0)):
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.GetInputPort("tilt_command").FixValue(context, list(command))
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(seconds)
    return seconds / (time.perf_counter() - start), simulator


def bench_station(scenario: Scenario, seconds: float = 5.0) -> dict:
    """Real-time factor of both stations holding the tray level (QP at 500 Hz on the
    dual-arm station), and the QP's discrete-update time."""
    from dart_drake.station import MakeTrayStation
    dual = dc.replace(scenario, station="dual_arm")
    diagram = MakeTrayStation(dual)
    rtf, simulator = _realtime_factor(diagram, seconds)
    qp = diagram.GetSubsystemByName("impedance_qp")
    qp_context = qp.GetMyContextFromRoot(simulator.get_context())
    qp_ms = _timed_updates(qp, qp_context, 2000)
    gimbal = MakeTrayStation(dc.replace(scenario, station="gimbal"))
    gimbal_rtf, _ = _realtime_factor(gimbal, seconds)
    return {
        "realtime_factor": rtf,
        "gimbal_realtime_factor": gimbal_rtf,
        "qp_ms_median": float(np.median(qp_ms)),
        "qp_ms_p99": float(np.percentile(qp_ms, 99)),
        "sim_seconds": seconds,
        "object": scenario.object.shape,
    }


def bench_mpc(scenario: Scenario, seconds: float = 5.0, method: str = "pmpc") -> dict:
    """MPC solve times inside a closed-loop episode, the loop's real-time factor, and the
    same optimal-control problem in CasADi + Ipopt on the same states (if installed).

    Keys: ``drake_ms_median``, ``drake_ms_p99`` (the episode's own solves, wall ms),
    ``loop_realtime_factor`` (simulated / wall seconds of the whole closed loop on
    ``scenario.station``), and from `casadi_mpc.compare_on_log` ``casadi_ms_median``,
    ``ratio`` (Drake / CasADi, same start points) and more. An episode shorter than a few
    seconds measures mostly the expensive first solves.
    """
    from dart_drake.closed_loop import episode_summary, run_episode
    from dart_drake.evaluation import casadi_mpc
    s = dc.replace(scenario, duration=seconds)
    log = run_episode(s, method)
    summary = episode_summary(log)
    result = {
        "method": method,
        "station": s.station,
        "drake_ms_median": summary["mpc_solve_ms_median"],
        "drake_ms_p99": summary["mpc_solve_ms_p99"],
        "loop_realtime_factor": summary["realtime_factor"],
        "sim_seconds": seconds,
    }
    comparison = casadi_mpc.compare_on_log(s, log, method)
    result.update(comparison)
    if method == "rmpc":
        result.update(_bench_rls_updates(s, log))
    if method != "pmpc":
        # The same loop with the physics model, in the same process, for comparison.
        pmpc = episode_summary(run_episode(s, "pmpc"))
        result["pmpc_drake_ms_median"] = pmpc["mpc_solve_ms_median"]
        result["pmpc_loop_realtime_factor"] = pmpc["realtime_factor"]
        result["loop_realtime_factor_vs_pmpc"] = (
            result["loop_realtime_factor"] / pmpc["realtime_factor"])
    return result


def _bench_rls_updates(scenario: Scenario, log, samples: int = 2000) -> dict:
    """RLS step time: the `RlsEstimator`'s discrete update replayed on the episode's
    logged states (consecutive pairs, so every update differences real data and runs the
    excitation gate and covariance guards as in the loop)."""
    from dart_drake.closed_loop import MakeMpcModel, rls_config
    from dart_drake.systems.rls import RlsEstimator
    rls = RlsEstimator(MakeMpcModel(scenario, "rmpc"), rls_config(scenario))
    context = rls.CreateDefaultContext()
    X, u = log.object_state, log.u
    n = min(samples, len(X))
    times = np.empty(n)
    for k in range(n):
        rls.GetInputPort("object_state").FixValue(context, X[k])
        rls.GetInputPort("tilt_command").FixValue(context, u[k])
        start = time.perf_counter()
        update = rls.EvalUniquePeriodicDiscreteUpdate(context)
        times[k] = (time.perf_counter() - start) * 1e6
        context.SetDiscreteState(update)
    return {"rls_update_us_median": float(np.median(times)),
            "rls_update_us_p99": float(np.percentile(times, 99)),
            "rls_updates_timed": int(n)}
