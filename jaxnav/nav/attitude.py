"""Attitude algebra: unit quaternions (Hamilton convention, scalar first), direction cosine
matrices, Euler angles (roll φ, pitch θ, yaw ψ; z-y-x order) and rotation vectors.

``q_nb`` / ``C_nb`` rotate body-frame vectors into the navigation frame: v^n = C_nb v^b.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..core.residuals import keep
from .vectors import cross

Array = jax.Array


def skew(v: Array) -> Array:
    """[v×] (3, 3) with [v×] w = v × w."""
    x, y, z = v[0], v[1], v[2]
    zero = jnp.zeros_like(x)
    return jnp.array([[zero, -z, y], [z, zero, -x], [-y, x, zero]])


def quat_mul(p: Array, q: Array) -> Array:
    """Hamilton product p ⊗ q of (4,) quaternions (w, x, y, z)."""
    pw, pv = jnp.split(p, [1])
    qw, qv = jnp.split(q, [1])
    return jnp.concatenate([pw * qw - jnp.sum(pv * qv, keepdims=True), pw * qv + qw * pv + cross(pv, qv)])


def quat_conj(q: Array) -> Array:
    return q * jnp.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q: Array) -> Array:
    return q / jnp.sqrt(jnp.sum(q * q))


def quat_rotate(q: Array, v: Array) -> Array:
    """C(q) v for a unit quaternion q (4,) and a vector v (3,)."""
    w, u = jnp.split(q, [1])
    t = 2.0 * cross(u, v)
    return v + w * t + cross(u, t)


def quat_to_dcm(q: Array) -> Array:
    """C (3, 3) of the unit quaternion q."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def dcm_to_quat(C: Array) -> Array:
    """Unit quaternion (w ≥ 0) of a rotation matrix C (3, 3), Shepperd's method (stable for
    any rotation: it divides by the largest of the four candidate components)."""
    tr = jnp.trace(C)
    cands = jnp.array([tr, C[0, 0], C[1, 1], C[2, 2]])
    i = jnp.argmax(cands)
    # Each row: the quaternion times 4·q_i for the pivot i, from Shepperd (1978).
    rows = jnp.array([
        [1 + tr, C[2, 1] - C[1, 2], C[0, 2] - C[2, 0], C[1, 0] - C[0, 1]],
        [C[2, 1] - C[1, 2], 1 + 2 * C[0, 0] - tr, C[0, 1] + C[1, 0], C[0, 2] + C[2, 0]],
        [C[0, 2] - C[2, 0], C[0, 1] + C[1, 0], 1 + 2 * C[1, 1] - tr, C[1, 2] + C[2, 1]],
        [C[1, 0] - C[0, 1], C[0, 2] + C[2, 0], C[1, 2] + C[2, 1], 1 + 2 * C[2, 2] - tr],
    ])
    q = rows[i]
    q = q / jnp.linalg.norm(q)
    return q * jnp.where(q[0] < 0, -1.0, 1.0)


def euler_to_dcm(euler: Array) -> Array:
    """C_nb (3, 3) from (roll, pitch, yaw) [rad]: C_nb = R_z(ψ) R_y(θ) R_x(φ)."""
    r, p, y = euler[0], euler[1], euler[2]
    cr, sr, cp, sp, cy, sy = jnp.cos(r), jnp.sin(r), jnp.cos(p), jnp.sin(p), jnp.cos(y), jnp.sin(y)
    return jnp.array([
        [cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
        [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
        [-sp, sr * cp, cr * cp],
    ])


def dcm_to_euler(C: Array) -> Array:
    """(roll, pitch, yaw) [rad] of C_nb; yaw in (−π, π]; pitch in [−π/2, π/2]."""
    pitch = jnp.arcsin(jnp.clip(-C[2, 0], -1.0, 1.0))
    return jnp.array([jnp.arctan2(C[2, 1], C[2, 2]), pitch, jnp.arctan2(C[1, 0], C[0, 0])])


def euler_to_quat(euler: Array) -> Array:
    h = 0.5 * euler
    cr, sr, cp, sp, cy, sy = jnp.cos(h[0]), jnp.sin(h[0]), jnp.cos(h[1]), jnp.sin(h[1]), jnp.cos(h[2]), jnp.sin(h[2])
    return jnp.array([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ])


def quat_to_euler(q: Array) -> Array:
    return dcm_to_euler(quat_to_dcm(q))


def rotvec_to_quat(phi: Array) -> Array:
    """exp: the unit quaternion of the rotation vector φ (3,) [rad], exact at any angle and
    with a Taylor series near zero so it is smooth (and differentiable) at φ = 0."""
    a2 = jnp.sum(phi * phi)
    small = a2 < 1e-8
    a = jnp.sqrt(jnp.where(small, 1.0, a2))
    half_sinc = jnp.where(small, 0.5 - a2 / 48.0, jnp.sin(0.5 * a) / jnp.where(small, 1.0, a))
    w = jnp.where(small, 1.0 - a2 / 8.0, jnp.cos(0.5 * a))
    return keep(jnp.concatenate([w[None], half_sinc * phi]))


def quat_to_rotvec(q: Array) -> Array:
    """log: the rotation vector (3,) of the unit quaternion q, angle in [0, π]."""
    w, v = jnp.split(q, [1])
    w = jnp.squeeze(w, 0)
    sign = jnp.where(w < 0, -1.0, 1.0)
    w, v = sign * w, sign * v
    s2 = jnp.sum(v * v)
    small = s2 < 1e-16
    s = jnp.sqrt(jnp.where(small, 1.0, s2))
    angle = 2.0 * jnp.arctan2(s, w)
    scale = jnp.where(small, 2.0 / w * (1.0 - s2 / (3.0 * w**2)), angle / s)
    return keep(scale * v)


def rotvec_to_dcm(phi: Array) -> Array:
    return quat_to_dcm(rotvec_to_quat(phi))
