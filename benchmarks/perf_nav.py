"""Speed of the navigation side: mechanizing an hour of 100 Hz IMU data, and generating a
1000-seed Monte Carlo batch of corrupted meander increments.

    python benchmarks/perf_nav.py [--seeds 1000] [--chunk 100]

Prints compile and run times separately (medians of --repeats runs after compilation).
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

from _common import Report, compile_timed, results_dir, timed  # noqa: E402
from jaxnav.nav import imu as I  # noqa: E402
from jaxnav.nav.mechanization import NavState, mechanize  # noqa: E402
from jaxnav.sim import scenarios  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=1000)
    ap.add_argument("--chunk", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=None, help="output folder (default benchmarks/results/perf_nav/)")
    a = ap.parse_args(argv)

    t = time.perf_counter()
    sc = scenarios.static(duration=3600.0, rate=100.0)
    gen_s = time.perf_counter() - t
    tr, imu = sc.truth, sc.imu
    s0 = NavState(tr.lat[0], tr.lon[0], tr.h[0], tr.v_ned[0], tr.q_nb[0])
    run = jax.jit(lambda s, dv, dth, dt: mechanize(s, dv, dth, dt, every=100))
    c, comp = compile_timed(run, s0, imu.dv, imu.dtheta, imu.dt)
    mech = timed(c, s0, imu.dv, imu.dtheta, imu.dt, repeats=a.repeats)[0]
    say = Report()
    say(f"1 h at 100 Hz ({imu.dt.shape[0]} steps): truth+increments {gen_s:.2f} s; mechanization compile "
          f"{comp:.2f} s, run {mech:.3f} s ({mech / imu.dt.shape[0] * 1e6:.2f} µs/step)")

    t = time.perf_counter()
    m = scenarios.meander()
    gen_m = time.perf_counter() - t
    T = m.imu.dt.shape[0]
    grade = I.GRADES["HG1700"]
    batch = jax.jit(lambda keys: I.corrupt_batch(keys, m.imu, grade, gyro_law=I.APD(0.25).standardized,
                                                 accel_law=I.APD(0.75).standardized)[0])
    keys = jax.random.split(jax.random.PRNGKey(0), a.seeds)
    chunk = min(a.chunk, a.seeds)
    cb, comp_b = compile_timed(batch, keys[:chunk])

    def all_chunks(keys):
        # Reduce each chunk to a checksum so the benchmark measures generation, not a 4 GB copy.
        return [cb(keys[i:i + chunk]).dv.sum() for i in range(0, a.seeds - a.seeds % chunk, chunk)]

    gen_b = timed(all_chunks, keys, repeats=a.repeats)[0]
    per_chunk_mb = chunk * T * 6 * 8 / 2**20
    say(f"meander truth+increments ({T} steps) {gen_m:.2f} s; {a.seeds} seeds (APD noise, HG1700) in chunks of "
          f"{chunk} ({per_chunk_mb:.0f} MB each): compile {comp_b:.2f} s, run {gen_b:.2f} s "
          f"({gen_b / a.seeds * 1e3:.2f} ms/seed)")
    say.write(results_dir(__file__, a.out), "perf_nav", "Mechanization and IMU error generation",
              {"args": vars(a), "mechanization": {"steps": int(imu.dt.shape[0]), "compile_s": comp, "run_s": mech},
               "corruption": {"seeds": a.seeds, "chunk": chunk, "compile_s": comp_b, "run_s": gen_b}})


if __name__ == "__main__":
    main()
