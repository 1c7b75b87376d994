"""The report's field study (§4.4, Figures 29-31): two IMUs, GNSS outages on the straights,
then the wave correlation filter and end-matching.

One platform drives a field test's lanes (:func:`jaxnav.sim.scenarios.field`) carrying two
IMUs of its own grades at their own mount points and one GNSS antenna. Per run:

1. Each IMU's error-free increments (with its lever-arm terms, :func:`scenarios.imu_at`) are
   corrupted with that IMU's own errors (eq 34); the 1 Hz RTK fixes of the antenna are shared.
2. On the straights only every ``outage``-th fix is used (the report's "control updates every
   2 points", 2, 4 or 6 s of free-inertial navigation between them); in the turns every fix.
   Each IMU is filtered on its own (EKF and UKF, the 21-state INS model with the antenna's lever
   arm from that IMU).
3. Each filter's free-inertial piece of every outage, from the updated solution at its start
   fix to the prediction just before its end fix, is moved to the platform's reference point
   through that IMU's lever arm and its own attitude estimate, stored at ``save_rate`` Hz.
4. Post-processing per outage piece: the two IMUs' pieces fused by the WCF (a segment per
   outage, so pieces of one length batch), then end-matched to the reference point's GNSS
   positions at the outage's two ends (the antenna fixes moved through the antenna's lever arm).
5. Score: the error of the reference point at the epochs strictly inside the outages; per run
   and coordinate its standard deviation (the report's metric) and RMS.

Methods per filter F: ``F IMU1``, ``F IMU2`` (each alone), ``F mean`` (plain average: the WCF
with threshold −1, a control), ``F WCF`` (jaxnav's detrended WCF), ``F WCF raw`` (the formula
as printed, no detrending), ``F IMU1+EM`` (end-matching alone, a control: what the WCF adds to
it), ``F WCF+EM`` (the report's chain).
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..core.montecarlo import monte_carlo
from ..filters.gaussian import FILTERS, gaussian_filter
from ..nav import earth, ranging
from ..nav import imu as imu_models
from ..nav.attitude import quat_rotate
from ..nav.imu import DEG
from ..nav.ins_model import InsModel, ins_inputs, pack, perturbed_prior, prior_cov, unpack
from ..nav.mechanization import NavState
from ..post import end_match, wave_correlation
from ..sim import scenarios
from ..smoothers.rts import gaussian_smoother


@dataclass(frozen=True)
class FieldConfig:
    """test: a key of ``scenarios.FIELD_TESTS``; length: path length override [m] (None: the
    test's); grades: the two IMUs (keys of ``imu.GRADES``; the report's lab figures, Table 6, for
    both: the field system carried the same HG1700 and HG1900); imu_points: their mounts (body axes
    forward-right-down from the reference point [m]; jaxnav's choice: 0.3 m apart across the
    box); antenna (body axes [m]); outage: seconds between used fixes on the straights; settle:
    no outage before this time [s] (the filters' start-up); save_rate [Hz]; filters: subset of
    ``FILTERS``; threshold and detrend of the WCF; init_sigma: prior σ of position [m],
    velocity [m/s] and attitude [rad]; fix_sigma: the fixes' σ north/east/down [m] (None: RTK,
    report Table 2: 1, 1, 2 cm); smooth: also smooth IMU 1's filter (RTS for the EKF, URTS for
    the UKF, every fix of the run) and score it as ``F IMU1+RTS``."""

    test: int = 2
    length: float | None = None
    grades: tuple = ("HG1700-lab", "HG1900")
    imu_points: tuple = ((0.0, -0.15, 0.0), (0.0, 0.15, 0.0))
    antenna: tuple = (0.0, 0.0, -1.0)
    outage: int = 2
    settle: float = 60.0
    save_rate: float = 10.0
    filters: tuple = ("EKF", "UKF")
    threshold: float = 0.5
    detrend: str = "endpoints"
    init_sigma: tuple = (0.01, 0.01, 0.05 * DEG)
    fix_sigma: tuple | None = None
    smooth: bool = False


POST = ("IMU1", "IMU2", "mean", "WCF", "WCF raw", "IMU1+EM", "WCF+EM")


def methods(cfg: FieldConfig) -> list[str]:
    return [f"{f} {m}" for f in cfg.filters for m in POST + (("IMU1+RTS",) if cfg.smooth else ())]


class Setup(eqx.Module):
    """What the runs share: per IMU the truth, increments and model; the reference point's
    truth at the saved epochs; the fix schedule and the outages (indices of their end fixes
    among the saved epochs)."""

    truth: object
    imus: tuple
    truths: tuple
    models: tuple
    P0s: tuple
    fix_index: jax.Array      # IMU epochs of the 1 Hz fixes (J,)
    step_mask: jax.Array      # (T,) IMU steps that end in a used fix
    ref_ned: jax.Array        # reference point NED [m] at the saved epochs (S, 3)
    outages: jax.Array        # (O, 2) saved-epoch indices of each outage's start and end fix
    sigma: jax.Array
    every: int = eqx.field(static=True)
    T: int = eqx.field(static=True)


def _ned(origin, lat, lon, h):
    return earth.ned_offset(origin[0], origin[2], lat - origin[0], lon - origin[1], h - origin[2])


@functools.lru_cache(maxsize=8)
def prepare(cfg: FieldConfig) -> Setup:
    sc = scenarios.field(cfg.test, length=cfg.length)
    dt = float(sc.imu.dt[0])
    per_fix = round(1.0 / dt)
    every = round(1.0 / (cfg.save_rate * dt))
    if per_fix % every:
        raise ValueError(f"save_rate {cfg.save_rate} Hz must divide the IMU rate into whole steps per fix")
    T = (sc.imu.dt.shape[0] // per_fix) * per_fix
    tr = sc.truth
    origin = jnp.stack([tr.lat[0], tr.lon[0], tr.h[0]])
    grades = [imu_models.GRADES[g] for g in cfg.grades]
    truths, imus, models, P0s = [], [], [], []
    for g, r in zip(grades, cfg.imu_points):
        t_i, imu_i = scenarios.imu_at(sc, r)
        truths.append(t_i)
        imus.append(imu_i)
        models.append(InsModel(origin, g.vrw, g.arw, lever_arm=np.subtract(cfg.antenna, r)))
        P0s.append(prior_cov(g, *cfg.init_sigma))
    fix_index = np.arange(per_fix, T + 1, per_fix)
    curved = np.asarray(tr.curved)[fix_index]
    used = curved.copy()
    outages = []
    j = 0
    while j < len(fix_index):  # each straight run of fixes: every outage-th used, and its last
        if curved[j]:
            j += 1
            continue
        end = j
        while end + 1 < len(fix_index) and not curved[end + 1]:
            end += 1
        used[j:end + 1:cfg.outage] = True
        used[end] = True
        for a in range(j, end - cfg.outage + 1, cfg.outage):
            if float(tr.t[fix_index[a]]) >= cfg.settle:
                outages.append((a, a + cfg.outage))
        j = end + 1
    if not outages:
        raise ValueError(f"no outage of {cfg.outage} s fits on the straights after {cfg.settle} s")
    step_mask = np.zeros(T, bool)
    step_mask[fix_index[used] - 1] = True
    saved = np.arange(every, T + 1, every)  # IMU epochs of the saved steps
    ref = _ned(origin, tr.lat[saved], tr.lon[saved], tr.h[saved])
    # saved index of fix j: its epoch (j+1)·per_fix is saved step (j+1)·per_fix/every − 1
    out_idx = (np.asarray(outages) + 1) * (per_fix // every) - 1
    return Setup(tr, tuple(imus), tuple(truths), tuple(models), tuple(P0s), jnp.asarray(fix_index), jnp.asarray(step_mask),
                 ref, jnp.asarray(out_idx), jnp.asarray(cfg.fix_sigma or ranging.rtk_sigma()), every, T)


def outage_fixes(setup: Setup, cfg: FieldConfig) -> jax.Array:
    """The fix numbers (indices into ``setup.fix_index``) of each outage's two ends, (O, 2)."""
    return (setup.outages + 1) // round(cfg.save_rate) - 1


