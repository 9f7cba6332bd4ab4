"""Physics model with a learnable, bounded parameter vector psi (the paper's LMPC model).

The paper's LMPC keeps the structure of the physics model, nu_dot = M^-1 [F - C nu - G], and
lets a PPO policy adjust psi, the *state-independent* components of M, C, G and F. Here the
structure is that of :class:`~dart_drake.dynamics.physics.PhysicsObjectTrayModel` (same
frames, tray kinematics, servo, contact geometry, read its module docstring); psi exposes
its coefficients per axis, each with a physical meaning and an upper bound psi_max_i > 0.

Acceleration law (g_eff, n, w, alpha, rho, k as in physics.py; j in {x, y}; both models
compute it with `physics.tray_object_acceleration`)
----------------------------------------------------------------------------
    drive_j = s_j g_eff_j                                   (s_j: effective mass ratio)
    sliding:  a_j = drive_j - f_j - B_j v_j
    rolling:  sphere a = [drive + k rho (-alpha_y, alpha_x) + k w_z (vy, -vx)] / (1 + k) - B v
              cylinder a_y = (drive_y + k rho alpha_x) / (1 + k) - B_y vy

with Stribeck friction (speed smoothing delta from the physics config)

    per_axis:   f_j = tanh(v_j / eps) mu_j n [1 + (r_s - 1) exp(-sqrt(v_j^2 + delta^2) / v_s)]
    isotropic:  f_j = (v_j / s) tanh(s / eps) mu_j n [1 + (r_s - 1) exp(-s / v_s)],
                s = sqrt(vx^2 + vy^2 + delta^2).

Shapes as in physics.py: the cube slides on both axes, the cylinder slides along x and rolls
in y, the sphere rolls on both. At mu_x = mu_y = mu, B_x = B_y = B, s_x = s_y = 1 this is
exactly the physics model, so the nominal psi (taken from the nominal ``PhysicsModelConfig``)
reproduces the PMPC model. An entry a shape does not use has zero sensitivity; the vector has
the same names and order for every shape so one policy can serve all shapes.

Parameter vector psi (upper bounds from :class:`LearnedModelConfig`)
------------------------------------------------------------------
    drive_scale_x, drive_scale_y      s_j, effective mass ratio on the tangential drive (1)
    mu_x, mu_y                        Coulomb friction coefficient per axis        (friction)
    stiction_ratio                    r_s = F_s / F_c                        (stiction_ratio)
    stribeck_velocity                 v_s, m/s                            (stribeck_velocity)
    viscous_damping_x, _y             B_j, 1/s                              (viscous_damping)
    tanh_eps                          eps, m/s                                     (tanh_eps)
    rolling_inertia                   k, I = k m rho^2             (shape's solid-body value)

(nominals in parentheses). The tilt servo (wn, zeta) is the nominal config's and is not
learned: it belongs to the arms, not to the object's M, C, G, F.

Bounded logit-sigmoid reparameterisation
----------------------------------------
The paper keeps psi physically plausible by adapting it in logit space:

    r = clip(psi / psi_max, r_min, 1 - r_min),   eta = logit(r) = ln(r / (1 - r))
    eta' = clip(eta + clip(d_eta, -step_bound, step_bound), logit(r_min), logit(1 - r_min))
    psi' = psi_max sigmoid(eta')

so every adapted psi lies in [r_min, 1 - r_min] psi_max, strictly inside (0, psi_max)
(positive mass and inertia factors, positive friction, damping and smoothing velocities),
and one update moves eta by at most ``step_bound``. The clip of r keeps the logit finite
for a nominal on the boundary (e.g. B = 0, or k = 0 for the cube): such an entry equals its
nominal until the first update, which lifts it to about r_min psi_max. The clip of eta'
keeps psi inside the clip range of r, so ``|eta(psi') - eta(psi)| <= step_bound`` holds for
every update after the first. All map functions work on float numpy arrays.
"""

import dataclasses
import math

import numpy as np

from dart_drake.dynamics.base import ObjectTrayModel, ParameterSpec, as_scalars
from dart_drake.dynamics.physics import (
    FRICTION_LAWS,
    SOLID_ROLLING_INERTIA,
    PhysicsModelConfig,
    PhysicsObjectTrayModel,
    tray_object_acceleration,
)

