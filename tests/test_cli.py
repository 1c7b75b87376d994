"""The command line runs its jobs."""

import json
import os

import pytest

from jaxnav.cli import main


def test_cli_demo_small(tmp_path, capsys):
    assert main(["demo", "--runs", "8", "--steps", "200", "--chunk", "4", "--quiet", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "UKF+URTS" in out
    res = json.loads((tmp_path / "results.json").read_text())
    r = res["rmse_theta_rad"]
    # Smoothing uses more data than filtering: it must not be worse on average.
    assert r["UKF+URTS"] < r["UKF"] and r["EKF+RTS"] < r["EKF"]


def test_cli_help(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    assert "run" in capsys.readouterr().out


def test_cli_run_ins_comparison(tmp_path, capsys, monkeypatch):
    """The main job on a short scenario: table, results.json and the figure (the EKF only, to
    keep the suite's time; the UKF runs in test_ins_filters); without --out it writes nothing."""
    args = ["run", "--scenario", "handheld_swing", "--runs", "4", "--chunk", "2", "--workers", "1", "--quiet",
            "--filters", "EKF", "--out", str(tmp_path)]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "EKF" in out and "NEES" in out
    res = json.loads((tmp_path / "results.json").read_text())
    assert set(res["filters"]) == {"EKF"} and res["runs"] == 4
    for s in res["filters"].values():
        assert 0 < s["straight"]["std"] < 0.5 and len(s["mean_error_by_fix"]) == res["fixes_per_run"]
    assert (tmp_path / "ins_errors.png").stat().st_size > 10_000
    assert res["config"]["block"] > 1 and "covariance once per" in out  # the default: block filters
    assert main(args[:-2] + ["--block", "7", "--out", str(tmp_path)]) == 2  # checked before any run
    assert "block=7 IMU steps must divide" in capsys.readouterr().err
    here = tmp_path / "cwd"
    here.mkdir()
    monkeypatch.chdir(here)
    assert main(args[:-2]) == 0 and "EKF" in capsys.readouterr().out
    assert list(here.iterdir()) == []


def test_cli_version_and_one_line_errors(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("jaxnav 0.1.0 (jax ")
    assert main(["run", "--scenario", "nowhere"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "scenario must name a function of jaxnav.sim.scenarios" in err


def test_cli_real_without_data(tmp_path, capsys):
    assert main(["real", "--data", str(tmp_path / "nowhere")]) == 2
    assert "no data at" in capsys.readouterr().err
    assert main(["real", "--no-nhc", "--filters", "EKF", "--data", str(tmp_path / "nowhere")]) == 2


def test_cli_sweep_ins_study(tmp_path, capsys):
    """`jaxnav sweep` on a one-turn meander: α, Q scale (traced) × filter (static). The EKF
    ignores α, so rows that differ only in α agree exactly, while the Q scale changes the
    fit; the summary CSV has one row per point."""
    import csv

    import numpy as np

    out = tmp_path / "sw"
    args = ["sweep", "--param", "alpha=0.5,1", "--param", "q_scale=1,4", "--param", "filter=EKF", "--seeds", "2",
            "--chunk", "2", "--turns", "1", "--quiet", "--out", str(out)]
    assert main(args) == 0
    assert "NEES/21" in capsys.readouterr().out
    res = dict(np.load(out / "results.npz"))
    assert res["filter"].tolist() == ["EKF"] * 4 and res["alpha"].tolist() == [0.5, 0.5, 1.0, 1.0]
    np.testing.assert_array_equal(res["curved_std"][0], res["curved_std"][2])
    assert not np.array_equal(res["nll"][0], res["nll"][1])
    assert np.all((res["straight_mean"] > 0) & (res["straight_mean"] < 0.05))  # cm-level, as the study's
    assert np.all((res["nees"] > 0.2) & (res["nees"] < 5))
    rows = list(csv.reader(open(out / "summary.csv")))
    assert rows[0][:3] == ["alpha", "q_scale", "filter"] and len(rows) == 5
    assert main(["sweep", "--param", "gamma=1", "--out", str(tmp_path / "x")]) == 2
    assert "unknown sweep parameter 'gamma'" in capsys.readouterr().err
    assert main(["sweep", "--param", "grade=HG9999", "--out", str(tmp_path / "x")]) == 2
    assert "grade must be one of" in capsys.readouterr().err


def test_cli_keeps_compiled_programs_on_disk(tmp_path, monkeypatch):
    """A command stores its compiled programs in the cache folder (so the next run loads them),
    and --no-compile-cache turns that off."""
    import os
    import subprocess
    import sys

    from jaxnav.cli import compile_cache_dir

    class Args:
        no_compile_cache = True

    assert compile_cache_dir(Args()) is None
    monkeypatch.delenv("JAXNAV_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    from jaxnav.cli import machine_tag

    folder = compile_cache_dir(object())  # one folder per jax version and CPU feature set
    assert folder.parent == tmp_path / "xdg" / "jaxnav" / "xla" and folder.name == machine_tag()
    assert folder.name.startswith("jax") and len(folder.name.split("-")[-1]) == 12
    cache = tmp_path / "cache"
    env = {**os.environ, "JAXNAV_CACHE_DIR": str(cache), "JAX_PLATFORMS": "cpu"}
    cmd = [sys.executable, "-m", "jaxnav.cli", "demo", "--runs", "2", "--steps", "20", "--quiet"]
    subprocess.run(cmd, env=env, check=True, capture_output=True)
    assert any(cache.iterdir()), "no compiled program was stored"


def test_jaxnav_compiles_with_the_legacy_cpu_emitters_unless_told(monkeypatch):
    from jaxnav.core.xla_defaults import cpu_compile_defaults

    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
    cpu_compile_defaults()
    assert os.environ["XLA_FLAGS"] == "--xla_force_host_platform_device_count=2 --xla_cpu_use_fusion_emitters=false"
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true")  # the user's choice stands
    cpu_compile_defaults()
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_use_fusion_emitters=true"
