"""The report's self-calibration study (§4.5, Figures 34-35): calibrate, then navigate.

Per run: one IMU's errors (bias, scale factors and non-orthogonality angles of both triads,
the angles' σ from the report's Figure 11) are drawn from its grade, and its time-correlated
errors (:data:`jaxnav.nav.error_processes.PROCESSES`: bias instability, drift, lines) over one
continuous session: 26 static attitudes (:func:`jaxnav.sim.scenarios.multi_position`) of
``static_s`` seconds each, ``setup_s`` to mount the IMU on the cart, then the survey, a cart
pulled by hand for about 25 minutes along 25 straights (report §4.5.2), with 10 Hz RTK fixes and
GNSS outages of a given length. The attitudes are calibrated (:mod:`jaxnav.calib`), both on
the subset the report's rule chooses (:func:`jaxnav.calib.select_attitudes`, its Scenario 3)
and on all 26; the survey is filtered by the 27-state EKF
(:class:`jaxnav.nav.ins_model.CalibratedInsModel`) from these priors on its sensor errors:

- ``original``: zero, with the grade's σ (the manufacturer's figures);
- ``3.0``: the 9 calibrated accelerometer terms with their posterior σ, gyros original;
- ``3.3``: as 3.0, plus the calibrated gyro biases (the 3-parameter gyro solution);
- ``3.9``: as 3.0, plus the 9-parameter gyro solution, however badly determined;
- ``3.0/26``, ``3.3/26``, ``3.9/26``: the same from all 26 attitudes.

Every fit is MAP with the grade's figures as its prior (:func:`jaxnav.calib.calibrate_triad`),
so a parameter the data cannot see keeps its prior σ; without the prior the gyro fit ran away
(|k| ~ 10³) on the runs whose gyro bias is near Earth rate in size. Each seed's σ is the
fit's, or its internal σ (:attr:`~jaxnav.calib.TriadCalibration.internal_sigma`) where that
is larger, never above the prior's: drift between attitudes makes the conditions scatter more
than their white-noise σ say, and the internal σ is what an adjustment reports (the report
took the seeds' σ "from the least-squares solution"). The filter models the
biases as random walks whose density matches the simulated drift over a minute
(:meth:`~jaxnav.nav.error_processes.TriadProcess.bias_rw`), as a user who knows the sensor's
stability would set it.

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

from ..calib import calibrate_triad, grade_sigmas, select_attitudes, static_means
from ..core.gaussian import Gaussian
from ..filters.gaussian import ekf
from ..nav import earth, ranging
from ..nav import error_processes as E
from ..nav import imu as I
from ..nav.ins_model import CalibratedInsModel, ins_inputs, pack
from ..nav.mechanization import NavState
from ..sim import scenarios

SCENARIOS = ("original", "3.0", "3.3", "3.9", "3.0/26", "3.3/26", "3.9/26")
# Figure 11's non-orthogonality (axis alignment stability, 1σ) [rad]: accelerometers, gyros
FIGURE_11 = {"HG1700-lab": (100e-6, 100e-6), "HG1700": (100e-6, 100e-6), "HG1900": (100e-6, 50e-6)}
DRIFT_HORIZON = 60.0  # [s] over which the filter's bias random walk matches the simulated drift


@dataclass(frozen=True)
class CalibrationConfig:
    """grade: a key of ``imu.GRADES``; misalignment: σ (accelerometers, gyros) of each
    non-orthogonality angle [rad], None: :data:`FIGURE_11`'s; static_s: seconds per attitude
    (report: 300); setup_s: seconds from the last attitude to the survey; outage [s]; gap:
    seconds of GNSS between outages; first: the first outage's start [s]; survey: keyword
    arguments of ``scenarios.meander`` (report §4.5.2: pulled by hand about 25 minutes at
    walking pace, 25 straights and 25 short sharp turns; jaxnav's lanes are 2.5 m apart, a
    parking space, and its IMU runs at 50 Hz there, which halves the filter's cost at walking
    pace); processes: simulate the grade's time-correlated errors
    (:data:`jaxnav.nav.error_processes.PROCESSES`), else constants and white noise only."""

    grade: str = "HG1700-lab"
    misalignment: tuple | None = None
    static_s: float = 300.0
    setup_s: float = 600.0
    outage: float = 10.0
    gap: float = 10.0
    first: float = 20.0
    survey: tuple = (("speed", 1.0), ("straight", 58.0), ("spacing", 2.5), ("turns", 24), ("rate", 50.0))
    processes: bool = True


def grade_of(cfg: CalibrationConfig) -> I.Grade:
    na, ng = cfg.misalignment or FIGURE_11[cfg.grade]
    return dataclasses.replace(I.GRADES[cfg.grade], accel_misalignment=na, gyro_misalignment=ng)


def process_of(cfg: CalibrationConfig) -> E.ErrorProcess:
    return E.PROCESSES[cfg.grade] if cfg.processes else E.ErrorProcess()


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
    p = process_of(cfg)
    rw = (p.accel.bias_rw(DRIFT_HORIZON), 0.0, p.gyro.bias_rw(DRIFT_HORIZON), 0.0)
    model = CalibratedInsModel(jnp.stack([tr.lat[0], tr.lon[0], tr.h[0]]), g.vrw, g.arw, bias_rw=rw)
    return Survey(tr, sc.imu, model, jnp.asarray(fix_index), jnp.asarray(mask), jnp.asarray(ends),
                  jnp.asarray(ranging.rtk_sigma()))


def session_drift(key, cfg: CalibrationConfig, survey_steps: int, survey_dt: float):
    """The time-correlated errors of one session, continuous over it (module docstring), drawn
    at 100 Hz: the accelerometer and gyro drift at the attitudes (26, n, 3) each and on the
    survey (survey_steps, 3) each, every ``survey_dt`` [s] (a multiple of 0.01 s)."""
    n, gap, every = round(cfg.static_s * 100), round(cfg.setup_s * 100), round(survey_dt / 0.01)
    acc, gyr = E.sample(key, 26 * n + gap + survey_steps * every, 0.01, process_of(cfg))
    static = tuple(d[:26 * n].reshape(26, n, 3) for d in (acc, gyr))
    return static, tuple(d[26 * n + gap::every] for d in (acc, gyr))


def static_records(key, cfg: CalibrationConfig, err: I.ImuErrors, lat: float, h: float, drift=None):
    """The 26 attitudes' accelerometer [m/s²] and gyro [rad/s] samples (26, n, 3), with the
    session's ``drift`` at them ((26, n, 3) each, or None)."""
    _, inc = scenarios.multi_position(duration=cfg.static_s, rate=100.0, lat=lat / I.DEG, h=h)
    keys = jax.random.split(key, 26)
    if drift is None:
        drift = (jnp.zeros(inc.dv.shape), jnp.zeros(inc.dv.shape))
    meas = jax.vmap(lambda k, dt, dv, dth, da, dg: I.corrupt(k, I.Increments(dt, dv, dth), grade_of(cfg), errors=err,
                                                              drift=(da, dg))[0])(
        keys, inc.dt, inc.dv, inc.dtheta, *drift)
    dt = np.asarray(inc.dt)[..., None]
    return np.asarray(meas.dv) / dt, np.asarray(meas.dtheta) / dt


