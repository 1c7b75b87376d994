"""The simulated survey of ``peers_navigation.py --dataset survey``: a tactical-grade (HG1700)
vehicle survey written by :mod:`jaxnav.sim.survey` as the CSV files a user would bring (IMU at
100 Hz, 1 Hz position and velocity fixes), 30 s and 60 s outages withheld, laid out as
``jaxnav process`` lays it out. Every method is scored on the same epochs by the same scorer
against the *truth* (the antenna's true position), and each runs in a fresh process of its own
for its wall time and peak memory: ``jaxnav process`` as a user runs it (compile cache cold,
then warm: the difference is compiling), pyins and KF-GINS from the same files.
"""

from __future__ import annotations

import multiprocessing
import os
import resource
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import jax
import numpy as np
from _peers import antenna_ned, attempt, kf_gins_exe, kf_gins_run, pyins_run

from jaxnav.core.metrics import coast_scores
from jaxnav.experiments import real_data as R
from jaxnav.filters.gaussian import gaussian_filter
from jaxnav.nav import earth
from jaxnav.nav.ins_model import unpack
from jaxnav.process import (
    GnssFormat,
    ProcessConfig,
    build,
    dumps,
    load_config,
    read_logs,
)
from jaxnav.process.pipeline import filter_setup
from jaxnav.sim.survey import vehicle_survey, write_logs

GNSS_COLUMNS = ("t", "lat", "lon", "h", "sdn", "sde", "sdd", "vn", "ve", "vd", "sdvn", "sdve", "sdvd")
ANTENNA = (0.5, 0.0, -1.2)  # [m] forward-right-down from the IMU
CHI2_3_95 = (0.2158, 9.348)  # χ²₃'s central 95 % interval


def write(folder: Path, minutes: float, seed: int = 0) -> dict:
    """The survey's files in ``folder`` (imu.csv, gnss.csv, truth.csv, survey.toml): ``minutes``
    of laps round a 150 m block at 8 m/s; a 30 s outage every 10 minutes from 90 s and a 60 s one
    5 minutes after each. Returns the paths and the survey's duration [s]."""
    blocks = max(1, round((minutes * 60 - 45) / 75.0))  # a 150 m block takes 75 s at 8 m/s
    sc = vehicle_survey(static=30.0, blocks=blocks, side=150.0)
    paths = write_logs(folder, sc, "HG1700", jax.random.PRNGKey(seed), antenna=ANTENNA)
    duration = float(sc.truth.t[-1])
    windows = [(a, a + 30.0) for a in np.arange(90.0, duration - 120.0, 600.0)]
    windows += [(a + 300.0, a + 360.0) for a, _ in windows if a + 400.0 < duration - 60.0]
    cfg = ProcessConfig(grade="HG1700", antenna_lever_arm=ANTENNA, outages=tuple(sorted(windows)),
                        gnss_format=GnssFormat(columns=GNSS_COLUMNS))
    paths["config"] = Path(folder) / "survey.toml"
    paths["config"].write_text(dumps(cfg))
    return {"paths": paths, "duration_s": duration}


def problem(paths: dict, **changes):
    """The survey laid out as ``jaxnav process`` lays it out, as the peers' runners take it
    (:class:`jaxnav.experiments.real_data.Problem`), and the IMU log; ``changes``: settings
    changed from the survey's configuration (e.g. ``use_velocity=False``)."""
    cfg = load_config(paths["config"]).replace(**changes)
    imu, fixes = read_logs(paths["imu"], paths["gnss"], cfg)
    return R.Problem(None, build(cfg, imu, fixes)), imu


def truth_ned(pb, paths: dict) -> tuple[np.ndarray, np.ndarray]:
    """The true antenna and IMU NED positions (J, 3) [m] at the epochs 1…J, from jaxnav's origin."""
    tr = np.loadtxt(paths["truth"], delimiter=",", skiprows=1)  # t, lat, lon, h, v NED, roll, pitch, heading
    t = tr[:, 0] - pb.layout.t[0]
    antenna = antenna_ned(pb, t, tr[:, 1], tr[:, 2], tr[:, 3], tr[:, 7:10])
    tq = pb.layout.t[1:] - pb.layout.t[0]
    lla = [np.interp(tq, t, tr[:, i]) for i in (1, 2, 3)]
    return antenna, imu_ned(pb, np.radians(lla[0]), np.radians(lla[1]), lla[2])


