"""Particle smoothers, lineages and interval models, against exact Kalman/RTS results."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav as jn
from jaxnav.smoothers.particle import lineage_paths

from models import LG_A as A, LG_H as H, LG_M0 as M0, LG_P0 as P0, LG_Q as Q, LG_R as R, linear_gaussian
T = 12


@pytest.fixture(scope="module")
def linear():
    model, prior, ys = linear_gaussian(T)
    mask = jnp.asarray(np.arange(T) % 4 != 2)
    exact = jn.rts(model, prior, jn.ekf(model, prior, ys, mask=mask))  # exact for a linear model
    return model, prior, ys, mask, exact


def test_ancestors_compose_over_unstored_steps(linear):
    """Stored every 2nd step, the traced lineages are those of the every-step run (same key)."""
    model, prior, ys, mask, _ = linear
    key = jax.random.PRNGKey(3)
    every = jn.bootstrap_pf(model, prior, ys, key=key, num_particles=50, mask=mask, ess_threshold=0.9, keep_particles=True)
    second = jn.bootstrap_pf(model, prior, ys, key=key, num_particles=50, mask=mask, ess_threshold=0.9, save_every=2,
                             keep_particles=True)
    assert np.asarray(every.resampled).sum() >= 3
    full, sub = lineage_paths(every.particles, every.ancestors), lineage_paths(second.particles, second.ancestors)
    assert np.array_equal(np.asarray(full)[1::2], np.asarray(sub))
    # The lineage mean at the last epoch is the filter's weighted mean.
    lm = jn.lineage_mean(model, every)
    assert np.allclose(lm.mean[-1], every.mean[-1], atol=1e-12)


def test_ffbs_matches_rts(linear):
    model, prior, ys, mask, exact = linear
    keys = jax.random.split(jax.random.PRNGKey(0), 4)

    def one(k):
        k1, k2 = jax.random.split(k)
        res = jn.bootstrap_pf(model, prior, ys, key=k1, num_particles=400, mask=mask, keep_particles=True)
        return jn.ffbs(model, res, key=k2, num_samples=200)[0]

    sm = jax.vmap(one)(keys)
    sd = np.sqrt(np.diagonal(np.asarray(exact.cov), axis1=1, axis2=2))
    z = (np.asarray(sm.mean).mean(axis=0) - np.asarray(exact.mean)) / sd
    assert np.sqrt(np.mean(z**2)) < 0.15, z
    ratio = np.asarray(sm.cov).mean(axis=0)[:, [0, 1], [0, 1]] / sd**2
    assert np.all(np.abs(ratio.mean(axis=0) - 1) < 0.15), ratio.mean(axis=0)


def test_ups_close_to_rts_and_beats_the_filter(linear):
    """The unscented particle smoother's means converge to the exact RTS smoother's (RMS error
    in smoothed σ, averaged over 4 seeds: Monte Carlo error, so ~1/√N; measured 0.35 at N = 300
    and 0.11 at 1200, seeds 0-3, where single seeds at 300 range 0.14-0.55), and at each N they
    are closer to it than the filter's means (≈ 0.5: the filter lacks the later data)."""
    model, prior, ys, mask, exact = linear
    sd = np.sqrt(np.diagonal(np.asarray(exact.cov), axis1=1, axis2=2))
    rms = lambda m: np.sqrt(np.mean(((np.asarray(m) - np.asarray(exact.mean)) / sd) ** 2))  # noqa: E731
    err = {}
    for n in (300, 1200):
        runs = []
        for seed in range(4):
            res = jn.upf(model, prior, ys, key=jax.random.PRNGKey(seed), num_particles=n, mask=mask,
                         keep_particles=True)
            sm = jn.ups(model, prior, res)
            assert np.all(np.isfinite(sm.cov))
            runs.append((rms(sm.mean), rms(res.mean)))
        err[n] = np.mean(runs, axis=0)
        assert err[n][0] < err[n][1], (n, runs)  # smoothed beats filtered
    assert err[1200][0] < 0.6 * err[300][0] and err[1200][0] < 0.2, err


def test_rbps_with_trivial_nonlinear_part_is_rts():
    """x_n evolves on its own and nothing depends on it, so every lineage's Kalman part is the
    same filter and the RBPS's linear part is the RTS smoother to 1e-10."""
    model = jn.MixedLinearSSM(lambda xn: (0.5 * xn, jnp.zeros((1, 2)), jnp.zeros(2), jnp.asarray(A)),
                              lambda xn: (jnp.zeros(1), jnp.asarray(H)), [[1.0]], Q, R, dn=1)
    lin = jn.GaussianSSM(f=lambda x: jnp.asarray(A) @ x, h=lambda x: jnp.asarray(H) @ x, Q=Q, R=R)
    rng = np.random.default_rng(2)
    ys = jnp.asarray(rng.normal(size=(T, 1)))
    mask = jnp.asarray(np.arange(T) % 3 != 1)
    prior = jn.Gaussian(jnp.concatenate([jnp.zeros(1), jnp.asarray(M0)]), jnp.asarray(np.diag([2.0, *np.diag(P0)])))
    res = jn.rbpf(model, prior, ys, key=jax.random.PRNGKey(0), num_particles=16, mask=mask, keep_particles=True)
    sm = jn.rbps(model, res)
    lp = jn.Gaussian(jnp.asarray(M0), jnp.asarray(P0))
    ref = jn.rts(lin, lp, jn.ekf(lin, lp, ys, mask=mask))
    assert np.abs(np.asarray(sm.mean)[:, 1:] - np.asarray(ref.mean)).max() < 1e-10
    assert np.abs(np.asarray(sm.cov)[:, 1:, 1:] - np.asarray(ref.cov)).max() < 1e-10


