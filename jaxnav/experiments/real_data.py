"""The INS/GNSS filters on real logs, scored by simulated GNSS outages (issue 7).

Pipeline (:func:`load` → :func:`build` → :func:`run`):
1. Read the IMU log (RTKLIB time tag onto GPST, stamp latency removed) and rotate it into body
   axes; read the RTKLIB solution (σ per fix from the solution itself).
2. Align: level from the mean specific force while parked, gyro biases from the mean rate
   while parked (Earth rate, 15 °/h, is below a MEMS gyro's bias and is left in the prior's σ),
   heading from the GNSS course once driving, carried back to the start through the gyros.
3. Put the fixes on the IMU's time line: the IMU interval that contains a fix is split at the
   fix (rates interpolated linearly), and each fix-to-fix segment is padded at its start with
   zero-length steps (an exact identity of the INS step) to a common length K, so blocks of K
   steps end exactly at the fixes and the filters store only the fix epochs.
4. Withhold the fixes in the outages (upstream protocol: 15 s coasts separated by 30 s of GNSS,
   from 40 s after the first fix to 30 s before the last) and score the antenna position
   predicted at each withheld fix against it: horizontal and vertical error at the end of each
   coast, the RMS over coasts of each coast's largest error, and the 0.25 s prediction error
   while fixes are used; for the filters and their RTS smoothers.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .. import io
from ..core.gaussian import Gaussian
from ..filters.gaussian import FILTERS, gaussian_filter
from ..nav import alignment, earth
from ..nav.attitude import euler_to_quat, quat_to_euler
from ..nav.imu import DEG, G0
from ..nav.ins_model import InsInputs, InsModel, pack, unpack
from ..nav.mechanization import NavState, mechanize
from ..post import end_match
from ..post.allan import allan_deviation, fit_noise
from ..smoothers.rts import gaussian_smoother
from ..io.timeline import fix_segments, outages
from .metrics import coast_scores

# The logs' folder: $JAXNAV_RTKLIB_DATA, else ../shared/data/rtklib-drive-walk beside the project.
DATA = Path(os.environ.get("JAXNAV_RTKLIB_DATA",
                           Path(__file__).resolve().parents[3] / "shared" / "data" / "rtklib-drive-walk"))


@dataclass(frozen=True)
class Dataset:
    """One log pair and what is known about it (README of the data set): files relative to the
    data root, the IMU mount (roll, pitch, yaw) [deg] (see :func:`jaxnav.nav.alignment.mount_dcm`),
    IMU and antenna offsets from the body origin [m, forward-right-down], the IMU stamp offset [s]
    (added), and the noise settings: white-noise densities vrw [m/s/√s], arw [rad/√s] (None:
    measured over the parked span of the log itself, see :func:`build`) and bias random walks
    [per √s] of the accelerometers and gyros; prior σ of the sensor errors (scale factors off by
    default, as upstream: σ 1e-5)."""

    name: str
    imu_file: str
    pos_file: str
    mount_deg: tuple
    imu_offset: tuple
    antenna_offset: tuple
    time_offset: float
    vrw: float | None = None  # datasheet (upstream): 70 µg/√Hz
    arw: float | None = None  # datasheet (upstream): 0.0038 °/s/√Hz
    white_from: str = "variance"  # how the parked span gives vrw/arw: "variance" or "allan"
    accel_bias_rw: float = 7e-6 * G0
    gyro_bias_rw: float = 3.8e-5 * DEG
    accel_bias_sigma: float = 0.02 * G0
    accel_sf_sigma: float = 1e-5
    gyro_bias_sigma: float = 0.05 * DEG
    gyro_sf_sigma: float = 1e-5
    init_sigma: tuple = (0.02, 0.05, 1.0 * DEG, 3.0 * DEG)  # position, velocity, tilt, heading
    fix_sigma_floor: float = 0.005
    moving_speed: float = 3.0  # course over ground trusted above this speed [m/s]
    skip_records: tuple = (1, 1)  # IMU records cut off at the start and end of the log
    use_velocity: bool = True  # update with the solution's velocities too (as upstream), σ floored
    velocity_sigma_floor: float = 0.01
    # Non-holonomic constraint (land vehicles): σ [m/s] of the body origin's lateral and
    # vertical velocity observed as zero at every fix epoch, coasts included (None: off), used
    # where the IMU's mean yaw rate over the preceding fix interval is below nhc_max_rate [rad/s].
    nhc_sigma: float | None = None
    nhc_max_rate: float = 10.0 * DEG


DATASHEET = {"vrw": 70e-6 * G0, "arw": 0.0038 * DEG}  # the upstream drive configuration's densities
# NHC σ 0.25 m/s: the RTS-smoothed drive (all fixes, no NHC) shows the body origin's lateral and
# vertical velocity at 0.08 m/s RMS below the yaw-rate gate, correlated over 1 s (lateral) to 4 s
# (vertical: a small mount offset); at 4 Hz that weighs as white noise of 0.16-0.3 m/s.
DRIVE = Dataset("drive", "drive_0708/imu_1934.csv", "drive_0708/gnss_1934_sf.pos", (180.0, -6.79, 185.35),
                (0.0, 0.0, -0.65), (0.0, -0.05, -0.65), -0.125, nhc_sigma=0.25)
WALK = Dataset("walk", "walk_0827/imu_1730.csv", "walk_0827/gnss_1730_sf.pos", (180.0, 0.0, -90.0),
               (0.0, 0.05, 0.0), (0.0, 0.0, 0.0), 0.0, moving_speed=0.8)
DATASETS = {"drive": DRIVE, "walk": WALK}


def load(ds: Dataset, root: Path = DATA) -> tuple[io.ImuLog, io.Fixes]:
    """The IMU log in body axes on GPST, and the fixes."""
    imu_path = Path(root) / ds.imu_file
    imu = io.read_imu_csv(imu_path, **io.RTKLIB_EXPLORER_IMU, skip_first=ds.skip_records[0], skip_last=ds.skip_records[1],
                          time_tag=io.read_tag(str(imu_path) + ".tag"), time_offset=ds.time_offset)
    return imu.rotated(alignment.mount_dcm(*np.radians(ds.mount_deg))), io.read_pos(Path(root) / ds.pos_file)


@dataclass
class Problem:
    """A filter-ready log: model, prior, ys (T, 3), us, mask (T,), K steps per fix, and per fix
    epoch (J,): time, antenna NED [m] from the origin, withheld flag, coast index (−1 outside)."""

    ds: Dataset
    model: InsModel
    prior: Gaussian
    ys: jax.Array
    us: InsInputs
    mask: jax.Array
    K: int
    t_fix: np.ndarray
    ned_fix: np.ndarray
    withheld: np.ndarray
    coast: np.ndarray
    coasts: list
    alignment: dict = field(default_factory=dict)


def build(ds: Dataset, imu: io.ImuLog, fixes: io.Fixes, coasts="protocol") -> Problem:
    """Align and lay out the log for the filters; see the module docstring. coasts: the
    outages whose fixes are withheld: 'protocol' (:func:`outages`), or a list of (start, end]
    windows in seconds after the first fix ([] for none)."""
    if ds.nhc_sigma is not None and not (math.isfinite(ds.nhc_sigma) and ds.nhc_sigma > 0):
        raise ValueError(f"nhc_sigma must be a positive number of m/s or None, got {ds.nhc_sigma!r}")
    if not ds.nhc_max_rate > 0:
        raise ValueError(f"nhc_max_rate must be positive [rad/s], got {ds.nhc_max_rate!r}")
    fx = fixes.between(imu.t[0] + 0.5, imu.t[-1] - 0.5)
    t_fix = fx.t
    lat0, lon0, h0 = fx.lat[0], fx.lon[0], fx.h[0]
    ned = np.asarray(earth.ned_offset(lat0, h0, fx.lat - lat0, fx.lon - lon0, fx.h - h0))
    speed = np.hypot(fx.velocity[:, 0], fx.velocity[:, 1])
    if not np.isfinite(speed).any() or not (speed > ds.moving_speed).any():
        raise ValueError(f"the fixes need velocities that exceed moving_speed={ds.moving_speed} m/s somewhere: "
                         "the alignment detects motion and takes the heading from them")
    # Static leveling and gyro bias over the parked span before the first motion (less 1 s).
    t_move = alignment.motion_start(t_fix, speed, 0.2)
    still = (imu.t >= t_fix[0]) & (imu.t <= max(t_move - 1.0, t_fix[0] + 1.0))
    roll, pitch = alignment.level(imu.accel[still].mean(0))
    b_g = imu.gyro[still].mean(0)
    # White-noise densities as the log shows them while parked (an idling engine shakes the IMU
    # far beyond its datasheet: 15x the VRW and 37x the ARW on the drive), unless given.
    dt_med = float(np.median(np.diff(imu.t)))
    if ds.white_from == "allan":  # the white-noise terms of the Allan fit (vibration's Gauss-Markov part left out)
        white = {k: float(np.mean([fit_noise(allan_deviation(getattr(imu, k)[still], 1 / dt_med), k, channel=c).white
                                   for c in range(3)])) for k in ("accel", "gyro")}
    elif ds.white_from == "variance":
        white = {k: float(np.sqrt(getattr(imu, k)[still].var(0).mean() * dt_med)) for k in ("accel", "gyro")}
    else:
        raise ValueError(f"white_from must be 'variance' or 'allan', got {ds.white_from!r}")
    vrw = ds.vrw if ds.vrw is not None else white["accel"]
    arw = ds.arw if ds.arw is not None else white["gyro"]
    # Heading: course over ground at the first fix above the trusted speed, carried back.
    jh = int(np.argmax(speed > ds.moving_speed))
    course = math.atan2(fx.velocity[jh, 1], fx.velocity[jh, 0])
    dv, dth, dt, dv_p, dth_p, K = fix_segments(imu, t_fix)
    n_pre = jh * K
    q0 = euler_to_quat(jnp.array([roll, pitch, 0.0]))
    trial = mechanize(NavState(jnp.asarray(lat0), jnp.asarray(lon0), jnp.asarray(h0), jnp.zeros(3), q0),
                      jnp.asarray(dv[:n_pre]), jnp.asarray(dth[:n_pre] - b_g * dt[:n_pre, None]), jnp.asarray(dt[:n_pre]),
                      every=n_pre)
    yaw = alignment.heading_at_start(course, float(quat_to_euler(trial.q_nb[-1])[2]))
    # IMU position at the first fix: the antenna's less the lever arm (through the aligned attitude).
    lever = np.asarray(ds.antenna_offset) - np.asarray(ds.imu_offset)
    use_vel = ds.use_velocity and bool(np.isfinite(fx.velocity).any())
    nhc_point = None if ds.nhc_sigma is None else tuple(-np.asarray(ds.imu_offset))  # body origin from the IMU
    model = InsModel(jnp.array([lat0, lon0, h0]), vrw, arw, lever_arm=tuple(lever),
                     bias_rw=(ds.accel_bias_rw, 0.0, ds.gyro_bias_rw, 0.0), observe_velocity=use_vel,
                     nhc_point=nhc_point)
    q = euler_to_quat(jnp.array([roll, pitch, yaw]))
    sensor = jnp.concatenate([jnp.zeros(3), jnp.zeros(3), jnp.asarray(b_g), jnp.zeros(3)])
    x_ant = pack(NavState(jnp.asarray(lat0), jnp.asarray(lon0), jnp.asarray(h0), jnp.zeros(3), q), sensor)
    offset = np.asarray(model.antenna_position(x_ant))  # lever arm in NED at the start
    x0 = model.retract(x_ant, jnp.concatenate([jnp.asarray(-offset), jnp.zeros(18)]))
    sp, sv, st, sy = ds.init_sigma
    P0 = jnp.diag(jnp.concatenate([jnp.full(3, sp**2), jnp.full(3, sv**2), jnp.array([st**2, st**2, sy**2]),
                                   jnp.full(3, ds.accel_bias_sigma**2), jnp.full(3, ds.accel_sf_sigma**2),
                                   jnp.full(3, ds.gyro_bias_sigma**2), jnp.full(3, ds.gyro_sf_sigma**2)]))
    # One observation per block end (fix j+1 ends block j); σ from the solution, floored.
    J = t_fix.shape[0] - 1
    coasts = outages(t_fix) if isinstance(coasts, str) and coasts == "protocol" else \
        [(t_fix[0] + a, t_fix[0] + b) for a, b in coasts]
    coast_id = np.full(t_fix.shape[0], -1)
    for c, (a, b) in enumerate(coasts):
        coast_id[(t_fix > a) & (t_fix <= b)] = c
    withheld = coast_id >= 0
    sigma = np.maximum(np.nan_to_num(fx.sigma, nan=ds.fix_sigma_floor), ds.fix_sigma_floor)
    y_fix, ok = ned, np.ones_like(ned, bool)
    if use_vel:  # components without a velocity (NaN) are masked out
        v_sig = np.maximum(np.nan_to_num(fx.velocity_sigma, nan=1.0), ds.velocity_sigma_floor)
        y_fix = np.concatenate([ned, np.nan_to_num(fx.velocity)], 1)
        sigma = np.concatenate([sigma, v_sig], 1)
        ok = np.concatenate([ok, np.isfinite(fx.velocity)], 1)
    ok = ok & ~withheld[:, None]
    if nhc_point is not None:  # pseudo-measurements, kept in the coasts; gated by the IMU's own yaw rate
        yaw_rate = dth[:, 2].reshape(J, K).sum(1) / dt.reshape(J, K).sum(1)
        gate = np.concatenate([[False], np.abs(yaw_rate) < ds.nhc_max_rate])
        y_fix = np.concatenate([y_fix, np.zeros((J + 1, 2))], 1)
        sigma = np.concatenate([sigma, np.full((J + 1, 2), ds.nhc_sigma)], 1)
        ok = np.concatenate([ok, np.repeat(gate[:, None], 2, 1)], 1)
    T, m = J * K, y_fix.shape[1]
    ys = np.zeros((T, m))
    ys[K - 1::K] = y_fix[1:]
    sig = np.ones((T, m))
    sig[K - 1::K] = sigma[1:]
    mask = np.zeros((T, m), bool)
    mask[K - 1::K] = ok[1:]
    us = InsInputs(jnp.asarray(dv), jnp.asarray(dth), jnp.asarray(dv_p), jnp.asarray(dth_p), jnp.asarray(dt),
                   jnp.asarray(sig))
    info = {"roll_deg": math.degrees(roll), "pitch_deg": math.degrees(pitch), "yaw_deg": math.degrees(yaw),
            "course_deg": math.degrees(course), "gyro_bias_deg_s": np.degrees(b_g).tolist(),
            "static_s": float(t_move - t_fix[0]), "heading_fix_s": float(t_fix[jh] - t_fix[0]), "K": K,
            "vrw": vrw, "arw": arw}
    return Problem(ds, model, Gaussian(x0, P0), jnp.asarray(ys), us, jnp.asarray(mask), K, t_fix, ned, withheld,
                   coast_id, coasts, info)


def antenna_positions(model: InsModel, means: jax.Array) -> np.ndarray:
    """The antenna's NED positions (J, 3) [m] from the origin of state vectors means (J, 28)."""
    return np.asarray(jax.vmap(model.antenna_position)(means))


