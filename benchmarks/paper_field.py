"""The report's field study (§4.4, Figures 29-31): dual IMU, outages, WCF and end-matching.

    python benchmarks/paper_field.py [--tests 2 5] [--outages 2 4 6] [--runs 20] [--quick]

Per field test and outage length: HG1700 and HG1900 on one platform, EKF and UKF per IMU, then
the wave correlation filter (threshold 0.5) and end-matching (:mod:`jaxnav.experiments.field`);
the standard deviation of the reference point's position error per coordinate at the epochs
inside the outages on the straights, per run, averaged over paired runs with standard errors.
Writes ``benchmarks/results/paper_field/test{N}{tag}.json`` per test (rerun a test to replace
its file) and, from every such file present, ``paper_field.md`` (the tables, the report's
claims beside jaxnav's with a verdict each), ``fig29_test{N}.png`` (errors through consecutive
outages), ``fig30_test{N}.png`` (std per coordinate), ``threshold.png`` (the threshold sweep).
``--fix-sigma N E D --tag _x``: a controlled experiment with fixes of another σ [m];
``--smooth --tag _x``: with IMU 1's RTS/URTS smoother beside the post-processors.
``--quick``: Test 7 cut to 200 m, 2 runs, 6 s outages, EKF only (for the tests).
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
from _verdict import part  # noqa: E402
from _verdict import verdict as rule  # noqa: E402

from jaxnav.core.montecarlo import worker_pool  # noqa: E402
from jaxnav.experiments import field as F  # noqa: E402
from jaxnav.experiments import metrics
from jaxnav.post import end_match, wave_correlation  # noqa: E402

OUT = Path(__file__).parent / "results" / "paper_field"
THRESHOLDS = (-1.0, 0.0, 0.25, 0.5, 0.75, 0.9, 1.01)
# The report's reductions of the position-error std (§4.4.2), as (test, chain, against, {outage: claim});
# a range is what the report gives over all three outage lengths.
R5, R6, R7 = (0.52, 0.69), (0.52, 0.69), (0.50, 0.73)
CLAIMS = [(2, "WCF", "IMU1", {2: 0.11}), (2, "WCF+EM", "IMU1", {2: 0.46, 4: 0.64, 6: 0.76}),
          (2, "WCF+EM", "WCF", {4: 0.55, 6: 0.70}),
          (5, "WCF+EM", "IMU1", dict.fromkeys((2, 4, 6), R5)), (5, "WCF+EM", "WCF", dict.fromkeys((2, 4, 6), (0.46, 0.64))),
          (6, "WCF+EM", "IMU1", dict.fromkeys((2, 4, 6), R6)), (6, "WCF+EM", "WCF", dict.fromkeys((2, 4, 6), (0.44, 0.63))),
          (7, "WCF+EM", "IMU1", dict.fromkeys((2, 4, 6), R7)), (7, "WCF+EM", "WCF", dict.fromkeys((2, 4, 6), (0.43, 0.67)))]
EXAMPLE = 6  # outages of the first run kept for Figure 29


def run_test(test: int, outages, runs: int, chunk: int, filters, length=None, fix_sigma=None, smooth=False,
             pool=None) -> dict:
    out = {"test": test, "length": length, "fix_sigma": fix_sigma, "smooth": smooth, "outages": {}}
    for o in outages:
        cfg = F.FieldConfig(test=test, length=length, outage=o, filters=tuple(filters),
                            fix_sigma=None if fix_sigma is None else tuple(fix_sigma), smooth=smooth)
        t = time.perf_counter()
        r = F.run(cfg, runs=runs, chunk=chunk, thresholds=THRESHOLDS, pool=pool)
        print(f"test {test}, {o} s outages: {r['outages']} outages, setup {r['setup_s']:.0f} s, compile "
              f"{r['compile_s']:.0f} s, run {r['run_s']:.0f} s, wall {time.perf_counter() - t:.0f} s", flush=True)
        ex = r["example"]
        out["outages"][str(o)] = {
            "count": r["outages"], "methods": r["methods"], "std": r["std"].tolist(), "rms": r["rms"].tolist(),
            "kept": r["kept"].tolist(), "sweep": r["sweep"].tolist(), "thresholds": list(THRESHOLDS),
            "filter": filters[-1], "seconds": {k: r[k] for k in ("setup_s", "compile_s", "run_s")},
            "example": {"t": ex["t"][:EXAMPLE].tolist(), "pieces": ex["pieces"][:, :, :EXAMPLE].tolist(),
                        "truth": ex["truth"][:EXAMPLE].tolist(), "x_ends": ex["x_ends"][:EXAMPLE].tolist()}}
    return out


def _mean_se(a, axis=0):
    a = np.asarray(a)
    se = a.std(axis, ddof=1) / np.sqrt(a.shape[axis]) if a.shape[axis] > 1 else np.full(a.mean(axis).shape, np.nan)
    return a.mean(axis), se


def verdict(measured, se, claim) -> str:
    lo, hi = (claim, claim) if np.isscalar(claim) else claim
    if lo - 0.05 <= measured + 2 * se and measured - 2 * se <= hi + 0.05:
        return "reproduced"
    return "partly" if (measured > 0) == (lo > 0) else "not reproduced"


def reductions(r: dict, base: str) -> dict:
    return metrics.reductions({"methods": r["methods"], "std": np.asarray(r["std"])}, base)


def write_report(results: dict, out: Path, fresh: frozenset = frozenset()) -> str:
    lines = ["# Field study (report §4.4): dual IMU, WCF and end-matching", "",
             "Written by `benchmarks/paper_field.py`. Standard deviation of the reference point's position error "
             "[cm] at the epochs inside the outages on the straights (north / east / down), mean over runs ± s.e.; "
             "reduction = 1 − (3-D std) / (3-D std of the last filter with the HG1700 alone), per paired run, "
             "mean ± s.e. IMU1 = HG1700, IMU2 = HG1900 (report Table 6).", ""]
    for stem, res in sorted(results.items()):
        for o, r in res["outages"].items():
            base = f"{r['filter']} IMU1"
            red = reductions(r, base)
            extra = (f", {res['length']} m" if res["length"] else "") + \
                (f", fixes σ {' / '.join(f'{100 * v:g}' for v in res['fix_sigma'])} cm" if res.get("fix_sigma") else "") + \
                (", with IMU 1's smoother" if res.get("smooth") else "")
            lines += [f"## Test {res['test']}{extra}, {o} s outages ({r['count']} outages, {len(r['std'])} runs)", "",
                      f"| method | north | east | down | reduction vs {base} |", "|---|---:|---:|---:|---:|"]
            m, se = _mean_se(np.asarray(r["std"]) * 100)
            for j, name in enumerate(r["methods"]):
                cells = " | ".join(f"{m[j, k]:.2f} ± {se[j, k]:.2f}" for k in range(3))
                lines.append(f"| {name} | {cells} | {100 * red[name][0]:+.0f} ± {100 * red[name][1]:.1f} % |")
            lines.append("")
    lines += ["## The report's findings beside jaxnav's", "",
              "Reduction of the position-error std; a range is the report's over its 2, 4 and 6 s outages. Verdict: "
              "reproduced within 5 points (± 2 s.e.), partly where only the direction agrees.", "",
              "| file | outage | chain | against | report | jaxnav | verdict |", "|---|---|---|---|---:|---:|---|"]
    for test, chain, against, by_outage in CLAIMS:
        for stem in [k for k in sorted(results) if results[k]["test"] == test and results[k]["length"] is None]:
            for o, claim in by_outage.items():
                r = results[stem]["outages"].get(str(o))
                if r is None:
                    continue
                f = r["filter"]
                red, rse = reductions(r, f"{f} {against}")[f"{f} {chain}"]
                c = f"{100 * claim:.0f} %" if np.isscalar(claim) else f"{100 * claim[0]:.0f}-{100 * claim[1]:.0f} %"
                lines.append(f"| {stem} | {o} s | {f} {chain} | {f} {against} | −{c} | {-100 * red:+.0f} ± {100 * rse:.1f} % | "
                             f"{verdict(red, rse, claim)} |")
    lines += ["", "Files with a tag are controlled reruns (see each one's heading for what was changed, e.g. the fixes' σ)."]
    text = "\n".join(lines) + "\n"
    untagged = {k: r for k, r in results.items() if r["length"] is None and k == f"test{r['test']}"}
    # Measured when its oldest source was; a report of files that this run wrote is no replot.
    older = [r["machine"] for k, r in untagged.items() if "machine" in r and k not in fresh]
    oldest = min(older, key=lambda m: m["date"], default=None)
    data = {"findings": field_findings(untagged), "sources": sorted(untagged)} | ({"machine": oldest} if oldest else {})
    write_results(out, "paper_field", text, data)  # the findings judged from the tests' own files, as measured
    return text


def field_findings(results: dict) -> list[dict]:
    """The §4.4 findings, split into parts by benchmarks/_verdict.py's rule: each reduction the
    report gives within 5 points of it (a range: of the range), and the HG1700 alone better than
    the HG1900 alone, per test and outage length (the report's chain: its last filter, the UKF)."""
    chain, grade = [], []
    for stem, res in sorted(results.items()):
        for o, r in res["outages"].items():
            f = r["filter"]
            g, se = reductions(r, f"{f} IMU1")[f"{f} IMU2"]
            grade.append(part(f"HG1700 better than HG1900, test {res['test']}, {o} s", -100 * g, 100 * se, 0.0))
            for test, link, against, by_outage in CLAIMS:
                claim = by_outage.get(int(o)) if test == res["test"] else None
                if claim is None:
                    continue
                lo, hi = (claim, claim) if np.isscalar(claim) else claim
                red, rse = reductions(r, f"{f} {against}")[f"{f} {link}"]
                chain.append(part(f"{link} against {against}, test {test}, {o} s: the report's −{100 * lo:.0f}"
                                  + (f" to −{100 * hi:.0f}" if hi != lo else "") + " %",
                                  100 * (red - (lo + hi) / 2), 100 * rse, 5.0 + 50 * (hi - lo), "closeness"))
    if not chain:
        return []
    return [{"claim": "Field: WCF alone −11 %; WCF + end-matching −46 % (2 s) to −76 % (6 s) against the UKF alone "
                      "(Figs 29-30, Table 7)",
             "measured": f"reductions of the 3-D error std on paired runs, tests {', '.join(sorted(results))}; each "
                         "part below",
             "parts": chain, "verdict": rule(chain),
             "experiment": "paper_field.py: the dual-IMU chain (per-IMU filter, WCF, end-matching) on the same runs; "
                           "controlled reruns in the tagged files (fixes' σ, the smoother)"},
            {"claim": "Field: the HG1700 alone better than the HG1900 alone (Figs 29-30)",
             "measured": "reduction of the HG1900's 3-D error std against the HG1700's, each part below",
             "parts": grade, "verdict": rule(grade),
             "experiment": "paper_field.py: both IMUs through the same filter on the same runs"}]


def plot(results: dict, out: Path) -> None:
    """fig29_test{N}.png (errors through consecutive outages, one run), fig30_test{N}.png (std per
    coordinate and outage, mean ± s.e.), threshold.png (the WCF threshold sweep)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for stem, res in results.items():
        test = stem[4:]
        outs = list(res["outages"])
        f = res["outages"][outs[0]]["filter"]
        show = [f"{f} {m}" for m in ("IMU1", "IMU2", "WCF", "IMU1+EM", "WCF+EM", "IMU1+RTS")
                if f"{f} {m}" in res["outages"][outs[0]]["methods"]]
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharey=True)
        width = 0.8 / len(show)
        for k, (ax, axis) in enumerate(zip(axes, ("north", "east", "down"))):
            for j, name in enumerate(show):
                vals = [np.asarray(res["outages"][o]["std"])[:, res["outages"][o]["methods"].index(name), k] * 100 for o in outs]
                ax.bar(np.arange(len(outs)) + j * width, [v.mean() for v in vals], width,
                       yerr=[_mean_se(v)[1] for v in vals], label=name.replace("IMU1", "HG1700").replace("IMU2", "HG1900").replace("RTS", "smoother"))
            ax.set(xticks=np.arange(len(outs)) + 0.4 - width / 2, xticklabels=[f"{o} s" for o in outs],
                   xlabel="outage (time between used fixes)", title=axis)
        axes[0].set_ylabel("std of position error [cm]")
        axes[-1].legend(fontsize=7)
        fig.suptitle(f"Test {test}: position error inside the outages on the straights, "
                     f"{len(res['outages'][outs[0]]['std'])} runs (Figure 30's form)")
        fig.tight_layout()
        fig.savefig(out / f"fig30_test{test}.png", dpi=120)
        plt.close(fig)
        fig, axes = plt.subplots(len(outs), 1, figsize=(10, 2.6 * len(outs)), squeeze=False)
        for ax, o in zip(axes[:, 0], outs):
            ex = res["outages"][o]["example"]
            pieces, truth, x_ends = (np.asarray(ex[k]) for k in ("pieces", "truth", "x_ends"))
            fi = len(pieces) - 1  # the last filter (the UKF by default)
            L = truth.shape[1] - 1
            for i, t0 in enumerate(ex["t"]):
                tt = t0 + np.arange(L + 1) / 10.0
                p1, p2 = pieces[fi, 0, i], pieces[fi, 1, i]
                wcf = np.asarray(wave_correlation(p1, p2, 0.5))
                em = end_match(tt, wcf, tt[[0, -1]][None], x_ends[i][None])
                for est, lab, c in ((p1, "HG1700", "C0"), (p2, "HG1900", "C1"), (wcf, "WCF", "C2"), (em, "WCF+EM", "C3")):
                    ax.plot(tt, 100 * (est - truth[i])[:, 1], color=c, lw=1.2, label=lab if i == 0 else None)
                ax.plot(tt[[0, -1]], 100 * (x_ends[i] - truth[i][[0, -1]])[:, 1], "k.",
                        label="GNSS at the ends" if i == 0 else None)
            ax.axhline(0, color="0.6", lw=0.6)
            ax.set(ylabel="east error [cm]", title=f"{o} s outages, first run, {res['outages'][o]['filter']}")
        axes[-1, 0].set_xlabel("time [s]")
        axes[0, 0].legend(ncol=5, fontsize=7)
        fig.suptitle(f"Test {test}: consecutive outages on a straight (Figure 29's form)")
        fig.tight_layout()
        fig.savefig(out / f"fig29_test{test}.png", dpi=120)
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    for i, (stem, res) in enumerate(sorted(results.items())):  # a colour per test, a style per outage
        for k, (o, r) in enumerate(res["outages"].items()):
            j, b = r["methods"].index(f"{r['filter']} WCF"), r["methods"].index(f"{r['filter']} IMU1")
            sw = np.asarray(r["sweep"])  # (thresholds, runs, methods, 3)
            ratio = np.sqrt((sw[:, :, j] ** 2).sum(-1)) / np.sqrt((sw[:, :, b] ** 2).sum(-1))
            ax.plot(r["thresholds"], ratio.mean(1), ("o-", "s--", "^:")[k % 3], color=f"C{i}", label=f"{stem}, {o} s")
    ax.axhline(1.0, color="0.5", lw=0.8)
    ax.set(xlabel="WCF threshold (−1: plain average; >1: the chords only)", ylabel="3-D std, WCF / HG1700 alone",
           title="WCF threshold sweep")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "threshold.png", dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tests", type=int, nargs="*", default=[2, 5])
    ap.add_argument("--outages", type=int, nargs="+", default=[2, 4, 6])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--chunk", type=int, default=5, help="runs per vmapped batch (default 5)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes the batches spread over (default 2)")
    ap.add_argument("--filters", nargs="+", default=["EKF", "UKF"], choices=sorted(F.FILTERS))
    ap.add_argument("--quick", action="store_true", help="Test 7 cut to 200 m, 2 runs, 6 s outages, EKF only")
    ap.add_argument("--fix-sigma", type=float, nargs=3, metavar=("N", "E", "D"),
                    help="fix σ [m] instead of RTK's (a controlled experiment; files gain --tag)")
    ap.add_argument("--smooth", action="store_true", help="also score IMU 1's RTS/URTS smoother (files gain --tag)")
    ap.add_argument("--tag", default="", help="suffix of the result file names, e.g. _precise")
    ap.add_argument("--report-only", action="store_true", help="rewrite the report and figures from the files there")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.quick:
        tests, length, args.outages, args.runs, args.filters = [7], 200.0, [6], 2, ["EKF"]
    else:
        tests, length = ([] if args.report_only else args.tests), None
    pool = worker_pool(args.workers) if args.workers > 1 and tests and not args.quick else None
    try:
        for test in tests:
            res = run_test(test, args.outages, args.runs, args.chunk, args.filters, length, args.fix_sigma, args.smooth,
                           pool)
            write_results(args.out, f"test{test}{args.tag}", data=res)
    finally:
        if pool is not None:
            pool.shutdown()
    results = {p.stem: json.loads(p.read_text()) for p in sorted(args.out.glob("test*.json"))}
    print(write_report(results, args.out, frozenset(f"test{t}{args.tag}" for t in tests)))
    plot(results, args.out)
    print(f"wall time {time.perf_counter() - t0:.0f} s")
    if tests:
        record_wall(args.out, __file__, time.perf_counter() - t0, args.quick)


if __name__ == "__main__":
    main()
