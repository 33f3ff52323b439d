"""Shared helpers of the subcommands: resolving PLANT / MODEL, --param, help formatting,
reading and writing JSON."""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import importlib.util
import inspect
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .. import registry

if TYPE_CHECKING:
    from ..fuzzy import TSModel
    from ..plants import AbstractPlant


def plant_help() -> str:
    """What PLANT may be: a plant name of the registry (`tsfm_jax.registry`, kind "plant":
    the built-in plants and any registered one, imported when a command runs, not while
    arguments are parsed), package.module:Class or path/to/file.py:Class."""
    return ("a built-in plant (" + " | ".join(registry.names("plant")) + "), a class given as "
            "package.module:Class, or a plant file given as path/to/file.py:Class (instantiated with its "
            "defaults; see docs/OWN_PLANT.md)")


class UserError(Exception):
    """A mistake in the command line or an input file (printed as one line, exit 2)."""


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the module docstrings' layout and appends "(default: X)" to every option that
    takes a value and whose help does not already say its default (a flag, store_true or
    store_false, is off unless given: its stored default would read backwards)."""

    def _get_help_string(self, action):
        h = action.help or ""
        if "default" in h or action.default is argparse.SUPPRESS or not action.option_strings or action.nargs == 0:
            return h
        if action.required:
            return h + " (required)"
        return h + " (default: %(default)s)"


#: the JAX options `compile_cache` sets unless given (JAX reads them from the environment
#: when it is imported): every compile is kept, however short (the design command's ten
#: or so are 10-100 ms each and a few kB on disk)
def add_plant_args(p: argparse.ArgumentParser, *, model_file: bool = False) -> None:
    """PLANT positional and --param (every command that takes a plant)."""
    p.add_argument("model", metavar="PLANT", help=plant_help() + ("; or the path of a model JSON file "
                   "(design only: a T-S model without a nonlinear plant)" if model_file else ""))
    p.add_argument("--param", action="append", dest="params", metavar="NAME=VALUE", default=None,
                   help="override a plant parameter or a scalar setting such as force_limit (repeatable); an "
                        "uncertain parameter must stay in its box (default: none, the plant's defaults)")


def add_quiet(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quiet", action="store_true", help="no progress bars or progress messages")


def parse_assignments(items, option: str) -> dict[str, float]:
    """NAME=VALUE strings of a repeatable option -> {NAME: float(VALUE)}; UserError naming
    `option` on a missing "=", an empty name or a value that is not a number."""
    out: dict[str, float] = {}
    for it in items or ():
        name, sep, val = it.partition("=")
        if not sep or not name.strip():
            raise UserError(f"{option}: expected NAME=VALUE, got {it!r}")
        try:
            out[name] = float(val)
        except ValueError:
            raise UserError(f"{option}: value of {name!r} is not a number: {val!r}") from None
    return out


def parse_params(items) -> dict[str, float]:
    """--param NAME=VALUE items (names stripped of surrounding spaces)."""
    return {k.strip(): v for k, v in parse_assignments(items, "--param").items()}


def _import_file(path: Path, where: str):
    st = path.stat()  # the module is reused only while the file is unchanged
    name = "tsfm_user_plant_" + str(abs(hash((str(path.resolve()), st.st_mtime_ns, st.st_size))))
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise UserError(f"{where}: cannot import {str(path)!r} as a Python file")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    folder = str(path.resolve().parent)  # the file may import its sibling modules
    sys.path.insert(0, folder)
    try:
        spec.loader.exec_module(mod)
    except Exception as e:  # noqa: BLE001 - the user's file: report its failure in one line
        del sys.modules[name]
        raise UserError(f"{where}: importing {str(path)!r} failed: {type(e).__name__}: {e}") from None
    finally:
        sys.path.remove(folder)
    return mod


def plant_class(spec: str, where: str = "PLANT") -> type:
    """The plant class named by `spec` (built-in name, package.module:Class, file.py:Class)."""
    from ..plants import AbstractPlant

    if spec in registry.names("plant"):
        try:
            cls = registry.load("plant", spec, where)
        except ValueError as e:
            raise UserError(str(e)) from None
        cls_name = getattr(cls, "__name__", spec)
        return _checked_plant_class(cls, spec, cls_name, where)
    target, sep, cls_name = spec.rpartition(":")
    if not sep or not target or not cls_name:
        raise UserError(f"{where}: {spec!r} is neither a built-in plant {registry.names('plant')} nor of the "
                        f"form package.module:Class or path/to/file.py:Class")
    if target.endswith(".py") or "/" in target or "\\" in target:
        path = Path(target)
        if not path.is_file():
            raise UserError(f"{where}: plant file {target!r} does not exist")
        mod = _import_file(path, where)
    else:
        try:
            mod = importlib.import_module(target)
        except ImportError as e:
            raise UserError(f"{where}: cannot import module {target!r} ({e})") from None
        except Exception as e:  # noqa: BLE001
            raise UserError(f"{where}: importing {target!r} failed: {type(e).__name__}: {e}") from None
    cls = getattr(mod, cls_name, None)
    if cls is None:
        found = sorted(k for k, v in vars(mod).items() if inspect.isclass(v) and issubclass(v, AbstractPlant)
                       and v.__module__ == mod.__name__)
        raise UserError(f"{where}: {target!r} has no class {cls_name!r} (plants defined there: {found or 'none'})")
    return _checked_plant_class(cls, spec, cls_name, where)


def _checked_plant_class(cls, spec: str, cls_name: str, where: str) -> type:
    """`cls` if it is a concrete AbstractPlant subclass, else a UserError naming `where`."""
    from ..plants import AbstractPlant

    if not (inspect.isclass(cls) and issubclass(cls, AbstractPlant)):
        raise UserError(f"{where}: {spec!r} is not a plant (a subclass of tsfm_jax.plants.AbstractPlant)")
    if inspect.isabstract(cls):
        missing = sorted(getattr(cls, "__abstractmethods__", ()))
        raise UserError(f"{where}: plant class {cls_name!r} does not implement {missing}")
    return cls


def static_settings(cls) -> dict[str, object]:
    """The plant's scalar settings {name: default}: static constructor fields whose default
    is a number or None (force_limit, u_max, theta_max, ...). --param sets them through the
    constructor, so the plant's own checks and its premise bounds see the new value."""
    out = {}
    for f in dataclasses.fields(cls):
        if not (f.init and f.metadata.get("static", False)):
            continue
        d = f.default
        if d is None or (isinstance(d, (int, float)) and not isinstance(d, bool)):
            out[f.name] = d
    return out


