"""The one table of renamed keywords and values (issue: records all the way down).

Every old spelling the package still accepts is a row of `ALIASES`: where it is accepted,
the new spelling, and the release that removes it. `renamed` warns once per call with a
`DeprecationWarning` naming all three, and returns the new name, so callers map the old
spelling to the new one in one line and behave exactly as with the new one.
"""

from __future__ import annotations

import dataclasses
import warnings

#: the release in which every alias below is removed
REMOVAL = "0.3.0"


@dataclasses.dataclass(frozen=True)
class Alias:
    """`old` accepted by `where` means `new`; it goes away in `removal`."""

    where: str
    old: str
    new: str
    removal: str = REMOVAL


#: (where, old) -> Alias. One row per old keyword or value; add rows here, nowhere else.
ALIASES: dict[tuple[str, str], Alias] = {}


def _add(where: str, old: str, new: str, removal: str = REMOVAL) -> None:
    ALIASES[(where, old)] = Alias(where, old, new, removal)


def renamed(where: str, old: str, *, stacklevel: int = 3) -> str:
    """The new spelling of `old` in `where`, with a DeprecationWarning; KeyError if `old`
    is not an alias of `where` (a programming error of the package, not a user's)."""
    a = ALIASES[(where, old)]
    warnings.warn(f"{where}: {a.old!r} is deprecated, use {a.new!r} (removed in {a.removal})",
                  DeprecationWarning, stacklevel=stacklevel)
    return a.new


def remap(where: str, kwargs: dict, *, stacklevel: int = 4) -> dict:
    """A copy of `kwargs` with every old keyword of `where` renamed (each one warns).
    TypeError if both the old and the new spelling are given."""
    out = dict(kwargs)
    for (w, old), a in ALIASES.items():
        if w == where and old in out:
            if a.new in out:
                raise TypeError(f"{where}: got both {old!r} (deprecated) and {a.new!r}")
            out[a.new] = out.pop(old)
            renamed(where, old, stacklevel=stacklevel)
    return out


# --- solver objects (design/solver.py): the Python API takes solver objects; the old
# string values of solver= and the keyword solver options give the same result, warned
_add("solver", "auto", "Auto()")
_add("solver", "clarabel", "Clarabel()")
_add("solver", "scs", "SCS()")
_add("solver", "ipm", "IPM()")
for _where in ("design", "DesignProblem.solve", "certify_gains", "sliding_lmi"):
    _add(_where, "**solver_opts", "options as fields of the solver object, e.g. solver=Clarabel(max_iter=...)")
del _where

# ---- laws (control.make_law): the parts of a sliding-mode law are objects --------------------
_add("make_law", "switch='boundary'", "switch=BoundaryLayer(eps)")
_add("make_law", "switch='exact'", "switch=ExactSwitch()")
_add("make_law", "form='rule'", "form=PerRule()")
_add("make_law", "form='blended'", "form=Blended()")
_add("make_law", "eps", "switch=BoundaryLayer(eps)")
_add("make_law", "margin", "gain=LemmaOneGain(margin=...)")
_add("make_law", "eta", "gain=LemmaOneGain(floor=...)")

# ---- records all the way down (refine, adam_loop, simulate, design) -------------------------
# refine(): the flat keywords of the earlier API, each a field of one of its six records
# (refine/config.py); `law="smc"` (a string) is Law(kind="smc").
for _rec, _cls, _fields in (
        ("optimiser", "Adam", ("steps", "lr", "schedule", "warmup", "checkpoint", "checkpoint_every", "resume",
                               "stop_after")),
        ("sampling", "Sampling", ("cases", "heldout_cases", "seed", "heldout_seed")),
        ("objective", "Objective", ("cost", "agg", "cvar_alpha", "batch_size", "h2_weight")),
        ("guards", "Guards", ("cond_max", "stab_margin", "bound_weight")),
        ("simulation", "Simulation", ("t1", "n_save", "rtol", "atol", "max_steps", "train_steps")),
        ("law", "Law", ("law", "form", "eps", "margin"))):
    for _f in _fields:
        _add("refine", _f, f"{_rec}={_cls}({'kind' if _f == 'law' else _f}=...)")
        if _rec == "optimiser":  # adam_loop(loss, theta0, optimiser): the same record
            _add("adam_loop", _f, f"optimiser=Adam({_f}=...)")
        if _rec in ("objective", "guards") and _f != "cost":  # make_objective(param, model, objective, guards)
            _add("make_objective", _f, f"{_rec}={_cls}({_f}=...)")
# simulate(plant, law, config): the keywords that built its SimConfig
for _f in ("t1", "ts", "n_save", "t0", "rtol", "atol", "max_steps", "solver", "dt0", "controller", "adjoint",
           "x_max", "steps"):
    _add("simulate", _f, f"config=make_config(t1, {_f}=...)" if _f != "t1" else "config=make_config(t1)")
# design(): `channels` meant the objective channels (Specification.channels is objective + bounded)
_add("design", "channels", "objective")
_add("design_sweep", "channels", "objective")
_add("pdc_h2", "channels", "objective")
# a specification as a {"channels", "bounds"} dict (design_spec() before it returned a record)
_add("specification", "dict", "Specification(objective=..., bounds=...)")
del _rec, _cls, _fields, _f

# --- one name, one meaning: the JAX twins of the design layer's NumPy functions carry _jax
for _n in ("structured_slack", "gains_from_slack", "gains_from_free", "surfaces_from_gains", "surface_residual"):
    _add("tsfm_jax.control", _n, f"{_n}_jax")
for _n in ("h2_squared", "pair_h2_squared", "lam_residuals", "pair_abscissa"):
    _add("tsfm_jax.refine", _n, f"{_n}_jax")
_add("tsfm_jax.refine", "h2sq", "h2_squared_jax")
_add("tsfm_jax.refine", "pair_h2sq", "pair_h2_squared_jax")
