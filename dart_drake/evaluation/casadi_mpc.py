"""The MPC's optimal-control problem in CasADi + Ipopt, for the benchmark.

`CasadiProgram(prog)` translates a Drake `MathematicalProgram` term by term (every cost and
constraint evaluated on symbolic variables, each Drake `Expression` converted node by node
to CasADi SX) and builds one CasADi ``nlpsol`` with Ipopt and its exact Hessian. A
constraint that cannot be evaluated symbolically in useful size (the MPC's batched
transitions: nested RK4 stages) is translated by a caller-supplied function, keyed by the
evaluator's description; `transition_translator(mpc)` gives the one for `TrayTiltMpc` (the
model's continuous dynamics translated once, the integrator composed in SX, so CasADi shares
the stages exactly as Drake's numpy evaluation does). `solve()` reads the program's
*current* bounds, so after `TrayTiltMpc` has updated its program for a state, both solvers
see exactly the same problem. CasADi is the paper's stack (an optional ``benchmark``
extra); nothing else in dart_drake imports it.
"""

import time

import numpy as np
from pydrake.solvers import BoundingBoxConstraint
from pydrake.symbolic import Expression, ExpressionKind


def _casadi():
    try:
        import casadi
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("the CasADi comparison needs `pip install dart_drake[benchmark]`")\
            from e
    return casadi


class _Translator:
    def __init__(self, ca, var_map):
        self.ca = ca
        self.var_map = var_map  # Variable.get_id() -> SX

    def __call__(self, e):
        if not isinstance(e, Expression):
            e = Expression(e)
        # pydrake Expressions are not hashable; the MPC's lifted transcription keeps each
        # expression small, so a plain tree walk is cheap enough for a one-off build.
        return self._convert(e)

    def _convert(self, e):
        ca = self.ca
        kind = e.get_kind()
        if kind == ExpressionKind.Constant:
            return float(e.Evaluate())
        if kind == ExpressionKind.Var:
            (var,) = list(e.GetVariables())
            return self.var_map[var.get_id()]
        _, args = e.Unapply()
        sub = [self(a) if isinstance(a, Expression) else float(a) for a in args]
        unary = {
            ExpressionKind.Sin: ca.sin, ExpressionKind.Cos: ca.cos, ExpressionKind.Tan: ca.tan,
            ExpressionKind.Asin: ca.asin, ExpressionKind.Acos: ca.acos,
            ExpressionKind.Atan: ca.atan, ExpressionKind.Sinh: ca.sinh,
            ExpressionKind.Cosh: ca.cosh, ExpressionKind.Tanh: ca.tanh,
            ExpressionKind.Exp: ca.exp, ExpressionKind.Log: ca.log,
            ExpressionKind.Sqrt: ca.sqrt, ExpressionKind.Abs: ca.fabs,
        }
        if kind in unary:
            return unary[kind](sub[0])
        if kind == ExpressionKind.Add:
            total = sub[0]
            for s in sub[1:]:
                total = total + s
            return total
        if kind == ExpressionKind.Mul:
            prod = sub[0]
            for s in sub[1:]:
                prod = prod * s
            return prod
        if kind == ExpressionKind.Div:
            return sub[0] / sub[1]
        if kind == ExpressionKind.Pow:
            return sub[0] ** sub[1]
        if kind == ExpressionKind.Atan2:
            return ca.atan2(sub[0], sub[1])
        if kind == ExpressionKind.Min:
            return ca.fmin(sub[0], sub[1])
        if kind == ExpressionKind.Max:
            return ca.fmax(sub[0], sub[1])
        raise NotImplementedError(f"no CasADi translation for {kind}: {e}")


