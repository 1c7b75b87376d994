"""The report's hand-held tests (§4.3, Figures 23-24) in simulation.

An HG1900 at 100 Hz on the sweep (7.2 m in 22 s) or swing (5.6 m in 14 s) trajectory; a
camera tracks the detector at 5 Hz with σ ``cam_sigma`` per axis. A filter uses every
(5 / rate)-th camera fix (5, 2.5, 1, 0.5, 0.25 Hz) and is scored at the 5 Hz epochs it did
not use (at 5 Hz, at all of them), against the truth. The score per run and section
(straight, curved: |heading change| ≥ 20°) is the standard deviation of the 2-D error,
√(var e_N + var e_E); the report averages it over five runs.

Smoothers compared, all on the same 19-state model (:mod:`jaxnav.nav.handheld_model`):
- EKS: the EKF at 100 Hz and its RTS smoother at the 5 Hz epochs;
- EKS-held: the same with the transition matrix formed at the first step after each fix and
  held over the gap to the next (:mod:`jaxnav.core.gap_held`), the classic reading of the
  report's EKF;
- UPS(N): the UPF on the 5 Hz interval model (sigma points through the 20 IMU steps of each
  interval) and the report's unscented particle smoother (eq 28); with ``proposal='block'``
  the interval's noise is fixed along the EKF's path (:func:`~jaxnav.interval_noise`) and
  the particles' and lineages' sigma points take each interval as one combined step
  (``upf(block=True)``, ``ups(block=True)``);
- RBPS(N): the RBPF on the interval model with the report's split (eqs 37-38) and its
  smoother;
- RBPS-att(N): jaxnav's alternative split (only the angles sampled), see the README.

The particle filters need a transition density on every state, so the sensor errors carry a
small random walk (``sensor_drift_time``: each drifts by its 1σ over that time); the EKS uses
the same model.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ..core.gap_held import GivenJacobian, HeldInputs, gap_held_jacobians
from ..core.gaussian import Gaussian
from ..core.interval import blocks_of, interval, interval_noise
from ..core.montecarlo import monte_carlo, worker_pool
from ..filters.gaussian import ekf
from ..filters.particle import upf
from ..filters.rbpf import rbpf, rbupf
from ..nav.handheld_model import SPLITS, handheld_model
from ..nav.imu import GRADES, corrupt
from ..nav.ins_model import ins_inputs
from ..sim import scenarios
from ..smoothers.particle import rbps, ups
from ..smoothers.rts import rts
from .metrics import section_std

Array = jax.Array
CAMERA_RATE = 5.0
# RBPS: the report's split (position, velocity, attitude sampled) with bootstrap draws;
# RBPS-UPF: the same split with the sampled states drawn by a per-particle UKF (rbupf), the
# report's filter; RBPS-att: only the attitude sampled (jaxnav's alternative).
# EKS-held: the EKS with its transition matrix formed after each fix and held over the gap to the
# next (jaxnav.core.gap_held), the classic reading of the report's EKF.
METHODS = ("EKS", "UPS", "RBPS", "RBPS-att", "RBPS-UPF", "EKS-held")


@dataclass(frozen=True)
class HandheldConfig:
    """scenario: 'sweep' or 'swing'; grade: IMU (report: HG1900); cam_sigma [m];
    rates [Hz] of the fixes used; ups_particles, rbps_particles (report: 200, 20);
    prior_sigma: initial σ of (position [m], velocity [m/s], roll/pitch [rad], yaw [rad]);
    sensor_drift_time [s]; methods: a subset of METHODS; proposal: the UPS's, 'steps'
    (sigma points through every IMU step, the interval's noise at each particle) or 'block'
    (see the module doc)."""

    scenario: str = "sweep"
    grade: str = "HG1900"
    cam_sigma: float = 0.005
    rates: tuple[float, ...] = (5.0, 2.5, 1.0, 0.5, 0.25)
    ups_particles: int = 200
    rbps_particles: int = 20
    prior_sigma: tuple[float, float, float, float] = (0.005, 0.005, 1e-3, 5e-3)
    sensor_drift_time: float = 3600.0
    methods: tuple[str, ...] = field(default=METHODS)
    proposal: str = "steps"

    def __post_init__(self):
        if self.proposal not in ("steps", "block"):
            raise ValueError(f"proposal must be 'steps' or 'block', got {self.proposal!r}")


class Setup:
    """Truth and models for one configuration (built once, shared by the runs). Built from the
    configuration alone, so setups compare by it: a worker process that unpickles one with
    each batch of runs still finds the program it compiled for the first."""

    def __eq__(self, other):
        return isinstance(other, Setup) and other.cfg == self.cfg

    def __hash__(self):
        return hash(self.cfg)

    def __init__(self, cfg: HandheldConfig):
        make = {"sweep": scenarios.handheld_sweep, "swing": scenarios.handheld_swing}[cfg.scenario]
        sc = make()
        self.cfg = cfg
        self.grade = g = GRADES[cfg.grade]
        self.dt = float(sc.imu.dt[0])
        self.K = round(1.0 / (CAMERA_RATE * self.dt))  # IMU steps per camera epoch
        T = (sc.imu.dt.shape[0] // self.K) * self.K
        self.imu = jax.tree_util.tree_map(lambda a: a[:T], sc.imu)
        tr = sc.truth
        origin = (float(tr.lat[0]), float(tr.lon[0]), float(tr.h[0]))
        drift = np.array([g.accel_bias, g.accel_sf, g.gyro_bias, g.gyro_sf]) / np.sqrt(cfg.sensor_drift_time)
        self.models = {s: handheld_model(origin, self.dt, g.vrw, g.arw, cfg.cam_sigma, tuple(drift), split=s)
                       for s in SPLITS}
        nav = self.models["navigation"]
        yaw = np.unwrap(np.asarray(tr.euler[: T + 1, 2]))
        self.x_true = jnp.concatenate([nav.dynamics.to_local(tr.lat[: T + 1], tr.lon[: T + 1]),
                                       tr.v_ned[: T + 1, :2], tr.euler[: T + 1, :2], jnp.asarray(yaw)[:, None]], 1)
        self.epochs = np.arange(self.K, T + 1, self.K)  # camera epochs (IMU epoch index)
        self.curved = np.asarray(tr.curved)[self.epochs]
        s = np.concatenate([np.repeat(cfg.prior_sigma[:2], 2), np.repeat(cfg.prior_sigma[2], 2), cfg.prior_sigma[3:]])
        self.nav_sigma = jnp.asarray(s)
        self.sensor_sigma = jnp.asarray(np.repeat([g.accel_bias, g.accel_sf, g.gyro_bias, g.gyro_sf], 3))

    @property
    def T(self) -> int:
        return self.imu.dt.shape[0]


def simulate(setup: Setup, key: Array):
    """One run: the prior (navigation split), measured controls (T,), camera fixes (T, 2) at
    the camera epochs (zero elsewhere)."""
    k_imu, k_prior, k_cam = jax.random.split(key, 3)
    meas, _ = corrupt(k_imu, setup.imu, setup.grade)
    us = ins_inputs(meas.dv, meas.dtheta, meas.dt, jnp.zeros((setup.T, 3)))
    x0 = setup.x_true[0] + setup.nav_sigma * jax.random.normal(k_prior, (7,))
    sig = jnp.concatenate([setup.nav_sigma, setup.sensor_sigma])
    prior = Gaussian(jnp.concatenate([x0, jnp.zeros(12)]), jnp.diag(sig**2))
    ys = setup.x_true[1:, :2] + setup.cfg.cam_sigma * jax.random.normal(k_cam, (setup.T, 2))
    return prior, us, ys


_simulate = jax.jit(simulate, static_argnums=0)


def fix_mask(setup: Setup, rate: float) -> np.ndarray:
    """(T,) bool: the IMU steps whose fix a filter at ``rate`` [Hz] uses."""
    every = round(CAMERA_RATE / rate)
    if abs(every * rate - CAMERA_RATE) > 1e-9:
        raise ValueError(f"rate must divide {CAMERA_RATE} Hz, got {rate}")
    m = np.zeros(setup.T, bool)
    m[setup.epochs[every - 1::every] - 1] = True
    return m


def _reorder(prior: Gaussian, order) -> Gaussian:
    o = jnp.asarray(order)
    return Gaussian(prior.mean[o], prior.cov[o][:, o])


@partial(jax.jit, static_argnums=(0, 1))
def _eks(setup: Setup, held: bool, mask: Array, prior: Gaussian, us, ys: Array) -> Array:
    nav = setup.models["navigation"]
    if held:
        us = HeldInputs(gap_held_jacobians(nav, prior, ys, us=us, mask=mask), us)
        nav = GivenJacobian(nav)
    res = ekf(nav, prior, ys, us=us, mask=mask, save_every=setup.K)
    return setup.models["navigation"].position(rts(nav, prior, res, us=us, save_every=setup.K).mean)


@partial(jax.jit, static_argnums=(0, 1))
def _particle(setup: Setup, method: str, block_mask: Array, prior: Gaussian, us, ys: Array, key: Array) -> Array:
    cfg = setup.cfg
    yb, ub = ys[setup.K - 1::setup.K], blocks_of(setup.K, us)
    k = jax.random.fold_in(key, METHODS.index(method))
    if method == "UPS":
        nav = setup.models["navigation"]
        im, block = interval(nav), cfg.proposal == "block"
        if block:  # the interval's noise along the EKF's path, as the INS particle study fixes it
            mask = jnp.zeros(setup.T, bool).at[setup.K - 1::setup.K].set(block_mask)
            ekf_path = ekf(nav, prior, ys, us=us, mask=mask, save_every=setup.K).mean
            ub = interval_noise(nav, jnp.concatenate([prior.mean[None], ekf_path[:-1]]), ub)
        res = upf(im, prior, yb, key=k, num_particles=cfg.ups_particles, us=ub, mask=block_mask, keep_particles=True,
                  block=block)
        return nav.position(ups(im, prior, res, us=ub, block=block).mean)
    model = setup.models["attitude" if method == "RBPS-att" else "navigation"]
    im = interval(model)
    filt = rbupf if method == "RBPS-UPF" else rbpf
    res = filt(im, _reorder(prior, model.dynamics.order), yb, key=k, num_particles=cfg.rbps_particles, us=ub,
               mask=block_mask, keep_particles=True)
    return model.position(rbps(im, res, us=ub).mean)


def smoothed_positions(setup: Setup, rate: float, key: Array) -> dict[str, Array]:
    """One run at one fix rate: each method's smoothed (p_N, p_E) (J, 2) at the camera epochs.
    One compiled program per method; the fix rate is data (a mask), so it compiles once."""
    mask = fix_mask(setup, rate)
    block_mask = jnp.asarray(mask[setup.K - 1::setup.K])
    data = _simulate(setup, key)  # one run's data, shared by the methods
    return {m: _eks(setup, m == "EKS-held", jnp.asarray(mask), *data) if m.startswith("EKS")
            else _particle(setup, m, block_mask, *data, key) for m in setup.cfg.methods}


def scored_epochs(setup: Setup, rate: float) -> np.ndarray:
    """(J,) bool: the camera epochs a filter at ``rate`` is scored on (those it did not use;
    all of them at the camera rate)."""
    if rate >= CAMERA_RATE:
        return np.ones(len(setup.epochs), bool)
    return ~fix_mask(setup, rate)[setup.epochs - 1]


@dataclass(frozen=True)
class _Smoothed:
    """One run of one method: its smoothed (p_N, p_E) (J, 2) at the camera epochs, given the
    fix masks (the fix rate is data, so every rate shares the method's program)."""

    setup: Setup
    method: str

    def __call__(self, key, mask, block_mask):
        data = _simulate(self.setup, key)
        if self.method.startswith("EKS"):
            return _eks(self.setup, self.method == "EKS-held", mask, *data)
        return _particle(self.setup, self.method, block_mask, *data, key)


def run(cfg: HandheldConfig, runs: int = 5, seed: int = 0, progress: bool = False, workers: int = 1,
        pool=None) -> dict:
    """The comparison over ``runs`` runs (the shared Monte Carlo runner, one run per batch:
    the particle smoothers' lineages are large), spread over ``workers`` processes (or a
    :func:`~jaxnav.core.montecarlo.worker_pool` ``pool`` reused across calls). Returns
    {method: {rate: {'straight': [per-run std cm], 'curved': [...]}}}."""
    setup = Setup(cfg)
    stats = {m: {r: {"straight": [], "curved": []} for r in cfg.rates} for m in cfg.methods}
    truth = np.asarray(setup.x_true[setup.epochs, :2])
    with contextlib.ExitStack() as stack:
        if pool is None and workers > 1 and runs > 1:  # one pool for every method and rate
            pool = stack.enter_context(worker_pool(min(workers, runs)))
        for rate in cfg.rates:
            scored = scored_epochs(setup, rate)
            mask = fix_mask(setup, rate)
            for m in cfg.methods:
                pos, _ = monte_carlo(_Smoothed(setup, m), (mask, mask[setup.K - 1::setup.K]), runs=runs, chunk=1,
                                     seed=seed, progress=progress, desc=f"{cfg.scenario} {m} at {rate:g} Hz", pool=pool)
                for p in pos:
                    for sec, sel in (("straight", ~setup.curved), ("curved", setup.curved)):
                        stats[m][rate][sec].append(100 * section_std(p - truth, scored & sel))
    return stats