def priors(cfg: CalibrationConfig, acc, gyr, lat: float, h: float) -> tuple[np.ndarray, np.ndarray, dict]:
    """Sensor-error means and σ (scenarios, 18) in the 27-state order (b_a, k_a, b_g, k_g,
    n_a, n_g), and the calibrations behind them (from the rule's subset and from all 26)."""
    g = grade_of(cfg)
    sa, sg = grade_sigmas(g)
    ma, va = static_means(acc)
    mg, vg = static_means(gyr)
    grav = float(earth.gravity(jnp.asarray(lat), jnp.asarray(h)))
    choice = select_attitudes(ma, va, mg, vg, grav, earth.OMEGA_IE, sa, sg)

    def order(a_mean, a_sig, g_mean, g_sig):  # triad (b, k, n) x 2 -> (b_a, k_a, b_g, k_g, n_a, n_g)
        mean = np.concatenate([a_mean[:3], a_mean[3:6], g_mean[:3], g_mean[3:6], a_mean[6:], g_mean[6:]])
        sig = np.concatenate([a_sig[:3], a_sig[3:6], g_sig[:3], g_sig[3:6], a_sig[6:], g_sig[6:]])
        return mean, sig

    def seed(c, prior):  # the fit's σ, or its internal σ where larger, never above the prior's
        return np.minimum(prior[:c.sigma.size], np.maximum(c.sigma, c.internal_sigma))

    zero = np.zeros(9)
    rows, cal = [order(zero, sa, zero, sg)], {"attitudes": choice}
    for tag, use in (("", choice.attitudes), ("/26", np.arange(26))):
        ca = calibrate_triad(ma, va, grav, "full", sa, label="accelerometers", attitudes=use)
        cg3 = calibrate_triad(mg, vg, earth.OMEGA_IE, "bias", sg, label="gyro biases", attitudes=use)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # 3.9 uses the ill-determined gyro terms on purpose
            cg9 = calibrate_triad(mg, vg, earth.OMEGA_IE, "full", sg, label="gyros, 9 parameters", attitudes=use)
        g3_mean, g3_sig = zero.copy(), sg.copy()
        g3_mean[:3], g3_sig[:3] = cg3.value, seed(cg3, sg)
        # MAP with the grade's prior: finite, and a parameter the data cannot see keeps its prior σ
        a_sig = seed(ca, sa)
        rows += [order(ca.full, a_sig, zero, sg), order(ca.full, a_sig, g3_mean, g3_sig),
                 order(ca.full, a_sig, cg9.full, seed(cg9, sg))]
        cal.update({f"accel{tag}": ca, f"gyro3{tag}": cg3, f"gyro9{tag}": cg9})
    return np.stack([r[0] for r in rows]), np.stack([r[1] for r in rows]), cal


