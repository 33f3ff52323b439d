"""The free eigenstructure entries (H_j, L_j, F_j) as a trainable PyTree, and the maps
free entries -> (G_j, Y_j) -> K_j in JAX (eqs. (49)-(50), (55); Lemma 3).

[M_j; N_j] spans null([A_j - lam I, B1_j]) (eq. (48)) and is held fixed. Whatever values
the free entries take, G_j = [M_j H_j, L_j], Y_j = [N_j H_j, F_j] and K_j = Y_j G_j^-1
give (A_j + B1_j K_j) M_j H_j = lam M_j H_j, so lam stays an eigenvalue of each rule's own
loop with geometric multiplicity m whenever G_j is invertible (guarded in guards.py).

The trained leaves are dimensionless offsets: H = H0 + sH * dH (likewise L, F), with
entry scales sH, sL, sF taken from the design's power-of-two state/input scaling T, Tu
(synthesis/scaling.py) and the block's size in scaled coordinates. A unit step in any leaf
is then a comparable relative change, which is what Adam's per-coordinate step assumes.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..control.eigenstructure import gains_from_free_jax, structured_slack_jax, surfaces_from_gains_jax


class FreeEntries(eqx.Module):
    """Trainable offsets of the free entries (all zero at the LMI design).

    dH "r m m", dL "r n n-m", dF "r m n-m" (dimensionless; see `Parametrization`)."""

    dH: Float[Array, "r m m"]
    dL: Float[Array, "r n nm"]
    dF: Float[Array, "r m nm"]


def _rms(x: np.ndarray) -> float:
    v = float(np.sqrt(np.mean(x**2))) if x.size else 0.0
    return v if v > 0 and np.isfinite(v) else 1.0


class AbstractParametrization(eqx.Module):
    """The map trained entries theta -> free entries (H_j, L_j, F_j) -> slack (G_j, Y_j) ->
    gains K_j, surfaces S_j and the sliding law's lambda (eqs. (49)-(50), (55)-(59)); what
    the objective (objective.py) and refine read. Final subclasses: `Parametrization` (the
    free entries at the design's lambda), lam.TunedParametrization (lambda trained too) and
    capped.CertifiedParametrization (either of those with each capped channel's analysis
    variables)."""

    @abc.abstractmethod
    def init(self):
        """theta at the start (the LMI design itself)."""

    @abc.abstractmethod
    def free(self, theta):
        """(H "r m m", L "r n n-m", F "r m n-m")."""

    @abc.abstractmethod
    def slack(self, theta) -> tuple[Float[Array, "r n n"], Float[Array, "r m n"]]:
        """(G_j, Y_j) of eq. (50)."""

    @abc.abstractmethod
    def scaled_slack(self, theta) -> Float[Array, "r n n"]:
        """T^-1 G_j T^-1 (synthesis/scaling.py): where cond(G_j) is meaningful in size."""

    @abc.abstractmethod
    def gains(self, theta) -> Float[Array, "r m n"]:
        """K_j = Y_j G_j^-1 (eqs. (50), (55)); Lemma 3 holds for any theta with G_j invertible."""

    @abc.abstractmethod
    def surfaces(self, theta, A: Float[Array, "r n n"], B1: Float[Array, "r n m"]) -> Float[Array, "r m n"]:
        """S_j with S_j (A_j + B1_j K_j - lam I) = 0, S_j B1_j = I (eqs. (56)-(59))."""

    def law_lam(self, theta) -> jax.Array | None:
        """The sliding law's lambda at theta; None (this default): the design's, fixed."""
        return None


class Parametrization(AbstractParametrization):
    """Fixed data of the map free entries -> gains for one structured design.

    M "r n m", N "r m m": null-space bases (eq. (48)); H0, L0, F0: the design's free
    entries (eqs. (49)-(50)); sH, sL, sF: entry scales of the offsets; t: the state scaling
(cond(G_j) is measured on T^-1 G_j T^-1, the LMI's own coordinates); lam: the sliding pole
    (a leaf: designs at another lambda share the compiled refinement).
    """

    M: Float[Array, "r n m"]
    N: Float[Array, "r m m"]
    H0: Float[Array, "r m m"]
    L0: Float[Array, "r n nm"]
    F0: Float[Array, "r m nm"]
    sH: Float[Array, "r m m"]
    sL: Float[Array, "r n nm"]
    sF: Float[Array, "r m nm"]
    t: Float[Array, " n"]
    lam: Float[Array, ""]

    @classmethod
    def from_design(cls, design, t=None, tu=None) -> Parametrization:
        """From a structured `Design` (unscaled M, N, H, L, F). t "n", tu "m": diagonal of the
        state / input scaling (default: ones); see the module docstring for the scales."""
        for name in ("M", "N", "H", "L", "F"):
            if getattr(design, name, None) is None:
                raise ValueError(f"design: {name} is missing; refinement needs a structured design "
                                 f"(eqs. (49)-(50)) with its free entries H, L, F and bases M, N")
        M, N, H, L, F = (np.asarray(getattr(design, k), dtype=float) for k in ("M", "N", "H", "L", "F"))
        r, n, m = M.shape
        if N.shape != (r, m, m) or H.shape != (r, m, m) or L.shape != (r, n, n - m) \
                or F.shape != (r, m, n - m):
            raise ValueError(f"design: inconsistent shapes M {M.shape}, N {N.shape}, H {H.shape}, "
                             f"L {L.shape}, F {F.shape}")
        G = getattr(design, "G", None)
        if G is not None:  # the free entries must reproduce the design's own slack (eq. (50))
            G = np.asarray(G, dtype=float)
            mine = np.concatenate([M @ H, L], axis=-1)
            err = np.max(np.abs(mine - G)) / max(np.max(np.abs(G)), 1e-300)
            if not err <= 1e-6:
                raise ValueError(f"design: [M_j H_j, L_j] differs from G_j (relative {err:.2e}); "
                                 f"the file's free entries are inconsistent with its slack G")
        t = np.ones(n) if t is None else np.asarray(t, dtype=float)
        tu = np.ones(m) if tu is None else np.asarray(tu, dtype=float)
        if t.shape != (n,) or tu.shape != (m,) or np.any(t <= 0) or np.any(tu <= 0):
            raise ValueError(f"t, tu: positive vectors of length n={n}, m={m} expected")
        tm, tr = t[:m], t[m:]
        sH, sL, sF = np.empty_like(H), np.empty_like(L), np.empty_like(F)
        for j in range(r):
            # G = T Gs T (synthesis/scaling.py): the columns b < m of G = M H scale with t_b
            sH[j] = tm[None, :] * _rms(H[j] / tm[None, :])
            sL[j] = t[:, None] * tr[None, :] * _rms(L[j] / (t[:, None] * tr[None, :]))
            sF[j] = tu[:, None] * tr[None, :] * _rms(F[j] / (tu[:, None] * tr[None, :]))
        a = lambda x: jnp.asarray(x, dtype=jnp.float64)  # noqa: E731
        return cls(a(M), a(N), a(H), a(L), a(F), a(sH), a(sL), a(sF), a(t), a(float(design.lam)))

    def init(self) -> FreeEntries:
        """Zero offsets: the LMI design itself."""
        return FreeEntries(jnp.zeros_like(self.H0), jnp.zeros_like(self.L0), jnp.zeros_like(self.F0))

    def free(self, theta: FreeEntries):
        """(H "r m m", L "r n n-m", F "r m n-m") = initial + scale * offset."""
        return (self.H0 + self.sH * theta.dH, self.L0 + self.sL * theta.dL,
                self.F0 + self.sF * theta.dF)

    def slack(self, theta: FreeEntries) -> tuple[Float[Array, "r n n"], Float[Array, "r m n"]]:
        """G_j = [M_j H_j, L_j], Y_j = [N_j H_j, F_j] (eq. (50))."""
        return structured_slack_jax(self.M, self.N, *self.free(theta))

    def scaled_slack(self, theta: FreeEntries) -> Float[Array, "r n n"]:
        """T^-1 G_j T^-1 (synthesis/scaling.py): where cond(G_j) is meaningful in size."""
        G, _ = self.slack(theta)
        return G / self.t[:, None] / self.t[None, :]

    def gains(self, theta: FreeEntries) -> Float[Array, "r m n"]:
        """K_j = Y_j G_j^-1 (eqs. (50), (55)); Lemma 3 holds for any theta with G_j invertible."""
        return gains_from_free_jax(self.M, self.N, *self.free(theta))

    def surfaces(self, theta: FreeEntries, A: Float[Array, "r n n"],
                 B1: Float[Array, "r n m"]) -> Float[Array, "r m n"]:
        """S_j with S_j (A_j + B1_j K_j - lam I) = 0, S_j B1_j = I (eqs. (56)-(59))."""
        return surfaces_from_gains_jax(A, B1, self.gains(theta), self.lam)
