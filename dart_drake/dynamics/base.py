"""Object-on-tray models shared by the PMPC, RMPC and LMPC variants.

A model maps the 8-dimensional MPC state and the tilt command to the state derivative. It is
written once, on Python scalars, and is evaluated on ``float``, ``AutoDiffXd`` and
``symbolic.Expression`` alike: every nonlinear function goes through ``pydrake.math``, which
dispatches on the scalar type, and arrays are numpy ``object`` arrays unless every entry is a
float.

Frames and state
----------------
Tray frame T: origin at the tray's centre of mass (the geometric centre of the 0.40 x 0.30 x
0.01 m box, fixed in the world), x along the long 0.40 m axis, y along the short axis, z the
surface normal. The tray only rotates: ``R_WT = RollPitchYaw(roll, pitch, 0) = Ry(pitch)
Rx(roll)`` (Drake's convention). The MPC state is

    X = [x, y, vx, vy, roll, pitch, roll_rate, pitch_rate]

with (x, y) the first two components of p_TO (object O's centre of mass in T), (vx, vy) their
time derivative taken in T, and roll/pitch/rates the *realised* tray tilt. The command is
u = (roll_cmd, pitch_cmd) in rad. The realised tilt follows the command through a second-order
servo (one per axis) standing in for the arms and their impedance controller,

    theta_ddot = wn^2 (u - theta) - 2 zeta wn theta_dot.

Both stations shape the command with a rate- and acceleration-clipped filter
(`dart_drake.systems.tilt_reference`), so a servo given those limits (`with_servo_limits`,
what the MPC plans with) saturates smoothly: with c = 2 zeta wn,

    theta_ddot = sat(c (sat(wn^2 (u - theta) / c, L) - theta_dot), A),
    sat(x, M)  = x (1 + (x / M)^8)^(-1/8)

which is the linear servo while |wn^2 (u - theta) / c| and |theta_ddot| are well below the
rate and acceleration limits L and A, and approaches the rate L otherwise.

Tray kinematics used by every model (derivations in the function docstrings):

    g_T      = (g sin(pitch), -g cos(pitch) sin(roll), -g cos(pitch) cos(roll))
    w_WT_T   = (roll_rate, pitch_rate cos(roll), -pitch_rate sin(roll))
    alpha_T  = d/dt w_WT_T   (the derivative is the same taken in W or in T)

so a positive pitch pushes the object toward +x and a positive roll toward -y.
"""

from __future__ import annotations

import abc
import copy
import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from pydrake.math import cos, sin
from pydrake.symbolic import Expression, Variable

STATE_NAMES = ("x", "y", "vx", "vy", "roll", "pitch", "roll_rate", "pitch_rate")
NUM_STATES = len(STATE_NAMES)
INPUT_NAMES = ("roll_cmd", "pitch_cmd")
NUM_INPUTS = len(INPUT_NAMES)
INTEGRATORS = ("rk4", "semi_implicit_euler")


def soft_saturation(x, limit: float):
    """x (1 + (x / limit)^8)^(-1/8): ~x while |x| << limit, -> limit sign(x) (smooth)."""
    q = x * (1.0 / limit)
    q2 = q * q
    return x * (1.0 + (q2 * q2) * (q2 * q2)) ** (-0.125)



@dataclasses.dataclass(frozen=True)
class ParameterSpec:
    """One named, bounded model parameter.

    Attributes:
        name: Identifier, unique within a model.
        nominal: Value used when nothing better is known.
        lower: Smallest physically meaningful value.
        upper: Largest physically meaningful value.
        description: Meaning and unit.
    """

    name: str
    nominal: float
    lower: float
    upper: float
    description: str = ""

    def __post_init__(self):
        values = (self.nominal, self.lower, self.upper)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"ParameterSpec {self.name!r}: non-finite value in {values}")
        if not self.lower <= self.nominal <= self.upper:
            raise ValueError(
                f"ParameterSpec {self.name!r}: need lower <= nominal <= upper, got "
                f"{self.lower} <= {self.nominal} <= {self.upper}"
            )


def _scalar(value):
    """Converts numpy scalars to float and Variables to Expressions; leaves the rest alone.

    numpy scalars would otherwise turn arithmetic with Drake scalars into 0-d arrays, and a
    bare Variable does not support every pydrake.math function.
    """
    if isinstance(value, (np.floating, np.integer)):
        return float(value)
    if isinstance(value, Variable):
        return Expression(value)
    return value


