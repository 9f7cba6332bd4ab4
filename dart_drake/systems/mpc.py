"""Nonlinear MPC that tilts the tray to bring the object to a goal (the paper's problem (1)).

    min_U  sum_{k=1..N} e_k' Q_k e_k + sum_{k=0..N-1} (QR_u |u_k|^2 + QR_du |du_k|^2)
           + w_v sum_{k=1..N} |max(0, |v_k| - v_max)|^2 + w_p sum_{k=1..N} |max(0, |p_k| - p_lim)|^2
    s.t.   |u_k| <= u_max,  |du_k| <= du_max  (du_0 = u_0 - u_prev),
           X_k = the model rolled out from the measured X_0 under U (single shooting),

with e_k = X_k - (goal, 0) weighted diag(Qp I2, Qv I2, Q_tilt I2, Q_tilt_rate I2) (times
Q_N_scale at k = N). The paper's velocity bound and our edge bound (``position_limit``) are
stiff quadratic penalties: an object already faster than the servo can brake keeps the
problem feasible, and the cost stays differentiable.

Only the 2N commands are decision variables; the rollout and its exact sensitivities come
from `ShootingRollout`. Ipopt runs through `MathematicalProgram`; Drake's wrapper passes it no
Hessian, so Ipopt uses its limited-memory quasi-Newton, whose first steps assume a Hessian
of identity. Each solve therefore works in preconditioned coordinates W, U = U_0 + T W with
T = L^-T and L L' the Gauss-Newton Hessian at the start point U_0: the identity is then a
good Hessian and a warm solve converges in a few iterations. docs/mpc.md has the
measurements behind these choices and the commands that reproduce them.
"""

import dataclasses
import logging
import math
import time

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue
from pydrake.solvers import IpoptSolver, MathematicalProgram, SolverOptions
from pydrake.systems.framework import EventStatus, LeafSystem

from dart_drake.dynamics.base import INTEGRATORS, NUM_INPUTS, NUM_STATES, ObjectTrayModel
from dart_drake.systems.shooting import BACKENDS as ROLLOUT_BACKENDS
from dart_drake.systems.shooting import ShootingRollout

#: Layout of the ``status`` output port.
STATUS_FIELDS = ("status_code", "solve_time_ms", "consecutive_failures", "total_failures",
                 "num_solves", "limit_stops", "evaluations")
STATUS_OK = 0
#: `MpcSolution.solver_status` of a solve whose start already meets Ipopt's ``tol`` with no
#: input row selected: Ipopt is not called (it would return the start at iteration 0).
STATUS_TEXT_CONVERGED_AT_START = "converged at the start (Ipopt not called)"
STATUS_FALLBACK = 1
STATUS_SAFE = 2


class _IterationLimitFilter(logging.Filter):
    """Drops Drake's warning for an Ipopt run that stopped at its iteration limit: the MPC
    stops there on purpose (cold-start rounds, a real-time budget) and counts it in its
    ``status`` (limit_stops)."""

    def filter(self, record):
        return "exceeding the maximum iteration limit" not in record.getMessage()


logging.getLogger("drake").addFilter(_IterationLimitFilter())


def status_index(field: str) -> int:
    """The column of ``field`` in the ``status`` port (and in a logged ``mpc_status``)."""
    return STATUS_FIELDS.index(field)


