"""The plant contract: everything plant-specific lives in the plant class (docs/OWN_PLANT.md,
docs/METHOD.md sections 1, 8, 9).

A plant is an `equinox.Module` whose dataclass fields are its physical parameters, each one
declared once with `param` (its default = the nominal value, and for an uncertain parameter
its box, unit and doc). `AbstractPlant` has three kinds of methods (its docstring has the
tables): abstract ones every plant gives, hooks with documented defaults, and final ones
(the machinery: the sampler, the checked copy, the sector model), which a plant does not
override. Every method is pure JAX unless it says "eager": it must run under `jax.jit`,
`jax.vmap` (over a batch of plants, see `as_batch`) and `jax.grad`, with x a float64 array.
Shapes: n states, m inputs, p disturbance inputs, q performance outputs, r rules.
"""

from __future__ import annotations

import abc
import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from .._types import Disturbance, Input, Memberships, Output, State
from ..core.costs import TrackingCost
from ..fuzzy import SectorModel, SectorSpec, TSModel
from ..fuzzy.sector import DegeneratePremiseError
from . import _bounds
from ._bounds import BoundsRecord
from ._limits import checked_actuator_limits


@dataclasses.dataclass(frozen=True)
class Parameter:
    """An uncertain plant parameter, as declared on its field by `param`: the field `name`,
    its nominal value (the field's default), its box (lo, hi) (the T-S model must be exact
    for every value in the box), its unit and doc. `AbstractPlant.parameters()` returns
    them; a plant does not build them itself."""

    name: str
    nominal: float
    box: tuple[float, float]
    unit: str = ""
    doc: str = ""

    def __post_init__(self):
        lo, hi = self.box
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ValueError(f"Parameter {self.name!r}: box {self.box} is not finite")
        if not lo < hi:
            raise ValueError(f"Parameter {self.name!r}: empty or inverted box, need lo < hi, got {self.box}")
        if not math.isfinite(self.nominal):
            raise ValueError(f"Parameter {self.name!r}: nominal {self.nominal} is not finite")
        if not lo <= self.nominal <= hi:
            raise ValueError(f"Parameter {self.name!r}: nominal {self.nominal} outside its box {self.box}")


#: the key of `param`'s declaration in a dataclass field's metadata
PARAM_KEY = "tsfm_jax.param"


@dataclasses.dataclass(frozen=True)
class _Declaration:
    """What `param` stores in the field's metadata (the default is the field's own)."""

    box: tuple[Any, Any] | None
    unit: str
    doc: str


def param(default: float, *, box: tuple[float, float] | None = None, unit: str = "", doc: str = "") -> Any:
    """A physical parameter of a plant, declared once, on its field:

        m: float = param(2.0, box=(1.5, 2.5), unit="kg", doc="pendulum mass")

    `default` is the field's default and, with a `box` (lo, hi), the parameter's nominal
    value: the parameter is then uncertain. Everything else derives from this one line:
    `parameters()` (a `Parameter` per boxed field, in field order), the sampler's draw
    (uniform in the box), the checks of `with_parameters` and the constructor (a value
    outside the box is refused), and the `parameters` / `nominal` entries of the plant's
    `SectorSpec` (filled in from the declarations; `sector()` does not repeat them).
    Without a box the field is a fixed parameter, documented by its `unit` and `doc`.

    The field is an ordinary dataclass field (`equinox.field` with the declaration in its
    metadata under PARAM_KEY): an array leaf, batched by `sample` / `as_batch`, traced
    under jit and differentiable. The declaration is checked when the class is created
    (finite nominal inside a finite box lo < hi)."""
    return eqx.field(default=default, metadata={PARAM_KEY: _Declaration(box, str(unit), str(doc))})


