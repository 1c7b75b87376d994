"""A run's health: the first stored step whose outputs are not usable numbers.

Inputs are checked before tracing (:mod:`jaxnav.core.inputs`), but a run can still go bad
inside: a transition that returns NaN for states the filter reaches, a covariance that loses
definiteness through a badly conditioned update. The public filters and smoothers check their
result when it is concrete and raise :class:`NonFiniteError` naming the first bad step; under
a caller's ``jit``/``vmap`` the result is traced and is returned unchecked, and
:func:`first_bad_step` gives the same verdict as an array (−1 for a healthy run), per run
when vmapped.

A step is bad when its mean or covariance has a non-finite entry, a covariance diagonal entry
is negative beyond rounding (−PSD_RTOL · n · eps times the step's largest variance), or its
log-likelihood is NaN or +inf. Particle filters' −inf log-likelihood at a step where no
particle had positive likelihood is their documented signal (``ess`` 0), not a failure;
for Gaussian filters any non-finite log-likelihood is.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .inputs import PSD_RTOL, concrete
from .results import FilterResult, ParticleResult, SmootherResult

Array = jax.Array


class NonFiniteError(FloatingPointError):
    """A run produced NaN, inf or a negative variance at some step (see :mod:`jaxnav.core.health`)."""


class ImplausibleResultWarning(RuntimeWarning):
    """A run finished with finite numbers that no sensible setting would give (see :func:`warn_if_implausible`)."""


# A step's log predictive density below this per measurement component puts the data about
# 140 σ from the prediction (z² ≈ 2·10⁴): the filter has lost the data, whatever the model.
IMPLAUSIBLE_LOG_LIKELIHOOD = -1e4


def warn_if_implausible(result: Any, name: str, m: int, cause: str) -> Any:
    """``result``, with an :class:`ImplausibleResultWarning` naming ``cause`` when (concrete) a
    stored step's log-likelihood is below ``IMPLAUSIBLE_LOG_LIKELIHOOD`` × m (m: measurement
    components): finite, so the health check passes, but hopeless."""
    ll = concrete(getattr(result, "log_likelihood_steps", None))
    if ll is None or ll.ndim != 1:
        return result
    low = np.isfinite(ll) & (ll < IMPLAUSIBLE_LOG_LIKELIHOOD * max(m, 1))
    if low.any():
        import warnings

        i = int(np.argmax(low))
        warnings.warn(f"{name}: the log-likelihood of stored step {i} is {ll[i]:.3g} (the data there lie hundreds of "
                      f"σ from the prediction; {int(low.sum())} such steps): {cause}", ImplausibleResultWarning,
                      stacklevel=_outside_jaxnav())
    return result


def _outside_jaxnav() -> int:
    """The stacklevel of the first caller outside the jaxnav package (the user's line)."""
    import os
    import sys

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    frame, level = sys._getframe(1), 1
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(root + os.sep):
        frame, level = frame.f_back, level + 1
    return level


def _verdicts(xp, mean, cov, ll, ll_neg_inf_ok: bool):
    T = mean.shape[0]
    bad_mean = ~xp.all(xp.isfinite(mean.reshape(T, -1)), axis=1)
    bad_cov = ~xp.all(xp.isfinite(cov.reshape(T, -1)), axis=1)
    d = xp.diagonal(cov, axis1=-2, axis2=-1)
    eps = xp.finfo(cov.dtype).eps
    tol = PSD_RTOL * d.shape[-1] * eps * xp.max(xp.abs(xp.where(xp.isfinite(d), d, 0.0)), axis=-1)
    bad_var = xp.any(d < -tol[:, None], axis=-1)
    if ll is None:
        bad_ll = xp.zeros((T,), bool)
    elif ll_neg_inf_ok:
        bad_ll = xp.isnan(ll) | (ll == xp.inf)
    else:
        bad_ll = ~xp.isfinite(ll)
    return {"mean": bad_mean, "covariance": bad_cov, "variance < 0": bad_var, "log-likelihood": bad_ll}


def _any(verdicts: dict):
    a, b, c, d = verdicts.values()
    return a | b | c | d


def _parts(result) -> tuple[Array, Array, Array | None, bool]:
    if isinstance(result, FilterResult):
        return result.mean, result.cov, result.log_likelihood_steps, False
    if isinstance(result, ParticleResult):
        return result.mean, result.cov, result.log_likelihood_steps, True
    if isinstance(result, SmootherResult):
        return result.mean, result.cov, None, False
    raise TypeError(f"expected a FilterResult, ParticleResult or SmootherResult, got {type(result).__name__}")


def first_bad_step(result: FilterResult | ParticleResult | SmootherResult) -> Array:
    """The first bad stored step of a run (see the module doc for what counts as bad).

    Traceable: use it under your own ``jit``/``vmap``, where the public functions do not check
    their (traced) results.

    Args:
        result: a :class:`~jaxnav.FilterResult`, :class:`~jaxnav.ParticleResult` or
            :class:`~jaxnav.SmootherResult` of one run (mean (T, n)) or of runs stacked on
            leading axes (mean (R, …, T, n), as ``vmap`` over runs returns them).

    Returns:
        An int array of the leading run axes' shape (() for one run): the index along the time
        axis of each run's first bad step, or −1 for a healthy run.
    """
    mean = _parts(result)[0]
    if jnp.ndim(mean) < 2:
        raise ValueError(f"result.mean must have shape (T, n) for one run or (R, ..., T, n) for stacked runs, got "
                         f"{jnp.shape(mean)}")
    one = _first_bad_of_one
    for _ in range(jnp.ndim(mean) - 2):  # stacked runs: every array field has the run axes first
        one = jax.vmap(one)
    return one(result)


def _first_bad_of_one(result) -> Array:
    mean, cov, ll, ok_neg_inf = _parts(result)
    any_bad = _any(_verdicts(jnp, mean, cov, ll, ok_neg_inf))
    return jnp.where(jnp.any(any_bad), jnp.argmax(any_bad), -1)


def checked(result: Any, name: str, save_every: int = 1) -> Any:
    """``result`` if it is traced or healthy; otherwise a :class:`NonFiniteError` naming the
    function, the first bad step and what was bad there."""
    parts = _parts(result)
    values = [concrete(a) if a is not None else None for a in parts[:3]]
    if any(v is None for v, a in zip(values, parts[:3]) if a is not None):
        return result
    mean, cov, ll = values
    if mean.ndim != 2 or cov.ndim != 3:  # results the caller stacked over runs: not checked here
        return result
    bad = _verdicts(np, mean, cov, ll, parts[3])
    any_bad = _any(bad)
    if not any_bad.any():
        return result
    i = int(np.argmax(any_bad))
    what = ", ".join(k for k, v in bad.items() if v[i])
    k = (i + 1) * save_every
    raise NonFiniteError(
        f"{name}: the run went bad at stored step {i} (state x_{k}, after {k} of the steps): {what} not finite "
        f"or invalid there. Common causes: the model returns NaN/inf for a state the filter reached, or a "
        f"covariance lost positive definiteness (check Q and R along the trajectory, the step size, the "
        f"sigma-point spread). Inputs were checked at the prior; to inspect the partial result, call under "
        f"jax.jit (results are not checked there) and use jaxnav.first_bad_step."
    )
