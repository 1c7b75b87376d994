"""Parameter sweeps of the INS study (``jaxnav sweep``): filter settings × IMU × fix interval ×
Monte Carlo runs, resumable (:func:`jaxnav.learn.sweep`).

Traced parameters, one compilation for all their values: ``alpha``, ``beta``, ``kappa`` (the
UKF's sigma points), ``q_scale`` (the filter's process noise over the true one: both noise
densities × √q_scale) and ``r_scale`` (the fixes' assumed variance over the true one). Static
parameters, one compilation per combination: ``filter`` ('EKF' or 'UKF'), ``grade`` (a key of
``jaxnav.nav.imu.GRADES``), ``interval`` (s between fixes) and ``noise`` ('gaussian',
'uniform', 'apd'). Missing parameters take the defaults below. Run r uses the same key at every
grid point, so points are compared on the same simulated data (for equal static values).

Per run: the pre-update 3-D position error's mean and std over curved and straight fixes [m],
the average NEES per state (1 for a consistent filter) and the fixes' negative log-likelihood.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..core.linearization import Extended, Unscented
from ..core.sigma_points import ScaledSigmaPoints
from ..filters.gaussian import gaussian_filter
from ..learn.sweep import sweep
from . import ins_study as S

TRACED = {"alpha": 1.0, "beta": 2.0, "kappa": 0.0, "q_scale": 1.0, "r_scale": 1.0}
STATIC = {"filter": "UKF", "grade": "HG1700", "interval": 1.0, "noise": "gaussian"}
OUTPUTS = ("curved_mean", "curved_std", "straight_mean", "straight_std", "nees", "nll")


def _config(base: S.StudyConfig, static: dict) -> S.StudyConfig:
    p = {**STATIC, **static}  # StudyConfig checks the filter, grade and noise law
    if not float(p["interval"]) > 0:
        raise ValueError(f"interval must be positive [s], got {p['interval']!r}")
    return dataclasses.replace(base, grade=p["grade"], interval=float(p["interval"]), noise=p["noise"],
                               filters=(p["filter"],))


def make_fn(base: S.StudyConfig = S.StudyConfig()):
    """fn(params, key) -> {output: ()} for :func:`jaxnav.learn.sweep`, on ``base``'s scenario.
    The study's setups (scenario, truth, fix epochs) are built on the host (and cached), so
    build each static combination's with :func:`prepare_setups` before tracing (:func:`run`
    does)."""
    def fn(params, key):
        p = {**TRACED, **STATIC, **params}
        setup = S.prepare(_config(base, {n: v for n, v in p.items() if n in STATIC}))
        prior, ys, us, sensor = S.simulate_run(key, setup)
        q = jnp.sqrt(p["q_scale"])  # Q ∝ density²
        model = setup.model.with_noise(vrw=setup.model.vrw * q, arw=setup.model.arw * q)
        us = eqx.tree_at(lambda u: u.sigma, us, us.sigma * jnp.sqrt(p["r_scale"]))
        method = Extended() if p["filter"] == "EKF" else Unscented(ScaledSigmaPoints(p["alpha"], p["beta"], p["kappa"]))
        r = gaussian_filter(model, prior, ys, method=method, us=us, mask=setup.step_mask, save_every=setup.K)
        err = S.pre_update_errors(setup, r)
        curved = np.asarray(setup.curved, bool)
        return {"curved_mean": jnp.mean(err[curved]), "curved_std": jnp.std(err[curved], ddof=1),
                "straight_mean": jnp.mean(err[~curved]), "straight_std": jnp.std(err[~curved], ddof=1),
                "nees": jnp.mean(S.nees(setup, r, sensor)) / 21, "nll": -r.log_likelihood}

    return fn


def run(grid: dict, seeds: int, out, chunk: int = 25, seed: int = 0, base: S.StudyConfig = S.StudyConfig(),
        progress: bool = True) -> dict:
    """Sweep ``grid`` ({name: values}, names from :data:`TRACED` and :data:`STATIC`) over
    ``seeds`` runs into ``out`` (resumable; see :func:`jaxnav.learn.sweep`), and write
    ``out/summary.csv``: one row per grid point, its parameters and each output's mean over the
    runs (metres for the errors). Returns the sweep's results."""
    unknown = sorted(set(grid) - set(TRACED) - set(STATIC))
    if unknown:
        raise ValueError(f"unknown sweep parameters {unknown}; known: {sorted(TRACED) + sorted(STATIC)}")
    prepare_setups(grid, base)
    res = sweep(make_fn(base), grid, seeds, out, chunk=min(chunk, seeds), seed=seed, progress=progress,
                static=[n for n in grid if n in STATIC], config=dataclasses.asdict(base))
    with open(Path(out) / "summary.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(grid) + list(OUTPUTS))
        for i in range(res[OUTPUTS[0]].shape[0]):
            w.writerow([res[n][i] for n in grid] + [f"{res[o][i].mean():.6g}" for o in OUTPUTS])
    return res


def prepare_setups(grid: dict, base: S.StudyConfig = S.StudyConfig()) -> None:
    """Build (and cache) the study's setup for every combination of the grid's static values."""
    static = [n for n in grid if n in STATIC]
    for combo in itertools.product(*(list(np.atleast_1d(np.asarray(grid[n], dtype=object))) for n in static)):
        S.prepare(_config(base, dict(zip(static, combo))))


def parse_param(text: str) -> tuple[str, list]:
    """'name=v1,v2,…' -> (name, values): floats for traced parameters and the interval,
    strings for the other static ones."""
    name, sep, values = text.partition("=")
    name = name.strip()
    if not sep or not values:
        raise ValueError(f"expected NAME=V1,V2,... got {text!r}")
    if name not in TRACED and name not in STATIC:
        raise ValueError(f"unknown sweep parameter {name!r}; known: {sorted(TRACED) + sorted(STATIC)}")
    items = [v.strip() for v in values.split(",")]
    if name in TRACED or name == "interval":
        try:
            return name, [float(v) for v in items]
        except ValueError:
            raise ValueError(f"{name} takes numbers, got {values!r}") from None
    return name, items


def format_table(grid: dict, res: dict) -> str:
    """Grid points with the run means of the pre-update error [cm] and the NEES."""
    names = list(grid)
    head = " ".join(f"{n:>10}" for n in names) + "  curved mean/std [cm]  straight mean/std [cm]  NEES/21"
    lines = [head]
    for i in range(res["nees"].shape[0]):
        vals = " ".join(f"{str(res[n][i]):>10}" for n in names)
        c = f"{100 * res['curved_mean'][i].mean():8.3f} / {100 * res['curved_std'][i].mean():.3f}"
        s = f"{100 * res['straight_mean'][i].mean():8.3f} / {100 * res['straight_std'][i].mean():.3f}"
        lines.append(f"{vals}  {c:>20}  {s:>22}  {res['nees'][i].mean():7.3f}")
    return "\n".join(lines)
