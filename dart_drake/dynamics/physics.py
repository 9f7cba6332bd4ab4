"""Physics-based object-on-tray model (the paper's PMPC).

State, frames and the tilt servo are those of :mod:`dart_drake.dynamics.base`. The object is
a rigid body resting on the tray's top face (0.005 m above the T origin); its centre of mass
sits at p_TO = (x, y, h) with h = 0.005 + (half-height of the object): cube edge/2, sphere
radius, cylinder radius (the cylinder lies on its side with its axis along Tx, so it rolls in
y and slides in x). Mass cancels out of every equation below (all forces scale with it); it is
kept in the config for documentation and validation only.

Specific forces (per unit mass) in T
------------------------------------
Effective gravity: gravity plus the fictitious forces of the rotating tray frame (origin fixed
at the tray CoM), with w = w_WT_T and alpha = alpha_WT_T from the tilt state and the servo
acceleration (see base.py), r = p_TO = (x, y, h), v = (vx, vy, 0):

    g_eff = g_T - alpha x r - w x (w x r) - 2 w x v            (Euler, centrifugal, Coriolis)
    n     = -g_eff_z                                            (normal force / m; > 0 in contact)
    g_t   = (g_eff_x, g_eff_y)                                  (tangential drive)

Sliding (cube on both axes, cylinder along its axis x): a = g_t - f - B v with the friction
f of `sliding_friction`: Coulomb friction with a Stribeck curve (Armstrong-Helouvry), limit
R = mu n [1 + (r_s - 1) exp(-s / v_s)] with s = sqrt(v^2 + delta^2) a smooth |v| (delta =
``speed_smoothing``), along the velocity (``friction_direction = "isotropic"``, as Drake's
contact solvers model it, so a diagonal slide is not braked sqrt(2) times harder than an
axial one) or per axis as the paper writes it (``"per_axis"``). ``friction_law`` picks how
it is regularised at rest: "stiction" (the default) holds an object whose drive is below
the limit; "tanh" (the paper's, R tanh(v / eps)) vanishes at v = 0, so such an object creeps
at v* = eps atanh(tan(theta) / mu) instead of sticking, and an MPC planning on it expects a
small tilt to finish a move that stiction stops (measured in docs/mpc.md).

Rolling without slipping, I = k m rho^2 about the contact line/point, rho = h - 0.005 the
distance from the CoM to the contact (k = 2/5 solid sphere, 1/2 solid cylinder). Combining the
translational equation in T with the body's rotational equation and the no-slip condition
v = rho (w_OT) x Tz gives

    sphere (both axes):   a = [g_t + k rho (-alpha_y, alpha_x) + k w_z (vy, -vx)] / (1 + k) - B v
    cylinder (y only):    a_y = (g_t_y + k rho alpha_x) / (1 + k) - B vy

(on a static tray: 5/7 g sin(theta) for the sphere, 2/3 g sin(theta) for the cylinder). The
sphere assumes no spin about the tray normal relative to the tray; both assume the contact
never slips, i.e. k/(1+k) |g_t| <= mu n; B acts as a viscous rolling resistance.

Parameter vector (same names and order for every shape, so adapters and regressors can be
shape-agnostic; an entry a shape does not use has zero sensitivity and is documented so):

    mu              Coulomb friction coefficient            (cube, cylinder x)
    stiction_ratio  F_s / F_c                               (cube, cylinder x)
    stribeck_velocity v_s, m/s                              (cube, cylinder x)
    viscous_damping B, 1/s                                  (all)
    tanh_eps        eps, m/s                                (cube, cylinder x)
    rolling_inertia k, I = k m rho^2                        (sphere, cylinder y)
    heading         psi, rad: the cylinder's axis along (cos psi, sin psi) in T; only with
                    ``PhysicsModelConfig.cylinder_heading`` (cylinder)
"""

import dataclasses
import math

import numpy as np
from pydrake.math import cos, exp, sin, sqrt, tanh

from dart_drake.dynamics.base import (
    ObjectTrayModel,
    ParameterSpec,
    as_scalars,
    gravity_in_tray,
    inertial_acceleration,
    tray_angular_acceleration,
    tray_angular_velocity,
)
from dart_drake.names import SHAPES

