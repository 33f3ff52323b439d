"""`tsfm-jax refine PLANT --design design.json [--steps N] [--cases M] [--seed S] --out refined.json`:
gradient refinement of the free eigenstructure entries (H_j, L_j, F_j, eqs. (49)-(50)) of
a structured design on the simulated closed loop of a plant (tsfm_jax.refinement), against
the plant's default cost (`default_cost`), its default law and horizon unless given.
Training and held-out cases come from the plant's sampler with different seeds.

Certified by default: every accepted step carries its own certificate (the analysis LMI
with the gains fixed, one common X per channel), each channel's certified gamma at or
below its cap, so the written design is certified. Caps: by default each channel's
certified gamma at the start (no channel gets worse); `--cap NAME=VALUE` (repeatable) sets
one channel's; `--cap spec` caps the specification's bounded channels at their bounds (the
others at the start's gamma). A cap below what the start certifies is refused. `--uncapped`: the earlier refinement,
certificate redone only at the end (it may be lost). A run in which no step could be
certified, or none improved, writes the starting gains and says why.

The output is a design file (the keys of design.json, loadable by Design.from_json) with
K, S, gamma, verified and the certificate re-computed for the refined gains (gamma from the
analysis LMI with K fixed), `refine` (the run's record; docs/formats.md#refined-json), plus `heldout` ({before, after} on held-out load cases drawn with a
different seed) and `history` (training objective per step). Printed: the held-out cost
before and after, each gamma labelled by the problem that produced it ("design LMI
(structured slack)" or "analysis LMI (gains fixed)"), and the rejected steps by reason.
"""

from __future__ import annotations

import argparse

from .. import registry
from . import _compile_cache as compile_cache
from ._common import HelpFormatter, UserError, add_plant_args, add_quiet, load_plant, read_json

