"""Monte Carlo study of loosely coupled INS/GPS filtering (report §3).

Given a scenario, an IMU grade, a noise law, a ranging system and an update interval: simulate
each run (per-run IMU errors and noise, fix noise, initial-state error drawn from the prior),
filter with the EKF and the UKF, and score the free-inertial solution *just before* each update
(the filters' predicted position at the fix epochs) against the truth, as the report does:
3-D distance error, its mean and standard deviation over curved and over straight fix epochs,
averaged over runs (with the standard error of that average). Runs are vmapped in chunks;
the truth and its error-free increments are computed once and shared.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..core.held import BlockExtended, BlockUnscented, HeldExtended
from ..core.inputs import positive_int
from ..core.interval import blocks_of, interval
from ..core.linearization import Extended, Linearization, Unscented
from ..core.montecarlo import monte_carlo, worker_pool
from ..core.nominal import AboutNominal, nominal_inputs
from ..core.sigma_points import ScaledSigmaPoints
from ..filters.gaussian import FILTERS, gaussian_filter
from ..nav import imu as imu_models
from ..nav import ranging
from ..nav.imu import DEG, Grade
from ..nav.ins_model import InsModel, ins_inputs, perturbed_prior, prior_cov
from ..sim import scenarios
from ..smoothers.rts import gaussian_smoother
from .metrics import ned_errors, nees, position_errors, pre_update_errors, standard_error, summary, truth_state

# The filters a study can run are jaxnav.filters.gaussian.FILTERS: names mapped to the
# linearization gaussian_filter (and its smoother) takes. The linearization is a traced argument
# of the compiled study, so the UKF's α reuses one program.
SMOOTHERS = {"EKF": "RTS", "UKF": "URTS"}  # what gaussian_smoother is with each filter's linearization


# jaxnav run's covariance step [s]: in perf_study_block.py's run of its job, blocks up to 0.2 s
# (10 IMU steps) left the error statistics unchanged and the NEES within its standard error, 5x
# faster than at every IMU step; at 0.5-1 s the NEES drops by 2-4 %, beyond its standard error.
BLOCK_SECONDS = 0.2

CLASSIC = "EKF-classic"  # the report's error-state EKF: transition matrix held over StudyConfig.hold steps
CLASSIC_LINEAR = "EKF-I+FT"  # the same with Φ = I + F·T over each held span (the textbook first order)
OPEN_LOOP = "EKF-open"  # the error-state EKF on the free-inertial solution, never fed back (jaxnav.core.nominal)
READINGS = (CLASSIC, CLASSIC_LINEAR, OPEN_LOOP)  # the report's EKF, as the three readings of its text


class OpenLoop(Extended):
    """The EKF of the study's INS about the free solution from the prior mean (no feedback):
    :func:`run_filter` lays it out on :class:`~jaxnav.core.nominal.AboutNominal`."""


@dataclass(frozen=True)
class StudyConfig:
    """scenario: a function name in :mod:`jaxnav.sim.scenarios`; grade: a key of
    ``imu.GRADES``; noise: 'gaussian', 'uniform', 'apd' (report: α = 0.75 accelerometers,
    0.25 gyros, λ = 2; centred) or 'apd-uncentred' (eq 36's non-zero mean kept); ranging:
    'rtk' or 'total_station' with ``baseline`` [m];
    interval [s] between fixes; alpha: UKF α; filters: names in :data:`FILTERS` or
    :data:`READINGS` (the report's EKF: :data:`CLASSIC`, its transition matrix held for ``hold``
    IMU steps, None: the whole update interval, see :mod:`jaxnav.core.held`; :data:`CLASSIC_LINEAR`,
    the same with Φ = I + F·T over each held span; :data:`OPEN_LOOP`, open loop about the
    free-inertial solution, see :mod:`jaxnav.core.nominal`); block: IMU steps per covariance
    step of the EKF and UKF (:class:`~jaxnav.core.held.BlockExtended`,
    :class:`~jaxnav.core.held.BlockUnscented`: the mean at every IMU step, the covariance once
    per block; dividing the update interval's steps), None: at every IMU step; smooth: also
    score filter vs smoother half-way between fixes; scenario_kwargs: keyword arguments of the
    scenario (a dict, stored as sorted items so the configuration stays hashable); init_sigma:
    prior σ of position [m], velocity [m/s], attitude [rad]."""

    scenario: str = "meander"
    grade: str = "HG1700"
    noise: str = "gaussian"
    ranging: str = "rtk"
    baseline: float = 0.0
    interval: float = 1.0
    alpha: float = 1.0
    filters: tuple = ("EKF", "UKF")
    smooth: bool = False
    hold: int | None = None
    block: int | None = None
    scenario_kwargs: tuple = ()
    init_sigma: tuple = (0.01, 0.01, 0.1 * DEG)

    def __post_init__(self):
        kw = self.scenario_kwargs
        object.__setattr__(self, "scenario_kwargs", tuple(sorted((dict(kw) if kw else {}).items())))
        object.__setattr__(self, "filters", tuple(self.filters))
        object.__setattr__(self, "init_sigma", tuple(self.init_sigma))
        unknown = [f for f in self.filters if f not in FILTERS and f not in READINGS]
        if unknown:
            raise ValueError(f"filters must be among {sorted(FILTERS) + list(READINGS)}, got {unknown}")
        for name, none in (("hold", "the update interval"), ("block", "every IMU step")):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
                raise ValueError(f"{name} must be a positive number of IMU steps or None ({none}), got {v!r}")
        noise_laws(self.noise)
        if self.grade not in imu_models.GRADES:
            raise ValueError(f"grade must be one of {sorted(imu_models.GRADES)}, got {self.grade!r}")
        if not callable(getattr(scenarios, self.scenario, None)) or self.scenario.startswith("_"):
            raise ValueError(f"scenario must name a function of jaxnav.sim.scenarios, got {self.scenario!r}")
        for name, lo_open in (("interval", True), ("alpha", True), ("baseline", False)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and (v > 0 if lo_open else v >= 0)):
                raise ValueError(f"{name} must be a finite number {'>' if lo_open else '>='} 0, got {v!r}")

    def method(self, name: str) -> Linearization:
        """The linearization of filter ``name`` under this configuration."""
        if name in (CLASSIC, CLASSIC_LINEAR):
            return HeldExtended(self.hold, first_order=name == CLASSIC_LINEAR)
        if name == OPEN_LOOP:
            return OpenLoop()
        if self.block is None:
            return FILTERS[name](self.alpha)
        return BlockExtended(self.block) if name == "EKF" else BlockUnscented(ScaledSigmaPoints(alpha=self.alpha),
                                                                              self.block)


def noise_laws(name: str) -> dict:
    if name == "gaussian":
        return {}
    if name == "uniform":
        return {"accel_law": imu_models.uniform_noise, "gyro_law": imu_models.uniform_noise}
    if name in ("apd", "apd-uncentred"):  # report eq 36; uncentred: with its mean, as printed
        c = name == "apd"
        return {"accel_law": imu_models.APD(0.75, 2.0, c).standardized,
                "gyro_law": imu_models.APD(0.25, 2.0, c).standardized}
    raise ValueError(f"noise must be 'gaussian', 'uniform', 'apd' or 'apd-uncentred', got {name!r}")


class Setup(eqx.Module):
    """Everything shared by the runs: truth, error-free increments, model, prior covariance,
    fix schedule (fix_index: epochs of the fixes; step_mask (T,) marks the IMU steps ending in
    a fix), the fix σ, block length K (IMU steps per fix), the IMU grade and noise law the runs
    draw their sensor errors from."""

    truth: object
    imu: object
    model: InsModel
    P0: jax.Array
    fix_index: jax.Array
    step_mask: jax.Array
    curved: jax.Array
    sigma: jax.Array
    K: int = eqx.field(static=True)
    T: int = eqx.field(static=True)
    grade: Grade = eqx.field(static=True)
    noise: str = eqx.field(static=True)


def prepare(cfg: StudyConfig) -> Setup:
    """The study's :class:`Setup` (cached per setting it reads)."""
    return _prepare(cfg.scenario, cfg.scenario_kwargs, cfg.grade, cfg.noise, cfg.ranging, cfg.baseline, cfg.interval,
                    cfg.init_sigma)


@functools.lru_cache(maxsize=8)
def _prepare(scenario, scenario_kwargs, grade_name, noise, ranging_name, baseline, interval, init_sigma) -> Setup:
    sc = getattr(scenarios, scenario)(**dict(scenario_kwargs))
    tr, inc = sc.truth, sc.imu
    dt = float(inc.dt[0])
    K = round(interval / dt)
    if K < 1 or K > inc.dt.shape[0]:
        raise ValueError(f"interval={interval} s must lie between the IMU step ({dt:g} s) and the scenario's "
                         f"length ({inc.dt.shape[0] * dt:g} s)")
    T = (inc.dt.shape[0] // K) * K  # whole update intervals only
    grade = imu_models.GRADES[grade_name]
    sigma = ranging.rtk_sigma(baseline) if ranging_name == "rtk" else ranging.total_station_sigma(baseline)
    origin = jnp.stack([tr.lat[0], tr.lon[0], tr.h[0]])
    model = InsModel(origin, grade.vrw, grade.arw)
    P0 = prior_cov(grade, *init_sigma)
    fix_index = np.arange(K, T + 1, K)
    step_mask = np.zeros(T, bool)
    step_mask[fix_index - 1] = True
    return Setup(tr, inc, model, P0, jnp.asarray(fix_index), jnp.asarray(step_mask),
                 tr.curved[fix_index], jnp.asarray(sigma), K, T, grade, noise)


def block_steps(cfg: StudyConfig, seconds: float = BLOCK_SECONDS) -> int | None:
    """The most IMU steps per covariance step that span at most ``seconds`` and divide the
    steps between stored epochs (the update interval's, or half of them with ``smooth``, which
    also stores mid-gap); None where that is one step (the per-step filters)."""
    st = prepare(cfg)
    dt = float(st.imu.dt[0])
    every = st.K // 2 if cfg.smooth and st.K % 2 == 0 else st.K
    n = max(d for d in range(1, every + 1) if every % d == 0 and d * dt <= seconds * (1 + 1e-9))
    return n if n > 1 else None


def check_block(cfg: StudyConfig) -> None:
    """Refuse a ``block`` that does not divide the steps between the stored epochs (the fixes;
    half-way between them with ``smooth``) before any run."""
    if cfg.block is None:
        return
    K = prepare(cfg).K
    every = K // 2 if cfg.smooth else K
    if every % cfg.block or (cfg.smooth and K % 2):
        raise ValueError(f"block={cfg.block} IMU steps must divide the {every} steps between "
                         f"{'stored epochs' if cfg.smooth else 'fixes'}")


def drifting_model(setup: Setup, drift_time: float = 3600.0) -> InsModel:
    """The study's INS model with sensor errors that random-walk by their 1σ over ``drift_time``
    [s]: what a particle filter on the full state needs (a transition density in every
    direction); the Gaussian filters use the random constants of ``setup.model``."""
    g = setup.grade
    drift = np.array([g.accel_bias, g.accel_sf, g.gyro_bias, g.gyro_sf]) / np.sqrt(drift_time)
    return setup.model.with_noise(bias_rw=drift)


def simulate_run(key, setup: Setup):
    """One run's filter inputs: prior, measurements (T, 3), controls, true sensor errors (12,)."""
    k_imu, k_fix, k_x0 = jax.random.split(key, 3)
    meas, err = imu_models.corrupt(k_imu, setup.imu, setup.grade, **noise_laws(setup.noise))
    m = setup.model
    idx = setup.fix_index
    noise = setup.sigma * jax.random.normal(k_fix, (idx.shape[0], 3))
    y_true = jax.vmap(lambda k: m.observation(truth_state(setup, k), None))(idx)
    ys = jnp.zeros((setup.T, 3)).at[idx - 1].set(y_true + noise)
    sig = jnp.broadcast_to(setup.sigma, (setup.T, 3))
    us = ins_inputs(meas.dv[: setup.T], meas.dtheta[: setup.T], meas.dt[: setup.T], sig)
    sensor = jnp.concatenate([err.accel_bias, err.accel_sf, err.gyro_bias, err.gyro_sf])
    return perturbed_prior(k_x0, m, truth_state(setup, 0), setup.P0), ys, us, sensor


def _layout(setup: Setup, method: Linearization, ys, us, every: int):
    """(model, ys, us, mask, save_every) the filter ``method`` runs on when storing every
    ``every`` IMU steps: the per-step model, or the interval model on blocks (the classic EKF:
    one block per stored epoch; the block filters: blocks of their ``steps``, default the same)."""
    if not isinstance(method, (HeldExtended, BlockExtended, BlockUnscented)):
        return setup.model, ys, us, setup.step_mask, every
    b = every if isinstance(method, HeldExtended) or method.steps is None else method.steps
    if every % b:
        raise ValueError(f"block={b} IMU steps must divide the {every} steps between stored epochs")
    # The study's fixes fall at block ends by construction (the setup may be traced here).
    return interval(setup.model), ys[b - 1::b], blocks_of(b, us), setup.step_mask[b - 1::b], every // b


def run_filter(setup: Setup, method: Linearization, prior, ys, us, save_every: int | None = None):
    """One filter (its linearization ``method``) over one run, stored every ``save_every`` steps
    (default: at the fix epochs). The classic EKF (:class:`~jaxnav.core.held.HeldExtended`)
    runs on the interval model, one step per stored block; the block filters
    (:class:`~jaxnav.core.held.BlockExtended`, :class:`~jaxnav.core.held.BlockUnscented`)
    on blocks of their ``steps`` (default: the stored interval)."""
    if isinstance(method, OpenLoop):
        return gaussian_filter(AboutNominal(setup.model), prior, ys, method=method,
                               us=nominal_inputs(setup.model, prior.mean, us), mask=setup.step_mask,
                               save_every=setup.K if save_every is None else save_every)
    model, ys, us, mask, every = _layout(setup, method, ys, us, setup.K if save_every is None else save_every)
    return gaussian_filter(model, prior, ys, method=method, us=us, mask=mask, save_every=every)


def run_filters(setup: Setup, cfg: StudyConfig, prior, ys, us, save_every: int | None = None) -> dict:
    """{name: FilterResult} for every filter of ``cfg``."""
    return {name: run_filter(setup, cfg.method(name), prior, ys, us, save_every) for name in cfg.filters}


def mid_gap_errors(setup: Setup, method: Linearization, prior, ys, us) -> tuple[jax.Array, jax.Array]:
    """Errors [m] half-way between fixes of the filter (free-inertial there) and of its smoother
    (the RTS smoother with the filter's linearization: RTS for the EKF, URTS for the UKF): the
    filter stores every K/2 steps, so every other stored epoch lies mid-gap. Returns
    (filtered, smoothed), each (J,)."""
    if isinstance(method, (HeldExtended, OpenLoop)):
        raise ValueError(f"smoothing (smooth=True) is not offered for {', '.join(READINGS)}")
    half = setup.K // 2
    if 2 * half != setup.K:
        raise ValueError(f"mid-gap scoring needs an even number of IMU steps per fix, got {setup.K}")
    model, ys, us, mask, every = _layout(setup, method, ys, us, half)
    res = gaussian_filter(model, prior, ys, method=method, us=us, mask=mask, save_every=every)
    # Over several blocks per stored epoch the smoother takes each epoch's cross-covariance from
    # the composed transition (as at every IMU step); the filter's predictions are the block ones.
    back = (Extended() if isinstance(method, BlockExtended) else
            Unscented(method.rule) if isinstance(method, BlockUnscented) else method)
    sm = gaussian_smoother(model, prior, res, method=back, us=us, save_every=every)
    mid = setup.fix_index - half
    return position_errors(setup, res.mean[0::2], mid), position_errors(setup, sm.mean[0::2], mid)


def scores(key, setup: Setup, methods: dict[str, Linearization]) -> dict:
    """One run of every filter on the same simulated data (one program: the run is simulated
    and compiled once): {name: pre-update 3-D errors (J,), NED errors (J, 3), NEES (J,)}."""
    prior, ys, us, sensor = simulate_run(key, setup)
    out = {}
    for name, method in methods.items():
        r = run_filter(setup, method, prior, ys, us)
        out[name] = {"error": pre_update_errors(setup, r), "ned": ned_errors(setup, r.pred_mean, setup.fix_index),
                     "nees": nees(setup, r, sensor)}
    return out


def mid_gap(key, setup: Setup, method: Linearization) -> dict:
    """One run: the filter's and its smoother's mid-gap errors (J,) each."""
    f, s = mid_gap_errors(setup, method, *simulate_run(key, setup)[:3])
    return {"filter": f, "smoother": s}


def run(cfg: StudyConfig = StudyConfig(), runs: int = 100, chunk: int = 25, seed: int = 0,
        progress: bool = True, workers: int = 1, pool=None) -> dict:
    """Monte Carlo over ``runs`` seeds (:func:`~jaxnav.core.montecarlo.monte_carlo`); per
    filter the run-averaged mean and std of the pre-update 3-D error over curved and straight
    fixes [m], of each NED component over all fixes, with standard errors, plus average NEES
    and timings. Run i of every filter uses the same key, so the filters see the same data.

    ``workers`` > 1 spreads the chunks over that many processes (results are identical); pass
    ``pool`` (:func:`~jaxnav.core.montecarlo.worker_pool`) to reuse workers over calls.
    compile_s: compile seconds (summed over the programs, the most any process spent on each);
    run_s: the rest of the wall time.
    """
    for name, v in (("runs", runs), ("chunk", chunk), ("workers", workers)):
        positive_int(name, v)
    setup = prepare(cfg)
    check_block(cfg)
    curved = np.asarray(setup.curved)
    out = {"config": {k: v for k, v in dataclasses.asdict(cfg).items() if k != "scenario_kwargs"}, "runs": runs,
           "fixes_per_run": int(setup.fix_index.shape[0]), "compile_s": 0.0, "run_s": 0.0, "workers": workers,
           "filters": {}}
    with contextlib.ExitStack() as stack:
        if pool is None and workers > 1:  # one pool for every program of the study
            pool = stack.enter_context(worker_pool(min(workers, -(-runs // min(chunk, runs)))))
        mc = functools.partial(monte_carlo, runs=runs, chunk=chunk, seed=seed, progress=progress, pool=pool)
        _run_filters(cfg, setup, mc, out)
    out["fix_times"] = np.asarray(setup.truth.t[setup.fix_index]).tolist()
    out["fix_curved"] = curved.tolist()
    return out


def gap_turned(setup: Setup) -> np.ndarray:
    """(J,) whether the gap before each fix (since the previous fix, or the start) held a curved
    epoch."""
    curved, idx = np.asarray(setup.truth.curved), np.asarray(setup.fix_index)
    return np.array([curved[a:b + 1].any() for a, b in zip(np.concatenate([[0], idx[:-1]]), idx)])


def _run_filters(cfg: StudyConfig, setup: Setup, mc: Callable, out: dict) -> None:
    curved, turned = np.asarray(setup.curved), gap_turned(setup)
    runs = out["runs"]
    methods = {name: cfg.method(name) for name in cfg.filters}
    raw_all, timing = mc(scores, (setup, methods), desc=f"{' + '.join(cfg.filters)}, {runs} runs")
    out["compile_s"] += timing.compile_s
    out["run_s"] += timing.run_s
    for name, method in methods.items():
        err, ned, ne = (raw_all[name][k] for k in ("error", "ned", "nees"))
        stats = {"curved": summary(err[:, curved]), "straight": summary(err[:, ~curved]),
                 "ned": {axis: summary(ned[:, :, i]) for i, axis in enumerate(("north", "east", "down"))},
                 "nees_mean": float(ne.mean()), "nees_se": standard_error(ne.mean(axis=1)),
                 "nees_median_run": float(np.median(ne.mean(axis=1))), "per_run_nees": ne.mean(axis=1).tolist(),
                 "mean_error_by_fix": err.mean(axis=0).tolist(),
                 # per-run stds, for paired comparisons of filters run on the same data; straight
                 # fixes also split by whether the gap before them held a turn
                 "per_run_std": {label: (err[:, sel].std(axis=1, ddof=1).tolist() if sel.sum() > 1 else [])
                                 for label, sel in (("curved", curved), ("straight", ~curved),
                                                    ("straight_after_turn", ~curved & turned),
                                                    ("straight_clear", ~curved & ~turned))}}
        if cfg.smooth:
            gap, timing = mc(mid_gap, (setup, method), desc=f"{name}+{SMOOTHERS[name]} mid-gap, {runs} runs")
            out["compile_s"] += timing.compile_s
            out["run_s"] += timing.run_s
            f_err, s_err = gap["filter"].mean(axis=1), gap["smoother"].mean(axis=1)
            stats["mid_gap"] = {"filter": float(f_err.mean()), "filter_se": standard_error(f_err),
                                "smoother": float(s_err.mean()), "smoother_se": standard_error(s_err)}
        out["filters"][name] = stats


def format_table(res: dict) -> str:
    c = res["config"]
    cov = "at every IMU step" if not c.get("block") else f"once per {c['block']} IMU steps"
    lines = [f"{c['scenario']}, {c['grade']}, {c['noise']} noise, {c['ranging']} fixes every {c['interval']} s, "
             f"covariance {cov}, "
             f"{res['runs']} runs x {res['fixes_per_run']} fixes; pre-update 3-D position error [cm] (mean over runs ± s.e.)",
             f"{'filter':11s} {'curved std':>16s} {'straight std':>16s} {'curved mean':>16s} {'straight mean':>16s} "
             f"{'NEES/21':>13s}"]
    for name, s in res["filters"].items():
        f = lambda d, k: f"{100 * d[k]:7.2f} ± {100 * d[k + '_se']:5.2f}"  # noqa: E731
        lines.append(f"{name:11s} {f(s['curved'], 'std'):>16s} {f(s['straight'], 'std'):>16s} "
                     f"{f(s['curved'], 'mean'):>16s} {f(s['straight'], 'mean'):>16s} "
                     f"{s['nees_mean'] / 21:6.3f} ± {s['nees_se'] / 21:.3f}")
    smoother = SMOOTHERS
    for name, s in res["filters"].items():
        if "mid_gap" in s:
            g = s["mid_gap"]
            lines.append(f"mid-gap 3-D error, {name} {100 * g['filter']:.2f} ± {100 * g['filter_se']:.2f} cm, "
                         f"{name}+{smoother[name]} {100 * g['smoother']:.2f} ± {100 * g['smoother_se']:.2f} cm")
    lines.append(f"compile {res['compile_s']:.1f} s, run {res['run_s']:.1f} s")
    return "\n".join(lines)


def plot(res: dict, path) -> None:
    """PNG of the run-averaged pre-update error at each fix, curved fixes shaded: the first
    filter's error on top and, below, each other filter's difference from it (the filters
    differ by far less than the error, so drawn on one axis they would hide each other)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(res["fix_times"])
    curved = np.asarray(res["fix_curved"])
    names = list(res["filters"])
    err = {n: 100 * np.asarray(res["filters"][n]["mean_error_by_fix"]) for n in names}
    rows = 2 if len(names) > 1 else 1
    fig, axes = plt.subplots(rows, 1, figsize=(10, 2.2 + 2.2 * rows), sharex=True, squeeze=False, layout="constrained")
    c = res["config"]
    panels = [(names[0], err[names[0]], f"{names[0]}: pre-update 3-D error [cm]")]
    if rows > 1:
        panels.append((None, None, f"difference from {names[0]} [mm]"))
    for ax, (name, y, label) in zip(axes[:, 0], panels):
        if name is not None:
            ax.plot(t, y, lw=0.8, color="C0", label=name)
        else:
            for i, other in enumerate(names[1:], start=1):
                ax.plot(t, 10 * (err[other] - err[names[0]]), lw=0.8, color=f"C{i}", label=f"{other} − {names[0]}")
            ax.axhline(0.0, color="0.4", lw=0.6)
        lo, hi = ax.get_ylim()
        ax.fill_between(t, lo, hi, where=curved, color="0.88", step="mid", label="curved section", zorder=0)
        ax.set_ylim(lo, hi)
        ax.set_ylabel(label)
        ax.legend(ncol=3, loc="upper right", fontsize=8)
    axes[0, 0].set_title(f"{c['scenario']}, {c['grade']}, {c['ranging']} fixes every {c['interval']} s, "
                         f"mean over {res['runs']} runs")
    axes[-1, 0].set_xlabel("time [s]")
    fig.savefig(path, dpi=120)
    plt.close(fig)
