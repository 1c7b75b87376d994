"""``jaxnav process``: a user's IMU and GNSS files in, solution files and a summary out."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from pathlib import Path

from ..io.writers import write_csv, write_geojson, write_kml, write_pos
from .config import ProcessConfig, dumps, load_config

FORMATS = ("csv", "pos", "geojson", "kml")


def add_arguments(p) -> None:
    """The command's options (argparse)."""
    from ..nav.imu import GRADES

    p.add_argument("--imu", required=True, help="IMU log: delimited text, columns as [imu_format] in the config says")
    p.add_argument("--gnss", required=True, help="GNSS fixes: an RTKLIB .pos file, or CSV as [gnss_format] says")
    p.add_argument("--config", default=None, help="settings as TOML (jaxnav.process.ProcessConfig; default: defaults)")
    p.add_argument("--out", required=True, help="folder for the solution files, summary.json and summary.png")
    p.add_argument("--filter", choices=["EKF", "UKF"], default=None, help="override the config's filter")
    p.add_argument("--grade", choices=list(GRADES), default=None, help="override the config's IMU grade")
    p.add_argument("--no-smoother", action="store_true", help="the causal filter only")
    p.add_argument("--tune", action="store_true",
                   help="fit the noise densities and bias walks to the log's fixes by maximum likelihood first")
    p.add_argument("--output-rate", default=None, help="'fixes', 'imu' or a rate in Hz (overrides the config)")
    p.add_argument("--outage", action="append", default=None, metavar="START:END",
                   help="withhold the fixes in (START, END] s after the first fix, repeatable (overrides the config)")
    p.add_argument("--imu-columns", default=None, metavar="NAMES",
                   help="the IMU file's fields in order, comma-separated: t and ax,ay,az,gx,gy,gz or "
                        "dvx,dvy,dvz,dthx,dthy,dthz, '_' to skip one (overrides [imu_format] columns)")
    p.add_argument("--gnss-columns", default=None, metavar="NAMES",
                   help="a GNSS CSV's fields in order, comma-separated: t,lat,lon,h and optionally sdn,sde,sdd,q,"
                        "vn,ve,vd,sdvn,sdve,sdvd (overrides [gnss_format] columns)")
    p.add_argument("--formats", nargs="+", choices=FORMATS, default=list(FORMATS), help="files to write (default all)")
    p.add_argument("--no-plot", action="store_true", help="no summary.png")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def _outage(text: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(":"))
    except ValueError:
        raise ValueError(f"--outage must be START:END in seconds after the first fix, got {text!r}") from None
    return a, b


def resolve(args) -> ProcessConfig:
    """The config file's settings with the command line's overrides."""
    cfg = load_config(args.config) if args.config else ProcessConfig()
    changes = {}
    if args.filter:
        changes["filter"] = args.filter
    if args.grade:
        changes["grade"] = args.grade
    if args.no_smoother:
        changes["smoother"] = False
    if args.tune:
        changes["tune"] = True
    if args.output_rate is not None:
        r = args.output_rate
        try:
            changes["output_rate"] = r if r in ("fixes", "imu") else float(r)
        except ValueError:
            raise ValueError(f"--output-rate must be 'fixes', 'imu' or a number of Hz, got {r!r}") from None
    if args.outage:
        changes["outages"] = tuple(_outage(o) for o in args.outage)
    if args.imu_columns:
        changes["imu_format"] = dataclasses.replace(cfg.imu_format, columns=_names(args.imu_columns))
    if args.gnss_columns:
        changes["gnss_format"] = dataclasses.replace(cfg.gnss_format, columns=_names(args.gnss_columns))
    return cfg.replace(**changes) if changes else cfg


def _names(text: str) -> tuple[str, ...]:
    return tuple(n.strip() for n in text.split(","))


def run(args) -> int:
    from .pipeline import process, read_logs

    t_start = time.perf_counter()
    say = (lambda _m: None) if args.quiet else (lambda m: print(f"[{time.perf_counter() - t_start:6.1f} s] {m}",
                                                               file=sys.stderr, flush=True))
    cfg = resolve(args)
    out = Path(args.out)
    writable(out)
    say(f"reading {args.imu} and {args.gnss}")
    imu, fixes = read_logs(args.imu, args.gnss, cfg)
    say(f"{len(imu)} IMU samples over {imu.t[-1] - imu.t[0]:.1f} s; {len(fixes)} fixes")
    res = process(imu, fixes, cfg, log=say)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for sol in (res.filter, res.smoother):
        if sol is None:
            continue
        for fmt, writer in (("csv", write_csv), ("pos", write_pos)):
            if fmt in args.formats:
                writer(sol, out / f"{sol.kind}.{fmt}")
                written.append(f"{sol.kind}.{fmt}")
    best = res.smoother or res.filter
    every = max(1, len(best) // 20000)  # a track for a map: at most ~20k points
    for fmt, writer in (("geojson", write_geojson), ("kml", write_kml)):
        if fmt in args.formats:
            writer(best, out / f"track.{fmt}", every=every)
            written.append(f"track.{fmt}")
    (out / "config.toml").write_text(dumps(cfg), encoding="utf-8")
    summary = {"imu": str(args.imu), "gnss": str(args.gnss), **res.summary(),
               "imu_read": str(imu.summary) if imu.summary else None,
               "gnss_read": str(fixes.summary) if fixes.summary else None}
    (out / "summary.json").write_text(json.dumps(json_safe(summary), indent=1, allow_nan=False), encoding="utf-8")
    written += ["config.toml", "summary.json"]
    if not args.no_plot:
        try:
            from .plot import summary_figure

            summary_figure(res, out / "summary.png")
            written.append("summary.png")
        except ImportError:
            say("no matplotlib: summary.png skipped (pip install 'jaxnav[plot]')")
    print(format_summary(res))
    print(f"wrote {', '.join(written)} to {out}/ in {time.perf_counter() - t_start:.1f} s")
    return 0


def writable(out: Path) -> None:
    """Refuse, before any work, an output folder that is a file or that could not be created or
    written (checked on it, or on its nearest existing parent; nothing is created here)."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file, not a folder")
    base = out.absolute()
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        raise ValueError(f"--out {out} cannot be created: {base} is a file")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ValueError(f"--out {out} cannot be written: no write permission on {base}")


def json_safe(v):
    """v with numpy scalars and arrays as plain numbers and lists, and NaN and ±inf as None
    (JSON has no such numbers: json.dumps would write invalid JSON)."""
    if isinstance(v, dict):
        return {str(k): json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_safe(x) for x in v]
    if hasattr(v, "tolist"):
        return json_safe(v.tolist())
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def format_summary(res) -> str:
    """A few lines for the terminal: alignment, and the scores at the withheld and used fixes."""
    a = res.layout.alignment
    lines = [f"alignment: {a.method} ({a.reason})",
             f"{'solution':9s} {'outage max err h/v [m], RMS':>28s} {'at fixes in use h/v [cm], RMS':>31s}"]
    for kind, s in res.scores.items():
        outage = (f"{s['rms_max_h']:10.3f} / {s['rms_max_v']:.3f}" if math.isfinite(s["rms_max_h"])
                  else f"{'(no outages)':>19s}")
        lines.append(f"{kind:9s} {outage:>28s} {100 * s['used_rms_h']:21.1f} / {100 * s['used_rms_v']:.1f}")
    return "\n".join(lines)
