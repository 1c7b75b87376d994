"""paper_simulation.py's judgement of its numbers: the paired gains, the verdicts, the findings
rows for FINDINGS.md and the explanations of where jaxnav differs from the report."""

from __future__ import annotations

import itertools
import math

from _common import pct
from _verdict import not_judged, part
from _verdict import verdict as rule

from jaxnav.experiments import metrics

TS_DISTANCE = 100.0  # total-station distance [m] for its ppm term (not given by the report)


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


def findings(fig4, fig5, fig6, baselines, upfs, t3=None) -> list[dict]:
    """The rows of FINDINGS.md this script settles, from the measured values."""
    rows = []
    if t3 is not None:  # the report's means are a few tenths of a cm beside stds of 2 cm: near zero
        u = t3["filters"]["UKF"]["ned"]
        parts = [part(f"UKF mean error near zero (within ±0.6 cm, a third of the report's std), {ax}",
                      100 * u[ax]["mean"], 100 * u[ax]["mean_se"], 0.6, "closeness") for ax in ("north", "east", "down")]
        rows.append({
            "claim": "Table 3's means: HG1700, uniform noise, 1 Hz GPS: UKF 0.1/−0.02/0.6 cm (lat/lon/h), beside stds "
                     "of 1.9-2.0 cm",
            "measured": "UKF mean pre-update error N/E/D: " + ", ".join(f"{cm(u[ax], 'mean')}" for ax in u) + " cm",
            "parts": parts, "verdict": rule(parts),
            "experiment": "paper_simulation.py Table 3 (uniform noise, 1 Hz GPS, same runs as the EKF's); the UPF's "
                          "Table 3 is paper_ins_particles.py's"})
    ln, hg = fig4[("LN-100", "rtk")], fig4[("HG1700", "rtk")]
    ts = fig4[("HG1700", "total_station")]
    grade = [paired_gain(hg, "UKF", ln, "UKF", sec) for sec in ("curved", "straight")]
    station = [paired_gain(hg, "UKF", ts, "UKF", sec) for sec in ("curved", "straight")]
    parts = [part(f"LN-100 and HG1700 alike, {sec}", g[0], g[1], 10.0, "closeness")
             for sec, g in zip(("curved", "straight"), grade)]
    parts += [part(f"total station better than GPS, {sec}", g[0], g[1], 5.0) for sec, g in zip(("curved", "straight"),
                                                                                                 station)]
    rows.append({
        "claim": "Little difference between LN-100 and HG1700 at 1 s updates; total station better than GPS (Fig 4)",
        "measured": f"UKF, GPS, 1 s: LN-100 against HG1700 {pct(grade[0])} curved, {pct(grade[1])} straight "
                    f"(positive: LN-100 better); total station (2 mm + 2 ppm at {TS_DISTANCE:g} m) against GPS, "
                    f"HG1700: {pct(station[0])} curved, {pct(station[1])} straight",
        "parts": parts, "verdict": rule(parts),
        "experiment": "paper_simulation.py Figure 4: three grades × two ranging systems on the same seeds; 'little "
                      "difference' means within ±10 %, 'better' more than 5 % (both with 2 s.e.); grade_swaps.py: "
                      "the HG1700 with one LN-100 term at a time, and Table 1's other VRW reading"})
    gaps = sorted(fig5)
    parts = []
    for a, b in itertools.pairwise(gaps):
        sa, sb = fig5[a]["filters"]["UKF"]["straight"], fig5[b]["filters"]["UKF"]["straight"]
        parts.append(part(f"errors grow from {a:g} to {b:g} s gaps (UKF, straight)", 100 * (sb["std"] / sa["std"] - 1),
                          100 * math.hypot(sa["std_se"], sb["std_se"]) / sa["std"], 5.0))
    longer = [iv for iv in gaps if iv > 1]
    beat = {name: [paired_gain(fig5[iv], "EKF", fig5[iv], name, sec) for iv in longer if name in fig5[iv]["filters"]
                   for sec in ("curved", "straight")] for name in ["UKF"] + upfs}
    beat = {name: gs for name, gs in beat.items() if gs}  # a quick run has the UPF at 1 s only
    parts += [part(f"{name} better than jaxnav's EKF at {iv:g} s, {sec}",
                   *paired_gain(fig5[iv], "EKF", fig5[iv], name, sec), 5.0)
              for name in beat for iv in longer if name in fig5[iv]["filters"] for sec in ("curved", "straight")]
    parts.append(not_judged("at 10 s gaps only screening accuracy"))
    rows.append({
        "claim": "Longer gaps: errors grow; UKF/UPF still beat the EKF; at 10 s gaps only screening accuracy (Fig 5)",
        "measured": "UKF straight std at " + ", ".join(f"{iv:g} s {100 * fig5[iv]['filters']['UKF']['straight']['std']:.1f} cm"
                                                        for iv in gaps)
                    + "; gain over the EKF at the longer gaps (curved, straight): "
                    + "; ".join(f"{name} " + ", ".join(pct(g) for g in gs) for name, gs in beat.items())
                    + (f" ({len(upfs) and fig5[1.0]['filters'][upfs[0]]['runs']} runs for the UPF)" if upfs else ""),
        "parts": parts, "verdict": rule(parts),
        "experiment": "paper_simulation.py Figure 5 on paired runs; the EKF's linearization error is isolated by "
                      "paper_classic_ekf.py (the report's EKF, held over the gap)"})
    changes = [paired_gain(fig6[(iv, b, 0.0005)], "UKF", fig6[(iv, b, 0.15)], "UKF", "curved")
               for iv in (1.0, 5.0) for b in baselines]
    worse = sum(g[0] > max(5, 2 * g[1]) for g in changes if math.isfinite(g[0]))
    detect = sum(g[0] > 2 * g[1] for g in changes if math.isfinite(g[0]))
    small = sorted({a for _, _, a in fig6 if isinstance(a, float) and a < 0.15})
    parts = [part(f"α = {a:g} worse than 0.15 at {iv:g} s, {b / 1000:g} km (curved)",
                  *paired_gain(fig6[(iv, b, a)], "UKF", fig6[(iv, b, 0.15)], "UKF", "curved"), 5.0)
             for a in small for iv in (1.0, 5.0) for b in baselines if (iv, b, a) in fig6]
    rows.append({
        "claim": "α ≪ 0.15 (0.0005, 0.001, 0.01) degrades the UKF (Fig 6)",
        "measured": f"UKF α = 0.0005 against 0.15, curved std: {min(c[0] for c in changes):+.1f} % to "
                    f"{max(c[0] for c in changes):+.1f} % (positive: worse) over {len(changes)} settings (1 s, 5 s × "
                    f"{', '.join(f'{b / 1000:g}' for b in baselines)} km); worse by > 2 s.e. in {detect}, by > 5 % "
                    f"and 2 s.e. in {worse}",
        "parts": parts, "verdict": rule(parts),
        "experiment": "paper_simulation.py Figure 6; the rounding of the sigma points is isolated by "
                      "paper_ukf_alpha.py (points relative to the mean's latitude or as absolute radians, order reversed)"})
    upf = next((n for n in upfs if n in fig5.get(1.0, {}).get("filters", {})), None)
    if upf:  # Figure 4's setting (HG1700, GPS, 1 s, Gaussian) is Figure 5's at 1 s, where the UPF ran
        gains = {sec: paired_gain(fig5[1.0], "UKF", fig5[1.0], upf, sec) for sec in ("curved", "straight")}
        parts = [part(f"{upf} better than the UKF, {sec}", *g, 0.0) for sec, g in gains.items()]
        parts += [part(f"{upf} only slightly apart from the UKF (±10 %), {sec}", *g, 10.0, "closeness")
                  for sec, g in gains.items()]
        rows.append({
            "claim": "Under Gaussian noise the UPF only slightly better than the UKF (Fig 4)",
            "measured": f"HG1700, GPS, 1 s, {fig5[1.0]['filters'][upf]['runs']} paired runs: {upf} against the UKF "
                        + ", ".join(f"{pct(g)} {sec}" for sec, g in gains.items()) + " (positive: the UPF better)",
            "parts": parts, "verdict": rule(parts),
            "experiment": "paper_simulation.py Figure 5's 1 s setting; why the UPF's weights collapse on the INS: "
                          "particles_ins_weights.py"})
    gain = {(iv, b): paired_gain(fig6[(iv, b, "EKF")], "EKF", fig6[(iv, b, 0.15)], "UKF", "curved")
            for iv in (1.0, 5.0) for b in baselines if (iv, b, "EKF") in fig6 and (iv, b, 0.15) in fig6}
    if len(gain) == 2 * len(baselines):
        def grows(a, b, name):
            return part(name, gain[b][0] - gain[a][0], math.hypot(gain[a][1], gain[b][1]), 5.0)

        parts = [grows((1.0, b), (5.0, b), f"larger at 5 s than at 1 s, {b / 1000:g} km") for b in baselines]
        lo, hi = min(baselines), max(baselines)
        parts += [grows((iv, lo), (iv, hi), f"larger at {hi / 1000:g} km than at {lo / 1000:g} km, {iv:g} s")
                  for iv in (1.0, 5.0)]
        rows.append({
            "claim": "The UKF's gain over the EKF grows with the GPS degradation and the interval (Fig 6)",
            "measured": "UKF (α = 0.15) gain over the EKF, curved: " + "; ".join(
                f"{iv:g} s, {b / 1000:g} km {pct(g)}" for (iv, b), g in gain.items()),
            "parts": parts, "verdict": rule(parts),
            "experiment": "paper_simulation.py Figure 6 on paired runs; gains in percentage points, 'larger' by more "
                          "than 5 points and 2 s.e."})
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
        f"settings, by the verdict criterion (> 5 % and > 2 s.e.) in {len(worse)}. The naive Σ wᵢXᵢ form over "
        "absolute states has a centre weight 1 − 1/α² (−4·10⁶ at α = 0.0005); the round-off table above shows the "
        "latitude error it would add in float64 at every step. jaxnav's deviation form avoids that, but the "
        "points' own latitudes round too when held as absolute radians; paper_ukf_alpha.py separates the two "
        "(the INS's points are now relative to the mean's latitude, and a small α then changes nothing).")
    return lines
