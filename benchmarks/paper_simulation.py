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
1 % at a 33rd to 36th of its cost at 10 and 30 s (benchmarks/upf_block_gaps.py); ``--proposal steps`` runs the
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
import os
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from _common import pct, record_wall, results_dir, write_results  # noqa: E402
from _simulation_figures import plots  # noqa: E402
from _simulation_findings import TS_DISTANCE, cm, explanations, findings, nees, paired_gain, verdict  # noqa: E402
from jaxnav.core.sigma_points import ScaledSigmaPoints  # noqa: E402
from jaxnav.experiments import ins_study as S  # noqa: E402
from jaxnav.core.montecarlo import run_keys_of  # noqa: E402
import paper_ins_particles as P  # noqa: E402

GRADES = ("IMU400C", "HG1700", "LN-100")
ALPHAS = (0.0005, 0.001, 0.01, 0.15)
ALPHA = 0.15  # the report's default UKF α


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
        return write({**keyed(data["record"]), "measured": data["record"].get("measured", data["machine"]["date"]),
                      "machine": data["machine"]}, out)  # the JSON keeps the machine it was measured on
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
    measured_on = {"machine": rec.pop("machine")} if "machine" in rec else {}  # a replot's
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
    rec["findings"] = findings(fig4, fig5, fig6, baselines, upfs, t3)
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
    write_results(out, "paper_simulation", "\n".join(md), {**measured_on, "record": json.loads(json.dumps(plain, default=str)),
                                                          "findings": rec["findings"]})
    plots(out, fig4, fig5, fig6, baselines, GRADES, ALPHAS)
    print("\n".join(md))
    print(f"wrote {out}/paper_simulation.md, .json, fig4.png, fig5.png, fig6.png")


if __name__ == "__main__":
    main()
