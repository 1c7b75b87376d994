"""Does asymmetric IMU noise degrade the EKF and UKF (the report's Figures 8-9 finding), and is
the cause the non-zero mean of eq 36 as printed?

    python benchmarks/paper_apd_bias.py [--runs 20] [--workers N] [--out DIR] [--quick]

The report finds that under APD noise (λ = 2; α = 0.25 gyros, 0.75 accelerometers) "the EKF and
UKF degrade and the UKF is no longer consistently better". jaxnav's APD noise is centred (zero
mean, unit variance, the skewness kept); eq 36 as printed has a mean of ±0.76 σ, a constant
sensor bias the filters do not model. Here the EKF and the UKF (α = 0.15, the report's
default) run on the meander, HG1700, RTK fixes every 1 s and 5 s over baselines of 0, 5 and
10 km (the report's Figure 8: 0-10 km, Table 2's ppm term), under Gaussian, centred APD and
un-centred APD noise, on the same seeds; each law's error std is compared with the Gaussian one
on paired runs (the IMU noise differs between laws, the runs' other draws do not). Writes
DIR/paper_apd_bias.md and .json, with the ``findings`` rows of benchmarks/results/FINDINGS.md,
and prints its wall time.
"""

from __future__ import annotations

import json
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

from _common import pyplot, record_wall, results_dir, study_parser, write_results  # noqa: E402
from _verdict import part  # noqa: E402
from _verdict import verdict as rule  # noqa: E402

from jaxnav.experiments import ins_study as S  # noqa: E402
from jaxnav.experiments import metrics  # noqa: E402

LAWS = ("gaussian", "apd", "apd-uncentred")
INTERVALS = (1.0, 5.0)
ALPHA = 0.15


def worse(a, b) -> tuple[float, float]:
    """Paired increase [%] of per-run values b over a, and its standard error."""
    g, se = metrics.paired_reduction(a, b)
    return -g, se


def main(argv=None) -> None:
    ap = study_parser(__doc__, "4 turns, 4 runs, 1 s fixes at the base station only")
    ap.add_argument("--baselines", type=float, nargs="+", default=[0.0, 5.0, 10.0],
                    help="RTK baselines [km] (default 0 5 10)")
    args = ap.parse_args(argv)
    folder = results_dir(__file__, args.out)
    if args.replot:
        return write(json.loads((folder / "paper_apd_bias.json").read_text()), folder)
    runs = 4 if args.quick else args.runs
    t0 = time.perf_counter()
    pool = S.worker_pool(args.workers) if args.workers > 1 else None
    baselines = [0.0] if args.quick else args.baselines
    data = {"runs": runs, "alpha": ALPHA, "quick": args.quick, "settings": {}}
    try:
        for interval, km in [(i, b) for i in (INTERVALS[:1] if args.quick else INTERVALS) for b in baselines]:
            per_law = {}
            for law in LAWS:
                cfg = S.StudyConfig(interval=interval, alpha=ALPHA, noise=law, baseline=1000.0 * km,
                                    scenario_kwargs={"turns": 4} if args.quick else {})
                t = time.perf_counter()
                per_law[law] = S.run(cfg, runs=runs, chunk=min(runs, 10), progress=False, workers=args.workers,
                                     pool=pool)["filters"]
                print(f"  {interval:g} s, {km:g} km, {law}: {time.perf_counter() - t:.0f} s", file=sys.stderr)
            data["settings"][f"{interval:g} s, {km:g} km"] = {
                law: {f: {"curved": s["curved"], "straight": s["straight"], "nees_mean": s["nees_mean"],
                          # paired against the Gaussian law (same seeds): positive = worse
                          "degradation": {sec: worse(per_law["gaussian"][f]["per_run_std"][sec], s["per_run_std"][sec])
                                          for sec in ("curved", "straight")},
                          "ukf_gain": {sec: metrics.paired_reduction(per_law[law]["EKF"]["per_run_std"][sec],
                                                                     per_law[law]["UKF"]["per_run_std"][sec])
                                       for sec in ("curved", "straight")}}
                      for f, s in filters.items()}
                for law, filters in per_law.items()}
    finally:
        if pool is not None:
            pool.shutdown()
    data["wall_s"] = time.perf_counter() - t0
    write(data, folder)
    record_wall(folder, __file__, data["wall_s"], args.quick)