def _reference_point(model: InsModel, x, r_b):
    """The reference point's NED position [m] from a state of the IMU mounted at r_b."""
    nav, _ = unpack(x)
    return _ned(model.origin, nav.lat, nav.lon, nav.h) + quat_rotate(nav.q_nb, -jnp.asarray(r_b))


def _run(key, setup: Setup, cfg: FieldConfig):
    """One run's outage pieces at the reference point, (filters, 2 IMUs, O, L+1, 3) [m] NED, the
    reference point's GNSS positions at each outage's two end fixes (O, 2, 3), and with
    ``cfg.smooth`` IMU 1's smoothed pieces (filters, O, L+1, 3) (else None)."""
    k_fix, *k_imu = jax.random.split(key, 1 + len(setup.models))
    tr = setup.truth
    idx = setup.fix_index
    antenna = jnp.asarray(cfg.antenna)
    ant = _ned(setup.models[0].origin, tr.lat[idx], tr.lon[idx], tr.h[idx]) + \
        jax.vmap(quat_rotate, (0, None))(tr.q_nb[idx], antenna)
    fixes = ant + setup.sigma * jax.random.normal(k_fix, ant.shape)
    ys = jnp.zeros((setup.T, 3)).at[idx - 1].set(fixes)
    sig = jnp.broadcast_to(setup.sigma, (setup.T, 3))
    L = cfg.outage * round(cfg.save_rate)
    seg = setup.outages[:, :1] + jnp.arange(L + 1)  # (O, L+1) saved indices of each piece
    pieces, smoothed, q_ends = [], [], None
    for name in cfg.filters:
        per_imu = []
        for i, (model, P0, imu_i, tr_i, g, r) in enumerate(zip(setup.models, setup.P0s, setup.imus, setup.truths,
                                                               cfg.grades, cfg.imu_points)):
            ke, kx = jax.random.split(k_imu[i])  # the same data for every filter
            meas, _ = imu_models.corrupt(ke, imu_i, imu_models.GRADES[g])
            us = ins_inputs(meas.dv[: setup.T], meas.dtheta[: setup.T], meas.dt[: setup.T], sig)
            x0 = pack(NavState(tr_i.lat[0], tr_i.lon[0], tr_i.h[0], tr_i.v_ned[0], tr_i.q_nb[0]), jnp.zeros(12))
            prior = perturbed_prior(kx, model, x0, P0)
            res = gaussian_filter(model, prior, ys, method=FILTERS[name](), us=us, mask=setup.step_mask,
                                  save_every=setup.every)
            # the piece: updated at its start fix, free-inertial up to just before its end fix
            states = jnp.concatenate([res.mean[seg[:, :1]], res.pred_mean[seg[:, 1:]]], axis=1)
            at_reference = jax.vmap(jax.vmap(lambda x, m=model, rb=r: _reference_point(m, x, rb)))
            per_imu.append(at_reference(states))
            if q_ends is None:
                q_ends = states[:, jnp.array([0, L]), 6:10]
            if cfg.smooth and i == 0:
                sm = gaussian_smoother(model, prior, res, method=FILTERS[name](), us=us, save_every=setup.every)
                smoothed.append(at_reference(sm.mean[seg]))
        pieces.append(jnp.stack(per_imu))
    # GNSS at the reference point: the antenna fixes through the first filter's IMU-1 attitude
    x_ends = fixes[outage_fixes(setup, cfg)] - jax.vmap(jax.vmap(quat_rotate, (0, None)), (0, None))(q_ends, antenna)
    return jnp.stack(pieces), x_ends, (jnp.stack(smoothed) if cfg.smooth else None)


