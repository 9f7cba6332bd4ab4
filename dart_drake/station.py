"""The tray stations: `MakeTrayStation(scenario, meshcat=None) -> Diagram` (and
`MakeTrayStationWithInfo`, which adds handles to the plant and bodies).

Two kinds share the tray, the objects and the contact model:

* ``dual_arm``: two torque-actuated xArm7 arms (bases 1.4 m apart, facing each other).
  The tray is welded to the left gripper's ``grasp`` frame (a weld joint) and held by the
  right gripper's ``grasp`` frame through `MultibodyPlant.AddWeldConstraint` (SAP). With
  ``include_controller=True`` (default) the `DualArmImpedanceQp` is inside the station and
  the station takes a tilt command; otherwise it exposes the raw joint actuation.
* ``gimbal``: the tray on a pitch joint then a roll joint about its centre of mass
  (R_WT = RollPitchYaw(roll, pitch, 0)), actuated by the plant's implicit PD controllers
  tracking the same shaped tilt reference. Much cheaper; used for training and most tests.

Exported ports (both kinds unless noted):
  inputs:  ``tilt_command`` (2: roll, pitch rad) [``actuation`` (14) for a bare dual_arm],
  ``applied_spatial_force`` (the plant's; optional, e.g. an `ObjectPush`)
  outputs: ``plant_state``, ``body_poses``, ``body_spatial_velocities``, ``tray_pose``
  (RigidTransform X_WT), ``object_pose`` (X_WO), ``object_spatial_velocity`` (V_WO),
  ``tilt_reference`` (4: shaped roll, pitch, rates), ``contact_results``; dual_arm also
  ``arms_state`` (28: q_L, q_R, v_L, v_R), ``joint_torques`` (14), ``qp_status``;
  gimbal also ``gimbal_state`` (4: roll, pitch, rates).
"""

from __future__ import annotations

import dataclasses as dc
import math
from pathlib import Path

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import AddContactMaterial, Box, ProximityProperties
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    PdControllerGains,
    RevoluteJoint,
    SpatialInertia,
    UnitInertia,
)
from pydrake.solvers import Solve
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Multiplexer

from dart_drake.names import CONTACT_APPROXIMATIONS
from dart_drake.objects import AddObject
from dart_drake.parser import TRAY_URL, XARM7_URL, ConfigureParser
from dart_drake.scenario import ConfigError, Scenario, resting_height
from dart_drake.systems.tilt_reference import TiltShaper

ARM_NAMES = ("left_arm", "right_arm")
NUM_ARM_JOINTS = 7


# --------------------------------------------------------------------------- geometry
def X_WT_nominal(scenario: Scenario) -> RigidTransform:
    """Pose of the tray frame T (its CoM) at zero tilt."""
    return RigidTransform(np.asarray(scenario.tray.center, dtype=float))


def X_WT_of_tilt(scenario: Scenario, roll: float, pitch: float) -> RigidTransform:
    """Tray pose with its CoM fixed and orientation RollPitchYaw(roll, pitch, 0)."""
    return RigidTransform(RollPitchYaw(roll, pitch, 0.0),
                          np.asarray(scenario.tray.center, dtype=float))


