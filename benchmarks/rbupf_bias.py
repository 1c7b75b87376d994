"""The Rao-Blackwellized UPF's mean error against its particle count (issue 39, item 3).

    python benchmarks/rbupf_bias.py [--runs 6] [--turns 4] [--counts 20 200 2000] [--quick]

Figure 9's RBUPF(20) had a mean north error of −16.4 cm under eq 36's un-centred noise. A mean
error that persists as N grows is a defect of the split or the interval model; one that shrinks
like 1/√N is Monte Carlo error; one the UKF shares on the same data is the noise's own mean, a
sensor bias no filter here models. On the same runs and particle keys: the UKF and the RBUPF
(attitude sampled, its split along the EKF's path, as ``particles_ins_weights.py`` runs it) with
N = 20, 200, 2000, at 1 s fixes on the meander, under Gaussian IMU noise and under eq 36 as
printed ('apd-uncentred'). Scores: the mean north, east and down error of the position
predicted just before each fix (mean over fixes, then over runs ± s.e.), and the std of the 3-D
error over the curved and the straight fixes (the report's score, averaged over runs).

Writes benchmarks/results/rbupf_bias/rbupf_bias.{md,json}.
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

from _common import Report, parse_with_out, record_wall  # noqa: E402
from jaxnav.core.montecarlo import worker_pool  # noqa: E402
from jaxnav.experiments import ins_study as S  # noqa: E402
from jaxnav.experiments import metrics  # noqa: E402
from _ins_particles_report import ALPHA  # noqa: E402
from particles_ins_weights import Filter, run  # noqa: E402

NOISES = ("gaussian", "apd-uncentred")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=6)
    ap.add_argument("--turns", type=int, default=4, help="meander turns (18: the study's full survey)")
    ap.add_argument("--counts", type=int, nargs="+", default=[20, 200, 2000])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="1 turn, 2 runs, N = 10 and 40 (a smoke run)")
    args, folder = parse_with_out(ap, argv, __file__)
    if args.quick:
        args.turns, args.runs, args.counts = 1, 2, [10, 40]
    t0 = time.time()
    say, out = Report(), {"args": vars(args), "noises": {}}
    with worker_pool(args.workers) as pool:
        for noise in NOISES:
            setup = S.prepare(S.StudyConfig(noise=noise, interval=1.0, baseline=1000.0, alpha=ALPHA,
                                            scenario_kwargs={"turns": args.turns}))
            if noise == NOISES[0]:
                say(f"meander, {args.turns} turns ({setup.T * float(setup.imu.dt[0]):.0f} s), HG1700, 1 s RTK fixes over "
                    f"a 1 km baseline, {args.runs} paired runs; pre-fix error [cm]: mean N / E / D (± s.e. over runs), "
                    "std of the 3-D error")
            say(f"\n{noise} IMU noise")
            rows = out["noises"][noise] = {}
            for name, f in [("UKF", Filter("UKF"))] + [(f"RBUPF({n})", Filter("RBUPF-attitude", n)) for n in args.counts]:
                r = rows[name] = run(setup, args.runs, f, args.workers, pool)
                m = 100 * np.asarray(r["mean_ned"])
                parts = "  ".join(f"{m[:, i].mean():+6.2f} ± {metrics.standard_error(m[:, i]):.2f}" for i in range(3))
                std = "  ".join(f"{p} {100 * np.mean(r[f'std_{p}']):.2f}" for p in ("curved", "straight"))
                ess = "" if name == "UKF" else f"  ESS/N {r['ess_fraction']:.0%}"
                say(f"{name:>12}: {parts}   std {std}{ess}")
    say.write(folder, "rbupf_bias", "The RBUPF's mean error against N", out)
    record_wall(folder, __file__, time.time() - t0, args.quick)


if __name__ == "__main__":
    main()
