"""The README's main job, `jaxnav run` on its defaults, timed as a user runs it: once with an
empty compile cache and twice warm, each in its own process.

    python benchmarks/perf_main_job.py [--warm 2] [--out DIR]

Prints and writes (``benchmarks/results/perf_main_job/``) the wall time of each run with the
compile and run seconds the command reports, and checks that every run printed the same table.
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

from _common import Report, parse_with_out


def one(cache: Path) -> tuple[float, float, float, str]:
    """(wall, compile, run) seconds of one `jaxnav run` with its compile cache in ``cache``, and its table."""
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "jaxnav", "run", "--quiet"], capture_output=True, text=True,
                       env={**os.environ, "JAXNAV_CACHE_DIR": str(cache)}, check=True)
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
    cache = Path(tempfile.mkdtemp(prefix="jaxnav-main-job-"))
    say, rows = Report(), []
    try:
        for i in range(1 + warm):
            rows.append((("cold" if i == 0 else "warm"),) + one(cache))
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    tables = {r[4] for r in rows}
    say("`jaxnav run` on its defaults (100 runs, EKF and UKF), each run in its own process; the cold one with "
        "an empty compile cache")
    say(f"{'run':6s} {'wall s':>8s} {'compile s':>10s} {'run s':>7s}")
    for kind, wall, comp, run, _ in rows:
        say(f"{kind:6s} {wall:8.1f} {comp:10.1f} {run:7.1f}")
    say(f"every run printed the same table: {len(tables) == 1}")
    say(rows[0][4])
    say.write(out, "perf_main_job", "The main job's wall time, cold and warm",
              {"runs": [dict(zip(("kind", "wall_s", "compile_s", "run_s"), r[:4])) for r in rows],
               "same_table": len(tables) == 1})


if __name__ == "__main__":
    main()