def score(pb: Problem, ned_est: np.ndarray) -> dict:
    """Errors [m] of antenna positions ned_est (J, 3) at the fix epochs 1…J: per coast the
    horizontal and vertical error at its end and its largest; their RMS; and the error at the
    epochs whose fix the filter used (pre-update for a filter); see
    :func:`~jaxnav.experiments.metrics.coast_scores`."""
    return coast_scores(pb.ned_fix[1:], pb.coast[1:], len(pb.coasts), ned_est)


def end_matched(pb: Problem, result) -> np.ndarray:
    """Antenna positions (J, 3) at the fix epochs 1…J of a filter result, each coast
    end-matched (:func:`jaxnav.post.end_match`) to the fixes on either side of it: the last
    fix used before it (against the updated solution there) and the first fix back (against
    the prediction before it is applied), so it passes through both. Elsewhere: the predictions."""
    x = antenna_positions(pb.model, result.pred_mean).copy()
    cid, t = pb.coast[1:], pb.t_fix[1:]
    if len(pb.coasts) == 0:
        return x
    ends = np.array([[np.flatnonzero(cid == c)[0] - 1, np.flatnonzero(cid == c)[-1] + 1] for c in range(len(pb.coasts))])
    x[ends[:, 0]] = antenna_positions(pb.model, result.mean[ends[:, 0]])
    return np.asarray(end_match(t, x, t[ends], pb.ned_fix[1:][ends]))


