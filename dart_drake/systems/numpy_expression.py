"""Compiles symbolic Expressions into generated Python: vectorised numpy, or inlined floats.

`NumpyFunction(outputs, inputs)` walks Drake ``symbolic.Expression`` trees once, merges equal
subexpressions (hash-consing on the node structure; pydrake Expressions are not hashable) and
generates the source of one function that evaluates every output on numpy arrays, so a batch
of points costs one numpy operation per unique node (`ShootingRollout` evaluates the
dynamics' Jacobian at every integrator stage in one call). `NumpyFunction.inline` hands the
same statements to other generated code (the rollout's step function runs them on floats,
with `ScalarMath` as ``np``: on one point a float operation is far cheaper than a numpy call).

Only the Expression kinds the object models use (and a few more) are supported; any other
kind raises `NotImplementedError` naming it.

`NumpyFunction.cached` returns one shared function per distinct (outputs, inputs) text: the
training env builds a new MPC every episode, and walking the trees is what building costs.
"""

import collections
import hashlib
import math
import re

import numpy as np
from pydrake.symbolic import Expression, ExpressionKind, Variable

_UNARY = {
    ExpressionKind.Sin: "np.sin", ExpressionKind.Cos: "np.cos", ExpressionKind.Tan: "np.tan",
    ExpressionKind.Asin: "np.arcsin", ExpressionKind.Acos: "np.arccos",
    ExpressionKind.Atan: "np.arctan", ExpressionKind.Sinh: "np.sinh",
    ExpressionKind.Cosh: "np.cosh", ExpressionKind.Tanh: "np.tanh", ExpressionKind.Exp: "np.exp",
    ExpressionKind.Log: "np.log", ExpressionKind.Sqrt: "np.sqrt", ExpressionKind.Abs: "np.abs",
    ExpressionKind.Ceil: "np.ceil", ExpressionKind.Floor: "np.floor",
}
_BINARY = {
    ExpressionKind.Atan2: "np.arctan2", ExpressionKind.Min: "np.minimum",
    ExpressionKind.Max: "np.maximum",
}

_SUPPORTED = frozenset(_UNARY) | frozenset(_BINARY) | {
    ExpressionKind.Add, ExpressionKind.Mul, ExpressionKind.Div, ExpressionKind.Pow}


