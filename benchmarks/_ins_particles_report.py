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
from jaxnav.nav.imu import APD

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


REPORT_LAW = "apd-uncentred"  # eq 36 as printed: the report's own setting of Figures 8-9
LAWS = {"gaussian": "Gaussian", "apd": "centred APD", REPORT_LAW: "eq 36"}
SECTIONS = ("curved", "straight")


def first(res: dict, prefix: str) -> str | None:
    return next((n for n in res if n.startswith(prefix)), None)


def better_gaussian(res: dict, sec: str) -> str:
    """The EKF or the UKF, whichever has the lower mean std on ``sec``: the harder baseline."""
    return min(("EKF", "UKF"), key=lambda n: res[n][sec]["std"])


def _fig9(results: dict, iv: int, noise: str) -> dict:
    return results.get(f"fig9_{iv}s_{noise}", {})


def _upf_rows(results: dict, data: dict) -> list[dict]:
    """Figs 8-9 (judged under eq 36 as printed) and Fig 4 (Gaussian, 1 s), on the report's UPF."""
    rows, judged, measured = [], [], []
    for iv in (1, 5):
        cells = []
        for noise, label in LAWS.items():
            res = _fig9(results, iv, noise)
            upf = first(res, "UPF-lik(")
            if not upf:
                continue
            gains = {sec: paired(res, better_gaussian(res, sec), upf, sec) for sec in SECTIONS}
            cells.append(f"{label} {pct(gains['curved'])} / {pct(gains['straight'])}")
            if noise == REPORT_LAW:
                judged += [part(f"{upf} better than the {better_gaussian(res, sec)}, {iv} s, {sec}", *gains[sec], 5.0)
                           for sec in SECTIONS]
        if cells:
            measured.append(f"{iv} s: " + ", ".join(cells))
    res5 = _fig9(results, 5, REPORT_LAW)
    liks, aupf = [n for n in res5 if n.startswith("UPF-lik(")], first(res5, "AUPF-lik(")
    if len(liks) > 1:
        for sec in SECTIONS:
            g = paired(res5, liks[0], liks[-1], sec)
            judged.append(part(f"{liks[-1]} alike {liks[0]} (5 s, {sec})", *g, 10.0, "closeness"))
            measured.append(f"{liks[-1]} vs {liks[0]} (5 s, {sec}) {pct(g)}")
    if aupf and liks:
        for sec in SECTIONS:
            g = paired(res5, liks[0], aupf, sec)
            judged.append(part(f"{aupf} better than {liks[0]} (5 s, {sec})", *g, 5.0))
            measured.append(f"{aupf} vs {liks[0]} (5 s, {sec}) {pct(g)}")
    if judged:
        controls = []
        for iv in (1, 5):
            res = _fig9(results, iv, REPORT_LAW)
            upf = first(res, "UPF-lik(")
            if "UKF-bias" in res:
                controls.append(f"{iv} s: UKF-bias vs UKF {pct(paired(res, 'UKF', 'UKF-bias', 'curved'))} curved, "
                                f"{pct(paired(res, 'UKF', 'UKF-bias', 'straight'))} straight"
                                + (f"; {upf} vs UKF-bias {pct(paired(res, 'UKF-bias', upf, 'curved'))} curved, "
                                   f"{pct(paired(res, 'UKF-bias', upf, 'straight'))} straight" if upf else ""))
        rb = [f"{LAWS[noise]} {iv} s {pct(paired(res, 'UKF', n, 'curved'))}"
              for iv in (1, 5) for noise in LAWS for res in [_fig9(results, iv, noise)] for n in res
              if n.startswith("RBUPF(")]
        ess = [f"{n} {res[n]['mean_ess']:.0f}" for res in [res5] for n in res if "mean_ess" in res[n]]
        sk = data.get("skewness", {}).get("gyro", {})
        rows.append({
            "claim": "Under asymmetric noise the UPF is consistently best; 200/400/600 particles help little; "
                     "AUPF(200) better still at 5 s gaps (Figs 8-9)",
            "measured": f"the report's UPF and AUPF (likelihood-weighted), 1 km baseline, {data['runs']} paired runs; "
                        "the report's UPF (its first count) against the better of EKF and UKF, curved / straight (positive: "
                        "better): "
                        + "; ".join(measured) + ". Judged under eq 36 as printed, the report's law",
            "parts": judged,
            "experiment": "paper_ins_particles.py, one factor at a time on the same runs: the noise law (above); "
                          "a UKF whose gyro-bias prior covers eq 36's mean (" + "; ".join(controls) + "); the "
                          "attitude-split RBUPF vs UKF, curved: " + ", ".join(rb) + "; mean ESS at 5 s under eq 36: "
                          + ", ".join(ess) + (f"; skewness of the gyro noise per step {sk['1']['sample']:.2f}, summed "
                                              f"over 1 s {sk['50']['sample']:.2f}, over 5 s {sk['250']['sample']:.2f}"
                                              if sk else "")})
    res1 = _fig9(results, 1, "gaussian")
    upf = first(res1, "UPF-lik(")
    if upf:
        g = {sec: paired(res1, "UKF", upf, sec) for sec in SECTIONS}
        res5g = _fig9(results, 5, "gaussian")
        at5 = (f"; at 5 s {pct(paired(res5g, 'UKF', upf, 'curved'))} curved, "
               f"{pct(paired(res5g, 'UKF', upf, 'straight'))} straight" if upf in res5g else "")
        rows.append({
            "claim": "Under Gaussian noise the UPF only slightly better than the UKF (Fig 4)",
            "measured": f"HG1700, RTK over 1 km, 1 s, {res1[upf]['runs']} paired runs: the report's {upf} "
                        f"(likelihood-weighted) against the UKF {pct(g['curved'])} curved, {pct(g['straight'])} "
                        f"straight{at5} (positive: the UPF better)",
            "parts": [part(f"{upf} better than the UKF, {sec}", *g[sec], 0.0) for sec in SECTIONS]
                     + [part(f"{upf} only slightly apart from the UKF (±10 %), {sec}", *g[sec], 10.0, "closeness")
                        for sec in SECTIONS],
            "experiment": "paper_ins_particles.py: the same filters and runs under centred and eq 36's APD noise "
                          "(the Figs 8-9 row)"})
    return rows


