"""Sigma-point rules: deterministic point sets that match a Gaussian's moments.

A rule gives unit points ξ_i (N, n) and weights; for a belief N(m, P) with lower Cholesky
factor L the points are χ_i = m ⊕ L ξ_i. Mean weights ``wm`` and covariance weights ``wc``
each sum to one (``wc`` up to the scaled rule's 1 - α² + β correction).
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array


class SigmaPointRule(eqx.Module):
    """Protocol: ``unit_points(n) -> (N, n)``, ``weights(n) -> (wm (N,), wc (N,))``.

    ``has_center`` (class attribute) says whether point 0 is the mean itself, so the
    transformed centre can serve as the reference point on a manifold.
    """

    has_center = False

    def check(self, n: int) -> None:
        """Refuse a rule unusable for dimension n (before a run); tracers pass."""

    @abc.abstractmethod
    def unit_points(self, n: int, dtype=None) -> Array: ...

    @abc.abstractmethod
    def weights(self, n: int, dtype=None) -> tuple[Array, Array]: ...

    def offsets(self, L: Array) -> Array:
        """Offsets L ξ_i of the points from the mean, (N, n), for a lower factor L (n, n)."""
        return self.unit_points(L.shape[-1], L.dtype) @ L.T

    def spread(self, D: Array, wm: Array, wc: Array) -> tuple[Array, Array, Array]:
        """The points' weighted moments, as :func:`weighted_spread` (which rules may speed up
        by their weights' structure, with the same result)."""
        return weighted_spread(D, wm, wc)


def weighted_spread(D: Array, wm: Array, wc: Array) -> tuple[Array, Array, Array]:
    """Weighted mean d̄ (p,) and covariance Σ wc_i (D_i − d̄)(D_i − d̄)ᵀ (p, p) of sigma-point
    deviations D (N, p) with mean and covariance weights wm, wc (N,); also D·wc (N, p), the
    weighted deviations that give cross-covariances.

    Expanded as Σ wc_i D_i D_iᵀ − d̄ aᵀ − a d̄ᵀ + (Σ wc) d̄ d̄ᵀ with a = Σ wc_i D_i. For a
    rule with a centre, D_0 = 0 exactly, so the centre weight — about −n/(α²(n+κ)), huge
    for small α — never multiplies anything but zero; the textbook form loses
    ~|Wc₀|·eps of accuracy instead.
    """
    # Weighted sums as multiply-and-reduce, not matrix-vector products: under vmap XLA
    # would otherwise transpose the whole (batch, N, p) array of deviations first.
    Dw = D * wc[:, None]
    d_mean = jnp.sum(D * wm[:, None], axis=0)
    a = jnp.sum(Dw, axis=0)
    cov = D.T @ Dw - jnp.outer(d_mean, a) - jnp.outer(a, d_mean) + jnp.sum(wc) * jnp.outer(d_mean, d_mean)
    return d_mean, cov, Dw


def shared_weight_spread(D: Array, wc: Array, first: int) -> tuple[Array, Array, Array]:
    """:func:`weighted_spread` for rules whose points ``first:`` all carry one weight w in both
    wm and wc, and whose earlier point (the centre, if any) has D = 0: then a = d̄ = w Σ D_i and
    the covariance is w Σ D_i D_iᵀ + (Σ wc − 2) d̄ d̄ᵀ, one product of D with itself. That
    product costs about half the weighted one under ``vmap`` (perf_ukf_breakdown)."""
    w = wc[first]
    Dr = D[first:]
    d_mean = w * jnp.sum(Dr, axis=0)
    cov = w * (Dr.T @ Dr) + (jnp.sum(wc) - 2.0) * jnp.outer(d_mean, d_mean)
    return d_mean, cov, D * wc[:, None]


def _dtype(dtype):
    return jnp.result_type(float) if dtype is None else dtype


def _scalar(a):
    # numpy for constants, so that the module-level default rules do not start JAX's backend
    # at import (jax.distributed.initialize must come first); traced values pass through.
    return a if isinstance(a, jax.Array) else np.asarray(a)


