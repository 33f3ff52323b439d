"""The package's names: one table from a name to the object it means, importing nothing.

Every name a user may give as a string (the command line's --law, --switch, --mixing,
--solver and PLANT; `make_law(kind, ...)`; a plant's `default_law()`) is a row here: a kind,
a name and a target "module:attribute", imported on first use. `tsfm-jax` builds its
argument choices from this table without importing JAX or cvxpy; the Python side builds
its objects from the same rows:

    =========  ==============================================  =====================================
    kind       what the target is                              read by
    =========  ==============================================  =====================================
    "law"      an `AbstractLaw` class with `from_design`       `control.make_law`, `control.LAWS`,
               (tag "sliding": it has sliding surfaces S)      --law of simulate / sweep / refine
    "switch"   an `AbstractSwitch` class                       `control.switch_named`, --switch
    "mixing"   an `AbstractMixing` class                       `control.mixing_named`, --mixing
    "solver"   an `AbstractSDPSolver` class                    `synthesis.solver.from_name`, --solver
    "plant"    an `AbstractPlant` class (built with defaults)  the command line's PLANT
    =========  ==============================================  =====================================

A law, a switch, a mixing, a solver or a plant of your own is one file and one call, with
no file of the package edited:

    from tsfm_jax import registry

    registry.register("law", "saturating-pdc", "my_laws:SaturatingPDC")
    registry.register("solver", "logged", "my_solvers:LoggedClarabel")

    make_law("saturating-pdc", d)                    # my_laws.SaturatingPDC.from_design(d)
    design(model, lam, spec, solver=registry.load("solver", "logged")())

A name is lowercase letters, digits, "-" and "_" (what a command line spells). The
built-in rows cannot be replaced or removed; `unregister` removes a row of your own. A row
registered in Python lives in that process: `tsfm_jax.cli.main([...])` called after
`register` offers it as a choice; the `tsfm-jax` command, a new process, sees the built-in
rows (its PLANT also takes path/to/file.py:Class).
"""

from __future__ import annotations

import dataclasses
import importlib
import re
from collections.abc import Iterable, Iterator, Mapping

#: the kinds of names, in the order of the module docstring's table
KINDS: tuple[str, ...] = ("law", "switch", "mixing", "solver", "plant")

_NAME = re.compile(r"[a-z0-9][a-z0-9_-]*\Z")
_TARGET = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_][A-Za-z0-9_]*\Z")


@dataclasses.dataclass(frozen=True)
class Entry:
    """One row: `name` of kind `kind` means the attribute `target` ("module:attribute");
    `tags` are what the command line must know without importing it ("sliding": a law with
    sliding surfaces, the laws `refine` trains)."""

    kind: str
    name: str
    target: str
    tags: frozenset[str] = frozenset()

    def load(self) -> object:
        """The target object (its module imported on first use); ValueError naming the row
        when the module cannot be imported or has no such attribute."""
        module, _, attr = self.target.partition(":")
        try:
            mod = importlib.import_module(module)
        except ImportError as e:
            raise ValueError(f"{self.kind} {self.name!r}: cannot import module {module!r} of its target "
                             f"{self.target!r} ({e})") from None
        try:
            return getattr(mod, attr)
        except AttributeError:
            raise ValueError(f"{self.kind} {self.name!r}: module {module!r} has no attribute {attr!r} "
                             f"(target {self.target!r})") from None


def _built_in() -> dict[str, dict[str, Entry]]:
    rows = (
        ("law", "pdc", "tsfm_jax.control.pdc:PDC", ()),
        ("law", "smc", "tsfm_jax.control.smc:SlidingMode", ("sliding",)),
        ("law", "tracking", "tsfm_jax.control.tracking:Tracking", ("sliding",)),
        ("switch", "boundary", "tsfm_jax.control.switch:BoundaryLayer", ()),
        ("switch", "exact", "tsfm_jax.control.switch:ExactSwitch", ()),
        ("mixing", "rule", "tsfm_jax.control.mixing:PerRule", ()),
        ("mixing", "blended", "tsfm_jax.control.mixing:Blended", ()),
        ("solver", "auto", "tsfm_jax.synthesis.solver:Auto", ()),
        ("solver", "clarabel", "tsfm_jax.synthesis.solver:Clarabel", ()),
        ("solver", "scs", "tsfm_jax.synthesis.solver:SCS", ()),
        ("solver", "ipm", "tsfm_jax.synthesis.solver:IPM", ()),
        ("plant", "mass-spring", "tsfm_jax.plants:MassSpring", ()),
        ("plant", "half-car", "tsfm_jax.plants:HalfCar", ()),
        ("plant", "inverted-pendulum", "tsfm_jax.plants:InvertedPendulum", ()),
    )
    table: dict[str, dict[str, Entry]] = {k: {} for k in KINDS}
    for kind, name, target, tags in rows:
        table[kind][name] = Entry(kind, name, target, frozenset(tags))
    return table


