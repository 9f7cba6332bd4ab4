"""Tests of dart_drake.dynamics: tray kinematics, the physics model and its scalar types."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.math import RollPitchYaw
from pydrake.symbolic import Expression, MakeVectorContinuousVariable

from dart_drake.dynamics import (
    NUM_STATES,
    STATE_NAMES,
    PhysicsModelConfig,
    PhysicsObjectTrayModel,
    gravity_in_tray,
    tray_angular_acceleration,
    tray_angular_velocity,
)
from dart_drake.dynamics.base import inertial_acceleration
from dart_drake.dynamics.physics import sliding_friction

G = 9.81
SHAPES = ("cube", "cylinder", "sphere")


def make_model(**kwargs) -> PhysicsObjectTrayModel:
    return PhysicsObjectTrayModel(PhysicsModelConfig(**kwargs))


def hold_command(model, X) -> np.ndarray:
    """The command for which the servo acceleration is zero at X."""
    c = 2.0 * model.servo_damping_ratio / model.servo_natural_frequency
    return np.array([X[4] + c * X[6], X[5] + c * X[7]])


def command_for_tilt_acceleration(model, X, roll_acc, pitch_acc) -> np.ndarray:
    wn2 = model.servo_natural_frequency**2
    return hold_command(model, X) + np.array([roll_acc, pitch_acc]) / wn2


def accel(model, X, u=None, params=None) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    u = hold_command(model, X) if u is None else u
    params = model.nominal_parameters() if params is None else params
    return np.array(model.object_acceleration(X, u, params), dtype=float)


def state(x=0.0, y=0.0, vx=0.0, vy=0.0, roll=0.0, pitch=0.0, roll_rate=0.0, pitch_rate=0.0):
    return np.array([x, y, vx, vy, roll, pitch, roll_rate, pitch_rate])


class TestTrayKinematics:
    @pytest.mark.parametrize("roll, pitch", [(0.2, -0.3), (-0.5, 0.4), (0.0, 0.6)])
    def test_gravity_in_tray_matches_rotation_matrix(self, roll, pitch):
        R_WT = RollPitchYaw(roll, pitch, 0.0).ToRotationMatrix()
        expected = R_WT.inverse().multiply(np.array([0.0, 0.0, -G]))
        np.testing.assert_allclose(gravity_in_tray(roll, pitch, G), expected, atol=1e-12)
        # The closed form quoted in the conventions.
        np.testing.assert_allclose(
            expected,
            [G * math.sin(pitch), -G * math.cos(pitch) * math.sin(roll),
             -G * math.cos(pitch) * math.cos(roll)], atol=1e-12)

    def test_angular_velocity_matches_rotation_derivative(self):
        roll, pitch, roll_rate, pitch_rate, h = 0.3, -0.4, 0.7, -1.1, 1e-6

        def R(t):
            return RollPitchYaw(roll + roll_rate * t, pitch + pitch_rate * t, 0.0) \
                .ToRotationMatrix().matrix()

        # [w_T]x = R^T dR/dt.
        W = R(0.0).T @ (R(h) - R(-h)) / (2 * h)
        w_fd = [W[2, 1], W[0, 2], W[1, 0]]
        np.testing.assert_allclose(tray_angular_velocity(roll, pitch, roll_rate, pitch_rate),
                                   w_fd, atol=1e-8)
        # Not (roll_rate, pitch_rate, 0): the pitch axis is the world y axis.
        assert abs(w_fd[2] - (-pitch_rate * math.sin(roll))) < 1e-8

    def test_angular_acceleration_is_derivative_of_angular_velocity(self):
        q0 = np.array([0.3, -0.4])
        qd0 = np.array([0.7, -1.1])
        qdd = np.array([3.0, -5.0])
        h = 1e-5

        def w(t):
            q = q0 + qd0 * t + 0.5 * qdd * t * t
            qd = qd0 + qdd * t
            return np.array(tray_angular_velocity(q[0], q[1], qd[0], qd[1]))

        np.testing.assert_allclose(
            tray_angular_acceleration(q0[0], qd0[0], qd0[1], qdd[0], qdd[1]),
            (w(h) - w(-h)) / (2 * h), atol=1e-7)


class TestClosedForm:
    @pytest.mark.parametrize("shape", SHAPES)
    def test_level_tray_at_rest_has_zero_acceleration(self, shape):
        model = make_model(shape=shape, friction=0.1)
        for x, y in [(0.0, 0.0), (0.12, -0.08)]:
            np.testing.assert_array_equal(accel(model, state(x=x, y=y)), [0.0, 0.0])
        Xdot = model.continuous_dynamics(state(), np.zeros(2), model.nominal_parameters())
        np.testing.assert_array_equal(Xdot, np.zeros(NUM_STATES))

    @pytest.mark.parametrize("direction", ["isotropic", "per_axis"])
    def test_sliding_cube_on_static_tilt(self, direction):
        mu, theta = 0.1, 0.3
        model = make_model(shape="cube", friction=mu, friction_direction=direction,
                           friction_law="tanh")
        # Well past break-away: v = 0.5 m/s >> eps = 0.02 and v_s = 0.01 m/s.
        down = accel(model, state(vx=0.5, pitch=theta))
        up = accel(model, state(vx=-0.5, pitch=theta))
        # |v| is smoothed as sqrt(v^2 + delta^2): relative error <= delta^2 / (2 v^2) = 2e-6;
        # the normal force's smooth positive part adds 0.1^2 / (4 n) ~ 2.6e-4 m/s^2 to n.
        tol = 1e-4
        np.testing.assert_allclose(down, [G * math.sin(theta) - mu * G * math.cos(theta), 0.0],
                                   atol=tol)
        np.testing.assert_allclose(up, [G * math.sin(theta) + mu * G * math.cos(theta), 0.0],
                                   atol=tol)
        # The same along y for a roll (positive roll pushes toward -y).
        side = accel(model, state(vy=-0.5, roll=theta))
        np.testing.assert_allclose(side, [0.0, -G * math.sin(theta) + mu * G * math.cos(theta)],
                                   atol=tol)

    def test_isotropic_friction_brakes_a_diagonal_slide_like_an_axial_one(self):
        mu, speed = 0.2, 0.3
        iso = make_model(shape="cube", friction=mu)
        per_axis = make_model(shape="cube", friction=mu, friction_direction="per_axis")
        v = speed / math.sqrt(2.0)
        X = state(vx=v, vy=v)
        np.testing.assert_allclose(np.linalg.norm(accel(iso, X)), mu * G, rtol=1e-4)
        np.testing.assert_allclose(np.linalg.norm(accel(per_axis, X)), math.sqrt(2) * mu * G,
                                   rtol=1e-4)

    def test_stribeck_curve(self):
        mu, ratio, v_s, eps, B = 0.1, 2.0, 0.05, 0.001, 0.5
        model = make_model(shape="cube", friction=mu, stiction_ratio=ratio, stribeck_velocity=v_s,
                           tanh_eps=eps, viscous_damping=B, friction_direction="per_axis",
                           friction_law="tanh")
        F_c = mu * G
        for v in (0.003, 0.01, 0.05, 0.3):
            s = math.sqrt(v * v + model.config.speed_smoothing**2)
            expected = math.tanh(v / eps) * (F_c + (ratio - 1) * F_c * math.exp(-s / v_s)) + B * v
            # The normal force's smooth positive part: g (1 + 0.1^2 / (4 g^2)) = g (1 + 2.6e-5).
            np.testing.assert_allclose(-accel(model, state(vx=v))[0], expected, rtol=3e-5)
        # The stiction peak: just past eps the friction is close to F_s, far past v_s it has
        # dropped to F_c (plus the viscous part).
        assert -accel(model, state(vx=0.005))[0] > 0.9 * ratio * F_c
        np.testing.assert_allclose(-accel(model, state(vx=1.0))[0], F_c + B * 1.0, rtol=3e-5)

    def test_stiction_law_holds_below_the_limit_and_slides_above(self):
        """Stiction law at rest: a drive q = tan(theta) / mu < 1 of the limit leaves only
        g sin(theta) (1 - sigma(q)) ~ g sin(theta) q^8 / 8; a moving cube far past the limit
        gets Coulomb's R opposite to its velocity."""
        mu = 0.2
        model = make_model(shape="cube", friction=mu)
        for q in (0.3, 0.6, 0.9):
            theta = math.atan(q * mu)
            drive = G * math.sin(theta)
            sigma = (1.0 + q ** 8) ** -0.125
            n = G * math.cos(theta)
            n_plus = 0.5 * (n + math.sqrt(n * n + 0.01))
            q_exact = math.sqrt((drive / (mu * n_plus + 1e-9)) ** 2 + 1e-12)
            sigma = (1.0 + q_exact ** 8) ** -0.125
            np.testing.assert_allclose(accel(model, state(pitch=theta)),
                                       [drive * (1.0 - sigma), 0.0], rtol=1e-12, atol=1e-15)
            assert accel(model, state(pitch=theta))[0] < drive * q ** 8 / 8 * 1.01
        # Sliding at 0.5 m/s on a level tray: |w| = R v / eps >> R, f -> R.
        a = accel(model, state(vx=0.5))
        np.testing.assert_allclose(a, [-mu * G, 0.0], rtol=1e-4, atol=1e-12)
        # At rest on a slope past the limit the drive wins: a -> g (sin - mu cos).
        theta = math.atan(3 * mu)
        a = accel(model, state(pitch=theta))[0]
        assert 0.9 * G * (math.sin(theta) - mu * math.cos(theta)) < a < G * math.sin(theta)

    def test_stiction_law_stops_what_the_tanh_law_lets_creep(self):
        """Simulated 1 s on a static tilt at 80 % of the friction angle, mu 0.1, the MPC's eps:
        the stiction law holds the cube (well under a millimetre), the tanh law creeps
        at eps atanh(0.8) ~ 5 cm/s; at 120 % the stiction law slides at g cos (tan - mu)
        t^2 / 2 (the tanh law faster: its friction is below mu n until v >> eps)."""
        mu, eps, T, dt = 0.1, 0.05, 1.0, 1e-3
        moved = {}
        for law in ("stiction", "tanh"):
            model = make_model(shape="cube", friction=mu, tanh_eps=eps, friction_law=law)
            for factor in (0.8, 1.2):
                X = state(pitch=math.atan(factor * mu))
                u = hold_command(model, X)
                for _ in range(int(T / dt)):
                    X = model.discrete_step(X, u, model.nominal_parameters(), dt)
                moved[law, factor] = X[0]
        assert moved["stiction", 0.8] < 1e-3
        assert moved["tanh", 0.8] > 0.02
        a = G * math.cos(math.atan(1.2 * mu)) * 0.2 * mu
        np.testing.assert_allclose(moved["stiction", 1.2], 0.5 * a * T * T, rtol=0.1)
        assert moved["tanh", 1.2] > moved["stiction", 1.2]

    def test_no_negative_friction_when_the_tray_pulls(self):
        """A tray accelerating down faster than gravity (n < 0): friction vanishes instead of
        pushing the object along (both laws), and it is smooth in n."""
        for law in ("stiction", "tanh"):
            model = make_model(shape="cube", friction=0.5, friction_law=law)
            X = state(x=0.2, vx=0.3)
            u = command_for_tilt_acceleration(model, X, 0.0, 80.0)  # alpha_y x ~ 16 m/s^2 > g
            ax = accel(model, X, u)[0]
            frictionless = accel(make_model(shape="cube", friction=0.0), X, u)[0]
            assert abs(ax - frictionless) < 1e-3 * abs(frictionless)

    def test_static_friction_threshold_by_simulation(self):
        """tanh law: below the friction angle the cube only creeps at v* = eps atanh(tan/mu)."""
        mu, eps, T, dt = 0.1, 0.002, 1.0, 1e-3
        model = make_model(shape="cube", friction=mu, tanh_eps=eps, speed_smoothing=1e-6,
                           friction_law="tanh")

        def slide(theta):
            X = state(pitch=theta)
            u = hold_command(model, X)
            for _ in range(int(T / dt)):
                X = model.discrete_step(X, u, model.nominal_parameters(), dt)
            return X

        below, above = slide(math.atan(0.8 * mu)), slide(math.atan(1.2 * mu))
        creep = eps * math.atanh(0.8)
        np.testing.assert_allclose(below[2], creep, rtol=1e-3)
        assert below[0] < creep * T
        a = G * math.cos(math.atan(1.2 * mu)) * (1.2 * mu - mu)
        np.testing.assert_allclose(above[0], 0.5 * a * T * T, rtol=0.03)
        assert above[0] > 40 * below[0]

    @pytest.mark.parametrize("theta", [0.1, -0.25])
    def test_rolling_sphere(self, theta):
        model = make_model(shape="sphere", friction=0.1)
        a = 5 / 7 * G * math.sin(theta)
        np.testing.assert_allclose(accel(model, state(pitch=theta)), [a, 0], atol=1e-12)
        np.testing.assert_allclose(accel(model, state(roll=theta)), [0, -a], atol=1e-12)

    def test_cylinder_rolls_across_and_slides_along_its_axis(self):
        mu, theta = 0.1, 0.2
        model = make_model(shape="cylinder", friction=mu, friction_law="tanh")
        np.testing.assert_allclose(accel(model, state(roll=theta)),
                                   [0, -2 / 3 * G * math.sin(theta)], atol=1e-12)
        np.testing.assert_allclose(accel(model, state(vx=0.5, pitch=theta)),
                                   [G * math.sin(theta) - mu * G * math.cos(theta), 0.0],
                                   atol=5e-5)  # n's smooth positive part: 2.6e-5 relative
        # Rolling is frictionless in y whatever mu is.
        np.testing.assert_allclose(
            accel(make_model(shape="cylinder", friction=0.5), state(vy=0.3, roll=theta))[1],
            -2 / 3 * G * math.sin(theta), atol=1e-12)

    @pytest.mark.parametrize("shape", SHAPES)
    def test_sign_convention(self, shape):
        model = make_model(shape=shape, friction=0.1)
        ax, ay = accel(model, state(pitch=0.3))
        assert ax > 0 and abs(ay) < 1e-12
        ax, ay = accel(model, state(roll=0.3))
        assert ay < 0 and abs(ax) < 1e-12

    def test_centrifugal_acceleration_of_a_constant_roll_rate(self):
        w, y = 2.0, 0.1
        model = make_model(shape="cube", friction=0.0)
        h = model.config.com_height()
        ax, ay = accel(model, state(y=y, roll_rate=w))
        np.testing.assert_allclose([ax, ay], [0.0, w * w * y], atol=1e-12)
        # The same rate about the pitch axis flings along x, and also lifts the normal force
        # by w^2 h, which a frictional object feels as a larger Coulomb force.
        np.testing.assert_allclose(accel(model, state(x=-y, pitch_rate=w)), [-w * w * y, 0],
                                   atol=1e-12)
        # The object sits above the rotation axis, so the same centrifugal term unloads it:
        # n = g - w^2 h; sliding across the axis adds the Coriolis term 2 w vy to n.
        mu, v = 0.2, 0.5
        rough = make_model(shape="cube", friction=mu, speed_smoothing=1e-6, friction_law="tanh")
        def n_plus(n):
            return 0.5 * (n + math.sqrt(n * n + 0.01))

        np.testing.assert_allclose(accel(rough, state(vx=v, roll_rate=w)),
                                   [-mu * n_plus(G - w * w * h), 0.0], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(accel(rough, state(vy=-v, roll_rate=w)),
                                   [0.0, mu * n_plus(G - w * w * h - 2 * w * v)], rtol=1e-9,
                                   atol=1e-12)

    def test_euler_acceleration_of_a_roll_acceleration(self):
        alpha = 40.0
        X = state()
        cube = make_model(shape="cube", friction=0.0)
        h = cube.config.com_height()
        u = command_for_tilt_acceleration(cube, X, alpha, 0.0)
        # The tray rotates about its CoM, below the object: a positive roll acceleration
        # moves the surface under the object toward -y, so it slides toward +y.
        np.testing.assert_allclose(accel(cube, X, u), [0.0, alpha * h], atol=1e-12)
        sphere = make_model(shape="sphere")
        rho, k = sphere.config.contact_radius(), 0.4
        h = sphere.config.com_height()
        u = command_for_tilt_acceleration(sphere, X, alpha, 0.0)
        np.testing.assert_allclose(accel(sphere, X, u), [0.0, alpha * (h + k * rho) / (1 + k)],
                                   atol=1e-12)
        u = command_for_tilt_acceleration(sphere, X, 0.0, alpha)
        np.testing.assert_allclose(accel(sphere, X, u), [-alpha * (h + k * rho) / (1 + k), 0.0],
                                   atol=1e-12)

    @pytest.mark.parametrize("mu", [0.0, 0.15])
    def test_cube_motion_is_consistent_with_newton_in_the_world_frame(self, mu):
        """Integrate in T, map to W, differentiate twice: the contact force (a_W - g_W) must
        be the model's normal force along Tz plus its friction force in the plane."""
        model = make_model(shape="cube", friction=mu, friction_law="tanh")
        params = model.nominal_parameters()
        h_com = model.config.com_height()
        dt, steps = 2e-4, 2500
        X = state(x=0.05, y=-0.03, vx=0.2, vy=0.1, roll=0.1, pitch=-0.2, roll_rate=1.0,
                  pitch_rate=-2.0)

        def u_of(t):
            return np.array([0.3 * math.sin(4 * t), -0.2 + 0.4 * math.cos(3 * t)])

        states = [X]
        for i in range(steps):
            X = model.discrete_step(X, u_of(i * dt), params, dt)
            states.append(X)

        def p_W(X):
            R = RollPitchYaw(X[4], X[5], 0.0).ToRotationMatrix().matrix()
            return R @ np.array([X[0], X[1], h_com]), R

        checked = 0
        for i in range(200, steps - 1, 300):
            # The central difference averages the two steps around t_i, whose (held) commands
            # differ; the tilt acceleration is affine in u, so evaluate at their mean.
            u_mid = 0.5 * (u_of((i - 1) * dt) + u_of(i * dt))
            a_W = (p_W(states[i + 1])[0] - 2 * p_W(states[i])[0] + p_W(states[i - 1])[0]) / dt**2
            _, R = p_W(states[i])
            contact_T = R.T @ (a_W - np.array([0.0, 0.0, -G]))
            # The model's own contact force: normal force (positive part) and friction from
            # the tray kinematics at this state.
            x, y, vx, vy, roll, pitch, roll_rate, pitch_rate = states[i]
            roll_acc, pitch_acc = model.tilt_acceleration(states[i], u_mid)
            w = tray_angular_velocity(roll, pitch, roll_rate, pitch_rate)
            alpha = tray_angular_acceleration(roll, roll_rate, pitch_rate, roll_acc, pitch_acc)
            g_eff = np.add(gravity_in_tray(roll, pitch, G),
                           inertial_acceleration(w, alpha, (x, y, h_com), (vx, vy, 0.0)))
            n = -g_eff[2]
            friction = np.array(sliding_friction(
                "tanh", "isotropic", g_eff[:2], (vx, vy), (mu, mu), n, 1.0, 0.01,
                params[model.parameter_index("tanh_eps")], model.config.speed_smoothing))
            np.testing.assert_allclose(contact_T[:2], -friction, atol=1e-4)
            np.testing.assert_allclose(contact_T[2], n, atol=1e-4)
            checked += 1
        assert checked >= 7


class TestScalarTypes:
    @pytest.mark.parametrize("shape, direction",
                             [("cube", "isotropic"), ("cube", "per_axis"),
                              ("cylinder", "isotropic"), ("sphere", "isotropic")])
    def test_autodiff_matches_central_differences(self, shape, direction):
        model = make_model(shape=shape, friction=0.12, stiction_ratio=1.5, viscous_damping=0.3,
                           friction_direction=direction)
        rng = np.random.default_rng(3)
        X = np.array([0.05, -0.04, 0.08, -0.05, 0.1, -0.15, 0.6, -0.9]) + 0.01 * rng.normal(size=8)
        u = np.array([0.2, -0.1])
        p = model.nominal_parameters()
        z0 = np.concatenate([X, u, p])

        def f(z):
            return model.continuous_dynamics(z[:8], z[8:10], z[10:])

        z_ad = InitializeAutoDiff(z0).reshape(-1)
        y_ad = f(z_ad)
        np.testing.assert_allclose(ExtractValue(y_ad).reshape(-1), f(z0), rtol=1e-14)
        J_ad = ExtractGradient(y_ad)
        J_fd = np.zeros_like(J_ad)
        for j in range(z0.size):
            h = 1e-6 * max(1.0, abs(z0[j]))
            zp, zm = z0.copy(), z0.copy()
            zp[j] += h
            zm[j] -= h
            J_fd[:, j] = (f(zp) - f(zm)) / (2 * h)
        np.testing.assert_allclose(J_ad, J_fd, rtol=1e-5, atol=1e-5)
        # Sensitivities that must be exactly zero.
        k_column = 10 + model.parameter_index("rolling_inertia")
        mu_column = 10 + model.parameter_index("mu")
        if shape == "cube":
            assert np.all(J_ad[:, k_column] == 0.0)
        if shape == "sphere":
            assert np.all(J_ad[:, mu_column] == 0.0)

    @pytest.mark.parametrize("shape", SHAPES)
    @pytest.mark.parametrize("method", ["rk4", "semi_implicit_euler"])
    def test_symbolic_evaluation_equals_float(self, shape, method):
        model = make_model(shape=shape, friction=0.1, stiction_ratio=1.3)
        Xs = MakeVectorContinuousVariable(8, "X")
        us = MakeVectorContinuousVariable(2, "u")
        ps = MakeVectorContinuousVariable(model.num_parameters(), "p")
        step = model.discrete_step(Xs, us, ps, 0.02, method)
        assert step.dtype == object and isinstance(step[0], Expression)
        X = np.array([0.03, -0.02, 0.1, 0.05, -0.1, 0.2, 0.4, -0.3])
        u = np.array([-0.2, 0.3])
        p = model.nominal_parameters()
        env = {**dict(zip(Xs, X)), **dict(zip(us, u)), **dict(zip(ps, p))}
        symbolic = np.array([e.Evaluate(env) for e in step])
        np.testing.assert_allclose(symbolic, model.discrete_step(X, u, p, 0.02, method),
                                   rtol=1e-12, atol=1e-14)


class TestIntegrators:
    def test_orders_of_accuracy(self):
        model = make_model(shape="sphere")
        X0 = state(vx=0.05, roll=0.1)
        u = np.array([0.2, -0.3])
        p = model.nominal_parameters()

        def run(dt, method, T=0.4):
            X = X0
            for _ in range(int(round(T / dt))):
                X = model.discrete_step(X, u, p, dt, method)
            return X

        ref = run(1e-4, "rk4")
        e1, e2 = (np.linalg.norm(run(dt, "rk4") - ref) for dt in (0.01, 0.005))
        assert 12 < e1 / e2 < 20  # fourth order
        e1, e2 = (np.linalg.norm(run(dt, "semi_implicit_euler") - ref) for dt in (0.002, 0.001))
        assert 1.7 < e1 / e2 < 2.3  # first order

    def test_servo_follows_the_command(self):
        model = make_model(shape="cube")
        X = state()
        u = np.array([0.1, -0.2])
        for _ in range(200):
            X = model.discrete_step(X, u, model.nominal_parameters(), 0.005)
        np.testing.assert_allclose(X[4:6], u, atol=1e-6)
        np.testing.assert_allclose(X[6:8], 0.0, atol=1e-5)

    def test_unknown_method_and_wrong_sizes(self):
        model = make_model()
        with pytest.raises(ValueError, match="method"):
            model.discrete_step(state(), np.zeros(2), model.nominal_parameters(), 0.01, "euler")
        with pytest.raises(ValueError, match="params"):
            model.continuous_dynamics(state(), np.zeros(2), np.zeros(3))
        with pytest.raises(ValueError, match="X"):
            model.continuous_dynamics(np.zeros(7), np.zeros(2), model.nominal_parameters())


class TestStepRegularisation:
    def test_eps_floor(self):
        model = make_model(shape="cube", friction=0.2, stiction_ratio=1.5, tanh_eps=0.02)
        p = model.nominal_parameters()
        i = model.parameter_index("tanh_eps")
        for dt, method, c in [(0.05, "rk4", 2.0), (0.02, "semi_implicit_euler", 1.0)]:
            adjusted = model.parameters_for_step(p, dt, method)
            np.testing.assert_allclose(adjusted[i], 1.5 * 0.2 * G * dt / c, rtol=1e-12)
            np.testing.assert_array_equal(np.delete(adjusted, i), np.delete(p, i))
        # A step the smoothing already resolves is left alone.
        np.testing.assert_array_equal(model.parameters_for_step(p, 0.002, "rk4"), p)

    def test_floor_makes_the_step_stable_at_rest(self):
        """RK4 of dv/dt = -(mu g / eps) v near v = 0 amplifies by R(-mu g dt / eps)."""
        mu, eps, dt, v0 = 0.2, 0.02, 0.05, 1e-6
        model = make_model(shape="cube", friction=mu, tanh_eps=eps, speed_smoothing=1e-12)
        X = state(vx=v0)
        u = hold_command(model, X)
        raw = model.discrete_step(X, u, model.nominal_parameters(), dt)

        def R(z):
            return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24

        np.testing.assert_allclose(raw[2], R(-mu * G * dt / eps) * v0, rtol=1e-3)
        assert abs(raw[2]) > 10 * v0
        fixed = model.discrete_step(X, u, model.parameters_for_step(
            model.nominal_parameters(), dt), dt)
        np.testing.assert_allclose(fixed[2], R(-2.0) * v0, rtol=1e-3)


class TestConfigAndParameters:
    @pytest.mark.parametrize("field, value", [
        ("shape", "pyramid"), ("mass", 0.0), ("mass", -1.0), ("friction", -0.1),
        ("cube_edge", 0.0), ("sphere_radius", -0.02), ("cylinder_length", 0.0),
        ("gravity", math.nan), ("tanh_eps", math.inf), ("servo_natural_frequency", 0.0),
        ("stiction_ratio", 0.5), ("friction_direction", "diagonal"), ("viscous_damping", -1.0),
    ])
    def test_validation_names_the_field(self, field, value):
        with pytest.raises(ValueError, match=f"PhysicsModelConfig.{field}"):
            PhysicsModelConfig(**{field: value})
        config = PhysicsModelConfig()
        setattr(config, field, value)  # as yaml_load_typed would
        with pytest.raises(ValueError, match=field):
            PhysicsObjectTrayModel(config)

    def test_yaml_round_trip(self):
        config = yaml_load_typed(schema=PhysicsModelConfig,
                                 data="shape: cylinder\nfriction: 0.05\nmass: 2.0\n")
        assert (config.shape, config.friction, config.mass) == ("cylinder", 0.05, 2.0)
        again = yaml_load_typed(schema=PhysicsModelConfig, data=yaml_dump_typed(config))
        assert again == config

    @pytest.mark.parametrize("shape, k", [("cube", 0.0), ("cylinder", 0.5), ("sphere", 0.4)])
    def test_parameter_vector(self, shape, k):
        model = make_model(shape=shape, friction=0.2, tanh_eps=0.03, viscous_damping=0.1)
        assert model.parameter_names() == ("mu", "stiction_ratio", "stribeck_velocity",
                                           "viscous_damping", "tanh_eps", "rolling_inertia")
        assert model.num_parameters() == 6
        np.testing.assert_array_equal(model.nominal_parameters(), [0.2, 1.0, 0.01, 0.1, 0.03, k])
        lower, upper = model.parameter_lower_bounds(), model.parameter_upper_bounds()
        assert np.all(lower <= model.nominal_parameters())
        assert np.all(model.nominal_parameters() <= upper)
        assert np.all(lower[[2, 4]] > 0)  # v_s and eps divide
        assert model.parameter_index("tanh_eps") == 4
        with pytest.raises(KeyError):
            model.parameter_index("mass")

    def test_heights(self):
        assert make_model(shape="cube").config.com_height() == pytest.approx(0.03)
        assert make_model(shape="sphere").config.com_height() == pytest.approx(0.03)
        assert make_model(shape="cylinder", cylinder_radius=0.03).config.com_height() == \
            pytest.approx(0.035)

    def test_config_is_copied(self):
        config = PhysicsModelConfig(friction=0.1)
        model = PhysicsObjectTrayModel(config)
        config.friction = 0.3
        assert model.nominal_parameters()[0] == 0.1
        assert dataclasses.asdict(model.config)["friction"] == 0.1
        assert STATE_NAMES[4:6] == ("roll", "pitch")


class TestCylinderHeading:
    """``cylinder_heading``: the cylinder's axis along (cos psi, sin psi) in T."""

    @staticmethod
    def _params(model, psi):
        p = model.nominal_parameters()
        p[model.parameter_index("heading")] = psi
        return p

    @pytest.mark.parametrize("shape", SHAPES)
    def test_heading_is_a_seventh_parameter_only_when_asked_for(self, shape):
        assert "heading" not in make_model(shape=shape).parameter_names()
        model = make_model(shape=shape, cylinder_heading=True)
        assert model.parameter_names()[-1] == "heading" and model.num_parameters() == 7
        i = model.parameter_index("heading")
        assert (model.nominal_parameters()[i], model.parameter_lower_bounds()[i],
                model.parameter_upper_bounds()[i]) == (0.0, -0.5 * math.pi, 0.5 * math.pi)

    def test_heading_zero_is_the_axis_along_x(self):
        plain = make_model(shape="cylinder", friction=0.2)
        turned = make_model(shape="cylinder", friction=0.2, cylinder_heading=True)
        rng = np.random.default_rng(7)
        for _ in range(20):
            X = rng.uniform(-0.3, 0.3, 8)
            u = rng.uniform(-0.3, 0.3, 2)
            np.testing.assert_allclose(accel(turned, X, u, self._params(turned, 0.0)),
                                       accel(plain, X, u), rtol=1e-14, atol=1e-15)

    @pytest.mark.parametrize("psi", [0.3, -0.7, 0.5 * math.pi])
    def test_frictionless_axis_slides_and_the_roll_across_it_has_inertia(self, psi):
        # A static tray pitched by theta: the drive g sin(theta) along Tx splits into
        # cos(psi) of it along the axis (slides, mu = 0) and -sin(psi) across (rolls with
        # 1 / (1 + k), k = 1/2), turned back into T.
        theta = 0.2
        model = make_model(shape="cylinder", friction=0.0, cylinder_heading=True)
        c, s, d = math.cos(psi), math.sin(psi), G * math.sin(theta)
        a_s, a_r = d * c, -2 / 3 * d * s
        a = accel(model, state(pitch=theta), params=self._params(model, psi))
        np.testing.assert_allclose(a, [c * a_s - s * a_r, s * a_s + c * a_r], atol=1e-12)

    def test_a_drive_along_the_axis_below_friction_holds_a_turned_cylinder(self):
        # Tilted so that gravity's drive lies along the turned axis, below mu n: no roll,
        # no slide. The same tilt with the axis along x rolls it.
        psi, theta, mu = 0.3, 0.1, 0.5
        roll = -math.asin(math.tan(psi) * math.tan(theta))  # g_T's y = g_T's x tan(psi)
        model = make_model(shape="cylinder", friction=mu, cylinder_heading=True)
        X = state(roll=roll, pitch=theta)
        assert np.hypot(*accel(model, X, params=self._params(model, psi))) < 1e-5
        assert abs(accel(model, X, params=self._params(model, 0.0))[1]) > 0.15  # 0.20 m/s^2

    def test_an_axis_has_no_sign(self):
        model = make_model(shape="cylinder", friction=0.15, cylinder_heading=True)
        rng = np.random.default_rng(11)
        for _ in range(10):
            X, u, psi = rng.uniform(-0.3, 0.3, 8), rng.uniform(-0.3, 0.3, 2), rng.uniform(-1, 1)
            np.testing.assert_allclose(
                accel(model, X, u, self._params(model, psi)),
                accel(model, X, u, self._params(model, psi - math.pi)), rtol=1e-9, atol=1e-12)

    @pytest.mark.parametrize("shape", ["cube", "sphere"])
    def test_the_heading_does_not_move_a_cube_or_a_sphere(self, shape):
        plain = make_model(shape=shape, friction=0.2)
        turned = make_model(shape=shape, friction=0.2, cylinder_heading=True)
        X, u = np.array([0.01, -0.02, 0.05, 0.02, 0.1, -0.2, 0.3, 0.4]), np.array([0.1, 0.2])
        np.testing.assert_array_equal(accel(turned, X, u, self._params(turned, 0.8)),
                                      accel(plain, X, u))

    def test_symbolic_and_autodiff_carry_the_heading(self):
        model = make_model(shape="cylinder", friction=0.1, cylinder_heading=True)
        X = np.array([0.03, -0.02, 0.1, 0.05, -0.1, 0.2, 0.4, -0.3])
        u, p = np.array([-0.2, 0.3]), self._params(model, 0.4)
        Xs = MakeVectorContinuousVariable(8, "X")
        us = MakeVectorContinuousVariable(2, "u")
        ps = MakeVectorContinuousVariable(7, "p")
        step = model.discrete_step(Xs, us, ps, 0.02, "rk4")
        env = {**dict(zip(Xs, X)), **dict(zip(us, u)), **dict(zip(ps, p))}
        np.testing.assert_allclose([e.Evaluate(env) for e in step],
                                   model.discrete_step(X, u, p, 0.02, "rk4"), rtol=1e-12,
                                   atol=1e-14)
        z0 = np.concatenate([X, u, p])
        J = ExtractGradient(model.continuous_dynamics(
            *np.split(InitializeAutoDiff(z0).reshape(-1), [8, 10])))
        h = 1e-6
        zp, zm = z0.copy(), z0.copy()
        zp[-1] += h
        zm[-1] -= h
        fd = (model.continuous_dynamics(zp[:8], zp[8:10], zp[10:])
              - model.continuous_dynamics(zm[:8], zm[8:10], zm[10:])) / (2 * h)
        np.testing.assert_allclose(J[:, -1], fd, rtol=1e-5, atol=1e-6)
        assert np.abs(J[2:4, -1]).max() > 0.1  # the heading moves the cylinder
