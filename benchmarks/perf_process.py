"""The processing pipeline at scale: an hour of a simulated tactical-grade survey (IMU at 100 Hz,
1 Hz position and velocity fixes) written as CSV, processed as `jaxnav process` does (read,
align, EKF + RTS, solutions at 10 Hz), with 30 s and 60 s outages; the wall time of each stage
(the first run includes compilation, the second is the run alone), peak memory, and the
accuracy against the truth (position NEES at the fixes, the largest error in each outage).

pyins (the navigation-side reference the issue names) is not on PyPI and cannot be installed on
the development machine (no access beyond the package registries), so it is not run here.

    python benchmarks/perf_process.py [--minutes 60] [--quick]
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
jax.config.update("jax_enable_x64", True)

from _common import Report, parse_with_out  # noqa: E402

from jaxnav.nav import earth  # noqa: E402
from jaxnav.process import GnssFormat, ProcessConfig, process, read_logs  # noqa: E402
from jaxnav.sim.survey import vehicle_survey, write_logs  # noqa: E402

GNSS_COLUMNS = ("t", "lat", "lon", "h", "sdn", "sde", "sdd", "vn", "ve", "vd", "sdvn", "sdve", "sdvd")


def truth_scores(sol, truth: np.ndarray, outage: np.ndarray, coast: np.ndarray) -> dict:
    k = np.searchsorted(truth[:, 0], sol.t - 1e-6)
    lat, lon, h = np.radians(truth[k, 1]), np.radians(truth[k, 2]), truth[k, 3]
    e = np.asarray(earth.ned_offset(lat, h, sol.lat - lat, sol.lon - lon, sol.h - h))
    nees = np.einsum("ni,nij,nj->n", e, np.linalg.inv(sol.position_cov), e)
    hor = np.hypot(e[:, 0], e[:, 1])
    per = [float(hor[coast == c].max()) for c in range(int(coast.max()) + 1)] if outage.any() else []
    return {"rms_h": float(np.sqrt(np.mean(hor**2))), "nees_mean": float(nees.mean()),
            "nees_below_chi2_99": float((nees < 11.345).mean()), "outage_max_h": per}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="survey length (default 60)")
    ap.add_argument("--output-rate", type=float, default=10.0, help="solution rate [Hz] (default 10)")
    ap.add_argument("--quick", action="store_true", help="5 minutes of survey")
    args, out = parse_with_out(ap, argv, __file__)
    minutes = 5.0 if args.quick else args.minutes
    rep = Report()
    blocks = max(1, round((minutes * 60 - 45) / 75.0))  # a 150 m block takes 75 s at 8 m/s
    t0 = time.perf_counter()
    sc = vehicle_survey(static=30.0, blocks=blocks, side=150.0)
    folder = Path(tempfile.mkdtemp(prefix="jaxnav-perf-process-"))
    paths = write_logs(folder, sc, "HG1700", jax.random.PRNGKey(0))
    duration = float(sc.truth.t[-1])
    rep(f"simulated {duration / 60:.1f} min of survey ({blocks} blocks), written as CSV in {time.perf_counter() - t0:.1f} s: "
        f"imu.csv {paths['imu'].stat().st_size / 1e6:.0f} MB")
    windows = [(a, a + 30.0) for a in np.arange(120.0, duration - 150.0, 600.0)]
    windows += [(a + 300.0, a + 360.0) for a, _ in windows if a + 400.0 < duration - 60.0]
    cfg = ProcessConfig(grade="HG1700", antenna_lever_arm=(0.5, 0.0, -1.2), outages=tuple(sorted(windows)),
                        output_rate=args.output_rate, output_point="imu", gnss_format=GnssFormat(columns=GNSS_COLUMNS))
    runs = []
    for attempt in ("first (with compilation)", "second (compiled)"):
        t0 = time.perf_counter()
        imu, fixes = read_logs(paths["imu"], paths["gnss"], cfg)
        t_read = time.perf_counter() - t0
        res = process(imu, fixes, cfg)
        total = time.perf_counter() - t0
        runs.append({"read": t_read, **res.seconds, "total": total})
        rep(f"{attempt}: read {t_read:.2f} s, " + ", ".join(f"{k} {v:.1f} s" for k, v in res.seconds.items())
            + f"; total {total:.1f} s")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6  # kB on Linux -> GB
    lay = res.layout
    rep(f"{len(imu)} IMU samples, {len(fixes)} fixes, {len(lay.t) - 1} epochs of {lay.K} steps; "
        f"{len(lay.coasts)} outages ({sum(b - a for a, b in lay.coasts):.0f} s withheld); peak memory {peak:.2f} GB")
    compile_s = {k: runs[0][k] - runs[1][k] for k in ("filter", "smoother")}
    rep(f"compilation (first less second run): filter {compile_s['filter']:.1f} s, smoother {compile_s['smoother']:.1f} s")
    per_step = 1e6 * (runs[1]["filter"] + runs[1].get("smoother", 0.0)) / (len(lay.t) - 1) / lay.K
    rep(f"EKF + RTS run: {runs[1]['filter'] + runs[1]['smoother']:.1f} s, {per_step:.1f} µs per IMU step; "
        f"{duration / (runs[1]['total']):.0f}x real time end to end")
    truth = np.loadtxt(paths["truth"], delimiter=",", skiprows=1)
    scores = {}
    for sol in (res.filter, res.smoother):
        s = truth_scores(sol, truth, lay.withheld[1:], lay.coast[1:])
        scores[sol.kind] = s
        rep(f"{sol.kind:8s}: RMS horizontal error {100 * s['rms_h']:.1f} cm, position NEES mean {s['nees_mean']:.2f} "
            f"({100 * s['nees_below_chi2_99']:.1f} % below χ²₃ 99 %); largest error per outage [m]: "
            + " ".join(f"{v:.2f}" for v in s["outage_max_h"]))
    rep.write(out, "perf_process", "Processing pipeline: an hour of 100 Hz IMU with 1 Hz fixes",
              {"minutes": duration / 60, "runs": runs, "compile_s": compile_s, "peak_gb": peak,
               "epochs": len(lay.t) - 1, "K": lay.K, "outages": lay.coasts, "scores": scores})


if __name__ == "__main__":
    main()
