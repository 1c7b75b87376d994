"""Shape-annotated array types of the public signatures (jaxtyping; documentation, not checked
at run time). Axis names: T steps (or stored steps), m measurement size, nx state size, n its
tangent size, N particles."""

from __future__ import annotations

import jax
from jaxtyping import Bool, Float

Array = jax.Array
Measurements = Float[Array, "T m"]
Mask = Bool[Array, "T"] | Bool[Array, "T m"]
Key = jax.Array  # one PRNG key: a typed key () or a raw uint32 key (2,)
