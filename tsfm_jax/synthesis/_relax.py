"""The one place where a relaxation (core/relaxation.py) meets the LMI blocks of a family:
which weighted block sums are imposed, in which order, with which duplicates dropped.

Every LMI family of the package is a rule sum Phi(h) = sum_idx h^idx Phi_idx whose blocks
are affine in the decision variables (the gains enter the analysis blocks as data, the
design blocks through Y_j), so a `Condition` (idx_t, w_t) is imposed as the one LMI
sum_t w_t Phi_idx_t (definite with the family's sign and margin eps). The weights sum to
one, so the -gamma I of each block stays -gamma I in the sum and margins compare between
relaxations.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable

from ..core.lyapunov import AbstractLyapunov, Common, MembershipDependent, ParameterDependent
from ..core.relaxation import AbstractRelaxation, Condition, EveryPair

#: the defaults of the families' keyword arguments (immutable records)
EVERY_PAIR = EveryPair()
COMMON = Common()

__all__ = ["conditions", "weighted", "lyapunov_q", "certifies_pairs", "check_relaxation", "check_lyapunov"]


def check_relaxation(relaxation, arg: str = "relaxation") -> AbstractRelaxation:
    if not isinstance(relaxation, AbstractRelaxation):
        raise ValueError(f"{arg}: expected a relaxation object (EveryPair(), Tanaka(), Tuan(), Polya(degree=d)), "
                         f"got {relaxation!r}")
    return relaxation


def check_lyapunov(lyapunov, arg: str = "lyapunov", membership: bool = False) -> AbstractLyapunov:
    """`lyapunov` if the LMIs of the caller support it: Common() and ParameterDependent()
    everywhere, MembershipDependent(...) where `membership` (the H2 analysis of fixed
    gains)."""
    ok = Common | ParameterDependent | MembershipDependent if membership else Common | ParameterDependent
    if not isinstance(lyapunov, ok):
        names = "Common(), ParameterDependent() or MembershipDependent()" if membership else \
            "Common() or ParameterDependent() (the classes these LMIs support; MembershipDependent() is " \
            "supported by the H2 analysis of fixed gains)"
        raise ValueError(f"{arg}: expected {names}, got {lyapunov!r}")
    return lyapunov


def conditions(relaxation: AbstractRelaxation, r: int, q: int = 2, key: Callable[[tuple], Hashable] | None = None,
               gain_major: bool = False) -> list[Condition]:
    """`relaxation.conditions(r, q)` with the conditions whose terms have identical data
    dropped (key(idx): the data of a block; two conditions are the same LMI when their
    (key, weight) multisets are). gain_major: for `EveryPair`, the blocks (i, j) ordered
    with j outer (the order the design SDPs have always been built in, so that default
    designs keep their numbers)."""
    conds = list(relaxation.conditions(r, q))
    if gain_major and isinstance(relaxation, EveryPair):
        conds.sort(key=lambda c: c.terms[0][0][::-1])
    if key is None:
        return conds
    seen, out = set(), []
    for c in conds:
        k = tuple(sorted(((key(idx), w) for idx, w in c.terms), key=repr))
        if k not in seen:
            seen.add(k)
            out.append(c)
    return out


def weighted(cond: Condition, block: Callable[[tuple], object]):
    """sum_t w_t block(idx_t) (a single unit term: the block itself, unchanged)."""
    if len(cond.terms) == 1 and cond.terms[0][1] == 1.0:
        return block(cond.terms[0][0])
    out = None
    for idx, w in cond.terms:
        t = w * block(idx)
        out = t if out is None else out + t
    return out


def lyapunov_q(lyapunov: AbstractLyapunov) -> int:
    """The rule-sum degree of the analysis blocks: 2 (plant i, gain j) for `Common`, 3
    (plant i, gain j, Lyapunov k) for `ParameterDependent` and `MembershipDependent`."""
    return 3 if isinstance(lyapunov, ParameterDependent | MembershipDependent) else 2


def certifies_pairs(relaxation: AbstractRelaxation) -> bool:
    """Whether the LMIs hold for every frozen pair loop (i, j) on their own: only when each
    block is imposed alone (`EveryPair`); otherwise they certify blended loops only."""
    return isinstance(relaxation, EveryPair)


def constant_if_needed(model, lyapunov) -> bool | None:
    """`premises_constant(model)` when `lyapunov` needs it, else None (nothing read)."""
    return premises_constant(model) if isinstance(lyapunov, ParameterDependent) else None


def premises_constant(model) -> bool:
    """Whether the model's memberships are functions of constant parameters only: a
    TSModel's (or a plant's T-S model's) `constant_premises` flag, set by
    `fuzzy.sector_model` for a declaration without a state region; a mapping's
    "constant_premises" key; False for anything else (nothing is claimed)."""
    from collections.abc import Mapping

    ts = getattr(model, "ts_model", None)
    if callable(ts):
        model = ts()
    if isinstance(model, Mapping):
        return model.get("constant_premises", False) is True
    return getattr(model, "constant_premises", False) is True


def check_model_lyapunov(model, lyapunov, constant: bool | None = None, arg: str = "lyapunov") -> None:
    """ValueError (before any solve) when `lyapunov` needs constant premises and the model
    does not declare them (`premises_constant`, or `constant` when the caller read it from
    the model already): X(h) = sum_k h_k X_k with h(t) varying would need the derivative
    term sum_k (dh_k/dt) X_k^-1, which the LMIs do not have."""
    if not isinstance(lyapunov, ParameterDependent):
        return
    if not (premises_constant(model) if constant is None else constant):
        raise ValueError(f"{arg}: ParameterDependent() needs premises that are constant parameters (a model with "
                         f"constant_premises=True, e.g. from a sector declaration without a state region); this "
                         f"model's memberships may depend on the state")