FRICTION_DIRECTIONS = ("isotropic", "per_axis")
FRICTION_LAWS = ("stiction", "tanh")
#: Width over which `sliding_friction` takes the positive part of the normal force, m/s^2.
NORMAL_FORCE_SMOOTHING = 0.1
#: Height of the tray's top face above the T origin (half of the 0.01 m thickness): the
#: default of ``PhysicsModelConfig.tray_half_thickness`` (the closed loop sets the scenario's).
TRAY_HALF_THICKNESS = 0.005
#: Rolling inertia factor k (I = k m rho^2) of a solid body of each shape.
SOLID_ROLLING_INERTIA = {"cube": 0.0, "cylinder": 0.5, "sphere": 0.4}


@dataclasses.dataclass
class PhysicsModelConfig:
    """Configuration of :class:`PhysicsObjectTrayModel` (loadable with ``yaml_load_typed``).

    Attributes:
        shape: "cube", "cylinder" (lying on its side, axis along Tx) or "sphere".
        mass: Object mass, kg (cancels out of the dynamics; validated only).
        friction: Coulomb friction coefficient mu between object and tray (nominal ``mu``).
        cube_edge: Cube edge length, m.
        sphere_radius: Sphere radius, m.
        cylinder_radius: Cylinder radius, m.
        cylinder_length: Cylinder length, m (along Tx; does not enter the dynamics).
        gravity: Magnitude of gravity, m/s^2.
        servo_natural_frequency: wn of the tilt servo, rad/s.
        servo_damping_ratio: zeta of the tilt servo.
        stiction_ratio: Nominal F_s / F_c (1 = no Stribeck peak, which is what Drake's
            contact solvers model; the paper's Stribeck curve needs > 1).
        stribeck_velocity: Nominal Stribeck velocity v_s, m/s.
        viscous_damping: Nominal viscous coefficient B, 1/s (force / (mass velocity)).
        tanh_eps: Nominal tanh smoothing velocity eps, m/s. Friction rises over ~eps, so its
            slope ~ mu g / eps must stay integrable by the MPC step (see ``TrayTiltMpc``).
        friction_direction: "isotropic" or "per_axis" (see the module docstring).
        friction_law: "stiction" (the default: regularised so that a drive below the
            friction limit holds the object) or "tanh" (the paper's tanh(v / eps)); see
            `sliding_friction`.
        speed_smoothing: delta in s = sqrt(v^2 + delta^2), m/s.
        tray_half_thickness: Height of the tray's top face above the T origin, m.
        cylinder_heading: The model gets a seventh parameter, ``heading`` (psi, rad from
            Tx, nominal 0): a cylinder's axis lies along (cos psi, sin psi) in T, so it
            slides along that axis and rolls across it (the equations below in the
            axis' frame). The MPC sets it from its ``object_heading`` input: the plant's
            cylinder turns about the tray normal in its first transit, and a turned
            cylinder rolls where the axis-along-Tx model says it slides (docs/mpc.md).
            Zero sensitivity for cubes and spheres. False (the default): six parameters,
            the axis along Tx.
    """

    shape: str = "cube"
    mass: float = 1.0
    friction: float = 0.1
    cube_edge: float = 0.05
    sphere_radius: float = 0.025
    cylinder_radius: float = 0.025
    cylinder_length: float = 0.05
    gravity: float = 9.81
    servo_natural_frequency: float = 25.0
    servo_damping_ratio: float = 0.9
    stiction_ratio: float = 1.0
    stribeck_velocity: float = 0.01
    viscous_damping: float = 0.0
    tanh_eps: float = 0.02
    friction_direction: str = "isotropic"
    friction_law: str = "stiction"
    speed_smoothing: float = 1e-3
    tray_half_thickness: float = TRAY_HALF_THICKNESS
    cylinder_heading: bool = False

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Checks every field.

        Raises:
            ValueError: naming the offending field and its value.
        """
        if self.shape not in SHAPES:
            raise ValueError(
                f"PhysicsModelConfig.shape must be one of {SHAPES}, got {self.shape!r}")
        if self.friction_law not in FRICTION_LAWS:
            raise ValueError(f"PhysicsModelConfig.friction_law must be one of {FRICTION_LAWS}, "
                             f"got {self.friction_law!r}")
        if self.friction_direction not in FRICTION_DIRECTIONS:
            raise ValueError(
                "PhysicsModelConfig.friction_direction must be one of "
                f"{FRICTION_DIRECTIONS}, got {self.friction_direction!r}"
            )
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.type is float:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValueError(
                        f"PhysicsModelConfig.{field.name} must be a number, got {value!r}")
                if not math.isfinite(value):
                    raise ValueError(
                        f"PhysicsModelConfig.{field.name} must be finite, got {value!r}")
        positive = ("mass", "cube_edge", "sphere_radius", "cylinder_radius", "cylinder_length",
                    "gravity", "servo_natural_frequency", "servo_damping_ratio",
                    "stribeck_velocity", "tanh_eps", "speed_smoothing", "tray_half_thickness")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(
                    f"PhysicsModelConfig.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("friction", "viscous_damping"):
            if getattr(self, name) < 0:
                raise ValueError(
                    f"PhysicsModelConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if self.stiction_ratio < 1.0:
            raise ValueError(
                f"PhysicsModelConfig.stiction_ratio must be >= 1, got {self.stiction_ratio!r}"
            )

    def contact_radius(self) -> float:
        """Distance rho from the object's CoM to the tray surface, m."""
        return {
            "cube": 0.5 * self.cube_edge,
            "cylinder": self.cylinder_radius,
            "sphere": self.sphere_radius,
        }[self.shape]

    def com_height(self) -> float:
        """Height h of the object's CoM above the T origin, m."""
        return self.tray_half_thickness + self.contact_radius()


