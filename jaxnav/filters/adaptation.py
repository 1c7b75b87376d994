"""How an adaptive filter re-estimates its noise from its innovations: the methods and the carry
they share (the filters that use them are in :mod:`jaxnav.filters.adaptive`).

Each method keeps a window of the last ``window`` innovations' statistics in the scan's carry
and, once it holds ``min_entries`` of them (default: the whole window), puts its Q and/or R in
force; until then the filter is the plain filter. Three methods:

- :class:`ScaleMatching` (the default): the model's own Q and R times scale factors α, β
  fitted to the innovations. Each window entry j compares the whitened innovation
  ṽ = L⁻¹ v (S = L Lᵀ) with what the model predicts to first order in the scales,
  E[ṽ ṽᵀ] = I + (α − α_j) B̃ + (β − β_j) R̃, where B̃ = L⁻¹ ∂S/∂α L⁻ᵀ and R̃ = L⁻¹ ∂S/∂β L⁻ᵀ
  and α_j, β_j are the scales in force at entry j. The sensitivities ∂P/∂α and ∂P/∂β are
  carried through every prediction (G ← F̃ G F̃ᵀ + Q, with the filter's own linearized
  dynamics F̃ = Cᵀ P⁻¹) and update (G ← (I − K H̃) G (I − K H̃)ᵀ, plus K R Kᵀ for β), so the
  Q of earlier intervals, which reaches the fixes through unobserved states (velocity behind
  position fixes, attitude and sensor errors behind an INS's), counts. α and β are the
  window's least-squares fit, which for Gaussian innovations is a Fisher-scoring step. The
  fixed point is the true scale for any dynamics and any split of observed and unobserved
  states, because Q keeps the model's structure: only its size is estimated.
- :class:`CovarianceMatching` (the report's, §2.3 eqs 19-24; Mohamed & Schwarz 1999):
  Ĉ = (1/m) Σ u uᵀ, R̂ = Ĉ − (S − R), Q̂ = K Ĉ Kᵀ. Exact only for a random walk observed in
  full (F = I, H invertible, where K S Kᵀ = P⁻ − P⁺ = Q). With other dynamics the fixed point
  of Q = K S Kᵀ needs F P⁺ Fᵀ = P⁺, so states the fixes do not observe (a velocity behind
  position fixes) get almost no noise and the filter becomes overconfident; see its
  ``q_mask`` for the remedy the report's cart lab needs.

- :class:`SageHusa`: the classic recursive estimator with a forgetting factor, kept for
  comparison (its Q correction lies along the gain's directions; see its docstring).

All work in the model's tangent space (a manifold model's error state; the INS's 21 error
states) and for every filter family; Q is per step: an estimate over an interval of several
predictions is divided among them.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..core.linalg import cho_solve, cholesky, psd_project, solve_lower, symmetrize
from ..core.types import Array

ADAPT = ("Q", "R", "both")


def concrete(value) -> np.ndarray | None:
    """A bound as a float NumPy array, or None when traced."""
    try:
        return np.asarray(value, float)
    except (TypeError, jax.errors.TracerArrayConversionError):
        return None


def _bools(mask) -> tuple | str | None:
    if mask is None or isinstance(mask, str):
        return mask
    return tuple(bool(v) for v in np.asarray(mask).ravel())


class Innovation(eqx.Module):
    """What the filter knows at a window entry: v (m,) the innovation, observed (m,) bool, S
    (m, m) its covariance, C (n, m) = Cov(x, y) under the prediction, R (m, m) the R inside S,
    R_model (m, m) and Q_model (n, n) the model's own noise, P_pred (n, n) the predicted
    covariance; conditioned (static): whether the filter updates on it (False for the NN's
    stand-in innovations, which enter the window only)."""

    v: Array
    observed: Array
    S: Array
    C: Array
    R: Array
    R_model: Array
    Q_model: Array
    P_pred: Array
    conditioned: bool = eqx.field(static=True, default=True)


class AdaptiveState(eqx.Module):
    """The adaptive layer's carry. buffer: the method's window (leading axis W); head () the next
    slot; count () entries so far; steps (): predictions since the last entry. In force where
    q_on / r_on (): Q = Q_add + q_scale · Q_model (n, n) per step and R = R_add + r_scale ·
    R_model (m, m). aux: the method's own carry (:class:`ScaleMatching`: the transition since
    the last entry, that entry's P⁺, and the sensitivities ∂P⁺/∂α, ∂P⁺/∂β, each (n, n))."""

    buffer: Any
    head: Array
    count: Array
    steps: Array
    Q_add: Array
    R_add: Array
    q_scale: Array
    r_scale: Array
    q_on: Array
    r_on: Array
    aux: Any

    def q_in_force(self, Q_model: Array) -> Array:
        """The Q the filter uses, given the model's own at the current point."""
        return jnp.where(self.q_on, self.Q_add + self.q_scale * Q_model, Q_model)

    def r_in_force(self, R_model: Array) -> Array:
        """The R the filter uses, given the model's own at the current point."""
        return jnp.where(self.r_on, self.R_add + self.r_scale * R_model, R_model)


