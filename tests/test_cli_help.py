"""The help texts: a flag (store_true / store_false) prints no "(default: ...)", an option
with a value prints its default."""

import argparse

from tsfm_jax.cli import build_parser


def _subparsers():
    top = build_parser()
    return next(a for a in top._actions if isinstance(a, argparse._SubParsersAction)).choices


def test_flags_print_no_default_and_values_do():
    subs = _subparsers()
    sweep = subs["sweep"].format_help()
    block = sweep[sweep.index("--no-saturation  "):].split("\n  --")[0]
    assert "default" not in block  # was "(default: True)" for a flag that turns saturation off
    assert "(default: 256)" in sweep  # --chunk
    for name, parser in subs.items():
        fmt = parser._get_formatter()
        for a in parser._actions:
            if a.option_strings and a.nargs == 0 and a.help and "default" not in a.help:
                assert "(default:" not in fmt._get_help_string(a), (name, a.option_strings)
