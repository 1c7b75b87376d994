"""What filters and smoothers return. Step k-1 of every array refers to the state x_k."""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax

from .gaussian import Gaussian

Array = jax.Array


class FilterStep(eqx.Module):
    """What one Gaussian filter step emits (the fields of :class:`FilterResult` for one step):
    mean (nx,), cov (n, n), pred_mean (nx,), pred_cov (n, n), innovation (m,),
    innovation_cov (m, m), log_likelihood ()."""

    mean: Array
    cov: Array
    pred_mean: Array
    pred_cov: Array
    innovation: Array
    innovation_cov: Array
    log_likelihood: Array


class ParticleStep(eqx.Module):
    """What one particle filter step emits: the filtered cloud's mean (nx,) and covariance
    (n, n), its ess (), whether it was resampled (), the cloud before resampling (particles,
    normalized log_weights (N,), ancestors (N,); None unless the clouds are kept) and the
    step's log_likelihood (); from an adaptive filter the Q (n, n) and R (m, m) in force
    after the step."""

    mean: Array
    cov: Array
    ess: Array
    resampled: Array
    particles: Any
    log_weights: Array | None
    ancestors: Array | None
    log_likelihood: Array
    Q: Array | None = None
    R: Array | None = None


class FilterResult(eqx.Module):
    """Output of a Gaussian filter over T steps.

    mean: (T, nx) filtered means E[x_k | y_1..y_k]. cov: (T, n, n).
    pred_mean: (T, nx), pred_cov: (T, n, n): predicted moments of x_k given y_1..y_{k-1}.
    innovation: (T, m) y_k − ŷ_k, zero where unobserved.
    innovation_cov: (T, m, m) predictive covariance S_k of y_k (for every component, observed
        or not) at steps where something is observed; zero at steps with nothing observed,
        whose measurement moments the filter skips.
    log_likelihood_steps: (T,) log p(y_k | y_1..y_{k-1}) of the observed components.
    log_likelihood: () their sum, log p(y_1..y_T).
    Q: (T, n, n), R: (T, m, m): from an adaptive filter (:mod:`jaxnav.filters.adaptive`), the
        process noise (per step) and measurement noise covariances in force after each step;
        None from the others. Smoothers then use the stored predictions, which carry each
        step's Q.
    save_every: (static) the filter's ``save_every``: each stored step ends a block of that
        many steps. Smoothers read it, so a result cannot be smoothed as if its stored epochs
        were consecutive steps.
    """

    mean: Array
    cov: Array
    pred_mean: Array
    pred_cov: Array
    innovation: Array
    innovation_cov: Array
    log_likelihood_steps: Array
    log_likelihood: Array
    Q: Array | None = None
    R: Array | None = None
    save_every: int = eqx.field(static=True, default=1)

    def filtered(self, k: int) -> Gaussian:
        """The filtered belief about x_{k+1} (Python index k)."""
        return Gaussian(self.mean[k], self.cov[k])


class SmootherResult(eqx.Module):
    """Output of a smoother: mean (T, nx), cov (T, n, n) of x_k given all T measurements,
    and ``initial``, the smoothed belief about x_0."""

    mean: Array
    cov: Array
    initial: Gaussian


class ParticleResult(eqx.Module):
    """Output of a particle filter over T steps (or T // save_every stored steps).

    mean: (T, nx) weighted mean of the filtered cloud. cov: (T, n, n) its weighted covariance
        in the tangent space at the mean.
    ess: (T,) effective sample size after weighting, before resampling; 0 flags a step at
        which no particle had positive likelihood (the weights were reset to uniform).
    resampled: (T,) bool, whether the cloud was resampled at the end of the step.
    log_likelihood_steps: (T,) particle estimate of log p(y_k | y_1..y_{k-1}) (its exp is
        unbiased); −inf at a step with ess 0.
    log_likelihood: () their sum.
    With ``keep_particles=True`` (else None), per stored step, before resampling:
    particles: the cloud (an array (T, N, nx) of states, or a named cloud such as
        :class:`~jaxnav.filters.particle.UnscentedCloud` whose leaves have leading axes
        (T, N)); log_weights: (T, N) normalized;
    ancestors: (T, N) int, the index in the previous stored cloud of each particle's ancestor
        (row 0 points into the prior's cloud, which is not stored).
    Q: (T, n, n), R: (T, m, m): from :func:`~jaxnav.filters.particle.aupf`, the noise
        covariances in force after each stored step; else None.
    save_every: (static) the filter's ``save_every`` (see :class:`FilterResult`).
    """

    mean: Array
    cov: Array
    ess: Array
    resampled: Array
    log_likelihood_steps: Array
    log_likelihood: Array
    particles: object = None
    log_weights: Array | None = None
    ancestors: Array | None = None
    Q: Array | None = None
    R: Array | None = None
    save_every: int = eqx.field(static=True, default=1)