class CasadiProgram:
    """One CasADi NLP mirroring a Drake MathematicalProgram (see the module docstring)."""

    def __init__(self, prog, ipopt_options: dict | None = None,
                 translators: dict | None = None):
        """
        Args:
            prog: The program (its costs and constraints are read once, here).
            ipopt_options: Ipopt options (without the ``ipopt.`` prefix), replacing the
                defaults below.
            translators: ``{description: f(casadi, z) -> SX column}`` for constraints whose
                evaluator has that description; ``z`` is the SX vector of the binding's
                variables.
        """
        ca = _casadi()
        translators = translators or {}
        self.prog = prog
        variables = prog.decision_variables()
        n = len(variables)
        x = ca.SX.sym("x", n)
        var_map = {v.get_id(): x[i] for i, v in enumerate(variables)}
        tr = _Translator(ca, var_map)

        def sym_eval(binding):
            return binding.evaluator().Eval(binding.variables())

        f = 0
        for binding in prog.GetAllCosts():
            for term in np.atleast_1d(sym_eval(binding)):
                f = f + tr(term)
        self._box = []
        g, self._rows = [], []
        for binding in prog.GetAllConstraints():
            if isinstance(binding.evaluator(), BoundingBoxConstraint):
                idx = prog.FindDecisionVariableIndices(binding.variables())
                self._box.append((binding, np.asarray(idx)))
                continue
            start = len(g)
            translate = translators.get(binding.evaluator().get_description())
            if translate is not None:
                z = ca.vertcat(*[var_map[v.get_id()] for v in binding.variables()])
                rows = translate(ca, z)
                g.extend(rows[i] for i in range(rows.size1()))
            else:
                g.extend(tr(v) for v in np.atleast_1d(sym_eval(binding)))
            self._rows.append((binding, start, len(g) - start))
        self.num_constraints = len(g)
        ipopt = {"print_level": 0, "sb": "yes", "tol": 1e-4, "acceptable_tol": 1e-3,
                 "max_iter": 100}
        ipopt.update(ipopt_options or {})
        options = {"print_time": 0, **{f"ipopt.{k}": v for k, v in ipopt.items()}}
        nlp = {"x": x, "f": f, "g": ca.vertcat(*g) if g else ca.SX(0, 1)}
        self.solver = ca.nlpsol("mpc", "ipopt", nlp, options)
        self._n = n

    def _bounds(self):
        lbx, ubx = np.full(self._n, -np.inf), np.full(self._n, np.inf)
        for binding, idx in self._box:
            ev = binding.evaluator()
            lbx[idx] = np.maximum(lbx[idx], ev.lower_bound())
            ubx[idx] = np.minimum(ubx[idx], ev.upper_bound())
        lbg, ubg = np.empty(self.num_constraints), np.empty(self.num_constraints)
        for binding, start, size in self._rows:
            ev = binding.evaluator()
            lbg[start:start + size] = ev.lower_bound()
            ubg[start:start + size] = ev.upper_bound()
        return lbx, ubx, lbg, ubg

    def solve(self, x0: np.ndarray | None = None):
        """Solves with the program's current bounds from ``x0`` (default: the program's
        initial guess), clipped to the bounds. Returns (x*, success, wall ms)."""
        lbx, ubx, lbg, ubg = self._bounds()
        if x0 is None:
            x0 = np.nan_to_num(self.prog.GetInitialGuess(self.prog.decision_variables()))
        x0 = np.clip(x0, lbx, ubx)
        start = time.perf_counter()
        sol = self.solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        ms = (time.perf_counter() - start) * 1e3
        success = bool(self.solver.stats()["success"])
        return np.asarray(sol["x"]).ravel(), success, ms


def transition_translator(mpc) -> dict:
    """The `CasadiProgram` translator of a `TrayTiltMpc`'s batched transition constraint.

    The model's continuous dynamics are translated once into a CasADi Function f(x, u, p);
    each knot's residual X_{k+1} - Phi(X_k, U_k, P) composes it with the MPC's own
    `integrate` (the same formulas as the numpy evaluation).
    """
    from pydrake.symbolic import MakeVectorVariable

    from dart_drake.systems.mpc import NUM_INPUTS, NUM_STATES, TRANSITION_DESCRIPTION, integrate
    ca = _casadi()
    model, c, N = mpc.model, mpc.config, mpc.horizon
    nx, nu, n_p = NUM_STATES, NUM_INPUTS, model.num_parameters()
    x, u, p = MakeVectorVariable(nx, "x"), MakeVectorVariable(nu, "u"), MakeVectorVariable(n_p, "p")
    xs, us, ps = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", n_p)
    var_map = {v.get_id(): sx for vs, sxs in ((x, xs), (u, us), (p, ps))
               for v, sx in zip(vs, ca.vertsplit(sxs))}
    tr = _Translator(ca, var_map)
    xdot = ca.vertcat(*[tr(e) for e in model.continuous_dynamics(x, u, p)])
    f = ca.Function("object_tray_dynamics", [xs, us, ps], [xdot])

    def translate(ca, z):
        X = [z[k * nx:(k + 1) * nx] for k in range(N + 1)]
        U = [z[(N + 1) * nx + k * nu:(N + 1) * nx + (k + 1) * nu] for k in range(N)]
        P = z[(N + 1) * nx + N * nu:]
        residuals = [X[k + 1] - integrate(lambda X_, U_: f(X_, U_, P), X[k], U[k],
                                          c.time_step, c.integrator,
                                          lambda rows: ca.vertcat(*rows))
                     for k in range(N)]
        return ca.vertcat(*residuals)

    return {TRANSITION_DESCRIPTION: translate}


