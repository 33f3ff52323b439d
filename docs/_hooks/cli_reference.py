"""mkdocs hook: the command-line reference, generated from the argparse parsers.

A page that contains the marker `<!-- tsfm:cli -->` gets, in its place, one section per
subcommand of `tsfm-jax` with its `--help` text, exactly as `tsfm_jax.cli.build_parser()`
formats it (at 96 columns), so the reference cannot drift from the code.
"""

from __future__ import annotations

import os

MARKER = "<!-- tsfm:cli -->"
WIDTH = 96


def _help(parser) -> str:
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(WIDTH + 2)  # argparse's HelpFormatter reads it when built
    try:
        return parser.format_help().rstrip()
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old


def render() -> str:
    import argparse

    from tsfm_jax.cli import build_parser

    top = build_parser()
    sub = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    parts = ["### `tsfm-jax`", "", "```text", _help(top), "```", ""]
    for name, parser in sub.choices.items():
        parts += [f"### `tsfm-jax {name}`", "", "```text", _help(parser), "```", ""]
    return "\n".join(parts)


def on_page_markdown(markdown, page, config, files):
    if MARKER not in markdown:
        return markdown
    return markdown.replace(MARKER, render())
