"""jaxnav.learn.minimize (L-BFGS-B on the host over one compiled value-and-gradient) against
closed-form optima and a derivative-free search on an independent NumPy Kalman filter."""

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

import jaxnav as jn
from jaxnav.learn.minimize import curvature_errors, escape_plateaus, minimize


def test_gaussian_maximum_likelihood_is_the_sample_moments():
    """A pytree of parameters, the negative log-likelihood of iid normal draws: the minimum is
    the sample mean and the log of the (1/n) sample variance, in closed form."""
    y = jnp.asarray(np.random.default_rng(0).normal(3.0, 0.5, size=400))

    def nll(p):
        return jnp.mean(0.5 * p["log_var"] + 0.5 * (y - p["mean"]) ** 2 / jnp.exp(p["log_var"]))

    m = minimize(nll, {"mean": 0.0, "log_var": 2.0}, gtol=1e-9)
    assert m.converged and m.gradient < 1e-6, m.message
    assert abs(float(m.params["mean"]) - float(jnp.mean(y))) < 1e-6
    assert abs(float(m.params["log_var"]) - float(jnp.log(jnp.var(y)))) < 1e-6
    assert m.loss[0] == pytest.approx(float(nll({"mean": 0.0, "log_var": 2.0}))) and m.best_loss == m.loss.min()


def numpy_local_level_nll(theta, y):
    """−log p(y) of the random walk x_k = x_{k-1} + w (var e^θ0) seen as y_k = x_k + v (var
    e^θ1), x_0 ~ N(0, 10): a scalar Kalman filter in NumPy, per step."""
    q, r = np.exp(theta)
    m, P, total = 0.0, 10.0, 0.0
    for yk in y:
        P = P + q
        S = P + r
        total += 0.5 * (np.log(2 * np.pi * S) + (yk - m) ** 2 / S)
        K = P / S
        m, P = m + K * (yk - m), (1 - K) * P
    return total / len(y)


Y = np.cumsum(np.random.default_rng(1).normal(0, 0.3, size=300)) + np.random.default_rng(2).normal(0, 0.8, size=300)
REF = scipy.optimize.minimize(numpy_local_level_nll, np.zeros(2), args=(Y,), method="Nelder-Mead",
                              options={"xatol": 1e-7, "fatol": 1e-12, "maxiter": 2000})


def local_level_nll(theta, traces=None):
    """The same model through jaxnav's EKF, −log p per step."""
    if traces is not None:
        traces.append(1)
    q, r = jnp.exp(theta)
    model = jn.GaussianSSM(f=lambda x: x, h=lambda x: x, Q=q * jnp.eye(1), R=r * jnp.eye(1))
    res = jn.ekf(model, jn.Gaussian(jnp.zeros(1), 10.0 * jnp.eye(1)), jnp.asarray(Y)[:, None])
    return -res.log_likelihood / len(Y)


def test_filter_likelihood_optimum_matches_a_derivative_free_search():
    """A filter's likelihood in (log q, log r), through jaxnav's EKF and reverse mode: the optimum
    is Nelder-Mead's on the NumPy filter, and the loss is traced once for every evaluation."""
    traces = []
    nll = lambda theta: local_level_nll(theta, traces)  # noqa: E731
    m = minimize(nll, jnp.log(jnp.array([1.0, 1.0])), gtol=1e-8)
    assert m.converged and REF.success
    assert np.allclose(np.asarray(m.params), REF.x, atol=1e-4), (m.params, REF.x)
    assert m.best_loss == pytest.approx(REF.fun, abs=1e-9)
    assert len(traces) == 1 and len(m.loss) > m.steps >= 3
    value, grad = m.value_and_grad(jnp.asarray(m.params))  # the same compiled program, for the caller
    assert float(value) == m.best_loss and float(jnp.max(jnp.abs(grad))) == m.gradient < 1e-6


