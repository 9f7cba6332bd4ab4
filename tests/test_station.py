"""Stations: build, hold, track steps; initial IK posture; diagram wiring; sliding friction."""

import numpy as np
import pytest
from pydrake.math import RollPitchYaw
from pydrake.systems.analysis import Simulator

from dart_drake.evaluation.benchmarks import (
    CONTACT_CASES,
    RESTING_CONTACTS,
    bench_contact,
    identified_friction,
    sliding_contact,
)
from dart_drake.grid import SHAPE_SIZES
from dart_drake.scenario import ApplyScenarioText, Scenario, ScenarioOverlay
from dart_drake.station import (
    X_TG,
    MakeControllerPlant,
    MakeTrayStation,
    SolveInitialArmPositions,
    X_WT_nominal,
)


def _gimbal_scenario(**object_fields):
    s = Scenario()
    s.station = "gimbal"
    for k, v in object_fields.items():
        setattr(s.object, k, v)
    return s


def test_initial_posture_holds_the_tray_within_limits_and_well_conditioned():
    s = Scenario()
    q = SolveInitialArmPositions(s)
    plant = MakeControllerPlant(s)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    assert np.all(q > plant.GetPositionLowerLimits() + 0.05)
    assert np.all(q < plant.GetPositionUpperLimits() - 0.05)
    from pydrake.multibody.tree import JacobianWrtVariable
    for side, name, cols in (("left", "left_arm", slice(0, 7)),
                             ("right", "right_arm", slice(7, 14))):
        frame = plant.GetFrameByName("grasp", plant.GetModelInstanceByName(name))
        X_WG = frame.CalcPoseInWorld(context)
        X_WG_ref = X_WT_nominal(s) @ X_TG(s, side)
        np.testing.assert_allclose(X_WG.translation(), X_WG_ref.translation(), atol=1e-6)
        np.testing.assert_allclose(X_WG.rotation().matrix(), X_WG_ref.rotation().matrix(),
                                   atol=2e-5)  # the IK solver's tolerance
        J = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, frame,
                                              np.zeros(3), plant.world_frame(),
                                              plant.world_frame())[:, cols]
        sv = np.linalg.svd(J, compute_uv=False)
        assert sv[-1] > 0.1, sv  # far from singular


@pytest.mark.parametrize("kind", ["gimbal", "dual_arm"])
def test_station_builds_with_named_ports(kind):
    s = Scenario()
    s.station = kind
    diagram = MakeTrayStation(s, include_controller=False)
    outputs = {diagram.get_output_port(i).get_name()
               for i in range(diagram.num_output_ports())}
    assert {"plant_state", "tray_pose", "object_pose", "object_spatial_velocity",
            "tray_spatial_velocity", "body_poses", "contact_results"} <= outputs
    inputs = {diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())}
    assert inputs == ({"tilt_command"} if kind == "gimbal" else {"actuation"}) | {
        "applied_spatial_force"}
    if kind == "dual_arm":
        assert diagram.GetInputPort("actuation").size() == 14
        assert diagram.GetOutputPort("arms_state").size() == 28
        dot = diagram.GetGraphvizString()
        assert "plant" in dot and "scene_graph" in dot


def _simulate_gimbal(scenario, commands, seconds, dt=0.002):
    diagram = MakeTrayStation(scenario)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    port = diagram.GetInputPort("tilt_command")
    port.FixValue(context, [0.0, 0.0])
    times, tilts, objects = [], [], []
    t = 0.0
    while t < seconds - 1e-9:
        port.FixValue(context, commands(t))
        t += dt
        simulator.AdvanceTo(t)
        X_WT = diagram.GetOutputPort("tray_pose").Eval(context)
        rpy = RollPitchYaw(X_WT.rotation())
        times.append(t)
        tilts.append([rpy.roll_angle(), rpy.pitch_angle()])
        X_WO = diagram.GetOutputPort("object_pose").Eval(context)
        objects.append((X_WT.inverse() @ X_WO).translation())
    return np.array(times), np.array(tilts), np.array(objects), diagram, context


def test_gimbal_holds_level_and_cube_stays():
    t, tilts, p_TO, diagram, context = _simulate_gimbal(
        _gimbal_scenario(), lambda t: [0.0, 0.0], 2.0)
    assert np.abs(tilts).max() < 1e-3
    assert np.abs(p_TO[:, :2]).max() < 1e-3
    X_WT = diagram.GetOutputPort("tray_pose").Eval(context)
    np.testing.assert_allclose(X_WT.translation(), [0, 0, 0.35], atol=1e-6)


