"""Parameter sweeps × Monte Carlo seeds, resumable after an interruption.

``sweep(fn, grid, seeds, out)`` evaluates ``fn(params, key)`` at every point of the Cartesian
grid for ``seeds`` PRNG keys, vmapped over chunks of seeds (one compilation: the parameters
are traced arguments, not constants). Every finished chunk is written at once to
``out/chunks/p{point:05d}_s{first_seed:07d}.npz`` (written to a temporary name, then renamed,
so a chunk file is complete or absent); a restarted sweep skips the chunks already on disk,
so an interrupted sweep loses at most the chunk in flight and duplicates nothing.

Layout of ``out`` when done:
- ``grid.json``: the parameter names, the grid values, seeds, chunk, base seed;
- ``results.npz``: for each output name of ``fn``, an array (P, seeds, ...) over the P grid
  points in row-major order of ``grid`` (``np.unravel_index`` maps a point to its values), plus
  one array per parameter, (P,), giving its value at each point.
"""

from __future__ import annotations

import itertools
import json
import os
import sys
from pathlib import Path
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm


def _write_atomic(path: Path, arrays: dict) -> None:
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


def sweep(fn: Callable, grid: dict, seeds: int, out, chunk: int = 64, seed: int = 0,
          progress: bool = True) -> dict:
    """Run ``fn(params, key) -> {name: array}`` over ``grid`` × ``seeds``; see the module doc.

    fn: params is a dict {name: scalar array}; returns a dict of arrays (per run). grid:
    {name: 1-D sequence of values}. seeds: Monte Carlo runs per grid point; run i of every
    point uses key i of ``jax.random.split(PRNGKey(seed), seeds)``, so points are compared on
    the same random draws. out: folder (created; reused to resume). chunk: seeds per vmapped
    batch (bounds memory). Returns the contents of ``results.npz`` as a dict.
    """
    out = Path(out)
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    names = list(grid)
    values = [np.asarray(grid[n], dtype=float).ravel() for n in names]
    meta = {"params": names, "grid": [v.tolist() for v in values], "seeds": seeds, "chunk": chunk, "seed": seed}
    meta_path = out / "grid.json"
    if meta_path.exists() and json.loads(meta_path.read_text()) != meta:
        raise ValueError(f"{out} holds a different sweep ({meta_path}); use a new folder")
    meta_path.write_text(json.dumps(meta, indent=1))
    points = list(itertools.product(*values))
    keys = jax.random.split(jax.random.PRNGKey(seed), seeds)
    starts = list(range(0, seeds, chunk))
    batched = jax.jit(jax.vmap(fn, in_axes=(None, 0)))

    def chunk_path(p, s):
        return out / "chunks" / f"p{p:05d}_s{s:07d}.npz"

    todo = [(p, s) for p in range(len(points)) for s in starts if not chunk_path(p, s).exists()]
    with tqdm(total=len(points) * len(starts), initial=len(points) * len(starts) - len(todo), desc="sweep",
              unit="chunk", disable=not progress, file=sys.stderr) as bar:
        for p, s in todo:
            params = {n: jnp.asarray(v) for n, v in zip(names, points[p])}
            k = keys[s:s + chunk]
            n = k.shape[0]
            if n < chunk:  # pad the last chunk to keep one compiled shape
                k = jnp.concatenate([k, jnp.broadcast_to(k[:1], (chunk - n,) + k.shape[1:])])
            res = jax.device_get(batched(params, k))
            _write_atomic(chunk_path(p, s), {name: np.asarray(a)[:n] for name, a in res.items()})
            bar.update(1)
    results = {}
    for p in range(len(points)):
        parts = [dict(np.load(chunk_path(p, s))) for s in starts]
        for name in parts[0]:
            results.setdefault(name, []).append(np.concatenate([q[name] for q in parts]))
    results = {name: np.stack(v) for name, v in results.items()}
    clash = set(results) & set(names)
    if clash:
        raise ValueError(f"fn's outputs {sorted(clash)} have the names of grid parameters")
    for i, n in enumerate(names):
        results[n] = np.array([pt[i] for pt in points])
    _write_atomic(out / "results.npz", results)
    return results
