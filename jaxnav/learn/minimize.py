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
             ftol: float = 2.2e-9, bounds: tuple[Any, Any] | None = None, progress: bool = False,
             value_and_grad: Callable | None = None) -> Minimum:
    """Minimize ``loss(params) -> ()`` from ``params`` (a pytree of float arrays) by L-BFGS-B
    with at most ``steps`` iterations; stop when the largest (projected) gradient component is
    below ``gtol`` or the loss's relative decrease per iteration below ``ftol``. ``bounds``:
    (lower, upper), pytrees like ``params`` (±inf for none): a box the search stays in, e.g. to
    keep a quasi-Newton step in a flat direction from leaping where the loss overflows. A
    non-finite loss or gradient stops it with a clear error naming the point. ``progress``: a bar
    counting the evaluations. ``value_and_grad``: an earlier :class:`Minimum`'s of this same
    loss, to restart from elsewhere without compiling again."""
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    for name, tol in (("gtol", gtol), ("ftol", ftol)):
        if not (np.isfinite(tol) and tol >= 0):
            raise ValueError(f"{name} must be finite and non-negative, got {tol!r}")
    import scipy.optimize  # imported when used: it adds a fraction of a second to every `import jaxnav`

    flat0, unravel = ravel_pytree(jax.tree.map(jnp.asarray, params))
    box = None
    if bounds is not None:
        lo, hi = (np.asarray(ravel_pytree(jax.tree.map(jnp.asarray, b))[0], np.float64) for b in bounds)
        if lo.shape != flat0.shape or hi.shape != flat0.shape or np.any(np.isnan(lo) | np.isnan(hi)) or np.any(lo > hi):
            raise ValueError(f"bounds must be (lower, upper) like params with lower <= upper, got {bounds!r}")
        if np.any((np.asarray(flat0) < lo) | (np.asarray(flat0) > hi)):
            raise ValueError("params must lie within bounds")
        box = scipy.optimize.Bounds(lo, hi)
    vg = value_and_grad or jax.jit(jax.value_and_grad(lambda flat: loss(unravel(flat))))
    history: list[float] = []
    best: list = [np.inf, np.asarray(flat0), None]  # loss, point, gradient
    bar = tqdm(desc="tuning (evaluations)", disable=not progress, file=sys.stderr)

    def evaluate(x: np.ndarray) -> tuple[float, np.ndarray]:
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
        res = scipy.optimize.minimize(evaluate, np.asarray(flat0, np.float64), jac=True, method="L-BFGS-B",
                                      bounds=box, options={"maxiter": steps, "gtol": gtol, "ftol": ftol})
    finally:
        bar.close()
    x, grad = best[1], best[2]
    lo, hi = (box.lb, box.ub) if box is not None else (-np.inf, np.inf)
    at_bound = (x <= lo) | (x >= hi)
    # at a bound, only the gradient pointing back into the box counts (L-BFGS-B's projected one)
    held = ((x <= lo) & (grad > 0)) | ((x >= hi) & (grad < 0))
    return Minimum(unravel(jnp.asarray(x, flat0.dtype)), np.asarray(history), best[0],
                   float(np.max(np.abs(np.where(held, 0.0, grad)), initial=0.0)), int(res.nit), bool(res.success),
                   str(res.message), at_bound, vg)


def curvature_errors(fit: Minimum, scale: float = 1.0, h: float = 1e-3) -> np.ndarray:
    """(p,) standard errors of a flat fit from the curvature of ``scale`` × its loss (e.g. the
    number of observations, for a loss per observation that is −log p over them): central
    differences (step ``h``) of the exact gradient, by the fit's own compiled program. NaN for
    a parameter on a bound or where the curvature is not positive definite."""
    theta, free = np.asarray(fit.params, np.float64), ~fit.at_bound
    grad = lambda th: np.asarray(fit.value_and_grad(jnp.asarray(th))[1], np.float64)  # noqa: E731
    H = np.stack([(grad(theta + h * e) - grad(theta - h * e)) / (2 * h) for e in np.eye(theta.size)])
    H = (0.5 * (H + H.T) * scale)[np.ix_(free, free)]
    se = np.full(theta.size, np.nan)
    try:
        d = np.diagonal(np.linalg.inv(H))
        se[free] = np.sqrt(np.where(d > 0, d, np.nan))
    except np.linalg.LinAlgError:
        pass
    return se


@dataclass(frozen=True)
class Escaped:
    """fit: the last search's :class:`Minimum`; se: its :func:`curvature_errors`; escapes:
    (index, factor, gain in scale × loss) of each restart; loss: every evaluation's loss in
    order (searches and probes); steps: the searches' iterations together."""

    fit: Minimum
    se: np.ndarray
    escapes: list
    loss: list
    steps: int


def escape_plateaus(loss: Callable[[jax.Array], jax.Array], fit: Minimum, scale: float = 1.0,
                    factors: tuple[float, ...] = (1e-3, 1e-2, 0.1, 10.0, 1e2, 1e3), gain: float = 0.5,
                    rounds: int = 2, undetermined: float = 1.0, **search) -> Escaped:
    """Leave plateaus a stationary point of a log-parameter fit can sit on. ``fit``: a
    :func:`minimize` of ``loss`` over a flat vector of logarithms (of variances, say): a
    variance too small to matter has no gradient in its logarithm, and the loss may fall again
    orders of magnitude away. Each parameter whose standard error (:func:`curvature_errors` of
    ``scale`` × loss) exceeds ``undetermined`` or is not defined is tried at ``factors`` times
    its value (those inside ``search``'s bounds); the search restarts from the best probe if it
    lowers scale × loss by ``gain`` or more (for −log p: a likelihood ratio of e^gain), at most
    ``rounds`` times. ``search``: :func:`minimize`'s keywords (steps, gtol, bounds, ...)."""
    if not isinstance(rounds, int) or isinstance(rounds, bool) or rounds < 0:
        raise ValueError(f"rounds must be a non-negative integer, got {rounds!r}")
    for name, v in (("scale", scale), ("gain", gain), ("undetermined", undetermined)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and positive, got {v!r}")
    if not all(np.isfinite(f) and f > 0 for f in factors):
        raise ValueError(f"factors must be finite and positive, got {factors!r}")
    lo, hi = (np.asarray(b, np.float64) for b in search.get("bounds", (-np.inf, np.inf)))
    dtype = jnp.asarray(fit.params).dtype
    history, escapes, steps = list(fit.loss), [], fit.steps
    for _ in range(rounds + 1):
        se = curvature_errors(fit, scale)
        if len(escapes) == rounds:
            break
        theta = np.asarray(fit.params, np.float64)
        probes = [(i, f, theta + np.log(f) * np.eye(theta.size)[i])
                  for i in np.flatnonzero(~(se <= undetermined)) for f in factors]
        probes = [(i, f, th) for i, f, th in probes if np.all((lo <= th) & (th <= hi))]
        values = [float(fit.value_and_grad(jnp.asarray(th, dtype))[0]) for *_, th in probes]
        history += values
        if not values or scale * (fit.best_loss - min(values)) < gain:
            break
        i, f, th = probes[int(np.argmin(values))]
        escapes.append((int(i), f, scale * (fit.best_loss - min(values))))
        fit = minimize(loss, jnp.asarray(th), value_and_grad=fit.value_and_grad, **search)
        history += list(fit.loss)
        steps += fit.steps
    return Escaped(fit, se, escapes, history, steps)
