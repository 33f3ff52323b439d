"""The switching term's measured share of the sliding-mode command on the pendulum with a
certified input bound (docs/METHOD.md section 12: the bound covers the PDC law and the
equivalent-control part of the sliding-mode law, not the switching term).

The pendulum is designed with `input_bound=100` N on the initial box |theta| <= 0.3 rad,
|theta'| <= 0.5 rad/s and its effort channel as a peak channel (as docs/OWN_PLANT.md does),
then simulated without its gust from `--cases` initial states of the box (vertices first)
over the uncertain parameter box, with the sliding-mode law. Along every saved trajectory the
command is split into its equivalent-control part (the same law with rho = 0) and the
switching part (the rest), both evaluated at the saved states:

- peak |u|, peak |u_eq| and peak |u_sw| over all cases and times;
- the switching share, max_t |u_sw| / max_t |u| per case (its median and maximum);
- the certified bound, and whether peak |u_eq| stays below it.

    python experiments/switching_share.py [--cases 1024]

Prints the figures and writes results/switching_share.json.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import tsfm_jax  # noqa: F401  (float64)
from tsfm_jax._io import write_json
from tsfm_jax.control import SlidingMode
from tsfm_jax.control.gain import AbstractGain
from tsfm_jax.core.initial_set import InitialSet
from tsfm_jax.design import design
from tsfm_jax.plants import InvertedPendulum
from tsfm_jax.sim import make_config, simulate

ROOT = Path(__file__).resolve().parents[1]


class NoSwitching(AbstractGain):
    """rho = 0: the sliding-mode law reduces to its equivalent-control part."""

    def __call__(self, bound, x):
        return jnp.zeros((), x.dtype)


class BoxPendulum(InvertedPendulum):
    def initial_set(self):
        return InitialSet.box([-0.3, -0.5], [0.3, 0.5])


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=1024)
    ap.add_argument("--t1", type=float, default=5.0)
    args = ap.parse_args(argv)
    plant = BoxPendulum()
    d = design(plant, plant.default_lam(), dataclasses.replace(plant.design_spec(), peak=("effort",), input_bound=100.0))
    mu = float(d.certificate.input_bound.mu[0])
    calm = dataclasses.replace(plant, gust=0.0)
    cases = calm.sample(args.cases, seed=0)
    x0 = plant.initial_set().sample(np.random.default_rng(0), args.cases)
    law = SlidingMode.from_design(d)
    res = simulate(cases.plant, law, make_config(args.t1, n_save=501), x0=x0)
    eq_law = eqx.tree_at(lambda lw: lw.gain, law, NoSwitching())

    def u_eq_case(p, xs, ts):
        bound = eq_law.bind(p)
        return jax.vmap(lambda t, x: bound(t, x, jnp.zeros((0,), x.dtype)).u)(ts, xs)

    u = np.asarray(res.u)  # "cases time m"
    u_eq = np.asarray(jax.jit(jax.vmap(u_eq_case))(cases.plant, jnp.asarray(res.x),
                                                                         jnp.asarray(res.t)))
    u_sw = u - u_eq
    pk = np.max(np.abs(u), axis=(1, 2))
    share = np.max(np.abs(u_sw), axis=(1, 2)) / np.where(pk > 0, pk, 1.0)
    ok = np.asarray(res.ok)
    out = {"cases": args.cases, "finished_cases": int(np.sum(ok)), "t1": args.t1, "verified": bool(d.verified),
           "certified_input_bound_N": mu,
           "peak_u_N": float(np.max(pk[ok])), "peak_u_eq_N": float(np.max(np.abs(u_eq[ok]))),
           "peak_u_sw_N": float(np.max(np.abs(u_sw[ok]))),
           "switching_share_median": float(np.median(share[ok])), "switching_share_max": float(np.max(share[ok])),
           "u_eq_within_bound": bool(np.max(np.abs(u_eq[ok])) <= mu)}
    print(f"{args.cases} cases ({out['finished_cases']} finished), certified |u_eq| <= {mu:.4g} N: "
          f"peak |u| {out['peak_u_N']:.4g} N, peak |u_eq| {out['peak_u_eq_N']:.4g} N, peak |u_sw| "
          f"{out['peak_u_sw_N']:.4g} N; switching share max_t|u_sw| / max_t|u| per case: median "
          f"{out['switching_share_median']:.3g}, max {out['switching_share_max']:.3g}")
    write_json(ROOT / "results" / "switching_share.json", out)
    return out


if __name__ == "__main__":
    main()
