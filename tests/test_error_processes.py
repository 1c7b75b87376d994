"""Time-correlated IMU errors (jaxnav.nav.error_processes) against their closed forms, and the
Allan fit recovering each simulated term (not only the white one)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.nav import error_processes as E
from jaxnav.nav import imu as I
from jaxnav.post.allan import allan_deviation, fit_noise
from jaxnav.post.spectrum import psd

DT, T = 0.1, 200_000  # 10 Hz for 20000 s: every term dominates over more than a decade of τ
WHITE = 1e-3  # [unit/√Hz]


def record(p, seed):
    """Three axes of ``p`` plus white noise of density WHITE."""
    k1, k2 = jax.random.split(jax.random.PRNGKey(seed))
    w = WHITE / math.sqrt(DT) * jax.random.normal(k2, (T, 3))
    return np.asarray(E.sample_triad(k1, T, DT, p) + w)


def fits(p, seed=0):
    ad = allan_deviation(record(p, seed), 1 / DT)
    return [fit_noise(ad, "accel", channel=k) for k in range(3)]


def test_flicker_floor_is_recovered_by_the_allan_fit():
    f = fits(E.TriadProcess(bias_instability=1e-3))
    assert np.mean([x.white for x in f]) == pytest.approx(WHITE, rel=0.02)
    assert np.mean([x.bias_instability for x in f]) == pytest.approx(1e-3, rel=0.1)
    # (a flicker is a sum of Gauss-Markov processes, so the fit may give one of them its own
    # term on some axis; the floor still comes back as B)


def test_gauss_markov_term_and_its_time_are_recovered():
    f = fits(E.TriadProcess(gm_sigma=1e-3, gm_time=20.0))
    assert np.mean([x.gm_sigma for x in f]) == pytest.approx(1e-3, rel=0.15)
    assert np.mean([x.gm_time for x in f]) == pytest.approx(20.0, rel=0.3)
    assert np.mean([x.white for x in f]) == pytest.approx(WHITE, rel=0.02)


def test_rate_random_walk_is_recovered():
    f = fits(E.TriadProcess(rrw=1e-5))
    assert np.mean([x.rate_random_walk for x in f]) == pytest.approx(1e-5, rel=0.25)
    assert np.mean([x.white for x in f]) == pytest.approx(WHITE, rel=0.02)


def test_lines_show_in_the_periodogram_at_their_frequency_and_amplitude():
    p = E.TriadProcess(lines=((0.02, 3e-4), (0.04, 1.5e-4)))
    x = np.asarray(E.sample_triad(jax.random.PRNGKey(1), 100_000, 0.01, p))  # 1000 s at 100 Hz
    f, P = psd(x, 100.0, "periodogram")
    for fl, amp in p.lines:
        k = np.argmin(np.abs(f - fl))
        np.testing.assert_allclose(P[k] * (f[1] - f[0]), amp**2 / 2, rtol=1e-3)  # a whole number of periods
    assert np.all(P[np.abs(f - 0.03) < 0.004] < 1e-9)  # nothing between them


def test_gauss_markov_starts_stationary_and_random_walk_grows_as_its_density():
    p = E.TriadProcess(gm_sigma=2.0, gm_time=5.0)
    draws = np.asarray(jax.vmap(lambda k: E.sample_triad(k, 200, 0.1, p))(jax.random.split(jax.random.PRNGKey(2), 4000)))
    for k in (0, -1):  # the same variance at the start and the end: stationary
        assert draws[:, k].var() == pytest.approx(4.0, rel=0.06)
    lag = 10  # 1 s: correlation exp(-1/5)
    c = (draws[:, 50] * draws[:, 50 + lag]).mean() / 4.0
    assert c == pytest.approx(math.exp(-lag * 0.1 / 5.0), abs=0.04)
    rw = E.TriadProcess(rrw=0.3)
    walks = np.asarray(jax.vmap(lambda k: E.sample_triad(k, 101, 0.1, rw))(jax.random.split(jax.random.PRNGKey(3), 4000)))
    assert np.all(walks[:, 0] == 0)
    assert walks[:, -1].var() == pytest.approx(0.09 * 100 * 0.1, rel=0.06)


def test_bias_rw_matches_the_drawn_bias_changes():
    p = E.TriadProcess(bias_instability=1e-3, gm_sigma=2e-3, gm_time=30.0, rrw=1e-4)
    h, steps = 20.0, 200
    x = np.asarray(jax.vmap(lambda k: E.sample_triad(k, steps + 1, h / steps, p))(
        jax.random.split(jax.random.PRNGKey(4), 3000)))
    empirical = math.sqrt(((x[:, -1] - x[:, 0]) ** 2).mean() / h)
    assert p.bias_rw(h, h / steps) == pytest.approx(empirical, rel=0.05)


def test_corrupt_adds_the_drift_as_a_time_varying_bias():
    inc = I.Increments(jnp.full(50, 0.01), jnp.ones((50, 3)), jnp.full((50, 3), 1e-4))
    grade = I.GRADES["HG1900"]
    drift = tuple(jnp.asarray(np.random.default_rng(0).standard_normal((50, 3))) * s for s in (1e-3, 1e-5))
    plain, err = I.corrupt(jax.random.PRNGKey(5), inc, grade)
    drifted, err2 = I.corrupt(jax.random.PRNGKey(5), inc, grade, drift=drift)
    np.testing.assert_allclose(drifted.dv - plain.dv, drift[0] * 0.01, atol=1e-15)
    np.testing.assert_allclose(drifted.dtheta - plain.dtheta, drift[1] * 0.01, atol=1e-15)


def test_grades_processes_are_documented_and_the_hg1700_is_the_noisier_below_a_tenth_of_a_hertz():
    for name in ("HG1700-lab", "HG1900"):
        assert E.PROCESSES[name].source
    a, b = E.PROCESSES["HG1700-lab"], E.PROCESSES["HG1900"]
    assert a.accel.lines and not b.accel.lines
    assert a.accel.bias_instability > 5 * b.accel.bias_instability
    assert b.gyro.gm_sigma > 0 and b.gyro.rrw > 0 and a.gyro.gm_sigma == 0  # the HG1900's unstable gyros


@pytest.mark.parametrize("kwargs, match", [
    ({"bias_instability": -1.0}, "bias_instability must be finite and non-negative"),
    ({"rrw": float("nan")}, "rrw must be finite"),
    ({"gm_time": 0.0}, "gm_time must be a positive"),
    ({"flicker_band": (10.0, 1.0)}, "flicker_band must be"),
    ({"lines": ((0.0, 1.0),)}, "lines must be"),
])
def test_bad_process_parameters_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        E.TriadProcess(**kwargs)


def test_bad_sampling_is_refused():
    with pytest.raises(ValueError, match="T must be a positive number"):
        E.sample_triad(jax.random.PRNGKey(0), 0, 0.01, E.TriadProcess(rrw=1.0))
    with pytest.raises(ValueError, match="dt must be a positive"):
        E.sample_triad(jax.random.PRNGKey(0), 10, float("nan"), E.TriadProcess(rrw=1.0))


def test_a_second_draw_does_not_compile(compiles):
    """Draws of one law at one length and interval share one compiled program (eagerly, each
    call's scans would trace and compile again), and a new key gives a new draw."""
    p = E.PROCESSES["HG1900"].gyro
    first = E.sample_triad(jax.random.PRNGKey(0), 500, 0.01, p, t0=2.0)
    key = jax.random.PRNGKey(1)
    with compiles() as names:
        again = E.sample_triad(key, 500, 0.01, p, t0=3.0)
    assert not names
    assert again.shape == (500, 3) and not np.allclose(first, again)
