"""ObjectHeadingSensor: the object's heading on the tray, on its own and in the closed loop."""

import dataclasses as dc
import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from replicas import check_bound, ess, run_replicas

from dart_drake.episode import episode_summary, run_episode
from dart_drake.evaluation.console import summary_lines
from dart_drake.scenario import LoadScenario
from dart_drake.systems.object_heading import ObjectHeadingSensor, object_heading

# A tray tilted and turned in the world; the object's pose is built in the tray frame.
X_WT = RigidTransform(RollPitchYaw(0.2, -0.1, 0.3), [0.1, -0.2, 0.8])


def _object(yaw: float, spin: float = 0.0) -> RigidTransform:
    """X_WO of an object turned by `yaw` about the tray's z, rolled by `spin` about its own
    x axis (a cylinder rolling about its axis), 2 cm from the tray's origin."""
    R_TO = RotationMatrix.MakeZRotation(yaw) @ RotationMatrix.MakeXRotation(spin)
    return X_WT @ RigidTransform(R_TO, [0.02, 0.01, 0.03])


@pytest.mark.parametrize("yaw, spin, expected", [
    (0.0, 0.0, 0.0), (0.4, 0.0, 0.4), (0.4, 1.3, 0.4), (-0.2, -2.0, -0.2),
    (2.0, 0.0, 2.0 - math.pi),            # an axis has no sign: wrapped by a half turn
    (-2.0, 0.5, -2.0 + math.pi),
    (math.pi / 2, 0.0, -math.pi / 2),     # [-pi/2, pi/2)
])
def test_the_heading_is_the_turn_about_the_tray_normal(yaw, spin, expected):
    assert object_heading(X_WT, _object(yaw, spin)) == pytest.approx(expected, abs=1e-12)


def test_an_object_whose_x_axis_is_along_the_tray_normal_has_no_heading():
    X_WO = X_WT @ RigidTransform(RotationMatrix.MakeYRotation(-math.pi / 2), [0, 0, 0.03])
    assert math.isnan(object_heading(X_WT, X_WO))


def test_the_sensor_outputs_the_heading_of_its_input_poses():
    sensor = ObjectHeadingSensor()
    context = sensor.CreateDefaultContext()
    sensor.GetInputPort("tray_pose").FixValue(context, X_WT)
    sensor.GetInputPort("object_pose").FixValue(context, _object(0.3, 0.7))
    out = sensor.GetOutputPort("object_heading").Eval(context)
    assert out.shape == (1,) and out[0] == pytest.approx(0.3, abs=1e-12)


def test_a_cylinder_episode_logs_its_heading_and_a_cube_episode_does_not():
    scenario = LoadScenario("default", scenario_text=(
        "{station: gimbal, duration: 0.6, goal: [0.08, 0.06], "
        "object: {shape: cylinder, mass: 1.0, friction: 0.2}}"))
    log = run_episode(dc.replace(scenario), "pmpc")
    assert log.object_heading.shape == (len(log.t), 1)
    assert log.object_heading[0, 0] == pytest.approx(0.0, abs=1e-9)  # starts along x
    assert np.all(np.isfinite(log.object_heading))
    summary = episode_summary(log)
    assert summary["object_heading_deg"] == pytest.approx(
        math.degrees(log.object_heading[-1, 0]), rel=1e-12)
    assert any(line.strip().startswith("object_heading_deg:") for line in summary_lines(summary))
    thin = log.thinned(10.0)
    assert thin.object_heading.shape == (len(thin.t), 1)

    cube = dc.replace(scenario, object=dc.replace(scenario.object, shape="cube", size=0.05))
    log = run_episode(cube, "pmpc")
    assert log.object_heading.shape == (len(log.t), 0)
    assert "object_heading_deg" not in episode_summary(log)


def _settled_in(run):
    t = run.summary["settling_time_5mm_s"]
    return math.inf if t is None else t


