"""perf_gaussian.py's floors: what any sigma-point filter, and any EKF + RTS smoother, must at
least compute on the benchmark's model, timed beside the filters so their speed has a scale."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax


def floors(l96, prior, Q, OBS, ALPHA: float, KAPPA: float):
    """(model-only floor, the UKF's kernel floor, the EKF + RTS's kernel floor), each a function
    of the measurements (runs, T, m) with the batch and scan of the filters; l96 the model's
    step, prior its x_0 belief, Q the process noise, OBS the observed components."""
    N = prior.mean.shape[0]

    # The floor: the UKF's 2n+1 sigma points of every run through f alone, step after step
    # (what any sigma-point filter must at least compute), with the same batch and scan.
    def model_floor(ys):
        X0 = jnp.broadcast_to(prior.mean, (ys.shape[0], 2 * N + 1, N)) + 1e-3 * jnp.arange(2 * N + 1)[:, None]

        def step(X, y):
            X = jax.vmap(jax.vmap(l96))(X)
            return X, X[:, 0, OBS] - y

        return lax.scan(step, X0, jnp.swapaxes(ys, 0, 1))[1]

    # The kernel floor: f on the points plus the linear algebra no generic UKF step can skip,
    # each in its fastest form measured here (LAPACK's batched Cholesky, one batched product
    # of the deviations with themselves), storing the means and covariances asked for: the
    # factor of P for the points, the predicted covariance, the factor of it that redraws the
    # points for the update. The update's own m = 3 algebra is left out, so this is below any
    # UKF. P is blended with the prior's to stay bounded without an update.
    c, w = ALPHA**2 * (N + KAPPA), 0.5 / (ALPHA**2 * (N + KAPPA))

    def kernel_floor(ys):
        B = ys.shape[0]
        P0 = jnp.broadcast_to(prior.cov, (B, N, N))

        def step(carry, y):
            m, P = carry
            dx = np.sqrt(c) * jnp.swapaxes(jnp.linalg.cholesky(P), -1, -2)
            X = jnp.concatenate([m[:, None], m[:, None] + dx, m[:, None] - dx], axis=1)
            Y = jax.vmap(jax.vmap(l96))(X)
            D = Y[:, 1:] - Y[:, :1]
            P_pred = w * jnp.einsum("bki,bkj->bij", D, D) + Q
            P = 0.5 * (P_pred + 1e-9 * jnp.linalg.cholesky(P_pred)) + 0.5 * P0
            return (Y[:, 0], P), (Y[:, 0], P)

        return lax.scan(step, (jnp.broadcast_to(prior.mean, (B, N)), P0), jnp.swapaxes(ys, 0, 1))[1]

    # The same for EKF + RTS: f and its Jacobian at every filtered mean, once in the filter and
    # again in the smoother (both jaxnav and dynamax recompute it there rather than keep n x n
    # per step alive), the covariance prediction F P Fᵀ + Q, and the smoother's gain from a
    # Cholesky factor of the predicted covariance and its update; means and covariances stored.
    # The filter's m = 3 update is left out (P blended with the prior's instead).
    def jacobian(m):
        return jax.vmap(l96)(m), jax.vmap(jax.jacfwd(l96))(m)

    def ekf_rts_floor(ys):
        B = ys.shape[0]
        P0 = jnp.broadcast_to(prior.cov, (B, N, N))

        def forward(carry, y):
            m, P = carry
            m_pred, F = jacobian(m)
            P = 0.5 * (jnp.einsum("bij,bjk,blk->bil", F, P, F) + Q) + 0.5 * P0
            return (m_pred, P), (m_pred, P)

        _, (mf, Pf) = lax.scan(forward, (jnp.broadcast_to(prior.mean, (B, N)), P0), jnp.swapaxes(ys, 0, 1))

        def backward(carry, x):
            ms_next, Ps_next = carry
            m, P = x
            m_pred, F = jacobian(m)
            C = jnp.einsum("bij,bkj->bik", P, F)
            P_pred = jnp.einsum("bij,bjk->bik", F, C) + Q
            L = jnp.linalg.cholesky(P_pred)
            Ct = jnp.swapaxes(C, -1, -2)
            G = jnp.swapaxes(jax.scipy.linalg.solve_triangular(L, jax.scipy.linalg.solve_triangular(L, Ct, lower=True),
                                                               lower=True, trans=1), -1, -2)
            ms = m + jnp.einsum("bij,bj->bi", G, ms_next - m_pred)
            Ps = P + jnp.einsum("bij,bjk,blk->bil", G, Ps_next - P_pred, G)
            return (ms, Ps), (ms, Ps)

        _, (ms, Ps) = lax.scan(backward, (mf[-1], Pf[-1]), (mf, Pf), reverse=True)
        return mf, ms, Ps

    return model_floor, kernel_floor, ekf_rts_floor
