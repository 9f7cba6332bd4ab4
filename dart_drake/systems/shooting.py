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

The derivatives are exact (to rounding): no finite differences.
"""

import math

import numpy as np
from pydrake.symbolic import Jacobian, MakeVectorVariable

from dart_drake.dynamics.base import NUM_INPUTS, NUM_STATES, ObjectTrayModel, integrate
from dart_drake.systems.numpy_expression import NumpyFunction, ScalarMath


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


def _generate_step(dynamics: NumpyFunction, num_parameters: int, dt: float, method: str):
    """``step(x, up) -> (x_next, stage_inputs)`` on lists of floats (up = u + p), with the
    compiled dynamics inlined at every stage and the integrator's formulas generated from
    `integrate` itself; ``stage_inputs`` are the states at which the dynamics were
    evaluated, in order."""
    nx, nu = NUM_STATES, NUM_INPUTS
    lines = [f"{', '.join(f'x{i}' for i in range(nx))}, = x",
             f"{', '.join(f'q{j}' for j in range(nu + num_parameters))}, = up"]
    X = [_Code(f"x{i}", lines) for i in range(nx)]
    stages: list = []

    def f(xs, _):
        stages.append([v.name for v in xs])
        inputs = [v.name for v in xs] + [f"q{j}" for j in range(nu + num_parameters)]
        body, outputs = dynamics.inline(inputs, f"k{len(stages)}_")
        lines.extend(body)
        return [_Code(name, lines) for name in outputs]

    result = integrate(f, X, None, dt, method, list)
    body = [f"    {line}" for line in lines]
    body.append(f"    return [{', '.join(v.name for v in result)}], "
                f"[{', '.join('[' + ', '.join(s) + ']' for s in stages)}]")
    source = "def _step(x, up):\n" + "\n".join(body) + "\n"
    namespace = {"np": ScalarMath, "inf": math.inf, "nan": math.nan}
    exec(compile(source, "<ShootingRollout step>", "exec"), namespace)  # noqa: S102
    return namespace["_step"], len(stages)


class ShootingRollout:
    """Predicted states and their sensitivities for a command sequence (module docstring).

    Args:
        model: The object-tray model.
        N: Number of steps.
        dt: Step, s.
        method: The integrator ("rk4" or "semi_implicit_euler", see `integrate`).
    """

    def __init__(self, model: ObjectTrayModel, N: int, dt: float, method: str):
        self._N, self._dt, self._method = int(N), float(dt), method
        nx, nu, n_p = NUM_STATES, NUM_INPUTS, model.num_parameters()
        x, u, p = (MakeVectorVariable(nx, "x"), MakeVectorVariable(nu, "u"),
                   MakeVectorVariable(n_p, "p"))
        xdot = model.continuous_dynamics(x, u, p)
        inputs = list(x) + list(u) + list(p)
        self._jacobian = NumpyFunction(
            list(Jacobian(xdot, list(x) + list(u)).reshape(-1)), inputs)
        self._step, self._num_stages = _generate_step(NumpyFunction(list(xdot), inputs), n_p,
                                                      self._dt, method)
        self._num_parameters = n_p
        self._stage_inputs = None

    @property
    def horizon(self) -> int:
        return self._N

    def rollout(self, X0, U, P) -> np.ndarray:
        """The states X_0..X_N, shape (N+1, 8), from X0 under U (shape (N, 2)) with the
        model parameters P. Keeps the stage inputs for `sensitivities` at the same U."""
        N, nz = self._N, NUM_STATES + NUM_INPUTS
        P = [float(v) for v in np.asarray(P).reshape(-1)]
        U = np.asarray(U, dtype=float).reshape(N, NUM_INPUTS)
        X = np.empty((N + 1, NUM_STATES))
        stage_inputs = np.empty((N, self._num_stages, nz))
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
        for k in range(N):
            S[k + 1, :, :NUM_INPUTS * k] = A[k] @ S[k, :, :NUM_INPUTS * k]
            S[k + 1, :, NUM_INPUTS * k:NUM_INPUTS * (k + 1)] = B[k]
        return S
