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

A form is an `equinox.Module` with `tables` (built once per case, outside the ODE) and
`__call__` (u and the blended sigma at x); write another by subclassing `AbstractForm`.
"""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._algebra import matvec
from ._interface import blend

if TYPE_CHECKING:
    from ._interface import BoundLaw

# `law` below is the sliding law being evaluated (an `AbstractSlidingLaw`: K, S, lam, switch);
# not imported here, so that smc.py -> form.py stays the only direction between the two


class AbstractForm(eqx.Module):
    """The combination of the rule laws in a sliding-mode law (see the module docstring)."""

    @abc.abstractmethod
    def tables(self, law, model, h0: Array | None, SB1: Array) -> dict:
        """Rule tables of this form from the controller plant's T-S model (SB1 = S_i B1_i
        "r m m"); h0: frozen memberships, or None when they depend on the state."""

    @abc.abstractmethod
    def __call__(self, law, bound: BoundLaw, x: Float[Array, " n"],
                 rho: Float[Array, ""]) -> tuple[Float[Array, " m"], Float[Array, " m"]]:
        """(u, sigma) at x with switching gain rho; sigma is the blended surface value."""


class PerRule(AbstractForm):
    """Eq. (24): eqs. (12)-(13) per rule, blended by eq. (22) (the paper's law, the default)."""

    def tables(self, law, model, h0, SB1):
        n = model.A.shape[-1]
        W = jnp.linalg.inv(SB1)
        tab = {"W": W, "E": W @ law.S @ (law.lam * jnp.eye(n) - model.A)}
        if h0 is not None:
            tab["Eb"] = blend(h0, tab["E"])
        return tab

    def __call__(self, law, bound, x, rho):
        tab = bound.tab
        h = bound.memberships(x)
        sig_i = law.S @ x  # (r, m)
        unit_i = law.switch(sig_i)
        Eb = tab["Eb"] if "Eb" in tab else blend(h, tab["E"])
        u = Eb @ x - rho * blend(h, jnp.einsum("rmk,rk->rm", tab["W"], unit_i))
        return u, blend(h, sig_i)


class Blended(AbstractForm):
    """Eqs. (22)-(25) with the blended surface S = sum_i h_i S_i and equivalent control
    sum_j h_j K_j x (the earlier default of `make_law`)."""

    def tables(self, law, model, h0, SB1):
        if h0 is None:
            return {}
        return {"Kb": blend(h0, law.K), "Sb": blend(h0, law.S)}

    def __call__(self, law, bound, x, rho):
        tab = bound.tab
        if "Kb" in tab:
            Kb, Sb = tab["Kb"], tab["Sb"]
        else:
            h = bound.memberships(x)
            Kb, Sb = blend(h, law.K), blend(h, law.S)
        sigma = matvec(Sb, x)
        return matvec(Kb, x) - rho * law.switch(sigma), sigma


#: the forms by their command-line names (`tsfm-jax simulate --form NAME`)
FORM_NAMES: dict[str, type[AbstractForm]] = {"rule": PerRule, "blended": Blended}


def form_named(name: str) -> AbstractForm:
    """The form called `name` ("rule": `PerRule()`, "blended": `Blended()`); ValueError
    naming `form` for another name. For the command line and old spellings."""
    if name not in FORM_NAMES:
        raise ValueError(f"form: must be one of {tuple(FORM_NAMES)}, got {name!r}")
    return FORM_NAMES[name]()
