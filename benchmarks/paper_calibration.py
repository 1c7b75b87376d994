"""The report's self-calibration study (§4.5, Figures 34-35): calibrate at 26 attitudes, then
navigate a 25-minute cart survey through GNSS outages with the 27-state EKF seeded seven ways.

    python benchmarks/paper_calibration.py [--grades HG1700-lab HG1900] [--outages 2 10 30] [--runs 20]

Per grade and outage length (:mod:`jaxnav.experiments.calibration`): the attitudes the
report's rule chooses, the estimation error of every calibrated parameter against the truth
over the runs (RMS error, mean σ and internal σ, RMS of error/σ), and the RMS over runs and
outages of the 3-D error at each outage's end for the scenarios original, 3.0, 3.3 and 3.9 (on
the rule's attitudes) and 3.0/26, 3.3/26, 3.9/26 (on all 26), paired, with the findings judged
by benchmarks/_verdict.py's rule. Writes ``benchmarks/results/paper_calibration/``
``paper_calibration.{md,json}`` and ``fig34_35.png``. ``--quick``: 2 runs, 30 s per attitude,
a 4-lane survey, 2 s outages, the HG1700 only.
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
from _verdict import RULE, describe, part  # noqa: E402
from _verdict import verdict as rule  # noqa: E402
from jaxnav.calib import PARAMETERS  # noqa: E402
from jaxnav.experiments import calibration as C  # noqa: E402

OUT = Path(__file__).parent / "results" / "paper_calibration"
QUICK_SURVEY = (("speed", 1.0), ("straight", 20.0), ("spacing", 2.5), ("turns", 3), ("rate", 50.0))


GAIN = 2.0  # [%] the smallest relative change of the end-of-outage error a finding counts


def rms(a, axis=None):
    return np.sqrt(np.mean(np.square(a), axis=axis))


def gain(r: dict, better: str, worse: str) -> tuple[float, float]:
    """How much lower scenario ``better``'s end-of-outage RMS is than ``worse``'s, in % of
    ``worse``'s, paired over runs (mean of the per-run relative differences ± its s.e.)."""
    per_run = rms(np.asarray(r["end_errors"]), axis=2)  # (runs, scenarios)
    a, b = (per_run[:, C.SCENARIOS.index(s)] for s in (better, worse))
    d = 100 * (b - a) / b
    return float(d.mean()), float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else float("inf")


def findings(res: dict) -> list[dict]:
    """The §4.5 findings, split into parts by benchmarks/_verdict.py's rule."""
    est, pos, short, long_, hg19 = [], [], [], [], []
    for grade, by_outage in res.items():
        first = next(iter(by_outage.values()))
        n = len(first["accel_err"])
        ratio = rms(np.asarray(first["accel_err"]), axis=0) / np.asarray(first["accel_prior"])
        worst = int(np.argmax(ratio))
        est.append(part(f"{grade}: all 9 accelerometer terms estimated (100 − worst RMS error in % of its prior σ, "
                        f"{PARAMETERS[worst]})", 100 * (1 - ratio[worst]), 100 * ratio[worst] / np.sqrt(2 * n), 50.0))
        kept = np.asarray(first["gyro9_sigma"])[:, 3:] / np.asarray(first["gyro_prior"])[3:]
        est.append(part(f"{grade}: gyro scale factors and angles not estimable at Earth rate (smallest posterior σ in % "
                        "of the prior's, above 50)", 100 * kept.mean(0).min() - 50,
                        100 * kept.std(0, ddof=1).max() / np.sqrt(n), 0.0))
        for o, r in by_outage.items():
            pos.append(part(f"{grade}, {o} s: 3.0 against the original", *gain(r, "3.0", "original"), GAIN))
            if o == min(by_outage, key=float):
                short.append(part(f"{grade}, {o} s: 3.9 against 3.3", *gain(r, "3.9", "3.3"), GAIN))
            else:
                long_ += [part(f"{grade}, {o} s: 3.3 against {s}", *gain(r, "3.3", s), GAIN) for s in ("original", "3.0", "3.9")]
                if grade == "HG1900":
                    hg19.append(part(f"HG1900, {o} s: the original against 3.3", *gain(r, "original", "3.3"), 0.0))
    exp = ("paper_calibration.py: per run one IMU's errors and time-correlated drift over one session (26 attitudes × 5 "
           "min, 10 min to mount, a 25 min survey), calibrated on the report's rule's attitudes, then the same survey "
           "and outages for every scenario (paired)")
    rows = [("Self-calibration: all 9 accelerometer parameters estimable; of the gyros only the biases, at Earth rate "
             "(§4.5.1)", est, "RMS errors against the simulated truth and posterior σ against the prior, each part below"),
            ("Self-calibration: the 9 calibrated accelerometer terms (3.0) improve positioning through outages "
             "(Figs 34-35)", pos, f"end-of-outage 3-D RMS, paired relative gain ≥ {GAIN:g} %, each part below"),
            ("Self-calibration, short (2 s) outages: the 9-parameter gyro solution (3.9) beats the 3-parameter one (3.3) "
             "for both IMUs (Figs 34-35)", short, "as above"),
            ("Self-calibration, longer outages: the calibrated gyro biases alone (3.3) generally best (Figs 34-35)", long_,
             "as above"),
            ("Self-calibration, longer outages: no improvement for the HG1900, in fact the opposite (Fig 35)", hg19,
             "the original's gain over 3.3 (positive: the report's 'opposite')")]
    return [{"claim": c, "measured": m, "parts": p, "verdict": rule(p), "experiment": exp} for c, p, m in rows if p]


