"""The closed loop: station -> ObjectStateEstimator -> TrayTiltMpc -> station.

`MakeClosedLoop(scenario, method)` wires the station (whose input is the tilt command: on
``dual_arm`` the `DualArmImpedanceQp` inside it turns that into joint torques) with the
estimator, the MPC and the method's parameter source:

* ``pmpc``: constant nominal physics parameters;
* ``rmpc``: a `ResidualObjectTrayModel` in the MPC with z from the `RlsEstimator`, or
  with ``friction_rls.enabled`` the physics model with mu from the `FrictionRlsEstimator`;
* ``lmpc``: psi from the `PpoParameterAdapter` running a trained policy (with
  ``ppo_adapter.identifier`` beside a `FrictionRlsEstimator` named ``rls`` whose estimate
  the policy observes).

It also logs the signals an `EpisodeLog` holds; `dart_drake.episode.run_episode` runs it.
"""

import dataclasses as dc

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from dart_drake.controllers import (
    TEACHER_POLICY,
    MakeMpcModel,
    MakeMpcPlanModel,
    estimate_is_inexact,
    friction_rls_config,
    mpc_config,
    noise_seed,
    nominal_model_config,
    policy_file,
    rls_config,
)
from dart_drake.dynamics.physics import PhysicsObjectTrayModel
from dart_drake.names import METHODS
from dart_drake.scenario import ConfigError, Scenario
from dart_drake.station import X_TG, MakeTrayStationWithInfo
from dart_drake.systems.faults import MakeMpc
from dart_drake.systems.friction_rls import FrictionRlsEstimator
from dart_drake.systems.goal_schedule import GoalSchedule
from dart_drake.systems.object_heading import ObjectHeadingSensor
from dart_drake.systems.object_push import ObjectPush
from dart_drake.systems.object_state import (
    ObjectStateEstimator,
    ObjectStateEstimatorConfig,
)
from dart_drake.systems.ppo_adapter import IdentifierTeacher, PpoParameterAdapter
from dart_drake.systems.rls import RlsEstimator
from dart_drake.systems.weld_gap import WeldGapSensor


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
                   prebuild_callback=None, log: bool = True) -> ClosedLoop:
    """Builds the closed-loop Diagram for `method` on ``scenario.station``.

    Args:
        scenario: the scenario (validated here).
        method: one of `dart_drake.names.METHODS` ("pmpc", "pmpc_nominal", "rmpc",
            "lmpc"); which model each starts from: `controllers.nominal_model_config`.
        meshcat: optional Meshcat for visualization.
        policy: LMPC only: a policy file or a loaded `PolicyHandle` instead of the one
            the scenario names (``ppo_adapter.policy``, `controllers.policy_file`); the
            command line's ``--policy`` sets that field instead, so logs record it.
        external_action: LMPC only: the adapter takes its action from an exported
            ``action`` input (training) and exports its ``observation``.
        prebuild_callback: called as ``prebuild_callback(builder)`` with the
            DiagramBuilder just before it builds, to add systems beside the loop (found by
            name: ``station``, ``object_state_estimator``, ``mpc``, ``goal`` and the
            parameter source ``nominal_parameters``, ``rls`` or ``ppo_adapter``) and export
            their ports, as `MakeHardwareStation`'s does in manipulation; the training env
            adds its reward this way.
        log: whether to add the 500 Hz loggers (and the sensors only they read: the weld
            gap, and the object heading unless the MPC's model takes it); without them
            ``loggers`` is empty. The training env reads none of them.
    """
    if method not in METHODS:
        raise ConfigError(f"method must be one of {METHODS}, got {method!r}")
    policy_handle = None
    if method == "lmpc" and not external_action:
        # Before anything is built: a missing or corrupt file is reported at once. (Imported
        # here: torch loads only for a loop that runs a policy.)
        from dart_drake.systems.policy import load_policy
        path = policy_file(scenario) if policy is None else policy
        if path is None or (isinstance(path, str) and path == TEACHER_POLICY):
            policy_handle = TEACHER_POLICY  # Made below, once its model exists.
        else:
            policy_handle = load_policy(path)
    builder = DiagramBuilder()
    station, info = MakeTrayStationWithInfo(scenario, meshcat)  # Validates the scenario.
    builder.AddNamedSystem("station", station)
    estimator_config = dc.replace(scenario.estimator,
                                  period=scenario.plant_config.time_step,
                                  seed=noise_seed(scenario))
    estimator = builder.AddNamedSystem("object_state_estimator",
                                       ObjectStateEstimator(estimator_config))
    sensors = [estimator]
    if estimate_is_inexact(scenario):
        # The true state beside the noisy, delayed estimate: metrics are taken on it.
        truth = builder.AddNamedSystem("true_object_state", ObjectStateEstimator(
            ObjectStateEstimatorConfig(period=scenario.plant_config.time_step)))
        sensors.append(truth)
    for sensor in sensors:
        for name in ("tray_pose", "tray_spatial_velocity", "object_pose",
                     "object_spatial_velocity"):
            builder.Connect(station.GetOutputPort(name), sensor.GetInputPort(name))
    model = MakeMpcModel(scenario, method)
    adapter = None
    if method == "lmpc":
        # Before the MPC, whose rollout may compile first: a policy that does not fit the
        # adapter is then the only line the user sees.
        adapter_config = dc.replace(scenario.ppo_adapter,
                                    period=scenario.plant_config.time_step,
                                    use_external_action=external_action)
        if isinstance(policy_handle, str):
            try:
                policy_handle = IdentifierTeacher(model, adapter_config)
            except ValueError as e:
                raise ConfigError(f"ppo_adapter.policy {TEACHER_POLICY!r}: {e}") from None
        adapter = PpoParameterAdapter(model, adapter_config, policy_handle)
    mpc = builder.AddNamedSystem("mpc", MakeMpc(MakeMpcPlanModel(scenario, model),
                                                mpc_config(scenario), scenario.faults))
    builder.Connect(estimator.GetOutputPort("object_state"), mpc.GetInputPort("object_state"))
    if scenario.goals:
        goal = builder.AddNamedSystem("goal", GoalSchedule(scenario.goal, scenario.goals))
    else:
        goal = builder.AddNamedSystem("goal", ConstantVectorSource(np.asarray(scenario.goal)))
    if scenario.push.enabled():
        push = builder.AddNamedSystem("object_push", ObjectPush(
            scenario.push, info.object_body.index(), scenario.plant_config.time_step))
        builder.Connect(station.GetOutputPort("tray_pose"), push.GetInputPort("tray_pose"))
        builder.Connect(push.GetOutputPort("applied_spatial_force"),
                        station.GetInputPort("applied_spatial_force"))
    builder.Connect(goal.get_output_port(0), mpc.GetInputPort("goal"))
    builder.Connect(mpc.GetOutputPort("tilt_command"), station.GetInputPort("tilt_command"))

    identifier = None  # a FrictionRlsEstimator, if the method has one: its estimate is logged
    if method in ("pmpc", "pmpc_nominal"):
        source = builder.AddNamedSystem(
            "nominal_parameters", ConstantVectorSource(model.nominal_parameters()))
        builder.Connect(source.get_output_port(0), mpc.GetInputPort("parameters"))
    elif method == "rmpc":
        if scenario.friction_rls.enabled:
            source = identifier = builder.AddNamedSystem("rls", FrictionRlsEstimator(
                model, friction_rls_config(scenario)))
            builder.Connect(estimator.GetOutputPort("tray_velocity"),
                            source.GetInputPort("tray_velocity"))
        else:
            source = builder.AddNamedSystem("rls", RlsEstimator(model, rls_config(scenario)))
        builder.Connect(estimator.GetOutputPort("object_state"),
                        source.GetInputPort("object_state"))
        builder.Connect(mpc.GetOutputPort("tilt_command"), source.GetInputPort("tilt_command"))
        builder.Connect(source.GetOutputPort("parameters"), mpc.GetInputPort("parameters"))
    else:
        source = builder.AddNamedSystem("ppo_adapter", adapter)
        if external_action:
            builder.ExportInput(source.GetInputPort("action"), "action")
            builder.ExportOutput(source.GetOutputPort("observation"), "observation")
        builder.Connect(estimator.GetOutputPort("object_state"),
                        source.GetInputPort("object_state"))
        builder.Connect(goal.get_output_port(0), source.GetInputPort("goal"))
        builder.Connect(mpc.GetOutputPort("tilt_command"), source.GetInputPort("tilt_command"))
        builder.Connect(source.GetOutputPort("parameters"), mpc.GetInputPort("parameters"))
        if adapter_config.identifier:
            # The friction identifier on the nominal physics model, for the policy to read.
            identifier = builder.AddNamedSystem("rls", FrictionRlsEstimator(
                PhysicsObjectTrayModel(nominal_model_config(scenario, method)),
                friction_rls_config(scenario)))
            builder.Connect(estimator.GetOutputPort("object_state"),
                            identifier.GetInputPort("object_state"))
            builder.Connect(mpc.GetOutputPort("tilt_command"),
                            identifier.GetInputPort("tilt_command"))
            builder.Connect(estimator.GetOutputPort("tray_velocity"),
                            identifier.GetInputPort("tray_velocity"))
            builder.Connect(identifier.GetOutputPort("diagnostics"),
                            source.GetInputPort("friction_identification"))

    builder.ExportOutput(estimator.GetOutputPort("object_state"), "object_state")
    builder.ExportOutput(mpc.GetOutputPort("tilt_command"), "tilt_command")

    loggers = {}
    if log:
        dt = scenario.plant_config.time_step
        loggers = {
            "object_state": LogVectorOutput(estimator.GetOutputPort("object_state"), builder,
                                            dt),
            "tilt_command": LogVectorOutput(mpc.GetOutputPort("tilt_command"), builder, dt),
            "mpc_status": LogVectorOutput(mpc.GetOutputPort("status"), builder, dt),
            "tilt_reference": LogVectorOutput(station.GetOutputPort("tilt_reference"), builder,
                                              dt),
            "parameters": LogVectorOutput(source.get_output_port(0), builder, dt),
            "goal": LogVectorOutput(goal.get_output_port(0), builder, dt),
        }
        if identifier is not None:
            loggers["identifier"] = LogVectorOutput(identifier.GetOutputPort("diagnostics"),
                                                    builder, dt)
        if len(sensors) > 1:
            loggers["true_object_state"] = LogVectorOutput(
                sensors[1].GetOutputPort("object_state"), builder, dt)
        if scenario.station == "dual_arm":
            loggers["joint_torques"] = LogVectorOutput(station.GetOutputPort("joint_torques"),
                                                       builder, dt)
            loggers["qp_status"] = LogVectorOutput(station.GetOutputPort("qp_status"), builder,
                                                   dt)
            plant = info.plant
            weld_gap = builder.AddNamedSystem("weld_gap", WeldGapSensor(
                plant, plant.GetFrameByName("grasp", info.arm_instances[1]), info.tray_body,
                X_TG(scenario, "right")))
            builder.Connect(station.GetOutputPort("body_poses"),
                            weld_gap.GetInputPort("body_poses"))
            loggers["weld_gap"] = LogVectorOutput(weld_gap.GetOutputPort("weld_gap"), builder,
                                                  dt)
        for name, logger in loggers.items():
            logger.set_name(f"log_{name}")
    if scenario.object.shape == "cylinder" and (log or mpc.HasInputPort("object_heading")):
        # Logged: how far the cylinder turns (a model without the heading has its axis
        # along the tray's x); and the MPC's model takes it, when it has the parameter.
        heading = builder.AddNamedSystem("object_heading", ObjectHeadingSensor())
        for name in ("tray_pose", "object_pose"):
            builder.Connect(station.GetOutputPort(name), heading.GetInputPort(name))
        if log:
            loggers["object_heading"] = LogVectorOutput(
                heading.GetOutputPort("object_heading"), builder,
                scenario.plant_config.time_step)
            loggers["object_heading"].set_name("log_object_heading")
        if mpc.HasInputPort("object_heading"):
            builder.Connect(heading.GetOutputPort("object_heading"),
                            mpc.GetInputPort("object_heading"))
    if prebuild_callback is not None:
        prebuild_callback(builder)
    diagram = builder.Build()
    diagram.set_name(f"closed_loop_{method}")
    return ClosedLoop(diagram=diagram, station=station, station_info=info, mpc=mpc,
                      model=model, estimator=estimator, parameter_source=source,
                      loggers=loggers, method=method, scenario=scenario)
