"""Why LN-100 and HG1700 differ where the report finds little difference (Figure 4): the HG1700
with one of its error terms swapped for the LN-100's at a time, on the same runs.

    python benchmarks/grade_swaps.py [--runs 20] [--quick] [--out DIR]

Figure 4's setting (meander, RTK fixes every 1 s, Gaussian IMU noise, the UKF at α = 0.15), 20
paired runs per grade. Each row is the HG1700 with one term of the LN-100 (accelerometer bias,
its scale factor, the velocity random walk, gyro bias, its scale factor, the angle random
walk), and the paired change of the UKF's 3-D error std against the HG1700 on curved and
straight fixes (positive: the swap helps); the LN-100 itself closes the table. The other reading
of Table 1's accelerometer random walk ('mg/√hr' as printed: a density per √hour, 60x smaller
than jaxnav's mg/√Hz reading) is run for both grades. Writes
``benchmarks/results/grade_swaps/grade_swaps.md`` and ``.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jax

jax.config.update("jax_enable_x64", True)
from _common import pct, results_dir, write_results

from jaxnav.core.metrics import paired_reduction
from jaxnav.experiments import ins_study as S
from jaxnav.nav import imu as I

TERMS = ("accel_bias", "accel_sf", "vrw", "gyro_bias", "gyro_sf", "arw")
ALPHA = 0.15  # the report's default UKF α


def grades() -> dict[str, I.Grade]:
    """The settings: the HG1700, one swap per term, the LN-100, and both with the other reading
    of the accelerometer random walk (÷ 60: per √hour instead of per √Hz)."""
    hg, ln = I.GRADES["HG1700"], I.GRADES["LN-100"]
    out = {"HG1700": hg}
    out |= {f"HG1700 with LN-100's {t}": dataclasses.replace(hg, name=f"HG1700+LN-100 {t}", **{t: getattr(ln, t)})
            for t in TERMS}
    out["LN-100"] = ln
    out |= {f"{g.name}, VRW per √h": dataclasses.replace(g, name=f"{g.name} vrw/60", vrw=g.vrw / 60.0) for g in (hg, ln)}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--quick", action="store_true", help="4 runs")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    runs, t0 = (4 if a.quick else a.runs), time.perf_counter()
    rows = {}
    for label, g in grades().items():
        I.GRADES.setdefault(g.name, g)  # the study takes a grade by name (one process: no workers)
        r = S.run(S.StudyConfig(grade=g.name, filters=("UKF",), alpha=ALPHA), runs=runs, chunk=min(10, runs),
                  progress=False)["filters"]["UKF"]
        rows[label] = {"grade": dataclasses.asdict(g), **{sec: r[sec] for sec in ("curved", "straight")},
                       "per_run_std": r["per_run_std"]}
        print(f"{label}: curved {100 * r['curved']['std']:.2f} cm, straight {100 * r['straight']['std']:.2f} cm",
              flush=True)
    base = rows["HG1700"]["per_run_std"]
    for row in rows.values():
        row["change"] = {sec: paired_reduction(base[sec], row["per_run_std"][sec]) for sec in ("curved", "straight")}
    md = ["# LN-100 against HG1700, one error term at a time", "",
          (f"Meander, RTK fixes every 1 s, Gaussian IMU noise, UKF α = {ALPHA}, {runs} paired runs. Std of the "
           "pre-update 3-D error [cm] (mean over runs ± s.e.); change: the paired reduction against the HG1700 [%] "
           "(positive: smaller errors)."), "",
          "| setting | curved std | straight std | change, curved | change, straight |", "|---|---|---|---|---|"]
    for label, row in rows.items():
        c, s = row["curved"], row["straight"]
        md.append(f"| {label} | {100 * c['std']:.2f} ± {100 * c['std_se']:.2f} | {100 * s['std']:.2f} ± "
                  f"{100 * s['std_se']:.2f} | {pct(row['change']['curved'])} | {pct(row['change']['straight'])} |")
    wall = time.perf_counter() - t0
    md += ["", f"Wall time {wall:.0f} s."]
    print("\n".join(md))
    write_results(results_dir(__file__, a.out), "grade_swaps", "\n".join(md),
                  {"runs": runs, "alpha": ALPHA, "wall_s": wall, "rows": rows})


if __name__ == "__main__":
    main()
