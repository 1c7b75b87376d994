"""IMU error models: grades as data, per-run error draws, noise laws, corruption (eq 34).

Units inside jaxnav are SI: accelerometer bias [m/s²], velocity random walk [m/s/√s],
gyro bias [rad/s], angle random walk [rad/√s], scale factors dimensionless. ``Grade`` keeps the
figures as the report tabulates them and converts once.

Corruption (report eq 34; with non-orthogonality, eqs 39-40), per IMU interval Δt:
    Δθ̃ = (I + S_g + N_g) Δθ + (d + w_g) Δt,   Δṽ = (I + S_a + N_a) Δv + (b + w_a) Δt,
with S = diag(k) the scale factors and N the non-orthogonality (misalignment) of the triad,
lower triangular (n_yx, n_zx, n_zy): the body axes are the triad's x axis and its xy plane, so
three angles describe the other two axes; a norm-only calibration (``jaxnav.calib``) sees
exactly these). w is white: its integral over Δt has standard deviation RW·√Δt, so w has
σ = RW/√Δt. Errors are drawn once per run (constant over the run), N(0, σ²) per term; the
grades' misalignment σ are 0 unless a source gives them, which keeps eq 34.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp

Array = jax.Array


class Increments(eqx.Module):
    """IMU output over the T intervals between epochs: dt [s] (T,), dv [m/s] (T, 3) and
    dtheta [rad] (T, 3) in the body frame (x forward, y right, z down)."""

    dt: Array
    dv: Array
    dtheta: Array

G0 = 9.80665          # standard gravity [m/s²], for mg and µg
DEG = math.pi / 180          # ° -> rad
DEG_H = DEG / 3600            # °/h -> rad/s
DEG_RTH = math.pi / 180 / 60   # °/√h -> rad/√s
PPM = 1e-6


@dataclass(frozen=True)
class Grade:
    """One IMU's error figures in SI units (1σ): accel_bias [m/s²], accel_sf [-],
    vrw [m/s/√s], gyro_bias [rad/s], gyro_sf [-], arw [rad/√s]; source notes provenance."""

    name: str
    accel_bias: float
    accel_sf: float
    vrw: float
    gyro_bias: float
    gyro_sf: float
    arw: float
    source: str = ""
    accel_misalignment: float = 0.0  # σ of each non-orthogonality angle [rad]
    gyro_misalignment: float = 0.0


def _grade(name, ab_mg, asf_ppm, vrw, gb_dph, gsf_ppm, arw_dprh, source):
    return Grade(name, ab_mg * 1e-3 * G0, asf_ppm * PPM, vrw, gb_dph * DEG_H, gsf_ppm * PPM, arw_dprh * DEG_RTH, source)


_T1 = ("Report Table 1. The OCR prints the accelerometer random walk as 'mg/√hr'; jaxnav reads it "
       "as a density in mg/√Hz (1 mg/√Hz = 9.80665e-3 m/s/√s), see REPORT-DIGEST.md.")
_T6 = "Report Table 6 (laboratory IMUs); VRW given in (m/s)/√h (1 (m/s)/√h = 1/60 m/s/√s)."

GRADES: dict[str, Grade] = {
    "IMU400C": _grade("IMU400C", 8.5, 1e4, 5e-3 * G0, 3600.0, 1e4, 0.85, _T1),
    "HG1700": _grade("HG1700", 1.0, 300.0, 0.25e-3 * G0, 1.0, 150.0, 0.125, _T1),
    "LN-100": _grade("LN-100", 0.02, 40.0, 50e-6 * G0, 0.01, 1.0, 0.001, _T1),
    "H764G": _grade("H764G", 0.02, 40.0, 0.003 / 60, 0.01, 1.0, 0.001, _T6),
    "HG1700-lab": _grade("HG1700-lab", 1.0, 300.0, 0.09 / 60, 1.0, 150.0, 0.125, _T6),
    "HG1900": _grade("HG1900", 1.0, 300.0, 0.09 / 60, 7.0, 150.0, 0.09, _T6),
}


class ImuErrors(eqx.Module):
    """One run's constant errors (3,) each: accelerometer bias b [m/s²] and scale factor k_a,
    gyro bias d [rad/s] and scale factor k_g; accel_misalignment, gyro_misalignment (3,) the
    non-orthogonality angles (n_yx, n_zx, n_zy) [rad] of each triad (zero by default)."""

    accel_bias: Array
    accel_sf: Array
    gyro_bias: Array
    gyro_sf: Array
    accel_misalignment: Array = eqx.field(default_factory=lambda: jnp.zeros(3))
    gyro_misalignment: Array = eqx.field(default_factory=lambda: jnp.zeros(3))


def triad_matrix(sf: Array, misalignment: Array) -> Array:
    """I + S + N (3, 3) of a triad: scale factors sf (3,) on the diagonal, the angles
    (n_yx, n_zx, n_zy) below it."""
    n = jnp.asarray(misalignment)
    N = jnp.zeros((3, 3), n.dtype).at[1, 0].set(n[0]).at[2, 0].set(n[1]).at[2, 1].set(n[2])
    return jnp.eye(3) + jnp.diag(sf) + N


def draw_errors(key: Array, grade: Grade) -> ImuErrors:
    """Draw one run's errors, N(0, σ²) per term with σ from ``grade`` (the misalignment angles
    from their own key, and only where the grade gives them, so eq 34's draws are unchanged)."""
    k = jax.random.split(key, 4)
    n = lambda kk, s: s * jax.random.normal(kk, (3,))  # noqa: E731
    err = ImuErrors(n(k[0], grade.accel_bias), n(k[1], grade.accel_sf), n(k[2], grade.gyro_bias), n(k[3], grade.gyro_sf))
    if grade.accel_misalignment or grade.gyro_misalignment:
        km = jax.random.split(jax.random.fold_in(key, 1), 2)
        err = eqx.tree_at(lambda e: (e.accel_misalignment, e.gyro_misalignment), err,
                          (n(km[0], grade.accel_misalignment), n(km[1], grade.gyro_misalignment)))
    return err


