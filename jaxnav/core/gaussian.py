"""A Gaussian belief: mean and covariance (in the model's tangent space)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp


class Gaussian(eqx.Module):
    """Belief N(mean, cov).

    mean: (nx,) the state as the model stores it (for a manifold state, e.g. a quaternion
        inside, nx may exceed n).
    cov: (n, n) covariance of the tangent-space error ``model.local(mean, x)``; n = nx for
        Euclidean models.
    """

    mean: jax.Array = eqx.field(converter=jnp.asarray)
    cov: jax.Array = eqx.field(converter=jnp.asarray)
