"""The ``jaxnav`` command line."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import threading
from pathlib import Path


def _int(text: str, zero_ok: bool) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a {'non-negative' if zero_ok else 'positive'} integer, "
                                         f"got {text!r}") from None
    if v < (0 if zero_ok else 1):
        raise argparse.ArgumentTypeError(f"must be a {'non-negative' if zero_ok else 'positive'} integer, got {v}")
    return v


def _positive_int(text: str) -> int:
    return _int(text, zero_ok=False)


def _non_negative_int(text: str) -> int:
    return _int(text, zero_ok=True)


def _number(text: str, zero_ok: bool) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (math.isfinite(v) and (v >= 0 if zero_ok else v > 0)):
        raise argparse.ArgumentTypeError(f"must be a finite number {'>=' if zero_ok else '>'} 0, got {text}")
    return v


def _positive_float(text: str) -> float:
    return _number(text, zero_ok=False)


def _non_negative_float(text: str) -> float:
    return _number(text, zero_ok=True)


def _write(result: dict, out: str | None) -> Path | None:
    if not out:
        return None
    path = Path(out)
    path.mkdir(parents=True, exist_ok=True)
    (path / "results.json").write_text(json.dumps(result, indent=2))
    print(f"wrote {path / 'results.json'}")
    return path


def _run(args) -> int:
    import dataclasses

    from .experiments import ins_study

    try:
        cfg = ins_study.StudyConfig(scenario=args.scenario, grade=args.grade, noise=args.noise, ranging=args.ranging,
                                    baseline=args.baseline, interval=args.interval, alpha=args.alpha,
                                    smooth=args.smooth, filters=tuple(args.filters), hold=args.hold)
        block = ins_study.block_steps(cfg) if args.block is None else args.block or None
        cfg = dataclasses.replace(cfg, block=block)
        ins_study.check_block(cfg)
    except ValueError as e:
        print(f"jaxnav run: error: {e}", file=sys.stderr)
        return 2
    result = ins_study.run(cfg, runs=args.runs, chunk=args.chunk, seed=args.seed, progress=not args.quiet,
                           workers=args.workers)
    print(ins_study.format_table(result))
    path = _write(result, args.out)
    if path is None:  # nothing is written unless asked for
        return 0
    try:
        fig = path / "ins_errors.png"
        ins_study.plot(result, fig)
        print(f"wrote {fig}")
    except ImportError:
        print("matplotlib not installed (pip install 'jaxnav[plot]'): no figure")
    return 0


def _demo(args) -> int:
    from .experiments import pendulum

    result = pendulum.run(runs=args.runs, steps=args.steps, seed=args.seed, alpha=args.alpha,
                          chunk=args.chunk, progress=not args.quiet)
    print(pendulum.format_table(result))
    _write(result, args.out)
    return 0


def _real(args) -> int:
    from .experiments import real_data

    root = Path(args.data) if args.data else real_data.DATA
    if not root.exists():
        print(f"jaxnav real: error: no data at {root}: pass --data DIR (the rtklib-drive-walk folder) or set "
              "JAXNAV_RTKLIB_DATA", file=sys.stderr)
        return 2
    for name in (("drive", "walk") if args.dataset == "both" else (args.dataset,)):
        real_data.report(name, args.noise, tuple(args.filters), Path(args.out) if args.out else None, root,
                         nhc=not args.no_nhc)
    return 0


def _sweep(args) -> int:
    from .experiments import ins_study, ins_sweep

    base = ins_study.StudyConfig(scenario_kwargs={"turns": args.turns} if args.turns is not None else {})
    try:
        grid = dict(ins_sweep.parse_param(t) for t in (args.param or ["alpha=1"]))
        ins_sweep.prepare_setups(grid, base)  # checks the static values before any work
    except ValueError as e:
        print(f"jaxnav sweep: {e}", file=sys.stderr)
        return 2
    res = ins_sweep.run(grid, args.seeds, args.out, chunk=args.chunk, seed=args.seed, base=base,
                        progress=not args.quiet)
    print(ins_sweep.format_table(grid, res))
    print(f"wrote {Path(args.out) / 'results.npz'} and {Path(args.out) / 'summary.csv'}")
    return 0


def machine_tag() -> str:
    """jax's version, the architecture and a hash of the CPU's feature flags: XLA's CPU programs
    are compiled for the features of the machine that compiled them, and a home folder shared
    by machines of different CPUs (or a jax upgrade) must not hand one machine's programs to
    another (XLA refuses them with an error per program)."""
    import hashlib
    import platform

    import jax

    try:
        with open("/proc/cpuinfo") as f:
            flags = next((ln for ln in f if ln.startswith(("flags", "Features"))), "")
    except OSError:
        flags = platform.processor()
    digest = hashlib.sha1(" ".join(sorted(flags.split())).encode()).hexdigest()[:12]
    return f"jax{jax.__version__}-{platform.machine()}-{digest}"


def compile_cache_dir(args) -> Path | None:
    """Where the command keeps compiled programs: $JAXNAV_CACHE_DIR, else the user cache folder
    ($XDG_CACHE_HOME or ~/.cache)/jaxnav/xla/<machine tag> (:func:`machine_tag`); None with
    --no-compile-cache."""
    if getattr(args, "no_compile_cache", False):
        return None
    if os.environ.get("JAXNAV_CACHE_DIR"):
        return Path(os.environ["JAXNAV_CACHE_DIR"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "jaxnav" / "xla" / machine_tag()


def _cache_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-compile-cache", action="store_true",
                   help="do not keep compiled programs on disk (default: kept in $JAXNAV_CACHE_DIR or "
                        "~/.cache/jaxnav/xla/<jax version, CPU>, so a second run skips most compilation)")


def _monte_carlo_options(p: argparse.ArgumentParser, runs: int, chunk: int, out: str) -> None:
    p.add_argument("--alpha", type=_positive_float, default=1.0,
                   help="UKF sigma-point spread α > 0, usually in (0, 1] (default 1)")
    p.add_argument("--runs", type=_positive_int, default=runs, help=f"Monte Carlo runs (default {runs})")
    p.add_argument("--chunk", type=_positive_int, default=chunk,
                   help=f"runs per vmapped batch, bounds memory (default {chunk})")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed (default 0)")
    p.add_argument("--out", type=str, default=None, help=out)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _cache_option(p)


def _preset(args) -> int:
    from .process import dumps
    from .process.presets import from_kf_gins, pyins_config

    if args.tool == "kf-gins":
        if args.yaml is None:
            raise ValueError("kf-gins needs its YAML configuration file: jaxnav preset kf-gins CONFIG.yaml")
        config, source = from_kf_gins(args.yaml), f"from {args.yaml} "
    else:
        if args.yaml is not None:
            raise ValueError("pyins has no configuration file to read: jaxnav preset pyins [--out FILE]")
        config, source = pyins_config(), ""
    name = {"kf-gins": "KF-GINS", "pyins": "pyins"}[args.tool]
    text = f"# jaxnav process settings with {name}'s conventions {source}(jaxnav preset; see " \
           f"jaxnav.process.presets)\n" + dumps(config)
    if args.out is None:
        print(text, end="")
    else:
        Path(args.out).write_text(text, encoding="utf-8")
    return 0


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit code 2), pointing at --help
    instead of repeating the usage."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def main(argv: list[str] | None = None) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    from . import __version__
    from .nav.imu import GRADES

    parser = _Parser(prog="jaxnav", description="Differentiable filters and smoothers for IMU/GPS integration.")
    parser.add_argument("--version", action="version", version=f"jaxnav {__version__} (jax {jax.__version__})")
    sub = parser.add_subparsers(dest="command")
    p = sub.add_parser("run", help="the report's INS/GPS comparison: EKF vs UKF, Monte Carlo (the default job)")
    p.add_argument("--scenario", default="meander", help="a jaxnav.sim.scenarios function (default meander)")
    p.add_argument("--grade", default="HG1700", choices=list(GRADES), help="IMU grade (default HG1700)")
    p.add_argument("--noise", default="gaussian", choices=["gaussian", "uniform", "apd", "apd-uncentred"],
                   help="IMU noise law (apd: report eq 36 centred; apd-uncentred: with its mean, as printed)")
    p.add_argument("--ranging", default="rtk", choices=["rtk", "total_station"], help="position fixes (default rtk)")
    p.add_argument("--baseline", type=_non_negative_float, default=0.0, help="baseline / distance for the ppm term [m]")
    p.add_argument("--interval", type=_positive_float, default=1.0,
                   help="seconds between fixes, a multiple of the IMU step within the scenario (default 1)")
    p.add_argument("--smooth", action="store_true", help="also run RTS/URTS and score them half-way between fixes")
    p.add_argument("--filters", nargs="+", default=["EKF", "UKF"], choices=["EKF", "UKF", "EKF-classic", "EKF-I+FT",
                                                                          "EKF-open"],
                   help="filters to compare (default EKF UKF); the report's error-state EKF, read three ways: "
                        "EKF-classic, its transition matrix held over --hold IMU steps; EKF-I+FT, with Φ = I + F·T "
                        "over them; EKF-open, open loop about the free-inertial solution")
    p.add_argument("--hold", type=_positive_int, default=None,
                   help="IMU steps EKF-classic and EKF-I+FT hold their transition matrix (default: the whole update "
                        "interval)")
    p.add_argument("--block", type=_non_negative_int, default=None,
                   help="IMU steps per covariance step of the EKF and UKF, the mean still at every step; it must "
                        "divide the steps between stored epochs, the update interval's (half of them with --smooth) "
                        "(0: every IMU step; default: the most within 0.2 s)")
    p.add_argument("--workers", type=_positive_int, default=os.cpu_count() or 1,
                   help="processes sharing the runs, one core each (default: CPU count)")
    _monte_carlo_options(p, runs=100, chunk=25, out="folder for results.json and ins_errors.png (default: nothing written)")
    p.set_defaults(func=_run)
    d = sub.add_parser("demo", help="EKF/UKF/smoothers on a pendulum (the generic filters), Monte Carlo")
    d.add_argument("--steps", type=_positive_int, default=500, help="time steps per run (default 500)")
    _monte_carlo_options(d, runs=200, chunk=50, out="folder for results.json")
    d.set_defaults(func=_demo)
    w = sub.add_parser("sweep", help="filter settings x IMU grades x fix intervals over Monte Carlo runs of the "
                       "INS study, resumable", description="Sweep the INS study over a grid. Traced (one compile): "
                       "alpha, beta, kappa, q_scale, r_scale; static (a compile per combination): filter (EKF/UKF), "
                       "grade, interval [s], noise. Rerun the same command to resume an interrupted sweep.")
    w.add_argument("--param", action="append", metavar="NAME=V1,V2,...",
                   help="a grid axis, repeatable, e.g. --param alpha=1e-3,0.5,1 --param filter=EKF,UKF (default alpha=1)")
    w.add_argument("--seeds", type=_positive_int, default=100, help="Monte Carlo runs per grid point (default 100)")
    w.add_argument("--chunk", type=_positive_int, default=25, help="runs per vmapped batch, bounds memory (default 25)")
    w.add_argument("--seed", type=int, default=0, help="PRNG seed (default 0)")
    w.add_argument("--turns", type=_positive_int, default=None, help="meander turns (default: the report's full survey)")
    w.add_argument("--out", required=True, help="folder for the chunks, results.npz and summary.csv")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    _cache_option(w)
    w.set_defaults(func=_sweep)
    r = sub.add_parser("real", help="EKF/UKF and smoothers on the real drive/walk logs with simulated GNSS outages")
    r.add_argument("--dataset", default="drive", choices=["drive", "walk", "both"], help="which log (default drive)")
    r.add_argument("--noise", default="measured", choices=["measured", "datasheet", "allan"],
                   help="IMU noise densities: the parked span's variance (default), the datasheet's, or the "
                        "white-noise terms of the parked span's Allan fit")
    r.add_argument("--filters", nargs="+", default=["EKF", "UKF"], choices=["EKF", "UKF"], help="filters to run")
    r.add_argument("--no-nhc", action="store_true",
                   help="leave out the drive's non-holonomic constraint (the walk has none)")
    r.add_argument("--data", default=None, help="the rtklib-drive-walk folder (default: $JAXNAV_RTKLIB_DATA or ../shared)")
    r.add_argument("--out", default=None, help="folder for the JSON summary and the two PNGs per log")
    _cache_option(r)
    r.set_defaults(func=_real)
    pr = sub.add_parser("process", help="your own IMU and GNSS logs in: aligned, filtered, smoothed; solution files out",
                        description="Process an IMU log with GNSS fixes (RTKLIB .pos or CSV): align, filter (EKF/UKF), "
                        "smooth, and write the solutions as CSV, RTKLIB .pos, GeoJSON and KML with summary.json and "
                        "summary.png. Settings in a TOML file (jaxnav.process.ProcessConfig). Exit code 2 on bad "
                        "input or settings.")
    from .process.command import add_arguments
    from .process.command import run as _process

    add_arguments(pr)
    _cache_option(pr)
    pr.set_defaults(func=_process)
    ps = sub.add_parser("preset", help="a process TOML with a navigation peer's conventions (KF-GINS from its YAML, "
                        "pyins)", description="Write jaxnav process settings that set a log up as KF-GINS or pyins "
                        "did (jaxnav.process.presets): KF-GINS's from its own YAML configuration, in jaxnav's units.")
    ps.add_argument("tool", choices=["kf-gins", "pyins"], help="the tool whose conventions to take")
    ps.add_argument("yaml", nargs="?", default=None, help="kf-gins: its YAML configuration file")
    ps.add_argument("--out", default=None, help="the TOML file to write (default: stdout)")
    ps.set_defaults(func=_preset)
    argv = sys.argv[1:] if argv is None else argv
    args = parser.parse_args(argv)
    if args.command is None:  # bare `jaxnav [options]` runs the default job
        args = parser.parse_args(["run"] + argv)
    cache = compile_cache_dir(args)
    if cache is not None:
        from .core.montecarlo import enable_compile_cache

        enable_compile_cache(cache)
    # SIGTERM as an exception, so worker pools and progress bars are shut down on the way out.
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum)) if main_thread else None
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError) as e:  # bad settings or data: one line, not a traceback
        if os.environ.get("JAXNAV_TRACEBACK"):
            raise
        print(f"jaxnav {args.command or 'run'}: error: {e}", file=sys.stderr)
        return 2
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    raise SystemExit(main())
