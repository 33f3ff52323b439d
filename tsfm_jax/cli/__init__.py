"""The `tsfm-jax` command line (also `python -m tsfm_jax`).

One module per subcommand; each exposes `add_parser(subparsers)`, which registers its
arguments and sets `func(args) -> int` as the handler. Errors a user can fix (bad
argument, missing file, infeasible specification) print one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: subcommand modules, in help order
_COMMANDS = ("design", "simulate", "sweep", "refine", "reproduce")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tsfm-jax",
        description="T-S fuzzy output tracking by sliding mode control with H2 LMIs and "
        "generalized partial eigenstructure assignment.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in _COMMANDS:
        try:
            mod = importlib.import_module(f".{name}", __name__)
        except ModuleNotFoundError as e:  # a subcommand whose module is not written yet
            if e.name == f"{__name__}.{name}":
                continue
            raise
        mod.add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    from ..design import DesignError
    from ._common import UserError

    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UserError, DesignError, ValueError, FileNotFoundError) as e:
        print(f"tsfm-jax {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
