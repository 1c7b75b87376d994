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
    component there (projected: at a bound, only a component pointing into the box); steps:
    L-BFGS-B iterations; converged: whether it stopped on ``gtol`` or on the loss's relative
    progress (``ftol``) rather than on ``steps``; message: scipy's reason; at_bound: (p,) which
    flattened parameters ended on a bound; value_and_grad: the compiled
    ``flat (p,) -> (loss, gradient (p,))`` it used, in ``jax.flatten_util.ravel_pytree`` order."""

    params: Any
    loss: np.ndarray
    best_loss: float
    gradient: float
    steps: int
    converged: bool
    message: str
    at_bound: np.ndarray
    value_and_grad: Callable[[jax.Array], tuple[jax.Array, jax.Array]]


def minimize(loss: Callable[[Any], jax.Array], params: Any, steps: int = 100, gtol: float = 1e-5,
             ftol: float = 2.2e-9, bounds: tuple[Any, Any] | None = None, progress: bool = False) -> Minimum:
    """Minimize ``loss(params) -> ()`` from ``params`` (a pytree of float arrays) by L-BFGS-B
    with at most ``steps`` iterations; stop when the largest (projected) gradient component is
    below ``gtol`` or the loss's relative decrease per iteration below ``ftol``. ``bounds``:
    (lower, upper), pytrees like ``params`` (±inf for none): a box the search stays in, e.g. to
    keep a quasi-Newton step in a flat direction from leaping where the loss overflows. A
    non-finite loss or gradient stops it with a clear error naming the point. ``progress``: a bar
    counting the evaluations."""
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    for name, tol in (("gtol", gtol), ("ftol", ftol)):
        if not (np.isfinite(tol) and tol >= 0):
            raise ValueError(f"{name} must be finite and non-negative, got {tol!r}")
    flat0, unravel = ravel_pytree(jax.tree.map(jnp.asarray, params))
    box = None
    if bounds is not None:
        lo, hi = (np.asarray(ravel_pytree(jax.tree.map(jnp.asarray, b))[0], np.float64) for b in bounds)
        if lo.shape != flat0.shape or hi.shape != flat0.shape or np.any(np.isnan(lo) | np.isnan(hi)) or np.any(lo > hi):
            raise ValueError(f"bounds must be (lower, upper) like params with lower <= upper, got {bounds!r}")
        if np.any((np.asarray(flat0) < lo) | (np.asarray(flat0) > hi)):
            raise ValueError("params must lie within bounds")
        box = scipy.optimize.Bounds(lo, hi)
    vg = jax.jit(jax.value_and_grad(lambda flat: loss(unravel(flat))))
    history: list[float] = []
    best: list = [np.inf, np.asarray(flat0), None]  # loss, point, gradient
    bar = tqdm(desc="tuning (evaluations)", disable=not progress, file=sys.stderr)

    def value_and_grad(x: np.ndarray) -> tuple[float, np.ndarray]:
        value, grad = vg(jnp.asarray(x, flat0.dtype))
        value, grad = float(value), np.asarray(grad, np.float64)
        if not (np.isfinite(value) and np.all(np.isfinite(grad))):
            raise FloatingPointError(f"loss or gradient is not finite at evaluation {len(history)} (loss {value}) "
                                     f"at {np.asarray(x).tolist()}")
        history.append(value)
        if value < best[0]:
            best[:] = [value, np.array(x), grad]
        bar.update()
        return value, grad

    try:
        res = scipy.optimize.minimize(value_and_grad, np.asarray(flat0, np.float64), jac=True, method="L-BFGS-B",
                                      bounds=box, options={"maxiter": steps, "gtol": gtol, "ftol": ftol})
    finally:
        bar.close()
    x, grad = best[1], best[2]
    lo, hi = (box.lb, box.ub) if box is not None else (np.full(x.shape, -np.inf), np.full(x.shape, np.inf))
    at_bound = (x <= lo) | (x >= hi)
    # at a bound, only the gradient pointing back into the box counts (L-BFGS-B's projected one)
    held = ((x <= lo) & (grad > 0)) | ((x >= hi) & (grad < 0))
    return Minimum(unravel(jnp.asarray(x, flat0.dtype)), np.asarray(history), best[0],
                   float(np.max(np.abs(np.where(held, 0.0, grad)), initial=0.0)), int(res.nit), bool(res.success),
                   str(res.message), at_bound, vg)
