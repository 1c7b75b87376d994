"""The report's self-calibration study (§4.5, Figures 34-35): calibrate, then navigate.

Per run: one IMU's errors (bias, scale factors and non-orthogonality angles of both triads)
are drawn from its grade; 26 static attitudes (:func:`jaxnav.sim.scenarios.multi_position`)
of ``static_s`` seconds each are simulated with them and calibrated (:mod:`jaxnav.calib`);
the same IMU then rides a hand-pulled cart survey with 10 Hz RTK fixes and GNSS outages of a
given length, filtered by the 27-state EKF (:class:`jaxnav.nav.ins_model.CalibratedInsModel`)
from four priors on its sensor errors (the report's scenarios):

- ``original``: zero, with the grade's σ (the manufacturer's figures);
- ``3.0``: the 9 calibrated accelerometer terms with their posterior σ, gyros original;
- ``3.3``: as 3.0, plus the calibrated gyro biases (the 3-parameter gyro solution);
- ``3.9``: as 3.0, plus the 9-parameter gyro solution, however badly determined. Every fit is
  MAP with the grade's figures as its prior (:func:`jaxnav.calib.calibrate_triad`), so a
  parameter the data cannot see keeps its prior σ; without the prior the gyro fit ran away
  (|k| ~ 10³) on the runs whose gyro bias is near Earth rate in size.

The navigation state starts at the truth (σ 1 cm, 1 cm/s, 0.05°), the same for every
scenario, so only the sensor-error priors differ. Score: the 3-D position error at the end of
each outage (the free-inertial prediction just before the first fix back), against the truth.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..calib import calibrate_imu, calibrate_triad, grade_sigmas, static_means
from ..core.gaussian import Gaussian
from ..filters.gaussian import ekf
from ..nav import earth, ranging
from ..nav import imu as I
from ..nav.ins_model import CalibratedInsModel, ins_inputs, pack
from ..nav.mechanization import NavState
from ..sim import scenarios

SCENARIOS = ("original", "3.0", "3.3", "3.9")


@dataclass(frozen=True)
class CalibrationConfig:
    """grade: a key of ``imu.GRADES``; misalignment: σ of each non-orthogonality angle [rad]
    (jaxnav's assumption, 0.5 mrad: neither the report nor the datasheets give one); static_s:
    seconds per attitude (report: 300); outage [s]; gap: seconds of GNSS between outages;
    first: the first outage's start [s]; survey: keyword arguments of ``scenarios.meander``
    (a cart pulled at walking pace along short lanes with sharp turns)."""

    grade: str = "HG1700-lab"
    misalignment: float = 5e-4
    static_s: float = 300.0
    outage: float = 10.0
    gap: float = 10.0
    first: float = 20.0
    survey: tuple = (("speed", 1.0), ("straight", 12.0), ("spacing", 1.0), ("turns", 8), ("rate", 100.0))


def grade_of(cfg: CalibrationConfig) -> I.Grade:
    return dataclasses.replace(I.GRADES[cfg.grade], accel_misalignment=cfg.misalignment, gyro_misalignment=cfg.misalignment)


class Survey(eqx.Module):
    """The survey the runs share: truth, error-free increments, the 27-state model, the 10 Hz
    fix epochs, the used-fix mask (T,) and each outage's first fix back (IMU epochs)."""

    truth: object
    imu: object
    model: CalibratedInsModel
    fix_index: jax.Array
    step_mask: jax.Array
    ends: jax.Array  # IMU epochs of each outage's first fix back
    sigma: jax.Array


@functools.lru_cache(maxsize=8)
def prepare(cfg: CalibrationConfig) -> Survey:
    sc = scenarios.meander(**dict(cfg.survey))
    g = grade_of(cfg)
    tr = sc.truth
    K = round(0.1 / float(sc.imu.dt[0]))  # 10 Hz fixes
    T = (sc.imu.dt.shape[0] // K) * K
    fix_index = np.arange(K, T + 1, K)
    t_fix = np.asarray(tr.t)[fix_index]
    used = np.ones(fix_index.size, bool)
    ends = []
    s = cfg.first
    while s + cfg.outage + 1.0 < t_fix[-1]:
        inside = (t_fix > s) & (t_fix < s + cfg.outage)
        used[inside] = False
        ends.append(fix_index[np.argmax(t_fix >= s + cfg.outage)])
        s += cfg.outage + cfg.gap
    mask = np.zeros(T, bool)
    mask[fix_index[used] - 1] = True
    model = CalibratedInsModel(jnp.stack([tr.lat[0], tr.lon[0], tr.h[0]]), g.vrw, g.arw)
    return Survey(tr, sc.imu, model, jnp.asarray(fix_index), jnp.asarray(mask), jnp.asarray(ends),
                  jnp.asarray(ranging.rtk_sigma()))


def static_records(key, cfg: CalibrationConfig, err: I.ImuErrors, lat: float, h: float):
    """The 26 attitudes' accelerometer [m/s²] and gyro [rad/s] samples (26, n, 3)."""
    _, inc = scenarios.multi_position(duration=cfg.static_s, rate=100.0, lat=lat / I.DEG, h=h)
    keys = jax.random.split(key, 26)
    meas = jax.vmap(lambda k, dt, dv, dth: I.corrupt(k, I.Increments(dt, dv, dth), grade_of(cfg), errors=err)[0])(
        keys, inc.dt, inc.dv, inc.dtheta)
    dt = np.asarray(inc.dt)[..., None]
    return np.asarray(meas.dv) / dt, np.asarray(meas.dtheta) / dt


def priors(cfg: CalibrationConfig, acc, gyr, lat: float, h: float) -> tuple[np.ndarray, np.ndarray, dict]:
    """Sensor-error means and σ (4 scenarios, 18) in the 27-state order (b_a, k_a, b_g, k_g,
    n_a, n_g), and the calibrations behind them."""
    sa, sg = grade_sigmas(grade_of(cfg))
    ca, cg3 = calibrate_imu(acc, gyr, lat, h, "full", "bias", grade_of(cfg))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # 3.9 uses the ill-determined gyro terms on purpose
        cg9 = calibrate_triad(*static_means(gyr), earth.OMEGA_IE, "full", sg, label="gyros, 9 parameters")

    def order(a_mean, a_sig, g_mean, g_sig):  # triad (b, k, n) x 2 -> (b_a, k_a, b_g, k_g, n_a, n_g)
        mean = np.concatenate([a_mean[:3], a_mean[3:6], g_mean[:3], g_mean[3:6], a_mean[6:], g_mean[6:]])
        sig = np.concatenate([a_sig[:3], a_sig[3:6], g_sig[:3], g_sig[3:6], a_sig[6:], g_sig[6:]])
        return mean, sig

    zero = np.zeros(9)
    g3_mean, g3_sig = zero.copy(), sg.copy()
    g3_mean[:3], g3_sig[:3] = cg3.value, cg3.sigma
    g9_sig = cg9.sigma  # MAP with the grade's prior: finite, and a parameter the data cannot see keeps its prior σ
    rows = [order(zero, sa, zero, sg), order(ca.full, ca.sigma, zero, sg), order(ca.full, ca.sigma, g3_mean, g3_sig),
            order(ca.full, ca.sigma, cg9.full, g9_sig)]
    return np.stack([r[0] for r in rows]), np.stack([r[1] for r in rows]), {"accel": ca, "gyro3": cg3, "gyro9": cg9}


@functools.partial(jax.jit, static_argnames=("cfg",))
def _navigate(key, survey: Survey, err_vec, means, sigmas, cfg: CalibrationConfig):
    """End-of-outage 3-D errors (scenarios, outages) [m] for one run's errors and priors."""
    err = I.ImuErrors(err_vec[0:3], err_vec[3:6], err_vec[6:9], err_vec[9:12], err_vec[12:15], err_vec[15:18])
    k_imu, k_fix = jax.random.split(key)
    meas, _ = I.corrupt(k_imu, survey.imu, grade_of(cfg), errors=err)
    T = survey.step_mask.shape[0]
    tr, m, idx = survey.truth, survey.model, survey.fix_index
    state = lambda k, s: pack(NavState(tr.lat[k], tr.lon[k], tr.h[k], tr.v_ned[k], tr.q_nb[k]), s)  # noqa: E731
    y_true = jax.vmap(lambda k: m.observation(state(k, jnp.zeros(18)), None))(idx)
    ys = jnp.zeros((T, 3)).at[idx - 1].set(y_true + survey.sigma * jax.random.normal(k_fix, y_true.shape))
    us = ins_inputs(meas.dv[:T], meas.dtheta[:T], meas.dt[:T], jnp.broadcast_to(survey.sigma, (T, 3)))
    nav_sig = jnp.array([0.01] * 3 + [0.01] * 3 + [0.05 * I.DEG] * 3)

    def one(mean, sig):
        P0 = jnp.diag(jnp.concatenate([nav_sig, sig]) ** 2)
        res = ekf(m, Gaussian(state(0, mean), P0), ys, us=us, mask=survey.step_mask, save_every=10)
        k = survey.ends // 10 - 1
        est = jax.vmap(m.antenna_position)(res.pred_mean[k])
        ref = jax.vmap(lambda e: m.antenna_position(state(e, jnp.zeros(18))))(survey.ends)
        return jnp.linalg.norm(est - ref, axis=1)

    return jax.vmap(one)(means, sigmas)


def run(cfg: CalibrationConfig = CalibrationConfig(), runs: int = 20, seed: int = 0, progress: bool = True) -> dict:
    """Monte Carlo over ``runs``: per run the calibration errors (z-scores and errors of every
    parameter) and the end-of-outage errors of the four scenarios (runs, 4, outages) [m]."""
    from .progress import chunked

    survey = prepare(cfg)
    lat, h = float(survey.truth.lat[0]), float(survey.truth.h[0])
    ends, calib = [], {"accel_err": [], "accel_sigma": [], "gyro3_err": [], "gyro3_sigma": [], "gyro9_err": [],
                       "gyro9_sigma": []}
    for r in chunked(np.arange(runs), 1, progress, desc=f"{cfg.grade}, {cfg.outage:g} s outages"):
        key = jax.random.fold_in(jax.random.PRNGKey(seed), int(r[0]))
        k_err, k_static, k_nav = jax.random.split(key, 3)
        err = I.draw_errors(k_err, grade_of(cfg))
        acc, gyr = static_records(k_static, cfg, err, lat, h)
        means, sigmas, cal = priors(cfg, acc, gyr, lat, h)
        ta = np.concatenate([err.accel_bias, err.accel_sf, err.accel_misalignment])
        tg = np.concatenate([err.gyro_bias, err.gyro_sf, err.gyro_misalignment])
        for name, c, t in (("accel", cal["accel"], ta), ("gyro3", cal["gyro3"], tg[:3]), ("gyro9", cal["gyro9"], tg)):
            calib[f"{name}_err"].append(c.value - t)
            calib[f"{name}_sigma"].append(c.sigma)
        err_vec = jnp.concatenate([err.accel_bias, err.accel_sf, err.gyro_bias, err.gyro_sf, err.accel_misalignment,
                                   err.gyro_misalignment])
        ends.append(np.asarray(_navigate(k_nav, survey, err_vec, jnp.asarray(means), jnp.asarray(sigmas), cfg)))
    return {"config": dataclasses.asdict(cfg), "scenarios": list(SCENARIOS), "end_errors": np.stack(ends),
            "outages": int(survey.ends.shape[0]), **{k: np.stack(v) for k, v in calib.items()},
            "duration_s": float(survey.truth.t[-1]), "lat": lat / I.DEG, "gravity": float(earth.gravity(lat, h))}
