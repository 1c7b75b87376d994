"""The classic (indirect, error-state) EKF's covariance propagation: a transition matrix formed
from the navigation solution and held over several steps; and the covariance propagated once
per block (:class:`BlockExtended`).

The report's EKF (eqs 1-4) propagates the error covariance with the linearized error model's
transition matrix Φ = I + F(x̂) Δt, formed from the navigation solution and kept for a while
(one IMU step, n steps, or a whole update interval) while the solution itself is mechanized at
the full rate; at each update the estimated errors are fed back into the solution and reset.
With feedback that filter is, to first order, an EKF on the full state whose mean follows the
nonlinear mechanization and whose covariance is propagated with held Jacobians: the update
x̂ ⊕ K(y − h(x̂)) *is* the feedback of δx̂ = K(y − h(x̂)) with δx reset to zero. So it is a
linearization here (:class:`HeldExtended`) of an :func:`~jaxnav.interval` model, not a
separate filter: over a block of K IMU steps (a fix interval), the one-step Jacobian at the
solution after every ``hold`` steps is used for the next ``hold`` steps,

    P ← Φ_j P Φ_jᵀ + Q_j,    Φ_j = ∂f(x_{i(j)}, u_j)  with i(j) = hold·⌊j / hold⌋,

while x runs the K steps of the mechanization. ``hold=1`` is jaxnav's EKF on the IMU-rate
model (the Jacobian at every step); ``hold=K`` holds it over the whole update interval. The
error parametrization is the model's tangent space (for :class:`~jaxnav.nav.ins_model.InsModel`
the navigation-frame attitude error, the report's ψ-angle model to first order).

:class:`BlockExtended` goes further, as navigation software does (pyins propagates its error
covariance every 0.1 s): the mean runs every step of a block, but the covariance takes the
block as one step, with the controls the model combines into one
(:meth:`~jaxnav.StateSpaceModel.combine`; for the INS the summed increments over the summed
Δt):

    P ← Φ P Φᵀ + Q,   Φ = ∂f(x̂, ū)/∂x,  Q = Q(x̂, ū),  ū = combine(u_1 … u_K),

one Jacobian and one product per block instead of K. It is first order in the block's length
(the error model's coefficients are frozen over it), so blocks should stay short beside the
error dynamics (0.1-0.25 s for an INS, whose error rates are Schuler and Earth rate).

:class:`BlockUnscented` is the same for the UKF: the sigma points take the combined step
(N one-step transitions per block instead of N·K) and their spread gives the covariance, the
cross-covariance and the unscented correction to the mean, which is applied to the mean run
through every step, m' = f_K(m) ⊕ (Σ wm_i f̄(χ_i) ⊖ f̄(m)).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from .interval import Interval, IntervalInputs, _steps
from .linalg import symmetrize
from .linearization import Extended, Unscented, transition_jacobian
from .model import Wrapped

Array = jax.Array


def _interval(method, model) -> Interval:
    """The interval model inside ``model`` (itself, or under wrappers that change only its noise,
    as the adaptive layer's :class:`~jaxnav.filters.adaptive.AdaptedNoise` does)."""
    inner = model
    while not isinstance(inner, Interval) and isinstance(inner, Wrapped):
        inner = inner.model
    if not isinstance(inner, Interval):
        raise TypeError(f"{type(method).__name__} needs a jaxnav.interval(model) (blocks of steps), "
                        f"got {type(model).__name__}")
    return inner


def _combined(method, model, u):
    """(the base model, the block's controls combined into one step) of an interval model."""
    base = _interval(method, model).model
    return base, base.combine(_steps(u))


def _groups(steps, size: int | None, what: str):
    """A block's K steps (leading axis K) as K/size groups of ``size`` (None: one group of K)."""
    K = jax.tree_util.tree_leaves(steps)[0].shape[0]
    size = K if size is None else size
    if K % size:
        raise ValueError(f"{what}={size} steps must divide the block's {K} steps")
    return jax.tree_util.tree_map(lambda a: a.reshape((K // size, size) + a.shape[1:]), steps)


def _block_noise(model, base, m, u, u_bar):
    """The block's process noise: a wrapper's around the interval (the adaptive layer's Q); the
    interval's own where the controls carry it (:func:`~jaxnav.interval_noise`); else the
    combined step's."""
    if not isinstance(model, Interval):
        return model.transition_cov(m, u)
    return u.Q if isinstance(u, IntervalInputs) else base.transition_cov(m, u_bar)


class HeldExtended(Extended):
    """EKF moments with the transition matrix held over ``hold`` steps (None: the whole block,
    i.e. the update interval), for an :func:`~jaxnav.interval` model whose blocks have a
    multiple of ``hold`` steps (see the module doc). The measurement update is the EKF's.
    ``first_order``: the held group's transition is Φ = I + F_c·T (T its length, F_c the
    one-step Jacobian's rate (F − I)/Δt) with the group's process noise summed, the textbook
    Φ ≈ I + F Δt taken over the whole group, instead of the one-step Jacobian composed
    ``hold`` times (the two agree to first order in T)."""

    hold: int | None = eqx.field(static=True, default=None)
    first_order: bool = eqx.field(static=True, default=False)

    def __check_init__(self):
        h = self.hold
        if h is not None and (isinstance(h, bool) or not isinstance(h, int) or h < 1):
            raise ValueError(f"HeldExtended: hold must be a positive integer (IMU steps) or None, got {h!r}")
        if not isinstance(self.first_order, bool):
            raise ValueError(f"HeldExtended: first_order must be True or False, got {self.first_order!r}")

    def predict(self, model, m, P, u):
        if not isinstance(model, Interval):
            raise TypeError(f"HeldExtended needs a jaxnav.interval(model) (blocks of steps), got {type(model).__name__}")
        base, groups = model.model, _groups(_steps(u), self.hold, "HeldExtended: hold")
        n = P.shape[-1]

        def group(carry, us):
            x, Phi, Pk = carry
            F = transition_jacobian(base, x, jax.tree_util.tree_map(lambda a: a[0], us))[1]  # at the solution, then held
            if self.first_order:  # Φ = I + F_c T over the group, F_c ≈ (F − I)/Δt; the noise summed
                def step(x, u_j):
                    return base.transition(x, u_j), base.transition_cov(x, u_j)

                x, Qs = lax.scan(step, x, us)
                G = jnp.eye(n, dtype=P.dtype) + Qs.shape[0] * (F - jnp.eye(n, dtype=P.dtype))
                return (x, G @ Phi, G @ Pk @ G.T + Qs.sum(axis=0)), None

            def step(c, u_j):
                x, Phi, Pk = c
                return (base.transition(x, u_j), F @ Phi, F @ Pk @ F.T + base.transition_cov(x, u_j)), None

            return lax.scan(step, (x, Phi, Pk), us)[0], None

        eye = jnp.eye(n, dtype=P.dtype)
        (x, Phi, P_pred), _ = lax.scan(group, (m, eye, P), groups)
        return x, symmetrize(P_pred), P @ Phi.T


class BlockExtended(Extended):
    """EKF moments over a block of steps of an :func:`~jaxnav.interval` model with the
    covariance propagated once per block (see the module doc): the mean runs every step, the
    Jacobian and the process noise are the base model's for the block combined into one step
    (:meth:`~jaxnav.StateSpaceModel.combine`), at the block's start. The measurement update
    is the EKF's. ``steps``: the IMU steps per block where a driver cuts the data into blocks
    (the INS study; None: one block per update interval); ``predict`` reads the block from u."""

    steps: int | None = eqx.field(static=True, default=None)

    def predict(self, model, m, P, u):
        base, u_bar = _combined(self, model, u)
        F = transition_jacobian(base, m, u_bar)[1]
        C = P @ F.T
        return model.transition(m, u), symmetrize(F @ C + _block_noise(model, base, m, u, u_bar)), C


class BlockUnscented(Unscented):
    """UKF moments over a block of steps of an :func:`~jaxnav.interval` model with the sigma
    points taking the block as one combined step (see the module doc): the mean runs every step
    and receives the sigma points' correction; the process noise is the combined step's (the
    interval's where the controls carry it, :func:`~jaxnav.interval_noise`). The
    measurement update is the UKF's. ``steps``: as for :class:`BlockExtended`.

    ``sub``: None, or the steps of each combined step within the block (dividing its K): the
    sigma points then take K/sub combined steps in a row, which keeps each combined step short
    beside the error dynamics when the block is a long fix interval (the update interval of a
    particle filter's :func:`~jaxnav.interval` model, say) at K/sub transitions per point."""

    steps: int | None = eqx.field(static=True, default=None)
    sub: int | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        s = self.sub
        if s is not None and (isinstance(s, bool) or not isinstance(s, int) or s < 1):
            raise ValueError(f"BlockUnscented: sub must be a positive integer (steps) or None, got {s!r}")

    def predict(self, model, m, P, u):
        base, u_bar = _combined(self, model, u)
        if self.sub is None:
            _, d_mean, spread, C = self.transition_spread(base, m, P, u_bar)
        else:
            groups = _groups(_steps(u), self.sub, "BlockUnscented: sub")
            # The interval model runs whatever steps its controls hold: here the combined ones.
            _, d_mean, spread, C = self.transition_spread(model, m, P, jax.vmap(base.combine)(groups))
        return base.retract(model.transition(m, u), d_mean), symmetrize(spread + _block_noise(model, base, m, u, u_bar)), C
