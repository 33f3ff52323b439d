"""The gains a design hands to the control laws, and the LMI variables they came from."""

from __future__ import annotations

import dataclasses

import numpy as np

ARRAYS = ("K", "S", "S_lmi", "G", "Y", "M", "N", "H", "L", "F")


@dataclasses.dataclass(frozen=True)
class Gains:
    """lam: the sliding pole (Lemma 3). K "r m n": the PDC gains the laws use (eq. (51));
    S "r m n": exact left-eigenvector surfaces, S_j B1_j = I (section 6); S_lmi "r m n" |
    None: eq. (58) with B1' P B1 = I. G "r n n", Y "r m n": the slack (Y_j = K_j G_j is
    what the certificate checks). M "r n m", N "r m m": null-space bases (eq. (48)); H
    "r m m", L "r n n-m", F "r m n-m": the free entries (eqs. (49)-(50)); None when
    unstructured. All unscaled."""

    lam: float
    K: np.ndarray
    S: np.ndarray
    S_lmi: np.ndarray | None = None
    G: np.ndarray | None = None
    Y: np.ndarray | None = None
    M: np.ndarray | None = None
    N: np.ndarray | None = None
    H: np.ndarray | None = None
    L: np.ndarray | None = None
    F: np.ndarray | None = None

    @property
    def structured(self) -> bool:
        return self.H is not None

    def to_dict(self) -> dict:
        d = {"lam": float(self.lam)}
        for k in ARRAYS:
            v = getattr(self, k)
            d[k] = None if v is None else np.asarray(v).tolist()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Gains:
        if d.get("K") is None:
            raise ValueError("K: missing or null (the gains of a design are required)")
        kw = {}
        for k in ARRAYS:
            if d.get(k) is None:
                kw[k] = None
                continue
            try:
                kw[k] = np.asarray(d[k], dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"{k}: expected a numeric array (r, ., .), got {d[k]!r:.80}") from None
            if kw[k].ndim != 3:
                raise ValueError(f"{k}: expected a 3-d array (one matrix per rule), got shape {kw[k].shape}")
        K = kw["K"]
        if min(K.shape) < 1:
            raise ValueError(f"K: expected shape (r, m, n) with r, m, n >= 1, got {K.shape}")
        for k in ARRAYS[1:]:
            if kw[k] is not None and kw[k].shape[0] != K.shape[0]:
                raise ValueError(f"{k}: {kw[k].shape[0]} rule(s), but K has {K.shape[0]}")
        if kw["S"] is not None and kw["S"].shape != K.shape:
            raise ValueError(f"S: expected the shape of K {K.shape}, got {kw['S'].shape}")
        return cls(lam=float(d["lam"]), **kw)
