"""Particle filters and resampling, against the exact Kalman filter and exact expectations."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav as jn
from jaxnav.core import resampling
from reference import kalman_filter

from models import LG_A as A, LG_H as H, LG_M0 as M0, LG_P0 as P0, LG_Q as Q, LG_R as R, linear_gaussian
T = 12


@pytest.fixture(scope="module")
def linear():
    model, prior, ys = linear_gaussian(T)
    ys = np.asarray(ys)
    mask = np.ones(T, bool)
    mask[[3, 7, 8]] = False
    km, kP, ll = kalman_filter(A, np.zeros((2, 1)), H, Q, R, M0, P0, ys, np.zeros((T, 1)), mask)
    return model, prior, jnp.asarray(ys), jnp.asarray(mask), km, kP, ll


@pytest.mark.parametrize("scheme", sorted(resampling.SCHEMES))
def test_resampling_keeps_expected_offspring(scheme):
    w = np.array([0.05, 0.1, 0.0, 0.15, 0.3, 0.4])
    n, draws = w.size, 4000
    log_w = jnp.log(jnp.asarray(w))  # one zero weight: log 0 = −inf
    keys = jax.random.split(jax.random.PRNGKey(0), draws)
    idx = jax.vmap(lambda k: resampling.SCHEMES[scheme](k, log_w))(keys)
    counts = np.asarray(jax.vmap(lambda i: jnp.bincount(i, length=n))(idx))
    assert np.all(counts.sum(axis=1) == n) and np.all(counts[:, 2] == 0)
    mean, se = counts.mean(axis=0), counts.std(axis=0) / np.sqrt(draws)
    assert np.all(np.abs(mean - n * w) <= 4 * se + 1e-12), (mean, n * w, se)
    if scheme in ("systematic", "residual"):  # at least ⌊N·w⌋ copies; systematic at most ⌈N·w⌉
        assert np.all(counts >= np.floor(n * w))
    if scheme == "systematic":
        assert np.all(counts <= np.ceil(n * w))


def test_ess_and_normalize():
    log_w = jnp.log(jnp.array([0.5, 0.25, 0.25]))
    lw, total = resampling.normalize(log_w + 3.0)
    assert np.allclose(np.exp(lw), [0.5, 0.25, 0.25]) and np.isclose(total, 3.0)
    assert np.isclose(resampling.ess(lw), 1 / (0.25 + 2 * 0.0625))
    lw, total = resampling.normalize(jnp.full(3, -jnp.inf))
    assert np.allclose(np.exp(lw), 1 / 3) and total == -np.inf


RUNS = {"bootstrap": jn.bootstrap_pf, "upf": jn.upf,
        "upf_transition": lambda *a, **k: jn.upf(*a, covariance="transition", **k)}


@pytest.mark.parametrize("filt", sorted(RUNS))
def test_likelihood_estimate_is_unbiased(linear, filt):
    """E[exp(ℓ̂)] = exp(ℓ): the mean over seeds of exp(ℓ̂ − ℓ_Kalman) is 1 within 4 standard
    errors; unobserved steps contribute exactly 0."""
    model, prior, ys, mask, _, _, ll = linear
    run = RUNS[filt]
    seeds = 400
    keys = jax.random.split(jax.random.PRNGKey(1), seeds)
    res = jax.vmap(lambda k: run(model, prior, ys, key=k, num_particles=100, mask=mask))(keys)
    z = np.exp(np.asarray(res.log_likelihood) - ll)
    assert abs(z.mean() - 1) < 4 * z.std() / np.sqrt(seeds), (z.mean(), z.std())
    assert np.all(np.asarray(res.log_likelihood_steps)[:, ~np.asarray(mask)] == 0)


@pytest.mark.parametrize("filt", sorted(RUNS))
def test_means_converge_to_kalman(linear, filt):
    model, prior, ys, mask, km, kP, _ = linear
    run = RUNS[filt]
    sd = np.sqrt(np.diagonal(kP, axis1=1, axis2=2))
    errs = {}
    for n in (100, 10_000):
        keys = jax.random.split(jax.random.PRNGKey(2), 8)
        res = jax.vmap(lambda k: run(model, prior, ys, key=k, num_particles=n, mask=mask))(keys)
        errs[n] = np.sqrt(np.mean(((np.asarray(res.mean) - km) / sd) ** 2))
        cov_err = np.abs(np.asarray(res.cov).mean(axis=0) - kP).max() / kP.max()
    assert errs[10_000] < errs[100] / 4, errs  # Monte Carlo error ∝ 1/√N: expect ≈ 10×
    # In posterior standard deviations. The UPF's RMS over 8 seeds is itself noisy: 0.039-0.053
    # over 12 sets of seeds (threefry and SplitMix64 streams alike), so 0.05 was a coin toss.
    assert errs[10_000] < 0.075, errs
    assert cov_err < 0.05


def test_likelihood_weighted_upf_is_biased_and_says_so(linear):
    """The report's UPF weight p(y|x') alone (q already conditions on y, so y counts twice) is
    not an importance weight. Measured here on the linear model (9 fixes): the log-likelihood
    estimate is biased by about +2.3 nats (a factor 10; the importance weight's is within its
    Monte Carlo error, tested above), the cloud's variance is about twice the Kalman filter's,
    and the mean stays ~0.3 σ off at N = 10⁴ (0.04 σ with the importance weight)."""
    model, prior, ys, mask, km, kP, ll = linear
    keys = jax.random.split(jax.random.PRNGKey(1), 32)
    res = jax.vmap(lambda k: jn.upf(model, prior, ys, key=k, num_particles=200, mask=mask, weight="likelihood"))(keys)
    bias = np.asarray(res.log_likelihood) - ll
    assert bias.mean() > 1.5 and bias.mean() > 10 * bias.std() / np.sqrt(32), (bias.mean(), bias.std())
    var_ratio = np.asarray(res.cov).mean(0).diagonal(axis1=1, axis2=2) / kP.diagonal(axis1=1, axis2=2)
    assert var_ratio.mean() > 1.5, var_ratio
    with pytest.raises(ValueError, match="weight must be one of"):
        jn.UnscentedProposal(weight="prior")
    with pytest.raises(ValueError, match="covariance='particle' only"):
        jn.upf(model, prior, ys, key=keys[0], num_particles=8, covariance="transition", weight="likelihood")


def test_local_unscented_proposal_is_the_optimal_one_on_a_linear_model(linear):
    """From a point prior, covariance='transition' draws from p(x_1 | x_0, y_1) exactly: every
    particle gets the same weight p(y_1 | x_0), so ESS = N and the estimate is exact."""
    model, _, ys, _, _, _, _ = linear
    m0 = jnp.asarray(M0)
    point = jn.Gaussian(m0, 1e-14 * jnp.eye(2))
    S = H @ Q @ H.T + R
    r = np.asarray(ys[0]) - H @ A @ np.asarray(M0)
    exact = -0.5 * (r @ np.linalg.solve(S, r) + np.log(np.linalg.det(2 * np.pi * S)))
    res = jn.upf(model, point, ys[:1], key=jax.random.PRNGKey(3), num_particles=50, covariance="transition")
    assert abs(float(res.log_likelihood) - exact) < 1e-6 and abs(float(res.ess[0]) - 50) < 1e-6
    with pytest.raises(ValueError, match="covariance must be 'particle' or 'transition'"):
        jn.upf(model, point, ys[:1], key=jax.random.PRNGKey(3), num_particles=50, covariance="prior")


def test_upf_weights_collapse_where_the_local_proposal_keeps_them():
    """Process noise far below the state's uncertainty (what an INS's sensor errors have): the
    UPF's own-covariance proposal is far broader than p(x'|x) and its weights collapse; the
    local proposal's stay spread. Both remain unbiased (tests above)."""
    A_, H_ = jnp.eye(2), jnp.array([[1.0, 0.0]])
    model = jn.GaussianSSM(f=lambda x: A_ @ x + jnp.array([0.1, 0.0]) * x[1], h=lambda x: H_ @ x,
                           Q=1e-4 * jnp.eye(2), R=jnp.array([[0.1]]))
    prior = jn.Gaussian(jnp.zeros(2), jnp.eye(2))
    ys = 0.3 * jax.random.normal(jax.random.PRNGKey(0), (20, 1))
    ess = {c: float(jnp.mean(jn.upf(model, prior, ys, key=jax.random.PRNGKey(1), num_particles=200, covariance=c).ess)) / 200
           for c in ("particle", "transition")}
    assert ess["particle"] < 0.1 and ess["transition"] > 0.5, ess


