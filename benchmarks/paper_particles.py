"""Reproduce the report's particle-smoother results (../shared/reference/REPORT-DIGEST.md §4).

    python benchmarks/paper_particles.py [--runs 5] [--workers N] [--out DIR] [--proposal block] [--quick]

Hand-held tests, Figures 23 (sweep) and 24 (swing): an HG1900 with 5 Hz camera fixes, the
filters using 5, 2.5, 1, 0.5 and 0.25 Hz of them and scored on the rest (see
:mod:`jaxnav.experiments.handheld`). Smoothers: EKS, UPS(200), RBPS(20) with the report's split
(eqs 37-38), and RBPS(20) with only the attitude sampled (jaxnav's alternative). The score is the
2-D error std on straight and curved sections, averaged over --runs runs (the report: five).

Writes DIR/paper_particles.md (the report's findings beside jaxnav's numbers), .json (with the
``findings`` rows of benchmarks/results/FINDINGS.md), and fig23.png / fig24.png. The report's
figures give bars, not digits; its findings are quoted. RBPS-UPF is the report's own filter
(its split, the sampled states drawn by a UPF); RBPS draws them by the bootstrap proposal.

``--proposal`` is the UPS's (:class:`jaxnav.experiments.handheld.HandheldConfig`): 'block'
(default) fixes each 0.2 s interval's noise along the EKF's path and pushes the particles' and
lineages' sigma points through the interval as one combined step, about 12× faster than
'steps' (every IMU step, the noise at each particle). Where the folder holds a per-step run's
results as ``paper_particles_steps.json``, the Markdown adds the paired per-run difference of
the block UPS from it (the same data and keys).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402
from _common import pct, record_wall, write_results  # noqa: E402
from _handheld_findings import LABELS, findings, verdicts  # noqa: E402

from jaxnav.core.montecarlo import worker_pool  # noqa: E402
from jaxnav.experiments import handheld as H  # noqa: E402
from jaxnav.experiments.metrics import paired_reduction  # noqa: E402

FINDINGS = {
    "sweep": [
        "Straight: UPS and RBPS better than 2 cm from 5 to 0.5 Hz, better than 5 cm at 0.25 Hz.",
        "The EKS slightly worse at 0.5 Hz and clearly worse at 0.25 Hz.",
        "Curved: every smoother near 2 cm up to 1 Hz, 5 cm at 0.5 Hz; RBPS slightly best at 0.25 Hz.",
    ],
    "swing": [
        "Worse than the sweep, especially below 1 Hz; less difference between straight and curved.",
        "UPS and RBPS under 2 cm up to 1 Hz and under 5 cm at 0.5 Hz; RBPS best at every rate.",
        "UPS and RBPS much better than the EKS at 0.25 Hz.",
    ],
}


def summarize(stats: dict) -> dict:
    """{method: {rate: {section: (mean, s.e.) cm}}} over runs."""
    out = {}
    for m, by_rate in stats.items():
        out[m] = {}
        for r, secs in by_rate.items():
            out[m][r] = {}
            for s, v in secs.items():
                v = np.asarray(v)
                out[m][r][s] = (float(v.mean()), float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else 0.0)
    return out


def table(summary: dict, rates, labels) -> list[str]:
    lines = []
    for sec in ("straight", "curved"):
        lines += [f"**{sec}** (2-D error std, cm, mean ± s.e. over runs)", "",
                  "| rate (Hz) | " + " | ".join(labels[m] for m in summary) + " |",
                  "|---|" + "---|" * len(summary)]
        for r in rates:
            cells = [f"{summary[m][r][sec][0]:.2f} ± {summary[m][r][sec][1]:.2f}" for m in summary]
            lines.append(f"| {r:g} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def proposal_check(out: Path, scenario: str, r: dict) -> list[str]:
    """Markdown: the block UPS's paired per-run difference from a per-step run kept beside the
    results (``paper_particles_steps.json``, the same seed), where there is one, beside the
    same for RBPS-att, whose algorithm is the same in both: the control."""
    ref_path = out / "paper_particles_steps.json"
    if r["config"].get("proposal", "steps") != "block" or not ref_path.exists():
        return []
    ref = json.loads(ref_path.read_text()).get(scenario)
    if ref is None or ref["config"].get("proposal", "steps") != "steps" or "UPS" not in r["per_run"]:
        return []
    methods = [m for m in ("UPS", "RBPS-att") if m in r["per_run"] and m in ref["per_run"]]
    rates = [q for q in r["rates"] if str(float(q)) in ref["per_run"]["UPS"]]
    eks = [np.max(np.abs(np.subtract(*(x["per_run"]["EKS"][str(float(rate))][sec] for x in (ref, r)))))
           for rate in rates for sec in ("straight", "curved")] if "EKS" in r["per_run"] and "EKS" in ref["per_run"] else []
    lines = [f"UPS(200), the block proposal against the per-step one (`{ref_path.name}`, {ref['runs']} runs, the "
             "same data and keys): the paired reduction of the per-run 2-D error std (positive: the block proposal "
             "better). RBPS-att(20) is the control: the same smoother in both runs, so its differences show what "
             "rounding-level changes between the two runs' code do to a particle smoother (none where the code is "
             "the same)" + (f"; the EKS's per-run values differ by at most {max(eks):.0e} cm." if eks else "."),
             "", "| rate (Hz) | " + " | ".join(f"{LABELS[m]}, {sec}" for m in methods for sec in ("straight", "curved"))
             + " |", "|---|" + "---|" * (2 * len(methods))]
    for rate in rates:
        cells = [pct(paired_reduction(*(x["per_run"][m][str(float(rate))][sec] for x in (ref, r))))
                 for m in methods for sec in ("straight", "curved")]
        lines.append(f"| {rate:g} | " + " | ".join(cells) + " |")
    return lines + [""]


def plot(path: Path, summary: dict, rates, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    width = 0.8 / len(summary)
    for ax, sec in zip(axes, ("straight", "curved")):
        for i, m in enumerate(summary):
            vals = [summary[m][r][sec][0] for r in rates]
            errs = [summary[m][r][sec][1] for r in rates]
            ax.bar(np.arange(len(rates)) + i * width, vals, width, yerr=errs, label=LABELS[m])
        ax.set_xticks(np.arange(len(rates)) + 0.4 - width / 2, [f"{r:g} Hz" for r in rates])
        ax.axhline(2.0, color="k", lw=0.6, ls="--")
        ax.axhline(5.0, color="k", lw=0.6, ls=":")
        ax.set_title(f"{title}: {sec}")
        ax.set_yscale("log")
    axes[0].set_ylabel("2-D error std [cm]")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=5, help="runs per scenario (default 5, as the report)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--out", default="benchmarks/results/paper_particles", help="output folder")
    ap.add_argument("--quick", action="store_true", help="smoke test: 1 run, two rates, small particle counts")
    ap.add_argument("--replot", action="store_true", help="rewrite the Markdown, findings and figures from the JSON")
    ap.add_argument("--scenarios", nargs="+", default=["sweep", "swing"], choices=["sweep", "swing"])
    ap.add_argument("--methods", nargs="+", default=list(H.METHODS), choices=list(H.METHODS),
                    help="smoothers (default all; RBPS-UPF: the report's split drawn by rbupf)")
    ap.add_argument("--rates", nargs="+", type=float, default=None, help="fix rates [Hz] (default the report's five)")
    ap.add_argument("--proposal", choices=("steps", "block"), default="block",
                    help="the UPS's proposal: sigma points through each 0.2 s interval as one combined step with its "
                         "noise along the EKF's path (default), or through every IMU step")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.replot:
        data = json.loads((out / "paper_particles.json").read_text())
        results = {k: v for k, v in data.items() if k in ("sweep", "swing")}
        for r in results.values():
            r["summary_by_rate"] = {m: {float(k): v for k, v in d.items()} for m, d in r["summary"].items()}
        return write(out, results, {k: data[k] for k in ("wall_s", "wall_s_elapsed", "paused_s", "timing_note",
                                                         "machine") if k in data})
    results = {}
    t0 = time.perf_counter()
    pool = worker_pool(args.workers) if args.workers > 1 and not args.quick else None
    for scenario in ("sweep", "swing"):
        if scenario not in args.scenarios:
            continue
        kw = dict(rates=(1.0, 0.25), ups_particles=20, rbps_particles=10) if args.quick else {}
        if args.rates:
            kw["rates"] = tuple(args.rates)
        cfg = H.HandheldConfig(scenario=scenario, methods=tuple(args.methods), proposal=args.proposal, **kw)
        t = time.perf_counter()
        runs = 1 if args.quick else args.runs
        stats = H.run(cfg, runs=runs, pool=pool)
        elapsed = time.perf_counter() - t
        print(f"{scenario}: {elapsed:.0f} s", file=sys.stderr)
        summary = summarize(stats)
        results[scenario] = {"summary": {m: {str(r): v for r, v in d.items()} for m, d in summary.items()},
                             "per_run": {m: {str(r): v for r, v in d.items()} for m, d in stats.items()},
                             "seconds": elapsed, "config": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__},
                             "runs": runs, "rates": list(cfg.rates), "summary_by_rate": summary}
        write_results(out, "paper_particles", data=_plain(results))  # so far
        jax.clear_caches()
    if pool is not None:
        pool.shutdown()
    wall = time.perf_counter() - t0
    write(out, results, {"wall_s": wall})
    record_wall(out, __file__, wall, args.quick)


def _plain(results: dict) -> dict:
    """The results without their float-keyed summaries ("summary" holds the same by rate name)."""
    return {k: {f: v for f, v in r.items() if f != "summary_by_rate"} for k, r in results.items()}


def write(out: Path, results: dict, extra: dict) -> None:
    """paper_particles.md, .json (with the findings) and the figures from the results."""
    md = ["# Particle smoothers: the report's hand-held tests (Figures 23-24)", ""]
    for fig, scenario in (("fig23", "sweep"), ("fig24", "swing")):
        if scenario not in results:
            continue
        r = results[scenario]
        summary, rates = r["summary_by_rate"], r["rates"]
        md += [f"## {scenario.capitalize()} ({fig}.png)", "", "Report:", ""] + [f"- {f}" for f in FINDINGS[scenario]]
        md += ["", f"jaxnav ({r['runs']} runs, {r['seconds']:.0f} s; the UPS's proposal: "
                   f"{r['config'].get('proposal', 'steps')}):", ""]
        md += table(summary, rates, LABELS) + verdicts(summary, rates) + [""]
        md += proposal_check(out, scenario, r)
        plot(out / f"{fig}.png", summary, rates, scenario)
    rows = findings(results)
    md += ["## Findings", "", "| report's claim | jaxnav measured | verdict |", "|---|---|---|"]
    md += [f"| {f['claim']} | {f['measured']} | {f['verdict']} |" for f in rows] + [""]
    note = f"; {extra['timing_note']}" if extra.get("timing_note") else ""
    md += [f"Wall time {extra['wall_s'] / 60:.1f} min{note}."]
    write_results(out, "paper_particles", "\n".join(md), {**_plain(results), "findings": rows, **extra})
    print("\n".join(md))


if __name__ == "__main__":
    main()