#: saved intervals of refinement's rollouts (n_save - 1 of `refine.SIMULATION`, the default
#: simulation), spelled out so that parsing imports no JAX (tests/test_cli_startup.py checks it)
_INTERVALS = 400


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "refine", help="gradient refinement of a design's free eigenstructure entries",
        description=__doc__, formatter_class=HelpFormatter)
    add_plant_args(p)
    p.add_argument("--design", required=True, help="structured Design JSON (from `tsfm-jax design`)")
    p.add_argument("--steps", type=int, default=100, help="Adam steps")
    p.add_argument("--cases", type=int, default=16, help="training cases (the plant's sampler, --seed)")
    p.add_argument("--heldout-cases", type=int, default=32, help="held-out cases (the plant's sampler, another seed)")
    p.add_argument("--seed", type=int, default=0, help="training seed (held-out: seed + 1000003)")
    p.add_argument("--law", choices=registry.names("law", tag="sliding"), default=None,
                   help="law of the simulated cost (default: the plant's default_law())")
    p.add_argument("--horizon", type=float, default=None,
                   help="final time in s (default: the plant's default_horizon())")
    p.add_argument("--lr", type=float, default=0.02, help="Adam learning rate")
    p.add_argument("--schedule", choices=("cosine", "constant", "exponential"), default="cosine",
                   help="learning-rate schedule")
    p.add_argument("--agg", choices=("mean", "cvar", "max"), default="mean",
                   help="aggregate of the per-case cost over the training cases")
    p.add_argument("--h2-weight", type=float, default=0.0, help="weight of the pair-loop H2 term")
    p.add_argument("--train-steps", type=int, default=None,
                   help="train through this many fixed RK4 steps (several times cheaper gradients; the reported "
                        f"before/after figures still use the adaptive solver). n_save - 1 = {_INTERVALS} must "
                        "divide it (default: none, train through the adaptive solve)")
    p.add_argument("--no-saturation", dest="saturate", action="store_false",
                   help="do not clip the command at the plant's actuator limits (actuator_limits()) in the "
                        "rollouts; by default a plant that declares limits is refined with them applied")
    p.add_argument("--checkpoint", default=None, help="checkpoint file (.npz); resumes if it exists (default: none)")
    p.add_argument("--checkpoint-every", type=int, default=10, help="steps between checkpoints")
    p.add_argument("--uncapped", action="store_true",
                   help="uncapped refinement: no certificate during training, re-certified only at the end")
    p.add_argument("--cap", action="append", default=None, metavar="NAME=VALUE",
                   help="cap of channel NAME's certified gamma (analysis LMI, gains fixed); repeatable; "
                        "'--cap spec': the specification's bounds for its bounded channels, the start's gamma "
                        "for the others (default: each channel's gamma at the start)")
    p.add_argument("--mu", type=float, default=None,
                   help="barrier weight of the certified refinement (default: refine.Certified().mu = 1e-5)")
    add_class_arguments(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar (same as --quiet)")
    add_quiet(p)
    p.add_argument("--out", default="refined.json", help="output design JSON")
    compile_cache.add_argument(p)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    compile_cache.enable(args)  # before anything is compiled (the plant's premise bounds)
    from ..control import make_law
    from ..refinement import Checkpoint, Objective, Optimizer, Sampling, default_simulation, refine
    from ..synthesis import Design

    plant = load_plant(args.model, args.params)
    data = read_json(args.design, "--design")
    try:
        d = Design.from_dict(data)
    except (TypeError, ValueError, KeyError) as e:
        raise UserError(f"--design: {args.design!r} is not a design file ({e})") from None
    for name, v, lo in (("--steps", args.steps, 0), ("--cases", args.cases, 1),
                        ("--heldout-cases", args.heldout_cases, 1), ("--checkpoint-every", args.checkpoint_every, 1)):
        if v < lo:
            raise UserError(f"{name}: must be >= {lo}, got {v}")
    if args.train_steps is not None and (args.train_steps < 1 or args.train_steps % _INTERVALS):
        raise UserError(f"--train-steps: must be a positive multiple of {_INTERVALS} (n_save - 1), "
                        f"got {args.train_steps}")
    if args.horizon is not None and not (args.horizon > 0 and args.horizon < float("inf")):
        raise UserError(f"--horizon: must be finite and > 0, got {args.horizon}")
    caps = parse_caps(args.cap, tuple(d.gamma) or tuple(d.spec.channels))
    if args.uncapped and (caps is not None or args.mu is not None):
        raise UserError("--uncapped: --cap and --mu belong to the certified refinement")
    if args.mu is not None and not (args.mu > 0 and args.mu < float("inf")):
        raise UserError(f"--mu: must be finite and > 0, got {args.mu}")
    law = args.law if args.law is not None else plant.default_law()
    if law == "tracking" and plant.tracking_generator() is None:
        raise UserError(f"--law tracking: the plant {type(plant).__name__} has no tracking_generator()")
    ck = None if args.checkpoint is None else Checkpoint(args.checkpoint, every=args.checkpoint_every)
    r = refine(plant, d, optimizer=Optimizer.adam(args.steps, args.lr, args.schedule, checkpoint=ck),
               cases=Sampling(train=args.cases, heldout=args.heldout_cases, seed=args.seed),
               simulation=default_simulation(plant, args.horizon, saturate=args.saturate),
               objective=Objective(agg=args.agg, h2_weight=args.h2_weight, train_steps=args.train_steps),
               certification=certification_arg(args, caps), law=make_law(law, d),
               progress=not (args.no_progress or args.quiet))
    r.to_json(args.out)
    print(summary(r, args.out))
    return 0


def parse_caps(given, channels) -> dict | str | None:
    """--cap values -> refine's `caps`: None, "spec" or {channel: value} (UserError naming
    --cap for a malformed entry or an unknown channel)."""
    if not given:
        return None
    if "spec" in given:
        if len(given) > 1:
            raise UserError("--cap: 'spec' cannot be combined with NAME=VALUE caps")
        return "spec"
    out = {}
    for item in given:
        name, sep, val = item.partition("=")
        if not sep or not name:
            raise UserError(f"--cap: expected NAME=VALUE or 'spec', got {item!r}")
        if name not in channels:
            raise UserError(f"--cap: no channel named {name!r}; the design has {tuple(channels)}")
        try:
            v = float(val)
        except ValueError:
            raise UserError(f"--cap: {name}: not a number: {val!r}") from None
        if not (v > 0 and v < float("inf")):
            raise UserError(f"--cap: {name}: must be finite and > 0, got {val}")
        out[name] = v
    return out


def add_class_arguments(p) -> None:
    """--relaxation / --lyapunov of refine and tune: the class of the certificate every
    iterate carries (the design command's flags, the same spellings)."""
    p.add_argument("--relaxation", default=None, metavar="every-pair|tanaka|tuan|polya:D",
                   help="class of the certificate each step carries: how its rule-pair sums become LMIs "
                        "(default every-pair); the caps stay in the units of every-pair with a common X, so a "
                        "tighter class starts below them")
    p.add_argument("--lyapunov", default=None, choices=("common", "parameter"),
                   help="Lyapunov function of the certificate each step carries: common X (default) or X(h) = sum_k h_k X_k "
                        "(plants whose premises are constant parameters)")


def class_args(args) -> dict:
    """{"relaxation": ..., "lyapunov": ...} from --relaxation / --lyapunov (the ones given;
    UserError naming the flag)."""
    from ..core.lyapunov import lyapunov_from_name
    from ..core.relaxation import relaxation_from_name

    out = {}
    try:
        if getattr(args, "relaxation", None) is not None:
            out["relaxation"] = relaxation_from_name(args.relaxation, "--relaxation")
        if getattr(args, "lyapunov", None) is not None:
            out["lyapunov"] = lyapunov_from_name(args.lyapunov, "--lyapunov")
    except ValueError as e:
        raise UserError(str(e)) from None
    return out


def certification_arg(args, caps):
    """refine's `certification` from --uncapped / --cap / --mu / --relaxation / --lyapunov."""
    import dataclasses

    from ..refinement import Certified, Uncapped

    cls = class_args(args)
    if args.uncapped:
        if cls:
            raise UserError("--uncapped: --relaxation and --lyapunov name the class the certified steps carry")
        return Uncapped()
    c = Certified(caps=caps, **cls)
    return c if args.mu is None else dataclasses.replace(c, mu=args.mu)


def summary(r, out: str | None = None) -> str:
    """The lines `tsfm-jax refine` prints for a RefineResult `r`."""
    hb, ha, cfg = r.heldout.before, r.heldout.after, r.config
    c = r.certificate
    lines = [f"refine: {cfg.optimizer['steps']} steps on {cfg.cases.train} cases (seed {cfg.cases.seed}); "
             f"held-out {r.heldout.n} cases (seed {r.heldout.seed})",
             f"  held-out mean cost: before {hb.cost:.6g}, after {ha.cost:.6g} ({100 * r.heldout.change:+.1f}%)"]
    mode = "uncapped" if r.certified is None else "certified"
    lines.insert(1, f"  mode: {mode}" + ("" if r.certified is None else ", caps (analysis LMI (gains fixed)): "
                                          + ", ".join(f"{k} {v:.6g}" for k, v in r.certified.caps.items())))
    if r.certified is not None and (r.certified.relaxation, r.certified.lyapunov) != ("EveryPair()", "Common()"):
        lines.insert(2, f"  certificate each step carries: {r.certified.relaxation}, {r.certified.lyapunov}")
    if c.after is not None:
        if c.design_lmi_gamma:
            lines.append("  start gamma (design LMI (structured slack)): "
                         + ", ".join(f"{k} {v:.6g}" for k, v in c.design_lmi_gamma.items()))
        for ch, g in c.after.gamma.items():
            before = c.before.gamma.get(ch, float("nan"))
            lines.append(f"  certified gamma[{ch}] (analysis LMI (gains fixed)): before {before:.6g}, after {g:.6g}")
        lines.append(f"  verified: before {c.before.verified}, after {c.after.verified}")
    reg = None if r.certified is None else r.certified.region
    if reg is not None:
        if reg.get("carried"):
            fr = [v for v in reg.get("face_ratio", ()) if v == v]
            lines.append(f"  region of validity: carried at every accepted step (largest face ratio "
                         f"{max(fr) if fr else float('nan'):.4g}); on the returned gains "
                         f"{'verified' if reg.get('final_verified') else 'NOT verified'}")
        else:
            lines.append(f"  region of validity: {reg.get('note')}")
    rej = getattr(r, "rejected", {}) or {}
    n_rej = sum(rej.values())
    lines.append(f"  rejected steps: {n_rej}" + (" (" + ", ".join(f"{k} {v}" for k, v in rej.items()) + ")"
                                                  if n_rej else ""))
    for note in getattr(r, "notes", ()):
        lines.append(f"  note: {note}")
    if out:
        lines.append(f"written: {out}")
    return "\n".join(lines)
