"""The one T-S system type of the design layer (JAX-free) and the one validator of rule
stacks, shared by `fuzzy.TSModel` (its `__check_init__` and `to_system()`) and by
`design.as_system`.

Every check raises `ValueError` starting with the name of the argument (`arg`) and saying
what was wrong, before any solver runs.
"""

from __future__ import annotations

import dataclasses

import numpy as np

KEYS = ("A", "B1", "B2", "C", "D")

#: channels: name -> (z_rows, w_cols) (eq. (43))
Channels = dict[str, tuple[tuple[int, ...], tuple[int, ...]]]


def validate_shapes(shapes: dict[str, tuple[int, ...]], channels, arg: str) -> None:
    """Shapes A (r,n,n), B1 (r,n,m), B2 (r,n,p), C (r,q,n), D (r,q,m) and channel ranges.

    shapes: key -> shape (so traced arrays can be checked); channels: iterable of
    (name, z_rows, w_cols). Unique names, non-empty rows/cols inside 0..q-1 / 0..p-1."""
    for k in KEYS:
        if len(shapes[k]) != 3:
            raise ValueError(f"{arg}: {k} must be stacked rule matrices (r, rows, cols) or a single "
                             f"(rows, cols) matrix, got shape {tuple(shapes[k])}")
    r, n, n2 = shapes["A"]
    if n != n2:
        raise ValueError(f"{arg}: A must be (r, n, n), got {tuple(shapes['A'])}")
    # each size from the first matrix that is otherwise consistent with A's (r, n), so that one
    # wrong matrix is the one named: m from B1 (else D), p from B2, q from C (else D)
    B1, B2, C, D = (tuple(shapes[k]) for k in ("B1", "B2", "C", "D"))
    m, m_from = (B1[2], "B1") if B1[:2] == (r, n) else (D[2], "D")
    p, p_from = B2[2], "B2"
    q, q_from = (C[1], "C") if (C[0], C[2]) == (r, n) else (D[1], "D")
    sizes = f"r={r}, n={n} from A, m={m} from {m_from}, p={p} from {p_from}, q={q} from {q_from}"
    want = {"B1": ("(r, n, m)", (r, n, m)), "B2": ("(r, n, p)", (r, n, p)), "C": ("(r, q, n)", (r, q, n)),
            "D": ("(r, q, m)", (r, q, m))}
    for k, (names, shp) in want.items():
        if tuple(shapes[k]) != shp:
            raise ValueError(f"{arg}: {k} has shape {tuple(shapes[k])}, expected {names} = {shp} ({sizes})")
    seen = set()
    for name, rows, cols in channels:
        if name in seen:
            raise ValueError(f"{arg}: duplicate channel name {name!r}")
        seen.add(name)
        if not rows or any(not 0 <= k < q for k in rows):
            raise ValueError(f"{arg}: channel {name!r} z_rows {tuple(rows)} not in 0..{q - 1}")
        if not cols or any(not 0 <= k < p for k in cols):
            raise ValueError(f"{arg}: channel {name!r} w_cols {tuple(cols)} not in 0..{p - 1}")


def validate_finite(name: str, M, arg: str) -> None:
    if not bool(np.all(np.isfinite(np.asarray(M)))):
        raise ValueError(f"{arg}: {name} contains NaN or Inf entries")


@dataclasses.dataclass(frozen=True)
class System:
    """Stacked float64 rule matrices A (r,n,n), B1 (r,n,m), B2 (r,n,p), C (r,q,n), D (r,q,m)
    and the channels: name -> (z_rows, w_cols) (eq. (43)). Use `System.from_arrays` (which
    validates) to build one from user data."""

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C: np.ndarray
    D: np.ndarray
    channels: Channels

    @classmethod
    def from_arrays(cls, mats: dict, channels: Channels | None = None, arg: str = "model") -> System:
        """Validate and build: 2-D matrices are read as a single rule; default channel "z"
        (all outputs, all disturbances). Beyond the shapes: finite entries, m <= n and
        every B1_j of full column rank."""
        out = {}
        for k in KEYS:
            try:
                v = np.asarray(mats[k], dtype=np.float64)
            except (TypeError, ValueError) as e:
                raise ValueError(f"{arg}: {k} is not a numeric array ({e})") from None
            out[k] = v[None] if v.ndim == 2 else v
        shapes = {k: v.shape for k, v in out.items()}
        q = shapes["C"][1] if len(shapes["C"]) == 3 else 0
        p = shapes["B2"][2] if len(shapes["B2"]) == 3 else 0
        if channels is None:
            channels = {"z": (tuple(range(q)), tuple(range(p)))}
        channels = {str(c): (tuple(int(a) for a in rc[0]), tuple(int(b) for b in rc[1]))
                    for c, rc in dict(channels).items()}
        validate_shapes(shapes, [(c, rc[0], rc[1]) for c, rc in channels.items()], arg)
        for k in KEYS:
            validate_finite(k, out[k], arg)
        r, n, m = shapes["B1"]
        if m > n:
            raise ValueError(f"{arg}: B1 has m={m} inputs > n={n} states")
        for j in range(r):
            if np.linalg.matrix_rank(out["B1"][j]) < m:
                raise ValueError(f"{arg}: B1[{j}] does not have full column rank {m}")
        return cls(*(out[k] for k in KEYS), channels)

    @property
    def r(self) -> int:
        return self.A.shape[0]

    @property
    def n(self) -> int:
        return self.A.shape[1]

    @property
    def m(self) -> int:
        return self.B1.shape[2]

    def channel(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(B2_psi (r,n,p_psi), C_psi (r,q_psi,n), D_psi (r,q_psi,m)) of channel `name`."""
        rows, cols = self.channels[name]
        return self.B2[:, :, list(cols)], self.C[:, list(rows), :], self.D[:, list(rows), :]
