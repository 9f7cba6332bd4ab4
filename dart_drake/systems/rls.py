"""Online identification of the residual model's z by recursive least squares (the RMPC).

Per translational axis j, the paper's update with forgetting factor lambda, regressor
phi = phi_j(X_{k-1}) and target a_tilde = (v_k - v_{k-1}) / T - a_bar(X_{k-1}, u):

    K = P phi / (lambda + phi^T P phi)
    z <- z + K (a_tilde - phi^T z)
    P <- (P - K phi^T P) / lambda

With lambda < 1 and no excitation in some direction of feature space (the object at rest:
phi = [0, 0, 1]), P grows as lambda^-k in that direction ("covariance wind-up"), and the
next burst of excitation makes z jump. Every update therefore keeps P exactly symmetric,
with eigenvalues >= ``p_min_eigenvalue`` and trace <= ``trace_max``
(:func:`condition_covariance`, run only when a cheap certificate fails, see
:func:`rls_update`). When the trace exceeds the bound, the default caps the largest
eigenvalues (those of the unexcited directions) so that the trace drops to
``trace_reset_fraction * trace_max``, and leaves the excited directions, and hence the
forgetting there, untouched. Rescaling all of P instead ("rescale") also bounds the trace,
but at the bound it cancels the forgetting in every direction: the estimator then averages
over its whole history and stops tracking changes of, e.g., the bias (docs/tuning.md).
"""

import dataclasses
import math
from typing import NamedTuple

import numpy as np
from pydrake.systems.framework import LeafSystem

from dart_drake.dynamics.base import NUM_INPUTS, NUM_STATES
from dart_drake.dynamics.residual import AXES, ResidualObjectTrayModel

TRACE_BOUNDS = ("cap_eigenvalues", "rescale")
TILT_ACCELERATIONS = ("command", "measured")
#: Entries of the ``diagnostics`` output, in order.
DIAGNOSTIC_NAMES = (
    "innovation_x", "innovation_y", "trace_P_x", "trace_P_y", "num_updates", "num_skipped",
)


