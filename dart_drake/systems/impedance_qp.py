"""The dual-arm impedance QP: tilt command -> both xArm7s' joint torques.

Every period (2 ms) one discrete update shapes the tilt command, builds both grasp frames'
references from the tray reference (CoM fixed, orientation tilted), evaluates the
controller plant's dynamics at the measured state and solves ONE QP over both arms' joint
accelerations qdd = (qdd_L, qdd_R) (paper Sec. "Controller"):

  min  sum_arms |W_imp (J qdd + Jdot v - Lambda^-1 F)|^2 + w_pos |qdd - qdd_posture|_M^2
       + w_rigid |G qdd + g|^2
  s.t. tau_lo <= M qdd + h <= tau_hi                     (effort x torque_margin)
       box_lo <= qdd <= box_hi                           (velocity and position rows)

  qdd_posture = 2 sqrt(K_null) (0 - v) + K_null (q_nominal - q),
  F = D (V_ref - V) + K (e + xi) + Lambda A_ref,  Lambda = (J M^-1 J^T)^-1,
  D = sqrt(Lambda) sqrt(K) + sqrt(K) sqrt(Lambda),  tau = clip(M qdd* + h),
  h = C v - tau_g + joint damping * v (the simulated plant applies the URDF damping).

Choices beyond the paper, each with a config switch back to it where it changes behaviour:

* Errors are expressed in the world frame W, in Drake's spatial order [rot; trans]:
  e = [log(R_WG_ref R_WG^T); p_WG_ref - p_WG] (the rotation vector of the rotation that
  takes the measured grasp orientation to the reference), e_V = V_WG_ref - J v.
  W_imp weights the task-acceleration error inside the norm (its squares, 1 and 100 by
  default, weigh the rotational and translational rows).
* Feed-forward Lambda A_ref, A_ref the reference grasp spatial acceleration from the
  shaped tilt acceleration (``acceleration_feedforward``).
* Integral action (``integral_gain``, 0 by default as in the paper): xi, in units of e,
  integrates integral_gain * e, clipped to +-integral_limit, and only on steps whose
  solution touches no torque, velocity or position row (conditional anti-windup); F gets
  K xi. It removes the static error under the unmodelled object's weight and moment.
* Rigid-tray coupling (``rigid_grasp_weight``; 0 gives the paper's two independent arm
  tasks): G qdd + g = 0 says both grasp frames accelerate as two points of one rigid body.
  The real tray enforces it; without it, once one arm saturates or meets a joint limit
  the other keeps driving its own grasp, the two fight through the tray, and the station
  drops the tray's attitude in a 0.2 rad pitch step.
* Posture error in the mass-matrix metric (``posture_in_mass_metric``; False gives the
  paper's Euclidean norm): the posture task then lives in the dynamically consistent null
  space. With the Euclidean norm a steady unmodelled load on the grasps (an off-centre
  object) needs a null-space posture offset of ~(M^-1 J^T f) / K_null to balance, which
  for the light wrists is radians: the arms' self-motion runs to a joint limit.
* Infeasibility: the velocity rows (|v + dt qdd| <= v_max * velocity_margin) and the
  one-step-lookahead position rows (q + dt v + dt^2 qdd within the limits less
  position_margin) are both boxes on qdd. They are merged into one box: the position
  interval clamped into the velocity interval (never empty; velocity wins when both cannot
  hold). Where that box holds no torque-feasible point it is widened just enough to hold
  one (`_kinematic_box`), so the QP is feasible for every finite state and still brakes
  hard (a penalised slack stalls OSQP: docs/tuning.md).
* Solver: OSQP, warm-started from the previous solution; a step it cannot finish in its
  iteration budget is re-solved with Clarabel. Only if both fail, or on non-finite input,
  the torques fall back to gravity compensation.
"""

import math
import time

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import (
    ClarabelSolver,
    MathematicalProgram,
    MathematicalProgramResult,
    OsqpSolver,
    SolverOptions,
)
from pydrake.systems.framework import BasicVector, LeafSystem

from dart_drake.systems.impedance_qp_config import ImpedanceQpConfig
from dart_drake.systems.tilt_reference import TiltShaper, TiltShaperConfig
from dart_drake.systems.vector3 import cross3

ARM_NAMES = ("left_arm", "right_arm")
NUM_ARM_JOINTS = 7
NUM_JOINTS = 2 * NUM_ARM_JOINTS