def write(data: dict, folder) -> None:
    if "settings" not in data:  # results from before the baselines: base-station fixes only
        data["settings"] = {f"{iv} s, 0 km": laws for iv, laws in data.pop("intervals").items()}
    def cm(s, sec):
        return f"{100 * s[sec]['std']:.2f} ± {100 * s[sec]['std_se']:.2f}"

    def pct(g):
        return f"{g[0]:+.1f} ± {g[1]:.1f}"

    lines = ["# Asymmetric IMU noise (the report's Figure 8): centred against eq 36 as printed", "",
             f"Meander, HG1700, RTK fixes; {data['runs']} paired runs; UKF α = {data['alpha']}. Std of the pre-update "
             "3-D error [cm] (mean over runs ± s.e.); degradation: paired increase of the per-run std against "
             "Gaussian noise [%]; UKF gain: paired reduction against the EKF under the same law [%]. Figure: "
             "`fig8.png`.", "",
             "| fixes, baseline | noise | filter | curved std | straight std | degradation, curved | degradation, "
             "straight | UKF gain, curved | UKF gain, straight | NEES/21 |", "|---|---|---|---|---|---|---|---|---|---|"]
    worst, gains = {}, {}
    for setting, laws in data["settings"].items():
        for law, filters in laws.items():
            for f, s in filters.items():
                d, g = s["degradation"], s["ukf_gain"]
                ukf = f == "UKF"
                lines.append(f"| {setting} | {law} | {f} | {cm(s, 'curved')} | {cm(s, 'straight')} | "
                             f"{pct(d['curved'])} | {pct(d['straight'])} | {pct(g['curved']) if ukf else ''} | "
                             f"{pct(g['straight']) if ukf else ''} | {s['nees_mean'] / 21:.2f} |")
                worst[law] = max(worst.get(law, -1e9), d["curved"][0], d["straight"][0])
                if ukf:
                    gains.setdefault(law, []).extend(g[sec][0] for sec in ("curved", "straight"))
    # The report's law is eq 36 with its mean; the centred law is jaxnav's control (in the measured text).
    parts = [part(f"{f} degrades under eq 36's noise, {setting}, {sec}", *s["degradation"][sec], 10.0)
             for setting, laws in data["settings"].items() for f, s in laws["apd-uncentred"].items()
             for sec in ("curved", "straight")]
    verdict = rule(parts)
    span = {law: f"{min(v):+.1f} to {max(v):+.1f} %" for law, v in gains.items()}
    lines += ["", f"Largest degradation against Gaussian noise: centred APD {worst['apd']:+.1f} %, un-centred APD "
              f"{worst['apd-uncentred']:+.1f} % (a degradation counts above +10 % and 2 s.e.). Verdict for 'the EKF and UKF "
              f"degrade under asymmetric noise': **{verdict}**. UKF gain over the EKF, over the settings and sections: "
              f"Gaussian {span['gaussian']}, centred APD {span['apd']}, un-centred APD {span['apd-uncentred']}.", "",
              f"Wall time {data['wall_s']:.0f} s{'; ' + data['timing_note'] if data.get('timing_note') else ''}."]
    data["verdict"] = verdict
    data["findings"] = [{
        "claim": "Under asymmetric (APD) noise the EKF and UKF degrade (Figs 8-9)",
        "measured": f"3-D error std against Gaussian noise: centred APD {worst['apd']:+.1f} %, eq 36 with its mean "
                    f"{worst['apd-uncentred']:+.1f} % (worst of {', '.join(data['settings'])}; curved and straight); "
                    f"UKF gain over the EKF: Gaussian {span['gaussian']}, centred {span['apd']}, eq 36 "
                    f"{span['apd-uncentred']}",
        "parts": parts, "verdict": verdict,
        "experiment": "paper_apd_bias.py: the same runs under Gaussian, centred APD and un-centred APD noise (eq 36's "
                      "mean, +0.76 σ: a 40 °/h gyro bias on an HG1700 filter expecting 1 °/h)"}]
    figure(data, folder)
    write_results(folder, "paper_apd_bias", "\n".join(lines), data)
    print("\n".join(lines))


def figure(data: dict, folder) -> None:
    """The report's Figure 8 layout: error std against baseline, curved (top) and straight
    (bottom) rows, one column per fix interval, one line per filter and noise law."""
    plt = pyplot()
    settings = [(k, float(k.split(" s, ")[0]), float(k.split(", ")[1].split()[0])) for k in data["settings"]]
    intervals = sorted({iv for _, iv, _ in settings})
    fig, axes = plt.subplots(2, len(intervals), figsize=(5 * len(intervals), 6.5), squeeze=False, layout="constrained")
    style = {"gaussian": "-", "apd": "--", "apd-uncentred": ":"}
    for j, iv in enumerate(intervals):
        rows = sorted((km, k) for k, i, km in settings if i == iv)
        for i, sec in enumerate(("curved", "straight")):
            ax = axes[i, j]
            for law in LAWS:
                for c, f in enumerate(("EKF", "UKF")):
                    y = [100 * data["settings"][k][law][f][sec]["std"] for _, k in rows]
                    e = [100 * data["settings"][k][law][f][sec]["std_se"] for _, k in rows]
                    ax.errorbar([km for km, _ in rows], y, e, ls=style[law], color=f"C{c}", marker="o", ms=3,
                                capsize=2, label=f"{f}, {law}")
            ax.set_title(f"{sec} sections, fixes every {iv:g} s", fontsize=9)
            ax.set_xlabel("baseline [km]")
            ax.set_ylabel("3-D error std [cm]")
            ax.set_yscale("log")
    axes[0, 0].legend(fontsize=7)
    fig.savefig(folder / "fig8.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
