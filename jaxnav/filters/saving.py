"""A time scan that stores only every ``save_every``-th step's outputs, and whose reverse-mode
derivative keeps memory bounded.

Differentiating a long filter loop naively stores every intermediate of every step (9.4 GB
for the UKF over the 885 s meander at 50 Hz). Here each step is rematerialized (its
intermediates are recomputed from its carry when it is differentiated, so the loop stacks one
carry per step instead of every residual, which on XLA's CPU backend is also faster), and each
block of ``save_every`` steps is too, so reverse mode keeps one carry per block plus one block's
carries. Values a model marks with :func:`jaxnav.core.residuals.keep` are stored per step of
the block rather than recomputed (the block itself stores nothing but its carry, so memory stays
bounded by one block). The forward pass is unchanged.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from ..core import prebatch
from ..core.residuals import POLICY


def _remat(f, policy=None):
    return jax.checkpoint(f, prevent_cse=False, policy=policy)  # inside a scan, CSE cannot defeat the remat


def scan_saving(step, carry, xs, save_every: int):
    """``lax.scan(step, carry, xs)`` whose outputs (a dataclass pytree with a per-step
    ``log_likelihood`` field, e.g. :class:`~jaxnav.filters.gaussian.FilterStep`) are kept at
    steps save_every−1, 2·save_every−1, …: each block of save_every steps stores its last
    step's outputs, with ``log_likelihood`` the sum over the block. The leading axis of xs must
    be a multiple of save_every."""
    if save_every == 1:
        return prebatch.scan(_remat(step, POLICY), carry, xs)

    def block(carry, inputs):
        # The block's last outputs ride in the carry: nothing per step is stacked but the
        # log-likelihoods. Their zeros need the outputs' shapes, so the step is traced once
        # here and its program replayed in the scan (tracing it twice doubled the trace time).
        replay, shapes, _ = prebatch.traced_once(step, carry, jax.tree_util.tree_map(lambda a: a[0], inputs))
        zeros = jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), shapes[1])

        def inner(state, x):
            carry, outs = replay(state[0], x)
            return (carry, outs), outs.log_likelihood

        (carry, last), ll = prebatch.scan(_remat(inner, POLICY), (carry, zeros), inputs)
        return carry, dataclasses.replace(last, log_likelihood=ll.sum())

    xs = jax.tree_util.tree_map(lambda a: a.reshape((a.shape[0] // save_every, save_every) + a.shape[1:]), xs)
    return prebatch.scan(_remat(block), carry, xs)
