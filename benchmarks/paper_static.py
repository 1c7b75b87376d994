"""The report's static tests (§4.1, Tables 4-5, Figures 12-13): noise from static records.

    python benchmarks/paper_static.py [--runs 20] [--duration 1000] [--long 14400] [--white-only] [--quick]

Simulates static 100 Hz records of the HG1700 and HG1900 with the noise the report measured
(Tables 4-5: accelerometer VRW, gyro ARW) and the time-correlated terms of
:data:`jaxnav.nav.error_processes.PROCESSES` (bias instability, the HG1900 gyros' drift and rate
random walk, the HG1700 accelerometers' 0.02 / 0.04 Hz lines), biases and scale factors drawn
from the grades; ``--white-only`` drops the time-correlated terms (the old, circular model).
Per grade, ``runs`` paired records (seed i for both IMUs) of ``duration`` s, the report's, give
the periodograms (Figures 12-13's form), the white terms and the gyro bias against Earth rate;
records of ``--long`` s (4 h by default: what the terms need to show in an Allan deviation) give
the Allan fits of every simulated term against its truth. The same analysis runs on the real
drive's parked span (``../shared/data/rtklib-drive-walk``, if present). The findings are judged
by benchmarks/_verdict.py's rule; they check that the simulator and the analysis show what the
report describes, not the IMUs themselves (the terms were chosen from that description).
Writes ``benchmarks/results/paper_static/`` ``paper_static.{md,json}``, ``psd.png``,
``allan.png`` and ``drive_parked_allan.png``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from _common import record_wall, write_results  # noqa: E402
from _static_figures import figures, parked_drive  # noqa: E402
from _verdict import RULE, describe, part  # noqa: E402
from _verdict import verdict as rule  # noqa: E402
from jaxnav.nav import earth  # noqa: E402
from jaxnav.nav import error_processes as E  # noqa: E402
from jaxnav.nav import imu as I  # noqa: E402
from jaxnav.post.allan import allan_deviation, fit_noise  # noqa: E402
from jaxnav.post.spectrum import psd  # noqa: E402

OUT = Path(__file__).parent / "results" / "paper_static"
GRADES = ("HG1700-lab", "HG1900")
LAT = 40.0 * I.DEG
# Report Tables 4-5 (static, measured). The OCR prints the HG1700's white noise as 48e-4, which
# disagrees with its own VRW (2.97e-2 (m/s)/√h = 4.95e-4 m/s²/√Hz); 48e-5 is read here. The
# HG1700's white noise is then below the HG1900's: what makes it "clearly noisier" is below 1 Hz.
REPORT = {"HG1700-lab": {"white": 48e-5, "vrw": 2.97e-2, "gyro_bias": 0.32, "arw": 0.061},
          "HG1900": {"white": 86e-5, "vrw": 5.2e-2, "gyro_bias": -0.76, "arw": 0.039}}
LINES = (0.02, 0.04)  # [Hz] the HG1700 accelerometers' resonances
DECADES = (0.001, 0.01, 0.1)  # [Hz] lower ends of the decades "below 1 Hz" is judged on


def measured_grade(grade: str) -> I.Grade:
    """The grade with Tables 4-5's measured white noise in place of the datasheet's."""
    return dataclasses.replace(I.GRADES[grade], vrw=REPORT[grade]["vrw"] / 60, arw=REPORT[grade]["arw"] * I.DEG_RTH)


def record(grade: str, duration: float, key, processes: bool = True):
    """A level static IMU at 40° N: accelerometer [m/s²] and gyro [rad/s] samples (N, 3), the
    true errors and the error-free rates (gravity and Earth rate in body axes, level)."""
    T, dt = round(duration * 100), 0.01
    g_n, w_n = earth.gravity_ned(jnp.asarray(LAT), jnp.asarray(0.0)), earth.earth_rate_ned(jnp.asarray(LAT))
    inc = I.Increments(jnp.full(T, dt), jnp.broadcast_to(-g_n * dt, (T, 3)), jnp.broadcast_to(w_n * dt, (T, 3)))
    k_imu, k_drift = jax.random.split(key)
    drift = E.sample(k_drift, T, dt, E.PROCESSES[grade]) if processes else None
    meas, err = I.corrupt(k_imu, inc, measured_grade(grade), drift=drift)
    return np.asarray(meas.dv) / dt, np.asarray(meas.dtheta) / dt, err, np.asarray(w_n)


def truth_terms(grade: str, processes: bool) -> dict:
    """What was simulated, per term, SI: accelerometer and gyro white, B, RRW, GM σ."""
    p = E.PROCESSES[grade] if processes else E.ErrorProcess()
    g = measured_grade(grade)
    return {f"{kind}_{name}": v for kind, tp, white in (("accel", p.accel, g.vrw), ("gyro", p.gyro, g.arw))
            for name, v in (("white", white), ("B", tp.bias_instability), ("rrw", tp.rrw), ("gm", tp.gm_sigma))}


def remove_lines(y, rate: float = 100.0):
    """y (N, 3) less its least-squares sinusoids at :data:`LINES` (an Allan deviation cannot
    tell a line from a correlated term, so a line found in the periodogram goes first)."""
    t = np.arange(y.shape[0]) / rate
    A = np.column_stack([f(2 * np.pi * fl * t) for fl in LINES for f in (np.sin, np.cos)] + [np.ones_like(t)])
    coef = np.linalg.lstsq(A, y, rcond=None)[0]
    return y - A[:, :-1] @ coef[:-1]


def allan_terms(acc, gyr) -> dict:
    """Per term the Allan fit's value (lines removed first), averaged over the three axes, SI."""
    out = {}
    for kind, y in (("accel", acc), ("gyro", gyr)):
        ad = allan_deviation(remove_lines(y), 100.0)
        fits = [fit_noise(ad, kind, channel=k) for k in range(3)]
        for name, attr in (("white", "white"), ("B", "bias_instability"), ("rrw", "rate_random_walk"), ("gm", "gm_sigma")):
            out[f"{kind}_{name}"] = float(np.mean([getattr(f, attr) for f in fits]))
    return out


