"""How a sliding-mode law combines its rules (eqs. (12)-(13), (21)-(25)).

`PerRule` (eq. (24), the paper's law; the default everywhere): each rule's law of
eqs. (12)-(13), with its own surface sigma_i = S_i x, blended by eq. (22):

    u = sum_i h_i (S_i B1_i)^-1 [ S_i (lambda I - A_i) x - rho unit(S_i x) ].

`Blended` (eqs. (22)-(25) read with S = sum_i h_i S_i, docs/READING.md #17): one blended
surface, and the equivalent control K_i x of each rule (section 6):

    u = sum_j h_j K_j x - rho unit(sigma),   sigma = (sum_i h_i S_i) x.

On exact surfaces (S_i B1_i = I, S_i (A_i + B1_i K_i - lambda I) = 0) the two share the
equivalent control (S_i B1_i)^-1 S_i (lambda I - A_i) = K_i and differ only in the switching
term; on inexact surfaces they differ in both (PerRule uses the rule's A_i, not K_i).

A mixing is an `equinox.Module` with `tables` (its record of rule tables, built once per
case, outside the ODE) and `__call__` (u and the blended sigma at x); write another by
subclassing `AbstractMixing`.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping
from typing import TYPE_CHECKING

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import registry
from ._algebra import matvec
from ._interface import blend

if TYPE_CHECKING:
    from ._interface import BoundLaw

# `law` below is the sliding law being evaluated (an `AbstractSlidingLaw`: K, S, lam, switch);
# not imported here, so that smc.py -> mixing.py stays the only direction between the two


class AbstractMixing(eqx.Module):
    """How a sliding-mode law mixes its rule laws (see the module docstring)."""

    @abc.abstractmethod
    def tables(self, law, model, h0: Array | None, SB1: Array) -> eqx.Module:
        """This mixing's record of rule tables from the controller plant's T-S model (SB1 =
        S_i B1_i "r m m"); h0: frozen memberships, or None when they depend on the state."""

    @abc.abstractmethod
    def __call__(self, law, bound: BoundLaw, x: Float[Array, " n"],
                 rho: Float[Array, ""]) -> tuple[Float[Array, " m"], Float[Array, " m"]]:
        """(u, sigma) at x with switching gain rho; sigma is the blended surface value.
        `bound.tab.mixing` is the record `tables` returned."""


class PerRuleTables(eqx.Module):
    """The rule tables of `PerRule`: W_i = (S_i B1_i)^-1, E_i = W_i S_i (lambda I - A_i) and,
    when the memberships are frozen, Eb = sum_i h_i E_i (else None)."""

    W: Float[Array, "r m m"]
    E: Float[Array, "r m n"]
    Eb: Float[Array, "m n"] | None


class PerRule(AbstractMixing):
    """Eq. (24): eqs. (12)-(13) per rule, blended by eq. (22) (the paper's law, the default)."""

    def tables(self, law, model, h0, SB1) -> PerRuleTables:
        n = model.A.shape[-1]
        W = jnp.linalg.inv(SB1)
        E = W @ law.S @ (law.lam * jnp.eye(n) - model.A)
        return PerRuleTables(W=W, E=E, Eb=None if h0 is None else blend(h0, E))

    def __call__(self, law, bound, x, rho):
        tab = bound.tab.mixing
        h = bound.memberships(x)
        sig_i = law.S @ x  # (r, m)
        unit_i = law.switch(sig_i)
        Eb = tab.Eb if tab.Eb is not None else blend(h, tab.E)
        u = Eb @ x - rho * blend(h, jnp.einsum("rmk,rk->rm", tab.W, unit_i))
        return u, blend(h, sig_i)


class BlendedTables(eqx.Module):
    """The tables of `Blended`: with frozen memberships the blended gains Kb = sum_j h_j K_j
    and Sb = sum_i h_i S_i, else None (blended at each x)."""

    Kb: Float[Array, "m n"] | None
    Sb: Float[Array, "m n"] | None


class Blended(AbstractMixing):
    """Eqs. (22)-(25) with the blended surface S = sum_i h_i S_i and equivalent control
    sum_j h_j K_j x (the earlier default of `make_law`)."""

    def tables(self, law, model, h0, SB1) -> BlendedTables:
        if h0 is None:
            return BlendedTables(Kb=None, Sb=None)
        return BlendedTables(Kb=blend(h0, law.K), Sb=blend(h0, law.S))

    def __call__(self, law, bound, x, rho):
        tab = bound.tab.mixing
        if tab.Kb is not None:
            Kb, Sb = tab.Kb, tab.Sb
        else:
            h = bound.memberships(x)
            Kb, Sb = blend(h, law.K), blend(h, law.S)
        sigma = matvec(Sb, x)
        return matvec(Kb, x) - rho * law.switch(sigma), sigma


#: the mixings by name (`tsfm-jax simulate --mixing NAME`): a live view of the registry's
#: kind "mixing" (`tsfm_jax.registry`), so a mixing registered later is listed too
MIXING_NAMES: Mapping[str, type[AbstractMixing]] = registry.Table("mixing")


def mixing_named(name: str) -> AbstractMixing:
    """The mixing called `name` in the registry ("rule": `PerRule()`, "blended":
    `Blended()`), built with its defaults; ValueError naming `mixing` for an unknown name or
    a row that is not an AbstractMixing. For the command line: the Python API takes objects."""
    cls = registry.load("mixing", name, "mixing")
    if not (isinstance(cls, type) and issubclass(cls, AbstractMixing)):
        raise ValueError(f"mixing: {name!r} is registered as {registry.entry('mixing', name).target!r}, "
                         f"which is not an AbstractMixing subclass")
    return cls()
