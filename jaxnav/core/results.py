"""What filters and smoothers return. Step k-1 of every array refers to the state x_k."""

from __future__ import annotations

import equinox as eqx
import jax

from .gaussian import Gaussian

Array = jax.Array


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
    """

    mean: Array
    cov: Array
    pred_mean: Array
    pred_cov: Array
    innovation: Array
    innovation_cov: Array
    log_likelihood_steps: Array
    log_likelihood: Array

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
    particles: the cloud (a pytree, leading axes (T, N)); log_weights: (T, N) normalized;
    ancestors: (T, N) int, the index in the previous stored cloud of each particle's ancestor
        (row 0 points into the prior's cloud, which is not stored).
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
