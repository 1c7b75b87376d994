"""Initial alignment from real sensor data (host-side, numpy).

- Leveling: at rest the accelerometers sense only the reaction to gravity, f^b = C_bn (0, 0, −g),
  so roll = atan2(−f_y, −f_z) and pitch = atan2(f_x, √(f_y² + f_z²)) from the mean specific
  force over a static span (vibration averages out; a MEMS accelerometer bias b tilts the
  solution by about b/g).
- Gyrocompassing: at rest the gyros sense Earth rate, whose horizontal part Ω cos φ points north;
  levelled, its direction in the body gives the heading (:func:`gyrocompass`), to within
  σ_ψ ≈ ε / (Ω cos φ) for a horizontal gyro error ε (bias, and the angle random walk averaged
  over the span, :func:`gyrocompass_sigma`): about 5° for a tactical gyro (1 °/h) at 40°,
  hopeless for a MEMS gyro (Earth rate 15 °/h is below its bias).
- Heading from motion: the GNSS course over ground once the vehicle moves, yaw(t) = atan2(v_e,
  v_n) for a vehicle that does not slip sideways, carried back to the start through the gyros
  (:func:`heading_at_start`).
- Gyro bias at rest: the mean rate less Earth rate resolved in the body (:func:`earth_rate_body`),
  so a navigation-grade gyro's bias is not mistaken for Earth rate ten times its size.
"""

from __future__ import annotations

import numpy as np

from .earth import OMEGA_IE


def level(f_mean: np.ndarray) -> tuple[float, float]:
    """(roll, pitch) [rad] from the mean specific force f_mean (3,) [m/s²] in body axes at rest."""
    fx, fy, fz = np.asarray(f_mean, float)
    return float(np.arctan2(-fy, -fz)), float(np.arctan2(fx, np.hypot(fy, fz)))


def motion_start(t: np.ndarray, speed: np.ndarray, threshold: float = 0.05) -> float:
    """The time [s] at which the GNSS speed (M,) at times t (M,) first exceeds threshold [m/s]
    (the end of the initial static span)."""
    moving = np.asarray(speed) > threshold
    if not moving.any():
        raise ValueError("the GNSS speed never exceeds the threshold: no motion to take a heading from")
    return float(np.asarray(t)[np.argmax(moving)])


def heading_at_start(course: float, yaw_change: float) -> float:
    """Initial yaw [rad] from the course over ground at a later time and the yaw the gyros turned
    through since the start (from a mechanization begun at yaw 0), wrapped to (−π, π]."""
    return float(np.angle(np.exp(1j * (course - yaw_change))))


def mount_dcm(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """C_bs (3, 3), sensor axes to body axes, for a mount given as Euler angles (roll, pitch,
    yaw) [rad] of the rotation R = R_z(yaw) R_y(pitch) R_x(roll) taking body to sensor axes:
    C_bs = Rᵀ. (This is the reading under which the rtklibexplorer drive's parked IMU comes out
    level, pitch −0.04°; applying R itself doubles the tilt to −13.6°.)"""
    c, s = np.cos([roll, pitch, yaw]), np.sin([roll, pitch, yaw])
    Rx = np.array([[1, 0, 0], [0, c[0], -s[0]], [0, s[0], c[0]]])
    Ry = np.array([[c[1], 0, s[1]], [0, 1, 0], [-s[1], 0, c[1]]])
    Rz = np.array([[c[2], -s[2], 0], [s[2], c[2], 0], [0, 0, 1]])
    return (Rz @ Ry @ Rx).T  # numpy: a host-side constant, exact whatever jax's float width


def _c_bn(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """C_bn (3, 3), navigation (NED) to body, for Euler angles [rad]: the same rotation as a
    mount's (:func:`mount_dcm`), C_nb = R_z R_y R_x."""
    return mount_dcm(roll, pitch, yaw)


def earth_rate_body(roll: float, pitch: float, yaw: float, lat: float) -> np.ndarray:
    """Earth rate (3,) [rad/s] in body axes at attitude (roll, pitch, yaw) and latitude lat [rad]."""
    return _c_bn(roll, pitch, yaw) @ (OMEGA_IE * np.array([np.cos(lat), 0.0, -np.sin(lat)]))


def gyrocompass(w_mean: np.ndarray, roll: float, pitch: float) -> float:
    """Heading [rad] from the mean angular rate w_mean (3,) [rad/s] in body axes at rest and the
    levelled attitude: in the level frame that turns with the heading ψ, Earth rate's
    horizontal part is Ω cos φ (cos ψ, −sin ψ), so ψ = atan2(−ω_y, ω_x) there."""
    w = _c_bn(roll, pitch, 0.0).T @ np.asarray(w_mean, float)  # body to the levelled frame (heading 0)
    return float(np.arctan2(-w[1], w[0]))


def gyrocompass_sigma(gyro_bias: float, arw: float, seconds: float, lat: float) -> float:
    """Predicted 1σ [rad] of :func:`gyrocompass`: the horizontal gyro error across the heading,
    bias σ gyro_bias [rad/s] and white noise arw [rad/√s] averaged over ``seconds``, over the
    horizontal Earth rate Ω cos φ (inf at the poles)."""
    horizontal = OMEGA_IE * abs(np.cos(lat))
    eps = np.hypot(gyro_bias, arw / np.sqrt(seconds))
    return float(eps / horizontal) if horizontal > 0 else float("inf")
