"""Online identification of the physics model's friction coefficient (RMPC, "friction" features).

The residual RLS (`dart_drake.systems.rls`) corrects a smooth friction law with a linear
residual; it cannot move where stiction lets go. This estimator identifies the physics model's
own Coulomb coefficient mu instead, so the MPC plans on the stiction law with the object's
friction. Two kinds of evidence, both exact consequences of that law:

* **Sliding** (speed >= ``min_speed`` at both ends of a period, no reversal): the friction per
  unit mass the measurement implies, f = g_t - B v - a (g_t the tangential drive of
  `effective_gravity`, a the finite-difference acceleration), is mu n S(s) along the motion
  (S the Stribeck factor, n the normal force per unit mass). Projected on the direction of
  motion this is one scalar linear regression, phi = n S(s), target f . v/|v|, updated by RLS
  with forgetting and a covariance kept in [``p_min``, ``p0``].
* **Holding** (slower than ``hold_speed`` for a window of ``hold_time``): stiction held the
  object against the drive, so mu >= (|sum g_t| - |dv| / T) / (r_s sum n) over the window
  (`hold_bound`; dv the velocity gained in it). The largest such bound (times
  ``hold_margin``) is a floor under the estimate: an object that a 0.15 rad tilt does not
  move has mu > 0.15 whatever the sliding samples said. Until sliding contradicts it: a
  sliding stretch of ``floor_release_time`` that reads lower lowers it (the simulated
  contact can hold an object above mu for a window while the tray swings fast).

Both read the drive of a tray whose origin is fixed (the model's assumption, which the gimbal
meets). The dual-arm's tray is held by compliant grasps and shakes while the object slides;
with ``tray_acceleration`` the drive and the normal force include the tray
origin's measured translational acceleration, from the ``tray_velocity`` input
(docs/simulation.md, "The dual-arm's tray shakes").

Caution: the output plans with mu_plan = max(floor, mu_hat - caution sqrt(P)), the low end of
what the estimator still allows. A low friction is the dangerous error (the object slides
farther than planned, towards the edge); as sliding data shrink P the plan tightens to mu_hat.
Forgetting keeps P above a floor (about (1 - lambda) / phi^2), so the plan stays below mu_hat
while anything slides. Once the object has slid (an update) and then rested for ``rest_time``,
the plan uses ``rest_caution`` standard deviations instead: the risk caution guards against is
gone at rest, and a low mu there makes the end game's tilt too small to break stiction.
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from dart_drake.dynamics.base import NUM_INPUTS, NUM_STATES, vector_in_tray
from dart_drake.dynamics.physics import PhysicsObjectTrayModel, effective_gravity
from dart_drake.systems.rls import servo_command_for_measured_acceleration

#: Entries of the ``diagnostics`` output, in order.
DIAGNOSTIC_NAMES = ("mu_estimate", "mu_std", "mu_floor", "mu_planned", "num_updates",
                    "num_hold_bounds", "innovation")
#: v_WT of a tray whose origin is fixed (read only).
_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False
#: Entries of the ``estimate`` state, in order.
(_MU, _P, _FLOOR, _HELD, _UPDATES, _BOUNDS, _INNOVATION, _GX, _GY, _N, _VX, _VY,
 _REST, _SLID, _SLID_TARGET, _SLID_PHI) = range(16)
_WINDOW_ZEROS = (0.0,) * (_REST - _GX)


@dataclasses.dataclass
class FrictionRlsConfig:
    """Configuration of :class:`FrictionRlsEstimator` (loadable with ``yaml_load_typed``).

    Attributes:
        enabled: RMPC identifies the physics model's friction with this estimator instead
            of the residual's z (``rls`` and ``rls_model``); read by `MakeClosedLoop`.
        forgetting: Forgetting factor lambda in (0, 1] of the sliding regression.
        p0: Prior variance of mu (the estimate starts at the model's nominal mu); also the
            bound on the variance, so that it cannot wind up while nothing slides.
        p_min: Floor on the variance (> 0).
        period: Update period T, s; also the finite-difference interval of the velocities.
        command_lag: As `RlsEstimatorConfig.command_lag` (used for the servo's acceleration
            only with ``tilt_acceleration: command``).
        tilt_acceleration: "measured" (the tilt rates' finite difference, as
            `RlsEstimatorConfig`) or "command" (the model's servo under the lagged command).
        min_speed: Sliding gate, m/s: a period is a sliding sample when the speed on the
            sliding axes is at least this at both of its ends. 0.03 rather than 0.01: with
            the slow samples of a 2 kg mu 0.1 cylinder leaving and entering stiction its
            planned mu fell to 0.017 and its command chattered (docs/rmpc.md).
        max_innovation: Clip of |target - phi mu| in the update, m/s^2 (0 = off).
        hold_speed: Holding gate, m/s: slower than this on the sliding axes...
        hold_time: ...for a window this long, s, and the window's drive gives a floor.
        hold_margin: The floor is this fraction of `hold_bound` (in (0, 1]), a margin for
            the regularised friction of a simulator or the noise of a real estimate.
        mu_min, mu_max: Bounds on the estimate.
        caution: Standard deviations below the estimate the plan uses (>= 0; 0 = plan
            with the estimate).
        rest_caution: ...instead, once the object has slid and then been slower than
            ``hold_speed`` (on both axes, for every shape) for ``rest_time`` s (>= 0); any
            motion restores ``caution``. 0: at rest the plan is the estimate (docs/rmpc.md,
            "Caution at rest").
        rest_time: s (> 0).
        floor_release_time: s (>= 0; 0 = off; the default 0.1 s is ``hold_time``'s, chosen
            before any run). When the object has slid this long without
            a break (a sliding sample in every period) and those samples read a friction
            sum(target) / sum(phi) below the floor, the floor falls to that reading; a
            hold window raises it again. Without it a floor is permanent, and the simulated
            contact can hold an object at 1.3 mu for a window while the tray swings at
            1 rad/s (docs/rmpc.md, "A floor the sliding contradicts").
        tray_acceleration: Subtract the tray origin's translational acceleration (the
            ``tray_velocity`` input differenced over the period) from the drive;
            without the input connected, or false, the origin is taken as fixed. Off by
            default: on the dual-arm it brings the estimate closer to mu, but in 20 s
            development episodes more of them ended 2-4 mm short (docs/rmpc.md).
    """

    enabled: bool = False
    forgetting: float = 0.995
    p0: float = 0.0025
    p_min: float = 1e-8
    period: float = 0.002
    command_lag: int = 1
    tilt_acceleration: str = "measured"
    min_speed: float = 0.03
    max_innovation: float = 0.0
    hold_speed: float = 0.002
    hold_time: float = 0.1
    hold_margin: float = 0.98
    mu_min: float = 0.01
    mu_max: float = 1.0
    caution: float = 1.0
    rest_caution: float = 0.0
    rest_time: float = 0.5
    floor_release_time: float = 0.1
    tray_acceleration: bool = False

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Checks every field.

        Raises:
            ValueError: naming the offending field and its value.
        """
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.type is float and (isinstance(value, bool)
                                        or not isinstance(value, (int, float))
                                        or not math.isfinite(value)):
                raise ValueError(f"FrictionRlsConfig.{field.name} must be a finite number, "
                                 f"got {value!r}")
        for name in ("enabled", "tray_acceleration"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"FrictionRlsConfig.{name} must be a bool, "
                                 f"got {getattr(self, name)!r}")
        if not 0.0 < self.forgetting <= 1.0:
            raise ValueError(f"FrictionRlsConfig.forgetting must be in (0, 1], "
                             f"got {self.forgetting!r}")
        if not 0.0 < self.hold_margin <= 1.0:
            raise ValueError(f"FrictionRlsConfig.hold_margin must be in (0, 1], "
                             f"got {self.hold_margin!r}")
        for name in ("p0", "p_min", "period", "mu_max", "rest_time"):
            if getattr(self, name) <= 0:
                raise ValueError(f"FrictionRlsConfig.{name} must be > 0, "
                                 f"got {getattr(self, name)!r}")
        for name in ("min_speed", "max_innovation", "hold_speed", "hold_time", "mu_min",
                     "caution", "rest_caution", "floor_release_time"):
            if getattr(self, name) < 0:
                raise ValueError(f"FrictionRlsConfig.{name} must be >= 0, "
                                 f"got {getattr(self, name)!r}")
        if self.p_min > self.p0:
            raise ValueError(f"FrictionRlsConfig.p_min ({self.p_min!r}) must be <= p0 "
                             f"({self.p0!r})")
        if self.mu_min >= self.mu_max:
            raise ValueError(f"FrictionRlsConfig.mu_min ({self.mu_min!r}) must be < mu_max "
                             f"({self.mu_max!r})")
        if (isinstance(self.command_lag, bool) or not isinstance(self.command_lag, int)
                or self.command_lag < 0):
            raise ValueError("FrictionRlsConfig.command_lag must be an int >= 0, "
                             f"got {self.command_lag!r}")
        if self.tilt_acceleration not in ("command", "measured"):
            raise ValueError("FrictionRlsConfig.tilt_acceleration must be 'command' or "
                             f"'measured', got {self.tilt_acceleration!r}")


def friction_samples(model: PhysicsObjectTrayModel, X_prev, X, u_used, period: float,
                     min_speed: float, config=None,
                     a_T=(0.0, 0.0, 0.0)) -> list[tuple[float, float]]:
    """The sliding samples (phi, target) of one period, each with target = phi mu for the
    model's friction law in the sliding regime (see the module docstring); [] when the
    object did not slide for the whole period along an axis that has friction. ``config``:
    the model's config if the caller holds a copy (``model.config`` copies it). ``a_T``: the
    tray origin's translational acceleration over the period, in T (m/s^2), which acts on
    the object as the specific force -a_T (`tray_acceleration_in_tray`)."""
    if model.shape == "sphere":
        return []
    c = config if config is not None else model.config
    v0, v1 = np.asarray(X_prev[2:4]), np.asarray(X[2:4])
    # The sliding gates first: most periods of an episode are not sliding samples, and the
    # drive below is most of a sample's cost.
    if c.shape == "cylinder":
        axes = (0,) if min(abs(v0[0]), abs(v1[0])) >= min_speed and v0[0] * v1[0] > 0.0 else ()
    elif c.friction_direction == "per_axis":
        axes = tuple(j for j in (0, 1)
                     if min(abs(v0[j]), abs(v1[j])) >= min_speed and v0[j] * v1[j] > 0.0)
    else:
        # np.linalg.norm of a float vector is sqrt(v . v): the same numbers, at 500 Hz
        # without its overhead.
        s0, s1 = math.sqrt(v0.dot(v0)), math.sqrt(v1.dot(v1))
        axes = (0, 1) if min(s0, s1) >= min_speed and float(v0 @ v1) > 0.0 else ()
    if not axes:
        return []
    params = model.nominal_parameters()
    ratio = params[model.parameter_index("stiction_ratio")]
    v_s = params[model.parameter_index("stribeck_velocity")]
    B = params[model.parameter_index("viscous_damping")]
    g_eff, _, _ = effective_gravity(model, c, X_prev, u_used)
    n = a_T[2] - g_eff[2]
    if n <= 0.0:
        return []
    accel = (np.asarray(X[2:4]) - np.asarray(X_prev[2:4])) / period
    friction = np.array([g_eff[0] - a_T[0], g_eff[1] - a_T[1]]) - B * v0 - accel

    def stribeck(s):
        return 1.0 + (ratio - 1.0) * math.exp(-s / v_s)

    if c.shape == "cylinder":
        # Slipping along its axis while rolling across, the contact's friction points along
        # the slip and has the magnitude mu n; its y part is what the roll needs. The x part
        # alone would read low whenever the roll accelerates.
        magnitude = float(np.linalg.norm(friction))
        sign = math.copysign(1.0, friction[0] * (v0[0] + v1[0]))
        return [(n * stribeck(0.5 * abs(v0[0] + v1[0])), sign * magnitude)]
    if c.friction_direction == "per_axis":
        return [(n * stribeck(0.5 * abs(v0[j] + v1[j])),
                 math.copysign(1.0, v0[j] + v1[j]) * friction[j]) for j in axes]
    v_mid = 0.5 * (v0 + v1)
    s = float(np.linalg.norm(v_mid))
    return [(n * stribeck(s), float(friction @ v_mid) / s)]


def hold_drive(model: PhysicsObjectTrayModel, X, u_used, config=None,
               a_T=(0.0, 0.0, 0.0)) -> tuple[float, float, float]:
    """(g_t on the sliding axes, n) at X, per unit mass: the drive a held object's friction
    balances (x only for the cylinder; g_t_y is then 0) and the normal force. ``config`` and
    ``a_T`` as in `friction_samples`."""
    g_eff, _, _ = effective_gravity(
        model, config if config is not None else model.config, X, u_used)
    gy = 0.0 if model.shape == "cylinder" else float(g_eff[1] - a_T[1])
    return float(g_eff[0] - a_T[0]), gy, float(a_T[2] - g_eff[2])


def tray_acceleration_in_tray(X_prev, v_WT_prev, v_WT, period: float) -> tuple:
    """The tray origin's translational acceleration over one period, expressed in T at
    X_prev's tilt: R_WT^T (v_WT - v_WT_prev) / period (the velocities in W, m/s)."""
    return vector_in_tray(X_prev[4], X_prev[5],
                          [(v_WT[i] - v_WT_prev[i]) / period for i in range(3)])


def hold_bound(model: PhysicsObjectTrayModel, drive_sum, normal_sum: float,
               period: float, velocity_change=(0.0, 0.0)) -> float:
    """The least mu that explains a window in which the object stayed (nearly) at rest: the
    friction's impulse is the drive's less the momentum gained, period sum g_t - dv, and
    |friction| <= r_s mu n at every instant, so mu >= (|sum g_t| - |dv| / period) /
    (r_s sum n) (sums over the window's samples, per unit mass; nan for a sphere or without
    contact). Summed over the window, not taken per instant: a brief spike of the drive (the
    tray's angular acceleration) does not move an object in a few milliseconds and proves
    nothing."""
    if model.shape == "sphere" or normal_sum <= 0.0:
        return math.nan
    ratio = model.nominal_parameters()[model.parameter_index("stiction_ratio")]
    dv = math.hypot(velocity_change[0], velocity_change[1])
    impulse = math.hypot(drive_sum[0], drive_sum[1]) - dv / period
    return max(impulse, 0.0) / (ratio * normal_sum)


def sliding_speed(model: PhysicsObjectTrayModel, X) -> float:
    """Speed on the axes where friction acts (x only for the cylinder), m/s."""
    if model.shape == "cylinder":
        return abs(float(X[2]))
    return math.hypot(float(X[2]), float(X[3]))


class FrictionRlsEstimator(LeafSystem):
    """Identifies the friction coefficient of a `PhysicsObjectTrayModel` online.

    Every ``period`` s (first event at t = 0; also a forced discrete update) it reads X_k and
    the tilt command u_k and applies the sliding regression and the holding floor of the
    module docstring to the period X_{k-1} -> X_k.

    Input ports:
        object_state (8): X as in ``dart_drake.dynamics.base``.
        tilt_command (2): (roll_cmd, pitch_cmd), rad.
        tray_velocity (3, optional): v_WT, the tray origin's velocity in W (m/s), sampled
            with object_state (`ObjectStateEstimator`'s port of that name); differenced
            over the period it is the origin's acceleration (``tray_acceleration``).
            Unconnected: the origin is fixed.

    State (discrete groups; H = max(1, command_lag)):
        0 ``estimate`` (16): mu_hat, P, floor, time held in the current window (s),
          updates, floors raised, last innovation (m/s^2), the window's sums of the
          drive (x, y) and of the normal force (m/s^2), the velocity at its start (m/s;
          x only for the cylinder), the time at rest since the last motion (s; counted
          once something has slid), and the current sliding stretch: its duration (s) and
          the sums of its samples' targets and regressors (``floor_release_time``).
        1 ``samples`` (8 + 2 H + 3 + 1): X_{k-1}, u_{k-1}, ..., u_{k-H}, v_WT_{k-1} (the
          tray origin's velocity, m/s), samples stored (0..H).

    Output ports:
        parameters (model.num_parameters): the model's nominal parameters with mu replaced by
            the planned mu = clip(max(floor, mu_hat - k sqrt(P)), mu_min, mu_max), k =
            ``caution`` or, at rest, ``rest_caution``.
        diagnostics (7): see ``DIAGNOSTIC_NAMES``.

    A sample with a non-finite entry is skipped and the estimator re-primes (as
    `RlsEstimator`). For a sphere nothing is identified (friction does not enter its model).
    """

    def __init__(self, model: PhysicsObjectTrayModel, config: "FrictionRlsConfig | None" = None):
        super().__init__()
        self._config = dataclasses.replace(config) if config is not None else FrictionRlsConfig()
        self._config.validate()
        c = self._config
        self._model = model
        self._model_config = model.config  # a copy, read at 500 Hz
        self._nominal = np.array(model.nominal_parameters(), dtype=float)
        self._mu_index = model.parameter_index("mu")
        mu0 = float(np.clip(self._nominal[self._mu_index], c.mu_min, c.mu_max))
        self._history = max(1, c.command_lag)
        self._estimate_index = self.DeclareDiscreteState(
            np.array([mu0, c.p0] + [0.0] * (_SLID_PHI - 1)))
        self._samples_index = self.DeclareDiscreteState(
            np.zeros(NUM_STATES + NUM_INPUTS * self._history + 3 + 1))
        self._state_port = self.DeclareVectorInputPort("object_state", NUM_STATES)
        self._command_port = self.DeclareVectorInputPort("tilt_command", NUM_INPUTS)
        self._tray_velocity_port = self.DeclareVectorInputPort("tray_velocity", 3)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=c.period, offset_sec=0.0,
                                                update=self._update)
        self.DeclareForcedDiscreteUpdateEvent(self._update)
        self.DeclareVectorOutputPort("parameters", BasicVector(self._nominal.size),
                                     self._calc_parameters,
                                     {self.discrete_state_ticket(self._estimate_index)})
        self.DeclareVectorOutputPort("diagnostics", BasicVector(len(DIAGNOSTIC_NAMES)),
                                     self._calc_diagnostics,
                                     {self.discrete_state_ticket(self._estimate_index)})

    @property
    def config(self) -> FrictionRlsConfig:
        """A copy of the estimator's configuration."""
        return dataclasses.replace(self._config)

    @property
    def model(self) -> PhysicsObjectTrayModel:
        return self._model

    def estimate_state_index(self):
        """DiscreteStateIndex of the ``estimate`` group."""
        return self._estimate_index

    def planned_friction(self, estimate) -> float:
        """The mu the MPC plans with, from an ``estimate`` state vector."""
        c = self._config
        k = c.rest_caution if estimate[_REST] >= c.rest_time - 1e-12 else c.caution
        mu = max(estimate[_FLOOR], estimate[_MU] - k * math.sqrt(estimate[_P]))
        return float(min(max(mu, c.mu_min), c.mu_max))

    def _calc_parameters(self, context, output):
        estimate = context.get_discrete_state(self._estimate_index).get_value()
        params = self._nominal.copy()
        params[self._mu_index] = self.planned_friction(estimate)
        output.SetFromVector(params)

    def _calc_diagnostics(self, context, output):
        e = context.get_discrete_state(self._estimate_index).get_value()
        output.SetFromVector([e[_MU], math.sqrt(e[_P]), e[_FLOOR], self.planned_friction(e),
                              e[_UPDATES], e[_BOUNDS], e[_INNOVATION]])

    def _update(self, context, discrete_state):
        c = self._config
        # Eval gives a fresh float array (a copy of the port's value).
        X = np.asarray(self._state_port.Eval(context), dtype=float)
        u = np.asarray(self._command_port.Eval(context), dtype=float)
        shaken = c.tray_acceleration and self._tray_velocity_port.HasValue(context)
        v_WT = (np.asarray(self._tray_velocity_port.Eval(context), dtype=float) if shaken
                else _ZERO3)
        samples = context.get_discrete_state(self._samples_index).get_value()
        samples_out = discrete_state.get_mutable_vector(self._samples_index)
        isfinite = math.isfinite
        if not (all(map(isfinite, X)) and all(map(isfinite, u))
                and (not shaken or all(map(isfinite, v_WT)))):
            samples_out.SetAtIndex(samples.size - 1, 0.0)
            return
        history = samples[NUM_STATES:-4]
        stored = int(samples[-1])
        samples_out.SetFromVector(np.concatenate(
            [X, u, history[:-NUM_INPUTS], v_WT, [min(stored + 1, self._history)]]))
        if stored < self._history:
            return
        X_prev = samples[:NUM_STATES]
        a_T = (tray_acceleration_in_tray(X_prev, samples[-4:-1], v_WT, c.period) if shaken
               else (0.0, 0.0, 0.0))
        if c.tilt_acceleration == "measured":
            u_used = servo_command_for_measured_acceleration(self._model, X_prev, X, c.period)
        else:
            lag = c.command_lag
            u_used = u if lag == 0 else history[NUM_INPUTS * (lag - 1):NUM_INPUTS * lag]
        # A list of floats: the same arithmetic as on the array's entries, without numpy's
        # scalar overhead (this runs at 500 Hz).
        e = context.get_discrete_state(self._estimate_index).get_value().tolist()
        slid = False
        for phi, target in friction_samples(self._model, X_prev, X, u_used, c.period,
                                            c.min_speed, self._model_config, a_T):
            if not (math.isfinite(phi) and math.isfinite(target)):
                continue
            innovation = target - phi * e[_MU]
            clipped = innovation
            if c.max_innovation > 0.0:
                clipped = max(-c.max_innovation, min(c.max_innovation, innovation))
            P = e[_P]
            denom = c.forgetting + phi * phi * P
            e[_MU] += P * phi * clipped / denom
            e[_P] = min(max((P - (P * phi) ** 2 / denom) / c.forgetting, c.p_min), c.p0)
            e[_UPDATES] += 1.0
            e[_INNOVATION] = innovation
            e[_SLID_TARGET] += target
            e[_SLID_PHI] += phi
            slid = True
        if not slid:
            e[_SLID] = e[_SLID_TARGET] = e[_SLID_PHI] = 0.0
        elif c.floor_release_time > 0.0:
            e[_SLID] += c.period
            if e[_SLID] >= c.floor_release_time - 1e-12 and e[_SLID_PHI] > 0.0:
                reading = e[_SLID_TARGET] / e[_SLID_PHI]
                if reading < e[_FLOOR]:
                    e[_FLOOR] = max(reading, 0.0)
                e[_SLID] = e[_SLID_TARGET] = e[_SLID_PHI] = 0.0
        cylinder = self._model.shape == "cylinder"
        speed = max(sliding_speed(self._model, X_prev), sliding_speed(self._model, X))
        if self._model.shape != "sphere" and speed < c.hold_speed:
            gx, gy, n = hold_drive(self._model, X_prev, u_used, self._model_config, a_T)
            if e[_HELD] == 0.0:
                e[_VX], e[_VY] = X_prev[2], (0.0 if cylinder else X_prev[3])
            e[_HELD] += c.period
            e[_GX] += gx
            e[_GY] += gy
            e[_N] += n
            if e[_HELD] >= c.hold_time - 1e-12:
                dv = (X[2] - e[_VX], 0.0 if cylinder else X[3] - e[_VY])
                bound = c.hold_margin * hold_bound(self._model, (e[_GX], e[_GY]), e[_N],
                                                   c.period, dv)
                if math.isfinite(bound) and bound > e[_FLOOR]:
                    e[_FLOOR] = min(bound, c.mu_max)
                    e[_BOUNDS] += 1.0
                e[_HELD] = 0.0
                e[_GX:_REST] = _WINDOW_ZEROS  # the next window
        else:
            e[_HELD] = 0.0
            e[_GX:_REST] = _WINDOW_ZEROS
        # At rest on both axes (a cylinder rolling along y is not at rest).
        still = max(math.hypot(X_prev[2], X_prev[3]), math.hypot(X[2], X[3])) < c.hold_speed
        e[_REST] = e[_REST] + c.period if still and e[_UPDATES] > 0 else 0.0
        e[_MU] = min(max(e[_MU], c.mu_min, e[_FLOOR]), c.mu_max)
        discrete_state.get_mutable_vector(self._estimate_index).SetFromVector(e)