@dataclasses.dataclass
class RlsEstimatorConfig:
    """Configuration of :class:`RlsEstimator` (loadable with ``yaml_load_typed``).

    Attributes:
        forgetting: Forgetting factor lambda in (0, 1] (memory ~ 1 / (1 - lambda) updates).
        p0: Initial covariance, P = p0 I per axis.
        period: Update period T, s; also the finite-difference interval of the velocities.
        trace_max: Bound on trace(P) of each axis.
        p_min_eigenvalue: Floor on the eigenvalues of P (>= 0).
        max_innovation: Clip of |a_tilde - phi^T z| used in the update, m/s^2 (0 = off),
            against acceleration outliers such as impacts; the diagnostics report the
            unclipped innovation.
        trace_bound: "cap_eigenvalues" (default, see the module docstring) or "rescale"
            (scale P as a whole).
        trace_reset_fraction: A P whose trace exceeds trace_max is brought to this fraction
            of it (in (0, 1]); < 1 is hysteresis that makes the eigendecomposition run once
            every ~ln(1/fraction) / (1 - lambda) updates rather than at each one while the
            excitation is missing.
        command_lag: Which ``tilt_command`` sample drove the motion between the last two
            ``object_state`` samples, counted back from the current sample (>= 0). The
            nominal acceleration of that interval is evaluated with it. 1 (default): the
            state comes undelayed from a plant that samples the same command signal at the
            same instants (in Drake, simultaneous discrete updates all read the
            pre-update values, so the command read with X_{k-1} drove X_{k-1} -> X_k).
            2: the state arrives one period late, e.g. through a sampled
            ``ObjectStateEstimator`` or a ``ZeroOrderHold`` (add the estimator's
            ``delay_steps``; a ``DiscreteTimeDelay`` of d steps counts d + 1 periods). 0:
            the command reaches the estimator one period later than the plant. In general:
            1 + (periods of delay on the state path) - (periods on the estimator's command
            path), all as seen by a system updating at the same instants.
        clip_to_bounds: Project z onto the model's parameter bounds after each update.
        min_speed: Excitation gate, m/s: axis j is updated only while the object moves
            along it, max(|v_j(X_{k-1})|, |v_j(X_k)|) >= min_speed (0 = always). At rest
            the tray's stiction holds the object with whatever force it takes, which no
            smooth friction feature can explain: such samples push the bias term toward
            -g sin(tilt) and corrupt the friction estimate for the next motion.
            default.yaml sets 0.01; a higher gate keeps more objects on the tray but gates
            out the slow creep that learns a friction deficit (docs/tuning.md).
        onset_delay: Break-away gate, s: axis j is updated only once it has passed the
            ``min_speed`` gate for this long without a break (0 = at once). Leaving
            stiction, the object's first tens of milliseconds of motion follow the
            Stribeck drop, which no smooth feature explains; fitted, they throw z far off
            just when the MPC starts to brake. Off by default: it halves the dual-arm drops,
            but with the nominal friction wrong by 2x it is too late to learn the first
            slide (docs/tuning.md).
        tilt_acceleration: Which tray angular acceleration a_bar is evaluated with.
            "command": the model's servo driven by the lagged command (``command_lag``).
            "measured": the tilt rates' finite difference over the same interval, fed to
            the model through the command that makes its servo produce exactly that
            acceleration (u = theta + (theta_ddot + 2 zeta wn theta_dot) / wn^2). The
            real tilt is shaped (rate and acceleration limits) before any servo acts, so
            only the measurement gets the Euler term alpha x p_TO, about 3 m/s^2 at the
            start of a 0.3 rad step, right; the command is then not used.
    """

    forgetting: float = 0.995
    p0: float = 1e3
    period: float = 0.002
    trace_max: float = 1e4
    p_min_eigenvalue: float = 1e-9
    max_innovation: float = 0.0
    trace_bound: str = "cap_eigenvalues"
    trace_reset_fraction: float = 0.9
    command_lag: int = 1
    clip_to_bounds: bool = True
    min_speed: float = 0.0
    onset_delay: float = 0.0
    tilt_acceleration: str = "command"

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Checks every field.

        Raises:
            ValueError: naming the offending field and its value.
        """
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.type is float:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValueError(f"RlsEstimatorConfig.{field.name} must be a number, "
                                     f"got {value!r}")
                if not math.isfinite(value):
                    raise ValueError(f"RlsEstimatorConfig.{field.name} must be finite, "
                                     f"got {value!r}")
        if not 0.0 < self.forgetting <= 1.0:
            raise ValueError(f"RlsEstimatorConfig.forgetting must be in (0, 1], "
                             f"got {self.forgetting!r}")
        for name in ("p0", "period", "trace_max"):
            if getattr(self, name) <= 0:
                raise ValueError(f"RlsEstimatorConfig.{name} must be > 0, "
                                 f"got {getattr(self, name)!r}")
        if not 0.0 < self.trace_reset_fraction <= 1.0:
            raise ValueError("RlsEstimatorConfig.trace_reset_fraction must be in (0, 1], "
                             f"got {self.trace_reset_fraction!r}")
        for name in ("p_min_eigenvalue", "max_innovation", "min_speed", "onset_delay"):
            if getattr(self, name) < 0:
                raise ValueError(f"RlsEstimatorConfig.{name} must be >= 0, "
                                 f"got {getattr(self, name)!r}")
        if self.trace_bound not in TRACE_BOUNDS:
            raise ValueError(f"RlsEstimatorConfig.trace_bound must be one of {TRACE_BOUNDS}, "
                             f"got {self.trace_bound!r}")
        if (isinstance(self.command_lag, bool) or not isinstance(self.command_lag, int)
                or self.command_lag < 0):
            raise ValueError("RlsEstimatorConfig.command_lag must be an int >= 0, "
                             f"got {self.command_lag!r}")
        if self.tilt_acceleration not in TILT_ACCELERATIONS:
            raise ValueError("RlsEstimatorConfig.tilt_acceleration must be one of "
                             f"{TILT_ACCELERATIONS}, got {self.tilt_acceleration!r}")
        if not isinstance(self.clip_to_bounds, bool):
            raise ValueError(f"RlsEstimatorConfig.clip_to_bounds must be a bool, "
                             f"got {self.clip_to_bounds!r}")

    def check_dimension(self, num_features: int) -> None:
        """Checks that ``trace_max`` leaves room for the eigenvalue floor in ``num_features``.

        Raises:
            ValueError: if trace_max <= num_features * p_min_eigenvalue.
        """
        if self.trace_reset_fraction * self.trace_max <= num_features * self.p_min_eigenvalue:
            raise ValueError(
                f"RlsEstimatorConfig.trace_max ({self.trace_max!r}) times "
                f"trace_reset_fraction ({self.trace_reset_fraction!r}) must exceed "
                f"{num_features} * p_min_eigenvalue ({self.p_min_eigenvalue!r})"
            )

    def update_options(self) -> dict:
        """The keyword arguments of :func:`rls_update` this configuration implies."""
        return dict(forgetting=self.forgetting, trace_max=self.trace_max,
                    p_min_eigenvalue=self.p_min_eigenvalue,
                    max_innovation=self.max_innovation, trace_bound=self.trace_bound,
                    trace_reset=self.trace_reset_fraction * self.trace_max)

    def initial_covariance(self, num_features: int) -> tuple[np.ndarray, float]:
        """(P0, a lower bound on its eigenvalues): p0 I conditioned like every updated P."""
        return _condition(self.p0 * np.eye(num_features), self.trace_max,
                          self.p_min_eigenvalue, self.trace_bound,
                          self.trace_reset_fraction * self.trace_max)


def _cap_eigenvalues(w: np.ndarray, total: float) -> np.ndarray:
    """min(w, c) with the common cap c for which the result sums to ``total`` < sum(w)."""
    ws = sorted(w.tolist())
    n = len(ws)
    below = 0.0
    for k in range(n):
        c = (total - below) / (n - k)
        if c <= ws[k]:
            return np.minimum(w, c)
        below += ws[k]
    return w


#: Relative size of the rounding error of one update or reconstruction of an m x m P,
#: per unit of m * trace(P): a generous multiple of the unit roundoff.
_ROUNDING = 8.0 * np.finfo(float).eps


def _condition(P: np.ndarray, trace_max: float, p_min_eigenvalue: float, trace_bound: str,
               trace_reset: "float | None") -> tuple[np.ndarray, float]:
    """:func:`condition_covariance` plus a certified lower bound on the result's eigenvalues."""
    P = 0.5 * (P + P.T)
    n = P.shape[0]
    w, V = np.linalg.eigh(P)
    floored = np.maximum(w, p_min_eigenvalue)
    total = float(floored.sum())
    if total > trace_max:
        target = trace_max if trace_reset is None else min(trace_reset, trace_max)
        if trace_bound == "rescale":
            s = (target - n * p_min_eigenvalue) / (total - n * p_min_eigenvalue)
            floored = p_min_eigenvalue + s * (floored - p_min_eigenvalue)
        else:
            floored = _cap_eigenvalues(floored, target)
        total = float(floored.sum())
    slack = _ROUNDING * n * total
    if np.array_equal(floored, w):
        return P, float(w.min()) - slack  # Nothing to change: keep P bit for bit.
    P = (V * floored) @ V.T
    return 0.5 * (P + P.T), float(floored.min()) - slack


