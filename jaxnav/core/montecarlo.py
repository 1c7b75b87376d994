"""The Monte Carlo runner every study and sweep shares.

``monte_carlo(fn, args, runs=...)`` evaluates ``fn(key, *args)`` for ``runs`` PRNG keys split
from one seed: vmapped over chunks of keys (bounding memory; the last chunk padded by repeating
keys, so every chunk runs one compiled program), each chunk's keys sharded over every device JAX
sees with ``args`` replicated (several GPUs, ``XLA_FLAGS=--xla_force_host_platform_device_count``
CPU devices, or every process after ``jax.distributed.initialize``), chunks optionally spread over
worker processes, with a progress bar. Run i's values depend only on key i, not on the chunking,
the devices or the workers.

What is traced and what is not. ``args`` are traced: a new value of an array in them (a fix σ, a
sigma-point rule's α) reuses the compiled program; a new shape, dtype or pytree structure (which
includes every static field of an equinox module) compiles a new one. ``fn`` is part of the
program: it must be hashable by value, so a module-level function, or a frozen dataclass instance
with ``__call__`` whose fields are the run's static configuration (two such instances differing
in any field are different programs). Compiled programs are cached by ``functools.lru_cache`` on
(fn, the arguments' abstract signature, the devices).
"""

from __future__ import annotations

import contextlib
import functools
import multiprocessing
import os
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, Callable, Hashable, NamedTuple

import jax
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from tqdm import tqdm  # text bars on stderr (tqdm.auto wants ipywidgets in notebooks)

from ..core.inputs import positive_int


class Timing(NamedTuple):
    compile_s: float
    run_s: float


def _shardings():
    mesh = Mesh(np.array(jax.devices()), ("runs",))
    return NamedSharding(mesh, PartitionSpec("runs")), NamedSharding(mesh, PartitionSpec())


def chunk_width(chunk: int) -> int:
    """The padded chunk: a multiple of the device count."""
    n = len(jax.devices())
    return -(-chunk // n) * n


def _abstract(tree, sharding):
    return jax.tree.map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=sharding, weak_type=a.weak_type), tree)


def program_key(fn: Hashable, args: tuple) -> tuple:
    """What a compiled program is cached on, less the devices and the batch width: fn, the
    arguments' pytree structure (which holds every static field) and each leaf's shape and
    dtype. Two runs with equal keys share a program and differ only in the arguments' values."""
    leaves, treedef = jax.tree.flatten(args)
    return fn, treedef, tuple((np.shape(v), jax.numpy.result_type(v)) for v in leaves)


@functools.lru_cache(maxsize=64)
def _compiled(fn: Hashable, signature) -> tuple[Any, float]:
    """fn vmapped over its keys, compiled for one abstract signature (treedef, leaves); returns
    the executable and the seconds compiling took."""
    runs, _ = _shardings()
    treedef, leaves = signature
    keys, args = jax.tree.unflatten(treedef, leaves)
    t = time.perf_counter()
    program = jax.jit(jax.vmap(lambda k, a: fn(k, *a), in_axes=(0, None)), out_shardings=runs)
    lowered = program.lower(keys, args)
    with _compiling_alone(lowered):
        compiled = lowered.compile()
    return compiled, time.perf_counter() - t


def _cache_dir() -> str | None:
    return jax.config.jax_compilation_cache_dir


