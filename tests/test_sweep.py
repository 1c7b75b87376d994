"""Sweeps: layout, one compile over the grid, exact resumption after a SIGKILL, and the same
results sharded over 4 CPU devices and over 2 processes joined by jax.distributed."""

import json
import os
import socket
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


def test_sweep_rejects_bad_arguments(tmp_path):
    import pytest

    from jaxnav.learn import sweep

    fn = sweep_job.make_fn()
    for kwargs, match in [({"seeds": 0}, "seeds must be a positive integer"), ({"chunk": 2.5}, "chunk must"),
                          ({"grid": {}}, "grid must be a non-empty dict"),
                          ({"grid": {"alpha": [0.1, float("nan")]}}, r"grid\['alpha'\] must hold finite")]:
        args = {"grid": sweep_job.GRID, "seeds": 4, "chunk": 2, **kwargs}
        with pytest.raises(ValueError, match=match):
            sweep(fn, args["grid"], args["seeds"], tmp_path, chunk=args["chunk"], progress=False)
    assert not (tmp_path / "grid.json").exists()  # nothing written for a rejected call


def test_sweep_static_parameters_compile_once_per_combination(tmp_path):
    """Particle counts (an array shape) and a named noise level (a branch) are static: fn gets
    them as Python values, traces once per combination, and every point equals fn run alone."""
    import jax
    import jax.numpy as jnp
    import pytest

    import jaxnav as jn
    from jaxnav.learn import sweep

    traced = []

    def fn(params, key):
        n, level = params["particles"], params["noise"]
        assert type(n) is int and type(level) is str
        traced.append((n, level))
        r = {"low": 0.05, "high": 0.5}[level]
        model = jn.GaussianSSM(f=lambda x: 0.9 * x, h=lambda x: x, Q=params["q_scale"] * 0.1 * jnp.eye(1),
                               R=r * jnp.eye(1))
        kd, kf = jax.random.split(key)
        ys = jnp.cumsum(jax.random.normal(kd, (20, 1)), axis=0) * 0.3
        res = jn.bootstrap_pf(model, jn.Gaussian(jnp.zeros(1), jnp.eye(1)), ys, key=kf, num_particles=n)
        return {"ll": res.log_likelihood, "mean": res.mean[:, 0]}

    grid = {"particles": [16, 64], "noise": ["low", "high"], "q_scale": [0.5, 2.0]}
    res = sweep(fn, grid, 4, tmp_path, chunk=2, static=("particles", "noise"), progress=False)
    assert sorted(traced) == [(16, "high"), (16, "low"), (64, "high"), (64, "low")]
    assert res["ll"].shape == (8, 4) and res["mean"].shape == (8, 4, 20)
    assert res["particles"].tolist() == [16] * 4 + [64] * 4
    assert res["noise"].tolist() == ["low", "low", "high", "high"] * 2 and res["q_scale"].tolist() == [0.5, 2.0] * 4
    meta = json.loads((tmp_path / "grid.json").read_text())
    assert meta["static"] == ["particles", "noise"] and meta["grid"][1] == ["low", "high"]
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    for i in (0, 5):  # (16, low, 0.5) and (64, low, 2.0)
        p = {"particles": int(res["particles"][i]), "noise": str(res["noise"][i]), "q_scale": jnp.float64(res["q_scale"][i])}
        alone = jax.jit(jax.vmap(lambda k: fn(p, k)))(keys)
        np.testing.assert_allclose(res["ll"][i], alone["ll"], rtol=1e-12)
    assert not np.allclose(res["ll"][0], res["ll"][4])  # more particles, other estimates
    # Restarting finds every chunk on disk: nothing is traced again.
    traced.clear()
    again = sweep(fn, grid, 4, tmp_path, chunk=2, static=("particles", "noise"), progress=False)
    assert traced == [] and np.array_equal(again["ll"], res["ll"])
    for kwargs, match in [({"static": ()}, r"grid\['noise'\] must hold numbers"),
                          ({"static": ("particles", "noise", "beta")}, r"static names \['beta'\] are not grid"),
                          ({"grid": {**grid, "noise": ["low", 1]}}, r"static grid\['noise'\] must hold values of one kind")]:
        args = {"grid": grid, "static": ("particles", "noise"), **kwargs}
        with pytest.raises(ValueError, match=match):
            sweep(fn, args["grid"], 4, tmp_path / "bad", chunk=2, static=args["static"], progress=False)


def test_sweep_killed_and_restarted_gives_identical_results(tmp_path):
    full = sweep_job.run(tmp_path / "full")
    out = tmp_path / "killed"
    # The job SIGKILLs itself inside the 7th batched evaluation: 6 of 24 chunks are on disk.
    p = subprocess.run([sys.executable, str(Path(sweep_job.__file__)), str(out), "--die-after", "13"],
                       cwd=Path(__file__).parent, capture_output=True, timeout=300)
    assert p.returncode == -9, p.stderr.decode()[-2000:]
    done = sorted((out / "chunks").glob("*.npz"))
    assert 0 < len(done) < 24 and not (out / "results.npz").exists()
    assert not list((out / "chunks").glob("*.tmp*"))  # no half-written chunk
    resumed = sweep_job.run(out)
    for name in ("nll", "rmse"):
        assert np.array_equal(resumed[name], full[name])


def _job(out, *args, devices=1):
    env = {**os.environ, "XLA_FLAGS": f"--xla_force_host_platform_device_count={devices}"}
    return subprocess.Popen([sys.executable, str(Path(sweep_job.__file__)), str(out), *args], env=env,
                            cwd=Path(__file__).parent, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def _finish(procs):
    logs = [p.communicate(timeout=300)[0].decode() for p in procs]
    for p, log in zip(procs, logs):
        assert p.returncode == 0, log[-3000:]
    return logs


def test_sharded_and_distributed_sweeps_match_single_device(tmp_path):
    single = sweep_job.run(tmp_path / "single")
    with socket.socket() as s:  # a free port for the coordinator
        s.bind(("localhost", 0))
        port = str(s.getsockname()[1])
    # 2 processes × 2 devices each, on their own: beside other jobs on a loaded 2-core machine one
    # process could reach the collectives' rendezvous past gloo's fixed 30 s wait for the other.
    dist = [_job(tmp_path / "dist", "--process", str(i), "--processes", "2", "--port", port, "--chunk", "4", devices=2)
            for i in range(2)]
    dist_logs = _finish(dist)
    # 4 local devices, chunks of 4 and of 2 (padded to 4).
    logs = _finish([_job(tmp_path / "sharded", "--chunk", "4", devices=4), _job(tmp_path / "padded", devices=4)])
    assert "devices 4 processes 1" in logs[0] and "devices 4 processes 2" in dist_logs[0] + dist_logs[1]
    for name in ("sharded", "padded", "dist"):
        res = dict(np.load(tmp_path / name / "results.npz"))
        for out in ("nll", "rmse"):
            assert np.allclose(res[out], single[out], rtol=1e-12, atol=0), (name, out)
