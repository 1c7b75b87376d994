"""Standard errors of tuned parameters: the NLL's curvature, and the sandwich.

Parameters fitted by minimizing Σ_r ℓ_r(θ) over independent runs r (one NLL per Monte Carlo run
or data set) have, to first order, the covariance H⁻¹ J H⁻¹, with H the Hessian of the total
and J the covariance of the per-run scores g_r = ∇ℓ_r, times the number of runs (Huber 1967,
White 1982). If ℓ is the data's true log-likelihood, J = H and this is the familiar H⁻¹. An
EKF's or UKF's likelihood of a nonlinear model, or of a model with non-Gaussian noise, is only
an approximation: then H⁻¹ can be far too confident (a third of the true spread for the
heavy-tailed noise of the tests), and the sandwich is the one to quote. Where the two agree
(the INS VRW fits of ``benchmarks/tuning_profile.py``: 0.061 and 0.066 in log Q) the approximation
costs nothing in accuracy.
"""

from __future__ import annotations

from typing import Any, Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree


class StandardErrors(eqx.Module):
    """Covariances (p, p) and standard errors (p,) of the flattened parameters
    (``jax.flatten_util.ravel_pytree`` order): from the curvature alone (``hessian``) and the
    sandwich; ``hessian`` (p, p) and ``score_cov`` J (p, p) themselves."""

    cov_hessian: np.ndarray
    cov_sandwich: np.ndarray
    se_hessian: np.ndarray
    se_sandwich: np.ndarray
    hessian: np.ndarray
    score_cov: np.ndarray


def standard_errors(loss_run: Callable[[Any, Any], jax.Array], params: Any, data: Any,
                    hessian: np.ndarray | None = None) -> StandardErrors:
    """Standard errors of ``params`` (a pytree, at the minimum of Σ_r loss_run(params, data_r)).

    loss_run(params, data_r) -> (): one run's loss (e.g. a filter's negative log-likelihood of
    that run's measurements). data: a pytree whose leaves have a leading axis of R ≥ 2
    independent runs. hessian: the total's Hessian (p, p) if already known (e.g. from a fit
    of the loss over a grid); by default ``jax.hessian`` of the total (forward over reverse
    mode, about p gradients' cost). J is the per-run scores' sample covariance times R
    (centred, so a point slightly off the minimum does not inflate it).
    """
    runs = {np.shape(leaf)[0] for leaf in jax.tree_util.tree_leaves(data)}
    if len(runs) != 1 or runs.pop() < 2:
        raise ValueError("data's leaves must share a leading axis of at least 2 runs")
    scores = np.asarray(_scores(loss_run, params, data))  # (R, p)
    if hessian is None:
        hessian = _hessian(loss_run, params, data)
    H = np.asarray(hessian, float).reshape(scores.shape[1], scores.shape[1])
    if not np.all(np.isfinite(H)) or not np.all(np.isfinite(scores)):
        raise FloatingPointError("the Hessian or a run's score is not finite")
    R = scores.shape[0]
    d = scores - scores.mean(axis=0)
    J = R * (d.T @ d) / (R - 1)
    Hinv = np.linalg.inv(0.5 * (H + H.T))
    cov_h, cov_s = Hinv, Hinv @ J @ Hinv
    return StandardErrors(cov_h, cov_s, np.sqrt(np.diagonal(cov_h)), np.sqrt(np.diagonal(cov_s)), H, J)


def _flat(loss_run: Callable, params: Any) -> tuple[jax.Array, Callable]:
    flat, unravel = ravel_pytree(params)
    return flat, lambda p, d: loss_run(unravel(p), d)


# Compiled once per loss and shapes (filter_jit: a plain function is a static key, a Module's
# arrays are traced): a second call at another point or on other data does not compile again.
@eqx.filter_jit
def _scores(loss_run: Callable, params: Any, data: Any) -> jax.Array:
    flat, one = _flat(loss_run, params)
    return jax.vmap(jax.grad(one), (None, 0))(flat, data)


@eqx.filter_jit
def _hessian(loss_run: Callable, params: Any, data: Any) -> jax.Array:
    flat, one = _flat(loss_run, params)
    return jax.hessian(lambda p: jnp.sum(jax.vmap(one, (None, 0))(p, data)))(flat)
