"""A transition matrix held over each gap between measurements (jaxnav.core.gap_held): on a
nonlinear, partly observed model with a data-dependent fix pattern, the matrices are the
Jacobians at the first step after each update, held; the EKF and RTS smoother that use them
equal a NumPy EKF/RTS given the same matrices; with the Jacobian of every step they are jaxnav's
EKF and RTS smoother."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav as jn
from jaxnav.core.gap_held import GivenJacobian, HeldInputs, gap_held_jacobians
from models import lorenz96_step
from reference import given_matrix_eks

N, T = 6, 60


@pytest.fixture(scope="module")
def problem():
    rng = np.random.default_rng(2)
    f = lambda x, u: lorenz96_step(x, forcing=8.0 + u)  # noqa: E731
    h = lambda x: x[::2] + 0.05 * x[::2] ** 2  # noqa: E731
    Q, R = 0.02 * np.eye(N), 0.3 * np.eye(N // 2)
    m0, P0 = 8.0 + rng.normal(size=N), 0.2 * np.eye(N)
    us = 0.5 * rng.normal(size=T)
    x, ys = m0 + 0.4 * rng.normal(size=N), []
    for k in range(T):
        x = np.asarray(f(x, us[k])) + np.sqrt(0.02) * rng.normal(size=N)
        ys.append(np.asarray(h(x)) + np.sqrt(0.3) * rng.normal(size=N // 2))
    mask = np.zeros(T, bool)
    mask[[3, 4, 9, 20, 21, 22, 40, 59]] = True  # gaps of 1 to 18 steps
    model = jn.GaussianSSM(f=f, h=h, Q=Q, R=R)
    return model, f, h, Q, R, jn.Gaussian(jnp.asarray(m0), jnp.asarray(P0)), np.array(ys), us, mask


def test_matrices_are_held_from_the_first_step_after_each_update(problem):
    model, f, h, Q, R, prior, ys, us, mask = problem
    F = np.asarray(gap_held_jacobians(model, prior, ys, us=jnp.asarray(us), mask=mask))
    res = jn.ekf(GivenJacobian(model), prior, ys, us=HeldInputs(jnp.asarray(F), jnp.asarray(us)), mask=mask)
    start = np.concatenate([prior.mean[None], np.asarray(res.mean)[:-1]])  # the mean each step starts from
    fresh = np.concatenate([[True], mask[:-1]])
    for k in range(T):
        if fresh[k]:
            np.testing.assert_allclose(F[k], jax.jacfwd(f)(start[k], us[k]), rtol=0, atol=1e-12)
        else:
            assert np.array_equal(F[k], F[k - 1])
    assert not np.allclose(F[30], jax.jacfwd(f)(start[30], us[30]), atol=1e-2)  # held: not the step's own


def test_given_matrices_filter_and_smooth_as_the_numpy_reference(problem):
    model, f, h, Q, R, prior, ys, us, mask = problem
    F = gap_held_jacobians(model, prior, ys, us=jnp.asarray(us), mask=mask)
    held_us = HeldInputs(F, jnp.asarray(us))
    res = jn.ekf(GivenJacobian(model), prior, ys, us=held_us, mask=mask)
    sm = jn.rts(GivenJacobian(model), prior, res, us=held_us)
    ref_f, ref_s = given_matrix_eks(f, h, Q, R, np.asarray(F), np.asarray(prior.mean), np.asarray(prior.cov), ys, us,
                                    mask)
    np.testing.assert_allclose(res.mean, ref_f, rtol=0, atol=1e-6)
    np.testing.assert_allclose(sm.mean, ref_s, rtol=0, atol=1e-6)
    plain = jn.rts(model, prior, jn.ekf(model, prior, ys, us=jnp.asarray(us), mask=mask), us=jnp.asarray(us))
    assert np.abs(np.asarray(plain.mean) - ref_s).max() > 1e-2  # held over the gaps: another smoother


def test_every_steps_own_jacobian_gives_the_ekf_and_rts(problem):
    model, f, h, Q, R, prior, ys, us, mask = problem
    res = jn.ekf(model, prior, ys, us=jnp.asarray(us), mask=mask)
    start = jnp.concatenate([prior.mean[None], res.mean[:-1]])
    F = jax.vmap(jax.jacfwd(f))(start, jnp.asarray(us))
    given = jn.ekf(GivenJacobian(model), prior, ys, us=HeldInputs(F, jnp.asarray(us)), mask=mask)
    np.testing.assert_allclose(given.mean, res.mean, rtol=0, atol=1e-12)
    np.testing.assert_allclose(given.cov, res.cov, rtol=0, atol=1e-12)
    sm = jn.rts(model, prior, res, us=jnp.asarray(us))
    sm_given = jn.rts(GivenJacobian(model), prior, given, us=HeldInputs(F, jnp.asarray(us)))
    np.testing.assert_allclose(sm_given.mean, sm.mean, rtol=0, atol=1e-10)


def test_refuses_a_manifold_model():
    from jaxnav.nav.ins_model import InsModel

    with pytest.raises(TypeError, match="Euclidean"):
        GivenJacobian(InsModel(jnp.zeros(3), 1e-3, 1e-4))


def test_stored_every_block_the_smoother_is_the_same_at_those_epochs(problem):
    """With fixes at block ends, the smoother on stored blocks (its cross-covariance from the
    composed transition, whose derivative is the held matrices' product) equals the step-by-step
    one at the stored epochs."""
    model, f, h, Q, R, prior, ys, us, _ = problem
    K = 5
    mask = np.zeros(T, bool)
    mask[[4, 14, 29, 44, 59]] = True
    F = gap_held_jacobians(model, prior, ys, us=jnp.asarray(us), mask=mask)
    held_us, given = HeldInputs(F, jnp.asarray(us)), GivenJacobian(model)
    every = jn.rts(given, prior, jn.ekf(given, prior, ys, us=held_us, mask=mask), us=held_us)
    blocks = jn.rts(given, prior, jn.ekf(given, prior, ys, us=held_us, mask=mask, save_every=K), us=held_us)
    np.testing.assert_allclose(blocks.mean, every.mean[K - 1::K], rtol=0, atol=1e-9)
    np.testing.assert_allclose(blocks.cov, every.cov[K - 1::K], rtol=0, atol=1e-9)