@contextlib.contextmanager
def _compiling_alone(lowered):
    """With a persistent compilation cache on, hold a lock per program (a file beside the cache)
    while compiling: worker processes that start the same program together trace it in parallel,
    but one compiles and the others then load it from the cache. Two XLA compiles at once on
    2 cores take about twice as long each (`jaxnav run`'s cold start: 39 s of compiling, 28 s
    with the lock). Without a cache, or without fcntl (Windows), nothing is locked."""
    cache = _cache_dir()
    try:
        import fcntl
    except ImportError:  # pragma: no cover
        fcntl = None
    if not cache or fcntl is None:
        yield
        return
    import hashlib

    name = hashlib.sha256(lowered.as_text().encode()).hexdigest()[:32]
    path = Path(cache) / "jaxnav-locks" / f"{name}.lock"
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def run_batch(fn: Callable, args: tuple, keys: np.ndarray) -> tuple[Any, float]:
    """fn(key, *args) for one batch of keys (padded to :func:`chunk_width` by the caller or
    here), sharded over the devices. Returns the host (NumPy) results, one row per key, the same
    on every process, and the seconds spent compiling (0 when the program was cached)."""
    runs, replicated = _shardings()
    keys = np.asarray(keys)
    n, width = keys.shape[0], chunk_width(keys.shape[0])
    keys = np.concatenate([keys, np.broadcast_to(keys[:1], (width - n,) + keys.shape[1:])])
    k = jax.make_array_from_callback(keys.shape, runs, lambda i: keys[i])
    if jax.process_count() > 1:  # a global array: every process passes the same values
        a = jax.tree.map(lambda v: jax.make_array_from_callback(np.shape(v), replicated,
                                                                lambda i, v=np.asarray(v): v[i]), args)
    else:
        a = jax.tree.map(lambda v: jax.device_put(v, replicated), args)
    treedef = jax.tree.structure((k, a))
    leaves = tuple(jax.tree.leaves((_abstract(k, runs), _abstract(a, replicated))))
    misses = _compiled.cache_info().misses
    compiled, seconds = _compiled(fn, (treedef, leaves))
    compile_s = seconds if _compiled.cache_info().misses > misses else 0.0
    res = compiled(k, a)
    res = multihost_utils.process_allgather(res, tiled=True) if jax.process_count() > 1 else jax.device_get(res)
    return jax.tree.map(lambda r: np.asarray(r)[:n], res), compile_s


def _chunk_task(fn, args, keys):
    t = time.perf_counter()
    res, compile_s = run_batch(fn, args, keys)
    return res, compile_s, time.perf_counter() - t - compile_s


def enable_compile_cache(path) -> None:
    """Keep compiled programs on disk in ``path`` (JAX's persistent compilation cache), so a
    later process running the same program loads it instead of compiling. Programs that took
    under a second to compile are not stored."""
    Path(path).mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def _exit_with(parent: int, every: float = 0.5) -> None:
    """End this process once ``parent`` is gone (its children are re-parented). XLA releases
    the GIL while it computes, so this thread runs even mid-chunk."""
    while os.getppid() == parent:
        time.sleep(every)
    os._exit(1)


def _init_worker(cache_dir: str | None, parent: int | None = None) -> None:
    jax.config.update("jax_enable_x64", True)
    if cache_dir:
        enable_compile_cache(cache_dir)
    if parent is not None:  # a killed parent (SIGKILL, OOM) must not leave workers computing
        threading.Thread(target=_exit_with, args=(parent,), daemon=True, name="jaxnav-parent-watch").start()


class _Pool(ProcessPoolExecutor):
    """A process pool that, left by an exception (Ctrl-C, SIGTERM turned into an exception, an
    error), terminates its workers instead of waiting for their chunks in flight."""

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            return super().__exit__(exc_type, exc, tb)
        for p in list((self._processes or {}).values()):
            p.terminate()
        self.shutdown(wait=False, cancel_futures=True)
        return False


