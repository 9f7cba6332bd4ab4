"""FrictionRlsEstimator on its own: synthetic sliding and holding samples with exact answers."""

import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.math import RollPitchYaw

from dart_drake.dynamics.base import vector_in_tray
from dart_drake.dynamics.physics import (
    PhysicsModelConfig,
    PhysicsObjectTrayModel,
    effective_gravity,
)
from dart_drake.systems.friction_rls import (
    DIAGNOSTIC_NAMES,
    FrictionRlsConfig,
    FrictionRlsEstimator,
    friction_samples,
    hold_bound,
    hold_drive,
    tray_acceleration_in_tray,
)

DT = 0.002
MU_TRUE = 0.2


def _model(shape="cube", mu=0.1):
    return PhysicsObjectTrayModel(PhysicsModelConfig(shape=shape, friction=mu))


def _sliding_pair(model, v, mu=MU_TRUE, roll=0.05, pitch=-0.08):
    """(X_prev, X, u) one period apart: the object slides at velocity v on a tray held at
    (roll, pitch), accelerating exactly as Coulomb friction mu (isotropic) makes it."""
    X_prev = np.array([0.02, -0.01, v[0], v[1], roll, pitch, 0.0, 0.0])
    u = np.array([roll, pitch])  # The servo's rest command: no tilt acceleration.
    g_eff, _, _ = effective_gravity(model, model.config, X_prev, u)
    n = -g_eff[2]
    v = np.asarray(v, dtype=float)
    B = model.config.viscous_damping
    a = np.array(g_eff[:2]) - B * v - mu * n * v / np.linalg.norm(v)
    X = X_prev.copy()
    X[2:4] = v + a * DT
    return X_prev, X, u, n


def _step(estimator, context, X, u):
    """One forced update of the estimator at state X under command u."""
    estimator.get_input_port(0).FixValue(context, X)
    estimator.get_input_port(1).FixValue(context, u)
    new = estimator.AllocateDiscreteVariables()
    estimator.CalcForcedDiscreteVariableUpdate(context, new)
    context.SetDiscreteState(new)


def _feed(estimator, pairs, context=None):
    """Feeds each (X_prev, X, u) as one period: a non-finite sample first re-primes the
    estimator, so consecutive pairs are not differenced with each other."""
    context = context or estimator.CreateDefaultContext()
    nan = np.full(8, np.nan)
    for X_prev, X, u in pairs:
        _step(estimator, context, nan, u)
        _step(estimator, context, X_prev, u)
        _step(estimator, context, X, u)
    return context


def _diagnostics(estimator, context):
    return dict(zip(DIAGNOSTIC_NAMES,
                    estimator.GetOutputPort("diagnostics").Eval(context), strict=True))


def test_config_round_trips_and_bad_fields_are_named():
    c = FrictionRlsConfig(enabled=True, caution=0.5)
    assert yaml_load_typed(schema=FrictionRlsConfig, data=yaml_dump_typed(c)) == c
    for field, value in [("forgetting", 0.0), ("p0", -1.0), ("hold_margin", 1.5),
                         ("caution", -1.0), ("rest_caution", -0.5), ("rest_time", 0.0),
                         ("mu_min", 2.0), ("enabled", 1),
                         ("tray_acceleration", "yes"), ("floor_release_time", -0.1),
                         ("tilt_acceleration", "x"), ("command_lag", -1)]:
        with pytest.raises(ValueError, match=f"FrictionRlsConfig.{field}"):
            FrictionRlsConfig(**{field: value})


def test_a_sliding_sample_is_linear_in_mu_exactly():
    model = _model()
    X_prev, X, u, n = _sliding_pair(model, (0.06, 0.03))
    ((phi, target),) = friction_samples(model, X_prev, X, u, DT, min_speed=0.01)
    assert phi == pytest.approx(n, rel=1e-12)  # stiction_ratio 1: no Stribeck factor
    # The midpoint velocity's direction differs from X_prev's by O(a dt): a tiny bias.
    assert target / phi == pytest.approx(MU_TRUE, abs=2e-4)


