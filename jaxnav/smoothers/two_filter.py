"""The three-part (two-filter) smoother of the report, eq 27.

A forward filter, a backward filter and their combination

    P_s = (P_f⁻¹ + P_b⁻¹)⁻¹,   x_s = P_s (P_f⁻¹ x_f + P_b⁻¹ x_b).

The backward filter runs in information form (I_b = P_b⁻¹, i_b = P_b⁻¹ x_b) because it starts
at the last epoch with no information (P_b infinite). To avoid counting y_k twice, the forward
*filtered* belief (y_1..y_k) is combined with the backward *predicted* information
(y_{k+1}..y_T). The model is linearized statistically around the forward filtered beliefs
using the given moments method: F = Cᵀ P⁻¹, c = m⁻ − F m, Q_eff = P⁻ − F P Fᵀ for the
dynamics and H = Cᵀ P⁻¹, d = ŷ − H m, R_eff = S − H P Hᵀ for the measurement. With
:class:`Extended` moments these are the Jacobians and the model's own Q and R; with
:class:`Unscented` they are the sigma-point (statistical linear regression) ones.

Backward recursion from k = T down to 1, information form, no inversion of P_b or Q:

    Ĩ_k = I_k + Hᵀ R⁻¹ H,            ĩ_k = i_k + Hᵀ R⁻¹ (y_k − d)       (observed components)
    I_{k-1} = Fᵀ (I + Ĩ_k Q)⁻¹ Ĩ_k F,  i_{k-1} = Fᵀ (I + Ĩ_k Q)⁻¹ (ĩ_k − Ĩ_k c)

and the combination, again without inverses of P_f:
P_s = (I + P_f I_b)⁻¹ P_f, x_s = (I + P_f I_b)⁻¹ (x_f + P_f i_b).

Everything is written in each epoch's tangent space at the forward filtered estimate m_k
(x_k = m_k ⊕ δ_k), so manifold states (the INS's attitude) work as the Euclidean ones do: the
backward information is about δ_k, the measurement is linearized at δ = 0 (d = ŷ), the
transition maps δ_{k-1} to δ_k with offset c = local(m_k, m⁻_k) (the prediction seen from
m_k; the tangent spaces at m⁻_k and m_k are identified to first order, as the RTS smoother on
a manifold does), and the smoothed mean is m_k ⊕ δ_s. For a Euclidean state this is the
absolute-coordinate recursion above, shifted.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax.numpy as jnp
from jax import lax

from ..core.gaussian import Gaussian
from ..core.health import checked
from ..core.inputs import check_filter_result, check_sequence
from ..core.linalg import cho_solve, cholesky, symmetrize
from ..core.linearization import Extended, Linearization
from ..core.model import StateSpaceModel
from ..core.results import FilterResult, SmootherResult
from ..core.types import Mask, Measurements
from ..core.update import masked_cov


def _combine(m_f, P_f, I_b, i_b):
    A = jnp.eye(P_f.shape[-1], dtype=P_f.dtype) + P_f @ I_b
    P_s = symmetrize(jnp.linalg.solve(A, P_f))
    m_s = jnp.linalg.solve(A, m_f + P_f @ i_b)
    return m_s, P_s


def _linearize_measurement(model, method, m, P, u, observed):
    """y ≈ ŷ + H δ + N(0, R_eff) about x = m ⊕ δ: (H (m, n) masked, ŷ (m,), R_eff (m, m))."""
    y_hat, S, C, _ = method.measure(model, m, P, u)
    H = cho_solve(cholesky(P), C).T  # Cᵀ P⁻¹, (m, n)
    R_eff = symmetrize(S - H @ P @ H.T)
    return H * observed[:, None], y_hat, masked_cov(R_eff, observed)


def _linearize_transition(model, method, m, P, u, m_next):
    """δ_next ≈ F δ + c + N(0, Q_eff) for x = m ⊕ δ and x_next = m_next ⊕ δ_next."""
    m_pred, P_pred, C = method.predict(model, m, P, u)
    F = cho_solve(cholesky(P), C).T  # Cᵀ P⁻¹, (n, n)
    return F, model.local(m_next, m_pred), symmetrize(P_pred - F @ P @ F.T)


@eqx.filter_jit
def _run(model, method, prior, result, ys, us, mask):
    n = result.cov.shape[-1]
    eye = jnp.eye(n, dtype=result.cov.dtype)
    m_prev = jnp.concatenate([prior.mean[None], result.mean[:-1]])
    P_prev = jnp.concatenate([prior.cov[None], result.cov[:-1]])

    def step(carry, inputs):
        # carry: backward predicted information about δ_k (from y_{k+1..T}), at m_f
        I_b, i_b = carry
        m_f, P_f, m_prev, P_prev, y, observed, u = inputs
        d_s, P_s = _combine(jnp.zeros((n,), P_f.dtype), P_f, I_b, i_b)
        H, y_hat, R = _linearize_measurement(model, method, m_f, P_f, u, observed)
        RiH = cho_solve(cholesky(R), H)  # R⁻¹ H, (m, n)
        It = I_b + H.T @ RiH
        it = i_b + RiH.T @ jnp.where(observed, y - y_hat, 0.0)
        F, c, Q = _linearize_transition(model, method, m_prev, P_prev, u, m_f)
        B = jnp.linalg.solve(eye + It @ Q, jnp.concatenate([It, (it - It @ c)[:, None]], axis=1))
        I_new = symmetrize(F.T @ B[:, :n] @ F)
        i_new = F.T @ B[:, n]
        return (I_new, i_new), (model.retract(m_f, d_s), P_s)

    zero = (jnp.zeros((n, n), result.cov.dtype), jnp.zeros((n,), result.cov.dtype))
    xs = (result.mean, result.cov, m_prev, P_prev, ys, mask, us)
    (I0, i0), (ms, Ps) = lax.scan(step, zero, xs, reverse=True)
    d0, P0 = _combine(jnp.zeros((n,), prior.cov.dtype), prior.cov, I0, i0)
    return SmootherResult(ms, Ps, Gaussian(model.retract(prior.mean, d0), P0))


def two_filter_smoother(
    model: StateSpaceModel,
    prior: Gaussian,
    result: FilterResult,
    ys: Measurements,
    *,
    us: Any = None,
    mask: Mask | None = None,
    method: Linearization | None = None,
) -> SmootherResult:
    """Three-part smoother (forward filter ``result``, backward information filter, eq 27),
    in the tangent spaces of the forward estimates (module docstring), so for manifold states
    too.

    Args:
        model: the model the filter ran.
        prior: the prior passed to the filter.
        result: the forward filter's :class:`~jaxnav.FilterResult` (``save_every=1``).
        ys: (T, m) the measurements again.
        us: the filter's controls.
        mask: the filter's mask.
        method: the moments used to linearize, default :class:`~jaxnav.Extended`.

    Returns:
        A :class:`~jaxnav.SmootherResult`.
    """
    check_filter_result(model, prior, result, 1)
    prior, ys, us, mask = check_sequence(model, prior, ys, us, mask)
    if ys.shape[0] != result.mean.shape[0]:
        raise ValueError(f"ys has {ys.shape[0]} steps but the filter result has {result.mean.shape[0]}")
    method = Extended() if method is None else method
    method.check(prior.cov.shape[-1])
    return checked(_run(model, method, prior, result, ys, us, mask), "two_filter_smoother")
