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

from .path import SIN_INTEGRAL_180, Path, PathBuilder
from ..nav.imu import DEG, Increments
from .truth import Truth, generate

Array = jax.Array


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


def _serpentine(b: PathBuilder, straights: int, total: float, spacing: float, speed: float) -> PathBuilder:
    """``straights`` equal straights joined by 180° turns alternating right and left, each
    turn moving ``spacing`` sideways, with the straights sized so the path is ``total`` long."""
    turn_len = spacing / SIN_INTEGRAL_180
    straight = (total - (straights - 1) * turn_len) / straights
    if straight <= 0:
        raise ValueError(f"total length {total} m is too short for {straights - 1} turns of {turn_len:.2f} m")
    for i in range(straights - 1):
        b.straight(straight, speed).u_turn(spacing, speed, 1.0 if i % 2 == 0 else -1.0)
    return b.straight(straight, speed)


def meander(speed: float = 0.5, straight: float = 20.0, spacing: float = 2.0, turns: int = 18,
            rate: float = 50.0, lat: float = 40.0, lon: float = -105.0, h: float = 200.0,
            heading: float = 0.0) -> Scenario:
    """The simulated survey (report §3): planar meandering sweeps at ``speed`` [m/s],
    ``turns`` 180° turns alternating right and left between ``turns + 1`` straights of
    ``straight`` [m], lanes ``spacing`` [m] apart, IMU at ``rate`` [Hz], starting at
    ``lat``, ``lon`` [deg], ``h`` [m] heading ``heading`` [deg]. Defaults (the report gives
    none): 20 m straights, 2 m lanes, 40° N, 200 m; 885 s (the digest's ~873 s is for circular
    turns; jaxnav's turns ramp their rate in and out, see :mod:`jaxnav.sim.path`)."""
    b = PathBuilder(1.0 / rate, heading * DEG)
    total = (turns + 1) * straight + turns * spacing / SIN_INTEGRAL_180
    return _scenario("meander", _serpentine(b, turns + 1, total, spacing, speed), lat, lon, h)


def cart_lab(speed: float = 0.076, marks: int = 28, mark_spacing: float = 0.3048, turn_radius: float = 0.65,
             start: float = 0.695, rate: float = 100.0, lat: float = 40.0, lon: float = -83.0,
             h: float = 220.0) -> Scenario:
    """The laboratory cart course (report §4): ``marks`` ground marks ``mark_spacing`` [m]
    (12 in) apart along a closed loop of 4 straights and 4 right-hand 90° turns (mean radius
    ``turn_radius`` [m]), starting ``start`` [m] into a straight, at ``speed`` [m/s] (about 4 s
    between marks), IMU at ``rate`` [Hz]. ``Scenario.marks`` holds the times at the marks
    (updates at every 2nd or 3rd mark give the report's ~8 s and ~12 s outages).

    The report gives neither the radius nor where the marks lie; its comparison counts
    (§4.2.1: 8 straight and 6 curved skipped marks per run with a fix at every 2nd mark, 9 and
    9 at every 3rd) fix them here: with marks evenly along the loop, 0.65 m and a start from
    0.66 to 0.73 m give both counts (each turn about as long as each straight, 3-4 marks in
    each; the first and last marks on a straight). No start gives them with the marks a
    straight's end, and no radius with 28 distinct marks round a loop of 28 spacings."""
    total = (marks - 1) * mark_spacing
    turn_len = 0.5 * math.pi * turn_radius
    straight = total / 4 - turn_len
    if not 0 <= start < straight:
        raise ValueError(f"start must be in [0, {straight:.3f}) m (within the first straight), got {start!r}")
    b = PathBuilder(1.0 / rate).straight(straight - start, speed)
    for i in range(4):
        b.turn(0.5 * math.pi, speed, turn_len)
        if i < 3:
            b.straight(straight, speed)
    if start > 0:
        b.straight(start, speed)
    # Marks evenly along the built loop (its length differs from (marks−1)·spacing only by the
    # rounding of segment durations to whole IMU intervals).
    return _scenario("cart_lab", b, lat, lon, h, marks=np.linspace(0.0, b.build().duration, marks))


def handheld_sweep(length: float = 7.2, duration: float = 22.0, straights: int = 6, spacing: float = 0.3,
                   rate: float = 100.0, lat: float = 40.0, lon: float = -83.0, h: float = 220.0,
                   curved_deg: float = 20.0) -> Scenario:
    """Hand-held detector sweep (report §4): ``straights`` passes joined by 180° turns
    (``spacing`` [m] apart, jaxnav's choice), ``length`` [m] in ``duration`` [s]. Epochs are
    curved where the heading is at least ``curved_deg`` from both adjoining straights."""
    b = PathBuilder(1.0 / rate)
    _serpentine(b, straights, length, spacing, length / duration)
    return _scenario("handheld_sweep", b, lat, lon, h, curved_threshold=curved_deg * DEG)