# ---- noise laws: unit-variance samplers --------------------------------------------------

def gaussian_noise(key: Array, shape) -> Array:
    return jax.random.normal(key, shape)


def uniform_noise(key: Array, shape) -> Array:
    """Uniform on [−√3, √3]: zero mean, unit variance (report Table 3's 'uniform noise')."""
    return jax.random.uniform(key, shape, minval=-math.sqrt(3.0), maxval=math.sqrt(3.0))


class APD(eqx.Module):
    """Komunjer's (2007) asymmetric power distribution, report eq 36:

        f(u) = δ^{1/λ}/Γ(1+1/λ) · exp(−δ|u|^λ/α^λ)       for u ≤ 0
               δ^{1/λ}/Γ(1+1/λ) · exp(−δ|u|^λ/(1−α)^λ)   for u > 0
        δ = 2α^λ(1−α)^λ/(α^λ + (1−α)^λ),  0 < α < 1, λ > 0.

    P(u ≤ 0) = α, and on each side δ(|u|/s)^λ ~ Gamma(1/λ, 1) with s = α or 1−α, which gives an
    exact sampler. ``standardized`` samples are scaled to unit variance (the skewness stays) and,
    with ``centred`` (the default), shifted to zero mean: an offset would act as an extra bias,
    which the error model carries separately. ``centred=False`` keeps the mean of eq 36 as
    printed (mean/σ = +0.756 for α = 0.25, −0.756 for α = 0.75 at λ = 2): a constant bias the
    filters do not model, one candidate cause of the report's "EKF and UKF degrade" under
    asymmetric noise. The report uses λ = 2 with α = 0.25 (gyros), 0.75 (accelerometers).
    """

    alpha: float = 0.25
    lam: float = 2.0
    centred: bool = True

    @property
    def delta(self) -> float:
        a, l = self.alpha, self.lam
        return 2 * a**l * (1 - a) ** l / (a**l + (1 - a) ** l)

    def abs_moment(self, k: int) -> tuple[float, float]:
        """E[|u|^k ; u ≤ 0] and E[u^k ; u > 0] (moments restricted to each side)."""
        a, l, d = self.alpha, self.lam, self.delta
        c = d ** (-k / l) * math.gamma((k + 1) / l) / math.gamma(1 / l)
        return a ** (k + 1) * c, (1 - a) ** (k + 1) * c

    def moments(self) -> tuple[float, float, float]:
        """Mean, variance and skewness of the raw (unstandardized) law."""
        m = [self.abs_moment(k) for k in (1, 2, 3)]
        e1 = m[0][1] - m[0][0]
        e2 = m[1][1] + m[1][0]
        e3 = m[2][1] - m[2][0]
        var = e2 - e1**2
        return e1, var, (e3 - 3 * e1 * var - e1**3) / var**1.5

    def sample(self, key: Array, shape) -> Array:
        """Raw draws of eq 36."""
        k1, k2 = jax.random.split(key)
        if self.lam == 2.0:  # Gamma(1/2) = Z²/2: a normal draw instead of a rejection loop (~30x faster)
            mag = jnp.abs(jax.random.normal(k2, shape)) / math.sqrt(2.0 * self.delta)
        elif self.lam == 1.0:  # Gamma(1) = Exponential
            mag = jax.random.exponential(k2, shape) / self.delta
        else:
            mag = (jax.random.gamma(k2, 1.0 / self.lam, shape) / self.delta) ** (1.0 / self.lam)
        neg = jax.random.uniform(k1, shape) < self.alpha
        return jnp.where(neg, -self.alpha * mag, (1 - self.alpha) * mag)

    def standardized(self, key: Array, shape) -> Array:
        """Draws with unit variance; zero mean if ``centred``, else mean/σ of eq 36."""
        mean, var, _ = self.moments()
        return (self.sample(key, shape) - (mean if self.centred else 0.0)) / math.sqrt(var)


