"""Truth trajectories and the increments a perfect IMU riding them outputs.

Given a :class:`~jaxnav.sim.path.Path` and a start point, the truth is sampled at IMU epochs:
geodetic position (integrated with RK4 from the NED velocity, on the WGS84 ellipsoid), NED
velocity and attitude. The error-free IMU increments over each interval are

    Δv_k = ∫ f^b dt,   f^b = C_bn (v̇^n + (2ω_ie^n + ω_en^n) × v^n − g^n)
    Δθ_k = ∫ ω_ib^b dt, ω_ib^b = ω_nb^b + C_bn (ω_ie^n + ω_en^n)

(the inverse of the mechanization equations), integrated by 3-point Gauss-Legendre quadrature
with the kinematic rates from automatic differentiation in time. Junctions between segments
fall on epochs, so every integrand is smooth over its interval.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..nav import earth
from ..nav.attitude import euler_to_dcm, euler_to_quat
from ..nav.imu import Increments
from .path import Path

Array = jax.Array

_GL_X, _GL_W = np.polynomial.legendre.leggauss(3)


class Truth(eqx.Module):
    """Truth at the T+1 IMU epochs. t [s] (T+1,); lat, lon [rad], h [m] (T+1,);
    v_ned [m/s] (T+1, 3); euler (roll, pitch, yaw) [rad] (T+1, 3); q_nb (T+1, 4);
    curved (T+1,) bool labels."""

    t: Array
    lat: Array
    lon: Array
    h: Array
    v_ned: Array
    euler: Array
    q_nb: Array
    curved: Array


def _kinematics(path: Path, t, seg, roll, pitch):
    psi, v = path.heading_speed(t, seg)
    v_ned = jnp.stack([v * jnp.cos(psi), v * jnp.sin(psi), jnp.zeros_like(psi)])
    euler = jnp.stack([roll + 0 * psi, pitch + 0 * psi, psi])
    return v_ned, euler


def _body_rates(path, t, seg, lat, h, roll, pitch):
    """(f^b, ω_ib^b) at time t in segment seg, at position (lat, h)."""
    (v, eul), (vdot, euldot) = jax.jvp(lambda s: _kinematics(path, s, seg, roll, pitch), (t,), (jnp.ones_like(t),))
    C_bn = euler_to_dcm(eul).T
    w_ie = earth.earth_rate_ned(lat)
    w_en = earth.transport_rate_ned(lat, h, v)
    f_n = vdot + jnp.cross(2 * w_ie + w_en, v) - earth.gravity_ned(lat, h)
    r, p = eul[0], eul[1]
    dr, dp, dy = euldot[0], euldot[1], euldot[2]
    w_nb_b = jnp.stack([
        dr - dy * jnp.sin(p),
        dp * jnp.cos(r) + dy * jnp.sin(r) * jnp.cos(p),
        -dp * jnp.sin(r) + dy * jnp.cos(r) * jnp.cos(p),
    ])
    return C_bn @ f_n, w_nb_b + C_bn @ (w_ie + w_en)


def generate(path: Path, lat0: float, lon0: float, h0: float, roll: float = 0.0, pitch: float = 0.0,
             curved_threshold: float | None = None) -> tuple[Truth, Increments]:
    """Sample the truth of ``path`` started at (lat0, lon0 [rad], h0 [m]) and its error-free
    increments. roll, pitch [rad]: constant attitude angles (yaw follows the path heading).
    curved_threshold: see :meth:`Path.curved`."""
    earth.require_x64()
    T, dt = path.steps, path.dt
    t = jnp.arange(T + 1) * dt
    seg = path.segment(t[:-1] + 0.5 * dt)  # segment of each interval

    def rk4(y, inp):
        t0, s = inp

        def rate(tt, yy):
            v, _ = _kinematics(path, tt, s, roll, pitch)
            return earth.geodetic_rates(yy[0], yy[2], v)

        k1 = rate(t0, y)
        k2 = rate(t0 + dt / 2, y + dt / 2 * k1)
        k3 = rate(t0 + dt / 2, y + dt / 2 * k2)
        k4 = rate(t0 + dt, y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return y, y

    y0 = jnp.array([lat0, lon0, h0], dtype=jnp.float64)
    _, ys = jax.lax.scan(rk4, y0, (t[:-1], seg))
    pos = jnp.concatenate([y0[None], ys])

    # Kinematics at the epochs (an epoch at a junction belongs to the following segment, whose
    # start values equal the previous one's end values by construction).
    v_ned, euler = jax.vmap(lambda tt: _kinematics(path, tt, path.segment(tt), roll, pitch))(t)

    # Quadrature nodes: 3 per interval; lat, h interpolated linearly (they enter only the
    # slowly varying Earth terms).
    x = jnp.asarray(0.5 * (_GL_X + 1))
    w = jnp.asarray(0.5 * _GL_W)
    tn = t[:-1, None] + dt * x[None, :]
    latn = pos[:-1, 0, None] + x[None, :] * (pos[1:, 0] - pos[:-1, 0])[:, None]
    hn = pos[:-1, 2, None] + x[None, :] * (pos[1:, 2] - pos[:-1, 2])[:, None]
    rates = jax.vmap(jax.vmap(lambda tt, s, la, hh: _body_rates(path, tt, s, la, hh, roll, pitch),
                              in_axes=(0, None, 0, 0)))
    f_b, w_b = rates(tn, seg, latn, hn)  # (T, 3, 3)
    dv = dt * jnp.einsum("j,tjk->tk", w, f_b)
    dtheta = dt * jnp.einsum("j,tjk->tk", w, w_b)

    truth = Truth(t, pos[:, 0], pos[:, 1], pos[:, 2], v_ned, euler, jax.vmap(euler_to_quat)(euler),
                  path.curved(t, curved_threshold))
    return truth, Increments(jnp.full((T,), dt), dv, dtheta)
