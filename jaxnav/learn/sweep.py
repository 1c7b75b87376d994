"""Parameter sweeps × Monte Carlo seeds, resumable after an interruption.

``sweep(fn, grid, seeds, out)`` evaluates ``fn(params, key)`` at every point of the Cartesian
grid for ``seeds`` PRNG keys, vmapped over chunks of seeds (one compilation: the parameters
are traced arguments, not constants). Parameters named in ``static`` reach ``fn`` as plain
Python values instead: what sets an array shape or picks a branch (particle counts, steps
between fixes, an IMU grade's name); each distinct combination of static values compiles once.
Every finished chunk is written at once to
``out/chunks/p{point:05d}_s{first_seed:07d}.npz`` (written to a temporary name, then renamed,
so a chunk file is complete or absent); a restarted sweep skips the chunks already on disk,
so an interrupted sweep loses at most the chunk in flight and duplicates nothing.

Scaling out. Each chunk's seeds are sharded over all devices JAX sees (``jax.devices()``),
with the parameters replicated: several local devices (GPUs, or CPU devices from
``XLA_FLAGS=--xla_force_host_platform_device_count=N``), and, after
``jax.distributed.initialize``, the devices of every process or host (on CPU, first set
``jax.config.update("jax_cpu_collectives_implementation", "gloo")``). Every process runs the
same ``sweep`` call; process 0 decides what is left to do, writes the files, and the others
read the results once they are written, so ``out`` must be on a file system all processes see.
A chunk is padded to a multiple of the device count; each run's values do not depend on how
the batch is split (tested to 1e-12 between 1, 4 devices and 2 processes).

What produced the chunks is recorded and checked: ``grid.json`` holds, beside the grid, a
fingerprint of ``fn`` (:mod:`jaxnav.learn.fingerprint`: its qualified name, a hash of its code
and one of the values it closes over or is bound to) and the caller's ``version`` and
``config``; a rerun into the same folder whose fingerprint, grid, seeds or chunking differ is
refused with a message naming what differs and saying how to start fresh, so two functions'
results are never mixed. A function holding a value that cannot be described is refused
unless ``version`` names the computation. Each chunk file stores its grid point, first seed and the
raw keys it ran; on resume every chunk is verified (readable, its point, seeds, outputs'
names and shapes), and a corrupt or mismatched chunk is reported by path and recomputed.

Layout of ``out`` when done:
- ``grid.json``: the parameter names, the grid values, seeds, chunk, base seed, producer;
- ``results.npz``: for each output name of ``fn``, an array (P, seeds, ...) over the P grid
  points in row-major order of ``grid`` (``np.unravel_index`` maps a point to its values), plus
  one array per parameter, (P,), giving its value at each point (strings for a static
  parameter with string values).
"""

from __future__ import annotations

import itertools
import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import jax
import numpy as np
from jax.experimental import multihost_utils
from tqdm import tqdm  # text bars on stderr (tqdm.auto wants ipywidgets in notebooks)

from ..core.inputs import positive_int
from ..core.montecarlo import run_batch
from .fingerprint import Unfingerprintable, fingerprint


def _write_atomic(path: Path, arrays: dict) -> None:
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


@dataclass(frozen=True)
class _AtPoint:
    """One run of ``fn`` with the static parameters fixed: (key, traced params) -> outputs.
    Hashable by value, so each static combination is one compiled program of the shared runner."""

    fn: Callable
    static: tuple

    def __call__(self, key, params):
        return self.fn({**params, **dict(self.static)}, key)


def _grid_values(name: str, values, static: bool) -> list:
    """The grid's values for ``name`` as a list: floats, or for a static parameter Python
    scalars of one kind (int, float, str or bool)."""
    vals = list(np.asarray(values, dtype=object).ravel()) if not isinstance(values, str) else [values]
    if not vals:
        raise ValueError(f"grid[{name!r}] must hold at least one value")
    if not static:
        try:
            vals = [float(v) for v in vals]
        except (TypeError, ValueError):
            raise ValueError(f"grid[{name!r}] must hold numbers (name it in static= for other values), "
                             f"got {values!r}") from None
        if not np.all(np.isfinite(vals)):
            raise ValueError(f"grid[{name!r}] must hold finite values, got {values!r}")
        return vals
    vals = [v.item() if isinstance(v, np.generic) else v for v in vals]
    kinds = {bool if isinstance(v, bool) else int if isinstance(v, int) else type(v) for v in vals}
    if len(kinds) != 1 or not kinds <= {int, float, str, bool}:
        raise ValueError(f"static grid[{name!r}] must hold values of one kind (int, float, str or bool), got {values!r}")
    if kinds == {float} and not np.all(np.isfinite(vals)):
        raise ValueError(f"grid[{name!r}] must hold finite values, got {values!r}")
    return vals


