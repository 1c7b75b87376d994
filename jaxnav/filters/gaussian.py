"""Gaussian (Kalman-type) filtering: one scan, the linearization passed in.

``ekf`` and ``ukf`` are this filter with :class:`~jaxnav.core.linearization.Extended` and
:class:`~jaxnav.core.linearization.Unscented` moments. Each step predicts x_k from x_{k-1}
with ``us[k-1]`` and conditions on ``ys[k-1]`` where ``mask[k-1]`` is true.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax.numpy as jnp
from jax import lax

from ..core.gaussian import Gaussian
from ..core.health import checked
from ..core.inputs import check_save_every, check_sequence
from ..core.linearization import Extended, Linearization, Unscented
from ..core.model import StateSpaceModel
from ..core.results import FilterResult, FilterStep
from ..core.sigma_points import ScaledSigmaPoints, SigmaPointRule
from ..core.types import Array, Mask, Measurements
from .saving import scan_saving

# The Gaussian filters by name, as data: each maps the UKF's α (ignored by the EKF) to the
# linearization that gaussian_filter, and gaussian_smoother after it, take.
FILTERS = {
    "EKF": lambda alpha=1.0: Extended(),
    "UKF": lambda alpha=1.0: Unscented(ScaledSigmaPoints(alpha=alpha)),
}


def filter_step(model: StateSpaceModel, method: Linearization, carry, inputs,
                skip_empty: bool = True) -> tuple[tuple[Array, Array], FilterStep]:
    """One predict-update step: carry (m (nx,), P (n, n)); inputs (u, y (m,), observed (m,)).
    Returns the new carry and the step's :class:`~jaxnav.core.results.FilterStep`.

    A step with nothing observed skips the measurement moments through ``lax.cond``: with
    fixes at 1 Hz and an IMU at 50 Hz that is most steps. (Under ``vmap`` with a batched mask
    both branches run; share the mask across the batch to keep the saving.) With
    ``skip_empty=False`` (no mask given: every step observed) the cond is left out.
    """
    m, P = carry
    u, y, observed = inputs
    m_pred, P_pred, _ = method.predict(model, m, P, u)

    def update(_):
        return method.update(model, m_pred, P_pred, y, observed, u)

    def skip(_):
        k = y.shape[-1]
        return m_pred, P_pred, jnp.zeros_like(y), jnp.zeros((k, k), P.dtype), jnp.zeros((), P.dtype)

    if skip_empty:
        m_f, P_f, v, S, ll = lax.cond(jnp.any(observed), update, skip, None)
    else:
        m_f, P_f, v, S, ll = update(None)
    return (m_f, P_f), FilterStep(m_f, P_f, m_pred, P_pred, v, S, ll)


@eqx.filter_jit
def _run(model, method, prior, ys, us, mask, save_every: int = 1, skip_empty: bool = True) -> FilterResult:
    def step(carry, inputs):
        return filter_step(model, method, carry, inputs, skip_empty)

    xs = (us, ys, mask)
    _, o = scan_saving(step, (prior.mean, prior.cov), xs, save_every)
    return FilterResult(o.mean, o.cov, o.pred_mean, o.pred_cov, o.innovation, o.innovation_cov, o.log_likelihood,
                        o.log_likelihood.sum(), save_every=save_every)


def gaussian_filter(
    model: StateSpaceModel,
    prior: Gaussian,
    ys: Measurements,
    *,
    method: Linearization,
    us: Any = None,
    mask: Mask | None = None,
    save_every: int = 1,
) -> FilterResult:
    """Filter ys with the given linearization (what :func:`ekf` and :func:`ukf` call).

    Args:
        model: the state-space model.
        prior: belief about x_0, before any measurement.
        ys: (T, m) measurements.
        method: the moments: :class:`~jaxnav.Extended`, :class:`~jaxnav.Unscented` or another
            :class:`~jaxnav.Linearization`.
        us: controls, as for :func:`ekf`.
        mask: as for :func:`ekf`.
        save_every: store the outputs of every ``save_every``-th step only (steps
            save_every−1, 2·save_every−1, …; T must be a multiple). The fields then have
            leading axis T // save_every and ``log_likelihood_steps`` sums each block. Put the
            measurement epochs at block ends and the filter stores exactly the epochs: a 50 Hz
            IMU with 1 Hz fixes keeps 1/50 of the covariances.

    Returns:
        A :class:`~jaxnav.FilterResult`.
    """
    skip_empty = mask is not None
    prior, ys, us, mask = check_sequence(model, prior, ys, us, mask)
    method.check(prior.cov.shape[-1])
    save_every = check_save_every(save_every, ys.shape[0])
    return checked(_run(model, method, prior, ys, us, mask, save_every, skip_empty), type(method).__name__.lower()
                   + " filter", save_every)


def ekf(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *, us: Any = None, mask: Mask | None = None,
        save_every: int = 1) -> FilterResult:
    """Extended Kalman filter (report eqs 1-9), Jacobians by ``jax.jacfwd``, Joseph-form update.

    Step k predicts x_k from x_{k-1} with ``us[k-1]`` and conditions on ``ys[k-1]``.

    Args:
        model: a :class:`~jaxnav.StateSpaceModel`.
        prior: belief about x_0, before any measurement.
        ys: (T, m) measurements; entries where ``mask`` is False are ignored (may be NaN).
        us: None, or controls: a pytree whose leaves have leading axis T; ``us[k-1]`` drives
            the step from x_{k-1} to x_k.
        mask: None (all observed), (T,) or (T, m) bool.
        save_every: store every save_every-th step only (see :func:`gaussian_filter`).

    Returns:
        A :class:`~jaxnav.FilterResult`. Jitted; composes with ``vmap`` and ``grad``.
    """
    return gaussian_filter(model, prior, ys, method=Extended(), us=us, mask=mask, save_every=save_every)


def ukf(
    model: StateSpaceModel,
    prior: Gaussian,
    ys: Measurements,
    *,
    us: Any = None,
    mask: Mask | None = None,
    sigma_points: SigmaPointRule | None = None,
    save_every: int = 1,
) -> FilterResult:
    """Unscented Kalman filter (report eqs 10-14; additive noise, Särkkä 2013 alg. 5.14).

    The update redraws sigma points from the predicted moments.

    Args:
        model: a :class:`~jaxnav.StateSpaceModel`.
        prior: belief about x_0.
        ys: (T, m) measurements.
        us: controls, as for :func:`ekf`.
        mask: as for :func:`ekf`.
        sigma_points: the rule, default ``ScaledSigmaPoints(alpha=1, beta=2, kappa=0)``;
            ``CubatureSigmaPoints()`` gives the cubature Kalman filter.
        save_every: as for :func:`gaussian_filter`.

    Returns:
        A :class:`~jaxnav.FilterResult`.
    """
    rule = ScaledSigmaPoints() if sigma_points is None else sigma_points
    return gaussian_filter(model, prior, ys, method=Unscented(rule), us=us, mask=mask, save_every=save_every)
