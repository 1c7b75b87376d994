"""Bad input to the command line, sweeps and tuning, and worker processes that end with their
parent: one-line errors with exit code 2, sweeps that never mix results of different
computations, no orphaned workers."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from jaxnav.cli import main
from jaxnav.learn import sweep, tune


@pytest.mark.parametrize("argv, msg", [
    (["run", "--runs", "0"], "--runs: must be a positive integer, got 0"),
    (["run", "--runs", "-1"], "--runs: must be a positive integer, got -1"),
    (["run", "--chunk", "0"], "--chunk: must be a positive integer"),
    (["run", "--workers", "0"], "--workers: must be a positive integer"),
    (["run", "--interval", "0"], "--interval: must be a finite number > 0"),
    (["run", "--interval", "-1"], "--interval: must be a finite number > 0"),
    (["run", "--alpha", "0"], "--alpha: must be a finite number > 0"),
    (["run", "--alpha", "nan"], "--alpha: must be a finite number > 0"),
    (["run", "--baseline", "-5"], "--baseline: must be a finite number >= 0"),
    (["demo", "--steps", "0"], "--steps: must be a positive integer"),
    (["demo", "--runs", "0"], "--runs: must be a positive integer"),
    (["sweep", "--turns", "-1", "--out", "x"], "--turns: must be a positive integer"),
    (["sweep", "--seeds", "0", "--out", "x"], "--seeds: must be a positive integer"),
    (["process", "--imu", "a.csv", "--gnss", "b.pos"], "the following arguments are required: --out"),
    (["nowhere"], "invalid choice: 'nowhere'"),
])
def test_cli_options_out_of_range_exit_2_with_one_line(argv, msg, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv + ["--no-compile-cache"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert msg in err and "--help" in err  # argparse's error, pointing at --help
    assert len(err.strip().splitlines()) == 1  # not the usage block


def test_process_missing_file_exit_2_with_one_line(tmp_path, capsys):
    assert main(["process", "--imu", str(tmp_path / "none.csv"), "--gnss", str(tmp_path / "none.pos"),
                 "--out", str(tmp_path / "out"), "--quiet", "--no-compile-cache"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "none.csv" in err[0]
    assert not (tmp_path / "out").exists()  # nothing written for a run that never started


def test_settings_the_study_refuses_exit_2_with_one_line(capsys):
    assert main(["run", "--scenario", "nope", "--runs", "2", "--quiet", "--no-compile-cache"]) == 2
    err = capsys.readouterr().err
    assert "scenario must name a function of jaxnav.sim.scenarios, got 'nope'" in err
    assert len(err.strip().splitlines()) == 1
    from jaxnav.experiments import ins_study

    with pytest.raises(ValueError, match=r"interval=1000000000.0 s must lie between the IMU step \(0.02 s\) and "
                                         r"the scenario's length"):
        ins_study.prepare(ins_study.StudyConfig(interval=1e9, scenario_kwargs={"turns": 1}))


def quadratic(params, key):
    return {"loss": (params["a"] - 1.0) ** 2 + jax.random.normal(key)}


def cubic(params, key):
    return {"loss": (params["a"] - 1.0) ** 3 + jax.random.normal(key)}


def test_sweep_refuses_a_different_computation_in_the_same_folder(tmp_path):
    grid = {"a": [0.0, 2.0]}
    first = sweep(quadratic, grid, 4, tmp_path, chunk=2, progress=False)
    for kw, differ in (({"fn": cubic}, "fn's name"), ({"version": "2"}, "version="), ({"config": {"x": 1}}, "config="),
                       ({"seeds": 6}, "seeds"), ({"chunk": 4}, "chunk"), ({"grid": {"a": [0.0, 3.0]}}, "grid")):
        args = {"fn": quadratic, "grid": grid, "seeds": 4, "chunk": 2, **kw}
        with pytest.raises(ValueError, match=f"holds a different sweep .*differs in .*{differ}.*to start fresh"):
            sweep(args.pop("fn"), args.pop("grid"), args.pop("seeds"), tmp_path, progress=False, **args)
    meta = json.loads((tmp_path / "grid.json").read_text())
    assert meta["producer"]["function"].endswith("test_bad_input_cli_sweep.quadratic")
    again = sweep(quadratic, grid, 4, tmp_path, chunk=2, progress=False)  # the same sweep resumes
    np.testing.assert_array_equal(again["loss"], first["loss"])


def test_sweep_recomputes_corrupt_or_misplaced_chunks(tmp_path, capsys):
    grid = {"a": [0.0, 2.0]}
    first = sweep(quadratic, grid, 4, tmp_path, chunk=2, progress=False)
    chunks = tmp_path / "chunks"
    (chunks / "p00000_s0000000.npz").write_bytes(b"PK\x03\x04 truncated")  # a cut-off write
    (chunks / "p00001_s0000002.npz").write_bytes((chunks / "p00000_s0000002.npz").read_bytes())  # copied over
    np.savez(chunks / "p00001_s0000000.npz", loss=np.zeros(2))  # a chunk without its record
    capsys.readouterr()
    again = sweep(quadratic, grid, 4, tmp_path, chunk=2, progress=False)
    err = capsys.readouterr().err
    assert "p00000_s0000000.npz: unreadable" in err
    assert "p00001_s0000002.npz: it holds grid point 0, seed 2, not 1, 2" in err
    assert "p00001_s0000000.npz: no record of its grid point" in err
    np.testing.assert_array_equal(again["loss"], first["loss"])
    (tmp_path / "grid.json").write_text('{"params": ["a"')  # truncated
    with pytest.raises(ValueError, match="grid.json is unreadable.*to start fresh"):
        sweep(quadratic, grid, 4, tmp_path, chunk=2, progress=False)


def test_cli_sweep_records_its_base_configuration():
    """`jaxnav sweep` rerun with a different --turns into the same folder used to reuse the old
    chunks: the same closure computes both, so its base configuration is part of the fingerprint."""
    import dataclasses

    from jaxnav.experiments import ins_study, ins_sweep
    from jaxnav.learn.sweep import _producer

    one, two = (ins_study.StudyConfig(scenario_kwargs={"turns": n}) for n in (1, 2))
    p1 = _producer(ins_sweep.make_fn(one), None, dataclasses.asdict(one))
    p2 = _producer(ins_sweep.make_fn(two), None, dataclasses.asdict(two))
    assert p1["function"] == p2["function"] and p1 != p2


def test_tune_runs_line_search_optimizers():
    """The documented "any optax optimizer": L-BFGS needs value, grad and value_fn."""
    res = tune(lambda p: jnp.sum((p["a"] - 3.0) ** 2) + (p["b"] + 1.0) ** 2, {"a": jnp.zeros(2), "b": 0.0},
               optax.lbfgs(), steps=8, progress=False)
    np.testing.assert_allclose(res.params["a"], 3.0, atol=1e-5)
    assert res.best_loss < 1e-8


WORKER_SCRIPT = """
import sys, time
from jaxnav.core.montecarlo import worker_pool
with worker_pool(1) as pool:
    pid = pool.submit(__import__("os").getpid).result()
    print(pid, flush=True)
    pool.submit(time.sleep, 600)
    time.sleep(600)
"""


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie waiting to be reaped has ended
        return f.read().split()[2] != "Z"


def test_workers_end_when_their_parent_is_killed(tmp_path):
    parent = subprocess.Popen([sys.executable, "-c", WORKER_SCRIPT], stdout=subprocess.PIPE, text=True,
                              cwd=Path(__file__).parent)
    try:
        worker = int(parent.stdout.readline())
        assert alive(worker)
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        deadline = time.time() + 10
        while alive(worker) and time.time() < deadline:
            time.sleep(0.2)
        assert not alive(worker), "the worker outlived its killed parent"
    finally:
        parent.kill()
