"""The default adaptation (ScaleMatching) on models other than a random walk: a constant-velocity
target behind position fixes (F ≠ I, velocity unobserved) and a coordinated turn behind
range-bearing fixes (nonlinear, EKF and UKF), each from Q x 0.01, Q x 100, R x 10 and R x 0.1.
Truth: the NEES averaged over runs and steps 200-400 lies in the 95 % band of that statistic
for a consistent filter, χ²(n·runs)/runs (each run's time average counted once: conservative),
and the plain filter with the same wrong noise does not. The report's covariance matching fails
the constant-velocity target (the motivating bug)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

import jaxnav as jn
from jaxnav.sim.targets import constant_velocity, coordinated_turn

RUNS, T, SCORED = 16, 400, slice(200, None)


def band(n: int) -> tuple[float, float]:
    return tuple(stats.chi2.ppf([0.025, 0.975], n * RUNS) / RUNS)


CV = constant_velocity()  # dt = 1 s, PSD 0.1 m²/s³, σ = 1 m position fixes (the case)
CT = coordinated_turn()   # 1-7 km from the sensor, σ = 1 m in range and 0.1° in bearing


@pytest.fixture(scope="module")
def cv():
    xs, ys = CV.simulate(jax.random.PRNGKey(0), RUNS, T)
    return CV.prior, xs, ys


@pytest.fixture(scope="module")
def ct():
    xs, ys = CT.simulate(jax.random.PRNGKey(1), RUNS, T)
    return CT.prior, xs, ys


def averaged_nees(res, xs) -> float:
    e = xs - res.mean
    return float(jnp.einsum("rti,rtij,rtj->rt", e, jnp.linalg.inv(res.cov), e)[:, SCORED].mean())


# (Q factor, R factor, what adapts): the model given to both filters is wrong by these factors
WRONG = [(0.01, 1.0, "Q"), (100.0, 1.0, "Q"), (1.0, 10.0, "R"), (1.0, 0.1, "R")]


@pytest.mark.parametrize("q, r, adapt", WRONG)
def test_default_is_consistent_on_a_constant_velocity_target(cv, q, r, adapt):
    prior, xs, ys = cv
    model = CV.model(q, r)
    lo, hi = band(4)  # [2.74, 5.50]
    plain = averaged_nees(jax.vmap(lambda y: jn.ekf(model, prior, y))(ys), xs)
    res = jax.vmap(lambda y: jn.aekf(model, prior, y, adaptive=jn.ScaleMatching(adapt=adapt)))(ys)
    adaptive = averaged_nees(res, xs)
    assert lo < adaptive < hi, (adaptive, lo, hi)
    assert not lo < plain < hi, plain
    # the noise in force at the end over the truth: the median near 1 (the hedge adds half a
    # standard error), every run within a factor 3
    got = np.asarray(res.Q[:, -1, 2, 2] / CV.Q[2, 2] if adapt == "Q" else res.R[:, -1, 0, 0] / CV.R[0, 0])
    assert 0.8 < np.median(got) < 1.5 and np.all((got > 1 / 3) & (got < 3.0)), got


def test_reports_covariance_matching_starves_the_unobserved_velocity(cv):
    """The report's Q̂ = K Ĉ Kᵀ on the same target: velocity gets almost no noise, and the
    filter is overconfident by orders of magnitude (the issue measured 8.4e6 from Q / 100)."""
    prior, xs, ys = cv
    model = CV.model()
    res = jax.vmap(lambda y: jn.aekf(model, prior, y, adaptive=jn.CovarianceMatching()))(ys)
    assert averaged_nees(res, xs) > 1e3
    assert float(np.median(res.Q[:, -1, 2, 2])) < 0.1 * CV.Q[2, 2]


@pytest.mark.parametrize("filters", [(jn.ekf, jn.aekf), (jn.ukf, jn.aukf)], ids=["EKF", "UKF"])
@pytest.mark.parametrize("q, r, adapt", WRONG)
def test_default_is_consistent_on_a_coordinated_turn(ct, filters, q, r, adapt):
    prior, xs, ys = ct
    plain_filter, adaptive_filter = filters
    model = CT.model(q, r)
    lo, hi = band(5)  # [3.59, 6.55]
    plain = averaged_nees(jax.vmap(lambda y: plain_filter(model, prior, y))(ys), xs)
    adaptive = averaged_nees(jax.vmap(lambda y: adaptive_filter(model, prior, y,
                                                                adaptive=jn.ScaleMatching(adapt=adapt)))(ys), xs)
    assert lo < adaptive < hi, (adaptive, lo, hi)
    assert not lo < plain < hi, plain


@pytest.mark.parametrize("q, r", [(0.01, 10.0), (100.0, 0.1)])
def test_both_scales_at_once_when_the_fix_intervals_vary(cv, q, r):
    """adapt='both' from Q and R wrong together: identifiable when the fixes come at varying
    intervals (here 1 and 5 s alternately), because Q's share of S grows with the interval and
    R's does not."""
    prior, xs, ys = cv
    mask = np.repeat((np.arange(T) % 6 < 2)[:, None], 2, axis=1)
    model = CV.model(q, r)
    lo, hi = band(4)
    plain = averaged_nees(jax.vmap(lambda y: jn.ekf(model, prior, y, mask=mask))(ys), xs)
    adaptive = averaged_nees(jax.vmap(lambda y: jn.aekf(model, prior, y, mask=mask,
                                                        adaptive=jn.ScaleMatching(adapt="both")))(ys), xs)
    assert lo < adaptive < hi, (adaptive, lo, hi)
    assert not lo < plain < hi, plain


