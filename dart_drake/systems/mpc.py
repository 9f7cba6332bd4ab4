"""Nonlinear MPC that tilts the tray to bring the object to a goal (paper problem (1)).

    min   sum_{k=0}^{N-1} ( e_k' Q e_k + [u_k; du_k]' Q_R [u_k; du_k] ) + e_N' Q_N e_N
    s.t.  X_{k+1} = Phi(X_k, u_k, params)           (RK4 or semi-implicit Euler of the model)
          |u_k| <= u_max,  |du_k| <= du_max,  |v_k| <= v_max (k >= 1),  X_0 = measured state
          |p_k| <= position_limit (k >= 1, optional: keeps the plan away from the tray edges)

with e = (p_TO - goal, v_TO) weighted Q = diag(Qp I2, Qv I2) (plus optional light weights on
the realised tilt and its rate), du_0 = u_0 - u_prev, Q_N = Q_N_scale Q, Q_R = diag(QR_u I2,
QR_du I2). The e_0 term is a constant (X_0 is fixed) and is left out.

The velocity and position bounds are soft (exact L1 penalties on slacks) so that an object
already faster than the servo can brake in time does not make the problem infeasible.

How it is made fast (and why each choice; numbers measured on this project's 2-core machine,
pydrake 1.51.1, OMP_NUM_THREADS=1, shared with other jobs: +-30-50%, so every comparison
below was measured in one process, round robin):

* The MathematicalProgram is transcribed once. The measured state X_0, goal, u_prev and the
  model parameters are decision variables pinned by bounding boxes whose bounds are
  rewritten before each solve (Ipopt treats them as fixed and removes them), so nothing is
  rebuilt per solve.
* ``transcription="batched"`` (the default): the N transitions are *one* Drake constraint
  evaluated in vectorised numpy (`_BatchedTransitions`): the model's continuous dynamics are
  compiled once from their symbolic Expressions into a numpy function (`NumpyFunction`),
  `integrate` composes the RK4 stages on (8, B) arrays, and the Jacobian comes from central
  finite differences of all knots in one batch, with the exact structural sparsity declared
  to Ipopt (Drake 1.51 honours ``SetGradientSparsityPattern``). A value costs ~0.3 ms, a
  Jacobian ~0.6 ms plus ~0.3 ms of AutoDiff conversion in pydrake, for all 16 knots. The
  program has 210 variables (128 transition rows) instead of 914.
* ``transcription="symbolic"`` (the previous default, kept for models the compiler cannot
  translate): lifted symbolic Expressions (``TrayTiltMpcConfig.lift``): each RK4 stage
  state, stage acceleration and the model's marked intermediates (``ObjectTrayModel.lift``)
  are decision variables tied by scalar ``ExpressionConstraint`` s, which Drake evaluates by
  walking expression trees: ~30 us each, ~9 ms for the 320 of one evaluation.
* Ipopt (the wheel's only linear solver is SPRAL): tol 1e-3, acceptable_tol 1e-2,
  acceptable_iter 1, mu_strategy adaptive, mu_init 1e-2, bound_push = bound_frac = 1e-4,
  spral_scaling none, spral_nemin 4, constr_mult_init_max 0 (no least-squares multiplier
  estimate: Drake passes no duals anyway). Drake forces the limited-memory Hessian, whose
  end game is slow, hence the loose tolerances (tol 1e-4 / acceptable_tol 1e-3 cost 3-10x
  and fail often once a cube slides).
* Warm start from the previous iterate shifted by one period (primal only); a cold start
  (first update, or after a failure streak) first solves with the model's
  ``smoothed_parameters`` (friction smoothed over 0.1 m/s: 8-14 instead of ~110 Ipopt
  iterations at mu 0.2-0.3) and warm-starts the real problem from that.
* The parameters go through ``model.parameters_for_step(params, dt, integrator)``: the
  physics model raises its friction smoothing eps to what one step can integrate (at mu
  0.2, eps 0.02 and dt 0.05 the RK4 step amplifies a velocity near rest 12x; the plans were
  garbage, solves 3x slower and cubes stopped 5-20 mm off).

Where the time of a warm solve goes (batched, N 16; a typical solve takes 2 Ipopt
iterations, the median over a closed loop; mean 3.5): Ipopt + Drake's wrapper ~1 ms fixed
(SPRAL's symbolic analysis is redone every solve: Drake builds a new Ipopt application per
``Solve``) plus ~1.2-1.9 ms per iteration, and this floor is measured without any Python: an
LQ program of the same size and structure with linear dynamics takes 4-7 ms for 2
iterations, of which the soft velocity bound's 64 inequality rows cost ~40%. Our
constraint adds ~0.9 ms for the initial point and ~0.8 ms per iteration. The same program
in CasADi + Ipopt (`dart_drake.evaluation.casadi_mpc`: exact Hessian, same options and
SPRAL) is *slower* (its SX Hessian of the nested RK4 stages costs ~2.7 ms per iteration);
with CasADi's limited-memory Hessian it matches Drake. Ipopt's options barely matter
here: limited_memory_max_history 1-3, mu_strategy monotone, mu_oracle probing / loqo,
spral_pivot_method, spral_nemin 1-16, spral_small_subtree_threshold, mu_init 1e-3 / 1e-4,
the least-squares multipliers, limited_memory_aug_solver extended and
limited_memory_initialization were all within the noise or worse (loqo 3x, no NLP scaling
+20% and one failure).

Why Ipopt's part cannot be made much cheaper from here (measured 2026-12-15). A dual-arm
PMPC episode's warm solves replayed in one process: solve time = 2.2 ms + 3.2 ms per Ipopt
iteration (least squares over 79 solves; Ipopt's own iteration counts from its output
file), 64 of the 79 solves take 2 iterations (8.7 ms median). The transition constraint
(`MpcSolution.transitions_ms`, `bench mpc`'s ``drake_transitions_share``) is 18% of the
2-iteration solves' time (27% of all), so even a free constraint leaves ~7 ms at the
median; `bench mpc --station dual_arm --seconds 5` on the first 100 solve instants
(more transient ones): 10.3 ms median, 7.8 ms median outside the constraint, share 0.35.
Its batch width is not what costs: leaving P out of the finite differences (21 instead of
33 points per knot, 41 for LMPC's 10 parameters) changed the replayed median by < 2%
(8.27 vs 8.34 ms PMPC,
11.4 vs 11.7 ms LMPC): numpy's per-operation overhead dominates. The rest is Ipopt and
SPRAL, the wheel's only linear solver (``linear_solver mumps`` is rejected), and SPRAL's
dense kernels in the wheel are slow: a native profile (py-spy --native) of a small LQ
program spends ~40% of its solve in one scalar multiply-add loop inside libdrake.so
called from SPRAL's factorisation, compiled without optimisation (loop counters reloaded
from the stack each iteration). The same LQ program (N 16, limited-memory Hessian, 3
iterations) takes 5.7 ms in Drake, 5.6 ms in CasADi with SPRAL and 2.0 ms in CasADi with
MUMPS; ``spral_nemin 4`` (our default) brings Drake's to 3.0 ms.

Closed loop against the model itself (dt 0.05, RK4; cube +x, cylinder -y, sphere at 135
deg, cube at 45 deg; 0.1 m goals, 1 kg, mu 0.1; 60 solves each, statistics of the 236 warm
solves; CPU ms, one process; settle = last time |e| > 1 mm):

    variant                                  median  p99 ms  Ipopt iterations   settle s
    symbolic (the previous default)            61     335    median 2, mean 3.2    <= 1.35
    batched (the DEFAULT, N 16)                13     103    median 2, mean 3.5    <= 1.00
    batched, N 12 (0.6 s horizon)              13      60    median 2, mean 3.2    <= 1.05
    batched, N 8 (0.4 s horizon)                9      48    median 2, mean 3.0    <= 1.25

(On the quieter machine of the first measurements the symbolic default took 42 / 171 ms
wall.) In the gimbal station's closed loop (8 s, 1 kg, mu 0.1, 0.1 m goals; wall ms of the
in-loop solves, same session) the symbolic transcription took median 27-64 / p99 383-515
and left cube, cylinder and sphere 1.3 / 2.7 / 0.5 mm off; the batched one 8-12 / 78-129
and 2.1 / 1.1 / 0.06 mm (dual-arm cube: 51 / 382 ms, 0.6 mm against 10 / 116 ms, 0.5 mm).
Shorter horizons are cheaper but less robust on the gimbal station: N 10 and N 12
left a 1 kg cube with mu 0.2 8-9 mm short of a goal at (-0.12, 0) m (N 16: 2.2 mm), N 8
left one 9.8 mm off at (0.07, 0.07) m. Re-solving at 10 Hz while holding U[0] for two
steps dropped the cylinder and the sphere off the tray. SNOPT (also in the wheel) converged
to the object-at-rest plan from a cold start and was not pursued.
"""

