"""The report's scenarios as functions with documented, overridable defaults.

Each returns a :class:`Scenario`: the truth at IMU epochs, the error-free increments and
metadata. Lengths the report does not give are jaxnav's choices, stated in each docstring
(REPORT-DIGEST.md §3-4).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .path import Path, PathBuilder
from .truth import Increments, Truth, generate

Array = jax.Array
DEG = math.pi / 180


class Scenario(eqx.Module):
    """name; truth (:class:`Truth`); imu (:class:`Increments`); path (segment table);
    marks: times [s] of ground marks or camera fixes where the scenario has them, else empty."""

    name: str = eqx.field(static=True)
    truth: Truth
    imu: Increments
    path: Path = eqx.field(static=True)
    marks: Array


def _scenario(name, builder, lat, lon, h, marks=None, **kw):
    path = builder.build()
    truth, imu = generate(path, lat * DEG, lon * DEG, h, **kw)
    return Scenario(name, truth, imu, path, jnp.zeros((0,)) if marks is None else jnp.asarray(marks))


def meander(speed: float = 0.5, straight: float = 20.0, spacing: float = 2.0, turns: int = 18,
            rate: float = 50.0, lat: float = 40.0, lon: float = -105.0, h: float = 200.0,
            heading: float = 0.0) -> Scenario:
    """The simulated survey (report §3): planar meandering sweeps at ``speed`` [m/s],
    ``turns`` 180° turns alternating left and right between ``turns + 1`` straights of
    ``straight`` [m], lanes ``spacing`` [m] apart, IMU at ``rate`` [Hz], starting at
    ``lat``, ``lon`` [deg], ``h`` [m] heading ``heading`` [deg]. Defaults (not given by the
    report): 20 m straights, 2 m lanes, 40° N, 200 m, about 873 s."""
    b = PathBuilder(1.0 / rate, heading * DEG)
    for i in range(turns):
        b.straight(straight, speed).u_turn(spacing, speed, 1.0 if i % 2 == 0 else -1.0)
    b.straight(straight, speed)
    return _scenario("meander", b, lat, lon, h)


def static(duration: float = 1000.0, rate: float = 100.0, lat: float = 40.0, lon: float = -105.0,
           h: float = 200.0, roll: float = 0.0, pitch: float = 0.0, heading: float = 0.0) -> Scenario:
    """A stationary IMU (report §4 static tests: 1000 s at 100 Hz) at attitude
    (roll, pitch, heading) [deg]."""
    b = PathBuilder(1.0 / rate, heading * DEG).stop(duration)
    return _scenario("static", b, lat, lon, h, roll=roll * DEG, pitch=pitch * DEG)
