"""Rauch-Tung-Striebel smoothing: a backward scan over the filter's output.

For k = T-1..0, re-predict x_{k+1} from the filtered x_k (with ``us[k]``) to get m⁻_{k+1},
P⁻_{k+1} and the cross-covariance C = Cov(x_k, x_{k+1}) (over ``save_every`` blocks the
filter's stored predictions are used and only C is computed); then with the gain
G = C (P⁻_{k+1})⁻¹

    m^s_k = m_k ⊕ G (m^s_{k+1} ⊖ m⁻_{k+1}),   P^s_k = P_k + G (P^s_{k+1} − P⁻_{k+1}) Gᵀ.

With :class:`Extended` moments this is the EKF-RTS smoother; with :class:`Unscented` it is
Särkkä's (2008) unscented RTS smoother. Recomputing C costs one prediction per step and keeps
the filter's stored output small (no cross-covariances). The prior x_0 is smoothed as well.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from ..core.gaussian import Gaussian
from ..core.health import checked
from ..core.inputs import check_controls, check_filter_result
from ..core.interval import Interval
from ..core.linalg import cho_solve, cholesky, symmetrize
from ..core.linearization import Extended, Linearization, Unscented
from ..core.model import StateSpaceModel
from ..core.results import FilterResult, SmootherResult
from ..core.sigma_points import ScaledSigmaPoints, SigmaPointRule

Array = jax.Array


class _Block(Interval):
    """``K`` consecutive transitions of ``model`` as one: u is a block of K controls. Only its
    transition is used (for the cross-covariance); the block's predicted moments come from the
    filter, which propagated the covariance step by step with each step's Q."""

    def transition_cov(self, x, u):
        n = self.model.tangent_dim(x)
        return jnp.zeros((n, n), x.dtype)


def smooth_step(model: StateSpaceModel, method: Linearization, nxt, inputs):
    """nxt: smoothed (m, P) of x_{k+1}; inputs: filtered (m, P) of x_k, the filter's predicted
    (m⁻, P⁻) of x_{k+1} (None: recompute them here), and u (us[k], or a block of controls
    with :class:`_Block`)."""
    ms_next, Ps_next = nxt
    m, P, m_pred, P_pred, u = inputs
    mp, Pp, C = method.predict(model, m, P, u)
    if m_pred is None:
        m_pred, P_pred = mp, Pp
    G = cho_solve(cholesky(P_pred), C.T).T
    ms = model.retract(m, G @ model.local(m_pred, ms_next))
    Ps = symmetrize(P + G @ (Ps_next - P_pred) @ G.T)
    return (ms, Ps), (ms, Ps)


@eqx.filter_jit
def run_smoother(model: StateSpaceModel, method: Linearization, prior: Gaussian, result: FilterResult, us: Any = None,
                 save_every: int = 1) -> SmootherResult:
    """The backward scan of :func:`gaussian_smoother` without its input checks, for callers that
    smooth traced filter outputs (inside ``vmap`` over particles' lineages, say)."""
    # Filtered moments of the start of each step (or block): the prior, then all but the last
    # stored filtered moments; the filter's predictions of each step's (block's) end.
    m_f = jnp.concatenate([prior.mean[None], result.mean[:-1]])
    P_f = jnp.concatenate([prior.cov[None], result.cov[:-1]])
    # Step by step the prediction is recomputed (cheaper than keeping the filter's stored
    # predictions alive, which a caller's jit could otherwise drop); over blocks the filter's
    # step-by-step predictions are the only ones with every step's Q.
    # An adaptive filter's predictions carry the Q it adapted, which the model does not know.
    pred_m, pred_P = (result.pred_mean, result.pred_cov) if result.Q is not None else (None, None)
    if save_every > 1:
        model = _Block(model)
        us = jax.tree_util.tree_map(lambda a: a.reshape((-1, save_every) + a.shape[1:]), us)
        pred_m, pred_P = result.pred_mean, result.pred_cov

    def step(nxt, inputs):
        return smooth_step(model, method, nxt, inputs)

    xs = (m_f, P_f, pred_m, pred_P, us)
    (m0, P0), (ms, Ps) = lax.scan(step, (result.mean[-1], result.cov[-1]), xs, reverse=True)
    mean = jnp.concatenate([ms[1:], result.mean[-1:]])
    cov = jnp.concatenate([Ps[1:], result.cov[-1:]])
    return SmootherResult(mean, cov, Gaussian(m0, P0))


def gaussian_smoother(
    model: StateSpaceModel, prior: Gaussian, result: FilterResult, *, method: Linearization, us: Any = None,
    save_every: int | None = None,
) -> SmootherResult:
    """RTS-type smoother of a filter result with the given linearization (what :func:`rts` and
    :func:`urts` call).

    Args:
        model: the model the filter ran.
        prior: the prior passed to the filter.
        result: its :class:`~jaxnav.FilterResult`.
        method: the linearization of the backward pass's re-prediction.
        us: the filter's controls.
        save_every: None (default: the filter's, stored in the result), or the same value
            again (anything else is refused).

    Returns:
        A :class:`~jaxnav.SmootherResult` at the stored epochs.
    """
    prior, save_every = check_filter_result(model, prior, result, save_every)
    check_controls(us, result.mean.shape[0] * save_every)
    if save_every > 1 and us is None:
        raise ValueError("save_every > 1 needs the controls us (T steps) to re-run each block's transition")
    method.check(prior.cov.shape[-1])
    return checked(run_smoother(model, method, prior, result, us, save_every), type(method).__name__.lower()
                   + " RTS smoother", save_every)


def rts(model: StateSpaceModel, prior: Gaussian, result: FilterResult, *, us: Any = None,
        save_every: int | None = None) -> SmootherResult:
    """EKF-based Rauch-Tung-Striebel smoother.

    Args:
        model: the model the filter ran.
        prior: the prior passed to the filter.
        result: its :class:`~jaxnav.FilterResult` (mean (T, nx), cov (T, n, n)).
        us: the same controls.
        save_every: None (the filter's, which the result stores) or the same value: with
            save_every > 1 the smoother works on the stored epochs,
            with the cross-covariance of each block from the block's composed transition (its
            Jacobian for ``rts``, sigma points for ``urts``). That is exact when nothing is
            observed inside a block except at its last step (fixes at block ends).

    Returns:
        A :class:`~jaxnav.SmootherResult` at the stored epochs.
    """
    return gaussian_smoother(model, prior, result, method=Extended(), us=us, save_every=save_every)


def urts(
    model: StateSpaceModel,
    prior: Gaussian,
    result: FilterResult,
    *,
    us: Any = None,
    sigma_points: SigmaPointRule | None = None,
    save_every: int | None = None,
) -> SmootherResult:
    """Unscented RTS smoother (Särkkä 2008).

    Args:
        model: the model the filter ran.
        prior: the prior passed to the filter.
        result: its :class:`~jaxnav.FilterResult`.
        us: the same controls.
        sigma_points: as for :func:`jaxnav.ukf`.
        save_every: as for :func:`rts`.

    Returns:
        A :class:`~jaxnav.SmootherResult` at the stored epochs.
    """
    rule = ScaledSigmaPoints() if sigma_points is None else sigma_points
    return gaussian_smoother(model, prior, result, method=Unscented(rule), us=us, save_every=save_every)
