"""The `tsfm-jax` command line (also `python -m tsfm_jax`).

One module per subcommand; each exposes `add_parser(subparsers)`, which registers its
arguments and sets `func(args) -> int` as the handler. Errors a user can fix (bad
argument, missing file, infeasible specification) print one line on stderr and exit 2.

Building the parser and parsing import neither JAX nor cvxpy nor the package's heavy
subpackages: the subcommand modules import those inside their handlers, so `tsfm-jax
--help` answers at once (tests/test_cli_startup.py).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .. import _gc

#: subcommand modules, in help order
_COMMANDS = ("design", "simulate", "sweep", "refine", "tune", "reproduce", "export", "plot")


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


def _user_errors() -> tuple[type[BaseException], ...]:
    """The exceptions printed as one line (exit 2). DesignError only where the design layer
    was imported (an error of a module never imported cannot have been raised), so that
    parsing and the commands that do not design never import cvxpy."""
    from ._common import UserError

    errors: tuple[type[BaseException], ...] = (UserError, ValueError, FileNotFoundError)
    design_errors = sys.modules.get("tsfm_jax.synthesis._errors")
    return errors + ((design_errors.DesignError,) if design_errors is not None else ())


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        _gc.configure()  # the collector's thresholds for a tracing process (tsfm_jax/_gc.py)
        return int(args.func(args) or 0)
    except Exception as e:
        if not isinstance(e, _user_errors()):
            raise
        print(f"tsfm-jax {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