import dataclasses
import math
import time

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import IpoptSolver, MathematicalProgram, SolverOptions
from pydrake.symbolic import Expression, MakeVectorVariable, Polynomial, Variable
from pydrake.systems.framework import EventStatus, LeafSystem

from dart_drake.dynamics.base import INTEGRATORS, NUM_INPUTS, NUM_STATES, ObjectTrayModel
from dart_drake.systems.numpy_expression import NumpyFunction

#: Transcriptions of the dynamics (``TrayTiltMpcConfig.transcription``).
TRANSCRIPTIONS = ("batched", "symbolic")
#: Description of the batched transcription's transition constraint.
TRANSITION_DESCRIPTION = "tray_tilt_mpc_transitions"

#: Layout of the ``status`` output port.
STATUS_FIELDS = ("status_code", "solve_time_ms", "consecutive_failures", "total_failures",
                 "num_solves")
STATUS_OK = 0
STATUS_FALLBACK = 1
STATUS_SAFE = 2


@dataclasses.dataclass
class TrayTiltMpcConfig:
    """Configuration of :class:`TrayTiltMpc` (loadable with ``yaml_load_typed``).

    The defaults are the measured choice (module docstring): dt 0.05 s, N 16 (a 0.8 s
    horizon), RK4, re-solved every step (20 Hz), the batched transcription, about 10 ms a
    solve (median). :meth:`paper` returns the paper's Table I values (Ts 2 ms, N 20: a 40 ms
    horizon).

    Attributes:
        time_step: MPC discretisation step dt, s.
        horizon: Number of steps N (the horizon is N dt).
        period: Re-solve period, s; ``None`` means ``time_step``.
        integrator: "rk4" or "semi_implicit_euler" (the model's Phi).
        Qp: Weight on the position error, 1/m^2.
        Qv: Weight on the velocity (goal velocity is zero), s^2/m^2.
        Q_tilt: Weight on the realised roll and pitch, 1/rad^2 (0 = unpenalised).
        Q_tilt_rate: Weight on the realised tilt rates.
        Q_N_scale: Terminal weight Q_N = Q_N_scale Q.
        QR_u: Weight on the command u_k.
        QR_du: Weight on du_k = u_k - u_{k-1} (du_0 = u_0 - u_prev).
        u_max: Bound on |roll_cmd| and |pitch_cmd|, rad.
        du_max: Bound on each component of du_k, rad per MPC step. (The stations' tilt
            shaper limits the reference to 1 rad/s, 0.05 rad per step: measured with 0.05,
            the gimbal station's hard cases improved, a dual-arm cube sent 0.1 m along y
            stopped 4.0 instead of 1.2 mm off, so the default stays 0.12.)
        v_max: Bound on |vx| and |vy| at knots 1..N, m/s (soft, see ``v_max_penalty``).
        position_limit: [lx, ly]: soft bound |x| <= lx, |y| <= ly on the planned object
            position at knots 1..N, m (exact L1 penalty ``position_limit_penalty``); empty
            (the default) = no bound. A goal outside it widens it to |goal| for that solve.
            `MakeClosedLoop` fills an empty one with the area the
            object can occupy on the tray (`reachable_half_extents`) less ``edge_margin``,
            so that the plan never overshoots towards an edge (measured on the dual-arm
            sweep: without it PMPC planned a 3.7 cm overshoot towards the short side on a
            diagonal goal and lost a 2 kg mu 0.05 cube over the edge; with it none of 360
            PMPC sweep episodes lost its object, see docs/results).
        edge_margin: What `MakeClosedLoop` keeps between ``position_limit`` and the edge
            of the reachable area, m (>= 0).
        position_limit_penalty: Weight of the L1 penalty on the violation of
            ``position_limit``, 1/m; 0 disables the bound (no rows are added).
        v_max_penalty: Weight of the exact L1 penalty on the violation of ``v_max``, s/m. The
            bound holds exactly whenever it can; beyond that the problem stays feasible.
        max_consecutive_failures: After this many failed updates in a row, command a level
            tray (u = 0, status 2) until a solve succeeds again.
        transcription: How the transitions reach Ipopt: "batched" (one constraint for all
            knots, evaluated in vectorised numpy with finite-difference Jacobians) or
            "symbolic" (lifted symbolic Expressions, see ``lift``; for models whose
            Expressions `NumpyFunction` cannot translate).
        lift: "symbolic" transcription only: comma-separated quantities to transcribe as
            extra decision variables tied by equality constraints: "model" (every
            ``ObjectTrayModel.lift`` of the model, or name single ones such as
            "normal_over_g"), "accel" (each stage's object acceleration), "stage" (each RK4
            stage state). "" lifts nothing.
        ipopt_max_iter: Ipopt ``max_iter``.
        ipopt_tol: Ipopt ``tol``.
        ipopt_acceptable_tol: Ipopt ``acceptable_tol``.
        ipopt_acceptable_iter: Ipopt ``acceptable_iter``.
        ipopt_max_cpu_time: Ipopt ``max_cpu_time``, s (a solve hitting it counts as failed).
            The default is only a hang guard: ``ipopt_max_iter`` caps each solve, so that an
            episode is a function of its scenario and not of how loaded the machine is
            (measured with 0.5 s: under a load of 3 on 2 cores, 0.5-1 s solves were cut off
            and two identical runs diverged at t = 0.1 s). A controller on hardware would
            set it to its period.
        ipopt_max_cpu_time_cold: ``max_cpu_time`` of each of the two solves of a cold start
            (no warm start: the first update of an episode, or after a run of failures).
        ipopt_mu_strategy: Ipopt ``mu_strategy`` ("monotone" or "adaptive").
        ipopt_mu_init: Ipopt ``mu_init``.
        ipopt_bound_push: Ipopt ``bound_push`` (and ``bound_frac``).
        ipopt_spral_scaling: Ipopt ``spral_scaling`` (the wheel's only linear solver is SPRAL).
        ipopt_spral_nemin: Ipopt ``spral_nemin`` (supernode amalgamation size; small is
            faster for these small, banded KKT systems).
        ipopt_constr_mult_init_max: Ipopt ``constr_mult_init_max``; 0 skips the least-squares
            estimate of the initial multipliers (Drake passes no dual warm start anyway).
        ipopt_extra_options: Further Ipopt options; values that parse as int or float are
            passed as numbers, the rest as strings.
    """

    time_step: float = 0.05
    horizon: int = 16
    period: float | None = None
    integrator: str = "rk4"
    Qp: float = 250.0
    Qv: float = 2.0
    Q_tilt: float = 0.0
    Q_tilt_rate: float = 0.0
    Q_N_scale: float = 1.0
    QR_u: float = 0.2
    QR_du: float = 0.2
    u_max: float = 0.6
    du_max: float = 0.12
    v_max: float = 0.2
    v_max_penalty: float = 1000.0
    position_limit: list[float] = dataclasses.field(default_factory=list)
    edge_margin: float = 0.02
    position_limit_penalty: float = 1000.0
    max_consecutive_failures: int = 5
    transcription: str = "batched"
    lift: str = "model,accel,stage"
    ipopt_max_iter: int = 100
    ipopt_tol: float = 1e-3
    ipopt_acceptable_tol: float = 1e-2
    ipopt_acceptable_iter: int = 1
    ipopt_max_cpu_time: float = 10.0
    ipopt_max_cpu_time_cold: float = 20.0
    ipopt_mu_strategy: str = "adaptive"
    ipopt_mu_init: float = 1e-2
    ipopt_bound_push: float = 1e-4
    ipopt_spral_scaling: str = "none"
    ipopt_spral_nemin: int = 4
    ipopt_constr_mult_init_max: float = 0.0
    ipopt_extra_options: dict[str, str] = dataclasses.field(default_factory=dict)

    @staticmethod
    def paper() -> "TrayTiltMpcConfig":
        """The paper's Table I: Ts 2 ms, N 20 (a 40 ms horizon), Qp 250, Qv 2, QR 0.2 I4."""
        return TrayTiltMpcConfig(time_step=0.002, horizon=20, Qp=250.0, Qv=2.0, QR_u=0.2,
                                 QR_du=0.2, u_max=0.6, du_max=0.06, v_max=0.2,
                                 position_limit_penalty=0.0)

    def resolved_period(self) -> float:
        """The re-solve period, s."""
        return self.time_step if self.period is None else self.period

    def validate(self) -> None:
        """Checks the fields.

        Raises:
            ValueError: naming the offending field and its value.
        """
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"TrayTiltMpcConfig.integrator must be one of {INTEGRATORS}, "
                             f"got {self.integrator!r}")
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or self.horizon < 1:
            raise ValueError(f"TrayTiltMpcConfig.horizon must be an int >= 1, got {self.horizon!r}")
        if self.max_consecutive_failures < 1:
            raise ValueError("TrayTiltMpcConfig.max_consecutive_failures must be >= 1, got "
                             f"{self.max_consecutive_failures!r}")
        positive = ("time_step", "u_max", "du_max", "v_max", "ipopt_tol", "ipopt_acceptable_tol",
                    "ipopt_max_cpu_time", "ipopt_max_cpu_time_cold", "ipopt_mu_init",
                    "ipopt_bound_push")
        nonnegative = ("Qp", "Qv", "Q_tilt", "Q_tilt_rate", "Q_N_scale", "QR_u", "QR_du",
                       "v_max_penalty", "edge_margin", "position_limit_penalty")
        for name in positive + nonnegative:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"TrayTiltMpcConfig.{name} must be a finite number, got {value!r}")
            if (name in positive and value <= 0) or value < 0:
                raise ValueError(f"TrayTiltMpcConfig.{name} must be "
                                 f"{'> 0' if name in positive else '>= 0'}, got {value!r}")
        if self.period is not None and not (math.isfinite(self.period) and self.period > 0):
            raise ValueError(f"TrayTiltMpcConfig.period must be > 0 or None, got {self.period!r}")
        if self.transcription not in TRANSCRIPTIONS:
            raise ValueError(f"TrayTiltMpcConfig.transcription must be one of {TRANSCRIPTIONS}, "
                             f"got {self.transcription!r}")
        if self.ipopt_max_iter < 1:
            raise ValueError(f"TrayTiltMpcConfig.ipopt_max_iter must be >= 1, got "
                             f"{self.ipopt_max_iter!r}")
        limit = list(self.position_limit)
        if limit and (len(limit) != 2 or not all(
                isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in limit)):
            raise ValueError("TrayTiltMpcConfig.position_limit must be empty or two finite "
                             f"numbers > 0 (m), got {limit!r}")

    def position_bounded(self) -> bool:
        """Whether the program has the soft position bound."""
        return bool(self.position_limit) and self.position_limit_penalty > 0


