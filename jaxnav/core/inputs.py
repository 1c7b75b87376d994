"""Checks on what callers pass, done before tracing so errors name the argument.

Value checks (finiteness, symmetry) need concrete arrays; under a caller's ``jit``/``vmap``
the inputs are tracers and only shapes are checked.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .gaussian import Gaussian
from .model import StateSpaceModel

Array = jax.Array


def concrete(x) -> np.ndarray | None:
    """The value of x as NumPy, or None if x is a tracer (inside jit/vmap/grad)."""
    if isinstance(x, jax.core.Tracer):
        return None
    return np.asarray(x)


def _bad_steps(bad: np.ndarray) -> str:
    idx = np.flatnonzero(bad)
    more = f" and {idx.size - 5} more" if idx.size > 5 else ""
    return ", ".join(str(i) for i in idx[:5]) + more


def check_prior(model: StateSpaceModel, prior: Gaussian) -> None:
    if not isinstance(prior, Gaussian):
        raise TypeError(f"prior must be a jaxnav.Gaussian, got {type(prior).__name__}")
    if prior.mean.ndim != 1:
        raise ValueError(f"prior.mean must have shape (nx,), got {prior.mean.shape}")
    n = model.tangent_dim(prior.mean)
    if prior.cov.shape != (n, n):
        raise ValueError(f"prior.cov must have shape ({n}, {n}) for this model, got {prior.cov.shape}")
    for name, x in (("prior.mean", prior.mean), ("prior.cov", prior.cov)):
        v = concrete(x)
        if v is not None and not np.all(np.isfinite(v)):
            raise ValueError(f"{name} contains non-finite values")
    P = concrete(prior.cov)
    if P is not None:
        if not np.allclose(P, P.T, rtol=1e-6, atol=1e-12 * max(1.0, np.abs(P).max())):
            raise ValueError("prior.cov is not symmetric")
        if np.any(np.diag(P) < 0):
            raise ValueError("prior.cov has negative diagonal entries")


def check_controls(us, T: int) -> None:
    """us: None or a pytree whose leaves all have leading axis T and finite values."""
    for leaf in jax.tree_util.tree_leaves(us):
        if jnp.ndim(leaf) == 0 or jnp.shape(leaf)[0] != T:
            raise ValueError(f"every leaf of us must have leading axis T={T} (the number of steps), got shape {jnp.shape(leaf)}")
        v = concrete(leaf)
        if v is not None and np.issubdtype(v.dtype, np.number) and not np.all(np.isfinite(v)):
            bad = ~np.isfinite(v).reshape(T, -1).all(axis=1)
            raise ValueError(f"us contains non-finite values at steps {_bad_steps(bad)}")


def check_sequence(
    model: StateSpaceModel, prior: Gaussian, ys, us, mask
) -> tuple[Array, Any, Array]:
    """Validate (ys, us, mask); return ys with unobserved entries zeroed, us, and the mask
    as (T, m) bool. ys: (T, m); us: None or a pytree whose leaves have leading axis T;
    mask: None (all observed), (T,) per step, or (T, m) per component."""
    ys = jnp.asarray(ys)
    if ys.ndim != 2:
        raise ValueError(f"ys must have shape (T, m), got {ys.shape}")
    T, m = ys.shape
    if T == 0:
        raise ValueError("ys is empty: need at least one time step")
    if not jnp.issubdtype(ys.dtype, jnp.floating):
        ys = ys.astype(prior.mean.dtype)
    check_controls(us, T)
    u0 = None if us is None else jax.tree_util.tree_map(lambda a: a[0], us)
    y_shape = jax.eval_shape(model.observation, prior.mean, u0).shape
    if y_shape != (m,):
        raise ValueError(f"ys has {m} components per step but the model's observation returns shape {y_shape}")
    if mask is None:
        mask = jnp.ones((T, m), bool)
    else:
        mask = jnp.asarray(mask)
        if mask.dtype != bool:
            raise TypeError(f"mask must be boolean, got dtype {mask.dtype}")
        if mask.shape == (T,):
            mask = jnp.broadcast_to(mask[:, None], (T, m))
        elif mask.shape != (T, m):
            raise ValueError(f"mask must have shape (T,)=({T},) or (T, m)=({T}, {m}), got {mask.shape}")
    yv, mv = concrete(ys), concrete(mask)
    if yv is not None and mv is not None:
        bad = (~np.isfinite(yv) & mv).any(axis=1)
        if bad.any():
            raise ValueError(
                f"ys is non-finite where mask marks it observed, at steps {_bad_steps(bad)}; "
                "mark missing measurements False in mask (NaN is fine there)"
            )
    # Zero the unobserved entries so a NaN placeholder cannot leak into values or gradients.
    ys = jnp.where(mask, ys, 0.0)
    return ys, us, mask


def check_save_every(save_every, T: int) -> None:
    if not isinstance(save_every, int) or save_every < 1 or T % save_every:
        raise ValueError(f"save_every={save_every} must be a positive integer dividing T={T}")
