"""The INS model: autodiff Jacobians equal the analytic psi-angle error model, and the EKF and
UKF are consistent (NEES) over Monte Carlo runs."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import linalg, stats

import jaxnav as jn
from jaxnav.core.held import BlockExtended, BlockUnscented
from jaxnav.core.model import Wrapped
from jaxnav.experiments import ins_study as S
from jaxnav.nav.attitude import quat_to_dcm


@pytest.fixture(scope="module")
def setup():
    cfg = S.StudyConfig(scenario_kwargs=dict(turns=1, straight=5.0))
    return cfg, S.prepare(cfg)


def skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def test_jacobian_matches_psi_angle_model(setup):
    cfg, st = setup
    prior, ys, us, sensor = S.simulate_run(jax.random.PRNGKey(0), st)
    k = int(np.argmax(np.asarray(st.truth.curved)))  # mid-turn: rotating body, centripetal force
    k += 30
    x = S.truth_state(st, k, sensor)
    u = jax.tree_util.tree_map(lambda a: a[k], us)
    _, _, C = jn.Extended().predict(st.model, x, jnp.eye(21), u)
    F = np.asarray(C).T  # C = P Fᵀ with P = I
    dt = float(u.dt)
    ba, ka, bg, kg = np.split(np.asarray(sensor), 4)
    f_b = (np.asarray(u.dv) / dt - ba) / (1 + ka)  # the model compensates with its own estimate
    w_b = (np.asarray(u.dtheta) / dt - bg) / (1 + kg)
    # body attitude at mid-interval: the body turns by Δθ during the step
    Cnb = np.asarray(quat_to_dcm(x[6:10])) @ linalg.expm(skew(0.5 * np.asarray(u.dtheta)))
    f_n = Cnb @ f_b
    Fc = np.zeros((21, 21))
    Fc[0:3, 3:6] = np.eye(3)                     # δṗ = δv
    Fc[3:6, 6:9] = -skew(f_n)                    # δv̇ = ψ × fⁿ
    Fc[3:6, 9:12] = -Cnb / (1 + ka)              # accelerometer bias
    Fc[3:6, 12:15] = -Cnb * (f_b / (1 + ka))     # accelerometer scale factor
    Fc[6:9, 15:18] = -Cnb / (1 + kg)             # gyro bias
    Fc[6:9, 18:21] = -Cnb * (w_b / (1 + kg))     # gyro scale factor
    Phi = linalg.expm(Fc * dt)
    # The strapdown step and exp(F_c Δt) agree to second order; they differ at third order
    # (the step's mid-interval rotation terms), at most ~g·Δt³/2 ≈ 4e-5, and by the
    # neglected Earth-rate, transport-rate, Coriolis and gravity-gradient terms (≲2e-6). The
    # first-order entries are 0.02-0.2 and the second-order ones (½ fⁿ× Δt² ≈ 2e-3) are above
    # that bound, so both orders are checked.
    np.testing.assert_allclose(F, Phi, atol=9.81 * dt**3 / 2)
    assert np.abs(F[3:6, 6:9]).max() > 0.1  # the check is not vacuous: the tilt coupling g·Δt


class _Generic(Wrapped):
    """The INS through the generic sigma-point transition (points as absolute states)."""

    def transition(self, x, u):
        return self.model.transition(x, u)


def test_small_alpha_unscented_prediction_is_not_rounding_limited(setup):
    """As α → 0 the scaled UT's mean tends to the second-order Taylor mean f(m) + ½ Σ_j L_jᵀ ∇²f L_j
    (its O(α²) rest below 1e-10 m here): computed from the Hessian by autodiff, it is an
    independent truth. Points held as absolute latitudes would round each deviation to ~1 nm,
    which the 1/α² weights lift to ~0.3 mm per step at α = 0.0005; the INS forms its points
    relative to the mean's latitude and longitude instead."""
    _, st = setup
    prior, ys, us, sensor = S.simulate_run(jax.random.PRNGKey(0), st)
    m, P, model = prior.mean, prior.cov, st.model
    u = jax.tree_util.tree_map(lambda a: a[100], us)
    fm = model.transition(m, u)
    hess = jax.hessian(lambda d: model.local(fm, model.transition(model.retract(m, d), u)))(jnp.zeros(21))
    L = jnp.linalg.cholesky(P)
    second = 0.5 * jnp.einsum("kij,ia,ja->k", hess, L, L)[:3]  # position [m]

    @jax.jit
    def moment(mod, alpha):
        return model.local(fm, jn.Unscented(jn.ScaledSigmaPoints(alpha=alpha)).predict(mod, m, P, u)[0])[:3]

    for alpha in (0.0005, 0.001, 0.15):
        np.testing.assert_allclose(moment(model, alpha), second, rtol=0, atol=1e-7)
    assert np.abs(moment(_Generic(model), 0.0005) - second).max() > 1e-5  # the check can fail
    assert np.abs(second).max() > 1e-9  # the second-order term is not vacuous


