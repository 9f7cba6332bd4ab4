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

Sliding (cube on both axes, cylinder along its axis x): Stribeck friction (Armstrong-Helouvry)

    f(v) = tanh(s/eps) [F_c + (F_s - F_c) exp(-s/v_s)] + B v,   F_c = mu n,  F_s = r_s F_c,
    a    = g_t - f

with s = sqrt(v^2 + delta^2) a smooth |v| (delta = ``speed_smoothing``) so Ipopt sees a C-inf
function. ``friction_direction = "isotropic"`` (the default) applies f along the velocity,
f_vec = (v / s) tanh(s/eps)[...] + B v with s = sqrt(vx^2 + vy^2 + delta^2): Coulomb friction
as Drake's contact solvers model it, so a diagonal slide is not braked sqrt(2) times harder
than an axial one. ``"per_axis"`` applies the scalar law to vx and vy separately, as the paper
writes it. The cylinder slides along one axis only, so the choice does not matter for it.
With the tanh smoothing the friction vanishes at v = 0: an object on a tilt below the friction
angle creeps at v* = eps atanh(tan(theta) / mu) (r_s = 1, B = 0) instead of sticking.

Rolling without slipping, I = k m rho^2 about the contact line/point, rho = h - 0.005 the
distance from the CoM to the contact (k = 2/5 solid sphere, 1/2 solid cylinder). Combining the
translational equation in T with the body's rotational equation and the no-slip condition
v = rho (w_OT) x Tz gives

    sphere (both axes):   a = [g_t + k rho (-alpha_y, alpha_x) + k w_z (vy, -vx)] / (1 + k) - B v
    cylinder (y only):    a_y = (g_t_y + k rho alpha_x) / (1 + k) - B vy

(on a static tray: 5/7 g sin(theta) for the sphere, 2/3 g sin(theta) for the cylinder). The
sphere assumes no spin about the tray normal relative to the tray; both assume the contact
never slips, i.e. k/(1+k) |g_t| <= mu n; B acts as a viscous rolling resistance.

Lifted intermediates: the normal force (as n/g) and the friction forces go through
``ObjectTrayModel.lift``, so an optimiser can make them decision variables (``TrayTiltMpc``
does), which keeps Drake's symbolic Jacobians small. They are chosen O(1) in size: lifting
quantities such as the friction magnitude over the speed (~ mu n / eps at rest) made Ipopt
take steps of ~50 in them and need 5-10x more iterations.

Parameter vector (same names and order for every shape, so adapters and regressors can be
shape-agnostic; an entry a shape does not use has zero sensitivity and is documented so):

    mu              Coulomb friction coefficient            (cube, cylinder x)
    stiction_ratio  F_s / F_c                               (cube, cylinder x)
    stribeck_velocity v_s, m/s                              (cube, cylinder x)
    viscous_damping B, 1/s                                  (all)
    tanh_eps        eps, m/s                                (cube, cylinder x)
    rolling_inertia k, I = k m rho^2                        (sphere, cylinder y)
