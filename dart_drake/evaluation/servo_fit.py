"""Identify the stations' tilt response: step tests and a second-order fit.

The MPC's object models describe the realised tilt as a second-order servo
theta'' = wn^2 (u - theta) - 2 zeta wn theta'. `fit_second_order` finds (wn, zeta) that
best reproduce a measured step response (least squares over a grid, refined); `python -m
dart_drake.evaluation.servo_fit` measures both stations and prints the fits that
``NominalModelConfig.servo_natural_frequency`` / ``servo_damping_ratio`` are set from.
"""

import dataclasses as dc
import math

import numpy as np
from pydrake.math import RollPitchYaw
from pydrake.systems.analysis import Simulator

from dart_drake.names import STATIONS
from dart_drake.scenario import Scenario


def second_order_step(t: np.ndarray, wn: float, zeta: float, amplitude: float = 1.0,
                      t0: float = 0.0) -> np.ndarray:
    """Step response of wn^2 / (s^2 + 2 zeta wn s + wn^2) to `amplitude` at t0."""
    tau = np.maximum(np.asarray(t, dtype=float) - t0, 0.0)
    if zeta < 1.0:
        wd = wn * math.sqrt(1 - zeta**2)
        y = 1 - np.exp(-zeta * wn * tau) * (np.cos(wd * tau)
                                            + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * tau))
    elif zeta == 1.0:
        y = 1 - (1 + wn * tau) * np.exp(-wn * tau)
    else:
        r = math.sqrt(zeta**2 - 1)
        s1, s2 = -wn * (zeta - r), -wn * (zeta + r)
        y = 1 + (s2 * np.exp(s1 * tau) - s1 * np.exp(s2 * tau)) / (s1 - s2)
    return amplitude * y


def fit_second_order(t, y, amplitude: float, t0: float = 0.0):
    """(wn, zeta, rms) minimising the RMS error to the measured step response y(t)."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    best = (None, None, math.inf)
    wns, zetas = np.linspace(3.0, 60.0, 115), np.linspace(0.3, 2.0, 69)
    for _ in range(3):
        for wn in wns:
            for zeta in zetas:
                rms = float(np.sqrt(np.mean((second_order_step(t, wn, zeta, amplitude, t0)
                                             - y) ** 2)))
                if rms < best[2]:
                    best = (float(wn), float(zeta), rms)
        dw, dz = wns[1] - wns[0], zetas[1] - zetas[0]
        wns = np.linspace(max(0.5, best[0] - dw), best[0] + dw, 21)
        zetas = np.linspace(max(0.05, best[1] - dz), best[1] + dz, 21)
    return best


def measure_tilt_step(scenario: Scenario, axis: int = 0, amplitude: float = 0.1,
                      t0: float = 0.1, seconds: float = 0.8):
    """Simulates a tilt step (axis 0 roll, 1 pitch) on ``scenario.station``.

    Returns:
        (t, theta): sample times and the tray's measured angle about that axis.
    """
    from dart_drake.station import MakeTrayStation
    s = dc.replace(scenario, object=dc.replace(scenario.object))
    diagram = MakeTrayStation(s)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    port = diagram.GetInputPort("tilt_command")
    dt = s.plant_config.time_step
    ts, ys = [], []
    command = np.zeros(2)
    port.FixValue(context, command)
    simulator.Initialize()
    n = int(round(seconds / dt))
    for k in range(1, n + 1):
        if k * dt > t0 and command[axis] == 0.0:
            command[axis] = amplitude
            port.FixValue(context, command)
        simulator.AdvanceTo(k * dt)
        rpy = RollPitchYaw(diagram.GetOutputPort("tray_pose").Eval(context).rotation())
        ts.append(k * dt)
        ys.append(rpy.roll_angle() if axis == 0 else rpy.pitch_angle())
    return np.array(ts), np.array(ys)


def main():  # pragma: no cover - a measurement script
    from dart_drake.scenario import LoadScenario
    base = LoadScenario("default")
    for station in STATIONS:
        for axis, name in ((0, "roll"), (1, "pitch")):
            s = dc.replace(base, station=station)
            t, y = measure_tilt_step(s, axis)
            wn, zeta, rms = fit_second_order(t, y, 0.1, t0=0.1)
            print(f"{station:>8s} {name:>5s}: wn {wn:6.2f} rad/s, zeta {zeta:4.2f}, "
                  f"rms {rms * 1e3:.2f} mrad")


if __name__ == "__main__":  # pragma: no cover
    main()
