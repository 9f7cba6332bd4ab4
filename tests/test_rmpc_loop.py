"""RMPC in the closed loop: the RLS fixes a nominal model whose friction is wrong by 2x.

The first test is the paper's estimator (the residual RLS, ``friction_rls.enabled: false``);
the last one the default, which identifies the physics model's friction (docs/rmpc.md).

Measured on the gimbal station (1 kg, true mu 0.1, the model's mu 0.2, goal 0.1 m, 6 s):
PMPC plans a 0.35 rad tilt for an object it believes sticks twice as hard, the object
overshoots and leaves the tray after ~0.8 s (cube and cylinder); RMPC's residual learns the
friction deficit during that first slide and stops the object at the goal (with default.yaml's
rls.p0 0.1: cube 3.9 mm, cylinder 1.7 mm, sphere 0.06 mm; with the former p0 1e3: 0.5-1, ~1,
~1 mm, but that p0 lost 15 of 51 objects on the dual-arm sweep). The sphere rolls without
slipping, so friction does not enter its model at all: there the two methods plan on the same
model and RMPC must only not be worse than PMPC by more than a millimetre.
"""

import numpy as np
import pytest
from replicas import check_bound, check_each, ess, run_replicas

from dart_drake.scenario import LoadScenario


def _scenario(shape, friction_scale=2.0, duration=6.0, residual=True):
    s = LoadScenario("default")
    s.friction_rls.enabled = not residual  # the paper's residual RLS, or the friction RLS
    s.station = "gimbal"
    s.object.shape = shape
    s.object.size = 0.05 if shape == "cube" else 0.025
    s.goal = [0.1, 0.0]
    s.duration = duration
    s.model.friction_scale = friction_scale
    return s


@pytest.mark.parametrize("shape", ["cube", "cylinder", "sphere"])
def test_rmpc_with_friction_wrong_by_2x_reaches_the_goal_and_beats_pmpc(shape):
    # The residual corrects a Coulomb level, not a stiction threshold: held near the goal,
    # its model predicts a creep the object does not make, and the RLS, which learns from
    # motion, does not correct it at rest. The cube then stops a few mm short, and its
    # command can chatter there (docs/rmpc.md: 0.3-6.3 mm and 1.2 rad/s across replicas,
    # rollout backends and BLAS kernels), so its bound is the success radius, 1 cm. The
    # cylinder slips along its axis against the same stiction: on the lagged contact it
    # ended at 0.42-2.83 mm in five of six replicas and BLAS kernels, and at 5.13 mm,
    # chattering at 1.02 rad/s, in the sixth (Sandybridge, replica 2), so its bound is 1 cm
    # too. The default estimator's tests below hold the cube to 5 mm.
    scenario = _scenario(shape)
    rmpc = run_replicas(scenario, "rmpc")
    check_bound(rmpc, ess, 5e-3 if shape == "sphere" else 1e-2, "RMPC e_ss")

    def identified(run):
        # The RLS actually identified something (z moved off its nominal 0), stayed bounded.
        z = run.log.parameters[-1]
        assert np.all(np.isfinite(z)) and np.any(np.abs(z) > 1e-3), z

    check_each(rmpc, identified)
    # Against PMPC on the same replica (a lost object counts as infinite error).
    pmpc = {run.replica: ess(run) for run in run_replicas(scenario, "pmpc")}

    def margin(run):
        return ess(run) - pmpc[run.replica]

    if shape == "sphere":
        check_bound(rmpc, margin, 1e-3, "RMPC e_ss - PMPC e_ss")
    else:
        check_bound(rmpc, margin, 0.0, "RMPC e_ss - PMPC e_ss", strict=True)


# ---- RMPC identifying the physics model's friction (friction_rls.enabled) --------------
def _friction_scenario(shape, true_mu, model_mu, duration=6.0):
    s = _scenario(shape, friction_scale=1.0, duration=duration, residual=False)
    s.object.friction = true_mu
    s.model.friction = model_mu
    return s


def _identified_mu(run):
    return float(run.log.parameters[-1][0])  # the physics model's mu is its first entry


@pytest.mark.parametrize("true_mu, model_mu", [(0.2, 0.1), (0.1, 0.2)],
                         ids=["stickier_than_nominal", "friction_wrong_by_2x"])
def test_friction_rmpc_identifies_the_friction_and_reaches_the_goal(true_mu, model_mu):
    # The paper's premise on the gimbal: a cube whose friction the MPC is not given (the
    # nominal 0.1 for a 0.2 object, and the 2x error of the test above) reaches the goal,
    # and the friction the MPC ends up planning with is the object's within 25 %.
    # Measured (2.2-3.1 mm for the 0.2 cube across the replicas and BLAS kernels): stiction
    # stops it a few mm short, within 5 mm.
    runs = run_replicas(_friction_scenario("cube", true_mu, model_mu), "rmpc")
    check_bound(runs, ess, 5e-3, "friction RMPC e_ss")
    check_bound(runs, lambda run: abs(_identified_mu(run) / true_mu - 1.0), 0.25,
                "relative error of the identified mu", scale=1e2, unit="%")
