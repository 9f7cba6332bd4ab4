"""Single-shooting prediction for the MPC: the model rolled out under a command sequence, and
the exact sensitivities of every predicted state to every command.

`ShootingRollout(model, N, dt, method)` compiles the model's continuous dynamics once (Drake
symbolic Expressions -> generated Python via `NumpyFunction`) and composes them with the
project's one integrator, `dart_drake.dynamics.base.integrate`:

* `rollout` runs the N steps sequentially on plain floats (a step is ~4 model evaluations of
  ~60 float operations; numpy's per-call overhead would cost 20x more on one point) and
  keeps every integrator stage's input;
* `sensitivities` evaluates the symbolic Jacobian of the dynamics at all 4N stage inputs in
  one vectorised numpy call, chains it through the same `integrate` (run on blocks of
  derivatives instead of states) into the per-step Jacobians A_k = dX_{k+1}/dX_k and
  B_k = dX_{k+1}/dU_k, and accumulates S_k = dX_k/dU (forward sensitivities).

The derivatives are exact (to rounding): no finite differences. With ``backend="numba"``
the same statements (and the chain, generated from `integrate` one derivative column at a
time) are compiled instead (`dart_drake.systems.jit`); numpy's evaluation stays the
reference they are tested against.
"""

import collections
import math

import numpy as np
from pydrake.symbolic import Jacobian, MakeVectorVariable

from dart_drake.dynamics.base import NUM_INPUTS, NUM_STATES, ObjectTrayModel, integrate
from dart_drake.systems import jit
from dart_drake.systems.numpy_expression import NumpyFunction, ScalarMath

#: `ShootingRollout` backends: generated Python and numpy, or the same statements compiled
#: by numba (`dart_drake.systems.jit`).
BACKENDS = ("numpy", "numba")


class _Code:
    """A scalar that records arithmetic as lines of Python (to generate the step function
    from `integrate` itself, so the integrator's formulas exist once)."""

    __slots__ = ("name", "lines")

    def __init__(self, name: str, lines: list):
        self.name, self.lines = name, lines

    def _emit(self, expression: str) -> "_Code":
        name = f"s{len(self.lines)}"
        self.lines.append(f"{name} = {expression}")
        return _Code(name, self.lines)

    @staticmethod
    def _text(value) -> str:
        return value.name if isinstance(value, _Code) else repr(float(value))

    def __add__(self, other):
        return self._emit(f"{self.name} + {self._text(other)}")

    def __radd__(self, other):
        return self._emit(f"{self._text(other)} + {self.name}")

    def __mul__(self, other):
        return self._emit(f"{self.name} * {self._text(other)}")

    def __rmul__(self, other):
        return self._emit(f"{self._text(other)} * {self.name}")


def _step_lines(dynamics: NumpyFunction, num_parameters: int, dt: float, method: str):
    """The statements of one integrator step on floats: the compiled dynamics inlined at
    every stage and the integrator's formulas generated from `integrate` itself.

    Returns (statements, names of the next state's 8 entries, names of each stage's state)
    over the names ``x0..x7`` (the state) and ``q0..`` (u then p); the statements use the
    ``np`` names of `NumpyFunction`'s source."""
    nx, nu = NUM_STATES, NUM_INPUTS
    lines: list = []
    X = [_Code(f"x{i}", lines) for i in range(nx)]
    stages: list = []

    def f(xs, _):
        stages.append([v.name for v in xs])
        inputs = [v.name for v in xs] + [f"q{j}" for j in range(nu + num_parameters)]
        body, outputs = dynamics.inline(inputs, f"k{len(stages)}_")
        lines.extend(body)
        return [_Code(name, lines) for name in outputs]

    result = integrate(f, X, None, dt, method, list)
    return lines, [v.name for v in result], stages


