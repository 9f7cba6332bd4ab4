"""cross3: the plant-rate cross product gives np.cross's numbers exactly."""

import numpy as np

from dart_drake.systems.vector3 import cross3


def test_cross3_equals_np_cross_bit_for_bit():
    rng = np.random.default_rng(0)
    for _ in range(200):
        a, b = rng.normal(size=3) * 10.0 ** rng.integers(-6, 6), rng.normal(size=3)
        np.testing.assert_array_equal(cross3(a, b), np.cross(a, b))
    np.testing.assert_array_equal(cross3(np.array([1.0, 0, 0]), np.array([0, 1.0, 0])),
                                  [0.0, 0.0, 1.0])
