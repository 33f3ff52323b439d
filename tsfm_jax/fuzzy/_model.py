"""The stacked T-S rule model (eqs. (1)-(3)) and its performance channels (eq. (43))."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .. import _system
from .._io import write_text
from .._types import Memberships, RuleA, RuleB1, RuleB2, RuleC, RuleD


@dataclasses.dataclass(frozen=True)
class Channel:
    """A performance channel psi (eq. (43)): the rows of z = C x + D u it weighs and the
    columns of w (the disturbance inputs, columns of B2) it is driven by."""

    name: str
    z_rows: tuple[int, ...]
    w_cols: tuple[int, ...]
    description: str = ""


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


class TSModel(eqx.Module):
    """r rules x' = A_i x + B1_i u + B2_i w, z = C_i x + D_i u, blended by h (eq. (3)).

    Shapes: A (r,n,n), B1 (r,n,m), B2 (r,n,p), C (r,q,n), D (r,q,m). `channels` name the
    performance channels; the default is one channel "z" with every output and every
    disturbance. `state_names`, `input_names`, `output_names` are for plots and reports.
    """

    A: RuleA
    B1: RuleB1
    B2: RuleB2
    C: RuleC
    D: RuleD
    channels: tuple[Channel, ...] = eqx.field(static=True, default=())
    state_names: tuple[str, ...] = eqx.field(static=True, default=())
    output_names: tuple[str, ...] = eqx.field(static=True, default=())

    def __check_init__(self):
        # the one validator of rule stacks (shared with the design layer's System)
        mats = {k: getattr(self, k) for k in _system.KEYS}
        _system.validate_shapes({k: jnp.shape(M) for k, M in mats.items()},
                                [(ch.name, ch.z_rows, ch.w_cols) for ch in self.channels], "TSModel")
        for name, M in mats.items():
            if _is_concrete(M):
                _system.validate_finite(name, M, "TSModel")

    def to_system(self, arg: str = "model") -> _system.System:
        """The design layer's (JAX-free, float64 NumPy) `System` of this model, validated."""
        return _system.System.from_arrays(
            self.numpy(), {ch.name: (tuple(ch.z_rows), tuple(ch.w_cols)) for ch in self.all_channels()}, arg)

    # sizes ----------------------------------------------------------------------------
    @property
    def r(self) -> int:
        return self.A.shape[0]

    @property
    def n(self) -> int:
        return self.A.shape[1]

    @property
    def m(self) -> int:
        return self.B1.shape[2]

    @property
    def p(self) -> int:
        return self.B2.shape[2]

    @property
    def q(self) -> int:
        return self.C.shape[1]

    # channels ---------------------------------------------------------------------------
    def all_channels(self) -> tuple[Channel, ...]:
        if self.channels:
            return self.channels
        return (Channel("z", tuple(range(self.q)), tuple(range(self.p)), "all outputs"),)

    @property
    def channel_names(self) -> tuple[str, ...]:
        return tuple(ch.name for ch in self.all_channels())

    def channel(self, name: str) -> tuple[Float[Array, "r n pc"], Float[Array, "r qc n"],
                                          Float[Array, "r qc m"]]:
        """(B2_psi, C_psi, D_psi) of channel `name` (eq. (43))."""
        for ch in self.all_channels():
            if ch.name == name:
                rows, cols = list(ch.z_rows), list(ch.w_cols)
                return self.B2[:, :, cols], self.C[:, rows, :], self.D[:, rows, :]
        raise ValueError(f"channel: no channel named {name!r}; this model has {self.channel_names}")

    # blending ---------------------------------------------------------------------------
    def blend(self, h: Memberships):
        """sum_i h_i (A_i, B1_i, B2_i, C_i, D_i) (eq. (3))."""
        return tuple(jnp.einsum("r,r...->...", h, M) for M in (self.A, self.B1, self.B2, self.C, self.D))

    def numpy(self) -> dict[str, np.ndarray]:
        """The rule matrices as float64 NumPy arrays (for the design layer)."""
        return {k: np.asarray(getattr(self, k), dtype=np.float64) for k in ("A", "B1", "B2", "C", "D")}

    # files ------------------------------------------------------------------------------
    @classmethod
    def from_json(cls, path: str | Path) -> TSModel:
        """Read a model file: JSON with keys A, B1, B2, C, D as nested lists of shapes
        (r,n,n), (r,n,m), (r,n,p), (r,q,n), (r,q,m). One channel "z": all outputs."""
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise ValueError(f"model file {str(path)!r} does not exist") from None
        except json.JSONDecodeError as e:
            raise ValueError(f"model file {str(path)!r} is not valid JSON: {e}") from None
        if not isinstance(data, dict):
            raise ValueError(f"model file {str(path)!r}: expected a JSON object with keys A, B1, B2, C, D")
        missing = [k for k in ("A", "B1", "B2", "C", "D") if k not in data]
        if missing:
            raise ValueError(f"model file {str(path)!r} lacks key(s) {missing}")
        mats = {}
        for k in ("A", "B1", "B2", "C", "D"):
            try:
                mats[k] = jnp.asarray(np.asarray(data[k], dtype=np.float64))
            except (ValueError, TypeError) as e:
                raise ValueError(f"model file {str(path)!r}: key {k} is not a numeric array: {e}") from None
        return cls(**mats)

    def to_json(self, path: str | Path) -> None:
        write_text(path, json.dumps({k: v.tolist() for k, v in self.numpy().items()}))