def sliding_friction(law: str, direction: str, drive, v, mu, n, stiction_ratio,
                     stribeck_velocity, eps, delta) -> tuple:
    """Friction per unit mass on the sliding axes (one or two), opposing the motion.

    The limit on axis j is the Stribeck curve R_j = mu_j n [1 + (r_s - 1) exp(-s / v_s)],
    with s the (smoothed) speed: |v| for "isotropic" (the friction of a body sliding in a
    plane, as Drake's contact models have it), each axis's own for "per_axis".

    * "tanh" (the paper's): f_j = R_j tanh(v_j / eps) ("per_axis") or R_j (v_j / s)
      tanh(s / eps) ("isotropic"). It vanishes at v = 0, so an object under a drive below
      its limit creeps at about eps atanh(drive / R) instead of sticking.
    * "stiction": f = sigma(q) w with w_j = drive_j + R_j v_j / eps, q = |w / R| and
      sigma(q) = (1 + q^8)^(-1/8) ~ min(1, 1 / q). A drive below the limit is held
      (a = -R v / eps decays the velocity), one above it slides with |f| -> R. Its slope at
      rest, R / eps, is the tanh law's, so the same eps is integrable by the same step.

    Args:
        law: "stiction" or "tanh".
        direction: "isotropic" or "per_axis" (ignored for one axis).
        drive: Tangential specific force on each sliding axis (gravity and fictitious
            forces, without friction), m/s^2.
        v: Velocity on each sliding axis, m/s.
        mu: Friction coefficient per axis.
        n: Normal specific force (> 0 in contact), m/s^2; its positive part counts.
        stiction_ratio, stribeck_velocity, eps, delta: r_s, v_s, eps (m/s) and the speed
            smoothing delta (m/s).
    """
    axes = range(len(v))
    isotropic = direction == "isotropic" and len(v) > 1
    # The normal force enters as its smooth positive part: a state in which the tray pulls
    # on the object (n < 0, lift-off) has no friction rather than a negative one, and the
    # friction stays differentiable where n crosses zero (an optimiser finds such points).
    n = 0.5 * (n + sqrt(n * n + NORMAL_FORCE_SMOOTHING**2))
    if isotropic:
        speed = sqrt(sum(v[j] * v[j] for j in axes) + delta * delta)
        speeds = [speed for _ in axes]
    else:
        speeds = [sqrt(v[j] * v[j] + delta * delta) for j in axes]
    limit = [mu[j] * n * (1.0 + (stiction_ratio - 1.0) * exp(-speeds[j] / stribeck_velocity))
             for j in axes]
    if law == "tanh":
        if isotropic:
            scale = tanh(speeds[0] / eps) / speeds[0]
            return tuple(limit[j] * scale * v[j] for j in axes)
        return tuple(limit[j] * tanh(v[j] / eps) for j in axes)
    w = [drive[j] + limit[j] * v[j] / eps for j in axes]
    # 1e-9 m/s^2 keeps w / R finite for mu = 0 (the friction then vanishes).
    ratio = [w[j] / (limit[j] + 1e-9) for j in axes]
    groups = [list(axes)] if isotropic else [[j] for j in axes]
    friction = [None] * len(v)
    for group in groups:
        q2 = sum(ratio[j] * ratio[j] for j in group) + 1e-12
        q8 = (q2 * q2) * (q2 * q2)
        sigma = (1.0 + q8) ** (-0.125)
        for j in group:
            friction[j] = sigma * w[j]
    return tuple(friction)