def _as_parameter(name: str, default, decl: _Declaration) -> Parameter:
    """The `Parameter` of one boxed `param` field (ValueError naming the field)."""
    try:
        lo, hi = (float(v) for v in decl.box)
    except (TypeError, ValueError):
        raise ValueError(f"field {name!r}: param(box=...) must be (lo, hi), two numbers, got {decl.box!r}") from None
    try:
        nominal = float(default)
    except (TypeError, ValueError):
        raise ValueError(f"field {name!r}: param(...) default (the nominal value) must be a number, "
                         f"got {default!r}") from None
    try:
        return Parameter(name, nominal, (lo, hi), decl.unit, decl.doc)
    except ValueError as e:
        raise ValueError(f"field {name!r}: param(...): {str(e).removeprefix(f'Parameter {name!r}: ')}") from None


def leaf_fields(plant) -> set[str]:
    """The names of a plant's (class's or instance's) leaf fields: the non-static fields,
    which `with_parameters` and `--param` may set (parameters, uncertain or fixed)."""
    return {f.name for f in dataclasses.fields(plant) if not f.metadata.get("static", False)}


@functools.cache
def _declared(cls: type) -> tuple[Parameter, ...]:
    """The uncertain parameters of a plant class: its boxed `param` fields, in field order."""
    out = []
    for f in dataclasses.fields(cls):
        decl = f.metadata.get(PARAM_KEY)
        if decl is not None and decl.box is not None:
            out.append(_as_parameter(f.name, f.default, decl))
    return tuple(out)


class Cases(eqx.Module):
    """A batch of simulation cases: `plant` with every parameter leaf batched "B", x0 "B n"."""

    plant: AbstractPlant
    x0: Float[Array, "B n"]

    @property
    def size(self) -> int:
        return int(self.x0.shape[0])


#: the class default of `premise_bounds` until `AbstractPlant.__post_init__` sets it
_NOT_BUILT = "not built"

#: the machinery of AbstractPlant: a plant does not override these (refused at class creation)
FINAL_METHODS = ("parameters", "theta", "with_parameters", "sample", "sector_model", "check_model")

#: the hooks of the T-S model: `sector`, or all three of the others
_MODEL_HOOKS = ("ts_model", "memberships", "in_region")