def _generate_step(dynamics: NumpyFunction, num_parameters: int, dt: float, method: str):
    """``step(x, up) -> (x_next, stage_inputs)`` on lists of floats (up = u + p), from
    `_step_lines`; ``stage_inputs`` are the states at which the dynamics were evaluated, in
    order."""
    nx, nu = NUM_STATES, NUM_INPUTS
    lines, result, stages = _step_lines(dynamics, num_parameters, dt, method)
    body = [f"{', '.join(f'x{i}' for i in range(nx))}, = x",
            f"{', '.join(f'q{j}' for j in range(nu + num_parameters))}, = up", *lines]
    body = [f"    {line}" for line in body]
    body.append(f"    return [{', '.join(result)}], "
                f"[{', '.join('[' + ', '.join(s) + ']' for s in stages)}]")
    source = "def _step(x, up):\n" + "\n".join(body) + "\n"
    namespace = {"np": ScalarMath, "inf": math.inf, "nan": math.nan}
    exec(compile(source, "<ShootingRollout step>", "exec"), namespace)  # noqa: S102
    return namespace["_step"], len(stages)


#: `_generated`'s results, by its arguments (the NumpyFunctions by identity: `cached`
#: gives the same instance for the same expressions), most recent last.
_GENERATED: "collections.OrderedDict[tuple, tuple]" = collections.OrderedDict()
_GENERATED_SIZE = 16


def _generated(dynamics: NumpyFunction, jacobian: NumpyFunction, num_parameters: int,
               dt: float, method: str, backend: str) -> tuple:
    """(step, number of stages, numba module or None): `_generate_step` and, for the numba
    backend, `_compile`, or what they returned for the same arguments earlier in this
    process. Both are pure functions of their arguments and what they return is stateless
    code, so sharing it is safe; the training env rebuilds its MPC at every reset."""
    key = (dynamics, jacobian, num_parameters, dt, method, backend)
    found = _GENERATED.get(key)
    if found is None:
        step, num_stages = _generate_step(dynamics, num_parameters, dt, method)
        compiled = (_compile(dynamics, jacobian, num_parameters, dt, method)
                    if backend == "numba" else None)
        found = _GENERATED[key] = (step, num_stages, compiled)
        while len(_GENERATED) > _GENERATED_SIZE:
            _GENERATED.popitem(last=False)
    else:
        _GENERATED.move_to_end(key)
    return found


def _compile(dynamics: NumpyFunction, jacobian: NumpyFunction, num_parameters: int,
             dt: float, method: str):
    """The numba module of ``rollout(X0, U, P, X, stages)`` (the N steps, filling X and
    the stage inputs as `ShootingRollout.rollout` keeps them) and ``jacobian(z, out)`` (the
    dynamics' Jacobian at each column of z, as `NumpyFunction` evaluates it)."""
    nx, nu = NUM_STATES, NUM_INPUTS
    lines, result, stages = _step_lines(dynamics, num_parameters, dt, method)
    ind = " " * 8
    src = [jit.HEADER, "@jit", "def rollout(X_start, U, P, X, stages):"]
    src += [f"    x{i} = X_start[{i}]" for i in range(nx)]
    src += [f"    X[0, {i}] = x{i}" for i in range(nx)]
    src += [f"    q{nu + j} = P[{j}]" for j in range(num_parameters)]
    src += ["    for k in range(U.shape[0]):"]
    src += [f"{ind}q{j} = U[k, {j}]" for j in range(nu)]
    src += [f"{ind}{jit.scalar_statement(line)}" for line in lines]
    for s_index, names in enumerate(stages):
        src += [f"{ind}stages[k, {s_index}, {i}] = {name}" for i, name in enumerate(names)]
        src += [f"{ind}stages[k, {s_index}, {nx + j}] = q{j}" for j in range(nu)]
    src += [f"{ind}{', '.join(f'x{i}' for i in range(nx))} = {', '.join(result)}"]
    src += [f"{ind}X[k + 1, {i}] = x{i}" for i in range(nx)]
    body, outputs = jacobian.inline([f"z[{i}, b]" for i in range(jacobian.num_inputs)], "t")
    src += ["", "", "@jit", "def jacobian(z, out):", "    for b in range(z.shape[1]):"]
    src += [f"{ind}{jit.scalar_statement(line)}" for line in body]
    src += [f"{ind}out[{i}, b] = {jit.scalar_statement(o)}" for i, o in enumerate(outputs)]
    src += ["", "", *_chain_source(len(stages), dt, method)]
    return jit.load_module("\n".join(src) + "\n")


