"""The UKF's gain over the report's own EKF, in each reading of its text, beside jaxnav's EKF (the
Jacobian at every IMU step) and the UKF, on the meander with HG1700 and RTK fixes.

    python benchmarks/paper_classic_ekf.py [--runs 20] [--workers N] [--out DIR] [--quick]

The report finds the UKF "up to 50 % better" than the EKF in position, mostly on curves; over
jaxnav's EKF the gain is within a few percent of 0 (paper_simulation.md). Its EKF is a loosely
coupled, decentralized error-state filter, which its text leaves open to three readings, each
run here (jaxnav.experiments.ins_study.READINGS):

- **classic**: closed loop at the IMU rate, the transition matrix composed from the one-step
  Jacobian at the solution and held over the update interval (and, at 5 and 10 s, over 1 s);
- **I + F·T**: the same with Φ = I + F·T over the held span (the textbook first order);
- **open loop**: the INS runs free from the initial solution and the error model is linearized
  about that drifting solution, never fed back (jaxnav.core.nominal).

At 1, 5 and 10 s between fixes every filter sees the same runs (same seed), so the UKF's gain over
each EKF is a paired reduction of the per-run std of the pre-update 3-D error, with its standard
error; straight fixes are also split by whether their gap held a turn. UKF α = 0.15, the report's
default. Writes DIR/paper_classic_ekf.md and .json (a findings row per reading), and prints its
wall time.
"""

from __future__ import annotations

import json
import math
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

from _common import pct, record_wall, results_dir, study_parser, write_results  # noqa: E402
from _verdict import part  # noqa: E402
from _verdict import verdict as rule  # noqa: E402

from jaxnav.experiments import ins_study as S  # noqa: E402
from jaxnav.experiments import metrics  # noqa: E402

INTERVALS = (1.0, 5.0, 10.0)
ALPHA = 0.15  # the report's default α
IMU_RATE = 50  # the meander's IMU steps per second (hold of 1 s)
CLAIM = "UKF up to ~50 % better than the EKF in position, mostly on curved segments (Figs 4-6)"


def study(interval: float, hold, filters, runs: int, workers: int, pool, quick: bool) -> dict:
    cfg = S.StudyConfig(interval=interval, alpha=ALPHA, filters=filters, hold=hold,
                        scenario_kwargs={"turns": 4} if quick else {})
    t = time.perf_counter()
    res = S.run(cfg, runs=runs, chunk=min(runs, 10), progress=False, workers=workers, pool=pool)
    print(f"  interval {interval:g} s, hold {hold}, {filters}: {time.perf_counter() - t:.0f} s "
          f"(compile {res['compile_s']:.0f} s)", file=sys.stderr)
    return res


def gain(a: dict, b: dict, section: str) -> tuple[float, float]:
    """UKF (b) against an EKF (a): paired reduction [%] of the per-run error std and its s.e."""
    return metrics.paired_reduction(a["per_run_std"][section], b["per_run_std"][section])


# The table's rows: label -> (filter name, hold); hold None: the update interval.
ROWS = {"EKF": ("EKF", None), "classic (update)": (S.CLASSIC, None), "I + F·T (update)": (S.CLASSIC_LINEAR, None),
        "open loop": (S.OPEN_LOOP, None), "UKF": ("UKF", None), "classic (1 s)": (S.CLASSIC, IMU_RATE),
        "I + F·T (1 s)": (S.CLASSIC_LINEAR, IMU_RATE)}
READINGS = {"classic (update)": "the transition matrix composed and held over the update interval",
            "I + F·T (update)": "Φ = I + F·T over the update interval",
            "open loop": "the error model about the free-inertial solution, no feedback"}
SECTIONS = ("curved", "straight", "straight_after_turn", "straight_clear")


def main(argv=None) -> None:
    ap = study_parser(__doc__, "4 turns, 4 runs, 1 and 5 s")
    args = ap.parse_args(argv)
    if args.replot:
        data = json.loads((results_dir(__file__, args.out) / "paper_classic_ekf.json").read_text())
        data["intervals"] = {f"{float(k):g}": v for k, v in data["intervals"].items()}
        write(data, args.out)  # the JSON keeps the machine it was measured on
        return
    runs = 4 if args.quick else args.runs
    intervals = INTERVALS[:2] if args.quick else INTERVALS
    t0 = time.perf_counter()
    pool = S.worker_pool(args.workers) if args.workers > 1 else None
    rows = {}
    try:
        for interval in intervals:
            row = {}
            for hold in (None, IMU_RATE) if interval > 1.0 else (None,):
                names = tuple(dict.fromkeys(n for n, h in ROWS.values() if h == hold))
                f = study(interval, hold, names, runs, args.workers, pool, args.quick)["filters"]
                row.update({label: f[n] for label, (n, h) in ROWS.items() if h == hold})
            rows[interval] = row
    finally:
        if pool is not None:
            pool.shutdown()
    wall = time.perf_counter() - t0
    data = {"runs": runs, "alpha": ALPHA, "quick": args.quick, "wall_s": wall, "intervals": {}}
    for interval, row in rows.items():
        data["intervals"][f"{interval:g}"] = {
            name: {"curved": s["curved"], "straight": s["straight"], "nees_mean": s["nees_mean"],
                   "ukf_gain": None if name == "UKF" else {sec: gain(s, row["UKF"], sec) for sec in SECTIONS}}
            for name, s in row.items()}
    write(data, args.out)
    record_wall(results_dir(__file__, args.out), __file__, wall, args.quick)