def X_TG(scenario: Scenario, side: str) -> RigidTransform:
    """Grasp frame G (the gripper's ``grasp`` frame when holding) in the tray frame T.

    Gripper z points from the arm toward the tray centre, gripper y along the tray normal.
    """
    d = scenario.tray.grasp_offset
    if side == "left":
        R = RotationMatrix(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
        return RigidTransform(R, [-d, 0.0, 0.0])
    if side == "right":
        R = RotationMatrix(np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
        return RigidTransform(R, [d, 0.0, 0.0])
    raise ValueError(f"side must be 'left' or 'right', got {side!r}")


# --------------------------------------------------------------------------- building
def AddArms(plant: MultibodyPlant, scenario: Scenario, parser: Parser | None = None):
    """Adds both xArm7s, welded at their bases. Returns (left, right) model instances."""
    parser = parser or Parser(plant)
    ConfigureParser(parser)
    instances = []
    for name, base in zip(ARM_NAMES, (scenario.left_base, scenario.right_base)):
        parser.SetAutoRenaming(True)
        instance = parser.AddModels(url=XARM7_URL)[0]
        plant.RenameModelInstance(instance, name)
        plant.WeldFrames(plant.world_frame(),
                         plant.GetFrameByName("link_base", instance),
                         base.GetDeterministicValue())
        instances.append(instance)
    return tuple(instances)


def _register_tray_collision(plant: MultibodyPlant, body, scenario: Scenario) -> None:
    props = ProximityProperties()
    mu = scenario.object.friction
    # Drake combines per-geometry friction as 2 mu1 mu2 / (mu1 + mu2): equal values give mu.
    AddContactMaterial(dissipation=scenario.tray.hunt_crossley_dissipation,
                       point_stiffness=None, friction=CoulombFriction(mu, mu),
                       properties=props)
    props.AddProperty("material", "relaxation_time", 0.01)
    plant.RegisterCollisionGeometry(body, RigidTransform(), Box(*scenario.tray.size),
                                    "tray_collision", props)


def AddTray(plant: MultibodyPlant, scenario: Scenario, parser: Parser | None = None):
    """Adds the tray model (with collision geometry using the scenario's friction)."""
    parser = parser or Parser(plant)
    ConfigureParser(parser)
    # The same file, parsed from its text: sdformat takes ~30 ms to load a file and ~3 ms
    # to parse the string (the training env rebuilds the station at every reset). The file
    # names no other file, so nothing resolves relative to it.
    path = parser.package_map().ResolveUrl(TRAY_URL)
    instance = parser.AddModelsFromString(Path(path).read_text(), "sdf")[0]
    body = plant.GetBodyByName("tray", instance)
    _register_tray_collision(plant, body, scenario)
    return instance, body


def X_WO_initial(scenario: Scenario) -> RigidTransform:
    """Initial object pose: resting on the level tray at its initial p_TO."""
    obj = scenario.object
    p_TO = [obj.initial_position[0], obj.initial_position[1], resting_height(scenario)]
    return X_WT_nominal(scenario) @ RigidTransform(RollPitchYaw(0, 0, obj.initial_yaw), p_TO)


def MakeControllerPlant(scenario: Scenario) -> MultibodyPlant:
    """The impedance controller's own model: both arms, each carrying half the tray.

    Each gripper holds a body of half the tray's mass and half its inertia at the tray's
    CoM, so the two open chains' dynamics add up to the closed chain's (the internal
    force between the grasps does no net work on the sum). The object is not modelled.
    The plant is continuous-time (time_step = 0) and finalized.
    """
    plant = MultibodyPlant(0.0)
    left, right = AddArms(plant, scenario)
    tray = scenario.tray
    half = tray.mass / 2
    unit = UnitInertia.SolidBox(*tray.size)
    for side, instance in (("left", left), ("right", right)):
        body = plant.AddRigidBody(f"tray_half_{side}", instance,
                                  SpatialInertia(half, np.zeros(3), unit))
        # X_GT: the tray frame seen from the grasp frame.
        plant.WeldFrames(plant.GetFrameByName("grasp", instance), body.body_frame(),
                         X_TG(scenario, side).inverse())
    plant.Finalize()
    return plant


# Seeds for the posture search: elbow up / forward, wrist straight or flipped.
POSTURE_SEEDS = tuple(
    np.array([0.0, j2, 0.0, j4, j5, j6, j7])
    for j2 in (-0.3, 0.3) for j4 in (0.7, 1.2) for j5 in (0.0,)
    for j6 in (-1.0, 0.6, 1.5) for j7 in (-1.57, 1.57))
# Tilts (roll, pitch) at which a candidate posture must still hold the tray.
POSTURE_CHECK_TILTS = ((0.35, 0.0), (-0.35, 0.0), (0.0, 0.35), (0.0, -0.35))


def _grasp_ik(plant, scenario, X_WT, q_seed, q_cost, lower, upper):
    """IK for both grasp frames at X_WT; returns (success, q)."""
    ik = InverseKinematics(plant, with_joint_limits=False)
    q = ik.q()
    for side, name in (("left", "left_arm"), ("right", "right_arm")):
        instance = plant.GetModelInstanceByName(name)
        X_WG = X_WT @ X_TG(scenario, side)
        frame = plant.GetFrameByName("grasp", instance)
        ik.AddPositionConstraint(frame, np.zeros(3), plant.world_frame(),
                                 X_WG.translation(), X_WG.translation())
        ik.AddOrientationConstraint(frame, RotationMatrix(), plant.world_frame(),
                                    X_WG.rotation(), 0.0)
    prog = ik.get_mutable_prog()
    prog.AddBoundingBoxConstraint(lower, upper, q)
    prog.AddQuadraticErrorCost(np.eye(len(q)), q_cost, q)
    prog.SetInitialGuess(q, q_seed)
    result = Solve(prog)
    return result.is_success(), result.GetSolution(q)


def _polish_grasps(plant, scenario, X_WT, q, iterations: int = 5) -> np.ndarray:
    """Gauss-Newton on both grasp pose errors: removes the IK solver's ~1e-5 residual."""
    from pydrake.multibody.tree import JacobianWrtVariable
    context = plant.CreateDefaultContext()
    q = q.copy()
    for _ in range(iterations):
        plant.SetPositions(context, q)
        rows, errors = [], []
        for side, name in (("left", "left_arm"), ("right", "right_arm")):
            frame = plant.GetFrameByName("grasp", plant.GetModelInstanceByName(name))
            X_WG = frame.CalcPoseInWorld(context)
            X_ref = X_WT @ X_TG(scenario, side)
            rot = (X_ref.rotation() @ X_WG.rotation().inverse()).ToAngleAxis()
            errors.append(np.r_[rot.angle() * rot.axis(),
                                X_ref.translation() - X_WG.translation()])
            rows.append(plant.CalcJacobianSpatialVelocity(
                context, JacobianWrtVariable.kQDot, frame, np.zeros(3),
                plant.world_frame(), plant.world_frame()))
        J, e = np.vstack(rows), np.concatenate(errors)
        if np.linalg.norm(e) < 1e-13:
            break
        q += np.linalg.lstsq(J, e, rcond=None)[0]
    return q


def _finite_range_margin(q, lower, upper) -> float:
    finite = np.isfinite(lower) & np.isfinite(upper) & (upper - lower < 2 * np.pi)
    return float(np.min(np.minimum(q - lower, upper - q)[finite]))


_POSTURE_CACHE: dict = {}


def SolveInitialArmPositions(scenario: Scenario) -> np.ndarray:
    """Solves both arms' joint positions holding the level tray (14: q_L then q_R).

    A multi-start inverse-kinematics search on the controller plant. For each seed
    posture in `POSTURE_SEEDS` (elbow up, wrist straight or flipped), IK puts both grasp
    frames exactly at their poses on the level tray within the joint limits; each solution
    is then re-solved (seeded by itself) with the tray tilted to +-0.35 rad in roll and in
    pitch, and scored by the smallest distance of the finite-range joints (2, 4, 6) to
    their limits over all five tilts. The best-scoring posture with a well-conditioned
    grasp Jacobian wins and is polished with Gauss-Newton steps to machine precision.
    Results are cached per geometry (arm bases, tray centre and grasp offset).

    Raises:
        ConfigError: no posture holds the tray at the scenario's tray centre.
    """
    key = (tuple(np.round(scenario.left_base.GetDeterministicValue().GetAsMatrix4()
                          .ravel(), 12)),
           tuple(np.round(scenario.right_base.GetDeterministicValue().GetAsMatrix4()
                          .ravel(), 12)),
           tuple(scenario.tray.center), scenario.tray.grasp_offset)
    if key in _POSTURE_CACHE:
        return _POSTURE_CACHE[key].copy()
    plant = MakeControllerPlant(scenario)
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    X_WT = X_WT_nominal(scenario)
    best, best_score = None, -np.inf
    seen = []
    for seed in POSTURE_SEEDS:
        q_seed = np.tile(seed, 2)
        ok, q = _grasp_ik(plant, scenario, X_WT, q_seed, q_seed, lower, upper)
        if not ok or any(np.allclose(q, other, atol=1e-2) for other in seen):
            continue
        seen.append(q)
        score = _finite_range_margin(q, lower, upper)
        if score <= best_score:
            continue
        for roll, pitch in POSTURE_CHECK_TILTS:
            ok, q_tilt = _grasp_ik(plant, scenario, X_WT_of_tilt(scenario, roll, pitch), q,
                                   q, lower, upper)
            score = min(score, _finite_range_margin(q_tilt, lower, upper) if ok else -np.inf)
        if score > best_score:
            best, best_score = q, score
    if best is None:
        raise ConfigError(
            "no joint configuration holds the tray at tray.center "
            f"{list(scenario.tray.center)!r} with the given arm bases")
    best = _polish_grasps(plant, scenario, X_WT, best)
    _POSTURE_CACHE[key] = best.copy()
    return best


class BodyPoseSelector(LeafSystem):
    """Selects one body's pose and spatial velocity from the plant's body outputs.

    Input ports: ``body_poses``, ``body_spatial_velocities`` (the plant's).
    Output ports: ``pose`` (RigidTransform X_WB), ``spatial_velocity`` (V_WB).
    """

    def __init__(self, body_index):
        super().__init__()
        self._index = int(body_index)
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", Value([RigidTransform()]))
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities", Value([SpatialVelocity()]))
        self.DeclareAbstractOutputPort(
            "pose", lambda: Value(RigidTransform()),
            lambda c, out: out.set_value(self._poses.Eval(c)[self._index]))
        self.DeclareAbstractOutputPort(
            "spatial_velocity", lambda: Value(SpatialVelocity()),
            lambda c, out: out.set_value(self._velocities.Eval(c)[self._index]))


class TiltServoReference(LeafSystem):
    """The gimbal's reference: the shaped tilt command as the PD desired state.

    Input port: ``tilt_command`` (2: roll, pitch rad).
    State: theta_ref (2), rate_ref (2), updated every `dt`.
    Output port: ``desired_state`` (4: pitch, roll, pitch rate, roll rate — the gimbal's
    joint order) and ``tilt_reference`` (4: roll, pitch, roll rate, pitch rate).
    """

    def __init__(self, roll_shaper: TiltShaper, pitch_shaper: TiltShaper | None = None):
        super().__init__()
        self._shapers = (roll_shaper, pitch_shaper or roll_shaper)
        shaper = roll_shaper
        self._u = self.DeclareVectorInputPort("tilt_command", 2)
        state = self.DeclareDiscreteState(4)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=shaper.dt, offset_sec=0.0,
                                                update=self._update)
        self.DeclareStateOutputPort("tilt_reference", state)
        self.DeclareVectorOutputPort("desired_state", 4, self._desired)

    def _update(self, context, discrete_state):
        x0, x1, r0, r1 = context.get_discrete_state_vector().value().tolist()
        u0, u1 = self._u.Eval(context).tolist()
        if not (math.isfinite(u0) and math.isfinite(u1)):
            u0, u1 = x0, x1  # Hold the current reference on a non-finite command.
        roll, pitch = self._shapers
        th0, r0 = roll.step_axis(x0, r0, u0)
        th1, r1 = pitch.step_axis(x1, r1, u1)
        discrete_state.set_value([th0, th1, r0, r1])

    def _desired(self, context, output):
        x = context.get_discrete_state_vector().value()
        output.SetFromVector([x[1], x[0], x[3], x[2]])


# --------------------------------------------------------------------------- stations
@dc.dataclass
class StationInfo:
    """Handles into a built station (kept beside the Diagram; the plant is owned by it)."""

    plant: MultibodyPlant
    tray_body: object
    object_body: object
    arm_instances: tuple = ()
    q0_arms: np.ndarray | None = None
    controller_plant: MultibodyPlant | None = None


def _plant_config(scenario: Scenario) -> MultibodyPlantConfig:
    config = scenario.plant_config
    if config.discrete_contact_approximation not in CONTACT_APPROXIMATIONS:
        raise ConfigError(
            "plant_config.discrete_contact_approximation must be one of "
            f"{', '.join(CONTACT_APPROXIMATIONS)} "
            "(weld constraints and implicit PD need SAP-family solvers), got "
            f"{config.discrete_contact_approximation!r}")
    return config


def _export_common(builder: DiagramBuilder, plant: MultibodyPlant, scene_graph,
                   tray_body, object_body) -> None:
    plant.set_name("plant")
    builder.ExportOutput(plant.get_state_output_port(), "plant_state")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(plant.get_body_spatial_velocities_output_port(),
                         "body_spatial_velocities")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    # Left unconnected (no external forces) unless a disturbance, e.g. an ObjectPush, is
    # wired in.
    builder.ExportInput(plant.get_applied_spatial_force_input_port(), "applied_spatial_force")
    for body, prefix in ((tray_body, "tray"), (object_body, "object")):
        selector = builder.AddNamedSystem(f"{prefix}_selector", BodyPoseSelector(body.index()))
        builder.Connect(plant.get_body_poses_output_port(), selector.get_input_port(0))
        builder.Connect(plant.get_body_spatial_velocities_output_port(),
                        selector.get_input_port(1))
        builder.ExportOutput(selector.GetOutputPort("pose"), f"{prefix}_pose")
        builder.ExportOutput(selector.GetOutputPort("spatial_velocity"),
                             f"{prefix}_spatial_velocity")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")


def _add_visualization(builder, scene_graph, meshcat):
    if meshcat is None:
        return
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role
    MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                   MeshcatVisualizerParams(role=Role.kIllustration))


