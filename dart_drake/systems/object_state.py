"""ObjectStateEstimator: plant outputs -> the MPC's object state in the tray frame."""

import dataclasses as dc

import numpy as np
from pydrake.common.value import Value
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import LeafSystem

from dart_drake.systems.vector3 import cross3

STATE_NAMES = ("x", "y", "vx", "vy", "roll", "pitch", "roll_rate", "pitch_rate")
#: Entries of one buffered sample: the object state (8) and the tray's velocity v_WT (3).
_SAMPLE = 11


@dc.dataclass
class ObjectStateEstimatorConfig:
    """Attributes:
        period: sampling period (s); the estimate is held between samples.
        position_noise: standard deviation of additive noise on p_TO x, y (m).
        velocity_noise: standard deviation of additive noise on v_TO x, y (m/s).
        delay_steps: measurement delay in samples (0 = the latest sample).
        seed: noise seed; the noise at sample k depends only on (seed, k).
    """

    period: float = 0.002
    position_noise: float = 0.0
    velocity_noise: float = 0.0
    delay_steps: int = 0
    seed: int = 0


def object_state_in_tray(X_WT: RigidTransform, V_WT: SpatialVelocity,
                         X_WO: RigidTransform, V_WO: SpatialVelocity) -> np.ndarray:
    """The 8-vector [x, y, vx, vy, roll, pitch, roll_rate, pitch_rate].

    (x, y) are p_TO's components, (vx, vy) those of its time derivative in T (the velocity
    of O relative to the rotating tray, expressed in T); roll, pitch and their rates are the
    tray's RollPitchYaw angles and rates (yaw is ~0 on both stations).
    """
    return np.array(_sample_in_tray(X_WT, V_WT, X_WO, V_WO))


def _sample_in_tray(X_WT, V_WT, X_WO, V_WO) -> list:
    """`object_state_in_tray`'s 8 entries, as a list of floats."""
    R_WT = X_WT.rotation()
    p_TO_W = X_WO.translation() - X_WT.translation()
    w_WT = V_WT.rotational()
    v_rel_W = V_WO.translational() - V_WT.translational() - cross3(w_WT, p_TO_W)
    R_TW = R_WT.inverse()
    p_TO = R_TW @ p_TO_W
    v_TO = R_TW @ v_rel_W
    rpy = RollPitchYaw(R_WT)
    rpy_dot = rpy.CalcRpyDtFromAngularVelocityInParent(w_WT)
    return [p_TO[0], p_TO[1], v_TO[0], v_TO[1], rpy.roll_angle(), rpy.pitch_angle(),
            rpy_dot[0], rpy_dot[1]]


class ObjectStateEstimator(LeafSystem):
    """Samples the object's state relative to the tray, with optional noise and delay.

    Input ports: ``tray_pose`` (RigidTransform X_WT), ``tray_spatial_velocity`` (V_WT),
    ``object_pose`` (X_WO), ``object_spatial_velocity`` (V_WO).
    State: a buffer of the last ``delay_steps + 1`` samples (11 each: the object state and
    v_WT) and the sample count.
    Output ports: ``object_state`` (8: x, y [m], vx, vy [m/s], roll, pitch [rad],
    roll_rate, pitch_rate [rad/s]); see `object_state_in_tray`. ``tray_velocity`` (3: v_WT,
    the tray origin's translational velocity in W, m/s), sampled and delayed with it and
    without noise: the friction identifier differences it (the dual-arm's tray shakes).
    """

    def __init__(self, config: ObjectStateEstimatorConfig | None = None):
        super().__init__()
        config = config or ObjectStateEstimatorConfig()
        if config.period <= 0:
            raise ValueError(f"period must be > 0, got {config.period!r}")
        if config.delay_steps < 0:
            raise ValueError(f"delay_steps must be >= 0, got {config.delay_steps!r}")
        if config.position_noise < 0 or config.velocity_noise < 0:
            raise ValueError("noise standard deviations must be >= 0, got "
                             f"{config.position_noise!r}, {config.velocity_noise!r}")
        self._config = config
        self._exact = not (config.position_noise > 0 or config.velocity_noise > 0)
        self._tray_pose = self.DeclareAbstractInputPort("tray_pose", Value(RigidTransform()))
        self._tray_velocity = self.DeclareAbstractInputPort(
            "tray_spatial_velocity", Value(SpatialVelocity()))
        self._object_pose = self.DeclareAbstractInputPort(
            "object_pose", Value(RigidTransform()))
        self._object_velocity = self.DeclareAbstractInputPort(
            "object_spatial_velocity", Value(SpatialVelocity()))
        self._n = config.delay_steps + 1
        self._buffer = self.DeclareDiscreteState(_SAMPLE * self._n + 1)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=config.period, offset_sec=0.0,
                                                update=self._update)
        # Sample once at initialization so the first output is the true initial state.
        self.DeclareInitializationDiscreteUpdateEvent(update=self._initialize)
        self.DeclareVectorOutputPort("object_state", 8, self._output,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("tray_velocity", 3, self._output_tray_velocity,
                                     prerequisites_of_calc={self.xd_ticket()})

    def _measure(self, context, k: int) -> np.ndarray:
        """One sample: the object state (8) and v_WT (3)."""
        V_WT = self._tray_velocity.Eval(context)
        x = object_state_in_tray(self._tray_pose.Eval(context), V_WT,
                                 self._object_pose.Eval(context),
                                 self._object_velocity.Eval(context))
        c = self._config
        if c.position_noise > 0 or c.velocity_noise > 0:
            rng = np.random.default_rng([c.seed, k])
            x[0:2] += c.position_noise * rng.standard_normal(2)
            x[2:4] += c.velocity_noise * rng.standard_normal(2)
        return np.concatenate([x, V_WT.translational()])

    def _initialize(self, context, discrete_state):
        x = self._measure(context, 0)
        discrete_state.set_value(np.concatenate([np.tile(x, self._n), [1.0]]))

    def _update(self, context, discrete_state):
        state = context.get_discrete_state_vector().value()
        if self._exact and self._n == 1:
            # The common case at 500 Hz, in one array: the numbers of the general branch.
            V_WT = self._tray_velocity.Eval(context)
            sample = _sample_in_tray(self._tray_pose.Eval(context), V_WT,
                                     self._object_pose.Eval(context),
                                     self._object_velocity.Eval(context))
            v = V_WT.translational()
            sample += (v[0], v[1], v[2], state[-1] + 1.0)
            discrete_state.set_value(sample)
            return
        k = int(state[-1])
        # The buffer shifts by one sample: drop the oldest, append the new one.
        discrete_state.set_value(
            np.concatenate([state[_SAMPLE:-1], self._measure(context, k), [k + 1.0]]))

    def _output(self, context, output):
        # The oldest sample in the buffer is `delay_steps` samples old.
        output.SetFromVector(context.get_discrete_state_vector().value()[:8])

    def _output_tray_velocity(self, context, output):
        output.SetFromVector(context.get_discrete_state_vector().value()[8:_SAMPLE])
