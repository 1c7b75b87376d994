"""The figures of ``paper_simulation.py`` (the report's Figures 4-6)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from _common import pyplot
from jaxnav.experiments import metrics


def _plain_log_ticks(ax) -> None:
    """Log y axis labelled with plain numbers (0.2, 0.5, 1, 2, ...), not powers of ten."""
    import matplotlib.ticker as mt

    ax.set_yscale("log")
    fmt = mt.FuncFormatter(lambda v, _: f"{v:g}")
    ax.yaxis.set_major_formatter(fmt)
    ax.yaxis.set_minor_formatter(mt.FuncFormatter(lambda v, _: f"{v:g}" if str(round(v / 10 ** np.floor(np.log10(v))))
                                                  in ("2", "5") else ""))


def _bars(ax, groups, getter, names=("EKF", "UKF")):
    x = np.arange(len(groups))
    for i, name in enumerate(names):
        for j, sec in enumerate(("curved", "straight")):
            vals = [100 * getter(grp)["filters"][name][sec]["std"] for grp in groups]
            errs = [100 * getter(grp)["filters"][name][sec]["std_se"] for grp in groups]
            ax.bar(x + (2 * i + j - 1.5) * 0.2, vals, 0.2, yerr=errs, capsize=2, color=f"C{2 * i + j}",
                   hatch="//" if sec == "straight" else None, label=f"{name}, {sec} sections (± s.e.)")
    return x


def plots(out: Path, fig4, fig5, fig6, baselines, grades, alphas) -> None:
    """fig4.png, fig5.png, fig6.png in ``out``."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
    for ax, r in zip(axes, ("rtk", "total_station")):
        x = _bars(ax, grades, lambda g: fig4[(g, r)])
        ax.set(xticks=x, xticklabels=grades, title=f"Figure 4: {r.replace('_', ' ')} fixes every 1 s",
               xlabel="IMU grade", ylabel="pre-update 3-D error std [cm]")
        _plain_log_ticks(ax)
    axes[0].legend()
    fig.savefig(out / "fig4.png")
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
    gaps = list(fig5)
    x = _bars(ax, gaps, lambda iv: fig5[iv])
    ax.set(xticks=x, xticklabels=[f"{g:g} s" for g in gaps], title="Figure 5: HG1700, RTK fixes, gaps between them",
           xlabel="time between fixes", ylabel="pre-update 3-D error std [cm]")
    _plain_log_ticks(ax)
    ax.legend()
    fig.savefig(out / "fig5.png")
    plt.close(fig)

    # Figure 6: the filters differ by less than the lines' width, so the top row shows the EKF's
    # error and the bottom row each UKF's paired reduction of it (runs on the same data).
    fig, axes = plt.subplots(2, 2, figsize=(12, 6.5), sharex=True, gridspec_kw={"height_ratios": [1, 1.2]}, layout="constrained")
    km = np.asarray(baselines) / 1000
    for col, iv in enumerate((1.0, 5.0)):
        top, bottom = axes[0, col], axes[1, col]
        s = [fig6[(iv, b, "EKF")]["filters"]["EKF"]["curved"] for b in baselines]
        top.errorbar(km, [100 * v["std"] for v in s], [100 * v["std_se"] for v in s], marker="o", capsize=3,
                     color="k", label="EKF (± s.e.)")
        top.set(ylabel="curved error std [cm]", title=f"Figure 6: HG1700, fixes every {iv:g} s")
        top.legend()
        width = 0.08 * (km[-1] - km[0] if km[-1] > km[0] else 1.0)
        for i, al in enumerate(alphas):
            g = [metrics.paired_reduction(fig6[(iv, b, "EKF")]["filters"]["EKF"]["per_run_std"]["curved"],
                                          fig6[(iv, b, al)]["filters"]["UKF"]["per_run_std"]["curved"])
                 for b in baselines]
            offset = (i - (len(alphas) - 1) / 2) * width / len(alphas)
            bottom.errorbar(km + offset, [v[0] for v in g], [v[1] for v in g], marker="osd^v"[i % 5], ls="none",
                            capsize=3, color=f"C{i}", label=f"UKF α={al:g}")
        bottom.axhline(0.0, color="0.4", lw=0.8)
        bottom.set(xlabel="baseline [km]", ylabel="UKF's reduction of the EKF's\ncurved error std [%] (± s.e.)")
        bottom.legend(ncol=2)
    fig.savefig(out / "fig6.png")
    plt.close(fig)
