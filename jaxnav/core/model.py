"""State-space models: what a filter needs to know about the system.

A model states its dynamics once; every filter uses the same functions. The EKF differentiates
them (``jax.jacfwd``), the UKF pushes sigma points through them, particle filters sample them.

Time convention (all filters): for k = 1..T, predict x_k from x_{k-1} with ``us[k-1]``, then
update with ``ys[k-1]``. ``u`` is ``None`` when the caller passes no controls.
"""

from __future__ import annotations

import abc
import math
from typing import Any, Callable

import equinox as eqx
import jax
import jax.numpy as jnp

from .linalg import cholesky, solve_lower

Array = jax.Array


class StateSpaceModel(eqx.Module):
    """Abstract model with additive Gaussian noise:

        x_k = transition(x_{k-1}, u) ⊕ w,   w ~ N(0, transition_cov(x_{k-1}, u))
        y_k = observation(x_k, u) + v,      v ~ N(0, observation_cov(x_k, u))

    ``⊕`` is :meth:`retract`; covariances live in the tangent space of dimension
    :meth:`tangent_dim`. Euclidean models keep the defaults (``x + dx`` and ``x2 - x``).
    A model with a manifold state (a unit quaternion, say) overrides :meth:`retract`,
    :meth:`local` and :meth:`tangent_dim`, and sets ``euclidean = False``.
    """

    euclidean = True  # class attribute: False for models that override retract/local

    @abc.abstractmethod
    def transition(self, x: Array, u: Any) -> Array:
        """Mean of x_k given x_{k-1} = x (nx,) and the control u."""

    @abc.abstractmethod
    def transition_cov(self, x: Array, u: Any) -> Array:
        """Process noise covariance (n, n) for the step from x."""

    @abc.abstractmethod
    def observation(self, x: Array, u: Any) -> Array:
        """Mean of y_k (m,) given x_k = x."""

    @abc.abstractmethod
    def observation_cov(self, x: Array, u: Any) -> Array:
        """Measurement noise covariance (m, m)."""

    def retract(self, x: Array, dx: Array) -> Array:
        """x ⊕ dx: move x (nx,) by the tangent vector dx (n,)."""
        return x + dx

    def local(self, x: Array, x2: Array) -> Array:
        """x2 ⊖ x: the tangent vector (n,) at x that reaches x2; inverse of retract."""
        return x2 - x

    def transition_points(self, x: Array, dx: Array, u: Any, center: bool) -> tuple[Array, Array]:
        """The transition of sigma points x ⊕ dx_i (dx: (N, n) tangent offsets): a reference
        state ref (nx,) and each point's deviation local(ref, f(x ⊕ dx_i)) (N, n). ref is
        f(x ⊕ dx_0) when ``center`` (dx_0 = 0: the rule's centre), else f(x).

        Models whose stored states are large absolute numbers (a latitude in radians) override
        this to form the deviations without that rounding: a small-α rule weights them by
        ~1/α², so an ulp of the absolute value would otherwise enter the mean."""
        X = jax.vmap(self.retract)(_rows(x, dx.shape[0]), dx)
        Y = jax.vmap(self.transition, in_axes=(0, None))(X, u)
        ref = Y[0] if center else self.transition(x, u)
        return ref, jax.vmap(self.local)(_rows(ref, Y.shape[0]), Y)

    def combine(self, us: Any) -> Any:
        """One step's controls standing for a block of steps' ``us`` (leading axis K), for a
        covariance propagated once per block (:class:`~jaxnav.core.held.BlockExtended`). Models
        that support it override this."""
        raise NotImplementedError(f"{type(self).__name__} cannot combine a block of controls into one step")

    def tangent_dim(self, x: Array) -> int:
        """n, the dimension of the tangent space (and of the covariance) at x."""
        return x.shape[-1]

    # What particle filters need. The defaults follow the additive Gaussian noise above; a
    # model with other noise overrides them (the Gaussian filters keep using the moments).

    def sample_transition(self, key: Array, x: Array, u: Any) -> Array:
        """A draw of x_k given x_{k-1} = x: :meth:`transition_from_noise` of standard normals."""
        return self.transition_from_noise(x, u, jax.random.normal(key, (self.tangent_dim(x),), x.dtype))

    def transition_from_noise(self, x: Array, u: Any, eps: Array) -> Array:
        """x_k as a function of x_{k-1} = x and standard normal noise eps (n,): by default
        transition(x, u) ⊕ L eps with L Lᵀ = transition_cov. Particle filters draw eps for all
        particles in one call; a model with non-Gaussian process noise overrides this (for
        instance mapping eps through the normal CDF to another law)."""
        L = cholesky(self.transition_cov(x, u))
        return self.retract(self.transition(x, u), L @ eps)

    def transition_log_prob(self, x2: Array, x: Array, u: Any) -> Array:
        """log p(x_k = x2 | x_{k-1} = x), density in the tangent space at transition(x, u)."""
        return gaussian_log_pdf(self.local(self.transition(x, u), x2), self.transition_cov(x, u))

    def observation_log_prob(self, y: Array, x: Array, u: Any, observed: Array) -> Array:
        """log p(y_obs | x_k = x) of the components where ``observed`` (m,) is True."""
        r = jnp.where(observed, y - self.observation(x, u), 0.0)
        R = self.observation_cov(x, u)
        both = observed[:, None] & observed[None, :]
        return gaussian_log_pdf(r, jnp.where(both, R, jnp.eye(R.shape[-1], dtype=R.dtype)), jnp.sum(observed))


