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

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from ..core.gaussian import Gaussian
from ..core.linalg import cholesky, symmetrize
from ..core.interval import MixedLinearInterval
from ..core.mixed_linear import MixedLinearSSM, condition_and_predict, linear_step
from ..core.model import gaussian_log_pdf
from ..core.results import ParticleResult
from ..core.update import EUCLIDEAN, condition
from ..core.sigma_points import ScaledSigmaPoints, SigmaPointRule
from .particle import Proposal, particle_filter

from ..core.types import Array, Key, Mask, Measurements


class RaoBlackwellCloud(eqx.Module):
    """A cloud of Rao-Blackwellized particles: nonlinear parts xn (N, dn), and each particle's
    Kalman filter of the linear part, means ml (N, dl) and covariances Pl (N, dl, dl) (leading
    axes (T, N) when a filter stores clouds)."""

    xn: Array
    ml: Array
    Pl: Array


class RaoBlackwellProposal(Proposal):
    """Particles are a :class:`RaoBlackwellCloud`.

    rule: None draws x_n' from its predictive given the particle (the bootstrap proposal for
    the nonlinear part). A sigma-point rule makes it the RBUPF: at observed steps x_n' is
    drawn from a UKF update of that predictive with y (sigma points from the particle's own
    predictive, each carrying its linear part's conditional mean into the measurement), and
    the weight gains the factor p(x_n' | particle) / q(x_n')."""

    rule: SigmaPointRule | None = None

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
        return RaoBlackwellCloud(xn, ml, jnp.broadcast_to(Pl, (n,) + Pl.shape))

    def states(self, particles):
        return jnp.concatenate([particles.xn, particles.ml], axis=1)

    def moments(self, model, particles, log_w):
        # The cloud's moments of [x_n, m_l], plus the particles' Kalman covariances of x_l.
        mean, cov = super().moments(model, particles, log_w)
        return mean, cov.at[model.dn:, model.dn:].add(jnp.einsum("i,ijk->jk", jnp.exp(log_w), particles.Pl))

    def propose(self, model: MixedLinearSSM, particles, u, y, observed, key):
        eps = jax.random.normal(key, particles.xn.shape, particles.xn.dtype)

        def drift(xn, ml, Pl, e):
            step = linear_step(model, xn, ml, Pl, u)
            xn_new = step.mn + cholesky(step.Sn) @ e
            return xn_new, *condition_and_predict(step, ml, Pl, xn_new)[1]

        def unscented_draw(xn, ml, Pl, e):
            step = linear_step(model, xn, ml, Pl, u)
            mn, Sn = step.mn, step.Sn
            L = cholesky(Sn)
            dx = self.rule.offsets(L)
            wm, wc = self.rule.weights(model.dn, Sn.dtype)

            def measured(xs):
                ml2, Pl2 = condition_and_predict(step, ml, Pl, xs)[1]
                h, C = model.measurement(xs)
                return h + C @ ml2, C @ Pl2 @ C.T

            Y, CPC = jax.vmap(measured)(mn + dx)
            ref = Y[0] if self.rule.has_center else measured(mn)[0]
            d_mean, S, Dw = self.rule.spread(Y - ref, wm, wc)
            S = symmetrize(S + jnp.einsum("i,ijk->jk", wm, CPC) + model.R)
            m_q, S_q, _, _ = condition(EUCLIDEAN, mn, Sn, y, observed, ref + d_mean, S, dx.T @ Dw)
            xn_new = m_q + cholesky(S_q) @ e
            log_ratio = gaussian_log_pdf(xn_new - mn, Sn) - gaussian_log_pdf(xn_new - m_q, S_q)
            return (xn_new, *condition_and_predict(step, ml, Pl, xn_new)[1]), log_ratio

        def weigh(xn, ml, Pl):
            h, C = model.measurement(xn)
            S = symmetrize(C @ Pl @ C.T + model.R)
            ml, Pl, _, ll = condition(EUCLIDEAN, ml, Pl, y, observed, h + C @ ml, S, Pl @ C.T)
            return RaoBlackwellCloud(xn, ml, Pl), ll

        def observed_step(xn, ml, Pl, e):
            if self.rule is None:
                moved, log_ratio = drift(xn, ml, Pl, e), jnp.zeros((), e.dtype)
            else:
                moved, log_ratio = unscented_draw(xn, ml, Pl, e)
            new, ll = weigh(*moved)
            return new, ll + log_ratio

        def unobserved_step(xn, ml, Pl, e):
            return RaoBlackwellCloud(*drift(xn, ml, Pl, e)), jnp.zeros((), e.dtype)

        return lax.cond(jnp.any(observed), jax.vmap(observed_step), jax.vmap(unobserved_step),
                        particles.xn, particles.ml, particles.Pl, eps)


