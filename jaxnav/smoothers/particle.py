"""Particle smoothers over a particle filter's stored clouds (``keep_particles=True``).

All three work at the filter's stored epochs (run the filter on a fix-to-fix
:class:`~jaxnav.core.interval.Interval` model to keep lineages at measurement epochs only):

- :func:`ups`, the report's unscented particle smoother (eq 28): follow each final
  particle's lineage back through the ancestors, smooth the lineage's per-particle UKF
  moments (x_i,k, P_i,k) with the unscented RTS smoother, and average the N smoothed
  lineages with the final weights.
- :func:`rbps`, the Rao-Blackwellized particle smoother: each lineage's nonlinear path is
  kept and its linear part is smoothed exactly given that path by an RTS pass over the
  particle's Kalman means and covariances; lineages are averaged with the final weights.
- :func:`ffbs`, forward filtering backward sampling (Godsill, Doucet & West 2004): M
  trajectories drawn backwards with weights w_k^i p(x_{k+1} | x_k^i); O(M N) per epoch, so
  it is the reference, not the workhorse.

Lineage smoothers inherit the filter's path degeneracy: far back, many final particles share
an ancestor (the report's smoothers do the same; FFBS does not).
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from ..core.gaussian import Gaussian
from ..core.linalg import cho_solve, cholesky, symmetrize
from ..core.mixed_linear import condition_and_predict, linear_step
from ..core.model import StateSpaceModel
from ..core.results import FilterResult, ParticleResult, SmootherResult
from ..core.health import checked
from ..core.inputs import check_key, positive_int
from ..core.sigma_points import ScaledSigmaPoints, SigmaPointRule
from ..core.types import Array, Key
from ..filters.particle import UnscentedCloud, UnscentedProposal, block_fields, weighted_moments
from ..filters.rbpf import RaoBlackwellCloud
from .rts import run_smoother


def lineages(ancestors: Array) -> Array:
    """(T, N) indices: entry [k, j] is the index in stored cloud k of final particle j's
    ancestor (row T−1 is 0..N−1)."""
    last = jnp.arange(ancestors.shape[1], dtype=ancestors.dtype)

    def back(idx, anc_next):
        idx = anc_next[idx]
        return idx, idx

    _, rows = lax.scan(back, last, ancestors[1:], reverse=True)
    return jnp.concatenate([rows, last[None]])


def lineage_paths(particles: Any, ancestors: Array) -> Any:
    """The final particles' paths: every leaf (T, N, ...) of a stored cloud reordered along the
    lineages of :func:`lineages`."""
    idx = lineages(ancestors)
    return jax.tree_util.tree_map(lambda a: jax.vmap(lambda a_k, i_k: a_k[i_k])(a, idx), particles)


def _mixture(model: StateSpaceModel, means: Array, covs: Array | None, log_w: Array) -> tuple[Array, Array]:
    """Moments over epochs of the weighted mixture of N paths: means (N, T, nx), covs
    (N, T, k, k) or None, log_w (N,). Returns (T, nx), (T, k, k)."""
    m, P = jax.vmap(lambda X: weighted_moments(model, X, log_w), in_axes=1)(means)
    if covs is not None:
        P = P + jnp.einsum("i,itjk->tjk", jnp.exp(log_w), covs)
    return m, P


def _check(result: ParticleResult, name: str) -> None:
    if not isinstance(result, ParticleResult):
        raise TypeError(f"{name} needs a jaxnav.ParticleResult, got {type(result).__name__}")
    if result.particles is None:
        raise ValueError(f"{name} needs the filter's clouds: run the filter with keep_particles=True")
    if result.save_every != 1:
        raise ValueError(f"{name} needs every step's cloud, but the filter ran with save_every={result.save_every}: "
                         "run it with save_every=1 (on jaxnav.interval(model) to store only the fix epochs)")


def lineage_mean(model: StateSpaceModel, result: ParticleResult) -> SmootherResult:
    """The plain genealogy smoother: the final particles' paths averaged with the final weights.

    Args:
        model: the model the filter ran.
        result: a :func:`~jaxnav.bootstrap_pf` or :func:`~jaxnav.upf` result run with
            ``keep_particles=True``.

    Returns:
        A :class:`~jaxnav.SmootherResult` at the stored epochs.
    """
    _check(result, "lineage_mean")
    X = _states(result.particles)
    paths = lineage_paths(X, result.ancestors)
    m, P = _mixture(model, jnp.swapaxes(paths, 0, 1), None, result.log_weights[-1])
    return checked(SmootherResult(m, P, Gaussian(m[0], P[0])), "lineage_mean")


def _states(particles):
    return particles.x if isinstance(particles, UnscentedCloud) else particles


@eqx.filter_jit
def _ups(model, method, prior, x, P, log_w, us):
    def one(xi, Pi):
        res = FilterResult(xi, Pi, None, None, None, None, None, None)
        return run_smoother(model, method, prior, res, us, 1)

    sm = jax.vmap(one, in_axes=(1, 1))(x, P)
    m, C = _mixture(model, sm.mean, sm.cov, log_w)
    m0, C0 = weighted_moments(model, sm.initial.mean, log_w)
    return SmootherResult(m, C, Gaussian(m0, C0 + jnp.einsum("i,ijk->jk", jnp.exp(log_w), sm.initial.cov)))


def ups(model: StateSpaceModel, prior: Gaussian, result: ParticleResult, *, us: Any = None,
        sigma_points: SigmaPointRule | None = None, block: bool | int = False) -> SmootherResult:
    """Unscented particle smoother (report eq 28): the weighted mixture of the N lineages'
    unscented RTS smoothers.

    Args:
        model: the model the filter ran.
        prior: the filter's prior.
        result: a :func:`~jaxnav.upf` result (``covariance='particle'``) run with
            ``keep_particles=True`` and ``save_every=1`` (on an interval model for sparse fixes).
        us: the filter's controls.
        sigma_points: the rule of the per-lineage unscented RTS (default ``ScaledSigmaPoints()``).
        block: the filter's ``block`` (see :func:`~jaxnav.upf`): the lineages' re-predictions
            push their sigma points through the same combined steps as the filter did.

    Returns:
        A :class:`~jaxnav.SmootherResult`: mean (T, nx), cov (T, n, n).
    """
    _check(result, "ups")
    if not isinstance(result.particles, UnscentedCloud):
        raise ValueError("ups needs a upf result with covariance='particle' (particles carrying their own covariances)")
    on, sub = block_fields(model, block)
    method = UnscentedProposal(ScaledSigmaPoints() if sigma_points is None else sigma_points, block=on, sub=sub).method
    cloud = lineage_paths(result.particles, result.ancestors)
    return checked(_ups(model, method, prior, cloud.x, cloud.P, result.log_weights[-1], us), "ups")


@eqx.filter_jit
def _rbps(model, xn, ml, Pl, log_w, us):
    def lineage(xn, ml, Pl):
        def back(nxt, inp):
            ms_next, Ps_next = nxt
            xn_k, xn_next, ml_k, Pl_k, u = inp
            # The next nonlinear state observes x_l,k; then x_l,k+1 = f_l + A_l x_l,k + w_l.
            step = linear_step(model, xn_k, ml_k, Pl_k, u)
            (mc, Pc), (m_pred, P_pred) = condition_and_predict(step, ml_k, Pl_k, xn_next)
            G = cho_solve(cholesky(P_pred), step.Al @ Pc).T
            ms = mc + G @ (ms_next - m_pred)
            Ps = symmetrize(Pc + G @ (Ps_next - P_pred) @ G.T)
            return (ms, Ps), (ms, Ps)

        u_next = jax.tree_util.tree_map(lambda a: a[1:], us)
        inp = (xn[:-1], xn[1:], ml[:-1], Pl[:-1], u_next)
        _, (ms, Ps) = lax.scan(back, (ml[-1], Pl[-1]), inp, reverse=True)
        return jnp.concatenate([ms, ml[-1:]]), jnp.concatenate([Ps, Pl[-1:]])

    ms, Ps = jax.vmap(lineage, in_axes=(1, 1, 1))(xn, ml, Pl)
    dn = model.dn
    X = jnp.concatenate([jnp.swapaxes(xn, 0, 1), ms], axis=-1)
    covs = jnp.zeros(X.shape + X.shape[-1:], X.dtype).at[..., dn:, dn:].set(Ps)
    return _mixture(model, X, covs, log_w)


def rbps(model, result: ParticleResult, *, us: Any = None) -> SmootherResult:
    """Rao-Blackwellized particle smoother: per lineage, its nonlinear path and an exact RTS
    pass for the linear part given that path; the mixture over lineages with the final weights.

    Args:
        model: the mixed-linear model (or interval) the filter ran.
        result: an :func:`~jaxnav.rbpf` / :func:`~jaxnav.rbupf` result run with
            ``keep_particles=True`` and ``save_every=1``.
        us: the filter's controls.

    Returns:
        A :class:`~jaxnav.SmootherResult`: mean (T, nx), cov (T, n, n) of the joint state at
        the stored epochs (``initial`` is the first epoch's).
    """
    _check(result, "rbps")
    if not isinstance(result.particles, RaoBlackwellCloud):
        raise ValueError("rbps needs an rbpf result")
    cloud = lineage_paths(result.particles, result.ancestors)
    m, P = _rbps(model, cloud.xn, cloud.ml, cloud.Pl, result.log_weights[-1], us)
    return checked(SmootherResult(m, P, Gaussian(m[0], P[0])), "rbps")


@eqx.filter_jit
def _ffbs(model, X, log_w, us, key, num_samples: int):
    T, n = log_w.shape
    k0, k_run = jax.random.split(key)
    j = jax.random.categorical(k0, log_w[-1], shape=(num_samples,))

    def back(j_next, inp):
        X_k, lw_k, X_next, u, k = inp
        x_next = X_next[j_next]  # (M, nx)
        lp = jax.vmap(lambda xn: jax.vmap(lambda x: model.transition_log_prob(xn, x, u))(X_k))(x_next)  # (M, N)
        j = jax.random.categorical(k, lw_k[None, :] + lp, axis=-1)
        return j, j

    keys = jax.random.split(k_run, T - 1)
    u_next = jax.tree_util.tree_map(lambda a: a[1:], us)
    _, js = lax.scan(back, j, (X[:-1], log_w[:-1], X[1:], u_next, keys), reverse=True)
    js = jnp.concatenate([js, j[None]])  # (T, M)
    return jax.vmap(lambda X_k, j_k: X_k[j_k])(X, js)  # (T, M, nx)


def ffbs(model: StateSpaceModel, result: ParticleResult, *, key: Key, num_samples: int = 100,
         us: Any = None) -> tuple[SmootherResult, Array]:
    """Forward-filtering backward-sampling smoother.

    Args:
        model: the model the filter ran.
        result: a :func:`~jaxnav.bootstrap_pf` or :func:`~jaxnav.upf` result run with
            ``keep_particles=True`` and ``save_every=1``.
        key: a PRNG key.
        num_samples: M trajectories.
        us: the controls the filter saw (those of step k+1 enter the transition from stored
            epoch k).

    Returns:
        (a :class:`~jaxnav.SmootherResult` of the M equally weighted trajectories, the
        trajectories (T, M, nx)).
    """
    _check(result, "ffbs")
    X = _states(result.particles)
    check_key(key)
    paths = _ffbs(model, X, result.log_weights, us, key, positive_int("num_samples", num_samples))
    log_w = jnp.full((paths.shape[1],), -jnp.log(paths.shape[1]), paths.dtype)
    m, P = jax.vmap(lambda Xk: weighted_moments(model, Xk, log_w))(paths)
    return checked(SmootherResult(m, P, Gaussian(m[0], P[0])), "ffbs"), paths
