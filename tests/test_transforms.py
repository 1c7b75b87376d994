"""Filters compose with jit, vmap and grad."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav as jn
from models import lorenz_model, simulate

N = 6


@pytest.fixture(scope="module")
def data():
    model = lorenz_model(N)
    prior = jn.Gaussian(jnp.full(N, 1.0), 0.5 * jnp.eye(N))
    runs = [simulate(model, prior, 40, seed) for seed in range(4)]
    ys = np.stack([r[1] for r in runs])
    mask = np.random.default_rng(9).random(ys.shape[:2]) > 0.2
    return model, prior, ys, mask


@pytest.mark.parametrize("filt", [jn.ekf, jn.ukf])
def test_vmap_equals_loop(data, filt):
    model, prior, ys, mask = data
    batched = jax.vmap(lambda y, mk: filt(model, prior, y, mask=mk))(ys, mask)
    for i in range(ys.shape[0]):
        one = filt(model, prior, ys[i], mask=mask[i])
        np.testing.assert_allclose(batched.mean[i], one.mean, atol=1e-12, rtol=0)
        np.testing.assert_allclose(batched.cov[i], one.cov, atol=1e-12, rtol=0)
        np.testing.assert_allclose(batched.log_likelihood[i], one.log_likelihood, atol=1e-10, rtol=0)


def test_vmap_over_models_and_smoothers(data):
    """A batch of models (a Q grid) in one call, smoothers included."""
    model, prior, ys, mask = data
    scales = jnp.array([0.5, 1.0, 2.0])
    models = jax.vmap(lambda s: jn.GaussianSSM(model.f, model.h, s * model.Q, model.R))(scales)

    def run(mdl):
        res = jn.ukf(mdl, prior, ys[0], mask=mask[0])
        return res.log_likelihood, jn.urts(mdl, prior, res).mean

    ll, sm = jax.vmap(run)(models)
    for i, s in enumerate(scales):
        mdl = jn.GaussianSSM(model.f, model.h, s * model.Q, model.R)
        res = jn.ukf(mdl, prior, ys[0], mask=mask[0])
        np.testing.assert_allclose(ll[i], res.log_likelihood, atol=1e-10)
        np.testing.assert_allclose(sm[i], jn.urts(mdl, prior, res).mean, atol=1e-10)


def central_difference(fn, x, h):
    """Five-point central difference, truncation error O(h⁴)."""
    return (-fn(x + 2 * h) + 8 * fn(x + h) - 8 * fn(x - h) + fn(x - 2 * h)) / (12 * h)


@pytest.mark.parametrize("filt", ["ekf", "ukf"])
def test_grad_wrt_noise_matches_finite_differences(data, filt):
    model, prior, ys, mask = data

    def loglik(log_q, log_r):
        mdl = jn.GaussianSSM(model.f, model.h, jnp.exp(log_q) * jnp.eye(N), jnp.exp(log_r) * jnp.eye(3))
        res = getattr(jn, filt)(mdl, prior, ys[0], mask=mask[0])
        return res.log_likelihood

    x = (jnp.log(0.05), jnp.log(0.5))
    g = jax.jit(jax.grad(loglik, argnums=(0, 1)))(*x)
    fd_q = central_difference(lambda a: loglik(a, x[1]), x[0], 1e-5)
    fd_r = central_difference(lambda b: loglik(x[0], b), x[1], 1e-5)
    np.testing.assert_allclose(g[0], fd_q, rtol=1e-6)
    np.testing.assert_allclose(g[1], fd_r, rtol=1e-6)


@pytest.mark.parametrize("alpha, rtol", [(1.0, 1e-6), (0.15, 1e-6), (0.01, 2e-3)])
def test_grad_wrt_alpha_matches_finite_differences(data, alpha, rtol):
    """At small α the log-likelihood itself carries rounding noise of order eps/α² per step
    (the UT becomes a second difference), so finite differences, not the gradient, limit
    the comparison there: step h = 0.1 α and a tolerance that matches that noise."""
    model, prior, ys, mask = data

    def loglik(a):
        rule = jn.ScaledSigmaPoints(alpha=a)
        return jn.ukf(model, prior, ys[1], mask=mask[1], sigma_points=rule).log_likelihood

    g = jax.grad(loglik)(jnp.asarray(alpha))
    fd = central_difference(loglik, jnp.asarray(alpha), 0.1 * alpha if alpha < 0.1 else 1e-3 * alpha)
    assert np.isfinite(g)
    np.testing.assert_allclose(g, fd, rtol=rtol)


def test_grad_through_smoother(data):
    model, prior, ys, mask = data

    def loss(log_q):
        mdl = jn.GaussianSSM(model.f, model.h, jnp.exp(log_q) * jnp.eye(N), model.R)
        res = jn.ekf(mdl, prior, ys[2], mask=mask[2])
        return jnp.sum(jn.rts(mdl, prior, res).mean ** 2)

    x = jnp.log(0.05)
    np.testing.assert_allclose(jax.grad(loss)(x), central_difference(loss, x, 1e-5), rtol=1e-6)


def test_model_is_a_differentiable_pytree(data):
    """grad with respect to the model itself returns dQ and dR in a GaussianSSM."""
    model, prior, ys, mask = data
    g = jax.grad(lambda mdl: jn.ekf(mdl, prior, ys[0], mask=mask[0]).log_likelihood)(model)
    assert isinstance(g, jn.GaussianSSM) and g.Q.shape == (N, N) and np.all(np.isfinite(g.Q))


def test_float32_runs_in_float32(data):
    model, prior, ys, mask = data
    with jax.enable_x64(False):
        m32 = jn.GaussianSSM(model.f, model.h, np.float32(model.Q), np.float32(model.R))
        p32 = jn.Gaussian(np.float32(prior.mean), np.float32(prior.cov))
        res = jn.ukf(m32, p32, np.float32(ys[0]), mask=mask[0])
        assert res.mean.dtype == jnp.float32
    ref = jn.ukf(model, prior, ys[0], mask=mask[0])
    np.testing.assert_allclose(res.mean, ref.mean, atol=1e-3)
