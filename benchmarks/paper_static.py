"""The report's static tests (§4.1, Tables 4-5, Figures 12-13): noise levels from static records.

    python benchmarks/paper_static.py [--duration 1000] [--resonances] [--seed 0] [--quick]

Simulates 1000 s, 100 Hz static records of the HG1700 and HG1900 (report Table 6 noise; biases
and scale factors drawn from the grades) with jaxnav's IMU model, then recovers from them what
Tables 4-5 list: per axis the accelerometer white-noise density and VRW, the gyro bias against
the known Earth rate and the ARW (Allan fits, :mod:`jaxnav.post.allan`), with the simulated
truth and the report's measured values beside. ``--resonances`` adds the 0.02 Hz and 0.04 Hz
lines the report saw in the HG1700's accelerometers. The same analysis runs on the real drive's
parked span (``../shared/data/rtklib-drive-walk``, if present). Writes
``benchmarks/results/paper_static/`` ``paper_static.{md,json}``, ``psd.png`` (Figures 12-13's
form), ``allan.png`` and ``drive_parked_allan.png``.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

from _common import record_wall, write_results  # noqa: E402
from jaxnav.nav import alignment, earth  # noqa: E402
from jaxnav.nav import imu as I  # noqa: E402
from jaxnav.nav.attitude import euler_to_dcm  # noqa: E402
from jaxnav.post.allan import allan_deviation, fit_noise  # noqa: E402
from jaxnav.post.spectrum import psd  # noqa: E402
from jaxnav.sim import scenarios  # noqa: E402

OUT = Path(__file__).parent / "results" / "paper_static"
# Report Tables 4-5 (static, measured). The OCR prints the HG1700's white noise as 48e-4, which
# disagrees with its own VRW (2.97e-2 (m/s)/√h = 4.95e-4 m/s²/√Hz); 48e-5 is read here.
REPORT = {"HG1700-lab": {"white": 48e-5, "vrw": 2.97e-2, "gyro_bias": 0.32, "arw": 0.061},
          "HG1900": {"white": 86e-5, "vrw": 5.2e-2, "gyro_bias": -0.76, "arw": 0.039}}


def record(grade: str, duration: float, seed: int, resonances: bool):
    """Accelerometer [m/s²] and gyro [rad/s] samples (N, 3) of a static IMU, the true errors,
    and the error-free rates (gravity and Earth rate in body axes)."""
    sc = scenarios.static(duration=duration, rate=100.0)
    meas, err = I.corrupt(jax.random.PRNGKey(seed), sc.imu, I.GRADES[grade])
    dt = np.asarray(sc.imu.dt)[:, None]
    acc, gyr = np.asarray(meas.dv) / dt, np.asarray(meas.dtheta) / dt
    if resonances and grade.startswith("HG1700"):
        t = np.arange(acc.shape[0]) * dt[:, 0]
        acc = acc + 3e-4 * np.sin(2 * np.pi * 0.02 * t)[:, None] + 1.5e-4 * np.sin(2 * np.pi * 0.04 * t)[:, None]
    tr = sc.truth
    C_bn = np.asarray(euler_to_dcm(tr.euler[0])).T
    w_true = C_bn @ np.asarray(earth.earth_rate_ned(tr.lat[0]))
    return acc, gyr, err, w_true


def analyse(acc, gyr, rate, w_true=None):
    fa = [fit_noise(allan_deviation(acc[:, k], rate), "accel") for k in range(3)]
    fg = [fit_noise(allan_deviation(gyr[:, k], rate), "gyro") for k in range(3)]
    out = {"accel_white": [f.white for f in fa], "vrw_m_s_rth": [f.datasheet()["VRW_m_s_rth"] for f in fa],
           "arw_deg_rth": [f.datasheet()["ARW_deg_rth"] for f in fg],
           "accel_bias_instability_mg": [f.datasheet()["bias_instability_mg"] for f in fa],
           "gyro_bias_instability_deg_h": [f.datasheet()["bias_instability_deg_h"] for f in fg]}
    if w_true is not None:
        out["gyro_bias_deg_h"] = ((gyr.mean(0) - w_true) / I.DEG_H).tolist()
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=1000.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--resonances", action="store_true")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--quick", action="store_true", help="smoke test: 200 s records")
    args = ap.parse_args(argv)
    if args.quick:
        args.duration = 200.0
    t0 = time.perf_counter()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    args.out.mkdir(parents=True, exist_ok=True)
    res, lines = {}, ["# Static tests (report §4.1, Tables 4-5)", "",
                      f"Written by `benchmarks/paper_static.py`: {args.duration:.0f} s at 100 Hz, seed {args.seed}"
                      f"{', with the 0.02/0.04 Hz resonances' if args.resonances else ''}. Per axis x / y / z; "
                      "truth = what was simulated (report Table 6 noise, biases drawn from the grade).", "",
                      "| IMU | quantity | truth | recovered | report (measured) |", "|---|---|---|---|---|"]
    fig_p, axp = plt.subplots(2, 2, figsize=(11, 7))
    fig_a, axa = plt.subplots(1, 2, figsize=(11, 4))
    for i, grade in enumerate(("HG1700-lab", "HG1900")):
        g = I.GRADES[grade]
        acc, gyr, err, w_true = record(grade, args.duration, args.seed + i, args.resonances)
        r = analyse(acc, gyr, 100.0, w_true)
        truth = {"accel_white": g.vrw, "vrw_m_s_rth": g.vrw * 60, "arw_deg_rth": g.arw / I.DEG_RTH,
                 "gyro_bias_deg_h": (np.asarray(err.gyro_bias) / I.DEG_H).tolist()}
        res[grade] = {"recovered": r, "truth": truth, "report": REPORT[grade]}
        fmt = lambda v, f="{:.3g}": " / ".join(f.format(x) for x in np.atleast_1d(v))  # noqa: E731
        rep = REPORT[grade]
        lines += [f"| {grade} | accel white noise [m/s²/√Hz] | {fmt(truth['accel_white'])} | {fmt(r['accel_white'])} | {rep['white']:.3g} |",
                  f"| | VRW [(m/s)/√h] | {fmt(truth['vrw_m_s_rth'])} | {fmt(r['vrw_m_s_rth'])} | {rep['vrw']:.3g} |",
                  f"| | gyro bias vs Earth rate [°/h] | {fmt(truth['gyro_bias_deg_h'])} | {fmt(r['gyro_bias_deg_h'])} "
                  f"(± {g.arw / math.sqrt(args.duration) / I.DEG_H:.2g}: ARW/√T) | {rep['gyro_bias']:.3g} |",
                  f"| | ARW [°/√h] | {fmt(truth['arw_deg_rth'])} | {fmt(r['arw_deg_rth'])} | {rep['arw']:.3g} |"]
        for j, (y, unit, name) in enumerate(((acc - acc.mean(0), "(m/s²)²/Hz", "accelerometers"),
                                             (gyr - gyr.mean(0), "(rad/s)²/Hz", "gyros"))):
            f, p = psd(y, 100.0, "periodogram")
            for k, axis in enumerate("xyz"):
                axp[j, i].loglog(f, p[:, k], lw=0.5, label=f"{axis}-axis")
            axp[j, i].set(xlabel="frequency [Hz]", ylabel=f"PSD [{unit}]", title=f"{grade} {name}")
            axp[j, i].legend(fontsize=7)
        for y, kind, ls in ((acc, "accel", "-"), (gyr, "gyro", "--")):
            ad = allan_deviation(y[:, 0], 100.0)
            scale = 1.0 if kind == "accel" else 1 / I.DEG_H
            axa[i].loglog(ad.tau, ad.adev * scale, ls, label=f"{kind} x [{'m/s²' if kind == 'accel' else '°/h'}]")
            axa[i].fill_between(ad.tau, ad.lo * scale, ad.hi * scale, alpha=0.2)
        axa[i].set(xlabel="cluster time τ [s]", ylabel="Allan deviation", title=grade)
        axa[i].legend(fontsize=7)
    fig_p.suptitle("Periodograms of the static records (Figures 12-13's form)")
    fig_p.tight_layout()
    fig_p.savefig(args.out / "psd.png", dpi=110)
    fig_a.tight_layout()
    fig_a.savefig(args.out / "allan.png", dpi=110)
    plt.close("all")
    drive = parked_drive(args.out)
    if drive:
        res["drive_parked"] = drive
        lines += ["", f"Real drive, parked span ({drive['seconds']:.0f} s at {drive['rate']:.0f} Hz, engine idling), Allan "
                  "fits per axis:", "", "| quantity | x / y / z | variance-based density (the pipeline's default) |",
                  "|---|---|---|",
                  f"| VRW [(m/s)/√h] | {fmt(drive['fit']['vrw_m_s_rth'])} | {drive['variance_vrw'] * 60:.3g} |",
                  f"| ARW [°/√h] | {fmt(drive['fit']['arw_deg_rth'])} | {drive['variance_arw'] / I.DEG_RTH:.3g} |",
                  f"| accel bias instability [mg] | {fmt(drive['fit']['accel_bias_instability_mg'])} | |",
                  f"| gyro bias instability [°/h] | {fmt(drive['fit']['gyro_bias_instability_deg_h'])} | |"]
    lines += ["", speed()]
    text = "\n".join(lines) + "\n"
    write_results(args.out, "paper_static", text)
    write_results(args.out, "paper_static", data=res)
    print(text)
    print(f"wall time {time.perf_counter() - t0:.0f} s")
    record_wall(args.out, __file__, time.perf_counter() - t0, args.quick)


def speed() -> str:
    """Timings: the Allan deviation of 1 h at 400 Hz × 6 channels, and a 26-attitude calibration
    with and without its compilation (medians of 3; the compiled solver is cached per process)."""
    import warnings

    from jaxnav.calib import calibrate_imu

    rng = np.random.default_rng(0)
    y = rng.standard_normal((1_440_000, 6))
    runs = []
    for _ in range(3):
        t = time.perf_counter()
        allan_deviation(y, 400.0)
        runs.append(time.perf_counter() - t)
    d = rng.standard_normal((26, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    acc = 9.80 * d[:, None, :] + 1e-3 * rng.standard_normal((26, 3000, 3))
    gyr = 7.29e-5 * d[:, None, :] + 1e-5 * rng.standard_normal((26, 3000, 3))
    cal = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for _ in range(3):
            t = time.perf_counter()
            calibrate_imu(acc, gyr, 0.7, 200.0)
            cal.append(time.perf_counter() - t)
    return (f"Speed (this machine): Allan deviation of 1.44 M samples × 6 channels {np.median(runs):.2f} s (median of 3); "
            f"26-attitude calibration of both triads {cal[0]:.2f} s with compilation, {np.median(cal[1:]):.3f} s after.")


def parked_drive(out: Path) -> dict | None:
    """Allan analysis of the real drive's parked span (None without the data)."""
    from jaxnav.experiments import real_data as R
    import matplotlib.pyplot as plt

    if not R.DATA.exists():
        return None
    imu, fixes = R.load(R.DRIVE)
    speed = np.hypot(fixes.velocity[:, 0], fixes.velocity[:, 1])
    t_move = alignment.motion_start(fixes.t, speed, 0.2)
    still = (imu.t >= fixes.t[0]) & (imu.t <= t_move - 1.0)
    dt = float(np.median(np.diff(imu.t[still])))
    fit = analyse(imu.accel[still], imu.gyro[still], 1 / dt)
    fig, ax = plt.subplots(figsize=(6, 4))
    for y, kind, scale in ((imu.accel[still], "accel [m/s²]", 1.0), (imu.gyro[still], "gyro [°/h]", 1 / I.DEG_H)):
        ad = allan_deviation(y, 1 / dt)
        for k, axis in enumerate("xyz"):
            ax.loglog(ad.tau, ad.adev[:, k] * scale, label=f"{kind} {axis}")
    ax.set(xlabel="cluster time τ [s]", ylabel="Allan deviation", title="real drive, parked span (engine idling)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "drive_parked_allan.png", dpi=110)
    plt.close(fig)
    return {"seconds": float(imu.t[still][-1] - imu.t[still][0]), "rate": 1 / dt, "fit": fit,
            "variance_vrw": float(np.sqrt(imu.accel[still].var(0).mean() * dt)),
            "variance_arw": float(np.sqrt(imu.gyro[still].var(0).mean() * dt))}


if __name__ == "__main__":
    main()