class AbstractPlant(eqx.Module):
    """A nonlinear plant x' = A(x) x + B1(x) (u + g(x)) + B2(x) w, z = C(x) x + D(x) u
    (eq. (1)), with a T-S model that is exact on a region.

    **Fields.** The physical parameters are dataclass fields declared with `param`, one
    line each (default = nominal, box, unit, doc); a box makes the parameter uncertain.
    They are array leaves, so a batch of load cases is a plant PyTree with a leading batch
    axis on those leaves (`as_batch`, `sample`). Settings that never vary (the region,
    limits, scales) are `eqx.field(static=True)`.

    **Abstract methods** (every plant gives them; pure JAX):

    | method | returns |
    |---|---|
    | `vector_field(t, x, u)` | x' "n": the whole right-hand side, B1 g(x) and B2 w included |
    | `disturbance(t, x)` | w "p" |
    | `actuator_term(x)` | g(x) "m" (zeros if none) |
    | `outputs(x, u)` | z "q" |
    | `initial_state()` | x(0) "n" |

    **The T-S model:** `sector()` (the model is then built, checked and bounded for you,
    recommended) or all three of `ts_model()`, `memberships(x)`, `in_region(x)`; checked
    when the plant is built.

    **Hooks** (override as needed; the section "hooks" of this class holds them all):

    | hook | default |
    |---|---|
    | `sector()` | none: give it, or the three below |
    | `ts_model()`, `memberships(x)`, `in_region(x)` | from `sector()` |
    | `operating_point()` | None: the region contains x = 0 |
    | `check_settings()` | no check (eager checks of the settings, before the model is built) |
    | `actuator_limits()` | None: no limits |
    | `simulation_field()` | `vector_field` |
    | `sample_initial_states(rng, n)` | `initial_state()` for every case |
    | `default_lam()` | None: lambda required |
    | `design_spec()` | every channel in the objective, no bound |
    | `initial_set()` | None |
    | `default_horizon()` | 10.0 s |
    | `default_law()` | "smc" |
    | `tracking_generator()` | None: no tracking task |
    | `named_metrics(res, generic)` | {} |
    | `signal_info(kind)` | the T-S model's names |
    | `default_cost(law)` | `TrackingCost()` |

    **Final** (the machinery; refused at class creation when overridden): `parameters`,
    `theta`, `with_parameters`, `sample`, `sector_model`, `check_model`. The built-in
    plants are final classes (`typing.final`; subclassing one is refused): a plant of
    your own derives from AbstractPlant.

    Building a plant (its constructor, `dataclasses.replace`, or `with_parameters` of a
    fixed field) checks it and computes the premise bounds of `sector()` once, eagerly, in
    `__post_init__`; they are stored in the static field `premise_bounds` (a `BoundsRecord`
    with the fixed-field values they were computed for) and travel with the plant into
    jit / vmap / grad (plants/_bounds.py).
    """

    #: the premise bounds of `sector()` and the fixed-field values they belong to; set by
    #: `__post_init__` (None for a plant without `sector()`); not an __init__ argument
    premise_bounds: BoundsRecord | None = eqx.field(static=True, default=_NOT_BUILT, init=False, repr=False)

    # --- class creation: the contract checked once per class -----------------------------------
    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        name = cls.__name__
        for base in cls.__mro__[1:]:
            if base.__dict__.get("__final__", False):
                raise TypeError(f"{name}: {base.__name__} is a final plant class and cannot be subclassed; "
                                f"derive {name} from AbstractPlant (docs/OWN_PLANT.md), or set "
                                f"{base.__name__}'s fields and settings through its constructor")
        if "parameters" in cls.__dict__:
            raise TypeError(f"{name}: parameters() is derived from the field declarations: declare each "
                            f"uncertain parameter once, on its field, e.g. `m: float = param(2.0, box=(1.5, 2.5), "
                            f"unit='kg', doc='pendulum mass')` (from tsfm_jax.plants import param), and delete "
                            f"{name}.parameters()")
        for meth in FINAL_METHODS:
            if meth in cls.__dict__:
                raise TypeError(f"{name}: {meth}() is final (the machinery of AbstractPlant) and is not "
                                f"overridden; a plant gives the abstract methods and overrides hooks "
                                f"(AbstractPlant's docstring lists them)")
        for attr, value in cls.__dict__.items():  # the class's own declarations, before the dataclass
            if isinstance(value, dataclasses.Field) and PARAM_KEY in value.metadata:
                decl = value.metadata[PARAM_KEY]
                if value.metadata.get("static", False):
                    raise ValueError(f"{name}: field {attr!r}: a param(...) field is an array leaf, not static")
                if decl.box is not None:
                    try:
                        _as_parameter(attr, value.default, decl)
                    except ValueError as e:
                        raise ValueError(f"{name}: {e}") from None

    # --- construction: checks and the premise bounds ---------------------------------------------
    def __post_init__(self):
        # Runs at the end of the dataclass __init__, while equinox lets the fields be set:
        # the settings' own checks first, then the plant's values, its T-S model and its
        # premise bounds (every error one ValueError line starting with the class name).
        self.check_settings()
        self.premise_bounds = self._build_record()

    def __check_init__(self):
        if self.premise_bounds is _NOT_BUILT:
            name = type(self).__name__
            raise TypeError(f"{name}: AbstractPlant.__post_init__ did not run (it checks the plant and computes "
                            f"its premise bounds): a __post_init__ of {name} must call super().__post_init__(), "
                            f"and a custom __init__ must end with self.__post_init__()")

    def _build_record(self) -> BoundsRecord | None:
        """Check the plant (`_check_fields`) and compute its BoundsRecord (eager), or None
        without `sector()` or when built with traced fields (inside jit; `sector_model` then
        says so). Every error is one ValueError line starting with the class name."""
        if not _bounds.is_concrete(self):
            return None
        name = type(self).__name__
        self._check_fields()
        if type(self).sector is AbstractPlant.sector:
            missing = [m for m in _MODEL_HOOKS if getattr(type(self), m) is getattr(AbstractPlant, m)]
            if missing:
                raise TypeError(f"{name}: no T-S model: define sector() (the model is built for you) or all "
                                f"three of ts_model(), memberships() and in_region() (missing: {', '.join(missing)})")
            return None

        def spec_of(p):
            return p._complete(p.sector())

        try:
            return _bounds.record_of(self, spec_of, lambda sm: self._validate(sm, n_points=2000, seed=0))
        except DegeneratePremiseError as e:
            fields = [f.lstrip(".") for f in _bounds.dependencies(self, spec_of, premise=e.k, everything=True)]
            unc = {p.name for p in self.parameters()}
            hint = ""
            if fields:
                listed = ", ".join(repr(f) for f in fields)
                declared = [f for f in fields if f in unc]
                hint = (f"; it reads self.{declared[0]}, an uncertain parameter: read theta[{declared[0]!r}] "
                        f"instead" if declared else
                        f"; it reads the fixed field(s) {listed}: to let it vary, declare "
                        f"{'it' if len(fields) == 1 else 'them'} uncertain (param(..., box=...)) and read the "
                        f"value from theta")
            raise ValueError(f"{name}: {e}{hint}") from None
        except ValueError as e:
            raise ValueError(f"{name}: {e}") from None

    def _check_fields(self) -> None:
        """Eager checks of the values: every field leaf finite, every uncertain parameter's
        current value in its box, the actuator limits well formed."""
        name = type(self).__name__
        flat, _ = jax.tree_util.tree_flatten_with_path(self)
        for path, leaf in flat:
            if eqx.is_array_like(leaf) and not np.all(np.isfinite(np.asarray(leaf, dtype=float))):
                a = np.asarray(leaf, dtype=float)
                shown = float(a) if a.ndim == 0 else a.ravel()[~np.isfinite(a.ravel())][0]
                raise ValueError(f"{name}: field {jax.tree_util.keystr(path).lstrip('.')!r} = {shown} is not "
                                 f"finite; every field must be a finite number (fix its default or the value passed)")
        for p in self.parameters():
            a = np.asarray(getattr(self, p.name), dtype=float)
            lo, hi = p.box
            if not np.all((a >= lo) & (a <= hi)):
                bad = float(a) if a.ndim == 0 else float(a.ravel()[~((a.ravel() >= lo) & (a.ravel() <= hi))][0])
                raise ValueError(f"{name}: field {p.name!r} = {bad} is outside its box [{lo}, {hi}] (the T-S model "
                                 f"is exact only inside it)")
        checked_actuator_limits(self)  # the number of inputs is checked where it is known (sim.validate)

    # --- abstract methods: the nonlinear plant (pure JAX) -----------------------------------------
    @abc.abstractmethod
    def vector_field(self, t: Float[Array, ""], x: State, u: Input) -> State:
        """x' "n" of the nonlinear plant at time t, state x "n", input u "m".

        It is the WHOLE right-hand side: it includes the matched term B1(x) g(x) (with g from
        `actuator_term`) and the disturbance term B2(x) w (with w from `disturbance(t, x)`);
        the simulator integrates exactly this (or `simulation_field()`, the same field).
        Pure JAX (runs under jit/vmap/grad)."""

    @abc.abstractmethod
    def disturbance(self, t: Float[Array, ""], x: State) -> Disturbance:
        """w "p" at (t, x): the disturbance input of the performance channels (columns of B2)."""

    @abc.abstractmethod
    def actuator_term(self, x: State) -> Input:
        """g(x) "m": the matched term (fbar in eq. (1)) that enters with u through B1; the
        sliding gain rho must dominate ||S_i B1_i g(x)|| (Lemma 1). Zeros if there is none."""

    @abc.abstractmethod
    def outputs(self, x: State, u: Input) -> Output:
        """z "q": every performance output (all channels' rows), at the true parameters.
        The simulator passes the input the plant receives (the saturated one, see
        `actuator_limits`)."""

    @abc.abstractmethod
    def initial_state(self) -> State:
        """x(0) "n" of the default simulation."""

    # --- hooks: override as needed (each default documented here) ----------------------------------
    def sector(self) -> SectorSpec:
        """The sector-nonlinearity declaration of the T-S model (tsfm_jax.fuzzy.SectorSpec):
        premises z_k = phi_k(x, theta), the matrices as (multi-)affine functions of z and
        the region. Premise functions and `matrices` may use the plant's fixed fields
        (self.l, ...); uncertain parameters come in through theta (a dict name -> value, see
        `theta`). The parameter boxes and nominal values are filled in from the `param`
        declarations (leave SectorSpec.parameters and .nominal out). Default: none; give
        it, or override `ts_model`, `memberships` and `in_region`."""
        raise NotImplementedError(
            f"{type(self).__name__}: define sector() (automatic T-S model) or override ts_model(), "
            f"memberships() and in_region()")

    def ts_model(self) -> TSModel:
        """The r stacked rule matrices A (r,n,n), B1 (r,n,m), B2 (r,n,p), C (r,q,n), D (r,q,m)
        and the channels. Pure JAX in the fields (traceable); default from `sector()`."""
        return self.sector_model().ts

    def memberships(self, x: State | None = None) -> Memberships:
        """h "r" at state x (eqs. (4)-(5)): h_i >= 0, sum 1 inside the region, with the
        premises at this plant's true parameters. Pure JAX; default from `sector()`."""
        return self.sector_model().memberships(x, self.theta())

    def in_region(self, x: State | None = None) -> Bool[Array, ""]:
        """True where the T-S model equals the plant: the region box holds and every premise
        is inside its bounds. Pure JAX; default from `sector()`."""
        return self.sector_model().in_region(x, self.theta())

    def operating_point(self) -> State | None:
        """The state the sector region must contain and where every premise must be finite
        (checked when the plant is built). Default None: x = 0, the equilibrium the design
        regulates to. Override it for a plant that runs elsewhere (e.g. a tracking task away
        from 0); the region must still contain the returned state."""
        return None

    def check_settings(self) -> None:
        """Eager checks of the plant's settings (its static fields: a region, a scale, a
        limit), run when the plant is built, before its T-S model is: raise one ValueError
        line starting with the class name. Default: none."""

    def actuator_limits(self) -> tuple[Float[np.ndarray, " m"], Float[np.ndarray, " m"]] | None:
        """The actuator limits (lo "m", hi "m"), or None (default): no limits.

        With limits, `simulate`, `sweep` and `refine` integrate x' = f(t, x, clip(u, lo, hi))
        (the law's command u saturated inside the vector field; opt out with
        `make_config(..., saturate=False)` or `--no-saturation`) and report per case the
        peak |u| per input (commanded and applied), the fraction of the horizon at a limit
        and a `saturated` flag. An infinite entry leaves that side of that input unlimited.
        The limits are constants of the plant (numbers or static fields, not uncertain
        parameters); they are checked eagerly (`checked_actuator_limits`: one ValueError
        line for NaN, lo >= hi, or a length other than m)."""
        return None

    def simulation_field(self) -> Callable[[Float[Array, ""], State, Input], State]:
        """The field (t, x, u) -> x' "n" the simulator integrates: the same dynamics as
        `vector_field`, with what does not depend on (t, x, u) computed once. The simulator
        calls this once per case, outside the ODE solve, and integrates the returned
        callable (e.g. a module holding the true-parameter matrices). Default:
        `self.vector_field`."""
        return self.vector_field

    def sample_initial_states(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n, n_states) initial states of n sampled cases, drawn with `rng` after the
        parameters (`sample`). Default: `initial_state()` for every case (no draw)."""
        x0 = np.asarray(self.initial_state(), dtype=float)
        return np.broadcast_to(x0, (n, x0.shape[0])).copy()

    def default_lam(self) -> float | None:
        """The sliding pole lambda < 0 of `design` when --lam is not given (None: required)."""
        return None

    def design_spec(self):
        """The default H2 specification, a `Specification` (objective channels, bounds
        {channel: bound on its squared H2 norm}; default: every channel in the objective, no
        bound) (docs/METHOD.md sections 4, 8, 9: a one-channel problem with D = 0 is cheap
        control; bound an effort channel)."""
        from ..core.specification import Specification

        return Specification(objective=tuple(self.ts_model().channel_names))

    def initial_set(self):
        """The set of initial states the design's peak input bound is certified for
        (`design(..., input_bound=u_max)`; docs/METHOD.md section 12): a
        `tsfm_jax.core.initial_set.InitialSet` (box vertices, vertices, or an ellipsoid,
        containing the equilibrium x = 0), or None (the default: none declared)."""
        return None

    def default_horizon(self) -> float:
        """Final time (s) of `simulate`, `sweep` and `refine` when none is given. Default 10."""
        return 10.0

    def default_law(self) -> str:
        """The law `refine` uses when none is given: "smc" (eqs. (22)-(25), the default) or
        "tracking" (eqs. (60)-(75), needs `tracking_generator`)."""
        return "smc"

    def tracking_generator(self):
        """The desired-state generator of the tracking law (eqs. (71)-(72)), e.g.
        `tsfm_jax.core.ChainGenerator(reference, n, y_index, v_index)`; None (default): this
        plant has no tracking task."""
        return None

    def named_metrics(self, res, generic: dict) -> dict:
        """Plant-specific metrics of ONE case (added to `core.metrics.case_metrics`): res a SimResult of one
        case, generic the package's metrics of it (control_energy, z_rms "q", ...). Pure JAX,
        each value a scalar. Default none."""
        return {}

    def signal_info(self, kind: str) -> list[tuple[str, float | None]] | None:
        """Plot labels of the entries of x ("x"), z ("z") or u ("u"): [(label with unit,
        |limit| or None)], or None for index labels. Default: the T-S model's state / output
        names, no limits; for "u", with actuator limits declared, the input names (u1, u2,
        ... without) with the limit where `actuator_limits()` gives a finite one symmetric
        about 0 (None without limits). Plain Python, not under jit."""
        model = self.ts_model()
        if kind == "u":
            lims = checked_actuator_limits(self)
            if lims is None:
                return None
            labels = model.input_names or tuple(f"u{i + 1}" for i in range(model.m))
            sym = [float(h) if np.isfinite(h) and lo == -h else None for lo, h in zip(*lims, strict=True)]
            return [(str(nm), lim) for nm, lim in zip(labels, sym, strict=True)]
        names = {"x": model.state_names, "z": model.output_names}.get(kind)
        return [(str(nm), None) for nm in names] if names else None

    def default_cost(self, law: str):
        """The default per-case refinement cost for `law` (a tsfm_jax.core.costs cost object).
        Default: tracking ISE + 0.1 x control energy (normalized), for any law."""
        return TrackingCost()

    # --- final: the machinery (not overridden) -----------------------------------------------------
    @classmethod
    def parameters(cls) -> tuple[Parameter, ...]:
        """The uncertain parameters: one `Parameter` per field declared with
        `param(..., box=...)`, in field order (none without such fields). A classmethod:
        the declarations belong to the class (`HalfCar.parameters()` needs no instance)."""
        return _declared(cls)

    def theta(self) -> dict:
        """{name: current value} of the uncertain parameters (what premises receive)."""
        return {p.name: getattr(self, p.name) for p in self.parameters()}

    def with_parameters(self, *, check: bool = True, **values) -> AbstractPlant:
        """A copy with fields replaced (scalars or "B" arrays). check=True: ValueError for a
        name that is not a field, a value that is not finite, or an uncertain parameter
        outside its box. A fixed field the premise bounds depend on gets the copy its own
        bounds (recomputed eagerly)."""
        if not values:
            return self
        fields = leaf_fields(self)
        boxes = {p.name: p.box for p in self.parameters()}
        for k, v in values.items():
            if k not in fields:
                raise ValueError(f"{type(self).__name__} has no parameter {k!r}; "
                                 f"its parameters are {sorted(fields)}")
            if check and not isinstance(v, jax.core.Tracer) and not np.all(np.isfinite(np.asarray(v, dtype=float))):
                raise ValueError(f"{k}={v} is not finite")
            if check and k in boxes and not isinstance(v, jax.core.Tracer):
                a = np.asarray(v, dtype=float)
                lo, hi = boxes[k]
                if not np.all((a >= lo) & (a <= hi)):
                    raise ValueError(f"{k}={v} is outside its box [{lo}, {hi}]")
        names = list(values)
        arrays = {k: jnp.asarray(v, dtype=float) for k, v in values.items()}
        new = eqx.tree_at(lambda q: [getattr(q, k) for k in names], self, [arrays[k] for k in names])
        rec = new.premise_bounds  # (not yet a record while the plant itself is being built)
        if isinstance(rec, BoundsRecord) and _bounds.is_concrete(new) and not _bounds.matches(rec, new):
            # a fixed field the premise bounds depend on changed: this copy is built through
            # the constructor, which computes its own bounds
            new._checked_record(rec, stale_only=True)
            return dataclasses.replace(self, **arrays)
        return new

    def sample(self, n: int, seed: int = 0, *, mode: str = "uniform") -> Cases:
        """n simulation cases: THE sampler of the package (sim, refine, reproduce use it).

        RNG convention: `numpy.random.default_rng(seed)` draws, in this order, the uncertain
        parameters (an (n, len(parameters())) uniform array, one column per parameter in
        `parameters()` order, scaled to its box), then `sample_initial_states(rng, n)`.
        mode "grid": the parameters on a full tensor grid, c points per box (n = c^d; c = 1:
        the box centres). Eager. Returns Cases(plant batched "B", x0 "B n")."""
        n = int(n)
        if n < 1:
            raise ValueError(f"n: must be >= 1, got {n}")
        params = self.parameters()
        rng = np.random.default_rng(int(seed))
        d = len(params)
        if mode == "uniform":
            unit = rng.uniform(size=(n, d))
        elif mode == "grid":
            if d == 0:
                raise ValueError(f"mode: 'grid' needs uncertain parameters; {type(self).__name__} has none")
            c = int(round(n ** (1.0 / d)))
            if c**d != n:
                raise ValueError(f"n: mode 'grid' needs n = c^{d} (one axis per parameter "
                                 f"{tuple(p.name for p in params)}), got {n}")
            axis = np.array([0.5]) if c == 1 else np.linspace(0.0, 1.0, c)
            unit = np.stack(np.meshgrid(*([axis] * d), indexing="ij"), axis=-1).reshape(n, d)
        else:
            raise ValueError(f"mode: must be 'uniform' or 'grid', got {mode!r}")
        vals = {p.name: p.box[0] + unit[:, i] * (p.box[1] - p.box[0]) for i, p in enumerate(params)}
        x0 = self.sample_initial_states(rng, n)
        return Cases(plant=as_batch(self.with_parameters(check=False, **vals), n), x0=jnp.asarray(x0))

    def sector_model(self) -> SectorModel:
        """The SectorModel of `sector()` with this plant's premise bounds (`premise_bounds`,
        computed when the plant was built: dense grid + pattern search, or the declared
        bounds checked; the model checked against the plant at 2000 random points). Under
        jit / vmap / grad the recorded bounds are used and the vertex matrices are rebuilt
        from the (possibly traced) fields; if a fixed field the bounds depend on differs
        from its recorded value, eagerly the bounds are recomputed, under a trace the
        outputs raise (`equinox.error_if`)."""
        rec = self.premise_bounds
        spec = self._complete(self.sector())
        if _bounds.is_concrete(self):
            if rec is None or not _bounds.matches(rec, self):
                rec = self._checked_record(rec)
            return SectorModel.from_bounds(spec, rec.bounds)
        if rec is None:
            raise ValueError(f"{type(self).__name__}: no premise bounds: this plant was built inside "
                             f"jit/vmap/grad (traced fields); build it outside and pass it in")
        return SectorModel.from_bounds(spec, rec.bounds, guard=_bounds.guard(rec, self))

    def check_model(self, *, n_points: int = 10_000, seed: int = 0, rtol_matrices: float = 1e-12,
                    rtol_field: float = 1e-10) -> dict:
        """Eager exactness check of the sector model (SectorModel.validate) at `n_points`
        random points of the region x parameter box: blended rule matrices vs matrices(z(x))
        and the T-S vector field vs `vector_field`. Returns the figures; ValueError above
        the tolerances."""
        return self._validate(self.sector_model(), n_points=n_points, seed=seed, rtol_matrices=rtol_matrices,
                              rtol_field=rtol_field)

    # --- private helpers of the machinery ------------------------------------------------------------
    def _checked_record(self, rec: BoundsRecord | None, stale_only: bool = False) -> BoundsRecord | None:
        """Eager recomputation for a plant whose record is missing or stale; a field batched
        with values other than the recorded ones cannot have one set of bounds (stale_only:
        only that check, no recomputation)."""
        if rec is not None:
            for name in _bounds.stale_fields(rec, self):
                a = np.asarray(_bounds._values(self, "." + name))
                if a.ndim and not np.all(a == a.ravel()[0]):
                    raise ValueError(f"{type(self).__name__}: field {name!r} is batched with different values "
                                     f"{a.ravel()[:4].tolist()}..., but the premise bounds depend on it "
                                     f"(computed for {rec.describe()}); declare {name!r} an uncertain "
                                     f"parameter (param(..., box=...)) or build one plant per value")
        if stale_only:
            return None
        new = self._build_record()
        if new is None:
            raise ValueError(f"{type(self).__name__}: define sector() (automatic T-S model) or override "
                             f"ts_model(), memberships() and in_region()")
        return new

    def _complete(self, spec: SectorSpec) -> SectorSpec:
        """`sector()`'s SectorSpec with the parameter boxes and nominal values of the `param`
        declarations and the plant's operating point; a declaration that repeats the boxes
        or nominal values is refused (they are declared once, on the fields)."""
        if not isinstance(spec, SectorSpec):
            raise ValueError(f"sector: {type(self).__name__}.sector() must return a SectorSpec, "
                             f"got {type(spec).__name__}")
        if spec.parameters or spec.nominal is not None:
            given = "parameters=" if spec.parameters else "nominal="
            raise ValueError(f"sector: SectorSpec({given}...) repeats the uncertain parameters, which are "
                             f"declared once, on their fields (param(nominal, box=(lo, hi))): leave "
                             f"SectorSpec.parameters and .nominal out, the plant fills them in")
        if spec.operating_point is None and self.operating_point() is not None:
            spec = dataclasses.replace(spec, operating_point=tuple(
                float(v) for v in np.asarray(self.operating_point(), dtype=float).ravel()))
        params = self.parameters()
        if params:
            spec = dataclasses.replace(spec, parameters={p.name: p.box for p in params},
                                       nominal={p.name: p.nominal for p in params})
        return spec

    def _validate(self, sm: SectorModel, **kw) -> dict:
        def field(t, x, u, theta):
            p = self.with_parameters(check=False, **theta)
            return p.vector_field(t, x, u), p.actuator_term(x), p.disturbance(t, x)

        return sm.validate(field, **kw)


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
