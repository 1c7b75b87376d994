"""Are the UPF's block proposals the per-step one at the report's gaps? (issues 19 and 24)

    python benchmarks/upf_block_gaps.py [--runs 4] [--particles 200] [--intervals 1 10 30] [--sub-seconds 1]

``upf(..., block=True)`` pushes each particle's sigma points through the fix-to-fix interval's
combined step instead of through every IMU step; ``block=S`` through combined steps of S IMU
steps in a row (here ``--sub-seconds`` long). The weights stay exact importance weights either
way. At 1 s fixes block=True matched the per-step proposal at a fourteenth of the time
(perf_ins_upf.py). This script checks the longer gaps of Figure 5 before any paper script could
use them: HG1700, RTK GPS, the meander, the runs, data and particle keys of paper_simulation.py's
UPF rows. It runs both block proposals on the first ``--runs`` of them and compares each run's
error std, curved and straight, with the per-step UPF's on the same run, read from
``--reference`` (the Figure 5 rows of paper_simulation's full run with the per-step proposal,
kept beside this script's results since paper_simulation now runs the block one), as a paired
relative difference with its standard error (+: the block proposal's std is larger).

Writes DIR/upf_block_gaps.md and .json (default benchmarks/results/upf_block_gaps/).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import paper_ins_particles as P  # noqa: E402
from _common import RESULTS, Report, results_dir, write_results  # noqa: E402
from jaxnav.experiments import ins_study as S  # noqa: E402
from jaxnav.experiments import metrics  # noqa: E402
from jaxnav.core.montecarlo import run_keys_of  # noqa: E402

ALPHA = 0.15  # paper_simulation's UKF α, and each particle's


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=4, help="runs (the reference's first ones; it has 4)")
    ap.add_argument("--particles", type=int, default=200)
    ap.add_argument("--intervals", type=float, nargs="+", default=[1.0, 10.0, 30.0], help="fix intervals [s]")
    ap.add_argument("--sub-seconds", type=float, default=1.0, help="length of block=S's combined steps [s]")
    ap.add_argument("--reference", default=str(RESULTS / "upf_block_gaps" / "paper_simulation_steps.json"),
                    help="paper_simulation JSON of a per-step run (its Figure 5 EKF and UPF rows are read)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    ref = json.loads(Path(a.reference).read_text())["record"]
    name = f"UPF({a.particles})"
    # paper_simulation's UPF keys: its --runs (20) data keys, each with a particle key of its own.
    keys = P.particle_keys(run_keys_of(0, ref["runs"]))
    say = Report()
    say(f"HG1700, RTK GPS, the meander; {name}, α = {ALPHA}; block proposals against the per-step one of "
        f"{Path(a.reference).name} on the same {a.runs} runs (data and particle keys)")
    rows, times = {}, {}
    for iv in a.intervals:
        filters = ref["fig5"][str(iv)]["filters"]
        if filters.get(name, {}).get("runs", 0) < a.runs:
            raise SystemExit(f"{a.reference} has no {name} on {a.runs} runs at {iv} s")
        setup = S.prepare(S.StudyConfig(alpha=ALPHA, interval=iv))
        sub = P.proposal_block(setup, "block", a.sub_seconds)
        variants = {"block=True": True} if sub >= setup.K else {"block=True": True, f"block={sub}": sub}
        rows[iv], times[iv] = {}, {"steps": filters[name]["seconds_per_run"]}
        for label, block in variants.items():
            out, _ = P.run_plan(setup, [(P._Run("UPF", a.particles, block), a.runs, 1)], keys, 1, None, f"{iv:g} s: ")
            res = next(iter(out.values()))
            times[iv][label] = res["seconds_per_run"]
            for sec in ("curved", "straight"):
                steps = np.asarray(filters[name]["per_run_std"][sec][:a.runs])
                block_std = np.asarray(res["per_run_std"][sec][:a.runs])
                diff, se = metrics.paired_reduction(steps, block_std)  # − : the block's std is larger
                rows[iv].setdefault(sec, {"steps": steps.tolist(),
                                          "ekf": filters["EKF"]["per_run_std"][sec][:a.runs]})[label] = {
                    "std": block_std.tolist(), "change_pct": -diff, "change_se": se}
    labels = sorted({lb for v in rows.values() for r in v.values() for lb in r if lb.startswith("block")},
                    key=lambda lb: lb != "block=True")
    say("")
    say("| fix interval | section | EKF std [cm] | per-step std [cm] | "
        + " | ".join(f"{lb} std [cm], change [%]" for lb in labels) + " |")
    say("|---:|---|---:|---:|" + "---:|" * len(labels))
    for iv, v in rows.items():
        for sec, r in v.items():
            cells = [f"{100 * np.mean(r[lb]['std']):.2f}, {r[lb]['change_pct']:+.1f} ± {r[lb]['change_se']:.1f}"
                     if lb in r else "—" for lb in labels]
            say(f"| {iv:g} s | {sec} | {100 * np.mean(r['ekf']):.2f} | {100 * np.mean(r['steps']):.2f} | "
                + " | ".join(cells) + " |")
    say("")
    say("Run time per run on one core [s] (the per-step figures are the reference's):")
    for iv, t in times.items():
        say(f"  {iv:g} s fixes: per-step {t['steps']:.0f}; "
            + ", ".join(f"{lb} {t[lb]:.1f} ({t['steps'] / t[lb]:.0f}x faster)" for lb in labels if lb in t))
    verdicts = {}
    for lb in labels:
        ok = [abs(r[lb]["change_pct"]) <= max(5.0, 2 * r[lb]["change_se"])
              for v in rows.values() for r in v.values() if lb in r]
        verdicts[lb] = all(ok)
        say(f"{lb}: within 5 % or 2 standard errors of the per-step proposal at every gap and section: {all(ok)}")
    write_results(results_dir(__file__, a.out), "upf_block_gaps", "# The UPF's block proposals at the report's gaps\n\n"
                  + "\n".join(say.lines), {"args": vars(a), "rows": rows, "times": times, "agree": verdicts})


if __name__ == "__main__":
    main()
