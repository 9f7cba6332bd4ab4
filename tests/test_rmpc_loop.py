"""RMPC in the closed loop: the RLS fixes a nominal model whose friction is wrong by 2x.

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


def _scenario(shape, friction_scale=2.0, duration=6.0):
    s = LoadScenario("default")
    s.station = "gimbal"
    s.object.shape = shape
    s.object.size = 0.05 if shape == "cube" else 0.025
    s.goal = [0.1, 0.0]
    s.duration = duration
    s.model.friction_scale = friction_scale
    return s


@pytest.mark.parametrize("shape", ["cube", "cylinder", "sphere"])
def test_rmpc_with_friction_wrong_by_2x_reaches_the_goal_and_beats_pmpc(shape):
    scenario = _scenario(shape)
    rmpc = run_replicas(scenario, "rmpc")
    check_bound(rmpc, ess, 5e-3, "RMPC e_ss")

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
