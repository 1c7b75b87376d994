"""The unscented transform is exact for polynomials of low degree."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav as jn


class Quadratic(jn.StateSpaceModel):
    """x -> (xᵀ A_j x + b_jᵀ x)_j, used as a transition to read off the UT moments."""

    A: jax.Array
    b: jax.Array

    def transition(self, x, u):
        return jnp.einsum("i,jik,k->j", x, self.A, x) + self.b @ x

    def transition_cov(self, x, u):
        return jnp.zeros((self.b.shape[0],) * 2)

    def observation(self, x, u):
        return x

    def observation_cov(self, x, u):
        return jnp.eye(x.shape[0])

    def tangent_dim(self, x):  # the output dimension equals the input dimension here
        return x.shape[0]


@pytest.mark.parametrize(
    "rule",
    [jn.ScaledSigmaPoints(), jn.ScaledSigmaPoints(alpha=0.15), jn.ScaledSigmaPoints(alpha=0.01, kappa=2.0),
     jn.CubatureSigmaPoints()],
)
def test_mean_exact_for_quadratics(rule):
    rng = np.random.default_rng(0)
    n = 5
    A = rng.normal(size=(n, n, n))
    A = A + np.swapaxes(A, 1, 2)
    b = rng.normal(size=(n, n))
    m = rng.normal(size=n)
    L = rng.normal(size=(n, n))
    P = L @ L.T + np.eye(n)
    model = Quadratic(jnp.asarray(A), jnp.asarray(b))
    mean, _, C = jn.Unscented(rule).predict(model, jnp.asarray(m), jnp.asarray(P), None)
    # E[xᵀAx] = mᵀAm + tr(AP)
    exact = np.einsum("i,jik,k->j", m, A, m) + np.einsum("jik,ki->j", A, P) + b @ m
    np.testing.assert_allclose(mean, exact, rtol=1e-9)
    # Cov(x, f(x)) = P (2 A_j m + b_j)ᵀ: third central moments vanish, so this is exact too.
    exact_C = P @ (2 * np.einsum("jik,k->ji", A, m) + b).T
    np.testing.assert_allclose(C, exact_C, rtol=1e-9)


def test_covariance_of_square_exact_with_fourth_moment_rule():
    """In 1-D, κ = 3 − n, α = 1, β = 0 matches the Gaussian fourth moment: Var(x²) exact."""
    mu, s2 = 0.7, 2.3
    model = Quadratic(jnp.ones((1, 1, 1)), jnp.zeros((1, 1)))
    rule = jn.ScaledSigmaPoints(alpha=1.0, beta=0.0, kappa=2.0)
    mean, var, _ = jn.Unscented(rule).predict(model, jnp.array([mu]), jnp.array([[s2]]), None)
    np.testing.assert_allclose(mean[0], mu**2 + s2, rtol=1e-12)
    np.testing.assert_allclose(var[0, 0], 2 * s2**2 + 4 * mu**2 * s2, rtol=1e-12)
    # and β = 2 (the Gaussian default) adds exactly β·(Wc₀ term): not exact, as theory says
    _, var2, _ = jn.Unscented(jn.ScaledSigmaPoints(1.0, 2.0, 2.0)).predict(
        model, jnp.array([mu]), jnp.array([[s2]]), None)
    assert abs(var2[0, 0] - var[0, 0] - 2.0 * s2**2) < 1e-10


def test_weights_sum_to_one():
    for rule in (jn.ScaledSigmaPoints(alpha=0.001, kappa=1.0), jn.CubatureSigmaPoints()):
        wm, wc = rule.weights(7)
        np.testing.assert_allclose(wm.sum(), 1.0, rtol=1e-9)
        pts = rule.unit_points(7)
        np.testing.assert_allclose(wm @ pts, 0.0, atol=1e-9)
        np.testing.assert_allclose((pts * wm[:, None]).T @ pts, np.eye(7), atol=1e-8)


@pytest.mark.parametrize(
    "rule, rtol",
    [(jn.ScaledSigmaPoints(), 1e-14), (jn.ScaledSigmaPoints(alpha=0.15), 1e-14),
     # weights ~1/α² = 1e6: either form keeps about eps/α² of relative accuracy
     (jn.ScaledSigmaPoints(alpha=1e-3, beta=0.0, kappa=1.0), 1e-9), (jn.CubatureSigmaPoints(), 1e-14)],
)
def test_rule_spread_equals_the_general_weighted_spread(rule, rtol):
    """The built-in rules' one-product moments (points sharing one weight) equal the general
    weighted form to rounding, on deviations as the filters form them (D_0 = 0 for a rule
    with a centre)."""
    from jaxnav.core.sigma_points import SigmaPointRule, weighted_spread

    assert type(rule).spread is not SigmaPointRule.spread  # the shortcut is really taken
    n, p = 6, 4
    wm, wc = rule.weights(n)
    for seed in range(5):
        D = np.random.default_rng(seed).normal(size=(wm.shape[0], p))
        if rule.has_center:
            D[0] = 0.0
        for a, b in zip(rule.spread(jnp.asarray(D), wm, wc), weighted_spread(jnp.asarray(D), wm, wc)):
            np.testing.assert_allclose(a, b, rtol=0, atol=rtol * float(jnp.max(jnp.abs(b))))
