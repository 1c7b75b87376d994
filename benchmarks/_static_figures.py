"""paper_static.py's figures: the periodograms and Allan deviations of the simulated records,
and the Allan analysis of the real drive's parked span."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxnav.nav import alignment
from jaxnav.nav import imu as I
from jaxnav.post.allan import allan_deviation, fit_noise
from jaxnav.post.spectrum import psd


def figures(examples: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_p, axp = plt.subplots(2, 2, figsize=(11, 7))
    fig_a, axa = plt.subplots(1, 2, figsize=(11, 4))
    for i, (grade, (acc, gyr, long_acc, long_gyr)) in enumerate(examples.items()):
        for j, (y, unit, name) in enumerate(((acc, "(m/s²)²/Hz", "accelerometers"), (gyr, "(rad/s)²/Hz", "gyros"))):
            f, p = psd(y, 100.0, "periodogram")
            for k, axis in enumerate("xyz"):
                axp[j, i].loglog(f, p[:, k], lw=0.5, label=f"{axis}-axis")
            axp[j, i].set(xlabel="frequency [Hz]", ylabel=f"PSD [{unit}]", title=f"{grade} {name}")
            axp[j, i].legend(fontsize=7)
        for y, kind, ls, scale in ((long_acc, "accel [m/s²]", "-", 1.0), (long_gyr, "gyro [°/h]", "--", 1 / I.DEG_H)):
            ad = allan_deviation(y[:, 0], 100.0)
            axa[i].loglog(ad.tau, ad.adev * scale, ls, label=f"{kind}, x")
            axa[i].fill_between(ad.tau, ad.lo * scale, ad.hi * scale, alpha=0.2)
        axa[i].set(xlabel="cluster time τ [s]", ylabel="Allan deviation", title=f"{grade}, {len(long_acc) / 3.6e5:.0f} h")
        axa[i].legend(fontsize=7)
    fig_p.suptitle("Periodograms of 1000 s static records (Figures 12-13's form)")
    fig_p.tight_layout()
    fig_p.savefig(out / "psd.png", dpi=110)
    fig_a.tight_layout()
    fig_a.savefig(out / "allan.png", dpi=110)
    plt.close("all")


def parked_drive(out: Path) -> dict | None:
    """Allan analysis of the real drive's parked span (None without the data)."""
    from jaxnav.experiments import real_data as R
    import matplotlib.pyplot as plt

    if not R.DATA.exists():
        return None
    imu, fixes = R.load(R.DRIVE)
    speed = np.hypot(fixes.velocity[:, 0], fixes.velocity[:, 1])
    t_move = alignment.motion_start(fixes.t, speed, 0.2)
    still = (imu.t >= fixes.t[0]) & (imu.t <= t_move - 1.0)
    dt = float(np.median(np.diff(imu.t[still])))
    fit = {key: [fit_noise(allan_deviation(y[:, k], 1 / dt), kind).datasheet()[name] for k in range(3)]
           for key, y, kind, name in (("vrw_m_s_rth", imu.accel[still], "accel", "VRW_m_s_rth"),
                                      ("arw_deg_rth", imu.gyro[still], "gyro", "ARW_deg_rth"))}
    fig, ax = plt.subplots(figsize=(6, 4))
    for y, kind, scale in ((imu.accel[still], "accel [m/s²]", 1.0), (imu.gyro[still], "gyro [°/h]", 1 / I.DEG_H)):
        ad = allan_deviation(y, 1 / dt)
        for k, axis in enumerate("xyz"):
            ax.loglog(ad.tau, ad.adev[:, k] * scale, label=f"{kind} {axis}")
    ax.set(xlabel="cluster time τ [s]", ylabel="Allan deviation", title="real drive, parked span (engine idling)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "drive_parked_allan.png", dpi=110)
    plt.close(fig)
    return {"seconds": float(imu.t[still][-1] - imu.t[still][0]), "rate": 1 / dt, "fit": fit,
            "variance_vrw": float(np.sqrt(imu.accel[still].var(0).mean() * dt)),
            "variance_arw": float(np.sqrt(imu.gyro[still].var(0).mean() * dt))}