def worker_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` fresh (spawned) processes for :func:`monte_carlo` (``pool=``).
    Reusing one pool over many calls keeps each worker's compiled programs; the workers share
    this process's persistent compilation cache, if one is on (:func:`enable_compile_cache`).
    XLA's CPU backend runs a vmapped filter loop on one core, so separate processes are how one
    machine's cores share a study. The workers end with this process: each watches its parent
    and exits within a second of the parent's death, and leaving the pool's ``with`` block by an
    exception (Ctrl-C) terminates them."""
    return _Pool(workers, multiprocessing.get_context("spawn"), _init_worker,
                 (jax.config.jax_compilation_cache_dir, os.getpid()))


def run_keys(fn: Callable, args: tuple, keys: np.ndarray, *, chunk: int, progress: bool = True, desc: str = "runs",
             workers: int = 1, pool: ProcessPoolExecutor | None = None) -> tuple[Any, Timing]:
    """fn(key, *args) for every raw key of ``keys`` (R, 2), in chunks of ``chunk``; see the module
    doc. Returns the results stacked over the keys (NumPy, leading axis R) and the timing:
    compile_s the compile seconds (the most any one worker spent), run_s the rest of the wall
    time."""
    chunk, workers = positive_int("chunk", chunk), positive_int("workers", workers)
    if jax.numpy.issubdtype(getattr(keys, "dtype", None) or np.float64, jax.dtypes.prng_key):
        raise TypeError("keys must be raw uint32 keys (R, 2) (jax.random.split(PRNGKey(seed), R)); "
                        "for typed keys pass jax.random.key_data(keys)")
    keys = np.asarray(keys)
    total = keys.shape[0]
    chunk = min(chunk, total)
    parts = [keys[s:s + chunk] for s in range(0, total, chunk)]
    # Pad every chunk to the same width: one program for all of them.
    parts = [np.concatenate([p, np.broadcast_to(p[:1], (chunk - len(p),) + p.shape[1:])]) for p in parts]
    sizes = [min(chunk, total - s) for s in range(0, total, chunk)]
    t0 = time.perf_counter()
    collected, compile_s = [], 0.0
    with contextlib.ExitStack() as stack:
        if pool is None and workers > 1 and len(parts) > 1:
            pool = stack.enter_context(worker_pool(min(workers, len(parts))))
        task = functools.partial(_chunk_task, fn, args)
        results = pool.map(task, parts) if pool is not None else map(task, parts)
        bar = stack.enter_context(tqdm(total=total, desc=desc, unit="run", disable=not progress, file=sys.stderr))
        for (res, c_s, _), n in zip(results, sizes):
            collected.append(jax.tree.map(lambda r: r[:n], res))
            compile_s = max(compile_s, c_s) if pool is not None else compile_s + c_s
            bar.update(n)
    out = jax.tree.map(lambda *r: np.concatenate(r), *collected)
    return out, Timing(compile_s, time.perf_counter() - t0 - compile_s)


def run_keys_of(seed: int, runs: int) -> np.ndarray:
    """The R = ``runs`` keys every study splits from ``seed`` (run i of any study, grid point or
    filter uses key i, so comparisons are paired on the same draws)."""
    runs = positive_int("runs", runs)
    return np.asarray(jax.random.split(jax.random.PRNGKey(seed), runs))


def monte_carlo(fn: Callable, args: tuple = (), *, runs: int, chunk: int = 25, seed: int = 0, progress: bool = True,
                desc: str | None = None, workers: int = 1,
                pool: ProcessPoolExecutor | None = None) -> tuple[Any, Timing]:
    """``fn(key, *args)`` over ``runs`` keys split from ``seed``; see the module doc.

    Args:
        fn: one run: (key, *args) -> a pytree of arrays. Hashable by value (a module-level
            function or a frozen dataclass with ``__call__``); with ``workers`` > 1 also
            picklable, as are ``args``.
        args: traced arguments shared by the runs (truth, models, sigma-point rules).
        runs: the number of runs R.
        chunk: runs per vmapped batch (bounds memory).
        seed: the base seed.
        progress: a tqdm bar on stderr.
        desc: the bar's label.
        workers: spread the chunks over this many processes (:func:`worker_pool`).
        pool: a pool to reuse instead.

    Returns:
        (fn's outputs stacked over the runs as NumPy arrays, leading axis R;
        :class:`Timing` (compile_s, run_s)).
    """
    return run_keys(fn, args, run_keys_of(seed, runs), chunk=chunk, progress=progress,
                    desc=desc or f"{runs} runs", workers=workers, pool=pool)