def _build_dual_arm(scenario: Scenario, meshcat, include_controller: bool):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(_plant_config(scenario), builder)
    left, right = AddArms(plant, scenario)
    _, tray_body = AddTray(plant, scenario)
    X_TG_L, X_TG_R = X_TG(scenario, "left"), X_TG(scenario, "right")
    plant.WeldFrames(plant.GetFrameByName("grasp", left), tray_body.body_frame(),
                     X_TG_L.inverse())
    grasp_R = plant.GetFrameByName("grasp", right)
    plant.AddWeldConstraint(grasp_R.body(), grasp_R.GetFixedPoseInBodyFrame(),
                            tray_body, X_TG_R)
    object_body = AddObject(plant, scenario.object)
    plant.Finalize()
    q0 = SolveInitialArmPositions(scenario)
    for instance, q in ((left, q0[:7]), (right, q0[7:])):
        plant.SetDefaultPositions(instance, q)
    plant.SetDefaultFloatingBaseBodyPose(object_body, X_WO_initial(scenario))
    _export_common(builder, plant, scene_graph, tray_body, object_body)

    # Arms' state in the controller's order: q_L, q_R, v_L, v_R.
    mux = builder.AddNamedSystem("arms_state_mux", Multiplexer([7, 7, 7, 7]))
    demux_l = plant.get_state_output_port(left)
    demux_r = plant.get_state_output_port(right)
    from pydrake.systems.primitives import Demultiplexer
    for i, port in enumerate((demux_l, demux_r)):
        demux = builder.AddNamedSystem(f"{ARM_NAMES[i]}_state_split",
                                       Demultiplexer([7, 7]))
        builder.Connect(port, demux.get_input_port(0))
        builder.Connect(demux.get_output_port(0), mux.get_input_port(i))
        builder.Connect(demux.get_output_port(1), mux.get_input_port(2 + i))
    builder.ExportOutput(mux.get_output_port(0), "arms_state")

    controller_plant = None
    if include_controller:
        from dart_drake.systems.impedance_qp import DualArmImpedanceQp
        controller_plant = MakeControllerPlant(scenario)
        qp = builder.AddNamedSystem("impedance_qp", DualArmImpedanceQp(
            controller_plant, scenario.impedance_qp, X_WT_nominal=X_WT_nominal(scenario),
            X_TG_left=X_TG_L, X_TG_right=X_TG_R, q_nominal=q0,
            shaper_config=scenario.tilt_shaper))
        builder.Connect(mux.get_output_port(0), qp.GetInputPort("arms_state"))
        builder.ExportInput(qp.GetInputPort("tilt_command"), "tilt_command")
        torques = qp.GetOutputPort("joint_torques")
        split = builder.AddNamedSystem("torque_split", Demultiplexer([7, 7]))
        builder.Connect(torques, split.get_input_port(0))
        builder.Connect(split.get_output_port(0), plant.get_actuation_input_port(left))
        builder.Connect(split.get_output_port(1), plant.get_actuation_input_port(right))
        builder.ExportOutput(torques, "joint_torques")
        builder.ExportOutput(qp.GetOutputPort("status"), "qp_status")
        builder.ExportOutput(qp.GetOutputPort("tilt_reference"), "tilt_reference")
    else:
        builder.ExportInput(plant.get_actuation_input_port(), "actuation")
    _add_visualization(builder, scene_graph, meshcat)
    diagram = builder.Build()
    diagram.set_name("dual_arm_station")
    info = StationInfo(plant=plant, tray_body=tray_body, object_body=object_body,
                       arm_instances=(left, right), q0_arms=q0,
                       controller_plant=controller_plant)
    return diagram, info