def run(pb: Problem, filters=("EKF", "UKF"), smooth: bool = True, end_matching: bool = True) -> dict:
    """Filter (and smooth, and end-match) the problem; per method the scores, the seconds and
    ``ned``, the antenna positions (J, 3) [m] at the fix epochs 1…J."""
    out = {}
    for name in filters:
        t = time.perf_counter()
        method = FILTERS[name]()
        r = gaussian_filter(pb.model, pb.prior, pb.ys, method=method, us=pb.us, mask=pb.mask, save_every=pb.K)
        jax.block_until_ready(r.mean)
        ned = antenna_positions(pb.model, r.pred_mean)
        out[name] = {**score(pb, ned), "seconds": time.perf_counter() - t, "ned": ned}
        if end_matching:
            t = time.perf_counter()
            ned = end_matched(pb, r)
            out[name + "+EM"] = {**score(pb, ned), "seconds": time.perf_counter() - t, "ned": ned}
        if smooth:
            t = time.perf_counter()
            s = gaussian_smoother(pb.model, pb.prior, r, method=method, us=pb.us, save_every=pb.K)
            jax.block_until_ready(s.mean)
            ned = antenna_positions(pb.model, s.mean)
            out[name + "+" + ("RTS" if name == "EKF" else "URTS")] = {
                **score(pb, ned), "seconds": time.perf_counter() - t, "ned": ned}
        out[name]["sensor_final"] = np.asarray(unpack(r.mean[-1])[1]).tolist()
    return out


