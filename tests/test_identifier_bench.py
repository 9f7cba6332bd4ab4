"""`bench identifier` and the episode observer it runs: the friction identifier's reading
beside what the simulated contact did."""

import numpy as np
import pytest

from dart_drake.closed_loop import MakeClosedLoop
from dart_drake.episode import run_episode
from dart_drake.evaluation.benchmarks import SlidingContactFriction, bench_identifier
from dart_drake.scenario import LoadScenario


def _gimbal(**values):
    text = ", ".join(f"{k}: {v}" for k, v in {"station": "gimbal", **values}.items())
    return LoadScenario("default", scenario_text="{" + text + "}")


def test_an_observer_sees_every_step_and_changes_nothing():
    scenario = _gimbal(duration=0.2)
    times = []
    observed = run_episode(scenario, "pmpc",
                           observer=lambda context: times.append(context.get_time()))
    plain = run_episode(scenario, "pmpc")
    np.testing.assert_array_equal(observed.object_state, plain.object_state)
    np.testing.assert_array_equal(observed.u, plain.u)
    assert len(times) >= 100 and times == sorted(times)
    assert times[-1] == pytest.approx(0.2)


def test_on_the_gimbal_the_contact_is_coulombs_and_the_setting_changes_nothing():
    """The gimbal's tray origin is fixed: the tray's acceleration is zero, so both settings
    read the same; its contact brakes a sliding object with mu times the normal force."""
    result = bench_identifier(_gimbal(), goals=1, seconds=1.5, cases=(("cube", 1.0, 0.2),))
    assert result["on_kept"] == result["off_kept"] == result["episodes_per_setting"] == 1
    for name in ("estimate_mean_relative_error", "contact_friction_per_mu",
                 "contact_friction_per_mu_breakaway",
                 "estimate_per_contact_mean_relative_error"):
        assert result[f"on_{name}"] == result[f"off_{name}"]
    assert result["on_contact_friction_per_mu"] == pytest.approx(1.0, abs=0.02)
    assert result["on_contact_friction_per_mu_breakaway"] == pytest.approx(1.0, abs=0.05)
    assert abs(result["on_estimate_mean_relative_error"]) <= 0.1
    assert result["on_estimate_max_abs_relative_error"] == pytest.approx(
        abs(result["on_estimate_mean_relative_error"]))
    assert result["on_estimate_within_25pct"] == 1.0


def test_the_contact_observer_counts_only_sliding_steps():
    scenario = _gimbal(duration=0.3, object="{shape: cube, friction: 0.2}")
    loop = MakeClosedLoop(scenario, "pmpc")
    never = SlidingContactFriction(loop, min_speed=10.0)  # nothing slides at 10 m/s
    run_episode(scenario, "pmpc", loop=loop, observer=never)
    assert never.samples == 0 and np.isnan(never.per_mu(0.2))


def test_the_contact_observer_counts_only_the_steps_in_its_window():
    """A window over the whole episode sums what no window sums; one after it sums
    nothing; one over part of it sums part of the sliding steps."""
    scenario = _gimbal(duration=0.6, goal="[0.1, 0.0]", object="{shape: cube, friction: 0.2}")
    loop = MakeClosedLoop(scenario, "pmpc")
    observers = {"all": SlidingContactFriction(loop),
                 "whole": SlidingContactFriction(loop, window=(0.0, 0.6)),
                 "after": SlidingContactFriction(loop, window=(1.0, 2.0)),
                 "part": SlidingContactFriction(loop, window=(0.3, 0.6))}
    run_episode(scenario, "pmpc", loop=loop,
                observer=lambda context: [o(context) for o in observers.values()])
    every, whole = observers["all"], observers["whole"]
    assert every.samples > 0
    assert (whole.samples, whole.normal, whole.tangential) == (
        every.samples, every.normal, every.tangential)
    assert observers["after"].samples == 0
    assert 0 < observers["part"].samples < every.samples


def test_the_contact_observer_splits_off_the_slides_from_rest():
    """The slides within `breakaway_age` of the object's last rest are a part of all
    slides: with an age longer than the episode they are all of them, sum for sum; with
    age 0 none (a slipping step is not at rest); in between, part, with a per-mu figure
    that is a ratio of those sums."""
    scenario = _gimbal(duration=0.6, goal="[0.1, 0.0]", object="{shape: cube, friction: 0.2}")
    loop = MakeClosedLoop(scenario, "pmpc")
    observers = {age: SlidingContactFriction(loop, breakaway_age=age)
                 for age in (10.0, 0.0, 0.1)}
    run_episode(scenario, "pmpc", loop=loop,
                observer=lambda context: [o(context) for o in observers.values()])
    every, none, part = observers[10.0], observers[0.0], observers[0.1]
    assert every.samples > 0
    assert (every.breakaway_samples, every.breakaway_normal, every.breakaway_tangential) == (
        every.samples, every.normal, every.tangential)
    assert every.per_mu_breakaway(0.2) == every.per_mu(0.2)
    assert none.breakaway_samples == 0 and np.isnan(none.per_mu_breakaway(0.2))
    assert 0 < part.breakaway_samples < part.samples == every.samples
    assert 0 < part.breakaway_normal < part.normal
    assert part.per_mu_breakaway(0.2) == pytest.approx(
        part.breakaway_tangential / (0.2 * part.breakaway_normal), rel=1e-12)
