"""The field study's chain (dual IMU, outages, WCF, end-matching) and its benchmark script."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from jaxnav.experiments import field as F

SCRIPT = Path(__file__).parents[1] / "benchmarks" / "paper_field.py"


def test_outages_lie_on_the_straights_between_used_fixes():
    cfg = F.FieldConfig(test=7, length=160.0, outage=4, filters=("EKF",), settle=30.0)
    st = F.prepare(cfg)
    fixes = np.asarray(F.outage_fixes(st, cfg))
    start, end = fixes[:, 0], fixes[:, 1]
    assert np.all(end - start == 4)
    fix_epoch = np.asarray(st.fix_index)
    curved = np.asarray(st.truth.curved)
    mask = np.asarray(st.step_mask)
    for a, b in zip(start, end):
        assert mask[fix_epoch[a] - 1] and mask[fix_epoch[b] - 1]  # both ends used
        assert not mask[fix_epoch[a + 1:b] - 1].any()  # none inside
        assert not curved[fix_epoch[a]:fix_epoch[b] + 1].any()  # all on a straight
        assert st.truth.t[fix_epoch[a]] >= cfg.settle
    assert mask[fix_epoch[curved[fix_epoch]] - 1].all()  # every fix in the turns is used


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_field")
    p = subprocess.run([sys.executable, str(SCRIPT), "--quick", "--out", str(out)], capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return out, p.stdout


@pytest.mark.slow  # the benchmark script's --quick run, as for the other paper scripts
def test_quick_benchmark_writes_its_results(quick):
    out, stdout = quick
    assert {"test7.json", "paper_field.md", "fig30_test7.png", "threshold.png"} <= {f.name for f in out.iterdir()}
    assert "wall time" in stdout and "| EKF WCF+EM |" in (out / "paper_field.md").read_text()


@pytest.mark.slow
def test_end_matching_removes_most_of_a_6_s_drift_and_the_wcf_limits_are_its_controls(quick):
    res = json.loads((quick[0] / "test7.json").read_text())["outages"]["6"]
    names = res["methods"]
    std = np.asarray(res["std"])  # (runs, methods, 3)
    hor = np.hypot(std[..., 0], std[..., 1])
    # end-matching to the fixes at both ends leaves only the drift's curvature and the fix noise
    assert np.all(hor[:, names.index("EKF IMU1+EM")] < 0.6 * hor[:, names.index("EKF IMU1")])
    sweep = np.asarray(res["sweep"])  # (thresholds, runs, methods, 3)
    th = res["thresholds"]
    # threshold −1 keeps every component: the plain average of the two solutions
    np.testing.assert_allclose(sweep[th.index(-1.0), :, names.index("EKF WCF")], std[:, names.index("EKF mean")], rtol=1e-10)
    kept = np.asarray(res["kept"])
    assert np.all((kept > 0) & (kept < 1))
