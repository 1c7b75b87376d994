"""Sweeps: layout, one compile over the grid, and exact resumption after a SIGKILL."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

import sweep_job


def test_sweep_layout_and_values(tmp_path):
    res = sweep_job.run(tmp_path)
    P = len(sweep_job.GRID["alpha"]) * len(sweep_job.GRID["q_scale"])
    assert res["nll"].shape == (P, sweep_job.SEEDS) and np.all(np.isfinite(res["nll"]))
    assert list(res["alpha"]) == [0.1, 0.1, 0.5, 0.5, 1.0, 1.0] and list(res["q_scale"]) == [0.5, 2.0] * 3
    meta = json.loads((tmp_path / "grid.json").read_text())
    assert meta["params"] == ["alpha", "q_scale"] and meta["seeds"] == sweep_job.SEEDS
    on_disk = dict(np.load(tmp_path / "results.npz"))
    assert np.array_equal(on_disk["rmse"], res["rmse"])
    # Every point sees the same seeds: the Q scale changes the fit, not the data.
    assert not np.allclose(res["nll"][0], res["nll"][1])


def test_sweep_killed_and_restarted_gives_identical_results(tmp_path):
    full = sweep_job.run(tmp_path / "full")
    out = tmp_path / "killed"
    # The job SIGKILLs itself inside the 7th batched evaluation: 6 of 24 chunks are on disk.
    p = subprocess.run([sys.executable, str(Path(sweep_job.__file__)), str(out), "13"], cwd=Path(__file__).parent,
                       capture_output=True, timeout=300)
    assert p.returncode == -9, p.stderr.decode()[-2000:]
    done = sorted((out / "chunks").glob("*.npz"))
    assert 0 < len(done) < 24 and not (out / "results.npz").exists()
    assert not list((out / "chunks").glob("*.tmp*"))  # no half-written chunk
    resumed = sweep_job.run(out)
    for name in ("nll", "rmse"):
        assert np.array_equal(resumed[name], full[name])
