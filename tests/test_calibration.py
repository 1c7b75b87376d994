"""The full triad error model (eqs 39-40) and the multi-position calibration (jaxnav.calib)."""

import dataclasses
import json
import math
import subprocess
import sys
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.calib import calibrate_imu, calibrate_triad, grade_sigmas, static_means, table_reference
from jaxnav.nav import earth
from jaxnav.nav import imu as I
from jaxnav.nav.ins_model import CalibratedInsModel, InsModel, ins_inputs, pack
from jaxnav.nav.mechanization import NavState
from jaxnav.sim import scenarios as S

LAT, H = 40.0 * math.pi / 180, 200.0
GRADE = dataclasses.replace(I.GRADES["HG1700-lab"], accel_misalignment=1e-3, gyro_misalignment=1e-3)
EULER, INC = S.multi_position(duration=60.0, rate=100.0, lat=40.0, h=H)


def records(key, grade, err):
    """Static accelerometer [m/s²] and gyro [rad/s] samples (26, n, 3) with the errors err."""
    keys = jax.random.split(key, 26)
    meas = jax.vmap(lambda k, dt, dv, dth: I.corrupt(k, I.Increments(dt, dv, dth), grade, errors=err)[0])(
        keys, INC.dt, INC.dv, INC.dtheta)
    dt = np.asarray(INC.dt)[..., None]
    return np.asarray(meas.dv) / dt, np.asarray(meas.dtheta) / dt


def truth(err):
    return (np.concatenate([err.accel_bias, err.accel_sf, err.accel_misalignment]),
            np.concatenate([err.gyro_bias, err.gyro_sf, err.gyro_misalignment]))


def test_corruption_then_exact_compensation_returns_the_increments():
    err = I.draw_errors(jax.random.PRNGKey(0), GRADE)
    assert np.all(np.asarray(err.accel_misalignment) != 0)
    quiet = dataclasses.replace(GRADE, vrw=0.0, arw=0.0)
    sc = S.static(duration=20.0, roll=30.0, pitch=20.0)  # gravity on every axis, so the angles couple it
    meas, _ = I.corrupt(jax.random.PRNGKey(1), sc.imu, quiet, errors=err)
    model = InsModel(jnp.zeros(3), 0.0, 0.0, misalignment=np.stack([err.accel_misalignment, err.gyro_misalignment]))
    sensor = jnp.concatenate([err.accel_bias, err.accel_sf, err.gyro_bias, err.gyro_sf])
    dv, dth = jax.vmap(lambda a, b, dt: model.compensate(sensor, a, b, dt))(meas.dv, meas.dtheta, meas.dt)
    np.testing.assert_allclose(dv, sc.imu.dv, atol=1e-12)
    np.testing.assert_allclose(dth, sc.imu.dtheta, atol=1e-12)
    # without the angles the diagonal model leaves the cross-coupling in
    diag = InsModel(jnp.zeros(3), 0.0, 0.0)
    dv2, _ = jax.vmap(lambda a, b, dt: diag.compensate(sensor, a, b, dt))(meas.dv, meas.dtheta, meas.dt)
    assert np.abs(np.asarray(dv2 - sc.imu.dv)).max() > 1e-5