def _check_window(window, min_entries, adapt):
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
        raise ValueError(f"window must be a positive integer, got {window!r}")
    if adapt not in ADAPT:
        raise ValueError(f"adapt must be one of {ADAPT}, got {adapt!r}")
    if min_entries is not None and not 1 <= min_entries <= window:
        raise ValueError(f"min_entries must be in [1, window={window}], got {min_entries!r}")


class Adaptation(eqx.Module):
    """A noise-adaptation method: its window of innovation statistics and how it turns them
    into the Q and R in force. Subclasses set ``window``, ``adapt`` ('Q', 'R' or 'both') and
    ``min_entries``, and define :meth:`entry` and :meth:`estimate`."""

    window: int = eqx.field(static=True, default=20)
    adapt: str = eqx.field(static=True, default="Q")
    min_entries: int | None = eqx.field(static=True, default=None)

    @property
    def adapts_q(self) -> bool:
        return self.adapt in ("Q", "both")

    @property
    def adapts_r(self) -> bool:
        return self.adapt in ("R", "both")

    @property
    def needed(self) -> int:
        return self.window if self.min_entries is None else self.min_entries

    def check(self, n: int, m: int) -> None:
        """Refuse settings that do not fit a tangent dimension n and m measurement components."""

    def keeps_q_definite(self) -> bool | None:
        """Whether the Q it puts in force stays positive definite when the model's is (what a
        particle filter's transition density needs); None where the settings are traced."""
        return True

    def init(self, n: int, m: int, dtype) -> AdaptiveState:
        """The empty window for a tangent dimension n and measurement size m."""
        z, one = jnp.zeros, jnp.ones((), dtype)
        scale = one if self.scales else 0 * one
        return AdaptiveState(self.empty(m, dtype), jnp.int32(0), jnp.int32(0), jnp.int32(0), z((n, n), dtype),
                             z((m, m), dtype), scale, scale, jnp.asarray(False), jnp.asarray(False), ())

    scales = False  # whether the estimates are multiples of the model's noise (q_scale, r_scale)

    def empty(self, m: int, dtype) -> Any:
        raise NotImplementedError

    def predicted(self, state: AdaptiveState, P: Array, C: Array, Q_model: Array, F: Array | None = None
                  ) -> AdaptiveState:
        """After one prediction from covariance P (n, n) with cross-covariance C = Cov(x_{k-1},
        x_k) (n, n), the model's Q (n, n) for that step and the transition's Jacobian F (n, n)
        where the linearization has one."""
        return eqx.tree_at(lambda s: s.steps, state, state.steps + 1)

    def entry(self, state: AdaptiveState, inn: Innovation) -> Any:
        """This innovation's row of the window (a pytree matching one slot of the buffer)."""
        raise NotImplementedError

    def estimate(self, state: AdaptiveState, inn: Innovation, active: Array) -> AdaptiveState:
        """The state with the window's estimates put in force; selected away unless ``active``
        (), where its inputs must stay harmless, so no NaN reaches a derivative through the
        unselected branch."""
        raise NotImplementedError

    def update(self, state: AdaptiveState, inn: Innovation, row: Any = None) -> AdaptiveState:
        """Enter an innovation (its window ``row``: :meth:`entry`'s unless given) and
        re-estimate; a step with nothing observed enters nothing."""
        entered = jnp.any(inn.observed)
        row = self.entry(state, inn) if row is None else row
        head = state.head
        buffer = jax.tree_util.tree_map(lambda b, r: b.at[head].set(r), state.buffer, row)
        s = eqx.tree_at(lambda s: (s.buffer, s.head, s.count), state,
                        (buffer, (head + 1) % self.window, state.count + 1))
        s = jax.tree_util.tree_map(lambda new, old: jnp.where(entered, new, old), s, state)
        active = entered & (s.count >= self.needed)
        new = self.estimate(s, inn, active)
        s = jax.tree_util.tree_map(lambda new, old: jnp.where(active, new, old), new, s)
        return eqx.tree_at(lambda s: s.steps, s, jnp.where(entered, 0, s.steps))


