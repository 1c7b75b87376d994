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
