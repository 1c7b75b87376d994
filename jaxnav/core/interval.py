"""Fix-to-fix models: K steps of a model as one step (the IMU steps between two fixes).

An IMU-rate model with sparse fixes is nearly deterministic over one IMU step (its process
noise per step is tiny), so a particle filter run step by step cannot move its particles
towards a fix: the cloud only spreads by the per-step noise and collapses onto whatever
sensor errors its paths happen to imply. Over a whole interval the noise has accumulated, and
a proposal that sees the fix can place the particles where the fix says. :class:`Interval`
is that interval as one transition under the additive-noise model

    x_K = F(x_0) ⊕ w,   w ~ N(0, Q_int(x_0)),   Q_int = Σ_j Φ_{j+1..K} Q_j Φ_{j+1..K}ᵀ

(Φ the steps' tangent Jacobians along the path from x_0): sigma points and particles are
pushed through all K steps and recombined once per fix, which is also what the issue's cost
argument asks for. :class:`MixedLinearInterval` does the same for a
:class:`~jaxnav.core.mixed_linear.MixedLinearSSM`, giving the interval's split
(f_n, A_n, f_l, A_l) to first order in the linear part (expanded at x_l = 0) with its noise.

Controls become blocks: :func:`interval_data` reshapes per-step controls (T, ...) to
(T/K, K, ...) and keeps the measurements at the block ends.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .linearization import transition_jacobian
from .mixed_linear import MixedLinearSSM
from .model import StateSpaceModel, Wrapped

Array = jax.Array


class IntervalInputs(eqx.Module):
    """Controls of one interval with its process noise fixed in advance: steps, the K
    per-step controls (leading axis K); Q (n, n), the interval's noise along a reference path
    (:func:`interval_noise`); F (n, n) or None, the interval's tangent Jacobian along that path
    (``interval_noise(..., jacobian=True)``: a :class:`MixedLinearInterval` then takes its split's
    A_n, A_l from it). Saves each particle and sigma point the Jacobian pass."""

    steps: Any
    Q: Array
    F: Array | None = None


def _steps(u):
    return u.steps if isinstance(u, IntervalInputs) else u


def _last(u):
    return jax.tree_util.tree_map(lambda a: a[-1], _steps(u))


def propagate(model: StateSpaceModel, x: Array, us: Any) -> tuple[Array, Array, Array]:
    """Run the K steps of controls ``us`` (leading axis K) from x without noise. Returns the
    end state (nx,), the tangent Jacobian F (n, n) of the composition at x, and the
    accumulated process noise Q_int (n, n), both to first order."""
    def step(carry, u):
        x, F, Q = carry
        x1, Phi = transition_jacobian(model, x, u)
        return (x1, Phi @ F, Phi @ Q @ Phi.T + model.transition_cov(x, u)), None

    eye = jnp.eye(model.tangent_dim(x), dtype=x.dtype)
    (x, F, Q), _ = lax.scan(step, (x, eye, jnp.zeros_like(eye)), us)
    return x, F, 0.5 * (Q + Q.T)


class Interval(Wrapped):
    """``model`` over a block of K steps; u is the block of K controls (leading axis K) and
    the measurement is the base model's at the block's last step."""

    def transition(self, x, u):
        return lax.scan(lambda z, uk: (self.model.transition(z, uk), None), x, _steps(u))[0]

    def transition_cov(self, x, u):
        return u.Q if isinstance(u, IntervalInputs) else propagate(self.model, x, u)[2]

    def observation(self, x, u):
        return self.model.observation(x, _last(u))

    def observation_cov(self, x, u):
        return self.model.observation_cov(x, _last(u))

    def observation_log_prob(self, y, x, u, observed):
        return self.model.observation_log_prob(y, x, _last(u), observed)


class MixedLinearInterval(Interval):
    """A :class:`MixedLinearSSM` over a block of K steps, with the interval's split; model: the
    per-step mixed-linear model."""

    model: MixedLinearSSM

    @property
    def dn(self) -> int:
        return self.model.dn

    @property
    def R(self) -> Array:
        return self.model.R

    def measurement(self, xn):
        return self.model.measurement(xn)

    def split(self, x):
        return self.model.split(x)

    def linear_parts(self, xn: Array, u: Any):
        """(f_n, A_n, f_l, A_l, Q_n, Q_l) of the interval from x = [x_n, 0]; the interval
        noise's cross-covariance between the parts (non-zero only when the linear part has
        process noise) is dropped."""
        dn = self.model.dn
        dl = self.model.Ql.shape[-1]
        x0 = jnp.concatenate([xn, jnp.zeros((dl,), xn.dtype)])
        if isinstance(u, IntervalInputs) and u.F is not None:  # the reference's A, each particle's own path
            x, F, Q = self.transition(x0, u), u.F, u.Q
        else:
            x, F, Q = propagate(self.model, x0, _steps(u))
        return x[:dn], F[:dn, dn:], x[dn:], F[dn:, dn:], Q[:dn, :dn], Q[dn:, dn:]


def interval(model: StateSpaceModel) -> Interval:
    """The fix-to-fix version of a model: one step per block of K steps.

    Args:
        model: the per-step model.

    Returns:
        An :class:`Interval` (a :class:`MixedLinearInterval` for a mixed-linear model), whose
        controls are blocks (J, K, ...) from :func:`interval_data`.
    """
    return MixedLinearInterval(model) if isinstance(model, MixedLinearSSM) else Interval(model)


def interval_noise(model: StateSpaceModel, refs: Array, blocks: Any, jacobian: bool = False) -> IntervalInputs:
    """Fix each interval's process noise along a reference path (the additive-noise model
    evaluated on the reference rather than at each particle).

    Args:
        model: the per-step model.
        refs: (J, nx) the reference state at the start of each of the J blocks (e.g. the prior
            mean, then an EKF's filtered means at the fixes).
        blocks: the blocked controls (J, K, ...).
        jacobian: also keep each interval's tangent Jacobian F (J, n, n) along the reference,
            which a :class:`MixedLinearInterval` uses for its split (the Rao-Blackwellized
            filters' fast path; see :meth:`MixedLinearInterval.linear_parts`).

    Returns:
        :class:`IntervalInputs`: the controls for the interval model with Q (J, n, n) (and F)
        attached.
    """
    return _interval_noise(model, refs, blocks, jacobian)


# Compiled (once per model structure and shapes): run eagerly, the batched scan would trace and
# compile on every call.
@eqx.filter_jit
def _interval_noise(model: StateSpaceModel, refs: Array, blocks: Any, jacobian: bool) -> IntervalInputs:
    _, F, Q = jax.vmap(lambda x, u: propagate(model, x, u))(refs, blocks)
    return IntervalInputs(blocks, Q, F if jacobian else None)


def interval_data(K: int, ys: Array, us: Any, mask: Array):
    """Per-step data as blocks of K steps, for an :func:`interval` model.

    Args:
        K: steps per block (dividing T).
        ys: (T, m) measurements.
        us: per-step controls (leaves (T, ...)).
        mask: (T,) or (T, m).

    Returns:
        (ys (T/K, m), us (T/K, K, ...), mask (T/K, ...)): the measurements at each block's last
        step. Raises if a measurement falls inside a block (it would be lost).
    """
    T = ys.shape[0]
    if not isinstance(K, int) or K < 1 or T % K:
        raise ValueError(f"K must be a positive integer dividing the number of steps T={T}, got {K!r}")
    m = np.asarray(mask, bool)
    inner = m.reshape((T // K, K) + m.shape[1:])[:, :-1]
    if inner.any():
        raise ValueError("mask has measurements inside a block; choose K so that fixes fall at block ends")
    return ys[K - 1::K], blocks_of(K, us), jnp.asarray(m[K - 1::K])


def blocks_of(K: int, us: Any) -> Any:
    """Per-step controls (T, ...) as blocks (T/K, K, ...) (no checks; see :func:`interval_data`)."""
    return jax.tree_util.tree_map(lambda a: a.reshape((a.shape[0] // K, K) + a.shape[1:]), us)
