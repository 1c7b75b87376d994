"""The processing pipeline at scale: an hour of a simulated tactical-grade survey (IMU at 100 Hz,
1 Hz position and velocity fixes) written as CSV and processed by `jaxnav process` (read,
align, EKF + RTS, solutions at 10 Hz, every output file) in a child process pinned to one
core, with 30 s and 60 s outages: wall time and peak memory of the command, cold (compiling)
and with its compile cache warm, each stage's seconds; then, in this process, the covariance
propagated per epoch (the default) against per IMU step (time and accuracy), and the accuracy
against the truth (position NEES at the epochs, the largest error in each outage).

pyins (the navigation-side reference the issue names) is not on PyPI and cannot be installed on
the development machine (no access beyond the package registries), so it is not run here.

    python benchmarks/perf_process.py [--minutes 60] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

from _common import Report, parse_with_out  # noqa: E402

from jaxnav.nav import earth  # noqa: E402
from jaxnav.process import GnssFormat, ProcessConfig, dumps, process, read_logs  # noqa: E402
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
    windows = [(a, a + 30.0) for a in np.arange(90.0, duration - 120.0, 600.0)]
    windows += [(a + 300.0, a + 360.0) for a, _ in windows if a + 400.0 < duration - 60.0]
    cfg = ProcessConfig(grade="HG1700", antenna_lever_arm=(0.5, 0.0, -1.2), outages=tuple(sorted(windows)),
                        output_rate=args.output_rate, output_point="imu", gnss_format=GnssFormat(columns=GNSS_COLUMNS))
    (folder / "survey.toml").write_text(dumps(cfg))
    cache = folder / "compile-cache"
    runs = {}
    for attempt in ("cold", "warm"):
        wall, rss, summary = command(paths, folder, cache)
        runs[attempt] = {"wall_s": wall, "peak_gb": rss, **summary["seconds"]}
        rep(f"jaxnav process, one core, compile cache {attempt}: {wall:.1f} s wall, peak memory {rss:.2f} GB; "
            + ", ".join(f"{k} {v:.1f} s" for k, v in summary["seconds"].items()))
    rep(f"{summary['epochs']} epochs of {summary['steps_per_epoch']} steps, {summary['fixes']} fixes, "
        f"{len(summary['outages_s'])} outages ({summary['withheld']} fixes withheld); "
        f"{duration / runs['warm']['wall_s']:.0f}x real time with the cache warm")
    imu, fixes = read_logs(paths["imu"], paths["gnss"], cfg)
    results, timing = {}, {}
    for rate in ("epochs", "imu"):  # in this process: compile, then time the second call
        c = cfg.replace(covariance_rate=rate)
        process(imu, fixes, c)
        t0 = time.perf_counter()
        results[rate] = process(imu, fixes, c)
        timing[rate] = {k: results[rate].seconds[k] for k in ("filter", "smoother")}
        lay = results[rate].layout
        per_step = 1e6 * sum(timing[rate].values()) / ((len(lay.t) - 1) * lay.K)
        rep(f"covariance per {'epoch' if rate == 'epochs' else 'IMU step'}: EKF {timing[rate]['filter']:.1f} s + RTS "
            f"{timing[rate]['smoother']:.1f} s, {per_step:.1f} µs per IMU step (compiled, both cores)")
    ratio = sum(timing["imu"].values()) / sum(timing["epochs"].values())
    rep(f"per-epoch covariance: {ratio:.1f}x faster than per IMU step")
    truth = np.loadtxt(paths["truth"], delimiter=",", skiprows=1)
    scores = {}
    for rate, res in results.items():
        lay = res.layout
        for sol in (res.filter, res.smoother):
            s = truth_scores(sol, truth, lay.withheld[1:], lay.coast[1:])
            scores[f"{rate}/{sol.kind}"] = s
            rep(f"covariance per {rate:6s} {sol.kind:8s}: RMS horizontal error {100 * s['rms_h']:.1f} cm, "
                f"position NEES mean {s['nees_mean']:.2f} ({100 * s['nees_below_chi2_99']:.1f} % below χ²₃ 99 %); "
                "largest error per outage [m]: " + " ".join(f"{v:.2f}" for v in s["outage_max_h"]))
    rep.write(out, "perf_process", "Processing pipeline: an hour of 100 Hz IMU with 1 Hz fixes",
              {"minutes": duration / 60, "command": runs, "in_process": timing, "per_epoch_speedup": ratio,
               "epochs": summary["epochs"], "K": summary["steps_per_epoch"], "outages_s": summary["outages_s"],
               "scores": scores})


def command(paths: dict, folder: Path, cache: Path) -> tuple[float, float, dict]:
    """Run `jaxnav process` in a child process on one core; (wall [s], its peak memory [GB],
    its summary.json)."""
    probe = ("import resource, sys; from jaxnav.cli import main; rc = main(sys.argv[1:]); "
             "print('MAXRSS', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr); sys.exit(rc)")
    argv = [sys.executable, "-c", probe, "process", "--imu", str(paths["imu"]), "--gnss", str(paths["gnss"]),
            "--config", str(folder / "survey.toml"), "--out", str(folder / "out"), "--quiet"]
    if shutil.which("taskset"):
        argv = ["taskset", "-c", "0"] + argv
    t0 = time.perf_counter()
    p = subprocess.run(argv, capture_output=True, text=True, env={**os.environ, "JAXNAV_CACHE_DIR": str(cache)})
    wall = time.perf_counter() - t0
    if p.returncode:
        raise SystemExit(p.stderr)
    rss = float(next(ln.split()[1] for ln in p.stderr.splitlines() if ln.startswith("MAXRSS"))) / 1e6
    return wall, rss, json.loads((folder / "out" / "summary.json").read_text())


if __name__ == "__main__":
    main()
