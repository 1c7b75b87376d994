"""Bad input to the filters, particle filters, smoothers and sigma-point rules: a clear error
naming the argument before any tracing, or a documented result; a run that goes bad inside
raises NonFiniteError naming the step. Model: 2-state constant velocity, position observed."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav as jn

F = np.array([[1.0, 1.0], [0.0, 1.0]])
YS = np.random.default_rng(0).normal(size=(12, 1))
PRIOR = jn.Gaussian(np.zeros(2), np.eye(2))
KEY = jax.random.PRNGKey(0)


def cv(Q=None, R=None, f=None):
    return jn.GaussianSSM(f or (lambda x: F @ x), lambda x: x[:1], 0.1 * np.eye(2) if Q is None else Q,
                          np.eye(1) if R is None else R)


GAUSSIAN = {"ekf": jn.ekf, "ukf": jn.ukf, "aekf": jn.aekf}
PARTICLE = {"bootstrap_pf": lambda m, p, y, **k: jn.bootstrap_pf(m, p, y, key=KEY, num_particles=16, **k),
            "upf": lambda m, p, y, **k: jn.upf(m, p, y, key=KEY, num_particles=4, **k)}
EVERY = {**GAUSSIAN, **PARTICLE}

BAD_MODELS = [  # (case, model, prior, error class, message)
    ("Q indefinite", cv(Q=np.diag([0.1, -0.5])), PRIOR, ValueError, r"transition_cov \(Q\).*not positive semidefinite"),
    ("Q NaN", cv(Q=np.array([[np.nan, 0], [0, 1.0]])), PRIOR, ValueError, r"\(Q\).*non-finite"),
    ("Q asymmetric", cv(Q=np.array([[1.0, 0.5], [0.0, 1.0]])), PRIOR, ValueError, r"\(Q\).*not symmetric"),
    ("Q wrong shape", cv(Q=np.eye(3)), PRIOR, ValueError, r"transition_cov returns shape \(3, 3\).*Q"),
    ("R negative", cv(R=-np.eye(1)), PRIOR, ValueError, r"observation_cov \(R\).*not positive semidefinite"),
    ("R wrong shape", cv(R=np.eye(2)), PRIOR, ValueError, r"observation_cov returns shape \(2, 2\)"),
    ("prior indefinite", cv(), jn.Gaussian(np.zeros(2), np.array([[1.0, 2.0], [2.0, 1.0]])), ValueError,
     r"prior.cov is not positive semidefinite.*-1"),
    ("prior wrong dimension", cv(), jn.Gaussian(np.zeros(3), np.eye(3)), ValueError,
     r"model.transition failed on prior.mean of shape \(3,\)"),
    ("prior complex", cv(), jn.Gaussian(np.zeros(2) + 0j, np.eye(2)), TypeError, r"prior.mean is complex"),
    ("prior NaN", cv(), jn.Gaussian(np.array([0.0, np.nan]), np.eye(2)), ValueError, r"prior.mean contains non-finite"),
    ("prior not a Gaussian", cv(), (np.zeros(2), np.eye(2)), TypeError, r"prior must be a jaxnav.Gaussian"),
]


@pytest.mark.parametrize("name", list(EVERY))
@pytest.mark.parametrize("case", BAD_MODELS, ids=[c[0] for c in BAD_MODELS])
def test_bad_models_and_priors_are_refused_before_tracing(name, case):
    _, model, prior, err, msg = case
    with pytest.raises(err, match=msg):
        EVERY[name](model, prior, YS)


@pytest.mark.parametrize("name", list(EVERY))
def test_bad_measurements(name):
    with pytest.raises(TypeError, match="ys is complex"):
        EVERY[name](cv(), PRIOR, YS + 1j)
    with pytest.raises(ValueError, match="ys must have shape"):
        EVERY[name](cv(), PRIOR, YS[:, 0])
    with pytest.raises(ValueError, match="ys is empty"):
        EVERY[name](cv(), PRIOR, YS[:0])
    with pytest.raises(TypeError, match="ys must be a numeric array"):
        EVERY[name](cv(), PRIOR, np.full((12, 1), "a"))


def test_mixed_and_integer_dtypes_run_in_the_widest_float():
    """One floating dtype per call: a float32 (or integer) prior with float64 data is promoted
    and gives the float64 result, instead of a scan carry-type error."""
    ref = jn.ekf(cv(), PRIOR, YS)
    for prior in (jn.Gaussian(np.zeros(2, np.float32), np.eye(2, dtype=np.float32)),
                  jn.Gaussian(np.zeros(2, int), np.eye(2, dtype=int))):
        res = jn.ekf(cv(), prior, YS)
        assert res.mean.dtype == jnp.float64
        np.testing.assert_allclose(res.mean, ref.mean, rtol=1e-12)


def test_sigma_point_rules_refuse_unusable_spreads():
    for kw, msg in (({"alpha": 0.0}, "alpha must be > 0"), ({"alpha": np.nan}, "alpha must be a finite"),
                    ({"alpha": np.inf}, "alpha must be a finite"), ({"kappa": np.nan}, "kappa must be a finite"),
                    ({"beta": np.inf}, "beta must be a finite"), ({"alpha": -0.5}, "alpha must be > 0")):
        with pytest.raises(ValueError, match=msg):
            jn.ScaledSigmaPoints(**kw)
    for run in (lambda: jn.ukf(cv(), PRIOR, YS, sigma_points=0.5),
                lambda: jn.upf(cv(), PRIOR, YS, key=KEY, num_particles=4, sigma_points=0.5)):
        with pytest.raises(TypeError, match="sigma_points must be a SigmaPointRule"):
            run()
    rule = jn.ScaledSigmaPoints(alpha=1.0, kappa=-5.0)  # n + κ ≤ 0 needs n: refused when a filter starts
    for run in (lambda: jn.ukf(cv(), PRIOR, YS, sigma_points=rule),
                lambda: jn.upf(cv(), PRIOR, YS, key=KEY, num_particles=4, sigma_points=rule)):
        with pytest.raises(ValueError, match=r"n \+ kappa must be > 0.*n=2, kappa=-5"):
            run()
    # Traced values pass the construction check (α tuned by gradient descent: test_learn).
    assert jax.jit(lambda a: jn.ScaledSigmaPoints(alpha=a).weights(2)[0])(0.5).shape == (5,)


@pytest.mark.parametrize("name", list(PARTICLE))
def test_particle_filter_arguments(name):
    pf = PARTICLE[name]
    for ess in (np.nan, -1.0, 2.0, np.inf):
        with pytest.raises(ValueError, match=r"ess_threshold must be a real number in \[0.0, 1.0\]"):
            pf(cv(), PRIOR, YS, ess_threshold=ess)
    for key, err in ((3, TypeError), ([0, 1], TypeError), (np.zeros(2), TypeError),
                     (jax.random.split(KEY, 3), ValueError)):
        with pytest.raises(err, match="key must be"):
            jn.bootstrap_pf(cv(), PRIOR, YS, key=key, num_particles=8)
    for n in (True, 0, -3, 2.5):
        with pytest.raises(ValueError, match="num_particles must be a positive integer"):
            jn.bootstrap_pf(cv(), PRIOR, YS, key=KEY, num_particles=n)


def test_particle_count_of_any_integer_type():
    res = jn.bootstrap_pf(cv(), PRIOR, YS, key=jax.random.key(0), num_particles=np.int64(8))  # a typed key too
    assert res.ess.shape == (12,)


def test_unscented_particle_filter_needs_a_nonsingular_q():
    """Its weight evaluates the transition density: Q = 0 is refused (it ran with ESS 1 and a
    log-likelihood of −1.7e306), while the bootstrap PF and the UKF accept Q = 0."""
    with pytest.raises(ValueError, match="positive definite.*transition density|transition density.*positive definite"):
        jn.upf(cv(Q=np.zeros((2, 2))), PRIOR, YS, key=KEY, num_particles=4)
    assert np.isfinite(jn.ukf(cv(Q=np.zeros((2, 2))), PRIOR, YS).log_likelihood)


def nan_beyond(x):  # a transition that returns NaN once the state passes 0.5
    return jnp.where(x[0] > 0.5, jnp.nan, 1.0) * (F @ x)


@pytest.mark.parametrize("name", ["ekf", "bootstrap_pf"])  # the UKF shares the Gaussian filters' check
def test_nan_inside_a_run_raises_naming_the_step(name):
    ys = np.arange(12.0)[:, None]  # drives the state past 0.5
    with pytest.raises(jn.NonFiniteError, match=r"went bad at stored step \d+"):
        EVERY[name](cv(f=nan_beyond), PRIOR, ys)
    # Under the caller's jit the result comes back unchecked, and first_bad_step finds the step.
    run = jax.jit(lambda prior, y: EVERY[name](cv(f=nan_beyond), prior, y))
    res = run(PRIOR, ys)
    k = int(jn.first_bad_step(res))
    assert k >= 0 and not np.all(np.isfinite(res.mean[k]))
    assert k == 0 or np.all(np.isfinite(res.mean[:k]))
    low = jn.Gaussian(np.array([-5.0, 0.0]), 0.01 * np.eye(2))  # the state stays below 0.5
    assert int(jn.first_bad_step(run(low, np.zeros((12, 1)) - 5.0))) == -1


def test_first_bad_step_vmaps_over_runs():
    ys = np.stack([np.zeros((12, 1)) - 5.0, np.arange(12.0)[:, None]])
    low = jn.Gaussian(np.array([-5.0, 0.0]), 0.01 * np.eye(2))
    res = jax.vmap(lambda y: jn.ekf(cv(f=nan_beyond), low, y))(ys)
    k = np.asarray(jax.vmap(jn.first_bad_step)(res))
    assert k[0] == -1 and k[1] >= 0


def test_smoothers_read_save_every_from_the_result():
    """rts on a save_every=2 result used to treat the stored epochs as consecutive steps
    (means off by 0.29); now the result carries save_every and a contradicting value is refused."""
    model = jn.GaussianSSM(lambda x, u: F @ x + u, lambda x: x[:1], 0.1 * np.eye(2), np.eye(1))
    us = np.zeros((12, 2))
    mask = np.arange(12) % 2 == 1
    res = jn.ekf(model, PRIOR, YS, us=us, mask=mask, save_every=2)
    assert res.save_every == 2
    with pytest.raises(ValueError, match="made with save_every=2"):
        jn.rts(model, PRIOR, res, us=us, save_every=1)
    with pytest.raises(ValueError, match="needs the controls us"):
        jn.rts(model, PRIOR, res)
    full = jn.rts(model, PRIOR, jn.ekf(model, PRIOR, YS, us=us, mask=mask), us=us)
    blocks = jn.rts(model, PRIOR, res, us=us)  # save_every read from the result
    np.testing.assert_allclose(blocks.mean, full.mean[1::2], atol=1e-9)
    with pytest.raises(ValueError, match="save_every=2"):
        jn.two_filter_smoother(model, PRIOR, res, YS, us=us, mask=mask)
    with pytest.raises(TypeError, match="result must be a jaxnav.FilterResult"):
        jn.rts(model, PRIOR, (res.mean, res.cov), us=us)


def test_particle_smoothers_need_every_steps_cloud():
    res = jn.bootstrap_pf(cv(), PRIOR, YS, key=KEY, num_particles=8, keep_particles=True, save_every=2)
    with pytest.raises(ValueError, match="save_every=2"):
        jn.ffbs(cv(), res, key=KEY, num_samples=4)
    res = jn.bootstrap_pf(cv(), PRIOR, YS, key=KEY, num_particles=8, keep_particles=True)
    with pytest.raises(ValueError, match="num_samples must be a positive integer"):
        jn.ffbs(cv(), res, key=KEY, num_samples=0)
    with pytest.raises(TypeError, match="key must be a PRNG key"):
        jn.ffbs(cv(), res, key=1, num_samples=4)
    with pytest.raises(ValueError, match="keep_particles=True"):
        jn.lineage_mean(cv(), jn.bootstrap_pf(cv(), PRIOR, YS, key=KEY, num_particles=8))


def test_first_bad_step_on_runs_stacked_without_vmap():
    """A result of several runs stacked on a leading axis (as vmap over runs returns it) gives one
    index per run, not a broadcasting error; a mean of the wrong rank is refused by name."""
    ys = np.stack([np.zeros((12, 1)) - 5.0, np.arange(12.0)[:, None]])
    low = jn.Gaussian(np.array([-5.0, 0.0]), 0.01 * np.eye(2))
    res = jax.vmap(lambda y: jn.ekf(cv(f=nan_beyond), low, y))(ys)
    np.testing.assert_array_equal(jn.first_bad_step(res), jax.vmap(jn.first_bad_step)(res))
    assert jn.first_bad_step(jax.tree.map(lambda a: a[None], res)).shape == (1, 2)
    with pytest.raises(ValueError, match="result.mean must have shape"):
        jn.first_bad_step(jax.tree.map(lambda a: a[0, 0] if a.ndim >= 2 else a, res))


@pytest.mark.parametrize("kw, message", [
    ({"r_floor": np.ones(3)}, r"r_floor must be a scalar or one value per measurement component \(1,\)"),
    ({"r_ceiling": np.ones((2, 2))}, r"r_ceiling must be a scalar or one value per measurement component"),
    ({"q_floor": np.ones(5)}, r"q_floor must be a scalar or one value per tangent component \(2,\)"),
])
def test_adaptive_bounds_of_the_wrong_shape_name_themselves(kw, message):
    with pytest.raises(ValueError, match=message):
        jn.aekf(cv(), PRIOR, YS, adaptive=jn.CovarianceMatching(window=3, **kw))


@pytest.mark.parametrize("kw, name", [({"q_floor": np.inf}, "q_floor"), ({"r_floor": np.inf}, "r_floor"),
                                      ({"q_floor": np.nan}, "q_floor"), ({"q_ceiling": np.nan}, "q_ceiling")])
def test_adaptive_floors_must_be_finite(kw, name):
    with pytest.raises(ValueError, match=name):
        jn.CovarianceMatching(**kw)
    jn.CovarianceMatching(q_ceiling=np.inf)  # no ceiling is fine


def test_network_features_of_the_wrong_signature_say_so():
    from jaxnav.learn.network import Network

    mask = np.ones((12, 1), bool)
    net = Network(4, 1, widths=(4,), key=jax.random.PRNGKey(0))
    for features in (lambda x: jnp.concatenate([x, x]), lambda x, x_last: (x, x_last)):
        aid = jn.InnovationNetwork(net, features, buffer=4, min_pairs=2, train_steps=2)
        with pytest.raises(ValueError, match=r"aid.features must"):
            jn.nn_adaptive_filter(cv(), PRIOR, YS, method=jn.Extended(), aid=aid, aid_epochs=np.zeros(12, bool),
                                  adaptive=jn.CovarianceMatching(window=3), mask=mask)


def test_hopeless_adaptive_particle_filter_warns_with_the_likely_cause():
    """Valid settings that lose the data (the adaptive UPF on a constant-velocity model, whose
    covariance matching starves the unobserved velocity of noise) finish with finite numbers; a
    warning names the cause instead of a silent -1e12 log-likelihood."""
    rng = np.random.default_rng(1)
    x, ys = np.zeros(2), []
    for _ in range(60):
        x = F @ x + rng.normal(size=2) * np.sqrt([1e-3, 1e-2])
        ys.append(x[:1] + rng.normal(size=1))
    model = cv(Q=np.diag([1e-3, 1e-2]))
    with pytest.warns(jn.ImplausibleResultWarning, match="adaptive.q_floor") as record:
        r = jn.aupf(model, PRIOR, np.asarray(ys), key=KEY, num_particles=64,
                    adaptive=jn.CovarianceMatching(window=10, q_floor=1e-6))
    assert np.isfinite(float(r.log_likelihood)) and record[0].filename == __file__