@pytest.mark.parametrize("name", ["EKF", "UKF"])
def test_nees_within_chi_square_band(setup, name):
    """50 runs, 1 s RTK fixes: the run-averaged NEES of the 21 states at each fix lies in its
    95% chi-square band at ≥ 85% of the fixes, and its overall mean is 21 within 10%."""
    cfg, st = setup
    runs = 50

    def one(key):
        prior, ys, us, sensor = S.simulate_run(key, st)
        r = S.run_filter(st, cfg.method(name), prior, ys, us)
        return S.nees(st, r, sensor)

    ne = np.asarray(jax.jit(jax.vmap(one))(jax.random.split(jax.random.PRNGKey(7), runs)))
    avg = ne.mean(axis=0)
    lo, hi = stats.chi2.ppf([0.025, 0.975], 21 * runs) / runs
    inside = (avg > lo) & (avg < hi)
    assert inside.mean() >= 0.85, (inside.mean(), avg.min(), avg.max(), lo, hi)
    assert abs(ne.mean() / 21 - 1) < 0.1, ne.mean() / 21


def test_default_block_divides_the_stored_epochs(setup):
    """`jaxnav run` picks the block: at 1 s fixes (50 steps) 10 steps; with ``smooth``, which
    stores half-way between fixes too, a divisor of 25 (it picked 10 and refused its own default)."""
    cfg, _ = setup
    assert S.block_steps(cfg) == 10
    smooth = dataclasses.replace(cfg, smooth=True)
    assert S.block_steps(smooth) == 5
    S.check_block(dataclasses.replace(smooth, block=S.block_steps(smooth)))


def test_classic_ekf_with_held_transition(setup):
    """The report's error-state EKF (transition matrix formed from the solution and held):
    held for one IMU step it is jaxnav's EKF to rounding; held over the 1 s update interval it
    equals it to first order where the interval is straight (the Jacobian barely changes), and
    departs from it through a turn, where the attitude turns under the held matrix."""
    cfg, st = setup
    prior, ys, us, _ = S.simulate_run(jax.random.PRNGKey(0), st)
    ekf = S.run_filter(st, S.FILTERS["EKF"](), prior, ys, us)
    one = S.run_filter(st, S.HeldExtended(1), prior, ys, us)
    np.testing.assert_allclose(one.mean, ekf.mean, rtol=0, atol=1e-12)
    np.testing.assert_allclose(one.pred_cov, ekf.pred_cov, rtol=0, atol=1e-14)
    held = S.run_filter(st, S.StudyConfig(hold=None).method(S.CLASSIC), prior, ys, us)  # over the update interval
    turning = np.asarray(st.truth.curved)[1:st.T + 1].reshape(-1, st.K)
    first_turn = int(np.argmax(turning.any(axis=1)))
    var = lambda r: np.trace(np.asarray(r.pred_cov)[:, :6, :6], axis1=1, axis2=2)  # noqa: E731
    rel = np.abs(var(held) / var(ekf) - 1)
    assert rel[1:first_turn].max() < 5e-3, rel[:first_turn]  # straight intervals before the first turn
    assert rel[turning.all(axis=1)].max() > 0.1, rel