def handheld_swing(length: float = 5.6, duration: float = 14.0, straights: int = 5, spacing: float = 0.3,
                   rate: float = 100.0, lat: float = 40.0, lon: float = -83.0, h: float = 220.0,
                   curved_deg: float = 20.0, arc_deg: float = 30.0) -> Scenario:
    """Hand-held swing (report §4): the detector swung side to side in arcs while the operator
    walks, 5 passes ("straights") and 4 turnarounds ("curves"), 5.6 m in 14 s.

    Each pass is an arc turning by ``arc_deg`` that bulges in the walking direction (an arc
    about the operator, radius pass length / arc: 1.4 m by default), alternately right and left;
    each turnaround is a 180° turn forward by ``spacing`` [m] (so the walk advances that much
    per pass). Turn rates roll in and out smoothly (see :mod:`jaxnav.sim.path`), so the
    acceleration is continuous. By the report's rule (curved where the heading is at least
    ``curved_deg`` from both ends of its segment) an arc under 2·curved_deg counts straight, as
    the report counts the swing; a 45° arc would be "curved" in its middle."""
    if not 0 <= arc_deg < 2 * curved_deg:
        raise ValueError(f"arc_deg={arc_deg} must be in [0, 2·curved_deg = {2 * curved_deg}) for the passes to "
                         "count as straights")
    arc = arc_deg * DEG
    b = PathBuilder(1.0 / rate, heading0=math.pi / 2 - arc / 2)  # the first pass eastward, bulging north
    turn_len = spacing / SIN_INTEGRAL_180
    pass_len = (length - (straights - 1) * turn_len) / straights
    if pass_len <= 0:
        raise ValueError(f"length {length} m is too short for {straights - 1} turnarounds of {turn_len:.2f} m")
    speed = length / duration
    for i in range(straights):
        side = 1.0 if i % 2 == 0 else -1.0
        b.turn(side * arc, speed, pass_len)
        if i < straights - 1:
            b.u_turn(spacing, speed, -side)  # forward, into the bulge
    return _scenario("handheld_swing", b, lat, lon, h, curved_threshold=curved_deg * DEG)


