"""Rao-Blackwellized particle filter for :class:`~jaxnav.core.mixed_linear.MixedLinearSSM`
(report §2.2.3, eqs 17-18; the marginalized PF of Schön, Gustafsson & Nordlund 2005).

Each particle is a sample of the nonlinear part x_n with a Kalman filter N(m_l, P_l) for the
linear part. A step, per particle:

1. draw x_n' from p(x_n' | x_n, y_1..k) = N(f_n + A_n m_l, A_n P_l A_nᵀ + Q_n) (x_l
   marginalized out: the bootstrap proposal for x_n);
2. condition the Kalman filter on x_n' (the nonlinear part's transition observes x_l through
   A_n), then predict it: m_l ← f_l + A_l m_l, P_l ← A_l P_l A_lᵀ + Q_l;
3. weight by p(y | x_n', y_1..k-1) = N(y; h + C m_l, C P_l Cᵀ + R) and update the filter with y.

With 20 particles it matched a 200-particle UPF in the report's hand-held case.
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp
from jax import lax

from ..core.gaussian import Gaussian
from ..core.linalg import cholesky, symmetrize
from ..core.mixed_linear import MixedLinearSSM
from ..core.results import ParticleResult
from ..core.update import condition
from .particle import Proposal, particle_filter

Array = jax.Array


class _Euclidean:
    """What :func:`condition` needs of a model for the Kalman part: vector addition."""

    @staticmethod
    def retract(x, dx):
        return x + dx


class RaoBlackwellProposal(Proposal):
    """Particles (x_n (N, dn), m_l (N, dl), P_l (N, dl, dl))."""

    def init(self, model, prior, key, n):
        dn = model.dn
        m_n, m_l = prior.mean[:dn], prior.mean[dn:]
        P = prior.cov
        L = cholesky(P[:dn, :dn])
        xn = m_n + jax.random.normal(key, (n, dn), P.dtype) @ L.T
        # x_l given x_n under the joint Gaussian prior.
        G = jax.scipy.linalg.cho_solve((L, True), P[:dn, dn:]).T  # P_ln P_nn⁻¹, (dl, dn)
        ml = m_l + (xn - m_n) @ G.T
        Pl = symmetrize(P[dn:, dn:] - G @ P[:dn, dn:])
        return xn, ml, jnp.broadcast_to(Pl, (n,) + Pl.shape)

    def states(self, particles):
        xn, ml, _ = particles
        return jnp.concatenate([xn, ml], axis=1)

    def moments(self, model, particles, log_w):
        # The cloud's moments of [x_n, m_l], plus the particles' Kalman covariances of x_l.
        mean, cov = super().moments(model, particles, log_w)
        return mean, cov.at[model.dn:, model.dn:].add(jnp.einsum("i,ijk->jk", jnp.exp(log_w), particles[2]))

    def propose(self, model: MixedLinearSSM, particles, u, y, observed, key):
        eps = jax.random.normal(key, particles[0].shape, particles[0].dtype)
        every = jnp.ones((model.dn,), bool)

        def move(xn, ml, Pl, e):
            fn, An, fl, Al = model.parts(xn, u)
            mn, Sn = fn + An @ ml, symmetrize(An @ Pl @ An.T + model.Qn)
            xn_new = mn + cholesky(Sn) @ e
            ml, Pl, _, _ = condition(_Euclidean, ml, Pl, xn_new, every, mn, Sn, Pl @ An.T)
            return xn_new, fl + Al @ ml, symmetrize(Al @ Pl @ Al.T + model.Ql)

        def weigh(xn, ml, Pl):
            h, C = model.measurement(xn)
            S = symmetrize(C @ Pl @ C.T + model.R)
            ml, Pl, _, ll = condition(_Euclidean, ml, Pl, y, observed, h + C @ ml, S, Pl @ C.T)
            return (xn, ml, Pl), ll

        moved = jax.vmap(move)(*particles, eps)
        return lax.cond(jnp.any(observed), jax.vmap(weigh),
                        lambda *p: (p, jnp.zeros(p[0].shape[0], p[0].dtype)), *moved)


def rbpf(model: MixedLinearSSM, prior: Gaussian, ys: Array, key: Array, num_particles: int,
         us: Any = None, mask: Array | None = None, resampling_scheme: str | Callable = "systematic",
         ess_threshold: float = 0.5, save_every: int = 1) -> ParticleResult:
    """Rao-Blackwellized particle filter; see the module docstring.

    model: a :class:`~jaxnav.MixedLinearSSM`. prior: joint Gaussian over x_0 = [x_n, x_l]
    (any cross-covariance: each particle's x_l starts from its conditional given x_n).
    Returns a :class:`~jaxnav.ParticleResult` whose mean and cov are those of the joint state,
    the covariance including the particles' Kalman covariances. Other arguments as
    :func:`~jaxnav.bootstrap_pf`.
    """
    if not isinstance(model, MixedLinearSSM):
        raise TypeError(f"rbpf needs a MixedLinearSSM, got {type(model).__name__}")
    return particle_filter(model, prior, ys, key, num_particles, RaoBlackwellProposal(), us, mask,
                           resampling_scheme, ess_threshold, save_every)