NOISE_LAWS = {"gaussian": gaussian_noise, "uniform": uniform_noise}


def corrupt(key: Array, imu: Increments, grade: Grade, accel_law=gaussian_noise, gyro_law=gaussian_noise,
            errors: ImuErrors | None = None, drift: tuple[Array, Array] | None = None) -> tuple[Increments, ImuErrors]:
    """Corrupt error-free increments by eq 34 with one run's errors (drawn from ``grade``
    unless given) and white noise from the laws (unit-variance samplers, e.g.
    ``APD(0.75).standardized``). Returns the measured increments and the errors used.
    drift: time-varying accelerometer [m/s²] and gyro [rad/s] biases (T, 3) each, added to
    the constant ones (:func:`jaxnav.nav.error_processes.sample`: bias instability,
    Gauss-Markov drift, rate random walk, lines).

    Only the per-run errors and noise are drawn here; ``imu`` (the shared truth) is read, so a
    ``vmap`` over keys batches the noise, not copies of the truth.
    """
    ke, ka, kg = jax.random.split(key, 3)
    err = draw_errors(ke, grade) if errors is None else errors
    dt = imu.dt[:, None]
    w_a = grade.vrw / jnp.sqrt(dt) * accel_law(ka, imu.dv.shape)
    w_g = grade.arw / jnp.sqrt(dt) * gyro_law(kg, imu.dtheta.shape)
    if drift is not None:
        w_a, w_g = w_a + drift[0], w_g + drift[1]
    dv = imu.dv @ triad_matrix(err.accel_sf, err.accel_misalignment).T + (err.accel_bias + w_a) * dt
    dth = imu.dtheta @ triad_matrix(err.gyro_sf, err.gyro_misalignment).T + (err.gyro_bias + w_g) * dt
    return Increments(imu.dt, dv, dth), err


def dual_imu(key: Array, imu: Increments, grade1: Grade, grade2: Grade, **laws) -> tuple[Increments, Increments]:
    """Two IMUs of (possibly) different grades on one trajectory, with independent errors
    (the field scenario's HG1700 + HG1900 pair), both fed the same error-free increments: the
    units are taken as co-located. For IMUs at their own mount points, take each one's
    increments from :func:`jaxnav.sim.scenarios.imu_at` and :func:`corrupt` each
    (:mod:`jaxnav.experiments.field` does)."""
    k1, k2 = jax.random.split(key)
    return corrupt(k1, imu, grade1, **laws)[0], corrupt(k2, imu, grade2, **laws)[0]


def corrupt_batch(keys: Array, imu: Increments, grade: Grade, **laws) -> tuple[Increments, ImuErrors]:
    """:func:`corrupt` for a batch of keys (R,) in one vmapped call: outputs gain a leading
    run axis; the truth ``imu`` is shared, not copied per run. Chunk ``keys`` to bound memory
    (each run holds its own corrupted increments: T × 6 floats)."""
    return jax.vmap(lambda k: corrupt(k, imu, grade, **laws))(keys)
