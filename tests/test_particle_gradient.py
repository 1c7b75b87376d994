"""Gradients through particle filters: the resampling score term makes Ẑ·∇log Ẑ unbiased for
∇p(y), checked against the Kalman filter's exact gradient on a linear-Gaussian model."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav as jn
from models import LG_A, LG_H, LG_Q, LG_R, linear_gaussian

_, PRIOR, YS = linear_gaussian(10)
THETA = jnp.array([0.3, 0.9])  # (log Q scale, A[1, 1]): a noise and a dynamics parameter


def model(theta):
    A = jnp.asarray(LG_A).at[1, 1].set(theta[1])
    return jn.GaussianSSM(f=lambda x: A @ x, h=lambda x: jnp.asarray(LG_H) @ x, Q=jnp.exp(theta[0]) * LG_Q, R=LG_R)


def pf_gradients(mode, scheme, runs=4000, N=32):
    def one(key):
        def ll(theta):  # resample at every step: the score term matters most
            return jn.bootstrap_pf(model(theta), PRIOR, YS, key=key, num_particles=N, resampling_scheme=scheme, ess_threshold=1.0,
                                   resampling_gradient=mode).log_likelihood
        return jax.value_and_grad(ll)(THETA)

    return jax.jit(jax.vmap(one))(jax.random.split(jax.random.PRNGKey(0), runs))


@pytest.mark.parametrize("scheme", ["systematic", "multinomial"])
def test_score_gradient_is_unbiased_and_plain_one_is_not(scheme):
    ll_kf, g_kf = jax.value_and_grad(lambda th: jn.ekf(model(th), PRIOR, YS).log_likelihood)(THETA)
    z = {}
    for mode in ("score", "none"):
        ll, g = pf_gradients(mode, scheme)
        # E[(Ẑ/Z) ∇log Ẑ] = ∇p(y)/p(y) = ∇log p(y), the Kalman filter's gradient.
        est = np.exp(np.asarray(ll) - float(ll_kf))[:, None] * np.asarray(g)
        z[mode] = (est.mean(0) - np.asarray(g_kf)) / (est.std(0, ddof=1) / np.sqrt(est.shape[0]))
        lls = np.asarray(ll)
    # measured (seed 0): score |z| ≤ 0.4 for both schemes; none z = -7 … -22
    assert np.all(np.abs(z["score"]) < 4), z
    assert np.any(np.abs(z["none"]) > 4), z
    assert np.all(np.isfinite(lls))


@pytest.mark.optimized  # bit for bit as users compile it (at LLVM level 0 one product rounds 1 ulp apart)
def test_resampling_gradient_leaves_forward_pass_unchanged():
    key = jax.random.PRNGKey(3)
    a, b = (jn.bootstrap_pf(model(THETA), PRIOR, YS, key=key, num_particles=64, resampling_gradient=m) for m in ("score", "none"))
    assert np.array_equal(a.mean, b.mean) and np.array_equal(a.log_likelihood_steps, b.log_likelihood_steps)
    with pytest.raises(ValueError, match="resampling_gradient"):
        jn.bootstrap_pf(model(THETA), PRIOR, YS, key=key, num_particles=8, resampling_gradient="soft")