@dataclasses.dataclass
class MpcSolution:
    """Result of :meth:`TrayTiltMpc.solve`.

    Attributes:
        success: Whether Ipopt reported a (possibly acceptable-level) solution.
        solver_status: Ipopt's status as text.
        X: Planned states, shape (N+1, 8); X[0] is the measured state.
        U: Planned commands, shape (N, 2); U[0] is the command to apply now.
        decision_variables: The full decision vector (for warm starts).
        cost: Optimal cost (nan when not successful).
        solve_time_ms: Wall time of ``IpoptSolver.Solve``.
        stopped_by_limit: Whether Ipopt stopped at its iteration or time limit (its last
            iterate is then usually a good warm start although it is not a solution).
        transitions_ms: Wall time spent inside the batched transition constraint (numpy
            values and finite-difference Jacobian, and pydrake's AutoDiff conversions) during
            the solve; the rest of ``solve_time_ms`` is Ipopt and Drake's wrapper. 0 with the
            symbolic transcription (Drake evaluates those constraints itself).
        transition_evaluations: Calls of the transition constraint during the solve.
    """

    success: bool
    solver_status: str
    X: np.ndarray
    U: np.ndarray
    decision_variables: np.ndarray
    cost: float
    solve_time_ms: float
    stopped_by_limit: bool = False
    transitions_ms: float = 0.0
    transition_evaluations: int = 0


def _is_affine(e: Expression) -> bool:
    return e.is_polynomial() and Polynomial(e).TotalDegree() <= 1


class _SymbolicBackend:
    """Transcription backend that creates decision variables and constraints.

    Nonlinear residuals become one scalar ``ExpressionConstraint`` each; affine residuals are
    collected and added per knot as one sparse ``LinearEqualityConstraint`` by :meth:`flush`.
    (Measured: grouping the nonlinear rows of a knot into one vector constraint is ~2x
    slower to evaluate, because Drake then differentiates every row with respect to the
    union of the rows' variables; one binding per affine row costs ~1-2 us of overhead
    each per evaluation.)
    """

    def __init__(self, prog: MathematicalProgram, lifted: tuple):
        self.prog = prog
        self.lifted = lifted
        self.knot_vars: list = []
        self._affine: list = []

    def lift(self, name, value, lower=-math.inf, upper=math.inf, kind="model"):
        if kind not in self.lifted and name not in self.lifted:
            return value
        z = self.prog.NewContinuousVariables(1, name)[0]
        self.add_equality(Expression(z) - value)
        if math.isfinite(lower) or math.isfinite(upper):
            self.prog.AddBoundingBoxConstraint(lower, upper, z)
        self.knot_vars.append(z)
        return Expression(z)

    def add_equality(self, residual: Expression):
        if _is_affine(residual):
            self._affine.append(residual)
        else:
            self.prog.AddConstraint(residual, 0.0, 0.0)

    def flush(self):
        if self._affine:
            self.prog.AddLinearEqualityConstraint(np.array(self._affine),
                                                  np.zeros(len(self._affine)))
        self._affine = []


