"""Square-root Kalman filters: the EKF and UKF propagating Cholesky factors instead of covariances.

A covariance filter forms P − K S Kᵀ (or the Joseph form) and factors S and P each step; in
float32, with a precise measurement of a poorly scaled state, rounding makes P indefinite and
the next factorization fails. A square-root filter carries the lower factor L (P = L Lᵀ) and
never forms P: the prediction is the triangular factor of [F L, L_Q] by a QR decomposition,
the update the factor of the "array" [[L_R, H L], [0, L]] (Kailath's array algorithm: its
triangular form holds S^{1/2}, the gain and the posterior factor at once). The unscented form
takes sigma points from L directly, factors the weighted deviations by QR, applies a
negative centre weight (the scaled rule at small α) as a rank-one downdate (van der Merwe &
Wan 2001), and forms the posterior factor from the points' deviations less the gain times
theirs, with K L_R beside them (a sum of squares, so no downdate by the gain). In float64 both equal :func:`jaxnav.ekf` and :func:`jaxnav.ukf`
to rounding; ``cov`` in the result is L Lᵀ, positive semidefinite by construction. Euclidean
states only.
"""

from __future__ import annotations

import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from ..core.gaussian import Gaussian
from ..core.health import checked
from ..core.inputs import check_sequence
from ..core.linalg import cholesky, solve_lower
from ..core.model import StateSpaceModel
from ..core.results import FilterResult
from ..core.sigma_points import ScaledSigmaPoints, SigmaPointRule
from ..core.types import Array, Mask, Measurements
from ..core.update import masked_linear


def tria(A: Array) -> Array:
    """A lower-triangular L (r, r) with L Lᵀ = A Aᵀ, for A (r, c), by a QR decomposition of Aᵀ
    (the diagonal made non-negative)."""
    L = jnp.linalg.qr(A.T, mode="r").T  # needs c ≥ r, as every array here has
    return L * jnp.where(jnp.diagonal(L) < 0, -1.0, 1.0)[None, :]


def chol_update(L: Array, x: Array, sign: float) -> Array:
    """The lower factor of L Lᵀ + sign · x xᵀ (a rank-one update, sign +1, or downdate, −1)."""
    n = L.shape[0]

    def body(k, carry):
        L, x = carry
        r2 = L[k, k] ** 2 + sign * x[k] ** 2
        r = jnp.sqrt(jnp.maximum(r2, 0.0))
        c, s = r / L[k, k], x[k] / L[k, k]
        below = jnp.arange(n) > k
        col = jnp.where(below, (L[:, k] + sign * s * x) / c, L[:, k])
        col = col.at[k].set(r)
        x = jnp.where(below, c * x - s * col, x)
        return L.at[:, k].set(col), x

    return lax.fori_loop(0, n, body, (L, x))[0]


def _log_lik(X, w, observed):
    return -0.5 * (w @ w + jnp.sum(observed) * math.log(2 * math.pi)) - jnp.sum(jnp.log(jnp.diagonal(X)) * observed)


def _ekf_step(model, carry, inputs):
    m, L = carry
    u, y, observed = inputs
    n = m.shape[0]
    m_pred = model.transition(m, u)
    F = jax.jacfwd(lambda x: model.transition(x, u))(m)
    L_pred = tria(jnp.concatenate([F @ L, cholesky(model.transition_cov(m, u))], axis=1))
    H = jax.jacfwd(lambda x: model.observation(x, u))(m_pred)
    v = y - model.observation(m_pred, u)
    H, v, R = masked_linear(H, v, model.observation_cov(m_pred, u), observed)
    k = v.shape[0]
    pre = jnp.block([[cholesky(R), H @ L_pred], [jnp.zeros((n, k), m.dtype), L_pred]])
    post = tria(pre)
    X, Y, L_f = post[:k, :k], post[k:, :k], post[k:, k:]
    w = solve_lower(X, v)
    m_f = m_pred + Y @ w  # K v = Y X⁻¹ v
    return (m_f, L_f), (m_f, L_f, m_pred, L_pred, v, X, _log_lik(X, w, observed))


def _points(rule, m, L):
    dx = rule.offsets(L)
    return m[None, :] + dx, dx


def _sqrt_spread(rule, D, wm, wc, extra):
    """Weighted mean of deviations D (N, p) and the lower factor of Σ wc_i (D_i − d̄)(D_i − d̄)ᵀ
    + extra extraᵀ: QR of the positive-weight part, a downdate for a negative centre weight."""
    d_mean = wm @ D
    E = D - d_mean[None, :]
    if rule.has_center:
        S = tria(jnp.concatenate([(jnp.sqrt(jnp.abs(wc[1:]))[:, None] * E[1:]).T, extra], axis=1))
        return d_mean, chol_update(S, jnp.sqrt(jnp.abs(wc[0])) * E[0], jnp.sign(wc[0]))
    return d_mean, tria(jnp.concatenate([(jnp.sqrt(wc)[:, None] * E).T, extra], axis=1))


