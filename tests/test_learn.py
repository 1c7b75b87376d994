"""Gradient tuning: parameterizations, finite-difference gradients, recovery of a known Q."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav as jn
from jaxnav.learn import alpha_from_raw, alpha_to_raw, cov_from_raw, cov_to_raw, tune

A = np.array([[1.0, 0.1], [0.0, 0.9]])
H = np.array([[1.0, 0.0]])
Q_TRUE, R = np.diag([0.02, 0.05]), np.array([[0.1]])
PRIOR = jn.Gaussian(jnp.zeros(2), jnp.eye(2))


def data(runs=32, T=100, seed=0):
    rng = np.random.default_rng(seed)
    ys = np.zeros((runs, T, 1))
    for r in range(runs):
        x = rng.normal(size=2)
        for k in range(T):
            x = A @ x + np.linalg.cholesky(Q_TRUE) @ rng.normal(size=2)
            ys[r, k] = H @ x + np.sqrt(R[0]) * rng.normal(size=1)
    return jnp.asarray(ys)


def nll(raw, ys):
    """Per-step negative log-likelihood; raw (2, 2) is log-Cholesky, raw (2,) log-diagonal."""
    Q = cov_from_raw(raw) if raw.ndim == 2 else jnp.diag(jnp.exp(raw))
    model = jn.GaussianSSM(f=lambda x: jnp.asarray(A) @ x, h=lambda x: jnp.asarray(H) @ x, Q=Q, R=R)
    return -jnp.mean(jax.vmap(lambda y: jn.ukf(model, PRIOR, y).log_likelihood)(ys)) / ys.shape[1]


def test_parameterizations_round_trip():
    P = np.array([[2.0, 0.3], [0.3, 0.5]])
    assert np.allclose(cov_from_raw(cov_to_raw(P)), P, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(np.asarray(cov_from_raw(jnp.array([[-5.0, 0.0], [9.0, 4.0]])))) > 0)
    for a in (1e-3, 0.15, 0.9):
        assert np.isclose(alpha_from_raw(alpha_to_raw(a)), a)
    assert 0 < float(alpha_from_raw(-50.0)) <= 1 and float(alpha_from_raw(50.0)) > 0


def test_loss_gradient_matches_finite_differences():
    ys = data(runs=4, T=30)
    raw = cov_to_raw(10 * Q_TRUE).at[1, 0].set(0.1)
    g = jax.grad(nll)(raw, ys)
    h = 1e-5
    for idx in [(0, 0), (1, 0), (1, 1)]:
        e = jnp.zeros((2, 2)).at[idx].set(h)
        fd = (nll(raw + e, ys) - nll(raw - e, ys)) / (2 * h)
        assert abs(float(g[idx]) - float(fd)) < 1e-6 * max(1.0, abs(float(fd))), (idx, g[idx], fd)


def test_tune_recovers_process_noise():
    """From Q off by 100×, maximum likelihood over 128 simulated sequences recovers the true
    diagonal within 20 % (measured: 3 %) (log-diagonal parameterization: with only the first component
    observed, a full Q's off-diagonal is barely identifiable from this much data)."""
    ys = data(runs=128, T=200)
    res = tune(lambda raw: nll(raw, ys), jnp.log(100 * jnp.diag(Q_TRUE)), steps=400, progress=False)
    Q_fit = np.diag(np.exp(np.asarray(res.params)))
    assert res.loss[-1] < res.loss[0] and res.best_loss <= res.loss.min() + 1e-12
    assert np.allclose(np.diag(Q_fit), np.diag(Q_TRUE), rtol=0.2), Q_fit


def test_tune_rejects_non_finite_loss():
    with pytest.raises(FloatingPointError, match="not finite"):
        tune(lambda p: jnp.log(p - 10.0), jnp.asarray(1.0), steps=3, progress=False)