def imu_ned(pb, lat, lon, h) -> np.ndarray:
    fx = pb.layout.fixes
    return np.asarray(earth.ned_offset(fx.lat[0], fx.h[0], lat - fx.lat[0], lon - fx.lon[0], h - fx.h[0]))


def scores(pb, truth: np.ndarray, ned: np.ndarray) -> dict:
    """:func:`jaxnav.core.metrics.coast_scores` against the truth, plus each outage's largest error."""
    s = coast_scores(truth, pb.coast[1:], len(pb.coasts), ned)
    return {k: s[k] for k in ("rms_max_h", "rms_end_h", "rms_max_v", "used_rms_h")} | {
        "outage_max_h": [c["max_h"] for c in s["coasts"]]}


def nees(pb, truth_imu: np.ndarray) -> dict:
    """jaxnav's causal EKF (as the pipeline runs it): the position NEES of its predictions at the
    epochs 1…J against the true IMU position, its mean (3 if consistent) and the share inside
    χ²₃'s central 95 % (0.95 if consistent), over all epochs and over the outages' epochs."""
    model, method, (ys, us, mask), every = filter_setup(pb.layout, pb.layout.config)
    r = gaussian_filter(model, pb.prior, ys, method=method, us=us, mask=mask, save_every=every)
    nav = jax.vmap(lambda x: unpack(x)[0])(r.pred_mean)
    e = truth_imu - imu_ned(pb, np.asarray(nav.lat), np.asarray(nav.lon), np.asarray(nav.h))
    P = np.asarray(r.pred_cov)[:, :3, :3]
    d = np.einsum("ni,nij,nj->n", e, np.linalg.inv(P), e)
    out = {}
    for name, sel in (("all", np.ones(len(d), bool)), ("outages", np.asarray(pb.coast[1:]) >= 0)):
        out[name] = {"mean": float(d[sel].mean()),
                     "inside_95": float(((d[sel] > CHI2_3_95[0]) & (d[sel] < CHI2_3_95[1])).mean())}
    return out


