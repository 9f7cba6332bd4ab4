"""The MPC's optimal-control problem in CasADi + Ipopt, for the benchmark (`bench mpc`).

`CasadiMpc(mpc, options)` builds the very program `TrayTiltMpc` solves, term for term, in
CasADi SX: the same commands U as decision variables, the model's continuous dynamics
translated node by node from its Drake Expressions, rolled out with the project's one
integrator (`dart_drake.dynamics.base.integrate`), the same cost, penalties and bounds. The
measured state, goal, previous command, parameters and edge limit are CasADi parameters, so
one ``nlpsol`` serves every instant. Ipopt gets CasADi's exact Hessian or, with
``hessian="limited-memory"``, the quasi-Newton Drake's wrapper always uses. CasADi is the
paper's stack (the optional ``benchmark`` extra); nothing else in dart_drake imports it.
"""

import time

import numpy as np
from pydrake.symbolic import Expression, ExpressionKind, MakeVectorVariable

from dart_drake.dynamics.base import NUM_INPUTS, NUM_STATES, integrate


def _casadi():
    try:
        import casadi
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("the CasADi comparison needs `pip install dart_drake[benchmark]`")\
            from e
    return casadi


class _Translator:
    """Drake symbolic Expression -> CasADi SX, node by node (memoised on the node text)."""

    def __init__(self, ca, var_map):
        self.ca = ca
        self.var_map = var_map  # Variable.get_id() -> SX

    def __call__(self, e):
        if not isinstance(e, Expression):
            e = Expression(e)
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


def casadi_ipopt_options(mpc, linear_solver: str = "spral", tight: bool = False) -> dict:
    """Ipopt options for CasADi: the MPC's own (tolerances, barrier strategy, limits) or,
    with ``tight``, `TIGHT_OPTIONS`.

    ``linear_solver`` "spral" (the only one Drake's wheel has) keeps the linear algebra
    identical to Drake's; "mumps" is CasADi's default.
    """
    options = dict(mpc.ipopt_option_values())
    if tight:
        options.update(TIGHT_OPTIONS)
    options["linear_solver"] = linear_solver
    if linear_solver != "spral":
        options = {k: v for k, v in options.items() if not k.startswith("spral_")}
    return options


#: Ipopt options of a reference solve: converged far past what the MPC needs.
TIGHT_OPTIONS = {"tol": 1e-10, "acceptable_iter": 0, "max_iter": 3000, "max_cpu_time": 100.0,
                 "acceptable_obj_change_tol": 1e20}


class CasadiMpc:
    """`TrayTiltMpc`'s program in CasADi (module docstring).

    Args:
        mpc: The `TrayTiltMpc` whose program to mirror (model, config).
        ipopt_options: Ipopt options (without the ``ipopt.`` prefix).
        hessian: "exact" (CasADi's) or "limited-memory" (Ipopt's quasi-Newton, as Drake).
    """

    def __init__(self, mpc, ipopt_options: dict, hessian: str = "exact"):
        ca = _casadi()
        model, c, N = mpc.model, mpc.config, mpc.horizon
        nx, nu, n_p = NUM_STATES, NUM_INPUTS, model.num_parameters()
        x, u, p = (MakeVectorVariable(nx, "x"), MakeVectorVariable(nu, "u"),
                   MakeVectorVariable(n_p, "p"))
        xs, us, ps = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", n_p)
        var_map = {v.get_id(): sx for vs, sxs in ((x, xs), (u, us), (p, ps))
                   for v, sx in zip(vs, ca.vertsplit(sxs))}
        tr = _Translator(ca, var_map)
        xdot = ca.vertcat(*[tr(e) for e in model.continuous_dynamics(x, u, p)])
        f = ca.Function("object_tray_dynamics", [xs, us, ps], [xdot])

        U = ca.SX.sym("U", nu * N)
        X0, goal, u_prev = ca.SX.sym("X0", nx), ca.SX.sym("goal", 2), ca.SX.sym("u_prev", nu)
        P, limit = ca.SX.sym("P", n_p), ca.SX.sym("limit", 2)
        weights = np.array([c.Qp, c.Qp, c.Qv, c.Qv, c.Q_tilt, c.Q_tilt, c.Q_tilt_rate,
                            c.Q_tilt_rate])
        cost, X = 0, X0
        g, previous = [], u_prev
        for k in range(N):
            Uk = U[nu * k:nu * (k + 1)]
            X = integrate(lambda X_, U_: f(X_, U_, P), X, Uk, c.time_step, c.integrator,
                          lambda rows: ca.vertcat(*rows))
            scale = c.Q_N_scale if k == N - 1 else 1.0
            err = ca.vertcat(X[0] - goal[0], X[1] - goal[1], X[2:])
            cost += scale * ca.sum1(weights * err * err)
            du = Uk - previous
            cost += c.QR_u * ca.sumsqr(Uk) + c.QR_du * ca.sumsqr(du)
            if c.v_max_weight > 0:
                excess = ca.fmax(ca.fabs(X[2:4]) - c.v_max, 0)
                cost += c.v_max_weight * ca.sumsqr(excess)
            if c.position_bounded():
                excess = ca.fmax(ca.fabs(X[0:2]) - limit, 0)
                cost += c.position_limit_weight * ca.sumsqr(excess)
            g.append(du)
            previous = Uk
        options = {"print_time": 0, "ipopt.hessian_approximation": hessian,
                   **{f"ipopt.{k}": v for k, v in ipopt_options.items()}}
        nlp = {"x": U, "p": ca.vertcat(X0, goal, u_prev, P, limit), "f": cost,
               "g": ca.vertcat(*g)}
        self.solver = ca.nlpsol("mpc", "ipopt", nlp, options)
        self._mpc, self._N = mpc, N
        self.hessian = hessian

    def solve(self, X0, goal, params, u_prev, U0):
        """Solves from the commands ``U0`` (flat). ``params`` as `TrayTiltMpc.solve` takes
        them (clipped and adjusted for the step here, as there).

        Returns:
            (U, usable, wall ms): usable as `TrayTiltMpc.solve`'s ``success``: Ipopt
            reported a solution or stopped at its iteration or time limit.
        """
        mpc, c, N = self._mpc, self._mpc.config, self._N
        P = mpc.effective_parameters(params)
        u_prev = np.asarray(u_prev, float).reshape(2)
        goal = np.asarray(goal, float).reshape(2)
        limit = (np.maximum(np.asarray(c.position_limit, float), np.abs(goal))
                 if c.position_bounded() else np.zeros(2))
        du = np.full(NUM_INPUTS * N, c.du_max)
        start = time.perf_counter()
        sol = self.solver(x0=mpc.feasible_commands(U0, u_prev), p=np.concatenate(
            [np.asarray(X0, float), goal, u_prev, P, limit]), lbx=-c.u_max, ubx=c.u_max,
            lbg=-du, ubg=du)
        ms = (time.perf_counter() - start) * 1e3
        stats = self.solver.stats()
        usable = bool(stats["success"]) or stats.get("return_status") in (
            "Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded",
            "Maximum_WallTime_Exceeded")
        return np.asarray(sol["x"]).ravel(), usable, ms
