"""WGS84 Earth model in the local-level NED frame with geodetic latitude, longitude, height.

Angles in radians, lengths in metres, time in seconds. Functions take scalars or arrays and
broadcast.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .vectors import components

Array = jax.Array

A = 6378137.0                      # semi-major axis [m]
F = 1.0 / 298.257223563            # flattening
B = A * (1.0 - F)                  # semi-minor axis [m]
E2 = F * (2.0 - F)                 # first eccentricity squared
OMEGA_IE = 7.292115e-5             # Earth rotation rate [rad/s]
GM = 3.986004418e14                # gravitational constant [m^3/s^2]
GAMMA_E = 9.7803253359             # normal gravity at the equator [m/s^2]
GAMMA_K = 0.00193185265241         # Somigliana constant k = (b γ_p − a γ_e)/(a γ_e)
M_RATIO = OMEGA_IE**2 * A**2 * B / GM  # m = ω²a²b/GM


def require_x64() -> None:
    """Navigation needs float64: latitude in float32 resolves only ~0.5 m."""
    if not jax.config.jax_enable_x64:
        raise RuntimeError(
            "jaxnav navigation models need float64: call jax.config.update('jax_enable_x64', True) "
            "before creating arrays"
        )


def radii(lat: Array) -> tuple[Array, Array]:
    """Meridian radius M and prime-vertical radius N [m] at geodetic latitude ``lat``."""
    s2 = jnp.sin(lat) ** 2
    w = jnp.sqrt(1.0 - E2 * s2)
    return A * (1.0 - E2) / w**3, A / w


def gravity(lat: Array, h: Array) -> Array:
    """Normal gravity magnitude [m/s^2]: Somigliana's formula with the second-order height
    correction (WGS84; e.g. Groves 2013 eqs 2.134, 2.139)."""
    s2 = jnp.sin(lat) ** 2
    g0 = GAMMA_E * (1.0 + GAMMA_K * s2) / jnp.sqrt(1.0 - E2 * s2)
    return g0 * (1.0 - 2.0 / A * (1.0 + F + M_RATIO - 2.0 * F * s2) * h + 3.0 * h**2 / A**2)


def gravity_ned(lat: Array, h: Array) -> Array:
    """Normal gravity vector in NED (3,): along the ellipsoid normal, i.e. (0, 0, γ)."""
    g = gravity(lat, h)
    return jnp.stack([jnp.zeros_like(g), jnp.zeros_like(g), g], axis=-1)


def earth_rate_ned(lat: Array) -> Array:
    """ω_ie^n (3,) [rad/s]: Earth rotation resolved in NED."""
    return jnp.stack([OMEGA_IE * jnp.cos(lat), jnp.zeros_like(lat), -OMEGA_IE * jnp.sin(lat)], axis=-1)


def transport_rate_ned(lat: Array, h: Array, v_ned: Array) -> Array:
    """ω_en^n (3,) [rad/s]: rotation of NED relative to the Earth for velocity v_ned (3,)."""
    M, N = radii(lat)
    vn, ve, _ = components(v_ned)
    return jnp.stack([ve / (N + h), -vn / (M + h), -ve * jnp.tan(lat) / (N + h)], axis=-1)


def geodetic_rates(lat: Array, h: Array, v_ned: Array) -> Array:
    """(dlat/dt, dlon/dt, dh/dt) for NED velocity v_ned (3,)."""
    M, N = radii(lat)
    vn, ve, vd = components(v_ned)
    return jnp.stack([vn / (M + h), ve / ((N + h) * jnp.cos(lat)), -vd], axis=-1)


def ned_offset(lat0: Array, h0: Array, dlat: Array, dlon: Array, dh: Array) -> Array:
    """Small geodetic differences as local NED distances [m] (3,), at (lat0, h0)."""
    M, N = radii(lat0)
    return jnp.stack([dlat * (M + h0), dlon * (N + h0) * jnp.cos(lat0), -dh], axis=-1)
