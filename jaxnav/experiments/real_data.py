"""The INS/GNSS filters on the bundled real logs, scored by simulated GNSS outages (issue 7):
the processing pipeline (:mod:`jaxnav.process`) applied to the two rtklibexplorer logs, with
what their README says about them (:class:`Dataset`, turned into a
:class:`~jaxnav.process.ProcessConfig` by :meth:`Dataset.config`).

Pipeline (:func:`load` → :func:`build` → :func:`run`):
1. Read the IMU log (RTKLIB time tag onto GPST, stamp latency removed) and rotate it into body
   axes; read the RTKLIB solution (σ per fix from the solution itself).
2. Align (:mod:`jaxnav.process.align`): level from the mean specific force while parked, gyro
   biases from the mean rate while parked less Earth rate, heading from the GNSS course once
   driving, carried back to the start through the gyros.
3. Lay out (:mod:`jaxnav.process.layout`): the IMU's intervals split at the fixes, each
   fix-to-fix segment padded at its start with zero-length steps (an exact identity of the
   INS step) to a common length K, so blocks of K steps end exactly at the fixes and the
   filters store only the fix epochs.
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
import numpy as np

from .. import io
from ..core.health import NonFiniteError
from ..filters.gaussian import gaussian_filter
from ..nav.imu import DEG, G0
from ..nav.ins_model import InsModel, unpack
from ..post import end_match
from ..process import layout
from ..process.config import ImuFormat, ProcessConfig
from ..process.layout import Layout
from ..process.pipeline import filter_setup, read_logs
from ..smoothers.rts import gaussian_smoother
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
    # The covariance once per fix interval (the pipeline's default) or at every IMU step: a
    # hand-held unit turns too much within 0.25 s for the interval's summed increments (the
    # walk's coast RMS of max error: 9.38 m per interval, 8.73 m per step).
    covariance_rate: str = "epochs"
    imu_lowpass_hz: tuple | None = None  # (accelerometer, gyro) cut-offs [Hz] of a zero-phase low-pass

    def config(self, coasts="protocol") -> ProcessConfig:
        """These facts as the pipeline's settings, with the outages ``coasts`` ('protocol' or
        (start, end] windows [s after the first fix])."""
        if self.white_from not in ("variance", "allan"):
            raise ValueError(f"white_from must be 'variance' or 'allan', got {self.white_from!r}")
        a_sig, a_sf, g_sig, g_sf = self.accel_bias_sigma, self.accel_sf_sigma, self.gyro_bias_sigma, self.gyro_sf_sigma
        sp, sv, st, sy = self.init_sigma
        fmt = ImuFormat(columns=io.RTKLIB_EXPLORER_IMU["columns"], accel_unit=io.RTKLIB_EXPLORER_IMU["accel_unit"],
                        gyro_unit=io.RTKLIB_EXPLORER_IMU["gyro_unit"], time_unit=io.RTKLIB_EXPLORER_IMU["time_unit"],
                        header=0, skip_first=self.skip_records[0], skip_last=self.skip_records[1],
                        time_tag=Path(self.imu_file).name + ".tag")
        return ProcessConfig(
            noise_from="static" if self.white_from == "variance" else "allan", vrw=self.vrw, arw=self.arw,
            accel_bias_sigma=a_sig, accel_sf_sigma=a_sf, gyro_bias_sigma=g_sig, gyro_sf_sigma=g_sf,
            accel_bias_rw=self.accel_bias_rw, gyro_bias_rw=self.gyro_bias_rw, mount_deg=tuple(self.mount_deg),
            imu_lever_arm=tuple(self.imu_offset), antenna_lever_arm=tuple(self.antenna_offset),
            time_offset=self.time_offset, imu_lowpass_hz=self.imu_lowpass_hz, alignment="course", moving_speed=self.moving_speed,
            heading_sigma_deg=math.degrees(sy), init_sigma=(sp, sv, math.degrees(st)),
            fix_sigma_floor=self.fix_sigma_floor, use_velocity=self.use_velocity,
            velocity_sigma_floor=self.velocity_sigma_floor, nhc_sigma=self.nhc_sigma,
            nhc_max_rate_deg=math.degrees(self.nhc_max_rate),
            outages=coasts if isinstance(coasts, str) else tuple((float(a), float(b)) for a, b in coasts),
            output_rate="fixes", output_point="antenna", covariance_rate=self.covariance_rate, imu_format=fmt)


DATASHEET = {"vrw": 70e-6 * G0, "arw": 0.0038 * DEG}  # the upstream drive configuration's densities
# NHC σ 0.25 m/s: the RTS-smoothed drive (all fixes, no NHC) shows the body origin's lateral and
# vertical velocity at 0.08 m/s RMS below the yaw-rate gate, correlated over 1 s (lateral) to 4 s
# (vertical: a small mount offset); at 4 Hz that weighs as white noise of 0.16-0.3 m/s.
DRIVE = Dataset("drive", "drive_0708/imu_1934.csv", "drive_0708/gnss_1934_sf.pos", (180.0, -6.79, 185.35),
                (0.0, 0.0, -0.65), (0.0, -0.05, -0.65), -0.125, nhc_sigma=0.25)
WALK = Dataset("walk", "walk_0827/imu_1730.csv", "walk_0827/gnss_1730_sf.pos", (180.0, 0.0, -90.0),
               (0.0, 0.05, 0.0), (0.0, 0.0, 0.0), 0.0, moving_speed=0.8, covariance_rate="imu")
DATASETS = {"drive": DRIVE, "walk": WALK}


def load(ds: Dataset, root: Path = DATA) -> tuple[io.ImuLog, io.Fixes]:
    """The IMU log in body axes on GPST, and the fixes."""
    return read_logs(Path(root) / ds.imu_file, Path(root) / ds.pos_file, ds.config())


@dataclass
class Problem:
    """A bundled log laid out for the filters: the dataset, its layout (whose fields it
    forwards: model, prior, ys (T, m), us, mask (T, m), K steps per fix, and per fix epoch
    (J+1,) ned_fix, withheld, coast; see :class:`jaxnav.process.layout.Layout`), the fix epochs
    t_fix (J+1,) [s] and the alignment as plain numbers."""

    ds: Dataset
    layout: Layout
    alignment: dict = field(default_factory=dict)

    def __getattr__(self, name):
        if name == "layout":  # not set yet (copying): no recursion
            raise AttributeError(name)
        return getattr(self.layout, name)

    @property
    def t_fix(self) -> np.ndarray:
        return self.layout.t


def build(ds: Dataset, imu: io.ImuLog, fixes: io.Fixes, coasts="protocol") -> Problem:
    """Align and lay out the log for the filters (:func:`jaxnav.process.layout.build` with
    :meth:`Dataset.config`); see the module docstring. coasts: the outages whose fixes are
    withheld: 'protocol' (:func:`~jaxnav.io.timeline.outages`), or a list of (start, end]
    windows in seconds after the first fix ([] for none)."""
    lay = layout.build(ds.config(coasts), imu, fixes)
    a = lay.alignment
    info = {"method": a.method, "roll_deg": math.degrees(a.roll), "pitch_deg": math.degrees(a.pitch),
            "yaw_deg": math.degrees(a.yaw), "gyro_bias_deg_s": np.degrees(a.gyro_bias).tolist(),
            "static_s": float(a.static[1] - a.static[0]) if a.static else 0.0, "K": lay.K,
            "vrw": lay.noise["vrw"], "arw": lay.noise["arw"]}
    return Problem(ds, lay, info)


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
    """Filter (and smooth, and end-match) the problem as the pipeline does
    (:func:`jaxnav.process.pipeline.filter_setup`: the covariance propagated once per fix
    interval unless ``covariance_rate='imu'``); per method the scores, the seconds and
    ``ned``, the antenna positions (J, 3) [m] at the fix epochs 1…J."""
    out = {}
    for name in filters:
        t = time.perf_counter()
        model, method, (ys, us, mask), every = filter_setup(pb.layout, pb.layout.config.replace(filter=name))
        r = gaussian_filter(model, pb.prior, ys, method=method, us=us, mask=mask, save_every=every)
        jax.block_until_ready(r.mean)
        ned = antenna_positions(pb.model, r.pred_mean)
        out[name] = {**score(pb, ned), "seconds": time.perf_counter() - t, "ned": ned}
        if end_matching:
            t = time.perf_counter()
            ned = end_matched(pb, r)
            out[name + "+EM"] = {**score(pb, ned), "seconds": time.perf_counter() - t, "ned": ned}
        if smooth:
            t = time.perf_counter()
            label = name + "+" + ("RTS" if name == "EKF" else "URTS")
            try:
                s = gaussian_smoother(model, pb.prior, r, method=method, us=us, save_every=every)
            except NonFiniteError as e:  # reported, and the other methods still run
                out[name]["smoother_failed"] = str(e).split(". ")[0]
                print(f"{label}: {out[name]['smoother_failed']}", flush=True)
            else:
                ned = antenna_positions(pb.model, s.mean)
                out[label] = {**score(pb, ned), "seconds": time.perf_counter() - t, "ned": ned}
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
    the table; with ``out``, write {tag}.json and .md, tag = {name}_{noise}[_nonhc], and the two
    PNGs there. noise:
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
    summary = {"tag": tag, "dataset": name, "noise": noise, "nhc_sigma": ds.nhc_sigma, "alignment": pb.alignment, "duration_s": duration,
               "read_align_s": t_read, "coasts": [[float(a), float(b)] for a, b in pb.coasts],
               "methods": {m: {k: v for k, v in r.items() if k not in ("hor", "ver", "ned")} for m, r in res.items()}}
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / f"{tag}.json").write_text(json.dumps(summary, indent=1))
        (out / f"{tag}.md").write_text(f"# {tag}\n\nhorizontal / vertical [m]; with fixes: the 0.25 s prediction "
                                       f"error at the fixes in use [cm]\n\n```\n{format_table(res)}\n```\n")
        plot(pb, res, out, tag)
    return summary
