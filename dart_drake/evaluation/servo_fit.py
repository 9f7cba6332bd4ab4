"""Identify the stations' tilt response: step tests and a second-order fit.

The MPC's object models describe the realised tilt as a second-order servo
theta'' = wn^2 (u - theta) - 2 zeta wn theta'. `fit_second_order` finds (wn, zeta) that
best reproduce a measured step response (least squares over a grid, refined); `python -m
dart_drake.evaluation.servo_fit` measures both stations and prints the fits that
``NominalModelConfig.servo_natural_frequency`` / ``servo_damping_ratio`` are set from, and
how far the model's servo, linear and with the tilt shaper's limits
(``NominalModelConfig.servo_limits``), is from the stations on a pulse the shaper clips.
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
    return measure_tilt_response(scenario, axis, ((t0, amplitude),), seconds)


def measure_tilt_response(scenario: Scenario, axis: int, schedule, seconds: float):
    """Simulates ``scenario.station`` under a piecewise-constant command on one axis (0 roll,
    1 pitch): ``schedule`` rows (t, value), each holding from t on (0 before the first).

    Returns:
        (t, theta): sample times (every plant step) and the tray's measured angle.
    """
    from dart_drake.station import MakeTrayStation
    s = dc.replace(scenario, object=dc.replace(scenario.object))
    diagram = MakeTrayStation(s)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    port = diagram.GetInputPort("tilt_command")
    dt = s.plant_config.time_step
    ts, ys = [], []
    port.FixValue(context, np.zeros(2))
    simulator.Initialize()
    for k in range(1, int(round(seconds / dt)) + 1):
        command = np.zeros(2)
        command[axis] = command_at(schedule, k * dt - 0.5 * dt)
        port.FixValue(context, command)
        simulator.AdvanceTo(k * dt)
        rpy = RollPitchYaw(diagram.GetOutputPort("tray_pose").Eval(context).rotation())
        ts.append(k * dt)
        ys.append(rpy.roll_angle() if axis == 0 else rpy.pitch_angle())
    return np.array(ts), np.array(ys)


def command_at(schedule, t: float) -> float:
    """The value of the piecewise-constant ``schedule`` (rows (t, value)) at time t."""
    value = 0.0
    for start, v in schedule:
        if t >= start:
            value = v
    return value


def model_tilt_response(model, axis: int, schedule, seconds: float, dt: float = 0.05):
    """The tilt `model`'s servo predicts under ``schedule`` (as `measure_tilt_response`),
    integrated as the MPC's rollouts are: `ObjectTrayModel.discrete_step` (RK4) of dt with
    the command held over each step (the object, at rest at the tray's centre, does not
    act on the tilt).

    Returns:
        (t, theta) at the ends of the steps.
    """
    X, params, ts, ys = np.zeros(8), model.nominal_parameters(), [], []
    for k in range(int(round(seconds / dt))):
        u = np.zeros(2)
        u[axis] = command_at(schedule, k * dt + 0.5 * dt)
        X = np.asarray(model.discrete_step(X, u, params, dt, "rk4"), dtype=float)
        ts.append((k + 1) * dt)
        ys.append(X[4 + axis])
    return np.array(ts), np.array(ys)


#: The command `main` compares the servo models on: a 0.35 rad pulse held 0.4 s, then 0.15
#: rad (a break-away pulse and its release), steps the tilt shaper's rate limit clips.
PULSE_SCHEDULE = ((0.1, 0.35), (0.5, 0.15))


def servo_model_errors(scenario: Scenario, axis: int, schedule=PULSE_SCHEDULE,
                       seconds: float = 1.0) -> dict:
    """Max |measured - predicted| tilt (rad) on ``scenario.station`` under ``schedule``,
    for the MPC's model servo linear ("linear") and with the tilt shaper's limits
    ("limited", `ObjectTrayModel.with_servo_limits`), at the MPC's step and integrator."""
    from dart_drake.dynamics.physics import PhysicsModelConfig, PhysicsObjectTrayModel
    t, y = measure_tilt_response(scenario, axis, schedule, seconds)
    m = scenario.model
    linear = PhysicsObjectTrayModel(PhysicsModelConfig(
        servo_natural_frequency=m.servo_natural_frequency,
        servo_damping_ratio=m.servo_damping_ratio))
    limited = linear.with_servo_limits(scenario.tilt_shaper.rate_limit,
                                       scenario.tilt_shaper.accel_limit)
    errors = {}
    for name, model in (("linear", linear), ("limited", limited)):
        tm, ym = model_tilt_response(model, axis, schedule, seconds, scenario.mpc.time_step)
        errors[name] = float(np.max(np.abs(np.interp(tm, t, y) - ym)))
    return errors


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
    print("max tilt error of the MPC's servo model on a 0.35 rad pulse, then 0.15 rad "
          "(PULSE_SCHEDULE):")
    for station in STATIONS:
        for axis, name in ((0, "roll"), (1, "pitch")):
            e = servo_model_errors(dc.replace(base, station=station), axis)
            print(f"{station:>8s} {name:>5s}: linear {e['linear'] * 1e3:6.1f} mrad, "
                  f"with the shaper's limits {e['limited'] * 1e3:6.1f} mrad")


if __name__ == "__main__":  # pragma: no cover
    main()
