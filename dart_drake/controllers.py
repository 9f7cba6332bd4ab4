"""What each controller of the closed loop is given, derived from the scenario.

`MakeMpcModel` is the object model the MPC of a method optimises over (physics for PMPC,
physics plus the RLS residual for RMPC, or physics alone with its friction identified online
when ``friction_rls.enabled``, the learned psi model for LMPC); `mpc_config`,
`rls_config` and `noise_seed` are the MPC, RLS and estimator settings at the loop's timing.
`MakeClosedLoop` builds the loop from these; benchmarks and tests use them to build one
controller alone. `policy_file` is the LMPC policy the scenario names.
"""

import dataclasses as dc
from pathlib import Path

import numpy as np

from dart_drake.dynamics.learned import LearnedObjectTrayModel
from dart_drake.dynamics.physics import PhysicsModelConfig, PhysicsObjectTrayModel
from dart_drake.dynamics.residual import ResidualObjectTrayModel
from dart_drake.names import METHODS
from dart_drake.parser import PACKAGE_URL_PREFIX, resolve_package_url
from dart_drake.scenario import ConfigError, Scenario, reachable_half_extents


def noise_seed(scenario: Scenario) -> int:
    """The estimator's noise seed for this episode: from (scenario.seed, estimator.seed)."""
    state = np.random.SeedSequence([int(scenario.seed), int(scenario.estimator.seed)])
    return int(state.generate_state(1)[0])


def estimate_is_inexact(scenario: Scenario) -> bool:
    """Whether the estimator adds noise or delay (the loop then also logs the true state)."""
    e = scenario.estimator
    return e.position_noise > 0 or e.velocity_noise > 0 or e.delay_steps > 0


def starts_from_nominal(scenario: Scenario, method: str) -> bool:
    """Whether `method`'s model starts from ``model.nominal_friction`` rather than the
    object's friction: pmpc_nominal always, rmpc and lmpc under the "paper" protocol."""
    return method == "pmpc_nominal" or (scenario.model.protocol == "paper"
                                        and method in ("rmpc", "lmpc"))


def nominal_model_config(scenario: Scenario, method: str = "pmpc"):
    """`method`'s physics model configuration: the object's spec with the scenario's model
    settings and mismatch factors applied (``scenario.model``); the friction is
    ``model.nominal_friction`` where `starts_from_nominal`, else ``model.friction`` if set,
    else the object's (times ``model.friction_scale`` in every case)."""
    obj = scenario.object
    m = scenario.model
    fields = {f.name for f in dc.fields(PhysicsModelConfig)}
    base = {k: v for k, v in dc.asdict(m).items() if k in fields}
    if starts_from_nominal(scenario, method):
        friction = m.nominal_friction
    else:
        friction = obj.friction if m.friction is None else m.friction
    base.update(shape=obj.shape, mass=obj.mass * m.mass_scale,
                friction=friction * m.friction_scale,
                tray_half_thickness=scenario.tray.top_height())
    if obj.shape == "cube":
        base["cube_edge"] = obj.size
    elif obj.shape == "sphere":
        base["sphere_radius"] = obj.size
    else:
        base.update(cylinder_radius=obj.size, cylinder_length=obj.length)
    return PhysicsModelConfig(**base)


def rls_config(scenario: Scenario):
    """The RMPC estimator's configuration in the closed loop: ``scenario.rls`` at the plant
    rate, with the command lag of the loop's timing. The RLS differences the estimator's
    samples; the estimator is itself a sampled system, so the state it publishes lags the
    command that drove it by one period more than a direct plant output would, plus its
    ``delay_steps``."""
    return dc.replace(scenario.rls, period=scenario.plant_config.time_step,
                      command_lag=2 + scenario.estimator.delay_steps)


def friction_rls_config(scenario: Scenario):
    """The friction identifier's configuration in the closed loop: ``scenario.friction_rls``
    at the plant rate with the loop's command lag (as `rls_config`)."""
    return dc.replace(scenario.friction_rls, period=scenario.plant_config.time_step,
                      command_lag=2 + scenario.estimator.delay_steps)


def mpc_config(scenario: Scenario):
    """The MPC's configuration in the closed loop: ``scenario.mpc`` with an empty
    ``position_limit`` filled in from the area the object can occupy on the tray
    (`reachable_half_extents`) less ``edge_margin``, never below 1 mm."""
    config = scenario.mpc
    if config.position_limit or config.position_limit_weight <= 0:
        return config
    limit = [max(1e-3, h - config.edge_margin) for h in reachable_half_extents(scenario)]
    return dc.replace(config, position_limit=limit)


def MakeMpcModel(scenario: Scenario, method: str):
    """The object model the MPC optimizes over, for `method`."""
    if method not in METHODS:
        raise ConfigError(f"method must be one of {METHODS}, got {method!r}")
    nominal = PhysicsObjectTrayModel(nominal_model_config(scenario, method))
    if method in ("pmpc", "pmpc_nominal"):
        return nominal
    if method == "rmpc":
        if scenario.friction_rls.enabled:
            # The friction identifier sets the physics model's own mu (its parameter port).
            return nominal
        if scenario.rls_model.friction_law:
            nominal = PhysicsObjectTrayModel(dc.replace(
                nominal_model_config(scenario, method),
                friction_law=scenario.rls_model.friction_law))
        # The nominal part is fixed inside the residual model, so it gets the friction
        # smoothing the MPC step can integrate here, once (the MPC applies
        # parameters_for_step only to the parameter port, i.e. to z). The RLS then learns
        # the residual of exactly the model the MPC predicts with.
        theta = nominal.parameters_for_step(nominal.nominal_parameters(),
                                            scenario.mpc.time_step, scenario.mpc.integrator)
        return ResidualObjectTrayModel(nominal, scenario.rls_model, nominal_parameters=theta)
    return LearnedObjectTrayModel(nominal_model_config(scenario, method), scenario.learned_model)


def MakeMpcPlanModel(scenario: Scenario, model):
    """The model the MPC plans with: `model` (`MakeMpcModel`), with the tilt shaper's
    limits on its servo when ``model.servo_limits`` (the estimators and the adapter keep
    `model` itself: they invert its linear servo)."""
    if not scenario.model.servo_limits:
        return model
    return model.with_servo_limits(scenario.tilt_shaper.rate_limit,
                                   scenario.tilt_shaper.accel_limit)


#: ``ppo_adapter.policy`` value that runs `IdentifierTeacher` (no file): the policy that
#: follows the friction identifier, PPO's starting point.
TEACHER_POLICY = "teacher:identifier"


def resolve_policy(value: str, field: str = "ppo_adapter.policy") -> Path | None:
    """The policy file `value` names: a ``package://dart_drake/...`` URL or a path; None for
    `TEACHER_POLICY`.

    Raises:
        ConfigError: naming `field` and `value` when it names no file.
    """
    if value == TEACHER_POLICY:
        return None
    if value.startswith("package://"):
        try:
            path = resolve_package_url(value)
        except ValueError as e:
            raise ConfigError(f"{field} {value!r}: {e}") from None
        where = f" ({path})"
    else:
        path, where = Path(value).expanduser(), ""
    if not path.is_file():
        raise ConfigError(f"{field} {value!r}: no such policy file{where} (give a "
                          f"{PACKAGE_URL_PREFIX}... URL or a path to a file `dart-drake "
                          f"train` wrote)")
    return path


def policy_file(scenario: Scenario) -> Path | None:
    """The LMPC policy file ``scenario.ppo_adapter.policy`` names (`resolve_policy`)."""
    return resolve_policy(scenario.ppo_adapter.policy)
