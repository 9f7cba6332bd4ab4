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
            removes the static error under the object's unmodelled weight and moment; the
            paper has none. Integrates only on steps that touch no torque, velocity or
            position row (anti-windup).
        integral_limit: anti-windup bound on each integrated pose error (m or rad).
        posture_in_mass_metric: measure the posture error in the mass-matrix metric,
            |qdd - qdd_posture|_M^2, so the posture task lives in the dynamically
            consistent null space; False gives the paper's |.|^2, under which a steady
            unmodelled load on the tray (an off-centre object) drives the arms' self-motion
            until a joint limit.
        rigid_grasp_weight: weight of the coupling term that asks both grasp frames'
            accelerations to be those of one rigid body (the tray closes the chain); 0
            gives the paper's two independent arm tasks, which fight each other through
            the tray once a joint saturates or reaches a limit.
        acceleration_feedforward: add Lambda times the reference grasp spatial
            acceleration (from the shaped tilt acceleration) to the impedance force; the
            paper has none.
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
    posture_in_mass_metric: bool = True
    rigid_grasp_weight: float = 100.0
    acceleration_feedforward: bool = True
    torque_margin: float = 0.95
    velocity_margin: float = 0.9
    position_margin: float = 0.02
    solver: str = "osqp"
