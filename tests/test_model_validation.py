"""Model validation: the PMPC model's 0.5 s predictions against the gimbal station.

Open-loop tilt sequences drive the gimbal station (1 kg objects, mu 0.1, SAP point contact,
2 ms). The commands are what the MPC could send: piecewise constant on its 0.05 s grid,
within its bounds (|u| <= 0.6 rad, |du| <= 0.05 rad per step, the tilt shaper's 1 rad/s):
one-period sine bursts (accelerate, then brake: the object moves a few cm and stops),
first one way and then back, on pitch, on roll, and on both axes a quarter period apart.
From the measured state at every other knot the model is integrated exactly as the MPC
does (RK4, dt 0.05 s, the MPC's step parameters ``parameters_for_step``), holding the
commanded tilt, and its p_TO is compared with the measured one at the next 10 knots.

Measured worst error over a 0.5 s window (every window, all three sequences; pydrake
1.51.1), with the bound asserted:

    shape      motion                    max error   median   bound
    cube       slides on x and y         16.1 mm      7-9 mm   25 mm
    cylinder   slides on x (pitch)       14.7 mm      8-9 mm   25 mm
    cylinder   rolls on y (roll only)     0.42 mm     0.2 mm    1 mm
    sphere     rolls on x and y           3.7 mm      1.7 mm    6 mm
    sphere     rolls on y (roll only)     0.46 mm     0.2 mm    1 mm

(the objects move 3-9 cm). Rolling is predicted to half a millimetre where the model's tilt
servo (wn 25 rad/s, zeta 0.9) matches the gimbal's roll axis (24.6, 0.88); on pitch the
gimbal is slower (16.5, 0.68), which costs the sphere ~3 mm. Sliding is the weak part: the
friction is smoothed over eps = mu g dt / 2 = 0.025 m/s so that the 0.05 s RK4 step stays
stable, so the model starts sliding from rest at once while the plant sticks until tan(tilt)
exceeds mu (with the nominal eps 0.02 and 2 ms steps the error is still 10-12 mm). The
bounds keep ~50% margin over the measurement for run-to-run and version changes, yet fail
for a wrong sign, frame, gravity component or rolling factor (a sphere modelled as sliding
accelerates 40% too fast: ~1-2 cm off over a window).
"""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from dart_drake.controllers import MakeMpcModel
from dart_drake.scenario import LoadScenario
from dart_drake.station import MakeTrayStation
from dart_drake.systems.object_state import ObjectStateEstimator, ObjectStateEstimatorConfig

DT = 0.05  # the MPC's step (default.yaml)
WINDOW_STEPS = 10  # 0.5 s
PLANT_DT = 0.002
#: (roll, pitch) burst amplitudes, rad: sliding needs tan(tilt) > mu; rolling objects are
#: fast (5/7 g and 2/3 g sin(tilt)), so smaller tilts keep them on the tray.
AMPLITUDE = {"cube": (0.15, 0.15), "cylinder": (0.06, 0.15), "sphere": (0.06, 0.06)}
#: Bound on the worst 0.5 s prediction error, m (module docstring).
BOUND = {"cube": 0.025, "cylinder": 0.025, "sphere": 0.006}
ROLLING_ON_Y_BOUND = 0.001


def _burst(t, t0, period=1.0):
    """One period of a sine starting at t0, zero elsewhere."""
    inside = (t >= t0) & (t < t0 + period)
    return np.where(inside, np.sin(2 * np.pi * (t - t0) / period), 0.0)


def tilt_sequences(shape: str, duration: float = 3.0):
    """The commanded (roll, pitch) on the 0.05 s grid, per sequence name."""
    t = np.arange(0.0, duration + DT / 2, DT)
    roll, pitch = AMPLITUDE[shape]
    there_and_back = _burst(t, 0.1) - _burst(t, 1.6)
    shifted = _burst(t, 0.35) - _burst(t, 1.85)
    zero = np.zeros_like(t)
    return t, {"pitch": np.c_[zero, pitch * there_and_back],
               "roll": np.c_[roll * there_and_back, zero],
               "both": np.c_[roll * there_and_back, pitch * shifted]}


def _scenario(shape: str):
    s = LoadScenario("default")
    s.station = "gimbal"
    s.object.shape = shape
    s.object.size = 0.05 if shape == "cube" else 0.025
    s.object.mass, s.object.friction = 1.0, 0.1
    return s


def simulate(scenario, t, U) -> np.ndarray:
    """The estimator's X at every plant step while the station follows U (zero-order hold)."""
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeTrayStation(scenario))
    estimator = builder.AddNamedSystem(
        "estimator", ObjectStateEstimator(ObjectStateEstimatorConfig(period=PLANT_DT)))
    for name in ("tray_pose", "tray_spatial_velocity", "object_pose", "object_spatial_velocity"):
        builder.Connect(station.GetOutputPort(name), estimator.GetInputPort(name))
    command = builder.AddNamedSystem(
        "command", TrajectorySource(PiecewisePolynomial.ZeroOrderHold(t, U.T)))
    builder.Connect(command.get_output_port(), station.GetInputPort("tilt_command"))
    logger = LogVectorOutput(estimator.GetOutputPort("object_state"), builder, PLANT_DT)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(t[-1])
    return logger.FindLog(simulator.get_context()).data().T


def prediction_errors(model, X_log: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Worst |p_TO predicted - measured| over each 0.5 s window, windows every 0.1 s."""
    params = model.parameters_for_step(model.nominal_parameters(), DT, "rk4")
    per_knot = int(round(DT / PLANT_DT))
    errors = []
    for j0 in range(0, len(U) - WINDOW_STEPS - 1, 2):
        X = X_log[j0 * per_knot].copy()
        worst = 0.0
        for j in range(WINDOW_STEPS):
            X = model.discrete_step(X, U[j0 + j], params, DT, "rk4")
            measured = X_log[(j0 + j + 1) * per_knot]
            worst = max(worst, float(np.linalg.norm(X[:2] - measured[:2])))
        errors.append(worst)
    return np.array(errors)


@pytest.mark.parametrize("shape", ["cube", "cylinder", "sphere"])
def test_model_predicts_the_gimbal_station(shape):
    scenario = _scenario(shape)
    assert scenario.mpc.time_step == DT
    model = MakeMpcModel(scenario, "pmpc")
    t, sequences = tilt_sequences(shape)
    worst = {}
    for name, U in sequences.items():
        X_log = simulate(scenario, t, U)
        travel = np.abs(X_log[:, :2]).max()
        # A valid experiment: the object moved, and stayed well on the tray.
        assert 0.02 < travel < 0.1, (name, travel)
        worst[name] = prediction_errors(model, X_log, U).max()
    assert max(worst.values()) <= BOUND[shape], worst
    if shape != "cube":
        # Rolling across the roll axis, whose servo the model matches.
        assert worst["roll"] <= ROLLING_ON_Y_BOUND, worst
