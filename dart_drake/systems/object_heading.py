"""ObjectHeadingSensor: which way the object's x axis points on the tray.

The MPC's cylinder model has the cylinder's axis along the tray's x (it rolls in y and slides
in x, `dart_drake.dynamics.physics`). The plant's cylinder is free to turn about the tray
normal, and a turned cylinder rolls where the model says it slides (docs/mpc.md). This
sensor measures the turn, so that an episode log and its summary can show it.
"""

import math

from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem


def object_heading(X_WT: RigidTransform, X_WO: RigidTransform) -> float:
    """The angle (rad) from the tray's x axis to the object's x axis projected on the tray's
    plane, about the tray's z, wrapped to [-pi/2, pi/2): an axis has no sign (a cylinder
    turned by pi is the same cylinder). NaN when O's x axis is along the tray normal."""
    R_TO = X_WT.rotation().inverse() @ X_WO.rotation()
    x_TO = R_TO.matrix()[:, 0]
    if math.hypot(x_TO[0], x_TO[1]) < 1e-9:
        return math.nan
    angle = math.atan2(x_TO[1], x_TO[0])
    return (angle + math.pi / 2) % math.pi - math.pi / 2


class ObjectHeadingSensor(LeafSystem):
    """The object's heading on the tray (`object_heading`), from the true poses.

    Input ports: ``tray_pose`` (RigidTransform X_WT), ``object_pose`` (X_WO).
    Output port: ``object_heading`` (1): rad, in [-pi/2, pi/2).
    """

    def __init__(self):
        super().__init__()
        self._tray_pose = self.DeclareAbstractInputPort("tray_pose", Value(RigidTransform()))
        self._object_pose = self.DeclareAbstractInputPort("object_pose",
                                                          Value(RigidTransform()))
        self.DeclareVectorOutputPort("object_heading", 1, self._calc)

    def _calc(self, context, output):
        output.SetAtIndex(0, object_heading(self._tray_pose.Eval(context),
                                            self._object_pose.Eval(context)))