#: Layout of the ``status`` output port (and of a logged ``qp_status``).
STATUS_FIELDS = ("status_code", "solve_time_ms", "non_ok_steps", "steps")
# Status codes, as the MPC's (`dart_drake.systems.mpc`) for the like fallback.
STATUS_OK = 0
STATUS_FALLBACK = 1  # Non-finite tilt_command: the previous reference is held.
STATUS_SAFE = 2  # QP failed or non-finite arms_state: gravity-compensation hold.


def status_index(field: str) -> int:
    """The column of ``field`` in the ``status`` port (and in a logged ``qp_status``)."""
    return STATUS_FIELDS.index(field)

# OSQP settings. No Ruiz scaling (OSQP's default): it spoils the warm start here
# (docs/tuning.md). No polishing: OSQP 1.0 prints a line on stdout for every
# solve with no active row, and these tolerances already give qdd to ~1e-6. A step that
# runs out of iterations is re-solved with Clarabel.
OSQP_OPTIONS = (("eps_abs", 1e-6), ("eps_rel", 1e-6), ("scaling", 0), ("rho", 1.0),
                ("polishing", 0), ("max_iter", 1000), ("verbose", 0))

# Clarabel settings: its default 1e-8 tolerances stall ("insufficient progress") on the
# worst-conditioned steps (the mass-matrix posture metric puts ~1e-3 on the wrists' null
# space against ~1e3 on the task rows).
CLARABEL_OPTIONS = (("tol_gap_abs", 1e-6), ("tol_gap_rel", 1e-6), ("tol_feas", 1e-6))

# Floor on the eigenvalues of Lambda^-1 (relative to the largest) near singularities.
_LAMBDA_INV_EIG_FLOOR = 1e-9

# Discrete-state groups.
_TORQUES, _STATUS, _TILT, _INTEGRAL, _GUESS = range(5)


def RotationVector(R: np.ndarray) -> np.ndarray:
    """The rotation vector (unit axis times angle, angle in [0, pi]) of rotation matrix R."""
    wx, wy, wz = (0.5 * (R[2, 1] - R[1, 2]), 0.5 * (R[0, 2] - R[2, 0]),
                  0.5 * (R[1, 0] - R[0, 1]))
    s = math.sqrt(wx * wx + wy * wy + wz * wz)  # sin(angle)
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)  # cos(angle)
    angle = math.atan2(s, c)
    if angle < 1e-6:
        scale = 1.0 + angle * angle / 6.0
    elif angle < math.pi - 1e-3:
        scale = angle / s
    else:
        # Near pi the antisymmetric part vanishes; the symmetric part is
        # cos(angle) I + (1 - cos(angle)) axis axis^T.
        B = (0.5 * (R + R.T) - c * np.eye(3)) / (1.0 - c)
        i = int(np.argmax(np.diag(B)))
        axis = B[:, i] / math.sqrt(B[i, i])
        if axis @ np.array([wx, wy, wz]) < 0:
            axis = -axis
        return axis * angle
    return np.array([scale * wx, scale * wy, scale * wz])


def TiltRotation(roll: float, pitch: float) -> np.ndarray:
    """R = Ry(pitch) Rx(roll), i.e. RollPitchYaw(roll, pitch, 0)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    return np.array([[cp, sp * sr, sp * cr],
                     [0.0, cr, -sr],
                     [-sp, cp * sr, cp * cr]])


def TiltAngularKinematics(theta, rate, accel):
    """Angular velocity and acceleration (world frame) of R(t) = Ry(pitch) Rx(roll).

    Args:
        theta, rate, accel: (roll, pitch) and their first and second time derivatives.

    Returns:
        (w_W, alpha_W): w = pitch_dot y_W + roll_dot a with a = Ry(pitch) x_W, and its
        derivative alpha = pitch_ddot y_W + roll_ddot a + roll_dot pitch_dot (y_W x a).
    """
    pitch = float(theta[1])
    roll_dot, pitch_dot = float(rate[0]), float(rate[1])
    roll_ddot, pitch_ddot = float(accel[0]), float(accel[1])
    cp, sp = math.cos(pitch), math.sin(pitch)
    rp = roll_dot * pitch_dot
    w = np.array([roll_dot * cp, pitch_dot, -roll_dot * sp])
    alpha = np.array([roll_ddot * cp - rp * sp, pitch_ddot, -roll_ddot * sp - rp * cp])
    return w, alpha


def _cross_rows(a: np.ndarray, B: np.ndarray) -> np.ndarray:
    """a x B[i] for each row of B (k, 3)."""
    out = np.empty_like(B)
    out[:, 0] = a[1] * B[:, 2] - a[2] * B[:, 1]
    out[:, 1] = a[2] * B[:, 0] - a[0] * B[:, 2]
    out[:, 2] = a[0] * B[:, 1] - a[1] * B[:, 0]
    return out


def _skew(d: np.ndarray) -> np.ndarray:
    """[d]x, so that [d]x b = d x b."""
    return np.array([[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]])


def _batch_mv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A[i] @ x[i] for stacked matrices A (k, m, n) and vectors x (k, n)."""
    return (A @ x[:, :, None])[:, :, 0]