"""

import dataclasses
import math

import numpy as np
from pydrake.math import exp, sqrt, tanh

from dart_drake.dynamics.base import (
    ObjectTrayModel,
    ParameterSpec,
    as_scalars,
    gravity_in_tray,
    inertial_acceleration,
    tray_angular_acceleration,
    tray_angular_velocity,
)

SHAPES = ("cube", "cylinder", "sphere")
FRICTION_DIRECTIONS = ("isotropic", "per_axis")
#: Height of the tray's top face above the T origin (half of the 0.01 m thickness).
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
        speed_smoothing: delta in s = sqrt(v^2 + delta^2), m/s.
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
    speed_smoothing: float = 1e-3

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
                    "stribeck_velocity", "tanh_eps", "speed_smoothing")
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
        return TRAY_HALF_THICKNESS + self.contact_radius()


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
        )

    #: tanh smoothing velocity used by :meth:`smoothed_parameters`, m/s.
    SMOOTHED_TANH_EPS = 0.1

    def smoothed_parameters(self, params):
        """``params`` with the friction smoothed over at least 0.1 m/s.

        Measured on the default MPC (cube, 1 kg, goal 0.1 m, no warm start): Ipopt needs
        113-114 iterations at mu 0.2-0.3 with eps 0.02, but 8-9 with eps 0.1.
        """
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

        The friction's slope at rest is r_s mu n / eps with n ~ g. Measured: with the default
        MPC (RK4, dt 0.05 s) and mu 0.2, eps 0.02 left cubes 5-20 mm off the goal after 3 s
        and tripled the solve times; eps 0.049 from this rule settles them. The price is a
        model that creeps (v* = eps atanh(tan(theta)/mu)) where the real object sticks.
        """
        adjusted = np.array(params, dtype=float)
        mu = adjusted[self.parameter_index("mu")]
        ratio = adjusted[self.parameter_index("stiction_ratio")]
        i = self.parameter_index("tanh_eps")
        slope_step = self.MAX_FRICTION_SLOPE_STEP[method]
        adjusted[i] = max(adjusted[i], ratio * mu * self._config.gravity * dt / slope_step)
        return adjusted

    def _friction(self, v, n, p, axis: str):
        """Per-axis Stribeck friction per unit mass (without the viscous term)."""
        mu, ratio, v_s, _, eps, _ = p
        delta = self._config.speed_smoothing
        s = sqrt(v * v + delta * delta)
        return self.lift(f"friction_{axis}",
                         tanh(v / eps) * mu * n * (1.0 + (ratio - 1.0) * exp(-s / v_s)))

    def object_acceleration(self, X, u, params):
        c = self._config
        X = as_scalars(X, 8, "X")
        p = self._params(params)
        x, y, vx, vy, roll, pitch, roll_rate, pitch_rate = X
        roll_acc, pitch_acc = self.tilt_acceleration(X, u)
        w = tray_angular_velocity(roll, pitch, roll_rate, pitch_rate)
        alpha = tray_angular_acceleration(roll, roll_rate, pitch_rate, roll_acc, pitch_acc)
        g_T = gravity_in_tray(roll, pitch, c.gravity)
        fictitious = inertial_acceleration(w, alpha, (x, y, c.com_height()), (vx, vy, 0.0))
        g_eff = [g_T[i] + fictitious[i] for i in range(3)]
        n = -g_eff[2]
        B, k = p[3], p[5]
        rho = c.contact_radius()

        if c.shape == "sphere":
            ax = (g_eff[0] - k * rho * alpha[1] + k * w[2] * vy) / (1.0 + k) - B * vx
            ay = (g_eff[1] + k * rho * alpha[0] - k * w[2] * vx) / (1.0 + k) - B * vy
            return ax, ay
        if c.shape == "cylinder":
            n = c.gravity * self.lift("normal_over_g", n / c.gravity)
            ax = g_eff[0] - self._friction(vx, n, p, "x") - B * vx
            ay = (g_eff[1] + k * rho * alpha[0]) / (1.0 + k) - B * vy
            return ax, ay
        # Cube.
        n = c.gravity * self.lift("normal_over_g", n / c.gravity)
        if c.friction_direction == "per_axis":
            ax = g_eff[0] - self._friction(vx, n, p, "x") - B * vx
            ay = g_eff[1] - self._friction(vy, n, p, "y") - B * vy
            return ax, ay
        mu, ratio, v_s, _, eps, _ = p
        delta = c.speed_smoothing
        s = sqrt(vx * vx + vy * vy + delta * delta)
        magnitude_over_s = tanh(s / eps) * mu * n * (1.0 + (ratio - 1.0) * exp(-s / v_s)) / s
        ax = g_eff[0] - self.lift("friction_x", magnitude_over_s * vx) - B * vx
        ay = g_eff[1] - self.lift("friction_y", magnitude_over_s * vy) - B * vy
        return ax, ay
