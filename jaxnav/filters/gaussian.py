"""Gaussian (Kalman-type) filtering: one scan, the linearization passed in.

``ekf`` and ``ukf`` are this filter with :class:`~jaxnav.core.linearization.Extended` and
:class:`~jaxnav.core.linearization.Unscented` moments. Each step predicts x_k from x_{k-1}
with ``us[k-1]`` and conditions on ``ys[k-1]`` where ``mask[k-1]`` is true.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from ..core.gaussian import Gaussian
from ..core.inputs import check_prior, check_save_every, check_sequence
from ..core.linearization import Extended, Linearization, Unscented
from ..core.model import StateSpaceModel
from ..core.results import FilterResult
from ..core.sigma_points import ScaledSigmaPoints, SigmaPointRule
from ..core.update import condition
from .saving import scan_saving

Array = jax.Array


def filter_step(model: StateSpaceModel, method: Linearization, carry, inputs, skip_empty: bool = True):
    """One predict-update step: carry (m (nx,), P (n, n)); inputs (u, y (m,), observed (m,)).

    A step with nothing observed skips the measurement moments through ``lax.cond``: with
    fixes at 1 Hz and an IMU at 50 Hz that is most steps. (Under ``vmap`` with a batched mask
    both branches run; share the mask across the batch to keep the saving.) With
    ``skip_empty=False`` (no mask given: every step observed) the cond is left out.
    """
    m, P = carry
    u, y, observed = inputs
    m_pred, P_pred, _ = method.predict(model, m, P, u)

    def update(_):
        y_hat, S, C, H = method.measure(model, m_pred, P_pred, u)
        R = None if H is None else model.observation_cov(m_pred, u)
        m_f, P_f, v, ll = condition(model, m_pred, P_pred, y, observed, y_hat, S, C, H, R)
        return m_f, P_f, v, S, ll

    def skip(_):
        k = y.shape[-1]
        return m_pred, P_pred, jnp.zeros_like(y), jnp.zeros((k, k), P.dtype), jnp.zeros((), P.dtype)

    if skip_empty:
        m_f, P_f, v, S, ll = lax.cond(jnp.any(observed), update, skip, None)
    else:
        m_f, P_f, v, S, ll = update(None)
    return (m_f, P_f), (m_f, P_f, m_pred, P_pred, v, S, ll)


@eqx.filter_jit
def _run(model, method, prior, ys, us, mask, save_every: int = 1, skip_empty: bool = True) -> FilterResult:
    def step(carry, inputs):
        return filter_step(model, method, carry, inputs, skip_empty)

    xs = (us, ys, mask)
    _, (m, P, mp, Pp, v, S, ll) = scan_saving(step, (prior.mean, prior.cov), xs, save_every)
    return FilterResult(m, P, mp, Pp, v, S, ll, ll.sum())


def gaussian_filter(
    model: StateSpaceModel,
    prior: Gaussian,
    ys: Array,
    method: Linearization,
    us: Any = None,
    mask: Array | None = None,
    save_every: int = 1,
) -> FilterResult:
    """Filter ys (T, m) with the given linearization; see :func:`ekf` for the arguments.

    save_every: store the outputs of every ``save_every``-th step only (steps save_every−1,
    2·save_every−1, …; T must be a multiple). The fields then have leading axis
    T // save_every and ``log_likelihood_steps`` sums each block. Put the measurement epochs
    at block ends and the filter stores exactly the epochs: a 50 Hz IMU with 1 Hz fixes keeps
    1/50 of the covariances.
    """
    check_prior(model, prior)
    skip_empty = mask is not None
    ys, us, mask = check_sequence(model, prior, ys, us, mask)
    check_save_every(save_every, ys.shape[0])
    return _run(model, method, prior, ys, us, mask, save_every, skip_empty)


def ekf(model: StateSpaceModel, prior: Gaussian, ys: Array, us: Any = None, mask: Array | None = None,
        save_every: int = 1) -> FilterResult:
    """Extended Kalman filter (report eqs 1-9), Jacobians by ``jax.jacfwd``, Joseph-form update.

    model: a :class:`~jaxnav.StateSpaceModel`. prior: belief about x_0, before any measurement.
    ys: (T, m) measurements; entries where ``mask`` is False are ignored (may be NaN).
    us: None, or controls: a pytree whose leaves have leading axis T; ``us[k-1]`` drives the
        step from x_{k-1} to x_k. mask: None (all observed), (T,) or (T, m) bool.
    save_every: store every save_every-th step only (see :func:`gaussian_filter`).
    Returns a :class:`~jaxnav.FilterResult`. Jitted; composes with ``vmap`` and ``grad``.
    """
    return gaussian_filter(model, prior, ys, Extended(), us, mask, save_every)


def ukf(
    model: StateSpaceModel,
    prior: Gaussian,
    ys: Array,
    us: Any = None,
    mask: Array | None = None,
    sigma_points: SigmaPointRule | None = None,
    save_every: int = 1,
) -> FilterResult:
    """Unscented Kalman filter (report eqs 10-14; additive noise, Särkkä 2013 alg. 5.14).

    sigma_points: the rule, default ``ScaledSigmaPoints(alpha=1, beta=2, kappa=0)``;
    ``CubatureSigmaPoints()`` gives the cubature Kalman filter. The update redraws sigma
    points from the predicted moments. Other arguments as :func:`ekf`.
    """
    rule = ScaledSigmaPoints() if sigma_points is None else sigma_points
    return gaussian_filter(model, prior, ys, Unscented(rule), us, mask, save_every)