def _chain_source(num_stages: int, dt: float, method: str) -> list:
    """Source of ``chain(J, phi)``: phi[k] = d X_{k+1} / d (X_k, U_k), shape (N, 8, 10), from
    the dynamics' Jacobian J at the stage inputs (`jacobian`'s output, column k S + s),
    by `integrate` itself run on one column of derivatives at a time (as `step_jacobians`
    runs it on blocks)."""
    nx, nz = NUM_STATES, NUM_STATES + NUM_INPUTS
    lines: list = []
    rows = [_Code(f"r{i}", lines) for i in range(nx)]
    stage = iter(range(num_stages))

    def f(T, _):
        # d(stage derivative)/dz_j = J_x dX_stage/dz_j + J_u dU/dz_j (dU/dz_j: e_j past x).
        s = next(stage)
        out = []
        for i in range(nx):
            terms = " + ".join(f"J[{i * nz + m}, c{s}] * {T[m].name}" for m in range(nx))
            lines.append(f"d{s}_{i} = {terms} + (J[{i * nz} + j, c{s}] if j >= {nx} else 0.0)")
            out.append(_Code(f"d{s}_{i}", lines))
        return out

    result = integrate(f, rows, None, dt, method, list)
    ind = " " * 12
    src = ["@jit", "def chain(J, phi):", "    for k in range(phi.shape[0]):"]
    src += [f"        c{s} = k * {num_stages} + {s}" for s in range(num_stages)]
    src += [f"        for j in range({nz}):"]
    src += [f"{ind}r{i} = 1.0 if j == {i} else 0.0" for i in range(nx)]
    src += [f"{ind}{line}" for line in lines]
    src += [f"{ind}phi[k, {i}, j] = {name.name}" for i, name in enumerate(result)]
    src += ["", "", "@jit", "def sensitivities(phi, S):",
            "    # S[k+1] = A_k S[k] on the earlier commands' columns, B_k on U_k's.",
            "    for k in range(phi.shape[0]):",
            f"        for i in range({nx}):",
            f"            for c in range({NUM_INPUTS} * k):",
            "                v = 0.0",
            f"                for m in range({nx}):",
            "                    v += phi[k, i, m] * S[k, m, c]",
            "                S[k + 1, i, c] = v",
            f"            for c in range({NUM_INPUTS}):",
            f"                S[k + 1, i, {NUM_INPUTS} * k + c] = phi[k, i, {nx} + c]"]
    return src


