"""Why the causal EKF's coasts on the real drive depend on the noise densities: the drive's 15 s
coast protocol through the processing pipeline, without and with the non-holonomic constraint,
for the white-noise densities measured over the parked span (its variance: the idling engine's
vibration counted as white noise), the Allan fit's white terms, the datasheet's, the gyro's
density alone varied, and a 10 Hz low-pass of the IMU. Writes
``benchmarks/results/real_drive_noise/real_drive_noise.{md,json}``.

    python benchmarks/real_drive_noise.py

Needs ../shared/data/rtklib-drive-walk.
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

from _common import Report, parse_with_out  # noqa: E402

from jaxnav.experiments import real_data as R  # noqa: E402
from jaxnav.nav.imu import DEG, G0  # noqa: E402
from jaxnav.process import process, read_logs  # noqa: E402


def variants(base):
    """(name, config, low-pass cut-off [Hz] or None)."""
    yield "measured over the parked span (default)", base, None
    yield "datasheet (upstream: 70 µg/√Hz, 0.0038 °/s/√Hz)", base.replace(vrw=70e-6 * G0, arw=0.0038 * DEG), None
    yield "Allan fit's white terms", base.replace(noise_from="allan"), None
    for arw in (1.5e-4, 3e-4, 6.2e-4):
        yield f"measured vrw, arw {arw:g} rad/√s", base.replace(noise_from="static", arw=arw), None
    yield "10 Hz low-pass, then measured", base, 10.0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    args, out = parse_with_out(ap, argv, __file__)
    rep = Report()
    base = R.DRIVE.config().replace(smoother=False)
    imu, fixes = read_logs(R.DATA / R.DRIVE.imu_file, R.DATA / R.DRIVE.pos_file, base)
    rows = {}
    rep(f"{'noise densities':50s} {'NHC':>5s} {'coast RMS of max h/v [m]':>26s} {'with fixes h [cm]':>18s} "
        f"{'vrw [m/s/√s]':>13s} {'arw [rad/√s]':>13s}")
    for nhc in (None, R.DRIVE.nhc_sigma):
        for name, cfg, cut in variants(base.replace(nhc_sigma=nhc)):
            t0 = time.perf_counter()
            res = process(imu if cut is None else imu.lowpass(cut, cut), fixes, cfg)
            s, n = res.scores["filter"], res.layout.noise
            rows[f"{name} / {'NHC' if nhc else 'no NHC'}"] = {**{k: s[k] for k in ("rms_max_h", "rms_max_v", "used_rms_h")},
                                                              **n, "seconds": time.perf_counter() - t0}
            rep(f"{name:50s} {'yes' if nhc else 'no':>5s} {s['rms_max_h']:14.2f} / {s['rms_max_v']:.2f}   "
                f"{100 * s['used_rms_h']:16.1f} {n['vrw']:13.3g} {n['arw']:13.3g}")
    rep.write(out, "real_drive_noise", "The drive's coasts against the noise densities (causal EKF)", rows)


if __name__ == "__main__":
    main()