def effective_gravity(model: ObjectTrayModel, config: "PhysicsModelConfig", X, u) -> tuple:
    """(g_eff, w, alpha) in T at state X under command u (the module docstring): the specific
    force gravity and the tray's rotation exert on the object's centre of mass, without
    contact forces; (g_eff_x, g_eff_y) is the tangential drive and -g_eff_z the normal force
    per unit mass. Also the tray's angular velocity and acceleration w, alpha."""
    x, y, vx, vy, roll, pitch, roll_rate, pitch_rate = X
    roll_acc, pitch_acc = model.tilt_acceleration(X, u)
    w = tray_angular_velocity(roll, pitch, roll_rate, pitch_rate)
    alpha = tray_angular_acceleration(roll, roll_rate, pitch_rate, roll_acc, pitch_acc)
    g_T = gravity_in_tray(roll, pitch, config.gravity)
    fictitious = inertial_acceleration(w, alpha, (x, y, config.com_height()), (vx, vy, 0.0))
    return [g_T[i] + fictitious[i] for i in range(3)], w, alpha


def tray_object_acceleration(model: ObjectTrayModel, config: "PhysicsModelConfig", X, u, *,
                             mu, stiction_ratio, stribeck_velocity, damping, tanh_eps,
                             rolling_inertia, drive_scale=None, heading=None) -> tuple:
    """(a_x, a_y) of the object on the tray, in T: the equations of the module docstring,
    shared by the physics model and the learned one (which scales the drive and has a
    friction and a damping coefficient per axis).

    Args:
        model: gives the tilt acceleration (its servo) for command `u`.
        config: the shape, its geometry, gravity and the friction law and direction.
        X: the state (8 scalars), u: the command (2).
        mu, damping: (x, y) friction coefficients and viscous coefficients B, 1/s.
        stiction_ratio, stribeck_velocity, tanh_eps, rolling_inertia: r_s, v_s (m/s), eps
            (m/s) and k.
        drive_scale: (s_x, s_y) on the tangential drive, or None for none.
        heading: a cylinder's axis heading psi in T (rad), or None for the axis along Tx.
            The cylinder's equations then hold in its axis' frame C (Cx = (cos psi, sin
            psi)): the drive, v and alpha are turned into C, the sliding friction
            (``mu[0]``, ``damping[0]``) acts along Cx, the roll (``damping[1]``) along Cy,
            and the acceleration is turned back into T.
    """
    c = config
    vx, vy = X[2], X[3]
    g_eff, w, alpha = effective_gravity(model, config, X, u)
    n = -g_eff[2]
    if drive_scale is None:
        drive_x, drive_y = g_eff[0], g_eff[1]
    else:
        drive_x, drive_y = drive_scale[0] * g_eff[0], drive_scale[1] * g_eff[1]
    B_x, B_y = damping
    k = rolling_inertia
    rho = c.contact_radius()
    if c.shape == "sphere":
        ax = (drive_x - k * rho * alpha[1] + k * w[2] * vy) / (1.0 + k) - B_x * vx
        ay = (drive_y + k * rho * alpha[0] - k * w[2] * vx) / (1.0 + k) - B_y * vy
        return ax, ay
    if c.shape == "cylinder" and heading is not None:
        ch, sh = cos(heading), sin(heading)
        drive_s, drive_r = ch * drive_x + sh * drive_y, ch * drive_y - sh * drive_x
        v_s, v_r = ch * vx + sh * vy, ch * vy - sh * vx
        alpha_s = ch * alpha[0] + sh * alpha[1]
        (f_s,) = sliding_friction(c.friction_law, c.friction_direction, (drive_s,), (v_s,),
                                  (mu[0],), n, stiction_ratio, stribeck_velocity, tanh_eps,
                                  c.speed_smoothing)
        a_s = drive_s - f_s - B_x * v_s
        a_r = (drive_r + k * rho * alpha_s) / (1.0 + k) - B_y * v_r
        return ch * a_s - sh * a_r, sh * a_s + ch * a_r
    if c.shape == "cylinder":
        (f_x,) = sliding_friction(c.friction_law, c.friction_direction, (drive_x,), (vx,),
                                  (mu[0],), n, stiction_ratio, stribeck_velocity, tanh_eps,
                                  c.speed_smoothing)
        ax = drive_x - f_x - B_x * vx
        ay = (drive_y + k * rho * alpha[0]) / (1.0 + k) - B_y * vy
        return ax, ay
    # Cube.
    f_x, f_y = sliding_friction(c.friction_law, c.friction_direction, (drive_x, drive_y),
                                (vx, vy), mu, n, stiction_ratio, stribeck_velocity, tanh_eps,
                                c.speed_smoothing)
    return drive_x - f_x - B_x * vx, drive_y - f_y - B_y * vy


