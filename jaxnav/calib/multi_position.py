"""Multi-position static calibration (Shin & El-Sheimy 2002; report §4.5, eqs 39-44).

At rest in any attitude an ideal accelerometer triad measures a specific force of norm g and
an ideal gyro triad an angular rate of norm ω_e. With the triad model of eqs 39-40,
ỹ = (I + S + N) y + b (:func:`jaxnav.nav.imu.triad_matrix`: scale factors S on the diagonal,
non-orthogonality N below it), each attitude p gives one condition (eqs 41-44)

    r_p(θ) = ‖(I + S + N)⁻¹ (ȳ_p − b)‖ − g   (or − ω_e),

with ȳ_p the mean output over that attitude. The 9 parameters θ = (b, k, n) of a triad are
fitted by Levenberg-Marquardt (optimistix) to the conditions weighted by their own σ (the mean's
noise along the measured direction). A norm cannot see a rotation of the whole triad, which is
why N has three angles, not six: the triad defines the axes.

With an a-priori σ per parameter (``prior_sigma``, or a grade's figures) the fit is the
maximum a posteriori one: each free parameter adds the residual θ_i / σ_i (a zero-mean prior),
so a parameter the data cannot see stays at its prior instead of running off. Without one, the
norm conditions of a gyro triad whose bias is near Earth rate in size have no finite minimum
(along k → ∞ with ‖b‖/(1 + k) = ω_e the misfit goes to 0), and a fit from zero runs away; the
full fit therefore starts from the bias-only one, and a fit that did not converge, or whose
solution lies far outside the prior, is warned about by name.

On a rate table the gyros see a signal far above Earth rate, and their scale factors and
angles become observable from the same conditions: with the table turning at Ω about the local
vertical, each attitude's mean rate over whole turns has norm |Ω + ω_e sin φ| (Earth rate's
horizontal part averages out; :func:`table_reference`), one reference per attitude where the
table turns both ways or at several rates.

What the data determine is reported, not assumed: the parameter covariance at the solution
((JᵀJ)⁻¹, with the prior's rows in J for a MAP fit), the Jacobian's singular values and
condition number, whether the solver converged, and per parameter whether its posterior σ is
below half the a-priori σ: at Earth rate a tactical gyro's scale factors and angles keep
(about) their prior σ and are flagged rather than returned as if they were estimates.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ..nav import earth
from ..nav.imu import Grade, triad_matrix

PARAMETERS = ("b_x", "b_y", "b_z", "k_x", "k_y", "k_z", "n_yx", "n_zx", "n_zy")
SUBSETS = {"bias": (0, 1, 2), "bias+scale": (0, 1, 2, 3, 4, 5), "full": tuple(range(9))}


@dataclass(frozen=True)
class TriadCalibration:
    """names (P,) of the free parameters; value, sigma (P,) [b in the signal's unit, k and n
    dimensionless / rad]; cov (P, P); singular_values (P,) of the weighted Jacobian (with the
    prior's rows for a MAP fit); determined (P,) bool; full (9,) all parameters (fixed ones 0);
    chi2 of the weighted norm residuals (≈ attitudes − P for a right model and σ; the prior's
    term not included); steps of the solver; converged: whether it met its tolerances within
    max_steps; condition: the singular values' ratio; map: whether the prior entered the fit;
    attitudes: how many attitudes entered it; variance_factor: the factor the conditions' σ were
    scaled by (1: not reweighted); chi2 is then that of the rescaled conditions."""

    names: tuple
    value: np.ndarray
    sigma: np.ndarray
    cov: np.ndarray
    singular_values: np.ndarray
    determined: np.ndarray
    full: np.ndarray
    chi2: float
    steps: int
    converged: bool = True
    condition: float = 1.0
    map: bool = False
    attitudes: int = 0
    variance_factor: float = 1.0

    @property
    def internal_sigma(self) -> np.ndarray:
        """σ scaled by the a-posteriori variance factor √(χ²/(attitudes − P)), the "internal
        standard deviation" adjustment software reports (the report's §4.5.2 chooses its
        attitudes by it): the σ a fit would have if its conditions' σ were what their scatter
        says. With as many attitudes as parameters it is undefined (inf)."""
        dof = self.attitudes - len(self.names)
        return self.sigma * (np.sqrt(self.chi2 / dof) if dof > 0 else np.inf)

    def report(self, unit: str = "") -> str:
        """The observability report: each parameter, its σ and whether the data determine it."""
        rows = [f"{'parameter':10s} {'estimate':>14s} {'sigma':>12s}  determined"]
        for n, v, s, d in zip(self.names, self.value, self.sigma, self.determined):
            rows.append(f"{n:10s} {v:14.6g} {s:12.3g}  {'yes' if d else 'NO'}")
        sv = self.singular_values
        rows.append(f"singular values {sv.max():.3g} … {sv.min():.3g} (condition {self.condition:.3g})"
                    + (f"; b in {unit}" if unit else ""))
        rows.append(f"{'MAP with the prior' if self.map else 'least squares, no prior'}; "
                    f"{'converged' if self.converged else 'NOT converged'} in {self.steps} steps; χ² {self.chi2:.3g}")
        return "\n".join(rows)


def static_means(samples) -> tuple[np.ndarray, np.ndarray]:
    """Per attitude the mean output (A, 3) and the σ (A,) of its norm: the mean's standard
    error along the measured direction, from the samples' own scatter. samples: (A, n, 3)
    or a list of (n_p, 3) arrays."""
    means, sig = [], []
    for p, y in enumerate(samples):
        y = np.asarray(y, float)
        if y.ndim != 2 or y.shape[1] != 3 or y.shape[0] < 2:
            raise ValueError(f"attitude {p}: samples must have shape (n, 3) with n >= 2, got {y.shape}")
        if not np.all(np.isfinite(y)):
            raise ValueError(f"attitude {p}: samples contain non-finite values")
        m = y.mean(0)
        u = m / np.linalg.norm(m)
        means.append(m)
        sig.append(float(np.sqrt(u @ np.cov(y.T) @ u / y.shape[0])))
    return np.array(means), np.array(sig)


def _residuals(theta, args):
    """Weighted norm conditions (A,) of a triad: (‖(I + S + N)⁻¹ (ȳ − b)‖ − reference) / σ;
    theta (9,), of which ``free`` (a 0/1 mask) are in play."""
    y, w, reference, free = args
    full = theta * free
    true = jnp.linalg.solve(triad_matrix(full[3:6], full[6:9]), (y - full[:3]).T).T
    return (jnp.linalg.norm(true, axis=1) - reference) * w


def _posterior(z, args):
    """The norm conditions and, for a MAP fit, the prior's residuals θ / σ (9,), of the
    parameters in units of their a-priori σ, θ = z · scale (0 where no prior)."""
    y, w, reference, free, scale, map_fit = args
    return jnp.concatenate([_residuals(z * scale, (y, w, reference, free)), z * free * map_fit])


@functools.partial(jax.jit, static_argnames=("max_steps",))
def _solve(y, w, reference, free, scale, map_fit, start, max_steps: int):
    # the free set is data, not structure: every subset of a triad shares one compiled solver
    # (a fixed parameter's Jacobian column is zero and Levenberg-Marquardt's damping keeps it 0).
    # The solver works on θ / σ_prior: biases of 1e-5 rad/s beside angles of 1e-3 rad otherwise
    # leave its absolute tolerances meaningless and it wanders to max_steps. Tolerances: 1e-6
    # of a prior σ on the step, and 1e-6 of the misfit, above its rounding floor (the norms are
    # ~g with σ ~1e-5 of it: 1e-9 per weighted residual), which 1e-10 was not.
    args = (y, w, reference, free, scale, map_fit)
    import optimistix as optx  # imported when used: it adds a fraction of a second to every `import jaxnav`

    solver = optx.LevenbergMarquardt(rtol=1e-6, atol=1e-8)
    sol = optx.least_squares(_posterior, solver, start / scale * free, args=args, max_steps=max_steps, throw=False)
    z = sol.value * free
    J = jax.jacfwd(_posterior)(z, args) / scale  # with respect to θ
    return z * scale, J, _residuals(z * scale, args[:4]), sol.stats["num_steps"], sol.result == optx.RESULTS.successful


def calibrate_triad(means, sigma, reference: float | np.ndarray, parameters="full", prior_sigma=None,
                    max_steps: int = 256, label: str = "", attitudes=None, reweight: bool = True) -> TriadCalibration:
    """Fit a triad's bias, scale factors and angles (module docstring) to static means.

    Args:
      means: mean outputs (A, 3) at A attitudes [m/s² or rad/s].
      sigma: σ (A,) of each mean's norm (:func:`static_means`); a scalar is broadcast.
      reference: the norm the triad should measure: g [m/s²] or ω_e [rad/s] at rest there, a
        rate table's :func:`table_reference`; one for all attitudes or one per attitude (A,).
      parameters: ``"bias"``, ``"bias+scale"``, ``"full"`` or indices into :data:`PARAMETERS`.
      prior_sigma: a-priori σ (9,) (e.g. :func:`grade_sigmas`): the fit is then MAP with a
        zero-mean Gaussian prior of these σ, and the flags compare with them (determined:
        posterior σ below half of it). None: least squares alone, flagged against 1e-3 of the
        reference for the biases and 1e-3 for scale factors and angles.
      max_steps: Levenberg-Marquardt iterations at most (per stage: the full fit starts from
        the bias-only one).
      label: names the fit in warnings (a run, a triad).
      attitudes: the attitudes to fit, indices or a boolean mask (A,); default all. The others
        are weighted 0, so every subset of A attitudes shares one compiled solver.
      reweight: where the conditions' χ² exceeds their degrees of freedom, scale their σ by
        the variance factor χ²/(A − P) and fit again (``variance_factor`` in the result): with a
        prior, correlated noise would otherwise let over-weighted data pull the estimate past
        what the prior knew. Without a prior only the σ change.

    Warns (UserWarning) when parameters are undetermined, when the solver did not converge,
    and when a parameter ends more than 10 prior σ from zero, or without a prior beyond what no
    sensor has (a bias above the reference, a scale factor or angle above 0.1): a runaway.
    """
    means = np.asarray(means, float)
    if means.ndim != 2 or means.shape[1] != 3:
        raise ValueError(f"means must have shape (A, 3), got {means.shape}")
    if isinstance(parameters, str) and parameters not in SUBSETS:
        raise ValueError(f"parameters must be one of {sorted(SUBSETS)} or distinct indices 0-8, got {parameters!r}")
    free = np.asarray(SUBSETS[parameters] if isinstance(parameters, str) else parameters, int)
    if free.size == 0 or free.min() < 0 or free.max() > 8 or np.unique(free).size != free.size:
        raise ValueError(f"parameters must be one of {sorted(SUBSETS)} or distinct indices 0-8, got {parameters!r}")
    use = np.ones(means.shape[0], bool)
    if attitudes is not None:
        sel = np.asarray(attitudes)
        if sel.dtype == bool and sel.shape == use.shape:
            use = sel
        elif sel.dtype.kind in "iu" and sel.ndim == 1 and sel.size and sel.min() >= 0 and sel.max() < use.size \
                and np.unique(sel).size == sel.size:
            use = np.isin(np.arange(use.size), sel)
        else:
            raise ValueError(f"attitudes must be distinct indices into the {use.size} attitudes or a boolean mask "
                             f"({use.size},), got {attitudes!r}")
    A = int(use.sum())
    if A < free.size and prior_sigma is None:
        raise ValueError(f"{A} attitudes cannot determine {free.size} parameters: each attitude gives one condition "
                         f"(give prior_sigma for a MAP fit)")
    sigma = np.broadcast_to(np.asarray(sigma, float), use.shape)
    if not (np.all(np.isfinite(means)) and np.all(np.isfinite(sigma)) and np.all(sigma > 0)):
        raise ValueError("means must be finite and sigma finite and positive")
    ref = np.asarray(reference, float)
    if ref.ndim > 1 or ref.size not in (1, use.size) or not (np.all(np.isfinite(ref)) and np.all(ref > 0)):
        raise ValueError(f"reference must be a positive norm, or one per attitude ({use.size},), got {reference!r}")
    ref = np.broadcast_to(ref.reshape(-1), use.shape)
    typical = float(np.median(ref))
    if prior_sigma is not None:
        ps = np.asarray(prior_sigma, float)
        if ps.shape != (9,) or not np.all(np.isfinite(ps)) or np.any(ps <= 0):
            raise ValueError(f"prior_sigma must be 9 finite positive σ (b, k, n), got {prior_sigma!r}")
    prior = np.array([1e-3 * typical] * 3 + [1e-3] * 6) if prior_sigma is None else ps
    scale, map_fit = jnp.asarray(prior), float(prior_sigma is not None)
    mask = np.zeros(9)
    mask[free] = 1.0
    data = (jnp.asarray(means), jnp.asarray(np.where(use, 1.0 / sigma, 0.0)), jnp.asarray(ref))
    start, steps0 = jnp.zeros(9), 0
    bias = mask * (np.arange(9) < 3)
    if bias.any() and not np.array_equal(bias, mask):  # warm start: the biases alone first
        # (only a starting point: with the other terms left out its misfit can be large, and
        # whether it met its tolerances does not matter)
        start, _, _, steps0, _ = _solve(*data, jnp.asarray(bias), scale, map_fit, start, max_steps)
    theta, J, r, steps, converged = _solve(*data, jnp.asarray(mask), scale, map_fit, start, max_steps)
    factor, dof = 1.0, A - free.size
    if reweight and bool(converged) and dof > 0 and float(r @ r) > dof:  # (an unconverged χ² says nothing)
        # the conditions scatter more than their σ say (a bias that wanders between attitudes):
        # scale their σ by the a-posteriori variance factor and fit again, so that a prior keeps
        # the weight the data's real scatter leaves it (variance component estimation, one step)
        factor = float(r @ r) / dof
        data = (data[0], data[1] / np.sqrt(factor), data[2])
        theta, J, r, steps1, converged = _solve(*data, jnp.asarray(mask), scale, map_fit, theta, max_steps)
        steps0 = int(steps0) + int(steps)
        steps = steps1
    theta, J, r = np.asarray(theta)[free], np.asarray(J)[:, free], np.asarray(r)
    converged = bool(converged)
    _, sv, Vt = np.linalg.svd(J, full_matrices=False)
    good = sv > 1e-10 * sv.max()
    cov = (Vt[good].T / sv[good] ** 2) @ Vt[good]  # (JᵀJ)⁻¹ on the directions the data reach
    sig = np.sqrt(np.maximum(np.diag(cov), 0.0))
    sig[(Vt[~good] ** 2).sum(axis=0) > 1e-12] = np.inf  # a parameter in a direction they do not
    determined = sig < 0.5 * prior[free]
    names = tuple(PARAMETERS[i] for i in free)
    who = f"{label}: " if label else ""
    if not determined.all():
        warnings.warn(f"{who}the static data leave these parameters undetermined (σ "
                      + ", ".join(f"{n} {s:.2g}" for n, s, d in zip(names, sig, determined) if not d)
                      + "): fit a smaller set (e.g. parameters='bias') or add attitudes / signal"
                      + ("" if prior_sigma is not None else ", or give prior_sigma"), stacklevel=2)
    if not converged:
        warnings.warn(f"{who}the calibration did not converge in {int(steps0) + int(steps)} Levenberg-Marquardt steps "
                      f"(max_steps={max_steps} per stage): its values are not a minimum", stacklevel=2)
    # a runaway: beyond 10 prior σ, or without a prior beyond what no sensor has (a bias above
    # the signal it measures, a scale factor or angle above 0.1)
    plausible = 10 * prior if prior_sigma is not None else np.array([float(ref.max())] * 3 + [0.1] * 6)
    far = np.abs(theta) > plausible[free]
    if far.any():
        warnings.warn(f"{who}the solution lies far outside its prior ("
                      + ", ".join(f"{n} = {v:.3g} (|{n}| ≤ {p:.3g} expected)" for n, v, p, f in
                                  zip(names, theta, plausible[free], far) if f)
                      + "): a runaway of an ill-posed fit" + ("" if prior_sigma is not None else
                                                                 "; give prior_sigma for a MAP fit"), stacklevel=2)
    full = np.zeros(9)
    full[free] = theta
    return TriadCalibration(names, theta, sig, cov, sv, determined, full, float(r @ r), int(steps0) + int(steps),
                            converged, float(sv.max() / max(sv.min(), 1e-300)), prior_sigma is not None, A, factor)


def table_reference(rate, lat: float):
    """The norm [rad/s] of a gyro triad's mean rate on a table turning at ``rate`` [rad/s,
    positive counter-clockwise seen from above; a scalar or one per attitude] about the local
    vertical at latitude ``lat`` [rad], averaged over whole turns: |rate + ω_e sin(lat)|, the
    table's rate and Earth rate's vertical part (its horizontal part averages out)."""
    return np.abs(np.asarray(rate, float) + earth.OMEGA_IE * np.sin(lat))


def grade_sigmas(grade: Grade) -> tuple[np.ndarray, np.ndarray]:
    """A-priori σ (9,) of (b, k, n) for the accelerometer and the gyro triad of a grade (angles
    with no figure in the grade: 1 mrad)."""
    def triad(b, k, n):
        return np.array([b] * 3 + [k] * 3 + [n or 1e-3] * 3)
    return triad(grade.accel_bias, grade.accel_sf, grade.accel_misalignment), \
        triad(grade.gyro_bias, grade.gyro_sf, grade.gyro_misalignment)


def calibrate_imu(accel, gyro, lat: float, h: float, accel_parameters="full", gyro_parameters="bias",
                  grade: Grade | None = None, label: str = "", attitudes=None) -> tuple[TriadCalibration, TriadCalibration]:
    """Both triads from static records at A attitudes: accel (A, n, 3) [m/s²] and gyro
    (A, n, 3) [rad/s] samples (or lists of (n_p, 3)), at latitude ``lat`` [rad] and height
    ``h`` [m] (the references g and ω_e). Default: all 9 accelerometer terms, the gyro biases.
    With a ``grade`` its figures (:func:`grade_sigmas`) are the prior of MAP fits; ``label``
    names the run in warnings; ``attitudes`` selects them (:func:`calibrate_triad`)."""
    ga, gg = grade_sigmas(grade) if grade is not None else (None, None)
    ma, sa = static_means(accel)
    mg, sg = static_means(gyro)
    g = float(earth.gravity(jnp.asarray(lat), jnp.asarray(h)))
    who = f"{label}, " if label else ""
    return (calibrate_triad(ma, sa, g, accel_parameters, ga, label=who + "accelerometers", attitudes=attitudes),
            calibrate_triad(mg, sg, float(earth.OMEGA_IE), gyro_parameters, gg, label=who + "gyros", attitudes=attitudes))