def findings(results: dict, data: dict) -> list[dict]:
    """The rows of FINDINGS.md this script settles, from the measured values (verdicts by the rule)."""
    rows = _upf_rows(results, data)
    if "table3" in results:
        res = results["table3"]
        upf = first(res, "UPF-lik(") or first(res, "UPF(")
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
        rows.append({
            "claim": "Table 3: HG1700, uniform noise, 1 Hz GPS: UKF std 1.9/2.0/2.0 cm, UPF 1.7/1.9/2.0 cm",
            "measured": f"N/E/D std over all fixes, {res['UKF']['runs']} paired runs: " + "; ".join(parts),
            "parts": judged,
            "experiment": "paper_ins_particles.py: EKF, UKF, the report's UPF and the RBUPF on the same runs; "
                          "'better' needs > 2 % and > 2 s.e. on north and east, 'alike' ±5 % on down"})
    for r in rows:
        r["verdict"] = rule(r["parts"])
    return rows


def interval_skewness(steps: tuple = (1, 50, 250), draws: int = 40_000, seed: int = 3) -> dict:
    """Sample skewness (± s.e.) of eq 36's unit-variance noise summed over k IMU steps, what a
    filter sees between fixes k steps apart (50 at 1 s, 250 at 5 s at 50 Hz), for the gyros'
    α = 0.25 and the accelerometers' α = 0.75, beside the law's skewness/√k (the central limit
    theorem's rate for a sum of k independent draws)."""
    out = {}
    for sensor, a in (("gyro", 0.25), ("accel", 0.75)):
        law = APD(a, 2.0)
        out[sensor] = {}
        for k in steps:
            x = np.asarray(law.standardized(jax.random.fold_in(jax.random.key(seed), k), (draws, k))).sum(axis=1)
            z = (x - x.mean()) / x.std()
            out[sensor][str(k)] = {"sample": float(np.mean(z**3)), "se": (6 / draws) ** 0.5,
                                   "theory": law.moments()[2] / k**0.5}
    return out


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
        base = case.removesuffix(f"_{ref.get('noise')}")  # the kept run's case names carry no law
        for name, r in res.items():
            old = ref["results"].get(case, ref["results"].get(base, {})).get(name)
            if old is None or name in S.FILTERS:
                continue
            n = min(len(r["per_run_std"]["curved"]), len(old["per_run_std"]["curved"]))
            cells = [pct(metrics.paired_reduction(old["per_run_std"][sec][:n], r["per_run_std"][sec][:n]))
                     for sec in ("curved", "straight")]
            label = f"{name} (control)" if name.startswith("RBUPF") else name
            lines.append(f"| {case} | {label} | {n} | {cells[0]} | {cells[1]} |")
    return lines + [""]


def skewness_lines(sk: dict) -> list[str]:
    """Markdown: the interval noise's skewness (:func:`interval_skewness`)."""
    if not sk:
        return []
    steps = list(sk["gyro"])
    lines = ["## How skewed is the noise the filters see", "",
             "Sample skewness (± s.e.) of eq 36's noise summed over k IMU steps of 20 ms, the noise of an interval "
             "between fixes (k = 50 at 1 s, 250 at 5 s), beside the law's skewness / √k.", "",
             "| sensor (α) | " + " | ".join(f"k = {k}" for k in steps) + " |", "|---|" + "---|" * len(steps)]
    for sensor, a in (("gyro", 0.25), ("accel", 0.75)):
        lines.append(f"| {sensor} ({a}) | " + " | ".join(
            f"{v['sample']:+.3f} ± {v['se']:.3f} (√k law {v['theory']:+.3f})" for v in sk[sensor].values()) + " |")
    return lines + [""]


def report(data: dict, folder: Path | None = None) -> str:
    lines = ["# The report's particle filters on the INS study: Figures 8-9 and Table 3", "",
             f"Meander{' (quick: 4 turns)' if data['quick'] else ''}, HG1700; UKF and particle UKFs α = {ALPHA}; "
             f"{data['runs']} paired runs of every filter. Pre-update 3-D error std over curved / straight fixes [cm], "
             "mean over runs ± s.e.; 'vs UKF': the paired reduction of the per-run std against the UKF on the same "
             "runs (positive: better). UPF-lik and AUPF-lik: the report's UPF and AUPF, weighted by the likelihood "
             "alone; RBUPF: the attitude-split Rao-Blackwellized UPF; UKF-bias: the UKF with its gyro-bias prior "
             "widened by eq 36's mean gyro noise. Generated by `benchmarks/paper_ins_particles.py`. The unscented "
             "particle filters push their sigma points "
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
    lines += skewness_lines(data.get("skewness", {}))
    lines += proposal_check(data, folder)
    lines += ["## Findings", "", "| report's claim | jaxnav measured | verdict |", "|---|---|---|"]
    lines += [f"| {f['claim']} | {f['measured']} | {f['verdict']} |" for f in data["findings"]]
    lines += ["", f"Wall time {data['wall_s'] / 60:.1f} min with {data['workers']} worker process(es)."]
    return "\n".join(lines)
