"""On linear-Gaussian models every Gaussian filter and smoother is exact: compare with a
textbook Kalman filter and with dense joint-Gaussian conditioning."""

import numpy as np
import pytest

import jaxnav as jn
from reference import dense_posterior, kalman_filter, random_linear_model

RULES = {
    "ekf": lambda model, prior, ys, us, mask: jn.ekf(model, prior, ys, us=us, mask=mask),
    "ukf": lambda model, prior, ys, us, mask: jn.ukf(model, prior, ys, us=us, mask=mask),
    "ukf-small-alpha": lambda model, prior, ys, us, mask: jn.ukf(
        model, prior, ys, us=us, mask=mask, sigma_points=jn.ScaledSigmaPoints(alpha=1e-2, beta=2.0, kappa=1.0)
    ),
    "ckf": lambda model, prior, ys, us, mask: jn.ukf(
        model, prior, ys, us=us, mask=mask, sigma_points=jn.CubatureSigmaPoints()
    ),
}


def build(seed, n=4, m=2, p=2, T=25):
    A, B, H, Q, R, m0, P0, ys, us, mask = random_linear_model(np.random.default_rng(seed), n, m, p, T)
    model = jn.GaussianSSM(f=lambda x, u: A @ x + B @ u, h=lambda x: H @ x, Q=Q, R=R)
    prior = jn.Gaussian(m0, P0)
    return (A, B, H, Q, R, m0, P0, ys, us, mask), model, prior


@pytest.mark.parametrize("name", list(RULES))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_filter_equals_textbook_kalman(name, seed):
    args, model, prior = build(seed)
    A, B, H, Q, R, m0, P0, ys, us, mask = args
    ref_m, ref_P, ref_ll = kalman_filter(A, B, H, Q, R, m0, P0, ys, us, mask)
    res = RULES[name](model, prior, ys, us, mask)
    np.testing.assert_allclose(res.mean, ref_m, atol=1e-10, rtol=0)
    np.testing.assert_allclose(res.cov, ref_P, atol=1e-10, rtol=0)
    np.testing.assert_allclose(res.log_likelihood, ref_ll, atol=1e-10, rtol=0)
    # Stored covariances are exactly symmetric.
    assert np.array_equal(res.cov, np.swapaxes(res.cov, 1, 2))


@pytest.mark.parametrize("alpha", [5e-4, 1e-3])
def test_report_alphas_stay_within_rounding_floor(alpha):
    """The report's smallest α: the UT mean is then a second difference with step
    sqrt(c)·σ, c = α²(n+κ), so rounding alone costs about n·eps/c. Bound that, no looser."""
    args, model, prior = build(0)
    A, B, H, Q, R, m0, P0, ys, us, mask = args
    ref_m, ref_P, ref_ll = kalman_filter(A, B, H, Q, R, m0, P0, ys, us, mask)
    res = jn.ukf(model, prior, ys, us=us, mask=mask, sigma_points=jn.ScaledSigmaPoints(alpha=alpha))
    floor = 4 * np.finfo(float).eps / (alpha**2 * 4)
    err = max(np.abs(res.mean - ref_m).max(), np.abs(res.cov - ref_P).max())
    assert err < 20 * floor, (err, floor)
    assert np.all(np.linalg.eigvalsh(res.cov) > 0)


@pytest.mark.parametrize("seed", [3, 4])
def test_log_likelihood_equals_dense_density(seed):
    args, model, prior = build(seed)
    _, _, ll = dense_posterior(*args)
    for name in ("ekf", "ukf"):
        res = RULES[name](model, prior, *args[7:])
        np.testing.assert_allclose(res.log_likelihood, ll, atol=1e-9, rtol=0)


SMOOTHERS = {
    "rts": lambda model, prior, res, ys, us, mask: jn.rts(model, prior, res, us=us),
    "urts": lambda model, prior, res, ys, us, mask: jn.urts(model, prior, res, us=us),
    "two-filter": lambda model, prior, res, ys, us, mask: jn.two_filter_smoother(model, prior, res, ys, us=us, mask=mask),
    "two-filter-unscented": lambda model, prior, res, ys, us, mask: jn.two_filter_smoother(
        model, prior, res, ys, us=us, mask=mask, method=jn.Unscented(jn.ScaledSigmaPoints())
    ),
}


@pytest.mark.parametrize("name", list(SMOOTHERS))
@pytest.mark.parametrize("seed", [5, 6])
def test_smoothers_equal_dense_posterior(name, seed):
    args, model, prior = build(seed)
    ys, us, mask = args[7:]
    ref_m, ref_P, _ = dense_posterior(*args)
    res = jn.ekf(model, prior, ys, us=us, mask=mask)
    sm = SMOOTHERS[name](model, prior, res, ys, us, mask)
    np.testing.assert_allclose(sm.mean, ref_m[1:], atol=1e-9, rtol=0)
    np.testing.assert_allclose(sm.cov, ref_P[1:], atol=1e-9, rtol=0)
    np.testing.assert_allclose(sm.initial.mean, ref_m[0], atol=1e-9, rtol=0)
    np.testing.assert_allclose(sm.initial.cov, ref_P[0], atol=1e-9, rtol=0)


