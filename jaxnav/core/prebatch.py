"""``lax.scan`` whose carry enters batched where one pass through the loop would batch it.

Under ``vmap`` JAX batches a scan's body for the carry's batched pattern, and when a step turns
an unbatched carry leaf batched (a filter's covariance shared by every Monte Carlo run, which the
first step's Jacobian at each run's own mean makes per-run), it batches the whole body again;
nested scans (a block of IMU steps in a scan over fixes) re-batch each other in every pass.

:func:`scan` traces the body once, reads off which carry leaves each step's carry depends on
(through the carry, the loop's inputs and its closed-over values, by JAX's dead-code elimination
of the body's program), and marks each initial carry leaf with those (:func:`batched_with`, an
identity with a batching rule of its own): under ``vmap`` the leaf comes out batched exactly
where the fixpoint would have made it so, and the batching rule converges in its first pass.
Outside ``vmap`` the mark is no operation, so XLA compiles the program ``lax.scan`` gives and
the values are bitwise the same. With a single trace of each filter step (:func:`traced_once`
in :func:`jaxnav.filters.saving.scan_saving`) it shortens the main job's trace
(``benchmarks/perf_compile_breakdown.py``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from jax import lax
from jax.custom_batching import custom_vmap
from jax._src.interpreters import partial_eval as pe  # dce_jaxpr: JAX's own dependence analysis
from jax.extend import core as jax_core


def traced_once(f: Callable, *args) -> tuple[Callable, Any, jax_core.ClosedJaxpr]:
    """``f`` traced once at ``args``: a function that replays its program on arguments of the same
    types (no second Python trace), the shapes of its outputs, and the program."""
    closed, shapes = jax.make_jaxpr(f, return_shape=True)(*args)
    run, out_tree = jax_core.jaxpr_as_fun(closed), jax.tree_util.tree_structure(shapes)

    def replay(*a):
        return jax.tree_util.tree_unflatten(out_tree, run(*jax.tree_util.tree_leaves(a)))

    return replay, shapes, closed


def _carry_sources(closed: jax_core.ClosedJaxpr, n_carry: int) -> list[set[int]]:
    """For each carry leaf j of a body program: the inputs (flat: its closed-over constants, the
    carry leaves, the x leaves) that leaf j depends on after any number of steps."""
    jaxpr = pe.convert_constvars_jaxpr(closed.jaxpr)
    n_const, n_out = len(closed.jaxpr.constvars), len(jaxpr.outvars)
    direct = [{i for i, used in enumerate(pe.dce_jaxpr(jaxpr, [k == j for k in range(n_out)])[1]) if used}
              for j in range(n_carry)]
    sources = [set(d) for d in direct]
    grown = True
    while grown:  # through the carry: leaf j after a step depends on what its carry inputs did before
        grown = False
        for s in sources:
            more = set().union(*(direct[i - n_const] for i in s if n_const <= i < n_const + n_carry)) - s
            s |= more
            grown |= bool(more)
    return sources


def _is_key(a) -> bool:
    return jax.dtypes.issubdtype(a.dtype, jax.dtypes.prng_key)


@custom_vmap
def _batched_with(leaf, sources):
    return leaf


@_batched_with.def_vmap
def _batched_with_rule(axis_size, in_batched, leaf, sources):
    leaf_batched, sources_batched = in_batched
    if leaf_batched or not any(jax.tree_util.tree_leaves(sources_batched)):
        return leaf, leaf_batched
    return jnp.broadcast_to(leaf, (axis_size,) + leaf.shape), True


@jax.custom_jvp
def batched_with(leaf: jax.Array, sources: tuple) -> jax.Array:
    """``leaf`` itself; under ``vmap``, batched (broadcast) when any of ``sources`` is. Outside
    ``vmap`` it is no operation at all (the program XLA sees is unchanged), and its derivative is
    the identity in ``leaf``."""
    return _batched_with(leaf, sources)


@batched_with.defjvp
def _batched_with_jvp(primals, tangents):
    return batched_with(*primals), tangents[0]


def _weak(a) -> bool:
    return jax.typeof(a).weak_type


def _tied(leaf, sources):
    sources = tuple(a for a in sources if isinstance(a, jax.core.Tracer))
    return leaf if not sources or _is_key(leaf) else batched_with(leaf, sources)


def scan(f: Callable, init, xs, length: int | None = None):
    """``lax.scan(f, init, xs, length)``, with the carry batched up front where the loop would
    batch it (see the module's docstring); the results are those of ``lax.scan``."""
    x0 = jax.tree_util.tree_map(lambda a: jax.ShapeDtypeStruct(a.shape[1:], a.dtype, weak_type=_weak(a)), xs)
    replay, _, closed = traced_once(f, init, x0)
    carry, tree = jax.tree_util.tree_flatten(init)
    promote = [_weak(c) and not o.weak_type for c, o in zip(carry, closed.out_avals)]
    if any(promote):  # as lax.scan does: a weakly typed carry that the step makes strong starts strong
        carry = [lax.convert_element_type(c, jnp.result_type(c)) if p else c for c, p in zip(carry, promote)]
        replay, _, closed = traced_once(f, jax.tree_util.tree_unflatten(tree, carry), x0)
    inputs = [*closed.consts, *carry, *jax.tree_util.tree_leaves(xs)]
    tied = [_tied(c, [inputs[i] for i in s]) for c, s in zip(carry, _carry_sources(closed, len(carry)))]
    return lax.scan(replay, jax.tree_util.tree_unflatten(tree, tied), xs, length=length)
