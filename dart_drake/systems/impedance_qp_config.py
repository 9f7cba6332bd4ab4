"""Configuration of the dual-arm impedance QP (kept apart so Scenario can import it cheaply)."""


import dataclasses as dc


@dc.dataclass
class ImpedanceQpConfig:
    """Gains, weights and limits of `DualArmImpedanceQp` (paper Table I and REFERENCE.md).

    Attributes:
        period: control period (s); the QP is solved in a periodic discrete update.
        translational_stiffness: K for the grasp frame position (N/m), per axis.
        rotational_stiffness: K for the grasp frame orientation (N m/rad), per axis.
        null_stiffness: K_null of the posture task (1/s^2), per joint.
        posture_weight: w_pos of the posture task.
        impedance_weights: W_imp on the 6 task-acceleration errors (rot x3, trans x3 in
            Drake's spatial order).
        integral_gain: integral action on the grasp pose error (1/s), 0 disables it. It
            removes the static sag under the object's unmodelled weight; the paper has none.
        integral_limit: anti-windup bound on each integrated pose error (m or rad).
        torque_margin: fraction of the effort limit the QP may use (<= 1).
        velocity_margin: fraction of the velocity limit the QP may use (<= 1).
        position_margin: distance kept from joint position limits (rad).
        solver: "osqp" | "clarabel".
    """

    period: float = 0.002
    translational_stiffness: float = 5000.0
    rotational_stiffness: float = 50.0
    null_stiffness: float = 7.0
    posture_weight: float = 0.1
    impedance_weights: list[float] = dc.field(
        default_factory=lambda: [1.0, 1.0, 1.0, 10.0, 10.0, 10.0])
    integral_gain: float = 0.0
    integral_limit: float = 0.02
    torque_margin: float = 0.95
    velocity_margin: float = 0.9
    position_margin: float = 0.02
    solver: str = "osqp"