def test_scales_stay_in_bounds_and_start_after_min_entries(cv):
    prior, _, ys = cv
    for q, bounds, held in ((0.01, (0.5, 5.0), 5.0), (100.0, (0.2, 5.0), 0.2)):  # it wants 100, then 0.01
        model = CV.model(q)
        res = jn.aekf(model, prior, ys[0], adaptive=jn.ScaleMatching(min_entries=15, q_bounds=bounds))
        alpha = np.asarray(res.Q[:, 2, 2] / (q * CV.Q[2, 2]))
        np.testing.assert_allclose(alpha[:14], 1.0, rtol=1e-12)  # the model's Q until 15 entries
        assert np.all((alpha[14:] >= bounds[0] * (1 - 1e-9)) & (alpha[14:] <= bounds[1] * (1 + 1e-9)))
        assert np.mean(np.isclose(alpha[14:], held, rtol=1e-9)) > 0.5, alpha  # the bound holds it
        np.testing.assert_allclose(res.Q[:, 0, 2] / res.Q[:, 2, 2], CV.Q[0, 2] / CV.Q[2, 2], rtol=1e-10)  # Q's shape


def test_gradient_through_the_scale_matching_filter_matches_finite_differences(cv):
    prior, _, ys = cv
    y = ys[0, :40]

    def loglik(theta):
        q, r = jnp.exp(theta)
        model = CV.model(q, r)
        return jn.aekf(model, prior, y, adaptive=jn.ScaleMatching(adapt="both", min_entries=5)).log_likelihood

    theta = jnp.array([0.3, -0.2])
    g = jax.grad(loglik)(theta)
    h = 1e-5
    fd = [(loglik(theta + h * e) - loglik(theta - h * e)) / (2 * h) for e in np.eye(2)]
    np.testing.assert_allclose(g, fd, rtol=1e-5)
    assert np.all(np.isfinite(g)) and np.all(np.abs(g) > 1e-6)


