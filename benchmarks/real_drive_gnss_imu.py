"""rtklibexplorer's GNSS_IMU on the drive, with jaxnav's outage protocol and scorer.

    python benchmarks/real_drive_gnss_imu.py --gnss-imu PATH/TO/GNSS_IMU/src [--nhc]

GNSS_IMU (https://github.com/rtklibexplorer/GNSS_IMU, BSD-3) is the loosely coupled
integrator published with the drive; it is not on PyPI, so point ``--gnss-imu`` at the
``src`` folder of a checkout at commit c35774d (the commit whose drive configuration matches
the data's README; later commits changed the functions' signatures). This script imports its
modules (``imu_math``, ``imu_transforms``, ``drive_config``) and drives its functions the way
its ``GNSS_IMU.py`` does, forward only: the IMU rotated by its misalignment, its predict / GNSS
update / yaw alignment / zero-velocity update (and, with ``--nhc``, its non-holonomic update)
with its drive configuration, on the IMU low-passed as its converter does. Inputs come from
jaxnav's readers (same clock, −0.125 s stamp latency), the fixes in jaxnav's coasts are
withheld, and the antenna position predicted at each fix epoch (before that fix's update,
interpolated between the IMU samples around it) is scored by
:func:`jaxnav.experiments.real_data.score`, exactly as jaxnav's filters are. Velocity matching
(a retroactive correction of each coast once GNSS returns) is left out: it is a smoother.
Prints the scores and writes ``benchmarks/results/real_drive_gnss_imu/gnss_imu_drive[_nhc].json``.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import jax
import numpy as np
from numpy.linalg import norm

jax.config.update("jax_enable_x64", True)
from _common import write_results  # noqa: E402
from jaxnav import io  # noqa: E402
from jaxnav.experiments import real_data as R  # noqa: E402
from jaxnav.nav import earth  # noqa: E402
from jaxnav.nav.imu import G0  # noqa: E402

OUT = Path(__file__).parent / "results" / "real_drive_gnss_imu"
FIX, FLOAT, SINGLE = 1, 2, 5


def _config(M, cfg):
    """GNSS_IMU's Kalman-filter configuration object, built as its main script builds it."""
    c = M.LC_KF_Config()
    c.nstates = 15
    root_hz, ug = np.sqrt(cfg.imu_sample_rate), 9.80665e-6
    nf = cfg.imu_noise_factors
    c.attitude_noise_var = (np.deg2rad(cfg.gyro_noise_PSD) * root_hz * nf[0]) ** 2
    c.vel_noise_var = (cfg.accel_noise_PSD * ug * root_hz * nf[1]) ** 2
    c.accel_bias_noise_var = (cfg.accel_bias_PSD * ug * root_hz * nf[2]) ** 2
    c.gyro_bias_noise_var = (np.deg2rad(cfg.gyro_bias_PSD) * root_hz * nf[3]) ** 2
    c.zupt_vel_var, c.zaru_gyro_var = cfg.zupt_vel_SD ** 2, np.deg2rad(cfg.zaru_gyro_SD) ** 2
    c.nhc_vel_var, c.nhc_vel_var_coast = cfg.nhc_vel_SD ** 2, cfg.nhc_vel_SD_coast ** 2
    c.init = cfg.init
    c.init.att_unc = np.deg2rad(cfg.init.att_unc)
    c.init.bias_gyro_unc = np.deg2rad(cfg.init.bias_gyro_unc)
    c.lever_arm_b = np.array(cfg.imu_offset) - np.array(cfg.gnss_offset)
    return c


