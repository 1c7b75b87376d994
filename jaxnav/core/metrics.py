"""Statistics over Monte Carlo runs and real logs that need no model: standard errors, paired
reductions, run-averaged summaries, per-section spreads and coast errors. The processing
pipeline, the studies and the benchmarks share them; the scores that need the INS truth are in
:mod:`jaxnav.experiments.metrics`.
"""

from __future__ import annotations

import math

import numpy as np


def standard_error(values: np.ndarray) -> float:
    """Standard error of the mean of per-run values (R,); NaN for one run."""
    values = np.asarray(values)
    return float(values.std(ddof=1) / math.sqrt(len(values))) if len(values) > 1 else float("nan")


def jackknife_se(stat, runs: int) -> float:
    """Leave-one-run-out jackknife standard error of a statistic pooled over runs: ``stat`` maps
    the indices (runs − 1,) of the runs kept to the value; NaN with fewer than three runs."""
    if runs < 3:
        return float("nan")
    values = np.array([stat(np.delete(np.arange(runs), i)) for i in range(runs)])
    return float(np.sqrt((runs - 1) / runs * np.sum((values - values.mean()) ** 2)))


def paired_reduction(a, b) -> tuple[float, float]:
    """Relative reduction [%] of per-run values b (R,) against a (R,) on the same runs, and its
    standard error: 100 · mean(a − b) / mean(a); NaN with fewer than two runs."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.size < 2:
        return float("nan"), float("nan")
    d = a - b
    return 100 * d.mean() / a.mean(), 100 * standard_error(d) / a.mean()


def summary(values: np.ndarray) -> dict:
    """Run-averaged mean and std over the columns of values (runs, J), with standard errors."""
    if values.shape[1] < 2:  # e.g. no curved fix with long gaps
        return {"mean": float("nan"), "mean_se": float("nan"), "std": float("nan"), "std_se": float("nan")}
    m, s = values.mean(axis=1), values.std(axis=1, ddof=1)
    return {"mean": float(m.mean()), "mean_se": standard_error(m), "std": float(s.mean()), "std_se": standard_error(s)}


def section_std(err: np.ndarray, select: np.ndarray) -> float:
    """√(Σ var) [m] of error vectors err (J, d) over the selected epochs: √(var e_N + var e_E)
    for 2-D errors (the report's hand-held score), the 3-D error's standard deviation for 3-D
    ones (its cart lab's); NaN with fewer than two."""
    e = err[select]
    return float(np.sqrt(e.var(axis=0).sum())) if len(e) > 1 else float("nan")


def coast_scores(ned_fix: np.ndarray, coast: np.ndarray, n_coasts: int, ned_est: np.ndarray) -> dict:
    """Errors [m] of positions ned_est (J, 3) against the fixes ned_fix (J, 3) at the same
    epochs, where coast (J,) numbers each epoch's coast 0…n_coasts−1 (−1: a fix in use): per coast the
    horizontal and vertical error at its end and its largest; their RMS over the coasts; and
    the RMS error at the epochs whose fix the filter used (neither withheld nor the first one
    back after a coast, which scores the coast)."""
    e = ned_est - ned_fix
    hor, ver = np.hypot(e[:, 0], e[:, 1]), np.abs(e[:, 2])
    per = []
    for c in range(n_coasts):
        sel = np.flatnonzero(coast == c)
        per.append({"end_h": float(hor[sel[-1]]), "end_v": float(ver[sel[-1]]), "max_h": float(hor[sel].max()),
                    "max_v": float(ver[sel].max())})
    rms = lambda k: float(np.sqrt(np.mean([p[k] ** 2 for p in per]))) if per else float("nan")  # noqa: E731
    used = (coast < 0) & (np.concatenate([[-1], coast[:-1]]) < 0)
    return {"coasts": per, "rms_max_h": rms("max_h"), "rms_max_v": rms("max_v"), "rms_end_h": rms("end_h"),
            "rms_end_v": rms("end_v"), "used_rms_h": float(np.sqrt(np.mean(hor[used] ** 2))),
            "used_rms_v": float(np.sqrt(np.mean(ver[used] ** 2))), "hor": hor, "ver": ver}


def reductions(res: dict, base: str) -> dict:
    """Per method, the reduction of the position-error std against ``base`` (1 − ratio), from
    the per-run ratios of the 3-D std (root-sum-square over the coordinates), mean ± s.e."""
    names = res["methods"]
    s3 = np.sqrt((res["std"] ** 2).sum(axis=2))  # (runs, methods)
    b = s3[:, names.index(base)]
    out = {}
    for j, m in enumerate(names):
        r = 1.0 - s3[:, j] / b
        out[m] = (float(r.mean()), standard_error(r))
    return out