def condition_covariance(P: np.ndarray, trace_max: float, p_min_eigenvalue: float,
                         trace_bound: str = "cap_eigenvalues",
                         trace_reset: "float | None" = None) -> np.ndarray:
    """Returns P symmetrised, with eigenvalues >= p_min_eigenvalue and trace <= trace_max.

    Requires ``trace_max > n * p_min_eigenvalue``.

    Args:
        P: Square covariance matrix.
        trace_max: Trace bound.
        p_min_eigenvalue: Eigenvalue floor.
        trace_bound: "cap_eigenvalues" (cap the largest eigenvalues at the common value that
            brings the trace to ``trace_reset``) or "rescale" (scale every eigenvalue's
            excess over the floor by a common factor, i.e. essentially P as a whole).
        trace_reset: Trace a matrix over the bound is brought to (<= trace_max; default
            trace_max). Less than trace_max is hysteresis: a steadily growing P is then
            conditioned once every few updates instead of at every one.
    """
    return _condition(P, trace_max, p_min_eigenvalue, trace_bound, trace_reset)[0]


def project_onto_bounds(z: np.ndarray, P: np.ndarray, lower, upper) -> np.ndarray:
    """Moves ``z`` into the box [lower, upper] in the metric of the information P^-1.

    The least-squares estimate with one bound active is z - P e_i (z_i - b_i) / P_ii: the
    other entries move along the estimate's correlation with entry i instead of staying
    put. A plain clip (the Euclidean projection) keeps them, which for correlated features
    (v and tanh(v / eps) while sliding one way) leaves an estimate the data contradict;
    the next updates then push against the bound again and the free entries drift without
    limit (docs/tuning.md). Violated bounds are enforced one at a
    time, the worst first, then a final clip removes what a later correction re-violated.
    With a diagonal P this is exactly the clip.
    """
    z = np.array(z, dtype=float, copy=True)
    for _ in range(z.size):
        violation = np.maximum(z - upper, 0.0) + np.minimum(z - lower, 0.0)
        i = int(np.argmax(np.abs(violation)))
        if violation[i] == 0.0 or P[i, i] <= 0.0:
            break
        z -= P[:, i] * (violation[i] / P[i, i])
        z[i] = upper[i] if violation[i] > 0.0 else lower[i]
    return np.clip(z, lower, upper)


