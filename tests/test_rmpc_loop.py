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

from dart_drake.closed_loop import episode_summary, run_episode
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


def _ess(log):
    """Steady-state error, infinite for an episode that lost the object."""
    if log.status != "ok":
        return np.inf
    return episode_summary(log)["steady_state_error_m"]


@pytest.mark.parametrize("shape", ["cube", "cylinder", "sphere"])
def test_rmpc_with_friction_wrong_by_2x_reaches_the_goal_and_beats_pmpc(shape):
    scenario = _scenario(shape)
    rmpc = run_episode(scenario, "rmpc")
    assert rmpc.status == "ok", rmpc.reason
    rmpc_ess = _ess(rmpc)
    assert rmpc_ess <= 5e-3, episode_summary(rmpc)
    # The RLS actually identified something (z moved off its nominal 0) and stayed bounded.
    z = rmpc.parameters[-1]
    assert np.all(np.isfinite(z)) and np.any(np.abs(z) > 1e-3)
    pmpc_ess = _ess(run_episode(scenario, "pmpc"))
    if shape == "sphere":
        assert rmpc_ess <= pmpc_ess + 1e-3
    else:
        assert rmpc_ess < pmpc_ess
