"""TiltShaper: the reference filter both stations use."""

import numpy as np
import pytest

from dart_drake.systems.tilt_reference import TiltShaper, TiltShaperConfig


def _step_response(config, u, seconds, dt=0.002):
    shaper = TiltShaper(config, dt)
    theta, rate = np.zeros(2), np.zeros(2)
    out = []
    for _ in range(int(seconds / dt)):
        theta, rate, accel = shaper.step(theta, rate, np.asarray(u))
        out.append((theta.copy(), rate.copy(), accel.copy()))
    return out


def test_step_respects_rate_and_accel_limits_and_converges():
    config = TiltShaperConfig(wn=25.0, zeta=0.9, rate_limit=1.0, accel_limit=20.0)
    out = _step_response(config, [0.4, -0.2], 1.5)
    rates = np.array([r for _, r, _ in out])
    accels = np.array([a for _, _, a in out])
    assert np.abs(rates).max() <= 1.0 + 1e-12
    assert np.abs(accels).max() <= 20.0 + 1e-9
    np.testing.assert_allclose(out[-1][0], [0.4, -0.2], atol=1e-4)


def test_unsaturated_response_matches_the_second_order_model():
    config = TiltShaperConfig(wn=10.0, zeta=1.0, rate_limit=100.0, accel_limit=1e6)
    dt = 1e-4
    out = _step_response(config, [0.01, 0.0], 0.3, dt=dt)
    t = 0.3
    # Critically damped step: 1 - (1 + wn t) exp(-wn t).
    expected = 0.01 * (1 - (1 + 10 * t) * np.exp(-10 * t))
    assert out[-1][0][0] == pytest.approx(expected, rel=2e-3)


def test_command_beyond_max_tilt_is_clipped():
    out = _step_response(TiltShaperConfig(max_tilt=0.3), [1.0, -1.0], 3.0)
    np.testing.assert_allclose(out[-1][0], [0.3, -0.3], atol=1e-6)


def test_bad_period():
    with pytest.raises(ValueError, match="dt"):
        TiltShaper(TiltShaperConfig(), 0.0)


def test_step_axis_gives_steps_numbers_bit_for_bit():
    config = TiltShaperConfig(wn=17.0, zeta=0.7, rate_limit=0.8, accel_limit=30.0,
                              max_tilt=0.4)
    shaper = TiltShaper(config, 0.002)
    rng = np.random.default_rng(3)
    clipped = {"u": 0, "accel": 0, "rate": 0}
    for _ in range(2000):
        # Ranges past each limit, so every clip is exercised.
        theta, rate, u = rng.uniform(-0.5, 0.5, 2), rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
        th, r, _ = shaper.step(theta, rate, u)
        for i in range(2):
            assert shaper.step_axis(theta[i], rate[i], u[i]) == (th[i], r[i])
        clipped["u"] += int(np.any(np.abs(u) > 0.4))
        clipped["rate"] += int(np.any(np.abs(r) == 0.8))
        accel = config.wn**2 * (np.clip(u, -0.4, 0.4) - theta) - 2 * 0.7 * 17.0 * rate
        clipped["accel"] += int(np.any(np.abs(accel) > 30.0))
    assert min(clipped.values()) > 100, clipped
