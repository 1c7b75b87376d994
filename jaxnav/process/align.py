"""Initial alignment for every IMU grade, and why a method was chosen.

Each method predicts its own heading σ from the IMU's figures and the data, and ``"auto"``
takes the smallest the data allow:

- **given**: the configured attitude (σ ``heading_sigma_deg``, else 1°).
- **gyrocompass**: levelled over the static span, heading from Earth rate
  (:func:`jaxnav.nav.alignment.gyrocompass`), σ ≈ √(b_g² + arw²/T)/(Ω cos φ): about 5° for a
  tactical gyro, a fraction of a degree for a navigation-grade one, useless for MEMS.
- **course**: the GNSS velocity's course at the first fix above ``moving_speed``, carried back
  to the start through the gyros; σ from the velocity σ over the speed, 1° for sideslip and
  mount yaw, and the gyro bias over the carried time.
- **track**: the same from the course of the positions (velocities differenced from the fixes),
  for GNSS without velocities.
- **in-motion**: no heading information: heading 0 with σ ``in_motion_heading_sigma_deg``
  (the filter has to find it; an EKF may not from far off).

Levelling uses the mean specific force over the static span (none: over the first second,
with a tilt σ of at least 5°), and the gyro bias is the mean rate there less Earth rate
resolved at the chosen attitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import jax.numpy as jnp
import numpy as np

from ..io.containers import Fixes, ImuLog
from ..nav import alignment as al
from ..nav.attitude import euler_to_quat, quat_to_euler
from ..nav.imu import DEG
from ..nav.mechanization import NavState, mechanize
from .config import ProcessConfig

SLIP = 1.0 * DEG  # a vehicle's sideslip and the mount's yaw, not seen by the course
MAX_GYROCOMPASS_SIGMA = 30.0 * DEG  # beyond this Earth rate is not "seen"


@dataclass(frozen=True)
class Alignment:
    """Initial attitude (roll, pitch, yaw) [rad] with tilt and heading σ [rad], the gyro bias
    estimate (3,) [rad/s] (zero without a static span), the static span (start, end) [s] or
    None, the method used, why, and each method's predicted heading σ [deg] (inf where the data
    do not allow it) with a note."""

    roll: float
    pitch: float
    yaw: float
    tilt_sigma: float
    heading_sigma: float
    gyro_bias: np.ndarray
    static: tuple[float, float] | None
    method: str
    reason: str
    candidates: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """Plain numbers (degrees) for a JSON report."""
        return {"method": self.method, "reason": self.reason, "roll_deg": math.degrees(self.roll),
                "pitch_deg": math.degrees(self.pitch), "heading_deg": math.degrees(self.yaw),
                "tilt_sigma_deg": math.degrees(self.tilt_sigma), "heading_sigma_deg": math.degrees(self.heading_sigma),
                "gyro_bias_deg_h": (np.degrees(self.gyro_bias) * 3600).tolist(),
                "static_s": None if self.static is None else [float(self.static[0]), float(self.static[1])],
                "candidates": {k: {"sigma_deg": v[0], "note": v[1]} for k, v in self.candidates.items()}}


def track_velocity(t: np.ndarray, ned: np.ndarray) -> np.ndarray:
    """NED velocities (M, 3) [m/s] differenced from positions ned (M, 3) at times t (M,)
    (central differences): the course of a GNSS without velocities."""
    return np.gradient(ned, t, axis=0) if len(t) > 1 else np.zeros_like(ned)


def static_span(cfg: ProcessConfig, t_fix: np.ndarray, speed: np.ndarray) -> tuple[float, float] | None:
    """The initial static span [s]: ``static_seconds`` from the first fix if configured, else up
    to 1 s before the GNSS speed first exceeds 0.2 m/s (the whole record if it never does);
    None if shorter than 2 s."""
    t0 = float(t_fix[0])
    if cfg.static_seconds is not None:
        end = t0 + cfg.static_seconds
    else:
        moving = speed > 0.2
        end = float(t_fix[np.argmax(moving)]) - 1.0 if moving.any() else float(t_fix[-1])
    return (t0, end) if end - t0 >= 2.0 else None


def align(cfg: ProcessConfig, imu: ImuLog, fixes: Fixes, velocity: np.ndarray, velocity_sigma: np.ndarray,
          vrw: float, arw: float, from_track: bool) -> Alignment:
    """Align on ``imu`` (body axes) from the fixes (their NED velocity (M, 3) and its σ, from
    the receiver or, with ``from_track``, differenced from the positions); see the module
    docstring. vrw, arw: the white-noise densities in use."""
    t_fix, lat0 = fixes.t, float(fixes.lat[0])
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    span = static_span(cfg, t_fix, np.nan_to_num(speed))
    _, _, sg_bias, _ = cfg.sensor_sigmas()
    tilt = cfg.init_sigma[2] * DEG
    if span is not None:
        still = (imu.t >= span[0]) & (imu.t <= span[1])
        if still.sum() < 10:
            span = None
    if span is not None:
        f_mean, w_mean = imu.accel[still].mean(0), imu.gyro[still].mean(0)
    else:  # no static span: level on the first second, as well as it goes
        first = imu.t <= imu.t[0] + 1.0
        f_mean, w_mean = imu.accel[first].mean(0), None
        tilt = max(tilt, 5.0 * DEG)
    roll, pitch = al.level(f_mean)
    cands: dict[str, tuple[float, str]] = {}
    if cfg.initial_attitude_deg is not None:
        cands["given"] = ((cfg.heading_sigma_deg if cfg.heading_sigma_deg is not None else 1.0), "configured")
    if span is not None:
        T = span[1] - span[0]
        s = al.gyrocompass_sigma(sg_bias, arw, T, lat0)
        note = f"{T:.0f} s static, gyro bias σ {sg_bias / DEG * 3600:.3g} °/h against Earth rate's " \
               f"{al.OMEGA_IE * abs(math.cos(lat0)) / DEG * 3600:.3g} °/h horizontal"
        cands["gyrocompass"] = (math.degrees(s) if s < MAX_GYROCOMPASS_SIGMA else math.inf, note)
    else:
        cands["gyrocompass"] = (math.inf, "no static span")
    fast = np.flatnonzero(np.nan_to_num(speed) > cfg.moving_speed)
    kind = "track" if from_track else "course"
    other = "course" if from_track else "track"
    cands[other] = (math.inf, "no GNSS velocities" if other == "course" else "GNSS velocities are used instead")
    jh = None
    if fast.size:
        jh = int(fast[0])
        sv = float(np.nanmax(velocity_sigma[jh, :2])) if np.isfinite(velocity_sigma[jh, :2]).any() else 0.05
        carried = float(t_fix[jh] - t_fix[0])
        s = math.hypot(math.hypot(sv / speed[jh], SLIP), sg_bias * carried)
        cands[kind] = (math.degrees(s), f"{speed[jh]:.1f} m/s at {carried:.0f} s, carried back through the gyros")
    else:
        cands[kind] = (math.inf, f"never faster than moving_speed={cfg.moving_speed} m/s")
    cands["in-motion"] = (cfg.in_motion_heading_sigma_deg, "heading left to the filter")

    method = cfg.alignment
    if method == "auto":
        method = min(cands, key=lambda k: cands[k][0])
        reason = "auto: smallest predicted heading σ (" + ", ".join(
            f"{k} {v[0]:.3g}°" for k, v in cands.items() if math.isfinite(v[0])) + ")"
    else:
        reason = "configured"
        if not math.isfinite(cands[method][0]):
            raise ValueError(f"alignment={method!r} is not possible on these data: {cands[method][1]}")
    if method == "given":
        roll, pitch, yaw = (math.radians(a) for a in cfg.initial_attitude_deg)
    elif method == "gyrocompass":
        yaw = al.gyrocompass(w_mean, roll, pitch)
    elif method in ("course", "track"):
        b0 = np.zeros(3) if w_mean is None else w_mean - _vertical_earth_rate(roll, pitch, lat0)
        yaw = _carried_heading(imu, fixes, velocity, jh, roll, pitch, b0)
    else:
        yaw = 0.0
    heading_sigma = math.radians(cfg.heading_sigma_deg if cfg.heading_sigma_deg is not None else cands[method][0])
    b_g = np.zeros(3) if w_mean is None else w_mean - al.earth_rate_body(roll, pitch, yaw, lat0)
    if method == "in-motion" and w_mean is not None:  # heading unknown: only Earth rate's vertical part is removed
        b_g = w_mean - _vertical_earth_rate(roll, pitch, lat0)
    return Alignment(roll, pitch, yaw, tilt, heading_sigma, b_g, span, method, reason, cands)


def _vertical_earth_rate(roll: float, pitch: float, lat: float) -> np.ndarray:
    """The vertical part of Earth rate (−Ω sin φ along down) in body axes: known once level
    (C_bn at any heading takes the vertical to the same body direction; mount_dcm is C_bn)."""
    return al.mount_dcm(roll, pitch, 0.0) @ np.array([0.0, 0.0, -al.OMEGA_IE * math.sin(lat)])


def _carried_heading(imu: ImuLog, fixes: Fixes, velocity: np.ndarray, jh: int, roll: float, pitch: float,
                     b_g: np.ndarray) -> float:
    """The start's yaw from the course at fix jh, less the yaw the gyros turned through since."""
    course = math.atan2(velocity[jh, 1], velocity[jh, 0])
    sel = (imu.t >= fixes.t[0]) & (imu.t <= fixes.t[jh])
    if sel.sum() < 2:
        return course
    inc = imu.select(sel).increments()
    q0 = euler_to_quat(jnp.array([roll, pitch, 0.0]))
    nav = NavState(jnp.asarray(fixes.lat[0]), jnp.asarray(fixes.lon[0]), jnp.asarray(fixes.h[0]), jnp.zeros(3), q0)
    n = inc.dt.shape[0]
    trial = mechanize(nav, jnp.asarray(inc.dv), jnp.asarray(inc.dtheta - b_g * inc.dt[:, None]), jnp.asarray(inc.dt),
                      every=n)
    return al.heading_at_start(course, float(quat_to_euler(trial.q_nb[-1])[2]))
