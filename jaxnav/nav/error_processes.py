"""Time-correlated IMU errors: bias instability, Gauss-Markov drift, rate random walk, lines.

:func:`jaxnav.nav.imu.corrupt` draws constants plus white noise (eq 34), so a static record
made with it has a flat spectrum and an Allan deviation that falls as 1/√τ for ever. Real
records do not (report §4.1, Figures 12-13): their spectra rise at low frequencies, the
HG1700's accelerometers show lines at 0.02 and 0.04 Hz, and the HG1900's systematic errors
are "less stable" (§4.5.3). This module draws those terms as additive bias sequences
(``drift``, (T, 3) per triad) that :func:`~jaxnav.nav.imu.corrupt` adds to the constant bias:

- bias instability B (flicker, PSD ∝ 1/f, an Allan floor of √(2 ln 2/π) B = 0.664 B), by
  Gauss-Markov processes with correlation times log-spaced over ``flicker_band``, two per
  decade, each of variance B² ln(√10)/π: their spectra then sum to B²/(2πf) inside the band
  (its Allan deviation is within 2 % of the floor from 3× its lower end to a third of its
  upper end);
- a first-order Gauss-Markov drift of σ ``gm_sigma`` and correlation time ``gm_time``;
- a rate random walk of density ``rrw`` [unit/√s] (zero at the record's start);
- sinusoidal lines ``(frequency [Hz], amplitude [unit])``, each axis with its own phase.

Each Gauss-Markov process starts in its stationary law, so a record is statistically the same
wherever it starts. All are discretised exactly at the sampling interval, by one ``lax.scan``
over time (a recursion x_k = a x_{k−1} + s n_k per component).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from .imu import DEG_H, G0

Array = jax.Array
PER_DECADE = 2
BLOCK = 4096  # epochs per block of noise draws


@dataclass(frozen=True)
class TriadProcess:
    """One triad's time-correlated errors, the same law on each axis, SI (m/s² or rad/s):
    bias_instability B, flicker_band (shortest, longest) correlation time [s] of its
    approximation, gm_sigma [unit] and gm_time [s], rrw [unit/√s], lines ((f [Hz], amplitude
    [unit]), ...)."""

    bias_instability: float = 0.0
    flicker_band: tuple = (0.01, 2e4)
    gm_sigma: float = 0.0
    gm_time: float = 1.0
    rrw: float = 0.0
    lines: tuple = ()

    def __post_init__(self):
        lo, hi = self.flicker_band
        for name in ("bias_instability", "gm_sigma", "rrw"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and non-negative, got {v!r}")
        if not (math.isfinite(self.gm_time) and self.gm_time > 0):
            raise ValueError(f"gm_time must be a positive correlation time [s], got {self.gm_time!r}")
        if not (0 < lo < hi < math.inf):
            raise ValueError(f"flicker_band must be (shortest, longest) correlation times, 0 < shortest < longest, "
                             f"got {self.flicker_band!r}")
        for line in self.lines:
            if len(line) != 2 or not (line[0] > 0 and math.isfinite(line[1])):
                raise ValueError(f"lines must be (frequency > 0 [Hz], amplitude) pairs, got {line!r}")

    def components(self, dt: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """σ (C,) and correlation times τ (C,) [s] of the Gauss-Markov components (the flicker's
        and the drift's; τ = inf for the rate random walk, whose 'σ' is its density). The
        flicker's components faster than a sampling interval ``dt`` [s] are left out: an
        increment averages them away, and drawn at the samples they would alias into white noise."""
        sig, tau = [], []
        if self.bias_instability > 0:
            lo, hi = self.flicker_band
            n = max(int(round(PER_DECADE * math.log10(hi / lo))), 0) + 1
            fast = np.geomspace(lo, hi, n)
            tau += list(fast[fast >= dt])
            sig += [self.bias_instability * math.sqrt(math.log(10 ** (1 / PER_DECADE)) / math.pi)] * int((fast >= dt).sum())
        if self.gm_sigma > 0:
            sig.append(self.gm_sigma)
            tau.append(self.gm_time)
        if self.rrw > 0:
            sig.append(self.rrw)
            tau.append(math.inf)
        return np.asarray(sig, float), np.asarray(tau, float)

    def bias_rw(self, horizon: float, dt: float = 0.0) -> float:
        """The random-walk density [unit/√s] whose variance over ``horizon`` [s] equals this
        process's bias change over it, E(x(t+h) − x(t))²/h: what a filter that models the bias
        as a random walk can take as its process noise (lines excluded), at sampling interval
        ``dt`` [s] (:meth:`components`)."""
        sig, tau = self.components(dt)
        gm = np.isfinite(tau)
        var = np.sum(2 * sig[gm] ** 2 * (1 - np.exp(-horizon / tau[gm]))) + np.sum(sig[~gm] ** 2) * horizon
        return float(math.sqrt(var / horizon))


@dataclass(frozen=True)
class ErrorProcess:
    """Both triads' time-correlated errors; source: where the figures come from."""

    accel: TriadProcess = TriadProcess()
    gyro: TriadProcess = TriadProcess()
    source: str = ""


MG, DPH = 1e-3 * G0, DEG_H
_SRC = ("jaxnav's reading of the report's static records (§4.1, Figures 12-13) and §4.5.3; the report gives no "
        "coefficients for these terms, so the values are chosen to show what it describes and are bounded by "
        "Figure 11's in-run stabilities (accelerometers 1 mg, gyros 1 °/h HG1700 and 7 °/h HG1900): ")
PROCESSES: dict[str, ErrorProcess] = {
    # RLG gyros, RBA-500 accelerometers that are noisier below 1 Hz and ring at 0.02 / 0.04 Hz
    "HG1700-lab": ErrorProcess(
        TriadProcess(bias_instability=0.1 * MG, lines=((0.02, 5e-4), (0.04, 2e-4))),
        TriadProcess(bias_instability=0.1 * DPH),
        _SRC + "the HG1700's accelerometer spectra rise below 0.1 Hz far above the HG1900's (B 0.1 against 0.01 mg) "
        "with lines at 0.02 and 0.04 Hz (5e-4 and 2e-4 m/s²: 'clearly' and 'possibly' there above that flicker); "
        "its ring-laser gyros are stable (B 0.1 °/h)."),
    # MEMS gyros whose bias wanders (§4.5.3's "less stability in the systematic errors")
    "HG1900": ErrorProcess(
        TriadProcess(bias_instability=0.01 * MG),
        TriadProcess(bias_instability=0.5 * DPH, gm_sigma=2.0 * DPH, gm_time=100.0, rrw=1.0 * DPH / 60),
        _SRC + "the HG1900's accelerometers are quiet at low frequencies (B 0.01 mg); its MEMS gyros drift: "
        "B 0.5 °/h, a Gauss-Markov term of 2 °/h over 100 s and a rate random walk of 1 °/h/√h (1.6 °/h over the "
        "2.5 h from the first attitude to the survey's end)."),
}
PROCESSES["HG1700"] = PROCESSES["HG1700-lab"]


def sample_triad(key: Array, T: int, dt: float, p: TriadProcess, t0: float = 0.0) -> Array:
    """One draw of ``p`` at T epochs dt [s] apart from time t0 [s] (the lines' phase clock):
    the additive bias (T, 3) [unit]."""
    if not (isinstance(T, (int, np.integer)) and T >= 1):
        raise ValueError(f"T must be a positive number of epochs, got {T!r}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive sampling interval [s], got {dt!r}")
    return _draw(key, jnp.asarray(t0), T=int(T), dt=float(dt), p=p)


# Compiled once per (T, dt, law): run eagerly, the scans would trace and compile on every call
# (a second per draw of a 26-attitude record), as each call's body is a new closure.
@partial(jax.jit, static_argnames=("T", "dt", "p"))
def _draw(key: Array, t0: Array, *, T: int, dt: float, p: TriadProcess) -> Array:
    sig, tau = p.components(dt)
    k_init, k_walk, k_phase = jax.random.split(key, 3)
    out = jnp.zeros((T, 3))
    if sig.size:
        gm = np.isfinite(tau)
        a = np.where(gm, np.exp(-dt / np.where(gm, tau, 1.0)), 1.0)
        s = np.where(gm, sig * np.sqrt(1 - a**2), sig * math.sqrt(dt))
        x0 = jnp.asarray(np.where(gm, sig, 0.0))[:, None] * jax.random.normal(k_init, (sig.size, 3))
        a, s = jnp.asarray(a)[:, None], jnp.asarray(s)[:, None]

        def step(x, n):
            return a * x + s * n, x.sum(0)

        size = min(BLOCK, T)

        def block(x, i):  # the noise is drawn a block at a time, so memory stays O(BLOCK)
            return jax.lax.scan(step, x, jax.random.normal(jax.random.fold_in(k_walk, i), (size, sig.size, 3)))

        blocks = -(-T // size)
        out = jax.lax.scan(block, x0, jnp.arange(blocks))[1].reshape(blocks * size, 3)[:T]
    if p.lines:
        t = t0 + dt * jnp.arange(T)
        phase = jax.random.uniform(k_phase, (len(p.lines), 3), maxval=2 * math.pi)
        for (f, amp), ph in zip(p.lines, phase):
            out = out + amp * jnp.sin(2 * math.pi * f * t[:, None] + ph)
    return out


def sample(key: Array, T: int, dt: float, process: ErrorProcess, t0: float = 0.0) -> tuple[Array, Array]:
    """Accelerometer [m/s²] and gyro [rad/s] bias sequences (T, 3) each, independent draws."""
    ka, kg = jax.random.split(key)
    return sample_triad(ka, T, dt, process.accel, t0), sample_triad(kg, T, dt, process.gyro, t0)
