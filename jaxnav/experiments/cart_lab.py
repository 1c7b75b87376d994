"""The report's cart laboratory study (§4, Figures 16-19) in simulation.

A cart carries a laboratory IMU (report Table 6: H764G, HG1700, HG1900) at 100 Hz around the
course of :func:`jaxnav.sim.scenarios.cart_lab` (28 ground marks 0.3048 m apart, about 4 s
apart, 4 straight and 4 curved sections). The marks are surveyed: a position update (σ 1 cm
per axis) is taken at every ``every``-th mark (2: about 8 s outages, 3: about 12 s) and the
smoothers are scored at the marks skipped, as the report scores them (§4.2.1): the standard
deviation of the 3-D error of the smoothed position, pooled over the runs and the straight (or
the curved) skipped marks (8 and 6 marks per run at every 2nd, 9 and 9 at every 3rd: 40 and 30,
then 45 and 45 comparisons over 5 runs), with a leave-one-run-out jackknife standard error. The
smoothers, all on the 21-state INS model (:mod:`jaxnav.nav.ins_model`):

- EKS, UKS: the EKF / UKF (α = 0.15, the report's) with the RTS / unscented RTS smoother;
- AEKS, AUKS: their adaptive versions; ``q_adapt`` picks the adaptation of Q: 'noise' the
  report's covariance matching (eq 24, window ``window`` fixes) kept to the components where
  the model has process noise, 'all' eq 24 in all 21 components as printed, 'scale'
  :class:`~jaxnav.ScaleMatching` (jaxnav's default) over every fix of the run;
- NN-AEKS, NN-AUKS: the NN-aided adaptive smoothers, the network (the report's 9 inputs,
  16-24 sigmoid units) trained at the fixes and standing in at the skipped marks.

``also_adapt`` runs AEKS and AUKS again under other adaptations, beside the rest, as
"AEKS [all]" and so on. The marks are evenly spaced in time (K IMU steps apart, K = the mark
interval rounded to the IMU rate), so the filters store exactly the mark epochs. ``q_scale``
multiplies the filters' process noise (VRW², ARW²) against the simulated sensor's, to mimic a
user whose Q is off (the simulation otherwise gives the filter the true Q, which a laboratory
filter never has).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..core.linearization import Extended, Unscented
from ..core.montecarlo import monte_carlo
from ..core.sigma_points import ScaledSigmaPoints
from ..filters.adaptation import CovarianceMatching, ScaleMatching
from ..filters.adaptive import adaptive_filter
from ..filters.gaussian import gaussian_filter
from ..filters.nn_adaptive import InnovationNetwork, nn_adaptive_filter
from ..learn.network import Network
from ..nav import imu as imu_models
from ..nav.imu import DEG, Grade
from ..nav.ins_model import InsModel, dynamics_features, ins_inputs, perturbed_prior, prior_cov
from ..sim import scenarios
from ..smoothers.rts import gaussian_smoother
from .metrics import jackknife_se, ned_errors, section_std, truth_state

METHODS = ("EKS", "UKS", "AEKS", "AUKS", "NN-AEKS", "NN-AUKS")
ADAPTED = ("AEKS", "AUKS")  # the methods ``also_adapt`` repeats
Q_ADAPT = ("noise", "all", "scale")
GRADES = ("H764G", "HG1700-lab", "HG1900")  # report Table 6


@dataclass(frozen=True)
class CartLabConfig:
    """grade: a key of ``imu.GRADES`` (Table 6: 'H764G', 'HG1700-lab', 'HG1900'); every: a fix
    at every ``every``-th mark; sigma: fix σ per axis [m]; methods: a subset of METHODS;
    window: fixes in the covariance-matching window; q_scale: filter Q / true Q; alpha: the
    UKF's α (the report's 0.15); init_sigma: prior σ of position [m], velocity [m/s], attitude
    [rad]; buffer, min_pairs, train_steps: the network's training (see
    :class:`~jaxnav.filters.nn_adaptive.InnovationNetwork`); q_adapt: 'noise' adapts Q by
    covariance matching only in the components where the model has process noise (δv and ψ),
    'all' in all 21 (the report's K Ĉ Kᵀ whole, which puts most of it on position), 'scale' by
    :class:`~jaxnav.ScaleMatching` (a scale on the model's Q, fitted from the third fix on over
    all of them); also_adapt: further values of q_adapt run for AEKS and AUKS beside the rest;
    stop_at_noise: training stops once the network's mean squared error is below the fix
    variance σ² (else only train_steps stop it)."""

    grade: str = "H764G"
    every: int = 2
    sigma: float = 0.01
    methods: tuple = METHODS
    window: int = 4
    q_scale: float = 1.0
    alpha: float = 0.15
    init_sigma: tuple = (0.01, 0.01, 0.1 * DEG)
    buffer: int = 30
    min_pairs: int = 4
    train_steps: int = 10
    q_adapt: str = "noise"
    also_adapt: tuple = ()
    stop_at_noise: bool = True

    def __post_init__(self):
        object.__setattr__(self, "methods", tuple(self.methods))
        object.__setattr__(self, "also_adapt", tuple(self.also_adapt))
        object.__setattr__(self, "init_sigma", tuple(self.init_sigma))
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown:
            raise ValueError(f"methods must be among {METHODS}, got {unknown}")
        if self.grade not in imu_models.GRADES:
            raise ValueError(f"grade must be one of {sorted(imu_models.GRADES)}, got {self.grade!r}")
        if isinstance(self.every, bool) or not isinstance(self.every, int) or not 2 <= self.every <= 13:
            raise ValueError(f"every must be an integer in [2, 13] (a mark to score between fixes), got {self.every!r}")
        for name, values in (("q_adapt", (self.q_adapt,)), ("also_adapt", self.also_adapt)):
            if any(v not in Q_ADAPT for v in values):
                raise ValueError(f"{name} must be among {Q_ADAPT}, got {values}")
        if not self.q_scale > 0:
            raise ValueError(f"q_scale must be positive, got {self.q_scale!r}")


class Setup(eqx.Module):
    """Shared by the runs: truth, error-free increments, the filters' model, prior covariance;
    marks (28,) their IMU epochs; fix_mask, aid_mask (T,) the steps ending at a fix mark / a
    skipped mark; scored, curved (27,) per stored mark (marks 1..27); K steps between marks;
    fixes: the fix marks after the first; noise_mask: the tangent components where the model has
    process noise."""

    truth: object
    imu: object
    model: InsModel
    P0: jax.Array
    marks: jax.Array
    fix_mask: jax.Array
    aid_mask: jax.Array
    scored: jax.Array
    curved: jax.Array
    sigma: jax.Array
    K: int = eqx.field(static=True)
    T: int = eqx.field(static=True)
    fixes: int = eqx.field(static=True)
    grade: Grade = eqx.field(static=True)
    noise_mask: tuple = eqx.field(static=True)


def prepare(cfg: CartLabConfig) -> Setup:
    """The study's :class:`Setup` (cached per setting it reads)."""
    return _prepare(cfg.grade, cfg.every, cfg.sigma, cfg.q_scale, cfg.init_sigma)


@functools.lru_cache(maxsize=1)
def _course() -> scenarios.Scenario:
    return scenarios.cart_lab()  # the truth and increments, shared by every IMU and fix spacing


@functools.lru_cache(maxsize=8)
def _prepare(grade_name, every, sigma, q_scale, init_sigma) -> Setup:
    sc = _course()
    tr, inc = sc.truth, sc.imu
    dt = float(inc.dt[0])
    n_marks = int(sc.marks.shape[0])
    # Marks K IMU steps apart (the mark interval rounded to the IMU rate), all within the course.
    K = round(float(sc.marks[1] - sc.marks[0]) / dt)
    if (n_marks - 1) * K > inc.dt.shape[0]:
        K -= 1
    T = (n_marks - 1) * K
    grade = imu_models.GRADES[grade_name]
    origin = jnp.stack([tr.lat[0], tr.lon[0], tr.h[0]])
    scale = np.sqrt(q_scale)
    model = InsModel(origin, grade.vrw * scale, grade.arw * scale)
    marks = np.arange(n_marks) * K
    fix = np.arange(n_marks) % every == 0
    fix_mask, aid_mask = np.zeros(T, bool), np.zeros(T, bool)
    fix_mask[marks[fix][1:] - 1] = True
    aid_mask[marks[~fix] - 1] = True
    return Setup(jax.tree.map(lambda a: a[: T + 1], tr), jax.tree.map(lambda a: a[:T], inc), model,
                 prior_cov(grade, *init_sigma), jnp.asarray(marks), jnp.asarray(fix_mask), jnp.asarray(aid_mask),
                 jnp.asarray(~fix[1:]), jnp.asarray(np.asarray(tr.curved)[marks[1:]]),
                 jnp.full(3, sigma), K, T, int(fix_mask.sum()), grade, noise_components(model, dt))


def noise_components(model: InsModel, dt: float) -> tuple:
    """The tangent components (21,) where ``model`` has process noise, as a static tuple."""
    u = jax.tree.map(lambda a: a[0], ins_inputs(jnp.zeros((1, 3)), jnp.zeros((1, 3)), jnp.full(1, dt), jnp.zeros((1, 3))))
    return tuple(bool(q > 0) for q in np.diag(np.asarray(model.transition_cov(None, u))))


def simulate_run(key, setup: Setup):
    """One run: prior, noisy antenna positions (T, 3) at every step (the filters' mask picks the
    fix marks), controls."""
    k_imu, k_fix, k_x0 = jax.random.split(key, 3)
    meas, _ = imu_models.corrupt(k_imu, setup.imu, setup.grade)
    m = setup.model
    y_true = jax.vmap(lambda k: m.observation(truth_state(setup, k), None))(jnp.arange(1, setup.T + 1))
    ys = y_true + setup.sigma * jax.random.normal(k_fix, (setup.T, 3))
    us = ins_inputs(meas.dv, meas.dtheta, meas.dt, jnp.broadcast_to(setup.sigma, (setup.T, 3)))
    return perturbed_prior(k_x0, m, truth_state(setup, 0), setup.P0), ys, us


@dataclass(frozen=True)
class Smoother:
    """One method of the study as a run function: ``(key, setup) -> NED errors (27, 3) [m]`` of
    the smoothed position at marks 1..27 (hashable by value, so each method compiles once)."""

    method: str
    window: int = 4
    alpha: float = 0.15
    buffer: int = 30
    min_pairs: int = 4
    train_steps: int = 10
    q_adapt: str = "noise"
    tol: float = 0.0
    with_pairs: bool = False

    def __call__(self, key, setup: Setup, start=None):
        """``start``: the NN methods' (network, :class:`~jaxnav.filters.nn_adaptive.Pairs`) to
        begin from (trained elsewhere; None: untrained, empty). With ``with_pairs`` also the run's
        own (features, innovation) at each stored mark ((27, 9), (27, 3); the fixes' are the
        network's training pairs), as :func:`mark_pairs` gives them."""
        prior, ys, us = simulate_run(key, setup)
        lin = Extended() if self.method.endswith("EKS") else Unscented(ScaledSigmaPoints(self.alpha))
        model, K, mask = setup.model, setup.K, setup.fix_mask
        if self.q_adapt == "scale":  # every fix of the run in the fit, from the third on
            matching = ScaleMatching(window=setup.fixes, min_entries=min(3, setup.fixes))
        else:
            matching = CovarianceMatching(window=self.window, q_mask=setup.noise_mask if self.q_adapt == "noise" else None)
        if self.method.startswith("NN"):
            net, pairs = start if start is not None else (Network(9, 3, key=jax.random.PRNGKey(0)), None)
            aid = InnovationNetwork(net, dynamics_features, self.buffer, self.min_pairs, self.train_steps, self.tol,
                                    pairs=pairs)
            res = nn_adaptive_filter(model, prior, ys, method=lin, aid=aid, aid_epochs=setup.aid_mask,
                                     adaptive=matching, us=us, mask=mask, save_every=K).filter
        elif self.method.startswith("A"):
            res = adaptive_filter(model, prior, ys, method=lin, adaptive=matching, us=us, mask=mask, save_every=K)
        else:
            res = gaussian_filter(model, prior, ys, method=lin, us=us, mask=mask, save_every=K)
        sm = gaussian_smoother(model, prior, res, method=lin, us=us, save_every=K)
        errors = ned_errors(setup, sm.mean, setup.marks[1:])
        return (errors, mark_pairs(prior, res)) if self.with_pairs else errors


def mark_pairs(prior, res) -> tuple[jax.Array, jax.Array]:
    """The network's (features, innovation) pairs at every stored mark of a filter result
    ((27, 9), (27, 3)): the report's dynamics features of the predicted state against the state
    at the previous mark (each a fix or an aid epoch), and the innovation (zero where no fix)."""
    last = jnp.concatenate([prior.mean[None], res.mean[:-1]])
    return jax.vmap(dynamics_features)(res.pred_mean, last), res.innovation


def smoother(cfg: CartLabConfig, method: str, q_adapt: str | None = None) -> Smoother:
    """The run function of ``method`` under ``cfg`` (its adaptation ``q_adapt``, default the config's)."""
    return Smoother(method, cfg.window, cfg.alpha, cfg.buffer, cfg.min_pairs, cfg.train_steps, q_adapt or cfg.q_adapt,
                    cfg.sigma**2 if cfg.stop_at_noise else 0.0)


def entries(cfg: CartLabConfig) -> dict[str, Smoother]:
    """The study's smoothers by name: ``cfg.methods``, then AEKS and AUKS under each of
    ``cfg.also_adapt`` ("AEKS [all]")."""
    out = {m: smoother(cfg, m) for m in cfg.methods}
    for q in cfg.also_adapt:
        out.update({f"{m} [{q}]": smoother(cfg, m, q) for m in ADAPTED if m in cfg.methods and q != cfg.q_adapt})
    return out


def section(err: np.ndarray, select: np.ndarray, runs: np.ndarray | None = None) -> float:
    """The report's score: the standard deviation of the 3-D error (√ of the summed variances of
    north, east and down) over errors err (R, 27, 3) [m], pooled over the runs ``runs`` (default
    all) and the selected marks (27,); NaN with fewer than two."""
    e = err[slice(None) if runs is None else runs][:, select]
    return section_std(e.reshape(-1, 3), np.ones(e.shape[0] * e.shape[1], bool))


def scores(err: np.ndarray, select: np.ndarray) -> dict:
    """The pooled std [m] of errors err (R, 27, 3) at the selected marks, its leave-one-run-out
    jackknife standard error, and the pooled RMS of the 3-D errors there."""
    norms = np.linalg.norm(err[:, select], axis=-1)
    return {"std": section(err, select), "se": jackknife_se(lambda idx: section(err, select, idx), err.shape[0]),
            "rms": float(np.sqrt(np.mean(norms**2))) if norms.size else float("nan")}


def run(cfg: CartLabConfig = CartLabConfig(), runs: int = 5, chunk: int = 5, seed: int = 0,
        progress: bool = True) -> dict:
    """Every smoother of ``cfg`` (:func:`entries`) over ``runs`` paired runs (run i of each sees
    the same data). Per smoother: its errors (runs, 27, 3) [m] at marks 1..27, compile and run
    seconds, and per section ('straight', 'curved') the :func:`scores` at the scored marks."""
    setup = prepare(cfg)
    scored, curved = np.asarray(setup.scored), np.asarray(setup.curved)
    out = {"config": dataclasses.asdict(cfg), "runs": runs, "scored_marks": int(scored.sum()),
           "curved_marks": int((scored & curved).sum()), "scored": scored.tolist(), "curved": curved.tolist(),
           "methods": {}}
    for name, fn in entries(cfg).items():
        err, timing = monte_carlo(fn, (setup,), runs=runs, chunk=chunk, seed=seed, progress=progress,
                                  desc=f"{cfg.grade} every {cfg.every} {name}")
        err = np.asarray(err)
        stats = {"compile_s": timing.compile_s, "run_s": timing.run_s, "errors": np.round(err, 7).tolist()}
        for sec, sel in (("straight", scored & ~curved), ("curved", scored & curved)):
            stats[sec] = scores(err, sel)
        out["methods"][name] = stats
    return out
