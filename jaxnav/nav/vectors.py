"""3-vector helpers written for cheap reverse-mode derivatives."""

from __future__ import annotations

import jax
import jax.numpy as jnp

Array = jax.Array


def components(v: Array) -> list[Array]:
    """The entries of v along its last axis, each without that axis.

    One ``split``, whose derivative is one concatenation: indexing v[..., i] entry by entry
    would differentiate into a zero-padded copy of v per entry, summed, which dominates the
    reverse pass of a filter pushing sigma points through the strapdown step.
    """
    return [jnp.squeeze(c, -1) for c in jnp.split(v, v.shape[-1], axis=-1)]


def cross(a: Array, b: Array) -> Array:
    """a × b over the last axis (3,), broadcasting; as ``jnp.cross`` but split, not indexed
    (see :func:`components`)."""
    a0, a1, a2 = components(a)
    b0, b1, b2 = components(b)
    return jnp.stack(jnp.broadcast_arrays(a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)
