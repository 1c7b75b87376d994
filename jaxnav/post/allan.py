"""Allan deviation of IMU records and fits of the standard noise terms (IEEE Std 952).

For a rate signal y (a gyro's ω [rad/s] or an accelerometer's f [m/s²]) sampled every τ₀,
with θ the running integral of y (θ₀ = 0, θ_k = τ₀ Σ_{j<k} y_j), the overlapping Allan
variance at τ = m τ₀ is

    σ²(τ) = Σ_k (θ_{k+2m} − 2θ_{k+m} + θ_k)² / (2 τ² (N+1 − 2m)),   k = 0 … N − 2m,

(the same estimator as allantools' ``oadev`` for frequency data). Cluster times are octave
spaced, m = 1, 2, 4, … ≤ (N − 1)/2. Its confidence interval comes from the χ² law of σ² with
the equivalent degrees of freedom of the white-noise case (Lesage & Audoin 1973; Riley, NIST
SP 1065, Table 5), ``edf = (3(N−1)/(2m) − 2(N−2)/N) · 4m²/(4m² + 5)``, which is exact for the
white part and approximate elsewhere.

The noise terms and their Allan variances (IEEE Std 952, Annex C):

- white noise N: N²/τ; ARW °/√h (gyro), VRW (m/s)/√h (accelerometer);
- bias instability B: (2 ln 2/π) B²; °/h, mg;
- rate random walk K: K² τ/3; °/h/√h, (m/s)/h/√h;
- first-order Gauss-Markov (correlated noise) of variance σ_c² and correlation time T_c:
  σ_c² (2/x²)(x − (3 − 4e^{−x} + e^{−2x})/2), x = τ/T_c.

:func:`fit_noise` fits them by non-negative weighted least squares on σ², each point weighted
by its own precision (var σ² ≈ 2σ⁴/edf); a Gauss-Markov term is tried over a grid of T_c and
kept only where it at least halves the weighted misfit (and lowers it by more than 4): the
octave points are correlated, so a smaller drop is what a spurious term also buys.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DEG = math.pi / 180


@dataclass(frozen=True)
class AllanDeviation:
    """tau [s] (J,) and m (J,) the cluster times in seconds and samples; adev (J, k) in the
    signal's unit; lo, hi (J, k) the confidence interval at ``confidence``; edf (J,) equivalent
    degrees of freedom; n (J,) terms in each sum."""

    tau: np.ndarray
    m: np.ndarray
    adev: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    edf: np.ndarray
    n: np.ndarray
    confidence: float


def check_record(y, rate) -> np.ndarray:
    y = np.asarray(y, float)
    if y.ndim not in (1, 2):
        raise ValueError(f"y must have shape (N,) or (N, k), got {y.shape}")
    if not (np.isscalar(rate) and np.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be a positive sampling rate [Hz], got {rate!r}")
    if not np.all(np.isfinite(y)):
        bad = np.flatnonzero(~np.isfinite(y).reshape(len(y), -1).all(1))[:5].tolist()
        raise ValueError(f"y contains non-finite samples at {bad}")
    if y.shape[0] < 4:
        raise ValueError(f"y has {y.shape[0]} samples: an Allan deviation needs at least two clusters of two (4 samples)")
    return y


def check_uniform(t, tol: float = 1e-3) -> float:
    """The sampling rate [Hz] of epochs t (N,) [s], which must be uniform to within ``tol`` of
    the median interval (the Allan deviation and the periodogram assume it)."""
    d = np.diff(np.asarray(t, float))
    med = float(np.median(d))
    if med <= 0 or np.any(d <= 0):
        raise ValueError("t must be strictly increasing")
    bad = np.flatnonzero(np.abs(d - med) > tol * med)
    if bad.size:
        raise ValueError(f"sampling is not uniform: interval {d[bad[0]]:.6g} s at sample {int(bad[0])} against the median "
                         f"{med:.6g} s ({bad.size} such); resample or split the record first")
    return 1.0 / med


def _second_difference_sumsq(theta: np.ndarray, m: int, block: int = 1 << 15) -> np.ndarray:
    """Σ_k (θ_{k+2m} − 2θ_{k+m} + θ_k)² per column of theta (N+1, k), in blocks of rows so that
    the temporaries stay in cache (3x less memory traffic than whole-array differences)."""
    n = theta.shape[0] - 2 * m
    total = np.zeros(theta.shape[1])
    for a in range(0, n, block):
        b = min(a + block, n)
        d = theta[a + 2 * m:b + 2 * m] - theta[a + m:b + m]
        d -= theta[a + m:b + m]
        d += theta[a:b]
        total += np.einsum("ij,ij->j", d, d)
    return total


def allan_deviation(y, rate: float | None = None, taus=None, confidence: float = 0.683, *, t=None) -> AllanDeviation:
    """Overlapping Allan deviation (module docstring) of a rate record y (N,) or (N, k) sampled
    at ``rate`` [Hz] (or at the epochs ``t`` (N,) [s], checked to be uniform by
    :func:`check_uniform`), at octave-spaced cluster times (or at ``taus`` [s], rounded to whole
    samples), with a two-sided ``confidence`` interval."""
    if t is not None:
        if np.shape(t) != (np.shape(y)[0],):
            raise ValueError(f"t must have one epoch per sample, shape ({np.shape(y)[0]},), got {np.shape(t)}")
        from_t = check_uniform(t)
        if rate is not None and not math.isclose(float(rate), from_t, rel_tol=1e-6):
            raise ValueError(f"rate = {rate} Hz contradicts the epochs t, sampled at {from_t:.6g} Hz: give one of them")
        rate = from_t
    elif rate is None:
        raise ValueError("give the sampling rate [Hz] or the epochs t")
    y = check_record(y, rate)
    vec = y.ndim == 2
    y = y if vec else y[:, None]
    N = y.shape[0]
    tau0 = 1.0 / rate
    if taus is None:
        m = 2 ** np.arange(int(math.log2((N - 1) // 2)) + 1)  # as allantools: ≥ 2 terms in each sum
    else:
        m = np.unique(np.round(np.asarray(taus, float) * rate).astype(int))
        if m.size == 0 or m[0] < 1 or 2 * m[-1] > N:
            raise ValueError(f"taus must lie between {tau0} s and {N // 2 * tau0} s (half the record)")
    theta = np.concatenate([np.zeros((1, y.shape[1])), np.cumsum(y, axis=0) * tau0])
    adev, n = np.empty((m.size, y.shape[1])), np.empty(m.size, int)
    for j, mj in enumerate(m):
        n[j] = theta.shape[0] - 2 * mj
        adev[j] = np.sqrt(_second_difference_sumsq(theta, mj) / (2 * n[j])) / (mj * tau0)
    edf = np.maximum((3 * (N - 1) / (2 * m) - 2 * (N - 2) / N) * 4 * m**2 / (4 * m**2 + 5), 1.0)
    a = (1 - confidence) / 2
    from scipy import stats  # imported when used: it adds a fraction of a second to every `import jaxnav`

    lo = adev * np.sqrt(edf / stats.chi2.ppf(1 - a, edf))[:, None]
    hi = adev * np.sqrt(edf / stats.chi2.ppf(a, edf))[:, None]
    if not vec:
        adev, lo, hi = adev[:, 0], lo[:, 0], hi[:, 0]
    return AllanDeviation(m * tau0, m, adev, lo, hi, edf, n, confidence)


def _gauss_markov_avar(tau, tc):
    """Allan variance of a first-order Gauss-Markov process of unit variance and correlation
    time tc (IEEE Std 952, C.5)."""
    x = tau / tc
    return (2.0 / x**2) * (x - 0.5 * (3 - 4 * np.exp(-x) + np.exp(-2 * x)))


@dataclass(frozen=True)
class NoiseFit:
    """Fitted noise terms of one channel, SI: white [unit·√s] (the density N, unit/√Hz),
    bias_instability [unit], rate_random_walk [unit/√s], gm_sigma [unit] and gm_time [s] of a
    Gauss-Markov term (0 and nan when not found); sigma: 1σ of the first three from the fit;
    chi2: the weighted misfit; kind: 'gyro' [rad/s] or 'accel' [m/s²]."""

    white: float
    bias_instability: float
    rate_random_walk: float
    gm_sigma: float
    gm_time: float
    sigma: tuple
    chi2: float
    kind: str

    def datasheet(self) -> dict:
        """The terms in datasheet units: gyro ARW °/√h, bias instability °/h, RRW °/h/√h;
        accelerometer VRW (m/s)/√h, bias instability mg, RRW (m/s)/h/√h."""
        if self.kind == "gyro":
            return {"ARW_deg_rth": self.white / DEG * 60, "bias_instability_deg_h": self.bias_instability / DEG * 3600,
                    "RRW_deg_h_rth": self.rate_random_walk / DEG * 3600 * 60, "GM_sigma_deg_h": self.gm_sigma / DEG * 3600,
                    "GM_time_s": self.gm_time}
        return {"VRW_m_s_rth": self.white * 60, "bias_instability_mg": self.bias_instability / 9.80665e-3,
                "RRW_m_s_h_rth": self.rate_random_walk * 3600 * 60, "GM_sigma_mg": self.gm_sigma / 9.80665e-3,
                "GM_time_s": self.gm_time}


def _nnls(A, b, w):
    from scipy import optimize

    x, r = optimize.nnls(A * w[:, None], b * w)
    return x, r**2


def fit_noise(ad: AllanDeviation, kind: str = "gyro", channel: int | None = None,
              gauss_markov: bool = True) -> NoiseFit:
    """Fit white noise, bias instability and rate random walk (and, if it earns its place, a
    Gauss-Markov term) to one channel of an Allan deviation (module docstring). kind: 'gyro'
    or 'accel' (units of the datasheet view only)."""
    if kind not in ("gyro", "accel"):
        raise ValueError(f"kind must be 'gyro' or 'accel', got {kind!r}")
    adev = ad.adev if ad.adev.ndim == 1 else ad.adev[:, 0 if channel is None else channel]
    if adev.shape[0] < 4:
        raise ValueError(f"an Allan deviation at {adev.shape[0]} cluster times cannot determine 3 noise terms; "
                         "use a longer record")
    tau, v = ad.tau, adev**2
    # weights 1/sd(σ²) from the smaller of the white-noise and random-walk degrees of freedom
    # (Riley, NIST SP 1065, Table 5): where a random walk dominates, the white-noise edf would
    # overweight the long cluster times' scatter
    m = ad.m.astype(float)
    N = float(ad.n[0] + 2 * ad.m[0] - 1)
    edf_rw = (N - 2) / m * ((N - 1) ** 2 - 3 * m * (N - 1) + 4 * m**2) / (N - 3) ** 2
    precision = np.sqrt(np.maximum(np.minimum(ad.edf, edf_rw), 1.0) / 2)
    A = np.stack([1 / tau, np.full_like(tau, 2 * math.log(2) / math.pi), tau / 3], axis=1)
    # tried over a grid of T_c well inside the cluster times: beyond them a Gauss-Markov term
    # looks like a rate random walk (or white noise) and only trades places with it (and not at
    # the grid's ends, where the fit only bends a random walk's last points)
    grid = np.geomspace(tau[0] * 4, tau[-1] / 30, 30) if gauss_markov and tau[-1] > 120 * tau[0] else []

    def fit(w):
        coef, chi2 = _nnls(A, v, w)
        best = None
        for i, tc in enumerate(grid):
            c, r = _nnls(np.column_stack([A, _gauss_markov_avar(tau, tc)]), v, w)
            if best is None or r < best[1]:
                best = (c, r, tc, i)
        if best is not None and 0 < best[3] < len(grid) - 1 and chi2 - best[1] > max(4.0, 0.5 * chi2) and best[0][3] > 0:
            return best[0][:3], best[1], (math.sqrt(best[0][3]), best[2])
        return coef, chi2, (0.0, float("nan"))

    # weights 1/sd(σ²) ∝ 1/σ²: first from the observed σ², then from the fitted one. Observed
    # weights favour the points that came out low, which biases the long-τ terms down (a random
    # walk by 20 % where it dominates over a few octaves); the fitted ones do not.
    def weights(coef, gm):
        model = A @ coef + (gm[0] ** 2 * _gauss_markov_avar(tau, gm[1]) if gm[0] > 0 else 0.0)
        return precision / np.maximum(model, 1e-300 + 1e-12 * v.max())

    coef, chi2, gm = fit(precision / v)
    for _ in range(2):
        coef, chi2, gm = fit(weights(coef, gm))
    w = weights(coef, gm)
    # 1σ of the three amplitudes from the weighted normal equations (where they are positive)
    cov = np.linalg.pinv((A * w[:, None]).T @ (A * w[:, None]))
    s2 = np.sqrt(np.maximum(np.diag(cov), 0.0))
    amp = np.sqrt(np.maximum(coef, 0.0))
    sig = tuple(float(s / (2 * a)) if a > 0 else float(math.sqrt(s)) for s, a in zip(s2, amp))
    return NoiseFit(float(amp[0]), float(amp[1]), float(amp[2]), float(gm[0]), float(gm[1]), sig, float(chi2), kind)