def test_a_plateau_in_a_tiny_variance_is_left_for_the_maximum():
    """A variance e^θ hidden under a known one (as a bias walk under the white noise): draws
    y ~ N(μ, 1 + e^θ), started at e^θ = 1e-5 where the gradient in θ is ~1e-6. L-BFGS-B stops
    there, "converged", with θ undetermined; escape_plateaus probes θ, restarts, and lands on
    the closed-form maximum (μ = ȳ, 1 + e^θ = the 1/n variance), with the closed-form
    standard errors (observed = expected information there: n / v and n e^{2θ} / 2v²)."""
    y = jnp.asarray(np.random.default_rng(3).normal(2.0, np.sqrt(1.5), size=400))

    def nll(p):
        v = 1.0 + jnp.exp(p[1])
        return jnp.mean(0.5 * jnp.log(v) + 0.5 * (y - p[0]) ** 2 / v)

    stuck = minimize(nll, jnp.array([float(jnp.mean(y)), np.log(1e-5)]), gtol=1e-4)
    v = float(jnp.var(y))
    best = np.array([float(jnp.mean(y)), np.log(v - 1.0)])
    assert stuck.converged and abs(float(stuck.params[1]) - best[1]) > 5, stuck.params
    out = escape_plateaus(nll, stuck, scale=len(y), gtol=1e-10)
    assert len(out.escapes) >= 1 and out.escapes[0][0] == 1 and out.escapes[0][2] > 0.5, out.escapes
    assert out.fit.converged and np.allclose(np.asarray(out.fit.params), best, atol=1e-5), (out.fit.params, best)
    assert out.steps > stuck.steps and len(out.loss) > len(stuck.loss)
    n = len(y)
    np.testing.assert_allclose(out.se, [np.sqrt(v / n), np.sqrt(2 / n) * v / (v - 1.0)], rtol=1e-4)
    np.testing.assert_allclose(curvature_errors(out.fit, n), out.se)


def test_steps_cap_and_bad_input():
    rosen = lambda p: jnp.sum(100.0 * (p[1:] - p[:-1] ** 2) ** 2 + (1 - p[:-1]) ** 2)  # noqa: E731
    capped = minimize(rosen, jnp.full(4, -1.0), steps=3)
    assert not capped.converged and capped.steps == 3 and capped.best_loss < float(rosen(jnp.full(4, -1.0)))
    assert np.allclose(minimize(rosen, jnp.full(4, -1.0), gtol=1e-10).params, 1.0, atol=1e-5)
    boxed = minimize(rosen, jnp.full(4, -1.0), bounds=(jnp.full(4, -2.0), jnp.array([2.0, 2.0, 0.5, 2.0])))
    x = np.asarray(boxed.params)  # the box's own optimum: x2 on its bound, the others where ∂/∂x = 0 there
    assert boxed.converged and boxed.at_bound.tolist() == [False, False, True, False] and x[2] == 0.5, x
    assert boxed.gradient < 1e-4 and abs(float(boxed.value_and_grad(jnp.asarray(x))[1][2])) > 1.0
    assert np.allclose(x[3], 0.25, atol=1e-4)  # ∂/∂x3 = 200 (x3 − x2²) = 0
    with pytest.raises(ValueError, match="within bounds"):
        minimize(rosen, jnp.ones(2), bounds=(jnp.zeros(2), jnp.full(2, 0.5)))
    with pytest.raises(FloatingPointError, match="not finite at evaluation 0"):
        minimize(lambda p: jnp.log(p - 10.0), jnp.asarray(1.0))
    with pytest.raises(ValueError, match="steps must be a positive integer"):
        minimize(rosen, jnp.ones(2), steps=0)
    with pytest.raises(ValueError, match="rounds must be a non-negative integer"):
        escape_plateaus(rosen, capped, rounds=-1)
    with pytest.raises(ValueError, match="factors must be finite and positive"):
        escape_plateaus(rosen, capped, factors=(0.0, 10.0))
    with pytest.raises(ValueError, match="gtol must be finite"):
        minimize(rosen, jnp.ones(2), gtol=float("nan"))
