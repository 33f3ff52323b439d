"""Shared helpers of the subcommands: resolving MODEL, reading and writing JSON."""

from __future__ import annotations

import json
from pathlib import Path

from ..fuzzy import TSModel
from ..plants import AbstractPlant, HalfCar, MassSpring

#: built-in examples: name -> plant class (nominal parameters)
EXAMPLES = {"mass-spring": MassSpring, "half-car": HalfCar}


class UserError(Exception):
    """A mistake in the command line or an input file (printed as one line, exit 2)."""


def load_model(spec: str) -> tuple[AbstractPlant | None, TSModel]:
    """MODEL argument -> (plant or None, T-S model).

    `mass-spring` / `half-car`: the built-in example with nominal parameters. Anything
    else is the path of a model file (JSON, see README "Model file"); a file model has no
    nonlinear plant, so it can be designed but not simulated.
    """
    if spec in EXAMPLES:
        plant = EXAMPLES[spec]()
        return plant, plant.ts_model()
    path = Path(spec)
    if not path.exists():
        raise UserError(f"MODEL: {spec!r} is neither a built-in example {tuple(EXAMPLES)} "
                        f"nor an existing file")
    return None, TSModel.from_json(path)


def load_plant(spec: str) -> AbstractPlant:
    """MODEL argument for commands that simulate: a built-in example only."""
    plant, _ = load_model(spec)
    if plant is None:
        raise UserError(f"MODEL: {spec!r} is a model file; simulation needs the nonlinear "
                        f"plant of a built-in example {tuple(EXAMPLES)}")
    return plant


def read_json(path, arg: str) -> dict:
    p = Path(path)
    if not p.exists():
        raise UserError(f"{arg}: file {str(path)!r} does not exist")
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise UserError(f"{arg}: {str(path)!r} is not valid JSON ({e})") from None