def servo_command_for_measured_acceleration(model, X_prev, X, period: float) -> np.ndarray:
    """The command under which `model`'s tilt servo produces, at X_prev, the tray angular
    acceleration measured between X_prev and X (the tilt rates' finite difference):
    u = theta + (theta_ddot + 2 zeta wn theta_dot) / wn^2 (``tilt_acceleration:
    measured``)."""
    tilt_accel = (X[6:8] - X_prev[6:8]) * (1.0 / period)
    wn, zeta = model.servo_natural_frequency, model.servo_damping_ratio
    return X_prev[4:6] + (tilt_accel + 2.0 * zeta * wn * X_prev[6:8]) / wn**2


class RlsStep(NamedTuple):
    """Result of :func:`rls_update`.

    Attributes:
        z: Updated estimate.
        P: Updated covariance (symmetric, eigenvalues >= the floor, trace <= the bound).
        innovation: target - phi^T z_previous, unclipped.
        eig_lower_bound: A certified lower bound on P's smallest eigenvalue, to pass to the
            next update.
        conditioned: Whether the eigendecomposition ran (a guard may have acted).
    """

    z: np.ndarray
    P: np.ndarray
    innovation: float
    eig_lower_bound: float
    conditioned: bool


def rls_update(z: np.ndarray, P: np.ndarray, phi: np.ndarray, target: float, *,
               forgetting: float, trace_max: float, p_min_eigenvalue: float,
               max_innovation: float = 0.0, trace_bound: str = "cap_eigenvalues",
               trace_reset: "float | None" = None, lower=None, upper=None,
               eig_lower_bound: float = 0.0) -> RlsStep:
    """One RLS step of one axis: the paper's update, then the covariance guards.

    ``P - K phi^T P`` is formed as ``P - (P phi)(P phi)^T / (lambda + phi^T P phi)``, which
    keeps an exactly symmetric P exactly symmetric. Deciding whether a guard must act would
    need P's spectrum, so instead a lower bound l on its smallest eigenvalue is carried:
    P_new = (lambda P^-1 + phi phi^T)^-1 (Sherman-Morrison), hence
    eig_min(P_new) >= 1 / (lambda / l + |phi|^2), minus a bound on this update's rounding
    error. The trace is known in closed form. Only when the trace exceeds ``trace_max`` or
    the bound falls below the floor does the eigendecomposition run (and reset l to the
    computed spectrum), which keeps a typical update at a few numpy operations. The default
    ``eig_lower_bound=0`` always takes the safe path. Inputs must be finite (the callers,
    :class:`RecursiveLeastSquares` and :class:`RlsEstimator`, skip samples that are not).

    Args:
        z: Current estimate (m).
        P: Current covariance (m x m), symmetric positive definite.
        phi: Regressor (m).
        target: Measured value phi^T z_true + noise (here a_tilde, m/s^2).
        forgetting: lambda in (0, 1].
        trace_max, p_min_eigenvalue, trace_bound, trace_reset: See
            :func:`condition_covariance`.
        max_innovation: Clip of |target - phi^T z| in the update (0 = off).
        lower, upper: Optional elementwise bounds z is projected onto
            (:func:`project_onto_bounds`, in the metric of the updated P).
        eig_lower_bound: A lower bound on P's smallest eigenvalue (from the previous step).
    """
    Pphi = P @ phi
    denom = forgetting + float(phi @ Pphi)
    innovation = float(target - phi @ z)
    e = innovation
    if max_innovation > 0.0:
        e = max(-max_innovation, min(max_innovation, e))
    z_new = z + Pphi * (e / denom)
    inv_forgetting = 1.0 / forgetting
    P_new = (P - np.outer(Pphi, Pphi) * (1.0 / denom)) * inv_forgetting
    if lower is not None:
        z_new = project_onto_bounds(z_new, P_new, lower, upper)
    trace_old = float(P.trace())
    trace = (trace_old - float(Pphi @ Pphi) / denom) * inv_forgetting
    bound = -math.inf
    if eig_lower_bound > 0.0:
        bound = (1.0 / (forgetting / eig_lower_bound + float(phi @ phi))
                 - _ROUNDING * phi.size * 2.0 * trace_old * inv_forgetting)
    if trace <= trace_max and bound >= p_min_eigenvalue:
        return RlsStep(z_new, P_new, innovation, bound, False)
    P_new, bound = _condition(P_new, trace_max, p_min_eigenvalue, trace_bound, trace_reset)
    return RlsStep(z_new, P_new, innovation, bound, True)