def _load(src: Path, name: str):
    """GNSS_IMU's module ``name`` from its src folder (registered under its own name, so the
    modules loaded after it import it as they do upstream)."""
    spec = importlib.util.spec_from_file_location(name, src / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def run(src: Path, nhc: bool) -> dict:
    missing = [m for m in ("imu_math.py", "imu_transforms.py", "drive_config.py") if not (Path(src) / m).exists()]
    if missing:
        raise SystemExit(f"--gnss-imu {src}: no {', '.join(missing)} there (point it at GNSS_IMU's src folder)")
    T, M, cfg = (_load(Path(src), name) for name in ("imu_transforms", "imu_math", "drive_config"))

    c = _config(M, cfg)
    ds = R.DRIVE
    imu = io.read_imu_csv(R.DATA / ds.imu_file, **io.RTKLIB_EXPLORER_IMU, skip_first=1, skip_last=1,
                          time_tag=io.read_tag(str(R.DATA / ds.imu_file) + ".tag"), time_offset=cfg.imu_t_off)
    acc = M.Zero_Phase_LP(imu.accel / G0, 10, fs=100)  # its converter: 10 Hz, vertical 5 Hz, in g
    acc[:, 2] = M.Zero_Phase_LP(imu.accel[:, 2] / G0, 5, fs=100)
    gyro = M.Zero_Phase_LP(imu.gyro, 10, fs=100)
    fx = io.read_pos(R.DATA / ds.pos_file)
    pb = R.build(ds, *R.load(ds))
    withheld = set(np.round(pb.t_fix[pb.withheld], 3))

    C_mis = T.Euler_to_CTM(np.deg2rad(np.array(cfg.imu_misalign)))
    r, v, C = T.pvc_LLH_to_ECEF(fx.lat[0], fx.lon[0], fx.h[0], fx.velocity[0], T.Euler_to_CTM([0, 0, 0]))
    lat = fx.lat[0]
    e = 0.0818191908425
    R_geo = 6378137 / np.sqrt(1 - (e * np.sin(lat)) ** 2) * np.sqrt(np.cos(lat) ** 2 + (1 - e**2) ** 2 * np.sin(lat) ** 2)
    gravity = M.Gravity_ECEF(r)
    g = norm(gravity)
    P, bias = M.Initialize_LC_P_matrix(c), np.zeros(6)
    k, t_next, yaw_aligned, still, n_nhc, sum_w = 0, fx.t[1], False, 0, 0, np.zeros(3)
    pred, prev_t, prev_ant = {}, imu.t[0], None
    t0 = time.perf_counter()
    for i in range(len(imu) - 100):  # as its main loop: the last 100 samples are a margin
        t = imu.t[i]
        dt = t - prev_t
        f = C_mis @ acc[i] * g - bias[:3]
        w = C_mis @ gyro[i] - bias[3:]
        if t >= fx.t[0]:
            r, v, C = M.Nav_equations_ECEF(dt, r, v, C, f, w, gravity)
        P = M.LC_KF_Predict(dt, C, v, r, bias, P, f, w, c, gravity, R_geo)
        while t >= t_next:
            k += 1
            ant = M.Lever_Arm(C, v, r, w, c.lever_arm_b)[1]
            if prev_ant is not None and dt > 0:
                pred[k] = prev_ant + (fx.t[k] - prev_t) / dt * (ant - prev_ant)
            if round(fx.t[k], 3) not in withheld:
                gain = {FIX: 1, FLOAT: cfg.float_err_gain}.get(int(fx.quality[k]), cfg.single_err_gain)
                c.pos_meas_SD, c.vel_meas_SD = fx.sigma[k] * gain, fx.velocity_sigma[k] * gain
                r_g, v_g, _ = T.pvc_LLH_to_ECEF(fx.lat[k], fx.lon[k], fx.h[k], fx.velocity[k], np.zeros((3, 3)))
                C, v, r, bias, P = M.LC_KF_GNSS_Update(r_g, v_g, C, v, r, bias, P, f, w, c)
                if cfg.yaw_align and not yaw_aligned and norm(v) > cfg.yaw_align_min_vel and fx.quality[k] == FIX:
                    C_bn = T.pvc_ECEF_to_LLH(r, v, C)[4]
                    C, P = M.Align_Yaw(C, C_bn, fx.velocity[k], P, 1)
                    yaw_aligned = True
            t_next = fx.t[k + 1] if k + 1 < len(fx) else np.inf
        if cfg.zupt_enable:
            still = still + 1 if abs(norm(f) - g) < cfg.zupt_accel_thresh and norm(w) < np.deg2rad(cfg.zupt_gyro_thresh) else 0
            sum_w = w.copy() if still == 1 else sum_w + w
            if still == cfg.zupt_epcoh_count:
                C, v, bias, P = M.LC_KF_ZUPT_Update(C, v, sum_w / still, bias, P, c, 1)
                still = 0
        if nhc:
            n_nhc = n_nhc + 1 if abs(w[2]) < np.deg2rad(cfg.nhc_gyro_thesh) and norm(v) > cfg.nhc_min_vel else 0
            if n_nhc == cfg.nhc_epcoh_count:
                coast = any(a < t <= b for a, b in pb.coasts)
                C, v, bias, P = M.LC_KF_NHC_Update(C, v, w, -np.array(cfg.imu_offset), bias, P, c, coast)
                n_nhc = 0
        C = M.ortho_C(C)
        prev_ant, prev_t = M.Lever_Arm(C, v, r, w, c.lever_arm_b)[1], t
    seconds = time.perf_counter() - t0
    # antenna positions at jaxnav's fix epochs 1..J, as NED from its origin
    fx_in = fx.between(imu.t[0] + 0.5, imu.t[-1] - 0.5)
    lat0, lon0, h0 = fx_in.lat[0], fx_in.lon[0], fx_in.h[0]
    ned = []
    for tf in pb.t_fix[1:]:
        L, lam, h = T.pvc_ECEF_to_LLH(pred[int(np.argmin(np.abs(fx.t - tf)))], np.zeros(3), np.eye(3))[:3]
        ned.append(np.asarray(earth.ned_offset(lat0, h0, L - lat0, lam - lon0, h - h0)))
    s = R.score(pb, np.array(ned))
    return {k: v for k, v in s.items() if k not in ("hor", "ver")} | {"seconds": seconds, "nhc": nhc}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gnss-imu", type=Path, required=True, help="GNSS_IMU's src folder (commit c35774d)")
    ap.add_argument("--nhc", action="store_true", help="enable its non-holonomic update (its drive config: off)")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    s = run(args.gnss_imu, args.nhc)
    print(f"GNSS_IMU{' +NHC' if args.nhc else ''}: coast RMS of max h/v {s['rms_max_h']:.2f} / {s['rms_max_v']:.2f} m, "
          f"RMS at end {s['rms_end_h']:.2f} / {s['rms_end_v']:.2f} m, with fixes {100 * s['used_rms_h']:.1f} / "
          f"{100 * s['used_rms_v']:.1f} cm, {s['seconds']:.0f} s")
    print("per-coast largest horizontal error [m]: " + " ".join(f"{p['max_h']:.1f}" for p in s["coasts"]))
    args.out.mkdir(parents=True, exist_ok=True)
    write_results(args.out, f"gnss_imu_drive{'_nhc' if args.nhc else ''}", data=s)


if __name__ == "__main__":
    main()
