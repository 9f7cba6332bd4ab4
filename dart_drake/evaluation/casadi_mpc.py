"""The MPC's optimal-control problem in CasADi + Ipopt, for the benchmark.

`CasadiProgram(prog)` translates a Drake `MathematicalProgram` term by term (every cost and
constraint evaluated on symbolic variables, each Drake `Expression` converted node by node
to CasADi SX) and builds one CasADi ``nlpsol`` with Ipopt and its exact Hessian. `solve()`
reads the program's *current* bounds and initial guess, so after `TrayTiltMpc` has updated
its program for a state, both solvers see exactly the same problem. CasADi is the paper's
stack (an optional ``benchmark`` extra); nothing else in dart_drake imports it.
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

    def __init__(self, prog, ipopt_options: dict | None = None):
        ca = _casadi()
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
            values = np.atleast_1d(sym_eval(binding))
            start = len(g)
            g.extend(tr(v) for v in values)
            self._rows.append((binding, start, len(values)))
        self.num_constraints = len(g)
        options = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes",
                   "ipopt.tol": 1e-4, "ipopt.acceptable_tol": 1e-3, "ipopt.max_iter": 100}
        options.update(ipopt_options or {})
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
        """Solves with the program's current bounds. Returns (x*, success, wall ms)."""
        lbx, ubx, lbg, ubg = self._bounds()
        if x0 is None:
            x0 = np.nan_to_num(self.prog.GetInitialGuess(self.prog.decision_variables()))
        x0 = np.clip(x0, lbx, ubx)
        start = time.perf_counter()
        sol = self.solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        ms = (time.perf_counter() - start) * 1e3
        success = bool(self.solver.stats()["success"])
        return np.asarray(sol["x"]).ravel(), success, ms


def compare_on_log(scenario, log, method: str = "pmpc", max_states: int = 40) -> dict:
    """Re-solves the MPC problem at states of an episode with Drake + Ipopt and with the
    same program in CasADi + Ipopt (exact Hessian), warm-started alike.

    The states, goal, parameters and previous commands are the episode's own at its MPC
    solve instants (up to `max_states` of them, evenly spaced). Returns median/p99 times
    and the ratio drake / casadi of the medians, or ``{"casadi": "not installed"}``.
    """
    try:
        _casadi()
    except ImportError:
        return {"casadi": "not installed"}
    from dart_drake.closed_loop import MakeMpcModel
    from dart_drake.systems.mpc import TrayTiltMpc
    model = MakeMpcModel(scenario, method)
    mpc = TrayTiltMpc(model, scenario.mpc)
    counts = log.mpc_status[:, 4]
    first = np.nonzero(np.r_[True, np.diff(counts) > 0] & (counts > 0))[0]
    picks = first[np.linspace(0, len(first) - 1, min(max_states, len(first))).astype(int)]
    casadi_program = None
    drake_ms, casadi_ms = [], []
    guess = None
    for i in picks:
        u_prev = log.u[i - 1] if i > 0 else np.zeros(2)
        params = log.parameters[i] if log.parameters.size else None
        sol = mpc.solve(log.object_state[i], log.goal, params, u_prev, initial_guess=guess)
        if casadi_program is None:
            casadi_program = CasadiProgram(mpc.prog())
        prog = mpc.prog()
        x0 = prog.GetInitialGuess(prog.decision_variables())
        _, _, ms = casadi_program.solve(np.nan_to_num(x0))
        drake_ms.append(sol.solve_time_ms)
        casadi_ms.append(ms)
        guess = sol.decision_variables if sol.success else None
    d, c = np.median(drake_ms), np.median(casadi_ms)
    return {"casadi_ms_median": float(c), "casadi_ms_p99": float(np.percentile(casadi_ms, 99)),
            "drake_resolve_ms_median": float(d), "ratio": float(d / c) if c > 0 else None,
            "compared_states": int(len(picks))}