def _racetrack(b: PathBuilder, total: float, straight: float, width: float, spacing: float, speed: float) -> PathBuilder:
    """Survey lanes ``spacing`` [m] apart across a range ``width`` [m] wide, flown as a racetrack:
    each lane is followed by the one half the range away (0, w/2, s, w/2 + s, …, then from the
    start again), so every end turn is a large right-hand 180° turn of 10-22 m (a towed array or
    a cart cannot turn into the next lane). The number of lanes whose length comes closest to
    ``straight`` [m] for a path ``total`` [m] long."""
    half = spacing * max(1, round(width / 2 / spacing))
    pairs = max(1, round(half / spacing))
    lane = lambda i: (i // 2 % pairs) * spacing + (i % 2) * half  # noqa: E731

    def turns(n):
        return [abs(lane(i + 1) - lane(i)) for i in range(n - 1)]

    def lane_length(n):
        return (total - sum(turns(n)) / SIN_INTEGRAL_180) / n

    n = min(range(1, max(2, int(total // straight) + 2)), key=lambda k: abs(lane_length(k) - straight))
    gaps, length = turns(n), lane_length(n)
    if length <= 0:
        raise ValueError(f"total length {total} m is too short for one lane")
    for g in gaps:
        b.straight(length, speed).u_turn(g, speed, 1.0)
    return b.straight(length, speed)


# The report's field tests (§4.4): platform, speed [m/s] and length [m] of each.
FIELD_TESTS = {2: ("towed", 1.85, 2016.0), 5: ("cart", 0.95, 398.0), 6: ("cart", 1.0, 352.0), 7: ("towed", 1.9, 514.0)}


def field(test: int = 2, speed: float | None = None, length: float | None = None, straight: float = 80.0,
          width: float = 24.0, spacing: float = 2.0, rate: float = 100.0, lat: float = 38.4, lon: float = -77.1,
          h: float = 10.0) -> Scenario:
    """A field test of the report (§4.4, NRL's Blossom Point range, about 84 m × 24 m): straight
    survey lanes of about ``straight`` [m] joined by large end turns (:func:`_racetrack`,
    jaxnav's geometry: the report shows the tracks only as a figure). ``test`` picks speed and
    length from :data:`FIELD_TESTS` (2: towed array, 1.85 m/s, 2016 m; 5: cart, 0.95 m/s, 398 m;
    6: cart, 1.0 m/s, 352 m; 7: towed, 1.9 m/s, 514 m); ``speed``, ``length`` override them.
    IMU at ``rate`` [Hz]; position of the range approximate."""
    if test not in FIELD_TESTS:
        raise ValueError(f"test must be one of {sorted(FIELD_TESTS)}, got {test!r}")
    _, v, total = FIELD_TESTS[test]
    v = v if speed is None else speed
    total = total if length is None else length
    b = PathBuilder(1.0 / rate)
    return _scenario(f"field_test{test}", _racetrack(b, total, straight, width, spacing, v), lat, lon, h)


def towed_field(speed: float = 1.85, length: float = 2016.0, **kw) -> Scenario:
    """Towed-array field run (report §4, MTADS, Test 2): :func:`field` with its speed and length."""
    return field(2, speed, length, **kw)


def cart_field(speed: float = 0.95, length: float = 398.0, **kw) -> Scenario:
    """Cart field run (report §4, Test 5): :func:`field` with its speed and length."""
    return field(5, speed, length, **kw)


def imu_at(sc: Scenario, r_b) -> tuple[Truth, Increments]:
    """The truth and error-free increments of an IMU mounted at ``r_b`` (3,) [m] (body axes,
    forward-right-down, from the scenario's reference point) on the scenario's platform: for
    several IMUs (the field system's two) or an IMU away from the point the path describes."""
    tr = sc.truth
    truth, imu = generate(sc.path, tr.lat[0], tr.lon[0], tr.h[0], tr.euler[0, 0], tr.euler[0, 1], imu_point=r_b)
    return eqx.tree_at(lambda t: t.curved, truth, tr.curved), imu


def static(duration: float = 1000.0, rate: float = 100.0, lat: float = 40.0, lon: float = -105.0,
           h: float = 200.0, roll: float = 0.0, pitch: float = 0.0, heading: float = 0.0) -> Scenario:
    """A stationary IMU (report §4 static tests: 1000 s at 100 Hz) at attitude
    (roll, pitch, heading) [deg]."""
    b = PathBuilder(1.0 / rate, heading * DEG).stop(duration)
    return _scenario("static", b, lat, lon, h, roll=roll * DEG, pitch=pitch * DEG)


def cube_down_directions() -> np.ndarray:
    """The 26 body directions that point down in a multi-position calibration (Shin &
    El-Sheimy 2002): 6 faces, 8 corners and 12 edges of the IMU cube, as unit vectors (26, 3)."""
    dirs = [v for v in np.array(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1])).reshape(3, -1).T if np.any(v)]
    dirs = sorted(dirs, key=lambda v: (np.count_nonzero(v), tuple(v)))
    return np.array([v / np.linalg.norm(v) for v in dirs])


def multi_position(duration: float = 300.0, rate: float = 100.0, lat: float = 40.0, h: float = 200.0,
                   heading: float = 0.0) -> tuple[Array, Increments]:
    """The 26-attitude static calibration set: for each direction of
    :func:`cube_down_directions` a static attitude with that body direction down, held for
    ``duration`` [s] at ``rate`` [Hz]. Returns euler (26, 3) [rad] and batched error-free
    increments (fields with leading axis 26). Static, so the increments are exact in closed
    form: Δv = −C_bn g^n Δt, Δθ = C_bn ω_ie^n Δt."""
    from ..nav import earth
    from ..nav.attitude import euler_to_dcm

    d = cube_down_directions()
    euler = np.stack([np.arctan2(d[:, 1], d[:, 2]), np.arcsin(-d[:, 0]), np.full(26, heading * DEG)], axis=1)
    dt = 1.0 / rate
    T = round(duration * rate)
    C_bn = jax.vmap(lambda e: euler_to_dcm(e).T)(jnp.asarray(euler))
    g_n = earth.gravity_ned(jnp.asarray(lat * DEG), jnp.asarray(h))
    w_n = earth.earth_rate_ned(jnp.asarray(lat * DEG))
    dv = jnp.broadcast_to((-C_bn @ g_n * dt)[:, None, :], (26, T, 3))
    dth = jnp.broadcast_to((C_bn @ w_n * dt)[:, None, :], (26, T, 3))
    return jnp.asarray(euler), Increments(jnp.full((26, T), dt), dv, dth)