def _bounds(name: str, value, lo_min: float) -> None:
    v = concrete(value)
    if v is None:
        return
    if v.shape != (2,) or not np.all(np.isfinite(v)) or v[0] < lo_min or v[0] > v[1]:
        raise ValueError(f"{name} must be (low, high) with {lo_min} ≤ low ≤ high < inf (multiples of the model's "
                         f"noise), got {value!r}")


class ScaleMatching(Adaptation):
    """The model's Q and R times scale factors fitted to the whitened innovations (see the
    module docstring); the default adaptation of :func:`~jaxnav.aekf` and the others.

    window: innovations in the fit (≥ 1; default 300: one innovation says little about a
    scale, since one interval's Q is a small part of S, and a short window's noisy scale
    leaves the filter overconfident); adapt: 'Q'
    (default), 'R' or 'both' (identifiable only when the fixes' intervals or geometry vary
    over the window: at one rate the innovations fix one combination of α and β); min_entries:
    entries before the scales replace 1 (default 10, at most ``window``; the fit uses every
    entry so far until the window is full). hedge: the scales in force are the fit plus
    ``hedge`` of its standard errors (√(2/Σ⟨B̃, B̃⟩) for α): a Q estimated too small makes
    states without process noise (an INS's sensor errors, a turn rate) overconfident for good,
    one too large only slows them, so an early, noisy fit errs large (0: the fit itself; on the
    21-state INS from Q x 0.01, 0 / 0.5 / 1 give an averaged NEES of 24.9 / 22.6 / 19.0 against
    a band of [17.9, 24.3]: ``benchmarks/results/adaptive_methods``). q_bounds, r_bounds:
    (low, high) for α and β: the scales never leave them (R̂ ≥ 1 % of the model's R by
    default, so a fix is never made exact).
    """

    window: int = eqx.field(static=True, default=300)
    min_entries: int | None = eqx.field(static=True, default=10)
    q_bounds: Any = (1e-4, 1e4)
    r_bounds: Any = (1e-2, 1e4)
    hedge: Any = 0.5
    scales = True

    def __check_init__(self):
        _check_window(self.window, self.min_entries, self.adapt)
        hedge = concrete(self.hedge)
        if hedge is not None and (hedge.ndim or not np.isfinite(hedge) or hedge < 0):
            raise ValueError(f"hedge must be a number ≥ 0 (standard errors added to the fitted scales), got "
                             f"{self.hedge!r}")
        _bounds("q_bounds", self.q_bounds, 1e-12)  # α > 0: the interval's unit Q is taken as Q in force / α
        _bounds("r_bounds", self.r_bounds, 1e-12)

    def empty(self, m, dtype):
        return jnp.zeros((self.window, 5), dtype)

    def init(self, n, m, dtype):
        s = super().init(n, m, dtype)
        eye, zero = jnp.eye(n, dtype=dtype), jnp.zeros((n, n), dtype)
        return eqx.tree_at(lambda s: s.aux, s, (eye, zero, zero, zero))

    def predicted(self, state, P, C, Q_model, F=None):
        # Only the transition is composed per step, Φ ← F Φ (one product, where carrying the
        # sensitivities themselves would take two); the interval's noise comes at the entry.
        return compose_transition(state, P, C, F)

    def _at_entry(self, state, inn: Innovation) -> tuple[Array, Array]:
        """∂P⁻/∂α and ∂P⁻/∂β (n, n) at this entry: the last entry's, through the interval's Φ,
        plus (for α) the interval's Q at unit scale, P⁻ − Φ P⁺ Φᵀ over the scale in force."""
        Phi, P_last, G_q, G_r = state.aux
        D = inn.P_pred - Phi @ P_last @ Phi.T
        return symmetrize(Phi @ G_q @ Phi.T + D / state.q_scale), symmetrize(Phi @ G_r @ Phi.T)

    def _linear(self, inn: Innovation):
        """The entry's whitening L⁻¹ (m, m), H̃ (m, n) (C = P⁻ H̃ᵀ), gain K (n, m), the
        model's R (m, m) and S (m, m), all zero (identity for L⁻¹ and S) where unobserved."""
        o = inn.observed.astype(inn.v.dtype)
        both = o[:, None] * o[None, :]
        eye = jnp.eye(o.shape[0], dtype=o.dtype)
        S = jnp.where(both > 0, inn.S, eye)
        L = cholesky(S)
        C = inn.C * o[None, :]
        H = cho_solve(cholesky(inn.P_pred), C).T
        K = cho_solve(L, C.T).T
        return solve_lower(L, eye), H, K, inn.R_model * both, S * both, o

    def _row(self, state, inn: Innovation, linear, G) -> Array:
        """This entry's row (5,) of the window, from :meth:`_linear` and :meth:`_at_entry`."""
        Li, H, _, R, _, o = linear
        G_q, G_r = G
        # ∂S/∂α and ∂S/∂β: the sensitivities of the innovation covariance to the scales,
        # accumulated through every earlier prediction and update, whitened
        B = Li @ symmetrize(H @ G_q @ H.T) @ Li.T
        Rw = Li @ (symmetrize(H @ G_r @ H.T) + R) @ Li.T
        w = Li @ (inn.v * o)
        alpha, beta = state.q_scale, state.r_scale  # 1 until the scales are on
        E = jnp.outer(w, w) - jnp.diag(o) + alpha * B + beta * Rw
        dot = lambda X, Y: jnp.sum(X * Y)
        return jnp.stack([dot(E, B), dot(E, Rw), dot(B, B), dot(B, Rw), dot(Rw, Rw)])

    def entry(self, state, inn):
        return self._row(state, inn, self._linear(inn), self._at_entry(state, inn))

    def update(self, state, inn):
        linear, (G_q, G_r) = self._linear(inn), self._at_entry(state, inn)  # once, for the row and the carry
        s = super().update(state, inn, self._row(state, inn, linear, (G_q, G_r)))
        _, H, K, R, S, _ = linear
        P = inn.P_pred
        if inn.conditioned:  # through the update: P⁺ = (I − K H̃) P⁻ (I − K H̃)ᵀ + K R Kᵀ = P⁻ − K S Kᵀ
            A = jnp.eye(K.shape[0], dtype=K.dtype) - K @ H
            G_q, G_r = symmetrize(A @ G_q @ A.T), symmetrize(A @ G_r @ A.T + K @ R @ K.T)
            P = symmetrize(P - K @ S @ K.T)
        aux = (jnp.eye(P.shape[0], dtype=P.dtype), P, G_q, G_r)
        entered = jnp.any(inn.observed)
        return eqx.tree_at(lambda s: s.aux, s,
                           jax.tree_util.tree_map(lambda new, old: jnp.where(entered, new, old), aux, state.aux))

    def estimate(self, state, inn, active):
        eb, er, bb, br, rr = state.buffer.sum(axis=0)
        alpha, beta = state.q_scale, state.r_scale  # 1 until the scales are on
        bb, rr = jnp.where(active & (bb > 0), bb, 1.0), jnp.where(active & (rr > 0), rr, 1.0)
        # Var(⟨B̃, ṽṽᵀ − I⟩) = 2⟨B̃, B̃⟩ for Gaussian innovations: the fit's covariance is 2 N⁻¹
        if self.adapt == "Q":
            alpha = (eb - beta * br) / bb + self.hedge * jnp.sqrt(2 / bb)
        elif self.adapt == "R":
            beta = (er - alpha * br) / rr + self.hedge * jnp.sqrt(2 / rr)
        else:  # the 2 x 2 normal equations, with a ridge that keeps a collinear window finite
            ridge = 1e-6 * (bb + rr)
            a11, a22 = bb + ridge, rr + ridge
            det = a11 * a22 - br * br
            alpha, beta = ((a22 * (eb + ridge * alpha) - br * (er + ridge * beta)) / det
                           + self.hedge * jnp.sqrt(2 * a22 / det),
                           (a11 * (er + ridge * beta) - br * (eb + ridge * alpha)) / det
                           + self.hedge * jnp.sqrt(2 * a11 / det))
        q_lo, q_hi = jnp.asarray(self.q_bounds, eb.dtype)
        r_lo, r_hi = jnp.asarray(self.r_bounds, eb.dtype)
        return eqx.tree_at(lambda s: (s.q_scale, s.r_scale, s.q_on, s.r_on), state,
                           (jnp.clip(alpha, q_lo, q_hi) if self.adapts_q else state.q_scale,
                            jnp.clip(beta, r_lo, r_hi) if self.adapts_r else state.r_scale,
                            state.q_on | self.adapts_q, state.r_on | self.adapts_r))