def test_interval_model_is_exact_for_a_linear_model(linear):
    """K steps as one: composed transition and accumulated noise are exact for a linear
    model, so the EKF on blocks equals the step-by-step EKF at the block ends."""
    model, prior, ys, _, _ = linear
    mask = jnp.asarray(np.arange(T) % 3 == 2)
    steps = jn.ekf(model, prior, ys, mask=mask)
    us = jnp.zeros((T, 1))  # the interval model needs a leading axis to block
    step_model = jn.GaussianSSM(f=lambda x, u: jnp.asarray(A) @ x, h=lambda x: jnp.asarray(H) @ x, Q=Q, R=R)
    yb, ub, mb = jn.interval_data(3, ys, us, mask)
    blocks = jn.ekf(jn.interval(step_model), prior, yb, us=ub, mask=mb)
    assert np.abs(np.asarray(blocks.mean) - np.asarray(steps.mean)[2::3]).max() < 1e-10
    assert np.abs(np.asarray(blocks.cov) - np.asarray(steps.cov)[2::3]).max() < 1e-10
    assert abs(float(blocks.log_likelihood) - float(steps.log_likelihood)) < 1e-10
    # The noise fixed along a reference path is the same for a linear model.
    refs = jnp.concatenate([prior.mean[None], blocks.mean[:-1]])
    fixed = jn.ekf(jn.interval(step_model), prior, yb, us=jn.interval_noise(step_model, refs, ub), mask=mb)
    assert np.abs(np.asarray(fixed.cov) - np.asarray(blocks.cov)).max() < 1e-12
    with pytest.raises(ValueError, match="inside a block"):
        jn.interval_data(4, ys, us, mask)


def test_smoothers_need_kept_particles(linear):
    model, prior, ys, mask, _ = linear
    res = jn.bootstrap_pf(model, prior, ys, key=jax.random.PRNGKey(0), num_particles=10, mask=mask)
    with pytest.raises(ValueError, match="keep_particles"):
        jn.ffbs(model, res, key=jax.random.PRNGKey(1))
    kept = jn.bootstrap_pf(model, prior, ys, key=jax.random.PRNGKey(0), num_particles=10, mask=mask, keep_particles=True)
    with pytest.raises(ValueError, match="upf result"):
        jn.ups(model, prior, kept)


class _Drift(jn.GaussianSSM):
    """x' = x + u: K steps combine exactly into one step of the summed controls."""

    def combine(self, us):
        return us.sum(0)


def test_ups_block_equals_the_per_step_smoother_where_the_combined_step_is_exact():
    """ups(block=b) re-predicts each lineage through the same combined steps as upf(block=b);
    where the steps combine exactly both equal the per-step UPF and UPS (same key). block
    needs an interval model, as for upf."""
    h = lambda x: jnp.stack([x[0] + 0.1 * x[1] ** 2, x[1]])  # noqa: E731  nonlinear, so the sigma points matter
    model = _Drift(f=lambda x, u: x + u, h=h, Q=0.01 * jnp.eye(2), R=0.2 * jnp.eye(2))
    K, J = 4, 8
    us = jnp.tile(jnp.array([[0.1, -0.05]]), (K * J, 1))
    ys = 0.5 * jax.random.normal(jax.random.PRNGKey(0), (K * J, 2))
    yb, ub, mb = jn.interval_data(K, ys, us, jnp.zeros(K * J, bool).at[K - 1::K].set(True))
    prior, im = jn.Gaussian(jnp.zeros(2), jnp.eye(2)), jn.interval(model)
    inputs = jn.interval_noise(model, jnp.zeros((J, 2)), ub)

    def smoothed(b):
        res = jn.upf(im, prior, yb, key=jax.random.PRNGKey(2), num_particles=32, us=inputs, mask=mb,
                     keep_particles=True, block=b)
        return res, jn.ups(im, prior, res, us=inputs, block=b)

    (res, steps), (_, sm) = smoothed(False), smoothed(2)  # combined steps of 2 (block=True: upf's own test)
    np.testing.assert_allclose(sm.mean, steps.mean, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sm.cov, steps.cov, rtol=1e-8, atol=1e-13)
    with pytest.raises(ValueError, match="block must be False, True or a positive number of steps"):
        jn.ups(im, prior, res, us=inputs, block=0)
    with pytest.raises(ValueError, match="block=True needs a jaxnav.interval"):
        jn.ups(model, prior, res, us=inputs, block=True)