def test_masked_steps_carry_the_sensitivity_through_the_dynamics(cv):
    """Fixes every 4th step: the interval's Q reaches the fix through F (G ← F G Fᵀ + Q), and
    the default stays consistent from Q / 100."""
    prior, xs, ys = cv
    mask = np.zeros(T, bool)
    mask[3::4] = True
    model = CV.model(0.01)
    res = jax.vmap(lambda y: jn.aekf(model, prior, y, mask=mask, save_every=4))(ys)
    e = xs[:, 3::4] - res.mean
    ne = float(jnp.einsum("rti,rtij,rtj->rt", e, jnp.linalg.inv(res.cov), e)[:, 50:].mean())
    lo, hi = band(4)
    assert lo < ne < hi, ne


def test_sage_husa_r_holds_and_its_q_corrects_only_along_the_gain(cv):
    """Sage-Husa with its forgetting factor (0.98) on the same target: from R x 10 and R x 0.1
    its R̂ ends near the truth and the filter in the band; from Q x 0.01 its Q correction lies
    along the gain, which puts it on the observed position (tens of times the truth) and leaves
    the velocity short, so the filter stays overconfident where ScaleMatching is in band (the
    test above); from Q x 1 it stays in the band."""
    prior, xs, ys = cv
    lo, hi = band(4)
    for r in (10.0, 0.1):
        res = jax.vmap(lambda y, r=r: jn.aekf(CV.model(1.0, r), prior, y, adaptive=jn.SageHusa(adapt="R")))(ys)
        got = np.asarray(res.R[:, -1, 0, 0] / CV.R[0, 0])
        assert lo < averaged_nees(res, xs) < hi and 0.7 < np.median(got) < 1.5, (averaged_nees(res, xs), got)
    for q, in_band in ((0.01, False), (1.0, True)):
        res = jax.vmap(lambda y, q=q: jn.aekf(CV.model(q, 1.0), prior, y, adaptive="sage-husa"))(ys)
        assert (lo < averaged_nees(res, xs) < hi) == in_band, (q, averaged_nees(res, xs))
    assert np.median(res.Q[:, -1, 0, 0] / CV.Q[0, 0]) > 2  # position gets more than its share, even from Q x 1
    # a component unobserved for the whole run keeps the model's R exactly
    mask = np.ones(ys.shape[1:], bool)
    mask[:, 1] = False
    res = jax.vmap(lambda y: jn.aekf(CV.model(1.0, 10.0), prior, y, adaptive=jn.SageHusa(adapt="R"), mask=mask))(ys)
    np.testing.assert_array_equal(res.R[:, -1, 1, 1], CV.model(1.0, 10.0).R[1, 1])
    assert np.all(res.R[:, -1, 0, 0] < 5 * CV.R[0, 0])


def test_bad_settings_name_the_argument():
    for kwargs, match in ((dict(hedge=-1.0), "hedge"), (dict(q_bounds=(0.0, 10.0)), "q_bounds"),
                          (dict(q_bounds=(0.1, np.inf)), "q_bounds"),
                          (dict(r_bounds=(2.0, 1.0)), "r_bounds"), (dict(r_bounds=(0.0, 1.0)), "r_bounds"),
                          (dict(window=0), "window"), (dict(adapt="X"), "adapt"),
                          (dict(window=5, min_entries=6), "min_entries")):
        with pytest.raises(ValueError, match=match):
            jn.ScaleMatching(**kwargs)
    with pytest.raises(ValueError, match="q_mask"):
        jn.CovarianceMatching(q_mask="noise")
    for kwargs, match in ((dict(forgetting=0.0), "forgetting"), (dict(forgetting=1.01), "forgetting"),
                          (dict(forgetting=float("nan")), "forgetting"), (dict(min_entries=0), "min_entries"),
                          (dict(adapt="QR"), "adapt"), (dict(r_floor_scale=1.0), "r_floor_scale")):
        with pytest.raises(ValueError, match=match):
            jn.SageHusa(**kwargs)
    with pytest.raises(ValueError, match="sage-husa"):  # an unknown name lists the known ones
        jn.aekf(CV.model(), CV.prior, jnp.zeros((20, 2)), adaptive="sage_husa")
    with pytest.raises(ValueError, match="min_entries"):  # a run too short for the warm-up
        jn.aekf(CV.model(), CV.prior, jnp.zeros((5, 2)), adaptive=jn.SageHusa(min_entries=10))