def _setting_value(name: str, default, value: float):
    """An integer setting gets an int (UserError for a fractional value), the others the float."""
    if isinstance(default, int):
        if not float(value).is_integer():
            raise UserError(f"--param: setting {name!r} is an integer (default {default}), got {value!r}")
        return int(value)
    return value


def make_plant(spec: str, params=None, where: str = "PLANT") -> AbstractPlant:
    """Instantiate the plant of `spec`, then apply --param overrides: a scalar setting
    (`static_settings`) goes to the constructor, a parameter to `with_parameters`."""
    cls = plant_class(spec, where)
    values = parse_params(params)
    settings = static_settings(cls)
    given = {k: _setting_value(k, settings[k], v) for k, v in values.items() if k in settings}
    values = {k: v for k, v in values.items() if k not in settings}
    try:
        plant = cls(**given)
    except ValueError as e:  # the plant's own checks (one line, naming the plant): as they are
        raise UserError(f"{'--param' if given else where}: {e}") from None
    except Exception as e:  # noqa: BLE001
        args = ", ".join(f"{k}={v!r}" for k, v in given.items())
        raise UserError(f"{where}: instantiating {cls.__name__}({args}) failed: {type(e).__name__}: {e}") from None
    if not values:
        return plant
    from ..plants import leaf_fields

    fields = leaf_fields(plant)
    unknown = sorted(set(values) - fields)
    if unknown:
        raise UserError(f"--param: {cls.__name__} has no parameter or setting {unknown[0]!r}; its parameters "
                        f"are {sorted(fields)}, its settings {sorted(settings)}")
    try:
        return plant.with_parameters(**values)
    except ValueError as e:
        raise UserError(f"--param: {e}") from None


def load_model(spec: str, params=None) -> tuple[AbstractPlant | None, TSModel]:
    """PLANT / MODEL argument -> (plant or None, T-S model). A path to an existing .json file
    is a model file (no nonlinear plant: it can be designed, not simulated)."""
    if spec not in registry.names("plant") and ":" not in spec:
        path = Path(spec)
        if not path.exists():
            raise UserError(f"MODEL: {spec!r} is neither a built-in plant {registry.names('plant')}, nor "
                            f"package.module:Class / file.py:Class, nor an existing model file")
        if params:
            raise UserError("--param: a model file has no plant parameters")
        from ..fuzzy import TSModel

        try:
            return None, TSModel.from_json(path)
        except ValueError as e:
            raise UserError(f"MODEL: {e}") from None
    plant = make_plant(spec, params)
    try:
        return plant, plant.ts_model()
    except ValueError as e:
        raise UserError(f"PLANT: building the T-S model of {type(plant).__name__} failed: {e}") from None


def load_plant(spec: str, params=None) -> AbstractPlant:
    """PLANT argument for commands that simulate (a model file has no nonlinear plant)."""
    plant, _ = load_model(spec, params)
    if plant is None:
        raise UserError(f"PLANT: {spec!r} is a model file; simulation needs a plant "
                        f"({plant_help()})")
    return plant


def read_json(path, arg: str) -> dict:
    p = Path(path)
    if not p.exists():
        raise UserError(f"{arg}: file {str(path)!r} does not exist")
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise UserError(f"{arg}: {str(path)!r} is not valid JSON ({e})") from None
