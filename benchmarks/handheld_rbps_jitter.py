"""The hand-held RBPS with the report's split against its sampled states' process noise and N
(issue 39, item 4).

    python benchmarks/handheld_rbps_jitter.py [--runs 3] [--scales 1 100 10000] [--counts 20 200 2000] [--quick]

With the report's split (eqs 37-38: position, velocity and attitude sampled, the sensor errors in
each particle's Kalman filter) the RBPS is off by a metre on the sweep where the report has under
2 cm (``paper_particles``). Two explanations predict different things:
- **impoverishment**: over a 0.2 s interval the sampled states hardly diffuse (their process noise
  is the HG1900's velocity and angle random walks), so a fix can only select among particles
  that lie closer together than the error, never move them; the cloud collapses onto one path
  that drifts away. More jitter (the sampled states' process-noise variance ×100, ×10⁴) or more
  particles (N = 20, 200, 2000) then bring the error down to centimetres;
- **a defect** of the split or the interval model: the error stays at metres whatever the
  noise and N.

On the same runs and keys as ``paper_particles`` (its RBPS at ×1 and N = 20 is the same
computation), at 5 and 0.25 Hz fixes: the forward filter's and the smoother's 2-D error std at
the scored epochs (the report's score), and the cloud's health: its weighted position spread
[cm] beside the filter's position error [cm] (medians over the epochs and runs), the median
ESS / N at the fixes, and the smoother's support: the distinct particles among the N final
lineages at an epoch, / N, averaged over the epochs (path degeneracy: 1/N at the early epochs of
a long record, whatever the filter).

Writes benchmarks/results/handheld_rbps_jitter/handheld_rbps_jitter.{md,json}.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from functools import partial

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from _common import Report, parse_with_out, record_wall  # noqa: E402
from jaxnav.core.interval import blocks_of, interval  # noqa: E402
from jaxnav.core.montecarlo import monte_carlo, worker_pool  # noqa: E402
from jaxnav.core.metrics import section_std, standard_error  # noqa: E402
from jaxnav.experiments import handheld as H  # noqa: E402
from jaxnav.filters.rbpf import rbpf  # noqa: E402
from jaxnav.nav.handheld_model import handheld_model  # noqa: E402
from jaxnav.smoothers.particle import lineages, rbps  # noqa: E402


def jittered(setup: H.Setup, scale: float):
    """The report-split model with its sampled states' (position, velocity, attitude) process-noise
    variance ×``scale``: the velocity and angle random walks ×√scale; the sensor errors' random
    walks unchanged."""
    nav = setup.models["navigation"]
    d, (vrw, arw, srw) = nav.dynamics, nav.densities
    return handheld_model((d.lat0, d.lon0, d.h0), setup.dt, vrw * scale**0.5, arw * scale**0.5, setup.cfg.cam_sigma,
                          srw, split="navigation")


@partial(jax.jit, static_argnums=(0, 1, 2))
def _rbps(setup: H.Setup, scale: float, n: int, block_mask, prior, us, ys, key) -> dict:
    model = jittered(setup, scale)
    im, K = interval(model), setup.K
    k = jax.random.fold_in(key, H.METHODS.index("RBPS"))  # paper_particles' RBPS key
    res = rbpf(im, prior, ys[K - 1::K], key=k, num_particles=n, us=blocks_of(K, us), mask=block_mask,
               keep_particles=True)
    smoothed = rbps(im, res, us=blocks_of(K, us))
    p, w = model.position(res.particles.xn), jnp.exp(res.log_weights)  # (J, N, 2), (J, N)
    mean = jnp.einsum("jn,jnk->jk", w, p)
    spread = jnp.sqrt(jnp.einsum("jn,jn->j", w, jnp.sum((p - mean[:, None]) ** 2, -1)))
    paths = jnp.sort(lineages(res.ancestors), axis=1)  # (J, N): the final lineages' particle at each epoch
    return {"filter": model.position(res.mean), "smoother": model.position(smoothed.mean), "spread": spread,
            "ess": res.ess, "distinct": 1 + jnp.sum(paths[:, 1:] != paths[:, :-1], axis=1)}


@dataclass(frozen=True)
class Run:
    """One run of the report-split RBPS at one jitter ``scale`` and particle count ``n``."""

    setup: H.Setup
    scale: float
    n: int

    def __call__(self, key, block_mask):
        prior, us, ys = H._simulate(self.setup, key)
        return _rbps(self.setup, self.scale, self.n, block_mask, prior, us, ys, key)


def score(setup: H.Setup, rate: float, n: int, out: dict) -> dict:
    """Per run: the filter's and smoother's 2-D error std [cm] per section at the scored epochs,
    and the cloud's health."""
    truth = np.asarray(setup.x_true[setup.epochs, :2])
    scored = H.scored_epochs(setup, rate)
    fix = H.fix_mask(setup, rate)[setup.epochs - 1]
    row = {}
    for est in ("filter", "smoother"):
        for sec, sel in (("straight", ~setup.curved), ("curved", setup.curved)):
            row[f"{est}_{sec}"] = [100 * section_std(p - truth, scored & sel) for p in out[est]]
    err = np.linalg.norm(out["filter"] - truth, axis=-1)
    row["error_cm"] = float(100 * np.median(err))
    row["spread_cm"] = float(100 * np.median(out["spread"]))
    row["ess_fraction"] = float(np.median(out["ess"][:, fix]) / n)
    row["distinct_fraction"] = float(np.mean(out["distinct"]) / n)
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="runs (default 3, the first of paper_particles' five: RBPS(2000) takes ~3 min a run)")
    ap.add_argument("--scales", type=float, nargs="+", default=[1.0, 1e2, 1e4],
                    help="the sampled states' process-noise variance factors")
    ap.add_argument("--counts", type=int, nargs="+", default=[20, 200, 2000], help="particle counts N")
    ap.add_argument("--rates", type=float, nargs="+", default=[5.0, 0.25], help="fix rates [Hz]")
    ap.add_argument("--scenario", choices=("sweep", "swing"), default="sweep")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="1 run, N = 10 and 40, scales 1 and 100 (a smoke run)")
    args, folder = parse_with_out(ap, argv, __file__)
    if args.quick:
        args.runs, args.counts, args.scales = 1, [10, 40], [1.0, 1e2]
    t0 = time.time()
    setup = H.Setup(H.HandheldConfig(scenario=args.scenario, methods=("RBPS",)))
    say, out = Report(), {"args": vars(args), "rows": []}
    say(f"{args.scenario}, HG1900, 5 Hz camera (σ {100 * setup.cfg.cam_sigma:g} cm), {args.runs} runs on paper_particles' "
        "keys; RBPS with the report's split. 2-D error std [cm], mean ± s.e. over runs, straight / curved; "
        "cloud: median spread and filter error [cm], median ESS/N at the fixes, distinct particles of the final "
        "lineages per epoch / N (mean over epochs and runs)")
    head = (f"{'rate':>5} {'Q x':>7} {'N':>5} | {'filter straight':>15} {'filter curved':>15} | {'smoother straight':>17} "
            f"{'smoother curved':>15} | {'spread':>7} {'error':>7} {'ESS/N':>6} {'paths/N':>7} {'s':>5}")
    with worker_pool(args.workers) as pool:
        for rate in args.rates:
            say("\n" + head)
            fix = H.fix_mask(setup, rate)
            for scale in args.scales:
                for n in args.counts:
                    t = time.time()
                    res, timing = monte_carlo(Run(setup, scale, n), (jnp.asarray(fix[setup.K - 1::setup.K]),),
                                              runs=args.runs, chunk=1, seed=0, progress=False, pool=pool)
                    row = {"rate": rate, "scale": scale, "n": n, **score(setup, rate, n, res),
                           "compile_s": timing.compile_s, "run_s": timing.run_s}
                    out["rows"].append(row)
                    cells = [f"{np.mean(row[c]):6.2f} ± {standard_error(np.asarray(row[c])):5.2f}"
                             for c in ("filter_straight", "filter_curved", "smoother_straight", "smoother_curved")]
                    say(f"{rate:>5g} {scale:>7g} {n:>5} | {cells[0]:>15} {cells[1]:>15} | {cells[2]:>17} {cells[3]:>15} | "
                        f"{row['spread_cm']:>7.3f} {row['error_cm']:>7.2f} {row['ess_fraction']:>6.1%} "
                        f"{row['distinct_fraction']:>7.1%} {time.time() - t:>5.0f}")
    say.write(folder, "handheld_rbps_jitter", "The hand-held report-split RBPS against jitter and N", out)
    record_wall(folder, __file__, time.time() - t0, args.quick)


if __name__ == "__main__":
    main()
