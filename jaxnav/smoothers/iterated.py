"""Iterated smoothers: the iterated extended (IEKS) and posterior linearization (IPLS) smoothers.

An RTS smoother linearizes each step about the *filter's* estimates, which after a long gap
or a sharp turn may lie far from where the smoothed trajectory ends up. An iterated smoother
runs the filter and smoother again with every f and h linearized about the previous smoothed
trajectory (Bell 1994; García-Fernández, Svensson & Särkkä 2017), until it stops moving:

- with :class:`~jaxnav.Extended` moments it is the IEKS, Gauss-Newton on the whole
  trajectory's negative log posterior, whose fixed point is the MAP trajectory;
- with :class:`~jaxnav.Unscented` moments it is the IPLS: statistical linear regression of f
  and h over the previous smoothed marginals N(x̄_k, P̄_k), f(x) ≈ A x + b + e with e ~ N(0, Λ)
  added to Q (Ω to R).

The first pass is the plain filter and smoother with ``method``; each further pass costs one
filter and one smoother. A pass's trajectory is a Gauss-Newton step, which from a poor start
(a filter that lost the target) can overshoot and diverge; so the step is line-searched on the
negative log posterior (the prior, the transitions' and the measurements' Mahalanobis terms; Q
regularized by 1e-9 of its trace where singular): the first of 1, ½, … 2^-``halvings`` of it
that lowers the cost is taken, and where none does the iteration stops (Särkkä & Svensson 2020).
It stops when the largest change of a smoothed mean, in units of its smoothed σ, is below
``tol``, or after ``iterations`` passes; the result says which.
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
from ..core.iterated import check_settings, slr
from ..core.linalg import cho_solve, cholesky, symmetrize
from ..core.linearization import Extended, Linearization, Unscented, transition_jacobian
from ..core.model import StateSpaceModel
from ..core.results import FilterResult, SmootherResult
from ..core.types import Mask, Measurements
from ..core.update import condition, masked_cov
from ..filters.gaussian import _run
from .rts import run_smoother

Array = jax.Array


class IteratedSmootherResult(SmootherResult):
    """A :class:`~jaxnav.SmootherResult` (mean (T, nx), cov (T, n, n), initial: the smoothed
    x_0) with iterations () the passes run (the first, plain one included), converged ()
    whether it stopped before the cap (a pass moved the means by less than ``tol``, or no step
    along it lowered the cost: a minimum), and filtered: the last pass's
    :class:`~jaxnav.FilterResult`."""

    iterations: Array
    converged: Array
    filtered: FilterResult


class _About(Linearization):
    """``method``'s moments of f and h taken about a nominal belief that rides in the controls:
    u = (u, (x̄_{k-1}, P̄_{k-1}, x̄_k, P̄_k)). Extended: the Taylor expansion at x̄; Unscented:
    the statistical linear regression over N(x̄, P̄). The belief N(m, P) is then pushed through
    the affine model exactly (P taken in x̄'s tangent space)."""

    method: Linearization

    def predict(self, model, m, P, u):
        u, (xb, Pb, _, _) = u
        dm = model.local(xb, m)
        if isinstance(self.method, Extended):
            x1, A = transition_jacobian(model, xb, u)
            ref, a, Lam = x1, jnp.zeros_like(dm), None
        else:
            ref, a, spread, C = self.method.transition_spread(model, xb, Pb, u)
            A = cho_solve(cholesky(Pb), C).T
            Lam = symmetrize(spread - A @ Pb @ A.T)
        C = P @ A.T
        P_pred = A @ C + model.transition_cov(xb, u) + (0.0 if Lam is None else Lam)
        return model.retract(ref, a + A @ dm), symmetrize(P_pred), C

    def _measure(self, model, m, P, u):
        u, (_, _, xc, Pc) = u
        dm = model.local(xc, m)
        n = P.shape[-1]
        h = lambda d: model.observation(model.retract(xc, d), u)  # noqa: E731
        zero = jnp.zeros((n,), P.dtype)
        if isinstance(self.method, Extended):
            y_bar, A, Omega = h(zero), jax.jacfwd(h)(zero), None
        else:
            y_bar, A, Omega = slr(h, zero, Pc, self.method.rule)
        R = model.observation_cov(xc, u) + (0.0 if Omega is None else Omega)
        C = P @ A.T
        return y_bar + A @ dm, symmetrize(A @ C + R), C, A, R

    def measure(self, model, m, P, u):
        return self._measure(model, m, P, u)[:4]

    def update(self, model, m_pred, P_pred, y, observed, u):
        y_hat, S, C, A, R = self._measure(model, m_pred, P_pred, u)
        m_f, P_f, v, ll = condition(model, m_pred, P_pred, y, observed, y_hat, S, C, A, R)
        return m_f, P_f, v, S, ll


def _regularized_factor(M: Array) -> Array:
    n = M.shape[-1]
    return cholesky(M + 1e-9 * jnp.trace(M) / n * jnp.eye(n, dtype=M.dtype))


def neg_log_posterior(model: StateSpaceModel, prior: Gaussian, x0: Array, xs: Array, ys: Array, us: Any,
                      mask: Array) -> Array:
    """−log p(x_0..x_T | y) up to a constant, for x_0 (nx,) and xs (T, nx): the prior's, the
    transitions' (local(f(x_{k-1}), x_k) against Q) and the observed measurements' Mahalanobis
    terms, halved."""
    def maha(L, r):
        z = jax.scipy.linalg.solve_triangular(L, r, lower=True)
        return z @ z

    prev = jnp.concatenate([x0[None], xs[:-1]])

    def term(xp, x, y, u, obs):
        dq = model.local(model.transition(xp, u), x)
        o = obs.astype(y.dtype)
        R = model.observation_cov(x, u)
        L_R = _regularized_factor(masked_cov(R, obs))
        return maha(_regularized_factor(model.transition_cov(xp, u)), dq) + \
            maha(L_R, (y - model.observation(x, u)) * o)

    total = jax.vmap(term)(prev, xs, ys, us, mask).sum() if us is not None else \
        jax.vmap(lambda a, b, c, d: term(a, b, c, None, d))(prev, xs, ys, mask).sum()
    return 0.5 * (maha(cholesky(prior.cov), model.local(prior.mean, x0)) + total)


def line_search(model, cost, x0, xs, new: SmootherResult, scales: Array, tol: float) -> tuple[SmootherResult, Array]:
    """The pass's step from the trajectory (x0 (nx,), xs (T, nx)) to ``new``'s means, cut to the
    first of ``scales`` (1, ½, …) that lowers ``cost`` (none: no step). Returns the result at the
    step taken (the pass's covariances) and whether to stop: the step moved no mean by more
    than ``tol`` of its σ, or no scale lowered the cost."""
    d0, d = model.local(x0, new.initial.mean), jax.vmap(model.local)(xs, new.mean)
    move = lambda s: (model.retract(x0, s * d0), jax.vmap(model.retract)(xs, s * d))  # noqa: E731
    better = jax.vmap(lambda s: cost(*move(s)))(scales) < cost(x0, xs)
    s = jnp.where(jnp.any(better), scales[jnp.argmax(better)], 0.0)
    m0, ms = move(s)
    change = jnp.max(jnp.abs(s * d) / jnp.sqrt(jnp.diagonal(new.cov, axis1=-2, axis2=-1)))
    return SmootherResult(ms, new.cov, Gaussian(m0, new.initial.cov)), (change <= tol) | ~jnp.any(better)


TOL_MEANING = "change (in smoothed σ)"


@eqx.filter_jit
def _iterate(model, method, prior, ys, us, mask, skip_empty: bool, iterations: int, tol: float, halvings: int):
    about = _About(method)
    first = _run(model, method, prior, ys, us, mask, 1, skip_empty)
    smooth = run_smoother(model, method, prior, first, us, 1)
    scales = 0.5 ** jnp.arange(halvings + 1, dtype=smooth.mean.dtype)

    def cost(x0, xs):
        return neg_log_posterior(model, prior, x0, xs, ys, us, mask)

    def one_pass(carry, _):
        sm, filt, done, count = carry
        prev_m = jnp.concatenate([sm.initial.mean[None], sm.mean[:-1]])
        prev_P = jnp.concatenate([sm.initial.cov[None], sm.cov[:-1]])
        aug = (us, (prev_m, prev_P, sm.mean, sm.cov))
        f_new = _run(model, about, prior, ys, aug, mask, 1, skip_empty)
        s_new = run_smoother(model, about, prior, f_new, aug, 1)
        s_new, stop = line_search(model, cost, sm.initial.mean, sm.mean, s_new, scales, tol)
        keep = lambda old, new: jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), old, new)  # noqa: E731
        sm, filt = keep(sm, s_new), keep(filt, f_new)
        return (sm, filt, done | stop, count + (~done).astype(count.dtype)), None

    init = (smooth, first, jnp.zeros((), bool), jnp.ones((), jnp.int32))
    if iterations > 1:
        (smooth, first, done, count), _ = lax.scan(one_pass, init, None, length=iterations - 1)
    else:
        done, count = jnp.zeros((), bool), jnp.ones((), jnp.int32)
    return IteratedSmootherResult(smooth.mean, smooth.cov, smooth.initial, count, done, first)


