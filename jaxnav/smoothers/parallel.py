"""Parallel-in-time RTS smoothing and the parallel iterated extended smoother.

The RTS recursion is also an associative combination (Särkkä & García-Fernández 2021): per
step the backward conditional x_k = E_k x_{k+1} + g_k + N(0, L_k) from the filtered moments
and the affine transition, composed from the end by ``jax.lax.associative_scan``. With
:func:`jaxnav.filters.parallel.parallel_kalman_filter` before it, a whole smoothing pass has
O(log T) depth. :func:`parallel_iterated_smoother` repeats such passes about the previous
smoothed trajectory (the parallel IEKS), line-searched on the negative log posterior like
:func:`jaxnav.iterated_smoother`, whose passes it equals. Euclidean states only.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from ..core.gaussian import Gaussian
from ..core.health import checked
from ..core.inputs import check_sequence
from ..core.linalg import cho_solve, cholesky, symmetrize
from ..core.model import StateSpaceModel
from ..core.results import SmootherResult
from ..core.types import Array, Mask, Measurements
from ..filters.parallel import _run as _filter, affine_model, propagate
from ..core.iterated import check_settings
from .iterated import TOL_MEANING, IteratedSmootherResult, line_search, neg_log_posterior


def _smooth(model, prior, result, us, nominal, x0) -> SmootherResult:
    F, c, Q, _, _, _ = affine_model(model, x0, nominal, us)
    # x_0 .. x_T: the prior, then the filtered moments; the transition into x_{k+1} is step k's
    m = jnp.concatenate([prior.mean[None], result.mean])
    P = jnp.concatenate([prior.cov[None], result.cov])

    def element(mk, Pk, Fk, ck, Qk):
        Pp = symmetrize(Fk @ Pk @ Fk.T + Qk)
        E = cho_solve(cholesky(Pp), Fk @ Pk).T  # P Fᵀ (F P Fᵀ + Q)⁻¹
        return E, mk - E @ (Fk @ mk + ck), symmetrize(Pk - E @ Fk @ Pk)

    E, g, L = jax.vmap(element)(m[:-1], P[:-1], F, c, Q)
    n = m.shape[-1]
    E = jnp.concatenate([E, jnp.zeros((1, n, n), E.dtype)])
    g = jnp.concatenate([g, m[-1:]])
    L = jnp.concatenate([L, P[-1:]])

    def combine(later, earlier):  # on the reversed arrays: the accumulated block is the later one
        El, gl, Ll = later
        Ee, ge, Le = earlier
        return (Ee @ El, jnp.einsum("...ij,...j->...i", Ee, gl) + ge,
                symmetrize(Ee @ Ll @ jnp.swapaxes(Ee, -1, -2) + Le))

    _, gs, Ls = lax.associative_scan(combine, (E[::-1], g[::-1], L[::-1]))
    gs, Ls = gs[::-1], Ls[::-1]
    return SmootherResult(gs[1:], Ls[1:], Gaussian(gs[0], Ls[0]))


@eqx.filter_jit
def _pass(model, prior, ys, us, mask, nominal, x0):
    """One filter and smoother pass linearized about x̄_0 = x0 and x̄_1..x̄_T = nominal."""
    f = _filter(model, prior, ys, us, mask, nominal, x0)
    return f, _smooth(model, prior, f, us, nominal, x0)


def parallel_rts(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *, us: Any = None,
                 mask: Mask | None = None, nominal: Array | None = None) -> SmootherResult:
    """The parallel Kalman filter and RTS smoother in one pass (module docstring), about
    ``nominal`` (T, nx) (default the prior mean pushed through f).

    Args:
        model, prior, ys, us, mask: as for :func:`jaxnav.filters.parallel.parallel_kalman_filter`.
        nominal: the linearization points x_1..x_T.

    Returns:
        A :class:`~jaxnav.SmootherResult`, equal to :func:`jaxnav.rts` after :func:`jaxnav.ekf`
        for an affine model.
    """
    if not model.euclidean:
        raise TypeError("parallel_rts needs a Euclidean state; use jaxnav.rts for a manifold model")
    prior, ys, us, mask = check_sequence(model, prior, ys, us, mask)
    nominal = propagate(model, prior.mean, us, ys.shape[0]) if nominal is None else jnp.asarray(nominal)
    return checked(_pass(model, prior, ys, us, mask, nominal, prior.mean)[1], "parallel RTS smoother")


@eqx.filter_jit
def _iterate(model, prior, ys, us, mask, init, init0, iterations: int, tol: float, halvings: int):
    scales = 0.5 ** jnp.arange(halvings + 1, dtype=init.dtype)

    def cost(x0, xs):
        return neg_log_posterior(model, prior, x0, xs, ys, us, mask)

    def one_pass(carry, _):
        x0, xs, sm, filt, done, count = carry
        f_new, s_new = _pass(model, prior, ys, us, mask, xs, x0)
        s_new, stop = line_search(model, cost, x0, xs, s_new, scales, tol)
        keep = lambda old, new: jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), old, new)  # noqa: E731
        sm, filt = keep(sm, s_new), keep(filt, f_new)
        return (sm.initial.mean, sm.mean, sm, filt, done | stop, count + (~done).astype(count.dtype)), None

    # the carry's smoother and filter results, zero until the first pass fills them
    shapes = jax.eval_shape(lambda: _pass(model, prior, ys, us, mask, init, init0))
    f0, s0 = jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), shapes)
    carry = (init0, init, s0, f0, jnp.zeros((), bool), jnp.zeros((), jnp.int32))
    (_, _, sm, f, done, count), _ = lax.scan(one_pass, carry, None, length=iterations)
    return IteratedSmootherResult(sm.mean, sm.cov, sm.initial, count, done, f)


def parallel_iterated_smoother(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *, us: Any = None,
                               mask: Mask | None = None, init: Array | SmootherResult | None = None,
                               iterations: int = 10,
                               tol: float = 1e-6, halvings: int = 8) -> IteratedSmootherResult:
    """The parallel IEKS (module docstring): ``iterations`` line-searched Gauss-Newton passes of
    :func:`parallel_rts`, each about the previous trajectory, the first about ``init``. From
    :func:`jaxnav.rts`'s trajectory, k − 1 passes are :func:`jaxnav.iterated_smoother`'s k (whose
    first pass is that plain smoother).

    Args:
        model, prior, ys, us, mask: as for :func:`jaxnav.ekf` (a Euclidean model).
        init: the first pass's linearization points x̄_1..x̄_T (T, nx) (x̄_0 the prior mean),
            or a :class:`~jaxnav.SmootherResult` (its x_0 too: :func:`jaxnav.rts`'s starts it
            where the sequential IEKS starts); default the prior mean pushed through f.
        iterations: Gauss-Newton passes at most (≥ 1); tol, halvings: as for
            :func:`jaxnav.iterated_smoother`.

    Returns:
        An :class:`~jaxnav.IteratedSmootherResult`.
    """
    if not model.euclidean:
        raise TypeError("parallel_iterated_smoother needs a Euclidean state; use jaxnav.iterated_smoother")
    iterations = check_settings(iterations, tol, halvings, TOL_MEANING)
    prior, ys, us, mask = check_sequence(model, prior, ys, us, mask)
    init0 = init.initial.mean if isinstance(init, SmootherResult) else prior.mean
    init = init.mean if isinstance(init, SmootherResult) else init
    init = propagate(model, prior.mean, us, ys.shape[0]) if init is None else jnp.asarray(init, prior.mean.dtype)
    if init.shape != (ys.shape[0], prior.mean.shape[0]):
        raise ValueError(f"init must have shape (T, nx) = {(ys.shape[0], prior.mean.shape[0])}, got {init.shape}")
    return checked(_iterate(model, prior, ys, us, mask, init, jnp.asarray(init0, init.dtype), iterations, float(tol),
                            halvings),
                   "parallel iterated smoother")