def casadi_ipopt_options(mpc, linear_solver: str = "spral") -> dict:
    """The MPC's own Ipopt options for CasADi (same tolerances, barrier strategy, limits).

    ``linear_solver`` "spral" (the only one Drake's wheel has) keeps the linear algebra
    identical, so the comparison isolates the modelling layer (Drake's limited-memory
    Hessian and constraint evaluation versus CasADi's exact Hessian and SX virtual
    machine); "mumps" is CasADi's default.
    """
    options = dict(mpc.ipopt_option_values())
    options["linear_solver"] = linear_solver
    if linear_solver != "spral":
        options = {k: v for k, v in options.items() if not k.startswith("spral_")}
    return options


def compare_on_log(scenario, log, method: str = "pmpc", max_states: int = 100) -> dict:
    """Re-solves the MPC problem at the MPC solve instants of an episode with Drake + Ipopt
    and with the same program in CasADi + Ipopt (exact Hessian), from the same start points.

    The states, goal, parameters and previous commands are the episode's own at its first
    ``max_states`` consecutive MPC solve instants; each solve is warm-started, as in the
    closed loop, from the previous Drake solution shifted by one MPC period, and CasADi gets
    the very same start point and bounds. The first (cold) instant only seeds the chain.
    CasADi runs with the MPC's Ipopt options and SPRAL (``casadi_ms_*``; ``ratio`` is
    drake / casadi of the medians) and with its default MUMPS (``casadi_mumps_ms_median``).
    The Drake re-solves are split into the time spent in the MPC's own transition constraint
    (``drake_transitions_ms_median``, ``drake_transitions_share`` of the total) and the
    rest, Ipopt with SPRAL and Drake's wrapper (``drake_solver_ms_median``): the part no
    change to this project's Python can shorten.
    Returns ``{"casadi": "not installed"}`` without CasADi.
    """
    try:
        _casadi()
    except ImportError:
        return {"casadi": "not installed"}
    from dart_drake.closed_loop import MakeMpcModel, mpc_config
    from dart_drake.systems.mpc import TrayTiltMpc
    model = MakeMpcModel(scenario, method)
    mpc = TrayTiltMpc(model, mpc_config(scenario))  # the closed loop's very program
    c = mpc.config
    shift = max(1, int(round(c.resolved_period() / c.time_step)))
    counts = log.mpc_status[:, 4]
    picks = np.nonzero(np.r_[True, np.diff(counts) > 0] & (counts > 0))[0][:max_states]
    translators = transition_translator(mpc)
    programs = {name: CasadiProgram(mpc.prog(), casadi_ipopt_options(mpc, solver), translators)
                for name, solver in (("spral", "spral"), ("mumps", "mumps"))}
    drake_ms, casadi_ms = [], {name: [] for name in programs}
    transitions_ms = []
    cost_gap, previous = [], None
    for i in picks:
        u_prev = log.u[i - 1] if i > 0 else np.zeros(2)
        params = log.parameters[i] if log.parameters.size else None
        guess = None if previous is None else mpc.shifted_guess(previous, shift)
        sol = mpc.solve(log.object_state[i], log.goal, params, u_prev, initial_guess=guess)
        previous = sol.decision_variables if (sol.success or sol.stopped_by_limit) else None
        if guess is None or not sol.success:
            continue
        drake_ms.append(sol.solve_time_ms)
        transitions_ms.append(sol.transitions_ms)
        for name, program in programs.items():
            x, success, ms = program.solve(guess)
            casadi_ms[name].append(ms)
            if name == "spral" and success:
                cost_gap.append(abs(_cost(mpc.prog(), x) - sol.cost) / max(1e-9, abs(sol.cost)))
    if not drake_ms:
        return {"casadi": "no warm-started successful solve to compare", "compared_states": 0}
    d, cs, cm = (np.median(drake_ms), np.median(casadi_ms["spral"]),
                 np.median(casadi_ms["mumps"]))
    drake_ms, transitions_ms = np.asarray(drake_ms), np.asarray(transitions_ms)
    return {"drake_transitions_ms_median": float(np.median(transitions_ms)),
            "drake_solver_ms_median": float(np.median(drake_ms - transitions_ms)),
            "drake_transitions_share": float(transitions_ms.sum() / drake_ms.sum()),
            "casadi_ms_median": float(cs),
            "casadi_ms_p99": float(np.percentile(casadi_ms["spral"], 99)),
            "casadi_mumps_ms_median": float(cm),
            "drake_resolve_ms_median": float(d),
            "ratio": float(d / cs) if cs > 0 else None,
            "ratio_mumps": float(d / cm) if cm > 0 else None,
            "cost_relative_gap_median": float(np.median(cost_gap)) if cost_gap else None,
            "compared_states": int(len(drake_ms))}


def _cost(prog, x) -> float:
    """The program's total cost at ``x``."""
    return float(sum(np.sum(prog.EvalBinding(b, x)) for b in prog.GetAllCosts()))
