"""Adaptive (covariance-matching) filters, their smoothers, the network and the NN-aided filter."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from scipy import stats

import jaxnav as jn
from jaxnav.filters.adaptation import bound
from jaxnav.learn import Network, fit_network, least_squares

from test_manifold import CircleModel, OMEGA, angle_model

Q_TRUE = np.diag([0.5, 0.2])
R_TRUE = np.eye(2)
PRIOR = jn.Gaussian(np.zeros(2), np.eye(2))


def walk(Q=Q_TRUE, R=R_TRUE):
    """A 2-D random walk observed in full: the case where K S Kᵀ = Q holds in steady state."""
    return jn.GaussianSSM(lambda x: x, lambda x: x, Q, R)


def simulate(key, T):
    k1, k2 = jax.random.split(key)
    x = jnp.cumsum(jax.random.normal(k1, (T, 2)) @ np.linalg.cholesky(Q_TRUE).T, axis=0)
    return x, x + jax.random.normal(k2, (T, 2)) @ np.linalg.cholesky(R_TRUE).T


def runs(n, T, seed=0):
    return jax.vmap(lambda k: simulate(k, T))(jax.random.split(jax.random.PRNGKey(seed), n))


def mean_nees(res, x):
    e = x - res.mean
    return jnp.einsum("rti,rtij,rtj->rt", e, jnp.linalg.inv(res.cov), e).mean(axis=0)  # (T,) over runs


def test_r_estimate_recovers_r_started_10x_wrong():
    x, y = runs(16, 600)
    cm = jn.CovarianceMatching(window=200, adapt="R")
    res = jax.vmap(lambda ys: jn.aekf(walk(R=10 * R_TRUE), PRIOR, ys, adaptive=cm))(y)
    R_end = np.asarray(res.R[:, -1]).mean(axis=0)
    np.testing.assert_allclose(np.diagonal(R_end), np.diagonal(R_TRUE), rtol=0.10)
    assert np.all(np.asarray(res.R[:, 10]) == 10 * R_TRUE)  # the model's R until the window fills


def test_r_estimate_never_makes_a_fix_exact():
    """R started 10x too large: Ĉ − H P⁻ Hᵀ is negative at window fill in some runs, and the
    projection used to put R̂ = 0 there; R̂ is now at least r_floor_scale (1 %) of the model's R
    on every run and step."""
    _, y = runs(16, 60)
    cm = jn.CovarianceMatching(window=20, adapt="R")
    res = jax.vmap(lambda ys: jn.aekf(walk(R=10 * R_TRUE), PRIOR, ys, adaptive=cm))(y)
    d = np.diagonal(np.asarray(res.R), axis1=2, axis2=3)
    assert d.min() >= 0.01 * 10 - 1e-12, d.min()
    assert np.any(d[:, 19:] < 10 * R_TRUE[0, 0])  # and the estimates did move off the model's R
    with pytest.raises(ValueError, match="r_floor_scale"):
        jn.CovarianceMatching(r_floor_scale=1.5)


def test_a_component_unobserved_over_the_window_keeps_its_r():
    """The second component unobserved for longer than the window: its R̂ stays the model's (it
    used to become 0), and when it returns the filtered variance is the plain filter's order, not
    ~1e-15 (a fix treated as exact)."""
    x, y = runs(8, 120, seed=2)
    mask = np.ones((120, 2), bool)
    mask[20:80, 1] = False
    cm = jn.CovarianceMatching(window=10, adapt="R")
    res = jax.vmap(lambda ys: jn.aekf(walk(), PRIOR, ys, adaptive=cm, mask=mask))(y)
    plain = jax.vmap(lambda ys: jn.ekf(walk(), PRIOR, ys, mask=mask))(y)
    np.testing.assert_allclose(np.asarray(res.R)[:, 70, 1, 1], R_TRUE[1, 1], rtol=1e-12)
    back = np.asarray(res.cov)[:, 80, 1, 1] / np.asarray(plain.cov)[:, 80, 1, 1]
    assert np.all((back > 0.3) & (back < 3.0)), back


def test_q_100x_too_small_nees_returns_to_its_band():
    R, T = 32, 800
    x, y = runs(R, T, seed=1)
    wrong = walk(Q=Q_TRUE / 100)
    plain = mean_nees(jax.vmap(lambda ys: jn.ekf(wrong, PRIOR, ys))(y), x)[T // 2:]
    cm = jn.CovarianceMatching(window=200)
    adaptive = mean_nees(jax.vmap(lambda ys: jn.aekf(wrong, PRIOR, ys, adaptive=cm))(y), x)[T // 2:]
    lo, hi = stats.chi2.ppf([0.025, 0.975], df=2 * R) / R  # 95 % band of a run-averaged NEES
    inside = lambda v: float(np.mean((v > lo) & (v < hi)))  # noqa: E731
    # The filter with the true Q has 95 % of its steps inside; the 200-innovation window's
    # sampling noise (±10 % on Q̂) leaves it slightly overconfident on some steps.
    assert lo < float(adaptive.mean()) < hi and inside(adaptive) > 0.8, (inside(adaptive), float(adaptive.mean()))
    assert inside(plain) < 0.05 and float(plain.mean()) > 10 * hi


def test_until_the_window_fills_it_is_the_plain_filter_exactly():
    _, y = simulate(jax.random.PRNGKey(2), 60)
    mask = np.zeros(60, bool)
    mask[::7] = True  # 9 fixes
    cm = jn.CovarianceMatching(window=8)
    for adaptive, plain in ((jn.aekf, jn.ekf), (jn.aukf, jn.ukf)):
        a, b = adaptive(walk(), PRIOR, y, adaptive=cm, mask=mask), plain(walk(), PRIOR, y, mask=mask)
        before = slice(0, 7 * 7 + 1)  # up to the 8th fix, which fills the window
        for field in ("mean", "cov", "pred_cov"):
            np.testing.assert_array_equal(getattr(a, field)[before], getattr(b, field)[before])
        assert not np.array_equal(a.cov[-1], b.cov[-1])  # and after it, the adapted Q
        # a window that can never fill is refused, naming the setting
        for too_few in (mask, np.zeros(60, bool)):
            with pytest.raises(ValueError, match="min_entries.*never start"):
                adaptive(walk(), PRIOR, y, adaptive=jn.CovarianceMatching(window=10), mask=too_few)


def test_vmapped_runs_equal_one_by_one_and_save_every():
    _, y = runs(3, 80, seed=3)
    cm = jn.CovarianceMatching(window=8, adapt="both")
    batched = jax.vmap(lambda ys: jn.aekf(walk(), PRIOR, ys, adaptive=cm))(y)
    for r in range(3):
        one = jn.aekf(walk(), PRIOR, y[r], adaptive=cm)
        np.testing.assert_allclose(batched.mean[r], one.mean, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(batched.Q[r], one.Q, rtol=1e-12, atol=1e-14)
    every = jn.aekf(walk(), PRIOR, y[0], adaptive=cm, save_every=4)
    full = jn.aekf(walk(), PRIOR, y[0], adaptive=cm)
    np.testing.assert_allclose(every.mean, full.mean[3::4], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(every.R, full.R[3::4], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(every.log_likelihood, full.log_likelihood, rtol=1e-12)


def test_gradient_through_the_adaptive_filter_matches_finite_differences():
    _, y = simulate(jax.random.PRNGKey(4), 50)
    cm = jn.CovarianceMatching(window=6, adapt="both", q_floor=1e-3)

    def loglik(theta):
        q, r = jnp.exp(theta)
        return jn.aekf(walk(Q=q * Q_TRUE, R=r * R_TRUE), PRIOR, y, adaptive=cm).log_likelihood

    theta = jnp.array([0.3, -0.2])
    g = jax.grad(loglik)(theta)
    h = 1e-5
    fd = [(loglik(theta + h * e) - loglik(theta - h * e)) / (2 * h) for e in np.eye(2)]
    np.testing.assert_allclose(g, fd, rtol=1e-5)
    assert np.all(np.abs(g) > 1e-3)  # both parameters matter before the window fills


class _GivenQ(jn.StateSpaceModel):
    """The random walk with the process noise of each step passed as its control."""

    def transition(self, x, u):
        return x

    def transition_cov(self, x, u):
        return u

    def observation(self, x, u):
        return x

    def observation_cov(self, x, u):
        return jnp.asarray(R_TRUE)


def test_adaptive_smoother_uses_each_steps_adapted_q():
    _, y = simulate(jax.random.PRNGKey(5), 60)
    cm = jn.CovarianceMatching(window=5)
    filt, smooth = jn.aeks(walk(Q=Q_TRUE / 50), PRIOR, y, adaptive=cm)
    # The Q each step used: the model's until the window fills, then the one in force after the previous step.
    used = jnp.concatenate([jnp.asarray(Q_TRUE / 50)[None], filt.Q[:-1]])
    ref_f = jn.ekf(_GivenQ(), PRIOR, y, us=used)
    ref_s = jn.rts(_GivenQ(), PRIOR, ref_f, us=used)
    np.testing.assert_allclose(filt.mean, ref_f.mean, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(smooth.mean, ref_s.mean, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(smooth.cov, ref_s.cov, rtol=1e-10, atol=1e-12)
    plain = jn.rts(walk(Q=Q_TRUE / 50), PRIOR, jn.ekf(walk(Q=Q_TRUE / 50), PRIOR, y))
    assert np.abs(np.asarray(smooth.mean - plain.mean)).max() > 0.1


def test_manifold_adaptive_filter_equals_the_angle_filter():
    rng = np.random.default_rng(0)
    th = 0.4 + np.cumsum(OMEGA + 0.2 * rng.normal(size=60))
    ys = np.stack([np.cos(th), np.sin(th)], 1) + 0.2 * rng.normal(size=(60, 2))
    th0, P0 = 0.2, np.array([[0.3]])
    cm = jn.CovarianceMatching(window=10)
    a = jn.aekf(angle_model(), jn.Gaussian(np.array([th0]), P0), ys, adaptive=cm)
    b = jn.aekf(CircleModel(), jn.Gaussian(np.array([np.cos(th0), np.sin(th0)]), P0), ys, adaptive=cm)
    np.testing.assert_allclose(np.arctan2(b.mean[:, 1], b.mean[:, 0]), np.angle(np.exp(1j * a.mean[:, 0])), atol=1e-10)
    np.testing.assert_allclose(b.Q, a.Q, atol=1e-12)
    assert float(a.Q[-1, 0, 0]) != 0.01  # it adapted (the model says 0.01)


def test_bounds_keep_the_estimate_psd_within_floor_and_ceiling():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(4, 2))
    M = jnp.asarray(A @ A.T)  # rank 2
    B = np.asarray(bound(M, jnp.array([0.1, 0.0, 0.5, 0.0]), jnp.array([np.inf, 0.2, np.inf, np.inf])))
    d = np.diagonal(B)
    assert d[0] >= 0.1 - 1e-12 and d[1] <= 0.2 + 1e-12 and d[2] >= 0.5 - 1e-12
    assert np.linalg.eigvalsh(B).min() > -1e-12
    np.testing.assert_allclose(bound(M, 0.0, np.inf), M)


def test_q_mask_keeps_the_estimate_in_the_models_noise_structure():
    _, y = simulate(jax.random.PRNGKey(6), 80)
    res = jn.aekf(walk(), PRIOR, y, adaptive=jn.CovarianceMatching(window=5, q_mask=(True, False)))
    assert float(res.Q[-1, 1, 1]) == 0.0 and float(res.Q[-1, 0, 1]) == 0.0 and float(res.Q[-1, 0, 0]) > 0


def test_adaptive_upf_recovers_from_a_q_100x_too_small():
    x, y = simulate(jax.random.PRNGKey(0), 160)
    key = jax.random.PRNGKey(1)
    err = lambda r: float(jnp.mean(jnp.linalg.norm(r.mean - x, axis=1)[80:]))  # noqa: E731
    wrong = walk(Q=Q_TRUE / 100)
    cm = jn.CovarianceMatching(window=30, q_floor=1e-3)
    adapted = jn.aupf(wrong, PRIOR, y, key=key, num_particles=64, adaptive=cm)
    optimal = err(jn.ekf(walk(), PRIOR, y))  # the Kalman filter with the true Q
    assert err(adapted) < 1.3 * optimal < 0.5 * err(jn.upf(wrong, PRIOR, y, key=key, num_particles=64))
    assert adapted.Q.shape == (160, 2, 2) and np.isfinite(adapted.log_likelihood)
    # The report's AUPF (weights by the likelihood alone) recovers as well, and is upf's with the same adaptation.
    report = jn.aupf(wrong, PRIOR, y, key=key, num_particles=64, adaptive=cm, weight="likelihood")
    assert err(report) < 1.3 * optimal
    same = jn.upf(wrong, PRIOR, y, key=key, num_particles=64, adaptive=cm, weight="likelihood")
    np.testing.assert_array_equal(report.mean, same.mean)
    with pytest.raises(ValueError, match="q_floor > 0"):
        jn.aupf(wrong, PRIOR, y, key=key, num_particles=10, adaptive=jn.CovarianceMatching(window=5))


@pytest.mark.parametrize("kwargs, match", [
    ({"window": 0}, "window must be a positive integer"),
    ({"adapt": "P"}, "adapt must be one of"),
    ({"q_floor": 2.0, "q_ceiling": 1.0}, "must not exceed"),
    ({"r_floor": -1.0}, "must be finite and ≥ 0"),
    ({"window": 5, "min_entries": 6}, "min_entries"),
])
def test_bad_settings_fail_clearly(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jn.CovarianceMatching(**kwargs)


def test_bad_shapes_fail_clearly():
    y = np.zeros((5, 2))
    with pytest.raises(ValueError, match="q_mask"):
        jn.aekf(walk(), PRIOR, y, adaptive=jn.CovarianceMatching(q_mask=(True,)))
    with pytest.raises(ValueError, match="q_floor"):
        jn.aekf(walk(), PRIOR, y, adaptive=jn.CovarianceMatching(q_floor=np.ones(3)))
    with pytest.raises(ValueError, match="positive integers"):
        Network(9, 3, widths=(16, 0), key=jax.random.PRNGKey(0))


def test_levenberg_marquardt_beats_adam_on_an_exponential_fit():
    t = jnp.linspace(0.0, 5.0, 40)
    y = 2.0 * jnp.exp(-0.7 * t) + 0.3

    def residuals(p, t):
        return p[0] * jnp.exp(p[1] * t) + p[2] - y

    start = jnp.array([1.0, -0.1, 0.0])
    lm = least_squares(residuals, start, t, max_steps=50)
    adam = least_squares(residuals, start, t, optimizer=optax.adam(0.05), max_steps=5000, tol=1e-10)
    assert float(lm.loss) < 1e-10 and float(adam.loss) <= 1e-10
    np.testing.assert_allclose(lm.params, [2.0, -0.7, 0.3], rtol=1e-6)
    assert int(lm.steps) < int(adam.steps) / 10, (int(lm.steps), int(adam.steps))


def test_network_learns_a_dynamics_to_innovation_map():
    X = jax.random.normal(jax.random.PRNGKey(1), (300, 9))
    Y = jnp.stack([0.5 * jnp.sin(X[:, 0]) + 0.2 * X[:, 3], 0.1 * X[:, 1] * X[:, 2], jnp.tanh(X[:, 5])], axis=1)
    net = Network(9, 3, widths=(12, 12), key=jax.random.PRNGKey(0))  # the report's 9 inputs, a smaller network
    fit = jax.jit(lambda n: fit_network(n, X[:200], Y[:200], max_steps=40))(net)
    held_out = jnp.mean((jax.vmap(fit.params)(X[200:]) - Y[200:]) ** 2)
    baseline = jnp.mean((Y[200:] - Y[:200].mean(axis=0)) ** 2)
    assert float(held_out) < 0.05 * float(baseline)


def _nn_problem(T=48, every=4):
    _, y = simulate(jax.random.PRNGKey(7), T)
    mask = np.zeros(T, bool)
    mask[every - 1::every] = True
    aid_epochs = np.zeros(T, bool)
    aid_epochs[every - 1::every] = True
    mask[24:36] = False  # an outage: the network stands in at its three fix epochs
    aid = jn.InnovationNetwork(Network(4, 2, widths=(6,), key=jax.random.PRNGKey(3)),
                               lambda x, x_last: jnp.concatenate([x, x - x_last]), buffer=8, min_pairs=3, train_steps=5)
    return y, mask, aid_epochs, aid


def test_nn_aided_filter_is_causal_and_stands_in_during_the_outage():
    y, mask, aid_epochs, aid = _nn_problem()
    cm = jn.CovarianceMatching(window=3)
    res, sm = jn.nn_aeks(walk(Q=Q_TRUE / 20), PRIOR, y, aid=aid, aid_epochs=aid_epochs, adaptive=cm, mask=mask)
    stood_in = np.flatnonzero(np.any(np.asarray(res.predicted) != 0, axis=1))
    np.testing.assert_array_equal(stood_in, [27, 31, 35])
    t = 30
    later = np.asarray(y).copy()
    later[t:] += 5.0
    res2, _ = jn.nn_aeks(walk(Q=Q_TRUE / 20), PRIOR, later, aid=aid, aid_epochs=aid_epochs, adaptive=cm, mask=mask)
    np.testing.assert_array_equal(res2.filter.mean[:t], res.filter.mean[:t])
    np.testing.assert_array_equal(res2.filter.Q[:t], res.filter.Q[:t])
    np.testing.assert_array_equal(res2.predicted[:t + 1], res.predicted[:t + 1])  # step 31 comes after t
    assert sm.mean.shape == (48, 2)


def test_the_networks_innovations_reach_q():
    """With a 3-entry window, the Q in force after the outage's last stand-in (step 35) is made of
    the network's three predicted innovations alone: K Ĉ Kᵀ over the 4 steps since the previous
    entry, K = P⁻ (P⁻ + R)⁻¹ from that step's prediction. It fails if a stand-in is dropped before
    the window, and differs from the run without stand-ins."""
    y, mask, aid_epochs, aid = _nn_problem()
    cm = jn.CovarianceMatching(window=3)
    res = jn.nn_adaptive_filter(walk(Q=Q_TRUE / 20), PRIOR, y, method=jn.Extended(), aid=aid, aid_epochs=aid_epochs,
                                adaptive=cm, mask=mask)
    v = np.asarray(res.predicted)[[27, 31, 35]]
    assert np.all(np.abs(v) > 1e-3)  # the network did stand in
    C_hat = v.T @ v / 3
    P = np.asarray(res.pred_cov[35])
    K = P @ np.linalg.inv(P + R_TRUE)
    np.testing.assert_allclose(res.Q[35], K @ C_hat @ K.T / 4, rtol=1e-10, atol=1e-14)
    alone = jn.nn_adaptive_filter(walk(Q=Q_TRUE / 20), PRIOR, y, method=jn.Extended(), aid=aid,
                                  aid_epochs=np.zeros(48, bool), adaptive=cm, mask=mask)
    assert not np.allclose(alone.Q[35], res.Q[35])
    # the default adaptation takes the stand-ins too (without conditioning on them), and the
    # result reads like aeks's: filt.mean, filt.Q
    filt, smooth = jn.nn_aeks(walk(Q=Q_TRUE / 20), PRIOR, y, aid=aid, aid_epochs=aid_epochs, mask=mask)
    assert filt.mean.shape == filt.filter.mean.shape == smooth.mean.shape == (48, 2)
    assert np.all(np.isfinite(np.asarray(filt.Q))) and not np.allclose(filt.Q[-1], Q_TRUE / 20)


def test_a_buffer_handed_over_is_the_one_pushing_its_pairs_builds():
    from jaxnav.filters.nn_adaptive import Pairs

    X, Y = jax.random.normal(jax.random.PRNGKey(0), (7, 4)), jax.random.normal(jax.random.PRNGKey(1), (7, 2))
    pushed = Pairs(jnp.zeros((5, 4)), jnp.zeros((5, 2)), jnp.zeros((5, 2)), jnp.int32(0), jnp.int32(0))
    for x, y in zip(X, Y):
        pushed = pushed.push(x, y, jnp.ones(2))
    for a, b in zip(jax.tree.leaves(Pairs.of(X, Y, buffer=5)), jax.tree.leaves(pushed)):
        np.testing.assert_array_equal(a, b)  # the last five, wrapped round as the ring holds them


def test_a_network_handed_pairs_stands_in_before_the_first_fix():
    """Aid epochs before any fix: an empty buffer leaves Q to the plain rule there; a buffer of
    min_pairs pairs from elsewhere lets the network stand in at once; a wrong-sized one is refused."""
    from jaxnav.filters.nn_adaptive import Pairs

    y, mask, aid_epochs, aid = _nn_problem()
    mask[:12] = False  # no fix before step 12; aid epochs at 3, 7, 11
    cm = jn.CovarianceMatching(window=3)
    X = jax.random.normal(jax.random.PRNGKey(2), (6, 4))
    Y = 0.3 * jnp.tanh(X[:, :2])
    handed = jn.InnovationNetwork(aid.network, aid.features, buffer=8, min_pairs=3, train_steps=5,
                                  pairs=Pairs.of(X, Y, buffer=8))
    run = lambda a: jn.nn_adaptive_filter(walk(Q=Q_TRUE / 20), PRIOR, y, method=jn.Extended(), aid=a,  # noqa: E731
                                          aid_epochs=aid_epochs, adaptive=cm, mask=mask)
    assert not np.any(np.asarray(run(aid).predicted)[:12])
    assert np.all(np.any(np.asarray(run(handed).predicted)[[3, 7, 11]] != 0, axis=1))
    wrong = jn.InnovationNetwork(aid.network, aid.features, buffer=8, min_pairs=3, pairs=Pairs.of(X, Y, buffer=6))
    with pytest.raises(ValueError, match="aid.pairs"):
        run(wrong)


def test_nn_aided_filter_without_aid_epochs_is_the_adaptive_filter():
    y, mask, _, aid = _nn_problem()
    cm = jn.CovarianceMatching(window=3)
    res = jn.nn_adaptive_filter(walk(), PRIOR, y, method=jn.Unscented(), aid=aid, aid_epochs=np.zeros(48, bool),
                                adaptive=cm, mask=mask)
    plain = jn.aukf(walk(), PRIOR, y, adaptive=cm, mask=mask)
    np.testing.assert_allclose(res.filter.mean, plain.mean, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(res.filter.Q, plain.Q, rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match="aid_epochs"):
        jn.nn_aeks(walk(), PRIOR, y, aid=aid, aid_epochs=np.zeros(5, bool))


def test_adaptive_ekf_on_the_21_state_ins():
    from jaxnav.nav.imu import GRADES, corrupt
    from jaxnav.nav.ins_model import InsModel, dynamics_features, ins_inputs, pack, prior_cov
    from jaxnav.nav.mechanization import NavState
    from jaxnav.sim import scenarios

    sc = scenarios.static(duration=10.0, rate=20.0)
    tr, g = sc.truth, GRADES["HG1700"]
    meas, _ = corrupt(jax.random.PRNGKey(0), sc.imu, g)
    T, K = 200, 20
    model = InsModel(jnp.stack([tr.lat[0], tr.lon[0], tr.h[0]]), g.vrw, g.arw)
    us = ins_inputs(meas.dv[:T], meas.dtheta[:T], meas.dt[:T], jnp.full((T, 3), 0.02))
    x0 = pack(NavState(tr.lat[0], tr.lon[0], tr.h[0], tr.v_ned[0], tr.q_nb[0]), jnp.zeros(12))
    prior = jn.Gaussian(x0, prior_cov(g, 0.02, 0.01, 1e-3))
    ys = 0.02 * jax.random.normal(jax.random.PRNGKey(1), (T, 3))  # a static antenna at the origin
    mask = np.zeros(T, bool)
    mask[K - 1::K] = True
    noisy = tuple([False] * 3 + [True] * 6 + [False] * 12)  # where the INS model has process noise
    cm = jn.CovarianceMatching(window=5, q_mask=noisy)
    res = jn.aekf(model, prior, ys, adaptive=cm, us=us, mask=mask, save_every=K)
    assert res.Q.shape == (10, 21, 21) and res.R.shape == (10, 3, 3)
    per_step = np.asarray(model.transition_cov(x0, jax.tree.map(lambda a: a[0], us)))
    np.testing.assert_array_equal(res.Q[:4], np.broadcast_to(per_step, (4, 21, 21)))  # the model's until the window fills
    Q = np.asarray(res.Q[-1])
    assert np.linalg.eigvalsh(Q).min() > -1e-18 and np.all(Q[:3] == 0) and np.all(Q[9:] == 0)
    assert not np.allclose(Q, per_step)  # adapted once it filled
    assert np.all(np.isfinite(res.mean)) and np.all(np.isfinite(res.cov))
    f = dynamics_features(res.mean[5], res.mean[4])
    assert f.shape == (9,) and np.all(np.abs(np.asarray(f[6:])) <= np.pi)


def test_cart_lab_schedule():
    from jaxnav.experiments import cart_lab as C

    for every, skipped, curved in ((2, 14, 6), (3, 18, 9)):  # the report's comparison counts (§4.2.1)
        s = C.prepare(C.CartLabConfig(grade="HG1900", every=every))
        marks, fix, aid = np.asarray(s.marks), np.asarray(s.fix_mask), np.asarray(s.aid_mask)
        assert marks.shape == (28,) and np.all(np.diff(marks) == s.K) and s.T == 27 * s.K
        assert abs(s.K * 0.01 - 4.0) < 0.1  # about 4 s between marks
        assert not np.any(fix & aid) and np.all(((np.flatnonzero(fix | aid) + 1) % s.K) == 0)  # at block ends
        assert int(fix.sum()) == 27 // every and int(aid.sum()) == skipped == int(np.asarray(s.scored).sum())
        assert int((np.asarray(s.curved) & np.asarray(s.scored)).sum()) == curved
        assert s.fixes == int(fix.sum())
    assert s.noise_mask == tuple([False] * 3 + [True] * 6 + [False] * 12)
    with pytest.raises(ValueError, match="every"):
        C.CartLabConfig(every=1)
    with pytest.raises(ValueError, match="also_adapt"):
        C.CartLabConfig(also_adapt=("scales",))
    names = C.entries(C.CartLabConfig(methods=("EKS", "AEKS", "NN-AEKS"), also_adapt=("all", "scale", "noise")))
    assert list(names) == ["EKS", "AEKS", "NN-AEKS", "AEKS [all]", "AEKS [scale]"]
    with pytest.raises(ValueError, match="max_sigma"):
        jn.InnovationNetwork(Network(key=jax.random.PRNGKey(0)), lambda x, y: x, max_sigma=0.0)


def test_cart_lab_scores():
    """The report's pooled 3-D std against a direct computation, and the jackknife against the
    closed form it must reproduce for a mean (s/√n)."""
    from jaxnav.core.metrics import jackknife_se
    from jaxnav.experiments import cart_lab as C

    rng = np.random.default_rng(0)
    err = rng.normal(0.0, [0.01, 0.02, 0.03], (5, 27, 3)) + [0.05, 0.0, 0.0]
    sel = np.arange(27) % 3 == 0
    pooled = err[:, sel].reshape(-1, 3)
    got = C.scores(err, sel)
    np.testing.assert_allclose(got["std"], np.sqrt(np.sum(np.var(pooled, axis=0))), rtol=1e-12)
    np.testing.assert_allclose(got["rms"], np.sqrt(np.mean(np.sum(pooled**2, axis=1))), rtol=1e-12)
    assert got["rms"] > got["std"]  # the mean error counts in the RMS, not in the std
    x = rng.normal(size=7)
    np.testing.assert_allclose(jackknife_se(lambda idx: x[idx].mean(), 7), x.std(ddof=1) / np.sqrt(7), rtol=1e-12)
    assert np.isnan(jackknife_se(lambda idx: x[idx].mean(), 2))


def test_r_estimate_on_a_constant_velocity_target():
    """Off the random walk: a constant-velocity target (F ≠ I, the velocity unobserved), R started
    10x too large, the true Q given: R̂ converges to the true R (run-averaged, within 15 %) and
    never falls below the floor on the way."""
    F = np.array([[1.0, 1.0], [0.0, 1.0]])
    Q = 0.1 * np.array([[1 / 3, 1 / 2], [1 / 2, 1.0]])  # white acceleration, dt = 1 s
    T, n_runs = 600, 16

    def run(key):
        k1, k2 = jax.random.split(key)
        w = jax.random.normal(k1, (T, 2)) @ np.linalg.cholesky(Q).T
        x = jax.lax.scan(lambda x, wk: (F @ x + wk, F @ x + wk), jnp.zeros(2), w)[1]
        return x[:, :1] + jax.random.normal(k2, (T, 1))

    y = jax.vmap(run)(jax.random.split(jax.random.PRNGKey(5), n_runs))
    model = jn.GaussianSSM(lambda x: F @ x, lambda x: x[:1], Q, 10.0 * np.eye(1))
    cm = jn.CovarianceMatching(window=200, adapt="R")
    res = jax.vmap(lambda ys: jn.aekf(model, jn.Gaussian(np.zeros(2), np.eye(2)), ys, adaptive=cm))(y)
    R = np.asarray(res.R)[..., 0, 0]
    assert R.min() >= 0.1 - 1e-12
    np.testing.assert_allclose(R[:, -1].mean(), 1.0, rtol=0.15)


def test_network_threshold_is_over_the_filled_slots_and_reported_per_fix():
    """With 2 of 10 buffer slots filled, the loss is the error over those 2 (it was averaged
    over all 10, 5x too small); ``reached`` says per fix whether the threshold was met, and with
    a threshold the network stands in only after a fit that reached it."""
    net = Network(1, 1, widths=(3,), key=jax.random.PRNGKey(0))
    X, Y = jnp.zeros((10, 1)), jnp.zeros((10, 1)).at[:2].set(3.0)
    W = jnp.zeros((10, 1)).at[:2].set(1.0)
    fit = fit_network(net, X, Y, W, max_steps=0)
    direct = float(jnp.mean((jax.vmap(net)(X[:2]) - Y[:2]) ** 2))
    np.testing.assert_allclose(fit.loss, direct, rtol=1e-12)
    assert not bool(fit.reached) and bool(fit_network(net, X, Y, W, max_steps=0, tol=2 * direct).reached)
    y, mask, aid_epochs, aid = _nn_problem()
    cm = jn.CovarianceMatching(window=3)
    run = lambda tol: jn.nn_adaptive_filter(walk(Q=Q_TRUE / 20), PRIOR, y, method=jn.Extended(),  # noqa: E731
                                            aid=eqx.tree_at(lambda a: a.tol, aid, tol), aid_epochs=aid_epochs,
                                            adaptive=cm, mask=mask)
    unreachable, loose = run(1e-12), run(1e3)
    fixes = np.flatnonzero(np.asarray(mask))
    assert not np.any(np.asarray(unreachable.reached)) and np.all(np.asarray(loose.reached)[fixes])
    assert np.all(np.asarray(unreachable.predicted) == 0)  # never reached: never stands in
    assert np.any(np.asarray(loose.predicted) != 0)
    with pytest.raises(ValueError, match="slope"):
        Network(1, 1, key=jax.random.PRNGKey(0), slope=0.0)
    steep = Network(1, 1, widths=(3,), key=jax.random.PRNGKey(0), slope=4.0)
    x = jnp.ones(1)
    np.testing.assert_allclose(steep(x), steep.layers[1](jax.nn.sigmoid(4.0 * steep.layers[0](x))), rtol=1e-12)


def test_network_features_may_see_the_controls():
    y, mask, aid_epochs, aid = _nn_problem()
    us = jnp.arange(48.0)[:, None]
    def with_features(f):
        return jn.InnovationNetwork(aid.network, f, buffer=8, min_pairs=3, train_steps=5)

    seen = with_features(lambda x, x_last, u: jnp.concatenate([x, x - x_last + 0 * u]))
    model = _ControlledWalk()
    a = jn.nn_adaptive_filter(model, PRIOR, y, method=jn.Extended(), aid=aid, aid_epochs=aid_epochs, us=us,
                              adaptive=jn.CovarianceMatching(window=3), mask=mask)
    b = jn.nn_adaptive_filter(model, PRIOR, y, method=jn.Extended(), aid=seen, aid_epochs=aid_epochs, us=us,
                              adaptive=jn.CovarianceMatching(window=3), mask=mask)
    np.testing.assert_allclose(a.mean, b.mean, rtol=1e-12, atol=1e-12)  # u entered with weight 0: same
    shifted = with_features(lambda x, x_last, u: jnp.concatenate([x, x - x_last]) + u[0])
    c = jn.nn_adaptive_filter(model, PRIOR, y, method=jn.Extended(), aid=shifted, aid_epochs=aid_epochs, us=us,
                              adaptive=jn.CovarianceMatching(window=3), mask=mask)
    assert not np.allclose(np.asarray(c.predicted), np.asarray(a.predicted))  # and with weight, it matters


class _ControlledWalk(jn.StateSpaceModel):
    """The random walk with a (T, 1) control that does not move it."""

    def transition(self, x, u):
        return x

    def transition_cov(self, x, u):
        return jnp.asarray(Q_TRUE / 20)

    def observation(self, x, u):
        return x

    def observation_cov(self, x, u):
        return jnp.asarray(R_TRUE)
