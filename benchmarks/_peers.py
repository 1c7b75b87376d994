"""The navigation peers driven on one of jaxnav's laid-out logs (:class:`jaxnav.experiments.
real_data.Problem`), for ``peers_navigation.py``: pyins through its Python API, KF-GINS through
its input files, configuration and output file. Each gets jaxnav's inputs (the IMU in body axes
on GPST, the initial state and its σ, the noise densities, bias σ and random walks, the lever
arm, the fixes jaxnav uses with their σ floored as jaxnav floors them); each returns the
antenna's position at the fix epochs for :func:`jaxnav.experiments.real_data.score`.
"""

from __future__ import annotations

import math
import subprocess
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

from jaxnav.nav import earth
from jaxnav.nav.attitude import euler_to_dcm, quat_to_euler
from jaxnav.nav.ins_model import unpack

DEG_H = math.degrees(1.0) * 3600.0  # rad/s → °/h


def attempt(run, *args):
    """``run(*args)``, or ``{"not_run": why}`` where the peer is not installed or fails: the
    other rows still run."""
    try:
        return run(*args)
    except ImportError as e:
        return {"not_run": f"{e.name} is not installed (pip install '.[bench]')"}
    except (OSError, RuntimeError, ValueError) as e:
        return {"not_run": f"failed: {type(e).__name__}: {str(e)[:200]}"}


def kf_gins_exe(checkout: Path | None) -> tuple[Path | None, str | None]:
    """The built KF-GINS executable in ``checkout``, or None and why not."""
    if checkout is None:
        return None, "no checkout given (--kf-gins DIR)"
    exe = Path(checkout) / "bin" / "KF-GINS"
    return (exe, None) if exe.exists() else (None, f"not built: no {exe} (cmake and make as its README says)")


def lever(pb) -> np.ndarray:
    """The antenna from the IMU [m], body axes (forward-right-down)."""
    cfg = pb.layout.config
    return np.asarray(cfg.antenna_lever_arm) - np.asarray(cfg.imu_lever_arm)


def antenna_ned(pb, t: np.ndarray, lat_deg, lon_deg, h, rph_deg) -> np.ndarray:
    """A peer's IMU trajectory (n,) at times t [s after the first fix] as the antenna's NED
    position [m] from jaxnav's origin at the fix epochs 1…J (J, 3), interpolated linearly."""
    fx = pb.layout.fixes
    lat, lon, h = (np.asarray(a, float) for a in (np.radians(lat_deg), np.radians(lon_deg), h))  # pandas too
    p = np.asarray(earth.ned_offset(fx.lat[0], fx.h[0], lat - fx.lat[0], lon - fx.lon[0], h - fx.h[0]))
    C = np.asarray(jax.vmap(euler_to_dcm)(np.radians(np.asarray(rph_deg))))
    p = p + C @ lever(pb)
    tq = pb.layout.t[1:] - pb.layout.t[0]
    return np.stack([np.interp(tq, t, p[:, i]) for i in range(3)], 1)


def used_fixes(pb):
    """The fixes jaxnav applies (not withheld, not the first, where the prior sits): their
    epochs' times [s after the first fix], indices into the fixes, and the σ jaxnav gives each
    measurement there (n, m) (floored as the layout floors them: positions first, then the
    GNSS velocity's where it is used)."""
    lay = pb.layout
    used = lay.is_fix & ~lay.withheld
    used[0] = False
    sig = np.asarray(lay.us.sigma)[pb.K - 1::pb.K][used[1:]]  # the layout's rows at the epochs 1…J
    return lay.t[used] - lay.t[0], lay.fix[used], sig


def initial(pb):
    """The prior's IMU position (lat, lon [°], h [m]), velocity NED [m/s], roll, pitch, heading
    [°], and the σ of position, velocity [m, m/s], tilt and heading [°]."""
    nav, _ = unpack(pb.layout.prior.mean)
    sd = np.sqrt(np.diag(np.asarray(pb.layout.prior.cov)))
    lla = (math.degrees(float(nav.lat)), math.degrees(float(nav.lon)), float(nav.h))
    return lla, np.asarray(nav.v_ned), np.degrees(np.asarray(quat_to_euler(nav.q_nb))), \
        (sd[0], sd[3], math.degrees(sd[6]), math.degrees(sd[8]))