class CovarianceMatching(Adaptation):
    """The report's covariance matching (see the module docstring; exact only for an observed
    random walk: prefer :class:`ScaleMatching` for other dynamics).

    window: m, innovations averaged (≥ 1). adapt: 'Q' (the report's), 'R' or 'both'.
    q_floor, q_ceiling: bounds on the diagonal of the per-step Q̂ (scalar or (n,), variance of
    each tangent component per step); r_floor, r_ceiling: on R̂'s diagonal (scalar or (m,));
    r_floor_scale: R̂'s diagonal is also at least this fraction of the model's own R (default
    0.01): an estimate never makes a fix exact (Ĉ − H P⁻ Hᵀ is often ≤ 0, e.g. when R starts
    too large). A measurement component observed in fewer than ``min_entries`` of the window's
    entries keeps the model's R instead of an estimate from (almost) nothing.
    min_entries: innovations in the window before the estimates replace the model's (default
    and at most: ``window``). q_mask: None (adapt all of Q), 'model' (the tangent components
    where the model's Q has variance), or (n,) bools, the components Q̂ keeps (the others'
    rows and columns are zeroed before the bounds): Q̂ then stays in the model's noise
    structure instead of putting the fixes' innovations on states the model says are
    noise-free (the INS's position; see the README's cart-lab study).

    Ĉ is averaged component by component over the entries where both components were observed,
    projected onto the PSD cone; K Ĉ Kᵀ is then PSD, of rank at most m: directions the fixes
    do not see get no process noise unless the floor gives them some (a particle filter's
    transition density needs a positive floor). Each estimate's diagonal is bounded to
    [floor, ceiling] by :func:`bound`.
    """

    q_floor: Any = 0.0
    q_ceiling: Any = np.inf
    r_floor: Any = 0.0
    r_ceiling: Any = np.inf
    r_floor_scale: Any = 0.01
    q_mask: tuple | str | None = eqx.field(static=True, default=None, converter=_bools)

    def __check_init__(self):
        _check_window(self.window, self.min_entries, self.adapt)
        if isinstance(self.q_mask, str) and self.q_mask != "model":
            raise ValueError(f"q_mask must be None, 'model' or one bool per tangent component, got {self.q_mask!r}")
        scale = concrete(self.r_floor_scale)
        if scale is not None and (scale.ndim or not np.isfinite(scale) or not 0 <= scale < 1):
            raise ValueError(f"r_floor_scale must be a number in [0, 1) (R̂ ≥ r_floor_scale × the model's R), got "
                             f"{self.r_floor_scale!r}")
        for lo, hi in (("q_floor", "q_ceiling"), ("r_floor", "r_ceiling")):
            a, b = concrete(getattr(self, lo)), concrete(getattr(self, hi))
            if a is None or b is None:
                continue  # traced bounds: the caller's to check
            if not np.all(np.isfinite(a)) or np.any(a < 0):
                raise ValueError(f"{lo} must be finite and ≥ 0 (a variance added where the estimate is below it), got {a}")
            if np.any(np.isnan(b)):
                raise ValueError(f"{hi} must not be NaN (inf: no ceiling), got {b}")
            if np.any(a > b):
                raise ValueError(f"{lo} must not exceed {hi}, got {a} > {b}")

    def check(self, n, m):
        if isinstance(self.q_mask, tuple) and len(self.q_mask) != n:
            raise ValueError(f"adaptive.q_mask must have one entry per tangent component ({n}), got {len(self.q_mask)}")
        for name, size, what in (("q_floor", n, "tangent"), ("q_ceiling", n, "tangent"),
                                 ("r_floor", m, "measurement"), ("r_ceiling", m, "measurement")):
            v = concrete(getattr(self, name))
            if v is not None and v.ndim and v.shape != (size,):
                raise ValueError(f"adaptive.{name} must be a scalar or one value per {what} component ({size},), "
                                 f"got shape {v.shape}")

    def keeps_q_definite(self):
        floor = concrete(self.q_floor)  # K Ĉ Kᵀ has rank ≤ m: only a positive floor makes Q̂ definite
        return None if floor is None else bool(not self.adapts_q or np.all(floor > 0))

    def empty(self, m, dtype):
        return (jnp.zeros((self.window, m), dtype), jnp.zeros((self.window, m), dtype))

    def entry(self, state, inn):
        o = inn.observed.astype(inn.v.dtype)
        return (inn.v * o, o)

    def estimate(self, state, inn, active):
        v, S, R = inn.v, inn.S, inn.R
        C_hat = psd_project(jnp.where(active, window_cov(state), jnp.eye(v.shape[0], dtype=v.dtype)))
        Q, R_new = state.Q_add, state.R_add
        if self.adapts_q:
            K = gain(inn)[0]  # (n, m), zero columns where unobserved
            Q = symmetrize(K @ C_hat @ K.T) / jnp.maximum(state.steps, 1).astype(v.dtype)
            if self.q_mask is not None:  # a principal submatrix: still PSD
                keep = jnp.diagonal(inn.Q_model) > 0 if self.q_mask == "model" else jnp.asarray(self.q_mask)
                Q = Q * (keep[:, None] & keep[None, :])
            Q = bound(Q, self.q_floor, self.q_ceiling)
        if self.adapts_r:
            R_hat = psd_project(C_hat - (S - R))
            # a component observed in fewer window entries than the estimates need keeps the
            # model's R: block-diagonal with the estimated block, so still PSD
            seen = state.buffer[1].sum(axis=0) >= self.needed
            both = seen[:, None] & seen[None, :]
            R_hat = jnp.where(both, R_hat, jnp.where(~seen[:, None] & ~seen[None, :], inn.R_model, 0.0))
            floor = jnp.maximum(jnp.asarray(self.r_floor, v.dtype), self.r_floor_scale * jnp.diagonal(inn.R_model))
            R_new = bound(R_hat, floor, self.r_ceiling)
        return eqx.tree_at(lambda s: (s.Q_add, s.R_add, s.q_on, s.r_on), state,
                           (Q, R_new, state.q_on | self.adapts_q, state.r_on | self.adapts_r))


