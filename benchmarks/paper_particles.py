"""Reproduce the report's particle-smoother results (../shared/reference/REPORT-DIGEST.md §4).

    python benchmarks/paper_particles.py [--runs 5] [--out DIR] [--quick]

Hand-held tests, Figures 23 (sweep) and 24 (swing): an HG1900 with 5 Hz camera fixes, the
filters using 5, 2.5, 1, 0.5 and 0.25 Hz of them and scored on the rest (see
:mod:`jaxnav.experiments.handheld`). Smoothers: EKS, UPS(200), RBPS(20) with the report's split
(eqs 37-38), and RBPS(20) with only the attitude sampled (jaxnav's alternative). The score is the
2-D error std on straight and curved sections, averaged over --runs runs (the report: five).

Writes DIR/paper_particles.md (the report's findings beside jaxnav's numbers), .json, and
fig23.png / fig24.png. The report's figures give bars, not digits; its findings are quoted.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

from _common import write_results  # noqa: E402
from jaxnav.experiments import handheld as H  # noqa: E402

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
LABELS = {"EKS": "EKS", "UPS": "UPS(200)", "RBPS": "RBPS(20)", "RBPS-att": "RBPS-att(20)", "RBPS-UPF": "RBPS-UPF(20)"}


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


def verdicts(summary: dict, rates) -> list[str]:
    """Measured statements against the report's main claims, built from the numbers."""
    lines = []
    low = min(rates)
    for sec in ("straight", "curved"):
        eks = summary["EKS"][low][sec][0]
        for m in ("UPS", "RBPS", "RBPS-att", "RBPS-UPF"):
            if m in summary:
                v = summary[m][low][sec][0]
                rel = "better" if v < eks else "worse"
                lines.append(f"- {sec}, {low:g} Hz: {LABELS[m]} {v:.2f} cm vs EKS {eks:.2f} cm: "
                             f"{rel} by {abs(v - eks) / eks * 100:.0f} %.")
    return lines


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
    ap.add_argument("--out", default="benchmarks/results/paper_particles", help="output folder")
    ap.add_argument("--quick", action="store_true", help="smoke test: 1 run, two rates, small particle counts")
    ap.add_argument("--scenarios", nargs="+", default=["sweep", "swing"], choices=["sweep", "swing"])
    ap.add_argument("--methods", nargs="+", default=list(H.METHODS), choices=list(H.METHODS),
                    help="smoothers (default all; RBPS-UPF: the report's split drawn by rbupf)")
    ap.add_argument("--rates", nargs="+", type=float, default=None, help="fix rates [Hz] (default the report's five)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    md = ["# Particle smoothers: the report's hand-held tests (Figures 23-24)", ""]
    results = {}
    for fig, scenario in (("fig23", "sweep"), ("fig24", "swing")):
        if scenario not in args.scenarios:
            continue
        kw = dict(rates=(1.0, 0.25), ups_particles=20, rbps_particles=10) if args.quick else {}
        if args.rates:
            kw["rates"] = tuple(args.rates)
        cfg = H.HandheldConfig(scenario=scenario, methods=tuple(args.methods), **kw)
        t = time.perf_counter()
        stats = H.run(cfg, runs=1 if args.quick else args.runs)
        elapsed = time.perf_counter() - t
        print(f"{scenario}: {elapsed:.0f} s", file=sys.stderr)
        summary = summarize(stats)
        results[scenario] = {"summary": {m: {str(r): v for r, v in d.items()} for m, d in summary.items()},
                             "per_run": {m: {str(r): v for r, v in d.items()} for m, d in stats.items()},
                             "seconds": elapsed, "config": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__}}
        md += [f"## {scenario.capitalize()} ({fig}.png)", "", "Report:", ""] + [f"- {f}" for f in FINDINGS[scenario]]
        md += ["", f"jaxnav ({args.runs if not args.quick else 1} runs, {elapsed:.0f} s):", ""]
        md += table(summary, cfg.rates, LABELS) + verdicts(summary, cfg.rates) + [""]
        plot(out / f"{fig}.png", summary, cfg.rates, scenario)
        write_results(out, "paper_particles", data=results)  # so far
        jax.clear_caches()
    write_results(out, "paper_particles", "\n".join(md))
    write_results(out, "paper_particles", data=results)
    print("\n".join(md))


if __name__ == "__main__":
    main()