@pytest.mark.parametrize("yaw", [0.35, -0.3])
def test_a_model_that_takes_the_heading_settles_a_turned_cylinder(yaw):
    # A 2 kg cylinder at mu 0.2 turned by 20 / -17 deg on the tray. The axis-along-x model
    # expects a pitch to slide it where it rolls: by hand, 14.9 and 13.8 mm off and still
    # pulsing (1.1 and 1.4 rad/s) after 4 s. With the measured heading (docs/mpc.md):
    scenario = LoadScenario("default", scenario_text=(
        "{station: gimbal, duration: 4, goal: [0.06, -0.08], model: {cylinder_heading: true}, "
        f"object: {{shape: cylinder, mass: 2.0, friction: 0.2, initial_yaw: {yaw}}}}}"))
    runs = run_replicas(scenario, "pmpc")
    check_bound(runs, ess, 2e-3, "e_ss, cylinder turned on the tray")
    check_bound(runs, _settled_in, 2.0, "time into 5 mm", scale=1.0, unit="s")
    check_bound(runs, lambda r: r.summary["steady_command_rate_rms"], 0.05,
                "steady command rate", scale=1.0, unit="rad/s")
    # It stayed turned: this is the case the heading is for.
    check_bound(runs, lambda r: -abs(r.summary["object_heading_deg"]), -10.0,
                "minus |final heading|", scale=1.0, unit="deg")


def test_the_heading_reaches_the_mpc_only_when_the_model_has_it():
    from dart_drake.closed_loop import MakeClosedLoop
    base = ("{station: gimbal, object: {shape: cylinder, mass: 1.0, friction: 0.2}, "
            "model: {cylinder_heading: %s}}")
    on = MakeClosedLoop(LoadScenario("default", scenario_text=base % "true"), "pmpc")
    assert on.mpc.HasInputPort("object_heading")
    port = on.mpc.GetInputPort("object_heading")
    context = on.diagram.CreateDefaultContext()
    # Wired from the sensor: the MPC's input is the sensor's output.
    sensor = on.diagram.GetSubsystemByName("object_heading")
    assert port.Eval(on.mpc.GetMyContextFromRoot(context))[0] == pytest.approx(
        sensor.GetOutputPort("object_heading").Eval(
            sensor.GetMyContextFromRoot(context))[0], abs=0.0)
    off = MakeClosedLoop(LoadScenario("default", scenario_text=base % "false"), "pmpc")
    assert not off.mpc.HasInputPort("object_heading")
    # LMPC's learned model keeps the axis along x: no heading input either.
    lmpc = MakeClosedLoop(LoadScenario("default", scenario_text=base % "true"), "lmpc")
    assert not lmpc.mpc.HasInputPort("object_heading")


@pytest.mark.parametrize("shape", ["cylinder", "cube"])
def test_a_loop_without_loggers_keeps_the_heading_and_the_numbers(shape):
    # The training env builds its loops without loggers (`MakeClosedLoop(log=False)`); a
    # cylinder's MPC must still get its heading, and the loop must run as the logged one.
    from pydrake.systems.analysis import Simulator

    from dart_drake.closed_loop import MakeClosedLoop
    scenario = LoadScenario("default", scenario_text=(
        "{station: gimbal, goal: [0.08, 0.06], "
        f"object: {{shape: {shape}, mass: 1.0, friction: 0.2, initial_yaw: 0.3}}}}"))
    states = []
    for log in (True, False):
        loop = MakeClosedLoop(dc.replace(scenario), "pmpc", log=log)
        assert bool(loop.loggers) == log
        # Every shape's model has the entry (zero sensitivity but for cylinders); only a
        # cylinder's loop has the sensor to wire to it.
        assert loop.mpc.HasInputPort("object_heading")
        assert loop.mpc.GetInputPort("object_heading").HasValue(
            loop.mpc.GetMyContextFromRoot(loop.diagram.CreateDefaultContext())) == (
                shape == "cylinder")
        simulator = Simulator(loop.diagram)
        simulator.Initialize()
        simulator.AdvanceTo(0.3)
        context = simulator.get_context()
        states.append((loop.diagram.GetOutputPort("object_state").Eval(context).copy(),
                       loop.diagram.GetOutputPort("tilt_command").Eval(context).copy()))
    for a, b in zip(states[0], states[1], strict=True):
        np.testing.assert_array_equal(a, b)
    assert np.hypot(*states[0][0][2:4]) > 0.01  # it moved
