"""A transition matrix held over each gap between measurements, for filters and smoothers.

A classic EKF may form its transition matrix once per update interval, at the first step after
a measurement, and keep it until the next one, while the mean runs every step. Where the fixes
are data (a mask: the hand-held study's 5 to 0.25 Hz), the gap is not a fixed block of steps, so
:class:`~jaxnav.core.held.HeldExtended` (which holds within a block) cannot express it. Here it
takes two passes:

1. :func:`gap_held_jacobians` runs that EKF and returns the matrix each step used, F_k (T, n, n):
   the one-step Jacobian at the filtered mean of the first step after each update (and of the
   first step), with that step's controls, held to the next update;
2. :class:`GivenJacobian` is the model with F_k in its controls (:class:`HeldInputs`) as its
   transition's derivative, so the EKF and the RTS smoother (whose blocks differentiate the
   composed transition) use those matrices and nothing else.

The first pass and the EKF of the second are the same filter (tested), and the smoother of the
second is that filter's RTS smoother. Euclidean models only (the matrix is the derivative of the
stored state).
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from .gaussian import Gaussian
from .inputs import check_sequence
from .linalg import symmetrize
from .linearization import Extended, transition_jacobian
from .model import StateSpaceModel, Wrapped

Array = jax.Array


class HeldInputs(eqx.Module):
    """Controls of :class:`GivenJacobian`: F (n, n) the step's transition matrix (leading axis T
    when batched over time), ``inputs`` the model's own controls."""

    F: Array
    inputs: Any


def _with_derivative(model: StateSpaceModel, x: Array, F: Array, inputs: Any) -> Array:
    @jax.custom_jvp
    def f(x, F, inputs):
        return model.transition(x, inputs)

    @f.defjvp
    def f_jvp(primals, tangents):
        x, F, inputs = primals
        return f(x, F, inputs), F @ tangents[0]

    return f(x, F, inputs)


class GivenJacobian(Wrapped):
    """A Euclidean ``model`` whose transition has the derivative F given in its controls
    (:class:`HeldInputs`); its noise and measurement are the model's under the inputs. The
    derivative with respect to F or the inputs is not defined (zero)."""

    def __check_init__(self):
        if not self.model.euclidean:
            raise TypeError(f"GivenJacobian needs a Euclidean model, got {type(self.model).__name__}")

    def transition(self, x, u: HeldInputs):
        return _with_derivative(self.model, x, u.F, u.inputs)

    def transition_cov(self, x, u: HeldInputs):
        return self.model.transition_cov(x, u.inputs)

    def observation(self, x, u: HeldInputs):
        return self.model.observation(x, u.inputs)

    def observation_cov(self, x, u: HeldInputs):
        return self.model.observation_cov(x, u.inputs)


def gap_held_jacobians(model: StateSpaceModel, prior: Gaussian, ys, *, us: Any = None, mask=None) -> Array:
    """The transition matrices (T, n, n) of the EKF that forms its matrix at the first step after
    each update (and at the first step) and holds it to the next update; arguments as
    :func:`~jaxnav.ekf`'s. Pass them to :class:`GivenJacobian` as :class:`HeldInputs`."""
    prior, ys, us, mask = check_sequence(model, prior, ys, us, mask)
    return _held(model, prior, ys, us, mask)


@eqx.filter_jit
def _held(model, prior, ys, us, mask):
    ekf = Extended()

    def step(carry, inputs):
        m, P, F, fresh = carry
        u, y, observed = inputs
        F = lax.cond(fresh, lambda: transition_jacobian(model, m, u)[1], lambda: F)
        C = P @ F.T  # as Extended.predict forms it
        m_pred, P_pred = model.transition(m, u), symmetrize(F @ C + model.transition_cov(m, u))
        seen = jnp.any(observed)
        m, P = lax.cond(seen, lambda: ekf.update(model, m_pred, P_pred, y, observed, u)[:2], lambda: (m_pred, P_pred))
        return (m, P, F, seen), F

    n = prior.cov.shape[-1]
    init = (prior.mean, prior.cov, jnp.eye(n, dtype=prior.cov.dtype), jnp.asarray(True))
    return lax.scan(step, init, (us, ys, mask))[1]
