"""Parallel-in-time Kalman filtering (Särkkä & García-Fernández 2021).

A sequential Kalman filter is T dependent steps. For an affine Gaussian model
x_k = F_k x_{k-1} + c_k + q_k, y_k = H_k x_k + d_k + r_k the filtering recursion is instead an
associative combination of per-step elements (A, b, C, η, J) — each step's conditional
p(x_k | x_{k-1}, y_k) and the information it carries back about x_{k-1} — so
``jax.lax.associative_scan`` computes every filtered moment in O(log T) sequential depth (with
about twice the work). On a CPU that buys nothing; on a GPU with long records it is the
difference between T kernel launches and log T.

A nonlinear model is linearized about a nominal trajectory x̄ (Taylor expansion at x̄_{k-1}
for f and at x̄_k for h), so the result is exact for affine models and an EKF-like
approximation otherwise; :func:`jaxnav.smoothers.parallel.parallel_iterated_smoother`
re-linearizes about the smoothed trajectory until it converges (the parallel IEKS). Euclidean
states only.
"""

from __future__ import annotations

import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp

from ..core.gaussian import Gaussian
from ..core.health import checked
from ..core.inputs import check_sequence
from ..core.linalg import cholesky, solve_lower, symmetrize
from ..core.model import StateSpaceModel
from ..core.results import FilterResult
from ..core.types import Array, Mask, Measurements
from ..core.update import masked_linear


def affine_model(model: StateSpaceModel, x0: Array, nominal: Array, us: Any):
    """Per step k = 1..T the affine model about the nominal states x̄_0 = x0 (nx,) and x̄_1..x̄_T
    (T, nx): F (T, n, n), c (T, n) of the transition from x_{k-1}, Q (T, n, n); H (T, m, n),
    d (T, m), R (T, m, m) of the measurement of x_k."""
    prev = jnp.concatenate([x0[None], nominal[:-1]])

    def one(xp, x, u):
        F = jax.jacfwd(lambda z: model.transition(z, u))(xp)
        H = jax.jacfwd(lambda z: model.observation(z, u))(x)
        return (F, model.transition(xp, u) - F @ xp, model.transition_cov(xp, u), H,
                model.observation(x, u) - H @ x, model.observation_cov(x, u))

    if us is None:
        return jax.vmap(lambda a, b: one(a, b, None))(prev, nominal)
    return jax.vmap(one)(prev, nominal, us)


def _elements(prior, F, c, Q, H, d, R, y):
    """The filtering elements (A, b, C, η, J) of every step (leading axis T)."""
    n = F.shape[-1]
    eye = jnp.eye(n, dtype=F.dtype)

    def gain(P, Hk, Rk):
        S = symmetrize(Hk @ P @ Hk.T + Rk)
        L = cholesky(S)
        W = solve_lower(L, Hk @ P)  # L⁻¹ H P
        return S, L, jax.scipy.linalg.solve_triangular(L, W, lower=True, trans=1).T  # K = P Hᵀ S⁻¹

    def first(Fk, ck, Qk, Hk, dk, Rk, yk):
        m = Fk @ prior.mean + ck
        P = symmetrize(Fk @ prior.cov @ Fk.T + Qk)
        S, _, K = gain(P, Hk, Rk)
        zero = jnp.zeros((n, n), F.dtype)
        return zero, m + K @ (yk - Hk @ m - dk), symmetrize(P - K @ S @ K.T), jnp.zeros(n, F.dtype), zero

    def later(Fk, ck, Qk, Hk, dk, Rk, yk):
        S, L, K = gain(Qk, Hk, Rk)
        IKH = eye - K @ Hk
        HF = solve_lower(L, Hk @ Fk)  # L⁻¹ H F
        r = solve_lower(L, yk - Hk @ ck - dk)
        return IKH @ Fk, ck + K @ (yk - Hk @ ck - dk), symmetrize(IKH @ Qk), HF.T @ r, symmetrize(HF.T @ HF)

    e1 = first(F[0], c[0], Q[0], H[0], d[0], R[0], y[0])
    rest = jax.vmap(later)(F[1:], c[1:], Q[1:], H[1:], d[1:], R[1:], y[1:])
    return tuple(jnp.concatenate([a[None], b]) for a, b in zip(e1, rest))