class DualArmImpedanceQp(LeafSystem):
    """Dual-arm impedance control of the held tray, one QP over both arms per period.

    Input ports:
        arms_state (28): q_L, q_R (rad), v_L, v_R (rad/s).
        tilt_command (2): commanded tray roll, pitch (rad); the tray's orientation is
            RollPitchYaw(roll, pitch, 0) composed with X_WT_nominal's.

    State (discrete, updated every ``config.period`` by one periodic event):
        joint torques (14), status (4), shaped tilt reference (4), integrated pose errors
        xi (12: [rot; trans] per arm, units of the pose error, i.e. rad and m), previous
        QP solution (14: qdd, the warm start).

    Output ports (held state, never recomputed per query):
        joint_torques (14): tau_L, tau_R (N m).
        status (4): `STATUS_FIELDS`: [code, qp solve wall time (ms), total non-ok steps,
            number of steps]; code 0 ok, 1 non-finite tilt_command -> previous reference
            held (control continues), 2 QP failed or non-finite arms_state -> gravity
            hold (the MPC's codes for its like fallbacks).
        tilt_reference (4): shaped roll, pitch (rad), roll rate, pitch rate (rad/s).
    """

    def __init__(self, plant: MultibodyPlant, config: ImpedanceQpConfig, *,
                 X_WT_nominal: RigidTransform, X_TG_left: RigidTransform,
                 X_TG_right: RigidTransform, q_nominal: np.ndarray,
                 shaper_config: TiltShaperConfig):
        """
        Args:
            plant: the controller's own finalized, continuous-time plant (two xArm7s
                named "left_arm" and "right_arm", each grasp frame carrying half the
                tray). This system keeps a reference to it and owns one context of it.
            config: gains, weights, limits and solver.
            X_WT_nominal: the tray pose at zero tilt (its CoM stays at the translation).
            X_TG_left, X_TG_right: each grasp frame G in the tray frame T.
            q_nominal: the posture target (14: q_L, q_R); also where the default torques
                (gravity compensation) are evaluated.
            shaper_config: the tilt command shaper's settings.

        Raises:
            ValueError: a malformed plant, config or argument.
        """
        super().__init__()
        self._check_config(config)
        self._check_plant(plant)
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._config = config
        self._dt = float(config.period)
        self._shaper = TiltShaper(shaper_config, self._dt)
        self._world = plant.world_frame()
        self._grasp_frames = [plant.GetFrameByName("grasp", plant.GetModelInstanceByName(n))
                              for n in ARM_NAMES]

        q_nominal = np.asarray(q_nominal, dtype=float).reshape(-1)
        if q_nominal.shape != (NUM_JOINTS,) or not np.all(np.isfinite(q_nominal)):
            raise ValueError(f"q_nominal must be 14 finite numbers, got {q_nominal!r}")
        self._q_nominal = q_nominal.reshape(2, NUM_ARM_JOINTS).copy()

        # Tray and grasp geometry.
        self._p_WT = np.array(X_WT_nominal.translation())
        self._R_WT_nominal = np.array(X_WT_nominal.rotation().matrix())
        self._p_TG = np.array([X.translation() for X in (X_TG_left, X_TG_right)])
        self._R_TG = np.array([X.rotation().matrix() for X in (X_TG_left, X_TG_right)])

        # Limits (plant order == arms_state order, checked above).
        self._tau_limit = self._effort_limits(plant)
        self._tau_lo_qp = -config.torque_margin * self._tau_limit
        self._tau_hi_qp = config.torque_margin * self._tau_limit
        self._v_max = config.velocity_margin * plant.GetVelocityUpperLimits()
        self._q_lo = plant.GetPositionLowerLimits() + config.position_margin
        self._q_hi = plant.GetPositionUpperLimits() - config.position_margin
        self._damping = self._joint_damping(plant)

        # Gains and weights.
        self._K = np.concatenate([np.full(3, float(config.rotational_stiffness)),
                                  np.full(3, float(config.translational_stiffness))])
        sqrt_K = np.sqrt(self._K)
        self._sqrt_K_sum = sqrt_K[:, None] + sqrt_K[None, :]
        self._W2 = np.asarray(config.impedance_weights, dtype=float) ** 2
        self._k_null = float(config.null_stiffness)
        self._d_null = 2.0 * math.sqrt(self._k_null)
        self._w_pos = float(config.posture_weight)
        self._posture_hessian = (2.0 * self._w_pos) * np.eye(NUM_ARM_JOINTS)
        self._posture_in_mass_metric = bool(config.posture_in_mass_metric)
        self._w_rigid = float(config.rigid_grasp_weight)
        self._ki = float(config.integral_gain)
        self._i_limit = float(config.integral_limit)
        self._feedforward = bool(config.acceleration_feedforward)

        # Per-step scratch (both arms stacked on a leading axis of 2: left, right).
        self._zero3 = np.zeros(3)
        self._J = np.zeros((2, 6, NUM_ARM_JOINTS))
        self._Jdot_v = np.zeros((2, 6))
        self._e = np.zeros((2, 6))
        self._p_WG = np.zeros((2, 3))
        self._M_arms = np.zeros((2, NUM_ARM_JOINTS, NUM_ARM_JOINTS))
        self._G = np.zeros((6, NUM_JOINTS))
        self._P = np.zeros((2, 6, 6))  # See _rigid_grasp_rows.
        self._P[0, :3, :3] = self._P[0, 3:, 3:] = np.eye(3)
        self._P[1, :3, :3] = self._P[1, 3:, 3:] = -np.eye(3)
        self._last_reference_key = None
        self._last_reference = None

        self._tau_hold_nominal = self._gravity_hold(q_nominal)
        self._build_qp(config)

        # Ports and state.
        self._arms_state_port = self.DeclareVectorInputPort("arms_state", 2 * NUM_JOINTS)
        self._tilt_command_port = self.DeclareVectorInputPort("tilt_command", 2)
        groups = [
            self.DeclareDiscreteState(BasicVector(self._tau_hold_nominal)),
            self.DeclareDiscreteState(4),
            self.DeclareDiscreteState(4),
            self.DeclareDiscreteState(12),
            self.DeclareDiscreteState(NUM_JOINTS),
        ]
        assert [int(g) for g in groups] == list(range(5))
        self.DeclareStateOutputPort("joint_torques", groups[_TORQUES])
        self.DeclareStateOutputPort("status", groups[_STATUS])
        self.DeclareStateOutputPort("tilt_reference", groups[_TILT])
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._dt, offset_sec=0.0,
                                                update=self._update)
        self.DeclareInitializationDiscreteUpdateEvent(update=self._initialize)

    # ----------------------------------------------------------------------- checks
    @staticmethod
    def _check_config(config: ImpedanceQpConfig) -> None:
        if not (np.isfinite(config.period) and config.period > 0):
            raise ValueError(f"impedance_qp.period must be > 0, got {config.period!r}")
        if config.solver not in ("osqp", "clarabel"):
            raise ValueError(
                f"impedance_qp.solver must be 'osqp' or 'clarabel', got {config.solver!r}")
        weights = np.asarray(config.impedance_weights, dtype=float)
        if weights.shape != (6,) or not np.all(np.isfinite(weights) & (weights >= 0)):
            raise ValueError("impedance_qp.impedance_weights must be 6 numbers >= 0, got "
                             f"{config.impedance_weights!r}")
        for name in ("torque_margin", "velocity_margin"):
            value = getattr(config, name)
            if not 0 < value <= 1:
                raise ValueError(f"impedance_qp.{name} must be in (0, 1], got {value!r}")
        for name in ("translational_stiffness", "rotational_stiffness", "null_stiffness",
                     "posture_weight", "integral_gain", "integral_limit", "position_margin",
                     "rigid_grasp_weight"):
            value = getattr(config, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"impedance_qp.{name} must be >= 0, got {value!r}")

    @staticmethod
    def _check_plant(plant: MultibodyPlant) -> None:
        if not plant.is_finalized():
            raise ValueError("the controller plant must be finalized")
        if plant.time_step() != 0:
            raise ValueError("the controller plant must be continuous (time_step 0), got "
                             f"{plant.time_step()}")
        if (plant.num_positions(), plant.num_velocities(), plant.num_actuators()) != (
                NUM_JOINTS, NUM_JOINTS, NUM_JOINTS):
            raise ValueError("the controller plant must have 14 positions, velocities and "
                             "actuators (two 7-joint arms and nothing else)")
        for i, name in enumerate(ARM_NAMES):
            if not plant.HasModelInstanceNamed(name):
                raise ValueError(f"the controller plant has no model instance {name!r}")
            instance = plant.GetModelInstanceByName(name)
            starts = sorted(plant.get_joint(j).position_start()
                            for j in plant.GetJointIndices(instance)
                            if plant.get_joint(j).num_positions() > 0)
            expected = list(range(i * NUM_ARM_JOINTS, (i + 1) * NUM_ARM_JOINTS))
            if starts != expected:
                raise ValueError(f"{name}'s positions must be {expected} (left then right), "
                                 f"got {starts}")
        if not np.array_equal(plant.MakeActuationMatrix(), np.eye(NUM_JOINTS)):
            raise ValueError("the controller plant's actuators must be in velocity order")

    @staticmethod
    def _effort_limits(plant: MultibodyPlant) -> np.ndarray:
        limits = np.empty(NUM_JOINTS)
        for index in plant.GetJointActuatorIndices():
            actuator = plant.get_joint_actuator(index)
            limits[actuator.joint().velocity_start()] = actuator.effort_limit()
        if not np.all(np.isfinite(limits) & (limits > 0)):
            raise ValueError(f"every actuator needs a finite effort limit, got {limits}")
        return limits

    @staticmethod
    def _joint_damping(plant: MultibodyPlant) -> np.ndarray:
        # The simulated plant applies the URDF joint damping; the model must cancel it.
        damping = np.zeros(NUM_JOINTS)
        for index in plant.GetJointIndices():
            joint = plant.get_joint(index)
            if joint.num_velocities() > 0:
                start = joint.velocity_start()
                damping[start:start + joint.num_velocities()] = joint.default_damping_vector()
        return damping

    # ----------------------------------------------------------------------- the QP
    def _build_qp(self, config: ImpedanceQpConfig) -> None:
        """Builds the program once; each step only updates its coefficients in place."""
        n = NUM_JOINTS
        prog = MathematicalProgram()
        qdd = prog.NewContinuousVariables(n, "qdd")
        self._Q = np.eye(n)
        self._b = np.zeros(n)
        self._cost = prog.AddQuadraticCost(self._Q, self._b, qdd, is_convex=True)
        self._torque_rows = prog.AddLinearConstraint(
            np.eye(n), self._tau_lo_qp, self._tau_hi_qp, qdd)
        self._box_rows = prog.AddBoundingBoxConstraint(-np.ones(n), np.ones(n), qdd)
        self._prog = prog
        self._result = MathematicalProgramResult()
        self._options = SolverOptions()
        for name, value in OSQP_OPTIONS:
            self._options.SetOption(OsqpSolver.id(), name, value)
        for name, value in CLARABEL_OPTIONS:
            self._options.SetOption(ClarabelSolver.id(), name, value)
        self._fallback_solver = None
        if config.solver == "osqp":
            self._solver = OsqpSolver()
            if ClarabelSolver().available():
                self._fallback_solver = ClarabelSolver()
        else:
            self._solver = ClarabelSolver()  # Interior point: no warm start.
        if not self._solver.available():
            raise ValueError(f"solver {config.solver!r} is not available in this build")

    # ----------------------------------------------------------------------- events
    def _gravity_hold(self, q: np.ndarray) -> np.ndarray:
        """The safe torque: gravity compensation of the arms and their tray shares."""
        self._plant.SetPositions(self._plant_context, q)
        self._plant.SetVelocities(self._plant_context, np.zeros(NUM_JOINTS))
        tau = -self._plant.CalcGravityGeneralizedForces(self._plant_context)
        return np.clip(tau, -self._tau_limit, self._tau_limit)

    def _safe_torque(self, x: np.ndarray) -> np.ndarray:
        q = x[:NUM_JOINTS]
        # Without a finite measured pose, the nominal pose is the best guess.
        return self._gravity_hold(q) if np.all(np.isfinite(q)) else self._tau_hold_nominal

    def _initialize(self, context, discrete_state):
        # The plant's first step (at t = 0, simultaneous with this system's first
        # periodic update) applies these torques: gravity compensation at the start.
        x = np.asarray(self._arms_state_port.Eval(context), dtype=float)
        discrete_state.get_mutable_vector(_TORQUES).SetFromVector(self._safe_torque(x))
        for group in (_STATUS, _TILT, _INTEGRAL, _GUESS):
            discrete_state.get_mutable_vector(group).SetZero()

    def _update(self, context, discrete_state):
        x = np.asarray(self._arms_state_port.Eval(context), dtype=float)
        u = np.asarray(self._tilt_command_port.Eval(context), dtype=float)
        status = context.get_discrete_state(_STATUS).value()
        tilt = context.get_discrete_state(_TILT).value()
        code = STATUS_OK
        if not np.all(np.isfinite(u)):
            u = tilt[:2]  # Hold the current reference (as the gimbal's servo does).
            code = STATUS_FALLBACK
        theta, rate, accel = self._shaper.step(tilt[:2], tilt[2:], u)

        tau, solve_ms = None, 0.0
        if np.all(np.isfinite(x)):
            xi = np.array(context.get_discrete_state(_INTEGRAL).value())
            guess = np.array(context.get_discrete_state(_GUESS).value())
            tau, solve_ms = self._control(x, theta, rate, accel, xi, guess)
        if tau is None:
            tau = self._safe_torque(x)
            code = STATUS_SAFE
        else:
            discrete_state.get_mutable_vector(_INTEGRAL).SetFromVector(xi)
            discrete_state.get_mutable_vector(_GUESS).SetFromVector(guess)
        discrete_state.get_mutable_vector(_TORQUES).SetFromVector(tau)
        discrete_state.get_mutable_vector(_STATUS).SetFromVector(
            [code, solve_ms, status[2] + (code != STATUS_OK), status[3] + 1])
        discrete_state.get_mutable_vector(_TILT).SetFromVector(
            [theta[0], theta[1], rate[0], rate[1]])

    # ----------------------------------------------------------------------- control
    def GraspReferences(self, theta, rate, accel):
        """Both grasp frames' references for a tray tilt reference, rows (left, right).

        Args:
            theta, rate, accel: (roll, pitch) reference and its two time derivatives.

        Returns:
            (R_WG (2, 3, 3), p_WG (2, 3), V_WG (2, 6), A_WG (2, 6)): spatial velocities
            and accelerations in Drake's [rot; trans] order, expressed in W. The tray CoM
            (T's origin) is fixed, so V_WG = [w; w x p_TG_W] and
            A_WG = [alpha; alpha x p_TG_W + w x (w x p_TG_W)].
        """
        key = (*theta, *rate, *accel)
        if key == self._last_reference_key:  # Holding a tilt: nothing to recompute.
            return self._last_reference
        R_WT = TiltRotation(theta[0], theta[1]) @ self._R_WT_nominal
        w, alpha = TiltAngularKinematics(theta, rate, accel)
        r = self._p_TG @ R_WT.T  # p_TG expressed in W.
        v = _cross_rows(w, r)
        V = np.empty((2, 6))
        A = np.empty((2, 6))
        V[:, :3], V[:, 3:] = w, v
        A[:, :3], A[:, 3:] = alpha, _cross_rows(alpha, r) + _cross_rows(w, v)
        self._last_reference_key = key
        self._last_reference = (R_WT @ self._R_TG, self._p_WT + r, V, A)
        return self._last_reference

    def _control(self, x, theta, rate, accel, xi, guess):
        """Solves the QP at the measured state; updates `xi` and `guess` in place.

        Returns:
            (tau, solve_ms), tau None when the QP failed.
        """
        plant, ctx, dt, n = self._plant, self._plant_context, self._dt, NUM_ARM_JOINTS
        q, v = x[:NUM_JOINTS], x[NUM_JOINTS:]
        plant.SetPositionsAndVelocities(ctx, x)
        M = plant.CalcMassMatrix(ctx)
        h = (plant.CalcBiasTerm(ctx) - plant.CalcGravityGeneralizedForces(ctx)
             + self._damping * v)
        R_ref, p_ref, V_ref, A_ref = self.GraspReferences(theta, rate, accel)

        J, Jdot_v, e, p_WG = self._J, self._Jdot_v, self._e, self._p_WG
        for side, frame in enumerate(self._grasp_frames):
            J[side] = plant.CalcJacobianSpatialVelocity(
                ctx, JacobianWrtVariable.kV, frame, self._zero3, self._world,
                self._world)[:, n * side:n * side + n]
            Jdot_v[side] = plant.CalcBiasSpatialAcceleration(
                ctx, JacobianWrtVariable.kV, frame, self._zero3, self._world,
                self._world).get_coeffs()
            X_WG = plant.CalcRelativeTransform(ctx, self._world, frame).GetAsMatrix34()
            p_WG[side] = X_WG[:, 3]
            e[side, :3] = RotationVector(R_ref[side] @ X_WG[:, :3].T)
        e[:, 3:] = p_ref - p_WG
        v2 = v.reshape(2, n)
        V_WG = _batch_mv(J, v2)
        xi2 = xi.reshape(2, 6)  # A view: updated in place.

        M2 = self._M_arms  # The arms are independent chains: M is block diagonal.
        M2[0], M2[1] = M[:n, :n], M[n:, n:]
        M_inv = np.linalg.inv(M2)
        J_T = J.transpose(0, 2, 1)
        Lambda_inv = J @ M_inv @ J_T
        mu, U = np.linalg.eigh(Lambda_inv)
        mu = np.maximum(mu, _LAMBDA_INV_EIG_FLOOR * mu[:, -1:])
        sqrt_Lambda = (U / np.sqrt(mu)[:, None, :]) @ U.transpose(0, 2, 1)
        D = sqrt_Lambda * self._sqrt_K_sum  # = sqrt(L) sqrt(K) + sqrt(K) sqrt(L).
        F = _batch_mv(D, V_ref - V_WG) + self._K * (e + xi2)
        # The desired task acceleration Lambda^-1 F - Jdot v, with Lambda^-1 (Lambda A_ref)
        # = A_ref for the feed-forward.
        y_dd = _batch_mv(Lambda_inv, F) - Jdot_v
        if self._feedforward:
            y_dd += A_ref
        qdd_posture = (self._k_null * (self._q_nominal - q.reshape(2, n))
                       - self._d_null * v2)
        JtW2 = J_T * self._W2
        if self._posture_in_mass_metric:
            Q_arms = 2.0 * (JtW2 @ J + self._w_pos * M2)
            b_arms = -2.0 * (_batch_mv(JtW2, y_dd) + self._w_pos * _batch_mv(M2, qdd_posture))
        else:
            Q_arms = 2.0 * (JtW2 @ J) + self._posture_hessian
            b_arms = -2.0 * (_batch_mv(JtW2, y_dd) + self._w_pos * qdd_posture)
        Q, b = self._Q, self._b
        Q[:n, :n], Q[n:, n:] = Q_arms
        Q[:n, n:] = 0.0
        Q[n:, :n] = 0.0
        b[:n], b[n:] = b_arms
        if self._w_rigid > 0:
            G, g = self._rigid_grasp_rows(J, Jdot_v, V_WG, p_WG)
            Q += (2.0 * self._w_rigid) * (G.T @ G)
            b += (2.0 * self._w_rigid) * (G.T @ g)
        box_lo, box_hi = self._kinematic_box(q, v, M2, M_inv, h)
        # One sum propagates any NaN or inf (UpdateCoefficients throws on them).
        if not math.isfinite(Q.sum() + b.sum() + M.sum() + h.sum()):
            return None, 0.0

        self._cost.evaluator().UpdateCoefficients(Q, b, 0.0, True)
        self._torque_rows.evaluator().UpdateCoefficients(
            M, self._tau_lo_qp - h, self._tau_hi_qp - h)
        self._box_rows.evaluator().set_bounds(box_lo, box_hi)
        start = time.perf_counter()
        self._solver.Solve(self._prog, guess, self._options, self._result)
        if not self._result.is_success() and self._fallback_solver is not None:
            # OSQP's ADMM can run out of iterations on a badly conditioned step; the
            # interior-point method does not.
            self._fallback_solver.Solve(self._prog, guess, self._options, self._result)
        solve_ms = 1e3 * (time.perf_counter() - start)
        if not self._result.is_success():
            return None, solve_ms
        qdd = self._result.get_x_val()
        if not np.all(np.isfinite(qdd)):
            return None, solve_ms
        guess[:] = qdd
        tau = M @ qdd + h
        if self._ki > 0 and not self._limits_active(qdd, tau, box_lo, box_hi):
            # Conditional integration (anti-windup): a limited step's error is not a
            # disturbance the integral should learn.
            np.clip(xi2 + (self._ki * dt) * e, -self._i_limit, self._i_limit, out=xi2)
        return np.clip(tau, -self._tau_limit, self._tau_limit), solve_ms

    def _limits_active(self, qdd, tau, box_lo, box_hi) -> bool:
        """Whether the solution sits on a torque, velocity or position row."""
        tol = 1e-3
        return bool(np.any(tau >= self._tau_hi_qp - tol) or np.any(tau <= self._tau_lo_qp + tol)
                    or np.any(qdd >= box_hi - tol) or np.any(qdd <= box_lo + tol))

    def _rigid_grasp_rows(self, J, Jdot_v, V_WG, p_WG):
        """(G, g): G qdd + g = 0 when both grasps accelerate as points of one rigid body.

        With A_i = J_i qdd_i + Jdot_i v_i = [alpha_i; a_i] and d = p_WG_L - p_WG_R:
        alpha_L - alpha_R = 0 and a_L - a_R - alpha x d - w x (w x d) = 0, taking alpha
        and w as the mean of the two grasps' (w measured). So G qdd + g =
        P_L A_L + P_R A_R - [0; w x (w x d)], with P_L = [[I, 0], [S/2, I]],
        P_R = [[-I, 0], [S/2, -I]] and S = [d]x (since -alpha x d = S alpha).
        """
        n = NUM_ARM_JOINTS
        d = p_WG[0] - p_WG[1]
        P = self._P
        P[:, 3:, :3] = 0.5 * _skew(d)
        PJ = P @ J
        G = self._G
        G[:, :n], G[:, n:] = PJ
        g = _batch_mv(P, Jdot_v).sum(axis=0)
        w = 0.5 * (V_WG[0, :3] + V_WG[1, :3])
        g[3:] -= cross3(w, cross3(w, d))
        return G, g

    def _kinematic_box(self, q, v, M2, M_inv, h):
        """Bounds on qdd from the velocity and position limits, consistent with torques.

        The position interval is clamped into the velocity interval (velocity wins where
        both cannot hold, e.g. when already past a position bound). Near a bound, braking
        within one step is rarely torque-feasible, so when qdd = 0 is not feasible:
        1. each joint's interval is moved to meet [a_min, a_max], the range of that
           joint's acceleration over the torque box (exact, per joint): a joint that
           cannot brake as hard as asked is asked to brake as hard as it can;
        2. if the box's point closest to zero, qdd_c, is still not torque-feasible
           (the other joints must move for that braking, or several joints are
           limited), the box is widened to contain qdd_f: the point of the segment from
           the coasting point qdd_0 = M^-1 (clip(h) - h) toward the torque-box vertex
           that maximises the limited joints' total acceleration toward their
           intervals, taken as far as the other joints stay inside their intervals.
           Both ends satisfy the torque rows, hence so does qdd_f.
        So the QP is feasible for every finite state and brakes as hard as it can.
        """
        dt, n = self._dt, NUM_ARM_JOINTS
        vel_lo, vel_hi = (-self._v_max - v) / dt, (self._v_max - v) / dt
        q_next = q + dt * v
        box_lo = np.minimum(np.maximum((self._q_lo - q_next) / (dt * dt), vel_lo), vel_hi)
        box_hi = np.minimum(np.maximum((self._q_hi - q_next) / (dt * dt), vel_lo), vel_hi)
        tau_lo, tau_hi = self._tau_lo_qp, self._tau_hi_qp
        if (np.all(box_lo <= 0.0) and np.all(box_hi >= 0.0) and np.all(h >= tau_lo)
                and np.all(h <= tau_hi)):
            return box_lo, box_hi  # qdd = 0 is feasible (the usual case).
        room_lo = (tau_lo - h).reshape(2, 1, n)
        room_hi = (tau_hi - h).reshape(2, 1, n)
        a_lo, a_hi = M_inv * room_lo, M_inv * room_hi
        a_min = np.minimum(a_lo, a_hi).sum(axis=2).reshape(-1)
        a_max = np.maximum(a_lo, a_hi).sum(axis=2).reshape(-1)
        box_lo = np.minimum(box_lo, a_max)
        box_hi = np.maximum(box_hi, a_min)
        qdd_c = np.minimum(np.maximum(0.0, box_lo), box_hi)
        tau_c = _batch_mv(M2, qdd_c.reshape(2, n)).reshape(-1) + h
        if np.all(tau_c >= tau_lo) and np.all(tau_c <= tau_hi):
            return box_lo, box_hi
        # The torque-box vertex that maximises the limited joints' total acceleration
        # toward their intervals (an LP solved in closed form; exact for one joint) ...
        limited = (box_lo > 0.0) | (box_hi < 0.0)
        direction = ((box_lo > 0.0).astype(float) - (box_hi < 0.0)).reshape(2, 1, n)
        sign = (direction @ M_inv)[:, 0, :].reshape(-1)
        tau_0 = np.minimum(np.maximum(h, tau_lo), tau_hi)
        tau_v = np.where(sign > 0, tau_hi, np.where(sign < 0, tau_lo, tau_0))
        qdd_0 = _batch_mv(M_inv, (tau_0 - h).reshape(2, n)).reshape(-1)
        step = _batch_mv(M_inv, (tau_v - tau_0).reshape(2, n)).reshape(-1)
        # ... approached from the coasting point qdd_0 only as far as the other joints
        # stay inside their own intervals (both ends satisfy the torque rows).
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(step > 0, (box_hi - qdd_0) / step,
                            np.where(step < 0, (box_lo - qdd_0) / step, np.inf))
        s = float(np.clip(np.min(room[~limited], initial=1.0), 0.0, 1.0))
        qdd_f = qdd_0 + s * step
        return np.minimum(box_lo, qdd_f), np.maximum(box_hi, qdd_f)