class NumpyFunction:
    """``f(z) -> (num_outputs, B)``: the outputs evaluated at the B columns of ``z``.

    Args:
        outputs: Scalar Expressions (or floats, or Variables).
        inputs: The Variables, in the row order of ``z``. Every variable of ``outputs`` must
            be among them.

    Raises:
        ValueError: if an output has a variable that is not an input.
        NotImplementedError: for an Expression kind without a numpy translation.
    """

    def __init__(self, outputs, inputs):
        self._inputs = list(inputs)
        self._row = {v.get_id(): i for i, v in enumerate(self._inputs)}
        self._memo: dict = {}
        self._lines: list = []
        results = [self._node(_as_expression(e)) for e in outputs]
        self._results = results
        body = [f"    {line}" for line in self._lines]
        body += [f"    out[{i}] = {name}" for i, name in enumerate(results)]
        self.source = "def _compiled(z, out):\n" + "\n".join(body or ["    pass"]) + "\n"
        # repr() of a float constant may be "inf" or "nan".
        namespace = {"np": np, "inf": math.inf, "nan": math.nan}
        exec(compile(self.source, "<NumpyFunction>", "exec"), namespace)  # noqa: S102
        self._function = namespace["_compiled"]
        self.num_inputs = len(self._inputs)
        self.num_outputs = len(results)

    _cache: "collections.OrderedDict[tuple, NumpyFunction]" = collections.OrderedDict()
    _cache_size = 16

    @classmethod
    def cached(cls, outputs, inputs) -> "NumpyFunction":
        """``NumpyFunction(outputs, inputs)``, or the one built earlier in this process from
        the same text: the outputs' ``to_string`` (every constant to full precision) and the
        inputs' names, in order. Inputs whose names repeat are not cached (the text would
        not tell them apart). The instance is immutable once built; sharing it is safe."""
        names = tuple(v.get_name() for v in inputs)
        if len(set(names)) != len(names):
            return cls(outputs, inputs)
        text = "\n".join(_as_expression(e).to_string() for e in outputs)
        key = (names, hashlib.sha256(text.encode()).hexdigest())
        function = cls._cache.get(key)
        if function is None:
            function = cls._cache[key] = cls(outputs, inputs)
            while len(cls._cache) > cls._cache_size:
                cls._cache.popitem(last=False)
        else:
            cls._cache.move_to_end(key)
        return function

    @property
    def num_operations(self) -> int:
        """Number of generated statements (unique non-leaf nodes)."""
        return len(self._lines)

    def __call__(self, z: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Evaluates every output at each column of ``z`` (shape (num_inputs, B)).

        Args:
            z: Input values, one row per input variable.
            out: Optional preallocated result of shape (num_outputs, B).

        Returns:
            The outputs, shape (num_outputs, B).
        """
        z = np.asarray(z, dtype=float)
        if z.ndim != 2 or z.shape[0] != self.num_inputs:
            raise ValueError(f"z must have shape ({self.num_inputs}, B), got {z.shape}")
        if out is None:
            out = np.empty((self.num_outputs, z.shape[1]))
        self._function(z, out)
        return out

    def inline(self, inputs, prefix: str) -> tuple[list, list]:
        """The generated statements with the inputs renamed, for pasting into other
        generated code (the MPC's step function evaluates the dynamics 4 times per step):
        ``z[i]`` becomes ``inputs[i]`` and each temporary ``tK`` becomes ``prefix`` + K.

        Returns:
            (statements, output expressions), both as source text; the statements use the
            ``np`` names of the generated source.
        """
        def rename(text):
            text = _INPUT.sub(lambda m: inputs[int(m.group(1))], text)
            return _TEMPORARY.sub(lambda m: f"{prefix}{m.group(1)}", text)

        return [rename(line) for line in self._lines], [rename(r) for r in self._results]

    # ---- code generation ----------------------------------------------------------------
    def _emit(self, key, code: str) -> str:
        name = self._memo.get(key)
        if name is None:
            name = f"t{len(self._lines)}"
            self._lines.append(f"{name} = {code}")
            self._memo[key] = name
        return name

    def _product(self, coefficient: float, factors) -> str:
        names = [self._node(f) for f in factors]
        if len(names) == 1:
            return names[0]
        return self._emit((ExpressionKind.Mul, (repr(1.0), *names)), " * ".join(names))

    def _sum(self, constant: float, terms) -> str:
        """c0 + sum c_i t_i with each coefficient folded into a + or - where it is +-1
        (one numpy operation fewer per such term than multiplying by -1.0)."""
        plus, minus, scaled = [], [], []
        for term in terms:
            coefficient, factors = 1.0, [term]
            if term.get_kind() == ExpressionKind.Mul:
                _, margs = term.Unapply()
                coefficient, factors = float(margs[0]), margs[1:]
            name = self._product(coefficient, factors)
            if coefficient == 1.0:
                plus.append(name)
            elif coefficient == -1.0:
                minus.append(name)
            else:
                scaled.append(f"{coefficient!r} * {name}")
        key = (ExpressionKind.Add, repr(constant), tuple(plus), tuple(minus), tuple(scaled))
        if key in self._memo:
            return self._memo[key]
        positive = plus + scaled
        if constant != 0.0:
            positive.insert(0, repr(constant))
        code = " + ".join(positive) if positive else f"-{minus[0]}"
        code += "".join(f" - {name}" for name in (minus if positive else minus[1:]))
        return self._emit(key, code)

    def _node(self, e: Expression) -> str:
        kind = e.get_kind()
        if kind == ExpressionKind.Constant:
            return repr(float(e.Evaluate()))
        if kind == ExpressionKind.Var:
            (var,) = list(e.GetVariables())
            row = self._row.get(var.get_id())
            if row is None:
                raise ValueError(f"variable {var} is not among the inputs")
            return f"z[{row}]"
        if kind not in _SUPPORTED:
            raise NotImplementedError(f"no numpy translation for {kind}: {e}")
        _, args = e.Unapply()
        if kind == ExpressionKind.Add:
            return self._sum(float(args[0]), args[1:])
        sub = [self._node(a) if isinstance(a, Expression) else repr(float(a)) for a in args]
        key = (kind, tuple(sub))
        if key in self._memo:
            return self._memo[key]
        if kind in _UNARY:
            code = f"{_UNARY[kind]}({sub[0]})"
        elif kind in _BINARY:
            code = f"{_BINARY[kind]}({sub[0]}, {sub[1]})"
        elif kind == ExpressionKind.Mul:
            # c * f1 * f2 * ...
            factors = sub[1:] if float(args[0]) == 1.0 else sub
            code = " * ".join(factors)
        elif kind == ExpressionKind.Div:
            code = f"{sub[0]} / {sub[1]}"
        else:  # ExpressionKind.Pow
            code = _power(sub[0], sub[1], args[1])
        return self._emit(key, code)


_INPUT = re.compile(r"\bz\[(\d+)\]")
_TEMPORARY = re.compile(r"\bt(\d+)\b")


class ScalarMath:
    """The numpy names the generated source uses, bound to their ``math`` counterparts."""

    sin, cos, tan = math.sin, math.cos, math.tan
    arcsin, arccos, arctan, arctan2 = math.asin, math.acos, math.atan, math.atan2
    sinh, cosh, tanh = math.sinh, math.cosh, math.tanh
    exp, log, sqrt, power = math.exp, math.log, math.sqrt, math.pow
    ceil, floor = math.ceil, math.floor
    abs, minimum, maximum = abs, min, max


def _power(base: str, exponent_code: str, exponent: Expression) -> str:
    if exponent.get_kind() == ExpressionKind.Constant:
        p = float(exponent.Evaluate())
        if p == 2.0:
            return f"{base} * {base}"
        if p == 0.5:
            return f"np.sqrt({base})"
        if p == -1.0:
            return f"1.0 / {base}"
    return f"np.power({base}, {exponent_code})"


def _as_expression(e) -> Expression:
    if isinstance(e, Expression):
        return e
    if isinstance(e, Variable):
        return Expression(e)
    return Expression(float(e))