#: psi names, in vector order (identical for every shape).
PARAMETER_NAMES = (
    "drive_scale_x",
    "drive_scale_y",
    "mu_x",
    "mu_y",
    "stiction_ratio",
    "stribeck_velocity",
    "viscous_damping_x",
    "viscous_damping_y",
    "tanh_eps",
    "rolling_inertia",
)
#: The authors' per-update bound on |d_eta|.
DEFAULT_STEP_BOUND = 0.02


@dataclasses.dataclass
class LearnedModelConfig:
    """Configuration of :class:`LearnedObjectTrayModel` (loadable with ``yaml_load_typed``).

    The nominal psi comes from the physics config handed to the model; this config holds the
    upper bounds psi_max of the logit-sigmoid map and its clip r_min.

    Attributes:
        drive_scale_max: psi_max of ``drive_scale_x/_y`` (nominal 1).
        friction_max: psi_max of ``mu_x/_y``.
        stiction_ratio_max: psi_max of ``stiction_ratio``.
        stribeck_velocity_max: psi_max of ``stribeck_velocity``, m/s.
        viscous_damping_max: psi_max of ``viscous_damping_x/_y``, 1/s.
        tanh_eps_max: psi_max of ``tanh_eps``, m/s.
        rolling_inertia_max: psi_max of ``rolling_inertia``.
        r_min: r = psi / psi_max is clipped into [r_min, 1 - r_min] before the logit, so
            eta stays within +-logit(1 - r_min) (6.9 for 1e-3); 0 < r_min < 0.5.
        friction_law: The friction law of this model ("stiction" or "tanh", see
            `sliding_friction`); "" = the physics config's. A policy adapts psi for the law
            it was trained with.
    """

    drive_scale_max: float = 2.0
    friction_max: float = 1.0
    stiction_ratio_max: float = 3.0
    stribeck_velocity_max: float = 0.5
    viscous_damping_max: float = 20.0
    tanh_eps_max: float = 0.5
    rolling_inertia_max: float = 1.0
    r_min: float = 1e-3
    friction_law: str = ""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Checks every field.

        Raises:
            ValueError: naming the offending field and its value.
        """
        if self.friction_law not in ("",) + FRICTION_LAWS:
            raise ValueError(f"LearnedModelConfig.friction_law must be '' or one of "
                             f"{FRICTION_LAWS}, got {self.friction_law!r}")
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.name == "friction_law":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"LearnedModelConfig.{field.name} must be a number, got {value!r}")
            if not math.isfinite(value) or value <= 0:
                raise ValueError(
                    f"LearnedModelConfig.{field.name} must be finite and > 0, got {value!r}")
        if not self.r_min < 0.5:
            raise ValueError(f"LearnedModelConfig.r_min must be < 0.5, got {self.r_min!r}")


# ---- the bounded logit-sigmoid map --------------------------------------------------------
def logit(r):
    """ln(r / (1 - r)) elementwise (float arrays; r in (0, 1))."""
    r = np.asarray(r, dtype=float)
    return np.log(r) - np.log1p(-r)


def sigmoid(eta):
    """1 / (1 + exp(-eta)) elementwise, without overflow for large |eta|."""
    eta = np.asarray(eta, dtype=float)
    e = np.exp(-np.abs(eta))
    return np.where(eta >= 0, 1.0 / (1.0 + e), e / (1.0 + e))


def psi_to_eta(psi, psi_max, r_min: float = 1e-3) -> np.ndarray:
    """eta = logit(clip(psi / psi_max, r_min, 1 - r_min))."""
    r = np.asarray(psi, dtype=float) / np.asarray(psi_max, dtype=float)
    return logit(np.clip(r, r_min, 1.0 - r_min))


def eta_to_psi(eta, psi_max) -> np.ndarray:
    """psi = psi_max sigmoid(eta)."""
    return np.asarray(psi_max, dtype=float) * sigmoid(eta)


def bounded_logit_step(psi, d_eta, psi_max, step_bound: float = DEFAULT_STEP_BOUND,
                       r_min: float = 1e-3) -> np.ndarray:
    """One bounded update psi -> psi' (see the module docstring).

    Args:
        psi: Current parameters (n), any values (r is clipped).
        d_eta: Requested logit-space step (n); each entry is clipped to +-step_bound.
        psi_max: Upper bounds (n), > 0.
        step_bound: Largest |eta' - eta| per update, >= 0.
        r_min: Clip of r = psi / psi_max, 0 < r_min < 0.5.

    Returns:
        psi' (n), in [r_min, 1 - r_min] * psi_max.

    Raises:
        ValueError: for mismatched sizes or a non-finite d_eta.
    """
    psi = np.asarray(psi, dtype=float).reshape(-1)
    d_eta = np.asarray(d_eta, dtype=float).reshape(-1)
    psi_max = np.broadcast_to(np.asarray(psi_max, dtype=float), psi.shape)
    if d_eta.shape != psi.shape:
        raise ValueError(f"d_eta must have {psi.size} entries, got {d_eta.size}")
    if not np.all(np.isfinite(d_eta)):
        raise ValueError(f"d_eta must be finite, got {d_eta.tolist()}")
    eta_lim = float(logit(1.0 - r_min))
    eta = psi_to_eta(psi, psi_max, r_min)
    eta_new = np.clip(eta + np.clip(d_eta, -step_bound, step_bound), -eta_lim, eta_lim)
    return eta_to_psi(eta_new, psi_max)


# ---- the model ----------------------------------------------------------------------------
class LearnedObjectTrayModel(ObjectTrayModel):
    """Physics object-on-tray model parameterised by the bounded vector psi (LMPC).

    Equations, parameters and the logit-sigmoid map are in the module docstring. Evaluates
    on float, AutoDiffXd and symbolic.Expression (states, commands and psi alike).

    Args:
        physics_config: Shape, geometry, servo and the nominal parameters (the PMPC model's
            config; psi's nominal is read from it).
        config: Upper bounds psi_max and the clip r_min.

    Raises:
        ValueError: for an invalid config, or a nominal at or above its psi_max.
    """

    def __init__(self, physics_config: "PhysicsModelConfig | None" = None,
                 config: "LearnedModelConfig | None" = None):
        self._physics = (dataclasses.replace(physics_config) if physics_config is not None
                         else PhysicsModelConfig())
        self._physics.validate()
        self._config = dataclasses.replace(config) if config is not None else LearnedModelConfig()
        self._config.validate()
        if self._config.friction_law:
            self._physics = dataclasses.replace(self._physics,
                                                friction_law=self._config.friction_law)
        super().__init__(self._physics.servo_natural_frequency,
                         self._physics.servo_damping_ratio)
        self._psi_max = self.parameter_upper_bounds()

    @property
    def config(self) -> LearnedModelConfig:
        """A copy of the map's configuration."""
        return dataclasses.replace(self._config)

    @property
    def physics_config(self) -> PhysicsModelConfig:
        """A copy of the nominal physics configuration."""
        return dataclasses.replace(self._physics)

    @property
    def shape(self) -> str:
        return self._physics.shape

    @property
    def r_min(self) -> float:
        return self._config.r_min

    def parameter_specs(self):
        p, c = self._physics, self._config
        entries = (
            ("drive_scale_x", 1.0, c.drive_scale_max,
             "effective mass ratio on the tangential drive along Tx"),
            ("drive_scale_y", 1.0, c.drive_scale_max,
             "effective mass ratio on the tangential drive along Ty"),
            ("mu_x", p.friction, c.friction_max,
             "Coulomb friction coefficient along Tx (cube; cylinder along its axis)"),
            ("mu_y", p.friction, c.friction_max, "Coulomb friction coefficient along Ty (cube)"),
            ("stiction_ratio", p.stiction_ratio, c.stiction_ratio_max,
             "static / Coulomb friction ratio F_s/F_c (sliding axes)"),
            ("stribeck_velocity", p.stribeck_velocity, c.stribeck_velocity_max,
             "Stribeck velocity v_s, m/s (sliding axes)"),
            ("viscous_damping_x", p.viscous_damping, c.viscous_damping_max,
             "viscous friction / rolling resistance B along Tx, 1/s"),
            ("viscous_damping_y", p.viscous_damping, c.viscous_damping_max,
             "viscous friction / rolling resistance B along Ty, 1/s"),
            ("tanh_eps", p.tanh_eps, c.tanh_eps_max,
             "tanh smoothing velocity eps, m/s (sliding axes)"),
            ("rolling_inertia", SOLID_ROLLING_INERTIA[p.shape], c.rolling_inertia_max,
             "rolling inertia factor k, I = k m rho^2 (sphere; cylinder across its axis)"),
        )
        assert tuple(e[0] for e in entries) == PARAMETER_NAMES
        specs = []
        for name, nominal, upper, description in entries:
            if not nominal < upper:
                raise ValueError(
                    f"LearnedObjectTrayModel: nominal {name} = {nominal!r} must be below its "
                    f"upper bound psi_max = {upper!r}; raise the bound in LearnedModelConfig")
            specs.append(ParameterSpec(name, nominal, 0.0, upper,
                                       description + " (open interval (0, psi_max))"))
        return tuple(specs)

    # ---- reparameterisation ------------------------------------------------------------
    @property
    def psi_max(self) -> np.ndarray:
        """The upper bounds psi_max (= ``parameter_upper_bounds()``)."""
        return self._psi_max.copy()

    def to_logit(self, psi) -> np.ndarray:
        """eta of ``psi`` (r clipped into [r_min, 1 - r_min])."""
        return psi_to_eta(psi, self._psi_max, self._config.r_min)

    def normalized(self, psi) -> np.ndarray:
        """r = psi / psi_max."""
        return np.asarray(psi, dtype=float) / self._psi_max

    def logit_step(self, psi, d_eta, step_bound: float = DEFAULT_STEP_BOUND) -> np.ndarray:
        """:func:`bounded_logit_step` with this model's psi_max and r_min."""
        return bounded_logit_step(psi, d_eta, self._psi_max, step_bound, self._config.r_min)

    # ---- numerical regularisation (as PhysicsObjectTrayModel) ---------------------------
    def smoothed_parameters(self, params):
        """``params`` with the friction smoothed over at least
        ``PhysicsObjectTrayModel.SMOOTHED_TANH_EPS`` (below psi_max), for cold starts."""
        smoothed = np.array(params, dtype=float)
        i = PARAMETER_NAMES.index("tanh_eps")
        target = min(PhysicsObjectTrayModel.SMOOTHED_TANH_EPS,
                     (1.0 - self._config.r_min) * self._psi_max[i])
        smoothed[i] = max(smoothed[i], target)
        return smoothed

    def parameters_for_step(self, params, dt: float, method: str = "rk4"):
        """``params`` with eps raised to r_s max(mu_x, mu_y) g dt / c, the physics model's
        rule (:meth:`PhysicsObjectTrayModel.parameters_for_step`) for the stiffer axis."""
        adjusted = np.array(params, dtype=float)
        mu = max(adjusted[PARAMETER_NAMES.index("mu_x")],
                 adjusted[PARAMETER_NAMES.index("mu_y")])
        ratio = adjusted[PARAMETER_NAMES.index("stiction_ratio")]
        i = PARAMETER_NAMES.index("tanh_eps")
        slope_step = PhysicsObjectTrayModel.MAX_FRICTION_SLOPE_STEP[method]
        adjusted[i] = max(adjusted[i], ratio * mu * self._physics.gravity * dt / slope_step)
        return adjusted

    # ---- dynamics ----------------------------------------------------------------------
    def object_acceleration(self, X, u, params):
        X = as_scalars(X, 8, "X")
        (s_x, s_y, mu_x, mu_y, ratio, v_s, B_x, B_y, eps, k) = self._params(params)
        return tray_object_acceleration(
            self, self._physics, X, u, mu=(mu_x, mu_y), stiction_ratio=ratio,
            stribeck_velocity=v_s, damping=(B_x, B_y), tanh_eps=eps, rolling_inertia=k,
            drive_scale=(s_x, s_y))
