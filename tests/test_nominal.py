"""The open-loop (linearized) Kalman filter, jaxnav.core.nominal: exact on linear models from any
nominal; on a nonlinear, partly observed model equal to a NumPy linearized KF with
finite-difference Jacobians; on the INS, the study's open-loop reading of the report's EKF."""

import jax
import jax.numpy as jnp
import numpy as np
from scipy import stats

import jaxnav as jn
from jaxnav.core.nominal import AboutNominal, nominal_inputs
from jaxnav.experiments import ins_study as S
from models import lorenz96_step
from reference import kalman_filter, linearized_kalman_filter, random_linear_model


def test_linear_model_is_the_kalman_filter_about_any_nominal():
    A, B, H, Q, R, m0, P0, ys, us, mask = random_linear_model(np.random.default_rng(0), 4, 2, 2, 25)
    model = jn.GaussianSSM(f=lambda x, u: A @ x + B @ u, h=lambda x: H @ x, Q=Q, R=R)
    ref_m, ref_P, ref_ll = kalman_filter(A, B, H, Q, R, m0, P0, ys, us, mask)
    about = nominal_inputs(model, jnp.asarray(m0 + 3.0), jnp.asarray(us))  # a nominal far from the prior
    res = jn.ekf(AboutNominal(model), jn.Gaussian(m0, P0), ys, us=about, mask=mask)
    np.testing.assert_allclose(res.mean, ref_m, atol=1e-10, rtol=0)
    np.testing.assert_allclose(res.cov, ref_P, atol=1e-10, rtol=0)
    np.testing.assert_allclose(res.log_likelihood, ref_ll, atol=1e-9, rtol=0)


def test_nonlinear_model_matches_a_finite_difference_linearized_filter():
    """Lorenz-96 with its forcing as the control, every second state observed through a mild
    quadratic: the filter about the free trajectory from the prior mean is a different filter
    from the EKF (which follows the estimate), and equals the NumPy one to finite-difference
    accuracy."""
    n, T = 6, 40
    rng = np.random.default_rng(1)
    f = lambda x, u: lorenz96_step(x, forcing=8.0 + u)  # noqa: E731
    h = lambda x: x[::2] + 0.05 * x[::2] ** 2  # noqa: E731
    Q, R = 0.05 * np.eye(n), 0.5 * np.eye(n // 2)
    model = jn.GaussianSSM(f=f, h=h, Q=Q, R=R)
    m0, P0 = 8.0 + rng.normal(size=n), 0.3 * np.eye(n)
    us = 0.5 * rng.normal(size=T)
    x, ys = m0 + rng.normal(size=n) * 0.5, []
    for k in range(T):
        x = np.asarray(f(x, us[k])) + np.sqrt(0.05) * rng.normal(size=n)
        ys.append(np.asarray(h(x)) + np.sqrt(0.5) * rng.normal(size=n // 2))
    ys, mask = np.array(ys), rng.random(T) > 0.3
    ref = linearized_kalman_filter(f, h, Q, R, m0, m0, P0, ys, us, mask)
    prior = jn.Gaussian(jnp.asarray(m0), jnp.asarray(P0))
    res = jn.ekf(AboutNominal(model), prior, ys, us=nominal_inputs(model, prior.mean, jnp.asarray(us)), mask=mask)
    np.testing.assert_allclose(res.mean, ref, atol=1e-6, rtol=0)
    ekf = jn.ekf(model, prior, ys, us=jnp.asarray(us), mask=mask)
    assert np.abs(np.asarray(ekf.mean) - ref).max() > 1e-2  # the check can fail: the EKF is another filter


def test_open_loop_reading_of_the_report_ekf_on_the_ins():
    """At 1 s fixes on a short meander the free solution stays close enough for the error model:
    the open-loop filter lands within 1 % of jaxnav's (closed-loop) EKF and its NEES stays in
    the chi-square band of 21 states over the fixes."""
    cfg = S.StudyConfig(scenario_kwargs=dict(turns=1, straight=5.0), filters=("EKF", S.OPEN_LOOP))
    st = S.prepare(cfg)
    prior, ys, us, sensor = S.simulate_run(jax.random.PRNGKey(3), st)
    out = {name: S.run_filter(st, cfg.method(name), prior, ys, us) for name in cfg.filters}
    err = {name: np.asarray(S.pre_update_errors(st, r)) for name, r in out.items()}
    np.testing.assert_allclose(np.sqrt(np.mean(err[S.OPEN_LOOP] ** 2)), np.sqrt(np.mean(err["EKF"] ** 2)), rtol=0.01)
    ne = np.asarray(S.nees(st, out[S.OPEN_LOOP], sensor))
    J = ne.shape[0]
    lo, hi = stats.chi2.ppf([0.005, 0.995], 21 * J) / J
    assert lo < ne.sum() / J < hi, (ne.mean(), lo, hi)


def test_bad_nominal_inputs_are_refused_before_tracing():
    """Each bad argument is named before anything is traced, never a silent NaN nominal."""
    import pytest

    A, B, H, Q, R, m0, P0, ys, us, mask = random_linear_model(np.random.default_rng(0), 4, 2, 2, 25)
    model = jn.GaussianSSM(f=lambda x, u: A @ x + B @ u, h=lambda x: H @ x, Q=Q, R=R)
    x0, us = jnp.asarray(m0), jnp.asarray(us)
    cases = [
        (x0[None], us, "x0 must have shape"),
        (x0.at[2].set(jnp.nan), us, "x0 has non-finite entries at \\[2\\]"),
        (x0 + 1j, us, "x0 is complex"),
        (x0, None, "us must hold the controls"),
        (x0, us[:0], "us must hold the controls"),
        (x0, us.at[7, 1].set(jnp.inf), "us contains non-finite values at steps 7"),
        (x0, {"a": us, "b": us[:-1]}, "leading axis T=25"),
        (x0[:3], us, "model.transition failed on"),
    ]
    for x, u, message in cases:
        with pytest.raises((ValueError, TypeError), match=message):
            nominal_inputs(model, x, u)
    # A transition that changes the state's size is named too.
    grows = jn.GaussianSSM(f=lambda x, u: jnp.concatenate([x, u]), h=lambda x: H @ x[:4], Q=Q, R=R)
    with pytest.raises(ValueError, match="maps x0 of shape \\(4,\\) to shape \\(6,\\)"):
        nominal_inputs(grows, x0, us)
    assert nominal_inputs(model, x0, us).nominal.shape == (25, 4)  # the good call still runs