class Wrapped(StateSpaceModel):
    """A model built on another (``model``): the dynamics, measurement and geometry are the
    inner model's until a subclass overrides them. The sampling and density methods are the
    additive-Gaussian defaults over this model's own moments, so a subclass that changes the
    moments (an interval of steps, adapted noise) changes them too."""

    model: StateSpaceModel

    @property
    def euclidean(self):
        return self.model.euclidean

    def transition(self, x, u):
        return self.model.transition(x, u)

    def transition_cov(self, x, u):
        return self.model.transition_cov(x, u)

    def observation(self, x, u):
        return self.model.observation(x, u)

    def observation_cov(self, x, u):
        return self.model.observation_cov(x, u)

    def retract(self, x, dx):
        return self.model.retract(x, dx)

    def local(self, x, x2):
        return self.model.local(x, x2)

    def tangent_dim(self, x):
        return self.model.tangent_dim(x)

    # The inner model's sigma-point form holds only while this wrapper keeps its dynamics and
    # geometry; a subclass that changes either gets the generic form.
    def transition_points(self, x, dx, u, center):
        if _keeps(self, "transition", "retract", "local"):
            return self.model.transition_points(x, dx, u, center)
        return super().transition_points(x, dx, u, center)


def _keeps(model: Wrapped, *names: str) -> bool:
    return all(getattr(type(model), n) is getattr(Wrapped, n) for n in names)


def _rows(x: Array, n: int) -> Array:
    """x (d,) repeated as n rows. Broadcasting the whole vector before a vmap, rather than
    passing it unbatched, makes its reverse-mode cotangent one sum over the rows instead of
    one per piece the mapped function slices out of it (a manifold state's fields)."""
    return jnp.broadcast_to(x, (n,) + x.shape)


def gaussian_log_pdf(r: Array, cov: Array, dim: Array | None = None) -> Array:
    """log N(r; 0, cov) for r (n,); ``dim`` overrides n in the normalizing constant (for
    components padded with unit variance and zero residual)."""
    L = cholesky(cov)
    # r through L⁻¹ as a product: under vmap over particles with a shared covariance the
    # inverse is formed once and the batch is one matrix product, not N triangular solves.
    w = solve_lower(L, jnp.eye(L.shape[-1], dtype=L.dtype)) @ r
    d = r.shape[-1] if dim is None else dim
    return -0.5 * (w @ w + d * math.log(2 * math.pi)) - jnp.sum(jnp.log(jnp.diagonal(L)))


def _call(fn: Callable, x: Array, u: Any) -> Array:
    return fn(x) if u is None else fn(x, u)


class GaussianSSM(StateSpaceModel):
    """Euclidean model with additive noise and constant covariances.

    f: ``f(x, u) -> x`` (or ``f(x)`` when filters get no controls ``us``).
    h: ``h(x) -> y``.
    Q: (n, n) process noise covariance. R: (m, m) measurement noise covariance.

    ``f`` and ``h`` are static fields: the model's array leaves are just ``Q`` and ``R``, so
    ``jax.grad``, ``jax.vmap`` and ``jax.jit`` take the model itself as an argument. A model
    with learnable parameters inside its dynamics subclasses :class:`StateSpaceModel` instead
    and keeps the parameters as array fields.
    """

    f: Callable = eqx.field(static=True)
    h: Callable = eqx.field(static=True)
    Q: Array = eqx.field(converter=jnp.asarray)
    R: Array = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        for name in ("Q", "R"):
            M = getattr(self, name)
            if M.ndim != 2 or M.shape[0] != M.shape[1]:
                raise ValueError(f"GaussianSSM: {name} must be a square matrix, got shape {M.shape}")

    def transition(self, x, u):
        return _call(self.f, x, u)

    def transition_cov(self, x, u):
        return self.Q

    def observation(self, x, u):
        return self.h(x)

    def observation_cov(self, x, u):
        return self.R
