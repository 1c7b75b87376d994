"""A one-page picture of a processed log (:func:`summary_figure`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..nav import earth


def summary_figure(processed, path) -> None:
    """Write a PNG: left, the track (east/north from the first fix) of the smoother (else the
    filter) over the fixes, the withheld ones marked; right, against time, the horizontal and
    vertical 1σ of the filter and the smoother, with the error at the withheld fixes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lay = processed.layout
    best = processed.smoother or processed.filter
    lat0, lon0, h0 = (float(v) for v in np.asarray(lay.model.origin))
    ned = np.asarray(earth.ned_offset(lat0, h0, best.lat - lat0, best.lon - lon0, best.h - h0))
    fix = lay.ned_fix
    w = lay.withheld
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 5.5), layout="constrained")
    ax.plot(fix[:, 1], fix[:, 0], ".", ms=2, color="0.55", label="fixes")
    ax.plot(np.where(w, fix[:, 1], np.nan), np.where(w, fix[:, 0], np.nan), lw=5, color="C3", alpha=0.3,
            label="fixes withheld (outages)")
    ax.plot(ned[:, 1], ned[:, 0], lw=0.9, color="C0", label=f"{best.kind} ({best.point})")
    ax.set(xlabel="east [m]", ylabel="north [m]", aspect="equal", title="track")
    ax.legend(loc="best")
    t = best.t - lay.t[0]
    for j, sol in enumerate(s for s in (processed.filter, processed.smoother) if s is not None):
        sig = sol.position_sigma
        bx.plot(t, np.hypot(sig[:, 0], sig[:, 1]), color=f"C{j}", lw=1, label=f"{sol.kind}: horizontal 1σ")
        bx.plot(t, sig[:, 2], color=f"C{j}", lw=1, ls="--", label=f"{sol.kind}: vertical 1σ")
        if w.any():
            ned_s = np.asarray(earth.ned_offset(lat0, h0, sol.lat - lat0, sol.lon - lon0, sol.h - h0))
            e = ned_s[w[1:]] - fix[1:][w[1:]]
            bx.plot(t[w[1:]], np.hypot(e[:, 0], e[:, 1]), ".", ms=3, color=f"C{j}",
                    label=f"{sol.kind}: horizontal error at withheld fixes")
    for a, b in lay.coasts:
        bx.axvspan(a - lay.t[0], b - lay.t[0], color="C3", alpha=0.1, lw=0)
    bx.set(xlabel="time since the first fix [s]", ylabel="[m]", yscale="log", title="uncertainty and outage errors")
    bx.legend(loc="upper right", fontsize=8)
    fig.savefig(Path(path), dpi=110)
    plt.close(fig)
