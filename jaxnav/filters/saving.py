"""A time scan that stores only every ``save_every``-th step's outputs."""

from __future__ import annotations

import jax
from jax import lax


def scan_saving(step, carry, xs, save_every: int):
    """``lax.scan(step, carry, xs)`` whose outputs (a tuple, the last entry a per-step
    log-likelihood) are kept at steps save_every−1, 2·save_every−1, …: each block of
    save_every steps stores its last step's outputs and the sum of its log-likelihoods.
    The leading axis of xs must be a multiple of save_every."""
    if save_every == 1:
        return lax.scan(step, carry, xs)

    def block(carry, inputs):
        carry, outs = lax.scan(step, carry, inputs)
        last = jax.tree_util.tree_map(lambda a: a[-1], outs[:-1])
        return carry, (*last, outs[-1].sum())

    xs = jax.tree_util.tree_map(lambda a: a.reshape((a.shape[0] // save_every, save_every) + a.shape[1:]), xs)
    return lax.scan(block, carry, xs)
