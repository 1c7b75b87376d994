"""Small dense linear algebra that never returns NaN for a covariance.

Filters factor covariances thousands of times per run. LAPACK's Cholesky returns NaN for a
matrix that rounding has made slightly indefinite or singular. :func:`cholesky` therefore calls
LAPACK and, only for the matrices where it fails, uses a *pivot-clamped* Cholesky written in
array operations:

    for j = 0..n-1:
        v_i   = P_ij - sum_{k<j} L_ik L_jk               for i >= j
        if v_j > tol:  L_jj = sqrt(v_j),  L_ij = v_i / L_jj      (i > j)
        else:          L_jj = sqrt(tol),  L_ij = 0               (the fallback)

with tol = n * eps * max_i |P_ii|. For a positive-definite P whose pivots all exceed tol this is
exactly the Cholesky factor. A pivot at or below tol means P has (numerically) no variance
left in that direction: the factor then keeps a tiny variance tol there and drops the
direction's correlations. For a positive-semidefinite P those correlations are bounded by
sqrt(v_j v_i), i.e. at rounding level, so L Lᵀ = P + E with E at rounding level; for an
indefinite P (a negative pivot -δ) L Lᵀ is a nearby semidefinite matrix, off by about
sqrt(δ·max P_ii). Either way a usable square root instead of NaN.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

Array = jax.Array

def symmetrize(P: Array) -> Array:
    """(P + Pᵀ)/2 over the last two axes."""
    return 0.5 * (P + jnp.swapaxes(P, -1, -2))


def _tolerance(P: Array) -> Array:
    n = P.shape[-1]
    scale = jnp.max(jnp.abs(jnp.diagonal(P)))
    # `tiny` keeps an all-zero matrix from giving a zero pivot (and a division by zero).
    return jnp.maximum(n * jnp.finfo(P.dtype).eps * scale, jnp.finfo(P.dtype).tiny)


def clamped_cholesky(P: Array) -> Array:
    """Pivot-clamped lower Cholesky factor of P (n, n), as the module explains; never NaN.

    Only P's lower triangle is read. Batch with ``jax.vmap``.
    """
    n = P.shape[-1]
    if P.shape != (n, n):
        raise ValueError(f"cholesky expects an (n, n) matrix, got shape {P.shape}")
    tol = _tolerance(P)
    # A loop over the columns, not straight-line code: the fallback runs only where LAPACK
    # failed, and unrolled it cost about 3 s of compilation per call site at n = 21.
    idx = jnp.arange(n)

    def body(j, L):
        v = P[:, j] - L @ L[j]
        ok = v[j] > tol
        d = jnp.sqrt(jnp.where(ok, v[j], tol))
        col = jnp.where((idx > j) & ok, v / d, 0.0)
        col = jnp.where(idx == j, d, col)
        return L.at[:, j].set(col)

    return lax.fori_loop(0, n, body, jnp.zeros_like(P))


def _guarded(P: Array) -> Array:
    """LAPACK on the whole stack P (..., n, n); the clamped factor only if some matrix failed.

    ``P`` holds every batch at once (see ``_stacked``), so the predicate is a scalar and
    ``lax.cond`` really skips the fallback in the common, positive-definite case.
    """
    # Inputs are symmetric already (callers symmetrize); read the lower triangle only, as the
    # clamped factor does, instead of averaging the two triangles once more.
    L = jnp.linalg.cholesky(P, symmetrize_input=False)
    # A failed factorization is NaN throughout its lower triangle, and a non-finite entry
    # anywhere propagates to a later pivot, so the diagonal tells.
    ok = jnp.all(jnp.isfinite(jnp.diagonal(L, axis1=-2, axis2=-1)), axis=-1)

    def repair(P):
        flat = P.reshape((-1,) + P.shape[-2:])
        fixed = jax.vmap(clamped_cholesky)(flat).reshape(P.shape)
        return jnp.where(ok[..., None, None], L, fixed)

    return lax.cond(jnp.all(ok), lambda P: L, repair, P)


@jax.custom_batching.custom_vmap
def _stacked(P: Array) -> Array:
    return _guarded(P)


@_stacked.def_vmap
def _stacked_vmap(axis_size, in_batched, P):
    # Under vmap, call again on the stacked array: an enclosing vmap intercepts that call in
    # turn, so the outermost call sees every matrix of every batch level at once. The call goes
    # through `cholesky`, whose derivative rule JAX then uses when it differentiates this rule
    # (second derivatives); differentiating `_stacked` itself would recurse without end.
    (batched,) = in_batched
    return cholesky(P), batched


@jax.custom_jvp
def cholesky(P: Array) -> Array:
    """Lower Cholesky factor L (n, n) of a covariance P, never NaN.

    Positive-definite P: LAPACK's factor (one batched call under ``vmap``). If any matrix of
    the batch fails (LAPACK gives NaN for indefinite or numerically singular input), those
    matrices get :func:`clamped_cholesky` instead — the fallback costs nothing until needed.
    Differentiable (the usual Cholesky derivative dL = L Φ(L⁻¹ dP L⁻ᵀ)). P must be
    symmetric; only its lower triangle is read.
    """
    return _stacked(P)


@cholesky.defjvp
def _cholesky_jvp(primals, tangents):
    (P,), (dP,) = primals, tangents
    L = cholesky(P)
    X = solve_lower(L, symmetrize(dP))
    X = solve_lower(L, jnp.swapaxes(X, -1, -2))  # L⁻¹ dP L⁻ᵀ
    n = P.shape[-1]
    Phi = jnp.tril(X, -1) + 0.5 * X * jnp.eye(n, dtype=P.dtype)
    return L, L @ Phi


def solve_lower(L: Array, B: Array) -> Array:
    """X with L X = B, L lower triangular (n, n), B (n,) or (n, k)."""
    return jax.scipy.linalg.solve_triangular(L, B, lower=True)


def cho_solve(L: Array, B: Array) -> Array:
    """X with (L Lᵀ) X = B, for L from :func:`cholesky`; B (n,) or (n, k)."""
    return jax.scipy.linalg.solve_triangular(L, solve_lower(L, B), lower=True, trans=1)


def psd_project(P: Array, floor: float = 0.0) -> Array:
    """Nearest symmetric matrix with eigenvalues ≥ floor (Frobenius norm); (n, n)."""
    w, V = jnp.linalg.eigh(symmetrize(P))
    return symmetrize((V * jnp.maximum(w, floor)) @ V.T)