class ShootingRollout:
    """Predicted states and their sensitivities for a command sequence (module docstring).

    Args:
        model: The object-tray model.
        N: Number of steps.
        dt: Step, s.
        method: The integrator ("rk4" or "semi_implicit_euler", see `integrate`).
        backend: "numpy" (the generated statements interpreted, the Jacobian batched in
            numpy) or "numba" (the same statements, and the chain generated from
            `integrate`, compiled by `dart_drake.systems.jit`).
    """

    def __init__(self, model: ObjectTrayModel, N: int, dt: float, method: str,
                 backend: str = "numpy"):
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self._N, self._dt, self._method = int(N), float(dt), method
        nx, nu, n_p = NUM_STATES, NUM_INPUTS, model.num_parameters()
        x, u, p = (MakeVectorVariable(nx, "x"), MakeVectorVariable(nu, "u"),
                   MakeVectorVariable(n_p, "p"))
        xdot = model.continuous_dynamics(x, u, p)
        inputs = list(x) + list(u) + list(p)
        self._jacobian = NumpyFunction.cached(
            list(Jacobian(xdot, list(x) + list(u)).reshape(-1)), inputs)
        dynamics = NumpyFunction.cached(list(xdot), inputs)
        self._step, self._num_stages, self._compiled = _generated(
            dynamics, self._jacobian, n_p, self._dt, method, backend)
        self._num_parameters = n_p
        self._stage_inputs = None
        self._backend = backend
        if backend == "numba":
            # numba loads (or compiles) the machine code at the first call: here, while the
            # system is built, not in its first update.
            self.rollout(np.zeros(nx), np.zeros((self._N, nu)), np.zeros(n_p))
            self.sensitivities()
            self._stage_inputs = None

    @property
    def backend(self) -> str:
        return self._backend

    @property
    def horizon(self) -> int:
        return self._N

    def rollout(self, X0, U, P) -> np.ndarray:
        """The states X_0..X_N, shape (N+1, 8), from X0 under U (shape (N, 2)) with the
        model parameters P. Keeps the stage inputs for `sensitivities` at the same U."""
        N, nz = self._N, NUM_STATES + NUM_INPUTS
        U = np.asarray(U, dtype=float).reshape(N, NUM_INPUTS)
        X = np.empty((N + 1, NUM_STATES))
        stage_inputs = np.empty((N, self._num_stages, nz))
        if self._compiled is not None:
            P = np.asarray(P, dtype=float).reshape(-1)
            self._compiled.rollout(np.asarray(X0, dtype=float).reshape(-1), U, P, X,
                                   stage_inputs)
            self._stage_inputs = (stage_inputs, P)
            return X
        P = [float(v) for v in np.asarray(P).reshape(-1)]
        x = [float(v) for v in np.asarray(X0).reshape(-1)]
        X[0] = x
        step = self._step
        for k in range(N):
            u = U[k].tolist()
            try:
                x, stages = step(x, u + P)
            except (ValueError, OverflowError, ZeroDivisionError):
                # math raises where numpy gives nan or inf: the rest of the rollout is nan.
                X[k + 1:] = math.nan
                stage_inputs[k:] = math.nan
                break
            X[k + 1] = x
            stage_inputs[k, :, :NUM_STATES] = stages
            stage_inputs[k, :, NUM_STATES:] = u
        self._stage_inputs = (stage_inputs, np.asarray(P, dtype=float))
        return X

    def step_jacobians(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, B): A_k = dX_{k+1}/dX_k, shape (N, 8, 8), and B_k = dX_{k+1}/dU_k, (N, 8, 2),
        of the last `rollout`."""
        if self._stage_inputs is None:
            raise RuntimeError("call rollout() first")
        stage_inputs, P = self._stage_inputs
        N, S, nx, nu = self._N, self._num_stages, NUM_STATES, NUM_INPUTS
        nz = nx + nu
        points = np.empty((nz + self._num_parameters, N * S))
        points[:nz] = stage_inputs.reshape(N * S, nz).T
        points[nz:] = P[:, None]
        # J[n, s] = d xdot / d (x, u) at knot n, stage s: (N, S, 8, 10).
        if self._compiled is not None:
            values = np.empty((self._jacobian.num_outputs, N * S))
            self._compiled.jacobian(points, values)
            phi = np.empty((N, nx, nz))
            self._compiled.chain(values, phi)
            self._compiled_phi = phi  # (for `sensitivities`)
            return phi[:, :, :nx], phi[:, :, nx:]
        J = self._jacobian(points).reshape(nx, nz, N, S).transpose(2, 3, 0, 1)
        calls = iter(range(S))

        def f(T, _):
            # d(stage derivative)/dz = J_x dX_stage/dz + J_u dU/dz, with dU/dz = [0 I];
            # T is (8, N, 10) (state rows first, as integrate indexes them).
            s = next(calls)
            out = J[:, s, :, :nx] @ T.transpose(1, 0, 2)  # (N, 8, 10)
            out[:, :, nx:] += J[:, s, :, nx:]
            return out.transpose(1, 0, 2)

        identity = np.zeros((nx, N, nz))
        identity[np.arange(nx), :, np.arange(nx)] = 1.0
        phi = integrate(f, identity, None, self._dt, self._method, np.stack)  # (8, N, 10)
        phi = phi.transpose(1, 0, 2)
        return phi[:, :, :nx], phi[:, :, nx:]

    def sensitivities(self) -> np.ndarray:
        """S_k = dX_k / dU of the last `rollout`, shape (N+1, 8, 2N) (U flattened row-major:
        column 2k + j is U_k[j]); S_0 = 0."""
        A, B = self.step_jacobians()
        N = self._N
        S = np.zeros((N + 1, NUM_STATES, NUM_INPUTS * N))
        if self._compiled is not None:
            self._compiled.sensitivities(self._compiled_phi, S)
            return S
        for k in range(N):
            S[k + 1, :, :NUM_INPUTS * k] = A[k] @ S[k, :, :NUM_INPUTS * k]
            S[k + 1, :, NUM_INPUTS * k:NUM_INPUTS * (k + 1)] = B[k]
        return S