@functools.partial(jax.jit, static_argnames=("cfg",))
def _navigate(key, survey: Survey, err_vec, means, sigmas, drift, cfg: CalibrationConfig):
    """End-of-outage 3-D errors (scenarios, outages) [m] for one run's errors, priors and
    survey drift ((T, 3) each)."""
    err = I.ImuErrors(err_vec[0:3], err_vec[3:6], err_vec[6:9], err_vec[9:12], err_vec[12:15], err_vec[15:18])
    k_imu, k_fix = jax.random.split(key)
    meas, _ = I.corrupt(k_imu, survey.imu, grade_of(cfg), errors=err, drift=drift)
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
    """Monte Carlo over ``runs``: per run the calibration errors (errors and σ of every
    parameter, from the rule's subset and from all 26), the subset's size, and the
    end-of-outage errors of the scenarios (runs, scenarios, outages) [m]."""
    from .progress import chunked

    survey = prepare(cfg)
    lat, h = float(survey.truth.lat[0]), float(survey.truth.h[0])
    T = int(survey.imu.dt.shape[0])
    ends, subset = [], []
    calib = {f"{n}{tag}_{q}": [] for n in ("accel", "gyro3", "gyro9") for tag in ("", "/26") for q in ("err", "sigma", "internal")}
    for r in chunked(np.arange(runs), 1, progress, desc=f"{cfg.grade}, {cfg.outage:g} s outages"):
        key = jax.random.fold_in(jax.random.PRNGKey(seed), int(r[0]))
        k_err, k_static, k_nav, k_drift = jax.random.split(key, 4)
        err = I.draw_errors(k_err, grade_of(cfg))
        static_drift, survey_drift = session_drift(k_drift, cfg, T, float(survey.imu.dt[0]))
        acc, gyr = static_records(k_static, cfg, err, lat, h, static_drift)
        means, sigmas, cal = priors(cfg, acc, gyr, lat, h)
        subset.append(cal["attitudes"].chosen)
        # the truth a calibration should find: the constants plus the drift's mean over the attitudes it used
        for tag, use in (("", cal["attitudes"].attitudes), ("/26", np.arange(26))):
            da, dg = (np.asarray(d)[use].mean(axis=(0, 1)) for d in static_drift)
            ta = np.concatenate([err.accel_bias + da, err.accel_sf, err.accel_misalignment])
            tg = np.concatenate([err.gyro_bias + dg, err.gyro_sf, err.gyro_misalignment])
            for name, t in (("accel", ta), ("gyro3", tg[:3]), ("gyro9", tg)):
                c = cal[f"{name}{tag}"]
                calib[f"{name}{tag}_err"].append(c.value - t)
                calib[f"{name}{tag}_sigma"].append(c.sigma)
                calib[f"{name}{tag}_internal"].append(c.internal_sigma)
        err_vec = jnp.concatenate([err.accel_bias, err.accel_sf, err.gyro_bias, err.gyro_sf, err.accel_misalignment,
                                   err.gyro_misalignment])
        ends.append(np.asarray(_navigate(k_nav, survey, err_vec, jnp.asarray(means), jnp.asarray(sigmas), survey_drift,
                                         cfg)))
    return {"config": dataclasses.asdict(cfg), "scenarios": list(SCENARIOS), "end_errors": np.stack(ends),
            "outages": int(survey.ends.shape[0]), "subset": np.asarray(subset),
            **{k: np.stack(v) for k, v in calib.items()},
            "duration_s": float(survey.truth.t[-1]), "lat": lat / I.DEG, "gravity": float(earth.gravity(lat, h))}
