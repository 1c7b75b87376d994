"""The README's main job, `jaxnav run` on its defaults, timed as a user runs it: once with an
empty compile cache and twice warm, each in its own process; then the same with XLA's own CPU
default, the fusion emitters (the command compiles with the legacy ones unless XLA_FLAGS says).

    python benchmarks/perf_main_job.py [--warm 2] [--out DIR]

Prints and writes (``benchmarks/results/perf_main_job/``) the wall time of each run with the
compile and run seconds the command reports, the ratios of the medians, and checks that every
run printed the same table.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import Report, parse_with_out


EMITTERS = {"jaxnav's default (legacy emitters)": "", "XLA's fusion emitters": "--xla_cpu_use_fusion_emitters=true"}


def one(cache: Path, xla_flags: str = "") -> tuple[float, float, float, str]:
    """(wall, compile, run) seconds of one `jaxnav run` with its compile cache in ``cache`` and
    XLA_FLAGS ``xla_flags``, and its table."""
    t = time.perf_counter()
    env = {**os.environ, "JAXNAV_CACHE_DIR": str(cache), "XLA_FLAGS": xla_flags}
    p = subprocess.run([sys.executable, "-m", "jaxnav", "run", "--quiet"], capture_output=True, text=True, env=env,
                       check=True)
    wall = time.perf_counter() - t
    m = re.search(r"compile ([\d.]+) s, run ([\d.]+) s", p.stdout)
    table = "\n".join(ln for ln in p.stdout.splitlines() if not ln.startswith("compile"))
    return wall, float(m.group(1)), float(m.group(2)), table


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--warm", type=int, default=2, help="warm runs after the cold one (default 2)")
    ap.add_argument("--quick", action="store_true", help="one warm run")
    a, out = parse_with_out(ap, argv, __file__)
    warm = 1 if a.quick else a.warm
    say, rows = Report(), []
    caches = {setting: Path(tempfile.mkdtemp(prefix="jaxnav-main-job-")) for setting in EMITTERS}
    try:  # the settings alternate, so a drift in the machine's speed reaches both alike
        for i in range(1 + warm):
            for setting, flags in EMITTERS.items():
                rows.append((setting, ("cold" if i == 0 else "warm"),) + one(caches[setting], flags))
    finally:
        for cache in caches.values():
            shutil.rmtree(cache, ignore_errors=True)
    tables = {r[5] for r in rows}
    say("`jaxnav run` on its defaults (100 runs, EKF and UKF), each run in its own process; the cold one with "
        "an empty compile cache")
    say(f"{'setting':36s} {'run':6s} {'wall s':>8s} {'compile s':>10s} {'run s':>7s}")
    for setting, kind, wall, comp, run, _ in rows:
        say(f"{setting:36s} {kind:6s} {wall:8.1f} {comp:10.1f} {run:7.1f}")
    ours, xla = EMITTERS
    for kind in ("cold", "warm"):
        for j, what in ((2, "wall"), (3, "compile"), (4, "run")):
            med = [float(np.median([r[j] for r in rows if r[0] == s and r[1] == kind])) for s in (ours, xla)]
            say(f"{kind} {what}: {med[0]:.1f} s against {med[1]:.1f} s with the fusion emitters ({med[0] / med[1]:.2f}x)")
    say(f"every run printed the same table: {len(tables) == 1}")
    say(rows[0][5])
    say.write(out, "perf_main_job", "The main job's wall time, cold and warm",
              {"runs": [dict(zip(("setting", "kind", "wall_s", "compile_s", "run_s"), r[:5])) for r in rows],
               "same_table": len(tables) == 1})


if __name__ == "__main__":
    main()
