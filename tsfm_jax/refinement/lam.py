"""Lambda as a trainable parameter (Lemma 3 for every lambda of a box): the null-space
bases follow lambda in JAX, and the free entries (H_j, L_j, F_j) ride along.

With N_j = N0_j held fixed, M_j(lambda) = -(A_j - lambda I)^-1 B1_j N0_j gives
(A_j - lambda I) M_j + B1_j N_j = 0, so [M_j(lambda); N0_j] spans null([A_j - lambda I,
B1_j]) (eq. (48)) whenever A_j - lambda I is invertible, i.e. lambda is not an open-loop
eigenvalue of rule j; the box is checked to contain none. At the design's lambda0 it is
the design's own M_j exactly when N0_j is invertible (then any null vector has
M = -(A - lambda0 I)^-1 B1 N), which holds whenever A_j - lambda0 I is invertible; checked.
Then G_j = [M_j(lambda) H_j, L_j], Y_j = [N0_j H_j, F_j], K_j = Y_j G_j^-1 (eqs. (49)-(55)):
lambda is an eigenvalue of A_j + B1_j K_j of multiplicity m for every trained value.

lambda = -exp(a + (b - a) sigmoid(u)) with a = log(-hi), b = log(-lo): the box (lo, hi)
holds by construction, and a unit step in u is a relative change of lambda (it sets a
time constant of the sliding dynamics, a scale quantity).

Default box: (8 lambda0, lambda0 / 8), a factor of eight either way (about an order of
magnitude in the sliding motion's time constant 1/|lambda|: the range in which a
hand sweep of lambda looks for its optimum; the design's free-entry scales, set at
lambda0, stay meaningful), shrunk on a side that would reach a rule's real open-loop
eigenvalue to halfway between lambda0 and that eigenvalue.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..control.eigenstructure import gains_from_free_jax, structured_slack_jax, surfaces_from_gains_jax
from .params import AbstractParametrization, FreeEntries, Parametrization

#: the default box is (BOX_FACTOR lambda0, lambda0 / BOX_FACTOR)
BOX_FACTOR = 8.0


class TunedEntries(eqx.Module):
    """The free-entry offsets and u, the unconstrained coordinate of lambda (see module docstring)."""

    free: FreeEntries
    u: Float[Array, ""]


def open_loop_real_eigenvalues(A) -> np.ndarray:
    """The real eigenvalues of every rule's A_j "r n n" (|imaginary part| <= 1e-9 |.|), sorted."""
    w = np.linalg.eigvals(np.asarray(A, float)).ravel()
    return np.sort(w.real[np.abs(w.imag) <= 1e-9 * np.maximum(np.abs(w), 1.0)])