class ScaledSigmaPoints(SigmaPointRule):
    """Scaled unscented transform (Wan & van der Merwe 2000; report eqs 10-14).

    2n+1 points: m, m ± columns of sqrt((n+λ) P), λ = α²(n+κ) − n;
    Wm₀ = λ/(n+λ), Wc₀ = λ/(n+λ) + 1 − α² + β, Wᵢ = 1/(2(n+λ)).

    alpha: spread, usually 1e-4 ≤ α ≤ 1 (small α puts the points close to the mean and makes
        Wm₀ strongly negative); any finite α > 0 is accepted (α > 1 spreads the points beyond
        sqrt(n+κ) standard deviations). beta: prior-knowledge term, 2 is optimal for a
        Gaussian. kappa: secondary scaling, default 0; n + λ = α²(n + κ) must be positive.
    All three are array fields, so they can be traced, vmapped over and differentiated (tune α
    by gradient descent); concrete values are checked when the rule is made and when a filter
    starts (n + λ > 0 needs n).
    """

    alpha: Array = eqx.field(converter=_scalar, default=1.0)
    beta: Array = eqx.field(converter=_scalar, default=2.0)
    kappa: Array = eqx.field(converter=_scalar, default=0.0)

    has_center = True

    def __check_init__(self):
        for name in ("alpha", "beta", "kappa"):
            v = getattr(self, name)
            if isinstance(v, jax.core.Tracer):
                continue
            if np.ndim(v) != 0 or not np.isrealobj(v) or not np.isfinite(v):
                raise ValueError(f"ScaledSigmaPoints: {name} must be a finite real number, got {v!r}")
        if not isinstance(self.alpha, jax.core.Tracer) and not self.alpha > 0:
            raise ValueError(f"ScaledSigmaPoints: alpha must be > 0 (usually in (0, 1]), got {self.alpha!r}")

    def check(self, n):
        if isinstance(self.alpha, jax.core.Tracer) or isinstance(self.kappa, jax.core.Tracer):
            return
        if not n + self.kappa > 0:
            raise ValueError(f"ScaledSigmaPoints: n + kappa must be > 0 (n + λ = α²(n + κ) scales the points), "
                             f"got n={n}, kappa={float(self.kappa)}")

    def _c(self, n, dtype):
        return (self.alpha.astype(dtype) ** 2) * (n + self.kappa.astype(dtype))

    def unit_points(self, n, dtype=None):
        dtype = _dtype(dtype)
        eye = jnp.eye(n, dtype=dtype)
        s = jnp.sqrt(self._c(n, dtype))
        return jnp.concatenate([jnp.zeros((1, n), dtype), s * eye, -s * eye])

    def spread(self, D, wm, wc):
        # Every point but the centre has weight 1/(2c) in both wm and wc, and D_0 = 0.
        return shared_weight_spread(D, wc, 1)

    def offsets(self, L):
        # ±sqrt(c) times the columns of L: no matrix product needed.
        s = jnp.sqrt(self._c(L.shape[-1], L.dtype)) * L.T
        return jnp.concatenate([jnp.zeros_like(s[:1]), s, -s])

    def weights(self, n, dtype=None):
        dtype = _dtype(dtype)
        c = self._c(n, dtype)
        lam = c - n
        wi = jnp.full((2 * n,), 0.5 / c, dtype)
        wm = jnp.concatenate([jnp.atleast_1d(lam / c), wi])
        wc0 = lam / c + 1.0 - self.alpha.astype(dtype) ** 2 + self.beta.astype(dtype)
        wc = jnp.concatenate([jnp.atleast_1d(wc0), wi])
        return wm, wc


class CubatureSigmaPoints(SigmaPointRule):
    """Third-degree spherical-radial cubature (Arasaratnam & Haykin 2009): 2n points
    m ± sqrt(n) L e_i with equal weights 1/(2n). All weights are positive, so the predicted
    covariance is positive semidefinite by construction."""

    def unit_points(self, n, dtype=None):
        dtype = _dtype(dtype)
        eye = jnp.sqrt(jnp.asarray(n, dtype)) * jnp.eye(n, dtype=dtype)
        return jnp.concatenate([eye, -eye])

    def offsets(self, L):
        s = jnp.sqrt(jnp.asarray(L.shape[-1], L.dtype)) * L.T
        return jnp.concatenate([s, -s])

    def spread(self, D, wm, wc):
        return shared_weight_spread(D, wc, 0)  # one weight for all points

    def weights(self, n, dtype=None):
        w = jnp.full((2 * n,), 0.5 / n, _dtype(dtype))
        return w, w


class GaussHermiteSigmaPoints(SigmaPointRule):
    """Tensor-product Gauss-Hermite quadrature (Ito & Xiong 2000): the ``order``-point 1-D rule
    for N(0, 1) on every axis, order^n points with positive weights, exact for polynomials up
    to degree 2·order − 1 in each coordinate (order 3 matches the cubature rule's moments and
    adds the fourth ones). The points grow as order^n, so it is for small states: n ≤ 8 at
    order 3 (6561 points); ``check`` refuses more than 10⁵ points."""

    order: int = eqx.field(default=3, static=True)

    def __check_init__(self):
        if isinstance(self.order, bool) or not isinstance(self.order, int) or not 1 <= self.order <= 20:
            raise ValueError(f"order must be an integer from 1 to 20 (points per axis), got {self.order!r}")

    def check(self, n):
        if self.order**n > 100_000:
            raise ValueError(f"a Gauss-Hermite rule of order {self.order} in {n} dimensions has {self.order}^{n} points "
                             f"(more than 10^5): use CubatureSigmaPoints or ScaledSigmaPoints")

    def _rule(self, n):
        x, w = np.polynomial.hermite_e.hermegauss(self.order)
        grid = np.stack(np.meshgrid(*([x] * n), indexing="ij"), -1).reshape(-1, n)
        weights = np.prod(np.stack(np.meshgrid(*([w] * n), indexing="ij"), -1).reshape(-1, n), axis=1)
        return grid, weights / weights.sum()

    def unit_points(self, n, dtype=None):
        return jnp.asarray(self._rule(n)[0], _dtype(dtype))

    def weights(self, n, dtype=None):
        w = jnp.asarray(self._rule(n)[1], _dtype(dtype))
        return w, w
