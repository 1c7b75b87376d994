"""Intermediates worth storing, not recomputing, when a filter step is differentiated.

Reverse mode rematerializes each filter step (:mod:`jaxnav.filters.saving`): the reverse pass
recomputes the step's intermediates from its carry. XLA then fuses that recomputation into the
reverse kernels, where a transcendental value used by several of them is recomputed in each.
A model marks such a small, costly value with :func:`keep`; the step's checkpoint policy stores
it once per step of a block instead (the rotation-vector exp and log of the INS: −12 % on the
UKF prediction's gradient). Outside a differentiated filter ``keep`` is the identity.
"""

from __future__ import annotations

import jax
from jax.ad_checkpoint import checkpoint_name

NAME = "jaxnav.keep"
POLICY = jax.checkpoint_policies.save_only_these_names(NAME)


def keep(x: jax.Array) -> jax.Array:
    """x, marked to be stored by a filter step's reverse pass."""
    return checkpoint_name(x, NAME)
