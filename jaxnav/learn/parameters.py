"""Unconstrained parameterizations for gradient descent.

- Covariances: log-Cholesky. raw (n, n): its strict lower triangle holds the Cholesky factor's
  off-diagonal entries and its diagonal the logarithms of the factor's diagonal, so every raw
  matrix maps to a positive-definite L Lᵀ and every positive-definite matrix has one raw.
- The UKF's α ∈ (0, 1]: α = exp(−softplus(r)), smooth and never 0 or above 1 for finite r.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

Array = jax.Array


def cov_from_raw(raw: Array) -> Array:
    """Positive-definite (n, n) covariance from an unconstrained (n, n) raw matrix."""
    L = jnp.tril(raw, -1) + jnp.diag(jnp.exp(jnp.diagonal(raw)))
    return L @ L.T


def cov_to_raw(cov: Array) -> Array:
    """Inverse of :func:`cov_from_raw` for a positive-definite covariance."""
    L = jnp.linalg.cholesky(jnp.asarray(cov))
    return jnp.tril(L, -1) + jnp.diag(jnp.log(jnp.diagonal(L)))


def alpha_from_raw(raw: Array) -> Array:
    return jnp.exp(-jax.nn.softplus(raw))


def alpha_to_raw(alpha) -> Array:
    """Inverse of :func:`alpha_from_raw` for α ∈ (0, 1)."""
    a = jnp.asarray(alpha)
    return jnp.log(jnp.expm1(-jnp.log(a)))  # softplus⁻¹(−log α)
