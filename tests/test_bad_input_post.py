"""Bad input to the post-processors: degenerate end-matching fits, contradictory Allan
arguments, non-finite WCF thresholds (concrete: refused; traced: NaN, never the chords-only
answer); and end-matching's weights against an independent weighted least squares."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.post import allan_deviation, end_match, wave_correlation

T = np.linspace(0.0, 20.0, 201)
X = np.column_stack([0.01 * T**2, -0.02 * T])


@pytest.mark.parametrize("spans", [None, np.array([[5.0, 5.0], [10.0, 14.0]])])
def test_end_match_with_both_fit_points_at_one_time_is_refused(spans):
    """A zero-length outage (both fit points at one epoch) makes the line undetermined: refused by
    name, in the default span and as one outage of several, instead of a NaN inside the span."""
    t_ends = np.array([[5.0, 5.0], [10.0, 14.0]])
    x_ends = np.zeros((2, 2, 2))
    with pytest.raises(ValueError, match=r"outage 0's fit points all lie at t = 5.0"):
        end_match(T, X, t_ends, x_ends, spans=spans)
    weights = np.array([[1.0, 0.0, 1.0], [1.0, 1.0, 0.0]])  # the weighted points of outage 1 coincide
    with pytest.raises(ValueError, match="outage 1's fit points all lie at t = 8.0"):
        end_match(T, X, np.array([[2.0, 3.0, 4.0], [8.0, 8.0, 9.0]]), np.zeros((2, 3, 2)), weights=weights,
                  spans=np.array([[2.0, 4.0], [8.0, 8.0]]))


def test_end_match_weights_are_a_weighted_least_squares_line():
    """Fit points off one line, unequal weights: the correction inside the span equals the
    weighted least-squares line solved independently (numpy.linalg.lstsq on √w-scaled rows)."""
    rng = np.random.default_rng(4)
    t_ends = np.array([[2.0, 3.0, 9.0, 10.5]])
    w = np.array([[0.5, 2.0, 1.0, 3.0]])
    d = rng.normal(size=(1, 4, 2))  # fix minus solution at the fit points: not on a line
    x_at = np.stack([np.interp(t_ends[0], T, X[:, k]) for k in range(2)], axis=-1)[None]
    out, (b, m) = end_match(T, X, t_ends, x_at + d, weights=w, spans=np.array([[3.0, 9.0]]), return_fit=True)
    A = np.column_stack([np.ones(4), t_ends[0] - 3.0]) * np.sqrt(w[0])[:, None]
    coef = np.linalg.lstsq(A, d[0] * np.sqrt(w[0])[:, None], rcond=None)[0]
    np.testing.assert_allclose(np.asarray(b)[0], coef[0], rtol=1e-10)
    np.testing.assert_allclose(np.asarray(m)[0], coef[1], rtol=1e-10)
    inside = (T >= 3.0) & (T <= 9.0)
    np.testing.assert_allclose(np.asarray(out)[inside] - X[inside], coef[0] + np.outer(T[inside] - 3.0, coef[1]),
                               atol=1e-12)
    np.testing.assert_array_equal(np.asarray(out)[~inside], X[~inside])


def test_allan_rate_and_epochs_must_agree():
    y = np.random.default_rng(0).normal(size=400)
    t = np.arange(400) / 50.0
    with pytest.raises(ValueError, match=r"rate = 100 Hz contradicts the epochs t, sampled at 50 Hz"):
        allan_deviation(y, rate=100, t=t)
    a, b = allan_deviation(y, rate=50, t=t), allan_deviation(y, t=t)
    np.testing.assert_array_equal(a.adev, b.adev)


def test_wave_correlation_threshold_must_be_finite_even_traced():
    x1 = np.cumsum(np.random.default_rng(1).normal(size=(64, 2)), axis=0)
    x2 = x1 + 0.1 * np.random.default_rng(2).normal(size=(64, 2))
    with pytest.raises(ValueError, match="threshold"):
        wave_correlation(x1, x2, threshold=np.nan)
    traced = jax.jit(lambda th: wave_correlation(x1, x2, threshold=th))
    assert np.all(np.isnan(traced(jnp.nan))) and np.all(np.isnan(traced(jnp.inf)))
    np.testing.assert_allclose(traced(0.5), wave_correlation(x1, x2, threshold=0.5), rtol=1e-12)