def test_noise_free_calibration_recovers_every_parameter():
    err = I.draw_errors(jax.random.PRNGKey(2), GRADE)
    acc, gyr = records(jax.random.PRNGKey(3), dataclasses.replace(GRADE, vrw=0.0, arw=0.0), err)
    ta, tg = truth(err)
    g = float(earth.gravity(jnp.asarray(LAT), jnp.asarray(H)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # converged, and nothing far out
        ca = calibrate_triad(acc.mean(1), 1e-6, g, "full")
    np.testing.assert_allclose(ca.full, ta, atol=1e-9)
    assert ca.converged and ca.chi2 < 1e-6 and ca.determined.all()
    # noise-free, so even the gyro scale factors and angles, unobservable at Earth rate in real
    # data: all 9 (the σ here is nominal, so they are "determined")
    cg = calibrate_triad(gyr.mean(1), 1e-12, earth.OMEGA_IE, "full")
    np.testing.assert_allclose(cg.full[:3], tg[:3], atol=1e-13)
    np.testing.assert_allclose(cg.full[3:], tg[3:], atol=1e-8)
    assert cg.converged


def test_noisy_calibration_is_within_its_own_sigma_over_runs():
    z_a, z_g = [], []
    for run in range(30):
        err = I.draw_errors(jax.random.PRNGKey(100 + run), GRADE)
        acc, gyr = records(jax.random.PRNGKey(200 + run), GRADE, err)
        ca, cg = calibrate_imu(acc, gyr, LAT, H, grade=GRADE)
        ta, tg = truth(err)
        z_a.append((ca.full - ta) / ca.sigma)
        z_g.append((cg.value - tg[:3]) / cg.sigma)
    for z in (np.array(z_a), np.array(z_g)):
        chi2 = (z**2).mean(axis=0)  # per parameter, χ²₃₀/30: 99 % of it in [0.50, 1.70]
        assert np.all((0.45 < chi2) & (chi2 < 1.75)), chi2
        assert abs(chi2.mean() - 1) < 0.25, chi2.mean()


def test_gyro_fit_with_a_bias_near_earth_rate_runs_away_without_its_prior():
    """HG1900 gyros whose bias is 1.05 ω_e in size: the norm conditions then have no finite
    minimum (k → ∞ with ‖b‖/(1 + k) = ω_e fits them), and the 9-parameter least-squares fit
    ends percents off in k, with a warning; the MAP fit with the grade's prior keeps k within
    3 prior σ of the truth and the biases within 0.5 °/h, converged, with no runaway warning."""
    g19 = dataclasses.replace(I.GRADES["HG1900"], accel_misalignment=1e-4, gyro_misalignment=5e-5)
    _, prior = grade_sigmas(g19)
    for run in range(2):
        err = I.draw_errors(jax.random.PRNGKey(300 + run), g19)
        d = np.asarray(err.gyro_bias) / np.linalg.norm(np.asarray(err.gyro_bias))
        err = dataclasses.replace(err, gyro_bias=jnp.asarray(1.05 * earth.OMEGA_IE * d))
        _, gyr = records(jax.random.PRNGKey(400 + run), g19, err)
        _, tg = truth(err)
        mg, sg = static_means(gyr)
        with pytest.warns(UserWarning) as said:
            free = calibrate_triad(mg, sg, earth.OMEGA_IE, "full", label=f"run {run}")
        assert any(str(w.message).startswith(f"run {run}: the static data leave") for w in said)
        assert np.abs(free.full[3:6] - tg[3:6]).max() > 0.01
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            fit = calibrate_triad(mg, sg, earth.OMEGA_IE, "full", prior, label=f"run {run}")
        assert fit.map and fit.converged and np.all(np.isfinite(fit.sigma))
        assert not any("far outside" in str(w.message) for w in seen)
        assert np.all(np.abs(fit.full[3:6] - tg[3:6]) < 3 * prior[3:6])
        assert np.abs(fit.full[:3] - tg[:3]).max() < 0.5 * I.DEG_H
        assert np.all(fit.sigma[3:] <= prior[3:] * (1 + 1e-9))  # unseen parameters keep (at most) their prior σ


def test_non_convergence_and_runaways_are_flagged_by_name():
    err = I.draw_errors(jax.random.PRNGKey(8), GRADE)
    acc, _ = records(jax.random.PRNGKey(9), GRADE, err)
    g = float(earth.gravity(jnp.asarray(LAT), jnp.asarray(H)))
    with pytest.warns(UserWarning, match="run 7: the calibration did not converge in 2 Levenberg-Marquardt steps"):
        c = calibrate_triad(*static_means(acc), g, "bias", max_steps=2, label="run 7")
    assert not c.converged and "NOT converged" in c.report()
    far = acc.mean(1) * 1.3  # every norm 30 % high: only a scale factor far beyond any sensor's fits it
    with pytest.warns(UserWarning, match=r"far outside its prior \(k_x = "):
        calibrate_triad(far, 1e-4, g, "bias+scale")
    with pytest.raises(ValueError, match="prior_sigma must be 9 finite positive"):
        calibrate_triad(acc.mean(1), 1e-4, g, "full", prior_sigma=np.zeros(9))


def test_observability_report_flags_gyro_scale_factors_at_earth_rate():
    err = I.draw_errors(jax.random.PRNGKey(4), GRADE)
    acc, gyr = records(jax.random.PRNGKey(5), GRADE, err)
    with pytest.warns(UserWarning, match="undetermined .*k_x"):
        _, cg = calibrate_imu(acc, gyr, LAT, H, gyro_parameters="full", grade=GRADE)
    assert not cg.determined[3:].any()  # (at 60 s per attitude even the biases blur beside them)
    assert "k_x" in cg.report() and "NO" in cg.report()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the default (all accelerometer terms, gyro biases) is determined
        ca, cg = calibrate_imu(acc, gyr, LAT, H, grade=GRADE)
    assert ca.determined.all() and cg.determined.all()


def table_records(key, grade, err, rates):
    """Gyro samples (26, n, 3) [rad/s] on a rate table turning at rates (26,) [rad/s] about the
    local vertical, at the 26 attitudes, averaged over whole turns: the body sees the table's
    rate and Earth rate's vertical part along its own up axis (the accelerometers' direction)."""
    up = np.asarray(INC.dv).mean(1)
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    w = (np.asarray(rates) + earth.OMEGA_IE * math.sin(LAT))[:, None] * up
    dth = jnp.asarray(w[:, None, :] * np.asarray(INC.dt)[..., None])
    keys = jax.random.split(key, 26)
    meas = jax.vmap(lambda k, dt, dv, th: I.corrupt(k, I.Increments(dt, dv, th), grade, errors=err)[0])(
        keys, INC.dt, INC.dv, dth)
    return np.asarray(meas.dtheta) / np.asarray(INC.dt)[..., None]


def test_a_rate_table_makes_the_gyro_scale_factors_and_angles_observable():
    """At Earth rate a tactical gyro's scale factors and angles keep their prior σ; on a table
    turning at 30 °/s (one way, or both ways: one reference per attitude) all 9 parameters are
    determined (the scale factors and angles to a tenth of their prior σ or better), and within
    3σ of the truth drawn."""
    err = I.draw_errors(jax.random.PRNGKey(11), GRADE)
    _, tg = truth(err)
    _, prior = grade_sigmas(GRADE)
    _, static = records(jax.random.PRNGKey(12), GRADE, err)
    with pytest.warns(UserWarning, match="undetermined"):
        at_rest = calibrate_triad(*static_means(static), earth.OMEGA_IE, "full", prior)
    assert not at_rest.determined[3:].any()
    omega = 30.0 * math.pi / 180
    for rates in (np.full(26, omega), np.where(np.arange(26) % 2 == 0, omega, -omega)):
        gyr = table_records(jax.random.PRNGKey(13), GRADE, err, rates)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # converged, determined, nothing far out
            c = calibrate_triad(*static_means(gyr), table_reference(rates, LAT), "full", prior)
        assert c.converged and c.determined.all()
        assert np.all(c.sigma[3:] < 0.1 * prior[3:]), c.sigma / prior  # (the biases: ARW over 60 s each)
        z = (c.full - tg) / c.sigma
        assert np.all(np.abs(z) < 3.0), z


def test_bad_calibration_input():
    err = I.draw_errors(jax.random.PRNGKey(6), GRADE)
    acc, gyr = records(jax.random.PRNGKey(7), GRADE, err)
    with pytest.raises(ValueError, match="5 attitudes cannot determine 9 parameters"):
        calibrate_imu(acc[:5], gyr[:5], LAT, H)
    with pytest.raises(ValueError, match="attitude 2: samples contain non-finite"):
        static_means(np.where(np.arange(26)[:, None, None] == 2, np.nan, acc))
    with pytest.raises(ValueError, match="parameters must be"):
        calibrate_triad(acc.mean(1), 1e-5, 9.8, "everything")
    for bad in (np.full(25, 9.8), np.array([9.8, -1.0] * 13), np.full((26, 1), 9.8)):
        with pytest.raises(ValueError, match=r"reference must be a positive norm, or one per attitude \(26,\)"):
            calibrate_triad(acc.mean(1), 1e-5, bad, "full")
    # one face only: the scale factors and angles cannot be separated from the biases
    with pytest.warns(UserWarning, match="undetermined"):
        calibrate_triad(np.repeat(acc.mean(1)[:1], 12, axis=0), 1e-5, 9.8, "full")


def test_the_27_state_model_steps_as_the_known_angle_model():
    """CalibratedInsModel with its angle states set moves as InsModel told the same angles."""
    origin = jnp.array([0.7, -1.8, 100.0])
    sensor = jnp.concatenate([jnp.full(12, 1e-4), jnp.array([1e-3, 2e-3, -1e-3, 5e-4, 0.0, -2e-4])])
    nav = NavState(jnp.array(0.7), jnp.array(-1.8), jnp.array(100.0), jnp.array([1.0, 0.5, 0.0]),
                   jnp.array([0.9, 0.1, 0.1, jnp.sqrt(1 - 0.83)]))
    u = jax.tree_util.tree_map(lambda a: a[0], ins_inputs(jnp.array([[0.01, 0.02, -0.098]]), jnp.array([[1e-4, -2e-4, 3e-3]]),
                                                          jnp.full((1,), 0.01), jnp.full((1, 3), 0.01)))
    full = CalibratedInsModel(origin, 1e-3, 1e-4)
    known = InsModel(origin, 1e-3, 1e-4, misalignment=np.stack([sensor[12:15], sensor[15:18]]))
    x = pack(nav, sensor)
    np.testing.assert_allclose(full.transition(x, u)[:22], known.transition(x[:22], u), atol=1e-15)
    assert full.tangent_dim(x) == 27 and full.transition_cov(x, u).shape == (27, 27)


@pytest.mark.slow  # the benchmark script's --quick run, as for the other paper scripts
def test_quick_calibration_benchmark(tmp_path):
    script = Path(__file__).parents[1] / "benchmarks" / "paper_calibration.py"
    p = subprocess.run([sys.executable, str(script), "--quick", "--out", str(tmp_path)], capture_output=True, text=True,
                       timeout=600, check=False)
    assert p.returncode == 0, p.stderr[-3000:]
    assert {"paper_calibration.md", "paper_calibration.json", "fig34_35.png"} <= {f.name for f in tmp_path.iterdir()}
    res = json.loads((tmp_path / "paper_calibration.json").read_text())["HG1700-lab"]["2"]
    # every accelerometer term within reach of the σ the filter is seeded with (the internal σ
    # where larger: the drift between attitudes makes the formal one optimistic)
    z = np.asarray(res["accel_err"]) / np.maximum(res["accel_sigma"], res["accel_internal"])
    assert np.all(np.abs(z) < 4)
    assert np.asarray(res["end_errors"]).shape[1] == 7  # the seven scenarios


def test_a_subset_of_attitudes_is_the_fit_on_those_attitudes_alone():
    err = I.draw_errors(jax.random.PRNGKey(11), GRADE)
    acc, _ = records(jax.random.PRNGKey(12), GRADE, err)
    g = float(earth.gravity(jnp.asarray(LAT), jnp.asarray(H)))
    ma, sa = static_means(acc)
    prior, _ = grade_sigmas(GRADE)
    use = np.array([0, 2, 3, 5, 7, 8, 11, 13, 17, 19, 20, 23, 25])
    masked = calibrate_triad(ma, sa, g, "full", prior, attitudes=use)
    alone = calibrate_triad(ma[use], sa[use], g, "full", prior)
    np.testing.assert_allclose(masked.value, alone.value, rtol=0, atol=1e-12 * np.abs(alone.value).max())
    np.testing.assert_allclose(masked.sigma, alone.sigma, rtol=1e-9)
    assert masked.chi2 == pytest.approx(alone.chi2, rel=1e-9) and masked.attitudes == alone.attitudes == use.size
    as_mask = calibrate_triad(ma, sa, g, "full", prior, attitudes=np.isin(np.arange(26), use))
    np.testing.assert_array_equal(as_mask.value, masked.value)
    for bad in ([0, 0, 1], [30], np.ones(5, bool), [0.5, 1.5]):
        with pytest.raises(ValueError, match="attitudes must be distinct indices"):
            calibrate_triad(ma, sa, g, "full", prior, attitudes=bad)
    with pytest.raises(ValueError, match="5 attitudes cannot determine 9"):
        calibrate_triad(ma, sa, g, "full", attitudes=np.arange(5))


def test_reweighting_covers_the_errors_that_drift_between_attitudes_adds():
    """With a bias that wanders between attitudes (the HG1700's flicker), the conditions scatter
    more than their white-noise σ says: without reweighting the formal σ under-covers the
    accelerometer biases several times over, and the MAP fit, trusting them, ends with its angles
    worse than the prior knew; reweighted by the variance factor the σ covers the errors and the
    angles end inside the prior."""
    from jaxnav.nav import error_processes as E

    n = INC.dt.shape[1]
    proc = E.ErrorProcess(E.TriadProcess(bias_instability=0.3 * E.MG), E.TriadProcess())
    g = float(earth.gravity(jnp.asarray(LAT), jnp.asarray(H)))
    prior = np.array([GRADE.accel_bias] * 3 + [GRADE.accel_sf] * 3 + [1e-4] * 3)
    z = {True: [], False: []}
    angle_err = {True: [], False: []}
    for run in range(16):
        err = I.draw_errors(jax.random.PRNGKey(500 + run), GRADE)
        err = dataclasses.replace(err, accel_misalignment=1e-4 * jax.random.normal(jax.random.PRNGKey(800 + run), (3,)))
        da, dg = E.sample(jax.random.PRNGKey(600 + run), 26 * n, 0.01, proc)
        keys = jax.random.split(jax.random.PRNGKey(700 + run), 26)
        meas = jax.vmap(lambda k, dt, dv, dth, a, b: I.corrupt(k, I.Increments(dt, dv, dth), GRADE, errors=err,
                                                                drift=(a, b))[0])(
            keys, INC.dt, INC.dv, INC.dtheta, da.reshape(26, n, 3), dg.reshape(26, n, 3))
        means = static_means(np.asarray(meas.dv) / 0.01)
        truth = np.asarray(err.accel_bias) + np.asarray(da).mean(0)
        for reweight in (True, False):
            c = calibrate_triad(*means, g, "full", prior, reweight=reweight)
            z[reweight].append((c.value[:3] - truth) / c.sigma[:3])
            angle_err[reweight].append(c.value[6:] - np.asarray(err.accel_misalignment))
            assert (c.variance_factor > 4) == reweight  # the scatter is seen, and used only when asked
    rms = {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in z.items()}
    angles = {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in angle_err.items()}
    assert rms[False] > 2.0 and 0.6 < rms[True] < 1.5, rms
    assert angles[False] > 1e-4 > angles[True], angles


def test_the_report_attitude_rule_stops_before_attitudes_that_disagree():
    """Attitudes 14 on recorded after a 2 mg accelerometer shift (a knock while turning the
    IMU): the prefix with the smallest internal σ ends before them; with no shift the rule's
    choice is a valid prefix and its score is the fit's."""
    from jaxnav.calib import select_attitudes

    err = I.draw_errors(jax.random.PRNGKey(13), GRADE)
    acc, gyr = records(jax.random.PRNGKey(14), GRADE, err)
    g = float(earth.gravity(jnp.asarray(LAT), jnp.asarray(H)))
    sa_p, sg_p = grade_sigmas(GRADE)
    ma, sa = static_means(acc)
    mg, sg = static_means(gyr)
    shifted = ma.copy()
    shifted[14:] += 2e-3 * 9.80665 * np.array([1.0, -0.5, 0.3])
    choice = select_attitudes(shifted, sa, mg, sg, g, earth.OMEGA_IE, sa_p, sg_p)
    assert choice.chosen <= 14 and np.argmin(choice.scores) == choice.chosen - 10
    assert np.all(choice.scores[choice.sizes > 14] > 3 * choice.scores.min())
    clean = select_attitudes(ma, sa, mg, sg, g, earth.OMEGA_IE, sa_p, sg_p)
    assert 10 <= clean.chosen <= 26 and clean.scores.shape == (17,)
    with pytest.raises(ValueError, match="smallest must be between 10"):
        select_attitudes(ma, sa, mg, sg, g, earth.OMEGA_IE, sa_p, sg_p, smallest=9)
