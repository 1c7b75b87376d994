"""Cost of a 26-attitude multi-position calibration with priors (MAP), compile and run separately.

    python benchmarks/perf_calibration.py [--grade HG1900] [--repeats 5]

One simulated record per attitude (60 s at 100 Hz, jaxnav.sim.scenarios.multi_position), then
``calibrate_imu(..., gyro_parameters="full", grade=...)``: both triads, 9 parameters each, MAP
with the grade's figures, the full fits warm-started from the bias-only ones. The first call
includes compiling the shared solver; the median of further calls is the run time. Target:
under 2 s including compilation.

Writes ``benchmarks/results/perf_calibration/perf_calibration.{md,json}``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
import warnings

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

from _common import Report, parse_with_out, timed  # noqa: E402
from jaxnav.calib import calibrate_imu  # noqa: E402
from jaxnav.nav import imu as I  # noqa: E402
from jaxnav.sim import scenarios as S  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grade", default="HG1900")
    ap.add_argument("--repeats", type=int, default=5)
    a, folder = parse_with_out(ap, argv, __file__)
    say = Report()
    grade = dataclasses.replace(I.GRADES[a.grade], accel_misalignment=1e-4, gyro_misalignment=5e-5)
    lat, h = 40.0, 200.0
    _, inc = S.multi_position(duration=60.0, rate=100.0, lat=lat, h=h)
    err = I.draw_errors(jax.random.PRNGKey(0), grade)
    keys = jax.random.split(jax.random.PRNGKey(1), inc.dt.shape[0])
    meas = jax.vmap(lambda k, dt, dv, dth: I.corrupt(k, I.Increments(dt, dv, dth), grade, errors=err)[0])(
        keys, inc.dt, inc.dv, inc.dtheta)
    dt = np.asarray(inc.dt)[..., None]
    acc, gyr = np.asarray(meas.dv) / dt, np.asarray(meas.dtheta) / dt

    def run():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the gyro scale factors and angles are flagged: expected at Earth rate
            return calibrate_imu(acc, gyr, math.radians(lat), h, gyro_parameters="full", grade=grade)

    t = time.perf_counter()
    ca, cg = run()
    first = time.perf_counter() - t
    median, _ = timed(run, repeats=a.repeats)
    say(f"{a.grade}, 26 attitudes x 60 s, both triads, 9 parameters each, MAP with the grade's prior:")
    say(f"first call {first:.2f} s (compile {first - median:.2f} s + run), then {median * 1e3:.0f} ms per call "
        f"(median of {a.repeats}); target < 2 s including compilation: {'met' if first < 2 else 'NOT met'}")
    say(f"accelerometers: converged {ca.converged} in {ca.steps} steps; gyros: converged {cg.converged} in "
        f"{cg.steps} steps")
    say.write(folder, "perf_calibration", "Cost of a multi-position calibration with priors",
              data={"grade": a.grade, "first_s": first, "run_s": median, "compile_s": first - median,
                    "converged": [ca.converged, cg.converged]})


if __name__ == "__main__":
    main()
