"""The closed loop: wiring, episodes, logs, `dart-drake run --json`."""

import dataclasses as dc
import json
import re

import numpy as np
import pytest
from replicas import check_bound, ess, run_replicas

from dart_drake.cli import main
from dart_drake.closed_loop import MakeClosedLoop
from dart_drake.episode import EpisodeLog, run_episode
from dart_drake.scenario import LoadScenario

RUN_KEYS = {"status", "settling_time_s", "steady_state_error_m", "final_error_m",
            "control_effort", "mpc_solve_ms_median", "mpc_solve_ms_p99", "realtime_factor",
            "sim_time_s", "wall_time_s", "object", "mass", "friction", "goal", "method",
            "station", "seed", "duration", "steady_command_rate_rms"}


def _scenario(station="gimbal", shape="cube", duration=6.0, goal=(0.1, 0.0)):
    s = LoadScenario("default")
    s.station = station
    s.object.shape = shape
    s.object.size = 0.05 if shape == "cube" else 0.025
    s.goal = list(goal)
    s.duration = duration
    return s


def _nodes(dot):
    return {name: node for node, name in
            re.findall(r"(s\d+) \[shape=none, border=0, label=<.*?name=(\w+)", dot, re.S)}


def test_graphviz_shows_plant_estimator_mpc_qp_plant():
    loop = MakeClosedLoop(_scenario("dual_arm"), "pmpc")
    # Top level: station -> estimator -> MPC -> station.
    dot = loop.diagram.GetGraphvizString(max_depth=1)
    n, edges = _nodes(dot), set(re.findall(r"(s\d+):\w+:e -> (s\d+):\w+:w", dot))
    assert (n["station"], n["object_state_estimator"]) in edges
    assert (n["object_state_estimator"], n["mpc"]) in edges
    assert (n["mpc"], n["station"]) in edges
    assert (n["nominal_parameters"], n["mpc"]) in edges and (n["goal"], n["mpc"]) in edges
    # Inside the station: the tilt command reaches the QP, whose torques reach the plant.
    dot = loop.station.GetGraphvizString(max_depth=1)
    n, edges = _nodes(dot), set(re.findall(r"(s\d+):\w+:e -> (s\d+):\w+:w", dot))
    assert (n["impedance_qp"], n["torque_split"]) in edges
    assert (n["torque_split"], n["plant"]) in edges
    assert (n["plant"], n["object_selector"]) in edges


@pytest.mark.parametrize("shape", ["cube", "cylinder", "sphere"])
def test_gimbal_pmpc_brings_each_shape_to_the_goal(shape):
    runs = run_replicas(_scenario("gimbal", shape, duration=8.0), "pmpc")
    check_bound(runs, ess, 5e-3, "e_ss")
    check_bound(runs, lambda r: r.summary["mpc_failures"] / r.log.mpc_status[-1, 4], 0.05,
                "failed MPC solves / solves", scale=100, unit="%")


def test_episode_log_round_trips(tmp_path):
    log = run_episode(_scenario(duration=0.3), "pmpc")
    assert len(log.t) == 151 and np.allclose(np.diff(log.t), 0.002)
    log.save(tmp_path / "e.npz")
    again = EpisodeLog.load(tmp_path / "e.npz")
    for f in dc.fields(EpisodeLog):
        a, b = getattr(log, f.name), getattr(again, f.name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b)
        else:
            assert a == b


def test_monitor_ends_episodes_when_dropped_or_non_finite():
    from pydrake.math import RigidTransform
    from pydrake.systems.analysis import Simulator

    from dart_drake.episode import EpisodeMonitor
    loop = MakeClosedLoop(_scenario(duration=1.0), "pmpc")
    simulator = Simulator(loop.diagram)
    root = simulator.get_mutable_context()
    simulator.Initialize()
    monitor = EpisodeMonitor(loop, root)
    from pydrake.systems.framework import EventStatus
    assert monitor(root).severity() == EventStatus.Severity.kSucceeded
    assert monitor.status == "ok"
    plant = loop.station_info.plant
    plant_context = plant.GetMyMutableContextFromRoot(root)
    body = loop.station_info.object_body
    plant.SetFreeBodyPose(plant_context, body, RigidTransform([0.3, 0.0, 0.38]))
    # The estimator samples at its next update; force one now.
    estimator_context = loop.estimator.GetMyMutableContextFromRoot(root)
    estimator_context.SetDiscreteState(
        loop.estimator.EvalUniquePeriodicDiscreteUpdate(estimator_context).value())
    assert monitor(root).severity() == EventStatus.Severity.kReachedTermination
    assert monitor.status == "dropped" and "left the tray" in monitor.reason


def test_run_json_has_the_keys(tmp_path):
    out = tmp_path / "run"
    js = tmp_path / "run.json"
    rc = main(["run", "--station", "gimbal", "--duration", "1.0", "--out", str(out),
               "--json", str(js)])
    data = json.loads(js.read_text())
    assert RUN_KEYS <= set(data), RUN_KEYS - set(data)
    assert (data["status"], rc) == ("ok", 0)
    assert data["steady_command_rate_rms"] >= 0.0  # finite: the last 0.2 s span 4 updates
    # The MPC's summed solve time (the report's time split): at least one median solve, at
    # most the simulation's whole wall time.
    assert data["mpc_solve_ms_median"] / 1e3 <= data["mpc_solve_s_total"] <= data["wall_time_s"]
    for name in ("error.png", "tilt.png", "path.png", "episode.npz"):
        assert (out / name).exists()


def test_run_exits_1_when_the_object_is_lost(tmp_path):
    # A 3 N s sideways push throws the 1 kg cube off the tray.
    out = tmp_path / "run"
    rc = main(["run", "--station", "gimbal", "--duration", "1.0", "--out", str(out),
               "--scenario-text", "{push: {time: 0.2, impulse: [0.0, 3.0, 0.0]}}"])
    data = json.loads((out / "summary.json").read_text())
    assert (data["status"], rc) == ("dropped", 1)


def test_dual_arm_pmpc_brings_the_cube_to_the_goal():
    runs = run_replicas(_scenario("dual_arm", "cube", duration=8.0), "pmpc")
    check_bound(runs, ess, 5e-3, "e_ss")
    tau_max = np.tile([50, 50, 30, 30, 30, 20, 20], 2)
    check_bound(runs, lambda r: np.max(np.abs(r.log.tau) - tau_max), 1e-6,
                "largest joint torque over its limit", scale=1.0, unit="N m")


def test_mpc_config_bounds_the_plan_to_the_reachable_area_less_the_edge_margin():
    from dart_drake.controllers import mpc_config
    from dart_drake.scenario import LoadScenario, reachable_half_extents
    s = LoadScenario("default")
    assert s.mpc.position_limit == [] and s.mpc.edge_margin == 0.02
    hx, hy = reachable_half_extents(s)  # the 5 cm cube: 0.175, 0.125
    assert mpc_config(s).position_limit == pytest.approx([hx - 0.02, hy - 0.02])
    assert mpc_config(s).position_limit == pytest.approx([0.155, 0.105])
    s.mpc = dc.replace(s.mpc, position_limit=[0.05, 0.04])
    assert mpc_config(s).position_limit == [0.05, 0.04]
    s.mpc = dc.replace(s.mpc, position_limit=[], position_limit_weight=0.0)
    assert mpc_config(s).position_limit == [] and not mpc_config(s).position_bounded()
    s.mpc = dc.replace(s.mpc, position_limit_weight=1e4, edge_margin=1.0)
    assert mpc_config(s).position_limit == [1e-3, 1e-3]
