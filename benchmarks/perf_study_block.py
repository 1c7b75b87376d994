"""The INS study's covariance once per block against at every IMU step: accuracy and speed.

    python benchmarks/perf_study_block.py [--runs 100] [--blocks 5 10 25 50] [--interval 1]

``jaxnav run``'s job (meander, HG1700, Gaussian noise, RTK fixes, EKF and UKF, α = 1) with the
covariance propagated at every IMU step (today's filters) and once per block of n IMU steps
(:class:`~jaxnav.core.held.BlockExtended`, :class:`~jaxnav.core.held.BlockUnscented`: the mean
still at every step). Every setting sees the same runs (same seed), so each block filter's
change against the per-step one is a paired difference of the per-run std of the pre-update
3-D error and of the per-run NEES, with its standard error (detectable beyond two of them).
A block agrees when every value lies within one standard error of the per-step one. Prints compile and
run time separately; writes DIR/perf_study_block.md and .json.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys

import jax

jax.config.update("jax_enable_x64", True)

from _common import results_dir, write_results, machine_line  # noqa: E402
from jaxnav.experiments import ins_study as S  # noqa: E402
from jaxnav.experiments import metrics  # noqa: E402

SECTIONS = ("curved", "straight")


def agreement(per: dict, blk: dict) -> dict:
    """Per section and for the NEES: the paired change [%] (± s.e.) against the per-step filter,
    whether it is detectable (beyond 2 paired s.e.) and whether the value agrees (within one
    standard error of the per-step one: the issue's criterion for a default)."""
    out = {}
    for key, a, b, v, v0, se in [(sec, per["per_run_std"][sec], blk["per_run_std"][sec], blk[sec]["std"],
                                  per[sec]["std"], per[sec]["std_se"]) for sec in SECTIONS] + [
            ("nees", per["per_run_nees"], blk["per_run_nees"], blk["nees_mean"], per["nees_mean"], per["nees_se"])]:
        g = metrics.paired_reduction(a, b)
        out[key] = {"change": [-g[0], g[1]], "detectable": bool(abs(g[0]) > 2 * g[1]), "agrees": bool(abs(v - v0) <= se)}
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=100, help="Monte Carlo runs (default 100, jaxnav run's)")
    ap.add_argument("--blocks", type=int, nargs="+", default=[5, 10, 25, 50], help="IMU steps per covariance step")
    ap.add_argument("--interval", type=float, default=1.0, help="seconds between fixes (default 1)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="worker processes (default: cores)")
    ap.add_argument("--turns", type=int, default=None, help="meander turns (default the scenario's)")
    ap.add_argument("--out", default=None, help="results folder (default benchmarks/results/perf_study_block)")
    a = ap.parse_args(argv)
    print(machine_line(), flush=True)
    kw = {"turns": a.turns} if a.turns else {}
    rows = {}
    with S.worker_pool(a.workers) if a.workers > 1 else contextlib.nullcontext() as pool:
        for block in [None] + a.blocks:
            cfg = S.StudyConfig(interval=a.interval, block=block, scenario_kwargs=kw)
            r = S.run(cfg, runs=a.runs, chunk=min(25, a.runs), progress=False, workers=a.workers, pool=pool)
            rows["step" if block is None else str(block)] = r
            print(f"block {block}: compile {r['compile_s']:.1f} s, run {r['run_s']:.1f} s", file=sys.stderr, flush=True)
    K = S.prepare(cfg).K
    rate = K / a.interval  # IMU steps per second
    lines = ["# Covariance once per block against at every IMU step", "", machine_line(), "",
             f"jaxnav run's job at {a.interval:g} s fixes ({K} IMU steps), {a.runs} paired runs. Std of the pre-update 3-D "
             "error [cm] (mean over runs ± s.e.); change: paired change of the per-run std against the per-step filter "
             "[%] ± s.e. (* beyond 2 s.e.); NEES/21 averaged over fixes and runs ± s.e., its paired change [%]; agrees: "
             "every value within 1 s.e. of the per-step one; "
             "times summed over both filters' programs (2 cores: compile is the most any worker spent).", "",
             "| covariance every | filter | curved std | straight std | change curved | change straight | NEES/21 | "
             "change NEES | agrees | compile s | run s |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    data = {"runs": a.runs, "interval": a.interval, "rows": {}}
    for label, r in rows.items():
        data["rows"][label] = {"compile_s": r["compile_s"], "run_s": r["run_s"], "filters": {}}
        for i, (name, s) in enumerate(r["filters"].items()):
            ag = None if label == "step" else agreement(rows["step"]["filters"][name], s)
            data["rows"][label]["filters"][name] = {"curved": s["curved"], "straight": s["straight"],
                                                    "nees_mean": s["nees_mean"], "nees_se": s["nees_se"],
                                                    "agreement": ag}
            cm = [f"{100 * s[sec]['std']:.3f} ± {100 * s[sec]['std_se']:.3f}" for sec in SECTIONS]
            ch = ["" if ag is None else f"{ag[k]['change'][0]:+.2f} ± {ag[k]['change'][1]:.2f}"
                  + ("*" if ag[k]["detectable"] else "") for k in SECTIONS + ("nees",)]
            ok = "" if ag is None else ("yes" if all(v["agrees"] for v in ag.values()) else "no")
            times = [f"{r['compile_s']:.1f}", f"{r['run_s']:.1f}"] if i == 0 else ["", ""]
            every = "IMU step" if label == "step" else f"{label} steps ({int(label) / rate:g} s)"
            lines.append(f"| {every} | {name} | {cm[0]} | {cm[1]} | {ch[0]} | {ch[1]} | "
                         f"{s['nees_mean'] / 21:.3f} ± {s['nees_se'] / 21:.3f} | {ch[2]} | {ok} | {times[0]} | {times[1]} |")
    text = "\n".join(lines)
    print(text)
    folder = results_dir(__file__, a.out)
    write_results(folder, "perf_study_block", text, data)
    print(f"wrote {folder}", file=sys.stderr)


if __name__ == "__main__":
    main()