def as_scalars(values, size: int, what: str) -> list:
    """Returns ``values`` as a list of ``size`` scalars (see :func:`_scalar`).

    Raises:
        ValueError: if ``values`` does not hold exactly ``size`` entries.
    """
    if type(values) is np.ndarray and values.dtype == np.float64:
        # The common case (floats at the plant rate): float() of each entry, as below.
        if values.size != size:
            raise ValueError(f"{what} must have {size} entries, got {values.size}")
        return values.reshape(-1).tolist()
    flat = np.asarray(values, dtype=object).reshape(-1)
    if flat.size != size:
        raise ValueError(f"{what} must have {size} entries, got {flat.size}")
    return [_scalar(v) for v in flat]


def stack(values: Sequence) -> np.ndarray:
    """Stacks scalars into a float array if all are floats, else into an object array."""
    if all(isinstance(v, (float, int)) for v in values):
        return np.array(values, dtype=float)
    return np.array(values, dtype=object)


def cross(a: Sequence, b: Sequence) -> tuple:
    """Cross product of two 3-vectors of arbitrary scalars."""
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def gravity_in_tray(roll, pitch, g: float) -> tuple:
    """Gravity expressed in T, g_T = R_WT^T (0, 0, -g).

    With R_WT = Ry(pitch) Rx(roll): Ry(pitch)^T (0, 0, -g) = (g sp, 0, -g cp), then
    Rx(roll)^T of that = (g sp, -g cp sr, -g cp cr).
    """
    cr, sr, cp, sp = cos(roll), sin(roll), cos(pitch), sin(pitch)
    return (g * sp, -g * cp * sr, -g * cp * cr)


def vector_in_tray(roll, pitch, v_W) -> tuple:
    """A vector expressed in W, expressed in T: R_WT^T v_W with R_WT = Ry(pitch) Rx(roll)
    (`gravity_in_tray` is the case v_W = (0, 0, -g))."""
    cr, sr, cp, sp = cos(roll), sin(roll), cos(pitch), sin(pitch)
    x, y, z = v_W
    return (cp * x - sp * z, sp * sr * x + cr * y + cp * sr * z,
            sp * cr * x - sr * y + cp * cr * z)


def tray_angular_velocity(roll, pitch, roll_rate, pitch_rate) -> tuple:
    """Angular velocity w_WT of the tray, expressed in T.

    For R_WT = Ry(pitch) Rx(roll): w_WT_W = pitch_rate Wy + roll_rate Ry(pitch) Tx, so
    w_WT_T = roll_rate Tx + pitch_rate Rx(roll)^T Wy = (roll_rate, pitch_rate cr, -pitch_rate sr).
    (It does not depend on pitch because yaw is zero.)
    """
    cr, sr = cos(roll), sin(roll)
    return (roll_rate, pitch_rate * cr, -pitch_rate * sr)


def tray_angular_acceleration(roll, roll_rate, pitch_rate, roll_accel, pitch_accel) -> tuple:
    """Angular acceleration alpha_WT of the tray, expressed in T.

    d/dt in W and in T of w_WT coincide (w x w = 0), so alpha_T is the time derivative of
    :func:`tray_angular_velocity`'s components.
    """
    cr, sr = cos(roll), sin(roll)
    return (
        roll_accel,
        pitch_accel * cr - pitch_rate * roll_rate * sr,
        -pitch_accel * sr - pitch_rate * roll_rate * cr,
    )


def inertial_acceleration(w_T, alpha_T, p_TO, v_TO) -> tuple:
    """Fictitious specific forces on a point moving in the rotating frame T (origin fixed).

    Returns ``-alpha x p - w x (w x p) - 2 w x v`` (Euler, centrifugal, Coriolis), all in T,
    so that ``a_rel = f/m + g_T + inertial_acceleration(...)``.
    """
    euler = cross(alpha_T, p_TO)
    w_x_p = cross(w_T, p_TO)
    centripetal = cross(w_T, w_x_p)
    coriolis = cross(w_T, v_TO)
    return tuple(-euler[i] - centripetal[i] - 2.0 * coriolis[i] for i in range(3))