def format_table(res: dict) -> str:
    lines = [f"{'method':10s} {'coast RMS max h/v [m]':>22s} {'coast RMS end h/v [m]':>22s} "
             f"{'with fixes RMS h/v [cm]':>24s} {'time [s]':>9s}"]
    for m, s in res.items():
        lines.append(f"{m:10s} {s['rms_max_h']:10.2f} / {s['rms_max_v']:5.2f}   {s['rms_end_h']:10.2f} / "
                     f"{s['rms_end_v']:5.2f}   {100 * s['used_rms_h']:11.1f} / {100 * s['used_rms_v']:5.1f}   "
                     f"{s['seconds']:8.1f}")
    first = next(iter(res))
    lines.append(f"per-coast largest horizontal error [m], {first}: "
                 + " ".join(f"{c['max_h']:.1f}" for c in res[first]["coasts"]))
    return "\n".join(lines)


def plot(pb: Problem, res: dict, path: Path, tag: str) -> None:
    """Two PNGs in ``path``: {tag}_trajectory.png (the fixes, the withheld ones marked, and the
    first filter's, its end-matched and its smoother's tracks drawn over them; beside it, a zoom
    on the coast with the filter's largest error) and {tag}_coast_errors.png (error
    against time since each coast began, per method the median over the coasts with the band
    from the best to the worst coast: the first filter, its smoother and its end-matched
    solution)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = next(iter(res))  # the first filter, its smoother and its end-matched solution
    names = [m for m in res if m.split("+")[0] == first]
    ned = pb.ned_fix
    w = pb.withheld
    fig, axes = plt.subplots(1, 2, figsize=(12, 6), layout="constrained")
    worst = int(np.argmax([c["max_h"] for c in res[first]["coasts"]])) if pb.coasts else None
    for k, ax in enumerate(axes):
        ax.plot(ned[:, 1], ned[:, 0], ".", ms=2 if k == 0 else 5, color="0.55", label="RTK fixes")
        ax.plot(np.where(w, ned[:, 1], np.nan), np.where(w, ned[:, 0], np.nan), lw=4 if k == 0 else 6, color="C3",
                alpha=0.25, label="fixes withheld (coasts)")
        for j, name in enumerate(names):
            est = np.asarray(res[name]["ned"])
            ax.plot(est[:, 1], est[:, 0], lw=0.8 if k == 0 else 1.2, color=f"C{j}", label=f"{name} estimate",
                    zorder=3 + len(names) - j)  # the filter on top: its coast drift is what the zoom shows
        ax.set(xlabel="east [m]", ylabel="north [m]", aspect="equal")
    axes[0].set_title(f"{pb.ds.name}: trajectory and the {len(pb.coasts)} coasts")
    axes[0].legend(loc="best")
    if worst is not None:  # zoom on the coast with the first filter's largest error
        sel = np.flatnonzero(pb.coast == worst)
        box = ned[max(sel[0] - 8, 0):sel[-1] + 8]
        pad = 0.1 * max(np.ptp(box[:, 0]), np.ptp(box[:, 1]), 5.0)
        axes[1].set(xlim=(box[:, 1].min() - pad, box[:, 1].max() + pad), ylim=(box[:, 0].min() - pad, box[:, 0].max() + pad),
                    title=f"coast {worst + 1}, the {first}'s largest error ({res[first]['coasts'][worst]['max_h']:.1f} m)")
    fig.savefig(path / f"{tag}_trajectory.png", dpi=120)
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharex=True)
    cid, t = pb.coast[1:], pb.t_fix[1:]
    for j, name in enumerate(names):
        for ax, key in zip(axes, ("hor", "ver")):
            err = np.asarray(res[name][key])
            curves = [(np.round(t[cid == c] - a, 3), err[cid == c]) for c, (a, _) in enumerate(pb.coasts)]
            grid = np.unique(np.concatenate([c[0] for c in curves]))
            table = np.full((len(curves), grid.size), np.nan)
            for i, (tc, ec) in enumerate(curves):
                table[i, np.searchsorted(grid, tc)] = ec
            ax.fill_between(grid, np.nanmin(table, 0), np.nanmax(table, 0), color=f"C{j}", alpha=0.15, lw=0)
            ax.plot(grid, np.nanmedian(table, 0), color=f"C{j}", lw=1.5, label=f"{name}: median, band best-worst coast")
    for ax, what in zip(axes, ("horizontal", "vertical")):
        ax.set(xlabel="time since coast start [s]", ylabel=f"{what} error [m]", yscale="log")
        ax.legend(loc="lower right")
    fig.suptitle(f"{pb.ds.name}: error during the {len(pb.coasts)} coasts")
    fig.tight_layout()
    fig.savefig(path / f"{tag}_coast_errors.png", dpi=120)
    plt.close(fig)


def report(name: str, noise: str = "measured", filters=("EKF", "UKF"), out: Path | None = None,
           root: Path = DATA, nhc: bool = True) -> dict:
    """Load, align, filter and smooth one log ('drive' or 'walk') with the outage protocol; print
    the table; with ``out``, write {name}_{noise}[_nonhc].json and the two PNGs there. noise:
    'measured' (densities from the parked span) or 'datasheet' (the upstream configuration's);
    nhc: keep the dataset's non-holonomic constraint (if it has one)."""
    import json

    if noise not in ("measured", "datasheet", "allan"):
        raise ValueError(f"noise must be 'measured', 'datasheet' or 'allan', got {noise!r}")
    ds = DATASETS[name] if noise == "measured" else \
        dataclasses.replace(DATASETS[name], **(DATASHEET if noise == "datasheet" else {"white_from": "allan"}))
    tag = f"{name}_{noise}" + ("_nonhc" if not nhc and ds.nhc_sigma is not None else "")
    if not nhc:
        ds = dataclasses.replace(ds, nhc_sigma=None)
    t = time.perf_counter()
    imu, fixes = load(ds, root)
    pb = build(ds, imu, fixes)
    t_read = time.perf_counter() - t
    duration = float(pb.t_fix[-1] - pb.t_fix[0])
    print(f"{name}: {len(imu)} IMU samples, {len(fixes)} fixes, {duration:.0f} s; read + align {t_read:.1f} s; "
          f"{len(pb.coasts)} coasts; " + ", ".join(f"{k} {v:.3g}" for k, v in pb.alignment.items() if isinstance(v, float)),
          flush=True)
    res = run(pb, filters)
    print(format_table(res))
    summary = {"dataset": name, "noise": noise, "nhc_sigma": ds.nhc_sigma, "alignment": pb.alignment, "duration_s": duration,
               "read_align_s": t_read, "coasts": [[float(a), float(b)] for a, b in pb.coasts],
               "methods": {m: {k: v for k, v in r.items() if k not in ("hor", "ver", "ned")} for m, r in res.items()}}
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / f"{tag}.json").write_text(json.dumps(summary, indent=1))
        plot(pb, res, out, tag)
    return summary
