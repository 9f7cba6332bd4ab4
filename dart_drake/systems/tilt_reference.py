"""Shaping of the commanded tray tilt into a smooth, limit-respecting reference.

Both stations pass the MPC's tilt command u = (roll, pitch) through the same shaper
before tracking it: a critically-damped-ish second-order filter (natural frequency wn,
damping ratio zeta) whose rate and acceleration are clipped. A step in u therefore never
asks the arms (or the gimbal) for an unbounded tilt acceleration. The MPC's servo model
(wn, zeta) describes what the station does, with these rate and acceleration limits as
soft saturations (`ObjectTrayModel.with_servo_limits`, ``model.servo_limits``).
"""

import dataclasses as dc

import numpy as np


@dc.dataclass
class TiltShaperConfig:
    """Attributes:
        wn: natural frequency of the reference filter (rad/s).
        zeta: damping ratio.
        rate_limit: |d theta_ref / dt| bound (rad/s).
        accel_limit: |d^2 theta_ref / dt^2| bound (rad/s^2).
        max_tilt: |theta_ref| bound (rad).
    """

    wn: float = 25.0
    zeta: float = 0.9
    rate_limit: float = 1.0
    accel_limit: float = 40.0
    max_tilt: float = 0.6


class TiltShaper:
    """A discrete second-order reference filter with rate/acceleration clipping.

    State: theta_ref (2) and its rate (2). `step(u)` advances one period `dt` with
    semi-implicit Euler: the acceleration is computed, clipped, integrated into the rate
    (clipped), which is integrated into the angle.
    """

    def __init__(self, config: TiltShaperConfig, dt: float):
        if dt <= 0:
            raise ValueError(f"dt must be > 0, got {dt!r}")
        self.config = config
        self.dt = dt

    def accel(self, theta: np.ndarray, rate: np.ndarray, u: np.ndarray) -> np.ndarray:
        c = self.config
        u = np.clip(u, -c.max_tilt, c.max_tilt)
        a = c.wn**2 * (u - theta) - 2.0 * c.zeta * c.wn * rate
        return np.clip(a, -c.accel_limit, c.accel_limit)

    def step(self, theta: np.ndarray, rate: np.ndarray, u: np.ndarray):
        """Returns (theta', rate', accel) after one period."""
        c = self.config
        a = self.accel(theta, rate, u)
        new_rate = np.clip(rate + self.dt * a, -c.rate_limit, c.rate_limit)
        a = (new_rate - rate) / self.dt
        return theta + self.dt * new_rate, new_rate, a

    def step_axis(self, theta: float, rate: float, u: float) -> tuple[float, float]:
        """`step` on one axis, in floats: (theta', rate'). The same operations in the same
        order (the same numbers); the gimbal's servo reference runs it at 500 Hz, where a
        numpy call on two entries costs more than the arithmetic."""
        c = self.config
        u = min(max(u, -c.max_tilt), c.max_tilt)
        a = c.wn**2 * (u - theta) - 2.0 * c.zeta * c.wn * rate
        a = min(max(a, -c.accel_limit), c.accel_limit)
        new_rate = min(max(rate + self.dt * a, -c.rate_limit), c.rate_limit)
        return theta + self.dt * new_rate, new_rate