class RecursiveLeastSquares:
    """One axis's RLS estimator outside a diagram (tests, benchmarks, offline fits).

    Attributes ``z``, ``P``, ``eig_lower_bound``, ``num_updates``, ``num_skipped`` and
    ``num_conditioned`` (updates that ran the eigendecomposition) are public. Non-finite
    ``phi`` or ``target`` are skipped (state unchanged) and counted.

    Args:
        num_features: m, the length of phi and z.
        config: Forgetting factor, initial covariance and the numerical guards (``period``
            and ``command_lag`` are not used here).
        z0: Initial estimate (m); zeros by default.
        lower, upper: Optional bounds z is projected onto when ``config.clip_to_bounds``.
    """

    def __init__(self, num_features: int, config: "RlsEstimatorConfig | None" = None,
                 z0=None, lower=None, upper=None):
        self._config = dataclasses.replace(config) if config is not None else RlsEstimatorConfig()
        self._config.validate()
        self._config.check_dimension(num_features)
        c = self._config
        self.z = np.zeros(num_features) if z0 is None else np.array(z0, dtype=float)
        if self.z.shape != (num_features,):
            raise ValueError(f"z0 must have {num_features} entries, got {self.z.shape}")
        self.P, self.eig_lower_bound = c.initial_covariance(num_features)
        self._options = c.update_options()
        use_bounds = c.clip_to_bounds and lower is not None
        self._lower = np.asarray(lower, dtype=float) if use_bounds else None
        self._upper = np.asarray(upper, dtype=float) if use_bounds else None
        self.num_updates = 0
        self.num_skipped = 0
        self.num_conditioned = 0

    def update(self, phi, target: float) -> float:
        """Applies one update; returns the (unclipped) innovation, or nan if skipped."""
        phi = np.asarray(phi, dtype=float)
        # phi . phi is finite iff every entry is (or it overflows, which is as unusable).
        if not (math.isfinite(float(phi @ phi)) and math.isfinite(target)):
            self.num_skipped += 1
            return math.nan
        step = rls_update(self.z, self.P, phi, target, lower=self._lower, upper=self._upper,
                          eig_lower_bound=self.eig_lower_bound, **self._options)
        self.z, self.P, self.eig_lower_bound = step.z, step.P, step.eig_lower_bound
        self.num_updates += 1
        self.num_conditioned += step.conditioned
        return step.innovation


