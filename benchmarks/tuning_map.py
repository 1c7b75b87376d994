"""A map of the UKF's α × Q scale on the full meander.

    python benchmarks/tuning_map.py [--grid-seeds 4]

A sweep (:mod:`jaxnav.experiments.ins_sweep`, what ``jaxnav sweep`` runs; ``--grid-seeds``
runs per point, the same runs at every point), drawn as a heat map of the curved-segment error
std. Writes ``benchmarks/results/tuning_map/`` (summary.json, sweep/, heatmap.png).
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)
import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from _common import parse_with_out, pyplot, write_results  # noqa: E402
from jaxnav.experiments import ins_sweep  # noqa: E402


def heat_map(seeds: int, out: Path) -> dict:
    grid = {"alpha": [1e-3, 1e-2, 0.1, 0.5, 1.0], "q_scale": [0.01, 0.1, 1.0, 10.0, 100.0]}
    t = time.perf_counter()
    res = ins_sweep.run(grid, seeds, out / "sweep", chunk=seeds)  # the UKF with Q × q_scale
    wall = time.perf_counter() - t
    table = 100 * res["curved_std"].mean(axis=1).reshape(len(grid["alpha"]), len(grid["q_scale"]))
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(6, 4.5))
    im = ax.imshow(table, origin="lower", cmap="viridis")
    ax.set_xticks(range(len(grid["q_scale"])), [f"{q:g}" for q in grid["q_scale"]])
    ax.set_yticks(range(len(grid["alpha"])), [f"{a:g}" for a in grid["alpha"]])
    for (i, j), v in np.ndenumerate(table):
        ax.text(j, i, f"{v:.2f}", ha="center", va="center", color="w", fontsize=8)
    ax.set(xlabel="Q scale (filter / truth)", ylabel="UKF α",
           title=f"curved-segment pre-update error std [cm], meander, {seeds} runs")
    fig.colorbar(im, ax=ax)
    fig.tight_layout()
    fig.savefig(out / "heatmap.png", dpi=120)
    plt.close(fig)
    print(f"α × Q-scale sweep ({wall:.0f} s; chunks already in {out / 'sweep'} are reused), curved std [cm], rows α {grid['alpha']}, columns Q scale {grid['q_scale']}:")
    for a, row in zip(grid["alpha"], table):
        print(f"  α={a:<6g} " + " ".join(f"{v:6.3f}" for v in row))
    return {"grid": grid, "curved_std_cm": table.tolist(), "wall_s": wall}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grid-seeds", type=int, default=4, help="runs per point of the α × Q map")
    args, out = parse_with_out(ap, argv, __file__)
    write_results(out, "summary", data=heat_map(args.grid_seeds, out))


if __name__ == "__main__":
    main()
