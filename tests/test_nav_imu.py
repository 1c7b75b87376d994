"""IMU error models: grades, draws, noise laws (APD sampler) and eq 34, checked statistically."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import special, stats

from jaxnav.nav import imu as I

N_SAMPLES = 200_000


@pytest.mark.parametrize("alpha, lam", [(0.25, 2.0), (0.75, 2.0), (0.5, 2.0), (0.3, 1.0), (0.6, 3.0)])
def test_apd_sampler_matches_density(alpha, lam):
    apd = I.APD(alpha, lam)
    x = np.asarray(apd.sample(jax.random.PRNGKey(0), (N_SAMPLES,)))
    d = apd.delta

    def cdf(u):
        u = np.asarray(u)
        left = alpha * special.gammaincc(1 / lam, d * (np.abs(u) / alpha) ** lam)
        right = alpha + (1 - alpha) * special.gammainc(1 / lam, d * (np.abs(u) / (1 - alpha)) ** lam)
        return np.where(u <= 0, left, right)

    # the density of eq 36 integrates to one and has the tabulated moments
    grid = np.linspace(-60, 60, 1_200_001)
    f = d ** (1 / lam) / math.gamma(1 + 1 / lam) * np.exp(-d * np.abs(grid) ** lam / np.where(grid <= 0, alpha, 1 - alpha) ** lam)
    np.testing.assert_allclose(np.trapezoid(f, grid), 1.0, rtol=1e-6)
    mean, var, skew = apd.moments()
    np.testing.assert_allclose(np.trapezoid(grid * f, grid), mean, atol=1e-6)
    # samples: moments within sampling error, and Kolmogorov-Smirnov
    se_mean = math.sqrt(var / N_SAMPLES)
    assert abs(x.mean() - mean) < 4 * se_mean
    assert abs(x.var() - var) < 0.03 * var
    assert abs(stats.skew(x) - skew) < 0.05 + 0.05 * abs(skew)
    assert stats.kstest(x, cdf).pvalue > 1e-3
    assert (x <= 0).mean() == pytest.approx(alpha, abs=4 * math.sqrt(alpha * (1 - alpha) / N_SAMPLES))


def test_apd_asymmetry_and_standardization():
    _, _, skew_g = I.APD(0.25, 2.0).moments()
    _, _, skew_a = I.APD(0.75, 2.0).moments()
    assert skew_g > 0.1 and skew_a < -0.1 and abs(skew_g + skew_a) < 1e-12
    z = np.asarray(I.APD(0.25, 2.0).standardized(jax.random.PRNGKey(1), (N_SAMPLES,)))
    assert abs(z.mean()) < 4 / math.sqrt(N_SAMPLES) and abs(z.var() - 1) < 0.02
    # Un-centred (eq 36 as printed): unit variance, and the density's own mean over its σ, with
    # the mean from quadrature of eq 36, not from moments().
    grid = np.linspace(-40, 40, 800_001)
    d = I.APD(0.25, 2.0).delta
    f = d ** 0.5 / math.gamma(1.5) * np.exp(-d * grid ** 2 / np.where(grid <= 0, 0.25, 0.75) ** 2)
    m = np.trapezoid(grid * f, grid)
    sd = math.sqrt(np.trapezoid(grid ** 2 * f, grid) - m ** 2)
    r = np.asarray(I.APD(0.25, 2.0, centred=False).standardized(jax.random.PRNGKey(1), (N_SAMPLES,)))
    assert abs(r.mean() - m / sd) < 4 / math.sqrt(N_SAMPLES) and abs(r.var() - 1) < 0.02
    assert m / sd > 0.7  # a bias of three quarters of the noise σ
    u = np.asarray(I.uniform_noise(jax.random.PRNGKey(2), (N_SAMPLES,)))
    assert abs(u.var() - 1) < 0.02 and u.max() <= math.sqrt(3)


def test_grade_units():
    g = I.GRADES["HG1700"]
    np.testing.assert_allclose(g.gyro_bias, math.radians(1) / 3600, rtol=1e-15)
    np.testing.assert_allclose(g.arw, math.radians(0.125) / 60, rtol=1e-15)
    np.testing.assert_allclose(g.accel_bias, 1e-3 * 9.80665, rtol=1e-15)
    np.testing.assert_allclose(g.vrw, 0.25e-3 * 9.80665, rtol=1e-15)
    np.testing.assert_allclose(I.GRADES["HG1900"].vrw, 0.09 / 60, rtol=1e-15)
    assert "Table 1" in g.source


def zero_imu(T=2000, dt=0.01):
    return I.Increments(jnp.full((T,), dt), jnp.zeros((T, 3)), jnp.zeros((T, 3)))


def test_simulated_biases_and_noise_match_grade():
    """Over 400 runs: per-run bias spread matches σ_bias; within a run, the white noise of
    the increments matches RW·√Δt (chi-square bounds)."""
    grade = I.GRADES["HG1700"]
    imu = zero_imu()
    runs = 400
    meas, err = I.corrupt_batch(jax.random.split(jax.random.PRNGKey(3), runs), imu, grade)
    dt = 0.01
    rate = np.asarray(meas.dv) / dt  # (R, T, 3): bias + white noise
    bias_hat = rate.mean(axis=1)
    n = runs * 3
    lo, hi = stats.chi2.ppf([0.001, 0.999], n) / n
    ratio = (bias_hat**2).mean() / (grade.accel_bias**2 + grade.vrw**2 / dt / imu.dt.shape[0])
    assert lo < ratio < hi
    np.testing.assert_allclose(bias_hat, err.accel_bias, atol=6 * grade.vrw / math.sqrt(dt * imu.dt.shape[0]))
    resid = np.asarray(meas.dtheta) - np.asarray(err.gyro_bias)[:, None, :] * dt
    m = resid.size
    lo, hi = stats.chi2.ppf([0.001, 0.999], m) / m
    assert lo < resid.var() / (grade.arw**2 * dt) < hi
    lo, hi = stats.chi2.ppf([0.001, 0.999], n) / n
    assert lo < (np.asarray(err.gyro_sf) ** 2).mean() / grade.gyro_sf**2 < hi


def test_eq34_is_exact_with_given_errors_and_no_noise():
    quiet = I.Grade("quiet", 0, 0, 0, 0, 0, 0)
    rng = np.random.default_rng(0)
    imu = I.Increments(jnp.full((50,), 0.02), jnp.asarray(rng.normal(size=(50, 3))), jnp.asarray(rng.normal(size=(50, 3))))
    e = I.ImuErrors(*[jnp.asarray(rng.normal(size=3)) for _ in range(4)])
    out, _ = I.corrupt(jax.random.PRNGKey(0), imu, quiet, errors=e)
    np.testing.assert_allclose(out.dv, (1 + e.accel_sf) * imu.dv + e.accel_bias * 0.02, rtol=1e-15)
    np.testing.assert_allclose(out.dtheta, (1 + e.gyro_sf) * imu.dtheta + e.gyro_bias * 0.02, rtol=1e-15)


def test_batch_equals_single_runs_and_dual_imu():
    imu = zero_imu(100)
    keys = jax.random.split(jax.random.PRNGKey(4), 3)
    batch, _ = I.corrupt_batch(keys, imu, I.GRADES["LN-100"], gyro_law=I.APD(0.25).standardized)
    for i in range(3):
        one, _ = I.corrupt(keys[i], imu, I.GRADES["LN-100"], gyro_law=I.APD(0.25).standardized)
        np.testing.assert_array_equal(batch.dtheta[i], one.dtheta)
    a, b = I.dual_imu(jax.random.PRNGKey(5), imu, I.GRADES["HG1700"], I.GRADES["HG1900"])
    assert not np.allclose(a.dv, b.dv)