def test_adaptive_upf_default_recovers_from_q_100x_too_small(cv):
    """aupf with its default adaptation (no floors to choose) on the constant-velocity target
    from Q / 100, with the transition-covariance proposal: a log-likelihood near the Kalman
    filter's with the true Q (the report's covariance matching gave -1e12 here), healthy
    weights, and errors consistent with its covariance."""
    prior, xs, ys = cv
    xs, ys = xs[:4, :200], ys[:4, :200]
    keys = jax.random.split(jax.random.PRNGKey(3), 4)
    res = jax.vmap(lambda y, k: jn.aupf(CV.model(0.01), prior, y, key=k, num_particles=64,
                                        covariance="transition"))(ys, keys)
    kalman = jax.vmap(lambda y: jn.ekf(CV.model(), prior, y))(ys)
    plain = jax.vmap(lambda y: jn.ekf(CV.model(0.01), prior, y))(ys)
    # log-likelihood per step over the second half, against the Kalman filter with the true Q
    deficit = lambda r: float(np.mean(np.asarray(r.log_likelihood_steps - kalman.log_likelihood_steps)[:, 100:]))  # noqa: E731
    assert -0.6 < deficit(res) < 0.3, deficit(res)
    assert deficit(plain) < -1.0, deficit(plain)
    assert float(np.median(res.ess)) > 0.2 * 64
    e = xs[:, 100:] - res.mean[:, 100:]
    ne = float(jnp.einsum("rti,rtij,rtj->rt", e, jnp.linalg.inv(res.cov[:, 100:]), e).mean())
    assert 2.0 < ne < 8.0, ne


@pytest.mark.slow
@pytest.mark.parametrize("q, r", [(0.01, 1.0), (100.0, 1.0), (1.0, 10.0), (1.0, 0.1)])
def test_default_is_consistent_on_the_21_state_ins(q, r):
    """The simulation study's INS (HG1700, 1 s RTK fixes, a 340 s meander at 50 Hz), 16 runs,
    the model's velocity and angle random walks (Q) or the fixes' σ (R) wrong: the default's
    21-state NEES over the second half lies in its band. The plain filter's does not, except
    from R x 10, where it sits on the band's lower edge (17.94 in the benchmark's runs)."""
    import equinox as eqx

    from jaxnav.experiments import ins_study as S
    from jaxnav.experiments.metrics import nees
    from jaxnav.nav.ins_model import InsModel

    st = S.prepare(S.StudyConfig(scenario_kwargs={"turns": 3, "straight": 40.0}))
    model = InsModel(st.model.origin, np.sqrt(q) * st.grade.vrw, np.sqrt(q) * st.grade.arw)

    def one(key, adaptive):
        prior, ys, us, sensor = S.simulate_run(key, st)
        us = eqx.tree_at(lambda u: u.sigma, us, us.sigma * np.sqrt(r))
        kw = {"method": jn.Extended(), "us": us, "mask": st.step_mask, "save_every": st.K}
        res = (jn.gaussian_filter(model, prior, ys, **kw) if adaptive is None else
               jn.adaptive_filter(model, prior, ys, adaptive=adaptive, **kw))
        return nees(st, res, sensor)

    keys = jax.random.split(jax.random.PRNGKey(7), RUNS)
    lo, hi = band(21)
    score = {}
    for name, adaptive in (("plain", None), ("default", jn.ScaleMatching(adapt="Q" if r == 1.0 else "R"))):
        ne = np.asarray(jax.jit(jax.vmap(lambda k, a=adaptive: one(k, a)))(keys))
        score[name] = float(ne[:, ne.shape[1] // 2:].mean())
    assert lo < score["default"] < hi, (score, lo, hi)
    if r != 10.0:
        assert not lo < score["plain"] < hi, (score, lo, hi)
