"""Wave correlation filter and end-matching (jaxnav.post) against closed-form truths."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.post import correlation, end_match, wave_correlation, wave_correlation_segments


def track(n, seed=0):
    """A smooth 3-D track (n, 3) [m] at 10 Hz: a ramp, a slow weave and a bump."""
    t = np.arange(n) / 10.0
    return np.stack([1.85 * t, 0.3 * np.sin(0.4 * t) + 0.05 * t, 0.02 * np.cos(0.9 * t + seed)], axis=1)


@pytest.mark.parametrize("n", [100, 101])
@pytest.mark.parametrize("detrend", ["endpoints", "mean", "none"])
def test_identical_inputs_come_back(n, detrend):
    x = track(n)
    np.testing.assert_allclose(wave_correlation(x, x, 0.5, detrend=detrend), x, atol=1e-12)


@pytest.mark.parametrize("n", [100, 101])
@pytest.mark.parametrize("detrend", ["endpoints", "mean", "none"])
def test_threshold_minus_one_is_the_plain_average(n, detrend):
    rng = np.random.default_rng(1)
    a, b = track(n) + rng.normal(0, 0.01, (n, 3)), track(n) + rng.normal(0, 0.02, (n, 3))
    np.testing.assert_allclose(wave_correlation(a, b, -1.0, detrend=detrend), 0.5 * (a + b), atol=1e-12)


def test_threshold_above_one_keeps_only_what_detrending_set_aside():
    rng = np.random.default_rng(2)
    n = 64
    a, b = track(n) + rng.normal(0, 0.01, (n, 3)), track(n) + rng.normal(0, 0.01, (n, 3))
    s = np.linspace(0, 1, n)[:, None]
    chord = lambda x: x[:1] + s * (x[-1:] - x[:1])  # noqa: E731
    np.testing.assert_allclose(wave_correlation(a, b, 1.01), 0.5 * (chord(a) + chord(b)), atol=1e-12)
    np.testing.assert_allclose(wave_correlation(a, b, 1.01, detrend="mean"),
                               np.broadcast_to(0.5 * (a.mean(0) + b.mean(0)), a.shape), atol=1e-12)
    np.testing.assert_allclose(wave_correlation(a, b, 1.01, detrend="none"), 0.0, atol=1e-12)


def test_independent_noises_are_reduced_below_either_input():
    rng = np.random.default_rng(3)
    n = 4001
    x = track(n)
    a, b = x + rng.normal(0, 0.05, (n, 3)), x + rng.normal(0, 0.05, (n, 3))
    fused, kept = wave_correlation(a, b, 0.5, return_kept=True)
    rms = lambda e: np.sqrt(np.mean(e**2, axis=0))  # noqa: E731
    assert np.all(rms(fused - x) < rms(a - x)) and np.all(rms(fused - x) < rms(b - x))
    # where noise dominates, r is the cosine of a uniform phase gap: P(cos ≥ 0.5) = 1/3
    assert np.all((0.3 < kept) & (kept < 0.45)), kept


def test_correlation_per_wavenumber():
    g = jnp.array([1 + 2j, -3 + 0.5j, 0j])
    np.testing.assert_allclose(correlation(g, g), [1, 1, 0])
    np.testing.assert_allclose(correlation(g, -g), [-1, -1, 0])
    np.testing.assert_allclose(correlation(g, 1j * g), [0, 0, 0], atol=1e-15)


def test_batched_equals_one_by_one_and_scalar_series():
    rng = np.random.default_rng(4)
    a = track(50)[None] + rng.normal(0, 0.02, (5, 50, 3))
    b = track(50)[None] + rng.normal(0, 0.02, (5, 50, 3))
    batch = wave_correlation(a, b, 0.5)
    vm = jax.vmap(lambda p, q: wave_correlation(p, q, 0.5))(a, b)
    for i in range(5):
        np.testing.assert_allclose(batch[i], wave_correlation(a[i], b[i], 0.5), atol=1e-12)
        np.testing.assert_allclose(wave_correlation(a[i, :, 1], b[i, :, 1], 0.5), batch[i, :, 1], atol=1e-12)
    np.testing.assert_allclose(vm, batch, atol=1e-12)
    segs = wave_correlation_segments([a[0], a[1, :31], a[2]], [b[0], b[1, :31], b[2]])
    np.testing.assert_allclose(segs[1], wave_correlation(a[1, :31], b[1, :31]), atol=1e-12)
    np.testing.assert_allclose(segs[2], batch[2], atol=1e-12)


def test_gradient_matches_finite_differences():
    rng = np.random.default_rng(5)
    a, b = track(40) + rng.normal(0, 0.02, (40, 3)), track(40) + rng.normal(0, 0.02, (40, 3))
    w = jnp.asarray(rng.normal(size=(40, 3)))
    f = lambda p: jnp.sum(w * wave_correlation(p, b, 0.5))  # noqa: E731
    g = jax.grad(f)(jnp.asarray(a))
    d = jnp.asarray(rng.normal(size=(40, 3)))
    eps = 1e-7  # small enough that no component crosses the threshold
    fd = (f(a + eps * d) - f(a - eps * d)) / (2 * eps)
    np.testing.assert_allclose(jnp.sum(g * d), fd, rtol=1e-6)


def test_wcf_bad_input():
    x = track(20)
    with pytest.raises(ValueError, match="same shape"):
        wave_correlation(x, x[:-1])
    with pytest.raises(ValueError, match="x2 contains non-finite"):
        wave_correlation(x, np.where(np.arange(20)[:, None] == 7, np.nan, x))
    with pytest.raises(ValueError, match="threshold must be finite"):
        wave_correlation(x, x, np.inf)
    with pytest.raises(ValueError, match="at least 2 samples"):
        wave_correlation(x[:1], x[:1])
    with pytest.raises(ValueError, match="detrend"):
        wave_correlation(x, x, detrend="hann")
    with pytest.raises(TypeError, match="real"):
        wave_correlation(x + 0j, x)
    t = np.arange(20) / 10.0
    with pytest.raises(ValueError, match="t1 and t2 differ"):
        wave_correlation(x, x, t1=t, t2=t + 0.05)
    with pytest.raises(ValueError, match="uniformly spaced"):
        wave_correlation(x, x, t1=t ** 2, t2=t ** 2)
    with pytest.raises(ValueError, match="both t1 and t2"):
        wave_correlation(x, x, t1=t)
    np.testing.assert_allclose(wave_correlation(x, x, t1=t, t2=t), x, atol=1e-12)


def drift_case():
    t = np.arange(0, 30.0, 0.1)
    truth = track(t.size)
    spans = np.array([[3.0, 7.0], [12.0, 18.0], [21.0, 25.0]])
    drift = np.zeros_like(truth)
    for k, (a, b) in enumerate(spans):
        inside = (t >= a - 1e-9) & (t <= b + 1e-9)
        drift[inside] = np.array([0.1, -0.2, 0.05])[None] * (k + 1) + np.array([0.03, 0.01, -0.02])[None] * (t[inside, None] - a)
    return t, truth, truth + drift, spans


def test_end_match_removes_a_linear_drift_and_lands_on_the_fixes():
    t, truth, x, spans = drift_case()
    fix = lambda tt: np.stack([np.interp(tt, t, truth[:, k]) for k in range(3)], axis=-1)  # noqa: E731
    out, (b, m) = end_match(t, x, spans, fix(spans), return_fit=True)
    np.testing.assert_allclose(out, truth, atol=1e-9)  # inside the spans exact, outside untouched
    np.testing.assert_allclose(b[1], [-0.2, 0.4, -0.1], atol=1e-12)
    np.testing.assert_allclose(m[2], [-0.03, -0.01, 0.02], atol=1e-12)
    # more fit points just outside each outage (weighted rows of unequal counts), where the
    # solution drifts by the same line: the least-squares line is still exact
    t4 = np.stack([spans[:, 0] - 0.2, spans[:, 0], spans[:, 1], spans[:, 1] + 0.3], axis=1)
    x4 = fix(t4)
    ins4 = x4 - (b[:, None] + m[:, None] * (t4 - spans[:, :1])[..., None])
    w = np.ones(t4.shape)
    w[0, 3] = 0.0
    out4 = end_match(t, x, t4, x4, x_at_ends=ins4, spans=spans, weights=w)
    np.testing.assert_allclose(out4, truth, atol=1e-9)


def test_end_match_batched_and_one_by_one_and_under_vmap():
    t, truth, x, spans = drift_case()
    fixes = np.stack([np.stack([np.interp(s, t, truth[:, k]) for k in range(3)], -1) for s in spans])
    all_at_once = end_match(t, x, spans, fixes)
    one = x.copy()
    for k in range(3):
        one = np.asarray(end_match(t, one, spans[k:k + 1], fixes[k:k + 1]))
    np.testing.assert_allclose(all_at_once, one, atol=1e-12)
    # order of the outages does not matter, nor does a scalar series
    np.testing.assert_allclose(end_match(t, x, spans[::-1], fixes[::-1]), all_at_once, atol=1e-12)
    np.testing.assert_allclose(end_match(t, x[:, 0], spans, fixes[..., 0]), all_at_once[:, 0], atol=1e-12)
    runs = jnp.stack([x, x + 0.01, x - 0.02])
    vm = jax.jit(jax.vmap(lambda xx: end_match(t, xx, spans, fixes)))(runs)
    for r in range(3):
        np.testing.assert_allclose(vm[r], end_match(t, runs[r], spans, fixes), atol=1e-12)


def test_end_match_shared_end_epoch_takes_the_later_outage():
    t = np.arange(0, 4.01, 0.5)
    x = np.zeros((t.size, 1))
    out = end_match(t, x, np.array([[0.0, 2.0], [2.0, 4.0]]), np.array([[[1.0], [1.0]], [[5.0], [5.0]]]))
    np.testing.assert_allclose(out[:, 0], [1, 1, 1, 1, 5, 5, 5, 5, 5])


def test_end_match_bad_input():
    t, _, x, spans = drift_case()
    fixes = np.zeros((3, 2, 3))
    with pytest.raises(ValueError, match="x_ends is non-finite at a fit point of outage 1"):
        end_match(t, x, spans, np.where(np.arange(3)[:, None, None] == 1, np.nan, fixes))
    with pytest.raises(ValueError, match="outage 0 .* no fit point at its end"):
        end_match(t, x, spans, fixes, spans=spans + [[0.0, 1.0], [0, 0], [0, 0]])
    with pytest.raises(ValueError, match="spans overlap"):
        end_match(t, x, np.array([[1.0, 5.0], [4.0, 8.0]]), np.zeros((2, 2, 3)))
    with pytest.raises(ValueError, match="strictly increasing"):
        end_match(t[::-1], x, spans, fixes)
    with pytest.raises(ValueError, match="x contains non-finite values at epochs \\[4\\]"):
        end_match(t, np.where(np.arange(t.size)[:, None] == 4, np.inf, x), spans, fixes)
    with pytest.raises(ValueError, match="x_ends must have shape"):
        end_match(t, x, spans, fixes[..., :2])
    with pytest.raises(ValueError, match="P >= 2"):
        end_match(t, x, spans[:, :1], fixes[:, :1])
    with pytest.raises(ValueError, match="must lie within t"):
        end_match(t, x, spans + 20.0, fixes)


def test_end_match_weights_against_an_independent_weighted_least_squares():
    """Fit points that do not lie on one line, with unequal weights (and a 0 for a missing
    point): the fitted bias and trend are numpy's weighted least squares (lstsq on √w-scaled
    rows), and the weights matter (the unweighted fit differs)."""
    rng = np.random.default_rng(11)
    t = np.linspace(0.0, 60.0, 601)
    x = rng.normal(size=(601, 2)).cumsum(0) * 0.01
    t_ends = np.array([[8.0, 9.0, 10.0, 30.0, 31.0, 32.0], [40.0, 41.0, 50.0, 51.0, 52.0, 53.0]])
    x_ends = rng.normal(size=(2, 6, 2))  # differences far from any line
    w = np.array([[1.0, 4.0, 0.5, 2.0, 0.0, 3.0], [2.0, 1.0, 1.0, 5.0, 0.25, 1.0]])
    spans = np.array([[10.0, 30.0], [41.0, 51.0]])
    _, (b, m) = end_match(t, x, t_ends, x_ends, spans=spans, weights=w, return_fit=True)
    at = np.stack([np.interp(t_ends, t, x[:, c]) for c in range(2)], -1)
    for j in range(2):
        A = np.stack([np.ones(6), t_ends[j] - spans[j, 0]], 1) * np.sqrt(w[j])[:, None]
        Y = (x_ends[j] - at[j]) * np.sqrt(w[j])[:, None]
        ref = np.linalg.lstsq(A, Y, rcond=None)[0]
        np.testing.assert_allclose(b[j], ref[0], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(m[j], ref[1], rtol=1e-9, atol=1e-12)
    _, (b1, _) = end_match(t, x, t_ends, x_ends, spans=spans, weights=np.ones_like(w), return_fit=True)
    assert np.abs(np.asarray(b1) - np.asarray(b)).max() > 1e-2
