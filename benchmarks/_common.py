"""What the benchmark scripts share: timing (compile separate from run, medians of repeats),
the date, commit, machine and versions a result was measured on, the results folder of each script, and one
plotting style.

Every script writes under ``benchmarks/results/<script>/`` (Markdown for people, JSON for
programs, PNG figures), each JSON with a ``machine`` block; the docs include those files, so no
number is copied by hand.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any, Callable

import jax
import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def results_dir(script: str, out: str | Path | None = None) -> Path:
    """``benchmarks/results/<script>/`` (or ``out``), created. ``script``: the script's
    ``__file__`` or its stem."""
    path = Path(out) if out is not None else RESULTS / Path(script).stem
    path.mkdir(parents=True, exist_ok=True)
    return path


def commit() -> str:
    """The checkout's commit (short hash), with ``-dirty`` when tracked files differ from it; ``unknown``
    outside a git checkout."""
    import subprocess

    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=here, capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here, capture_output=True,
                               text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("-dirty" if dirty else "")


def cpu_model() -> str:
    """The CPU's model name (Linux), else what platform reports."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict:
    """Where and when a result was measured: date, the code's commit, CPU, cores, accelerator,
    and versions."""
    import jaxnav

    versions = {"python": sys.version.split()[0], "jax": jax.__version__, "numpy": np.__version__,
                "jaxnav": jaxnav.__version__}
    try:
        import jaxlib

        versions["jaxlib"] = jaxlib.__version__
    except ImportError:  # pragma: no cover
        pass
    return {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"), "commit": commit(),
            "cpu": cpu_model(), "cores": os.cpu_count(),
            "devices": f"{jax.device_count()} x {jax.devices()[0].platform}", "versions": versions}


def machine_line(m: dict | None = None) -> str:
    """One line: the date, the commit (results from before commits were recorded say so), the
    machine and the versions."""
    m = machine() if m is None else m
    v = m["versions"]
    return (f"{m['date']}, commit {m.get('commit', 'not recorded')}, {m['cpu']}, {m['cores']} cores, {m['devices']}; "
            f"python {v['python']}, jax {v['jax']}, numpy {v['numpy']}, jaxnav {v['jaxnav']}")


def write_results(folder: Path, name: str, markdown: str | None = None, data: Any = None) -> None:
    """``folder/name.md`` (with the machine line appended) and ``folder/name.json`` (with a
    ``machine`` block: this machine now, or the one ``data`` already names when it was read back
    from an earlier run's JSON, as ``--replot`` does)."""
    measured = data.get("machine") if isinstance(data, dict) else None
    now = machine()  # before writing: a tracked results file rewritten would read as uncommitted code
    if markdown is not None:
        stamp = f"\n\nMeasured {machine_line(measured or now)}.\n"
        if measured is not None:  # a replot: the numbers are the measurement's, the layout is now's
            stamp += f"\nReplotted {now['date']} at commit {now['commit']}.\n"
        (folder / f"{name}.md").write_text(markdown.rstrip() + stamp)
    if data is not None:
        payload = {"machine": now, **(data if isinstance(data, dict) else {"data": data})}
        (folder / f"{name}.json").write_text(json.dumps(payload, indent=1, default=_plain))


def pct(g: tuple[float, float]) -> str:
    """A paired change (value, standard error) in percent, as the findings tables print it."""
    import math

    return f"{g[0]:+.1f} ± {g[1]:.1f} %" if math.isfinite(g[0]) else "n/a"


def record_wall(folder: Path, script: str, seconds: float, quick: bool = False) -> None:
    """``folder/wall.json``: how long the script's run took (and whether it was a --quick one),
    which benchmarks/findings.py sums into the cost of the whole set of reproductions."""
    (folder / "wall.json").write_text(json.dumps({"script": Path(script).name, "wall_s": seconds, "quick": quick,
                                                  "machine": machine()}, indent=1))


def _plain(x):
    if isinstance(x, (np.ndarray, np.generic, jax.Array)):
        return np.asarray(x).tolist()
    raise TypeError(f"{type(x).__name__} is not JSON serializable")


