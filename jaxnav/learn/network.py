"""A small feed-forward network and least-squares fitting by Levenberg-Marquardt (report §2.3.1).

The report's NN-aided filters learn the map from platform dynamics to the filter's innovations
with a feed-forward network of sigmoid layers trained by Levenberg-Marquardt. :class:`Network`
is that network as an equinox module; :func:`least_squares` fits any parameter pytree to a
residual function, by optimistix's Levenberg-Marquardt (the default) or by any optax optimizer
on the mean squared residual; :func:`fit_network` fits a network to (inputs, targets) pairs.
All three are pure and jit: the NN-aided filters train inside their scan.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable

import equinox as eqx
import numpy as np
import jax
import jax.numpy as jnp
from jax import lax

from ..core.types import Array

if TYPE_CHECKING:
    import optax


class Network(eqx.Module):
    """inputs → hidden layers of ``widths`` with ``activation`` → a linear layer of ``outputs``.

    The default is the report's: 9 inputs (ΔvN, ΔvE, ΔvD between updates, roll, pitch, heading
    and their changes), hidden layers of 16 and 24 sigmoid units, and a linear output. The
    report's third layer has 15 linear units, which cannot be the output for a 3-D innovation;
    jaxnav reads it as the output layer and gives it the innovation's size (``outputs``).
    slope: the sigmoid's slope a (report eq 25, f(x) = 1 / (1 + e^(−a x))): each hidden layer
    applies ``activation(slope · (W x + b))`` (default 1). Parameters are in the default float
    dtype (float64 with x64 enabled).
    """

    layers: tuple
    activation: Callable = eqx.field(static=True)
    slope: float = eqx.field(static=True, default=1.0)

    def __init__(self, inputs: int = 9, outputs: int = 3, widths: tuple[int, ...] = (16, 24),
                 activation: Callable = jax.nn.sigmoid, *, key: Array, slope: float = 1.0):
        sizes = (inputs, *widths, outputs)
        bad = [s for s in sizes if isinstance(s, bool) or not isinstance(s, int) or s < 1]
        if bad:
            raise ValueError(f"inputs, widths and outputs must be positive integers, got {sizes}")
        if isinstance(slope, bool) or not isinstance(slope, (int, float)) or not np.isfinite(slope) or slope <= 0:
            raise ValueError(f"slope must be a finite number > 0 (the sigmoid's a of eq 25), got {slope!r}")
        keys = jax.random.split(key, len(sizes) - 1)
        self.layers = tuple(eqx.nn.Linear(a, b, key=k) for a, b, k in zip(sizes[:-1], sizes[1:], keys))
        self.activation = activation
        self.slope = float(slope)

    def __call__(self, x: Array) -> Array:
        """x (inputs,) → (outputs,)."""
        for layer in self.layers[:-1]:
            x = self.activation(self.slope * layer(x))
        return self.layers[-1](x)


class Fit(eqx.Module):
    """What :func:`least_squares` returns: params (the fitted pytree), loss () the mean squared
    residual there, steps () iterations taken, reached () whether the loss is at most the
    threshold ``tol`` (always False for tol = 0 unless the fit is exact)."""

    params: Any
    loss: Array
    steps: Array
    reached: Array


def _mean_square(r: Array, count=None) -> Array:
    return jnp.mean(jnp.square(r)) if count is None else jnp.sum(jnp.square(r)) / jnp.maximum(count, 1)


def least_squares(residuals: Callable[[Any, Any], Array], params: Any, args: Any = None, *,
                  optimizer: optax.GradientTransformation | None = None, max_steps: int = 100,
                  rtol: float = 1e-10, atol: float = 1e-10, tol: float = 0.0, count: Array | None = None) -> Fit:
    """Minimize the squared norm of ``residuals(params, args) -> (k,)`` over the inexact arrays
    of ``params`` (other leaves, such as a network's activation, are held fixed).

    Args:
        residuals: the residual function.
        params: the starting point (any pytree, e.g. a :class:`Network`).
        args: passed to ``residuals`` (traced).
        optimizer: None for Levenberg-Marquardt (``optimistix.LevenbergMarquardt`` with rtol,
            atol); or an optax optimizer, run on the mean squared residual.
        max_steps: iterations at most.
        rtol, atol: Levenberg-Marquardt's convergence tolerances on the step and the loss.
        tol: the report's "preset error threshold": no step is taken from a point whose mean
            squared residual is at most this, and an optax descent stops on reaching it (0:
            only max_steps, and LM's rtol/atol, stop the fit).
        count: the number of residuals that count in the mean (default: all of them); the
            others must be zero (e.g. empty slots of a training buffer, weighted by 0), so the
            loss and the threshold are the error over the filled ones.

    Returns:
        A :class:`Fit`. Pure and jittable (runs inside a filter's scan).
    """
    import optax  # imported when used: it adds a fraction of a second to every `import jaxnav`
    import optimistix as optx

    dynamic, static = eqx.partition(params, eqx.is_inexact_array)

    def fn(d, a):
        return residuals(eqx.combine(d, static), a)

    if optimizer is None:
        solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol)

        def solve(d):
            sol = optx.least_squares(fn, solver, d, args=args, max_steps=max_steps, throw=False)
            return sol.value, sol.stats["num_steps"].astype(jnp.int32)

        # Already within the threshold: nothing to do (the NN-aided filters call this at every fix).
        d, steps = lax.cond(_mean_square(fn(dynamic, args), count) <= tol, lambda d: (d, jnp.int32(0)), solve,
                            dynamic)
        loss = _mean_square(fn(d, args), count)
        return Fit(eqx.combine(d, static), loss, steps, loss <= tol)

    def loss_of(d):
        return _mean_square(fn(d, args), count)

    def cond(c):
        _, _, value, i = c
        return (i < max_steps) & (value > tol)

    def body(c):
        d, state, _, i = c
        value, grad = jax.value_and_grad(loss_of)(d)
        updates, state = optimizer.update(grad, state, d)
        d = optax.apply_updates(d, updates)
        return d, state, loss_of(d), i + 1

    init = (dynamic, optimizer.init(dynamic), loss_of(dynamic), jnp.int32(0))
    d, _, loss, i = lax.while_loop(cond, body, init)
    return Fit(eqx.combine(d, static), loss, i, loss <= tol)


def fit_network(network: Network, inputs: Array, targets: Array, weights: Array | None = None, *,
                optimizer: optax.GradientTransformation | None = None, max_steps: int = 100,
                tol: float = 0.0) -> Fit:
    """Fit ``network`` to pairs: inputs (N, d), targets (N, k), optional weights (N, k) (0 drops
    a component: an empty buffer slot, an unobserved innovation component). Levenberg-Marquardt
    by default, else ``optimizer`` (see :func:`least_squares`). The loss, and the threshold
    ``tol`` it is compared with, is the weighted mean squared error over the components that
    count (Σ w r² / Σ w for 0/1 weights), not over empty slots."""
    w = jnp.ones_like(targets) if weights is None else weights

    def residuals(net, a):
        X, Y, W = a
        return (jnp.sqrt(W) * (jax.vmap(net)(X) - Y)).ravel()

    return least_squares(residuals, network, (inputs, targets, w), optimizer=optimizer, max_steps=max_steps, tol=tol,
                         count=jnp.sum(w))