def _producer(fn: Callable, version, config) -> dict:
    """What made the chunks, as JSON: fn's fingerprint (:func:`~jaxnav.learn.fingerprint.fingerprint`:
    its name, a hash of its code and one of the values it closes over or is bound to), the
    caller's version and config. A function that cannot be fingerprinted needs ``version``."""
    try:
        fp = fingerprint(fn)
    except Unfingerprintable as e:
        if version is None:
            raise ValueError(f"sweep cannot tell what fn computes: {e}; pass version= (a string that changes whenever "
                             "what fn computes does)") from None
        fp = {"function": getattr(fn, "__qualname__", type(fn).__qualname__), "code": "not fingerprinted",
              "values": "not fingerprinted"}
    return json.loads(json.dumps({**fp, "version": version, "config": config}, default=repr))


# What each recorded field means, for the message that refuses a different sweep.
_FIELDS = {"producer.function": "fn's name", "producer.code": "fn's code (or the code it calls in its own package)",
           "producer.values": "the values fn closes over or is bound to (closure variables, partial arguments, "
           "a callable instance's fields, globals it reads)", "producer.version": "version=",
           "producer.config": "config="}


def _differences(old: dict, new: dict) -> list[str]:
    """The recorded fields that differ between two grid.json records, named for a person."""
    out = []
    for k in sorted(set(old) | set(new)):
        if old.get(k) == new.get(k):
            continue
        if k == "producer" and isinstance(old.get(k), dict) and isinstance(new.get(k), dict):
            out += [_FIELDS.get(f"producer.{f}", f"producer.{f}") for f in sorted(set(old[k]) | set(new[k]))
                    if old[k].get(f) != new[k].get(f)]
        else:
            out.append(k)
    return out


_MARK = ("__point__", "__start__", "__keys__")


def _load_chunk(path: Path, point: int, start: int, keys: np.ndarray) -> dict | None:
    """The chunk's outputs if ``path`` holds the chunk of (point, start) run with ``keys``;
    None if it is absent; None with a message on stderr if it is corrupt or someone else's
    (the caller recomputes it)."""
    if not path.exists():
        return None
    try:
        with np.load(path) as z:
            data = {k: z[k] for k in z.files}
        if any(k not in data for k in _MARK):
            problem = "no record of its grid point and seeds"
        elif int(data["__point__"]) != point or int(data["__start__"]) != start:
            problem = (f"it holds grid point {int(data['__point__'])}, seed {int(data['__start__'])}, not "
                       f"{point}, {start}")
        elif not np.array_equal(data["__keys__"], keys):
            problem = "its seeds differ from this sweep's"
        elif any(v.shape[:1] != (len(keys),) for k, v in data.items() if k not in _MARK):
            problem = f"its outputs do not have {len(keys)} runs each"
        else:
            return {k: v for k, v in data.items() if k not in _MARK}
    except Exception as e:  # truncated or not an npz: BadZipFile, EOFError, OSError, ValueError
        problem = f"unreadable ({type(e).__name__}: {e})"
    print(f"jaxnav.sweep: recomputing {path}: {problem}", file=sys.stderr)
    path.unlink()
    return None


