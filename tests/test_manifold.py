"""A manifold state: a heading on the circle stored as a unit vector (cos θ, sin θ), with a
1-D tangent space. Its EKF/UKF/RTS must equal the same filters on the angle θ itself."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav as jn

OMEGA = 0.3  # rad per step


def rot(c, s, d):
    return jnp.array([c * jnp.cos(d) - s * jnp.sin(d), s * jnp.cos(d) + c * jnp.sin(d)])


class CircleModel(jn.StateSpaceModel):
    euclidean = False
    q: float = 0.01
    r: float = 0.04

    def transition(self, x, u):
        return rot(x[0], x[1], OMEGA)

    def transition_cov(self, x, u):
        return jnp.array([[self.q]])

    def observation(self, x, u):
        return x  # a noisy unit vector, like a magnetometer's horizontal components

    def observation_cov(self, x, u):
        return self.r * jnp.eye(2)

    def retract(self, x, dx):
        return rot(x[0], x[1], dx[0])

    def local(self, x, x2):
        return jnp.array([jnp.arctan2(x[0] * x2[1] - x[1] * x2[0], x[0] * x2[0] + x[1] * x2[1])])

    def tangent_dim(self, x):
        return 1


def angle_model():
    return jn.GaussianSSM(
        f=lambda th: th + OMEGA, h=lambda th: jnp.array([jnp.cos(th[0]), jnp.sin(th[0])]),
        Q=np.array([[0.01]]), R=0.04 * np.eye(2),
    )


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_manifold_filter_equals_angle_filter(name):
    rng = np.random.default_rng(0)
    th = 0.4 + np.cumsum(OMEGA + 0.1 * rng.normal(size=40))
    ys = np.stack([np.cos(th), np.sin(th)], 1) + 0.2 * rng.normal(size=(40, 2))
    th0, P0 = 0.2, np.array([[0.3]])
    filt = getattr(jn, name)
    a = filt(angle_model(), jn.Gaussian(np.array([th0]), P0), ys)
    mprior = jn.Gaussian(np.array([np.cos(th0), np.sin(th0)]), P0)
    b = filt(CircleModel(), mprior, ys)
    np.testing.assert_allclose(np.arctan2(b.mean[:, 1], b.mean[:, 0]), np.angle(np.exp(1j * a.mean[:, 0])), atol=1e-10)
    np.testing.assert_allclose(b.cov, a.cov, atol=1e-10)
    np.testing.assert_allclose(b.log_likelihood, a.log_likelihood, atol=1e-10)
    np.testing.assert_allclose(np.linalg.norm(b.mean, axis=1), 1.0, atol=1e-12)  # stays on the circle
    smooth = jn.rts if name == "ekf" else jn.urts
    sa = smooth(angle_model(), jn.Gaussian(np.array([th0]), P0), a)
    sb = smooth(CircleModel(), mprior, b)
    np.testing.assert_allclose(np.arctan2(sb.mean[:, 1], sb.mean[:, 0]), np.angle(np.exp(1j * sa.mean[:, 0])), atol=1e-10)
    np.testing.assert_allclose(sb.cov, sa.cov, atol=1e-10)


@pytest.mark.parametrize("method", [jn.Extended(), jn.Unscented(jn.ScaledSigmaPoints())], ids=["EKF", "UKF"])
def test_manifold_two_filter_smoother_equals_it_on_the_angle(method):
    """The three-part smoother in the forward estimates' tangent spaces: on the circle it is
    the one on the angle, which is Euclidean."""
    rng = np.random.default_rng(3)
    th = 0.4 + np.cumsum(OMEGA + 0.1 * rng.normal(size=40))
    ys = np.stack([np.cos(th), np.sin(th)], 1) + 0.2 * rng.normal(size=(40, 2))
    th0, P0 = 0.2, np.array([[0.3]])
    angle_prior, circle_prior = jn.Gaussian(np.array([th0]), P0), jn.Gaussian(np.array([np.cos(th0), np.sin(th0)]), P0)
    fa = jn.gaussian_filter(angle_model(), angle_prior, ys, method=method)
    fb = jn.gaussian_filter(CircleModel(), circle_prior, ys, method=method)
    sa = jn.two_filter_smoother(angle_model(), angle_prior, fa, ys, method=method)
    sb = jn.two_filter_smoother(CircleModel(), circle_prior, fb, ys, method=method)
    np.testing.assert_allclose(np.arctan2(sb.mean[:, 1], sb.mean[:, 0]), np.angle(np.exp(1j * sa.mean[:, 0])), atol=1e-10)
    np.testing.assert_allclose(sb.cov, sa.cov, atol=1e-10)
    np.testing.assert_allclose(np.linalg.norm(sb.mean, axis=1), 1.0, atol=1e-12)
    b0 = sb.initial.mean
    np.testing.assert_allclose(np.arctan2(b0[1], b0[0]), np.angle(np.exp(1j * sa.initial.mean[0])), atol=1e-10)
