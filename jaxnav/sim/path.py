"""Planar paths built from straight and turning segments, as smooth functions of time.

A path is a table of segments, each of a duration τ_i, a speed v_i and a heading change Δψ_i
(0 for a straight). Within a turn the heading follows ψ(t) = ψ_i + Δψ_i σ(u), u = (t − t_i)/τ_i,
where the turn rate σ'(u) rises from zero along a half cosine over the first fraction ε of the
turn, stays constant (a circular arc), and falls back over the last ε. Rate and angular
acceleration vanish at both ends, so velocity, acceleration and angular rate are continuous
everywhere (a plain circular arc would make the centripetal acceleration jump at each
junction, which no strapdown algorithm integrates accurately), while the turn stays close to
the circular one the report describes. Segment durations are
rounded to whole IMU intervals so that every junction falls on an IMU epoch and quadrature over
an interval never straddles one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array


RAMP = 0.1  # fraction ε of a turn spent rolling in (and out) of the constant turn rate


def smooth_step(u, eps: float = RAMP, xp=jnp):
    """σ(u) on [0, 1]: σ(0)=0, σ(1)=1, σ' and σ'' zero at both ends, σ' constant between."""

    def ramp(x):  # ∫₀ˣ (1 − cos(πs/ε))/2 ds
        return 0.5 * x - eps / (2 * math.pi) * xp.sin(math.pi * x / eps)

    mid = ramp(eps) + (u - eps)
    val = xp.where(u < eps, ramp(u), xp.where(u > 1 - eps, 1 - eps - ramp(1 - u), mid))
    return val / (1 - eps)


def _lateral_integral() -> float:
    """∫₀¹ sin(πσ(u)) du: sideways advance of a 180° turn per unit path length (2/π for a
    circular arc), by Gauss-Legendre on the three smooth pieces."""
    x, w = np.polynomial.legendre.leggauss(60)
    total = 0.0
    for a, b in ((0.0, RAMP), (RAMP, 1 - RAMP), (1 - RAMP, 1.0)):
        u = a + (b - a) * 0.5 * (x + 1)
        total += 0.5 * (b - a) * w @ np.sin(np.pi * smooth_step(u, xp=np))
    return float(total)


SIN_INTEGRAL_180 = _lateral_integral()


@dataclass
class PathBuilder:
    """Collects segments; ``dt`` is the IMU interval to which durations are rounded."""

    dt: float
    heading0: float = 0.0
    durations: list = field(default_factory=list)
    speeds: list = field(default_factory=list)
    turns: list = field(default_factory=list)
    start_speeds: list = field(default_factory=list)

    def straight(self, length: float, speed: float) -> "PathBuilder":
        return self._add(length / speed, speed, 0.0)

    def stop(self, duration: float) -> "PathBuilder":
        return self._add(duration, 0.0, 0.0)

    def accelerate(self, speed: float, duration: float) -> "PathBuilder":
        """A straight over ``duration`` [s] on which the speed goes from the previous segment's
        to ``speed`` [m/s] along the smooth step (acceleration and its rate continuous)."""
        return self._add(duration, speed, 0.0, start=self.speeds[-1] if self.speeds else 0.0)

    def turn(self, angle: float, speed: float, length: float) -> "PathBuilder":
        """A turn of ``angle`` [rad] (positive = clockwise seen from above, NED) over a path
        ``length`` [m]."""
        return self._add(length / speed, speed, angle)

    def u_turn(self, spacing: float, speed: float, direction: float = 1.0) -> "PathBuilder":
        """A 180° turn that moves the path sideways by ``spacing`` [m] (the lane spacing)."""
        return self.turn(direction * math.pi, speed, spacing / SIN_INTEGRAL_180)

    def _add(self, duration, speed, angle, start=None):
        steps = max(1, round(duration / self.dt))
        self.durations.append(steps * self.dt)
        self.speeds.append(speed)
        self.turns.append(angle)
        self.start_speeds.append(speed if start is None else start)
        return self

    def build(self) -> "Path":
        dur = np.asarray(self.durations)
        turns = np.asarray(self.turns)
        starts = np.concatenate([[0.0], np.cumsum(dur)[:-1]])
        psi0 = self.heading0 + np.concatenate([[0.0], np.cumsum(turns)[:-1]])
        return Path(jnp.asarray(starts), jnp.asarray(dur), jnp.asarray(np.asarray(self.speeds)),
                    jnp.asarray(psi0), jnp.asarray(turns), self.dt,
                    None if self.start_speeds == self.speeds else jnp.asarray(np.asarray(self.start_speeds, float)))


@dataclass(frozen=True)
class Path:
    """Segment table: start times (S,), durations (S,), speeds (S,) [m/s], start headings (S,)
    and heading changes (S,) [rad]; ``dt`` the IMU interval; start_speeds (S,) [m/s]: where a
    segment's speed ramps from it to its speed (None: constant speeds)."""

    starts: Array
    durations: Array
    speeds: Array
    heading0: Array
    turns: Array
    dt: float
    start_speeds: Array | None = None

    @property
    def duration(self) -> float:
        return float(self.starts[-1] + self.durations[-1])

    @property
    def steps(self) -> int:
        return round(self.duration / self.dt)

    @property
    def length(self) -> float:
        v0 = self.speeds if self.start_speeds is None else self.start_speeds
        return float(0.5 * (v0 + self.speeds) @ self.durations)  # a ramp's mean speed: the step is symmetric

    @property
    def n_turns(self) -> int:
        return int(np.count_nonzero(np.asarray(self.turns)))

    def segment(self, t: Array) -> Array:
        """Index of the segment containing time t (the last one for t at its end)."""
        return jnp.clip(jnp.searchsorted(self.starts, t, side="right") - 1, 0, self.starts.shape[0] - 1)

    def heading_speed(self, t: Array, seg: Array | None = None) -> tuple[Array, Array]:
        """Heading ψ [rad] and speed [m/s] at time t; ``seg`` forces the segment (for times at
        a junction seen from one side)."""
        i = self.segment(t) if seg is None else seg
        u = jnp.clip((t - self.starts[i]) / self.durations[i], 0.0, 1.0)
        s, v = smooth_step(u), self.speeds[i]
        if self.start_speeds is not None:  # a path with speed ramps
            v = self.start_speeds[i] + (v - self.start_speeds[i]) * s
        return self.heading0[i] + self.turns[i] * s, v

    def curved(self, t: Array, threshold: float | None = None) -> Array:
        """True in turns. With ``threshold`` [rad], only where the heading is at least that far
        from the headings of both straights the turn joins (the hand-held tests' rule)."""
        i = self.segment(t)
        in_turn = self.turns[i] != 0
        if threshold is None:
            return in_turn
        psi, _ = self.heading_speed(t)
        from_start = jnp.abs(psi - self.heading0[i])
        to_end = jnp.abs(self.heading0[i] + self.turns[i] - psi)
        return in_turn & (from_start >= threshold) & (to_end >= threshold)