class RlsEstimator(LeafSystem):
    """Identifies the residual parameters z of a :class:`ResidualObjectTrayModel` online.

    Every ``period`` s (first event at t = 0; the same update is also declared as a forced
    discrete update) it reads the object state X_k and the tilt command u_k, forms per axis
    a_tilde = (v_k - v_{k-1}) / period - a_bar(X_{k-1}, u_{k-L}) with L =
    ``config.command_lag``, and applies :func:`rls_update` with phi_j(X_{k-1}).

    Input ports:
        object_state (8): X = [x, y (m), vx, vy (m/s), roll, pitch (rad), roll_rate,
            pitch_rate (rad/s)] in the tray frame (see ``dart_drake.dynamics.base``).
        tilt_command (2): (roll_cmd, pitch_cmd), rad.

    State (discrete groups; m = model.num_features, n = 2 m, H = max(1, command_lag)):
        0 ``z`` (n): the estimate, z_x then z_y (initially the model's nominal, 0).
        1 ``covariance`` (2 m^2 + 2): P_x then P_y, each row-major (initially p0 I,
          conditioned), then the certified lower bounds on their smallest eigenvalues
          (see :func:`rls_update`).
        2 ``samples`` (8 + 2 H + 1): X_{k-1}, the commands u_{k-1}, ..., u_{k-H}, and the
          number of consecutive finite samples stored (0..H).
        3 ``diagnostics`` (6): see below.
        4 ``moving`` (2): per axis, the consecutive updates it has passed the
          ``min_speed`` gate (``onset_delay``).

    Output ports (held state):
        parameters (n): z, for the MPC's parameter input.
        diagnostics (6): innovation_x, innovation_y (m/s^2, of the last update), trace_P_x,
            trace_P_y, num_updates, num_skipped.

    The first H samples (and the first H after a skip) are only stored. A sample with a
    non-finite entry in either input, or whose a_tilde is non-finite, leaves z, P and the
    stored samples unchanged, increments num_skipped and zeroes the stored count, so the
    estimator re-primes instead of differencing across the gap (that would span two periods
    with a stale command).

    Args:
        model: The residual model whose z is identified (its nominal part gives a_bar).
        config: Update rate, forgetting, command timing and numerical guards.
    """

    def __init__(self, model: ResidualObjectTrayModel,
                 config: "RlsEstimatorConfig | None" = None):
        super().__init__()
        self._config = dataclasses.replace(config) if config is not None else RlsEstimatorConfig()
        self._config.validate()
        c = self._config
        self._model = model
        m = model.num_features
        c.check_dimension(m)
        self._m = m
        self._history = max(1, c.command_lag)
        self._slices = [model.axis_slice(j) for j in AXES]
        if c.clip_to_bounds:
            self._lower = model.parameter_lower_bounds()
            self._upper = model.parameter_upper_bounds()
        else:
            self._lower = self._upper = None
        self._options = c.update_options()
        P0, bound0 = c.initial_covariance(m)
        trace0 = float(np.trace(P0))
        self._z_index = self.DeclareDiscreteState(model.nominal_parameters())
        self._P_index = self.DeclareDiscreteState(
            np.concatenate([P0.ravel(), P0.ravel(), [bound0, bound0]]))
        self._samples_index = self.DeclareDiscreteState(
            np.zeros(NUM_STATES + NUM_INPUTS * self._history + 1))
        self._diagnostics_index = self.DeclareDiscreteState(
            np.array([0.0, 0.0, trace0, trace0, 0.0, 0.0]))
        self._moving_index = self.DeclareDiscreteState(2)
        self._onset_updates = int(math.ceil(c.onset_delay / c.period - 1e-9))
        self._state_port = self.DeclareVectorInputPort("object_state", NUM_STATES)
        self._command_port = self.DeclareVectorInputPort("tilt_command", NUM_INPUTS)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=c.period, offset_sec=0.0,
                                                update=self._update)
        # The same update on demand (CalcForcedDiscreteVariableUpdate), for tests and for
        # driving the estimator outside a Simulator.
        self.DeclareForcedDiscreteUpdateEvent(self._update)
        self.DeclareStateOutputPort("parameters", self._z_index)
        self.DeclareStateOutputPort("diagnostics", self._diagnostics_index)

    @property
    def config(self) -> RlsEstimatorConfig:
        """A copy of the estimator's configuration."""
        return dataclasses.replace(self._config)

    @property
    def model(self) -> ResidualObjectTrayModel:
        return self._model

    def z_state_index(self):
        """DiscreteStateIndex of z."""
        return self._z_index

    def samples_state_index(self):
        """DiscreteStateIndex of [X_{k-1}, u_{k-1}, ..., u_{k-H}, number stored]."""
        return self._samples_index

    def moving_state_index(self):
        """DiscreteStateIndex of the per-axis consecutive moving updates."""
        return self._moving_index

    def get_covariances(self, context) -> tuple[np.ndarray, np.ndarray]:
        """(P_x, P_y) from ``context``."""
        flat = context.get_discrete_state(self._P_index).get_value()
        m2 = self._m * self._m
        return (flat[:m2].reshape(self._m, self._m).copy(),
                flat[m2:2 * m2].reshape(self._m, self._m).copy())

    def _update(self, context, discrete_state):
        c = self._config
        X = np.array(self._state_port.Eval(context), dtype=float)
        u = np.array(self._command_port.Eval(context), dtype=float)
        samples = context.get_discrete_state(self._samples_index).get_value()
        diagnostics = np.array(context.get_discrete_state(self._diagnostics_index).get_value())

        def skip():
            diagnostics[5] += 1.0
            discrete_state.get_mutable_vector(self._diagnostics_index).SetFromVector(diagnostics)
            discrete_state.get_mutable_vector(self._samples_index).SetAtIndex(
                samples.size - 1, 0.0)

        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(u))):
            skip()
            return
        history = samples[NUM_STATES:-1]  # u_{k-1}, ..., u_{k-H}
        stored = int(samples[-1])
        new_samples = np.concatenate([X, u, history[:-NUM_INPUTS],
                                      [min(stored + 1, self._history)]])
        if stored < self._history:
            discrete_state.get_mutable_vector(self._samples_index).SetFromVector(new_samples)
            return
        X_prev = samples[:NUM_STATES]
        lag = c.command_lag
        if c.tilt_acceleration == "measured":
            u_used = servo_command_for_measured_acceleration(self._model, X_prev, X, c.period)
        else:
            u_used = u if lag == 0 else history[NUM_INPUTS * (lag - 1):NUM_INPUTS * lag]
        measured = (X[2:4] - X_prev[2:4]) * (1.0 / c.period)
        target = measured - self._model.nominal_acceleration(X_prev, u_used)
        if not np.all(np.isfinite(target)):
            skip()
            return
        phis = self._model.features(X_prev)
        z = np.array(context.get_discrete_state(self._z_index).get_value())
        covariance = np.array(context.get_discrete_state(self._P_index).get_value())
        m, m2 = self._m, self._m * self._m
        moving = np.array(context.get_discrete_state(self._moving_index).get_value())
        for j in range(2):
            if max(abs(X_prev[2 + j]), abs(X[2 + j])) < c.min_speed:
                moving[j] = 0.0
                continue  # Not excited along this axis (see RlsEstimatorConfig.min_speed).
            moving[j] += 1.0
            if moving[j] <= self._onset_updates:
                continue  # Still breaking away (see RlsEstimatorConfig.onset_delay).
            s = self._slices[j]
            step = rls_update(
                z[s], covariance[j * m2:(j + 1) * m2].reshape(m, m), phis[j],
                float(target[j]), eig_lower_bound=float(covariance[2 * m2 + j]),
                lower=None if self._lower is None else self._lower[s],
                upper=None if self._upper is None else self._upper[s], **self._options)
            z[s] = step.z
            covariance[j * m2:(j + 1) * m2] = step.P.ravel()
            covariance[2 * m2 + j] = step.eig_lower_bound
            diagnostics[j] = step.innovation
            diagnostics[2 + j] = float(step.P.trace())
        diagnostics[4] += 1.0
        discrete_state.get_mutable_vector(self._moving_index).SetFromVector(moving)
        discrete_state.get_mutable_vector(self._z_index).SetFromVector(z)
        discrete_state.get_mutable_vector(self._P_index).SetFromVector(covariance)
        discrete_state.get_mutable_vector(self._samples_index).SetFromVector(new_samples)
        discrete_state.get_mutable_vector(self._diagnostics_index).SetFromVector(diagnostics)