def pyins_run(pb, imu, nhc: bool) -> tuple[np.ndarray, float]:
    """pyins' ``run_feedback_filter`` (error-state EKF with feedback) on the log: the antenna's
    NED positions at the fix epochs 1…J, and its seconds."""
    import pyins  # noqa: I001  (first: a missing peer is named as itself; pandas comes with it)
    import pandas as pd

    lay, cfg = pb.layout, pb.layout.config
    t0 = lay.t[0]
    k0 = int(np.searchsorted(imu.t, t0))  # the IMU's first sample at or after the prior's epoch
    gyro = imu.gyro[k0:] - lay.alignment.gyro_bias  # the bias jaxnav's prior mean carries
    frame = pd.DataFrame(np.hstack([gyro, imu.accel[k0:]]), index=imu.t[k0:] - t0,
                         columns=["gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"])
    increments = pyins.strapdown.compute_increments_from_imu(frame, "rate")
    lla, vel, rph, (sp, sv, s_tilt, s_head) = initial(pb)
    pva = pd.Series([*lla, *vel, *rph], index=pyins.util.TRAJECTORY_COLS, name=frame.index[0])
    ab, _, gb, _ = cfg.sensor_sigmas()
    a_rw, g_rw = cfg.bias_walks()
    t, fi, sig = used_fixes(pb)
    fx, arm = lay.fixes, lever(pb)
    lla_fix = pd.DataFrame({"lat": np.degrees(fx.lat[fi]), "lon": np.degrees(fx.lon[fi]), "alt": fx.h[fi]}, index=t)
    meas = [_per_epoch(pyins.measurements.Position, sig[:, :3])(lla_fix, 1.0, arm)]
    if cfg.use_velocity:
        ok = np.isfinite(fx.velocity[fi]).all(1)
        v = pd.DataFrame(fx.velocity[fi][ok], index=t[ok], columns=["VN", "VE", "VD"])
        meas.append(_per_epoch(pyins.measurements.NedVelocity, sig[ok, 3:6])(v, 1.0, arm))
    if nhc:
        gate = np.asarray(pb.mask)[pb.K - 1::pb.K, -1]  # jaxnav's own NHC gate at the epochs 1…J
        tn = lay.t[1:][gate] - t0
        body = pd.DataFrame(np.zeros((len(tn), 3)), index=tn, columns=["VX", "VY", "VZ"])
        meas.append(_lateral_vertical(pyins)(body, cfg.nhc_sigma))
    # Its covariance step: its default 0.1 s (finer than jaxnav's once per 0.25 s fix interval),
    # or every IMU step where jaxnav propagates at every step (the walk's hand-held turns).
    step = float(np.median(np.diff(imu.t))) if cfg.covariance_rate == "imu" else 0.1
    start = time.perf_counter()
    r = pyins.filters.run_feedback_filter(
        pva, sp, sv, s_tilt, s_head, increments,
        gyro_model=pyins.inertial_sensor.EstimationModel(bias_sd=gb, noise=lay.noise["arw"], bias_walk=g_rw),
        accel_model=pyins.inertial_sensor.EstimationModel(bias_sd=ab, noise=lay.noise["vrw"], bias_walk=a_rw),
        measurements=meas, time_step=step)
    seconds = time.perf_counter() - start
    tr = r.trajectory
    return antenna_ned(pb, tr.index.to_numpy(), tr["lat"], tr["lon"], tr["alt"],
                       tr[["roll", "pitch", "heading"]].to_numpy()), seconds


def _per_epoch(cls, sigma: np.ndarray):
    """pyins' measurement class ``cls`` with each epoch's own σ (rows of sigma, in the order of
    its data) where pyins takes one σ for all; under cls's own name, by which pyins files the
    innovations."""

    class PerEpoch(cls):
        def compute_matrices(self, time, pva, error_model):
            ret = super().compute_matrices(time, pva, error_model)
            if ret is None:
                return None
            z, H, _ = ret
            return z, H, np.diag(sigma[self.data.index.get_loc(time)][:len(z)] ** 2)

    PerEpoch.__name__ = cls.__name__
    return PerEpoch


def _lateral_vertical(pyins):
    """The non-holonomic constraint as pyins' BodyVelocity less its forward row: the IMU's
    lateral and vertical body velocity observed as zero (jaxnav observes the body origin's; the
    drive's IMU sits 0.65 m above it)."""

    class NonHolonomic(pyins.measurements.BodyVelocity):
        def compute_matrices(self, time, pva, error_model):
            ret = super().compute_matrices(time, pva, error_model)
            return None if ret is None else (ret[0][1:], ret[1][1:], self.R[1:, 1:])

    return NonHolonomic


