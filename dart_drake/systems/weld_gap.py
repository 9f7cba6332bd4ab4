"""WeldGapSensor: how far the dual-arm station's right grasp is from the tray it holds.

The tray is welded to the left gripper by a joint but held by the right gripper through a
SAP weld *constraint*, which is enforced compliantly: the right gripper's ``grasp`` frame G
and the tray's right grasp frame (X_WT X_TG_R) drift apart under load. This sensor measures
that drift.
"""

import numpy as np
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem


class WeldGapSensor(LeafSystem):
    """The gap of the right grasp's weld constraint.

    Input port: ``body_poses`` (the plant's list of X_WB).
    Output port: ``weld_gap`` (2): [distance between the origins of the right gripper's
    ``grasp`` frame and the tray's right grasp frame (m), angle of the relative rotation
    (rad)].

    Args:
        plant: the station's (finalized) plant.
        grasp_frame: the right gripper's ``grasp`` frame in `plant`.
        tray_body: the tray body in `plant`.
        X_TG: the tray's right grasp frame in the tray frame T (`station.X_TG(s, "right")`).
    """

    def __init__(self, plant, grasp_frame, tray_body, X_TG: RigidTransform):
        super().__init__()
        self._gripper_index = int(grasp_frame.body().index())
        self._X_BG = grasp_frame.GetFixedPoseInBodyFrame()
        self._tray_index = int(tray_body.index())
        self._X_TG = X_TG
        self._poses = self.DeclareAbstractInputPort("body_poses", Value([RigidTransform()]))
        self.DeclareVectorOutputPort("weld_gap", 2, self._calc)

    def _calc(self, context, output):
        poses = self._poses.Eval(context)
        X_WG = poses[self._gripper_index] @ self._X_BG
        X_WG_tray = poses[self._tray_index] @ self._X_TG
        X_rel = X_WG.InvertAndCompose(X_WG_tray)
        angle = X_rel.rotation().ToAngleAxis().angle()
        output.SetFromVector([np.linalg.norm(X_rel.translation()), angle])
