"""Noise densities from the user's own log by maximum likelihood (``ProcessConfig(tune=True)``,
``jaxnav process --tune``).

The filter's log-likelihood of the fixes it uses, log p(y_1..y_J | θ), is a differentiable
function of the IMU's white-noise densities, its biases' random walks and the fixes' own σ;
:func:`tune_noise` maximizes it over θ = log(vrw, arw, accelerometer-bias walk, gyro-bias walk,
a factor on every fix's position σ) by L-BFGS-B to a stationary point
(:func:`jaxnav.learn.minimize`: one compiled program, reverse mode through the whole filter
scan, serves the descent and the curvature) and gives each value a
standard error from the curvature there (the observed information: the Hessian of −log p in θ,
by central differences of the exact gradient). No truth is needed, only the fixes the filter
uses: the withheld ones (the scoring coasts) never enter, nor does the first fix after each
coast, whose prediction is the coast's own error.

The fixes' σ are fitted beside the IMU's terms because the likelihood can only tell what
scatters the fixes: with their σ held at the receiver's figures, every unmodelled error (a
lever arm, multipath, a timing offset) is blamed on the IMU, and the densities run to values
no unit has. The likelihood judges the model at the fix rate: how well it predicts the next
fix. A density that explains the fixes' scatter is not necessarily the one that coasts best
through a long gap (the unit's vibration is white at the fix rate but not what drives a heading
drift over a minute); ``benchmarks/process_tune.py`` measures both on the bundled drive and
walk.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..core.interval import interval
from ..filters.gaussian import gaussian_filter
from ..learn.minimize import escape_plateaus, minimize
from .layout import Layout

BOX = 1e4  # each value stays within this factor of its start (a search in a flat direction
# would otherwise leap to densities where the filter overflows; a value on the box is reported)
PROBES = (1e-3, 1e-2, 0.1, 10.0, 1e2, 1e3)  # factors an undetermined term is tried at
ESCAPE = 0.5  # what a probe must add to the log-likelihood to restart from it (a likelihood ratio of e^0.5)
NAMES = ("vrw", "arw", "accel_bias_rw", "gyro_bias_rw", "fix_sigma_scale")
UNITS = ("m/s/√s", "rad/√s", "m/s²/√s", "rad/s/√s", "1")


@dataclass
class TunedNoise:
    """values: the fitted values {name: value} (:data:`NAMES`, SI units :data:`UNITS`; the last
    multiplies every fix's position σ); start: where the fit started (the layout's);
    relative_se: each value's standard error over the value (of its logarithm: the curvature of
    −log p there); log_likelihood: at the start and at the fit; fixes: how many fix epochs the
    likelihood counts; steps: L-BFGS-B iterations; evaluations: of the likelihood (with its
    gradient, but for the probes); gradient: the largest component of the gradient of −log p
    per fix at the fit, in log units (projected on the box); converged: whether the last search
    stopped at a stationary point (``message``: why it stopped); at_bound: the names that ended
    on the search's box, :data:`BOX` times or a :data:`BOX`-th of their start (no standard
    error: the likelihood wants them further still); escapes: the plateaus left (below);
    seconds: of the fit; history: the log-likelihood at each evaluation.

    A stationary point can be a plateau in a term the fixes do not determine (standard error
    over 100 % or none): a bias walk too small to matter has no gradient in its logarithm, and
    the likelihood may rise orders of magnitude away. Each such term is tried at
    :data:`PROBES` times its value, and the fit restarts from the best probe that raises the
    log-likelihood by :data:`ESCAPE` or more (at most twice)."""

    values: dict
    start: dict
    relative_se: dict
    log_likelihood: tuple[float, float]
    fixes: int
    steps: int
    evaluations: int
    gradient: float
    converged: bool
    message: str
    at_bound: list
    escapes: list
    seconds: float
    history: list = field(default_factory=list)

    def summary(self) -> dict:
        return {"values": self.values, "start": self.start, "relative_se": self.relative_se,
                "units": dict(zip(NAMES, UNITS)), "log_likelihood": list(self.log_likelihood), "fixes": self.fixes,
                "steps": self.steps, "evaluations": self.evaluations, "gradient": self.gradient,
                "converged": self.converged, "message": self.message, "at_bound": self.at_bound,
                "escapes": self.escapes, "seconds": self.seconds}


def counted_epochs(lay: Layout) -> np.ndarray:
    """(J,) bool over the epochs 1…J: the fix epochs whose predictive density the fit counts —
    fixes in use, less the first one after each coast."""
    used = lay.is_fix[1:] & ~lay.withheld[1:]
    keep = used.copy()
    for c in range(len(lay.coasts)):
        inside = np.flatnonzero(lay.coast[1:] == c)
        if inside.size:
            after = np.flatnonzero(used & (np.arange(used.size) > inside[-1]))
            if after.size:
                keep[after[0]] = False
    return keep


def tune_noise(lay: Layout, steps: int = 100, gtol: float = 1e-4, progress: bool = False) -> TunedNoise:
    """Maximum-likelihood densities for the laid-out log (module doc); ``steps``: at most that
    many L-BFGS-B iterations; ``gtol``: stop when no component of the gradient of −log p per
    fix (in log units) exceeds it. 1e-4 leaves the fit a thousandth of a log unit from the
    stationary point for a term the fixes determine to ±10 % (curvature about 0.1 per fix)."""
    from .pipeline import filter_setup

    config = lay.config
    model, method, (ys, us, mask), every = filter_setup(lay, config)
    keep = jnp.asarray(counted_epochs(lay))
    n = max(int(np.asarray(keep).sum()), 1)
    base = lay.model
    start = np.array([float(base.vrw), float(base.arw), float(base.bias_rw[0]), float(base.bias_rw[2]), 1.0])
    if not np.all(np.isfinite(start) & (start > 0)):
        raise ValueError(f"tune needs positive starting densities and bias walks, got {dict(zip(NAMES, start))}: "
                         "give accel_bias_rw and gyro_bias_rw > 0")

    position = jnp.arange(us.sigma.shape[-1]) < 3  # the fix's NED position σ come first

    def nll(theta):
        p = jnp.exp(theta)
        m = base.with_noise(vrw=p[0], arw=p[1], bias_rw=base.bias_rw.at[0].set(p[2]).at[2].set(p[3]))
        scaled = eqx.tree_at(lambda u: u.sigma, us, us.sigma * jnp.where(position, p[4], 1.0))
        r = gaussian_filter(m if config.covariance_rate == "imu" else interval(m), lay.prior, ys, method=method,
                            us=scaled, mask=mask, save_every=every)
        # per fix, so that gtol reads the same on any log's length and L-BFGS-B's first step is of
        # order one in log units
        return -jnp.sum(jnp.where(keep, r.log_likelihood_steps, 0.0)) / n

    t0 = time.perf_counter()
    theta0 = np.log(start)
    search = dict(steps=steps, gtol=gtol, progress=progress, bounds=(theta0 - math.log(BOX), theta0 + math.log(BOX)))
    out = escape_plateaus(nll, minimize(nll, jnp.asarray(theta0), **search), n, PROBES, ESCAPE, **search)
    fit, history = out.fit, out.loss
    return TunedNoise({k: float(v) for k, v in zip(NAMES, np.exp(np.asarray(fit.params)))},
                      {k: float(v) for k, v in zip(NAMES, start)},
                      {k: (float(s) if math.isfinite(s) else None) for k, s in zip(NAMES, out.se)},
                      (-n * history[0], -n * fit.best_loss), n, out.steps, len(history), fit.gradient,
                      fit.converged, fit.message, [k for k, b in zip(NAMES, fit.at_bound) if b],
                      [f"{NAMES[i]} x{f:g}: log-likelihood +{g:.1f}" for i, f, g in out.escapes],
                      time.perf_counter() - t0, [-n * v for v in history])


def tuned_layout(lay: Layout, tuned: TunedNoise) -> Layout:
    """The layout with the fitted densities in its model and its noise record."""
    import dataclasses

    v = tuned.values
    rw = lay.model.bias_rw.at[0].set(v["accel_bias_rw"]).at[2].set(v["gyro_bias_rw"])
    model = lay.model.with_noise(vrw=v["vrw"], arw=v["arw"], bias_rw=rw)
    sigma = lay.us.sigma * jnp.where(jnp.arange(lay.us.sigma.shape[-1]) < 3, v["fix_sigma_scale"], 1.0)
    noise = {**lay.noise, "vrw": v["vrw"], "arw": v["arw"], "source": f"tuned (from {lay.noise['source']})",
             "tuned": tuned.summary()}
    return dataclasses.replace(lay, model=model, us=eqx.tree_at(lambda u: u.sigma, lay.us, sigma), noise=noise)