def test_no_sliding_sample_below_the_gate_across_a_reversal_or_for_a_sphere():
    model = _model()
    X_prev, X, u, _ = _sliding_pair(model, (0.006, 0.0))
    assert friction_samples(model, X_prev, X, u, DT, min_speed=0.01) == []
    X_prev, X, u, _ = _sliding_pair(model, (0.05, 0.0))
    X[2] = -0.05
    assert friction_samples(model, X_prev, X, u, DT, min_speed=0.01) == []
    sphere = _model("sphere")
    X_prev, X, u, _ = _sliding_pair(sphere, (0.05, 0.0))
    assert friction_samples(sphere, X_prev, X, u, DT, min_speed=0.01) == []


def test_the_cylinder_identifies_from_its_sliding_axis_only():
    model = _model("cylinder")
    X_prev = np.array([0.0, 0.0, 0.0, 0.08, 0.05, 0.0, 0.0, 0.0])  # rolls across (y)
    X = X_prev.copy()
    X[3] += 0.01
    assert friction_samples(model, X_prev, X, X_prev[4:6], DT, min_speed=0.01) == []
    X_prev[2] = X[2] = 0.05  # and slides along x at a constant 5 cm/s
    ((phi, target),) = friction_samples(model, X_prev, X, X_prev[4:6], DT, min_speed=0.01)
    g_eff, _, _ = effective_gravity(model, model.config, X_prev, X_prev[4:6])
    assert phi == pytest.approx(-g_eff[2], rel=1e-12)
    # The whole contact friction: along x what brakes the slide, across what drives the roll.
    B = model.config.viscous_damping
    f_x, f_y = g_eff[0] - B * 0.05, g_eff[1] - B * 0.08 - 0.01 / DT
    assert target == pytest.approx(math.copysign(math.hypot(f_x, f_y), f_x), rel=1e-12)


def test_vector_in_tray_is_the_tilt_rotations_transpose():
    roll, pitch, v_W = 0.3, -0.7, np.array([0.4, -1.1, 2.5])
    R_WT = RollPitchYaw(roll, pitch, 0.0).ToRotationMatrix().matrix()
    np.testing.assert_allclose(vector_in_tray(roll, pitch, v_W), R_WT.T @ v_W, atol=1e-15)
    X_prev = np.array([0, 0, 0, 0, roll, pitch, 0, 0])
    np.testing.assert_allclose(
        tray_acceleration_in_tray(X_prev, [0.1, 0.2, 0.3], 0.1 + DT * v_W, DT),
        R_WT.T @ ((0.1 + DT * v_W - [0.1, 0.2, 0.3]) / DT), atol=1e-9)


def _shaken_pair(model, v, a_T, mu=MU_TRUE, roll=0.05, pitch=-0.08):
    """As `_sliding_pair`, on a tray whose origin accelerates at a_T (in T): the object
    feels -a_T beside the drive, and its normal force is n + a_T_z."""
    X_prev, _, u, n = _sliding_pair(model, v, mu, roll, pitch)
    g_eff, _, _ = effective_gravity(model, model.config, X_prev, u)
    n_shaken = n + a_T[2]
    v = np.asarray(v, dtype=float)
    a = (np.array(g_eff[:2]) - np.asarray(a_T[:2]) - model.config.viscous_damping * v
         - mu * n_shaken * v / np.linalg.norm(v))
    X = X_prev.copy()
    X[2:4] = v + a * DT
    return X_prev, X, u, n_shaken


def test_the_tray_origins_acceleration_enters_the_drive_and_the_normal_force():
    """A tray shaken at a_T: given a_T, the sample reads mu as on a still tray; without it,
    what the origin's acceleration did reads as friction."""
    model = _model()
    a_T = (-0.6, 0.3, 0.8)  # m/s^2, the size the dual-arm's grasps shake the tray
    X_prev, X, u, n = _shaken_pair(model, (0.06, 0.03), a_T)
    ((phi, target),) = friction_samples(model, X_prev, X, u, DT, 0.01, a_T=a_T)
    assert phi == pytest.approx(n, rel=1e-12)
    assert target / phi == pytest.approx(MU_TRUE, abs=2e-4)
    ((phi0, target0),) = friction_samples(model, X_prev, X, u, DT, 0.01)
    assert abs(target0 / phi0 - MU_TRUE) > 0.02  # 12 % off
    gx, gy, n_hold = hold_drive(model, X_prev, u, a_T=a_T)
    g_eff, _, _ = effective_gravity(model, model.config, X_prev, u)
    assert (gx, gy, n_hold) == pytest.approx((g_eff[0] + 0.6, g_eff[1] - 0.3,
                                              0.8 - g_eff[2]), rel=1e-12)