def integrate(f, X, U, dt: float, method: str, stack=stack):
    """One step of length ``dt`` of Xdot = f(X, U) with ``U`` held: the project's only
    integrator formulas (every model's `ObjectTrayModel.discrete_step`, the MPC's rollout and
    its sensitivities, the CasADi benchmark all call this).

    Written on sequences of 8 rows so that floats, Drake scalars, numpy arrays whose first
    axis is the state (a batch, or a block of derivatives) and CasADi columns all work.

    Args:
        f: ``f(X, U) -> Xdot`` on the same row type.
        X: State (8 rows).
        U: Command, passed through to ``f``.
        dt: Step, s.
        method: "rk4" (classical Runge-Kutta) or "semi_implicit_euler" (velocities first,
            then positions and angles with the new velocities).
        stack: Builds the result from a list of 8 rows.

    Raises:
        ValueError: for an unknown ``method``.
    """
    n = NUM_STATES
    if method == "rk4":
        k1 = f(X, U)
        k2 = f(stack([X[i] + (0.5 * dt) * k1[i] for i in range(n)]), U)
        k3 = f(stack([X[i] + (0.5 * dt) * k2[i] for i in range(n)]), U)
        k4 = f(stack([X[i] + dt * k3[i] for i in range(n)]), U)
        return stack([X[i] + (dt / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
                      for i in range(n)])
    if method == "semi_implicit_euler":
        Xdot = f(X, U)
        vx, vy = X[2] + dt * Xdot[2], X[3] + dt * Xdot[3]
        wr, wp = X[6] + dt * Xdot[6], X[7] + dt * Xdot[7]
        return stack([X[0] + dt * vx, X[1] + dt * vy, vx, vy,
                      X[4] + dt * wr, X[5] + dt * wp, wr, wp])
    raise ValueError(f"method must be one of {INTEGRATORS}, got {method!r}")


class ObjectTrayModel(abc.ABC):
    """Abstract object-on-tray model: servo tilt dynamics plus an object acceleration law.

    Subclasses provide :meth:`parameter_specs` and :meth:`object_acceleration`; everything
    else (servo, continuous dynamics, integrators, parameter bookkeeping) is shared. All
    methods accept float, AutoDiffXd or symbolic.Expression entries (mixed freely).

    Args:
        servo_natural_frequency: wn of the tilt servo, rad/s.
        servo_damping_ratio: zeta of the tilt servo.
    """

    def __init__(self, servo_natural_frequency: float, servo_damping_ratio: float):
        self._wn = float(servo_natural_frequency)
        self._zeta = float(servo_damping_ratio)
        self._rate_limit = math.inf
        self._accel_limit = math.inf
        specs = tuple(self.parameter_specs())
        names = [s.name for s in specs]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate parameter names in {names}")
        self._specs = specs

    # ---- parameters -------------------------------------------------------------------
    @abc.abstractmethod
    def parameter_specs(self) -> Sequence[ParameterSpec]:
        """Returns the model's parameters, in vector order."""

    def parameter_names(self) -> tuple[str, ...]:
        """Names of the parameter vector entries, in order."""
        return tuple(s.name for s in self._specs)

    def num_parameters(self) -> int:
        """Length of the parameter vector."""
        return len(self._specs)

    def nominal_parameters(self) -> np.ndarray:
        """The nominal parameter vector."""
        return np.array([s.nominal for s in self._specs], dtype=float)

    def parameter_lower_bounds(self) -> np.ndarray:
        """Elementwise lower bounds of the parameter vector."""
        return np.array([s.lower for s in self._specs], dtype=float)

    def parameter_upper_bounds(self) -> np.ndarray:
        """Elementwise upper bounds of the parameter vector."""
        return np.array([s.upper for s in self._specs], dtype=float)

    def smoothed_parameters(self, params) -> np.ndarray:
        """Parameters of a smoother version of the model, to initialise an optimiser.

        A solver started far from a solution (no warm start) converges much more reliably
        on a smooth problem; its solution then warm-starts the real one. The default is the
        identity; models with stiff terms (e.g. friction smoothed over a small velocity)
        override it.
        """
        return np.array(params, dtype=float)

    def parameters_for_step(self, params, dt: float, method: str = "rk4") -> np.ndarray:
        """``params`` with numerical regularisations raised to what a step of ``dt`` resolves.

        A stiff but purely numerical term (e.g. friction smoothed over a velocity eps, whose
        slope at rest is ~ mu g / eps) makes ``discrete_step(..., dt, method)`` unstable once
        slope * dt exceeds the integrator's stability limit; an optimiser using that step as
        its transition then plans on garbage. The default is the identity.
        """
        return np.array(params, dtype=float)

    def parameter_index(self, name: str) -> int:
        """Index of the parameter called ``name``.

        Raises:
            KeyError: if there is no such parameter.
        """
        try:
            return self.parameter_names().index(name)
        except ValueError:
            raise KeyError(f"no parameter {name!r}; have {self.parameter_names()}") from None

    # ---- dynamics ---------------------------------------------------------------------
    @property
    def servo_natural_frequency(self) -> float:
        return self._wn

    @property
    def servo_damping_ratio(self) -> float:
        return self._zeta

    @property
    def servo_rate_limit(self) -> float:
        """L of the servo's soft rate limit, rad/s (inf: none; `with_servo_limits`)."""
        return self._rate_limit

    @property
    def servo_accel_limit(self) -> float:
        """A of the servo's soft acceleration limit, rad/s^2 (inf: none)."""
        return self._accel_limit

    def with_servo_limits(self, rate_limit: float, accel_limit: float) -> ObjectTrayModel:
        """A copy of this model whose servo saturates softly at the tilt rate `rate_limit`
        (rad/s) and acceleration `accel_limit` (rad/s^2), the stations' tilt shaper's limits
        (module docstring); ``math.inf`` leaves that limit off. Only the servo differs: the
        object's law, its parameters and their bounds are this model's.

        Raises:
            ValueError: for a limit that is not > 0.
        """
        for name, value in (("rate_limit", rate_limit), ("accel_limit", accel_limit)):
            if not value > 0:
                raise ValueError(f"with_servo_limits: {name} must be > 0, got {value!r}")
        limited = copy.copy(self)
        limited._rate_limit, limited._accel_limit = float(rate_limit), float(accel_limit)
        return limited

    def tilt_acceleration(self, X, u) -> tuple:
        """Servo acceleration (roll_ddot, pitch_ddot) of the realised tilt: linear, or with
        the soft limits of `with_servo_limits` (module docstring)."""
        X = as_scalars(X, NUM_STATES, "X")
        u = as_scalars(u, NUM_INPUTS, "u")
        wn2, c = self._wn**2, 2.0 * self._zeta * self._wn
        if math.isinf(self._rate_limit) and math.isinf(self._accel_limit):
            return (
                wn2 * (u[0] - X[4]) - c * X[6],
                wn2 * (u[1] - X[5]) - c * X[7],
            )
        accelerations = []
        for error, rate in ((u[0] - X[4], X[6]), (u[1] - X[5], X[7])):
            wanted_rate = wn2 / c * error
            if not math.isinf(self._rate_limit):
                wanted_rate = soft_saturation(wanted_rate, self._rate_limit)
            acceleration = c * (wanted_rate - rate)
            if not math.isinf(self._accel_limit):
                acceleration = soft_saturation(acceleration, self._accel_limit)
            accelerations.append(acceleration)
        return tuple(accelerations)

    @abc.abstractmethod
    def object_acceleration(self, X, u, params) -> tuple:
        """Acceleration (ax, ay) of the object relative to T, expressed in T.

        Args:
            X: State (8), see the module docstring.
            u: Tilt command (2), rad.
            params: Parameter vector (``num_parameters()``).
        """

    def continuous_dynamics(self, X, u, params) -> np.ndarray:
        """Xdot = [vx, vy, ax, ay, roll_rate, pitch_rate, roll_ddot, pitch_ddot]."""
        X = as_scalars(X, NUM_STATES, "X")
        u = as_scalars(u, NUM_INPUTS, "u")
        ax, ay = self.object_acceleration(X, u, params)
        roll_acc, pitch_acc = self.tilt_acceleration(X, u)
        return stack([X[2], X[3], ax, ay, X[6], X[7], roll_acc, pitch_acc])

    def discrete_step(self, X, u, params, dt: float, method: str = "rk4") -> np.ndarray:
        """One step of length ``dt`` with the command held constant (zero-order hold).

        Args:
            method: ``"rk4"`` (classical Runge-Kutta) or ``"semi_implicit_euler"`` (velocities
                first, then positions with the new velocities); see `integrate`.

        Raises:
            ValueError: for an unknown ``method``.
        """
        X = as_scalars(X, NUM_STATES, "X")
        return integrate(lambda x, _: self.continuous_dynamics(x, u, params), X, u, float(dt),
                         method, stack)

    def _params(self, params) -> list:
        return as_scalars(params, self.num_parameters(), "params")
