"""paper_particles.py's judgement of its numbers: the measured statements and the findings rows
(split into parts for benchmarks/_verdict.py's rule) of the hand-held sweep and swing."""

from __future__ import annotations

import numpy as np
from _verdict import part
from _verdict import verdict as rule

from jaxnav.core.metrics import standard_error

LABELS = {"EKS": "EKS", "UPS": "UPS(200)", "RBPS": "RBPS(20)", "RBPS-att": "RBPS-att(20)", "RBPS-UPF": "RBPS-UPF(20)",
          "EKS-held": "EKS (held over the gap)"}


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


def _span(summary: dict, m: str, rates, sec: str = "straight") -> str:
    return f"{min(summary[m][r][sec][0] for r in rates):.2f}-{max(summary[m][r][sec][0] for r in rates):.2f} cm"


# The report's own smoothers: its UPS and its RBPS (the split drawn by a UPF).
REPORT_SMOOTHERS = ("UPS", "RBPS-UPF")


def _diff(res: dict, a: str, b: str, rate: float) -> tuple[float, float]:
    """a's straight-fix error std less b's [cm] at the rate on the same runs: the mean paired
    difference and its standard error."""
    def runs(m):
        by_rate = res["per_run"][m]
        return np.asarray((by_rate[rate] if rate in by_rate else by_rate[str(float(rate))])["straight"])

    d = runs(a) - runs(b)
    return float(d.mean()), standard_error(d)


def findings(results: dict) -> list[dict]:
    """The rows of FINDINGS.md this script settles, from the measured values."""
    rows = []
    particles = lambda summ: [m for m in ("UPS", "RBPS-UPF", "RBPS", "RBPS-att") if m in summ]  # noqa: E731
    if "sweep" in results:
        summ, rates = results["sweep"]["summary_by_rate"], results["sweep"]["rates"]
        low = min(rates)

        def meets(m):  # the report's bounds on straights: < 2 cm down to 0.5 Hz, < 5 cm at 0.25 Hz
            return (all(summ[m][r]["straight"][0] < 2.0 for r in rates if r >= 0.5)
                    and summ[m][low]["straight"][0] < (5.0 if low < 0.5 else 2.0))

        ok = [m for m in particles(summ) if meets(m)]
        parts = []
        for m in REPORT_SMOOTHERS:
            if m not in summ:
                continue
            for r in rates:
                bound = 5.0 if r < 0.5 else 2.0
                v, se = summ[m][r]["straight"]
                parts.append(part(f"{LABELS[m]} under {bound:g} cm on straights at {r:g} Hz", bound - v, se, 0.0))
            parts.append(part(f"EKS worse than {LABELS[m]} at {low:g} Hz (straights)",
                              *_diff(results["sweep"], "EKS", m, low), 0.0))
        rows.append({
            "claim": "Hand-held sweep: UPS/RBPS < 2 cm on straights from 5 to 0.5 Hz, < 5 cm at 0.25 Hz; EKS worse at "
                     "0.25 Hz (Fig 23)",
            "measured": f"{results['sweep']['runs']} runs, straight 2-D error std over {', '.join(f'{r:g}' for r in rates)} "
                        "Hz: " + "; ".join(f"{LABELS[m]} {_span(summ, m, rates)}" for m in ["EKS"] + particles(summ))
                        + f"; within the report's bounds: {', '.join(LABELS[m] for m in ok) or 'none'}",
            "parts": parts, "verdict": rule(parts),
            "experiment": "paper_particles.py: the report's split drawn by a UPF (RBPS-UPF, the report's filter) and by "
                          "the bootstrap (RBPS), jaxnav's attitude-only split (RBPS-att), UPS and EKS on the same runs"})
    if "sweep" in results and "EKS-held" in results["sweep"]["summary_by_rate"]:
        rows.append(_held_row(results["sweep"]))
    if "swing" in results:
        summ, rates = results["swing"]["summary_by_rate"], results["swing"]["rates"]
        best = {r: min(summ, key=lambda m: summ[m][r]["straight"][0]) for r in rates}
        parts = ["best on straights: " + ", ".join(f"{r:g} Hz {LABELS[best[r]]}" for r in rates)]
        if "sweep" in results:
            sw = results["sweep"]["summary_by_rate"]
            common = [r for r in rates if r in results["sweep"]["rates"]]
            ratio = {m: np.mean([summ[m][r]["straight"][0] / sw[m][r]["straight"][0] for r in common])
                     for m in summ if m in sw}
            # A smoother that diverges on the sweep (metres, where the report's bounds are 2-5 cm) says
            # nothing about which path is harder: judge on those that work.
            working = [m for m in ratio if max(sw[m][r]["straight"][0] for r in common) < 5.0]
            parts.append("swing / sweep straight std, mean over rates: "
                         + ", ".join(f"{LABELS[m]} {v:.2f}" for m, v in ratio.items())
                         + f" (judged on those under 5 cm on the sweep: {', '.join(LABELS[m] for m in working) or 'none'})")
        judged = []
        for m in REPORT_SMOOTHERS:
            if m in summ and "sweep" in results and m in results["sweep"]["summary_by_rate"]:
                sw = results["sweep"]["summary_by_rate"]
                for r in (r for r in rates if r in results["sweep"]["rates"]):
                    judged.append(part(f"swing worse than the sweep for {LABELS[m]} at {r:g} Hz",
                                       summ[m][r]["straight"][0] - sw[m][r]["straight"][0],
                                       float(np.hypot(summ[m][r]["straight"][1], sw[m][r]["straight"][1])), 0.0))
        if "RBPS-UPF" in summ:
            for r in rates:
                rival = min((m for m in summ if m != "RBPS-UPF"), key=lambda m: summ[m][r]["straight"][0])
                judged.append(part(f"{LABELS['RBPS-UPF']} best at {r:g} Hz (against {LABELS[rival]})",
                                   *_diff(results["swing"], rival, "RBPS-UPF", r), 0.0))
        rows.append({
            "claim": "Hand-held swing worse than the sweep; RBPS best at every rate (Fig 24)",
            "measured": f"{results['swing']['runs']} runs, true swing (arcs side to side, 5.6 m in 14 s): " + "; ".join(parts),
            "parts": judged, "verdict": rule(judged),
            "experiment": "paper_particles.py: the sweep and the swing with the same smoothers and seeds; the report's "
                          "RBPS split drawn both ways (RBPS-UPF, RBPS) against jaxnav's attitude-only RBPS-att"})
    if "sweep" in results and {"UPS", "RBPS-UPF"} <= set(results["sweep"]["summary_by_rate"]):
        res, summ = results["sweep"], results["sweep"]["summary_by_rate"]
        parts = []
        for r in res["rates"]:
            d, se = _diff(res, "RBPS-UPF", "UPS", r)
            ups = summ["UPS"][r]["straight"][0]
            parts.append(part(f"{LABELS['RBPS-UPF']} within ±20 % of {LABELS['UPS']} at {r:g} Hz", 100 * d / ups,
                              100 * se / ups, 20.0, "closeness"))
        rows.append({
            "claim": "Hand-held sweep: RBPS(20) comparable to UPS(200) (Fig 23)",
            "measured": f"{res['runs']} paired runs, straight 2-D error std: " + "; ".join(
                f"{r:g} Hz {summ['RBPS-UPF'][r]['straight'][0]:.2f} against {summ['UPS'][r]['straight'][0]:.2f} cm"
                for r in res["rates"]),
            "parts": parts, "verdict": rule(parts),
            "experiment": "paper_particles.py: the report's RBPS (its split drawn by a UPF) and UPS on the same runs; "
                          "jaxnav's attitude-only RBPS-att beside them"})
    return rows