@pytest.mark.parametrize("name, block", [("EKF", BlockExtended()), ("UKF", BlockUnscented())])
def test_covariance_once_per_block_agrees_with_per_step(setup, name, block):
    """BlockExtended and BlockUnscented (the mean at every IMU step, the covariance once per
    0.1 s block from the block's summed increments) against the per-step EKF and UKF through
    the meander's turn: the stored position, velocity and attitude σ agree within 1 % and the
    means within a small fraction of them."""
    cfg, st = setup
    prior, ys, us, _ = S.simulate_run(jax.random.PRNGKey(0), st)
    per = S.run_filter(st, S.FILTERS[name](), prior, ys, us)  # at the fixes (the program other tests compiled)
    blk = S.run_filter(st, block, prior, ys, us, save_every=st.K // 10)  # 10 blocks per fix
    sd = lambda cov: np.sqrt(np.diagonal(np.asarray(cov), axis1=1, axis2=2))[:, :9]  # noqa: E731
    at_fixes = slice(9, None, 10)
    np.testing.assert_allclose(sd(blk.cov[at_fixes]), sd(per.cov), rtol=0.01)
    d = jax.vmap(st.model.local)(per.mean, blk.mean[at_fixes])[:, :9]
    assert np.abs(np.asarray(d) / sd(per.cov)).max() < 0.05


def test_block_filters_in_the_study(setup):
    """StudyConfig(block=n) runs both filters on blocks of n steps, stored at the fixes (the
    same epochs as the per-step filters); a block that does not divide the fix interval, and a
    model that cannot combine its controls, are refused."""
    cfg, st = setup
    blk = S.StudyConfig(block=st.K // 2, scenario_kwargs=cfg.scenario_kwargs)
    assert isinstance(blk.method("EKF"), BlockExtended) and isinstance(blk.method("UKF"), BlockUnscented)
    prior, ys, us, _ = S.simulate_run(jax.random.PRNGKey(1), st)
    r = S.run_filter(st, blk.method("UKF"), prior, ys, us)
    assert r.mean.shape[0] == st.fix_index.shape[0]
    assert np.isfinite(np.asarray(r.cov)).all()
    with pytest.raises(ValueError, match="block=7 IMU steps must divide the 50 steps"):
        S.run_filter(st, BlockExtended(7), prior, ys, us)
    with pytest.raises(ValueError, match="block must be a positive number of IMU steps"):
        S.StudyConfig(block=0)
    from models import lorenz_model

    for method in (BlockExtended(), BlockUnscented()):
        with pytest.raises(NotImplementedError, match="GaussianSSM cannot combine"):
            method.predict(jn.interval(lorenz_model()), jnp.zeros(6), jnp.eye(6), jnp.zeros((3, 1)))


@pytest.mark.parametrize("block", [None, 10])
def test_smoothing_reduces_mid_gap_error(block):
    """RTS over the stored epochs (every half gap): half-way between 2 s fixes the smoothed
    position is much better than the free-inertial filter's, with the covariance at every IMU
    step and once per 0.2 s block (jaxnav run --smooth's default)."""
    cfg = S.StudyConfig(scenario_kwargs=dict(turns=1, straight=5.0), interval=2.0, filters=("EKF",), block=block)
    st = S.prepare(cfg)

    def one(key):
        prior, ys, us, _ = S.simulate_run(key, st)
        return S.mid_gap_errors(st, cfg.method("EKF"), prior, ys, us)

    f_err, s_err = (np.asarray(e) for e in jax.jit(jax.vmap(one))(jax.random.split(jax.random.PRNGKey(3), 8)))
    assert s_err.mean() < 0.6 * f_err.mean(), (s_err.mean(), f_err.mean())
    assert np.all(s_err.mean(axis=1) < f_err.mean(axis=1))


def test_run_worker_processes_match_one_process(tmp_path):
    """Spreading the Monte Carlo chunks over worker processes gives the same per-run results,
    and the summary statistics are those of the per-run values. (The workers load this
    process's compiled programs from a compile cache, as the command's do.)"""
    from jaxnav.core.montecarlo import enable_compile_cache

    cfg = S.StudyConfig(scenario="handheld_swing", filters=("EKF",))
    before = jax.config.jax_compilation_cache_dir
    enable_compile_cache(tmp_path)
    try:
        a = S.run(cfg, runs=4, chunk=2, progress=False)
        b = S.run(cfg, runs=4, chunk=2, progress=False, workers=2)
    finally:
        jax.config.update("jax_compilation_cache_dir", before)
    ea, eb = a["filters"]["EKF"], b["filters"]["EKF"]
    assert ea["per_run_std"] == eb["per_run_std"] and ea["mean_error_by_fix"] == eb["mean_error_by_fix"]
    assert np.isclose(ea["straight"]["std"], np.mean(ea["per_run_std"]["straight"]))
    assert len(ea["per_run_std"]["straight"]) == 4


def test_the_reports_three_part_smoother_runs_on_the_ins():
    """The two-filter smoother of eq 27 in the forward estimates' tangent spaces (the INS's
    attitude is a quaternion): on 26 s of the meander with 1 s fixes it agrees with the RTS
    smoother to 1e-4 m and, like it, quarters the filter's worst position error."""
    cfg = S.StudyConfig(scenario_kwargs=dict(turns=1, straight=5.0), interval=1.0)
    st = S.prepare(cfg)
    prior, ys, us, _ = S.simulate_run(jax.random.PRNGKey(0), st)
    mask = jnp.zeros(ys.shape[0], bool).at[st.fix_index - 1].set(True)
    f = jn.ekf(st.model, prior, ys, us=us, mask=mask)
    rts = jn.rts(st.model, prior, f, us=us)
    tfs = jn.two_filter_smoother(st.model, prior, f, ys, us=us, mask=mask)
    pos = jax.vmap(st.model.antenna_position)
    truth = jax.vmap(lambda k: st.model.antenna_position(S.truth_state(st, k)))(jnp.arange(1, st.T + 1))
    assert np.abs(np.asarray(pos(tfs.mean) - pos(rts.mean))).max() < 1e-4
    np.testing.assert_allclose(tfs.cov[:, :6, :6], rts.cov[:, :6, :6], rtol=1e-3, atol=1e-10)
    assert np.abs(np.asarray(pos(tfs.mean) - truth)).max() < 0.25 * np.abs(np.asarray(pos(f.mean) - truth)).max()
