"""The UKF's gain over the report's own EKF: the classic error-state EKF whose transition matrix
is formed from the navigation solution and held (jaxnav.core.held), beside jaxnav's EKF (the
Jacobian at every IMU step) and the UKF, on the meander with HG1700 and RTK fixes.

    python benchmarks/paper_classic_ekf.py [--runs 20] [--workers N] [--out DIR] [--quick]

The report finds the UKF "up to 50 % better" than the EKF in position, mostly on curves; over
jaxnav's EKF the gain is within a few percent of 0 (paper_simulation.md). Here, at 1, 5 and 10 s between fixes, every filter sees the
same runs (same seed), so the UKF's gain over each EKF is a paired reduction of the per-run std
of the pre-update 3-D error, with its standard error; the classic EKF holds its matrix over the
whole update interval (the coarsest reading of the report) and, at 5 and 10 s, over 1 s. UKF
α = 0.15, the report's default. Writes DIR/paper_classic_ekf.md and .json, and prints its wall
time.
"""

from __future__ import annotations

import json
import math
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

from _common import record_wall, results_dir, study_parser, write_results  # noqa: E402
from _verdict import part  # noqa: E402
from _verdict import verdict as rule  # noqa: E402

from jaxnav.experiments import ins_study as S  # noqa: E402
from jaxnav.experiments import metrics  # noqa: E402

INTERVALS = (1.0, 5.0, 10.0)
ALPHA = 0.15  # the report's default α
IMU_RATE = 50  # the meander's IMU steps per second (hold of 1 s)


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
            res = study(interval, None, ("EKF", S.CLASSIC, "UKF"), runs, args.workers, pool, args.quick)
            f = res["filters"]
            row = {"EKF": f["EKF"], "classic (update)": f[S.CLASSIC], "UKF": f["UKF"]}
            if interval > 1.0:
                row["classic (1 s)"] = study(interval, IMU_RATE, (S.CLASSIC,), runs, args.workers, pool,
                                             args.quick)["filters"][S.CLASSIC]
            rows[interval] = row
    finally:
        if pool is not None:
            pool.shutdown()
    wall = time.perf_counter() - t0
    data = {"runs": runs, "alpha": ALPHA, "quick": args.quick, "wall_s": wall, "intervals": {}}
    for interval, row in rows.items():
        data["intervals"][f"{interval:g}"] = {
            name: {"curved": s["curved"], "straight": s["straight"], "nees_mean": s["nees_mean"],
                   "ukf_gain": None if name == "UKF" else {sec: gain(s, row["UKF"], sec) for sec in ("curved", "straight")}}
            for name, s in row.items()}
    write(data, args.out)
    record_wall(results_dir(__file__, args.out), __file__, wall, args.quick)


def markdown(data: dict) -> tuple[str, str, dict]:
    """The results table, the explained share of the report's 50 % and the verdict."""
    def cm(s, section):
        return f"{100 * s[section]['std']:.2f} ± {100 * s[section]['std_se']:.2f}"

    lines = ["# The UKF against the report's classic EKF", "",
             f"Meander, HG1700, Gaussian IMU noise, RTK fixes; {data['runs']} paired runs; UKF α = {data['alpha']}. "
             "Std of the pre-update 3-D error [cm] (mean over runs ± s.e.), and the UKF's paired gain over each EKF "
             "[%] (100 · mean(EKF − UKF) / mean(EKF) of the per-run stds ± s.e.). 'classic (update)': transition "
             "matrix held over the whole update interval; 'classic (1 s)': held over 50 IMU steps.", "",
             "| fixes every | filter | curved std | straight std | UKF gain, curved | UKF gain, straight |",
             "|---|---|---|---|---|---|"]
    explained = []
    for interval, row in data["intervals"].items():
        for name, s in row.items():
            g = s["ukf_gain"]
            gtxt = [f"{g[sec][0]:+.1f} ± {g[sec][1]:.1f}" if g else "" for sec in ("curved", "straight")]
            lines.append(f"| {interval} s | {name} | {cm(s, 'curved')} | {cm(s, 'straight')} | {gtxt[0]} | {gtxt[1]} |")
        for sec in ("curved", "straight"):
            explained.append((interval, sec, row["EKF"]["ukf_gain"][sec][0], row["classic (update)"]["ukf_gain"][sec][0]))
    lines += ["", "Which part of the report's 50 % the classic EKF explains (the UKF's gain over the classic EKF held "
              "over the update interval, less its gain over jaxnav's EKF, in percentage points):", ""]
    lines += [f"- {i} s, {sec}: {oc - oe:+.1f} points (gain {oe:+.1f} % over jaxnav's EKF, {oc:+.1f} % over the "
              f"classic)" for i, sec, oe, oc in explained]
    i, sec, oe, best = max(explained, key=lambda e: e[3])
    at_1s = max(oc for j, _, _, oc in explained if j == "1")
    # The report's claim, on its own EKF (held over the update interval): better by up to ~50 %,
    # mostly on curves, at each of its fix intervals (Figures 4-6).
    held = {i: row["classic (update)"]["ukf_gain"] for i, row in data["intervals"].items()}
    parts = [part(f"better than the report's EKF on curves at {i} s", *g["curved"], 5.0) for i, g in held.items()]
    parts += [part(f"more on curves than on straights at {i} s", g["curved"][0] - g["straight"][0],
                   math.hypot(g["curved"][1], g["straight"][1]), 5.0) for i, g in held.items()]
    i_c, g_c = max(((i, g["curved"]) for i, g in held.items()), key=lambda e: e[1][0])
    parts.append(part(f"about 50 % (over 40 %) on curves somewhere (largest: {i_c} s)", *g_c, 40.0))
    verdict = rule(parts)
    lines += ["", f"Largest UKF gain over the classic EKF: {best:+.1f} % ({sec} fixes, {i} s between fixes; over "
              f"jaxnav's EKF there {oe:+.1f} %); at 1 s fixes at most {at_1s:+.1f} %. The report: up to 50 %, mostly "
              f"on curves, at 1 s fixes too. Verdict for 'the UKF is up to 50 % better than the EKF', with the "
              f"report's EKF: **{verdict}**.", "", f"Wall time {data['wall_s']:.0f} s."]
    finding = {"claim": "UKF up to ~50 % better than the EKF in position, mostly on curved segments (Figs 4-6)",
               "measured": f"UKF gain over the classic EKF (matrix held over the update interval): up to {best:+.1f} % "
                           f"({sec}, {i} s fixes), {at_1s:+.1f} % at 1 s; over jaxnav's EKF {oe:+.1f} %",
               "parts": parts, "verdict": verdict,
               "experiment": "paper_classic_ekf.py: the report's error-state EKF, transition matrix held over the update "
                             "interval or 1 s, paired runs against the UKF at 1, 5, 10 s"}
    return "\n".join(lines), verdict, finding


def write(data: dict, out) -> None:
    text, data["verdict"], finding = markdown(data)
    data["findings"] = [finding]
    folder = results_dir(__file__, out)
    write_results(folder, "paper_classic_ekf", text, data)
    print(text)
    print(f"wrote {folder}", file=sys.stderr)


if __name__ == "__main__":
    main()
