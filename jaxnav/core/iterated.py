"""Iterated measurement updates: the iterated EKF and the iterated posterior linearization filter.

A Gaussian update linearizes h once, about the prediction. Where h bends over the prediction's
spread (a bearing at short range, a position fix after a long gap) the posterior lies where
that linearization is poor. :class:`Iterated` re-linearizes about the current posterior and
updates the *prediction* again, until the estimate stops moving:

- with :class:`~jaxnav.Extended` moments it is the iterated EKF: Gauss-Newton on the MAP cost
  J(δ) = ½ δᵀ P⁻¹ δ + ½ (y − h(m ⊕ δ))ᵀ R⁻¹ (y − h(m ⊕ δ)) (Bell & Cathey 1993);
- with :class:`~jaxnav.Unscented` moments it is the iterated posterior linearization filter
  (García-Fernández et al. 2015): statistical linear regression of h over the current
  posterior N(δ, Π), y ≈ A δ + b + e with e ~ N(0, Ω), and a Kalman update of the prediction
  with it (Ω added to R).

All of it happens in the prediction's tangent space (δ = local(m⁻, x)), so manifold states need
nothing more. The guard: a step that does not lower J is halved (up to ``halvings`` times, all
tried at once) and, if none does, not taken; the iteration stops when the step's length in the
prediction's metric (√(Δδᵀ P⁻¹ Δδ)) falls below ``tol``, or after ``iterations``. One iteration
is the plain update exactly. The covariance, innovation and likelihood are those of the last
linearization.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from .inputs import positive_int
from .linalg import cho_solve, cholesky, symmetrize
from .linearization import Extended, Linearization, Unscented
from .model import _rows
from .update import EUCLIDEAN, condition, masked_cov

Array = jax.Array


def slr(fn, mean: Array, cov: Array, rule) -> tuple[Array, Array, Array]:
    """Statistical linear regression of fn over N(mean, cov) by a sigma-point rule:
    fn(x) ≈ ȳ + A (x − mean) + e, e ~ N(0, Ω). Returns ȳ (m,), A (m, n), Ω (m, m)."""
    n = mean.shape[0]
    L = cholesky(cov)
    dx = rule.offsets(L)
    Y = jax.vmap(fn)(_rows(mean, dx.shape[0]) + dx)
    wm, wc = rule.weights(n, cov.dtype)
    ref = Y[0] if rule.has_center else fn(mean)
    d_mean, S, Dw = rule.spread(Y - ref, wm, wc)
    A = cho_solve(L, dx.T @ Dw).T  # Cᵀ cov⁻¹
    return ref + d_mean, A, symmetrize(S - A @ cov @ A.T)


def check_settings(iterations, tol, halvings, tol_meaning: str) -> int:
    """The iteration cap as an int, or a ValueError naming the setting that is unusable
    (``tol_meaning``: what tol measures, for the message)."""
    iterations = positive_int("iterations", iterations)
    if not (isinstance(tol, (int, float)) and 0 <= tol < float("inf")):
        raise ValueError(f"tol must be a finite non-negative {tol_meaning}, got {tol!r}")
    if isinstance(halvings, bool) or not isinstance(halvings, int) or halvings < 0:
        raise ValueError(f"halvings must be a non-negative integer, got {halvings!r}")
    return iterations


class Iterated(Linearization):
    """``method`` (Extended or Unscented) with its measurement update iterated (module
    docstring): at most ``iterations`` linearizations, stopping when a step is shorter than
    ``tol`` in the prediction's metric; a step that raises the MAP cost is halved up to
    ``halvings`` times. Its prediction is ``method``'s. For :func:`~jaxnav.gaussian_filter`
    and :func:`~jaxnav.iterated_smoother` (others refuse it)."""

    method: Linearization = Extended()
    iterations: int = eqx.field(default=10, static=True)
    tol: float = eqx.field(default=1e-9, static=True)
    halvings: int = eqx.field(default=8, static=True)

    def __check_init__(self):
        if not isinstance(self.method, (Extended, Unscented)) or isinstance(self.method, Iterated):
            raise TypeError(f"Iterated needs Extended() or Unscented(...) moments, got {type(self.method).__name__}")
        check_settings(self.iterations, self.tol, self.halvings, "step length")

    def check(self, n):
        self.method.check(n)

    def predict(self, model, m, P, u):
        return self.method.predict(model, m, P, u)

    def predict_jacobian(self, model, m, P, u):
        return self.method.predict_jacobian(model, m, P, u)

    def measure(self, model, m, P, u):
        raise TypeError("an Iterated linearization updates in jaxnav.gaussian_filter (and iterated_smoother) only: "
                        "this driver takes the measurement moments alone; pass Extended() or Unscented(...)")

    def _affine(self, model, m_pred, delta, Pi, u):
        """h(m⁻ ⊕ δ') ≈ ȳ + A (δ' − δ) about (δ, Π): ȳ (m,), A (m, n), Ω (m, m)."""
        h = lambda d: model.observation(model.retract(m_pred, d), u)  # noqa: E731
        if isinstance(self.method, Extended):
            return h(delta), jax.jacfwd(h)(delta), None
        return slr(h, delta, Pi, self.method.rule)

    def update(self, model, m_pred, P_pred, y, observed, u):
        n = P_pred.shape[-1]
        R = model.observation_cov(m_pred, u)
        zero = jnp.zeros((n,), P_pred.dtype)
        L_P = cholesky(P_pred)
        obs = observed.astype(P_pred.dtype)
        L_R = cholesky(masked_cov(R, observed))

        def cost(d):
            a = jax.scipy.linalg.solve_triangular(L_P, d, lower=True)
            r = jax.scipy.linalg.solve_triangular(L_R, (y - model.observation(model.retract(m_pred, d), u)) * obs,
                                                  lower=True)
            return 0.5 * (a @ a + r @ r)

        def linear_update(d, Pi):
            y_bar, A, Omega = self._affine(model, m_pred, d, Pi, u)
            R_eff = R if Omega is None else R + Omega
            y_hat = y_bar - A @ d  # the affine model at the prediction (δ' = 0)
            C = P_pred @ A.T
            S = symmetrize(A @ C + R_eff)
            return condition(EUCLIDEAN, zero, P_pred, y, observed, y_hat, S, C, A, R_eff), S

        scales = 0.5 ** jnp.arange(self.halvings + 1, dtype=P_pred.dtype)

        def guarded(d, d_new):
            """The first of d + s (d_new − d), s = 1, ½, …, that lowers the cost; d if none."""
            trial = d + scales[:, None] * (d_new - d)[None, :]
            better = jax.vmap(cost)(trial) < cost(d)
            return jnp.where(jnp.any(better), trial[jnp.argmax(better)], d), jnp.any(better)

        def step(carry, _):
            d, Pi, done = carry
            (d_new, P_new, _, _), _ = linear_update(d, Pi)
            d_next, better = guarded(d, d_new)
            moved = jax.scipy.linalg.solve_triangular(L_P, d_next - d, lower=True)
            stop = done | (jnp.sqrt(moved @ moved) <= self.tol) | ~better
            keep = lambda old, new: jnp.where(done, old, new)  # noqa: E731
            return (keep(d, d_next), keep(Pi, P_new), stop), None

        if self.iterations == 1:  # the plain update, exactly
            (d_f, P_f, v, ll), S = linear_update(zero, P_pred)
            return model.retract(m_pred, d_f), P_f, v, S, ll
        (d, Pi, done), _ = lax.scan(step, (zero, P_pred, jnp.zeros((), bool)), None, length=self.iterations - 1)
        # the last linearization, about the estimate reached: its covariance and statistics, and
        # its step, guarded like the others (none once converged)
        (d_f, P_f, v, ll), S = linear_update(d, Pi)
        d_f = jnp.where(done, d, guarded(d, d_f)[0])
        return model.retract(m_pred, d_f), P_f, v, S, ll
