"""The INS/GNSS filters on the real rtklibexplorer logs, with the upstream outage protocol.

    python benchmarks/real_drive.py [--dataset drive|walk|both] [--noise measured|datasheet|allan] [--no-nhc]

For each log: EKF, UKF and their RTS/URTS smoothers with 15 s GNSS outages separated by 30 s
(from 40 s after the first fix to 30 s before the last), scored against the withheld RTK
fixes (horizontal and vertical error at each coast's end, RMS over coasts of each coast's
largest error) and, while fixes are used, the 0.25 s prediction error. ``--noise datasheet``
uses the upstream configuration's densities instead of those measured while parked, ``--noise
allan`` the white-noise terms of the parked span's Allan fit (its variance counts vibration and
drift as white noise); ``--no-nhc``
leaves out the drive's non-holonomic constraint (files gain ``_nonhc``). Writes
``benchmarks/results/real_drive/{dataset}_{noise}.json``, a trajectory PNG with the coasts
marked and a PNG of error against time since coast start (same stem). Needs ../shared/data/rtklib-drive-walk.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
from _common import write_results  # noqa: E402

from jaxnav.experiments import real_data as R  # noqa: E402

OUT = Path(__file__).parent / "results" / "real_drive"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", choices=("drive", "walk", "both"), default="both")
    ap.add_argument("--noise", choices=("measured", "datasheet", "allan"), default="measured")
    ap.add_argument("--no-nhc", action="store_true", help="leave out the drive's non-holonomic constraint")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    for name in (("drive", "walk") if args.dataset == "both" else (args.dataset,)):
        summary = R.report(name, args.noise, out=args.out, nhc=not args.no_nhc)
        # the table again, stamped with this measurement's date, commit and machine (in the JSON too)
        tag = summary["tag"]
        write_results(args.out, tag, (args.out / f"{tag}.md").read_text(), summary)


if __name__ == "__main__":
    main()
