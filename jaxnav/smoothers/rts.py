"""Rauch-Tung-Striebel smoothing: a backward scan over the filter's output.

For k = T-1..0, re-predict x_{k+1} from the filtered x_k (with ``us[k]``) to get P⁻_{k+1}
and the cross-covariance C = Cov(x_k, x_{k+1}); then with the gain G = C (P⁻_{k+1})⁻¹

    m^s_k = m_k ⊕ G (m^s_{k+1} ⊖ m⁻_{k+1}),   P^s_k = P_k + G (P^s_{k+1} − P⁻_{k+1}) Gᵀ.

With :class:`Extended` moments this is the EKF-RTS smoother; with :class:`Unscented` it is
Särkkä's (2008) unscented RTS smoother. Re-predicting costs one prediction per step and keeps
the filter's stored output small (no cross-covariances). The prior x_0 is smoothed as well.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from ..core.gaussian import Gaussian
from ..core.inputs import check_controls, check_prior
from ..core.linalg import cho_solve, cholesky, symmetrize
from ..core.linearization import Extended, Linearization, Unscented
from ..core.model import StateSpaceModel
from ..core.results import FilterResult, SmootherResult
from ..core.sigma_points import ScaledSigmaPoints, SigmaPointRule

Array = jax.Array


def smooth_step(model: StateSpaceModel, method: Linearization, nxt, inputs):
    """nxt: smoothed (m, P) of x_{k+1}; inputs: filtered (m, P) of x_k and u = us[k]."""
    ms_next, Ps_next = nxt
    m, P, u = inputs
    m_pred, P_pred, C = method.predict(model, m, P, u)
    G = cho_solve(cholesky(P_pred), C.T).T
    ms = model.retract(m, G @ model.local(m_pred, ms_next))
    Ps = symmetrize(P + G @ (Ps_next - P_pred) @ G.T)
    return (ms, Ps), (ms, Ps)


@eqx.filter_jit
def _run(model, method, prior, result, us):
    # Filtered moments of x_0..x_{T-1}: the prior followed by all but the last filtered step.
    m_f = jnp.concatenate([prior.mean[None], result.mean[:-1]])
    P_f = jnp.concatenate([prior.cov[None], result.cov[:-1]])

    def step(nxt, inputs):
        return smooth_step(model, method, nxt, inputs)

    (m0, P0), (ms, Ps) = lax.scan(step, (result.mean[-1], result.cov[-1]), (m_f, P_f, us), reverse=True)
    mean = jnp.concatenate([ms[1:], result.mean[-1:]])
    cov = jnp.concatenate([Ps[1:], result.cov[-1:]])
    return SmootherResult(mean, cov, Gaussian(m0, P0))


def gaussian_smoother(
    model: StateSpaceModel, prior: Gaussian, result: FilterResult, method: Linearization, us: Any = None
) -> SmootherResult:
    """RTS-type smoother for a filter result; see :func:`rts`."""
    check_prior(model, prior)
    check_controls(us, result.mean.shape[0])
    return _run(model, method, prior, result, us)


def rts(model: StateSpaceModel, prior: Gaussian, result: FilterResult, us: Any = None) -> SmootherResult:
    """EKF-based Rauch-Tung-Striebel smoother.

    prior: the prior passed to the filter; result: its :class:`FilterResult` (mean (T, nx),
    cov (T, n, n)); us: the same controls. Returns a :class:`SmootherResult`.
    """
    return gaussian_smoother(model, prior, result, Extended(), us)


def urts(
    model: StateSpaceModel,
    prior: Gaussian,
    result: FilterResult,
    us: Any = None,
    sigma_points: SigmaPointRule | None = None,
) -> SmootherResult:
    """Unscented RTS smoother (Särkkä 2008); ``sigma_points`` as for :func:`jaxnav.ukf`."""
    rule = ScaledSigmaPoints() if sigma_points is None else sigma_points
    return gaussian_smoother(model, prior, result, Unscented(rule), us)