def _build_gimbal(scenario: Scenario, meshcat):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(_plant_config(scenario), builder)
    instance, tray_body = AddTray(plant, scenario)
    # world -> pitch (about world y) -> gimbal link -> roll (about its x) -> tray.
    gimbal_link = plant.AddRigidBody("gimbal_link", instance, SpatialInertia(
        1e-3, np.zeros(3), UnitInertia.SolidSphere(0.01)))
    center = plant.AddFrame(FixedOffsetFrame("gimbal_center", plant.world_frame(),
                                             X_WT_nominal(scenario)))
    pitch = plant.AddJoint(RevoluteJoint("pitch", center, gimbal_link.body_frame(),
                                         [0.0, 1.0, 0.0]))
    roll = plant.AddJoint(RevoluteJoint("roll", gimbal_link.body_frame(),
                                        tray_body.body_frame(), [1.0, 0.0, 0.0]))
    gains = PdControllerGains(p=scenario.gimbal.kp, d=scenario.gimbal.kd)
    for joint in (pitch, roll):
        actuator = plant.AddJointActuator(f"{joint.name()}_actuator", joint, 1e4)
        actuator.set_controller_gains(gains)
    object_body = AddObject(plant, scenario.object)
    plant.Finalize()
    plant.SetDefaultFloatingBaseBodyPose(object_body, X_WO_initial(scenario))
    _export_common(builder, plant, scene_graph, tray_body, object_body)
    dt = scenario.plant_config.time_step
    g = scenario.gimbal
    roll = TiltShaper(dc.replace(scenario.tilt_shaper, wn=g.roll_wn, zeta=g.roll_zeta), dt)
    pitch = TiltShaper(dc.replace(scenario.tilt_shaper, wn=g.pitch_wn, zeta=g.pitch_zeta), dt)
    servo = builder.AddNamedSystem("tilt_servo", TiltServoReference(roll, pitch))
    builder.Connect(servo.GetOutputPort("desired_state"),
                    plant.get_desired_state_input_port(instance))
    builder.Connect(_zeros(builder, 2).get_output_port(0),
                    plant.get_actuation_input_port(instance))
    builder.ExportInput(servo.GetInputPort("tilt_command"), "tilt_command")
    builder.ExportOutput(servo.GetOutputPort("tilt_reference"), "tilt_reference")
    builder.ExportOutput(plant.get_state_output_port(instance), "gimbal_state")
    _add_visualization(builder, scene_graph, meshcat)
    diagram = builder.Build()
    diagram.set_name("gimbal_station")
    info = StationInfo(plant=plant, tray_body=tray_body, object_body=object_body,
                       arm_instances=(instance,))
    return diagram, info


def _zeros(builder, n):
    from pydrake.systems.primitives import ConstantVectorSource
    return builder.AddNamedSystem(f"zero_feedforward_{n}", ConstantVectorSource(np.zeros(n)))


def MakeTrayStation(scenario: Scenario, meshcat=None, *,
                    include_controller: bool = True) -> Diagram:
    """Builds the station named by ``scenario.station`` (validated here).

    Args:
        scenario: the scenario.
        meshcat: optional Meshcat instance for visualization.
        include_controller: dual_arm only: put the impedance QP inside the station (its
            input is then ``tilt_command``); otherwise expose ``actuation``.
    """
    return MakeTrayStationWithInfo(scenario, meshcat, include_controller=include_controller)[0]


def MakeTrayStationWithInfo(scenario: Scenario, meshcat=None, *,
                            include_controller: bool = True) -> tuple[Diagram, StationInfo]:
    """`MakeTrayStation`, and a `StationInfo` with handles to the plant and bodies inside
    the Diagram (what the closed loop wires to)."""
    scenario.validate()
    if scenario.station == "dual_arm":
        return _build_dual_arm(scenario, meshcat, include_controller)
    return _build_gimbal(scenario, meshcat)