def report(res: dict) -> str:
    lines = ["# Self-calibration (report §4.5, Figures 34-35)", "", "Written by `benchmarks/paper_calibration.py`.", ""]
    for grade, by_outage in res.items():
        first = next(iter(by_outage.values()))
        sub = np.asarray(first["subset"])
        lines += [f"## {grade}: calibration at 26 attitudes, {first['config']['static_s']:.0f} s each, {len(sub)} runs",
                  "", "The report's rule (the prefix of the attitudes with the smallest internal σ) chose n = "
                  + ", ".join(f"{v}" for v in sub) + f" attitudes (median {np.median(sub):.0f}; the report's: 10).", "",
                  "| parameter | accel RMS error | accel mean σ | internal σ | error/σ RMS | all 26: RMS error | gyro (9-param) "
                  "RMS error | gyro mean σ |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
        ea, sa, ia = (np.asarray(first[f"accel_{q}"]) for q in ("err", "sigma", "internal"))
        e26 = np.asarray(first["accel/26_err"])
        eg, sg = np.asarray(first["gyro9_err"]), np.asarray(first["gyro9_sigma"])
        for j, name in enumerate(PARAMETERS):
            lines.append(f"| {name} | {rms(ea[:, j]):.3g} | {sa[:, j].mean():.3g} | {ia[:, j].mean():.3g} | "
                         f"{rms(ea[:, j] / sa[:, j]):.2f} | {rms(e26[:, j]):.3g} | {rms(eg[:, j]):.3g} | {sg[:, j].mean():.3g} |")
        eb, sb, b26 = (np.asarray(first[k]) for k in ("gyro3_err", "gyro3_sigma", "gyro3/26_err"))
        lines += ["", f"Gyro biases alone (3-parameter): RMS error {rms(eb):.3g} rad/s ({rms(eb) / 4.8481e-6:.2g} °/h; all 26: "
                  f"{rms(b26) / 4.8481e-6:.2g} °/h), mean σ {sb.mean():.3g}, error/σ RMS {rms(eb / sb):.2f}. The truth is "
                  "the constant bias plus the drift's mean over the attitudes used. Biases in m/s² and rad/s, scale factors "
                  "and angles dimensionless.", "",
                  "3-D error at the end of each outage [cm], RMS over runs and outages (± s.e. over runs):", "",
                  "| outage | outages per run | " + " | ".join(C.SCENARIOS) + " |", "|---|---:|" + "---:|" * len(C.SCENARIOS)]
        for o, r in by_outage.items():
            e = np.asarray(r["end_errors"])  # (runs, scenarios, outages)
            per_run = rms(e, axis=2)
            se = per_run.std(axis=0, ddof=1) / np.sqrt(per_run.shape[0]) if per_run.shape[0] > 1 else np.full(e.shape[1], np.nan)
            lines.append(f"| {o} s | {e.shape[2]} | " + " | ".join(f"{100 * rms(e[:, k]):.1f} ± {100 * se[k]:.1f}"
                                                                for k in range(e.shape[1])) + " |")
        lines.append("")
    fs = findings(res)
    lines += ["## The report's findings beside jaxnav's", "", RULE, "", f"A position part needs a paired gain of {GAIN:g} % "
              "of the end-of-outage RMS and 2 s.e.", "", "| finding | verdict | parts |", "|---|---|---|"]
    lines += [f"| {f['claim']} | {f['verdict']} | " + "; ".join(describe(p) for p in f["parts"]) + " |" for f in fs]
    return "\n".join(lines) + "\n"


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
        data = json.loads((args.out / "paper_calibration.json").read_text())
        res = {k: v for k, v in data.items() if k not in ("findings", "machine")}
        text = report(res)
        write_results(args.out, "paper_calibration", text, {**data, "findings": findings(res)})
        print(text)
        plot(res, args.out)
        return
    res = {}
    for grade in args.grades:
        res[grade] = {}
        for o in args.outages:
            cfg = C.CalibrationConfig(grade=grade, outage=o, static_s=args.static_s,
                                      **({"survey": QUICK_SURVEY} if args.quick else {}))
            r = C.run(cfg, runs=args.runs)
            r["accel_prior"], r["gyro_prior"] = C.grade_sigmas(C.grade_of(cfg))
            res[grade][f"{o:g}"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()}
            print(f"{grade}, {o:g} s outages: done at {time.perf_counter() - t0:.0f} s", flush=True)
    text = report(res)
    write_results(args.out, "paper_calibration", text, {**res, "findings": findings(res)})
    print(text)
    plot(res, args.out)
    print(f"wall time {time.perf_counter() - t0:.0f} s")
    record_wall(args.out, __file__, time.perf_counter() - t0, args.quick)


if __name__ == "__main__":
    main()