def check_box(box, A, lam0: float) -> tuple[float, float]:
    """(lo, hi) of a lambda box (ValueError naming `box`, the field of config.TrainLam): lo <
    hi < 0 finite, lambda0 inside, and no rule's real open-loop eigenvalue in [lo, hi]."""
    try:
        lo, hi = (float(v) for v in box)
    except (TypeError, ValueError):
        raise ValueError(f"box: expected (lo, hi), got {box!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi < 0):
        raise ValueError(f"box: need finite lo < hi < 0 (the sliding pole is negative), got ({lo:g}, {hi:g})")
    if not lo <= lam0 <= hi:
        raise ValueError(f"box: ({lo:g}, {hi:g}) does not contain the design's lambda {lam0:g}")
    eig = open_loop_real_eigenvalues(A)
    inside = eig[(eig >= lo) & (eig <= hi)]
    if inside.size:
        raise ValueError(f"box: ({lo:g}, {hi:g}) contains the open-loop eigenvalue {inside[0]:.6g} of a rule "
                         f"(there M_j(lambda) = -(A_j - lambda I)^-1 B1_j N_j does not exist)")
    return lo, hi


def default_box(A, lam0: float) -> tuple[float, float]:
    """(BOX_FACTOR lambda0, lambda0 / BOX_FACTOR), each side shrunk to halfway between
    lambda0 and the nearest real open-loop eigenvalue it would contain."""
    lo, hi = BOX_FACTOR * lam0, lam0 / BOX_FACTOR
    eig = open_loop_real_eigenvalues(A)
    below = eig[(eig >= lo) & (eig < lam0)]
    above = eig[(eig <= hi) & (eig > lam0)]
    if below.size:
        lo = 0.5 * (lam0 + below.max())
    if above.size:
        hi = 0.5 * (lam0 + above.min())
    return lo, hi


class TunedParametrization(AbstractParametrization):
    """The map (free-entry offsets, u) -> (lambda, M(lambda), G, Y, K, S) (module docstring);
    `base` is the fixed-lambda Parametrization of the same design (its H0, L0, F0 and scales)."""

    base: Parametrization
    A: Float[Array, "r n n"]
    B1: Float[Array, "r n m"]
    lo: Float[Array, ""]
    hi: Float[Array, ""]
    u0: Float[Array, ""]

    @classmethod
    def from_design(cls, design, model, t=None, tu=None, box=None) -> TunedParametrization:
        base = Parametrization.from_design(design, t, tu)
        A, B1 = np.asarray(model.A, float), np.asarray(model.B1, float)
        lam0 = float(design.lam)
        lo, hi = default_box(A, lam0) if box is None else check_box(box, A, lam0)
        n = A.shape[-1]
        N0 = np.asarray(design.N, float)
        if np.min(np.abs(np.linalg.det(N0))) <= 1e-12 * max(np.max(np.abs(N0)), 1.0) ** N0.shape[-1]:
            raise ValueError("design: some N_j is singular; lambda cannot be trained from this design")
        M_lam = -np.linalg.solve(A - lam0 * np.eye(n), B1 @ N0)
        err = np.max(np.abs(M_lam - np.asarray(design.M, float))) / max(np.max(np.abs(design.M)), 1e-300)
        if not err <= 1e-8:
            raise ValueError(f"design: M_j(lambda0) = -(A_j - lambda0 I)^-1 B1_j N_j differs from the design's M_j "
                             f"(relative {err:.2e}); the design's bases do not span null([A_j - lambda0 I, B1_j])")
        a, b = math.log(-hi), math.log(-lo)
        s = (math.log(-lam0) - a) / (b - a)
        s = min(max(s, 1e-6), 1 - 1e-6)
        leaf = lambda x: jnp.asarray(float(x), dtype=jnp.float64)  # noqa: E731 - leaves: one compile for any box
        return cls(base, jnp.asarray(A), jnp.asarray(B1), leaf(lo), leaf(hi), leaf(math.log(s / (1 - s))))

    def init(self) -> TunedEntries:
        return TunedEntries(self.base.init(), jnp.asarray(self.u0))

    def lam(self, theta: TunedEntries) -> Float[Array, ""]:
        a, b = jnp.log(-self.hi), jnp.log(-self.lo)
        return -jnp.exp(a + (b - a) * jax.nn.sigmoid(theta.u))

    def bases(self, theta: TunedEntries):
        """(M(lambda) "r n m", N0 "r m m")."""
        n = self.A.shape[-1]
        lam = self.lam(theta)
        M = -jnp.linalg.solve(self.A - lam * jnp.eye(n), self.B1 @ self.base.N)
        return M, self.base.N

    def free(self, theta: TunedEntries):
        return self.base.free(theta.free)

    def slack(self, theta: TunedEntries):
        return structured_slack_jax(*self.bases(theta), *self.free(theta))

    def scaled_slack(self, theta: TunedEntries):
        G, _ = self.slack(theta)
        return G / self.base.t[:, None] / self.base.t[None, :]

    def gains(self, theta: TunedEntries):
        return gains_from_free_jax(*self.bases(theta), *self.free(theta))

    def surfaces(self, theta: TunedEntries, A, B1):
        return surfaces_from_gains_jax(A, B1, self.gains(theta), self.lam(theta))

    def law_lam(self, theta: TunedEntries) -> Float[Array, ""]:
        """The trained lambda: the sliding law's pole follows it."""
        return self.lam(theta)


def rederive(design, model, lam: float, H, L, F, M_jax, N0):
    """The final design's structure by the design layer's NumPy maps at the trained lambda:
    [M; N] = design.null_basis(A, B1, lambda) and H' = N^-1 N0 H (so M H' = M(lambda) H,
    N H' = N0 H), K = design.gains_from_free(M, N, H', L, F). Returns (M, N, H', K, G, Y,
    relative difference of M H' from the JAX M(lambda) H)."""
    from ..synthesis import gains_from_free as np_gains, null_basis, structured_slack as np_slack

    A, B1 = np.asarray(model.A, float), np.asarray(model.B1, float)
    M, N = null_basis(A, B1, float(lam))
    H = np.asarray(H, float)
    H2 = np.linalg.solve(N, np.asarray(N0, float) @ H)
    K = np_gains(M, N, H2, np.asarray(L, float), np.asarray(F, float))
    G, Y = np_slack(M, N, H2, np.asarray(L, float), np.asarray(F, float))
    MH = np.asarray(M_jax, float) @ H
    err = float(np.max(np.abs(M @ H2 - MH)) / max(np.max(np.abs(MH)), 1e-300))
    return M, N, H2, K, G, Y, err


__all__ = ["BOX_FACTOR", "TunedEntries", "TunedParametrization", "check_box", "default_box",
           "open_loop_real_eigenvalues", "rederive"]