# KF-GINS models each bias and scale factor as a first-order Gauss-Markov process (σ, one
# correlation time τ for all). With τ long against the log, a σ of q·√(τ/2) gives the same
# driving noise as jaxnav's random walk of density q, and its initial σ is set apart.
KF_GINS_TAU_H = 10.0


def kf_gins_run(pb, imu, exe: Path) -> tuple[np.ndarray, float]:
    """KF-GINS (position-only GNSS updates; it has no velocity or NHC update) on the log, from a
    built executable ``exe``: the antenna's NED positions at the fix epochs 1…J, its seconds."""
    lay, cfg = pb.layout, pb.layout.config
    t0, offset = lay.t[0], 100.0  # KF-GINS reads time as GPS seconds of week (< 604800)
    k0 = int(np.searchsorted(imu.t, t0))
    t_imu = imu.t[k0:] - t0 + offset
    dt = np.diff(t_imu)[:, None]
    inc = lambda x: 0.5 * (x[1:] + x[:-1]) * dt
    lla, vel, rph, (sp, sv, s_tilt, s_head) = initial(pb)
    t, fi, sig = used_fixes(pb)
    fx = lay.fixes
    ab, asf, gb, gsf = cfg.sensor_sigmas()
    a_rw, g_rw = cfg.bias_walks()
    tau = KF_GINS_TAU_H * 3600.0
    vec = lambda v: "[" + ", ".join(f"{float(x):.10g}" for x in np.broadcast_to(v, 3)) + "]"
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        np.savetxt(d / "imu.txt", np.column_stack([t_imu[1:], inc(imu.gyro[k0:]), inc(imu.accel[k0:])]), fmt="%.10f")
        np.savetxt(d / "gnss.txt", np.column_stack([t + offset, np.degrees(fx.lat[fi]), np.degrees(fx.lon[fi]),
                                                    fx.h[fi], sig[:, :3]]), fmt="%.12f")
        (d / "cfg.yaml").write_text("\n".join([
            f"imupath: \"{d / 'imu.txt'}\"", f"gnsspath: \"{d / 'gnss.txt'}\"", f"outputpath: \"{d}\"",
            "imudatalen: 7", f"imudatarate: {round(1.0 / float(np.median(dt)))}",
            f"starttime: {t_imu[1]:.10f}", "endtime: -1",
            f"initpos: {vec(lla)}", f"initvel: {vec(vel)}", f"initatt: {vec(rph)}",
            f"initgyrbias: {vec(lay.alignment.gyro_bias * DEG_H)}", "initaccbias: [0, 0, 0]",
            "initgyrscale: [0, 0, 0]", "initaccscale: [0, 0, 0]",
            f"initposstd: {vec(sp)}", f"initvelstd: {vec(sv)}", f"initattstd: {vec([s_tilt, s_tilt, s_head])}",
            f"initbgstd: {vec(gb * DEG_H)}", f"initbastd: {vec(ab / 1e-5)}",
            f"initsgstd: {vec(gsf * 1e6)}", f"initsastd: {vec(asf * 1e6)}",
            "imunoise:", f"  arw: {vec(lay.noise['arw'] * math.degrees(1.0) * 60.0)}",
            f"  vrw: {vec(lay.noise['vrw'] * 60.0)}",
            f"  gbstd: {vec(g_rw * math.sqrt(tau / 2) * DEG_H)}", f"  abstd: {vec(a_rw * math.sqrt(tau / 2) / 1e-5)}",
            "  gsstd: [0.001, 0.001, 0.001]", "  asstd: [0.001, 0.001, 0.001]",  # jaxnav: no scale-factor walk
            f"  corrtime: {KF_GINS_TAU_H}", f"antlever: {vec(lever(pb))}", ""]))
        start = time.perf_counter()
        run = subprocess.run([str(exe), str(d / "cfg.yaml")], capture_output=True, text=True, check=False)
        seconds = time.perf_counter() - start
        if run.returncode != 0:
            raise RuntimeError(f"KF-GINS exited {run.returncode}: {(run.stdout + run.stderr)[-500:]}")
        nav = np.loadtxt(d / "KF_GINS_Navresult.nav")  # week, time, lat, lon [°], h, v NED, roll, pitch, yaw [°]
    return antenna_ned(pb, nav[:, 1] - offset, nav[:, 2], nav[:, 3], nav[:, 4], nav[:, 8:11]), seconds
