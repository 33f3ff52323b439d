"""mkdocs hook: every name of the flat public face is on the API page.

The flat face is `tsfm_jax.__all__` when the package defines it, else every public
non-module attribute of `tsfm_jax`. Each must appear on api.md as a `::: tsfm_jax.NAME` or
`::: tsfm_jax.<layer>.NAME` block; a missing one is a warning, which fails `mkdocs build --strict`. (A block naming
something that does not exist fails in mkdocstrings itself.)
"""

from __future__ import annotations

import inspect
import logging
import re

PAGE = "api.md"
log = logging.getLogger("mkdocs.hooks.api_check")


def flat_face() -> list[str]:
    import tsfm_jax

    names = getattr(tsfm_jax, "__all__", None)
    if names is None:
        names = [n for n, v in vars(tsfm_jax).items() if not n.startswith("_") and not inspect.ismodule(v)]
    return sorted(names)


def documented(markdown: str) -> set[str]:
    """The names with a `::: tsfm_jax.NAME` or `::: tsfm_jax.<layer>.NAME` block (a flat name
    is documented where its layer defines it)."""
    return set(re.findall(r"^:::\s+tsfm_jax\.(?:[a-z_]\w*\.)?([A-Za-z_]\w*)\s*$", markdown, flags=re.M))


def on_page_markdown(markdown, page, config, files):
    if page.file.src_uri != PAGE:
        return markdown
    missing = [n for n in flat_face() if n not in documented(markdown)]
    if missing:
        log.warning(f"{PAGE}: names of the flat face tsfm_jax.* not documented there "
                    f"(add a '::: tsfm_jax.NAME' block for each): {', '.join(missing)}")
    return markdown
