"""``minimize``: a few parameters, an expensive differentiable loss (a filter's likelihood over
a whole log): L-BFGS-B on the host over one compiled value-and-gradient, stopped at a
stationary point.

:func:`jaxnav.learn.tune` compiles each optax step, line search included, as one program: for a
loss whose gradient takes a minute to compile, that is two copies of the gradient in the step
(the step's own and the line search's) and more for whatever is evaluated after the fit. Here
the loss is compiled once; scipy's L-BFGS-B steers it from the host (a few floats per call, no
round-trip inside the loss), stops when the gradient or the loss's progress falls below its
tolerances instead of after a fixed count, and the same compiled program serves the caller's
gradient checks and curvature afterwards (``Minimum.value_and_grad``).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize
from jax.flatten_util import ravel_pytree
from tqdm import tqdm


@dataclass(frozen=True)
class Minimum:
    """params: at the lowest loss seen (the input's pytree); loss: the loss at every evaluation,
    the first at the start; best_loss: at ``params``; gradient: the largest absolute gradient
    component there; steps: L-BFGS-B iterations; converged: whether it stopped on ``gtol`` or
    on the loss's relative progress (``ftol``) rather than on ``steps``; message: scipy's
    reason; value_and_grad: the compiled ``flat (p,) -> (loss, gradient (p,))`` it used, in
    ``jax.flatten_util.ravel_pytree`` order."""

    params: Any
    loss: np.ndarray
    best_loss: float
    gradient: float
    steps: int
    converged: bool
    message: str
    value_and_grad: Callable[[jax.Array], tuple[jax.Array, jax.Array]]


def minimize(loss: Callable[[Any], jax.Array], params: Any, steps: int = 100, gtol: float = 1e-5,
             ftol: float = 2.2e-9, progress: bool = False) -> Minimum:
    """Minimize ``loss(params) -> ()`` from ``params`` (a pytree of float arrays) by L-BFGS-B
    with at most ``steps`` iterations; stop when the largest gradient component is below
    ``gtol`` or the loss's relative decrease per iteration below ``ftol``. A non-finite loss or
    gradient stops it with a clear error. ``progress``: a bar counting the evaluations."""
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    for name, tol in (("gtol", gtol), ("ftol", ftol)):
        if not (np.isfinite(tol) and tol >= 0):
            raise ValueError(f"{name} must be finite and non-negative, got {tol!r}")
    flat0, unravel = ravel_pytree(jax.tree.map(jnp.asarray, params))
    vg = jax.jit(jax.value_and_grad(lambda flat: loss(unravel(flat))))
    history: list[float] = []
    best: list = [np.inf, np.asarray(flat0), np.inf]  # loss, point, largest |gradient|
    bar = tqdm(desc="tuning (evaluations)", disable=not progress, file=sys.stderr)

    def value_and_grad(x: np.ndarray) -> tuple[float, np.ndarray]:
        value, grad = vg(jnp.asarray(x, flat0.dtype))
        value, grad = float(value), np.asarray(grad, np.float64)
        if not (np.isfinite(value) and np.all(np.isfinite(grad))):
            raise FloatingPointError(f"loss or gradient is not finite at evaluation {len(history)} (loss {value})")
        history.append(value)
        if value < best[0]:
            best[:] = [value, np.array(x), float(np.max(np.abs(grad), initial=0.0))]
        bar.update()
        return value, grad

    try:
        res = scipy.optimize.minimize(value_and_grad, np.asarray(flat0, np.float64), jac=True, method="L-BFGS-B",
                                      options={"maxiter": steps, "gtol": gtol, "ftol": ftol})
    finally:
        bar.close()
    return Minimum(unravel(jnp.asarray(best[1], flat0.dtype)), np.asarray(history), best[0], best[2],
                   int(res.nit), bool(res.success), str(res.message), vg)
