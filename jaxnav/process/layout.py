"""A user's IMU log and fixes laid out for the INS filters (:class:`Layout`).

1. The epochs: the fix epochs, plus every IMU sample or a regular grid at the output rate,
   from the first fix to the last inside the IMU log. The IMU's intervals are split at the
   epochs and each epoch-to-epoch segment padded at its start with zero-length steps (an exact
   identity of the INS step) to a common length K (:func:`jaxnav.io.timeline.fix_segments`),
   so blocks of K steps end at the epochs and the filters store only them (``save_every=K``).
2. The white-noise densities (configured, the grade's, or measured over the static span), the
   alignment (:mod:`jaxnav.process.align`), the model and the prior at the first fix.
3. The measurements at the fix epochs: the antenna position (NED metres from the first fix)
   and, where the fixes have them, the velocity, with the fixes' own σ floored; fixes inside
   an outage are withheld. The constraints (non-holonomic, zero velocity) are applied at every
   fix epoch, outages included (they come from the IMU and the vehicle, not from the GNSS).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ..core.gaussian import Gaussian
from ..io.containers import Fixes, ImuLog
from ..io.timeline import fix_segments, outages
from ..nav import alignment as nav_alignment
from ..nav import earth
from ..nav.attitude import euler_to_quat
from ..nav.imu import DEG, GRADES
from ..nav.ins_model import InsInputs, InsModel, pack
from ..nav.mechanization import NavState
from ..post.allan import allan_deviation, fit_noise
from .align import Alignment, align, static_span, track_velocity
from .checks import fixes_in_log
from .config import ProcessConfig


@dataclass
class Layout:
    """A filter-ready log. model, prior (at epoch 0, the first fix), ys (T, m), us, mask (T, m),
    K steps per epoch (T = J·K); per epoch (J+1,): t [s], fix index into ``fixes`` (−1: not a fix
    epoch), withheld (a fix inside an outage), coast (its outage's index, −1 outside),
    ned_fix (J+1, 3) the fix's antenna position [m] from the origin (NaN where no fix),
    quality (J+1,) the fix's quality (0: none); the outage windows [s]; the fixes (inside the
    IMU log); the alignment; noise: the densities used and where they came from; zupt (J+1,):
    zero-velocity epochs."""

    config: ProcessConfig
    model: InsModel
    prior: Gaussian
    ys: jax.Array
    us: InsInputs
    mask: jax.Array
    K: int
    t: np.ndarray
    fix: np.ndarray
    withheld: np.ndarray
    coast: np.ndarray
    ned_fix: np.ndarray
    quality: np.ndarray
    coasts: list
    fixes: Fixes
    alignment: Alignment
    noise: dict
    zupt: np.ndarray

    @property
    def is_fix(self) -> np.ndarray:
        return self.fix >= 0


def epochs(cfg: ProcessConfig, imu: ImuLog, t_fix: np.ndarray) -> np.ndarray:
    """The output epochs (J+1,) [s]: the fix epochs and, by ``output_rate``, every IMU sample or a
    grid at that rate between the first and the last fix (one within 1 µs of a fix is the fix)."""
    if cfg.output_rate == "fixes":
        return t_fix
    if cfg.output_rate == "imu":
        extra = imu.t[(imu.t > t_fix[0]) & (imu.t < t_fix[-1])]
    else:
        extra = np.arange(t_fix[0], t_fix[-1], 1.0 / cfg.output_rate)
    t = np.unique(np.concatenate([t_fix, extra]))
    j = np.clip(np.searchsorted(t_fix, t), 1, len(t_fix) - 1)
    near = np.minimum(np.abs(t - t_fix[j - 1]), np.abs(t - t_fix[j]))
    return t[np.isin(t, t_fix) | (near > 1e-6)]


def white_noise(cfg: ProcessConfig, imu: ImuLog, span) -> dict:
    """The densities vrw [m/s/√s], arw [rad/√s] and where they came from."""
    source = cfg.noise_from if cfg.noise_from != "auto" else ("grade" if cfg.grade else "static")
    measured = {}
    if source in ("static", "allan") and (cfg.vrw is None or cfg.arw is None):
        if span is None:
            raise ValueError(f"noise_from={source!r} needs a static span at the start of the log (none found): give "
                             "vrw and arw, a grade, or static_seconds")
        still = (imu.t >= span[0]) & (imu.t <= span[1])
        dt = float(np.median(np.diff(imu.t)))
        for k in ("accel", "gyro"):
            x = getattr(imu, k)[still]
            if source == "allan":  # the white terms of the Allan fit (vibration's Gauss-Markov part left out)
                measured[k] = float(np.mean([fit_noise(allan_deviation(x, 1 / dt), k, channel=c).white for c in range(3)]))
            else:
                measured[k] = float(np.sqrt(x.var(0).mean() * dt))
    g = GRADES.get(cfg.grade)
    pick = {"grade": lambda k: g.vrw if k == "accel" else g.arw, "static": measured.get, "allan": measured.get}[source]
    vrw = cfg.vrw if cfg.vrw is not None else pick("accel")
    arw = cfg.arw if cfg.arw is not None else pick("gyro")
    how = source if cfg.vrw is None or cfg.arw is None else "configured"
    return {"vrw": float(vrw), "arw": float(arw), "source": how}


def _detect_rest(cfg: ProcessConfig, dv, dth, dt, K: int, J: int) -> np.ndarray:
    """Per epoch-to-epoch segment (J,): at rest by the IMU (mean rate norm below zupt_gyro_deg,
    spread of the specific-force norm below zupt_accel)."""
    real = dt.reshape(J, K) > 0
    d = np.where(real, dt.reshape(J, K), 1.0)
    f = np.linalg.norm(dv.reshape(J, K, 3), axis=2) / d
    w = np.linalg.norm(dth.reshape(J, K, 3), axis=2) / d
    n = np.maximum(real.sum(1), 1)
    f_mean = (f * real).sum(1) / n
    f_std = np.sqrt(((f - f_mean[:, None]) ** 2 * real).sum(1) / n)
    w_mean = (w * real).sum(1) / n
    return (w_mean < cfg.zupt_gyro_deg * DEG) & (f_std < cfg.zupt_accel) & (real.sum(1) > 1)


@dataclass(frozen=True)
class Motion:
    """What the fixes inside the IMU log say of the motion: fx (those fixes), ned (M, 3) [m] from
    the first, vel (M, 3) NED [m/s] (the receiver's, else differenced from the positions) and its
    σ (M, 3) (NaN where unknown), has_vel, the horizontal speed (M,) [m/s] and its σ (M,), and the
    static span [s] (None: none)."""

    fx: Fixes
    ned: np.ndarray
    vel: np.ndarray
    vel_sigma: np.ndarray
    has_vel: bool
    speed: np.ndarray
    speed_sigma: np.ndarray
    span: tuple[float, float] | None


def motion(cfg: ProcessConfig, imu: ImuLog, fixes: Fixes) -> Motion:
    """The fixes inside the IMU log and their motion (:class:`Motion`)."""
    fx = fixes_in_log(imu, fixes)
    if len(fx) < 2:
        raise ValueError(f"fewer than two fixes inside the IMU log's time span [{imu.t[0]:.3f}, {imu.t[-1]:.3f}] s "
                         "(wrong time base or time_offset?)")
    lat0, lon0, h0 = fx.lat[0], fx.lon[0], fx.h[0]
    ned = np.asarray(earth.ned_offset(lat0, h0, fx.lat - lat0, fx.lon - lon0, fx.h - h0))
    has_vel = bool(np.isfinite(fx.velocity).any())
    vel = fx.velocity if has_vel else track_velocity(fx.t, ned)
    vel_sigma = fx.velocity_sigma if has_vel else np.full_like(ned, np.nan)
    speed = np.nan_to_num(np.hypot(vel[:, 0], vel[:, 1]))
    if has_vel:
        speed_sigma = np.hypot(vel_sigma[:, 0], vel_sigma[:, 1])
    else:  # a central difference of two positions over twice the fix interval
        gap = np.gradient(fx.t) if len(fx) > 1 else np.ones(len(fx))
        speed_sigma = np.hypot(fx.sigma[:, 0], fx.sigma[:, 1]) / (np.sqrt(2.0) * gap)
    return Motion(fx, ned, vel, vel_sigma, has_vel, speed, speed_sigma, static_span(cfg, fx.t, speed))


def build(cfg: ProcessConfig, imu: ImuLog, fixes: Fixes, mo: Motion | None = None) -> Layout:
    """Lay out an IMU log (body axes, GNSS time) and its fixes; see the module docstring. ``mo``:
    their :func:`motion` if already computed (the checks compute it)."""
    mo = motion(cfg, imu, fixes) if mo is None else mo
    fx, ned, vel, vel_sigma, has_vel = mo.fx, mo.ned, mo.vel, mo.vel_sigma, mo.has_vel
    t_fix = fx.t
    lat0, lon0, h0 = fx.lat[0], fx.lon[0], fx.h[0]
    noise = white_noise(cfg, imu, mo.span)
    aln = align(cfg, imu, fx, vel, vel_sigma, noise["vrw"], noise["arw"], from_track=not has_vel)

    t = epochs(cfg, imu, t_fix)
    fix = np.full(t.shape[0], -1)
    fix[np.searchsorted(t, t_fix)] = np.arange(len(t_fix))
    dv, dth, dt, dv_p, dth_p, K = fix_segments(imu, t)
    J = t.shape[0] - 1

    lever = np.asarray(cfg.antenna_lever_arm) - np.asarray(cfg.imu_lever_arm)
    use_vel = cfg.use_velocity and has_vel
    zupt_on = cfg.zupt_sigma is not None
    nhc_point = None if cfg.nhc_sigma is None else tuple(-np.asarray(cfg.imu_lever_arm))  # body origin from the IMU
    acc_rw, gyro_rw = cfg.bias_walks()
    model = InsModel(jnp.array([lat0, lon0, h0]), noise["vrw"], noise["arw"], lever_arm=tuple(lever),
                     bias_rw=(acc_rw, 0.0, gyro_rw, 0.0), observe_velocity=use_vel or zupt_on, nhc_point=nhc_point)

    # Prior at the first fix: the IMU's position is the antenna's less the lever arm.
    q = euler_to_quat(jnp.array([aln.roll, aln.pitch, aln.yaw]))
    sensor = jnp.concatenate([jnp.zeros(6), jnp.asarray(aln.gyro_bias), jnp.zeros(3)])
    v0 = np.zeros(3) if aln.static is not None else np.nan_to_num(vel[0])
    x_ant = pack(NavState(jnp.asarray(lat0), jnp.asarray(lon0), jnp.asarray(h0), jnp.asarray(v0), q), sensor)
    offset = np.asarray(model.antenna_position(x_ant))
    x0 = model.retract(x_ant, jnp.concatenate([jnp.asarray(-offset), jnp.zeros(18)]))
    sp, sv, _ = cfg.init_sigma
    if aln.static is None and not has_vel:
        sv = max(sv, 0.5)  # a velocity differenced from positions
    ab, asf, gb, gsf = cfg.sensor_sigmas()
    P0 = jnp.diag(jnp.concatenate([jnp.full(3, sp**2), jnp.full(3, sv**2),
                                   jnp.array([aln.tilt_sigma**2, aln.tilt_sigma**2, aln.heading_sigma**2]),
                                   jnp.full(3, ab**2), jnp.full(3, asf**2), jnp.full(3, gb**2), jnp.full(3, gsf**2)]))

    # Outages, and the measurements at the fix epochs 1…J.
    if isinstance(cfg.outages, str):
        coasts = outages(t_fix)
    else:
        coasts = [(t_fix[0] + a, t_fix[0] + b) for a, b in cfg.outages]
    coast = np.full(t.shape[0], -1)
    for c, (a, b) in enumerate(coasts):
        coast[(fix >= 0) & (t > a) & (t <= b)] = c
    withheld = coast >= 0
    is_fix = fix >= 0
    fi = np.maximum(fix, 0)
    ned_fix = np.where(is_fix[:, None], ned[fi], np.nan)
    quality = np.where(is_fix, fx.quality[fi], 0)
    sigma = np.maximum(np.nan_to_num(fx.sigma[fi], nan=cfg.fix_sigma_floor), cfg.fix_sigma_floor)
    y = np.nan_to_num(ned_fix)
    ok = np.repeat((is_fix & ~withheld)[:, None], 3, 1)
    zupt = np.zeros(t.shape[0], bool)
    if model.observe_velocity:
        if use_vel:
            v_sig = np.maximum(np.nan_to_num(fx.velocity_sigma[fi], nan=1.0), cfg.velocity_sigma_floor)
            v_y, v_ok = np.nan_to_num(fx.velocity[fi]), np.isfinite(fx.velocity[fi]) & (is_fix & ~withheld)[:, None]
        else:
            v_sig, v_y, v_ok = np.ones((t.shape[0], 3)), np.zeros((t.shape[0], 3)), np.zeros((t.shape[0], 3), bool)
        if zupt_on:  # at rest by the IMU over the interval before a fix epoch, unless the fix shows motion
            gnss_speed = np.where(is_fix & ~withheld, np.hypot(vel[fi, 0], vel[fi, 1]), 0.0)
            zupt[1:] = _detect_rest(cfg, dv, dth, dt, K, J) & is_fix[1:] & (np.nan_to_num(gnss_speed[1:]) < cfg.zupt_speed)
            v_y, v_sig = np.where(zupt[:, None], 0.0, v_y), np.where(zupt[:, None], cfg.zupt_sigma, v_sig)
            v_ok = v_ok | zupt[:, None]
        y, sigma, ok = np.concatenate([y, v_y], 1), np.concatenate([sigma, v_sig], 1), np.concatenate([ok, v_ok], 1)
    if nhc_point is not None:  # gated by the IMU's own yaw rate over the preceding interval
        seg_dt = dt.reshape(J, K).sum(1)
        yaw_rate = dth[:, 2].reshape(J, K).sum(1) / np.where(seg_dt > 0, seg_dt, 1.0)
        gate = np.concatenate([[False], np.abs(yaw_rate) < math.radians(cfg.nhc_max_rate_deg)]) & is_fix
        y = np.concatenate([y, np.zeros((J + 1, 2))], 1)
        sigma = np.concatenate([sigma, np.full((J + 1, 2), cfg.nhc_sigma)], 1)
        ok = np.concatenate([ok, np.repeat(gate[:, None], 2, 1)], 1)
    T, m = J * K, y.shape[1]
    ys, sig, mask = np.zeros((T, m)), np.ones((T, m)), np.zeros((T, m), bool)
    ys[K - 1::K], sig[K - 1::K], mask[K - 1::K] = y[1:], sigma[1:], ok[1:]
    us = InsInputs(jnp.asarray(dv), jnp.asarray(dth), jnp.asarray(dv_p), jnp.asarray(dth_p), jnp.asarray(dt),
                   jnp.asarray(sig))
    return Layout(cfg, model, Gaussian(x0, P0), jnp.asarray(ys), us, jnp.asarray(mask), K, t, fix, withheld, coast,
                  ned_fix, quality, coasts, fx, aln, noise, zupt)


def mount_rotation(cfg: ProcessConfig) -> np.ndarray:
    """C_bs (3, 3), sensor to body axes, for the configured mount."""
    return nav_alignment.mount_dcm(*np.radians(cfg.mount_deg))