def compose_transition(state: AdaptiveState, P: Array, C: Array, F: Array | None) -> AdaptiveState:
    """One prediction from covariance P (n, n) composed into the interval's transition Φ, the
    first two entries of ``state.aux`` (Φ, and P⁺ of the last entry: the prior before any);
    F (n, n) the step's Jacobian, else the statistical linearization Cᵀ P⁻¹ from C = Cov(x_{k-1}, x_k)."""
    if F is None:
        F = cho_solve(cholesky(P), C).T
    Phi, P_last, *rest = state.aux
    P_last = jnp.where((state.count == 0) & (state.steps == 0), P, P_last)
    return eqx.tree_at(lambda s: (s.steps, s.aux), state, (state.steps + 1, (F @ Phi, P_last, *rest)))


def gain(inn: Innovation) -> tuple[Array, Array, Array]:
    """The entry's gain K (n, m), S (m, m) (the identity where unobserved) and the observed
    pairs (m, m) as 0/1: K is zero in the unobserved columns."""
    o = inn.observed.astype(inn.v.dtype)
    both = o[:, None] * o[None, :]
    S = jnp.where(both > 0, inn.S, jnp.eye(o.shape[0], dtype=o.dtype))
    return cho_solve(cholesky(S), (inn.C * o[None, :]).T).T, S, both


