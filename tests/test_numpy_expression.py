"""Tests of dart_drake.systems.numpy_expression: compiled Expressions against Drake's own."""

import numpy as np
import pytest
from pydrake.symbolic import (
    Expression,
    Variable,
    atan2,
    cos,
    exp,
    if_then_else,
    log,
    sin,
    sqrt,
    tan,
    tanh,
)
from pydrake.symbolic import abs as sym_abs
from pydrake.symbolic import max as sym_max
from pydrake.symbolic import min as sym_min
from pydrake.symbolic import pow as sym_pow

from dart_drake.systems.numpy_expression import NumpyFunction

x, y, z = Variable("x"), Variable("y"), Variable("z")


def drake_values(outputs, inputs, points):
    """Drake's evaluation of each output at each column of points."""
    result = np.empty((len(outputs), points.shape[1]))
    for j in range(points.shape[1]):
        env = {v: points[i, j] for i, v in enumerate(inputs)}
        for i, e in enumerate(outputs):
            result[i, j] = (e if isinstance(e, Expression) else Expression(e)).Evaluate(env)
    return result


def test_every_supported_kind_matches_drake():
    outputs = [
        3.0 + 2.0 * x - y + 0.5 * x * y - x * y * z,     # sums with +-1 and other coefficients
        sin(x) * cos(y) + tan(0.3 * z) - tanh(x / y),
        exp(-z * z) + log(1.5 + x * x) + sqrt(2.0 + y),
        sym_abs(x - y) + atan2(y, x) + sym_min(x, z) - sym_max(y, z),
        sym_pow(x, 2) + sym_pow(2.0 + y, 0.5) + sym_pow(2.0 + z, -1) + sym_pow(2.0 + x, 1.7),
        sym_pow(2.0 + x, y),                              # non-constant exponent
        Expression(x),                                    # a bare variable
        Expression(4.0),                                  # a constant (broadcast)
        -y,                                               # a lone negated term
    ]
    inputs = [x, y, z]
    points = np.random.default_rng(0).uniform(-0.9, 0.9, size=(3, 50))
    f = NumpyFunction(outputs, inputs)
    np.testing.assert_allclose(f(points), drake_values(outputs, inputs, points),
                               rtol=1e-13, atol=1e-13)
    assert f.num_inputs == 3 and f.num_outputs == len(outputs)


def test_common_subexpressions_are_computed_once():
    s = sin(x + y)
    f = NumpyFunction([s * s + 2.0 * s, s * z], [x, y, z])
    # x + y, sin(.), s * s, the sum, s * z.
    assert f.num_operations == 5, f.source
    assert f.source.count("np.sin") == 1


def test_preallocated_output_and_shape_checks():
    f = NumpyFunction([x + y, x * y], [x, y])
    out = np.empty((2, 3))
    result = f(np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]), out)
    assert result is out
    np.testing.assert_array_equal(out, [[5, 7, 9], [4, 10, 18]])
    with pytest.raises(ValueError, match=r"shape \(2, B\)"):
        f(np.zeros((3, 4)))


def test_unknown_variable_and_unsupported_kind_are_rejected():
    with pytest.raises(ValueError, match="not among the inputs"):
        NumpyFunction([x + z], [x, y])
    with pytest.raises(NotImplementedError, match="IfThenElse"):
        NumpyFunction([if_then_else(x > y, x, y)], [x, y])


def test_cached_shares_one_function_per_text_and_tells_constants_apart():
    def build(scale):
        x, y = Variable("x"), Variable("y")  # new Variables, the same names
        return NumpyFunction.cached([scale * x * sin(y), x + y], [x, y])

    first = build(0.1 + 0.2)
    assert build(0.1 + 0.2) is first
    # 0.30000000000000004 and 0.3 differ in the last digit of the text only.
    other = build(0.3)
    assert other is not first
    z = np.array([[2.0], [1.0]])
    np.testing.assert_array_equal(other(z)[0], 0.3 * 2.0 * np.sin(1.0))
    np.testing.assert_array_equal(first(z)[0], (0.1 + 0.2) * 2.0 * np.sin(1.0))
    # The order of the inputs is part of the key.
    x, y = Variable("x"), Variable("y")
    swapped = NumpyFunction.cached([(0.1 + 0.2) * x * sin(y), x + y], [y, x])
    assert swapped is not first
    np.testing.assert_array_equal(swapped(z[::-1])[0], first(z)[0])
    # Two inputs with one name: their text cannot tell them apart, so nothing is shared.
    a, b = Variable("v"), Variable("v")
    assert NumpyFunction.cached([a - b], [a, b]) is not NumpyFunction.cached([a - b], [a, b])
