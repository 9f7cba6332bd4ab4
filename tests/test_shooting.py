"""ShootingRollout: the predicted states are the model's own steps, the sensitivities its
exact derivatives."""

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

from dart_drake.dynamics import PhysicsModelConfig, PhysicsObjectTrayModel
from dart_drake.dynamics.base import integrate
from dart_drake.dynamics.learned import LearnedObjectTrayModel
from dart_drake.systems.shooting import BACKENDS, ShootingRollout

N = 6
X0 = np.array([0.01, -0.02, 0.05, -0.03, 0.02, -0.01, 0.1, -0.2])


def models():
    yield "cube-stiction", PhysicsObjectTrayModel(PhysicsModelConfig(shape="cube", friction=0.2))
    yield "cube-tanh", PhysicsObjectTrayModel(
        PhysicsModelConfig(shape="cube", friction=0.2, friction_law="tanh"))
    yield "cylinder", PhysicsObjectTrayModel(PhysicsModelConfig(shape="cylinder"))
    yield "sphere", PhysicsObjectTrayModel(PhysicsModelConfig(shape="sphere"))
    yield "learned-cube", LearnedObjectTrayModel(PhysicsModelConfig(shape="cube"))


CASES = [(name, model, method, dt) for name, model in models()
         for method, dt in (("rk4", 0.05), ("semi_implicit_euler", 0.01))]
IDS = [f"{c[0]}-{c[2]}" for c in CASES]


def commands(seed=0):
    return np.random.default_rng(seed).uniform(-0.3, 0.3, size=(N, 2))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name, model, method, dt", CASES, ids=IDS)
def test_rollout_is_the_models_discrete_step(name, model, method, dt, backend):
    dut = ShootingRollout(model, N, dt, method, backend=backend)
    P = model.parameters_for_step(model.nominal_parameters(), dt, method)
    U = commands()
    X = dut.rollout(X0, U, P)
    assert X.shape == (N + 1, 8)
    np.testing.assert_array_equal(X[0], X0)
    x = X0
    for k in range(N):
        x = model.discrete_step(x, U[k], P, dt, method)
        np.testing.assert_allclose(X[k + 1], x, rtol=0, atol=1e-15)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name, model, method, dt", CASES, ids=IDS)
def test_step_jacobians_are_autodiff_of_the_step(name, model, method, dt, backend):
    dut = ShootingRollout(model, N, dt, method, backend=backend)
    P = model.parameters_for_step(model.nominal_parameters(), dt, method)
    U = commands(1)
    X = dut.rollout(X0, U, P)
    A, B = dut.step_jacobians()
    for k in range(N):
        z = InitializeAutoDiff(np.concatenate([X[k], U[k]])).reshape(-1)
        reference = ExtractGradient(model.discrete_step(z[:8], z[8:], P, dt, method))
        np.testing.assert_allclose(A[k], reference[:, :8], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(B[k], reference[:, 8:], rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_sensitivities_chain_the_step_jacobians(backend):
    model = PhysicsObjectTrayModel(PhysicsModelConfig(shape="cube", friction=0.2))
    dut = ShootingRollout(model, N, 0.05, "rk4", backend=backend)
    P = model.parameters_for_step(model.nominal_parameters(), 0.05)
    U = commands(2)
    X = dut.rollout(X0, U, P)
    S = dut.sensitivities()
    assert S.shape == (N + 1, 8, 2 * N)
    np.testing.assert_array_equal(S[0], 0.0)
    # The whole rollout through AutoDiff in U.
    Ua = InitializeAutoDiff(U.reshape(-1)).reshape(N, 2)
    x = X0
    for k in range(N):
        x = model.discrete_step(x, Ua[k], P, 0.05)
        np.testing.assert_allclose(S[k + 1], ExtractGradient(x), rtol=1e-9, atol=1e-12)
        # Causality: a command never moves an earlier state.
        np.testing.assert_array_equal(S[k + 1][:, 2 * (k + 1):], 0.0)
    np.testing.assert_allclose(X[-1], [v.value() for v in x], atol=1e-15)


@pytest.mark.parametrize("backend", BACKENDS)
def test_sensitivities_need_a_rollout(backend):
    dut = ShootingRollout(PhysicsObjectTrayModel(), 2, 0.05, "rk4", backend=backend)
    with pytest.raises(RuntimeError, match="rollout"):
        dut.sensitivities()


@pytest.mark.parametrize("name, model, method, dt", CASES, ids=IDS)
def test_the_compiled_backend_computes_what_numpy_computes(name, model, method, dt):
    """The numba backend runs the same generated statements: its rollout is the float
    rollout bit for bit (both use libm through math); its Jacobians differ from numpy's by
    rounding only (numpy has its own tanh)."""
    P = model.parameters_for_step(model.nominal_parameters(), dt, method)
    U = commands(3)
    reference = ShootingRollout(model, N, dt, method)
    dut = ShootingRollout(model, N, dt, method, backend="numba")
    np.testing.assert_array_equal(dut.rollout(X0, U, P), reference.rollout(X0, U, P))
    S, S_ref = dut.sensitivities(), reference.sensitivities()
    np.testing.assert_allclose(S, S_ref, rtol=0, atol=1e-13 * np.max(np.abs(S_ref)))
    assert dut.backend == "numba" and reference.backend == "numpy"


def test_a_diverging_rollout_gives_non_finite_states_not_an_exception():
    """Python's math raises where the compiled code gives inf or nan: both backends return
    non-finite states from the step that diverged on (the MPC counts the solve failed)."""
    model = PhysicsObjectTrayModel(PhysicsModelConfig(shape="cube", friction=0.2))
    U = np.full((N, 2), 1e300)
    for backend in BACKENDS:
        X = ShootingRollout(model, N, 0.05, "rk4", backend=backend).rollout(
            X0, U, model.nominal_parameters())
        assert np.all(np.isfinite(X[0])) and not np.all(np.isfinite(X[1:]))


def test_an_unknown_backend_is_named():
    with pytest.raises(ValueError, match="backend.*'fortran'"):
        ShootingRollout(PhysicsObjectTrayModel(), 2, 0.05, "rk4", backend="fortran")


def test_integrate_composes_rk4_and_semi_implicit_euler():
    """The one integrator, on a linear system whose steps are known in closed form."""
    A = np.zeros((8, 8))
    A[0, 2] = A[1, 3] = A[4, 6] = A[5, 7] = 1.0  # positions and angles integrate rates
    A[2, 2] = A[3, 3] = -1.0  # damped velocities
    A[6, 4] = A[7, 5] = -4.0  # oscillating rates
    x = np.arange(1.0, 9.0)
    dt = 0.1
    M = np.eye(8) + dt * A + (dt * A) @ (dt * A) / 2 + np.linalg.matrix_power(dt * A, 3) / 6 \
        + np.linalg.matrix_power(dt * A, 4) / 24
    np.testing.assert_allclose(integrate(lambda X, _: A @ X, x, None, dt, "rk4", np.array),
                               M @ x, rtol=1e-14)
    v = x[[2, 3, 6, 7]] + dt * (A @ x)[[2, 3, 6, 7]]
    expected = [x[0] + dt * v[0], x[1] + dt * v[1], v[0], v[1], x[4] + dt * v[2],
                x[5] + dt * v[3], v[2], v[3]]
    np.testing.assert_allclose(
        integrate(lambda X, _: A @ X, x, None, dt, "semi_implicit_euler", np.array), expected,
        rtol=1e-14)
    with pytest.raises(ValueError, match="method"):
        integrate(lambda X, _: X, x, None, dt, "euler", np.array)