def test_the_estimator_differences_the_tray_velocity_it_is_given():
    """With ``tray_acceleration`` and ``tray_velocity`` connected, one update is the RLS
    step on the sample of the tray's acceleration between two samples of it; unconnected,
    or with ``tray_acceleration`` false (the default), the origin is fixed."""
    model = _model(mu=0.1)
    roll, pitch = 0.05, -0.08
    a_W = np.array([0.5, -0.4, 0.9])
    a_T = vector_in_tray(roll, pitch, a_W)
    X_prev, X, u, _ = _shaken_pair(model, (0.06, 0.03), a_T, roll=roll, pitch=pitch)
    v0 = np.array([0.01, 0.02, -0.03])
    config = FrictionRlsConfig(command_lag=1, tilt_acceleration="command", caution=0.0,
                               tray_acceleration=True)

    def estimate(config, tray_velocities):
        estimator = FrictionRlsEstimator(model, config)
        context = estimator.CreateDefaultContext()
        for state, v_WT in zip((X_prev, X), tray_velocities or (None, None), strict=True):
            if v_WT is not None:
                estimator.GetInputPort("tray_velocity").FixValue(context, v_WT)
            _step(estimator, context, state, u)
        return _diagnostics(estimator, context)["mu_estimate"]

    def rls_step(phi, target):
        p0, lam = config.p0, config.forgetting
        return 0.1 + p0 * phi * (target - phi * 0.1) / (lam + phi * phi * p0)

    moved = (v0, v0 + DT * a_W)
    ((phi, target),) = friction_samples(model, X_prev, X, u, DT, 0.01,
                                        a_T=tray_acceleration_in_tray(X_prev, *moved, DT))
    assert estimate(config, moved) == pytest.approx(rls_step(phi, target), rel=1e-12)
    ((phi0, target0),) = friction_samples(model, X_prev, X, u, DT, 0.01)
    fixed = rls_step(phi0, target0)
    assert abs(fixed - rls_step(phi, target)) > 1e-3
    assert estimate(config, None) == fixed
    off = FrictionRlsConfig(command_lag=1, tilt_acceleration="command", caution=0.0)
    assert not off.tray_acceleration  # the default (docs/simulation.md says why)
    assert estimate(off, moved) == fixed


def test_one_update_is_the_scalar_rls_step():
    model = _model(mu=0.1)
    config = FrictionRlsConfig(command_lag=1, tilt_acceleration="command", caution=0.0)
    estimator = FrictionRlsEstimator(model, config)
    X_prev, X, u, _ = _sliding_pair(model, (0.06, 0.03))
    ((phi, target),) = friction_samples(model, X_prev, X, u, DT, 0.01)
    context = _feed(estimator, [(X_prev, X, u)])
    p0, lam = config.p0, config.forgetting
    mu = 0.1 + p0 * phi * (target - phi * 0.1) / (lam + phi * phi * p0)
    P = (p0 - (p0 * phi) ** 2 / (lam + phi * phi * p0)) / lam
    d = _diagnostics(estimator, context)
    assert d["mu_estimate"] == pytest.approx(mu, rel=1e-12)
    assert d["mu_std"] == pytest.approx(math.sqrt(P), rel=1e-12)
    assert d["num_updates"] == 1.0
    assert d["innovation"] == pytest.approx(target - phi * 0.1, rel=1e-12)


