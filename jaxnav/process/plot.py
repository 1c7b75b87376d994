"""A one-page picture of a processed log (:func:`summary_figure`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..nav import earth


def _ned(sol, origin) -> np.ndarray:
    lat0, lon0, h0 = origin
    return np.asarray(earth.ned_offset(lat0, h0, sol.lat - lat0, sol.lon - lon0, sol.h - h0))


def envelope(t: np.ndarray, sigma: np.ndarray, is_fix: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A σ that grows between fixes and drops at each, as its envelope: per interval from one fix
    epoch to the next, the interval's end time, its largest and its smallest σ (a filter at 10 Hz
    with 1 Hz fixes draws a saw-tooth otherwise). t, sigma, is_fix (N,); returns three (K,)."""
    edges = np.flatnonzero(is_fix)
    if edges.size < 2:
        return t, sigma, sigma
    cuts = np.concatenate([[0], edges[1:], [len(t)]])
    parts = [(t[min(b, len(t)) - 1], sigma[a:b].max(), sigma[a:b].min()) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]
    return tuple(np.array(v) for v in zip(*parts))


def summary_figure(processed, path) -> None:
    """Write a PNG: left, the track (east/north from the first fix) of the smoother (else the
    filter) over the fixes, the outages' stretch of the track shaded and the withheld fixes
    marked; right, against time, the horizontal and vertical 1σ of the filter and the smoother
    (as envelopes between fixes), with the error at the withheld fixes. Legends sit below the
    axes, off the data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lay = processed.layout
    best = processed.smoother or processed.filter
    origin = tuple(float(v) for v in np.asarray(lay.model.origin))
    ned = _ned(best, origin)
    fix, w, is_fix = lay.ned_fix, lay.withheld, lay.is_fix
    t = best.t - lay.t[0]
    in_outage = np.zeros(len(t), bool)
    for a, b in lay.coasts:
        in_outage |= (best.t > a) & (best.t <= b)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 6.2), layout="constrained")
    used = is_fix & ~w
    ax.plot(fix[used, 1], fix[used, 0], ".", ms=3, color="0.55", label="fixes in use")
    ax.plot(ned[:, 1], ned[:, 0], lw=0.9, color="C0", label=f"{best.kind} ({best.point})")
    if in_outage.any():
        ax.plot(np.where(in_outage, ned[:, 1], np.nan), np.where(in_outage, ned[:, 0], np.nan), lw=6, color="C3",
                alpha=0.25, solid_capstyle="butt", label="track in the outages")
        ax.plot(fix[w, 1], fix[w, 0], "x", ms=4, color="C3", label="fixes withheld")
    ax.set(xlabel="east [m]", ylabel="north [m]", aspect="equal", title="track")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=4, fontsize=8, frameon=False)
    sol_fix = is_fix[1:]
    for j, sol in enumerate(s for s in (processed.filter, processed.smoother) if s is not None):
        sig = sol.position_sigma
        for values, ls, what in ((np.hypot(sig[:, 0], sig[:, 1]), "-", "horizontal"), (sig[:, 2], "--", "vertical")):
            te, hi, lo = envelope(sol.t - lay.t[0], values, sol_fix)
            bx.plot(te, hi, color=f"C{j}", lw=1, ls=ls, label=f"{sol.kind}: {what} 1σ")
            if what == "horizontal" and np.any(hi > lo):
                bx.fill_between(te, lo, hi, color=f"C{j}", alpha=0.15, lw=0, step=None)
        if w.any():
            e = _ned(sol, origin)[w[1:]] - fix[1:][w[1:]]
            bx.plot(sol.t[w[1:]] - lay.t[0], np.hypot(e[:, 0], e[:, 1]), ".", ms=3, color=f"C{j}",
                    label=f"{sol.kind}: horizontal error at withheld fixes")
    for a, b in lay.coasts:
        bx.axvspan(a - lay.t[0], b - lay.t[0], color="C3", alpha=0.1, lw=0)
    bx.set(xlabel="time since the first fix [s]", ylabel="[m]", yscale="log",
           title="uncertainty (envelope between fixes; band: its range) and outage errors (outages shaded)")
    bx.title.set_fontsize(9)
    bx.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, fontsize=8, frameon=False)
    fig.savefig(Path(path), dpi=110)
    plt.close(fig)
