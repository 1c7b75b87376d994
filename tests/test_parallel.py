"""Parallel-in-time Kalman filtering and smoothing (associative scans) against the sequential
filters: equal on affine models, the parallel IEKS equal to the sequential one pass for pass."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav as jn
from models import lorenz_model, simulate
from reference import random_linear_model


def controlled(seed, T=300, mask_components=True):
    rng = np.random.default_rng(seed)
    A, B, H, Q, R, m0, P0, ys, us, mask = random_linear_model(rng, 4, 2, 2, T)
    model = jn.GaussianSSM(f=lambda x, u: jnp.asarray(A) @ x + jnp.asarray(B) @ u, h=lambda x: jnp.asarray(H) @ x,
                           Q=Q, R=R)
    full = np.repeat(mask[:, None], 2, 1)
    if mask_components:
        full &= rng.random((T, 2)) > 0.2  # and some single components missing
    return model, jn.Gaussian(jnp.asarray(m0), jnp.asarray(P0)), jnp.asarray(ys), jnp.asarray(us), jnp.asarray(full)


@pytest.mark.parametrize("seed", [0, 1])
def test_parallel_filter_and_smoother_equal_the_sequential_ones_on_a_linear_model(seed):
    model, prior, ys, us, mask = controlled(seed)
    kf = jn.ekf(model, prior, ys, us=us, mask=mask)
    pk = jn.parallel_kalman_filter(model, prior, ys, us=us, mask=mask)
    for a, b in ((kf.mean, pk.mean), (kf.cov, pk.cov), (kf.pred_mean, pk.pred_mean), (kf.pred_cov, pk.pred_cov),
                 (kf.innovation, pk.innovation), (kf.log_likelihood_steps, pk.log_likelihood_steps)):
        np.testing.assert_allclose(b, a, atol=1e-9, rtol=0)
    rts = jn.rts(model, prior, kf, us=us)
    pr = jn.parallel_rts(model, prior, ys, us=us, mask=mask)
    np.testing.assert_allclose(pr.mean, rts.mean, atol=1e-9)
    np.testing.assert_allclose(pr.cov, rts.cov, atol=1e-9)
    np.testing.assert_allclose(pr.initial.mean, rts.initial.mean, atol=1e-9)
    # any linearization point gives the same affine model
    other = jn.parallel_kalman_filter(model, prior, ys, us=us, mask=mask, nominal=jnp.ones((ys.shape[0], 4)) * 7.0)
    np.testing.assert_allclose(other.mean, kf.mean, atol=1e-9)


def test_parallel_ieks_equals_the_sequential_one_pass_for_pass():
    model = lorenz_model()
    prior = jn.Gaussian(2.0 * jnp.ones(6), jnp.eye(6))
    _, ys = simulate(model, prior, 60, 3)
    ys = jnp.asarray(ys)
    eks = jn.iterated_smoother(model, prior, ys, iterations=1)
    seq = jn.iterated_smoother(model, prior, ys, iterations=5, tol=0.0)
    par = jn.parallel_iterated_smoother(model, prior, ys, init=eks, iterations=4, tol=0.0)
    np.testing.assert_allclose(par.mean, seq.mean, atol=1e-9)
    np.testing.assert_allclose(par.cov, seq.cov, atol=1e-9)
    # from the prior pushed through f (a poor start on a chaotic model) it reaches the same MAP
    far = jn.parallel_iterated_smoother(model, prior, ys, iterations=20, tol=1e-9)
    ref = jn.iterated_smoother(model, prior, ys, iterations=20, tol=1e-9)
    assert bool(far.converged) and np.abs(np.asarray(far.mean - ref.mean)).max() < 1e-5


def test_parallel_filter_is_differentiable_and_vmaps():
    model, prior, ys, us, mask = controlled(2, T=60)

    def loglik(scale, fn):
        m = jn.GaussianSSM(f=model.f, h=model.h, Q=model.Q, R=model.R * scale)
        return fn(m, prior, ys, us=us, mask=mask).log_likelihood

    g_par = jax.grad(lambda s: loglik(s, jn.parallel_kalman_filter))(1.3)
    g_seq = jax.grad(lambda s: loglik(s, jn.ekf))(1.3)
    assert g_par == pytest.approx(float(g_seq), rel=1e-8)
    batch = jax.vmap(lambda y: jn.parallel_kalman_filter(model, prior, y, us=us, mask=mask).mean)(jnp.stack([ys, 2 * ys]))
    np.testing.assert_allclose(batch[1], jn.parallel_kalman_filter(model, prior, 2 * ys, us=us, mask=mask).mean,
                               atol=1e-12)


def test_parallel_members_refuse_what_they_cannot_do():
    from test_manifold import CircleModel

    ys = jnp.zeros((5, 2))
    circle = jn.Gaussian(jnp.array([1.0, 0.0]), jnp.array([[0.1]]))
    for fn in (jn.parallel_kalman_filter, jn.parallel_rts, jn.parallel_iterated_smoother):
        with pytest.raises(TypeError, match="needs a Euclidean state"):
            fn(CircleModel(), circle, ys)
    model, prior, ys, us, mask = controlled(3, T=20)
    with pytest.raises(ValueError, match="nominal must have shape"):
        jn.parallel_kalman_filter(model, prior, ys, us=us, nominal=jnp.zeros((3, 4)))
    with pytest.raises(ValueError, match="init must have shape"):
        jn.parallel_iterated_smoother(model, prior, ys, us=us, init=jnp.zeros((3, 4)))
    with pytest.raises(ValueError, match="iterations must be a positive integer"):
        jn.parallel_iterated_smoother(model, prior, ys, us=us, iterations=0)
