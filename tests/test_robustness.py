"""Numerical safety and input validation: no silent NaN, errors that name the argument."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav as jn
from jaxnav.core.linalg import cholesky, psd_project
from models import lorenz_model


@pytest.mark.parametrize("n", [3, 21, 40])  # 40 takes the fori_loop path
def test_cholesky_matches_lapack_on_pd(n):
    rng = np.random.default_rng(n)
    A = rng.normal(size=(n, n))
    P = A @ A.T + n * np.eye(n)
    np.testing.assert_allclose(cholesky(jnp.asarray(P)), np.linalg.cholesky(P), atol=1e-12)


@pytest.mark.parametrize("n", [4, 40])
def test_cholesky_fallback_on_singular_and_indefinite(n):
    """Rank-deficient or slightly indefinite: LAPACK gives NaN, jaxnav a finite factor of a
    nearby semidefinite matrix (at rounding level for a semidefinite P, about sqrt(δ·scale)
    for a negative eigenvalue −δ)."""
    rng = np.random.default_rng(1)
    V = rng.normal(size=(n, n // 2))
    P = V @ V.T  # rank n/2
    w, U = np.linalg.eigh(P)
    delta = 1e-9
    P_indef = P - delta * np.outer(U[:, 0], U[:, 0])  # one eigenvalue slightly negative
    scale = np.abs(np.diag(P)).max()
    for M, bound in ((P, 1e-10 * scale), (P_indef, 10 * np.sqrt(delta * scale))):
        assert np.isnan(np.asarray(jnp.linalg.cholesky(jnp.asarray(M)))).any()
        L = np.asarray(cholesky(jnp.asarray(M)))
        assert np.all(np.isfinite(L))
        assert np.abs(L @ L.T - M).max() < bound


def test_psd_project():
    P = np.diag([2.0, -1.0, 0.5])
    np.testing.assert_allclose(psd_project(jnp.asarray(P)), np.diag([2.0, 0.0, 0.5]), atol=1e-14)


def test_ukf_with_singular_covariances_stays_finite():
    """Q = 0 and a prior with zero variance in some directions: the sigma-point factor of a
    singular matrix uses the clamped pivots, and the filter continues without NaN."""
    n = 6
    model = jn.GaussianSSM(lorenz_model(n).f, lorenz_model(n).h, np.zeros((n, n)), 0.5 * np.eye(3))
    P0 = np.diag([1.0, 0.0, 1.0, 0.0, 1.0, 0.0])
    prior = jn.Gaussian(np.ones(n), P0)
    ys = np.random.default_rng(0).normal(size=(50, 3))
    for f in (jn.ukf, jn.ekf):
        res = f(model, prior, ys)
        assert np.all(np.isfinite(res.mean)) and np.all(np.isfinite(res.cov))
        assert np.isfinite(res.log_likelihood)
        assert np.linalg.eigvalsh(res.cov).min() > -1e-9


def linear(n=2, m=1):
    return jn.GaussianSSM(lambda x: x, lambda x: x[:m], np.eye(n), np.eye(m)), jn.Gaussian(np.zeros(n), np.eye(n))


def test_validation_errors_name_the_argument():
    model, prior = linear()
    ys = np.zeros((5, 1))
    with pytest.raises(ValueError, match="ys must have shape"):
        jn.ekf(model, prior, np.zeros(5))
    with pytest.raises(ValueError, match="ys has 2 components"):
        jn.ekf(model, prior, np.zeros((5, 2)))
    with pytest.raises(ValueError, match="ys is non-finite where mask marks it observed, at steps 3"):
        bad = ys.copy()
        bad[3] = np.nan
        jn.ukf(model, prior, bad)
    with pytest.raises(ValueError, match="mask must have shape"):
        jn.ekf(model, prior, ys, mask=np.ones(4, bool))
    with pytest.raises(TypeError, match="mask must be boolean"):
        jn.ekf(model, prior, ys, mask=np.ones(5))
    with pytest.raises(ValueError, match="prior.cov must have shape"):
        jn.ekf(model, jn.Gaussian(np.zeros(2), np.eye(3)), ys)
    with pytest.raises(ValueError, match="prior.mean contains non-finite"):
        jn.ekf(model, jn.Gaussian(np.array([0.0, np.inf]), np.eye(2)), ys)
    with pytest.raises(ValueError, match="prior.cov is not symmetric"):
        jn.ekf(model, jn.Gaussian(np.zeros(2), np.array([[1.0, 0.5], [0.0, 1.0]])), ys)
    with pytest.raises(ValueError, match="leading axis T=5"):
        jn.GaussianSSM(lambda x, u: x + u, lambda x: x[:1], np.eye(2), np.eye(1))
        jn.ekf(jn.GaussianSSM(lambda x, u: x + u, lambda x: x[:1], np.eye(2), np.eye(1)), prior, ys,
               us=np.zeros((4, 2)))
    with pytest.raises(ValueError, match="us contains non-finite values at steps 1"):
        us = np.zeros((5, 2))
        us[1, 0] = np.nan
        jn.ekf(jn.GaussianSSM(lambda x, u: x + u, lambda x: x[:1], np.eye(2), np.eye(1)), prior, ys, us=us)
    with pytest.raises(ValueError, match="Q must be a square matrix"):
        jn.GaussianSSM(lambda x: x, lambda x: x, np.eye(2)[:1], np.eye(2))
    with pytest.raises(ValueError, match="ys has 4 steps but the filter result has 5"):
        res = jn.ekf(model, prior, ys)
        jn.two_filter_smoother(model, prior, res, ys[:4])


def test_nan_placeholders_where_masked_do_not_reach_gradients():
    model, prior = linear()
    ys = np.random.default_rng(0).normal(size=(6, 1))
    ys[2] = np.nan
    mask = ~np.isnan(ys[:, 0])

    def ll(q):
        mdl = jn.GaussianSSM(model.f, model.h, q * jnp.eye(2), model.R)
        return jn.ukf(mdl, prior, ys, mask=mask).log_likelihood

    assert np.isfinite(ll(1.0)) and np.isfinite(jax.grad(ll)(1.0))


def test_batched_cholesky_repairs_only_the_failing_matrix():
    """Under (nested) vmap the LAPACK factor is kept for good matrices and the clamped one
    replaces only the failing matrix."""
    rng = np.random.default_rng(2)
    A = rng.normal(size=(2, 3, 5, 5))
    P = A @ np.swapaxes(A, -1, -2) + np.eye(5)
    V = rng.normal(size=(5, 2))
    P[1, 2] = V @ V.T  # singular
    L = np.asarray(jax.vmap(jax.vmap(cholesky))(jnp.asarray(P)))
    assert np.all(np.isfinite(L))
    good = np.ones((2, 3), bool)
    good[1, 2] = False
    np.testing.assert_allclose(L[good], np.linalg.cholesky(P[good]), atol=1e-12)
    np.testing.assert_allclose(L[1, 2] @ L[1, 2].T, P[1, 2], atol=1e-10)


def test_cholesky_derivative_matches_finite_differences():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(4, 4))
    P = A @ A.T + np.eye(4)
    D = rng.normal(size=(4, 4))
    D = D + D.T
    fn = lambda t: cholesky(jnp.asarray(P) + t * D)  # noqa: E731
    _, jvp = jax.jvp(fn, (0.0,), (1.0,))
    fd = (fn(1e-6) - fn(-1e-6)) / 2e-6
    np.testing.assert_allclose(jvp, fd, atol=1e-7)
    g = jax.grad(lambda M: jnp.sum(cholesky(M) ** 2))(jnp.asarray(P))
    assert np.all(np.isfinite(g))
