"""paper_ins_particles.py's judgement and report: paired reductions, the findings rows for
FINDINGS.md, the check of the block proposal against the kept per-step run, and the Markdown;
and what the INS particle studies share (the UKF's α, each fix's prediction)."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from _common import pct
from _verdict import part
from _verdict import verdict as rule

from jaxnav.experiments import ins_study as S
from jaxnav.experiments import metrics

ALPHA = 0.15  # the report's UKF α
AXES = ("north", "east", "down")


def predicted(model, prior_mean, mean, ub):
    """Each fix's prediction: the previous filtered mean (the prior's first) carried through the interval."""
    return jax.vmap(model.transition)(jnp.concatenate([prior_mean[None], mean[:-1]]), ub)


def paired(res: dict, base: str, other: str, key: str) -> tuple[float, float]:
    """Paired reduction [%] of ``other``'s per-run std ``key`` (a section or an axis) against ``base``'s on their common runs
    (positive: ``other`` better), with its standard error."""
    b, o = res[base]["per_run_std"][key], res[other]["per_run_std"][key]
    n = min(len(b), len(o))
    return metrics.paired_reduction(b[:n], o[:n])


def cm(s: dict, key: str = "std") -> str:
    return f"{100 * s[key]:.2f} ± {100 * s[key + '_se']:.2f}"


def findings(results: dict, data: dict) -> list[dict]:
    """The rows of FINDINGS.md this script settles, from the measured values."""
    rows = []
    fig9 = {c: results[c] for c in ("fig9_1s", "fig9_5s") if c in results}
    if fig9:
        parts, judged = [], []
        for c, res in fig9.items():
            upfs = [n for n in res if n.startswith("UPF(")]
            for n in upfs[:1]:
                for sec in ("curved", "straight"):
                    g = paired(res, "UKF", n, sec)
                    judged.append(part(f"{n} better than the UKF, {c[5:]}, {sec}", *g, 5.0))
                    parts.append(f"{c[5:]} {sec}: {n} vs UKF {pct(g)}")
        res5 = fig9.get("fig9_5s", {})
        upfs5 = [n for n in res5 if n.startswith("UPF(")]
        if len(upfs5) > 1:
            g = paired(res5, upfs5[0], upfs5[-1], "curved")
            judged.append(part(f"{upfs5[-1]} alike {upfs5[0]} (5 s, curved)", *g, 10.0, "closeness"))
            parts.append(f"{upfs5[-1]} vs {upfs5[0]} (5 s, curved) {pct(g)}")
        aupf = [n for n in res5 if n.startswith("AUPF(")]
        if aupf and upfs5:
            g = paired(res5, upfs5[0], aupf[0], "curved")
            judged.append(part(f"{aupf[0]} better than {upfs5[0]} (5 s, curved)", *g, 5.0))
            parts.append(f"{aupf[0]} vs {upfs5[0]} (5 s, curved) {pct(g)}")
        lik = [n for c, res in fig9.items() for n in res if n.startswith("UPF-lik(")]
        ess = [f"{n} {res[n]['mean_ess']:.1f}" for res in fig9.values() for n in res if n.startswith(("UPF", "AUPF"))]
        verdict = rule(judged)
        rb = [f"{c[5:]}: {n} vs UKF curved {pct(paired(res, 'UKF', n, 'curved'))}"
              for c, res in fig9.items() for n in res if n.startswith("RBUPF(")]
        rows.append({
            "claim": "Under asymmetric noise the UPF is consistently best; 200/400/600 particles help little; "
                     "AUPF(200) better still at 5 s gaps (Figs 8-9)",
            "measured": f"{data['noise']} noise, 1 km baseline, {data['pf_runs']} paired runs (std of the 3-D error; "
                        "positive: better): " + "; ".join(parts),
            "parts": judged, "verdict": verdict,
            "experiment": "paper_ins_particles.py: the report's filters on the same runs, and as controls "
                          + (f"the report's likelihood-only weight ({', '.join(lik)}), " if lik else "")
                          + ("the Rao-Blackwellized UPF (" + "; ".join(rb) + "), " if rb else "")
                          + "mean ESS at the fixes: " + ", ".join(ess)})
    if "table3" in results:
        res = results["table3"]
        upf = next((n for n in res if n.startswith("UPF(")), None)
        fmt = lambda name: "/".join(f"{100 * res[name]['ned'][ax]['std']:.1f}" for ax in AXES)  # noqa: E731
        parts = [f"UKF {fmt('UKF')} cm (report 1.9/2.0/2.0)"]
        judged = []
        if upf:
            gains = [paired(res, "UKF", upf, ax) for ax in AXES]
            parts.append(f"{upf} {fmt(upf)} cm (report 1.7/1.9/2.0); {upf} vs UKF per axis "
                         + ", ".join(pct(g) for g in gains))
            # The report: the UPF better on north and east (1.7 and 1.9 cm against 1.9 and 2.0), alike on down.
            judged = [part(f"{upf} better than the UKF, {ax}", *g, 2.0) for ax, g in zip(AXES[:2], gains[:2])]
            judged.append(part(f"{upf} alike the UKF, {AXES[2]}", *gains[2], 5.0, "closeness"))
        verdict = rule(judged)
        rows.append({
            "claim": "Table 3: HG1700, uniform noise, 1 Hz GPS: UKF std 1.9/2.0/2.0 cm, UPF 1.7/1.9/2.0 cm",
            "measured": f"N/E/D std over all fixes, {res['UKF']['runs']} runs ({res[upf]['runs'] if upf else 0} for "
                        "the UPF): " + "; ".join(parts),
            "parts": judged, "verdict": verdict,
            "experiment": "paper_ins_particles.py: EKF, UKF and UPF on the same runs; 'better' needs > 2 % and "
                          "> 2 s.e. on north and east, 'alike' ±5 % on down"})
    return rows


def _rounding(data: dict, ref: dict) -> float:
    """The largest relative difference of the EKF's and UKF's per-run stds between two runs."""
    return max(float(np.max(np.abs(np.subtract(r[f]["per_run_std"][sec], ref["results"][c][f]["per_run_std"][sec]))
                            / np.asarray(r[f]["per_run_std"][sec])))
               for c, r in data["results"].items() if c in ref["results"]
               for f in S.FILTERS if f in r and f in ref["results"][c] for sec in ("curved", "straight"))


def proposal_check(data: dict, folder: Path | None) -> list[str]:
    """Markdown: each particle filter's paired per-run difference from a per-step run kept beside
    the results (``paper_ins_particles_steps.json``, the same data and particle keys)."""
    ref_path = None if folder is None else folder / "paper_ins_particles_steps.json"
    if data.get("proposal") != "block" or ref_path is None or not ref_path.exists():
        return []
    ref = json.loads(ref_path.read_text())
    if ref.get("proposal", "steps") != "steps":
        return []
    lines = ["## The block proposal against the per-step one", "",
             f"Each unscented particle filter here against the same filter with the per-step proposal "
             f"(`{ref_path.name}`, measured {ref['machine']['date'][:10]}) on their common runs: the paired reduction "
             f"of the per-run 3-D error std (positive: the block proposal better). The Gaussian filters' per-run stds "
             f"of the two runs agree to {_rounding(data, ref):.0e} relative. The RBUPF has no block proposal, so its "
             "row is the control: the same filter on the same data and keys, differing only by that rounding, which "
             "the particle filters amplify from fix to fix.", "",
             "| case | filter | runs | curved | straight |", "|---|---|---|---|---|"]
    for case, res in data["results"].items():
        for name, r in res.items():
            old = ref["results"].get(case, {}).get(name)
            if old is None or name in S.FILTERS:
                continue
            n = min(len(r["per_run_std"]["curved"]), len(old["per_run_std"]["curved"]))
            cells = [pct(metrics.paired_reduction(old["per_run_std"][sec][:n], r["per_run_std"][sec][:n]))
                     for sec in ("curved", "straight")]
            label = f"{name} (control)" if name.startswith("RBUPF") else name
            lines.append(f"| {case} | {label} | {n} | {cells[0]} | {cells[1]} |")
    return lines + [""]


def report(data: dict, folder: Path | None = None) -> str:
    lines = ["# The report's particle filters on the INS study: Figure 9 and Table 3", "",
             f"Meander{' (quick: 4 turns)' if data['quick'] else ''}, HG1700; UKF and particle UKFs α = {ALPHA}. "
             "Pre-update 3-D error std over curved / straight fixes [cm], mean over runs ± s.e.; 'vs UKF': the "
             "paired reduction of the per-run std against the UKF on the same runs (positive: better). Generated "
             "by `benchmarks/paper_ins_particles.py`. The unscented particle filters push their sigma points "
             + {"steps": "through every IMU step.", "block": "through combined steps of 1 s (`upf(block=50)`)."}[
                 data.get("proposal", "steps")], ""]
    for case, res in data["results"].items():
        c = data["cases"][case]
        lines += [f"## {case}: {c['noise']} IMU noise, fixes every {c['interval']:g} s, {c['baseline'] / 1000:g} km "
                  "baseline", "",
                  "| filter | runs | curved std | straight std | vs UKF, curved | vs UKF, straight | N / E / D mean | "
                  "N / E / D std | mean ESS | s per run |", "|---|---|---|---|---|---|---|---|---|---|"]
        for name, s in res.items():
            vs = ("— | —" if name == "UKF" else
                  f"{pct(paired(res, 'UKF', name, 'curved'))} | {pct(paired(res, 'UKF', name, 'straight'))}")
            m = " / ".join(f"{100 * s['ned'][ax]['mean']:.2f}" for ax in AXES)
            sd = " / ".join(f"{100 * s['ned'][ax]['std']:.2f}" for ax in AXES)
            ess = f"{s['mean_ess']:.1f}" if "mean_ess" in s else "—"
            lines.append(f"| {name} | {s['runs']} | {cm(s['curved'])} | {cm(s['straight'])} | {vs} | {m} | {sd} | "
                         f"{ess} | {s['seconds_per_run']:.0f} |")
        lines.append("")
    lines += proposal_check(data, folder)
    lines += ["## Findings", "", "| report's claim | jaxnav measured | verdict |", "|---|---|---|"]
    lines += [f"| {f['claim']} | {f['measured']} | {f['verdict']} |" for f in data["findings"]]
    lines += ["", f"Wall time {data['wall_s'] / 60:.1f} min with {data['workers']} worker process(es)."]
    return "\n".join(lines)
