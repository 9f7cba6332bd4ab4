"""Nominal model plus a linear-in-parameters residual (the paper's RMPC regressor model).

The object acceleration is the paper's ``a_hat = a_bar + Delta a_hat``: ``a_bar`` comes from a
wrapped nominal :class:`~dart_drake.dynamics.base.ObjectTrayModel` evaluated at a *fixed*
parameter vector (which may be wrong, e.g. friction off by 2x), and the residual is, per
translational axis j in {x, y},

    Delta a_j = phi_j(X)^T z_j.

Features
--------
``"paper"`` (the paper's translational regressor, 3 per axis):

    phi_j = [v_j, tanh(v_j / eps), 1]          (damping/Coriolis, Coulomb friction, bias)

``"authors"`` (the authors' code, the same 7 features for both axes):

    phi = [x, vx, y, vy, tanh(vx / eps), tanh(vy / eps), 1]

The paper also identifies a rotational residual (features in the object's angular velocity)
and a z residual. Our MPC state (see :mod:`dart_drake.dynamics.base`) holds only the object's
planar translation relative to the tray, no object orientation or normal motion, so those
terms have nothing to act on and are omitted.

Parameter vector: z_x then z_y (6 entries for "paper", 14 for "authors"), each nominally 0
and bounded by +-``z_bound`` (m/s^2 per unit feature). Everything evaluates on float,
AutoDiffXd and symbolic.Expression (``tanh`` goes through ``pydrake.math``).
"""

import dataclasses
import math

import numpy as np
from pydrake.math import tanh

from dart_drake.dynamics.base import (
    NUM_INPUTS,
    NUM_STATES,
    ObjectTrayModel,
    ParameterSpec,
    as_scalars,
)

FEATURE_SETS = ("paper", "authors")
AXES = ("x", "y")
#: Feature names per axis for each feature set (the parameter for feature f on axis j is
#: called ``z_<j>_<f>``).
FEATURE_NAMES = {
    "paper": {"x": ("v", "tanh", "bias"), "y": ("v", "tanh", "bias")},
    "authors": {
        j: ("px", "vx", "py", "vy", "tanh_vx", "tanh_vy", "bias") for j in AXES
    },
}