@dataclasses.dataclass
class TrayTiltMpcConfig:
    """Configuration of :class:`TrayTiltMpc` (loadable with ``yaml_load_typed``).

    The defaults: dt 0.05 s, N 16 (a 0.8 s horizon), RK4, re-solved every step (20 Hz).
    :meth:`paper` returns the paper's Table I values (Ts 2 ms, N 20: a 40 ms horizon).

    Attributes:
        time_step: MPC discretisation step dt, s.
        horizon: Number of steps N (the horizon is N dt).
        period: Re-solve period, s; ``None`` means ``time_step``.
        integrator: "rk4" or "semi_implicit_euler" (the model's step, see `integrate`).
        Qp: Weight on the position error, 1/m^2.
        Qv: Weight on the velocity (goal velocity is zero), s^2/m^2.
        Q_tilt: Weight on the realised roll and pitch, 1/rad^2 (0 = unpenalised).
        Q_tilt_rate: Weight on the realised tilt rates, s^2/rad^2.
        Q_N_scale: Terminal weight Q_N = Q_N_scale Q.
        QR_u: Weight on the command u_k, 1/rad^2. The paper's 0.2 makes a break-away pulse
            too dear for an object stiction holds 2-3 mm from its goal; 0.05 halves the
            median error left on rough objects (docs/mpc.md).
        QR_du: Weight on du_k = u_k - u_{k-1} (du_0 = u_0 - u_prev), 1/rad^2.
        u_max: Bound on |roll_cmd| and |pitch_cmd|, rad.
        du_max: Bound on each component of du_k, rad per MPC step.
        v_max: Soft bound on |vx| and |vy| at knots 1..N, m/s.
        v_max_weight: Weight of the squared excess over ``v_max``, s^2/m^2; 0 disables it.
        position_limit: [lx, ly]: soft bound |x| <= lx, |y| <= ly on the planned object
            position at knots 1..N, m; empty = none. A goal outside it widens it to |goal|
            for that solve. `MakeClosedLoop` fills an empty one with the area the object
            can occupy on the tray less ``edge_margin`` (it keeps plans from overshooting
            towards an edge).
        edge_margin: What `MakeClosedLoop` keeps between ``position_limit`` and the edge of
            the reachable area, m (>= 0).
        position_limit_weight: Weight of the squared excess over ``position_limit``, 1/m^2;
            0 disables the bound.
        max_consecutive_failures: After this many failed updates in a row, command a level
            tray (u = 0, status 2) until a solve succeeds again.
        preconditioning: Solve in Gauss-Newton-preconditioned coordinates (module
            docstring); False solves in U directly (for comparison).
        constraint_screening: Ipopt gets only the input rows (|u| <= u_max, |du| <= du_max)
            whose magnitude reaches this fraction of their bound at the start point or at
            its Gauss-Newton prediction; if the result breaks a row left out, the solve is
            repeated once with every row (in W the rows are dense, and Ipopt's time per
            iteration grows with them). 0 keeps every row (0..1).
        cold_start_rounds: A solve without a warm start (the first update, or after a run of
            failures) is solved from u_prev held and from the break-away guesses (below),
            keeping the cheapest plan; each may restart Ipopt up to this many times,
            re-preconditioned at the last iterate.
        breakaway: With stiction in the model, an object held under a small tilt gives the
            optimiser no gradient: a plan that stopped short of the goal stays there. When
            an axis holds the object (slower than ``breakaway_max_speed`` along it, farther
            than ``breakaway_min_error`` from the goal along it; a cylinder rolling across
            while its axis sticks counts), the update also solves from the warm plan plus a
            break-away pulse (``breakaway_tilt`` towards the goal along the stuck axes for
            ``breakaway_steps`` knots; at most ``breakaway_max_iter`` Ipopt iterations per
            round) and keeps the cheaper plan. No pulse is tried again before the object
            has moved by more than ``breakaway_min_error`` / 2, ends a fraction
            ``breakaway_min_progress`` of its distance closer to the goal than where the
            last pulse was tried, and ``breakaway_cooldown`` s have passed, unless the goal
            has moved by ``breakaway_min_error`` / 2 or the next pulse would not be the same
            one (``breakaway_retry_change``).
        breakaway_tilt: rad (<= u_max).
        breakaway_steps: knots (1..horizon). With the servo's rate limit (1 rad/s, the
            tilt shaper's) the guess's modelled tilt reaches 0.23 rad by the fifth knot,
            past the friction angle of mu 0.2; by the third only 0.16 (docs/mpc.md).
        breakaway_min_error: m.
        breakaway_max_speed: m/s.
        breakaway_max_iter: Ipopt ``max_iter`` of each round of the break-away solve.
        breakaway_rounds: Ipopt runs of the break-away solve, each re-preconditioned.
        breakaway_updates: Updates over which one break-away solve may run: one that stops
            at ``breakaway_max_iter`` without beating the warm plan continues from its
            iterate at the next update while the object stays held, up to this many
            updates (the object does not move while the MPC thinks; the iteration budget
            of each update stays small). 8 since a 1 kg cube at mu 0.1 held 2.7 mm off
            needed a fifth update for its pulse to win (4 left it there: docs/mpc.md).
        breakaway_cooldown: s.
        breakaway_min_progress: A pulse sequence towards one goal goes on while each pulse
            ends this fraction of the distance closer (0..1): pulses that stop gaining end
            (chatter), and a pulse that gained less than planned may be followed up.
        breakaway_retry_change: Once ``breakaway_cooldown`` s have passed, a pulse is tried
            again, whatever the gate above says, if it would not be the same pulse: an
            entry of the ``parameters`` input has changed by more than this fraction since
            the last pulse was tried (an adaptive model that a failed pulse taught a higher
            friction plans a bigger one; PMPC's parameters are fixed), or the last pulse
            was judged over the horizon and the object is now within
            ``breakaway_hold_radius`` (it would be judged over the longer future). 0 turns
            both off. (Measured on development goals: LMPC left a mu 0.2 cube 10.3 mm short
            on a level tray, planned mu 0.166, and a mu 0.2 cylinder 9.3 mm short after a
            pulse lost at 10.2 mm: docs/mpc.md.)
        breakaway_hold_horizons: The break-away solve and its comparison count the final
            knot's position error as if it were held for this many more horizons (N Qp
            each): an object a plan leaves at rest stays there, and over one horizon a
            pulse's effort outweighs a small error (a mu 0.25 cube held 2 mm off otherwise
            stays there: `test_breakaway_is_judged_over_a_longer_future`). A pulse that
            wins plays out under this objective for one horizon (N knots); 0 judges pulses
            over the horizon alone.
        breakaway_rest_speed: m/s: a pulse that lost while the object was still moving
            faster than this (slower than ``breakaway_max_speed``: at a turning point) is
            tried once more, whatever the gate says, once the cooldown has passed and the
            object is slower than this: it was not the pulse an object at rest gets. 0 turns
            it off. (Measured: a 1 kg cylinder at mu 0.2 whose pulse lost at 1.4 mm/s as
            its roll reversed came to rest 0.17 mm away, held 11.2 mm short: docs/mpc.md.)
            The default 1 mm/s, with the servo limits and five-knot pulses: docs/mpc.md.
        breakaway_retry_lost: A pulse that lost was solved, not played: once the object has
            moved (by more than ``breakaway_min_error`` / 2) and the cooldown has passed,
            the next pulse is tried whether or not the object is closer; the
            ``breakaway_min_progress`` rule then applies only to pulses that won (the
            default since the development sweeps of docs/mpc.md and docs/rmpc.md); off, it
            applies to both. (Measured: a 1 kg cylinder at mu 0.1 whose pulse
            lost at a turning point, at 0.9 mm/s, drifted 0.9 mm and stayed 2.37 mm off for
            the rest of 20 s: docs/mpc.md, "A pulse that lost".)
        breakaway_retry_overshoot: A pulse that won and carried the object past the goal
            (seen from where it was tried) opens the gate once more per goal, whether or
            not the object is closer: the pulse back is not the same pulse (the default, as
            ``breakaway_retry_lost``); off, ``breakaway_min_progress`` keeps it shut.
            (Measured: a pulse from 2.0 mm short slid a 2 kg cylinder at mu 0.1 to 4.1 mm
            past the goal, where it stayed: docs/mpc.md, "A pulse that lost".)
        breakaway_record_first_try: A break-away solve continued over several updates
            (``breakaway_updates``) is one pulse: the gate's record of it (how fast the
            object moved, the parameters, whether it was an end game) stays that of its
            first update, so a pulse that lost while the object moved is tried again once
            it rests (``breakaway_rest_speed``; the default). Off, each continued update
            overwrites the record, and an object that came to rest during the
            continuation is not retried. (Measured: a 1 kg cube at mu 0.2 whose pulse lost
            at 4.8 mm/s, continued to rest, was held 6.64 mm off for 20 s: docs/mpc.md.)
        breakaway_require_motion: A break-away solve that ends cheaper than the warm plan
            is a pulse only if its plan moves the object (in the model) by more than
            ``breakaway_min_error`` / 2; a cheaper plan that leaves it where it is (outcome
            "held") is kept as the update's plan and does not shut the gate, so a pulse is
            tried again at the next update. Off (the default), every cheaper break-away
            plan counts as a pulse tried. (Measured: a mu 0.25 cube held 6.6 mm short while
            the tray came back from +0.18 rad: docs/mpc.md, "A pulse that is not one".)
        breakaway_size_by_friction: The pulse lasts the fewest knots (at least
            ``breakaway_steps``) whose modelled tilt passes the model's friction angle by
            ``breakaway_friction_margin``, from the tray's tilt now: five knots pass atan(0.2)
            from level, six atan(0.25) (docs/mpc.md, "A pulse that is not one"). Off (the
            default), every pulse is ``breakaway_steps`` knots.
        breakaway_friction_margin: rad, with ``breakaway_size_by_friction``.
        breakaway_hold_radius: m: the longer future applies to pulses tried within this
            distance of the goal: the end game. Farther out, a pulse is judged over the
            horizon (a start from rest played out under the heavier final weight overshot
            with a model twice as rough as the object, and lost it off the tray).
        ipopt_max_iter: Ipopt ``max_iter`` of one solve (of each round of a cold start):
            the update's budget. A solve that stops there still gives the plan (the better
            of its iterate and its start) and the next update continues from it; the
            status counts these stops (``limit_stops``). An iteration cap, unlike a time
            cap, keeps an episode a function of its scenario.
        ipopt_tol: Ipopt ``tol``.
        ipopt_acceptable_tol: Ipopt ``acceptable_tol``.
        ipopt_acceptable_iter: Ipopt ``acceptable_iter`` (0 turns the acceptable level off).
        ipopt_acceptable_obj_change_tol: Ipopt ``acceptable_obj_change_tol``: at the
            acceptable level, also stop once the objective changes by less than this
            (relative) for ``ipopt_acceptable_iter`` iterations.
        ipopt_limited_memory_max_history: Ipopt ``limited_memory_max_history`` (pairs the
            quasi-Newton Hessian remembers; 20 of at most 2N = 32 directions).
        ipopt_max_cpu_time: Ipopt ``max_cpu_time``, s: a hang guard (``ipopt_max_iter`` caps
            a solve, so that an episode is a function of its scenario, not of the machine's
            load). A controller on hardware would set it to its period.
        ipopt_max_cpu_time_cold: ``max_cpu_time`` of each round of a cold start.
        ipopt_mu_strategy: Ipopt ``mu_strategy`` ("monotone" or "adaptive").
        ipopt_mu_init: Ipopt ``mu_init``.
        ipopt_bound_push: Ipopt ``bound_push`` (and ``bound_frac``).
        ipopt_spral_scaling: Ipopt ``spral_scaling`` (the wheel's only linear solver is SPRAL).
        ipopt_spral_nemin: Ipopt ``spral_nemin``.
        ipopt_constr_mult_init_max: Ipopt ``constr_mult_init_max``.
        ipopt_extra_options: Further Ipopt options; values that parse as int or float are
            passed as numbers, the rest as strings.
        rollout_backend: How the rollout, the stage Jacobians and the sensitivities are
            evaluated: "numba" (the generated statements compiled, cached on disk; several
            times cheaper, `bench mpc`'s ``*_model_ms_per_evaluation``) or "numpy" (the
            same statements interpreted; the reference). They agree to rounding (numpy's
            tanh is not libm's), so closed loops differ as they do between BLAS kernels.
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
    QR_u: float = 0.05
    QR_du: float = 0.2
    u_max: float = 0.6
    du_max: float = 0.12
    v_max: float = 0.2
    v_max_weight: float = 1e3
    position_limit: list[float] = dataclasses.field(default_factory=list)
    edge_margin: float = 0.02
    position_limit_weight: float = 1e4
    max_consecutive_failures: int = 5
    preconditioning: bool = True
    constraint_screening: float = 0.5
    cold_start_rounds: int = 4
    breakaway: bool = True
    breakaway_tilt: float = 0.3
    breakaway_steps: int = 5
    breakaway_min_error: float = 1e-3
    breakaway_max_speed: float = 5e-3
    breakaway_max_iter: int = 6
    breakaway_rounds: int = 1
    breakaway_updates: int = 8
    breakaway_cooldown: float = 0.25
    breakaway_min_progress: float = 0.1
    breakaway_retry_change: float = 0.05
    breakaway_hold_horizons: float = 2.0
    breakaway_hold_radius: float = 0.01
    breakaway_rest_speed: float = 1e-3
    breakaway_retry_lost: bool = True
    breakaway_retry_overshoot: bool = True
    breakaway_record_first_try: bool = True
    breakaway_require_motion: bool = False
    breakaway_size_by_friction: bool = False
    breakaway_friction_margin: float = 0.02
    ipopt_max_iter: int = 6
    ipopt_tol: float = 1e-4
    ipopt_acceptable_tol: float = 1e-2
    ipopt_acceptable_iter: int = 1
    ipopt_acceptable_obj_change_tol: float = 1e-5
    ipopt_limited_memory_max_history: int = 20
    ipopt_max_cpu_time: float = 10.0
    ipopt_max_cpu_time_cold: float = 20.0
    ipopt_mu_strategy: str = "adaptive"
    ipopt_mu_init: float = 1e-2
    ipopt_bound_push: float = 1e-4
    ipopt_spral_scaling: str = "none"
    ipopt_spral_nemin: int = 4
    ipopt_constr_mult_init_max: float = 0.0
    ipopt_extra_options: dict[str, str] = dataclasses.field(default_factory=dict)
    rollout_backend: str = "numba"

    @staticmethod
    def paper() -> "TrayTiltMpcConfig":
        """The paper's Table I: Ts 2 ms, N 20 (a 40 ms horizon), Qp 250, Qv 2, QR 0.2 I4."""
        return TrayTiltMpcConfig(time_step=0.002, horizon=20, Qp=250.0, Qv=2.0, QR_u=0.2,
                                 QR_du=0.2, u_max=0.6, du_max=0.06, v_max=0.2,
                                 position_limit_weight=0.0)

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
        if self.rollout_backend not in ROLLOUT_BACKENDS:
            raise ValueError("TrayTiltMpcConfig.rollout_backend must be one of "
                             f"{ROLLOUT_BACKENDS}, got {self.rollout_backend!r}")
        for name in ("horizon", "max_consecutive_failures", "cold_start_rounds",
                     "ipopt_max_iter", "ipopt_limited_memory_max_history", "breakaway_steps",
                     "breakaway_max_iter", "breakaway_rounds", "breakaway_updates"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"TrayTiltMpcConfig.{name} must be an int >= 1, got {value!r}")
        if (isinstance(self.ipopt_acceptable_iter, bool)
                or not isinstance(self.ipopt_acceptable_iter, int)
                or self.ipopt_acceptable_iter < 0):
            raise ValueError("TrayTiltMpcConfig.ipopt_acceptable_iter must be an int >= 0, got "
                             f"{self.ipopt_acceptable_iter!r}")
        positive = ("time_step", "u_max", "du_max", "v_max", "ipopt_tol", "ipopt_acceptable_tol",
                    "ipopt_max_cpu_time", "ipopt_max_cpu_time_cold", "ipopt_mu_init",
                    "ipopt_bound_push", "ipopt_acceptable_obj_change_tol")
        nonnegative = ("Qp", "Qv", "Q_tilt", "Q_tilt_rate", "Q_N_scale", "QR_u", "QR_du",
                       "v_max_weight", "edge_margin", "position_limit_weight", "breakaway_tilt",
                       "breakaway_min_error", "breakaway_max_speed", "breakaway_cooldown",
                       "breakaway_hold_horizons", "breakaway_hold_radius", "breakaway_min_progress",
                       "breakaway_retry_change", "breakaway_rest_speed",
                       "breakaway_friction_margin", "constraint_screening")
        for name in positive + nonnegative:
            value = getattr(self, name)
            if (isinstance(value, bool) or not isinstance(value, (int, float))
                    or not math.isfinite(value)):
                raise ValueError(f"TrayTiltMpcConfig.{name} must be a finite number, got {value!r}")
            if (name in positive and value <= 0) or value < 0:
                raise ValueError(f"TrayTiltMpcConfig.{name} must be "
                                 f"{'> 0' if name in positive else '>= 0'}, got {value!r}")
        if not 0.0 <= self.breakaway_min_progress <= 1.0:
            raise ValueError("TrayTiltMpcConfig.breakaway_min_progress must be in [0, 1], got "
                             f"{self.breakaway_min_progress!r}")
        if not 0.0 <= self.constraint_screening <= 1.0:
            raise ValueError("TrayTiltMpcConfig.constraint_screening must be in [0, 1], got "
                             f"{self.constraint_screening!r}")
        if self.breakaway_tilt > self.u_max:
            raise ValueError(f"TrayTiltMpcConfig.breakaway_tilt must be <= u_max {self.u_max}, "
                             f"got {self.breakaway_tilt!r}")
        if self.breakaway_steps > self.horizon:
            raise ValueError(f"TrayTiltMpcConfig.breakaway_steps must be <= horizon "
                             f"{self.horizon}, got {self.breakaway_steps!r}")
        if self.period is not None and not (math.isfinite(self.period) and self.period > 0):
            raise ValueError(f"TrayTiltMpcConfig.period must be > 0 or None, got {self.period!r}")
        limit = list(self.position_limit)
        if limit and (len(limit) != 2 or not all(
                isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in limit)):
            raise ValueError("TrayTiltMpcConfig.position_limit must be empty or two finite "
                             f"numbers > 0 (m), got {limit!r}")

    def position_bounded(self) -> bool:
        """Whether the cost has the soft position bound."""
        return bool(self.position_limit) and self.position_limit_weight > 0


