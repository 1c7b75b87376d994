"""jaxnav beside the navigation peers on the real rtklibexplorer logs, each run on the same
input, with the same outages withheld and scored by the same scorer.

    python benchmarks/peers_navigation.py [--dataset drive|walk|both|survey] [--minutes 60] [--gnss-imu DIR] [--kf-gins DIR]

Rows, per log and with and without the drive's non-holonomic constraint (NHC):

- **jaxnav**: its EKF (causal) and RTS smoother as ``jaxnav process`` runs them
  (:func:`jaxnav.experiments.real_data.run`).
- **pyins** (``pip install python-ins``, in the ``bench`` extra): ``pyins.filters.run_feedback_filter``,
  its error-state EKF with feedback, given jaxnav's inputs (``_peers.py``): the IMU in body axes
  on GPST, less the gyro bias jaxnav's alignment found; the same initial state and σ, white-noise
  densities, bias σ and random walks and lever arm; the fixes and GNSS velocities jaxnav uses,
  each with its own σ (pyins takes one for all: a subclass gives each epoch its own); and the NHC
  (lateral and vertical body velocity zero, jaxnav's σ and yaw-rate gate) as a pyins
  ``Measurement``. Its covariance step is its default 0.1 s, or each IMU step where jaxnav
  propagates at each (the walk).
- **KF-GINS** (``--kf-gins`` a checkout built as its README says; C++): the same inputs written
  as its IMU-increment and GNSS files and YAML configuration; position updates only (it has no
  velocity or NHC update); its Gauss-Markov biases set to jaxnav's random walks (``_peers.py``).
- **GNSS_IMU** (the drive; ``--gnss-imu`` its ``src`` folder at c35774d): as
  ``real_drive_gnss_imu.py`` runs it, with its own configuration.

The peers' trajectories are interpolated to the fix epochs; in a coast no fix is applied, so
that is their prediction. A peer that is not installed or not given says so in its row and the others still run.
Scores: per coast the largest horizontal error, RMS over the coasts (``rms_max_h``) and the
horizontal error at each coast's end (``rms_end_h``), in metres. pyins' and KF-GINS'
trajectories are updated at the fixes they use, so "with fixes" (the 0.25 s prediction error)
is jaxnav's and GNSS_IMU's only.
Writes ``benchmarks/results/peers_navigation/{dataset}.md`` and ``.json``. Needs
../shared/data/rtklib-drive-walk.

``--dataset survey``: an hour (``--minutes``) of a simulated HG1700 vehicle survey with 30 s and
60 s outages, where the truth is known; jaxnav (``jaxnav process`` as a user runs it), pyins and
KF-GINS each in a fresh process on one core for wall time and peak memory, all scored against
the true antenna position, and jaxnav's position NEES (``_peers_survey.py``). Writes
``survey.md`` and ``.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import _peers
from _common import machine_line, results_dir, write_results

from jaxnav.experiments import real_data as R

SCORES = ("rms_max_h", "rms_end_h", "rms_max_v", "rms_end_v")


def jaxnav_rows(pb) -> dict:
    res = R.run(pb, ("EKF",), smooth=True, end_matching=False)
    return {f"jaxnav {m}": {k: r[k] for k in (*SCORES, "used_rms_h", "seconds")} for m, r in res.items()}


def peer_row(run, *args) -> dict:
    """One peer's scores on the log, or why it did not run (not installed, not built, failed):
    the other rows still run."""
    out = _peers.attempt(run, *args)
    if isinstance(out, dict):
        return out
    ned, seconds = out
    s = R.score(args[0], ned)
    return {k: s[k] for k in SCORES} | {"used_rms_h": None, "seconds": seconds}  # used: after its update


def peer_rows(pb, imu, args) -> dict:
    """pyins with and without the NHC (where the log has one), KF-GINS and GNSS_IMU (the
    drive), on the layout with the NHC (the constraint's pseudo-measurements left out where off)."""
    has_nhc = pb.model.nhc_point is not None
    rows = {"pyins EKF" + (" +NHC" if nhc else ""): peer_row(_peers.pyins_run, pb, imu, nhc)
            for nhc in ((False, True) if has_nhc else (False,))}
    exe, why = _peers.kf_gins_exe(args.kf_gins)
    rows["KF-GINS"] = {"not_run": why} if exe is None else peer_row(_peers.kf_gins_run, pb, imu, exe)
    if pb.ds.name == "drive":
        rows |= gnss_imu_rows(args.gnss_imu)
    return rows


def gnss_imu_rows(src: Path | None) -> dict:
    if src is None:
        return {"GNSS_IMU": {"not_run": "no checkout given (--gnss-imu DIR: its src folder at c35774d)"}}
    from real_drive_gnss_imu import run

    rows = {}
    for nhc in (False, True):
        s = run(src, nhc)
        rows["GNSS_IMU" + (" +NHC" if nhc else "")] = {k: s[k] for k in SCORES} | {"used_rms_h": s["used_rms_h"],
                                                                                  "seconds": s["seconds"]}
    return rows


def table(rows: dict) -> list[str]:
    lines = [("| method | coast RMS of max h [m] | RMS h at coast end [m] | RMS of max v [m] | with fixes h [cm] | "
              "wall [s] |"), "|---|---:|---:|---:|---:|---:|"]
    for m, r in rows.items():
        if "not_run" in r:
            lines.append(f"| {m} | not run: {r['not_run']} | | | | |")
            continue
        used = "—" if r["used_rms_h"] is None else f"{100 * r['used_rms_h']:.1f}"
        lines.append(f"| {m} | {r['rms_max_h']:.2f} | {r['rms_end_h']:.2f} | {r['rms_max_v']:.2f} | {used} | "
                     f"{r['seconds']:.1f} |")
    return lines


# jaxnav's settings beside the peers', one factor each: as the dataset has it (the drive: with
# the NHC), without the NHC, with position updates only (as KF-GINS updates), and with the IMU
# low-passed at 10 Hz as GNSS_IMU's converter does (with and without the NHC).
LOWPASS = {"imu_lowpass_hz": (10.0, 10.0)}
SETTINGS = {" +NHC": {}, "": {"nhc_sigma": None}, ", positions only": {"nhc_sigma": None, "use_velocity": False},
            ", 10 Hz low-pass": {"nhc_sigma": None, **LOWPASS}, " +NHC, 10 Hz low-pass": LOWPASS}


def one(name: str, args) -> dict:
    base, rows = R.DATASETS[name], {}
    for tag, change in SETTINGS.items():
        if "NHC" in tag and base.nhc_sigma is None:
            continue
        ds = dataclasses.replace(base, **change)
        pb = R.build(ds, *R.load(ds))
        rows |= {k + tag: v for k, v in jaxnav_rows(pb).items()}
    imu, fixes = R.load(base)
    pb = R.build(base, imu, fixes)  # the peers: on the dataset's own layout (the NHC left out where off)
    rows |= peer_rows(pb, imu, args)
    order = sorted(rows, key=lambda m: ("NHC" in m, "RTS" in m, list(rows).index(m)))  # causal, then smoothed
    return {"dataset": name, "coasts": len(pb.coasts), "duration_s": float(pb.t_fix[-1] - pb.t_fix[0]),
            "rows": {m: rows[m] for m in order}}


def markdown(name: str, data: dict) -> str:
    return "\n".join([
        f"# The {name} beside the navigation peers", "",
        (f"{data['coasts']} coasts of 15 s over {data['duration_s']:.0f} s, the same fixes withheld for every method; "
         "horizontal (h) and vertical (v) errors of the antenna against the withheld RTK fixes. Wall: the seconds of "
         "each run in this one process; jaxnav's include compiling where the program was new to the process, so "
         "they are not a speed comparison (perf_process.py is)."), "", *table(data["rows"])])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", choices=("drive", "walk", "both", "survey"), default="both",
                    help="the real logs (default both), or the simulated survey")
    ap.add_argument("--minutes", type=float, default=60.0, help="the survey's length (default 60)")
    ap.add_argument("--gnss-imu", type=Path, help="GNSS_IMU's src folder (commit c35774d)")
    ap.add_argument("--kf-gins", type=Path, help="a KF-GINS checkout")
    ap.add_argument("--replot", action="store_true", help="rewrite the Markdown from the JSON there, no runs")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    out = results_dir(__file__, args.out)
    if args.dataset == "survey":
        import tempfile

        import _peers_survey

        data = (json.loads((out / "survey.json").read_text()) if args.replot else
                _peers_survey.run(Path(tempfile.mkdtemp(prefix="jaxnav-peers-survey-")), args.minutes, args.kf_gins))
        text = _peers_survey.markdown(data)
        print(text, flush=True)
        return write_results(out, "survey", text, data)
    for name in (("drive", "walk") if args.dataset == "both" else (args.dataset,)):
        data = json.loads((out / f"{name}.json").read_text()) if args.replot else one(name, args)
        text = markdown(name, data)
        print(text, flush=True)
        write_results(out, name, text, data)
    print(machine_line())


if __name__ == "__main__":
    main()
