"""Bad input to the mechanization and the readers: errors that name the argument, or the file
and line, never a silently shifted or truncated record."""

import struct

import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav import io
from jaxnav.io.errors import DataError
from jaxnav.nav.mechanization import NavState, mechanize

S0 = NavState(jnp.array(0.7), jnp.array(0.1), jnp.array(10.0), jnp.zeros(3), jnp.array([1.0, 0.0, 0.0, 0.0]))
DV = np.tile([0.0, 0.0, -9.8 * 0.01], (10, 1))
DTH = np.zeros((10, 3))


def test_mechanize_refuses_bad_increments_steps_and_states():
    bad = DV.copy()
    bad[3, 1] = np.nan
    cases = [
        (dict(dv=bad), ValueError, "dv contains non-finite values at steps 3"),
        (dict(dtheta=np.where(np.arange(10)[:, None] == 7, np.inf, DTH)), ValueError, "dtheta contains non-finite.*7"),
        (dict(dt=np.nan), ValueError, "dt must be finite and >= 0"),
        (dict(dt=-0.01), ValueError, "dt must be finite and >= 0"),
        (dict(dt=np.where(np.arange(10) == 4, -1e-3, 0.01)), ValueError, "dt must be finite.*steps 4"),
        (dict(every=0), ValueError, "every must be a positive integer"),
        (dict(every=3), ValueError, "every=3 must divide"),
        (dict(dv=DV[:, :2]), ValueError, r"shape \(T, 3\)"),
        (dict(state0=NavState(S0.lat, S0.lon, S0.h, S0.v_ned, jnp.zeros(4))), ValueError, "unit quaternion"),
        (dict(state0=NavState(jnp.array(2.0), S0.lon, S0.h, S0.v_ned, S0.q_nb)), ValueError, r"lat must be in"),
        (dict(state0=NavState(S0.lat, S0.lon, jnp.array(np.nan), S0.v_ned, S0.q_nb)), ValueError, "h contains non-finite"),
        (dict(dv=DV + 0j), TypeError, "dv is complex"),
    ]
    for kw, err, msg in cases:
        args = {"state0": S0, "dv": DV, "dtheta": DTH, "dt": 0.01, **kw}
        with pytest.raises(err, match=msg):
            mechanize(args.pop("state0"), args.pop("dv"), args.pop("dtheta"), args.pop("dt"), **args)
    out = mechanize(S0, DV, DTH, 0.01, every=np.int64(5))  # any integer type
    assert out.h.shape == (2,)


POS_HEAD = "%  GPST          latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)   sde(m)   sdu(m)  sdne(m)  " \
           "sdeu(m)  sdun(m) age(s)  ratio\n"


def pos_line(t="10:00:02.000", q="1", ns="9", sdn="0.01", day="2021/07/08"):
    return f"{day} {t}   35.000000000  139.000000000    40.0000   {q}  {ns}   {sdn}   0.0100   0.0200  " \
           "-0.0010   0.0000   0.0010   0.00    9.9\n"


def write_pos(tmp_path, lines, bom=False):
    p = tmp_path / "x.pos"
    p.write_bytes(("\ufeff" if bom else "").encode() + (POS_HEAD + "".join(lines)).encode())
    return p


def test_pos_reader_refuses_impossible_values_naming_the_line(tmp_path):
    good = [pos_line("10:00:00.000"), pos_line("10:00:01.000")]
    cases = [
        (pos_line("25:61:00.000"), "bad date/time"),
        (pos_line("10:00:99.999"), "bad date/time"),
        (pos_line("10:00:60.000"), "bad date/time"),
        (pos_line(day="2021/02/30"), "bad date/time"),
        (pos_line(day="2021/13/01"), "bad date/time"),
        (pos_line(q="2.9"), r"Q \(quality\) must be a whole number"),
        (pos_line(q="0"), r"Q \(quality\) must be a whole number >= 1"),
        (pos_line(ns="7.5"), r"ns \(satellites\) must be a whole number"),
        (pos_line(sdn="-0.01"), "sdn is a standard deviation and must be >= 0"),
    ]
    for bad, msg in cases:
        p = write_pos(tmp_path, good + [bad])
        with pytest.raises(DataError, match=msg) as e:
            io.read_pos(p)
        assert e.value.line == 4  # header, two good lines, then the bad one


