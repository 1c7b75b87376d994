"""Square-root EKF and UKF (jaxnav.sqrt_filter): equal to the covariance forms in float64, and
positive definite in float32 where the covariance UKF is not."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav as jn
from jaxnav.filters.square_root import chol_update, tria
from models import lorenz_model, simulate

RULES = [jn.ScaledSigmaPoints(), jn.ScaledSigmaPoints(alpha=0.1), jn.CubatureSigmaPoints()]


def test_tria_and_rank_one_updates_against_dense_algebra():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(4, 7))
    L = np.asarray(tria(jnp.asarray(A)))
    assert np.allclose(np.triu(L, 1), 0) and np.all(np.diag(L) >= 0)
    np.testing.assert_allclose(L @ L.T, A @ A.T, atol=1e-12)
    x = 0.3 * rng.normal(size=4)
    for sign in (1.0, -1.0):
        U = np.asarray(chol_update(jnp.asarray(L), jnp.asarray(x), sign))
        np.testing.assert_allclose(U @ U.T, L @ L.T + sign * np.outer(x, x), atol=1e-12)
        assert np.allclose(np.triu(U, 1), 0)


@pytest.mark.parametrize("rule", [None, *RULES], ids=["EKF", "UKF", "UKF alpha 0.1", "CKF"])
def test_square_root_forms_equal_the_covariance_forms(rule):
    model = lorenz_model()
    prior = jn.Gaussian(2.0 * jnp.ones(6), jnp.eye(6))
    _, ys = simulate(model, prior, 60, 3)
    mask = jnp.asarray(np.random.default_rng(1).random(ys.shape) > 0.2)
    ref = jn.ekf(model, prior, ys, mask=mask) if rule is None else jn.ukf(model, prior, ys, mask=mask, sigma_points=rule)
    sq = jn.sqrt_filter(model, prior, ys, mask=mask, unscented=rule is not None, sigma_points=rule)
    for a, b in ((ref.mean, sq.mean), (ref.cov, sq.cov), (ref.pred_cov, sq.pred_cov)):
        np.testing.assert_allclose(b, a, atol=1e-11)
    full = np.asarray(mask).all(axis=1)  # S where nothing is masked (elsewhere its masked rows are the identity)
    np.testing.assert_allclose(sq.innovation_cov[full], ref.innovation_cov[full], atol=1e-11)
    assert sq.log_likelihood == pytest.approx(float(ref.log_likelihood), abs=1e-9)


def _precise():
    """A position-velocity state from a prior of σ 1000, its position measured to 1e-3: the
    update shrinks one direction of P by nine orders of magnitude."""
    A = np.array([[1.0, 1.0], [0.0, 1.0]])

    def model(dtype):
        return jn.GaussianSSM(f=lambda x: jnp.asarray(A, dtype) @ x, h=lambda x: x[:1], Q=np.diag([1e-6, 1e-6]).astype(dtype),
                              R=np.array([[1e-6]], dtype))

    ys = (np.random.default_rng(0).normal(size=(50, 1)) * 1e-3)
    prior = lambda dtype: jn.Gaussian(jnp.zeros(2, dtype), jnp.asarray(np.diag([1e6, 1e6]), dtype))  # noqa: E731
    return model, prior, ys


def test_float32_square_root_ukf_stays_definite_where_the_covariance_ukf_does_not():
    model, prior, ys = _precise()
    rule = jn.CubatureSigmaPoints()
    ref = jn.ukf(model(np.float64), prior(np.float64), jnp.asarray(ys), sigma_points=rule)
    lo64 = np.linalg.eigvalsh(np.asarray(ref.cov)).min(axis=1)
    cov32 = jn.ukf(model(np.float32), prior(np.float32), jnp.asarray(ys, np.float32), sigma_points=rule)
    sq32 = jn.sqrt_filter(model(np.float32), prior(np.float32), jnp.asarray(ys, np.float32), unscented=True,
                          sigma_points=rule)
    assert sq32.cov.dtype == jnp.float32
    lo_cov = np.linalg.eigvalsh(np.asarray(cov32.cov, np.float64)).min(axis=1)
    lo_sq = np.linalg.eigvalsh(np.asarray(sq32.cov, np.float64)).min(axis=1)
    assert lo_cov.min() < 0  # the covariance form lost definiteness
    assert np.all(lo_sq > 0)
    np.testing.assert_allclose(lo_sq[-1], lo64[-1], rtol=1e-3)  # and the square-root one kept float64's
    sq_ekf = jn.sqrt_filter(model(np.float32), prior(np.float32), jnp.asarray(ys, np.float32))
    assert np.all(np.linalg.eigvalsh(np.asarray(sq_ekf.cov, np.float64)).min(axis=1) > 0)


def test_square_root_filter_gradient_matches_finite_differences():
    model, prior, ys = _precise()

    def loglik(r):
        m = jn.GaussianSSM(f=model(np.float64).f, h=model(np.float64).h, Q=model(np.float64).Q, R=jnp.array([[r]]))
        return jn.sqrt_filter(m, prior(np.float64), jnp.asarray(ys), unscented=True).log_likelihood

    g = jax.grad(loglik)(2e-6)
    fd = (loglik(2e-6 * (1 + 1e-6)) - loglik(2e-6 * (1 - 1e-6))) / (4e-12)
    assert g == pytest.approx(float(fd), rel=1e-5)


def test_square_root_filter_refuses_what_it_cannot_do():
    from test_manifold import CircleModel

    with pytest.raises(TypeError, match="needs a Euclidean state"):
        jn.sqrt_filter(CircleModel(), jn.Gaussian(jnp.array([1.0, 0.0]), jnp.array([[0.1]])), jnp.zeros((3, 2)))
    model, prior, ys = _precise()
    with pytest.raises(ValueError, match="sigma_points is for the square-root UKF"):
        jn.sqrt_filter(model(np.float64), prior(np.float64), jnp.asarray(ys), sigma_points=jn.CubatureSigmaPoints())
