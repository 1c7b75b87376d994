"""Strapdown inertial mechanization in the local-level NED frame (geodetic lat, lon, h).

One step from epoch k−1 to k consumes the body-frame increments Δv_k, Δθ_k over Δt_k and the
previous increments (for the two-sample coning and sculling corrections; Savage 1998, Shin
2005 ch. 2):

    attitude  φ = Δθ_k + (1/12) Δθ_{k−1} × Δθ_k             (coning)
              q_nb,k = exp(−ζ) ⊗ q_nb,k−1 ⊗ exp(φ),    ζ = ω_in^n Δt (navigation-frame turn)
    velocity  Δv^b = Δv_k + ½ Δθ_k × Δv_k + (1/6) Δθ_k × (Δθ_k × Δv_k)              (rotation)
                     + (1/12)(Δθ_{k−1} × Δv_k + Δv_{k−1} × Δθ_k)                  (sculling)
              v_k = v_{k−1} + (I − ½[ζ×]) C_nb,k−1 Δv^b + (g^n − (2ω_ie^n + ω_en^n) × v^n) Δt
    position  trapezoidal in (lat, lon, h) with the radii at the mid-point.

The second-order rotation term is what a constant-rate turn needs (∫exp(ωt×)dt f =
h(I + ½ hω× + ⅙ (hω×)²)f + …); without it the 50 Hz meander drifts ~7 mm. The Earth-dependent terms (ζ, gravity, Coriolis) are evaluated at the interval's mid-point
from a predictor step, which makes them second-order accurate (using the start of the interval
instead costs centimetres over the report's 15-minute meander).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..core.inputs import bad_steps, check_dtype, concrete, positive_int
from . import earth
from .vectors import components, cross
from .attitude import quat_mul, quat_normalize, quat_rotate, rotvec_to_quat

Array = jax.Array


class NavState(eqx.Module):
    """Navigation solution: lat, lon [rad], h [m] (scalars), v_ned [m/s] (3,), q_nb (4,)."""

    lat: Array
    lon: Array
    h: Array
    v_ned: Array
    q_nb: Array


def _earth_terms(lat, h, v):
    w_ie = earth.earth_rate_ned(lat)
    w_en = earth.transport_rate_ned(lat, h, v)
    return w_ie + w_en, earth.gravity_ned(lat, h) - cross(2 * w_ie + w_en, v)


def _position(state: NavState, v_new: Array, dt: Array, lat_mid, h_mid):
    v_mid = 0.5 * (state.v_ned + v_new)
    rates = earth.geodetic_rates(lat_mid, h_mid, v_mid)
    dlat, dlon, dh = components(rates)
    return state.lat + dlat * dt, state.lon + dlon * dt, state.h + dh * dt


def mechanize_step(state: NavState, prev: tuple[Array, Array], dv: Array, dtheta: Array, dt: Array,
                   lat0: Array | None = None) -> NavState:
    """Advance ``state`` by one IMU interval. prev: (Δv_{k−1}, Δθ_{k−1}) (3,) each; dv, dtheta
    (3,) the current increments [m/s], [rad]; dt [s]. lat0 [rad]: when given, ``state.lat``
    (and the result's) is the latitude less lat0, and the Earth terms are evaluated at the sum:
    nearby states (sigma points) then differ by their offsets without the rounding of an
    absolute latitude (~1e-16 rad, 0.7 nm)."""
    lat_of = (lambda lat: lat) if lat0 is None else (lambda lat: lat0 + lat)
    dv_prev, dth_prev = prev
    phi = dtheta + cross(dth_prev, dtheta) / 12.0
    rot = cross(dtheta, dv)
    dv_b = dv + 0.5 * rot + cross(dtheta, rot) / 6.0 + (cross(dth_prev, dv) + cross(dv_prev, dtheta)) / 12.0
    dv_n0 = quat_rotate(state.q_nb, dv_b)

    def velocity(lat, h, v):
        w_in, g_cor = _earth_terms(lat_of(lat), h, v)
        zeta = w_in * dt
        return state.v_ned + dv_n0 - 0.5 * cross(zeta, dv_n0) + g_cor * dt, zeta

    # Predictor with start-of-interval Earth terms, then corrector at the mid-point.
    v_pred, _ = velocity(state.lat, state.h, state.v_ned)
    lat_p, _, h_p = _position(state, v_pred, dt, lat_of(state.lat), state.h)
    lat_mid, h_mid = 0.5 * (state.lat + lat_p), 0.5 * (state.h + h_p)
    v_new, zeta = velocity(lat_mid, h_mid, 0.5 * (state.v_ned + v_pred))
    lat, lon, h = _position(state, v_new, dt, lat_of(lat_mid), h_mid)
    q = quat_mul(quat_mul(rotvec_to_quat(-zeta), state.q_nb), rotvec_to_quat(phi))
    return NavState(lat, lon, h, v_new, quat_normalize(q))


def check_state(state: NavState, name: str = "state") -> None:
    """A navigation state a mechanization can start from: finite fields, |lat| <= 90°, a unit
    quaternion (to 1e-6). Tracers pass."""
    if not isinstance(state, NavState):
        raise TypeError(f"{name} must be a NavState, got {type(state).__name__}")
    for field in ("lat", "lon", "h", "v_ned", "q_nb"):
        v = concrete(getattr(state, field))
        if v is not None and not np.all(np.isfinite(v)):
            raise ValueError(f"{name}.{field} contains non-finite values")
    lat, q = concrete(state.lat), concrete(state.q_nb)
    if lat is not None and np.any(np.abs(lat) > np.pi / 2):
        raise ValueError(f"{name}.lat must be in [-pi/2, pi/2] rad, got {lat}")
    if q is not None and np.any(np.abs(np.linalg.norm(q, axis=-1) - 1.0) > 1e-6):
        raise ValueError(f"{name}.q_nb must be a unit quaternion (norm 1 to 1e-6), got norm "
                         f"{np.linalg.norm(q, axis=-1)}: normalize it (a zero quaternion has no attitude)")


def mechanize(state0: NavState, dv: Array, dtheta: Array, dt: Array, every: int = 1) -> NavState:
    """Integrate increments dv, dtheta (T, 3) with intervals dt (T,) from ``state0``.

    dt: (T,) or scalar, finite and >= 0 [s] (a zero-length step is an identity); dv, dtheta finite; state0 finite with a unit
    quaternion (checked before the scan when concrete, with errors naming the argument).

    Returns the states after every ``every``-th step, stacked: fields with leading axis
    T // every (store less for long records). The first step has no previous increments and
    uses its own (the two-sample corrections then vanish, as for constant rates).
    """
    earth.require_x64()
    dv, dtheta = jnp.asarray(dv), jnp.asarray(dtheta)
    T = dv.shape[0] if dv.ndim else 0
    if dv.shape != (T, 3) or dtheta.shape != (T, 3) or T == 0:
        raise ValueError(f"dv and dtheta must have shape (T, 3) with T >= 1, got {dv.shape} and {dtheta.shape}")
    every = positive_int("every", every)
    if T % every:
        raise ValueError(f"every={every} must divide the number of steps T={T}")
    for name, x in (("dv", dv), ("dtheta", dtheta)):
        check_dtype(name, x)
        v = concrete(x)
        if v is not None and not np.all(np.isfinite(v)):
            raise ValueError(f"{name} contains non-finite values at steps {bad_steps(~np.isfinite(v).all(axis=1))}")
    dt = jnp.broadcast_to(jnp.asarray(dt, dv.dtype), (T,))
    v = concrete(dt)
    if v is not None and not np.all(np.isfinite(v) & (v >= 0)):  # a zero-length step is an identity
        raise ValueError(f"dt must be finite and >= 0 [s] (time runs forward), bad at steps "
                         f"{bad_steps(~(np.isfinite(v) & (v >= 0)))}")
    check_state(state0, "state0")
    return _mechanize(state0, dv, dtheta, dt, every)


def _one(s, x):
    pv, pt, a, b, h = x
    return mechanize_step(s, (pv, pt), a, b, h), None


def _block(state, inp):
    state, _ = jax.lax.scan(_one, state, inp)
    return state, state


@functools.partial(jax.jit, static_argnums=4)  # one program per shape and ``every``, reused across calls
def _mechanize(state0: NavState, dv: Array, dtheta: Array, dt: Array, every: int) -> NavState:
    T = dv.shape[0]
    prev_dv = jnp.concatenate([dv[:1], dv[:-1]])
    prev_dth = jnp.concatenate([dtheta[:1], dtheta[:-1]])
    inputs = tuple(x.reshape((T // every, every) + x.shape[1:]) for x in (prev_dv, prev_dth, dv, dtheta, dt))
    return jax.lax.scan(_block, state0, inputs)[1]


