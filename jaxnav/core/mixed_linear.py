"""Models whose state splits into a nonlinear part and a part linear-Gaussian given it.

    x_n' = f_n(x_n) + A_n(x_n) x_l + w_n,     w_n ~ N(0, Q_n)
    x_l' = f_l(x_n) + A_l(x_n) x_l + w_l,     w_l ~ N(0, Q_l)     (w_n, w_l independent)
    y    = h(x_n)   + C(x_n) x_l   + v,       v   ~ N(0, R)

(report eqs 17-18; Schön, Gustafsson & Nordlund 2005). Given the history of x_n the linear
part is Gaussian and a Kalman filter computes it exactly: the Rao-Blackwellized particle filter
samples only x_n. The model is also an ordinary :class:`StateSpaceModel` over x = [x_n, x_l],
so the EKF, UKF and plain particle filters run on it unchanged, for comparison.
"""

from __future__ import annotations

from typing import Any, Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jax.scipy.linalg import block_diag

from .linalg import symmetrize
from .model import StateSpaceModel
from .update import EUCLIDEAN, condition

Array = jax.Array


def first_order_split(transition: Callable, xn: Array, dl: int, u: Any):
    """(f_n, A_n, f_l, A_l) of a step ``transition(x, u)`` over x = [x_n, x_l], expanded to
    first order in x_l at x_l = 0 (A by forward-mode autodiff): the split of a strapdown step
    whose linear part holds small sensor errors (and, where the Earth terms' dependence on them
    is negligible, position and velocity)."""
    dn = xn.shape[-1]
    J, x1 = jax.jacfwd(lambda xl: (transition(jnp.concatenate([xn, xl]), u),) * 2, has_aux=True)(
        jnp.zeros(dl, xn.dtype))
    return x1[:dn], J[:dn], x1[dn:], J[dn:]


class OrderedSplit:
    """Mixin for the dynamics of a split model: ``SPLITS`` maps a split's name to (the canonical
    state indices in state order, sampled part first; the size dn of that part), ``split`` names
    the one in use, and :meth:`step` advances the state in canonical order. Provides the state
    order, dn, the exact step in state order and the first-order split (the ``dynamics`` of a
    :class:`MixedLinearSSM`)."""

    SPLITS: dict = {}
    split: str

    @property
    def order(self) -> tuple[int, ...]:
        return self.SPLITS[self.split][0]

    @property
    def dn(self) -> int:
        return self.SPLITS[self.split][1]

    def step(self, c: Array, u: Any) -> Array:
        raise NotImplementedError

    def transition(self, x: Array, u: Any) -> Array:
        """The exact step in state order."""
        order = jnp.asarray(self.order)
        return self.step(jnp.zeros_like(x).at[order].set(x), u)[order]

    def __call__(self, xn: Array, u: Any):
        return first_order_split(self.transition, xn, len(self.order) - self.dn, u)


class MixedLinearSSM(StateSpaceModel):
    """dynamics: ``dynamics(x_n, u) -> (f_n (dn,), A_n (dn, dl), f_l (dl,), A_l (dl, dl))``
    (or ``dynamics(x_n)`` without controls); measurement: ``measurement(x_n) -> (h (m,),
    C (m, dl))``; Qn (dn, dn), Ql (dl, dl), R (m, m); dn: size of the nonlinear part, which
    comes first in x. Callables and dn are static; the covariances are leaves."""

    dynamics: Callable = eqx.field(static=True)
    measurement: Callable = eqx.field(static=True)
    Qn: Array = eqx.field(converter=jnp.asarray)
    Ql: Array = eqx.field(converter=jnp.asarray)
    R: Array = eqx.field(converter=jnp.asarray)
    dn: int = eqx.field(static=True)

    def split(self, x: Array) -> tuple[Array, Array]:
        return x[..., : self.dn], x[..., self.dn:]

    def parts(self, xn: Array, u: Any):
        return self.dynamics(xn) if u is None else self.dynamics(xn, u)

    def linear_parts(self, xn: Array, u: Any):
        """(f_n, A_n, f_l, A_l, Q_n, Q_l): the split with its noise (what the
        Rao-Blackwellized filter reads; :class:`~jaxnav.core.interval.MixedLinearInterval`
        gives the same for a block of steps)."""
        return (*self.parts(xn, u), self.Qn, self.Ql)

    def transition(self, x, u):
        xn, xl = self.split(x)
        fn, An, fl, Al = self.parts(xn, u)
        return jnp.concatenate([fn + An @ xl, fl + Al @ xl])

    def transition_cov(self, x, u):
        return block_diag(self.Qn, self.Ql)

    def observation(self, x, u):
        xn, xl = self.split(x)
        h, C = self.measurement(xn)
        return h + C @ xl

    def observation_cov(self, x, u):
        return self.R


class LinearStep(eqx.Module):
    """One step of a particle's linear part given its nonlinear state x_n: the predictive of
    the next nonlinear state, x_n' ~ N(mn (dn,), Sn (dn, dn)) (x_l marginalized out), and the
    pieces the Kalman step needs (A_n, f_l, A_l, Q_l)."""

    mn: Array
    Sn: Array
    An: Array
    fl: Array
    Al: Array
    Ql: Array


def linear_step(model, xn: Array, ml: Array, Pl: Array, u: Any) -> LinearStep:
    """The :class:`LinearStep` of a particle (x_n (dn,), linear part N(ml (dl,), Pl (dl, dl)))
    under a mixed-linear model (or its fix-to-fix interval)."""
    fn, An, fl, Al, Qn, Ql = model.linear_parts(xn, u)
    return LinearStep(fn + An @ ml, symmetrize(An @ Pl @ An.T + Qn), An, fl, Al, Ql)


def condition_and_predict(step: LinearStep, ml: Array, Pl: Array, xn_next: Array):
    """The linear part given the next nonlinear state x_n' (which observes x_l through A_n),
    then predicted a step: returns (conditioned mean, covariance) of x_l and (predicted mean,
    covariance) of x_l'. The Rao-Blackwellized filter keeps the prediction; its smoother also
    needs the conditioned moments for the RTS gain."""
    every = jnp.ones(xn_next.shape, bool)
    mc, Pc, _, _ = condition(EUCLIDEAN, ml, Pl, xn_next, every, step.mn, step.Sn, Pl @ step.An.T)
    return (mc, Pc), (step.fl + step.Al @ mc, symmetrize(step.Al @ Pc @ step.Al.T + step.Ql))