def spectrum_features(acc) -> dict:
    """From one record's accelerometer periodogram: the mean power over each decade of
    :data:`DECADES` (the lines left out), and per line its bin's power over the mean of
    0.01-0.1 Hz's other bins (1 where there is none)."""
    f, p = psd(acc, 100.0, "periodogram")
    p = p.mean(axis=1) if p.ndim == 2 else p
    band = (f >= 0.01) & (f <= 0.1)
    near = np.zeros_like(band)
    for fl in LINES:
        near |= np.abs(f - fl) <= 2.5 * (f[1] - f[0])
    out = {f"power_{lo:g}": float(p[(f >= lo) & (f <= 10 * lo) & ~near].mean()) for lo in DECADES}
    for fl in LINES:
        out[f"line_{fl:g}"] = float(p[np.argmin(np.abs(f - fl))] / p[band & ~near].mean())
    return out


def mean_se(x) -> tuple[float, float]:
    x = np.asarray(x, float)
    return float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size) if x.size > 1 else math.inf)


def db(x) -> tuple[float, float]:
    """10 log10 of a mean ratio over runs, and its s.e. (delta method)."""
    m, se = mean_se(x)
    return 10 * math.log10(m), 10 / math.log(10) * se / m


def findings(res: dict) -> list[dict]:
    a, b = (res[g]["report_length"] for g in GRADES)
    acc = [part(f"HG1700 over HG1900 accelerometer power, {lo:g}-{10 * lo:g} Hz [dB]",
                *db(np.array(a[f"power_{lo:g}"]) / np.array(b[f"power_{lo:g}"])), 3.0) for lo in DECADES]  # paired by seed
    # the report: "peaks in the psd at 0.02 Hz and possibly 0.04 Hz": a clear line, and a visible one
    acc += [part(f"HG1700 accelerometer line at {fl:g} Hz [dB over its neighbours]", *db(a[f"line_{fl:g}"]), size)
            for fl, size in zip(LINES, (10.0, 3.0))]
    acc.append(part("no HG1900 accelerometer line at 0.02 Hz [dB]", *db(b["line_0.02"]), 3.0, "closeness"))
    arw = np.array(a["gyro_white"]) / np.array(b["gyro_white"])
    gyro = [part("HG1700 gyro white noise (ARW) above the HG1900's [%]", *mean_se(100 * (arw - 1)), 10.0),
            part("HG1700 gyro bias against Earth rate below the HG1900's [°/h]",
                 *mean_se(np.array(b["gyro_bias_abs"]) - np.array(a["gyro_bias_abs"])), 0.0)]
    exp = ("paper_static.py: simulated static records (Tables 4-5's white noise, error_processes.PROCESSES), paired "
           "by seed; the terms were chosen from the report's description, so this checks the simulator and the analysis")
    return [{"claim": "Static: the HG1700 accelerometers noisier than the HG1900's, below 1 Hz, with lines at 0.02 and "
                      "0.04 Hz; none in the HG1900's (Fig 12, Table 4)", "measured": "periodograms, each part below",
             "parts": acc, "verdict": rule(acc), "experiment": exp},
            {"claim": "Static: the HG1700 gyros slightly noisier than the HG1900's, their biases against Earth rate "
                      "lower (Fig 13, Table 5)", "measured": "Allan fits and mean outputs, each part below",
             "parts": gyro, "verdict": rule(gyro), "experiment": exp}]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--duration", type=float, default=1000.0)
    ap.add_argument("--long", type=float, default=14400.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--white-only", action="store_true", help="constants and white noise only")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--quick", action="store_true", help="smoke test: 3 runs, 200 s and 2000 s records")
    args = ap.parse_args(argv)
    if args.quick:
        args.runs, args.duration, args.long = 3, 200.0, 2000.0
    t0 = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    processes = not args.white_only
    res, examples = {}, {}
    for grade in GRADES:
        short, long_ = {}, {}
        for r in range(args.runs):  # seed r for both grades: paired
            k_short, k_long = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(args.seed), r))
            acc, gyr, err, w_true = record(grade, args.duration, k_short, processes)
            feats = spectrum_features(acc) | {"gyro_white": allan_terms(acc, gyr)["gyro_white"],
                                              "gyro_bias_abs": float(np.abs(gyr.mean(0) - w_true).mean() / I.DEG_H)}
            la, lg, _, _ = record(grade, args.long, k_long, processes)
            for k, v in feats.items():
                short.setdefault(k, []).append(v)
            for k, v in allan_terms(la, lg).items():
                long_.setdefault(k, []).append(v)
            if r == 0:
                examples[grade] = (acc, gyr, la, lg)
        res[grade] = {"report_length": short, "long": long_, "truth": truth_terms(grade, processes),
                      "report": REPORT[grade], "process": E.PROCESSES[grade].source if processes else "white only"}
        print(f"{grade}: done at {time.perf_counter() - t0:.0f} s", flush=True)
    fs = findings(res)
    lines = ["# Static tests (report §4.1, Tables 4-5, Figures 12-13)", "",
             f"Written by `benchmarks/paper_static.py`: {args.runs} paired runs per IMU, {args.duration:.0f} s records for "
             f"the spectra and {args.long:.0f} s records for the Allan fits, 100 Hz, seed {args.seed}; "
             + ("constants and white noise only." if args.white_only else
                "white noise as Tables 4-5 measured it, plus `jaxnav.nav.error_processes.PROCESSES`."), "",
             "Allan fits against the simulated truth (mean over runs of the three axes' mean, ± s.e.; SI: m/s², rad/s):",
             "", "| IMU | term | truth | recovered | recovered / truth |", "|---|---|---:|---:|---:|"]
    for grade in GRADES:
        for term, t in res[grade]["truth"].items():
            m, se = mean_se(res[grade]["long"][term])
            ratio = f"{m / t:.3f} ± {se / t:.3f}" if t > 0 else "(not simulated)"
            lines.append(f"| {grade} | {term} | {t:.3g} | {m:.3g} ± {se:.2g} | {ratio} |")
    lines += ["", "Per IMU, the report's measured values beside the recovered ones (1000 s records):", "",
              "| IMU | quantity | report | jaxnav, mean ± s.e. over runs |", "|---|---|---:|---:|"]
    for grade in GRADES:
        sh = res[grade]["report_length"]
        m, se = mean_se(np.array(sh["gyro_white"]) / I.DEG_RTH)
        b_m, b_se = mean_se(sh["gyro_bias_abs"])
        lines += [f"| {grade} | ARW [°/√h] | {REPORT[grade]['arw']:.3g} | {m:.3g} ± {se:.2g} |",
                  f"| {grade} | gyro bias vs Earth rate, mean of the axes' sizes [°/h] | {abs(REPORT[grade]['gyro_bias']):.2g} | "
                  f"{b_m:.2g} ± {b_se:.2g} |"]
    lines += ["", "## The report's findings beside jaxnav's", "", RULE, "", "| finding | verdict | parts |", "|---|---|---|"]
    lines += [f"| {f['claim']} | {f['verdict']} | " + "; ".join(describe(p) for p in f["parts"]) + " |" for f in fs]
    drive = parked_drive(args.out)
    if drive:
        res["drive_parked"] = drive
        fmt = lambda v: " / ".join(f"{x:.3g}" for x in np.atleast_1d(v))  # noqa: E731
        lines += ["", f"Real drive, parked span ({drive['seconds']:.0f} s at {drive['rate']:.0f} Hz, engine idling), Allan "
                  "fits per axis:", "", "| quantity | x / y / z | variance-based density (the pipeline's default) |",
                  "|---|---|---|",
                  f"| VRW [(m/s)/√h] | {fmt(drive['fit']['vrw_m_s_rth'])} | {drive['variance_vrw'] * 60:.3g} |",
                  f"| ARW [°/√h] | {fmt(drive['fit']['arw_deg_rth'])} | {drive['variance_arw'] / I.DEG_RTH:.3g} |"]
    lines += ["", speed()]
    text = "\n".join(lines) + "\n"
    write_results(args.out, "paper_static", text, {**res, "findings": fs})
    figures(examples, args.out)  # after the stamp: a rewritten tracked figure would read as uncommitted code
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


if __name__ == "__main__":
    main()