def test_repeated_sliding_converges_to_the_true_friction_and_the_plan_follows():
    model = _model(mu=0.1)
    estimator = FrictionRlsEstimator(model, FrictionRlsConfig(tilt_acceleration="command"))
    pairs = [_sliding_pair(model, (0.05 + 0.001 * k, 0.02))[:3] for k in range(200)]
    context = _feed(estimator, pairs)
    d = _diagnostics(estimator, context)
    # Within the O(a dt / v) bias of the midpoint direction (0.6 % here).
    assert d["mu_estimate"] == pytest.approx(MU_TRUE, abs=2e-3)
    assert d["num_updates"] == 200.0
    # Caution 1: the plan is one standard deviation below the estimate.
    assert d["mu_planned"] == pytest.approx(d["mu_estimate"] - d["mu_std"], rel=1e-12)
    params = estimator.GetOutputPort("parameters").Eval(context)
    assert params[model.parameter_index("mu")] == pytest.approx(d["mu_planned"], rel=1e-12)
    others = np.delete(np.arange(params.size), model.parameter_index("mu"))
    np.testing.assert_array_equal(params[others], model.nominal_parameters()[others])


def test_a_held_object_raises_the_floor_to_its_tilt():
    model = _model(mu=0.1)
    config = FrictionRlsConfig(tilt_acceleration="command", hold_time=0.02, caution=1.0)
    estimator = FrictionRlsEstimator(model, config)
    roll = 0.15  # tan(0.15) = 0.151 > the nominal 0.1: the nominal model would slide
    X = np.array([0.03, 0.02, 0.0, 0.0, roll, 0.0, 0.0, 0.0])
    u = np.array([roll, 0.0])
    context = estimator.CreateDefaultContext()
    for _ in range(10):  # 1 sample stored, then 9 updates: held for 18 ms of the 20 ms window
        _step(estimator, context, X, u)
    assert _diagnostics(estimator, context)["mu_floor"] == 0.0  # not yet held long enough
    _step(estimator, context, X, u)  # 20 ms: the window's drive gives the floor
    d = _diagnostics(estimator, context)
    gx, gy, n = hold_drive(model, X, u)
    expected = config.hold_margin * hold_bound(model, (10 * gx, 10 * gy), 10 * n, DT)
    assert expected == pytest.approx(0.98 * math.tan(roll), rel=1e-9)
    assert d["mu_floor"] == pytest.approx(expected, rel=1e-12)
    assert d["mu_estimate"] == pytest.approx(expected, rel=1e-12)  # 0.1 lifted to the floor
    assert d["mu_planned"] == pytest.approx(expected, rel=1e-12)  # caution stops there
    assert d["num_hold_bounds"] == 1.0


def test_the_velocity_gained_in_a_window_lowers_its_bound():
    model = _model(mu=0.1)
    # 10 samples of drive 1 m/s^2 on n = 10 m/s^2 in 20 ms: mu >= 0.1 at rest, but 1 mm/s
    # gained is 0.05 m/s^2 of that drive spent on acceleration.
    assert hold_bound(model, (10.0, 0.0), 100.0, DT) == pytest.approx(0.1, rel=1e-12)
    assert hold_bound(model, (6.0, 8.0), 100.0, DT, (0.0, 1e-3)) == pytest.approx(
        (10.0 - 0.5) / 100.0, rel=1e-12)
    assert hold_bound(model, (0.1, 0.0), 100.0, DT, (1e-3, 0.0)) == 0.0
    assert math.isnan(hold_bound(_model("sphere"), (10.0, 0.0), 100.0, DT))