class _NumericBackend:
    """Transcription backend that evaluates the same steps on floats, recording each lift."""

    def __init__(self, lifted: tuple):
        self.lifted = lifted
        self.knot_values: list = []

    def lift(self, name, value, lower=-math.inf, upper=math.inf, kind="model"):
        if kind in self.lifted or name in self.lifted:
            self.knot_values.append(float(value))
        return float(value)


def integrate(f, X, U, dt: float, method: str, stack):
    """One step of length ``dt`` with ``U`` held: the formulas of
    ``ObjectTrayModel.discrete_step`` for a stage function ``f(X, U) -> Xdot``.

    Written on vectors so that numpy arrays of shape (8, B) (a batch of B points), CasADi
    column vectors and numpy object arrays all work.

    Args:
        f: The continuous dynamics on the same vector type.
        X: State vector (8 rows).
        U: Command vector (2 rows).
        dt: Step, s.
        method: "rk4" or "semi_implicit_euler".
        stack: Builds a vector from a list of 8 rows (``np.stack``, ``casadi.vertcat``...).

    Raises:
        ValueError: for an unknown ``method``.
    """
    if method == "rk4":
        k1 = f(X, U)
        k2 = f(X + (0.5 * dt) * k1, U)
        k3 = f(X + (0.5 * dt) * k2, U)
        k4 = f(X + dt * k3, U)
        return X + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    if method == "semi_implicit_euler":
        Xdot = f(X, U)
        vx, vy = X[2] + dt * Xdot[2], X[3] + dt * Xdot[3]
        wr, wp = X[6] + dt * Xdot[6], X[7] + dt * Xdot[7]
        return stack([X[0] + dt * vx, X[1] + dt * vy, vx, vy,
                      X[4] + dt * wr, X[5] + dt * wp, wr, wp])
    raise ValueError(f"method must be one of {INTEGRATORS}, got {method!r}")


class _Dependencies:
    """The set of inputs a scalar depends on, propagated through + and * (used to find the
    exact structural sparsity of one integrator step)."""

    __slots__ = ("inputs",)

    def __init__(self, inputs=frozenset()):
        self.inputs = frozenset(inputs)

    def _union(self, other):
        if isinstance(other, _Dependencies):
            return _Dependencies(self.inputs | other.inputs)
        return self

    __add__ = __radd__ = __mul__ = __rmul__ = __sub__ = __rsub__ = _union


class _BatchedTransitions:
    """The N transition constraints X_{k+1} - Phi(X_k, U_k, P) = 0 as one Drake constraint
    over [X ((N+1) x 8, row-major), U (N x 2, row-major), P], evaluated in vectorised numpy.

    Phi is `integrate` of the model's continuous dynamics, compiled once into a
    `NumpyFunction`. At each new point one batch of N (1 + 2 dim z) points evaluates the N
    knots and their central finite differences (step h = ``fd_step`` max(1, |z|) in each of
    the 8 + 2 + num_parameters inputs z of a knot): truncation ~h^2 |Phi'''| / 6 and
    round-off ~1e-16 |Phi| / h, both ~1e-9 here, far below Ipopt's tolerances. The values
    come with the Jacobian even when only the values are asked for: Ipopt asks for the
    Jacobian at every point it accepts, and the whole batch costs only ~1.5x the values
    alone (numpy's per-operation overhead dominates); the last point's result is cached.
    The declared gradient sparsity is exact (the dependencies of the model's expressions
    propagated through `integrate`), so Ipopt's Jacobian holds only entries that can be
    nonzero.

    Called with Variables or Expressions it returns the residuals as Expressions (the model's
    own ``discrete_step``, nested stages: large, for inspection only).

    Args:
        model: The object-tray model.
        N: Number of transitions.
        dt: Step, s.
        method: The integrator (see `integrate`).
        fd_step: Relative finite-difference step.
    """

    def __init__(self, model: ObjectTrayModel, N: int, dt: float, method: str,
                 fd_step: float = 1e-6):
        self._model, self._N, self._dt, self._method = model, N, float(dt), method
        self._nx, self._nu, self._np = NUM_STATES, NUM_INPUTS, model.num_parameters()
        nx, nu, n_p = self._nx, self._nu, self._np
        self._nz = nz = nx + nu + n_p
        self._fd_step = float(fd_step)
        x, u, p = (MakeVectorVariable(nx, "x"), MakeVectorVariable(nu, "u"),
                   MakeVectorVariable(n_p, "p"))
        xdot = model.continuous_dynamics(x, u, p)
        inputs = list(x) + list(u) + list(p)
        self._f = NumpyFunction(list(xdot), inputs)
        ids = {v.get_id(): j for j, v in enumerate(inputs)}
        f_deps = [frozenset(ids[v.get_id()] for v in e.GetVariables())
                  if isinstance(e, Expression) else frozenset() for e in xdot]
        structure = self._step_structure(f_deps)
        # Perturbations of one knot's points: [base, +h e_j, -h e_j].
        self._signs = np.hstack([np.zeros((nz, 1)), np.eye(nz), -np.eye(nz)])
        self._points = 1 + 2 * nz

        # Sparsity pattern in the binding's variable order [X, U, P]: the entries of
        # -dPhi/dz per knot, then the identity of d/dX_{k+1}.
        def column(k, j):
            if j < nx:
                return k * nx + j
            if j < nx + nu:
                return (N + 1) * nx + k * nu + (j - nx)
            return (N + 1) * nx + N * nu + (j - nx - nu)

        entries = [(k, i, j) for k in range(N) for i in range(nx) for j in sorted(structure[i])]
        k_of, i_of, j_of = (np.array(a, dtype=int) for a in zip(*entries))
        rows = [k * nx + i for k, i, _ in entries] + list(range(N * nx))
        cols = [column(k, j) for k, _, j in entries] + [nx + r for r in range(N * nx)]
        self._num_phi_entries = len(entries)
        self._rows, self._cols = np.array(rows), np.array(cols)
        self._k_of, self._i_of, self._j_of = k_of, i_of, j_of
        self.num_constraints = N * nx
        self.num_vars = (N + 1) * nx + N * nu + n_p
        self._identity = np.eye(self.num_vars)
        self._cache_key = None
        self._cache = None
        #: Wall seconds spent in numeric calls (values and AutoDiff) and their number;
        #: `TrayTiltMpc` reads and resets them around each solve.
        self.eval_seconds = 0.0
        self.num_evaluations = 0

    def _step_structure(self, f_deps) -> list:
        """For each row of Phi, the set of knot inputs z = (X_k, U_k, P) it depends on."""
        nx, nu = self._nx, self._nu
        params = [_Dependencies({nx + nu + j}) for j in range(self._np)]

        def f(X, U):
            z = list(X) + list(U) + params
            return np.array([sum((z[j] for j in deps), _Dependencies()) for deps in f_deps],
                            dtype=object)

        X = np.array([_Dependencies({i}) for i in range(nx)], dtype=object)
        U = np.array([_Dependencies({nx + i}) for i in range(nu)], dtype=object)
        X_next = integrate(f, X, U, self._dt, self._method,
                           lambda rows: np.array(rows, dtype=object))
        return [set(d.inputs) for d in X_next]

    def sparsity_pattern(self) -> list:
        """The (row, variable index) pairs of the Jacobian that can be nonzero."""
        return list(zip(self._rows.tolist(), self._cols.tolist()))

    def _split(self, v):
        nx, nu, N = self._nx, self._nu, self._N
        X = v[:(N + 1) * nx].reshape(N + 1, nx)
        U = v[(N + 1) * nx:(N + 1) * nx + N * nu].reshape(N, nu)
        P = v[(N + 1) * nx + N * nu:]
        return X, U, P

    def _phi(self, Z: np.ndarray) -> np.ndarray:
        """Phi at the columns of Z = [X; U; P] (shape (nz, B)); shape (nx, B)."""
        nx, nu = self._nx, self._nu
        stage_input = Z.copy()

        def f(X, U):
            stage_input[:nx] = X
            return self._f(stage_input)

        return integrate(f, Z[:nx], Z[nx:nx + nu], self._dt, self._method, np.stack)

    def _evaluate(self, v: np.ndarray):
        """(residuals, Jacobian entries in `sparsity_pattern` order) at ``v``, cached."""
        key = v.tobytes()
        if key == self._cache_key:
            return self._cache
        N, nx, nz = self._N, self._nx, self._nz
        X, U, P = self._split(v)
        Z = np.hstack([X[:-1], U, np.tile(P, (N, 1))])  # one row per knot
        h = self._fd_step * np.maximum(1.0, np.abs(Z))
        points = Z[:, :, None] + h[:, :, None] * self._signs[None]  # (N, nz, points)
        Y = self._phi(points.transpose(1, 0, 2).reshape(nz, -1)).reshape(nx, N, self._points)
        residual = (X[1:] - Y[:, :, 0].T).reshape(-1)
        dphi = (Y[:, :, 1:1 + nz] - Y[:, :, 1 + nz:]) / (2.0 * h[None])  # (nx, N, nz)
        values = np.empty(len(self._rows))
        values[:self._num_phi_entries] = -dphi[self._i_of, self._k_of, self._j_of]
        values[self._num_phi_entries:] = 1.0
        self._cache_key, self._cache = key, (residual, values)
        return self._cache

    def _count(self, start: float) -> None:
        self.eval_seconds += time.perf_counter() - start
        self.num_evaluations += 1

    def jacobian(self, v) -> np.ndarray:
        """The dense Jacobian of the residuals at ``v`` (floats)."""
        _, values = self._evaluate(np.asarray(v, dtype=float).reshape(-1))
        jacobian = np.zeros((self.num_constraints, self.num_vars))
        jacobian[self._rows, self._cols] = values
        return jacobian

    def __call__(self, v):
        start = time.perf_counter()
        v = np.asarray(v).reshape(-1)
        if v.dtype != object:
            result = self._evaluate(v.astype(float))[0].copy()
            self._count(start)
            return result
        if isinstance(v[0], AutoDiffXd):
            x = ExtractValue(v).reshape(-1)
            residual = self._evaluate(x)[0]
            jacobian = self.jacobian(x)
            dx = ExtractGradient(v)
            # Drake's solvers pass the identity; anything else is chained.
            if dx.shape != self._identity.shape or not np.array_equal(dx, self._identity):
                jacobian = jacobian @ dx
            result = InitializeAutoDiff(residual, jacobian).reshape(-1)
            self._count(start)
            return result
        if isinstance(v[0], (Variable, Expression)):
            X, U, P = self._split(v)
            # numpy flags spurious "invalid value" warnings on object arrays of Expressions.
            with np.errstate(invalid="ignore"):
                rows = [np.asarray(X[k + 1]) - self._model.discrete_step(
                    X[k], U[k], P, self._dt, self._method) for k in range(self._N)]
            return np.concatenate(rows)
        raise TypeError(f"unsupported scalar type {type(v[0]).__name__}")


