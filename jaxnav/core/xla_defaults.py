"""XLA settings jaxnav starts JAX with, unless the user's XLA_FLAGS already chooses them.

XLA's CPU fusion emitters (its default) turn each fused kernel of a program into a function of
its own. jaxnav's programs are long scans with many small kernels (a 21-state INS step), and
with the legacy emitters a process keeps far fewer memory mappings per program: a process
that compiles a few dozen INS programs with the fusion emitters (a study's methods over its
configurations) reaches Linux's default limit of 65530 mappings, and LLVM fails with
"Cannot allocate memory". Optimized programs take about as long either way (the main job,
``benchmarks/results/perf_main_job``: compile 0.90x, run 1.05x, cold wall 0.96x); unoptimized
ones (the test suite's) compile and run faster. The flag must be set before JAX starts its
backend, so ``import jaxnav`` sets it; once JAX has run a computation it no longer applies.
Put ``--xla_cpu_use_fusion_emitters=true`` in XLA_FLAGS to keep XLA's default.
"""

from __future__ import annotations

import os

FLAG = "--xla_cpu_use_fusion_emitters=false"


def cpu_compile_defaults() -> None:
    """Add :data:`FLAG` to XLA_FLAGS unless it names ``xla_cpu_use_fusion_emitters`` already.
    Worker processes and kernels started afterwards inherit it."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_use_fusion_emitters" not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} {FLAG}".strip()