def test_pos_reader_reads_through_a_byte_order_mark(tmp_path):
    lines = [pos_line("10:00:00.000"), pos_line("10:00:01.000")]
    plain, bom = io.read_pos(write_pos(tmp_path, lines)), io.read_pos(write_pos(tmp_path, lines, bom=True))
    np.testing.assert_array_equal(plain.t, bom.t)
    assert bom.quality.dtype.kind == "i" and list(bom.quality) == [1, 1]


def test_csv_readers_refuse_negative_counts_fractional_quality_and_negative_sigma(tmp_path):
    imu = tmp_path / "imu.csv"
    imu.write_text("".join(f"{i * 0.01},0,0,9.8,0,0,0\n" for i in range(5)))
    cols = ("t", "ax", "ay", "az", "gx", "gy", "gz")
    for kw in ({"skip_first": -5}, {"skip_last": -1}, {"header": -1}, {"skip_first": 1.5}):
        with pytest.raises(ValueError, match=f"{next(iter(kw))} must be a non-negative integer"):
            io.read_imu_csv(imu, columns=cols, **kw)
    assert io.read_imu_csv(imu, columns=cols, skip_first=np.int64(1)).t.shape == (4,)
    fixes = tmp_path / "fixes.csv"
    fixes.write_text("t,lat,lon,h,sdn,q\n0,35,139,40,0.01,1\n1,35,139,40,-0.01,1\n")
    with pytest.raises(DataError, match="sdn is a standard deviation") as e:
        io.read_fixes_csv(fixes, columns=("t", "lat", "lon", "h", "sdn", "q"))
    assert e.value.line == 3
    fixes.write_text("t,lat,lon,h,q\n0,35,139,40,1\n1,35,139,40,2.9\n")
    with pytest.raises(DataError, match=r"q \(quality\) must be a whole number"):
        io.read_fixes_csv(fixes, columns=("t", "lat", "lon", "h", "q"))


def write_tag(path, ticks):
    head = b"TIMETAG RTKLIB demo5".ljust(60, b" ")
    body = struct.pack("<IId", 1000, 1625700000, 0.25) + b"".join(struct.pack("<II", t, 8 * i)
                                                                  for i, t in enumerate(ticks))
    path.write_bytes(head + body)


def test_time_tag_must_cover_the_log(tmp_path):
    """A tag cut on a record boundary reads fine by itself but stretches every IMU time: it is
    refused where it meets the log (the bundled logs' clocks agree with their tags to 3e-4)."""
    imu = tmp_path / "imu.csv"
    imu.write_text("".join(f"{1000 + 10 * i},0,0,9.8,0,0,0\n" for i in range(1001)))  # 10 s of ms clock
    cols = ("t", "ax", "ay", "az", "gx", "gy", "gz")
    tag = tmp_path / "imu.csv.tag"
    write_tag(tag, np.arange(0, 10001, 16).tolist() + [10000])
    log = io.read_imu_csv(imu, columns=cols, time_unit="ms", time_tag=io.read_tag(tag))
    np.testing.assert_allclose(log.t[-1] - log.t[0], 10.0, atol=1e-9)
    write_tag(tag, np.arange(0, 9000, 16).tolist())  # the last second of records lost
    with pytest.raises(DataError, match="the time tag covers 8.992 s but the log's clock spans 10.000 s"):
        io.read_imu_csv(imu, columns=cols, time_unit="ms", time_tag=io.read_tag(tag))
    tag.write_bytes(tag.read_bytes()[:-4])  # cut inside a record
    with pytest.raises(DataError, match="truncated"):
        io.read_tag(tag)
