"""The tray stations: `MakeTrayStation(scenario, meshcat=None) -> Diagram`.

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
  inputs:  ``tilt_command`` (2: roll, pitch rad) [``actuation`` (14) for a bare dual_arm]
  outputs: ``plant_state``, ``body_poses``, ``body_spatial_velocities``, ``tray_pose``
  (RigidTransform X_WT), ``object_pose`` (X_WO), ``object_spatial_velocity`` (V_WO),
  ``tilt_reference`` (4: shaped roll, pitch, rates), ``contact_results``; dual_arm also
  ``arms_state`` (28: q_L, q_R, v_L, v_R), ``joint_torques`` (14), ``qp_status``;
  gimbal also ``gimbal_state`` (4: roll, pitch, rates).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.common.value import Value
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (AddMultibodyPlant, MultibodyPlant,
                                     MultibodyPlantConfig)
from pydrake.multibody.tree import (FixedOffsetFrame, PdControllerGains, RevoluteJoint,
                                    SpatialInertia, UnitInertia)
from pydrake.geometry import AddContactMaterial, Box, ProximityProperties
from pydrake.multibody.plant import CoulombFriction
from pydrake.solvers import Solve
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem, BasicVector
from pydrake.systems.primitives import Multiplexer

from dart_drake.objects import AddObject, ConfigError
from dart_drake.parser import TRAY_URL, XARM7_URL, ConfigureParser
from dart_drake.scenario import Scenario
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
    AddContactMaterial(dissipation=None, point_stiffness=None,
                       friction=CoulombFriction(mu, mu), properties=props)
    props.AddProperty("material", "relaxation_time", 0.01)
    plant.RegisterCollisionGeometry(body, RigidTransform(), Box(*scenario.tray.size),
                                    "tray_collision", props)


def AddTray(plant: MultibodyPlant, scenario: Scenario, parser: Parser | None = None):
    """Adds the tray model (with collision geometry using the scenario's friction)."""
    parser = parser or Parser(plant)
    ConfigureParser(parser)
    instance = parser.AddModels(url=TRAY_URL)[0]
    body = plant.GetBodyByName("tray", instance)
    _register_tray_collision(plant, body, scenario)
    return instance, body


def X_WO_initial(scenario: Scenario) -> RigidTransform:
    """Initial object pose: resting on the level tray at its initial p_TO."""
    obj = scenario.object
    z = scenario.tray.size[2] / 2 + obj.half_height()
    p_TO = [obj.initial_position[0], obj.initial_position[1], z]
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


def SolveInitialArmPositions(scenario: Scenario) -> np.ndarray:
    """Solves both arms' joint positions holding the level tray (14: q_L then q_R).

    Inverse kinematics on the controller plant: each grasp frame exactly at its pose on
    the level tray, joint limits with a margin, and a posture cost toward an elbow-up,
    wrist-bent configuration that keeps the arm away from singularities and limits.
    """
    plant = MakeControllerPlant(scenario)
    ik = InverseKinematics(plant, with_joint_limits=True)
    X_WT = X_WT_nominal(scenario)
    q = ik.q()
    for side, name in (("left", "left_arm"), ("right", "right_arm")):
        instance = plant.GetModelInstanceByName(name)
        X_WG = X_WT @ X_TG(scenario, side)
        frame = plant.GetFrameByName("grasp", instance)
        ik.AddPositionConstraint(frame, np.zeros(3), plant.world_frame(),
                                 X_WG.translation(), X_WG.translation())
        ik.AddOrientationConstraint(frame, RotationMatrix(), plant.world_frame(),
                                    X_WG.rotation(), 0.0)
    margin = scenario.impedance_qp.position_margin * 5
    lower = plant.GetPositionLowerLimits() + margin
    upper = plant.GetPositionUpperLimits() - margin
    prog = ik.get_mutable_prog()
    prog.AddBoundingBoxConstraint(lower, upper, q)
    q_nominal = np.tile(NOMINAL_POSTURE, 2)
    prog.AddQuadraticErrorCost(np.eye(len(q)), q_nominal, q)
    prog.SetInitialGuess(q, q_nominal)
    result = Solve(prog)
    if not result.is_success():
        raise ConfigError(
            "no joint configuration holds the tray at tray.center "
            f"{list(scenario.tray.center)!r} with the given arm bases "
            f"({result.get_solution_result()})")
    return result.GetSolution(q)


# Elbow up, forearm level, wrist bent so the gripper points forward.
NOMINAL_POSTURE = np.array([0.0, -0.3, 0.0, 1.2, 0.0, 1.5, 0.0])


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

    def __init__(self, shaper: TiltShaper):
        super().__init__()
        self._shaper = shaper
        self._u = self.DeclareVectorInputPort("tilt_command", 2)
        state = self.DeclareDiscreteState(4)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=shaper.dt, offset_sec=0.0,
                                                update=self._update)
        self.DeclareStateOutputPort("tilt_reference", state)
        self.DeclareVectorOutputPort("desired_state", 4, self._desired)

    def _update(self, context, discrete_state):
        x = context.get_discrete_state_vector().value()
        u = np.asarray(self._u.Eval(context))
        if not np.all(np.isfinite(u)):
            u = x[:2]  # Hold the current reference on a non-finite command.
        theta, rate, _ = self._shaper.step(x[:2], x[2:], u)
        discrete_state.set_value(np.concatenate([theta, rate]))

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
    if config.time_step <= 0:
        raise ConfigError(f"plant_config.time_step must be > 0, got {config.time_step}")
    if config.discrete_contact_approximation not in ("sap", "similar", "lagged"):
        raise ConfigError(
            "plant_config.discrete_contact_approximation must be sap, similar or lagged "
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
    shaper = TiltShaper(scenario.tilt_shaper, scenario.plant_config.time_step)
    servo = builder.AddNamedSystem("tilt_servo", TiltServoReference(shaper))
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


def MakeTrayStation(scenario: Scenario, meshcat=None, *, include_controller: bool = True,
                    return_info: bool = False):
    """Builds the station named by ``scenario.station``.

    Args:
        scenario: the (validated) scenario.
        meshcat: optional Meshcat instance for visualization.
        include_controller: dual_arm only: put the impedance QP inside the station (its
            input is then ``tilt_command``); otherwise expose ``actuation``.
        return_info: also return a `StationInfo` with handles to the plant and bodies.

    Returns:
        The Diagram (and the StationInfo when asked).
    """
    scenario.validate()
    if scenario.station == "dual_arm":
        diagram, info = _build_dual_arm(scenario, meshcat, include_controller)
    else:
        diagram, info = _build_gimbal(scenario, meshcat)
    return (diagram, info) if return_info else diagram
