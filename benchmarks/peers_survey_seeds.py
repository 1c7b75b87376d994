"""jaxnav's EKF against KF-GINS on several draws of the simulated survey, and one factor varied:
the fixes' velocities, which jaxnav uses by default and KF-GINS never does.

``peers_navigation.py --dataset survey`` runs one draw (seed 0): KF-GINS's outage RMS of the
largest horizontal error, 2.86 m, is 1.7 % under jaxnav's 2.91 m there. One draw's 12 outages
cannot say whether that is a difference of the filters or of the draw. Here every seed writes
its own survey (the IMU's and the fixes' errors drawn afresh, the same course and outages) and
three filters run on it, each scored by the same scorer against the truth:

- jaxnav EKF: ``jaxnav process``'s filter with its defaults (position and velocity updates);
- jaxnav EKF, positions only: the one factor changed, ``use_velocity=False`` (as KF-GINS);
- KF-GINS (f39bc2e), in a process of its own pinned to one core, from the same files.

The comparison is paired: per outage, the difference of the largest horizontal errors, over
every outage of every seed (mean and its standard error), and per seed the RMS of the largest.

    python benchmarks/peers_survey_seeds.py --kf-gins DIR [--seeds 5] [--minutes 60] [--quick]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import jax
import numpy as np
from _common import parse_with_out, record_wall, write_results
from _peers import attempt, kf_gins_exe
from _peers_survey import isolated, problem, scores, truth_ned, write

from jaxnav.core.metrics import paired_reduction, standard_error
from jaxnav.experiments import real_data as R

jax.config.update("jax_enable_x64", True)

METHODS = ("jaxnav EKF", "jaxnav EKF, positions only", "KF-GINS")


def one_seed(folder: Path, minutes: float, seed: int, exe: Path) -> dict:
    """The three methods' scores on the survey drawn with ``seed``."""
    paths = write(folder, minutes, seed)["paths"]
    pb, _ = problem(paths)
    truth, _ = truth_ned(pb, paths)
    rows = {}
    for name, p in (("jaxnav EKF", pb), ("jaxnav EKF, positions only", problem(paths, use_velocity=False)[0])):
        r = R.run(p, ("EKF",), smooth=False, end_matching=False)["EKF"]
        rows[name] = scores(pb, truth, r["ned"]) | {"seconds": r["seconds"]}
    kf = attempt(isolated, "KF-GINS", paths, exe)
    rows["KF-GINS"] = kf if "not_run" in kf else scores(pb, truth, kf.pop("ned")) | {"seconds": kf["seconds"]}
    return rows


def compare(seeds: list[dict], a: str, b: str) -> dict:
    """b against a, paired: per outage (the largest horizontal error) and per seed (its RMS)."""
    da = np.concatenate([s[a]["outage_max_h"] for s in seeds])
    db = np.concatenate([s[b]["outage_max_h"] for s in seeds])
    ra, rb = ([s[m]["rms_max_h"] for s in seeds] for m in (a, b))
    return {"outage_diff_m": float(np.mean(db - da)), "outage_diff_se_m": standard_error(db - da),
            "outages_b_lower": int(np.sum(db < da)), "outages": int(da.size),
            "rms_reduction_pct": paired_reduction(ra, rb), "seeds_b_lower": int(np.sum(np.asarray(rb) < ra))}


def markdown(data: dict) -> str:
    seeds = data["seeds"]
    lines = ["# jaxnav's EKF against KF-GINS over draws of the simulated survey", "",
             (f"{len(seeds)} draws (seeds {', '.join(map(str, data['seed_values']))}) of the "
              f"{data['minutes']:.0f}-min HG1700 survey of `peers_navigation.py --dataset survey`, "
              f"{len(seeds[0]['jaxnav EKF']['outage_max_h'])} outages each; one factor varied: the fixes' velocities in jaxnav's updates. Outage RMS of the largest "
              "horizontal error [m] per draw:"), "",
             "| seed | " + " | ".join(METHODS) + " |", "|---:|" + "---:|" * len(METHODS)]
    for value, s in zip(data["seed_values"], seeds):
        lines.append(f"| {value} | " + " | ".join(
            "not run" if "not_run" in s[m] else f"{s[m]['rms_max_h']:.2f}" for m in METHODS) + " |")
    lines += ["", "Paired, b against a: per outage, the mean difference of the largest horizontal errors (b − a; "
              "negative: b lower) ± its standard error, and how many outages b has lower; per draw, the RMS's "
              "reduction (positive: b lower) ± its standard error.", "",
              "| a | b | outage difference [m] | outages b lower | RMS reduction | draws b lower |",
              "|---|---|---:|---:|---:|---:|"]
    for c in data["comparisons"]:
        r = c["result"]
        red, se = r["rms_reduction_pct"]
        lines.append(f"| {c['a']} | {c['b']} | {r['outage_diff_m']:+.3f} ± {r['outage_diff_se_m']:.3f} | "
                     f"{r['outages_b_lower']} of {r['outages']} | {red:+.1f} ± {se:.1f} % | "
                     f"{r['seeds_b_lower']} of {len(seeds)} |")
    lines += ["", f"Wall time {data['wall_s']:.0f} s."]
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kf-gins", type=Path, required=True, help="a built KF-GINS checkout (bin/KF-GINS)")
    ap.add_argument("--seeds", type=int, default=5, help="draws of the survey (default 5: seeds 0…4)")
    ap.add_argument("--minutes", type=float, default=60.0, help="each survey's length (default 60)")
    ap.add_argument("--quick", action="store_true", help="2 draws of a 12-min survey (2 outages each)")
    args, out = parse_with_out(ap, argv, __file__)
    if args.quick:
        args.seeds, args.minutes = 2, 12.0
    exe, why = kf_gins_exe(args.kf_gins)
    if exe is None:
        raise SystemExit(f"KF-GINS: {why}")
    t0 = time.perf_counter()
    seeds = []
    for seed in range(args.seeds):
        with tempfile.TemporaryDirectory(prefix=f"jaxnav-survey-seed{seed}-") as folder:
            seeds.append(one_seed(Path(folder), args.minutes, seed, exe))
        print(f"seed {seed}: " + ", ".join(f"{m} {s.get('rms_max_h', float('nan')):.2f} m"
                                           for m, s in seeds[-1].items()), flush=True)
    pairs = [("KF-GINS", "jaxnav EKF"), ("jaxnav EKF", "jaxnav EKF, positions only"),
             ("KF-GINS", "jaxnav EKF, positions only")]
    data = {"quick": args.quick, "minutes": args.minutes, "seed_values": list(range(args.seeds)), "seeds": seeds,
            "comparisons": [{"a": a, "b": b, "result": compare(seeds, a, b)} for a, b in pairs
                            if all("not_run" not in s[m] for s in seeds for m in (a, b))],
            "wall_s": time.perf_counter() - t0}
    text = markdown(data)
    print(text)
    write_results(out, "peers_survey_seeds", text, data)
    record_wall(out, __file__, data["wall_s"], args.quick)


if __name__ == "__main__":
    main()
