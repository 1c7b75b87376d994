"""The report's self-calibration study (§4.5, Figures 34-35): calibrate at 26 attitudes, then
navigate a cart survey through GNSS outages with the 27-state EKF seeded four ways.

    python benchmarks/paper_calibration.py [--grades HG1700-lab HG1900] [--outages 2 10 30] [--runs 20]

Per grade and outage length (:mod:`jaxnav.experiments.calibration`): the estimation error of
every calibrated parameter against the truth over the runs (RMS error, mean reported σ, RMS of
error/σ), and the RMS over runs and outages of the 3-D error at each outage's end for the
scenarios original, 3.0, 3.3 and 3.9, paired. Writes ``benchmarks/results/paper_calibration/``
``paper_calibration.{md,json}`` and ``fig34_35.png``. ``--quick``: 2 runs, 30 s per attitude,
2 s outages, the HG1700 only.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

from _common import record_wall, write_results  # noqa: E402
from jaxnav.calib import PARAMETERS  # noqa: E402
from jaxnav.experiments import calibration as C  # noqa: E402

OUT = Path(__file__).parent / "results" / "paper_calibration"


def rms(a, axis=None):
    return np.sqrt(np.mean(np.square(a), axis=axis))


def paired(runs, a: int, b: int) -> tuple[str, str]:
    """Verdict on "scenario a beats scenario b" from the per-run errors (runs, scenarios):
    the mean paired difference against twice its standard error; (verdict, difference)."""
    d = runs[:, a] - runs[:, b]
    se = d.std(ddof=1) / np.sqrt(d.size) if d.size > 1 else np.inf
    word = "reproduced" if d.mean() < -2 * se else ("not reproduced" if d.mean() > 2 * se else "no difference")
    return word, f"{100 * d.mean():+.2f} ± {100 * se:.2f} cm"


def verdicts(res: dict) -> list[str]:
    """The report's §4.5 findings, each with jaxnav's numbers and a verdict."""
    out = []
    for grade, by_outage in res.items():
        first = next(iter(by_outage.values()))
        za = rms(np.asarray(first["accel_err"]) / np.asarray(first["accel_sigma"]), axis=0)
        g9 = np.asarray(first["gyro9_sigma"]).mean(0)
        prior = np.asarray(first["gyro_prior"])
        out.append(f"| {grade} | all 9 accelerometer terms estimable | error/σ RMS {za.min():.2f}-{za.max():.2f}, "
                   f"errors ≪ prior | {'reproduced' if np.all(za < 1.5) else 'not reproduced'} |")
        out.append(f"| {grade} | gyro scale factors and angles not estimable at Earth rate | σ {g9[3:].min():.2g}-{g9[3:].max():.2g} "
                   f"against a prior of {prior[3]:.2g} / {prior[6]:.2g} | {'reproduced' if np.all(g9[3:] > 0.5 * prior[3:]) else 'not reproduced'} |")
        for o, r in by_outage.items():
            runs = rms(np.asarray(r["end_errors"]), axis=2)  # (runs, scenarios): paired over runs
            e = rms(np.asarray(r["end_errors"]), axis=(0, 2))
            w, d = paired(runs, 1, 0)
            out.append(f"| {grade} | {o} s: calibrated accelerometers (3.0) beat the original | "
                       f"{100 * e[0]:.1f} → {100 * e[1]:.1f} cm ({d}) | {w} |")
            if o == min(by_outage, key=float):
                w, d = paired(runs, 3, 2)
                out.append(f"| {grade} | {o} s (short): the 9-parameter gyro solution (3.9) beats the 3-parameter (3.3) | "
                           f"{100 * e[3]:.1f} against {100 * e[2]:.1f} cm ({d}) | {w} |")
            else:
                verdict = " / ".join(paired(runs, 2, k)[0] for k in (0, 1, 3))
                out.append(f"| {grade} | {o} s (longer): calibrated gyro biases (3.3) best | "
                           + " / ".join(f"{s} {100 * v:.1f}" for s, v in zip(C.SCENARIOS, e))
                           + f" cm | 3.3 against original / 3.0 / 3.9: {verdict} |")
    return out


def report(res: dict, out: Path) -> str:
    lines = ["# Self-calibration (report §4.5, Figures 34-35)", "", "Written by `benchmarks/paper_calibration.py`.", ""]
    for grade, by_outage in res.items():
        first = next(iter(by_outage.values()))
        lines += [f"## {grade}: calibration at 26 attitudes, {first['config']['static_s']:.0f} s each, {len(first['accel_err'])} runs",
                  "", "| parameter | accel RMS error | accel mean σ | error/σ RMS | gyro (9-param) RMS error | gyro mean σ |",
                  "|---|---:|---:|---:|---:|---:|"]
        ea, sa = np.asarray(first["accel_err"]), np.asarray(first["accel_sigma"])
        eg, sg = np.asarray(first["gyro9_err"]), np.asarray(first["gyro9_sigma"])
        for j, name in enumerate(PARAMETERS):
            lines.append(f"| {name} | {rms(ea[:, j]):.3g} | {sa[:, j].mean():.3g} | {rms(ea[:, j] / sa[:, j]):.2f} | "
                         f"{rms(eg[:, j]):.3g} | {sg[:, j].mean():.3g} |")
        eb, sb = np.asarray(first["gyro3_err"]), np.asarray(first["gyro3_sigma"])
        lines += ["", f"Gyro biases alone (3-parameter): RMS error {rms(eb):.3g} rad/s, mean σ {sb.mean():.3g}, "
                  f"error/σ RMS {rms(eb / sb):.2f}. Biases in m/s² and rad/s, scale factors and angles dimensionless.", "",
                  "3-D error at the end of each outage [cm], RMS over runs and outages (± s.e. over runs):", "",
                  "| outage | " + " | ".join(C.SCENARIOS) + " |", "|---|" + "---:|" * len(C.SCENARIOS)]
        for o, r in by_outage.items():
            e = np.asarray(r["end_errors"])  # (runs, scenarios, outages)
            per_run = rms(e, axis=2)
            se = per_run.std(axis=0, ddof=1) / np.sqrt(per_run.shape[0]) if per_run.shape[0] > 1 else np.full(4, np.nan)
            lines.append(f"| {o} s | " + " | ".join(f"{100 * rms(e[:, k]):.1f} ± {100 * se[k]:.1f}" for k in range(4)) + " |")
        lines.append("")
    lines += ["## The report's findings beside jaxnav's", "",
              "Position findings judged on the per-run errors, paired: reproduced where the difference exceeds twice its "
              "standard error in the report's direction.", "", "| IMU | finding | jaxnav | verdict |", "|---|---|---|---|",
              *verdicts(res)]
    text = "\n".join(lines) + "\n"
    write_results(out, "paper_calibration", text)
    return text


def plot(res: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(res), figsize=(5.5 * len(res), 4), squeeze=False)
    for ax, (grade, by_outage) in zip(axes[0], res.items()):
        outs = [float(o) for o in by_outage]
        for k, name in enumerate(C.SCENARIOS):
            ax.plot(outs, [100 * rms(np.asarray(r["end_errors"])[:, k]) for r in by_outage.values()], "o-",
                    label=f"scenario {name}")
        ax.set(xlabel="GNSS outage [s]", ylabel="3-D error at outage end, RMS [cm]", title=grade, yscale="log")
        ax.legend(fontsize=8)
    fig.suptitle("Positioning through outages with self-calibrated IMU errors (Figures 34-35's form)")
    fig.tight_layout()
    fig.savefig(out / "fig34_35.png", dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grades", nargs="+", default=["HG1700-lab", "HG1900"])
    ap.add_argument("--outages", type=float, nargs="+", default=[2.0, 10.0, 30.0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--static-s", type=float, default=300.0)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--report-only", action="store_true", help="rewrite the report and figure from the JSON there")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    if args.quick:
        args.grades, args.outages, args.runs, args.static_s = ["HG1700-lab"], [2.0], 2, 30.0
    t0 = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.report_only:
        res = json.loads((args.out / "paper_calibration.json").read_text())
        print(report(res, args.out))
        plot(res, args.out)
        return
    res = {}
    for grade in args.grades:
        res[grade] = {}
        for o in args.outages:
            cfg = C.CalibrationConfig(grade=grade, outage=o, static_s=args.static_s)
            r = C.run(cfg, runs=args.runs)
            r["gyro_prior"] = C.grade_sigmas(C.grade_of(cfg))[1]
            res[grade][f"{o:g}"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()}
            print(f"{grade}, {o:g} s outages: done at {time.perf_counter() - t0:.0f} s", flush=True)
    write_results(args.out, "paper_calibration", data=res)
    print(report(res, args.out))
    plot(res, args.out)
    print(f"wall time {time.perf_counter() - t0:.0f} s")
    record_wall(args.out, __file__, time.perf_counter() - t0, args.quick)


if __name__ == "__main__":
    main()
