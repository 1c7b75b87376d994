"""Gradient tuning: parameterizations, finite-difference gradients, recovery of a known Q."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav as jn
from jaxnav.learn import alpha_from_raw, alpha_to_raw, cov_from_raw, cov_to_raw, tune

A = np.array([[1.0, 0.1], [0.0, 0.9]])
H = np.array([[1.0, 0.0]])
Q_TRUE, R = np.diag([0.02, 0.05]), np.array([[0.1]])
PRIOR = jn.Gaussian(jnp.zeros(2), jnp.eye(2))


def data(runs=32, T=100, seed=0):
    rng = np.random.default_rng(seed)
    ys = np.zeros((runs, T, 1))
    for r in range(runs):
        x = rng.normal(size=2)
        for k in range(T):
            x = A @ x + np.linalg.cholesky(Q_TRUE) @ rng.normal(size=2)
            ys[r, k] = H @ x + np.sqrt(R[0]) * rng.normal(size=1)
    return jnp.asarray(ys)


def nll(raw, ys):
    """Per-step negative log-likelihood; raw (2, 2) is log-Cholesky, raw (2,) log-diagonal."""
    Q = cov_from_raw(raw) if raw.ndim == 2 else jnp.diag(jnp.exp(raw))
    model = jn.GaussianSSM(f=lambda x: jnp.asarray(A) @ x, h=lambda x: jnp.asarray(H) @ x, Q=Q, R=R)
    return -jnp.mean(jax.vmap(lambda y: jn.ukf(model, PRIOR, y).log_likelihood)(ys)) / ys.shape[1]


def test_parameterizations_round_trip():
    P = np.array([[2.0, 0.3], [0.3, 0.5]])
    assert np.allclose(cov_from_raw(cov_to_raw(P)), P, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(np.asarray(cov_from_raw(jnp.array([[-5.0, 0.0], [9.0, 4.0]])))) > 0)
    for a in (1e-3, 0.15, 0.9):
        assert np.isclose(alpha_from_raw(alpha_to_raw(a)), a)
    assert 0 < float(alpha_from_raw(-50.0)) <= 1 and float(alpha_from_raw(50.0)) > 0


def test_loss_gradient_matches_finite_differences():
    ys = data(runs=4, T=30)
    raw = cov_to_raw(10 * Q_TRUE).at[1, 0].set(0.1)
    g = jax.grad(nll)(raw, ys)
    h = 1e-5
    for idx in [(0, 0), (1, 0), (1, 1)]:
        e = jnp.zeros((2, 2)).at[idx].set(h)
        fd = (nll(raw + e, ys) - nll(raw - e, ys)) / (2 * h)
        assert abs(float(g[idx]) - float(fd)) < 1e-6 * max(1.0, abs(float(fd))), (idx, g[idx], fd)


@pytest.mark.optimized
def test_tune_recovers_process_noise():
    """From Q off by 100×, maximum likelihood over 128 simulated sequences recovers the true
    diagonal within 20 % (measured: 3 %) (log-diagonal parameterization: with only the first component
    observed, a full Q's off-diagonal is barely identifiable from this much data)."""
    ys = data(runs=128, T=200)
    res = tune(lambda raw: nll(raw, ys), jnp.log(100 * jnp.diag(Q_TRUE)), steps=400, progress=False)
    Q_fit = np.diag(np.exp(np.asarray(res.params)))
    assert res.loss[-1] < res.loss[0] and res.best_loss <= res.loss.min() + 1e-12
    assert np.allclose(np.diag(Q_fit), np.diag(Q_TRUE), rtol=0.2), Q_fit


def test_tune_rejects_non_finite_loss():
    with pytest.raises(FloatingPointError, match="not finite"):
        tune(lambda p: jnp.log(p - 10.0), jnp.asarray(1.0), steps=3, progress=False)
    with pytest.raises(ValueError, match="steps must be a non-negative integer"):
        tune(lambda p: p**2, jnp.asarray(1.0), steps=-1, progress=False)


def test_tune_compiles_its_step_once(compiles):
    """A line-search optimizer's first state holds weakly typed scalars its update returns
    strongly typed; tune casts them, so the step (the loss and its gradient, traced twice with the
    line search inside) compiles once, not again at the second step (on the 2190-step INS log
    of test_process_tune, without a persistent compile cache: 100 s of compiling)."""
    import optax

    with compiles() as names:
        for optimizer in (optax.lbfgs(), None):
            tune(lambda p: jnp.sum((p - 1.0) ** 2 * jnp.arange(1.0, 4.0)), jnp.zeros(3), optimizer, steps=4,
                 progress=False)
    steps = [n for n in names if n.startswith("Compiling jit(step)")]
    assert len(steps) == 2, steps  # one per optimizer


# A small nonlinear model: a damped pendulum (angle, rate) seen through the sine of its angle.
def _f(x):
    return jnp.array([x[0] + 0.1 * x[1], 0.98 * x[1] - 0.1 * jnp.sin(x[0])])


def _h(x):
    return jnp.sin(x[:1])


NL_Q, NL_R = np.diag([1e-3, 2e-3]), np.array([[0.01]])
NL_PRIOR = jn.Gaussian(jnp.array([0.8, 0.0]), 0.1 * jnp.eye(2))


def nl_data(runs, T, seed=1):
    def one(key):
        kx, kw, ky = jax.random.split(key, 3)
        x0 = NL_PRIOR.mean + jnp.linalg.cholesky(NL_PRIOR.cov) @ jax.random.normal(kx, (2,))
        w = jax.random.normal(kw, (T, 2)) @ jnp.linalg.cholesky(jnp.asarray(NL_Q)).T
        xs = jax.lax.scan(lambda x, wk: (_f(x) + wk, _f(x) + wk), x0, w)[1]
        return xs, jax.vmap(_h)(xs) + jnp.sqrt(NL_R[0, 0]) * jax.random.normal(ky, (T, 1))
    return jax.vmap(one)(jax.random.split(jax.random.PRNGKey(seed), runs))


def nl_model(log_q):
    return jn.GaussianSSM(f=_f, h=_h, Q=jnp.diag(jnp.exp(log_q)), R=NL_R)


def test_smoother_error_loss_gradient_matches_finite_differences():
    """The simulation loss (error of the unscented RTS smoother against the truth) is
    differentiable in Q and in α through filter and smoother."""
    xs, ys = nl_data(runs=2, T=40)

    def loss(p):
        rule = jn.ScaledSigmaPoints(alpha=alpha_from_raw(p[2]))
        def one(y, x):
            m = nl_model(p[:2])
            sm = jn.urts(m, NL_PRIOR, jn.ukf(m, NL_PRIOR, y, sigma_points=rule), sigma_points=rule)
            return jnp.mean((sm.mean - x) ** 2)
        return jnp.mean(jax.vmap(one)(ys, xs))

    p = jnp.array([np.log(0.01), np.log(0.02), float(alpha_to_raw(0.3))])
    g = jax.grad(loss)(p)
    h = 1e-5
    for i in range(3):
        e = jnp.zeros(3).at[i].set(h)
        fd = (loss(p + e) - loss(p - e)) / (2 * h)
        assert abs(float(g[i]) - float(fd)) < 1e-6 * max(1.0, abs(float(fd))) + 1e-9, (i, g[i], fd)
    assert np.all(np.abs(np.asarray(g)) > 1e-8)  # every parameter matters


def test_tune_recovers_process_noise_of_a_nonlinear_model():
    """UKF maximum likelihood from Q off by 10× recovers both diagonal entries within 20 %
    (measured: 8 % and 8 %)."""
    _, ys = nl_data(runs=64, T=100)

    def loss(log_q):
        return -jnp.mean(jax.vmap(lambda y: jn.ukf(nl_model(log_q), NL_PRIOR, y).log_likelihood)(ys)) / ys.shape[1]

    res = tune(loss, jnp.log(10 * jnp.diag(jnp.asarray(NL_Q))), steps=300, progress=False)
    q_fit = np.exp(np.asarray(res.params))
    assert res.best_loss < res.loss[0]
    assert np.allclose(q_fit, np.diag(NL_Q), rtol=0.2), q_fit


def _ar1_runs(key, sets, runs, heavy, T=40, phi=0.9, rv=0.05):
    """(sets, runs, T, 1) measurements of x_k = φ x + w, y = x + v; w ~ N(0, 1), or with
    heavy=True a scale mixture of the same variance (10 % of the draws 8× the variance)."""
    def one(k):
        k0, kw, ks, kv = jax.random.split(k, 4)
        s = jnp.where(jax.random.uniform(ks, (T,)) < 0.1, jnp.sqrt(8.0), jnp.sqrt(0.2 / 0.9)) if heavy else 1.0
        w = s * jax.random.normal(kw, (T,))
        x0 = jax.random.normal(k0) / jnp.sqrt(1 - phi**2)
        xs = jax.lax.scan(lambda x, wk: (phi * x + wk,) * 2, x0, w)[1]
        return (xs + jnp.sqrt(rv) * jax.random.normal(kv, (T,)))[:, None]
    return jax.jit(jax.vmap(jax.vmap(one)))(jax.random.split(key, sets * runs).reshape(sets, runs, -1))


@pytest.mark.parametrize("heavy", [False, True])
def test_standard_errors_match_the_spread_between_data_sets(heavy):
    """The log Q fitted by the Kalman NLL on each of 80 independent data sets spreads as the
    sandwich says; with Gaussian noise the curvature agrees, with heavy-tailed process noise
    (same variance, kurtosis 19) the curvature claims about a third of the spread."""
    from jaxnav.learn import standard_errors

    prior = jn.Gaussian(jnp.zeros(1), jnp.eye(1) / (1 - 0.81))

    def nll(log_q, y):
        m = jn.GaussianSSM(f=lambda x: 0.9 * x, h=lambda x: x, Q=jnp.exp(log_q) * jnp.eye(1), R=0.05 * jnp.eye(1))
        return -jn.ekf(m, prior, y).log_likelihood

    def fit(ys):  # Newton in log Q on the set's total NLL
        total = lambda lq: jnp.sum(jax.vmap(nll, (None, 0))(lq, ys))  # noqa: E731
        g, h = jax.grad(total), jax.hessian(total)
        return jax.lax.fori_loop(0, 8, lambda _, lq: lq - g(lq) / h(lq), jnp.zeros(()))

    ys = _ar1_runs(jax.random.PRNGKey(7 + heavy), 80, 20, heavy)
    mle = np.asarray(jax.jit(jax.vmap(fit))(ys))
    spread = mle.std(ddof=1)
    ses = [standard_errors(nll, jnp.asarray(mle[i]), ys[i]) for i in range(3)]
    hess = np.sqrt(np.mean([s.cov_hessian[0, 0] for s in ses]))
    sand = np.sqrt(np.mean([s.cov_sandwich[0, 0] for s in ses]))
    assert abs(np.mean(mle)) < 3 * spread / np.sqrt(80)  # no bias in log Q
    assert abs(sand / spread - 1) < 0.3, (sand, spread)
    if heavy:
        assert hess / spread < 0.6, (hess, spread)
    else:
        assert abs(hess / spread - 1) < 0.25, (hess, spread)


def test_standard_errors_reject_one_run():
    from jaxnav.learn import standard_errors

    with pytest.raises(ValueError, match="at least 2 runs"):
        standard_errors(lambda p, d: jnp.sum(p * d), jnp.ones(2), jnp.ones((1, 2)))


def test_standard_errors_compile_once_per_loss(compiles):
    """A second call with the same loss, at another point and on other data of the same shapes,
    neither traces nor compiles again (both programs are keyed on the loss function)."""
    from jaxnav.learn import standard_errors

    def loss_run(p, d):
        return jnp.sum((p["a"] - d) ** 2) + p["b"] ** 2 * jnp.sum(d)

    data = jnp.arange(12.0).reshape(4, 3)
    first = standard_errors(loss_run, {"a": jnp.ones(3), "b": jnp.asarray(0.5)}, data)
    other = (data + 1.0, jnp.zeros(3), jnp.asarray(2.0))
    with compiles() as names:
        again = standard_errors(loss_run, {"a": other[1], "b": other[2]}, other[0])
    assert not names
    assert np.allclose(np.diag(first.hessian)[:3], 8.0) and not np.allclose(first.hessian, again.hessian)


def test_second_derivatives_through_a_masked_batched_filter():
    """jax.hessian (forward over reverse) through the filter's scans, conditional updates,
    rematerialized blocks and batched Cholesky factors matches central differences of the
    gradient."""
    prior = jn.Gaussian(jnp.zeros(1), jnp.eye(1))
    ys = jnp.arange(3.0)[:, None, None] * jnp.ones((3, 6, 1))
    mask = jnp.array([True, False, True, True, False, True])

    def total(lq):
        m = jn.GaussianSSM(f=lambda x: 0.9 * x + 0.1 * jnp.sin(x), h=lambda x: x, Q=jnp.exp(lq) * jnp.eye(1),
                           R=0.05 * jnp.eye(1))
        return -jnp.sum(jax.vmap(lambda y: jn.ekf(m, prior, y, mask=mask, save_every=2).log_likelihood)(ys))

    g = jax.grad(total)
    fd = (g(0.3 + 1e-4) - g(0.3 - 1e-4)) / 2e-4
    assert abs(float(jax.hessian(total)(0.3)) - float(fd)) < 1e-6 * abs(float(fd))
