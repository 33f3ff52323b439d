"""The plant contract: everything plant-specific lives in the plant class (docs/OWN_PLANT.md,
docs/METHOD.md sections 1, 8, 9).

A plant is an `equinox.Module` whose dataclass fields are its physical parameters. Every
method below is pure JAX unless it says "eager": it must run under `jax.jit`, `jax.vmap`
(over a batch of plants, see `as_batch`) and `jax.grad`, with x a float64 array. Shapes:
n states, m inputs, p disturbance inputs, q performance outputs, r rules.
"""

from __future__ import annotations

import abc
import dataclasses
import math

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
    """An uncertain plant parameter: the dataclass field `name`, its nominal value and its
    box (lo, hi) (the T-S model must be exact for every value in the box)."""

    name: str
    nominal: float
    box: tuple[float, float]
    description: str = ""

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


class Cases(eqx.Module):
    """A batch of simulation cases: `plant` with every parameter leaf batched "B", x0 "B n"."""

    plant: AbstractPlant
    x0: Float[Array, "B n"]

    @property
    def size(self) -> int:
        return int(self.x0.shape[0])


class AbstractPlant(eqx.Module):
    """A nonlinear plant x' = A(x) x + B1(x) (u + g(x)) + B2(x) w, z = C(x) x + D(x) u
    (eq. (1)), with a T-S model that is exact on a region.

    Must implement: `vector_field`, `disturbance`, `actuator_term`, `outputs`,
    `initial_state`, and EITHER `sector` (the T-S model is then built automatically,
    recommended) OR all three of `ts_model`, `memberships`, `in_region`.
    Should implement (the defaults say what they do): `parameters`, `default_lam`,
    `design_spec`, `default_horizon`, `default_law`, `tracking_generator`,
    `named_metrics`, `default_cost`, `sample_initial_states`, `actuator_limits`.

    Physical parameters are array leaves, so a batch of load cases is a plant PyTree with
    a leading batch axis on those leaves (`as_batch`, `sample`). Everything static (boxes,
    limits) is an `eqx.field(static=True)`.

    Building a plant (its constructor, or `with_parameters` of a fixed field) computes the
    premise bounds of `sector()` once, eagerly, and checks the model; they are stored in the
    static field `premise_bounds` (a `BoundsRecord`, with the fixed-field values they were
    computed for) and travel with the plant into jit / vmap / grad (plants/_bounds.py).
    """

    #: the premise bounds of `sector()` and the fixed-field values they belong to; set when
    #: the plant is built (None for a plant without `sector()`); not an __init__ argument
    premise_bounds: BoundsRecord | None = eqx.field(static=True, default=None, init=False, repr=False)

    def __check_init__(self):
        # Runs after every subclass's own __check_init__ (equinox calls them along the MRO),
        # for the dataclass __init__ and a custom one alike: the one place every
        # construction passes. The record is written into the new, not yet shared, object.
        object.__setattr__(self, _bounds.FIELD, self._build_record())

    def _build_record(self) -> BoundsRecord | None:
        """Check the plant (`_check_fields`) and compute its BoundsRecord (eager), or None
        without `sector()` or when built with traced fields (inside jit; `sector_model` then
        says so). Every error is one ValueError line starting with the class name."""
        if not _bounds.is_concrete(self):
            return None
        name = type(self).__name__
        self._check_fields()
        if type(self).sector is AbstractPlant.sector:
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
                        f"{'it' if len(fields) == 1 else 'them'} uncertain (parameters()) and read the value "
                        f"from theta")
            raise ValueError(f"{name}: {e}{hint}") from None
        except ValueError as e:
            raise ValueError(f"{name}: {e}") from None

    def _check_fields(self) -> None:
        """Eager checks of the values: every field leaf finite, the uncertain parameters
        declared as fields with finite nominals and boxes, their current values in the box."""
        name = type(self).__name__
        try:
            params = self.parameters()
        except ValueError as e:
            raise ValueError(f"{name}: parameters(): {e}") from None
        fields = {f.name for f in dataclasses.fields(self)}
        flat, _ = jax.tree_util.tree_flatten_with_path(self)
        for path, leaf in flat:
            if eqx.is_array_like(leaf) and not np.all(np.isfinite(np.asarray(leaf, dtype=float))):
                a = np.asarray(leaf, dtype=float)
                shown = float(a) if a.ndim == 0 else a.ravel()[~np.isfinite(a.ravel())][0]
                raise ValueError(f"{name}: field {jax.tree_util.keystr(path).lstrip('.')!r} = {shown} is not "
                                 f"finite; every field must be a finite number (fix its default or the value passed)")
        for p in params:
            if p.name not in fields:
                raise ValueError(f"{name}: parameters() names {p.name!r}, which is not a field of the plant")
            a = np.asarray(getattr(self, p.name), dtype=float)
            lo, hi = p.box
            if not np.all((a >= lo) & (a <= hi)):
                bad = float(a) if a.ndim == 0 else float(a.ravel()[~((a.ravel() >= lo) & (a.ravel() <= hi))][0])
                raise ValueError(f"{name}: field {p.name!r} = {bad} is outside its box [{lo}, {hi}] (the T-S model "
                                 f"is exact only inside it)")
        checked_actuator_limits(self)  # the number of inputs is checked where it is known (sim.validate)

    # --- the nonlinear plant (must implement; pure JAX) -------------------------------------
    @abc.abstractmethod
    def vector_field(self, t: Float[Array, ""], x: State, u: Input) -> State:
        """x' "n" of the nonlinear plant at time t, state x "n", input u "m".

        It is the WHOLE right-hand side: it includes the matched term B1(x) g(x) (with g from
        `actuator_term`) and the disturbance term B2(x) w (with w from `disturbance(t, x)`);
        the simulator integrates exactly this. Pure JAX (runs under jit/vmap/grad)."""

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

    # --- the T-S model ------------------------------------------------------------------------
    def sector(self) -> SectorSpec:
        """The sector-nonlinearity declaration of the T-S model (tsfm_jax.fuzzy.SectorSpec):
        premises z_k = phi_k(x, theta), the matrices as (multi-)affine functions of z, the
        region and the parameter boxes. Premise functions and `matrices` may use the
        plant's fixed fields (self.l, ...); uncertain parameters come in through theta
        (a dict name -> value, see `theta`). Override this, or the three methods below."""
        raise NotImplementedError(
            f"{type(self).__name__}: define sector() (automatic T-S model) or override ts_model(), "
            f"memberships() and in_region()")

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

    def _checked_record(self, rec: BoundsRecord | None) -> BoundsRecord:
        """Eager recomputation for a plant whose record is missing or stale; a field batched
        with values other than the recorded ones cannot have one set of bounds."""
        if rec is not None:
            for name in _bounds.stale_fields(rec, self):
                a = np.asarray(_bounds._values(self, "." + name))
                if a.ndim and not np.all(a == a.ravel()[0]):
                    raise ValueError(f"{type(self).__name__}: field {name!r} is batched with different values "
                                     f"{a.ravel()[:4].tolist()}..., but the premise bounds depend on it "
                                     f"(computed for {rec.describe()}); declare {name!r} an uncertain "
                                     f"parameter (parameters()) or build one plant per value")
        new = self._build_record()
        if new is None:
            raise ValueError(f"{type(self).__name__}: define sector() (automatic T-S model) or override "
                             f"ts_model(), memberships() and in_region()")
        return new

    def _complete(self, spec: SectorSpec) -> SectorSpec:
        """Fill SectorSpec.parameters / nominal from `parameters()` where not given; refuse a
        declaration whose boxes disagree with `parameters()`."""
        if not isinstance(spec, SectorSpec):
            raise ValueError(f"sector: {type(self).__name__}.sector() must return a SectorSpec, "
                             f"got {type(spec).__name__}")
        if spec.operating_point is None and self.operating_point() is not None:
            spec = dataclasses.replace(spec, operating_point=tuple(
                float(v) for v in np.asarray(self.operating_point(), dtype=float).ravel()))
        params = self.parameters()
        if not params:
            return spec
        mine = {p.name: (float(p.box[0]), float(p.box[1])) for p in params}
        if not spec.parameters:
            spec = dataclasses.replace(spec, parameters=mine)
        else:
            for k, box in spec.parameters.items():
                if k in mine and tuple(float(b) for b in box) != mine[k]:
                    raise ValueError(f"sector: parameters[{k!r}] = {tuple(box)} disagrees with "
                                     f"parameters() box {mine[k]}")
        if spec.nominal is None:
            spec = dataclasses.replace(spec, nominal={p.name: float(p.nominal) for p in params
                                                      if p.name in spec.parameters})
        return spec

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

    def check_model(self, *, n_points: int = 10_000, seed: int = 0, rtol_matrices: float = 1e-12,
                    rtol_field: float = 1e-10) -> dict:
        """Eager exactness check of the sector model (SectorModel.validate) at `n_points`
        random points of the region x parameter box: blended rule matrices vs matrices(z(x))
        and the T-S vector field vs `vector_field`. Returns the figures; ValueError above
        the tolerances."""
        return self._validate(self.sector_model(), n_points=n_points, seed=seed, rtol_matrices=rtol_matrices,
                              rtol_field=rtol_field)

    def _validate(self, sm: SectorModel, **kw) -> dict:
        def field(t, x, u, theta):
            p = self.with_parameters(check=False, **theta)
            return p.vector_field(t, x, u), p.actuator_term(x), p.disturbance(t, x)

        return sm.validate(field, **kw)

    def operating_point(self) -> State | None:
        """The state the sector region must contain and where every premise must be finite
        (checked when the plant is built). Default None: x = 0, the equilibrium the design
        regulates to. Override it for a plant that runs elsewhere (e.g. a tracking task away
        from 0); the region must still contain the returned state."""
        return None

    # --- uncertain parameters and the one sampler -----------------------------------------------
    def parameters(self) -> tuple[Parameter, ...]:
        """The uncertain parameters (name = a dataclass field, nominal, box). Default none."""
        return ()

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
        fields = {f.name for f in dataclasses.fields(self) if not f.metadata.get("static", False)}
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
        new = eqx.tree_at(lambda q: [getattr(q, k) for k in names], self,
                          [jnp.asarray(values[k], dtype=float) for k in names])
        rec = new.premise_bounds
        if rec is not None and _bounds.is_concrete(new) and not _bounds.matches(rec, new):
            # a fixed field the premise bounds depend on changed: this copy gets its own
            # (a fresh object, not yet shared)
            object.__setattr__(new, _bounds.FIELD, new._checked_record(rec))
        return new

    def sample_initial_states(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n, n_states) initial states of n sampled cases, drawn with `rng` after the
        parameters. Default: `initial_state()` for every case (no draw)."""
        x0 = np.asarray(self.initial_state(), dtype=float)
        return np.broadcast_to(x0, (n, x0.shape[0])).copy()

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

    # --- defaults of the tool chain (override as needed) -----------------------------------------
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
        """Final time (s) of `simulate`, `sweep` and `refine` when none is given."""
        return 10.0

    def default_law(self) -> str:
        """The law `refine` uses when none is given: "smc" (eqs. (22)-(25)) or "tracking"
        (eqs. (60)-(75), needs `tracking_generator`)."""
        return "smc"

    def tracking_generator(self):
        """The desired-state generator of the tracking law (eqs. (71)-(72)), e.g.
        `tsfm_jax.core.ChainGenerator(reference, n, y_index, v_index)`; None: this plant
        has no tracking task."""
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