class _Drift(jn.GaussianSSM):
    """x' = x + u: K steps combine exactly into one step of the summed controls."""

    def combine(self, us):
        return us.sum(0)


def test_block_proposal_equals_the_per_step_one_where_the_combined_step_is_exact():
    """upf(block=True) on an interval model pushes the sigma points through each block's
    combined step; on a model whose steps combine exactly it is the per-step UPF, particle for
    particle (same key). block=True needs an interval model and the particles' own
    covariance."""
    h = lambda x: jnp.stack([x[0] + 0.1 * x[1] ** 2, x[1]])  # noqa: E731  nonlinear, so the UKF update matters
    model = _Drift(f=lambda x, u: x + u, h=h, Q=0.01 * jnp.eye(2), R=0.2 * jnp.eye(2))
    K, J = 6, 10
    us = jnp.tile(jnp.array([[0.1, -0.05]]), (K * J, 1))
    ys = 0.5 * jax.random.normal(jax.random.PRNGKey(0), (K * J, 2))
    mask = jnp.zeros(K * J, bool).at[K - 1::K].set(True)
    yb, ub, mb = jn.interval_data(K, ys, us, mask)
    prior = jn.Gaussian(jnp.zeros(2), jnp.eye(2))
    refs = jnp.zeros((J, 2))
    inputs = jn.interval_noise(model, refs, ub)
    runs = {b: jn.upf(jn.interval(model), prior, yb, key=jax.random.PRNGKey(2), num_particles=64, us=inputs, mask=mb,
                      block=b) for b in (False, True, 2, 3)}
    for b in (True, 2, 3):  # the whole block, or combined steps of 2 and 3 steps in a row
        np.testing.assert_allclose(runs[b].mean, runs[False].mean, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(runs[b].log_likelihood, runs[False].log_likelihood, rtol=1e-10)
    for bad in (0, -1, 2.5, "yes"):
        with pytest.raises(ValueError, match="block must be False, True or a positive number of steps"):
            jn.upf(jn.interval(model), prior, yb, key=jax.random.PRNGKey(2), num_particles=8, us=inputs, mask=mb,
                   block=bad)
    # The adaptive UPF's block proposal adds the adapted Q (the layer wraps the interval model).
    cm = jn.CovarianceMatching(window=3, q_floor=jnp.full(2, 1e-4))
    steps, block = (jn.aupf(jn.interval(model), prior, yb, key=jax.random.PRNGKey(2), num_particles=64, us=inputs,
                            mask=mb, block=b, adaptive=cm) for b in (False, True))
    assert not np.allclose(steps.Q[-1], steps.Q[0])  # Q did adapt
    np.testing.assert_allclose(block.mean, steps.mean, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(block.Q, steps.Q, rtol=1e-10, atol=1e-14)
    with pytest.raises(ValueError, match="sub=4 steps must divide the block's 6 steps"):
        jn.upf(jn.interval(model), prior, yb, key=jax.random.PRNGKey(2), num_particles=8, us=inputs, mask=mb, block=4)
    with pytest.raises(ValueError, match="block=True needs a jaxnav.interval"):
        jn.upf(model, prior, ys, key=jax.random.PRNGKey(2), num_particles=8, us=us, mask=mask, block=True)
    with pytest.raises(ValueError, match="covariance='particle' only"):
        jn.upf(jn.interval(model), prior, yb, key=jax.random.PRNGKey(2), num_particles=8, us=inputs, mask=mb,
               block=True, covariance="transition")


def test_block_proposal_of_single_steps_is_the_per_step_one():
    """On a model whose steps do not combine exactly (f nonlinear in x), block=True differs from
    the per-step UPF, and block=1 (combined steps of one step each: the steps themselves, in a
    row) equals it: the sub-blocks really chain the block's steps."""
    model = _Drift(f=lambda x, u: x + u + 0.3 * jnp.sin(x), h=lambda x: x, Q=0.01 * jnp.eye(2), R=0.2 * jnp.eye(2))
    K, J = 4, 6
    us = jnp.tile(jnp.array([[0.1, -0.05]]), (K * J, 1))
    ys = 0.5 * jax.random.normal(jax.random.PRNGKey(0), (K * J, 2))
    yb, ub, mb = jn.interval_data(K, ys, us, jnp.zeros(K * J, bool).at[K - 1::K].set(True))
    prior = jn.Gaussian(jnp.zeros(2), jnp.eye(2))
    inputs = jn.interval_noise(model, jnp.zeros((J, 2)), ub)
    # block=1 and block=True are equal as dict keys (and were once as a compiled program's key)
    steps, whole, ones = (jn.upf(jn.interval(model), prior, yb, key=jax.random.PRNGKey(2), num_particles=32, us=inputs,
                                 mask=mb, block=b).mean for b in (False, True, 1))
    np.testing.assert_allclose(ones, steps, rtol=1e-10, atol=1e-12)
    assert np.max(np.abs(whole - steps)) > 1e-3


@pytest.mark.parametrize("noise_dtype", [None, jnp.float32])
def test_fast_draws_keep_the_filter_exact(linear, noise_dtype):
    """The cheap draws (the default float32 draws, from SplitMix64 streams whatever the key)
    change the random numbers, not the filter: the likelihood estimate stays unbiased and the
    means converge to Kalman's, as with float64 draws (None)."""
    model, prior, ys, mask, km, kP, ll = linear
    seeds = 400
    keys = jax.random.split(jn.splitmix_key(11), seeds)
    res = jax.vmap(lambda k: jn.bootstrap_pf(model, prior, ys, key=k, num_particles=100, mask=mask,
                                             noise_dtype=noise_dtype))(keys)
    assert res.mean.dtype == jnp.float64
    z = np.exp(np.asarray(res.log_likelihood) - ll)
    assert abs(z.mean() - 1) < 4 * z.std() / np.sqrt(seeds), (z.mean(), z.std())
    big = jax.vmap(lambda k: jn.bootstrap_pf(model, prior, ys, key=k, num_particles=10_000, mask=mask,
                                             noise_dtype=noise_dtype))(
        jax.random.split(jn.splitmix_key(12), 8))
    sd = np.sqrt(np.diagonal(kP, axis1=1, axis2=2))
    assert np.sqrt(np.mean(((np.asarray(big.mean) - km) / sd) ** 2)) < 0.05


def test_noise_dtype_must_be_floating(linear):
    model, prior, ys, mask, *_ = linear
    with pytest.raises(ValueError, match="noise_dtype"):
        jn.bootstrap_pf(model, prior, ys, key=jax.random.key(0), num_particles=10, noise_dtype=jnp.int32)


def test_weight_collapse_recovers_without_nan(linear):
    """A measurement no particle can explain (its log-likelihood is −inf for all) flags the
    step with ess 0 and ℓ = −inf, resets the weights and the filter carries on."""
    model, prior, ys, mask, _, _, _ = linear
    ys = ys.at[5].set(1e200)
    res = jn.bootstrap_pf(model, prior, ys, key=jax.random.PRNGKey(0), num_particles=500, mask=mask)
    assert np.all(np.isfinite(res.mean)) and np.all(np.isfinite(res.cov))
    assert res.ess[5] == 0 and res.log_likelihood_steps[5] == -np.inf
    assert np.all(np.isfinite(res.log_likelihood_steps[6:])) and np.all(res.ess[6:] > 0)


def test_save_every_and_resampling_threshold(linear):
    model, prior, ys, _, _, _, _ = linear
    key = jax.random.PRNGKey(3)
    full = jn.bootstrap_pf(model, prior, ys, key=key, num_particles=300)
    every3 = jn.bootstrap_pf(model, prior, ys, key=key, num_particles=300, save_every=3)
    assert np.allclose(every3.mean, full.mean[2::3]) and np.isclose(every3.log_likelihood, full.log_likelihood)
    never = jn.bootstrap_pf(model, prior, ys, key=key, num_particles=300, ess_threshold=0.0)
    always = jn.bootstrap_pf(model, prior, ys, key=key, num_particles=300, ess_threshold=1.0)
    assert not np.any(never.resampled) and np.all(always.resampled)


def test_particle_inputs_are_validated(linear):
    model, prior, ys, _, _, _, _ = linear
    key = jax.random.PRNGKey(0)
    with pytest.raises(ValueError, match="num_particles"):
        jn.bootstrap_pf(model, prior, ys, key=key, num_particles=0)
    with pytest.raises(ValueError, match="resampling_scheme"):
        jn.bootstrap_pf(model, prior, ys, key=key, num_particles=10, resampling_scheme="bogus")
    with pytest.raises(ValueError, match="key"):
        jn.bootstrap_pf(model, prior, ys, key=jax.random.split(key, 3), num_particles=10)
    with pytest.raises(ValueError, match="ys"):
        jn.upf(model, prior, ys[:, None], key=key, num_particles=10)


# Rao-Blackwellized PF ---------------------------------------------------------------------
FJ = np.array([[0.9, 0.1, 0.0], [0.0, 1.0, 0.1], [0.05, 0.0, 0.95]])  # x = [x_n, x_l (2)]
HJ = np.array([[1.0, 0.5, 0.0], [0.0, 0.0, 1.0]])
QJ, RJ = np.diag([0.05, 0.02, 0.03]), np.diag([0.2, 0.3])
MJ, PJ = np.array([0.3, -0.5, 1.0]), np.array([[1.0, 0.3, 0.0], [0.3, 0.8, 0.1], [0.0, 0.1, 0.5]])


def mixed_model():
    def dynamics(xn):
        return FJ[:1, :1] @ xn, jnp.asarray(FJ[:1, 1:]), FJ[1:, :1] @ xn, jnp.asarray(FJ[1:, 1:])

    def measurement(xn):
        return HJ[:, :1] @ xn, jnp.asarray(HJ[:, 1:])

    return jn.MixedLinearSSM(dynamics, measurement, QJ[:1, :1], QJ[1:, 1:], RJ, dn=1)


@pytest.fixture(scope="module")
def mixed():
    rng = np.random.default_rng(5)
    x, ys = MJ + np.linalg.cholesky(PJ) @ rng.normal(size=3), []
    for _ in range(T):
        x = FJ @ x + np.linalg.cholesky(QJ) @ rng.normal(size=3)
        ys.append(HJ @ x + np.linalg.cholesky(RJ) @ rng.normal(size=2))
    ys = np.array(ys)
    mask = np.ones(T, bool)
    mask[[2, 9]] = False
    km, kP, ll = kalman_filter(FJ, np.zeros((3, 1)), HJ, QJ, RJ, MJ, PJ, ys, np.zeros((T, 1)), mask)
    return mixed_model(), jn.Gaussian(jnp.asarray(MJ), jnp.asarray(PJ)), jnp.asarray(ys), jnp.asarray(mask), km, kP, ll


def test_rbpf_with_trivial_nonlinear_part_is_the_kalman_filter(linear):
    """x_n evolves on its own and nothing depends on it: every particle's Kalman filter is the
    same, so the RBPF's linear-part moments and likelihood are the Kalman filter's to 1e-10."""
    _, _, ys, mask, km, kP, ll = linear
    model = jn.MixedLinearSSM(lambda xn: (0.5 * xn, jnp.zeros((1, 2)), jnp.zeros(2), jnp.asarray(A)),
                              lambda xn: (jnp.zeros(1), jnp.asarray(H)), [[1.0]], Q, R, dn=1)
    prior = jn.Gaussian(jnp.concatenate([jnp.zeros(1), jnp.asarray(M0)]), jnp.asarray(np.diag([2.0, *np.diag(P0)])))
    res = jn.rbpf(model, prior, ys, key=jax.random.PRNGKey(0), num_particles=64, mask=mask)
    assert np.abs(np.asarray(res.mean)[:, 1:] - km).max() < 1e-10
    assert np.abs(np.asarray(res.cov)[:, 1:, 1:] - kP).max() < 1e-10
    assert abs(float(res.log_likelihood) - ll) < 1e-10


@pytest.mark.parametrize("filt", [jn.rbpf, jn.rbupf])
def test_rbpf_likelihood_unbiased_and_means_converge(mixed, filt):
    """Both proposals for the nonlinear part (its predictive; the RBUPF's UKF update)."""
    model, prior, ys, mask, km, kP, ll = mixed
    seeds = 300
    keys = jax.random.split(jax.random.PRNGKey(6), seeds)
    res = jax.vmap(lambda k: filt(model, prior, ys, key=k, num_particles=30, mask=mask))(keys)
    z = np.exp(np.asarray(res.log_likelihood) - ll)
    assert abs(z.mean() - 1) < 4 * z.std() / np.sqrt(seeds), (z.mean(), z.std())
    big = jax.vmap(lambda k: filt(model, prior, ys, key=k, num_particles=3000, mask=mask))(
        jax.random.split(jax.random.PRNGKey(7), 4))
    sd = np.sqrt(np.diagonal(kP, axis1=1, axis2=2))
    assert np.sqrt(np.mean(((np.asarray(big.mean) - km) / sd) ** 2)) < 0.05
    assert np.abs(np.asarray(big.cov).mean(axis=0) - kP).max() < 0.05 * kP.max()
    # The same model through the Gaussian filters (it is a StateSpaceModel too) is exact.
    assert np.abs(np.asarray(jn.ekf(model, prior, ys, mask=mask).mean) - km).max() < 1e-10


def test_rbupf_mean_error_shrinks_as_one_over_root_n(mixed):
    """On the linear mixed model the RBUPF's means miss the Kalman filter's by Monte Carlo error
    alone: the RMS error (in posterior σ, over seeds and steps) falls as 1/√N, ≈ 3.2× per decade,
    and the error averaged over the seeds, where a bias of the split would stay, is what that
    Monte Carlo error leaves of it (RMS / √seeds) at every N."""
    model, prior, ys, mask, km, kP, _ = mixed
    sd = np.sqrt(np.diagonal(kP, axis1=1, axis2=2))
    seeds = 16
    keys = jax.random.split(jax.random.PRNGKey(8), seeds)
    rms, mean = {}, {}
    for n in (30, 300, 3000):
        res = jax.vmap(lambda k: jn.rbupf(model, prior, ys, key=k, num_particles=n, mask=mask))(keys)
        e = (np.asarray(res.mean) - km) / sd  # (seeds, T, 3)
        rms[n], mean[n] = np.sqrt(np.mean(e**2)), np.sqrt(np.mean(e.mean(axis=0) ** 2))
        assert mean[n] < 2 * rms[n] / np.sqrt(seeds), (n, rms, mean)
    for lo, hi in ((30, 300), (300, 3000)):
        assert 2.0 < rms[lo] / rms[hi] < 5.0, rms
    assert mean[3000] < mean[30] / 4, mean
