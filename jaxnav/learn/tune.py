"""``tune``: minimize a differentiable loss over a parameter pytree with optax."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Any, Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm  # text bars on stderr (tqdm.auto wants ipywidgets in notebooks)

if TYPE_CHECKING:
    import optax


class TuneResult(eqx.Module):
    """params: the fitted (raw) parameters; loss: (steps + 1,) loss history, the first entry at
    the start values and the last at the fitted ones; best_loss: the minimum over the history,
    reached at the returned params."""

    params: Any
    loss: np.ndarray
    best_loss: float


def tune(loss: Callable, params: Any, optimizer: optax.GradientTransformation | None = None, steps: int = 200,
         progress: bool = True) -> TuneResult:
    """Minimize ``loss(params) -> ()`` by ``optimizer`` (default ``optax.adam(0.05)``) for
    ``steps`` gradient steps; return the parameters of the lowest loss seen. Any optax
    optimizer works, line-search ones such as ``optax.lbfgs()`` included.

    ``loss`` must be differentiable end to end, e.g. the negative log-likelihood of an ``ekf``
    or ``ukf`` (no truth needed) or, in simulation, an error against the truth, written over
    unconstrained parameters (:mod:`jaxnav.learn.parameters`). A non-finite loss or gradient
    stops the descent with a clear error instead of corrupting the parameters.
    """
    import optax  # imported when used: it adds a fraction of a second to every `import jaxnav`

    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 0:
        raise ValueError(f"steps must be a non-negative integer, got {steps!r}")
    # Line-search optimizers (optax.lbfgs, optax.scale_by_zoom_linesearch) need the value, the
    # gradient and the loss itself; the others accept these extra arguments and ignore them.
    opt = optax.with_extra_args_support(optax.adam(0.05) if optimizer is None else optimizer)
    params = jax.tree.map(jnp.asarray, params)  # Python floats too (lbfgs' memory needs shapes)

    @jax.jit
    def step(params, state):
        value, grad = jax.value_and_grad(loss)(params)
        updates, state = opt.update(grad, state, params, value=value, grad=grad, value_fn=loss)
        finite = jnp.isfinite(value) & jnp.all(jnp.array([jnp.all(jnp.isfinite(g)) for g in jax.tree.leaves(grad)]))
        return optax.apply_updates(params, updates), state, value, finite

    # An optimizer's initial state can hold weakly typed scalars that its update returns strongly
    # typed (lbfgs' line-search info): cast them to the update's types, or the second step compiles
    # the whole program again.
    state = opt.init(params)
    types = jax.eval_shape(step, params, state)[1]
    state = jax.tree.map(lambda leaf, t: jnp.asarray(leaf).astype(t.dtype), state, types)

    history, best, best_params = [], np.inf, params
    for _ in tqdm(range(steps), desc="tuning", disable=not progress, file=sys.stderr):
        new, state, value, finite = step(params, state)
        if not bool(finite):
            raise FloatingPointError(f"loss or gradient is not finite at step {len(history)} (loss {float(value)})")
        history.append(float(value))
        if history[-1] < best:
            best, best_params = history[-1], params
        params = new
    final = float(jax.jit(loss)(params))
    history.append(final)
    if final < best:
        best, best_params = final, params
    return TuneResult(best_params, np.asarray(history), best)