@dataclasses.dataclass
class MpcSolution:
    """Result of :meth:`TrayTiltMpc.solve`.

    Attributes:
        success: Whether U is a plan to execute: Ipopt reported a (possibly
            acceptable-level) solution or stopped at its iteration or time limit
            (``stopped_by_limit``); U is then the better of Ipopt's result (clipped to the
            bounds) and the start point.
        solver_status: Ipopt's status as text.
        X: Planned states, shape (N+1, 8); X[0] is the measured state.
        U: Planned commands, shape (N, 2); U[0] is the command to apply now.
        decision_variables: U flattened (what a warm start takes).
        cost: The objective at U (nan when not successful).
        solve_time_ms: Wall time of the solve (all rounds, preconditioning included).
        stopped_by_limit: Whether Ipopt stopped at its iteration or time limit (its last
            iterate is then usually a good warm start although it is not a solution).
        evaluations: Objective evaluations (each a rollout with sensitivities).
        model_ms: Wall time inside those evaluations (the rest is Ipopt and Drake).
        rounds: Ipopt runs of the solve (> 1 only for a restarted cold start).
        breakaway: "" (not tried), "won" (the break-away plan was cheaper and is U),
            "held" (with ``breakaway_require_motion``: it was cheaper, and is U, but leaves
            the object within ``breakaway_min_error`` / 2 of where it is in the model: no
            pulse) or "lost".
        breakaway_iterate: When the break-away solve lost at its iteration limit, its last
            iterate (flat U, clipped to the bounds: where it would continue), else None.
    """

    success: bool
    solver_status: str
    X: np.ndarray
    U: np.ndarray
    decision_variables: np.ndarray
    cost: float
    solve_time_ms: float
    stopped_by_limit: bool = False
    evaluations: int = 0
    model_ms: float = 0.0
    rounds: int = 0
    breakaway: str = ""
    breakaway_iterate: np.ndarray | None = None


