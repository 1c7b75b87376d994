"""Collect the report's findings from the results the paper scripts wrote into one table,
``benchmarks/results/FINDINGS.md``.

    python benchmarks/findings.py

Every ``benchmarks/results/*/*.json`` that carries a ``findings`` list (entries with claim,
measured, verdict, experiment) contributes its rows; nothing here is typed by hand but the
list of the report's results the table must cover (the digest's "Results to reproduce" and the
§4 results simulation can address), so that a claim no script has settled yet shows as such.
"""

from __future__ import annotations

import json

from _common import RESULTS
from _verdict import RULE, describe, state, verdict

# The report's results (../shared/reference/REPORT-DIGEST.md), in its words, with the script whose
# own tables discuss each until it writes a `findings` row.
CLAIMS = {
    "UKF up to ~50 % better than the EKF in position, mostly on curved segments (Figs 4-6)": "paper_simulation",
    "Little difference between LN-100 and HG1700 at 1 s updates; total station better than GPS (Fig 4)":
        "paper_simulation",
    "Longer gaps: errors grow; UKF/UPF still beat the EKF; at 10 s gaps only screening accuracy (Fig 5)":
        "paper_simulation",
    "Under Gaussian noise the UPF only slightly better than the UKF (Fig 4)": "paper_simulation",
    "The UKF's gain over the EKF grows with the GPS degradation and the interval (Fig 6)": "paper_simulation",
    "α ≪ 0.15 (0.0005, 0.001, 0.01) degrades the UKF (Fig 6)": "paper_simulation",
    "Table 3: HG1700, uniform noise, 1 Hz GPS: UKF std 1.9/2.0/2.0 cm, UPF 1.7/1.9/2.0 cm": "paper_simulation",
    "Table 3's means: HG1700, uniform noise, 1 Hz GPS: UKF 0.1/−0.02/0.6 cm (lat/lon/h), beside stds of 1.9-2.0 cm":
        "paper_simulation",
    "Under asymmetric (APD) noise the EKF and UKF degrade (Figs 8-9)": "paper_ins_particles",
    "Under asymmetric noise the UPF is consistently best; 200/400/600 particles help little; AUPF(200) better "
    "still at 5 s gaps (Figs 8-9)": "paper_ins_particles",
    "Cart lab: AUKS beats AEKS, mostly in turns; NN aiding improves both (Figs 16-19)": "paper_cart_lab",
    "Cart lab: H764G with NN-aided smoothing < 5 cm on straights at 8 s gaps, < 10 cm at 12 s; HG1700/HG1900 1-3 cm "
    "worse (Figs 16-19)": "paper_cart_lab",
    "Hand-held sweep: UPS/RBPS < 2 cm on straights from 5 to 0.5 Hz, < 5 cm at 0.25 Hz; EKS worse at 0.25 Hz "
    "(Fig 23)": "paper_particles",
    "Hand-held sweep: RBPS(20) comparable to UPS(200) (Fig 23)": "paper_particles",
    "Hand-held swing worse than the sweep; RBPS best at every rate (Fig 24)": "paper_particles",
    "Field: WCF alone −11 %; WCF + end-matching −46 % (2 s) to −76 % (6 s) against the UKF alone (Figs 29-30, Table 7)":
        "paper_field",
    "Field: the HG1700 alone better than the HG1900 alone (Figs 29-30)": "paper_field",
    "Static: the HG1700 accelerometers noisier than the HG1900's, below 1 Hz, with lines at 0.02 and 0.04 Hz; none in "
    "the HG1900's (Fig 12, Table 4)": "paper_static",
    "Static: the HG1700 gyros slightly noisier than the HG1900's, their biases against Earth rate lower (Fig 13, "
    "Table 5)": "paper_static",
    "Self-calibration: all 9 accelerometer parameters estimable; of the gyros only the biases, at Earth rate (§4.5.1)":
        "paper_calibration",
    "Self-calibration: the 9 calibrated accelerometer terms (3.0) improve positioning through outages (Figs 34-35)":
        "paper_calibration",
    "Self-calibration, short (2 s) outages: the 9-parameter gyro solution (3.9) beats the 3-parameter one (3.3) for "
    "both IMUs (Figs 34-35)": "paper_calibration",
    "Self-calibration, longer outages: the calibrated gyro biases alone (3.3) generally best (Figs 34-35)":
        "paper_calibration",
    "Self-calibration, longer outages: no improvement for the HG1900, in fact the opposite (Fig 35)": "paper_calibration",
}


def main() -> None:
    rows, sources = {}, {}
    for path in sorted(RESULTS.glob("*/*.json")):
        for f in json.loads(path.read_text()).get("findings", []):
            rows.setdefault(f["claim"], []).append(f)
            sources.setdefault(f["claim"], []).append(path.relative_to(RESULTS).as_posix())
    unknown = sorted(set(rows) - set(CLAIMS))
    if unknown:
        raise SystemExit(f"findings for claims not in CLAIMS: {unknown}")
    lines = ["# The report's findings, settled by the benchmark scripts", "", RULE, "",
             ("Written by `benchmarks/findings.py` from the `findings` of each script's JSON. A row that lists its "
              "parts gets its verdict from the rule here, recomputed from the parts' numbers; a row that does not yet "
              "is marked so, its verdict being its script's own test. A claim marked 'not yet in this table' is "
              "measured by the script named, in its own Markdown, but that script does not yet write a structured "
              "verdict."), "",
             "| report's claim | jaxnav measured | verdict | controlled experiment | source |", "|---|---|---|---|---|"]
    details = []
    for claim, script in CLAIMS.items():
        for f, src in zip(rows.get(claim, []), sources.get(claim, [])):
            if "parts" in f:
                v = verdict(f["parts"])
                states = [state(p) for p in f["parts"]]
                held, judged = states.count("holds"), len(states) - states.count("not judged")
                cell = f"{v.split(':')[0]} ({held} of {judged} parts hold: each below)"
                details += [f"### {claim}", "", f"`{src}`: **{v.split(':')[0]}**", "",
                            *[f"- {describe(p)}" for p in f["parts"]], ""]
            else:
                cell = f"{f['verdict']} (the script's own test; not yet split into parts)"
            lines.append(f"| {claim} | {f['measured']} | {cell} | {f['experiment']} | `{src}` |")
        if claim not in rows:
            lines.append(f"| {claim} | see `{script}/` | not yet in this table | — | — |")
    if details:
        lines += ["", "## Each claim's parts", "", *details]
    lines += ["", "## What each reproduction costs", "",
              ("Wall time of each paper script's last full run on its defaults, from the `wall.json` it writes; a "
               "script not listed has not recorded one yet."), "",
              "| script | wall time [min] | cores | measured | note |", "|---|---|---|---|---|"]
    total = 0.0
    for path in sorted(RESULTS.glob("*/wall.json")):
        w = json.loads(path.read_text())
        if not w["quick"]:
            total += w["wall_s"]
            lines.append(f"| `{w['script']}` | {w['wall_s'] / 60:.1f} | {w['machine']['cores']} | {w['machine']['date']} | "
                         f"{w.get('timing_note', '')} |")
    lines.append(f"| all of the above | {total / 60:.1f} | | | |")
    (RESULTS / "FINDINGS.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