def iterated_smoother(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *, method: Linearization = Extended(),
                      us: Any = None, mask: Mask | None = None, iterations: int = 10,
                      tol: float = 1e-6, halvings: int = 8) -> IteratedSmootherResult:
    """The iterated smoother (module docstring): IEKS with ``Extended()``, IPLS with
    ``Unscented(rule)``.

    Args:
        model, prior, ys, us, mask: as for :func:`jaxnav.ekf` (every step stored).
        method: the moments, ``Extended()`` or ``Unscented(...)``.
        iterations: passes at most (≥ 1; 1 is the plain filter and RTS smoother).
        tol: stop when no smoothed mean moves by more than ``tol`` of its σ (≥ 0).
        halvings: how often the line search halves a step that does not lower the negative log
            posterior (≥ 0; 0: a full step or none).

    Returns:
        An :class:`IteratedSmootherResult`: the smoothed trajectory, the passes run, whether
        it converged, and the last pass's filter result.
    """
    if not isinstance(method, (Extended, Unscented)):
        raise TypeError(f"method must be Extended() or Unscented(...), got {type(method).__name__}")
    iterations = check_settings(iterations, tol, halvings, TOL_MEANING)
    skip_empty = mask is not None
    prior, ys, us, mask = check_sequence(model, prior, ys, us, mask)
    method.check(prior.cov.shape[-1])
    return checked(_iterate(model, method, prior, ys, us, mask, skip_empty, iterations, float(tol), halvings),
                   "iterated smoother")
