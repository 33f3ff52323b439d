"""The interface every plant implements (docs/METHOD.md sections 1, 8, 9)."""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from .._types import Disturbance, Input, Memberships, Output, State
from ..fuzzy import TSModel


class AbstractPlant(eqx.Module):
    """A nonlinear plant x' = A(x) x + B1(x) (u + g(x)) + B2 w, z = C x + D u (eq. (1)),
    with the sector-nonlinearity T-S model that is exact on a region.

    Physical parameters are array leaves, so a batch of load cases is a plant PyTree
    with a leading batch axis on those leaves (vmap over it). Sector bounds are static.
    """

    @abc.abstractmethod
    def vector_field(self, t: Float[Array, ""], x: State, u: Input) -> State:
        """Nonlinear dynamics with the plant's own disturbance w(t, x) and actuator term."""

    @abc.abstractmethod
    def disturbance(self, t: Float[Array, ""], x: State) -> Disturbance:
        """The disturbance input w(t, x) of the example."""

    @abc.abstractmethod
    def actuator_term(self, x: State) -> Input:
        """The matched term g(x) (fbar in eq. (1)); the sliding gain rho must bound it."""

    @abc.abstractmethod
    def outputs(self, x: State, u: Input) -> Output:
        """All performance outputs z = C x + D u of the example (every channel's rows)."""

    @abc.abstractmethod
    def memberships(self, x: State) -> Memberships:
        """h(mu) of the T-S model (eqs. (4)-(5)), with premises taken from this plant."""

    @abc.abstractmethod
    def in_region(self, x: State) -> Bool[Array, ""]:
        """True where the T-S model equals the nonlinear plant (the sector region)."""

    @abc.abstractmethod
    def ts_model(self) -> TSModel:
        """The stacked rule matrices and the performance channels."""

    @abc.abstractmethod
    def initial_state(self) -> State:
        """The default initial state of the example."""

    def design_spec(self) -> dict:
        """The well-posed default H2 specification of this example: {"channels": objective
        channel names, "bounds": {channel: bound on its squared H2 norm}} (docs/METHOD.md
        sections 8, 9 explain why the paper's one-channel problems need a bounded channel)."""
        model = self.ts_model()
        return {"channels": tuple(model.channel_names), "bounds": {}}

    def rho_bound(self, x: State, S: Float[Array, "r m n"]) -> Float[Array, ""]:
        """max_i ||S_i B1_i g(x)||: the smallest sliding gain Lemma 1 admits at x."""
        B1 = self.ts_model().B1
        v = jnp.einsum("rmn,rnk,k->rm", S, B1, self.actuator_term(x))
        return jnp.max(jnp.linalg.norm(v, axis=-1))


def as_batch(plant: AbstractPlant, n: int | None = None) -> AbstractPlant:
    """Broadcast every parameter leaf of `plant` to a leading batch axis of length n.

    `HalfCar(ms=jnp.linspace(621, 759, 5))` has one batched leaf and scalar others;
    `as_batch` of it has all leaves of shape (5,), so `jax.vmap(f)(batch)` maps over load
    cases. n defaults to the length of the batched leaves (which must agree).
    """
    leaves = [x for x in jax.tree_util.tree_leaves(plant) if eqx.is_array_like(x)]
    lengths = {int(jnp.shape(x)[0]) for x in leaves if jnp.ndim(x) >= 1}
    if n is None:
        if len(lengths) > 1:
            raise ValueError(f"as_batch: parameter leaves have different batch lengths {sorted(lengths)}")
        n = lengths.pop() if lengths else 1
    elif lengths - {n}:
        raise ValueError(f"as_batch: n={n} but parameter leaves have batch lengths {sorted(lengths)}")
    return jax.tree_util.tree_map(
        lambda x: jnp.broadcast_to(jnp.asarray(x, dtype=float), (n,)) if eqx.is_array_like(x) else x, plant
    )