class TrayTiltMpc(LeafSystem):
    """Receding-horizon tray-tilt controller (the paper's high-level MPC).

    Inputs (named ports):
        object_state (8): X = [x, y, vx, vy, roll, pitch, roll_rate, pitch_rate] (m, m/s,
            rad, rad/s), p_TO/v_TO in the tray frame and the realised tilt.
        goal (2): goal p_TO xy, m (the goal velocity is zero).
        parameters (num_parameters of the model): model parameters; optional: if left
            unconnected the model's nominal parameters are used. Values are clipped to the
            model's bounds; a non-finite entry makes the update fail.

    State (discrete, updated every ``config.period`` s from t = 0):
        tilt command (2), planned trajectory ((N+1)*8), status (5), [flag, decision vector]
        of the last successful solve (replayed, shifted, on failures) and [flag, decision
        vector] of the last usable iterate (the next warm start).

    Failure handling: a solver failure (including the time cap) or a non-finite input (the
    solver is then not called) gives status 1 and the command of the last successful plan
    advanced by the time since it was computed (its last command once exhausted; a level
    tray if there is no plan yet), with the planned_trajectory output shifted alike. From
    the ``max_consecutive_failures``-th failure in a row on: status 2, u = 0, the plan
    output left as it was, and the next solve starts cold. The first success resets the
    consecutive count.

    Outputs (named ports, all held state):
        tilt_command (2): u = (roll_cmd, pitch_cmd), rad.
        planned_trajectory ((N+1)*8): planned states, row-major by knot.
        status (5): [status_code (0 ok, 1 fallback to the shifted previous plan, 2 safe level
            tray u = 0), solve_time_ms, consecutive_failures, total_failures, num_solves]
            where num_solves counts updates (including those whose input was rejected as
            non-finite, in which case the solver is not called and solve_time_ms is 0).

    Args:
        model: The object-tray model used as the state-transition constraint.
        config: MPC settings; defaults to ``TrayTiltMpcConfig()``.
    """

    def __init__(self, model: ObjectTrayModel, config: TrayTiltMpcConfig | None = None):
        super().__init__()
        self._config = dataclasses.replace(config) if config is not None else TrayTiltMpcConfig()
        self._config.validate()
        self._model = model
        c = self._config
        self._N = c.horizon
        self._shift = max(0, int(round(c.resolved_period() / c.time_step)))
        # The batched transcription lifts nothing (its transitions are one numpy constraint).
        self._lifted = () if c.transcription == "batched" else tuple(
            name.strip() for name in c.lift.split(",") if name.strip())
        if c.integrator == "semi_implicit_euler":
            # Semi-implicit Euler of the servo theta'' = -wn^2 theta - 2 zeta wn theta' is
            # stable only while (wn dt)^2 + 4 zeta wn dt < 4.
            wn, zeta = model.servo_natural_frequency, model.servo_damping_ratio
            if (wn * c.time_step) ** 2 + 4.0 * zeta * wn * c.time_step >= 4.0:
                raise ValueError(
                    f"TrayTiltMpcConfig.time_step {c.time_step} is too long for "
                    f"semi_implicit_euler with the servo wn={wn}, zeta={zeta} (unstable); "
                    "use rk4 or a shorter step")
        # numpy flags spurious "invalid value" warnings on object arrays of Variables.
        with np.errstate(invalid="ignore"):
            self._build_program()
        self._solver = IpoptSolver()
        self._solver_options = self._make_solver_options(c.ipopt_max_cpu_time)
        self._cold_solver_options = self._make_solver_options(c.ipopt_max_cpu_time_cold)

        n_params = model.num_parameters()
        self._object_state_port = self.DeclareVectorInputPort("object_state", NUM_STATES)
        self._goal_port = self.DeclareVectorInputPort("goal", 2)
        self._parameters_port = self.DeclareVectorInputPort("parameters", n_params)

        self._u_index = self.DeclareDiscreteState(NUM_INPUTS)
        self._plan_index = self.DeclareDiscreteState((self._N + 1) * NUM_STATES)
        self._status_index = self.DeclareDiscreteState(len(STATUS_FIELDS))
        # [flag, decision vector] of the last successful solve (replayed on failures) and of
        # the last usable iterate (the next warm start; a solve stopped by the time or
        # iteration limit leaves a good one).
        self._solution_index = self.DeclareDiscreteState(1 + self._prog.num_vars())
        self._warm_index = self.DeclareDiscreteState(1 + self._prog.num_vars())
        self.DeclareStateOutputPort("tilt_command", self._u_index)
        self.DeclareStateOutputPort("planned_trajectory", self._plan_index)
        self.DeclareStateOutputPort("status", self._status_index)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=c.resolved_period(), offset_sec=0.0, update=self._discrete_update)

    # ---- accessors ----------------------------------------------------------------------
    @property
    def config(self) -> TrayTiltMpcConfig:
        """A copy of the configuration."""
        return dataclasses.replace(self._config)

    @property
    def model(self) -> ObjectTrayModel:
        return self._model

    @property
    def horizon(self) -> int:
        return self._N

    def num_decision_variables(self) -> int:
        return self._prog.num_vars()

    def prog(self) -> MathematicalProgram:
        """The transcribed program (for inspection; its bounds change on every solve)."""
        return self._prog

    # ---- transcription ------------------------------------------------------------------
    def _step(self, backend, Xk, Uk, P):
        """One step of the model's integrator (the formulas of
        ``ObjectTrayModel.discrete_step``), written once for both backends.

        Each stage evaluates ``model.continuous_dynamics`` with the model's lifts routed to
        ``backend.lift``; the stage accelerations ("accel") and the RK4 stage states
        ("stage") are lifted too. The caller ties the returned next state to knot k + 1.
        """
        model, dt = self._model, self._config.time_step

        def lifter(name, value, lower, upper):
            return backend.lift(name, value, lower, upper)

        def derivative(xs):
            with model.lifting(lifter):
                d = list(model.continuous_dynamics(xs, Uk, P))
            d[2] = backend.lift("ax", d[2], kind="accel")
            d[3] = backend.lift("ay", d[3], kind="accel")
            return d

        def stage(name, xs):
            return [backend.lift(name, xs[i], kind="stage") for i in range(NUM_STATES)]

        Xk = list(Xk)
        if self._config.integrator == "semi_implicit_euler":
            d = derivative(Xk)
            vx, vy = Xk[2] + dt * d[2], Xk[3] + dt * d[3]
            wr, wp = Xk[6] + dt * d[6], Xk[7] + dt * d[7]
            return [Xk[0] + dt * vx, Xk[1] + dt * vy, vx, vy,
                    Xk[4] + dt * wr, Xk[5] + dt * wp, wr, wp]
        k1 = derivative(Xk)
        k2 = derivative(stage("rk2", [Xk[i] + 0.5 * dt * k1[i] for i in range(NUM_STATES)]))
        k3 = derivative(stage("rk3", [Xk[i] + 0.5 * dt * k2[i] for i in range(NUM_STATES)]))
        k4 = derivative(stage("rk4", [Xk[i] + dt * k3[i] for i in range(NUM_STATES)]))
        return [Xk[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
                for i in range(NUM_STATES)]

    def _build_program(self):
        c, N, model = self._config, self._N, self._model
        prog = MathematicalProgram()
        X = prog.NewContinuousVariables(N + 1, NUM_STATES, "X")
        U = prog.NewContinuousVariables(N, NUM_INPUTS, "U")
        P = prog.NewContinuousVariables(model.num_parameters(), "P")
        goal = prog.NewContinuousVariables(2, "goal")
        u_prev = prog.NewContinuousVariables(NUM_INPUTS, "u_prev")
        P_expr = [Expression(v) for v in P]
        self._slack = prog.NewContinuousVariables(N, 2, "v_slack")
        self._p_slack = (prog.NewContinuousVariables(N, 2, "p_slack")
                         if c.position_bounded() else np.zeros((N, 0), dtype=object))

        knot_vars = []
        self._transitions = None
        if c.transcription == "batched":
            # One constraint for all N transitions, evaluated in numpy (module docstring).
            try:
                self._transitions = _BatchedTransitions(model, N, c.time_step, c.integrator)
            except NotImplementedError as e:
                raise NotImplementedError(
                    f"{e}; TrayTiltMpcConfig.transcription 'symbolic' evaluates any model "
                    "Drake can differentiate") from e
            zeros = np.zeros(self._transitions.num_constraints)
            binding = prog.AddConstraint(
                self._transitions, zeros, zeros,
                np.concatenate([X.reshape(-1), U.reshape(-1), P]))
            binding.evaluator().SetGradientSparsityPattern(
                self._transitions.sparsity_pattern())
            binding.evaluator().set_description(TRANSITION_DESCRIPTION)
            knot_vars = [list(U[k]) + list(X[k + 1]) + list(self._slack[k])
                         + list(self._p_slack[k]) for k in range(N)]
        for k in range(N if c.transcription == "symbolic" else 0):
            backend = _SymbolicBackend(prog, self._lifted)
            Xk = [Expression(v) for v in X[k]]
            Uk = [Expression(v) for v in U[k]]
            X_next = self._step(backend, Xk, Uk, P_expr)
            for i in range(NUM_STATES):
                backend.add_equality(Expression(X[k + 1, i]) - X_next[i])
            backend.flush()
            knot_vars.append(list(U[k]) + backend.knot_vars + list(X[k + 1])
                             + list(self._slack[k]) + list(self._p_slack[k]))
        self._knot_indices = np.array(
            [prog.FindDecisionVariableIndices(vs) for vs in knot_vars], dtype=int)

        # The whole objective as one QuadraticCost and the du / soft-velocity rows as one
        # LinearConstraint each: Drake's Ipopt wrapper pays a per-binding overhead per
        # evaluation, which matters at ~1000 bindings.
        Q_state = np.diag([c.Qp, c.Qp, c.Qv, c.Qv, c.Q_tilt, c.Q_tilt, c.Q_tilt_rate,
                           c.Q_tilt_rate])
        cost = Expression(0.0)
        for k in range(1, N + 1):
            scale = c.Q_N_scale if k == N else 1.0
            e = np.concatenate([X[k, 0:2] - goal, X[k, 2:]])
            cost += scale * (e @ Q_state @ e)
        du_rows = []
        for k in range(N):
            du = U[k] - (u_prev if k == 0 else U[k - 1])
            cost += c.QR_u * (U[k] @ U[k]) + c.QR_du * (du @ du)
            du_rows.extend(du)
        prog.AddQuadraticCost(cost, is_convex=True)
        prog.AddLinearConstraint(np.array(du_rows), -c.du_max * np.ones(2 * N),
                                 c.du_max * np.ones(2 * N))
        prog.AddBoundingBoxConstraint(-c.u_max, c.u_max, U.reshape(-1))

        # Soft velocity bound with an exact (L1) penalty: |v_k| <= v_max + slack_k, slack >= 0.
        # A hard bound makes the problem infeasible whenever the object is moving faster
        # than the tilt servo can brake it within a few knots (measured: "Local
        # infeasibility" in closed loop), and then no command is produced at all.
        slack = self._slack
        prog.AddBoundingBoxConstraint(0.0, math.inf, slack.reshape(-1))
        v = X[1:, 2:4].reshape(-1)
        s_flat = slack.reshape(-1)
        inf = np.full(2 * N, math.inf)
        prog.AddLinearConstraint(np.concatenate([v - s_flat, v + s_flat]),
                                 np.concatenate([-inf, np.full(2 * N, -c.v_max)]),
                                 np.concatenate([np.full(2 * N, c.v_max), inf]))
        prog.AddLinearCost(c.v_max_penalty * np.ones(2 * N), 0.0, s_flat)
        if c.position_bounded():
            # The same for the position: |p_k| <= position_limit + slack_k (k >= 1).
            prog.AddBoundingBoxConstraint(0.0, math.inf, self._p_slack.reshape(-1))
            p = X[1:, 0:2].reshape(-1)
            ps = self._p_slack.reshape(-1)
            lim = np.tile(np.asarray(c.position_limit, float), N)
            self._position_rows = prog.AddLinearConstraint(
                np.concatenate([p - ps, p + ps]), np.concatenate([-inf, -lim]),
                np.concatenate([lim, inf]))
            prog.AddLinearCost(c.position_limit_penalty * np.ones(2 * N), 0.0, ps)
        zeros = np.zeros
        self._x0_bounds = prog.AddBoundingBoxConstraint(zeros(8), zeros(8), X[0])
        nominal = model.nominal_parameters()
        self._param_bounds = prog.AddBoundingBoxConstraint(nominal, nominal, P)
        self._goal_bounds = prog.AddBoundingBoxConstraint(zeros(2), zeros(2), goal)
        self._u_prev_bounds = prog.AddBoundingBoxConstraint(zeros(2), zeros(2), u_prev)

        self._prog = prog
        self._X, self._U, self._P, self._goal, self._u_prev = X, U, P, goal, u_prev
        self._X0_indices = np.array(prog.FindDecisionVariableIndices(X[0]), dtype=int)
        self._X_indices = np.array(prog.FindDecisionVariableIndices(X.reshape(-1)), dtype=int)
        self._U_indices = np.array(prog.FindDecisionVariableIndices(U.reshape(-1)), dtype=int)
        self._P_indices = np.array(prog.FindDecisionVariableIndices(P), dtype=int)
        self._goal_indices = np.array(prog.FindDecisionVariableIndices(goal), dtype=int)
        self._u_prev_indices = np.array(prog.FindDecisionVariableIndices(u_prev), dtype=int)

    def ipopt_option_values(self, max_cpu_time: float | None = None) -> dict:
        """The Ipopt options of a warm solve (``max_cpu_time`` overrides the config's).

        Drake adds ``hessian_approximation limited-memory`` itself (it passes no Hessian).
        """
        c = self._config
        values = {
            "print_level": 0,
            "sb": "yes",
            "tol": c.ipopt_tol,
            "acceptable_tol": c.ipopt_acceptable_tol,
            "acceptable_iter": c.ipopt_acceptable_iter,
            "max_iter": c.ipopt_max_iter,
            "max_cpu_time": c.ipopt_max_cpu_time if max_cpu_time is None else max_cpu_time,
            "mu_strategy": c.ipopt_mu_strategy,
            "mu_init": c.ipopt_mu_init,
            "bound_push": c.ipopt_bound_push,
            "bound_frac": c.ipopt_bound_push,
            "spral_scaling": c.ipopt_spral_scaling,
            "spral_nemin": c.ipopt_spral_nemin,
            "constr_mult_init_max": c.ipopt_constr_mult_init_max,
        }
        for key, text in c.ipopt_extra_options.items():
            values[key] = _parse_option(text)
        return values

    def _make_solver_options(self, max_cpu_time: float) -> SolverOptions:
        options = SolverOptions()
        for key, value in self.ipopt_option_values(max_cpu_time).items():
            options.SetOption(IpoptSolver.id(), key, value)
        return options

    # ---- solving ------------------------------------------------------------------------
    def rollout_guess(self, X0, params, U_guess) -> np.ndarray:
        """A dynamically consistent decision vector: the model rolled out under ``U_guess``.

        Args:
            X0: Initial state (8).
            params: Model parameters.
            U_guess: Commands, shape (N, 2).
        """
        guess = np.zeros(self._prog.num_vars())
        x = [float(v) for v in X0]
        P = [float(v) for v in params]
        for k in range(self._N):
            backend = _NumericBackend(self._lifted)
            u = [float(v) for v in U_guess[k]]
            x_next = self._step(backend, x, u, P)
            slack = np.maximum(0.0, np.abs(x_next[2:4]) - self._config.v_max)
            p_slack = (np.maximum(0.0, np.abs(x_next[0:2]) - self._config.position_limit)
                       if self._config.position_bounded() else [])
            guess[self._knot_indices[k]] = np.concatenate(
                [u, backend.knot_values, x_next, slack, p_slack])
            x = x_next
        guess[self._X0_indices] = X0
        guess[self._P_indices] = P
        return guess

    def shifted_guess(self, decision_variables: np.ndarray, shift: int) -> np.ndarray:
        """The decision vector of a previous solve moved ``shift`` knots earlier.

        Knot k takes the values of knot k + shift; the last knots repeat the final one.
        """
        guess = np.array(decision_variables, dtype=float, copy=True)
        source = np.minimum(np.arange(self._N) + shift, self._N - 1)
        guess[self._knot_indices.reshape(-1)] = decision_variables[
            self._knot_indices[source].reshape(-1)]
        return guess

    def solve(self, X0, goal, params=None, u_prev=None, initial_guess=None) -> MpcSolution:
        """Solves the MPC problem once.

        Args:
            X0: Measured state (8).
            goal: Goal p_TO xy (2), m.
            params: Model parameters; ``None`` means nominal. Clipped to the model's bounds,
                then passed through ``model.parameters_for_step(params, dt, integrator)``
                (the friction smoothing the MPC step can integrate).
            u_prev: Command executed during the last step (for du_0); ``None`` means zero.
            initial_guess: Full decision vector (e.g. :meth:`shifted_guess` of a previous
                ``MpcSolution.decision_variables``). ``None`` means a cold start: the model
                is rolled out from X0 holding ``u_prev``, the problem is first solved with
                ``model.smoothed_parameters(params)``, and that solution warm-starts the
                real one (``solve_time_ms`` covers both).

        Returns:
            The solution (``success`` False on solver failure; X and U then hold Ipopt's
            last iterate).
        """
        model = self._model
        X0 = np.asarray(X0, dtype=float).reshape(NUM_STATES)
        goal = np.asarray(goal, dtype=float).reshape(2)
        params = model.nominal_parameters() if params is None else np.asarray(params, float)
        params = np.clip(params.reshape(-1), model.parameter_lower_bounds(),
                         model.parameter_upper_bounds())
        if np.all(np.isfinite(params)):
            params = np.clip(
                model.parameters_for_step(params, self._config.time_step,
                                          self._config.integrator),
                model.parameter_lower_bounds(), model.parameter_upper_bounds())
        u_prev = np.zeros(2) if u_prev is None else np.asarray(u_prev, dtype=float).reshape(2)
        if not all(np.all(np.isfinite(v)) for v in (X0, goal, params, u_prev)):
            nan = np.full(self._prog.num_vars(), math.nan)
            return MpcSolution(False, "non-finite input (solver not called)",
                               np.full((self._N + 1, NUM_STATES), math.nan),
                               np.full((self._N, NUM_INPUTS), math.nan), nan, math.nan, 0.0)
        if initial_guess is None:
            guess = self.rollout_guess(X0, params, np.tile(u_prev, (self._N, 1)))
            smoothed = np.clip(model.smoothed_parameters(params), model.parameter_lower_bounds(),
                               model.parameter_upper_bounds())
            options = self._cold_solver_options
            if not np.array_equal(smoothed, params):
                first = self._solve_once(X0, goal, smoothed, u_prev, guess, options)
                if first.success or first.stopped_by_limit:
                    guess = first.decision_variables
                second = self._solve_once(X0, goal, params, u_prev, guess, options)
                second.solve_time_ms += first.solve_time_ms
                second.transitions_ms += first.transitions_ms
                second.transition_evaluations += first.transition_evaluations
                return second
            return self._solve_once(X0, goal, params, u_prev, guess, options)
        return self._solve_once(X0, goal, params, u_prev, initial_guess, self._solver_options)

    def _solve_once(self, X0, goal, params, u_prev, guess, options) -> MpcSolution:
        guess = np.array(guess, dtype=float, copy=True)

        self._x0_bounds.evaluator().set_bounds(X0, X0)
        self._goal_bounds.evaluator().set_bounds(goal, goal)
        if self._config.position_bounded():
            # Never penalise the goal itself: a goal beyond the limit (closer than
            # edge_margin to the edge) moves the limit out to it, so the plan approaches it
            # without overshooting.
            lim = np.tile(np.maximum(self._config.position_limit, np.abs(goal)), self._N)
            inf = np.full(2 * self._N, math.inf)
            self._position_rows.evaluator().set_bounds(np.concatenate([-inf, -lim]),
                                                       np.concatenate([lim, inf]))
        self._u_prev_bounds.evaluator().set_bounds(u_prev, u_prev)
        self._param_bounds.evaluator().set_bounds(params, params)
        guess[self._X0_indices] = X0
        guess[self._goal_indices] = goal
        guess[self._u_prev_indices] = u_prev
        guess[self._P_indices] = params

        transitions = self._transitions
        if transitions is not None:
            transitions.eval_seconds, transitions.num_evaluations = 0.0, 0
        start = time.perf_counter()
        result = self._solver.Solve(self._prog, guess, options)
        solve_time_ms = 1e3 * (time.perf_counter() - start)
        transitions_ms, evaluations = ((1e3 * transitions.eval_seconds,
                                        transitions.num_evaluations)
                                       if transitions is not None else (0.0, 0))
        z = result.GetSolution()
        finite = bool(np.all(np.isfinite(z)))
        success = bool(result.is_success()) and finite
        status_text = _status_text(result)
        return MpcSolution(
            success=success,
            solver_status=status_text,
            X=z[self._X_indices].reshape(self._N + 1, NUM_STATES),
            U=z[self._U_indices].reshape(self._N, NUM_INPUTS),
            decision_variables=z,
            cost=float(result.get_optimal_cost()) if success else math.nan,
            solve_time_ms=solve_time_ms,
            stopped_by_limit=finite and not success and "exceeded" in status_text.lower(),
            transitions_ms=transitions_ms,
            transition_evaluations=evaluations,
        )

    # ---- system -------------------------------------------------------------------------
    def _discrete_update(self, context, discrete_state) -> EventStatus:
        c = self._config
        X0 = np.asarray(self._object_state_port.Eval(context), dtype=float)
        goal = np.asarray(self._goal_port.Eval(context), dtype=float)
        if self._parameters_port.HasValue(context):
            params = np.asarray(self._parameters_port.Eval(context), dtype=float)
        else:
            params = self._model.nominal_parameters()
        u_prev = np.array(context.get_discrete_state(self._u_index).get_value())
        status = np.array(context.get_discrete_state(self._status_index).get_value())
        stored = np.array(context.get_discrete_state(self._solution_index).get_value())
        have_previous, previous = stored[0] > 0.5, stored[1:]
        warm = np.array(context.get_discrete_state(self._warm_index).get_value())
        consecutive, total, num_solves = int(status[2]), int(status[3]), int(status[4]) + 1

        solution = None
        solve_time_ms = 0.0
        inputs_finite = all(np.all(np.isfinite(v)) for v in (X0, goal, params))
        if inputs_finite:
            guess = self.shifted_guess(warm[1:], self._shift) if warm[0] > 0.5 else None
            solution = self.solve(X0, goal, params, u_prev, initial_guess=guess)
            solve_time_ms = solution.solve_time_ms
            if solution.success or solution.stopped_by_limit:
                discrete_state.set_value(
                    self._warm_index, np.concatenate([[1.0], solution.decision_variables]))
            else:
                discrete_state.set_value(self._warm_index, np.zeros(warm.size))

        if solution is not None and solution.success:
            discrete_state.set_value(self._u_index, solution.U[0])
            discrete_state.set_value(self._plan_index, solution.X.reshape(-1))
            discrete_state.set_value(self._solution_index,
                                     np.concatenate([[1.0], solution.decision_variables]))
            discrete_state.set_value(self._status_index, np.array(
                [STATUS_OK, solve_time_ms, 0, total, num_solves], dtype=float))
            return EventStatus.Succeeded()

        consecutive += 1
        total += 1
        plan = np.array(context.get_discrete_state(self._plan_index).get_value())
        if consecutive >= c.max_consecutive_failures:
            code, u = STATUS_SAFE, np.zeros(NUM_INPUTS)
            # Start the next attempt afresh rather than from a run of failed iterates.
            discrete_state.set_value(self._warm_index, np.zeros(warm.size))
        elif not have_previous:
            # Nothing to replay yet: keep the tray level.
            code, u = STATUS_FALLBACK, np.zeros(NUM_INPUTS)
        else:
            # Replay the last successful plan, advanced by the time since it was computed
            # (its final command is held once the plan is exhausted).
            code = STATUS_FALLBACK
            j = self._shift * consecutive
            X_plan = previous[self._X_indices].reshape(self._N + 1, NUM_STATES)
            U_plan = previous[self._U_indices].reshape(self._N, NUM_INPUTS)
            u = U_plan[min(j, self._N - 1)]
            plan = X_plan[np.minimum(np.arange(self._N + 1) + j, self._N)].reshape(-1)
        discrete_state.set_value(self._u_index, u)
        discrete_state.set_value(self._plan_index, plan)
        discrete_state.set_value(self._status_index, np.array(
            [code, solve_time_ms, consecutive, total, num_solves], dtype=float))
        return EventStatus.Succeeded()


def _status_text(result) -> str:
    details = result.get_solver_details()
    if hasattr(details, "ConvertStatusToString"):
        return details.ConvertStatusToString()
    return f"{result.get_solution_result()} (info {getattr(details, 'info', '?')})"


def _parse_option(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text