def test_component_mask_equals_reduced_measurement():
    """Masking one component of y equals filtering with that row of H removed."""
    args, model, prior = build(7, m=3)
    A, B, H, Q, R, m0, P0, ys, us, _ = args
    R = np.diag(np.diag(R))  # independent components, so dropping one is well defined
    model = jn.GaussianSSM(f=lambda x, u: A @ x + B @ u, h=lambda x: H @ x, Q=Q, R=R)
    mask = np.ones(ys.shape, bool)
    mask[:, 1] = False
    keep = [0, 2]
    ref_m, ref_P, ref_ll = kalman_filter(A, B, H[keep], Q, R[np.ix_(keep, keep)], m0, P0, ys[:, keep], us,
                                         np.ones(len(ys), bool))
    for f in (jn.ekf, jn.ukf):
        res = f(model, prior, ys, us=us, mask=mask)
        np.testing.assert_allclose(res.mean, ref_m, atol=1e-10, rtol=0)
        np.testing.assert_allclose(res.cov, ref_P, atol=1e-10, rtol=0)
        np.testing.assert_allclose(res.log_likelihood, ref_ll, atol=1e-10, rtol=0)


@pytest.mark.parametrize("filt", [jn.ekf, jn.ukf])
def test_masked_steps_are_pure_prediction(filt):
    args, model, prior = build(8)
    ys, us, mask = args[7:]
    mask = mask.copy()
    mask[10:15] = False
    ys = ys.copy()
    ys[10:15] = np.nan  # placeholders where unobserved must not matter
    res = filt(model, prior, ys, us=us, mask=mask)
    for k in range(10, 15):
        np.testing.assert_array_equal(res.mean[k], res.pred_mean[k])
        np.testing.assert_array_equal(res.cov[k], res.pred_cov[k])
        assert res.log_likelihood_steps[k] == 0.0
        assert np.all(res.innovation[k] == 0.0)
    # and the prediction is the model's: m⁻_k = A m_{k-1} + B u
    A, B = args[0], args[1]
    np.testing.assert_allclose(res.pred_mean[11], A @ res.mean[10] + B @ us[11], atol=1e-12)
    assert np.all(np.isfinite(res.mean))


@pytest.mark.parametrize("filt", [jn.ekf, jn.ukf])
def test_save_every_keeps_block_ends(filt):
    args, model, prior = build(9, T=24)
    ys, us, mask = args[7:]
    full = filt(model, prior, ys, us=us, mask=mask)
    sparse = filt(model, prior, ys, us=us, mask=mask, save_every=4)
    for name in ("mean", "cov", "pred_mean", "pred_cov", "innovation", "innovation_cov"):
        np.testing.assert_array_equal(getattr(sparse, name), getattr(full, name)[3::4])
    np.testing.assert_allclose(sparse.log_likelihood_steps, full.log_likelihood_steps.reshape(6, 4).sum(1), atol=1e-12)
    np.testing.assert_allclose(sparse.log_likelihood, full.log_likelihood, atol=1e-12)
    with pytest.raises(ValueError, match="save_every=5"):
        filt(model, prior, ys, us=us, mask=mask, save_every=5)


@pytest.mark.parametrize("smoother", [jn.rts, jn.urts])
def test_block_smoother_equals_full_smoother_at_block_ends(smoother):
    """Fixes only at block ends: smoothing the stored epochs equals smoothing every step."""
    args, model, prior = build(10, T=24)
    ys, us = args[7], args[8]
    mask = np.zeros(24, bool)
    mask[3::4] = True
    filt = jn.ekf if smoother is jn.rts else jn.ukf
    full = smoother(model, prior, filt(model, prior, ys, us=us, mask=mask), us=us)
    blk = smoother(model, prior, filt(model, prior, ys, us=us, mask=mask, save_every=4), us=us, save_every=4)
    np.testing.assert_allclose(blk.mean, full.mean[3::4], atol=1e-10)
    np.testing.assert_allclose(blk.cov, full.cov[3::4], atol=1e-10)
    np.testing.assert_allclose(blk.initial.mean, full.initial.mean, atol=1e-10)
    ref_m, ref_P, _ = dense_posterior(*args[:7], ys, us, mask)
    np.testing.assert_allclose(blk.mean, ref_m[4::4], atol=1e-9)


@pytest.mark.parametrize("first_order", [False, True])
def test_held_transition_over_a_block_is_its_closed_form(first_order):
    """The report's EKF over a block of K steps of a linear model: the one-step matrix composed
    (A^K, the noise propagated step by step) or, first order, Φ = I + K (A − I) with the noise
    summed; the mean runs every step either way."""
    from jaxnav.core.held import HeldExtended
    from jaxnav.core.interval import blocks_of

    A, B, H, Q, R, m0, P0, ys, us, mask = random_linear_model(np.random.default_rng(5), 4, 2, 2, 25)
    K = 5
    model = jn.interval(jn.GaussianSSM(f=lambda x, u: A @ x + B @ u, h=lambda x: H @ x, Q=Q, R=R))
    x, P_pred, C = HeldExtended(first_order=first_order).predict(model, m0, P0, blocks_of(K, us[:K])[0])
    x_ref = m0
    for k in range(K):
        x_ref = A @ x_ref + B @ us[k]
    if first_order:
        Phi = np.eye(4) + K * (A - np.eye(4))
        P_ref = Phi @ P0 @ Phi.T + K * Q
    else:
        Phi, P_ref = np.linalg.matrix_power(A, K), P0
        for _ in range(K):
            P_ref = A @ P_ref @ A.T + Q
    np.testing.assert_allclose(x, x_ref, atol=1e-12, rtol=0)
    np.testing.assert_allclose(P_pred, P_ref, atol=1e-10, rtol=0)
    np.testing.assert_allclose(C, P0 @ Phi.T, atol=1e-10, rtol=0)
