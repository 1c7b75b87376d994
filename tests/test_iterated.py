"""Iterated filters and smoothers (jaxnav.Iterated, jaxnav.iterated_smoother) and the
Gauss-Hermite rule, against the Kalman filter / RTS on linear models, the MAP estimate on
nonlinear ones, and the angle on a manifold model."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav as jn
from models import lorenz_model, linear_gaussian, simulate
from test_manifold import CircleModel, angle_model

EXT, UNS = jn.Extended(), jn.Unscented(jn.ScaledSigmaPoints())


def bearing_range(x):
    return jnp.stack([jnp.arctan2(x[1], x[0]), jnp.hypot(x[0], x[1])])


BR = jn.GaussianSSM(f=lambda x: x, h=bearing_range, Q=1e-6 * np.eye(2), R=np.diag([1e-4, 1e-2]))
BR_PRIOR = jn.Gaussian(jnp.array([1.0, 0.2]), 0.5 * jnp.eye(2))
BR_Y = jnp.array([[1.2, 1.5]])  # far from what the prior predicts: one linearization lands badly


def update_cost(x):
    """The MAP cost of the one-step update of BR_PRIOR on BR_Y."""
    P = BR_PRIOR.cov + BR.Q
    d, r = x - BR_PRIOR.mean, BR_Y[0] - bearing_range(x)
    return 0.5 * d @ jnp.linalg.solve(P, d) + 0.5 * r @ jnp.linalg.solve(BR.R, r)


@pytest.mark.parametrize("inner", [EXT, UNS], ids=["IEKF", "IPLF"])
def test_iterated_filter_on_a_linear_model_is_the_kalman_filter(inner):
    model, prior, ys = linear_gaussian(40)
    kf = jn.ekf(model, prior, ys)
    it = jn.gaussian_filter(model, prior, ys, method=jn.Iterated(inner, iterations=5))
    np.testing.assert_allclose(it.mean, kf.mean, atol=1e-12)
    np.testing.assert_allclose(it.cov, kf.cov, atol=1e-12)
    assert it.log_likelihood == pytest.approx(float(kf.log_likelihood), abs=1e-10)


def test_one_iteration_is_the_plain_update_on_a_nonlinear_model():
    model = lorenz_model()
    prior = jn.Gaussian(2.0 * jnp.ones(6), jnp.eye(6))
    _, ys = simulate(model, prior, 30, 1)
    for inner, plain in ((EXT, jn.ekf(model, prior, ys)), (UNS, jn.ukf(model, prior, ys))):
        it = jn.gaussian_filter(model, prior, ys, method=jn.Iterated(inner, iterations=1))
        np.testing.assert_allclose(it.mean, plain.mean, atol=1e-12)
        np.testing.assert_allclose(it.cov, plain.cov, atol=1e-12)


def test_iterated_ekf_update_reaches_the_map_estimate():
    plain = jn.ekf(BR, BR_PRIOR, BR_Y).mean[0]
    it = jn.gaussian_filter(BR, BR_PRIOR, BR_Y, method=jn.Iterated(EXT, iterations=30, tol=0.0)).mean[0]
    assert np.linalg.norm(jax.grad(update_cost)(it)) < 1e-7
    assert np.linalg.norm(jax.grad(update_cost)(plain)) > 100  # one linearization is far from it
    assert update_cost(it) < 0.01 * update_cost(plain)
    # the posterior linearization filter lands next to it (its SLR is not the Taylor expansion)
    iplf = jn.gaussian_filter(BR, BR_PRIOR, BR_Y, method=jn.Iterated(jn.Unscented(jn.ScaledSigmaPoints(alpha=1.0)),
                                                                     iterations=30)).mean[0]
    assert np.linalg.norm(iplf - it) < 1e-3 and update_cost(iplf) < 1.001 * update_cost(it)


def test_the_step_guard_never_raises_the_map_cost():
    costs = [float(update_cost(jn.gaussian_filter(BR, BR_PRIOR, BR_Y, method=jn.Iterated(EXT, iterations=k)).mean[0]))
             for k in range(2, 8)]
    assert np.all(np.diff(costs) <= 1e-12), costs


@pytest.mark.parametrize("inner", [EXT, UNS], ids=["IEKS", "IPLS"])
def test_iterated_smoother_on_a_linear_model_is_the_rts_smoother(inner):
    model, prior, ys = linear_gaussian(40)
    rts = jn.rts(model, prior, jn.ekf(model, prior, ys))
    it = jn.iterated_smoother(model, prior, ys, method=inner, iterations=4)
    np.testing.assert_allclose(it.mean, rts.mean, atol=1e-12)
    np.testing.assert_allclose(it.cov, rts.cov, atol=1e-12)
    np.testing.assert_allclose(it.initial.mean, rts.initial.mean, atol=1e-12)
    assert bool(it.converged) and int(it.iterations) == 2  # the second pass changes nothing


def test_ieks_fixed_point_is_the_map_trajectory():
    model = lorenz_model()
    prior = jn.Gaussian(2.0 * jnp.ones(6), jnp.eye(6))
    _, ys = simulate(model, prior, 60, 3)
    ys = jnp.asarray(ys)

    def neg_log_posterior(X):  # X (T + 1, n): x_0 … x_T
        d0 = X[0] - prior.mean
        dq = X[1:] - jax.vmap(model.f)(X[:-1])
        dr = ys - jax.vmap(model.h)(X[1:])
        return 0.5 * (d0 @ jnp.linalg.solve(prior.cov, d0) + jnp.sum(dq * jnp.linalg.solve(model.Q, dq.T).T)
                      + jnp.sum(dr * jnp.linalg.solve(model.R, dr.T).T))

    def grad_norm(r):
        return float(jnp.linalg.norm(jax.grad(neg_log_posterior)(jnp.concatenate([r.initial.mean[None], r.mean]))))

    eks = jn.iterated_smoother(model, prior, ys, iterations=1)
    ieks = jn.iterated_smoother(model, prior, ys, iterations=12, tol=0.0)
    assert grad_norm(eks) > 1.0 and grad_norm(ieks) < 1e-6 * grad_norm(eks)
    assert int(ieks.iterations) <= 12  # tol 0: to the cap, or to where no step lowers the cost
    ipls = jn.iterated_smoother(model, prior, ys, method=jn.Unscented(jn.CubatureSigmaPoints()), iterations=15)
    assert bool(ipls.converged) and int(ipls.iterations) < 15
    assert neg_log_posterior(jnp.concatenate([ipls.initial.mean[None], ipls.mean])) < \
        neg_log_posterior(jnp.concatenate([eks.initial.mean[None], eks.mean]))


def test_iterated_smoother_on_the_circle_equals_it_on_the_angle():
    theta = 0.3 + 0.3 * np.arange(1, 31)
    ys = jnp.asarray(np.stack([np.cos(theta), np.sin(theta)], 1) + 0.2 * np.random.default_rng(0).normal(size=(30, 2)))
    for inner in (EXT, UNS):
        a = jn.iterated_smoother(angle_model(), jn.Gaussian(jnp.array([0.9]), jnp.array([[0.5]])), ys, method=inner,
                                 iterations=5)
        c = jn.iterated_smoother(CircleModel(), jn.Gaussian(jnp.array([jnp.cos(0.9), jnp.sin(0.9)]), jnp.array([[0.5]])),
                                 ys, method=inner, iterations=5)
        np.testing.assert_allclose(np.arctan2(c.mean[:, 1], c.mean[:, 0]), np.angle(np.exp(1j * a.mean[:, 0])), atol=1e-9)
        np.testing.assert_allclose(c.cov, a.cov, atol=1e-9)
        assert int(c.iterations) == int(a.iterations)


def test_iterated_filter_is_differentiable():
    def loglik(r):
        model = jn.GaussianSSM(f=lambda x: x, h=bearing_range, Q=1e-6 * np.eye(2), R=jnp.diag(jnp.array([1e-4, r])))
        return jn.gaussian_filter(model, BR_PRIOR, BR_Y, method=jn.Iterated(EXT, iterations=6)).log_likelihood

    g = jax.grad(loglik)(0.01)
    fd = (loglik(0.01 + 1e-6) - loglik(0.01 - 1e-6)) / 2e-6
    assert np.isfinite(g) and g == pytest.approx(float(fd), rel=1e-5)


def test_gauss_hermite_rule_moments_and_kalman_equality():
    rule = jn.GaussHermiteSigmaPoints(3)
    X, w = np.asarray(rule.unit_points(3)), np.asarray(rule.weights(3)[0])
    assert X.shape == (27, 3) and np.all(w > 0) and w.sum() == pytest.approx(1.0)
    np.testing.assert_allclose((w[:, None, None] * X[:, :, None] * X[:, None, :]).sum(0), np.eye(3), atol=1e-14)
    assert (w * X[:, 0] ** 4).sum() == pytest.approx(3.0)
    assert (w * X[:, 0] ** 2 * X[:, 1] ** 2).sum() == pytest.approx(1.0)  # the cubature rule gives 0
    assert (w * X[:, 0] ** 5).sum() == pytest.approx(0.0, abs=1e-13)
    model, prior, ys = linear_gaussian(30)
    gh = jn.ukf(model, prior, ys, sigma_points=rule)
    kf = jn.ekf(model, prior, ys)
    np.testing.assert_allclose(gh.mean, kf.mean, atol=1e-12)
    np.testing.assert_allclose(gh.cov, kf.cov, atol=1e-12)


def test_bad_iteration_settings_are_refused():
    with pytest.raises(ValueError, match="iterations must be a positive integer"):
        jn.Iterated(EXT, iterations=0)
    with pytest.raises(ValueError, match="tol must be a finite non-negative"):
        jn.Iterated(EXT, tol=-1.0)
    with pytest.raises(ValueError, match="halvings must be a non-negative integer"):
        jn.Iterated(EXT, halvings=-2)
    with pytest.raises(TypeError, match="Iterated needs Extended"):
        jn.Iterated(jn.Iterated(EXT))
    model, prior, ys = linear_gaussian(10)
    with pytest.raises(ValueError, match="iterations must be a positive integer"):
        jn.iterated_smoother(model, prior, ys, iterations=0)
    with pytest.raises(ValueError, match="tol must be a finite non-negative"):
        jn.iterated_smoother(model, prior, ys, tol=float("nan"))
    with pytest.raises(TypeError, match="method must be Extended"):
        jn.iterated_smoother(model, prior, ys, method=jn.Iterated(EXT))
    with pytest.raises(TypeError, match="updates in jaxnav.gaussian_filter"):
        jn.adaptive_filter(model, prior, ys, method=jn.Iterated(EXT))
    with pytest.raises(ValueError, match="order must be an integer"):
        jn.GaussHermiteSigmaPoints(0)
    with pytest.raises(ValueError, match="more than 10\\^5"):
        jn.ukf(lorenz_model(n=12), jn.Gaussian(jnp.zeros(12), jnp.eye(12)), jnp.zeros((3, 6)),
               sigma_points=jn.GaussHermiteSigmaPoints(3))


def test_line_search_keeps_the_ieks_from_diverging_after_a_lost_filter():
    """Bearings from two sensors 20 m apart and a prior 5 m wide: on this run the EKF loses the
    target by 170 m (its smoother with it); the line-searched IEKS lowers the negative log
    posterior at every pass and ends near the truth (without the line search its passes from
    there overshoot)."""
    from jaxnav.smoothers.iterated import neg_log_posterior

    sensors = jnp.array([[0.0, 0.0], [20.0, 0.0]])
    F = jnp.array([[1, 0, 1, 0], [0, 1, 0, 1], [0, 0, 1, 0], [0, 0, 0, 1]], float)
    Q = 0.05 * np.array([[1 / 3, 0, 1 / 2, 0], [0, 1 / 3, 0, 1 / 2], [1 / 2, 0, 1, 0], [0, 1 / 2, 0, 1]])

    def h(x):
        d = x[:2] - sensors
        return jnp.arctan2(d[:, 1], d[:, 0])

    model = jn.GaussianSSM(f=lambda x: F @ x, h=h, Q=Q, R=np.deg2rad(1.0) ** 2 * np.eye(2))
    prior = jn.Gaussian(jnp.array([-4.0, 12.0, 0.8, -0.3]), jnp.diag(jnp.array([5.0, 5.0, 0.5, 0.5]) ** 2))
    rng = np.random.default_rng(1)
    x = np.asarray(prior.mean) + np.sqrt(np.diag(prior.cov)) * rng.normal(size=4)
    xs, ys = [], []
    for _ in range(20):
        x = np.asarray(F) @ x + np.linalg.cholesky(Q) @ rng.normal(size=4)
        xs.append(x)
        ys.append(np.asarray(h(jnp.asarray(x))) + np.deg2rad(1.0) * rng.normal(size=2))
    xs, ys = np.array(xs), jnp.asarray(np.array(ys))

    def rmse(r):
        return float(np.sqrt(np.mean(np.sum((np.asarray(r.mean)[:, :2] - xs[:, :2]) ** 2, axis=1))))

    def cost(r):
        return float(neg_log_posterior(model, prior, r.initial.mean, r.mean, ys, None, jnp.ones(ys.shape, bool)))

    eks = jn.iterated_smoother(model, prior, ys, iterations=1)
    runs = [jn.iterated_smoother(model, prior, ys, iterations=k) for k in (2, 4, 8, 16)]
    assert rmse(eks) > 5.0  # the plain smoother lost it
    costs = [cost(eks)] + [cost(r) for r in runs]
    assert np.all(np.diff(costs) <= 1e-9 * abs(costs[0])), costs
    assert rmse(runs[-1]) < 1.0
    with pytest.raises(ValueError, match="halvings must be a non-negative integer"):
        jn.iterated_smoother(model, prior, ys, halvings=-1)
