"""A model linearized about a nominal trajectory: the open-loop (linearized) Kalman filter.

In a decentralized, loosely coupled INS the navigation solution can run free (open loop): the
mechanization integrates the raw increments from the initial solution and never takes a
correction, and a Kalman filter estimates its error δx with the error model linearized about
that drifting solution. The output is the free solution corrected by the estimate, x̂ = x_nom ⊕ δx̂.
Written on the full state, that filter is the EKF of

    f̃(x) = f(x_nom) ⊕ F_nom (x ⊖ x_nom),    h̃(x) = h(x_nom') + H_nom' (x ⊖ x_nom'),

with F_nom = ∂ local(f(x_nom), f(x_nom ⊕ δ))/∂δ and H_nom' = ∂ h(x_nom' ⊕ δ)/∂δ at δ = 0, taken on
the nominal x_nom at the step's start and x_nom' = f(x_nom) at its end, the process noise at
x_nom:
:class:`AboutNominal` is that model, its controls :class:`NominalInputs` the model's own with
the nominal state of each step (:func:`nominal_inputs` runs it). With feedback (jaxnav's
filters) the linearization follows the estimate instead; the two agree while the free solution's
error stays small enough for the error model to hold, and part ways as it drifts.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .inputs import _evaluate, check_controls, check_dtype, concrete
from .linearization import transition_jacobian
from .model import StateSpaceModel, Wrapped

Array = jax.Array


class NominalInputs(eqx.Module):
    """Controls of :class:`AboutNominal`: ``nominal`` (nx,) the free solution at the step's start
    (leading axis T when batched over time), ``inputs`` the model's own controls."""

    nominal: Array
    inputs: Any


def nominal_inputs(model: StateSpaceModel, x0: Array, us: Any) -> NominalInputs:
    """The free (noise-free, uncorrected) solution of ``model`` from x0 (nx,) under the controls
    ``us`` (leading axis T), as the :class:`NominalInputs` (nominal (T, nx): each step's start).
    x0 and us are checked before anything is traced (shapes, finiteness, the model's transition
    at x0)."""
    _check(model, x0, us)

    def step(x, u):
        return model.transition(x, u), x

    return NominalInputs(lax.scan(step, x0, us)[1], us)


def _check(model: StateSpaceModel, x0, us) -> None:
    check_dtype("x0", x0)
    if jnp.ndim(x0) != 1:
        raise ValueError(f"x0 must have shape (nx,), got {tuple(jnp.shape(x0))}")
    v = concrete(x0)
    if v is not None and not np.all(np.isfinite(v)):
        raise ValueError(f"x0 has non-finite entries at {np.flatnonzero(~np.isfinite(v)).tolist()}")
    leaves = jax.tree_util.tree_leaves(us)
    if not leaves or jnp.ndim(leaves[0]) == 0 or jnp.shape(leaves[0])[0] == 0:
        raise ValueError("us must hold the controls of every step (a pytree whose leaves have leading axis "
                         f"T ≥ 1): the nominal runs one step per control, got {us!r:.80}")
    check_controls(us, jnp.shape(leaves[0])[0])
    out = _evaluate(model, x0, jax.tree_util.tree_map(lambda a: a[0], us), "transition")
    if tuple(out.shape) != tuple(jnp.shape(x0)):
        raise ValueError(f"model.transition maps x0 of shape {tuple(jnp.shape(x0))} to shape {tuple(out.shape)}: "
                         "x0 must be the model's state")


class AboutNominal(Wrapped):
    """``model`` linearized about the nominal trajectory in its controls (see the module doc):
    the EKF of this model is the open-loop error-state filter."""

    def transition(self, x, u: NominalInputs):
        x1, F = transition_jacobian(self.model, u.nominal, u.inputs)
        return self.model.retract(x1, F @ self.model.local(u.nominal, x))

    def transition_cov(self, x, u: NominalInputs):
        return self.model.transition_cov(u.nominal, u.inputs)

    def observation(self, x, u: NominalInputs):
        xn = self.model.transition(u.nominal, u.inputs)  # the nominal at the step's end
        zero = jnp.zeros((self.model.tangent_dim(xn),), xn.dtype)
        y0, H = jax.linearize(lambda d: self.model.observation(self.model.retract(xn, d), u.inputs), zero)
        return y0 + H(self.model.local(xn, x))

    def observation_cov(self, x, u: NominalInputs):
        return self.model.observation_cov(x, u.inputs)