@functools.partial(jax.jit, static_argnames=("detrend",))
def score(pieces, truth, x_ends, threshold, detrend: str = "endpoints", rate: float = 10.0, smoothed=None):
    """Post-process and score one run's pieces (filters, 2, O, L+1, 3) against the reference
    point's truth (O, L+1, 3), with the GNSS positions at the ends x_ends (O, 2, 3) (and the
    smoothed pieces (filters, O, L+1, 3), if any): per filter and method (:func:`methods`) the
    std and RMS of each error coordinate over the inner epochs, (methods, 2, 3) [m], and the
    WCF's kept fraction (filters, 3)."""
    L = truth.shape[1] - 1
    t = jnp.arange(L + 1) / rate
    em = jax.vmap(lambda p, xe: end_match(t, p, t[jnp.array([[0, L]])], xe[None]))
    out, kept = [], []
    for f, (p1, p2) in enumerate(pieces):
        wcf, frac = wave_correlation(p1, p2, threshold, detrend=detrend, return_kept=True)
        est = (p1, p2, 0.5 * (p1 + p2), wcf, wave_correlation(p1, p2, threshold, detrend="none"),
               em(p1, x_ends), em(wcf, x_ends)) + (() if smoothed is None else (smoothed[f],))
        for e in est:
            err = (e - truth)[:, 1:-1].reshape(-1, 3)
            out.append(jnp.stack([err.std(axis=0, ddof=1), jnp.sqrt((err**2).mean(axis=0))]))
        kept.append(frac.mean(axis=0))
    return jnp.stack(out), jnp.stack(kept)