def _combine(ei, ej):
    """(A, b, C, η, J)_i ⊗ (A, b, C, η, J)_j, i before j, batched over a leading axis."""
    Ai, bi, Ci, ei_, Ji = ei
    Aj, bj, Cj, ej_, Jj = ej
    n = Ai.shape[-1]
    eye = jnp.eye(n, dtype=Ai.dtype)
    M = jnp.linalg.solve(jnp.swapaxes(eye + Ci @ Jj, -1, -2), jnp.swapaxes(Aj, -1, -2))
    AjM = jnp.swapaxes(M, -1, -2)  # A_j (I + C_i J_j)⁻¹
    N = jnp.linalg.solve(eye + Ci @ Jj, Ai)  # (I + C_i J_j)⁻¹ A_i
    Nt = jnp.swapaxes(N, -1, -2)  # A_iᵀ (I + J_j C_i)⁻¹, C and J being symmetric
    A = AjM @ Ai
    b = jnp.einsum("...ij,...j->...i", AjM, bi + jnp.einsum("...ij,...j->...i", Ci, ej_)) + bj
    C = symmetrize(AjM @ Ci @ jnp.swapaxes(Aj, -1, -2) + Cj)
    eta = jnp.einsum("...ij,...j->...i", Nt, ej_ - jnp.einsum("...ij,...j->...i", Jj, bi)) + ei_
    J = symmetrize(Nt @ Jj @ Ai + Ji)
    return A, b, C, eta, J


@eqx.filter_jit
def _run(model, prior, ys, us, mask, nominal, x0=None) -> FilterResult:
    F, c, Q, H, d, R = affine_model(model, prior.mean if x0 is None else x0, nominal, us)
    H, d, R = masked_linear(H, d, R, mask)
    y = ys * mask
    _, m, P, _, _ = jax.lax.associative_scan(_combine, _elements(prior, F, c, Q, H, d, R, y))
    # the predictions, innovations and likelihood, all steps at once from the filtered moments
    m_prev = jnp.concatenate([prior.mean[None], m[:-1]])
    P_prev = jnp.concatenate([prior.cov[None], P[:-1]])
    m_pred = jnp.einsum("tij,tj->ti", F, m_prev) + c
    P_pred = symmetrize(F @ P_prev @ jnp.swapaxes(F, -1, -2) + Q)
    v = (y - jnp.einsum("tij,tj->ti", H, m_pred) - d) * mask
    S = symmetrize(H @ P_pred @ jnp.swapaxes(H, -1, -2) + R)
    L = cholesky(S)
    w = jax.vmap(solve_lower)(L, v)
    ll = -0.5 * (jnp.sum(w * w, -1) + mask.sum(-1) * math.log(2 * math.pi)) \
        - jnp.sum(jnp.log(jnp.diagonal(L, axis1=-2, axis2=-1)) * mask, -1)
    return FilterResult(m, P, m_pred, P_pred, v, S, ll, ll.sum())


def parallel_kalman_filter(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *, us: Any = None,
                           mask: Mask | None = None, nominal: Array | None = None) -> FilterResult:
    """The Kalman filter by an associative scan (module docstring), every step stored.

    Args:
        model: a Euclidean model (affine for an exact result).
        prior: belief about x_0.
        ys: (T, m) measurements; us, mask: as for :func:`jaxnav.ekf`.
        nominal: (T, nx) states the model is linearized about (x_1..x_T); default the prior
            mean pushed through f (any point for an affine model).

    Returns:
        A :class:`~jaxnav.FilterResult`, equal to :func:`jaxnav.ekf`'s for an affine model.
    """
    if not model.euclidean:
        raise TypeError("parallel_kalman_filter needs a Euclidean state (its elements add states); "
                        "use jaxnav.ekf for a manifold model")
    prior, ys, us, mask = check_sequence(model, prior, ys, us, mask)
    if nominal is None:
        nominal = propagate(model, prior.mean, us, ys.shape[0])
    elif jnp.shape(nominal) != (ys.shape[0], prior.mean.shape[0]):
        raise ValueError(f"nominal must have shape (T, nx) = {(ys.shape[0], prior.mean.shape[0])}, "
                         f"got {jnp.shape(nominal)}")
    return checked(_run(model, prior, ys, us, mask, jnp.asarray(nominal, prior.mean.dtype)), "parallel Kalman filter")


def propagate(model: StateSpaceModel, x0: Array, us: Any, T: int) -> Array:
    """x_1..x_T (T, nx) of the noise-free transition from x0."""
    def step(x, u):
        x = model.transition(x, u)
        return x, x

    return jax.lax.scan(step, x0, us, length=T)[1]