def test_a_brief_drive_spike_while_held_does_not_raise_the_floor():
    # One 2 ms sample of a large tray angular acceleration (an Euler-force spike) in a window
    # of a level, held tray: the window's mean drive, not its peak, bounds mu.
    model = _model(mu=0.1)
    config = FrictionRlsConfig(tilt_acceleration="command", hold_time=0.1)
    estimator = FrictionRlsEstimator(model, config)
    X = np.array([0.03, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    context = estimator.CreateDefaultContext()
    spike = np.array([0.0, 0.2])  # the servo's acceleration wn^2 u: ~ 10^2 rad/s^2
    for k in range(51):
        _step(estimator, context, X, spike if k == 20 else np.zeros(2))
    d = _diagnostics(estimator, context)
    gx, gy, n = hold_drive(model, X, spike)
    assert math.hypot(gx, gy) / n > 0.2  # the spike alone would claim mu > 0.2
    assert d["num_hold_bounds"] == 1.0
    _, _, n_level = hold_drive(model, X, np.zeros(2))
    expected = config.hold_margin * math.hypot(gx, gy) / (49 * n_level + n)
    assert d["mu_floor"] == pytest.approx(expected, rel=1e-12)
    assert d["mu_floor"] < 0.01


def test_caution_plans_below_the_prior_and_a_sphere_keeps_its_nominal():
    cube = _model(mu=0.1)
    estimator = FrictionRlsEstimator(cube, FrictionRlsConfig(p0=0.0025, caution=1.0))
    context = estimator.CreateDefaultContext()
    assert _diagnostics(estimator, context)["mu_planned"] == pytest.approx(0.05, rel=1e-12)
    sphere = _model("sphere")
    estimator = FrictionRlsEstimator(sphere, FrictionRlsConfig(caution=0.0))
    X_prev, X, u, _ = _sliding_pair(sphere, (0.05, 0.0))
    context = _feed(estimator, [(X_prev, X, u)] * 10)
    np.testing.assert_array_equal(estimator.GetOutputPort("parameters").Eval(context),
                                  sphere.nominal_parameters())


def test_a_non_finite_sample_changes_nothing():
    model = _model(mu=0.1)
    estimator = FrictionRlsEstimator(model, FrictionRlsConfig(tilt_acceleration="command"))
    X_prev, X, u, _ = _sliding_pair(model, (0.06, 0.03))
    context = _feed(estimator, [(X_prev, X, u)])
    before = _diagnostics(estimator, context)
    bad = X.copy()
    bad[2] = np.nan
    _step(estimator, context, bad, u)
    assert _diagnostics(estimator, context) == before


def test_rest_caution_applies_after_sliding_and_rest_time_and_motion_restores_caution():
    """``rest_caution`` replaces ``caution`` once something has slid and the object has then
    rested ``rest_time``; a start at rest never counts, and a new sliding sample undoes it."""
    model = _model(mu=0.1)
    config = FrictionRlsConfig(tilt_acceleration="command", caution=1.0, rest_caution=0.25,
                               rest_time=0.02, hold_time=10.0)
    estimator = FrictionRlsEstimator(model, config)
    X_rest = np.array([0.03, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    u = np.zeros(2)
    context = estimator.CreateDefaultContext()
    for _ in range(30):  # 58 ms at rest before anything slid: still the full caution
        _step(estimator, context, X_rest, u)
    d = _diagnostics(estimator, context)
    assert d["num_updates"] == 0.0
    assert d["mu_planned"] == pytest.approx(0.1 - math.sqrt(config.p0), rel=1e-12)

    X_prev, X, u_slide, _ = _sliding_pair(model, (0.06, 0.03))
    context = _feed(estimator, [(X_prev, X, u_slide)], context)
    d = _diagnostics(estimator, context)
    assert d["num_updates"] == 1.0
    full = d["mu_estimate"] - d["mu_std"]
    assert d["mu_planned"] == pytest.approx(full, rel=1e-12)
    # At rest: the first update after X differences a moving sample, then 10 periods of
    # rest (the 10th reaches rest_time = 20 ms) switch the plan to rest_caution.
    _step(estimator, context, X_rest, u)
    for k in range(10):
        assert _diagnostics(estimator, context)["mu_planned"] == pytest.approx(full,
                                                                               rel=1e-12), k
        _step(estimator, context, X_rest, u)
    d = _diagnostics(estimator, context)
    assert d["mu_planned"] == pytest.approx(d["mu_estimate"] - 0.25 * d["mu_std"], rel=1e-12)
    # Motion again: the full caution at once.
    context = _feed(estimator, [(X_prev, X, u_slide)], context)
    d = _diagnostics(estimator, context)
    assert d["num_updates"] == 2.0
    assert d["mu_planned"] == pytest.approx(d["mu_estimate"] - d["mu_std"], rel=1e-12)


def test_by_default_the_plan_is_the_estimate_at_rest_and_one_std_below_it_in_motion():
    config = FrictionRlsConfig()
    assert (config.caution, config.rest_caution, config.rest_time) == (1.0, 0.0, 0.5)


def test_a_cylinder_rolling_along_y_is_not_at_rest():
    """The cylinder's friction acts on x only, but rest is on both axes: rolling along y
    keeps the full caution however long it lasts."""
    model = _model("cylinder", mu=0.1)
    config = FrictionRlsConfig(tilt_acceleration="command", caution=1.0, rest_caution=0.0,
                               rest_time=0.02, hold_time=10.0)
    estimator = FrictionRlsEstimator(model, config)
    X_prev, X, u, _ = _sliding_pair(model, (0.06, 0.0))
    context = _feed(estimator, [(X_prev, X, u)])
    assert _diagnostics(estimator, context)["num_updates"] == 1.0
    rolling = np.array([0.03, 0.02, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0])
    for _ in range(30):
        _step(estimator, context, rolling, np.zeros(2))
    d = _diagnostics(estimator, context)
    assert d["mu_planned"] == pytest.approx(d["mu_estimate"] - d["mu_std"], rel=1e-12)
    still = rolling.copy()
    still[3] = 0.0
    for _ in range(12):
        _step(estimator, context, still, np.zeros(2))
    d = _diagnostics(estimator, context)
    assert d["mu_planned"] == pytest.approx(d["mu_estimate"], rel=1e-12)


def _sliding_run(model, v0, mu, steps, roll=0.15, pitch=0.0):
    """States one period apart of a cube sliding from velocity v0 on a tray held at
    (roll, pitch), decelerated exactly by isotropic Coulomb friction mu."""
    X = np.array([0.03, 0.02, v0[0], v0[1], roll, pitch, 0.0, 0.0])
    u = np.array([roll, pitch])
    states = [X]
    for _ in range(steps):
        g_eff, _, _ = effective_gravity(model, model.config, X, u)
        v = X[2:4]
        a = np.array(g_eff[:2]) - mu * (-g_eff[2]) * v / np.linalg.norm(v)
        X = X.copy()
        X[0:2] += v * DT
        X[2:4] = v + a * DT
        states.append(X)
    return states, u


@pytest.mark.parametrize("release", [True, False])
def test_a_sliding_stretch_that_reads_below_the_floor_lowers_it(release):
    model = _model(mu=0.1)
    config = FrictionRlsConfig(tilt_acceleration="command", hold_time=0.02, caution=0.0,
                               floor_release_time=0.02 if release else 0.0)
    estimator = FrictionRlsEstimator(model, config)
    context = estimator.CreateDefaultContext()
    held = np.array([0.03, 0.02, 0.0, 0.0, 0.15, 0.0, 0.0, 0.0])
    for _ in range(11):  # a 20 ms hold window at roll 0.15: the floor 0.98 tan(0.15)
        _step(estimator, context, held, held[4:6])
    floor = _diagnostics(estimator, context)["mu_floor"]
    assert floor == pytest.approx(0.98 * math.tan(0.15), rel=1e-9)
    # Then it slides at mu 0.05 (a contact the hold window over-read): 10 periods of
    # sliding samples are 20 ms. Sliding starts fast, so every period is a sample.
    states, u = _sliding_run(model, (0.0, 0.2), 0.05, 10)
    samples = [friction_samples(model, a, b, u, DT, config.min_speed)[0]
               for a, b in zip(states[:-1], states[1:], strict=True)]
    reading = sum(t for _, t in samples) / sum(p for p, _ in samples)
    assert reading == pytest.approx(0.05, abs=2e-3)
    for X in states[:-1]:  # the first is stored; 9 sliding periods: 18 ms, not yet
        _step(estimator, context, X, u)
    assert _diagnostics(estimator, context)["mu_floor"] == floor
    _step(estimator, context, states[-1], u)  # the 10th: 20 ms
    d = _diagnostics(estimator, context)
    if release:
        assert d["mu_floor"] == pytest.approx(reading, rel=1e-12)
        assert d["mu_estimate"] < floor  # no longer held up by the floor
    else:
        assert d["mu_floor"] == floor
        assert d["mu_estimate"] == floor  # the RLS reads lower; the floor holds it
    # A hold window raises the floor again either way.
    for _ in range(11):
        _step(estimator, context, held, held[4:6])
    assert _diagnostics(estimator, context)["mu_floor"] == pytest.approx(floor, rel=1e-9)
