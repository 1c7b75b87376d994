"""Where the main job's warm "compile" seconds go: `jaxnav run`'s program (its defaults: the
meander, EKF and UKF, the covariance once per block of IMU steps, a chunk of 25 runs) traced, lowered and compiled step by step in fresh
processes, with the compile cache empty and then warm, beside the process's start (importing
jax and jaxnav) and the study's setup (the truth simulated), and a worker pool's start.

    python benchmarks/perf_compile_breakdown.py [--repeat 3] [--out DIR]

Each measurement runs in its own process (as `jaxnav run` and each of its workers start), the
repeats alternate cold and warm, and the medians are printed and written to
``benchmarks/results/perf_compile_breakdown/``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import Report, parse_with_out

STAGES = ("import", "setup", "trace", "lower", "compile", "first run", "pool start")

# One process: the stages of montecarlo._compiled, timed one by one on the main job's program.
PROBE = r"""
import json, os, sys, time
t0 = time.perf_counter()
import jax, numpy as np
jax.config.update("jax_enable_x64", True)  # as `jaxnav run` sets it
import jaxnav
from jaxnav.core import montecarlo as M
from jaxnav.experiments import ins_study as S
M.enable_compile_cache(os.environ["JAXNAV_CACHE_DIR"])
out = {"import": time.perf_counter() - t0}
t = time.perf_counter()
import dataclasses
cfg = dataclasses.replace(S.StudyConfig(), block=S.block_steps(S.StudyConfig()))  # as `jaxnav run` sets it
setup = S.prepare(cfg)
methods = {name: cfg.method(name) for name in cfg.filters}
out["setup"] = time.perf_counter() - t
keys = M.run_keys_of(0, 25)
args = (setup, methods)
runs, replicated = M._shardings()
k = jax.device_put(keys, runs)
a = jax.tree.map(lambda v: jax.device_put(v, replicated), args)
program = jax.jit(jax.vmap(lambda k, a: S.scores(k, *a), in_axes=(0, None)), out_shardings=runs)
t = time.perf_counter(); traced = program.trace(k, a); out["trace"] = time.perf_counter() - t
t = time.perf_counter(); lowered = traced.lower(); out["lower"] = time.perf_counter() - t
t = time.perf_counter(); compiled = lowered.compile(); out["compile"] = time.perf_counter() - t
t = time.perf_counter(); jax.block_until_ready(compiled(k, a)); out["first run"] = time.perf_counter() - t
if "--pool" in sys.argv:
    t = time.perf_counter()
    with M.worker_pool(2) as pool:
        list(pool.map(abs, [1, 2]))  # both workers up (each imports jax and jaxnav)
    out["pool start"] = time.perf_counter() - t
print("BREAKDOWN", json.dumps(out))
"""


def probe(cache: Path, pool: bool) -> dict:
    """One fresh process's stage seconds, with its compile cache in ``cache``."""
    env = {**os.environ, "JAXNAV_CACHE_DIR": str(cache)}
    p = subprocess.run([sys.executable, "-c", PROBE] + (["--pool"] if pool else []), capture_output=True, text=True,
                       env=env, check=True)
    return json.loads(next(ln for ln in p.stdout.splitlines() if ln.startswith("BREAKDOWN")).split(" ", 1)[1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3, help="cold and warm processes each (default 3)")
    ap.add_argument("--quick", action="store_true", help="one of each")
    a, out = parse_with_out(ap, argv, __file__)
    repeat = 1 if a.quick else a.repeat
    say, runs = Report(), {"cold": [], "warm": []}
    for i in range(repeat):
        cache = Path(tempfile.mkdtemp(prefix="jaxnav-breakdown-"))
        try:
            t = time.perf_counter()
            runs["cold"].append(probe(cache, pool=False))
            runs["warm"].append(probe(cache, pool=True))
            say(f"repeat {i + 1}: {time.perf_counter() - t:.0f} s")
        finally:
            shutil.rmtree(cache, ignore_errors=True)
    say("`jaxnav run`'s program (meander, EKF + UKF, 25 runs per chunk), one fresh process per row; "
        "median seconds per stage")
    say(f"{'stage':12s} {'cold':>8s} {'warm':>8s}")
    med = {c: {s: float(np.median([r[s] for r in rs])) for s in STAGES if s in rs[0]} for c, rs in runs.items()}
    for s in STAGES:
        say(f"{s:12s} {med['cold'].get(s, float('nan')):8.2f} {med['warm'].get(s, float('nan')):8.2f}")
    say(f"trace + lower + compile: cold {sum(med['cold'][s] for s in ('trace', 'lower', 'compile')):.2f} s, warm "
        f"{sum(med['warm'][s] for s in ('trace', 'lower', 'compile')):.2f} s")
    say.write(out, "perf_compile_breakdown", "Where the main job's compile seconds go", {"runs": runs, "median": med})


if __name__ == "__main__":
    main()
