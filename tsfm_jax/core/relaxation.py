"""How the rule sums of a T-S LMI are reduced to finitely many LMIs: the relaxations.

Every LMI family of the package asks that a homogeneous polynomial in the memberships be
definite on the simplex, e.g. for the PDC loop with a common X (Lemma 2 (b))

    Phi(h) = sum_i sum_j h_i h_j Phi_ij < 0   for every h >= 0 with sum_k h_k = 1,

with Phi_ij affine in the decision variables. A relaxation gives finitely many weighted
sums of the blocks Phi_idx (idx a tuple of q rule indices; q = 2 above, q = 3 when a
Lyapunov matrix depends on the memberships too) whose definiteness implies that of
Phi(h). Each is a `Condition`: nonnegative weights summing to one, so that its margin is
comparable between relaxations.

- `EveryPair()`: each block alone, Phi_idx < 0 (r^q conditions). The paper's conditions
  and the package's default until the conservatism benchmark says otherwise.
- `Tanaka()`: the coefficients of the polynomial, Phi_ii < 0 and Phi_ij + Phi_ji < 0 for
  i < j (Tanaka, Ikeda and Wang 1998); `Polya(0)`.
- `Tuan()`: Phi_ii < 0 and 2/(r-1) Phi_ii + Phi_ij + Phi_ji < 0 for i != j (Tuan, Apkarian,
  Narikiyo and Yamamoto 2001); for q > 2 on the first two indices, for each value of the
  others.
- `Polya(degree=d)`: the coefficients of (sum_k h_k)^d Phi(h), each definite (Sala and
  Arino 2007); as d grows they approach necessity (Polya's theorem), and Polya(d + 1)
  is never more conservative than Polya(d).

Sufficiency (the sign is that of the family: "< 0" for the Lyapunov blocks, "> 0" for the
Gram blocks). For `Polya` and `Tanaka`, each condition with `monomial` alpha and `scale`
s states C_alpha = s * sum_t w_t Phi_idx_t, and on the simplex

    Phi(h) = (sum_k h_k)^d Phi(h) = sum_{|alpha| = d + q} h^alpha C_alpha,

a sum of definite matrices with nonnegative, not all zero, weights h^alpha. `EveryPair`
is Phi(h) = sum_idx h^idx Phi_idx directly. For `Tuan`, see Tuan et al. 2001, Theorem
2.2 (docs/METHOD.md gives the argument in the package's notation).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Iterator
from typing import ClassVar


@dataclasses.dataclass(frozen=True)
class Condition:
    """One LMI of a relaxation: sum over `terms` (idx, w) of w Phi_idx is definite.

    - terms: (idx, w) pairs, idx a tuple of q rule indices, w > 0; the weights sum to one.
    - monomial: for the coefficient relaxations (`Tanaka`, `Polya`), the multi-index alpha
      (how often each rule occurs; sum d + q) whose coefficient C_alpha this condition is;
      None otherwise.
    - scale: C_alpha = scale * sum_t w_t Phi_idx_t (1 when `monomial` is None).
    """

    terms: tuple[tuple[tuple[int, ...], float], ...]
    monomial: tuple[int, ...] | None = None
    scale: float = 1.0


def _check_sizes(r, q) -> tuple[int, int]:
    for arg, v, lo in (("r", r, 1), ("q", q, 1)):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise ValueError(f"{arg}: expected an integer >= {lo}, got {v!r}")
    return r, q


def _normalized(weights: dict[tuple[int, ...], float], monomial=None) -> Condition:
    total = float(sum(weights.values()))
    terms = tuple((idx, w / total) for idx, w in sorted(weights.items()) if w > 0)
    return Condition(terms, monomial, total if monomial is not None else 1.0)


def _multisets(r: int, size: int) -> Iterator[tuple[int, ...]]:
    """Every alpha in N^r with sum `size`, in lexicographic order of the sorted tuples."""
    for combo in itertools.combinations_with_replacement(range(r), size):
        alpha = [0] * r
        for k in combo:
            alpha[k] += 1
        yield tuple(alpha)


def _multinomial(beta) -> int:
    """|beta|! / prod_k beta_k! (the coefficient of h^beta in (sum_k h_k)^|beta|)."""
    out = math.factorial(sum(beta))
    for b in beta:
        out //= math.factorial(b)
    return out


def _counts(idx: tuple[int, ...], r: int) -> tuple[int, ...]:
    c = [0] * r
    for k in idx:
        c[k] += 1
    return tuple(c)


@dataclasses.dataclass(frozen=True)
class AbstractRelaxation:
    """A reduction of sum_idx h^idx Phi_idx (idx in {0..r-1}^q) to finitely many LMIs."""

    name: ClassVar[str] = ""

    def conditions(self, r: int, q: int = 2) -> tuple[Condition, ...]:
        """The LMIs for r rules and a q-fold rule sum."""
        raise NotImplementedError

    def n_conditions(self, r: int, q: int = 2) -> int:
        return len(self.conditions(r, q))

    def to_dict(self) -> dict:
        return {"kind": self.name, **dataclasses.asdict(self)}

    def __str__(self) -> str:
        args = ", ".join(f"{k}={v}" for k, v in dataclasses.asdict(self).items())
        return f"{type(self).__name__}({args})"


@dataclasses.dataclass(frozen=True)
class EveryPair(AbstractRelaxation):
    """Phi_idx < 0 for every index tuple (every ordered pair for q = 2): r^q LMIs."""

    name: ClassVar[str] = "every-pair"

    def conditions(self, r: int, q: int = 2) -> tuple[Condition, ...]:
        r, q = _check_sizes(r, q)
        return tuple(Condition(((idx, 1.0),)) for idx in itertools.product(range(r), repeat=q))


@dataclasses.dataclass(frozen=True)
class Polya(AbstractRelaxation):
    """The coefficients of (sum_k h_k)^degree Phi(h), each definite (Sala and Arino 2007):
    C(r + degree + q - 1, degree + q) LMIs."""

    name: ClassVar[str] = "polya"
    degree: int = 1

    def __post_init__(self):
        d = self.degree
        if isinstance(d, bool) or not isinstance(d, int) or d < 0:
            raise ValueError(f"degree: expected an integer >= 0, got {d!r}")

    def conditions(self, r: int, q: int = 2) -> tuple[Condition, ...]:
        r, q = _check_sizes(r, q)
        tuples = [(idx, _counts(idx, r)) for idx in itertools.product(range(r), repeat=q)]
        out = []
        for alpha in _multisets(r, self.degree + q):
            weights = {}
            for idx, c in tuples:
                beta = tuple(a - b for a, b in zip(alpha, c, strict=True))
                if min(beta) >= 0:
                    weights[idx] = float(_multinomial(beta))
            out.append(_normalized(weights, alpha))
        return tuple(out)


@dataclasses.dataclass(frozen=True)
class Tanaka(Polya):
    """Phi_ii < 0 and Phi_ij + Phi_ji < 0, i < j (Tanaka, Ikeda and Wang 1998): the
    coefficients of Phi(h), `Polya(degree=0)`; r (r + 1) / 2 LMIs for q = 2."""

    name: ClassVar[str] = "tanaka"
    degree: int = dataclasses.field(default=0, init=False)

    def to_dict(self) -> dict:
        return {"kind": self.name}

    def __str__(self) -> str:
        return "Tanaka()"


@dataclasses.dataclass(frozen=True)
class Tuan(AbstractRelaxation):
    """Phi_ii < 0 and 2/(r-1) Phi_ii + Phi_ij + Phi_ji < 0 for i != j (Tuan et al. 2001):
    r^2 LMIs for q = 2; for q > 2 applied to the first two indices for each value of the
    others (each such tail k enters with the weight h^k >= 0)."""

    name: ClassVar[str] = "tuan"

    def conditions(self, r: int, q: int = 2) -> tuple[Condition, ...]:
        r, q = _check_sizes(r, q)
        if q == 1:
            return EveryPair().conditions(r, 1)
        out = []
        for tail in itertools.product(range(r), repeat=q - 2):
            for i in range(r):
                out.append(Condition((((i, i) + tail, 1.0),)))
            for i, j in itertools.permutations(range(r), 2):
                out.append(_normalized({(i, i) + tail: 2.0 / (r - 1), (i, j) + tail: 1.0, (j, i) + tail: 1.0}))
        return tuple(out)


RELAXATIONS: dict[str, type[AbstractRelaxation]] = {c.name: c for c in (EveryPair, Tanaka, Tuan, Polya)}


def relaxation_from_name(text: str, arg: str = "relaxation") -> AbstractRelaxation:
    """`every-pair`, `tanaka`, `tuan` or `polya:D` (the CLI's spelling) as an object."""
    if not isinstance(text, str):
        raise ValueError(f"{arg}: expected a name, got {text!r}")
    name, _, deg = text.strip().lower().partition(":")
    if name not in RELAXATIONS:
        raise ValueError(f"{arg}: expected one of every-pair, tanaka, tuan, polya:D, got {text!r}")
    if name == "polya":
        try:
            d = int(deg) if deg else 1
        except ValueError:
            raise ValueError(f"{arg}: polya:D needs an integer degree D >= 0, got {text!r}") from None
        try:
            return Polya(degree=d)
        except ValueError as e:
            raise ValueError(f"{arg}: {e}") from None
    if deg:
        raise ValueError(f"{arg}: {name!r} takes no degree, got {text!r}")
    return RELAXATIONS[name]()


def relaxation_from_dict(d: dict | None) -> AbstractRelaxation:
    """`AbstractRelaxation.to_dict`'s document (None: the default `EveryPair()`)."""
    if d is None:
        return EveryPair()
    kind = d.get("kind")
    if kind not in RELAXATIONS:
        raise ValueError(f"relaxation: unknown kind {kind!r} (expected one of {sorted(RELAXATIONS)})")
    if kind == "polya":
        return Polya(degree=int(d.get("degree", 1)))
    return RELAXATIONS[kind]()
