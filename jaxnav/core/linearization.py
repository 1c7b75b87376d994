"""How a Gaussian filter approximates moments through a nonlinear function.

The Gaussian filters and smoothers are one algorithm each; the linearization is an argument
(as in parsmooth). A linearization answers two questions about a belief N(m, P):

- ``predict``: the moments of x_k = f(x_{k-1}, u) ⊕ w, plus the cross-covariance
  C = Cov(x_{k-1}, x_k) (n, n) that RTS smoothers need;
- ``measure``: the moments of y = h(x) + v: predicted mean ŷ (m,), covariance S (m, m),
  cross-covariance C = Cov(x, y) (n, m), and the Jacobian H (m, n) when there is one.

:class:`Extended` linearizes by automatic differentiation (first-order Taylor, the EKF);
:class:`Unscented` pushes sigma points (the UKF, or the cubature filter with
``CubatureSigmaPoints``). Both work on the model's tangent space, so manifold states need no
special cases here.
"""

from __future__ import annotations

import abc
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp

from .linalg import cholesky, symmetrize
from .model import StateSpaceModel, _rows
from .sigma_points import ScaledSigmaPoints, SigmaPointRule
from .update import condition

Array = jax.Array


class Linearization(eqx.Module):
    def check(self, n: int) -> None:
        """Refuse settings unusable for an n-dimensional state (before a run)."""

    @abc.abstractmethod
    def predict(self, model: StateSpaceModel, m: Array, P: Array, u: Any) -> tuple[Array, Array, Array]:
        """(m_pred (nx,), P_pred (n, n), C (n, n))."""

    @abc.abstractmethod
    def measure(self, model: StateSpaceModel, m: Array, P: Array, u: Any) -> tuple[Array, Array, Array, Array | None]:
        """(ŷ (m,), S (m, m), C (n, m), H (m, n) or None)."""

    def predict_jacobian(self, model: StateSpaceModel, m: Array, P: Array, u: Any):
        """:meth:`predict` and the transition's Jacobian F (n, n) where the linearization has one
        (else None): what the adaptive layer needs to carry other covariances alongside P."""
        return (*self.predict(model, m, P, u), None)

    def update(self, model: StateSpaceModel, m_pred: Array, P_pred: Array, y: Array, observed: Array, u: Any):
        """The measurement update of N(m_pred, P_pred) on y: (m_f (nx,), P_f (n, n), innovation
        (m,), S (m, m), log predictive density ()). One linearization about the prediction, the
        Joseph form where there is a Jacobian; :class:`~jaxnav.Iterated` re-linearizes."""
        y_hat, S, C, H = self.measure(model, m_pred, P_pred, u)
        R = None if H is None else model.observation_cov(m_pred, u)
        m_f, P_f, v, ll = condition(model, m_pred, P_pred, y, observed, y_hat, S, C, H, R)
        return m_f, P_f, v, S, ll


def transition_jacobian(model: StateSpaceModel, x: Array, u: Any) -> tuple[Array, Array]:
    """(f(x, u) (nx,), F (n, n)): the transition and its tangent-space Jacobian
    F = ∂ local(f(x), f(x ⊕ δ)) / ∂δ at δ = 0, by ``jax.jacfwd``."""
    x1 = model.transition(x, u)
    zero = jnp.zeros((model.tangent_dim(x),), x.dtype)
    return x1, jax.jacfwd(lambda d: model.local(x1, model.transition(model.retract(x, d), u)))(zero)


class Extended(Linearization):
    """First-order Taylor expansion with Jacobians from ``jax.jacfwd``, taken in the tangent
    space: F = ∂ local(f(m), f(m ⊕ δ)) / ∂δ at δ = 0, H = ∂ h(m ⊕ δ) / ∂δ."""

    def predict(self, model, m, P, u):
        return self.predict_jacobian(model, m, P, u)[:3]

    def predict_jacobian(self, model, m, P, u):
        if type(self).predict is not Extended.predict:  # a subclass with its own prediction (held, blocks)
            return (*self.predict(model, m, P, u), None)
        m_pred, F = transition_jacobian(model, m, u)
        C = P @ F.T
        P_pred = symmetrize(F @ C + model.transition_cov(m, u))
        return m_pred, P_pred, C, F

    def measure(self, model, m, P, u):
        n = P.shape[-1]
        y_hat = model.observation(m, u)
        H = jax.jacfwd(lambda d: model.observation(model.retract(m, d), u))(jnp.zeros((n,), P.dtype))
        C = P @ H.T
        S = symmetrize(H @ C + model.observation_cov(m, u))
        return y_hat, S, C, H


class Unscented(Linearization):
    """Sigma-point moments (the additive-noise UKF of Särkkä's book).

    Points χ_i = m ⊕ L ξ_i from the lower Cholesky factor of P. After the transition, the
    transformed centre (or f(m) for rules without one) is the reference point: deviations are
    taken with ``local`` there, averaged, and the mean is the reference moved by the average
    (exactly the weighted mean for Euclidean states; the UKF-on-manifolds rule otherwise).
    The measurement update redraws points from the predicted moments.
    """

    rule: SigmaPointRule = ScaledSigmaPoints()

    def check(self, n):
        if not isinstance(self.rule, SigmaPointRule):
            raise TypeError(f"sigma_points must be a SigmaPointRule (jaxnav.ScaledSigmaPoints(...), "
                            f"jaxnav.CubatureSigmaPoints()), got {type(self.rule).__name__}")
        self.rule.check(n)

    def _points(self, P):
        dx = self.rule.offsets(cholesky(P))  # (N, n)
        wm, wc = self.rule.weights(P.shape[-1], P.dtype)
        return dx, wm, wc

    def transition_spread(self, model, m, P, u) -> tuple[Array, Array, Array, Array]:
        """The sigma points through f: the reference point f(χ_0) (nx,), the mean deviation
        from it (n,), the points' covariance without process noise (n, n) and C (n, n)."""
        dx, wm, wc = self._points(P)
        ref, D = model.transition_points(m, dx, u, self.rule.has_center)  # (nx,), (N, n)
        if self.rule.has_center and not model.euclidean:
            D = D.at[0].set(0.0)  # local(ref, ref) is zero up to rounding on a manifold
        d_mean, spread, Dw = self.rule.spread(D, wm, wc)
        # Σ wc_i dx_i = 0 for symmetric rules, so Cov(x_{k-1}, x_k) = Σ wc_i dx_i D_iᵀ.
        return ref, d_mean, spread, dx.T @ Dw

    def predict(self, model, m, P, u):
        ref, d_mean, spread, C = self.transition_spread(model, m, P, u)
        return model.retract(ref, d_mean), symmetrize(spread + model.transition_cov(m, u)), C

    def measure(self, model, m, P, u):
        dx, wm, wc = self._points(P)
        X = jax.vmap(model.retract)(_rows(m, dx.shape[0]), dx)
        Y = jax.vmap(model.observation, in_axes=(0, None))(X, u)  # (N, m)
        ref = Y[0] if self.rule.has_center else model.observation(m, u)
        d_mean, S, Dw = self.rule.spread(Y - ref, wm, wc)
        y_hat = ref + d_mean
        S = symmetrize(S + model.observation_cov(m, u))
        C = dx.T @ Dw
        return y_hat, S, C, None