def compile_timed(fn: Callable, *args) -> tuple[Any, float]:
    """``jax.jit(fn)`` compiled for ``args``, and the seconds compiling took."""
    t = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    return compiled, time.perf_counter() - t


def timed(fn: Callable, *args, repeats: int = 3) -> tuple[float, Any]:
    """Median wall seconds of ``fn(*args)`` (results ready) over ``repeats`` calls, and the last
    result."""
    ts, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), out


def first_and_median(fn: Callable, repeats: int = 5) -> tuple[float, float]:
    """(compile seconds, run seconds) of a function jitted inside: the first call's time less
    the median of ``repeats`` further calls, and that median."""
    t = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - t
    run = timed(fn, repeats=repeats)[0]
    return max(first - run, 0.0), run


def timed_pair(f: Callable, f_args: tuple, g: Callable, g_args: tuple, calls: int = 25) -> tuple[float, float]:
    """Median seconds of two compiled functions called alternately, so a slow spell of the
    machine hits both alike."""
    cf, cg = jax.jit(f).lower(*f_args).compile(), jax.jit(g).lower(*g_args).compile()
    t = timed_alternately({"f": (cf, f_args), "g": (cg, g_args)}, calls)
    return t["f"][0], t["g"][0]


def timed_alternately(calls: dict[str, tuple[Callable, tuple]], repeats: int = 3,
                      keep: Callable = lambda out: out) -> dict[str, tuple[float, Any]]:
    """{name: (median wall seconds, ``keep`` of the last result)} of compiled functions
    ``fn(*args)`` called in turn, ``repeats`` rounds: a slow spell of a noisy machine then hits
    every one alike, and ratios between them stay meaningful. Keep only what is checked: on
    this VM a call that must fault in fresh pages for its outputs (because earlier results
    still hold memory) can take twice as long."""
    ts: dict[str, list[float]] = {name: [] for name in calls}
    outs: dict[str, Any] = {}
    for _ in range(repeats):
        for name, (fn, args) in calls.items():
            outs.pop(name, None)
            t = time.perf_counter()
            out = jax.block_until_ready(fn(*args))
            ts[name].append(time.perf_counter() - t)
            outs[name] = keep(out)
            del out
    return {name: (statistics.median(v), outs[name]) for name, v in ts.items()}


def pyplot():
    """matplotlib's pyplot on the Agg backend with the benchmarks' style: grid, readable fonts,
    a colour cycle that stays distinguishable in print."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"axes.grid": True, "grid.alpha": 0.3, "font.size": 9, "legend.fontsize": 8,
                         "figure.dpi": 120, "savefig.bbox": "tight", "axes.prop_cycle": matplotlib.cycler(
                             color=plt.get_cmap("tab10").colors)})
    return plt


class Report:
    """Print lines and keep them: ``say = Report(); say("...")``; then :meth:`write` stores them
    as the script's Markdown (in a code block, as printed) beside its JSON."""

    def __init__(self):
        self.lines: list[str] = []

    def __call__(self, *parts, sep: str = " ") -> None:
        line = sep.join(str(p) for p in parts)
        print(line, flush=True)
        self.lines.extend(line.split("\n"))

    def write(self, folder: Path, name: str, title: str, data: Any = None) -> None:
        write_results(folder, name, f"# {title}\n\n```\n" + "\n".join(self.lines).strip("\n") + "\n```", data)


def parse_with_out(ap, argv, script: str):
    """Parse ``ap`` (given an ``--out`` option here) and return (args, the results folder),
    printing the machine line first."""
    ap.add_argument("--out", default=None, help=f"output folder (default benchmarks/results/{Path(script).stem}/)")
    args = ap.parse_args(argv)
    print(machine_line(), flush=True)
    return args, results_dir(script, args.out)


def study_parser(doc: str, quick_help: str):
    """The options of the INS-study paper scripts: --runs, --workers, --out, --quick, --replot."""
    import argparse

    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=20, help="paired Monte Carlo runs per setting (default 20)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="worker processes (default: cores)")
    ap.add_argument("--out", default=None, help="results folder (default benchmarks/results/<script>)")
    ap.add_argument("--quick", action="store_true", help=quick_help)
    ap.add_argument("--replot", action="store_true", help="rewrite the Markdown from the JSON, no runs")
    return ap
