"""Gaussian (Kalman-type) filtering: one scan, the linearization passed in.

``ekf`` and ``ukf`` are this filter with :class:`~jaxnav.core.linearization.Extended` and
:class:`~jaxnav.core.linearization.Unscented` moments. Each step predicts x_k from x_{k-1}
with ``us[k-1]`` and conditions on ``ys[k-1]`` where ``mask[k-1]`` is true.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
from jax import lax

from ..core.gaussian import Gaussian
from ..core.inputs import check_prior, check_sequence
from ..core.linearization import Extended, Linearization, Unscented
from ..core.model import StateSpaceModel
from ..core.results import FilterResult
from ..core.sigma_points import ScaledSigmaPoints, SigmaPointRule
from ..core.update import condition

Array = jax.Array


def filter_step(model: StateSpaceModel, method: Linearization, carry, inputs):
    """One predict-update step: carry (m (nx,), P (n, n)); inputs (u, y (m,), observed (m,))."""
    m, P = carry
    u, y, observed = inputs
    m_pred, P_pred, _ = method.predict(model, m, P, u)
    y_hat, S, C, H = method.measure(model, m_pred, P_pred, u)
    R = None if H is None else model.observation_cov(m_pred, u)
    m_f, P_f, v, ll = condition(model, m_pred, P_pred, y, observed, y_hat, S, C, H, R)
    return (m_f, P_f), (m_f, P_f, m_pred, P_pred, v, S, ll)


@eqx.filter_jit
def _run(model, method, prior, ys, us, mask) -> FilterResult:
    def step(carry, inputs):
        return filter_step(model, method, carry, inputs)

    _, (m, P, mp, Pp, v, S, ll) = lax.scan(step, (prior.mean, prior.cov), (us, ys, mask))
    return FilterResult(m, P, mp, Pp, v, S, ll, ll.sum())


def gaussian_filter(
    model: StateSpaceModel,
    prior: Gaussian,
    ys: Array,
    method: Linearization,
    us: Any = None,
    mask: Array | None = None,
) -> FilterResult:
    """Filter ys (T, m) with the given linearization; see :func:`ekf` for the arguments."""
    check_prior(model, prior)
    ys, us, mask = check_sequence(model, prior, ys, us, mask)
    return _run(model, method, prior, ys, us, mask)


def ekf(model: StateSpaceModel, prior: Gaussian, ys: Array, us: Any = None, mask: Array | None = None) -> FilterResult:
    """Extended Kalman filter (report eqs 1-9), Jacobians by ``jax.jacfwd``, Joseph-form update.

    model: a :class:`~jaxnav.StateSpaceModel`. prior: belief about x_0, before any measurement.
    ys: (T, m) measurements; entries where ``mask`` is False are ignored (may be NaN).
    us: None, or controls: a pytree whose leaves have leading axis T; ``us[k-1]`` drives the
        step from x_{k-1} to x_k. mask: None (all observed), (T,) or (T, m) bool.
    Returns a :class:`~jaxnav.FilterResult`. Jitted; composes with ``vmap`` and ``grad``.
    """
    return gaussian_filter(model, prior, ys, Extended(), us, mask)


def ukf(
    model: StateSpaceModel,
    prior: Gaussian,
    ys: Array,
    us: Any = None,
    mask: Array | None = None,
    sigma_points: SigmaPointRule | None = None,
) -> FilterResult:
    """Unscented Kalman filter (report eqs 10-14; additive noise, Särkkä 2013 alg. 5.14).

    sigma_points: the rule, default ``ScaledSigmaPoints(alpha=1, beta=2, kappa=0)``;
    ``CubatureSigmaPoints()`` gives the cubature Kalman filter. The update redraws sigma
    points from the predicted moments. Other arguments as :func:`ekf`.
    """
    rule = ScaledSigmaPoints() if sigma_points is None else sigma_points
    return gaussian_filter(model, prior, ys, Unscented(rule), us, mask)
