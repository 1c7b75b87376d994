"""The Gaussian measurement update shared by every Kalman-type filter."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from .linalg import cholesky, solve_lower, symmetrize
from .model import StateSpaceModel

Array = jax.Array


class Euclidean:
    """What :func:`condition` needs of a model whose state is a plain vector: retraction by
    addition. Pass ``EUCLIDEAN`` as the model to condition a bare Gaussian (a Rao-Blackwellized
    particle's linear part, say)."""

    euclidean = True

    @staticmethod
    def retract(x: Array, dx: Array) -> Array:
        return x + dx


EUCLIDEAN = Euclidean()


def masked_cov(S: Array, observed: Array) -> Array:
    """S (..., m, m) with the rows and columns of the unobserved components (``observed``
    (..., m) False) replaced by the identity's: they then carry no information, and the matrix
    stays definite for its Cholesky factor."""
    both = observed[..., :, None] & observed[..., None, :]
    return jnp.where(both, S, jnp.eye(S.shape[-1], dtype=S.dtype))


def masked_linear(H: Array, r: Array, R: Array, observed: Array) -> tuple[Array, Array, Array]:
    """A linear(ized) measurement without its unobserved components: their rows of H
    (..., m, n) and of r (..., m) (a residual or an offset) zeroed, R (..., m, m) by
    :func:`masked_cov`."""
    o = observed.astype(H.dtype)
    return H * o[..., None], r * o, masked_cov(R, observed)


def condition(
    model: StateSpaceModel,
    m_pred: Array,
    P_pred: Array,
    y: Array,
    observed: Array,
    y_hat: Array,
    S: Array,
    C: Array,
    H: Array | None = None,
    R: Array | None = None,
) -> tuple[Array, Array, Array, Array]:
    """Condition N(m_pred, P_pred) on y, given the predicted measurement moments.

    y, y_hat: (m,). S: (m, m) innovation covariance. C: (n, m) state-measurement
    cross-covariance. observed: (m,) bool, False components are ignored exactly (their gain
    column is zero and they add nothing to the likelihood). With the Jacobian H (m, n) and
    R (m, m) the covariance update uses the Joseph form (I−KH)P(I−KH)ᵀ + KRKᵀ, which stays
    positive semidefinite under rounding and for any gain; otherwise P − K S Kᵀ.

    Returns (m_filt (nx,), P_filt (n, n), innovation (m,) (0 where unobserved),
    log predictive density of the observed components ()).
    """
    v = jnp.where(observed, y - y_hat, 0.0)
    both = observed[:, None] & observed[None, :]  # masked_cov(S, observed), spelled out
    S_obs = jnp.where(both, S, jnp.eye(S.shape[-1], dtype=S.dtype))
    C_obs = C * observed[None, :]
    L = cholesky(S_obs)
    # One triangular solve gives W = L⁻¹ Cᵀ (m, n) and w = L⁻¹ v (m,): then K v = Wᵀ w and
    # K S Kᵀ = C S⁻¹ Cᵀ = Wᵀ W, so the gain itself is only formed for the Joseph form.
    Ww = solve_lower(L, jnp.concatenate([C_obs.T, v[:, None]], axis=1))
    W, w = Ww[:, :-1], Ww[:, -1]
    m_filt = model.retract(m_pred, W.T @ w)
    if H is not None:
        K = jax.scipy.linalg.solve_triangular(L, W, lower=True, trans=1).T  # C S⁻¹, (n, m)
        A = jnp.eye(P_pred.shape[-1], dtype=P_pred.dtype) - K @ H
        P_filt = A @ P_pred @ A.T + K @ R @ K.T
    else:
        P_filt = P_pred - W.T @ W
    n_obs = jnp.sum(observed)
    log_lik = -0.5 * (w @ w + n_obs * math.log(2 * math.pi)) - jnp.sum(jnp.log(jnp.diagonal(L)))
    return m_filt, symmetrize(P_filt), v, log_lik
