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
from .._io import read_document, write_text
from .._types import Memberships, RuleA, RuleB1, RuleB2, RuleC, RuleD


@dataclasses.dataclass(frozen=True)
class Channel:
    """A performance channel psi (eq. (43)): the rows of z = C x + D u it weighs and the
    columns of w (the disturbance inputs, columns of B2) it is driven by. `peak`: the
    channel is designed by its energy-to-peak gain sup_t |z_k(t)| / ||w||_2 (every row k)
    instead of its squared H2 norm (the default of `design`; docs/METHOD.md section 12)."""

    name: str
    z_rows: tuple[int, ...]
    w_cols: tuple[int, ...]
    description: str = ""
    peak: bool = False


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


class TSModel(eqx.Module):
    """r rules x' = A_i x + B1_i u + B2_i w, z = C_i x + D_i u, blended by h (eq. (3)).

    Shapes: A (r,n,n), B1 (r,n,m), B2 (r,n,p), C (r,q,n), D (r,q,m). `channels` name the
    performance channels; the default is one channel "z" with every output and every
    disturbance. `state_names` (n), `input_names` (m), `output_names` (q) are optional
    labels for plots and reports (empty, or one per state / input / output).
    `constant_premises`: True when the memberships are functions of constant uncertain
    parameters only, not of the state (set by `sector_model` for a declaration without a
    state region, e.g. Example 2's masses); what admits a parameter-dependent Lyapunov
    function (core.lyapunov.ParameterDependent). False (the default) claims nothing.
    """

    A: RuleA
    B1: RuleB1
    B2: RuleB2
    C: RuleC
    D: RuleD
    channels: tuple[Channel, ...] = eqx.field(static=True, default=())
    state_names: tuple[str, ...] = eqx.field(static=True, default=())
    output_names: tuple[str, ...] = eqx.field(static=True, default=())
    input_names: tuple[str, ...] = eqx.field(static=True, default=())
    constant_premises: bool = eqx.field(static=True, default=False)

    def __check_init__(self):
        # the one validator of rule stacks (shared with the design layer's System)
        mats = {k: getattr(self, k) for k in _system.KEYS}
        _system.validate_shapes({k: jnp.shape(M) for k, M in mats.items()},
                                [(ch.name, ch.z_rows, ch.w_cols) for ch in self.channels], "TSModel")
        for name, M in mats.items():
            if _is_concrete(M):
                _system.validate_finite(name, M, "TSModel")
        n, m, q = self.A.shape[1], self.B1.shape[2], self.C.shape[1]
        for name, labels, size in (("state_names", self.state_names, n), ("input_names", self.input_names, m),
                                   ("output_names", self.output_names, q)):
            if labels and len(labels) != size:
                raise ValueError(f"TSModel: {name} has {len(labels)} names, expected {size} (or none)")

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
    def to_dict(self) -> dict:
        """JSON-able dict: A, B1, B2, C, D as nested lists, `channels` as a list of
        {name, z_rows, w_cols, description} (the default channel "z" if none was given),
        and the names lists (empty lists where unset)."""
        d = {k: v.tolist() for k, v in self.numpy().items()}
        d["channels"] = [{"name": c.name, "z_rows": list(c.z_rows), "w_cols": list(c.w_cols),
                          "description": c.description, **({"peak": True} if c.peak else {})}
                         for c in self.all_channels()]
        d["state_names"] = list(self.state_names)
        d["input_names"] = list(self.input_names)
        d["output_names"] = list(self.output_names)
        if self.constant_premises:
            d["constant_premises"] = True
        return d

    @classmethod
    def from_dict(cls, data: dict, where: str = "model") -> TSModel:
        """Inverse of `to_dict`; `channels` and the names are optional (default: one channel
        "z" with every output and every disturbance column). An ill-formed document raises
        ONE ValueError line naming the key."""
        return read_document(lambda d: cls._from_document(d, where), data, where)

    @classmethod
    def _from_document(cls, data: dict, where: str) -> TSModel:
        if not isinstance(data, dict):
            raise ValueError(f"{where}: expected a JSON object with keys A, B1, B2, C, D")
        missing = [k for k in ("A", "B1", "B2", "C", "D") if k not in data]
        if missing:
            raise ValueError(f"{where} lacks key(s) {missing}")
        mats = {}
        for k in ("A", "B1", "B2", "C", "D"):
            try:
                mats[k] = jnp.asarray(np.asarray(data[k], dtype=np.float64))
            except (ValueError, TypeError) as e:
                raise ValueError(f"{where}: key {k} is not a numeric array: {e}") from None
        chans = []
        for j, c in enumerate(data.get("channels") or ()):
            if not isinstance(c, dict) or not {"name", "z_rows", "w_cols"} <= set(c):
                raise ValueError(f"{where}: channels[{j}] must be an object with name, z_rows, w_cols")
            pk = c.get("peak", False)
            if not isinstance(pk, bool):
                raise ValueError(f"{where}: channels[{j}] ({c.get('name')!r}): peak must be true or false, got {pk!r}")
            try:
                chans.append(Channel(str(c["name"]), tuple(int(i) for i in c["z_rows"]),
                                     tuple(int(i) for i in c["w_cols"]), str(c.get("description", "")), pk))
            except (TypeError, ValueError) as e:
                raise ValueError(f"{where}: channels[{j}] ({c.get('name')!r}): z_rows / w_cols must be "
                                 f"lists of integers ({e})") from None
        names = {}
        for k in ("state_names", "input_names", "output_names"):
            v = data.get(k) or ()
            if not isinstance(v, (list, tuple)) or not all(isinstance(s, str) for s in v):
                raise ValueError(f"{where}: {k} must be a list of strings")
            names[k] = tuple(v)
        cp_ = data.get("constant_premises", False)
        if not isinstance(cp_, bool):
            raise ValueError(f"{where}: constant_premises must be true or false, got {cp_!r}")
        try:
            return cls(**mats, channels=tuple(chans), **names, constant_premises=cp_)
        except ValueError as e:
            raise ValueError(f"{where}: {e}") from None

    @classmethod
    def from_json(cls, path: str | Path) -> TSModel:
        """Read a model file: JSON with keys A, B1, B2, C, D as nested lists of shapes
        (r,n,n), (r,n,m), (r,n,p), (r,q,n), (r,q,m); optional `channels` (list of {name,
        z_rows, w_cols, description, peak}; default one channel "z": all outputs, all
        disturbances) and `state_names`, `input_names`, `output_names`."""
        path = Path(path)
        try:
            data = json.loads(path.read_bytes())
        except FileNotFoundError:
            raise ValueError(f"model file {str(path)!r} does not exist") from None
        except json.JSONDecodeError as e:
            raise ValueError(f"model file {str(path)!r} is not valid JSON: {e}") from None
        except (OSError, UnicodeDecodeError) as e:
            raise ValueError(f"model file {str(path)!r} cannot be read ({type(e).__name__}: {e})") from None
        return cls.from_dict(data, where=f"model file {str(path)!r}")

    def to_json(self, path: str | Path) -> None:
        """Write `to_dict` as JSON, atomically (round-trips through `from_json`, channels included)."""
        write_text(path, json.dumps(self.to_dict()))