def finding(data: dict, reading: str) -> dict:
    """The report's claim judged on one reading of its EKF (held over the update interval): better
    by up to ~50 %, mostly on curves, at each of its fix intervals (Figures 4-6)."""
    held = {i: row[reading]["ukf_gain"] for i, row in data["intervals"].items()}
    parts = [part(f"better than the EKF ({reading}) on curves at {i} s", *g["curved"], 5.0) for i, g in held.items()]
    parts += [part(f"more on curves than on straights at {i} s ({reading})", g["curved"][0] - g["straight"][0],
                   math.hypot(g["curved"][1], g["straight"][1]), 5.0) for i, g in held.items()]
    i_c, g_c = max(((i, g["curved"]) for i, g in held.items()), key=lambda e: e[1][0])
    parts.append(part(f"about 50 % (over 40 %) on curves somewhere ({reading}; largest: {i_c} s)", *g_c, 40.0))
    gains = "; ".join(f"{i} s {pct(g['curved'])} curved, {pct(g['straight'])} straight" for i, g in held.items())
    over_ekf = max(abs(row["EKF"]["ukf_gain"][sec][0]) for row in data["intervals"].values() for sec in ("curved", "straight"))
    return {"claim": CLAIM, "measured": f"UKF gain over the EKF read as {READINGS[reading]}: {gains}; over jaxnav's "
                                        f"EKF within ±{over_ekf:.1f} %",
            "parts": parts, "verdict": rule(parts),
            "experiment": f"paper_classic_ekf.py: the report's EKF read as {READINGS[reading]}, beside the other "
                          "readings, paired runs against the UKF at 1, 5, 10 s"}


def markdown(data: dict) -> tuple[str, list[dict]]:
    """The results table, the straight fixes split by turns, and a findings row per reading."""
    def cm(s, section):
        return f"{100 * s[section]['std']:.2f} ± {100 * s[section]['std_se']:.2f}"

    lines = ["# The UKF against the report's EKF, in each reading", "",
             f"Meander, HG1700, Gaussian IMU noise, RTK fixes; {data['runs']} paired runs; UKF α = {data['alpha']}. "
             "Std of the pre-update 3-D error [cm] (mean over runs ± s.e.), NEES per state (1 when consistent), and "
             "the UKF's paired gain over each EKF [%] (100 · mean(EKF − UKF) / mean(EKF) of the per-run stds ± s.e.). "
             "'(update)': held over the whole update interval; '(1 s)': over 50 IMU steps. 'open loop': the error "
             "model about the free-inertial solution, never fed back.", "",
             "| fixes every | filter | curved std | straight std | NEES/21 | UKF gain, curved | UKF gain, straight |",
             "|---|---|---|---|---|---|---|"]
    for interval, row in data["intervals"].items():
        for name, s in row.items():
            g = s["ukf_gain"]
            gtxt = [pct(g[sec]) if g else "" for sec in ("curved", "straight")]
            lines.append(f"| {interval} s | {name} | {cm(s, 'curved')} | {cm(s, 'straight')} | "
                         f"{s['nees_mean'] / 21:.2f} | {gtxt[0]} | {gtxt[1]} |")
    lines += ["", "Straight fixes by whether their gap held a turn: the UKF's gain over each EKF.", "",
              "| fixes every | filter | after a turn | no turn in the gap |", "|---|---|---|---|"]
    for interval, row in data["intervals"].items():
        for name, s in row.items():
            g = s["ukf_gain"]
            if g and "straight_after_turn" in g:
                lines.append(f"| {interval} s | {name} | {pct(g['straight_after_turn'])} | {pct(g['straight_clear'])} |")
    rows = [finding(data, r) for r in READINGS if all(r in row for row in data["intervals"].values())]
    lines += ["", "Verdicts for 'the UKF is up to 50 % better than the EKF', on each reading of the report's EKF:", ""]
    lines += [f"- {r['measured']}: **{r['verdict']}**" for r in rows]
    lines += ["", f"Wall time {data['wall_s']:.0f} s."]
    return "\n".join(lines), rows


def write(data: dict, out) -> None:
    text, data["findings"] = markdown(data)
    folder = results_dir(__file__, out)
    write_results(folder, "paper_classic_ekf", text, data)
    print(text)
    print(f"wrote {folder}", file=sys.stderr)


if __name__ == "__main__":
    main()
