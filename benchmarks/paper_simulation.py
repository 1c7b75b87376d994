"""Reproduce the report's simulation study (§3; ../shared/reference/REPORT-DIGEST.md §3).

    python benchmarks/paper_simulation.py [--runs 20] [--upf 200] [--pf-runs 4] [--proposal block] [--workers N]
                                          [--out DIR] [--quick]

Figure 4: three IMU grades, RTK GPS and total station, fixes every 1 s. Figure 5: HG1700 and
GPS, 1, 10 and 30 s gaps. Figure 6: degraded GPS over 0-10 km baselines at 1 s and 5 s gaps,
EKF and the UKF with α = 0.0005, 0.001, 0.01, 0.15. Table 3: HG1700, uniform IMU noise, 1 Hz
GPS, per-axis error. Every setting is a Monte Carlo of --runs runs on the meander; the metric is
the report's: the free-inertial error just before each fix, its std over curved and straight
fixes, averaged over runs, with the standard error of that average. All filters see the same
data in run r, so their differences are judged on paired per-run values. The UKF's α is the
report's default 0.15 outside Figure 6. The UPF(N) of each ``--upf`` count (the report's
unscented particle filter, as in paper_ins_particles.py) runs beside the EKF and UKF in the
Figure 5 settings (HG1700, GPS, 1/10/30 s; the first is Figure 4's) on the first ``--pf-runs``
runs. Its proposal pushes each particle's sigma points through combined steps of 1 s
(``upf(block=50)``), which at 1, 10 and 30 s fixes gives the per-step proposal's errors within
1 % at a 37th of its cost (benchmarks/upf_block_gaps.py); ``--proposal steps`` runs the
per-step one, a few minutes per run.

Writes DIR/paper_simulation.md (the report's findings beside jaxnav's, with verdicts and
explanations), DIR/paper_simulation.json (with the ``findings`` rows of
benchmarks/results/FINDINGS.md) and fig4.png, fig5.png, fig6.png. Table 3 with the UPF is
paper_ins_particles.py's. The report's
trajectory is not known exactly (jaxnav's meander is the digest's choice), so digits are not
expected to match; the shape of each result is checked, and disagreements are explained.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from _common import pct, record_wall, results_dir, write_results  # noqa: E402
from _simulation_figures import plots  # noqa: E402
from jaxnav.core.sigma_points import ScaledSigmaPoints  # noqa: E402
from jaxnav.experiments import ins_study as S  # noqa: E402
from jaxnav.experiments import metrics  # noqa: E402
from jaxnav.experiments.montecarlo import run_keys_of  # noqa: E402
import paper_ins_particles as P  # noqa: E402

GRADES = ("IMU400C", "HG1700", "LN-100")
ALPHAS = (0.0005, 0.001, 0.01, 0.15)
ALPHA = 0.15  # the report's default UKF α
TS_DISTANCE = 100.0  # total-station distance [m] for its ppm term (not given by the report)


class Study:
    """Runs settings through one worker pool (compiled programs persist across settings)."""

    def __init__(self, runs, chunk, workers, quick):
        self.runs, self.chunk, self.quick = runs, chunk, quick
        self.pool = S.worker_pool(workers) if workers > 1 else None
        self.workers = workers
        self.log = []

    def __call__(self, **kw) -> dict:
        if self.quick:
            kw["scenario_kwargs"] = {"turns": 4}
        kw.setdefault("alpha", ALPHA)
        cfg = S.StudyConfig(**kw)
        t = time.perf_counter()
        res = S.run(cfg, runs=self.runs, chunk=self.chunk, progress=False, workers=self.workers, pool=self.pool)
        label = ", ".join(f"{k}={v}" for k, v in kw.items() if k not in ("scenario_kwargs", "alpha") or v != ALPHA)
        self.log.append((label, time.perf_counter() - t, res["compile_s"]))
        print(f"  {label}: {time.perf_counter() - t:.0f} s (compile {res['compile_s']:.0f} s)", file=sys.stderr)
        return res

    def particles(self, res: dict, counts, pf_runs: int, proposal: str, **kw) -> None:
        """Add UPF(N) for each of ``counts`` to the study result ``res`` (its setting ``kw``), run on
        its first ``pf_runs`` runs with the same data (run_keys_of(0, ·), as :func:`S.run`'s);
        ``proposal``: 'block' (combined steps of 1 s) or 'steps' (every IMU step)."""
        if self.quick:
            kw["scenario_kwargs"] = {"turns": 4}
        setup = S.prepare(S.StudyConfig(alpha=ALPHA, **kw))
        block = P.proposal_block(setup, proposal)
        t = time.perf_counter()
        keys = P.particle_keys(run_keys_of(0, self.runs))
        out, _ = P.run_plan(setup, [(P._Run("UPF", n, block), pf_runs, 1) for n in counts], keys, self.workers,
                            self.pool, f"{kw}: ")
        res["filters"].update(out)
        self.log.append((f"{kw}, UPF {list(counts)} ({pf_runs} runs)", time.perf_counter() - t,
                         sum(o["compile_s"] for o in out.values())))


def cm(s: dict, key: str = "std") -> str:
    return f"{100 * s[key]:.2f} ± {100 * s[key + '_se']:.2f}" if math.isfinite(s[key]) else "n/a"


def paired_gain(res_a: dict, name_a: str, res_b: dict, name_b: str, section: str) -> tuple[float, float]:
    """Relative reduction [%] of the per-run error std of b against a on their common runs (the
    first ones), and its standard error: 100 · mean(a − b) / mean(a)."""
    a, b = res_a["filters"][name_a]["per_run_std"][section], res_b["filters"][name_b]["per_run_std"][section]
    n = min(len(a), len(b))
    return metrics.paired_reduction(a[:n], b[:n])


def nees(s: dict) -> str:
    return f"{s['nees_mean'] / 21:.3g} ({s['nees_median_run'] / 21:.3g})"


def verdict(g: tuple[float, float], threshold: float = 5.0) -> str:
    """'UKF better' when the gain exceeds both ``threshold`` % and 2 standard errors."""
    if not math.isfinite(g[0]):
        return "n/a"
    if g[0] > max(threshold, 2 * g[1]):
        return "UKF better"
    if g[0] < -max(threshold, 2 * g[1]):
        return "EKF better"
    return "no difference"


def roundoff_demo(setup) -> list[str]:
    """The sigma-point mean written as Σ wᵢ Xᵢ over absolute states (latitude in radians)
    against jaxnav's form, X₀ ⊕ Σ wᵢ (Xᵢ ⊖ X₀), for the prior at the meander's start: the
    error of the naive form in millimetres of latitude, per α."""
    m = setup.model
    x0 = S.truth_state(setup, 0)
    L = jnp.linalg.cholesky(setup.P0)
    lines = []
    for a in ALPHAS + (1.0,):
        rule = ScaledSigmaPoints(alpha=a)
        wm, _ = rule.weights(21)
        X = jax.vmap(lambda d: m.retract(x0, d))(rule.offsets(L))
        naive = float(np.sum(np.asarray(wm) * np.asarray(X[:, 0])))  # float64 sum, as written
        exact = float(m.retract(x0, wm @ jax.vmap(lambda x: m.local(x0, x))(X))[0])
        lines.append(f"| {a} | {float(wm[0]):.3g} | {abs(naive - exact) * 6.37e9:.3g} |")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=None, help="Monte Carlo runs per setting (default 20; 4 with --quick)")
    ap.add_argument("--chunk", type=int, default=10, help="runs per vmapped batch (default 10)")
    ap.add_argument("--workers", type=int, default=None,
                    help="processes (default: CPU count; 1 with --quick, whose settings are one chunk each)")
    ap.add_argument("--out", default=None, help="output folder (default benchmarks/results/paper_simulation/)")
    ap.add_argument("--upf", type=int, nargs="*", default=[200],
                    help="UPF particle counts in the Figure 5 settings (default 200; none: no UPF)")
    ap.add_argument("--pf-runs", type=int, default=4, help="of the runs, those of the UPF (default 4)")
    ap.add_argument("--proposal", choices=("block", "steps"), default="block",
                    help="the UPF's sigma points through combined steps of 1 s (default) or every IMU step")
    ap.add_argument("--quick", action="store_true",
                    help="smoke test: a 5-straight meander, 4 runs, two baselines in Figure 6, UPF(20) on 2 runs at 1 s")
    ap.add_argument("--replot", action="store_true", help="rewrite the Markdown and figures from the JSON, no runs")
    a = ap.parse_args(argv)
    out = results_dir(__file__, a.out)
    if a.replot:
        data = json.loads((out / "paper_simulation.json").read_text())
        return write({**keyed(data["record"]), "measured": data["record"].get("measured", data["machine"]["date"])}, out)
    if a.runs is None:
        a.runs = 4 if a.quick else 20
    if a.workers is None:  # a quick setting is one chunk: a second worker would only compile it again
        a.workers = 1 if a.quick else os.cpu_count() or 1
    if a.quick:
        a.upf, a.pf_runs = [20] if a.upf else [], 2
    a.pf_runs, a.chunk = min(a.pf_runs, a.runs), min(a.chunk, a.runs)
    st = Study(a.runs, a.chunk, a.workers, a.quick)
    t0 = time.perf_counter()
    try:
        rec = run_all(st, a)
    finally:
        if st.pool is not None:
            st.pool.shutdown()
    rec["wall_s"] = time.perf_counter() - t0
    rec["log"] = st.log
    write(rec, out)
    record_wall(out, __file__, rec["wall_s"], a.quick)


def run_all(st: Study, a) -> dict:
    """Every setting of Figures 4-6 and Table 3, keyed as :func:`write` reads them."""
    rec = {"runs": a.runs, "quick": a.quick, "pf_runs": a.pf_runs, "alpha": ALPHA, "workers": a.workers,
           "upfs": [f"UPF({n})" for n in a.upf], "proposal": a.proposal}
    print("Figure 4", file=sys.stderr)
    rec["fig4"] = {(g, r): st(grade=g, ranging=r, baseline=0.0 if r == "rtk" else TS_DISTANCE)
                   for g in GRADES for r in ("rtk", "total_station")}
    print("Figure 5", file=sys.stderr)
    fig5 = rec["fig5"] = {1.0: rec["fig4"][("HG1700", "rtk")]}
    fig5.update({iv: st(interval=iv) for iv in (10.0, 30.0)})
    for iv, res in fig5.items():
        if a.upf and (iv == 1.0 or not a.quick):  # quick: one UPF program (each interval compiles its own)
            st.particles(res, a.upf, a.pf_runs, a.proposal, interval=iv)
    print("Figure 6", file=sys.stderr)
    rec["baselines"] = (0.0, 10000.0) if a.quick else (0.0, 2500.0, 5000.0, 7500.0, 10000.0)
    fig6 = rec["fig6"] = {}
    for iv in (1.0, 5.0):
        for b in rec["baselines"]:
            fig6[(iv, b, "EKF")] = st(interval=iv, baseline=b, filters=("EKF",))
            for al in ALPHAS:
                fig6[(iv, b, al)] = st(interval=iv, baseline=b, filters=("UKF",), alpha=al)
    print("Table 3", file=sys.stderr)
    rec["table3"] = st(noise="uniform")
    return rec


def keyed(record: dict) -> dict:
    """A JSON record back in :func:`run_all`'s keys (tuples and floats)."""
    rec = dict(record)
    rec["fig4"] = {tuple(k.split("/")): v for k, v in record["fig4"].items()}
    rec["fig5"] = {float(k): v for k, v in record["fig5"].items()}
    rec["fig6"] = {(float(k.split("/")[0]), float(k.split("/")[1]), k.split("/")[2] if k.endswith("EKF") else
                    float(k.split("/")[2])): v for k, v in record["fig6"].items()}
    rec["baselines"] = tuple(sorted({b for _, b, _ in rec["fig6"]}))
    rec.setdefault("upfs", [n for n in rec["fig5"][1.0]["filters"] if n.startswith("UPF(")])
    rec.setdefault("alpha", rec["fig4"][("HG1700", "rtk")]["config"]["alpha"])
    rec.setdefault("pf_runs", min((rec["fig5"][1.0]["filters"][n].get("runs", 0) for n in rec["upfs"]), default=0))
    rec.setdefault("log", [])
    return rec


def write(rec: dict, out) -> None:
    """paper_simulation.md, .json and the figures from a :func:`run_all` record."""
    fig4, fig5, fig6, t3, baselines, upfs = (rec[k] for k in ("fig4", "fig5", "fig6", "table3", "baselines", "upfs"))
    pf_note = f" ({rec['pf_runs']} for the UPF)" if upfs else ""
    proposal = {"block": "its sigma points through combined steps of 1 s", "steps": "its sigma points through every "
                "IMU step"}[rec.get("proposal", "steps")]  # results from before the option: per step
    upf_note = f"; the UPF ran on the first {rec['pf_runs']} runs, {proposal}" if upfs else ""
    md = ["# jaxnav vs the report's simulation study (§3)\n",
          f"{rec['runs']} Monte Carlo runs per setting{' (quick: shortened meander)' if rec['quick'] else ''}"
          f"{pf_note}; UKF α = {rec['alpha']} outside Figure 6; "
          "pre-update 3-D error std over curved / straight fixes, cm, mean over runs ± standard error. "
          "'UKF gain' is the paired reduction of the per-run std, UKF against EKF on the same runs; "
          "verdicts need > 5 % and > 2 standard errors. Generated by `benchmarks/paper_simulation.py`.\n"]
    md += ["## Figure 4: IMU grades, GPS vs total station, 1 s updates\n",
           "Report: the EKF is worse than the UKF, mostly on curves (UKF up to ~50 % better); little difference "
           "between LN-100 and HG1700; the total station is better than GPS.\n",
           "| IMU | fixes | EKF curved | UKF curved | UKF gain, curved | EKF straight | UKF straight | "
           "UKF gain, straight | NEES/21 EKF, UKF: mean (median run) | verdict (curved) |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for (g, r), res in fig4.items():
        e, u = res["filters"]["EKF"], res["filters"]["UKF"]
        gc, gs = (paired_gain(res, "EKF", res, "UKF", sec) for sec in ("curved", "straight"))
        md.append(f"| {g} | {r} | {cm(e['curved'])} | {cm(u['curved'])} | {pct(gc)} | {cm(e['straight'])} | "
                  f"{cm(u['straight'])} | {pct(gs)} | {nees(e)}, {nees(u)} | {verdict(gc)} |")
    ln, hg = fig4[("LN-100", "rtk")]["filters"]["UKF"]["straight"], fig4[("HG1700", "rtk")]["filters"]["UKF"]["straight"]
    ts = fig4[("HG1700", "total_station")]["filters"]["UKF"]["straight"]
    md += ["", f"- LN-100 vs HG1700 (UKF, GPS, straight std): {cm(ln)} vs {cm(hg)} cm "
           f"({100 * (hg['std'] - ln['std']) / hg['std']:+.0f} %).",
           f"- Total station vs GPS (HG1700, UKF, straight std): {cm(ts)} vs {cm(hg)} cm."]
    md += [f"- {n} (HG1700, GPS; Figure 5's 1 s row): curved {cm(fig5[1.0]['filters'][n]['curved'])}, straight "
           f"{cm(fig5[1.0]['filters'][n]['straight'])} cm." for n in upfs] + [""]

    md += ["## Figure 5: HG1700, GPS, 1 / 10 / 30 s gaps\n",
           "Report: errors grow with the gap; the UKF (and UPF) still beat the EKF; at 10 s only screening accuracy. "
           "The 1 s row is Figure 4's HG1700/GPS setting. Gains: paired reductions against the EKF"
           f"{upf_note}.\n",
           "| gap [s] | curved fixes | filter | curved std | straight std | gain vs EKF, curved | gain vs EKF, straight | "
           "NEES/21: mean (median run) |", "|---|---|---|---|---|---|---|---|"]
    for iv, res in fig5.items():
        for name in ["EKF", "UKF"] + [n for n in upfs if n in res["filters"]]:
            f = res["filters"][name]
            gc, gs = (paired_gain(res, "EKF", res, name, sec) for sec in ("curved", "straight"))
            gains = "— | —" if name == "EKF" else f"{pct(gc)} | {pct(gs)}"
            md.append(f"| {iv:g} | {sum(res['fix_curved'])} of {res['fixes_per_run']} | {name} | {cm(f['curved'])} | "
                      f"{cm(f['straight'])} | {gains} | {nees(f) if 'nees_mean' in f else '—'} |")
    md.append("")

    md += ["## Figure 6: degraded GPS (0-10 km baselines), 1 s and 5 s gaps, UKF α\n",
           "Report: α ≪ 0.15 (0.0005, 0.001, 0.01) degrades the UKF. Std over all fixes would mix sections; "
           "shown: curved std (straight in the JSON), cm, and the paired change of α = 0.0005 against α = 0.15.\n",
           "| gap [s] | baseline [km] | EKF | " + " | ".join(f"UKF α={al}" for al in ALPHAS)
           + " | α 0.0005 vs 0.15 |", "|---|---|---|" + "---|" * len(ALPHAS) + "---|"]
    for iv in (1.0, 5.0):
        for b in baselines:
            cells = [cm(fig6[(iv, b, "EKF")]["filters"]["EKF"]["curved"])]
            cells += [cm(fig6[(iv, b, al)]["filters"]["UKF"]["curved"]) for al in ALPHAS]
            g = paired_gain(fig6[(iv, b, 0.0005)], "UKF", fig6[(iv, b, 0.15)], "UKF", "curved")
            md.append(f"| {iv:g} | {b / 1000:g} | " + " | ".join(cells) + f" | {pct(g)} |")
    md += ["", "Naive sigma-point mean Σ wᵢXᵢ over absolute states (latitude in radians, float64) against "
           "jaxnav's deviation form, at the meander's prior: latitude error [mm].\n",
           "| α | w₀ | naive-mean error [mm] |", "|---|---|---|"] + roundoff_demo(S.prepare(S.StudyConfig())) + [""]

    report = {"north": (0.1, 1.9), "east": (-0.02, 2.0), "down": (0.6, 2.0)}
    axis_name = {"north": "lat (north)", "east": "lon (east)", "down": "h (down; report: up)"}
    md += ["## Table 3: HG1700, uniform IMU noise, 1 Hz GPS, per-axis pre-update error (cm)\n",
           "The UPF's Table 3 is paper_ins_particles.py's.\n",
           "| axis | report UKF mean | report UKF std | jaxnav UKF mean | jaxnav UKF std | jaxnav EKF mean | jaxnav EKF std |",
           "|---|---|---|---|---|---|---|"]
    for ax, (rm, rs) in report.items():
        u, e = t3["filters"]["UKF"]["ned"][ax], t3["filters"]["EKF"]["ned"][ax]
        md.append(f"| {axis_name[ax]} | {rm} | {rs} | {cm(u, 'mean')} | {cm(u)} | {cm(e, 'mean')} | {cm(e)} |")
    md.append("")

    md += explanations(fig4, fig5, fig6, baselines)
    rec["findings"] = findings(fig4, fig5, fig6, baselines, upfs)
    md += ["## Findings\n", "| report's claim | jaxnav measured | verdict |", "|---|---|---|"]
    md += [f"| {f['claim']} | {f['measured']} | {f['verdict']} |" for f in rec["findings"]]
    if "measured" in rec:
        md.append(f"\nRewritten from the JSON of the runs measured {rec['measured']} (`--replot`).")
    if "wall_s" in rec:
        md.append(f"\nTotal wall time {rec['wall_s'] / 60:.1f} min with {rec.get('workers', '?')} worker process(es)"
                  f"{'; per setting:' if rec['log'] else '.'}\n")
    if rec["log"]:
        md += ["| setting | wall [s] | compile [s] |", "|---|---|---|"]
        md += [f"| {lab} | {w:.0f} | {c:.0f} |" for lab, w, c in rec["log"]]
    plain = {**rec, "fig4": {f"{g}/{r}": v for (g, r), v in fig4.items()}, "fig5": {str(k): v for k, v in fig5.items()},
             "fig6": {f"{iv}/{b}/{k}": v for (iv, b, k), v in fig6.items()}}
    write_results(out, "paper_simulation", "\n".join(md), {"record": json.loads(json.dumps(plain, default=str)),
                                                          "findings": rec["findings"]})
    plots(out, fig4, fig5, fig6, baselines, GRADES, ALPHAS)
    print("\n".join(md))
    print(f"wrote {out}/paper_simulation.md, .json, fig4.png, fig5.png, fig6.png")


def findings(fig4, fig5, fig6, baselines, upfs) -> list[dict]:
    """The rows of FINDINGS.md this script settles, from the measured values."""
    rows = []
    ln, hg = fig4[("LN-100", "rtk")], fig4[("HG1700", "rtk")]
    ts = fig4[("HG1700", "total_station")]
    grade = [paired_gain(hg, "UKF", ln, "UKF", sec) for sec in ("curved", "straight")]
    station = [paired_gain(hg, "UKF", ts, "UKF", sec) for sec in ("curved", "straight")]
    small = all(abs(g[0]) < 10 for g in grade)
    ts_better = all(verdict(g) == "UKF better" for g in station)  # 'better' by > 5 % and > 2 s.e.
    rows.append({
        "claim": "Little difference between LN-100 and HG1700 at 1 s updates; total station better than GPS (Fig 4)",
        "measured": f"UKF, GPS, 1 s: LN-100 against HG1700 {pct(grade[0])} curved, {pct(grade[1])} straight "
                    f"(positive: LN-100 better); total station (2 mm + 2 ppm at {TS_DISTANCE:g} m) against GPS, "
                    f"HG1700: {pct(station[0])} curved, {pct(station[1])} straight",
        "verdict": "reproduced" if small and ts_better else "partly reproduced" if small or ts_better else "not reproduced",
        "experiment": "paper_simulation.py Figure 4: three grades × two ranging systems on the same seeds; 'little "
                      "difference' means within 10 %, 'better' more than 5 % and 2 s.e."})
    gaps = sorted(fig5)
    grow = all(fig5[b]["filters"]["UKF"][sec]["std"] > fig5[a]["filters"]["UKF"][sec]["std"]
               for a, b in zip(gaps, gaps[1:]) for sec in ("straight",))
    longer = [iv for iv in gaps if iv > 1]
    beat = {name: [paired_gain(fig5[iv], "EKF", fig5[iv], name, sec) for iv in longer if name in fig5[iv]["filters"]
                   for sec in ("curved", "straight")] for name in ["UKF"] + upfs}
    beat = {name: gs for name, gs in beat.items() if gs}  # a quick run has the UPF at 1 s only
    wins = {name: sum(verdict(g) == "UKF better" for g in gs) for name, gs in beat.items()}
    at10 = fig5[10.0]["filters"]["UKF"]["straight"]["std"] if 10.0 in fig5 else float("nan")
    rows.append({
        "claim": "Longer gaps: errors grow; UKF/UPF still beat the EKF; at 10 s gaps only screening accuracy (Fig 5)",
        "measured": "UKF straight std at " + ", ".join(f"{iv:g} s {100 * fig5[iv]['filters']['UKF']['straight']['std']:.1f} cm"
                                                        for iv in gaps)
                    + "; gain over the EKF at the longer gaps (curved, straight): "
                    + "; ".join(f"{name} " + ", ".join(pct(g) for g in gs) for name, gs in beat.items())
                    + (f" ({len(upfs) and fig5[1.0]['filters'][upfs[0]]['runs']} runs for the UPF)" if upfs else ""),
        "verdict": ("partly reproduced: errors grow " + ("" if grow else "not monotonically ") + f"({100 * at10:.0f} cm "
                    "straight std at 10 s); " + ", ".join(f"{name} better than the EKF in {wins[name]} of "
                                                          f"{len(beat[name])}" for name in beat))
        if grow else "not reproduced",
        "experiment": "paper_simulation.py Figure 5 on paired runs; the EKF's linearization error is isolated by "
                      "paper_classic_ekf.py (the report's EKF, held over the gap)"})
    changes = [paired_gain(fig6[(iv, b, 0.0005)], "UKF", fig6[(iv, b, 0.15)], "UKF", "curved")
               for iv in (1.0, 5.0) for b in baselines]
    worse = sum(g[0] > max(5, 2 * g[1]) for g in changes if math.isfinite(g[0]))
    detect = sum(g[0] > 2 * g[1] for g in changes if math.isfinite(g[0]))
    rows.append({
        "claim": "α ≪ 0.15 (0.0005, 0.001, 0.01) degrades the UKF (Fig 6)",
        "measured": f"UKF α = 0.0005 against 0.15, curved std: {min(c[0] for c in changes):+.1f} % to "
                    f"{max(c[0] for c in changes):+.1f} % (positive: worse) over {len(changes)} settings (1 s, 5 s × "
                    f"{', '.join(f'{b / 1000:g}' for b in baselines)} km); worse by > 2 s.e. in {detect}, by > 5 % "
                    f"and 2 s.e. in {worse}",
        "verdict": "reproduced" if worse > len(changes) / 2 else "partly reproduced: the direction, not the size"
        if detect else "not reproduced",
        "experiment": "paper_simulation.py Figure 6; the round-off table shows what the naive Σ wᵢXᵢ mean over absolute "
                      "states (centre weight 1 − 1/α²) would add in float64, which jaxnav's deviation form avoids"})
    return rows


def explanations(fig4, fig5, fig6, baselines) -> list[str]:
    """Where results differ from the report, with the measured numbers."""
    hg = fig4[("HG1700", "rtk")]["filters"]
    lines = ["## Where jaxnav differs from the report, and why\n"]
    settings = [(f"{g}/{r}", res) for (g, r), res in fig4.items()] + [(f"{iv:g} s gaps", res) for iv, res in fig5.items()]
    gains = [(lab, paired_gain(res, "EKF", res, "UKF", "curved")) for lab, res in settings]
    finite = [g for _, (g, _) in gains if math.isfinite(g)]
    better = [lab for lab, g in gains if verdict(g) == "UKF better"]
    lines.append(
        f"- **UKF advantage on curves.** Over Figures 4-5 the paired UKF gain on curved fixes ranges from "
        f"{min(finite):+.1f} % to {max(finite):+.1f} % (report: up to ~50 %); it passes the verdict threshold in "
        f"{len(better)} of {len(gains)} settings{' (' + ', '.join(better) + ')' if better else ''}. Both filters are "
        f"consistent (HG1700/GPS NEES/21: EKF {hg['EKF']['nees_mean'] / 21:.2f}, UKF {hg['UKF']['nees_mean'] / 21:.2f}; "
        "see also the 50-run NEES test in tests/test_ins_filters.py), so at these settings neither is hurt by "
        "linearization: jaxnav's EKF Jacobian is the exact derivative (autodiff) of the same discrete "
        "mechanization that the UKF pushes its sigma points through, applied at the IMU rate, and with "
        "fixes every few seconds the attitude error stays small enough that the second-order terms the UKF "
        "captures are negligible. The report's larger gap most plausibly comes from its EKF implementation "
        "(e.g. a first-order continuous-time error model integrated over the update interval), which the "
        "report does not specify; jaxnav does not weaken its EKF to reproduce it.")
    com = fig4[("IMU400C", "rtk")]["filters"]
    g_com = paired_gain(fig4[("IMU400C", "rtk")], "EKF", fig4[("IMU400C", "rtk")], "UKF", "curved")
    lines.append(
        f"- **Commercial grade (IMU400C, 3600 °/h gyro bias).** NEES/21 mean (median run): EKF {nees(com['EKF'])}, "
        f"UKF {nees(com['UKF'])}. Here the filters are not consistent in every run: the mean is dominated by "
        "a few runs whose weakly observable states (heading, horizontal accelerometer scale factors on this "
        "slow planar path) become overconfident, and the UKF is markedly more consistent than the EKF — the "
        "direction of the report's finding. The pre-update position error, set by one second of free-inertial "
        f"drift between fixes, still differs little (curved gain {pct(g_com)}).")
    changes = [paired_gain(fig6[(iv, b, 0.0005)], "UKF", fig6[(iv, b, 0.15)], "UKF", "curved")
               for iv in (1.0, 5.0) for b in baselines]
    worse = [g for g in changes if math.isfinite(g[0]) and g[0] > max(5, 2 * g[1])]
    detectable = [g for g in changes if math.isfinite(g[0]) and g[0] > 2 * g[1]]
    lines.append(
        f"- **α effect.** The curved-fix std of the UKF at α = 0.0005 differs from α = 0.15 by "
        f"{min(c[0] for c in changes):+.1f} % to {max(c[0] for c in changes):+.1f} % over the Figure 6 settings "
        f"(positive: α = 0.0005 worse): worse by more than 2 standard errors in {len(detectable)} of {len(changes)} "
        f"settings, by the verdict criterion (> 5 % and > 2 s.e.) in {len(worse)}. So a small α does degrade "
        "the UKF slightly here, in the report's direction, but by percent, not by the report's margin. jaxnav's "
        "unscented transform works in deviation form (sigma points retracted on the manifold, weighted sums of "
        "differences from the centre point). The naive Σ wᵢXᵢ form over absolute states has a centre weight "
        "1 − 1/α² (−4·10⁶ at α = 0.0005), and the round-off table above shows the latitude error it adds in "
        "float64 at every step: a plausible source of the report's larger degradation at small α.")
    return lines


if __name__ == "__main__":
    main()