class SageHusa(Adaptation):
    """Sage-Husa's recursive noise estimator with a forgetting factor (Sage & Husa 1969, in the
    fading-memory form): after entry k = 0, 1, … with weight d = (1 − b) / (1 − b^{k+1}),

        R̂ ← (1 − d) R̂ + d (v vᵀ − (S − R)),    Q̂ ← (1 − d) Q̂ + d (K v vᵀ Kᵀ + P⁺ − Φ P⁺_last Φᵀ) / steps,

    Φ the interval's transition since the last entry (its ``steps`` predictions). The estimates
    go in force after ``min_entries`` entries, projected onto the positive-semidefinite cone;
    R̂'s diagonal is at least ``r_floor_scale`` of the model's R, and a component observed in
    fewer than ``min_entries`` entries keeps the model's R. Q̂'s increment is, in expectation,
    the Q in force plus K (E[v vᵀ] − S) Kᵀ: it corrects Q only along the gain's directions, so
    states the fixes see only through the dynamics are corrected through their gain alone
    (measured against the other methods in ``benchmarks/results/adaptive_methods``).

    adapt: 'Q' (default), 'R' or 'both'. forgetting: b in (0, 1] (1: the running mean of every
    entry; 0.98: about the last 50). min_entries: entries before the estimates are used (default
    10). r_floor_scale: see above. ``window`` is unused (the estimates are recursive).
    """

    window: int = eqx.field(static=True, default=1)
    min_entries: int | None = eqx.field(static=True, default=10)
    forgetting: Any = 0.98
    r_floor_scale: Any = 0.01

    def __check_init__(self):
        if self.adapt not in ADAPT:
            raise ValueError(f"adapt must be one of {ADAPT}, got {self.adapt!r}")
        if isinstance(self.min_entries, bool) or not isinstance(self.min_entries, (int, np.integer)) \
                or self.min_entries < 1:
            raise ValueError(f"min_entries must be a positive integer, got {self.min_entries!r}")
        b = concrete(self.forgetting)
        if b is not None and (b.ndim or not np.isfinite(b) or not 0 < b <= 1):
            raise ValueError(f"forgetting must be a number in (0, 1] (the weight kept by the past estimate), got "
                             f"{self.forgetting!r}")
        scale = concrete(self.r_floor_scale)
        if scale is not None and (scale.ndim or not np.isfinite(scale) or not 0 <= scale < 1):
            raise ValueError(f"r_floor_scale must be a number in [0, 1), got {self.r_floor_scale!r}")

    def keeps_q_definite(self):
        return not self.adapts_q  # the projected Q̂ may be singular

    def empty(self, m, dtype):
        return jnp.zeros((1,), dtype)

    def init(self, n, m, dtype):
        s = super().init(n, m, dtype)
        z = jnp.zeros
        return eqx.tree_at(lambda s: s.aux, s, (jnp.eye(n, dtype=dtype), z((n, n), dtype), z((n, n), dtype),
                                                z((m, m), dtype), z((m,), dtype)))

    def predicted(self, state, P, C, Q_model, F=None):
        return compose_transition(state, P, C, F)

    def update(self, state, inn):
        Phi, P_last, Q_hat, R_hat, seen = state.aux
        K, S, both = gain(inn)
        o = inn.observed.astype(inn.v.dtype)
        v = inn.v * o
        P = symmetrize(inn.P_pred - K @ (S * both) @ K.T) if inn.conditioned else inn.P_pred
        k = state.count.astype(v.dtype)
        b = jnp.asarray(self.forgetting, v.dtype)
        d = jnp.where(b < 1, (1 - b) / (1 - b ** (k + 1)), 1 / (k + 1))
        Kv = K @ v
        steps = jnp.maximum(state.steps, 1).astype(v.dtype)
        Q_hat = (1 - d) * Q_hat + d * symmetrize(jnp.outer(Kv, Kv) + P - Phi @ P_last @ Phi.T) / steps
        R_hat = jnp.where(both > 0, (1 - d) * R_hat + d * (jnp.outer(v, v) - (inn.S - inn.R)), R_hat)
        seen = seen + o
        count = state.count + 1
        Q_add, R_add = state.Q_add, state.R_add
        if self.adapts_q:
            Q_add = psd_project(Q_hat)
        if self.adapts_r:
            ok = seen >= self.needed
            okk = ok[:, None] & ok[None, :]
            R_est = jnp.where(okk, psd_project(jnp.where(okk, R_hat, jnp.eye(o.shape[0], dtype=v.dtype))),
                              jnp.where(~ok[:, None] & ~ok[None, :], inn.R_model, 0.0))
            R_add = bound(R_est, self.r_floor_scale * jnp.diagonal(inn.R_model), jnp.inf)
        active = count >= self.needed
        new = eqx.tree_at(lambda s: (s.count, s.steps, s.Q_add, s.R_add, s.q_on, s.r_on, s.aux), state,
                          (count, jnp.zeros_like(state.steps), jnp.where(active, Q_add, state.Q_add),
                           jnp.where(active, R_add, state.R_add), state.q_on | (active & self.adapts_q),
                           state.r_on | (active & self.adapts_r),
                           (jnp.eye(P.shape[0], dtype=P.dtype), P, Q_hat, R_hat, seen)))
        entered = jnp.any(inn.observed)
        return jax.tree_util.tree_map(lambda a, b_: jnp.where(entered, a, b_), new, state)


def window_cov(state: AdaptiveState) -> Array:
    """Ĉ (m, m): Σ u uᵀ over the window, each entry divided by the number of window entries in
    which both its components were observed (an entry never observed stays 0)."""
    U, seen = state.buffer
    return (U.T @ U) / jnp.maximum(seen.T @ seen, 1.0)


def bound(M: Array, floor, ceiling) -> Array:
    """M (k, k) PSD with its diagonal brought into [floor, ceiling] (scalars or (k,)): rows and
    columns whose variance exceeds the ceiling are scaled down, then variance is added to the
    diagonal entries below the floor. The result stays PSD."""
    d = jnp.diagonal(M)
    floor = jnp.broadcast_to(jnp.asarray(floor, M.dtype), d.shape)
    ceiling = jnp.broadcast_to(jnp.asarray(ceiling, M.dtype), d.shape)
    positive = d > 0
    ratio = jnp.where(positive, jnp.minimum(ceiling, d) / jnp.where(positive, d, 1.0), 1.0)
    s = jnp.sqrt(ratio)
    M = M * s[:, None] * s[None, :]
    return M + jnp.diag(jnp.maximum(floor - jnp.diagonal(M), 0.0))