def sweep(fn: Callable, grid: dict, seeds: int, out, chunk: int = 64, seed: int = 0,
          progress: bool = True, static=(), version: str | None = None, config: dict | None = None) -> dict:
    """Run ``fn(params, key) -> {name: array}`` over ``grid`` × ``seeds``; see the module doc.

    fn: params is a dict {name: value}, a scalar array for a traced parameter and the plain
    value for a static one; returns a dict of arrays (per run). grid: {name: 1-D sequence of
    values}. static: names of grid parameters passed as Python values (one compilation per
    combination of their values). seeds: Monte Carlo runs per grid point; run i of every
    point uses key i of ``jax.random.split(PRNGKey(seed), seeds)``, so points are compared on
    the same random draws. out: folder (created; reused to resume). chunk: seeds per vmapped
    batch (bounds memory). version, config: what else identifies the computation (a string,
    and JSON-able settings such as a base configuration), recorded in ``grid.json`` and
    compared on resume together with fn's qualified name. Returns the contents of
    ``results.npz`` as a dict.
    """
    seeds, chunk = positive_int("seeds", seeds), positive_int("chunk", chunk)
    if not isinstance(grid, dict) or not grid:
        raise ValueError(f"grid must be a non-empty dict {{name: values}}, got {grid!r}")
    names = list(grid)
    static = [static] if isinstance(static, str) else list(static)
    unknown = [n for n in static if n not in grid]
    if unknown:
        raise ValueError(f"static names {unknown} are not grid parameters {names}")
    values = [_grid_values(n, grid[n], n in static) for n in names]
    out = Path(out)
    lead = jax.process_index() == 0
    meta = {"params": names, "grid": values, "seeds": seeds, "chunk": chunk, "seed": seed,
            "producer": _producer(fn, version, config)}
    if static:
        meta["static"] = [n for n in names if n in static]
    meta_path = out / "grid.json"
    points = list(itertools.product(*values))
    keys = np.asarray(jax.random.split(jax.random.PRNGKey(seed), seeds))
    starts = list(range(0, seeds, chunk))

    def evaluate(point, keys):
        run = _AtPoint(fn, tuple((n, v) for n, v in zip(names, point) if n in static))
        traced = {n: np.asarray(v) for n, v in zip(names, point) if n not in static}
        # Pad to a full chunk, so the last chunk reuses the program of the others.
        padded = np.concatenate([keys, np.broadcast_to(keys[:1], (chunk - len(keys),) + keys.shape[1:])])
        res, _ = run_batch(run, (traced,), padded)
        return {name: a[: len(keys)] for name, a in res.items()}

    def chunk_path(p, s):
        return out / "chunks" / f"p{p:05d}_s{s:07d}.npz"

    if meta_path.exists():  # every process sees it
        try:
            old = json.loads(meta_path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ValueError(f"{meta_path} is unreadable ({e}); to start fresh, delete {out} or use a new folder") \
                from None
        if old != meta:
            raise ValueError(f"{out} holds a different sweep (it differs in {'; '.join(_differences(old, meta))}: see "
                             f"{meta_path}); to start fresh, delete {out} or use a new folder")
    todo = np.zeros(len(points) * len(starts), bool)
    done = {}
    if lead:
        (out / "chunks").mkdir(parents=True, exist_ok=True)
        meta_path.write_text(json.dumps(meta, indent=1))
        for p in range(len(points)):
            for s in starts:
                res = _load_chunk(chunk_path(p, s), p, s, keys[s:s + chunk])
                if res is not None:
                    done[p, s] = res
        todo = np.array([(p, s) not in done for p in range(len(points)) for s in starts])
    if jax.process_count() > 1:  # process 0's view of the disk decides for all
        todo = np.asarray(multihost_utils.broadcast_one_to_all(todo))
    tasks = [(p, s) for i, (p, s) in enumerate(itertools.product(range(len(points)), starts)) if todo[i]]
    with tqdm(total=todo.size, initial=todo.size - len(tasks), desc="sweep", unit="chunk",
              disable=not (progress and lead), file=sys.stderr) as bar:
        for p, s in tasks:
            res = evaluate(points[p], keys[s:s + chunk])
            if lead:
                _write_atomic(chunk_path(p, s), {**res, "__point__": p, "__start__": s, "__keys__": keys[s:s + chunk]})
                done[p, s] = res
            bar.update(1)
    if lead:
        results = {}
        first = done[0, 0]
        for (p, s), part in done.items():
            shapes = {k: v.shape[1:] for k, v in part.items()}
            if shapes != {k: v.shape[1:] for k, v in first.items()}:
                raise ValueError(f"{chunk_path(p, s)} has outputs {shapes}, but {chunk_path(0, 0)} has "
                                 f"{ {k: v.shape[1:] for k, v in first.items()} }: fn's outputs changed; to start "
                                 f"fresh, delete {out} or use a new folder")
        for p in range(len(points)):
            parts = [done[p, s] for s in starts]
            for name in parts[0]:
                results.setdefault(name, []).append(np.concatenate([q[name] for q in parts]))
        results = {name: np.stack(v) for name, v in results.items()}
        clash = set(results) & set(names)
        if clash:
            raise ValueError(f"fn's outputs {sorted(clash)} have the names of grid parameters")
        for i, n in enumerate(names):
            results[n] = np.array([pt[i] for pt in points])
        _write_atomic(out / "results.npz", results)
    if jax.process_count() > 1:
        multihost_utils.sync_global_devices(f"jaxnav.sweep {out}")
    return dict(np.load(out / "results.npz"))