def _settle_time(t, y, target, t0, tol=0.05):
    """First time after t0 from which y stays within tol*|target| of target."""
    inside = np.abs(y - target) <= tol * abs(target)
    idx = np.where(t >= t0)[0]
    for i in idx:
        if inside[i:].all():
            return t[i] - t0
    return np.inf


def test_gimbal_tracks_roll_then_pitch_steps():
    def commands(t):
        return [0.2 if t >= 0.2 else 0.0, 0.2 if t >= 1.2 else 0.0]
    s = _gimbal_scenario(mass=2.0)
    # A held object would slide off under 0.2 rad for long; this test is on the tray only.
    s.object.initial_position = [0.0, 0.0]
    t, tilts, _, _, _ = _simulate_gimbal(s, commands, 1.2)
    assert _settle_time(t, tilts[:, 0], 0.2, 0.2) < 0.5
    t, tilts, _, _, _ = _simulate_gimbal(s, commands, 2.2)
    assert _settle_time(t, tilts[:, 1], 0.2, 1.2) < 0.5
    assert np.abs(tilts[:, 0][t > 0.7] - 0.2).max() < 0.01  # roll held during pitch


def test_gimbal_sliding_cube_moves_downhill():
    # Pitch 0.15 rad > atan(0.1): the cube (mu 0.1) slides toward +x.
    t, _, p_TO, _, _ = _simulate_gimbal(_gimbal_scenario(), lambda t: [0.0, 0.15], 0.8)
    assert p_TO[-1, 0] > 0.01
    assert abs(p_TO[-1, 1]) < 1e-3



@pytest.mark.parametrize("shape, mu, pitch", CONTACT_CASES)
def test_a_sliding_object_keeps_contact_and_coulomb_friction(shape, mu, pitch):
    # With SAP's approximation (the default before) the cube lost its contacts from ~0.2
    # m/s on and slid with no friction (docs/simulation.md); the identifier read it low.
    s = ApplyScenarioText(_gimbal_scenario(), f"{{object: {{shape: {shape}, friction: {mu}}}}}")
    run = sliding_contact(s, pitch)
    assert len(run["contacts"]) >= 50, "the object never slid at 0.1 m/s"
    assert (run["contacts"] == RESTING_CONTACTS[shape]).all(), sorted(set(run["contacts"]))
    np.testing.assert_allclose(run["braking"] / run["normal"], mu, rtol=0.02)
    # The identifier's sliding regression reads the same coefficient from the motion alone.
    assert identified_friction(s, run["states"], run["period"]) == pytest.approx(mu, rel=0.03)


def test_bench_contact_figures_follow_from_the_sliding_runs():
    scenario = Scenario()
    result = bench_contact(scenario, approximations=("lagged",),
                           cases=(("cube", 0.2, 0.3), ("cylinder", 0.1, 0.2)))
    for key, (shape, mu, pitch) in (("lagged_cube_mu020", CONTACT_CASES[0]),
                                    ("lagged_cylinder_mu010", ("cylinder", 0.1, 0.2))):
        run = sliding_contact(ApplyScenarioText(scenario, ScenarioOverlay({
            "station": "gimbal", "object": {"shape": shape, "size": SHAPE_SIZES[shape][0],
                                            "length": SHAPE_SIZES[shape][1],
                                            "friction": mu}})), pitch)
        assert result[f"{key}_sliding_samples"] == len(run["contacts"]) >= 50
        assert result[f"{key}_contact_lost_fraction"] == 0.0
        assert result[f"{key}_airborne_fraction"] == 0.0
        assert result[f"{key}_normal_per_weight"] == pytest.approx(
            run["normal"].sum() / run["weight"].sum())
        assert result[f"{key}_friction_per_mu"] == pytest.approx(
            run["braking"].sum() / (mu * run["normal"].sum()))
        assert result[f"{key}_identified_per_mu"] == pytest.approx(1.0, abs=0.03)
    assert set(result) == {f"{key}_{name}" for key in ("lagged_cube_mu020",
                                                       "lagged_cylinder_mu010")
                           for name in ("sliding_samples", "contact_lost_fraction",
                                        "airborne_fraction", "normal_per_weight",
                                        "friction_per_mu", "identified_per_mu")} | {"time_step"}