def _measured(method: str, paths: dict, exe: str | None) -> dict:
    """In a fresh process: lay the survey out and run ``method`` ('pyins', 'KF-GINS'); its
    antenna NED at the epochs, the peer's own seconds, this process's wall and peak memory."""
    jax.config.update("jax_enable_x64", True)  # a spawned process starts with jax's defaults
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core, as `jaxnav process` runs here
    start = time.perf_counter()
    pb, imu = problem(paths)
    ned, seconds = pyins_run(pb, imu, False) if method == "pyins" else kf_gins_run(pb, imu, Path(exe))
    return {"ned": ned, "seconds": seconds, "wall_s": time.perf_counter() - start,
            "peak_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6}


def isolated(method: str, paths: dict, exe: Path | None = None) -> dict:
    """:func:`_measured` in a process of its own (spawned: nothing of this one's memory)."""
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(_measured, method, paths, None if exe is None else str(exe)).result()


def run(folder: Path, minutes: float, kf_gins: Path | None) -> dict:
    """Write the survey into ``folder`` and run every method on it: rows of scores against the
    truth, with run time, wall and peak memory (a peer that cannot run says why), jaxnav's
    position NEES and the command's cold and warm runs."""
    from perf_process import command  # `jaxnav process` in a child process pinned to one core

    made = write(folder, minutes)
    paths = made["paths"]
    command_runs = {}
    for cache in ("cold", "warm"):
        wall, rss, summary = command(paths, folder, folder / "compile-cache")
        command_runs[cache] = {"wall_s": wall, "peak_gb": rss, **summary["seconds"]}
    pb, _ = problem(paths)
    truth, truth_imu = truth_ned(pb, paths)
    res = R.run(pb, ("EKF",), smooth=True, end_matching=False)
    warm = command_runs["warm"]
    rows = {"jaxnav EKF": scores(pb, truth, res["EKF"]["ned"]) | {"seconds": warm["filter"]},
            "jaxnav EKF+RTS": scores(pb, truth, res["EKF+RTS"]["ned"]) | {"seconds": warm["smoother"]}}
    rows["jaxnav EKF"] |= {"wall_s": warm["wall_s"], "peak_gb": warm["peak_gb"]}
    rows |= peer_rows(pb, truth, paths, kf_gins)
    return {"dataset": "survey", "duration_s": made["duration_s"], "outages_s": [list(w) for w in pb.coasts],
            "epochs": int(len(pb.layout.t)), "command": command_runs, "nees": nees(pb, truth_imu), "rows": rows}


def peer_rows(pb, truth: np.ndarray, paths: dict, kf_gins: Path | None, runner=isolated) -> dict:
    """pyins' and KF-GINS' rows, each run by ``runner`` (:func:`isolated`), scored against the
    truth; a peer not installed, not given, not built or failing says so in its row."""
    exe, why = kf_gins_exe(kf_gins)
    rows = {"pyins": attempt(runner, "pyins", paths, None),
            "KF-GINS": {"not_run": why} if exe is None else attempt(runner, "KF-GINS", paths, exe)}
    for r in rows.values():
        if "ned" in r:  # a peer's trajectory is updated at the fixes it uses: no "with fixes" score
            r |= scores(pb, truth, r.pop("ned")) | {"used_rms_h": None}
    return rows


def markdown(data: dict) -> str:
    """The survey's table and notes."""
    c, n = data["command"], data["nees"]
    lines = ["# A simulated survey beside the navigation peers", "",
             (f"{data['duration_s'] / 60:.0f} min of an HG1700 vehicle survey (`jaxnav.sim.survey`: IMU at 100 Hz, 1 Hz "
              f"fixes of σ 2 cm and velocities), {len(data['outages_s'])} outages of 30 and 60 s withheld; every method "
              "scored at the 1 Hz epochs against the true antenna position. Run: the method's own filtering (jaxnav: "
              "the filter and the smoother stages of `jaxnav process` with its compile cache warm); wall and memory: "
              "its whole process on one core (reading and laying out the files included)."), "",
             "| method | outage RMS of max h [m] | RMS h at outage end [m] | RMS of max v [m] | with fixes h [cm] | "
             "run [s] | wall [s] | peak memory [GB] |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for m, r in data["rows"].items():
        if "not_run" in r:
            lines.append(f"| {m} | not run: {r['not_run']} | | | | | | |")
            continue
        cell = lambda k, f: f.format(r[k]) if k in r else "—"  # noqa: E731
        used = "—" if r["used_rms_h"] is None else f"{100 * r['used_rms_h']:.1f}"
        lines.append(f"| {m} | {r['rms_max_h']:.2f} | {r['rms_end_h']:.2f} | {r['rms_max_v']:.2f} | {used} | "
                     f"{r['seconds']:.1f} | {cell('wall_s', '{:.1f}')} | "
                     f"{cell('peak_gb', '{:.2f}')} |")
    lines += ["", "Largest horizontal error in each outage [m]:", ""]
    lines += [f"- {m}: " + " ".join(f"{v:.2f}" for v in r["outage_max_h"]) for m, r in data["rows"].items()
              if "outage_max_h" in r]
    lines += ["", (f"`jaxnav process` in its own process, compile cache cold: {c['cold']['wall_s']:.1f} s wall, "
                   f"{c['cold']['peak_gb']:.2f} GB; warm: {c['warm']['wall_s']:.1f} s, {c['warm']['peak_gb']:.2f} GB "
                   f"(compiling: about {c['cold']['wall_s'] - c['warm']['wall_s']:.0f} s). Stages warm: "
                   + ", ".join(f"{k} {v:.1f} s" for k, v in c["warm"].items() if k not in ("wall_s", "peak_gb"))
                   + "."), "",
              (f"jaxnav's causal EKF, position NEES of its predictions at the epochs: mean {n['all']['mean']:.2f}, "
               f"{100 * n['all']['inside_95']:.1f} % inside χ²₃'s central 95 %; in the outages mean "
               f"{n['outages']['mean']:.2f}, {100 * n['outages']['inside_95']:.1f} % inside (consistent: 3 and 95 %).")]
    return "\n".join(lines)
