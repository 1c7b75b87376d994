"""Checks on what callers pass, done before tracing so errors name the argument.

Value checks (finiteness, symmetry) need concrete arrays; under a caller's ``jit``/``vmap``
the inputs are tracers and only shapes are checked.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .gaussian import Gaussian
from .model import StateSpaceModel
from .results import FilterResult

Array = jax.Array


def concrete(x) -> np.ndarray | None:
    """The value of x as NumPy, or None if x is a tracer (inside jit/vmap/grad)."""
    if isinstance(x, jax.core.Tracer):
        return None
    return np.asarray(x)


def bad_steps(bad: np.ndarray) -> str:
    idx = np.flatnonzero(bad)
    more = f" and {idx.size - 5} more" if idx.size > 5 else ""
    return ", ".join(str(i) for i in idx[:5]) + more


# Covariances must be positive semidefinite to this tolerance: the smallest eigenvalue of the
# symmetric part may be negative by at most PSD_RTOL · n · eps(dtype) · (largest |eigenvalue|),
# which admits rounding in a product like A Aᵀ and refuses a matrix that is really indefinite.
PSD_RTOL = 100.0


def check_dtype(name: str, x) -> None:
    """Refuse complex (and non-numeric) arrays: filters work on real numbers."""
    try:
        dt = jnp.result_type(x if hasattr(x, "dtype") else np.asarray(x))
    except (TypeError, ValueError) as e:
        raise TypeError(f"{name} must be a numeric array, got {type(x).__name__} ({e})") from None
    if jnp.issubdtype(dt, jnp.complexfloating):
        raise TypeError(f"{name} is complex ({dt}); filters work on real numbers: pass the real part "
                        "or stack real and imaginary parts as separate components")
    if not (jnp.issubdtype(dt, jnp.number) or dt == jnp.bool_):
        raise TypeError(f"{name} must be a numeric array, got dtype {dt}")


def check_covariance(name: str, M, shape: tuple[int, int] | None = None, definite: bool = False) -> None:
    """M (n, n): the expected shape, finite, symmetric and positive semidefinite (definite if
    asked) to the tolerance of :data:`PSD_RTOL`. Values are checked only when concrete."""
    if shape is not None and tuple(jnp.shape(M)) != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {tuple(jnp.shape(M))}")
    check_dtype(name, M)
    P = concrete(M)
    if P is None:
        return
    P = P.astype(np.result_type(P.dtype, np.float32))
    if not np.all(np.isfinite(P)):
        raise ValueError(f"{name} contains non-finite values")
    if P.size == 0:
        return
    scale = max(1.0, float(np.abs(P).max()))
    if not np.allclose(P, P.T, rtol=1e-6, atol=1e-12 * scale):
        raise ValueError(f"{name} is not symmetric (largest |P - Pᵀ| = {np.abs(P - P.T).max():.3g})")
    w = np.linalg.eigvalsh(0.5 * (P + P.T))
    tol = PSD_RTOL * P.shape[0] * np.finfo(P.dtype).eps * max(float(np.abs(w).max()), np.finfo(P.dtype).tiny)
    if w[0] < -tol:
        raise ValueError(f"{name} is not positive semidefinite: its smallest eigenvalue is {w[0]:.3g} "
                         f"(tolerance -{tol:.2g}); a covariance needs eigenvalues >= 0")
    if definite:  # on the correlation matrix, so that components of very different scales pass
        d = np.diag(P)
        c = np.linalg.eigvalsh(P / np.sqrt(np.outer(d, d))) if np.all(d > 0) else np.zeros(1)
        if c[0] <= PSD_RTOL * P.shape[0] * np.finfo(P.dtype).eps:
            raise ValueError(f"{name} must be positive definite here, but it is singular (smallest eigenvalue "
                             f"{w[0]:.3g}; of its correlation matrix {c[0]:.3g})")


def check_prior(model: StateSpaceModel, prior: Gaussian) -> None:
    """Type, shapes, dtype, finiteness and positive semidefiniteness of the prior."""
    if not isinstance(prior, Gaussian):
        raise TypeError(f"prior must be a jaxnav.Gaussian, got {type(prior).__name__}")
    check_dtype("prior.mean", prior.mean)
    if prior.mean.ndim != 1:
        raise ValueError(f"prior.mean must have shape (nx,), got {prior.mean.shape}")
    v = concrete(prior.mean)
    if v is not None and not np.all(np.isfinite(v)):
        raise ValueError("prior.mean contains non-finite values")
    n = model.tangent_dim(prior.mean)
    check_covariance("prior.cov", prior.cov, (n, n))


def floating(*xs) -> Any:
    """The widest floating dtype among xs (integers and bools count as the default float)."""
    dts = [jnp.result_type(x) for x in xs]
    dts = [d if jnp.issubdtype(d, jnp.floating) else jnp.result_type(float) for d in dts]
    return jnp.result_type(*dts)


def _evaluate(model: StateSpaceModel, x, u0, fn: str):
    """eval_shape of ``model.fn(x, u0)`` with an error that says which function failed on what.
    The shapes depend only on the abstract values, so they are kept per abstract signature: a
    study that runs two filters on one model (or a test file that runs many) traces each model
    function once for this check instead of once per call (tracing the INS step takes ~0.5 s)."""
    leaves, tree = jax.tree_util.tree_flatten((model, x, u0))
    try:
        key = (fn, tree, tuple(jax.typeof(leaf) for leaf in leaves), jax.config.jax_enable_x64)
        hash(key)
    except TypeError:  # a leaf without an abstract value, or a static field that cannot be hashed
        return _evaluate_now(model, x, u0, fn)
    if key not in _SHAPES:
        if len(_SHAPES) >= 512:
            _SHAPES.clear()
        _SHAPES[key] = _evaluate_now(model, x, u0, fn)
    return _SHAPES[key]


_SHAPES: dict = {}  # abstract signature -> the model function's output shape


def _evaluate_now(model, x, u0, fn: str):
    try:
        return jax.eval_shape(getattr(model, fn), x, u0)
    except Exception as e:  # a model's own error: say where it came from
        raise ValueError(f"model.{fn} failed on prior.mean of shape {tuple(jnp.shape(x))} (is the prior the "
                         f"model's state, with the controls' layout it expects?): {type(e).__name__}: {e}") from e


def check_model(model: StateSpaceModel, prior: Gaussian, u0, m: int, definite_q: bool = False) -> Any:
    """The model's four functions at (prior.mean, u0): output shapes, and when everything is
    concrete the noise covariances' values (finite, symmetric, PSD; Q definite if asked). Q and
    R are checked at the prior mean only: loss of definiteness later in a run shows in the
    run's health check (:mod:`jaxnav.core.health`). Returns the moments' common dtype."""
    x = prior.mean
    n = prior.cov.shape[-1]
    shapes = {fn: _evaluate(model, x, u0, fn) for fn in ("transition", "transition_cov", "observation",
                                                          "observation_cov")}
    expect = {"transition": x.shape, "transition_cov": (n, n), "observation": (m,), "observation_cov": (m, m)}
    what = {"transition": "the state prior.mean", "transition_cov": "the process noise Q (n, n)",
            "observation": "one row of ys", "observation_cov": "the measurement noise R (m, m)"}
    for fn, s in shapes.items():
        if fn == "observation" and s.shape != (m,):
            raise ValueError(f"ys has {m} components per step but the model's observation returns shape {s.shape}")
        if s.shape != tuple(expect[fn]):
            raise ValueError(f"model.{fn} returns shape {s.shape} but must match {what[fn]}: {tuple(expect[fn])}")
        check_dtype(f"model.{fn}", s)
    leaves = jax.tree_util.tree_leaves((model, x, u0))
    if all(concrete(a) is not None for a in leaves if isinstance(a, jax.Array)):
        Q, R = _noise_at(model, x, u0)
        check_covariance("model.transition_cov (Q) at prior.mean" + (
            " (this filter's weight evaluates the transition density, which needs a non-singular Q)"
            if definite_q else ""), Q, (n, n), definite=definite_q)
        check_covariance("model.observation_cov (R) at prior.mean", R, (m, m))
    return floating(*shapes.values())


# Compiled once per model structure (a model's arrays are traced, its functions the key): run
# eagerly, an INS model's Q is hundreds of dispatches, and an interval model's a scan that traces
# and compiles on every filter call.
@eqx.filter_jit
def _noise_at(model: StateSpaceModel, x, u0) -> tuple[Array, Array]:
    return model.transition_cov(x, u0), model.observation_cov(x, u0)


def check_controls(us, T: int) -> None:
    """us: None or a pytree whose leaves all have leading axis T and finite values."""
    for leaf in jax.tree_util.tree_leaves(us):
        if jnp.ndim(leaf) == 0 or jnp.shape(leaf)[0] != T:
            raise ValueError(f"every leaf of us must have leading axis T={T} (the number of steps), got shape {jnp.shape(leaf)}")
        v = concrete(leaf)
        if v is not None and np.issubdtype(v.dtype, np.number) and not np.all(np.isfinite(v)):
            bad = ~np.isfinite(v).reshape(T, -1).all(axis=1)
            raise ValueError(f"us contains non-finite values at steps {bad_steps(bad)}")


def check_sequence(
    model: StateSpaceModel, prior: Gaussian, ys, us, mask, definite_q: bool = False
) -> tuple[Gaussian, Array, Any, Array]:
    """Validate the prior, (ys, us, mask) and the model's moments at the prior; return the prior
    and ys in the call's dtype (the widest floating dtype among the prior, ys and the model's
    outputs), ys with unobserved entries zeroed, us, and the mask as (T, m) bool.
    ys: (T, m); us: None or a pytree whose leaves have leading axis T; mask: None (all
    observed), (T,) per step, or (T, m) per component."""
    check_prior(model, prior)
    check_dtype("ys", ys)
    ys = jnp.asarray(ys if hasattr(ys, "dtype") else np.asarray(ys))
    if ys.ndim != 2:
        raise ValueError(f"ys must have shape (T, m), got {ys.shape}")
    T, m = ys.shape
    if T == 0:
        raise ValueError("ys is empty: need at least one time step")
    check_controls(us, T)
    u0 = None if us is None else jax.tree_util.tree_map(lambda a: a[0], us)
    dtype = floating(prior.mean, prior.cov, ys)
    prior = Gaussian(prior.mean.astype(dtype), prior.cov.astype(dtype))
    dtype = floating(dtype, check_model(model, prior, u0, m, definite_q))
    prior = Gaussian(prior.mean.astype(dtype), prior.cov.astype(dtype))
    ys = ys.astype(dtype)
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
                f"ys is non-finite where mask marks it observed, at steps {bad_steps(bad)}; "
                "mark missing measurements False in mask (NaN is fine there)"
            )
    # Zero the unobserved entries so a NaN placeholder cannot leak into values or gradients.
    ys = jnp.where(mask, ys, 0.0)
    return prior, ys, us, mask


def positive_int(name: str, value, allow_none: bool = False) -> int | None:
    """value as a Python int >= 1 (any integer type, not bool), else a ValueError naming it."""
    if value is None and allow_none:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be a positive integer, got {value!r} ({type(value).__name__})")
    if value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value}")
    return int(value)


def in_range(name: str, value, lo: float, hi: float) -> None:
    """A concrete real ``value`` must lie in [lo, hi] (NaN refused); tracers pass."""
    v = concrete(value)
    if v is None:
        return
    if v.shape != () or not np.isrealobj(v) or not (lo <= float(v) <= hi):
        raise ValueError(f"{name} must be a real number in [{lo}, {hi}], got {value!r}")


def check_key(key) -> None:
    """One PRNG key: a typed key array of shape () or a raw uint32 key of shape (2,)."""
    dt = getattr(key, "dtype", None)
    if dt is None or not isinstance(key, (jax.Array, np.ndarray)):
        raise TypeError(f"key must be a PRNG key (jax.random.key(seed) or jax.random.PRNGKey(seed)), "
                        f"got {type(key).__name__}")
    typed = jnp.issubdtype(dt, jax.dtypes.prng_key)
    if not typed and dt != jnp.uint32:
        raise TypeError(f"key must be a PRNG key (jax.random.key(seed) or jax.random.PRNGKey(seed)), "
                        f"got an array of dtype {dt}")
    if jnp.shape(key) != (() if typed else (2,)):
        raise ValueError(f"key must be one PRNG key, got shape {jnp.shape(key)} (split it and vmap over runs)")


def check_save_every(save_every, T: int) -> int:
    if isinstance(save_every, (bool, np.bool_)) or not isinstance(save_every, (int, np.integer)) \
            or save_every < 1 or T % save_every:
        raise ValueError(f"save_every={save_every!r} must be a positive integer dividing T={T}")
    return int(save_every)


def check_filter_result(model: StateSpaceModel, prior: Gaussian, result, save_every=None) -> tuple[Gaussian, int]:
    """For a smoother: ``result`` is a filter's result for this model and prior; ``save_every``
    None or the filter's (stored in the result). Returns the prior in the result's dtype and
    the filter's save_every."""
    if not isinstance(result, FilterResult):
        raise TypeError(f"result must be a jaxnav.FilterResult (from ekf, ukf, ...), got {type(result).__name__}")
    check_prior(model, prior)
    if result.mean.ndim != 2 or result.mean.shape[1:] != prior.mean.shape:
        raise ValueError(f"result.mean must have shape (T, {prior.mean.shape[0]}) like the prior's state, "
                         f"got {result.mean.shape} (a batched result: vmap the smoother over runs)")
    stored = result.save_every
    if save_every is not None and save_every != stored:
        raise ValueError(f"save_every={save_every!r} but the filter result was made with save_every={stored}: "
                         "leave save_every out (the smoother reads it from the result)")
    dtype = floating(result.mean, prior.mean)
    return Gaussian(prior.mean.astype(dtype), prior.cov.astype(dtype)), stored