def rbpf(model: MixedLinearSSM, prior: Gaussian, ys: Measurements, *, key: Key, num_particles: int,
         us: Any = None, mask: Mask | None = None, sigma_points: SigmaPointRule | None = None,
         resampling_scheme: str | Callable = "systematic", ess_threshold: float = 0.5,
         save_every: int = 1, keep_particles: bool = False, resampling_gradient: str = "score") -> ParticleResult:
    """Rao-Blackwellized particle filter; see the module docstring.

    Args:
        model: a :class:`~jaxnav.MixedLinearSSM` (or its fix-to-fix
            :class:`~jaxnav.core.interval.MixedLinearInterval`).
        prior: joint Gaussian over x_0 = [x_n, x_l] (any cross-covariance: each particle's
            x_l starts from its conditional given x_n).
        ys: (T, m) measurements.
        key: a PRNG key.
        num_particles: N (static).
        us: controls, as for :func:`~jaxnav.ekf`.
        mask: as for :func:`~jaxnav.ekf`.
        sigma_points: None for the bootstrap proposal of the nonlinear part, a rule for the
            RBUPF (see :class:`RaoBlackwellProposal`; :func:`rbupf`).
        resampling_scheme, ess_threshold, save_every, keep_particles, resampling_gradient:
            as for :func:`~jaxnav.bootstrap_pf`.

    Returns:
        A :class:`~jaxnav.ParticleResult` whose mean and cov are those of the joint state,
        the covariance including the particles' Kalman covariances; its clouds (with
        ``keep_particles``) are :class:`RaoBlackwellCloud`.
    """
    if not isinstance(model, (MixedLinearSSM, MixedLinearInterval)):
        raise TypeError(f"rbpf needs a MixedLinearSSM, got {type(model).__name__}")
    return particle_filter(model, prior, ys, key=key, num_particles=num_particles,
                           proposal=RaoBlackwellProposal(sigma_points), us=us, mask=mask,
                           resampling_scheme=resampling_scheme, ess_threshold=ess_threshold, save_every=save_every,
                           keep_particles=keep_particles, resampling_gradient=resampling_gradient)


def rbupf(model: MixedLinearSSM, prior: Gaussian, ys: Measurements, *, key: Key, num_particles: int,
          us: Any = None, mask: Mask | None = None, sigma_points: SigmaPointRule | None = None,
          resampling_scheme: str | Callable = "systematic", ess_threshold: float = 0.5,
          save_every: int = 1, keep_particles: bool = False, resampling_gradient: str = "score") -> ParticleResult:
    """Rao-Blackwellized unscented particle filter (report §2.2.3): :func:`rbpf` whose
    nonlinear part is drawn from a per-particle UKF update.

    Args:
        model, prior, ys, key, num_particles, us, mask: as for :func:`rbpf`.
        sigma_points: the rule of the per-particle UKF, default ``ScaledSigmaPoints()``.
        resampling_scheme, ess_threshold, save_every, keep_particles, resampling_gradient:
            as for :func:`~jaxnav.bootstrap_pf`.

    Returns:
        A :class:`~jaxnav.ParticleResult`, as for :func:`rbpf`.
    """
    rule = ScaledSigmaPoints() if sigma_points is None else sigma_points
    return rbpf(model, prior, ys, key=key, num_particles=num_particles, us=us, mask=mask, sigma_points=rule,
                resampling_scheme=resampling_scheme, ess_threshold=ess_threshold, save_every=save_every,
                keep_particles=keep_particles, resampling_gradient=resampling_gradient)
