"""Noise densities fitted to the log's own fixes by maximum likelihood (``jaxnav process --tune``)
against the other ways of choosing them, on the bundled drive and walk (issue 41, item 3).

    python benchmarks/process_tune.py [--datasets drive walk] [--quick]

Each log through the processing pipeline under the 15 s coast protocol, the causal EKF scored
at the withheld fixes (RMS of each coast's largest horizontal and vertical error) and at the
fixes in use; the drive with and without its non-holonomic constraint. Densities: measured over
the parked span (the default), the Allan fit's white terms, the datasheet's, the drive's best
hand-picked gyro density of ``real_drive_noise.py`` (3e-4 rad/√s, chosen by looking at these
same coasts), and tuned — the L-BFGS-B maximum (to a stationary point) of the filter's log-likelihood over the fixes it
uses, the coasts and the first fix after each never counted, started from the parked span's —
with each fitted value's standard error and the log-likelihood before and after.

Writes benchmarks/results/process_tune/process_tune.{md,json}. Needs ../shared/data/rtklib-drive-walk.
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

from _common import Report, parse_with_out, record_wall  # noqa: E402

from jaxnav.experiments import real_data as R  # noqa: E402
from jaxnav.nav.imu import DEG, G0  # noqa: E402
from jaxnav.process import process, read_logs  # noqa: E402
from jaxnav.process.tune import NAMES  # noqa: E402


def variants(base, name: str):
    yield "parked span (default)", base
    yield "Allan fit's white terms", base.replace(noise_from="allan")
    if name == "drive":
        yield "datasheet (70 µg/√Hz, 0.0038 °/s/√Hz)", base.replace(vrw=70e-6 * G0, arw=0.0038 * DEG)
        yield "hand-picked arw 3e-4 rad/√s", base.replace(noise_from="static", arw=3e-4)
    yield "tuned (ML from the parked span's)", base.replace(tune=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--datasets", nargs="+", default=["drive", "walk"], choices=["drive", "walk"])
    ap.add_argument("--quick", action="store_true", help="the walk only, parked span and tuned (a smoke run)")
    args, out = parse_with_out(ap, argv, __file__)
    t_start = time.time()
    rep, rows = Report(), {}
    rep(f"{'log':6s} {'NHC':>4s} {'noise densities':40s} {'coast max h / v [m]':>20s} {'fixes h [cm]':>12s} "
        f"{'vrw':>9s} {'arw':>9s} {'acc rw':>9s} {'gyro rw':>9s} {'s':>5s}")
    for name in (["walk"] if args.quick else args.datasets):
        ds = R.DATASETS[name]
        base = ds.config().replace(smoother=False)
        imu, fixes = read_logs(R.DATA / ds.imu_file, R.DATA / ds.pos_file, base)
        for nhc in ((None, ds.nhc_sigma) if ds.nhc_sigma else (None,)):
            for label, cfg in variants(base.replace(nhc_sigma=nhc), name):
                if args.quick and label.startswith(("Allan", "datasheet", "hand")):
                    continue
                t0 = time.perf_counter()
                res = process(imu, fixes, cfg)
                s, n, m = res.scores["filter"], res.layout.noise, res.layout.model
                walks = (float(m.bias_rw[0]), float(m.bias_rw[2]))
                row = {**{k: s[k] for k in ("rms_max_h", "rms_max_v", "used_rms_h")}, "vrw": n["vrw"], "arw": n["arw"],
                       "accel_bias_rw": walks[0], "gyro_bias_rw": walks[1], "seconds": time.perf_counter() - t0}
                if "tuned" in n:
                    row["tuned"] = n["tuned"]
                rows[f"{name} / {'NHC' if nhc else 'no NHC'} / {label}"] = row
                rep(f"{name:6s} {'yes' if nhc else 'no':>4s} {label:40s} {s['rms_max_h']:11.2f} / {s['rms_max_v']:.2f} "
                    f"{100 * s['used_rms_h']:12.1f} {n['vrw']:9.3g} {n['arw']:9.3g} {walks[0]:9.3g} {walks[1]:9.3g} "
                    f"{row['seconds']:5.0f}")
                if "tuned" in n:
                    t = n["tuned"]
                    se = ", ".join(f"{k} ±{100 * t['relative_se'][k]:.0f} %" if t["relative_se"][k] is not None
                                   else f"{k} ± (not determined)" for k in NAMES)
                    rep(f"{'':12s}log-likelihood {t['log_likelihood'][0]:.1f} -> {t['log_likelihood'][1]:.1f} over "
                        f"{t['fixes']} fixes in {t['steps']} steps ({'converged' if t['converged'] else t['message']}, "
                        f"largest gradient {t['gradient']:.1e} per fix); standard errors {se}")
        rep.write(out, "process_tune", "Noise densities by maximum likelihood against the other choices (causal EKF)",
                  rows)  # after each log, so far
    record_wall(out, __file__, time.time() - t_start, args.quick)


if __name__ == "__main__":
    main()
