"""ObjectPush: an impulse on the object (a push), for disturbance-rejection tests.

The push is an `ExternallyAppliedSpatialForce` at the object's centre of mass, constant over
a short window: F = impulse / window. Going through the plant's ``applied_spatial_force``
input (rather than overwriting the object's velocity in the context between two
``AdvanceTo`` calls) keeps the disturbance part of the Diagram: it is described by the
Scenario, logged like any other input, reproducible, and contact and friction act on the
object during the push exactly as they would for a real one.
"""

import dataclasses as dc

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import LeafSystem


@dc.dataclass
class ObjectPushConfig:
    """A push on the object.

    Attributes:
        time: when the push starts, s.
        impulse: (Jx, Jy, Jz) in the tray frame T (z along the tray normal), N s. All zero
            (the default) means no push. A 1 kg object gains |J| / 1 kg m/s.
        duration: length of the window the constant force impulse / duration acts over, s;
            rounded to a whole number (>= 1) of plant steps.
    """

    time: float = 0.0
    impulse: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    duration: float = 0.01

    def enabled(self) -> bool:
        return bool(np.any(np.asarray(self.impulse, dtype=float) != 0.0))


class ObjectPush(LeafSystem):
    """Applies `ObjectPushConfig.impulse` to one body over a window of whole plant steps.

    A discrete plant samples its applied forces at the start of each step t_k = k dt and
    holds them over the step; the force is on for the n = max(1, round(duration / dt))
    steps whose start lies in [time - dt/2, time + (n - 1/2) dt), so the delivered impulse
    is exactly F n dt = impulse whatever the floating-point value of t_k.

    Input port: ``tray_pose`` (RigidTransform X_WT; the impulse is given in T).
    Output port: ``applied_spatial_force`` (list of ExternallyAppliedSpatialForce: one
    entry during the push, empty otherwise).

    Args:
        config: the push.
        body_index: the pushed body (its frame origin must be its centre of mass, as for
            the objects of `dart_drake.objects`).
        time_step: the plant's step dt, s.
    """

    def __init__(self, config: ObjectPushConfig, body_index, time_step: float):
        super().__init__()
        impulse = np.asarray(config.impulse, dtype=float)
        if impulse.shape != (3,) or not np.all(np.isfinite(impulse)):
            raise ValueError(f"push.impulse must be 3 finite numbers, got {config.impulse!r}")
        if not (np.isfinite(config.duration) and config.duration > 0):
            raise ValueError(f"push.duration must be > 0, got {config.duration!r}")
        if not (np.isfinite(time_step) and time_step > 0):
            raise ValueError(f"time_step must be > 0, got {time_step!r}")
        self._config = dc.replace(config)
        self._body_index = BodyIndex(int(body_index))
        self._dt = float(time_step)
        self._steps = max(1, round(config.duration / time_step))
        self._force_T = impulse / (self._steps * self._dt)
        self._tray_pose = self.DeclareAbstractInputPort("tray_pose", Value(RigidTransform()))
        self.DeclareAbstractOutputPort(
            "applied_spatial_force",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]), self._calc)

    def active(self, t: float) -> bool:
        """Whether the force is on during the plant step starting at `t`."""
        start = self._config.time - 0.5 * self._dt
        return start <= t < start + self._steps * self._dt

    def _calc(self, context, output):
        if not self.active(context.get_time()):
            output.set_value([])
            return
        R_WT = self._tray_pose.Eval(context).rotation()
        push = ExternallyAppliedSpatialForce()
        push.body_index = self._body_index
        push.p_BoBq_B = np.zeros(3)
        push.F_Bq_W = SpatialForce(np.zeros(3), R_WT @ self._force_T)
        output.set_value([push])