def _ukf_step(model, rule, carry, inputs):
    m, L = carry
    u, y, observed = inputs
    n = m.shape[0]
    wm, wc = rule.weights(n, m.dtype)
    X, _ = _points(rule, m, L)
    Y = jax.vmap(model.transition, in_axes=(0, None))(X, u)
    ref = Y[0] if rule.has_center else model.transition(m, u)
    d_mean, L_pred = _sqrt_spread(rule, Y - ref, wm, wc, cholesky(model.transition_cov(m, u)))
    m_pred = ref + d_mean
    Xp, dx = _points(rule, m_pred, L_pred)
    Z = jax.vmap(model.observation, in_axes=(0, None))(Xp, u)
    z_ref = Z[0] if rule.has_center else model.observation(m_pred, u)
    R = model.observation_cov(m_pred, u)
    Z, _, R = masked_linear(Z.T - z_ref[:, None], y, R, observed)
    z_mean, S_half = _sqrt_spread(rule, Z.T, wm, wc, cholesky(R))
    Z = Z.T
    v = (y - z_ref - z_mean) * observed.astype(m.dtype)
    C = (dx * wc[:, None]).T @ (Z - z_mean[None, :])  # Σ wc dx (Z − ẑ)ᵀ, (n, m)
    U = jax.scipy.linalg.solve_triangular(S_half, C.T, lower=True).T  # K S^{1/2} = C S^{-ᵀ/2}
    w = solve_lower(S_half, v)
    m_f = m_pred + U @ w
    # the posterior factor from squares only: P⁺ = Σ wc (δx − K δz)(δx − K δz)ᵀ + K R Kᵀ, which
    # is P − K S Kᵀ for K = C S⁻¹, by QR (downdating L by K S^{1/2} fails in float32 where the
    # posterior is nearly singular)
    K = jax.scipy.linalg.solve_triangular(S_half, U.T, lower=True, trans=1).T
    _, L_f = _sqrt_spread(rule, dx - (Z - z_mean[None, :]) @ K.T, wm, wc, K @ cholesky(R))
    return (m_f, L_f), (m_f, L_f, m_pred, L_pred, v, S_half, _log_lik(S_half, w, observed))


@eqx.filter_jit
def _run(model, rule, prior, ys, us, mask) -> FilterResult:
    L0 = cholesky(prior.cov)
    if rule is None:
        step = lambda c, i: _ekf_step(model, c, i)  # noqa: E731
    else:
        step = lambda c, i: _ukf_step(model, rule, c, i)  # noqa: E731
    _, (m, L, mp, Lp, v, X, ll) = lax.scan(step, (prior.mean, L0), (us, ys, mask))
    outer = lambda A: A @ jnp.swapaxes(A, -1, -2)  # noqa: E731
    return FilterResult(m, outer(L), mp, outer(Lp), v, outer(X), ll, ll.sum())


def sqrt_filter(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *, sigma_points: SigmaPointRule | None = None,
                unscented: bool = False, us: Any = None, mask: Mask | None = None) -> FilterResult:
    """The square-root EKF (default) or UKF (``unscented=True``) (module docstring).

    Args:
        model: a Euclidean :class:`~jaxnav.StateSpaceModel`.
        prior: belief about x_0; ys (T, m), us, mask: as for :func:`jaxnav.ekf`.
        sigma_points: the UKF's rule (default ``ScaledSigmaPoints()``), with ``unscented``.
        unscented: propagate sigma points instead of Jacobians.

    Returns:
        A :class:`~jaxnav.FilterResult` with ``cov`` = L Lᵀ (and S, the predictions alike),
        every step stored.
    """
    if not model.euclidean:
        raise TypeError("sqrt_filter needs a Euclidean state; use jaxnav.ekf or jaxnav.ukf for a manifold model")
    if sigma_points is not None and not unscented:
        raise ValueError("sigma_points is for the square-root UKF: pass unscented=True")
    rule = (ScaledSigmaPoints() if sigma_points is None else sigma_points) if unscented else None
    prior, ys, us, mask = check_sequence(model, prior, ys, us, mask)
    if rule is not None:
        rule.check(prior.cov.shape[-1])
    return checked(_run(model, rule, prior, ys, us, mask), "square-root " + ("UKF" if unscented else "EKF"))