def truth_pieces(setup: Setup, cfg: FieldConfig) -> jax.Array:
    """The reference point's true NED [m] over each outage piece, (O, L+1, 3)."""
    L = cfg.outage * round(cfg.save_rate)
    return setup.ref_ned[setup.outages[:, :1] + jnp.arange(L + 1)]


@dataclass(frozen=True)
class _FieldRun:
    """One run of a field test (the configuration is the program's static part)."""

    cfg: FieldConfig

    def __call__(self, key, setup):
        return _run(key, setup, self.cfg)


def run(cfg: FieldConfig = FieldConfig(), runs: int = 20, chunk: int = 4, seed: int = 0, progress: bool = True,
        thresholds: tuple = (), workers: int = 1, pool=None) -> dict:
    """Monte Carlo over ``runs`` seeds (vmapped in chunks of ``chunk``, the last padded; the
    chunks spread over ``workers`` processes or a reused ``pool``, as for
    :func:`~jaxnav.core.montecarlo.monte_carlo`).
    Returns per-run scores ``std`` and ``rms`` (runs, methods, 3) [m] (north, east, down) at
    ``cfg.threshold``, the WCF's kept fraction (runs, filters, 3), the method names, the outage
    count, timings, the first run's pieces (``example``: outage start times, pieces, truth,
    GNSS at the ends); with ``thresholds``, ``sweep``: the same std scores at each (thresholds,
    runs, methods, 3), from the same filter runs."""
    t0 = time.perf_counter()
    setup = prepare(cfg)
    t_setup = time.perf_counter() - t0
    truth = truth_pieces(setup, cfg)
    rate = float(round(cfg.save_rate))
    (pieces, ends, smoothed), timing = monte_carlo(_FieldRun(cfg), (setup,), runs=runs, chunk=chunk, seed=seed,
                                                   progress=progress, workers=workers, pool=pool,
                                                   desc=f"field test {cfg.test}, {cfg.outage} s outages")
    smoothed = smoothed if cfg.smooth else [None] * runs

    def scores(thr):
        return [jax.device_get(score(p, truth, e, thr, cfg.detrend, rate, sm)) for p, e, sm in zip(pieces, ends, smoothed)]

    main = scores(cfg.threshold)
    out = np.stack([m[0] for m in main])
    L = cfg.outage * round(cfg.save_rate)
    res = {"config": dict(cfg.__dict__), "methods": methods(cfg), "runs": runs, "outages": int(setup.outages.shape[0]),
           "std": out[:, :, 0], "rms": out[:, :, 1], "kept": np.stack([m[1] for m in main]),
           "example": {"t": np.asarray(setup.truth.t[setup.fix_index[outage_fixes(setup, cfg)[:, 0]]]),
                       "pieces": pieces[0], "truth": np.asarray(truth), "x_ends": ends[0], "L": L},
           "setup_s": t_setup, "compile_s": timing.compile_s, "run_s": time.perf_counter() - t0 - t_setup - timing.compile_s}
    if thresholds:
        res["thresholds"] = list(thresholds)
        res["sweep"] = np.stack([np.stack([s[0][:, 0] for s in scores(th)]) for th in thresholds])
    return res