@dataclasses.dataclass
class ResidualModelConfig:
    """Configuration of :class:`ResidualObjectTrayModel` (loadable with ``yaml_load_typed``).

    Attributes:
        features: "paper" (phi_j = [v_j, tanh(v_j/eps), 1], 3 per axis) or "authors"
            (phi = [x, vx, y, vy, tanh(vx/eps), tanh(vy/eps), 1], 7 per axis).
        eps: tanh smoothing velocity, m/s (the authors' code used 0.1).
        z_bound: Symmetric bound of every residual parameter, |z_i| <= z_bound.
        damping_only: The weight of an axis's own velocity feature (``v`` for "paper",
            ``vx`` on x and ``vy`` on y for "authors") is bounded to [-z_bound, 0]: the
            residual may add damping but never make the object's own motion self-
            exciting, on which the MPC would plan to lose the object (docs/tuning.md).
        friction_law: The friction law of the nominal model the residual corrects
            ("stiction" or "tanh", see `sliding_friction`); "" = the scenario's. The
            "paper" features correct a Coulomb-level error of the tanh law (its tanh(v/eps)
            feature); they cannot move the break-away threshold of the stiction law.
    """

    features: str = "paper"
    eps: float = 0.1
    z_bound: float = 50.0
    damping_only: bool = True
    friction_law: str = ""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Checks every field.

        Raises:
            ValueError: naming the offending field and its value.
        """
        if not isinstance(self.damping_only, bool):
            raise ValueError(f"ResidualModelConfig.damping_only must be a bool, "
                             f"got {self.damping_only!r}")
        if self.friction_law not in ("", "stiction", "tanh"):
            raise ValueError(f"ResidualModelConfig.friction_law must be '', 'stiction' or "
                             f"'tanh', got {self.friction_law!r}")
        if self.features not in FEATURE_SETS:
            raise ValueError(
                f"ResidualModelConfig.features must be one of {FEATURE_SETS}, "
                f"got {self.features!r}"
            )
        for name in ("eps", "z_bound"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"ResidualModelConfig.{name} must be a number, got {value!r}")
            if not math.isfinite(value) or value <= 0:
                raise ValueError(
                    f"ResidualModelConfig.{name} must be finite and > 0, got {value!r}"
                )


class ResidualObjectTrayModel(ObjectTrayModel):
    """Nominal object-on-tray model plus the RLS-identified residual phi_j^T z_j.

    The servo (wn, zeta) is the nominal model's. The parameters of this model are only the
    residual's z; the nominal model is always evaluated at ``nominal_parameters`` (fixed at
    construction).

    Args:
        nominal: The model supplying a_bar (e.g. a ``PhysicsObjectTrayModel``).
        config: Feature set, tanh smoothing and parameter bounds.
        nominal_parameters: Fixed parameter vector of ``nominal``; defaults to
            ``nominal.nominal_parameters()``.

    Raises:
        ValueError: for a bad config or a ``nominal_parameters`` of the wrong size or with
            non-finite entries.
    """

    def __init__(
        self,
        nominal: ObjectTrayModel,
        config: "ResidualModelConfig | None" = None,
        nominal_parameters=None,
    ):
        self._config = (
            dataclasses.replace(config) if config is not None else ResidualModelConfig()
        )
        self._config.validate()
        self._nominal = nominal
        if nominal_parameters is None:
            theta = nominal.nominal_parameters()
        else:
            theta = np.asarray(nominal_parameters, dtype=float).reshape(-1)
        if theta.size != nominal.num_parameters() or not np.all(np.isfinite(theta)):
            raise ValueError(
                f"nominal_parameters must be {nominal.num_parameters()} finite numbers, "
                f"got {theta!r}"
            )
        self._theta = theta.copy()
        self._theta_list = [float(t) for t in theta]
        self._m = len(FEATURE_NAMES[self._config.features]["x"])
        super().__init__(nominal.servo_natural_frequency, nominal.servo_damping_ratio)

    # ---- configuration --------------------------------------------------------------
    @property
    def config(self) -> ResidualModelConfig:
        """A copy of the model's configuration."""
        return dataclasses.replace(self._config)

    @property
    def nominal_model_parameters(self) -> np.ndarray:
        """The fixed parameter vector the nominal model is evaluated at (a copy)."""
        return self._theta.copy()

    @property
    def num_features(self) -> int:
        """Features per axis (3 for "paper", 7 for "authors")."""
        return self._m

    def axis_slice(self, axis: str) -> slice:
        """Slice of the parameter vector holding z_axis ("x" or "y")."""
        j = AXES.index(axis)
        return slice(j * self._m, (j + 1) * self._m)

    def with_servo_limits(self, rate_limit: float, accel_limit: float):
        """`ObjectTrayModel.with_servo_limits`, applied to the nominal part as well (its
        object acceleration feels the servo's through the tray's angular acceleration)."""
        limited = super().with_servo_limits(rate_limit, accel_limit)
        limited._nominal = self._nominal.with_servo_limits(rate_limit, accel_limit)
        return limited

    def parameter_specs(self):
        c = self._config
        specs = []
        for j in AXES:
            own_velocity = "v" if c.features == "paper" else f"v{j}"
            for f in FEATURE_NAMES[c.features][j]:
                upper = 0.0 if c.damping_only and f == own_velocity else c.z_bound
                specs.append(
                    ParameterSpec(
                        f"z_{j}_{f}", 0.0, -c.z_bound, upper,
                        f"residual acceleration weight of feature {f!r} on axis {j}",
                    )
                )
        return tuple(specs)

    # ---- features and accelerations ---------------------------------------------------
    def _features(self, X) -> tuple:
        """(phi_x, phi_y) as lists of scalars of X's type."""
        x, y, vx, vy = X[0], X[1], X[2], X[3]
        inv_eps = 1.0 / self._config.eps
        if self._config.features == "paper":
            return [vx, tanh(vx * inv_eps), 1.0], [vy, tanh(vy * inv_eps), 1.0]
        phi = [x, vx, y, vy, tanh(vx * inv_eps), tanh(vy * inv_eps), 1.0]
        return phi, list(phi)

    def features(self, X) -> tuple[np.ndarray, np.ndarray]:
        """Regressors (phi_x, phi_y) at the float state ``X`` (8), as float arrays."""
        X = np.asarray(X, dtype=float).reshape(-1)
        if X.size != NUM_STATES:
            raise ValueError(f"X must have {NUM_STATES} entries, got {X.size}")
        x, y, vx, vy = (float(v) for v in X[:4])
        inv_eps = 1.0 / self._config.eps
        tx, ty = math.tanh(vx * inv_eps), math.tanh(vy * inv_eps)
        if self._config.features == "paper":
            return np.array([vx, tx, 1.0]), np.array([vy, ty, 1.0])
        phi = np.array([x, vx, y, vy, tx, ty, 1.0])
        return phi, phi.copy()

    def nominal_acceleration(self, X, u) -> np.ndarray:
        """a_bar: the nominal model's (ax, ay) at its fixed parameters, float X and u."""
        X = [float(v) for v in np.asarray(X, dtype=float).reshape(-1)]
        u = [float(v) for v in np.asarray(u, dtype=float).reshape(-1)]
        if len(X) != NUM_STATES or len(u) != NUM_INPUTS:
            raise ValueError(
                f"X must have {NUM_STATES} and u {NUM_INPUTS} entries, got {len(X)}, {len(u)}"
            )
        ax, ay = self._nominal.object_acceleration(X, u, self._theta_list)
        return np.array([float(ax), float(ay)])

    def residual_acceleration(self, X, params) -> tuple:
        """Delta a = (phi_x^T z_x, phi_y^T z_y) for any scalar type."""
        X = as_scalars(X, NUM_STATES, "X")
        z = self._params(params)
        phi_x, phi_y = self._features(X)
        m = self._m
        dax = phi_x[0] * z[0]
        day = phi_y[0] * z[m]
        for i in range(1, m):
            dax = dax + phi_x[i] * z[i]
            day = day + phi_y[i] * z[m + i]
        return dax, day

    def object_acceleration(self, X, u, params):
        X = as_scalars(X, NUM_STATES, "X")
        u = as_scalars(u, NUM_INPUTS, "u")
        ax, ay = self._nominal.object_acceleration(X, u, self._theta_list)
        dax, day = self.residual_acceleration(X, params)
        return ax + dax, ay + day