def _held_row(res: dict) -> dict:
    """The controlled experiment for 'EKS worse at 0.25 Hz': the EKS with its transition matrix
    held over each fix gap (the classic reading of the report's EKF) on the same runs."""
    summ, rates = res["summary_by_rate"], res["rates"]
    low = min(rates)
    rivals = [m for m in REPORT_SMOOTHERS + ("EKS",) if m in summ]
    parts = [part(f"{LABELS['EKS-held']} worse than {LABELS[m]} at {low:g} Hz (straights)",
                  *_diff(res, "EKS-held", m, low), 0.0) for m in rivals]
    return {"claim": "Hand-held sweep: UPS/RBPS < 2 cm on straights from 5 to 0.5 Hz, < 5 cm at 0.25 Hz; EKS worse at "
                     "0.25 Hz (Fig 23)",
            "measured": f"{res['runs']} runs, straight 2-D error std by rate ({', '.join(f'{r:g}' for r in rates)} Hz): "
                        + "; ".join(f"{LABELS[m]} " + ", ".join(f"{summ[m][r]['straight'][0]:.2f}" for r in rates)
                                    for m in ["EKS-held"] + rivals) + " cm",
            "parts": parts, "verdict": rule(parts),
            "experiment": "paper_particles.py: the EKS with its transition matrix formed after each fix and held over the "
                          "gap to the next (EKS-held, jaxnav.core.gap_held) against the EKS and the UPS on the same runs"}