_TABLE = _built_in()
_BUILT_IN = frozenset((kind, name) for kind, rows in _TABLE.items() for name in rows)


def _kind(kind: str) -> dict[str, Entry]:
    if kind not in _TABLE:
        raise ValueError(f"kind: must be one of {KINDS}, got {kind!r}")
    return _TABLE[kind]


def register(kind: str, name: str, target: str, *, tags: Iterable[str] = ()) -> Entry:
    """Add `name` of kind `kind` (one of `KINDS`) meaning `target`, a "module:attribute"
    string (the module must be importable, e.g. a file on sys.path; it is imported on first
    use, not here). tags: e.g. ("sliding",) for a law with sliding surfaces. Registering
    the same row again is a no-op; a name taken by another row is a ValueError naming
    `name`. Returns the row."""
    rows = _kind(kind)
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(f"name: must be lowercase letters, digits, '-' or '_' (starting with a letter or a "
                         f"digit), got {name!r}")
    if not isinstance(target, str) or not _TARGET.match(target):
        raise ValueError(f"target: must be 'module.path:attribute', got {target!r}")
    if isinstance(tags, str) or not all(isinstance(t, str) and t for t in tags):
        raise ValueError(f"tags: must be an iterable of non-empty strings, got {tags!r}")
    entry = Entry(kind, name, target, frozenset(tags))
    old = rows.get(name)
    if old is not None and old != entry:
        raise ValueError(f"name: {kind} {name!r} is already registered as {old.target!r}; choose another name")
    rows[name] = entry
    return entry


def unregister(kind: str, name: str) -> None:
    """Remove a row added by `register` (ValueError naming `name` for a built-in or an
    unknown row)."""
    rows = _kind(kind)
    if (kind, name) in _BUILT_IN:
        raise ValueError(f"name: {kind} {name!r} is built in; it cannot be removed")
    if name not in rows:
        raise ValueError(f"name: no {kind} named {name!r} is registered")
    del rows[name]


def names(kind: str, *, tag: str | None = None) -> tuple[str, ...]:
    """The names of kind `kind` (those carrying `tag`, if given), built-in first, then in
    the order registered."""
    return tuple(n for n, e in _kind(kind).items() if tag is None or tag in e.tags)


def entry(kind: str, name: str, arg: str | None = None) -> Entry:
    """The row of `name`; ValueError naming `arg` (default: the kind) with the known names
    when there is none."""
    rows = _kind(kind)
    if name not in rows:
        raise ValueError(f"{arg or kind}: expected one of {names(kind)}, got {name!r}")
    return rows[name]


def load(kind: str, name: str, arg: str | None = None) -> object:
    """The object `name` of kind `kind` means (e.g. `load("solver", "ipm")` is the class
    `IPM`), importing its module; ValueError naming `arg` (default: the kind) for an unknown
    name."""
    return entry(kind, name, arg).load()


class Table(Mapping):
    """A live read-only view of one kind (name -> object), optionally of one tag: it sees
    later registrations, and imports a row's module only when that row is read."""

    def __init__(self, kind: str, tag: str | None = None):
        _kind(kind)
        self.kind, self.tag = kind, tag

    def __getitem__(self, name: str) -> object:
        if name not in self:
            raise KeyError(name)
        return load(self.kind, name)

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in names(self.kind, tag=self.tag)

    def __iter__(self) -> Iterator[str]:
        return iter(names(self.kind, tag=self.tag))

    def __len__(self) -> int:
        return len(names(self.kind, tag=self.tag))

    def __repr__(self) -> str:
        tag = "" if self.tag is None else f", tag={self.tag!r}"
        return f"registry.Table({self.kind!r}{tag}: {', '.join(self)})"
