"""What the tuning benchmarks share: the INS UKF of one run with given noise densities and α,
its negative log-likelihood in raw parameters, and the pre-update error scores."""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxnav as jn  # noqa: E402
from jaxnav.experiments import ins_study as S  # noqa: E402
from jaxnav.learn import alpha_from_raw  # noqa: E402
from jaxnav.nav.imu import GRADES  # noqa: E402

GRADE = GRADES["HG1700"]


def ukf(setup, prior, ys, us, vrw, arw, alpha):
    """The INS UKF of one run with the given densities and α, stored at the fixes."""
    model = setup.model.with_noise(vrw=vrw, arw=arw)
    return jn.ukf(model, prior, ys, us=us, mask=setup.step_mask, save_every=setup.K,
                  sigma_points=jn.ScaledSigmaPoints(alpha=alpha))


def nll_fn(setup):
    """NLL of one run's fixes as a function of raw parameters (log VRW, log ARW, α raw)."""
    def nll(p, prior, ys, us):
        return -ukf(setup, prior, ys, us, jnp.exp(p[0]), jnp.exp(p[1]), alpha_from_raw(p[2])).log_likelihood
    return nll


def scores(setup, p, keys) -> dict:
    """Pre-update 3-D error std [cm] on curved and straight fixes, mean over the runs of keys."""
    def one(key):
        prior, ys, us, _ = S.simulate_run(key, setup)
        return S.pre_update_errors(setup, ukf(setup, prior, ys, us, jnp.exp(p[0]), jnp.exp(p[1]), alpha_from_raw(p[2])))

    err = np.asarray(jax.jit(jax.vmap(one))(keys))
    curved = np.asarray(setup.curved)
    return {"curved_std_cm": float(100 * err[:, curved].std(axis=1, ddof=1).mean()),
            "straight_std_cm": float(100 * err[:, ~curved].std(axis=1, ddof=1).mean())}


def data_parser(doc: str):
    """The command line of a tuning benchmark that simulates its data: --runs and --turns."""
    import argparse

    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=2, help="simulated runs per data set")
    ap.add_argument("--turns", type=int, default=4, help="meander turns of the data (18: the full survey)")
    return ap
