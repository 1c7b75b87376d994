"""The default demo: Monte Carlo comparison of the Gaussian filters on a pendulum.

The noisy pendulum of Särkkä (2013, example 3.7): state (θ, ω), Euler-discretised
dynamics θ_k = θ + ω dt, ω_k = ω − g sin θ dt with Q of the discretised white-noise torque, and
the measurement y = sin θ + v, observed through large swings. Smoothing roughly halves the
filters' error; the EKF/UKF difference here is small (see ``jaxnav run``'s standard errors).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ..core.gaussian import Gaussian
from ..core.inputs import positive_int
from ..core.linalg import cholesky
from ..core.model import GaussianSSM
from ..core.montecarlo import monte_carlo
from ..core.sigma_points import CubatureSigmaPoints, ScaledSigmaPoints
from ..filters.gaussian import ekf, ukf
from ..smoothers.rts import rts, urts
from ..smoothers.two_filter import two_filter_smoother

DT, G, QC, R_STD = 0.01, 9.81, 0.01, 0.3


def pendulum_model(dt: float = DT, qc: float = QC, r_std: float = R_STD) -> GaussianSSM:
    """GaussianSSM of the pendulum; x = (θ [rad], ω [rad/s]), y = sin θ (m = 1); qc and r_std
    may be traced (for tuning)."""
    Q = qc * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])

    def f(x):
        return jnp.array([x[0] + x[1] * dt, x[1] - G * jnp.sin(x[0]) * dt])

    def h(x):
        return jnp.sin(x[:1])

    return GaussianSSM(f=f, h=h, Q=Q, R=np.array([[r_std**2]]))


def simulate(key: jax.Array, model: GaussianSSM, prior: Gaussian, steps: int) -> tuple[jax.Array, jax.Array]:
    """One run: states (T, 2) and measurements (T, 1) drawn from the model."""
    k0, kw, kv = jax.random.split(key, 3)
    x0 = prior.mean + cholesky(prior.cov) @ jax.random.normal(k0, (2,))
    w = jax.random.normal(kw, (steps, 2)) @ cholesky(model.Q).T
    v = jax.random.normal(kv, (steps, 1)) * jnp.sqrt(model.R[0, 0])

    def step(x, wv):
        x = model.f(x) + wv[0]
        return x, (x, model.h(x) + wv[1])

    _, (xs, ys) = jax.lax.scan(step, x0, (w, v))
    return xs, ys


@functools.lru_cache(maxsize=1)
def _default_model() -> GaussianSSM:
    # One model object, so its functions f and h are the same on every call of run() and the
    # compiled Monte Carlo program is reused (for another UKF α, say).
    return pendulum_model()


METHODS = ("EKF", "UKF", "CKF", "EKF+RTS", "UKF+URTS", "EKF+two-filter")


@dataclass(frozen=True)
class _OneRun:
    """One Monte Carlo run of ``steps`` steps: θ RMSE [rad] of each method (len(METHODS),)."""

    steps: int

    def __call__(self, key, model, prior, rule):
        xs, ys = simulate(key, model, prior, self.steps)
        fe = ekf(model, prior, ys)
        fu = ukf(model, prior, ys, sigma_points=rule)
        fc = ukf(model, prior, ys, sigma_points=CubatureSigmaPoints())
        ests = (fe.mean, fu.mean, fc.mean, rts(model, prior, fe).mean, urts(model, prior, fu, sigma_points=rule).mean,
                two_filter_smoother(model, prior, fe, ys).mean)
        return jnp.stack([jnp.sqrt(jnp.mean((e[:, 0] - xs[:, 0]) ** 2)) for e in ests])


def run(runs: int = 200, steps: int = 500, seed: int = 0, alpha: float = 1.0, chunk: int = 50,
        progress: bool = True) -> dict:
    """Monte Carlo over ``runs`` seeds; returns per-method θ RMSE mean and standard error [rad],
    and timings [s]."""
    for name, v in (("runs", runs), ("steps", steps), ("chunk", chunk)):
        positive_int(name, v)
    model = _default_model()
    prior = Gaussian(jnp.array([1.5, 0.0]), jnp.diag(jnp.array([0.1, 0.1])))
    rmse, timing = monte_carlo(_OneRun(steps), (model, prior, ScaledSigmaPoints(alpha=alpha)), runs=runs, chunk=chunk,
                               seed=seed, progress=progress, desc="Monte Carlo runs")
    mean = rmse.mean(0)
    se = rmse.std(0, ddof=1) / math.sqrt(runs) if runs > 1 else np.zeros(len(METHODS))
    return {
        "scenario": "pendulum (Särkkä 2013, ex. 3.7)",
        "runs": runs,
        "steps": steps,
        "alpha": alpha,
        "rmse_theta_rad": {m: float(v) for m, v in zip(METHODS, mean)},
        "stderr_rad": {m: float(v) for m, v in zip(METHODS, se)},
        "compile_s": timing.compile_s,
        "run_s": timing.run_s,
    }


def format_table(result: dict) -> str:
    lines = [f"{result['scenario']}: {result['runs']} runs x {result['steps']} steps, UKF alpha={result['alpha']}",
             f"{'method':16s} {'theta RMSE [rad]':>18s} {'std err':>9s}"]
    for m in METHODS:
        lines.append(f"{m:16s} {result['rmse_theta_rad'][m]:18.4f} {result['stderr_rad'][m]:9.4f}")
    lines.append(f"compile {result['compile_s']:.2f} s, run {result['run_s']:.2f} s")
    return "\n".join(lines)
