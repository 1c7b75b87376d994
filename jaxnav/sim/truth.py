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

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..nav import earth
from ..nav.attitude import euler_to_dcm, euler_to_quat, quat_mul, quat_normalize, quat_to_euler, rotvec_to_quat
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


def _frame_angle(lat, h, dp):
    """Rotation vector ε [rad] (in the reference's NED axes) from the reference point's local
    level frame to that of a point dp (3,) [m, NED] away: ε = (δλ cos φ, −δφ, −δλ sin φ)."""
    M, N = earth.radii(lat)
    return jnp.stack([dp[1] / (N + h), -dp[0] / (M + h), -dp[1] * jnp.tan(lat) / (N + h)])


def _lever_arm_force(path, t, seg, lat, h, roll, pitch, r_b):
    """Specific force [m/s²] (body axes) that a point r_b [m] of the rigid body senses beyond
    the reference point's: ω̇_ib × r + ω_ib × (ω_ib × r), less the change of gravity over r
    (its size, and its direction, which tilts by the frame angle: g/R = 1.5e-6 m/s² per metre,
    enough to matter over a free-inertial minute)."""
    w, wdot = jax.jvp(lambda s: _body_rates(path, s, seg, lat, h, roll, pitch)[1], (t,), (jnp.ones_like(t),))
    _, eul = _kinematics(path, t, seg, roll, pitch)
    C_nb = euler_to_dcm(eul)
    dp = C_nb @ r_b
    eps = _frame_angle(lat, h, dp)
    g_p = earth.gravity_ned(lat + dp[0] / (earth.radii(lat)[0] + h), h - dp[2])
    dg = g_p + jnp.cross(eps, g_p) - earth.gravity_ned(lat, h)  # g at the point, in the reference's axes
    return jnp.cross(wdot, r_b) + jnp.cross(w, jnp.cross(w, r_b)) - C_nb.T @ dg


def _offset_truth(path: Path, truth: Truth, roll, pitch, r_b) -> Truth:
    """The truth of the body point r_b [m] (body axes from the reference point): position moved
    by C_nb r_b, velocity by C_nb (ω_eb^b × r_b), both then expressed in the point's own local
    level frame (rotated by the frame angle ε, as is the attitude); labels as the reference's."""
    seg = path.segment(truth.t)
    w_ib = jax.vmap(lambda tt, s, la, hh: _body_rates(path, tt, s, la, hh, roll, pitch)[1])(truth.t, seg, truth.lat, truth.h)
    C_nb = jax.vmap(euler_to_dcm)(truth.euler)
    w_eb = w_ib - jnp.einsum("tji,tj->ti", C_nb, jax.vmap(earth.earth_rate_ned)(truth.lat))
    dp = C_nb @ r_b
    eps = jax.vmap(_frame_angle)(truth.lat, truth.h, dp)
    v = truth.v_ned + jnp.einsum("tij,tj->ti", C_nb, jnp.cross(w_eb, r_b))
    v = v - jnp.cross(eps, v)
    q = jax.vmap(lambda e, qq: quat_normalize(quat_mul(rotvec_to_quat(-e), qq)))(eps, truth.q_nb)
    M, N = earth.radii(truth.lat)
    return Truth(truth.t, truth.lat + dp[:, 0] / (M + truth.h), truth.lon + dp[:, 1] / ((N + truth.h) * jnp.cos(truth.lat)),
                 truth.h - dp[:, 2], v, jax.vmap(quat_to_euler)(q), q, truth.curved)


def generate(path: Path, lat0: float, lon0: float, h0: float, roll: float = 0.0, pitch: float = 0.0,
             curved_threshold: float | None = None, imu_point=None) -> tuple[Truth, Increments]:
    """Sample the truth of ``path`` started at (lat0, lon0 [rad], h0 [m]) and its error-free
    increments. roll, pitch [rad]: constant attitude angles (yaw follows the path heading).
    curved_threshold: see :meth:`Path.curved`. imu_point (3,) [m]: an IMU mounted there (body
    axes, from the point the path describes): the truth and the increments are that point's
    (its specific force gains the lever-arm terms; its angular rate is the body's)."""
    earth.require_x64()
    # One compiled program (and so one entry in a persistent compilation cache) rather than
    # the ~140 small ones eager execution compiles, which took ~5 s per process for the meander.
    run = jax.jit(functools.partial(_generate, path, path.steps, curved_threshold))
    return run(lat0, lon0, h0, roll, pitch, None if imu_point is None else jnp.asarray(imu_point, jnp.float64))


def _generate(path: Path, T: int, curved_threshold, lat0, lon0, h0, roll, pitch, imu_point) -> tuple[Truth, Increments]:
    dt = path.dt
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

    y0 = jnp.stack([lat0, lon0, h0]).astype(jnp.float64)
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
    if imu_point is not None:
        r_b = imu_point
        arm = jax.vmap(jax.vmap(lambda tt, s, la, hh: _lever_arm_force(path, tt, s, la, hh, roll, pitch, r_b),
                                in_axes=(0, None, 0, 0)))
        f_b = f_b + arm(tn, seg, latn, hn)
    dv = dt * jnp.einsum("j,tjk->tk", w, f_b)
    dtheta = dt * jnp.einsum("j,tjk->tk", w, w_b)

    truth = Truth(t, pos[:, 0], pos[:, 1], pos[:, 2], v_ned, euler, jax.vmap(euler_to_quat)(euler),
                  path.curved(t, curved_threshold))
    if imu_point is not None:
        truth = _offset_truth(path, truth, roll, pitch, r_b)
    return truth, Increments(jnp.full((T,), dt), dv, dtheta)