class TrayTiltMpc(LeafSystem):
    """Receding-horizon tray-tilt controller (the paper's high-level MPC).

    Inputs (named ports):
        object_state (8): X = [x, y, vx, vy, roll, pitch, roll_rate, pitch_rate] (m, m/s,
            rad, rad/s), p_TO/v_TO in the tray frame and the realised tilt.
        goal (2): goal p_TO xy, m (the goal velocity is zero).
        parameters (num_parameters of the model): model parameters; optional: if left
            unconnected the model's nominal parameters are used. Values are clipped to the
            model's bounds; a non-finite entry makes the update fail.
        object_heading (1), only for a model with a ``heading`` parameter (a cylinder's
            axis, `PhysicsModelConfig.cylinder_heading`): rad; optional: when connected
            and finite it replaces the ``parameters`` input's heading entry.

    State (discrete, updated every ``config.period`` s from t = 0):
        tilt command (2), planned trajectory ((N+1)*8), status (7), [flag, U] of the last
        successful solve (replayed, shifted, on failures), [flag, U] of the last usable
        iterate (the next warm start) and [flag, x, y, t, goal x, goal y, updates, t won, U]
        of where, when and towards which goal a break-away pulse was last tried, when one
        last won, and of its solve while it continues (``TrayTiltMpcConfig.breakaway``,
        ``breakaway_updates``, ``breakaway_hold_horizons``).

    Failure handling: a solve that stops at Ipopt's iteration or time cap still gives a plan
    (`MpcSolution.success`). A solver failure or a non-finite input (the
    solver is then not called) gives status 1 and the command of the last successful plan
    advanced by the time since it was computed (its last command once exhausted; a level
    tray if there is no plan yet), with the planned_trajectory output shifted alike. From
    the ``max_consecutive_failures``-th failure in a row on: status 2, u = 0, the plan
    output left as it was, and the next solve starts cold. The first success resets the
    consecutive count.

    Outputs (named ports, all held state):
        tilt_command (2): u = (roll_cmd, pitch_cmd), rad.
        planned_trajectory ((N+1)*8): planned states, row-major by knot.
        status (7): `STATUS_FIELDS`: status_code (0 ok, 1 fallback to the shifted previous
            plan, 2 safe level tray u = 0), solve_time_ms, consecutive_failures,
            total_failures, num_solves (updates, including those whose input was rejected
            as non-finite), limit_stops (solves so far that stopped at Ipopt's iteration or
            time limit), evaluations (objective evaluations of the last solve).

    Args:
        model: The object-tray model the plans are rolled out with.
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
        if c.integrator == "semi_implicit_euler":
            # Semi-implicit Euler of the servo theta'' = -wn^2 theta - 2 zeta wn theta' is
            # stable only while (wn dt)^2 + 4 zeta wn dt < 4.
            wn, zeta = model.servo_natural_frequency, model.servo_damping_ratio
            if (wn * c.time_step) ** 2 + 4.0 * zeta * wn * c.time_step >= 4.0:
                raise ValueError(
                    f"TrayTiltMpcConfig.time_step {c.time_step} is too long for "
                    f"semi_implicit_euler with the servo wn={wn}, zeta={zeta} (unstable); "
                    "use rk4 or a shorter step")
        self._rollout = ShootingRollout(model, self._N, c.time_step, c.integrator,
                                        backend=c.rollout_backend)
        self._build_program()
        self._solver = IpoptSolver()
        self._solver_options = self._make_solver_options(c.ipopt_max_cpu_time)
        self._cold_solver_options = self._make_solver_options(c.ipopt_max_cpu_time_cold)
        self._breakaway_solver_options = self._make_solver_options(c.ipopt_max_cpu_time)
        self._breakaway_solver_options.SetOption(IpoptSolver.id(), "max_iter",
                                                 c.breakaway_max_iter)

        n_params = model.num_parameters()
        self._object_state_port = self.DeclareVectorInputPort("object_state", NUM_STATES)
        self._goal_port = self.DeclareVectorInputPort("goal", 2)
        self._parameters_port = self.DeclareVectorInputPort("parameters", n_params)
        names = model.parameter_names()
        self._heading_index = names.index("heading") if "heading" in names else None
        self._heading_port = (self.DeclareVectorInputPort("object_heading", 1)
                              if self._heading_index is not None else None)

        n_u = NUM_INPUTS * self._N
        self._u_index = self.DeclareDiscreteState(NUM_INPUTS)
        self._plan_index = self.DeclareDiscreteState((self._N + 1) * NUM_STATES)
        self._status_index = self.DeclareDiscreteState(len(STATUS_FIELDS))
        self._solution_index = self.DeclareDiscreteState(1 + n_u)
        self._warm_index = self.DeclareDiscreteState(1 + n_u)
        # [won (1) or lost (0), overshoot retries]: the outcome of the last pulse tried
        # (breakaway_retry_lost) and how many were tried past the goal since the goal was
        # set (breakaway_retry_overshoot).
        self._breakaway_outcome_index = self.DeclareDiscreteState(2)
        # [judged as an end game (0/1), the parameters input, the object's speed] of the
        # last pulse tried: a pulse is tried again once either of the first two differs
        # (breakaway_retry_change), or the object has come to rest (breakaway_rest_speed).
        self._breakaway_parameters_index = self.DeclareDiscreteState(2 + n_params)
        # [flag, x, y, t, goal x, goal y, updates, t won, U]: where, when and towards which
        # goal a break-away pulse was last tried; the updates its solve has run, when a
        # pulse last won (-1: none) and, while its solve continues, its iterate.
        self._breakaway_index = self.DeclareDiscreteState(
            np.r_[np.zeros(7), -1.0, np.zeros(n_u)])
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
        return NUM_INPUTS * self._N

    def prog(self) -> MathematicalProgram:
        """The program over W (for inspection; its data change on every solve)."""
        return self._prog

    # ---- the objective ------------------------------------------------------------------
    def _build_program(self):
        c, N = self._config, self._N
        n_u = NUM_INPUTS * N
        weights = np.array([c.Qp, c.Qp, c.Qv, c.Qv, c.Q_tilt, c.Q_tilt, c.Q_tilt_rate,
                            c.Q_tilt_rate])
        self._weights = np.tile(weights, (N, 1))
        self._weights[-1] *= c.Q_N_scale
        # du = D U - [u_prev, 0, ...].
        self._D = np.eye(n_u) - np.eye(n_u, k=-NUM_INPUTS)
        self._input_hessian = 2.0 * (c.QR_u * np.eye(n_u) + c.QR_du * self._D.T @ self._D)
        self._input_limits = np.concatenate([np.full(n_u, c.du_max), np.full(n_u, c.u_max)])
        prog = MathematicalProgram()
        self._W = prog.NewContinuousVariables(n_u, "W")
        prog.AddCost(self._cost, self._W)
        # [du; U] within their bounds, in W (coefficients rewritten on every solve).
        self._input_rows = prog.AddLinearConstraint(
            np.vstack([self._D, np.eye(n_u)]), -np.ones(2 * n_u), np.ones(2 * n_u), self._W)
        self._prog = prog
        self._data = None
        self._U0, self._T = np.zeros(n_u), np.eye(n_u)
        self._cache_U, self._cache = None, None
        self._evaluations, self._model_seconds = 0, 0.0

    def _hold_terminal(self, horizons: float):
        """Counts the final knot's position error as if held for ``horizons`` more
        horizons (0: the configured Q_N), clearing the evaluation cache if that changes it."""
        c = self._config
        weight = c.Qp * (c.Q_N_scale + horizons * self._N)
        if self._weights[-1, 0] != weight:
            self._weights[-1, 0:2] = weight
            self._cache_U, self._cache = None, None

    def _set_data(self, X0, goal, params, u_prev):
        c, N = self._config, self._N
        reference = np.zeros((N, NUM_STATES))
        reference[:, 0:2] = goal
        limit = (np.maximum(np.asarray(c.position_limit, float), np.abs(goal))
                 if c.position_bounded() else None)
        self._data = (np.asarray(X0, float), reference, np.asarray(params, float),
                      np.asarray(u_prev, float), limit)
        self._cache_U, self._cache = None, None

    def objective(self, U, gradient: bool = False):
        """The objective J(U) (module docstring) at commands U (N x 2 or flat) for the data
        of the last solve; with ``gradient`` also dJ/dU (flat)."""
        U = np.asarray(U, dtype=float).reshape(-1)
        value, grad, _ = self._evaluate(U, gradient, hessian=False)
        return (value, grad) if gradient else value

    def _evaluate(self, U, gradient: bool, hessian: bool):
        """(J, dJ/dU or None, Gauss-Newton Hessian or None) at U; the last point is cached."""
        if (self._cache_U is not None and np.array_equal(U, self._cache_U)
                and (not gradient or self._cache[1] is not None)
                and (not hessian or self._cache[2] is not None)):
            return self._cache
        start = time.perf_counter()
        c, N = self._config, self._N
        X0, reference, params, u_prev, limit = self._data
        X = self._rollout.rollout(X0, U.reshape(N, NUM_INPUTS), params)
        err = X[1:] - reference
        weighted = self._weights * err
        du = self._D @ U
        du[:NUM_INPUTS] -= u_prev
        value = float(np.sum(err * weighted) + c.QR_u * (U @ U) + c.QR_du * (du @ du))
        v = X[1:, 2:4]
        v_excess = np.maximum(np.abs(v) - c.v_max, 0.0) if c.v_max_weight > 0 else None
        if v_excess is not None:
            value += c.v_max_weight * float(np.sum(v_excess * v_excess))
        p = X[1:, 0:2]
        p_excess = np.maximum(np.abs(p) - limit, 0.0) if limit is not None else None
        if p_excess is not None:
            value += c.position_limit_weight * float(np.sum(p_excess * p_excess))
        grad = H = None
        if gradient or hessian:
            S = self._rollout.sensitivities()[1:]  # (N, 8, 2N)
            n_u = S.shape[2]
            flat = S.reshape(-1, n_u)  # rows: knot-major, state-minor
            grad = 2.0 * (weighted.reshape(-1) @ flat)
            grad += 2.0 * c.QR_u * U + 2.0 * c.QR_du * (self._D.T @ du)
            if v_excess is not None:
                grad += 2.0 * c.v_max_weight * (
                    (v_excess * np.sign(v)).reshape(-1) @ S[:, 2:4].reshape(-1, n_u))
            if p_excess is not None:
                grad += 2.0 * c.position_limit_weight * (
                    (p_excess * np.sign(p)).reshape(-1) @ S[:, 0:2].reshape(-1, n_u))
            if hessian:
                Sw = flat * np.sqrt(self._weights).reshape(-1, 1)
                H = 2.0 * (Sw.T @ Sw) + self._input_hessian
                for excess, rows, weight in ((v_excess, slice(2, 4), c.v_max_weight),
                                             (p_excess, slice(0, 2), c.position_limit_weight)):
                    if excess is not None and np.any(excess > 0):
                        Sa = (S[:, rows] * (excess > 0)[:, :, None]).reshape(-1, n_u)
                        H += 2.0 * weight * (Sa.T @ Sa)
        self._evaluations += 1
        self._model_seconds += time.perf_counter() - start
        self._cache_U, self._cache = U.copy(), (value, grad, H)
        self._cache_X = X
        return self._cache

    def _cost(self, W):
        """The cost binding: J(U_0 + T W), with its gradient for AutoDiff input."""
        if W.dtype != object:
            return self._evaluate(self._U0 + self._T @ W, False, False)[0]
        w = ExtractValue(W).reshape(-1)
        value, grad, _ = self._evaluate(self._U0 + self._T @ w, True, False)
        return AutoDiffXd(value, (grad @ self._T) @ ExtractGradient(W))

    def _precondition(self, U0):
        """Sets U = U0 + T W with T' H T = I for the Gauss-Newton Hessian H at U0 (the
        input rows must then be set again, `_set_input_rows`).

        Returns the Gauss-Newton prediction U0 - H^-1 g (U0 without preconditioning)."""
        c, N = self._config, self._N
        n_u = NUM_INPUTS * N
        self._U0 = U0
        predicted = U0
        if c.preconditioning:
            _, g, H = self._evaluate(U0, True, True)
            H = H + (1e-9 * np.trace(H) / n_u) * np.eye(n_u)
            L = np.linalg.cholesky(H)
            self._T = np.linalg.inv(L).T
            self._gradient_W = g @ self._T  # (as `_cost` gives it to Ipopt)
            predicted = U0 - self._T @ self._gradient_W
        else:
            self._T = np.eye(n_u)
            self._gradient_W = None
        return predicted

    def _set_input_rows(self, rows):
        """The program's input rows, in W at the current preconditioning: those in
        ``rows`` (bool, 4N: du then U)."""
        limits = self._input_limits
        offset = self._input_values(self._U0)
        self._input_rows.evaluator().UpdateCoefficients(
            np.vstack([self._D @ self._T, self._T])[rows],
            (-limits - offset)[rows], (limits - offset)[rows])

    def _input_values(self, U) -> np.ndarray:
        """[du; U] of commands U (flat): the values ``_input_limits`` bounds by magnitude."""
        du = self._D @ U
        du[:NUM_INPUTS] -= self._data[3]
        return np.concatenate([du, U])

    def _screen(self, *points) -> np.ndarray:
        """The input rows (bool, 4N) whose magnitude reaches ``constraint_screening`` times
        their bound at any of ``points`` (all rows when it is 0)."""
        fraction = self._config.constraint_screening
        rows = np.zeros(self._input_limits.size, bool)
        for U in points:
            rows |= np.abs(self._input_values(U)) >= fraction * self._input_limits
        return rows

    def feasible_commands(self, U, u_prev) -> np.ndarray:
        """``U`` (N x 2 or flat) moved inside the command bounds: each command clipped to
        within du_max of the one before (u_prev before the first) and to +-u_max."""
        c = self._config
        U = np.array(U, dtype=float).reshape(self._N, NUM_INPUTS)
        previous = np.clip(np.asarray(u_prev, float), -c.u_max, c.u_max)
        for k in range(self._N):
            U[k] = np.clip(U[k], np.maximum(previous - c.du_max, -c.u_max),
                           np.minimum(previous + c.du_max, c.u_max))
            previous = U[k]
        return U.reshape(-1)

    # ---- solving ------------------------------------------------------------------------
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
            "acceptable_obj_change_tol": c.ipopt_acceptable_obj_change_tol,
            "limited_memory_max_history": c.ipopt_limited_memory_max_history,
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

    def shifted_guess(self, decision_variables: np.ndarray, shift: int) -> np.ndarray:
        """The commands of a previous solve (flat U) moved ``shift`` knots earlier; the last
        knots repeat the final command."""
        U = np.asarray(decision_variables, dtype=float).reshape(self._N, NUM_INPUTS)
        return U[np.minimum(np.arange(self._N) + shift, self._N - 1)].reshape(-1)

    def solve(self, X0, goal, params=None, u_prev=None, initial_guess=None,
              options: SolverOptions | None = None, breakaway: bool = False,
              breakaway_start=None, end_game: bool = False) -> MpcSolution:
        """Solves the MPC problem once.

        Args:
            X0: Measured state (8).
            goal: Goal p_TO xy (2), m.
            params: Model parameters; ``None`` means nominal. Clipped to the model's bounds,
                then passed through ``model.parameters_for_step(params, dt, integrator)``
                (the friction smoothing the MPC step can integrate).
            u_prev: Command executed during the last step (for du_0); ``None`` means zero.
            initial_guess: Commands to start from (flat U, e.g. :meth:`shifted_guess` of a
                previous ``MpcSolution.decision_variables``), moved inside the bounds.
                ``None`` means a cold start: solved from u_prev held and from the
                break-away guesses, each with up to ``cold_start_rounds`` Ipopt runs (each
                re-preconditioned), keeping the cheapest plan.
            options: Ipopt options replacing the configured ones (benchmarks).
            breakaway: Where `stuck_axes` finds an axis holding the object off the goal,
                also solve from the warm plan plus a break-away pulse along those axes
                (``TrayTiltMpcConfig.breakaway``) and keep the cheaper plan.
            breakaway_start: Commands (flat U) the break-away solve starts from instead
                of the pulse guess: a previous update's ``breakaway_iterate``.
            end_game: Solve the whole update under the break-away objective (the final
                knot's position error counted over ``breakaway_hold_horizons`` more
                horizons), as while a won pulse plays out. ``cost`` is reported under the
                configured objective either way.

        Returns:
            The solution (``success`` False on solver failure; X and U then hold Ipopt's
            last iterate).
        """
        c, N = self._config, self._N
        X0 = np.asarray(X0, dtype=float).reshape(NUM_STATES)
        goal = np.asarray(goal, dtype=float).reshape(2)
        params = self.effective_parameters(params)
        u_prev = np.zeros(2) if u_prev is None else np.asarray(u_prev, dtype=float).reshape(2)
        n_u = NUM_INPUTS * N
        if not all(np.all(np.isfinite(v)) for v in (X0, goal, params, u_prev)):
            return MpcSolution(False, "non-finite input (solver not called)",
                               np.full((N + 1, NUM_STATES), math.nan),
                               np.full((N, NUM_INPUTS), math.nan), np.full(n_u, math.nan),
                               math.nan, 0.0)
        start = time.perf_counter()
        self._evaluations, self._model_seconds = 0, 0.0
        self._set_data(X0, goal, params, u_prev)
        self._hold_terminal(c.breakaway_hold_horizons if end_game else 0.0)
        U = None if initial_guess is None else np.asarray(initial_guess, float).reshape(-1)
        cold = U is None or not np.all(np.isfinite(U))
        if cold:
            # Holding u_prev and two break-away guesses: towards the goal, and along each
            # axis at full tilt (a rough axis needs its own friction angle). Each is solved:
            # an object held by stiction makes holding a stationary point, however far the
            # goal.
            e = np.asarray(goal) - X0[0:2]
            starts = [self.feasible_commands(g, u_prev) for g in (
                np.tile(u_prev, N), self.breakaway_guess(X0, goal),
                self.breakaway_guess(X0, X0[0:2] + np.sign(e)))]
        else:
            starts = [self.feasible_commands(U, u_prev)]
        if options is None:
            options = self._cold_solver_options if cold else self._solver_options
        best = None
        for start_U in starts:
            run = self._solve_from(start_U, u_prev, options,
                                   c.cold_start_rounds if cold else 1)
            if best is None or (run[1] and not best[1]) or (
                    run[1] == best[1] and run[5] < best[5]):
                best = run
        U, success, status_text, limited, rounds, cost = best
        outcome = ""
        axes = self.stuck_axes(X0, goal) if breakaway and not cold else np.zeros(2, bool)
        pending = None
        if axes.any():
            # Near the goal both plans are judged over a longer future: an object a plan
            # leaves at rest stays there, which a horizon of N knots undervalues against a
            # pulse's effort.
            if not end_game and np.hypot(*(goal - X0[0:2])) <= c.breakaway_hold_radius:
                self._hold_terminal(c.breakaway_hold_horizons)
                cost = self._evaluate(U, False, False)[0]
            if breakaway_start is not None:
                start_U = self.feasible_commands(breakaway_start, u_prev)
            else:
                start_U = self.feasible_commands(
                    self.breakaway_guess(X0, goal, self.shifted_guess(U, 0), axes), u_prev)
            U2, success2, text2, limited2, _ = self._run_ipopt(
                start_U, self._breakaway_solver_options, c.breakaway_rounds)
            outcome = "lost"
            if success2 or limited2:
                U2 = self.feasible_commands(U2, u_prev)
                if self._evaluate(U2, False, False)[0] < cost:
                    # A cheaper plan that leaves the object where it is (in the model) is a
                    # better solve, not a pulse: it does not close the gate.
                    moved = np.hypot(*(self._cache_X[-1, 0:2] - X0[0:2]))
                    pulse = (not c.breakaway_require_motion
                             or moved > 0.5 * c.breakaway_min_error)
                    U, success, status_text = U2, True, text2
                    outcome = "won" if pulse else "held"
                    limited = limited or limited2
                elif limited2:
                    pending = U2
        self._hold_terminal(0.0)
        # Ipopt meets linear constraints to its tolerance (~1e-8 here): clip to exact bounds.
        U = self.feasible_commands(U, u_prev)
        cost = self._evaluate(U, False, False)[0]
        X = self._cache_X
        cost = cost if success else math.nan
        return MpcSolution(
            success=success, solver_status=status_text, X=X, U=U.reshape(N, NUM_INPUTS).copy(),
            decision_variables=U.copy(), cost=cost,
            solve_time_ms=1e3 * (time.perf_counter() - start), stopped_by_limit=limited,
            evaluations=self._evaluations, model_ms=1e3 * self._model_seconds,
            rounds=rounds, breakaway=outcome, breakaway_iterate=pending)

    def _solve_from(self, U, u_prev, options, rounds: int):
        """`_run_ipopt` from the feasible commands U, never returning a plan worse than U.

        Returns (U, success, status text, stopped by a limit, rounds run, cost)."""
        start_cost = self._evaluate(U, True, True)[0]  # (the preconditioning's evaluation)
        start_U = U
        U, success, status_text, limited, rounds = self._run_ipopt(U, options, rounds)
        cost = math.inf
        if success or limited:
            U = self.feasible_commands(U, u_prev)
            cost = self._evaluate(U, False, False)[0]
            if cost > start_cost:
                U, cost = start_U, start_cost
            success = True  # (stopped at a limit: still no worse than where it started)
        return U, success, status_text, limited, rounds, cost

    def _run_ipopt(self, U, options, rounds: int):
        """Ipopt from the feasible commands U, restarted (re-preconditioned at the last
        iterate) up to ``rounds`` times while it stops at its iteration limit.

        The program holds only the input rows `_screen` selects at U and at its
        Gauss-Newton prediction (``constraint_screening``). A result that breaks a row left
        out is clipped feasible and, if a round is left, solved again with every row; a
        local optimum of the program with fewer rows that meets every row is one of the
        full program. Otherwise the clipped commands are returned (the next update starts
        from them, where the row is then selected). With no row selected and the gradient
        in W within Ipopt's ``tol`` at the start, Ipopt would return the start at its
        iteration 0: it is not called (`STATUS_TEXT_CONVERGED_AT_START`).

        Returns (U, success, status text, stopped by a limit, rounds run)."""
        n_u = NUM_INPUTS * self._N
        limits = self._input_limits
        tol = float(options.options.get("Ipopt", {}).get("tol", self._config.ipopt_tol))
        rows = None
        for run in range(1, rounds + 1):  # noqa: B007 (returned)
            predicted = self._precondition(U)
            if rows is None:
                rows = self._screen(U, predicted)
            if (not rows.any() and self._gradient_W is not None
                    and np.max(np.abs(self._gradient_W)) <= tol):
                # No input row and a gradient within tol at W = 0: Ipopt would stop at its
                # iteration 0 and return the start. Its set-up is most of such an update.
                return U, True, STATUS_TEXT_CONVERGED_AT_START, False, run
            self._set_input_rows(rows)
            result = self._solver.Solve(self._prog, np.zeros(n_u), options)
            iterate = self._U0 + self._T @ result.GetSolution(self._W)
            finite = bool(np.all(np.isfinite(iterate)))
            success = bool(result.is_success()) and finite
            status_text = _status_text(result)
            limited = finite and not success and "exceeded" in status_text.lower()
            if not finite:
                break
            U = iterate
            if np.any(~rows & (np.abs(self._input_values(U)) > limits + 1e-9)):
                rows = np.ones_like(rows)
                U = self.feasible_commands(U, self._data[3])
                if run < rounds:
                    continue
            if success or not limited:
                break
        return U, success, status_text, limited, run

    def stuck_axes(self, X0, goal) -> np.ndarray:
        """Which of x, y hold the object off the goal: the object is slower than
        ``breakaway_max_speed`` and farther than ``breakaway_min_error`` from the goal along
        the axis."""
        c = self._config
        X0 = np.asarray(X0, float)
        e = np.asarray(goal, float) - X0[0:2]
        if np.hypot(*X0[2:4]) >= c.breakaway_max_speed:
            return np.zeros(2, bool)
        return np.abs(e) > c.breakaway_min_error

    def breakaway_guess(self, X0, goal, base=None, axes=(True, True)) -> np.ndarray:
        """Commands (flat U): ``base`` (default: level) plus a tilt of ``breakaway_tilt``
        towards the goal along ``axes`` for the first ``breakaway_steps`` knots (+pitch
        pushes the object along +x, +roll along -y)."""
        c = self._config
        e = (np.asarray(goal, float) - np.asarray(X0, float)[0:2]) * np.asarray(axes, bool)
        norm = float(np.hypot(*e))
        U = (np.zeros((self._N, NUM_INPUTS)) if base is None
             else np.array(base, float).reshape(self._N, NUM_INPUTS))
        if norm > 0:
            steps = self._pulse_knots(X0, U, np.array([-e[1], e[0]]) / norm)
            U[:steps] += c.breakaway_tilt * np.array([-e[1], e[0]]) / norm
        return U.reshape(-1)

    def _pulse_knots(self, X0, base, direction) -> int:
        """The break-away pulse's knots: ``breakaway_steps``, or with
        ``breakaway_size_by_friction`` the fewest (at least ``breakaway_steps``, at most the
        horizon) whose pulse, held, takes the modelled tilt along ``direction`` past the
        friction angle atan(mu stiction_ratio) + ``breakaway_friction_margin`` of the last
        solve's parameters (the largest of the model's mu entries). The held pulse is
        rolled out as given, before `feasible_commands` clips it to ``du_max``."""
        c = self._config
        if not c.breakaway_size_by_friction or self._data is None:
            return c.breakaway_steps
        params = self._data[2]
        names = self._model.parameter_names()
        mus = [float(params[names.index(n)]) for n in ("mu", "mu_x", "mu_y") if n in names]
        if not mus:
            return c.breakaway_steps
        ratio = float(params[names.index("stiction_ratio")]) if "stiction_ratio" in names \
            else 1.0
        target = math.atan(max(mus) * ratio) + c.breakaway_friction_margin
        X = np.asarray(X0, float).copy()
        held = np.asarray(base, float) + c.breakaway_tilt * direction
        for k, u in enumerate(held, start=1):
            X = np.asarray(self._model.discrete_step(X, u, params, c.time_step,
                                                     c.integrator), float)
            if float(X[4:6] @ direction) >= target:
                return max(c.breakaway_steps, k)
        return self._N

    def effective_parameters(self, params=None) -> np.ndarray:
        """The parameters a solve uses for ``params`` (``None``: nominal): clipped to the
        model's bounds and passed through ``model.parameters_for_step``."""
        model, c = self._model, self._config
        params = model.nominal_parameters() if params is None else np.asarray(params, float)
        params = np.clip(params.reshape(-1), model.parameter_lower_bounds(),
                         model.parameter_upper_bounds())
        if np.all(np.isfinite(params)):
            params = np.clip(model.parameters_for_step(params, c.time_step, c.integrator),
                             model.parameter_lower_bounds(), model.parameter_upper_bounds())
        return params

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
        limit_stops, evaluations = int(status[5]), 0

        solution = None
        solve_time_ms = 0.0
        inputs_finite = all(np.all(np.isfinite(v)) for v in (X0, goal, params))
        if inputs_finite:
            guess = self.shifted_guess(warm[1:], self._shift) if warm[0] > 0.5 else None
            lost = np.array(context.get_discrete_state(self._breakaway_index).get_value())
            same_goal = np.hypot(*(goal - lost[4:6])) <= 0.5 * c.breakaway_min_error
            held = np.hypot(*(X0[0:2] - lost[1:3])) <= 0.5 * c.breakaway_min_error
            continuing = lost[0] > 0.5 and lost[6] > 0 and same_goal and held
            # Pulses towards one goal go on only while they bring the object closer (by
            # breakaway_min_progress of the distance each): a sequence of them ends.
            no_closer = (np.hypot(*(goal - X0[0:2]))
                         > (1.0 - c.breakaway_min_progress) * np.hypot(*(goal - lost[1:3])))
            cooled = context.get_time() - lost[3] >= c.breakaway_cooldown
            # A pulse that would not be the same may be tried again, held or not: an
            # adaptive model changed since the last one (a failed pulse raises its
            # friction), or the object has come within the end-game radius since.
            tried = np.array(
                context.get_discrete_state(self._breakaway_parameters_index).get_value())
            near = bool(np.hypot(*(goal - X0[0:2])) <= c.breakaway_hold_radius)
            tried_params, tried_speed = tried[1:-1], tried[-1]
            relearned = c.breakaway_retry_change > 0 and (near and tried[0] < 0.5 or bool(
                np.any(np.abs(params - tried_params)
                       > c.breakaway_retry_change * np.maximum(np.abs(tried_params), 1e-12))))
            # ... or the object was still moving then and has come to rest since.
            speed = float(np.hypot(*X0[2:4]))
            settled = bool(c.breakaway_rest_speed > 0 and tried_speed > c.breakaway_rest_speed
                           and speed <= c.breakaway_rest_speed)
            outcome = np.array(
                context.get_discrete_state(self._breakaway_outcome_index).get_value())
            retries = outcome[1] if same_goal else 0.0
            # The object past the goal, seen from where the last pulse was tried.
            overshot = bool(c.breakaway_retry_overshoot and lost[0] > 0.5 and same_goal
                            and outcome[0] > 0.5 and retries < 0.5
                            and np.dot(goal - X0[0:2], goal - lost[1:3]) < 0.0)
            if (c.breakaway_retry_lost and outcome[0] < 0.5) or overshot:
                no_closer = False  # the last pulse was not played, or overshot
            blocked = lost[0] > 0.5 and same_goal and (held or no_closer or not cooled)
            try_breakaway = bool(c.breakaway) and bool(
                continuing or not blocked or (cooled and (relearned or settled)))
            # A won pulse plays out under the objective it won by, for one horizon.
            end_game = bool(same_goal and lost[7] >= 0 and context.get_time() - lost[7]
                            < self._N * c.time_step - 1e-9)
            plan_params = params
            if self._heading_port is not None and self._heading_port.HasValue(context):
                # A measurement, not a learned parameter: it does not enter the
                # relearned test above.
                heading = float(self._heading_port.Eval(context)[0])
                if math.isfinite(heading):
                    plan_params = params.copy()
                    plan_params[self._heading_index] = heading
            solution = self.solve(X0, goal, plan_params, u_prev, initial_guess=guess,
                                  breakaway=try_breakaway,
                                  breakaway_start=lost[8:] if continuing else None,
                                  end_game=end_game)
            if solution.breakaway in ("won", "lost"):
                # Won or lost, a pulse is not repeated until the object has moved or the
                # goal has changed: one that won in the model but did not move the object
                # would otherwise be replayed at every update (measured: 2.7 rad/s of
                # command chatter, mu 0.2 cube planned with mu 0.1); one lost near the old
                # goal must not keep the object stuck when a new goal is set. A solve that
                # lost at its iteration limit continues at the next update (from where it
                # was tried: the object is held), up to ``breakaway_updates`` in all.
                updates = (lost[6] if continuing else 0.0) + 1.0
                iterate = solution.breakaway_iterate
                if iterate is None or updates >= c.breakaway_updates:
                    updates, iterate = 0.0, np.zeros(NUM_INPUTS * self._N)
                origin = lost[1:4] if continuing else np.r_[X0[0:2], context.get_time()]
                won = (context.get_time() if solution.breakaway == "won" and near
                       else lost[7] if same_goal else -1.0)
                discrete_state.set_value(self._breakaway_index,
                                         np.r_[1.0, origin, goal, updates, won, iterate])
                # A continued solve is the same pulse: its record stays the first try's
                # (where, how fast, with which parameters), so a pulse that lost while
                # the object moved is still tried again once it rests (``settled``).
                if not (continuing and c.breakaway_record_first_try):
                    discrete_state.set_value(self._breakaway_parameters_index,
                                             np.r_[float(near), params, speed])
                discrete_state.set_value(self._breakaway_outcome_index, [
                    float(solution.breakaway == "won"), retries + float(overshot)])
            solve_time_ms, evaluations = solution.solve_time_ms, solution.evaluations
            limit_stops += int(solution.stopped_by_limit)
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
                [STATUS_OK, solve_time_ms, 0, total, num_solves, limit_stops, evaluations],
                dtype=float))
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
            U_plan = previous.reshape(self._N, NUM_INPUTS)
            u = U_plan[min(j, self._N - 1)]
            # The plan output (the last plan, advanced at every failure) moves on one period.
            X_plan = plan.reshape(self._N + 1, NUM_STATES)
            plan = X_plan[np.minimum(np.arange(self._N + 1) + self._shift, self._N)].reshape(-1)
        discrete_state.set_value(self._u_index, u)
        discrete_state.set_value(self._plan_index, plan)
        discrete_state.set_value(self._status_index, np.array(
            [code, solve_time_ms, consecutive, total, num_solves, limit_stops, evaluations],
            dtype=float))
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
