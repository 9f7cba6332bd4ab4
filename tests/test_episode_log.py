"""`EpisodeLog.thinned` and `reproducible_arrays`: what archived and compared logs keep."""

import numpy as np
import pytest

from dart_drake.episode import EpisodeLog
from dart_drake.scenario import ConfigError


def _log(n: int, dt: float = 0.002) -> EpisodeLog:
    t = dt * np.arange(n)
    ramp = np.arange(n, dtype=float)[:, None]
    return EpisodeLog(
        t=t, object_state=ramp * np.arange(1, 9)[None, :], goal=np.array([0.1, -0.05]),
        u=ramp * [1.0, -1.0], tilt=ramp * [2.0, 3.0], tau=np.ones((n, 14)),
        mpc_status=np.ones((n, 5)), parameters=ramp * np.full(6, 0.1), status="dropped",
        reason="left the tray", method="rmpc", station="dual_arm", wall_time_s=3.5,
        scenario_yaml="seed: 4\n", goals=np.tile([0.1, -0.05], (n, 1)),
        true_object_state=np.zeros((n, 0)), qp_status=np.ones((n, 4)),
        weld_gap=ramp * [1e-6, 2e-6], identifier=ramp * np.arange(7),
        object_heading=ramp * 1e-3)


def test_thinned_keeps_every_kth_sample_and_the_last_of_the_report_signals():
    log = _log(1003)  # 2.004 s at 500 Hz: the last sample is not on the 10 Hz grid
    thin = log.thinned(10.0)
    keep = list(range(0, 1003, 50)) + [1002]
    assert len(thin.t) == len(keep)
    np.testing.assert_allclose(thin.t, log.t[keep], rtol=1e-6)
    for name in EpisodeLog.THIN_SIGNALS:
        full = getattr(log, name)
        np.testing.assert_allclose(getattr(thin, name), full[keep] if len(full) else full,
                                   rtol=1e-6, err_msg=name)
        assert getattr(thin, name).dtype == np.float32
    for name in ("tau", "mpc_status", "qp_status"):
        assert getattr(thin, name).shape == (len(keep), 0), name
    assert (thin.status, thin.reason, thin.method, thin.station, thin.wall_time_s,
            thin.scenario_yaml) == ("dropped", "left the tray", "rmpc", "dual_arm", 3.5,
                                    "seed: 4\n")
    np.testing.assert_allclose(thin.goal, [0.1, -0.05], rtol=1e-6)


def test_thinned_log_round_trips_and_a_rate_above_the_plant_rate_keeps_everything(tmp_path):
    log = _log(11)
    same = log.thinned(1e4)
    assert len(same.t) == 11
    same.save(tmp_path / "thin.npz")
    back = EpisodeLog.load(tmp_path / "thin.npz")
    np.testing.assert_array_equal(back.object_state, same.object_state)
    np.testing.assert_array_equal(back.object_heading, same.object_heading)
    assert back.tau.shape == (11, 0) and back.fault_counts()["mpc_failures"] == 0


@pytest.mark.parametrize("rate", [0.0, -5.0, float("nan"), float("inf")])
def test_thinned_rejects_a_bad_rate(rate):
    with pytest.raises(ConfigError, match="log rate"):
        _log(5).thinned(rate)


def test_reproducible_arrays_zero_only_the_solve_times_and_copy():
    log = _log(4)
    log.mpc_status[:, 1] = [3.0, 4.0, 5.0, 6.0]  # solve times (ms)
    log.qp_status[:, 1] = 0.2
    arrays = log.reproducible_arrays()
    assert set(arrays) == {"t", "object_state", "goal", "u", "tilt", "tau", "mpc_status",
                           "parameters", "goals", "true_object_state", "qp_status",
                           "weld_gap", "identifier", "object_heading"}
    np.testing.assert_array_equal(arrays["mpc_status"][:, 1], 0.0)
    np.testing.assert_array_equal(arrays["qp_status"][:, 1], 0.0)
    np.testing.assert_array_equal(np.delete(arrays["mpc_status"], 1, axis=1), 1.0)
    np.testing.assert_array_equal(arrays["object_state"], log.object_state)
    assert log.mpc_status[0, 1] == 3.0  # The log itself is untouched.
    arrays["u"][0] = 99.0
    assert log.u[0, 0] == 0.0


def test_fault_counts_read_the_qp_status_by_field_and_code():
    from dart_drake.systems import impedance_qp as qp
    log = _log(6)
    # Six samples of three QP steps (the status is held between steps): ok, a rejected
    # command (the reference held), a gravity hold.
    codes = [qp.STATUS_OK, qp.STATUS_OK, qp.STATUS_FALLBACK, qp.STATUS_FALLBACK,
             qp.STATUS_SAFE, qp.STATUS_SAFE]
    status = np.zeros((6, len(qp.STATUS_FIELDS)))
    status[:, qp.status_index("status_code")] = codes
    status[:, qp.status_index("steps")] = [1, 1, 2, 2, 3, 3]
    log.qp_status = status
    counts = log.fault_counts()
    assert (counts["qp_failures"], counts["qp_rejected_commands"]) == (1, 1)


def test_the_identifier_is_logged_beside_the_parameters_it_plans_with():
    """RMPC's friction identifier (and LMPC's, which its policy observes) is logged; the
    summary gives its final estimate; PMPC has none."""
    import dataclasses as dc

    from dart_drake.episode import episode_summary, run_episode
    from dart_drake.scenario import LoadScenario, ScenarioOverlay
    from dart_drake.systems.friction_rls import DIAGNOSTIC_NAMES

    scenario = LoadScenario("default", scenario_text=[ScenarioOverlay(
        {"station": "gimbal", "duration": 0.6, "model": {"protocol": "paper"},
         "object": {"shape": "cube", "mass": 1.0, "friction": 0.05}, "goal": [0.08, 0.06]})])
    assert scenario.friction_rls.enabled and scenario.ppo_adapter.identifier
    for method in ("rmpc", "lmpc"):
        log = run_episode(dc.replace(scenario), method)
        assert log.identifier.shape == (len(log.t), len(DIAGNOSTIC_NAMES)), method
        summary = episode_summary(log)
        final = dict(zip(DIAGNOSTIC_NAMES, log.identifier[-1]))
        assert summary["identifier_mu_estimate"] == final["mu_estimate"]
        assert summary["identifier_mu_planned"] == final["mu_planned"]
        assert summary["identifier_mu_std"] == final["mu_std"] > 0
        # The object slid towards its goal: the estimate has moved off the nominal 0.1.
        assert final["num_updates"] > 0 and final["mu_estimate"] < 0.09, method
        if method == "rmpc":  # RMPC plans with exactly the identifier's planned mu
            np.testing.assert_array_equal(log.parameters[:, 0], log.identifier[:, 3])
        thin = log.thinned(10.0)
        assert thin.identifier.shape == (len(thin.t), len(DIAGNOSTIC_NAMES))
    log = run_episode(dc.replace(scenario), "pmpc")
    assert log.identifier.shape == (len(log.t), 0)
    assert "identifier_mu_estimate" not in episode_summary(log)