class PhysicsObjectTrayModel(ObjectTrayModel):
    """Analytic rigid-body object on the tilting tray (PMPC); equations in the module docstring.

    Args:
        config: Shape, nominal parameters and servo of the model.
    """

    def __init__(self, config: "PhysicsModelConfig | None" = None):
        self._config = dataclasses.replace(config) if config is not None else PhysicsModelConfig()
        self._config.validate()
        super().__init__(self._config.servo_natural_frequency, self._config.servo_damping_ratio)

    @property
    def config(self) -> PhysicsModelConfig:
        """A copy of the model's configuration."""
        return dataclasses.replace(self._config)

    @property
    def shape(self) -> str:
        return self._config.shape

    def parameter_specs(self):
        c = self._config
        k = SOLID_ROLLING_INERTIA[c.shape]
        return (
            ParameterSpec("mu", c.friction, 0.0, max(1.5, c.friction),
                          "Coulomb friction coefficient (cube; cylinder along its axis)"),
            ParameterSpec("stiction_ratio", c.stiction_ratio, 1.0, max(3.0, c.stiction_ratio),
                          "static / Coulomb friction ratio F_s/F_c (cube; cylinder axis)"),
            ParameterSpec("stribeck_velocity", c.stribeck_velocity, 1e-4,
                          max(0.5, c.stribeck_velocity), "Stribeck velocity v_s, m/s"),
            ParameterSpec("viscous_damping", c.viscous_damping, 0.0, max(20.0, c.viscous_damping),
                          "viscous friction / rolling resistance B, 1/s (all shapes)"),
            ParameterSpec("tanh_eps", c.tanh_eps, 1e-4, max(0.5, c.tanh_eps),
                          "tanh smoothing velocity eps, m/s (cube; cylinder axis)"),
            ParameterSpec("rolling_inertia", k, 0.0, 1.0,
                          "rolling inertia factor k, I = k m rho^2 (sphere; cylinder across)"),
        ) + ((ParameterSpec("heading", 0.0, -0.5 * math.pi, 0.5 * math.pi,
                            "a cylinder's axis heading psi in T, rad (cylinder only)"),)
             if c.cylinder_heading else ())

    #: tanh smoothing velocity used by :meth:`smoothed_parameters`, m/s.
    SMOOTHED_TANH_EPS = 0.1

    def smoothed_parameters(self, params):
        """``params`` with the friction smoothed over at least 0.1 m/s: a cold-started
        solve converges in far fewer iterations on the smooth model (docs/tuning.md)."""
        smoothed = np.array(params, dtype=float)
        i = self.parameter_index("tanh_eps")
        smoothed[i] = max(smoothed[i], self.SMOOTHED_TANH_EPS)
        return smoothed

    #: Largest friction slope x step kept by :meth:`parameters_for_step`, per integrator:
    #: RK4 is stable to 2.78 on the negative real axis, (semi-implicit) Euler to 2 but only
    #: free of overshoot (a sign-flipping velocity) to 1.
    MAX_FRICTION_SLOPE_STEP = {"rk4": 2.0, "semi_implicit_euler": 1.0}

    def parameters_for_step(self, params, dt: float, method: str = "rk4"):
        """``params`` with eps raised to r_s mu g dt / c (c = 2 for RK4, 1 for Euler).

        The friction's slope at rest is r_s mu n / eps with n ~ g: a steeper one than the
        step integrates leaves the plan off the goal and slows the solves (docs/tuning.md).
        """
        adjusted = np.array(params, dtype=float)
        mu = adjusted[self.parameter_index("mu")]
        ratio = adjusted[self.parameter_index("stiction_ratio")]
        i = self.parameter_index("tanh_eps")
        slope_step = self.MAX_FRICTION_SLOPE_STEP[method]
        adjusted[i] = max(adjusted[i], ratio * mu * self._config.gravity * dt / slope_step)
        return adjusted

    def object_acceleration(self, X, u, params):
        X = as_scalars(X, 8, "X")
        mu, ratio, v_s, B, eps, k, *heading = self._params(params)
        return tray_object_acceleration(
            self, self._config, X, u, mu=(mu, mu), stiction_ratio=ratio,
            stribeck_velocity=v_s, damping=(B, B), tanh_eps=eps, rolling_inertia=k,
            heading=heading[0] if heading else None)
