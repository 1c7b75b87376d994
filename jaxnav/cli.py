"""The ``jaxnav`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _run(args) -> int:
    from .experiments import pendulum

    result = pendulum.run(runs=args.runs, steps=args.steps, seed=args.seed, alpha=args.alpha,
                          chunk=args.chunk, progress=not args.quiet)
    print(pendulum.format_table(result))
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "results.json").write_text(json.dumps(result, indent=2))
        print(f"wrote {out / 'results.json'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    parser = argparse.ArgumentParser(prog="jaxnav", description="Differentiable filters and smoothers for IMU/GPS integration.")
    sub = parser.add_subparsers(dest="command")
    p = sub.add_parser("run", help="run the default comparison (now: EKF/UKF/smoothers on a pendulum, Monte Carlo)")
    p.add_argument("--runs", type=int, default=200, help="Monte Carlo runs (default 200)")
    p.add_argument("--steps", type=int, default=500, help="time steps per run (default 500)")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed (default 0)")
    p.add_argument("--alpha", type=float, default=1.0, help="UKF sigma-point spread α (default 1)")
    p.add_argument("--chunk", type=int, default=50, help="runs per vmapped batch, bounds memory (default 50)")
    p.add_argument("--out", type=str, default=None, help="folder for results.json")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)
    argv = sys.argv[1:] if argv is None else argv
    args = parser.parse_args(argv)
    if args.command is None:  # bare `jaxnav [options]` runs the default job
        args = parser.parse_args(["run"] + argv)
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
