"""mkdocs hook: the API page's entries become mkdocstrings blocks, and every top-level name
has one.

api.md holds each entry as committed Markdown between `<!-- tsfm:api tsfm_jax.x.NAME -->`
and `<!-- /tsfm:api -->` (docs/_hooks/generate.py writes it from the signature and the
docstring, so the page reads on the repository host); on the site each such part becomes
`::: tsfm_jax.x.NAME`, rendered by mkdocstrings. The top-level names are `tsfm_jax.__all__`
when the package defines it, else every public non-module attribute of `tsfm_jax`; each
must have an entry (as `tsfm_jax.NAME` or `tsfm_jax.<layer>.NAME`); a missing one is a
warning, which fails `mkdocs build --strict`. (An entry naming something that does not
exist fails in mkdocstrings itself.)
"""

from __future__ import annotations

import inspect
import logging
import re

PAGE = "api.md"
ENTRY = re.compile(r"<!-- tsfm:api (tsfm_jax[\w.]*) -->\n.*?<!-- /tsfm:api -->", flags=re.S)
log = logging.getLogger("mkdocs.hooks.api_check")


def flat_face() -> list[str]:
    import tsfm_jax

    names = getattr(tsfm_jax, "__all__", None)
    if names is None:
        names = [n for n, v in vars(tsfm_jax).items() if not n.startswith("_") and not inspect.ismodule(v)]
    return sorted(names)


def entries(markdown: str) -> list[str]:
    """The dotted paths of the page's API entries (committed parts or `:::` blocks), in order."""
    return ENTRY.findall(markdown) + re.findall(r"^:::\s+(tsfm_jax[\w.]*)\s*$", markdown, flags=re.M)


def documented(markdown: str) -> set[str]:
    """The names with an entry `tsfm_jax.NAME` or `tsfm_jax.<layer>.NAME` (a top-level name
    is documented where its layer defines it)."""
    return {m.group(1) for p in entries(markdown) if (m := re.fullmatch(r"tsfm_jax\.(?:[a-z_]\w*\.)?([A-Za-z_]\w*)", p))}


def to_mkdocstrings(markdown: str) -> str:
    """Each committed entry as the `::: path` block mkdocstrings renders."""
    return ENTRY.sub(lambda m: f"::: {m.group(1)}", markdown)


def on_page_markdown(markdown, page, config, files):
    if page.file.src_uri != PAGE:
        return markdown
    markdown = to_mkdocstrings(markdown)
    missing = [n for n in flat_face() if n not in documented(markdown)]
    if missing:
        log.warning(f"{PAGE}: names of the flat face tsfm_jax.* not documented there "
                    f"(add a '::: tsfm_jax.NAME' block for each): {', '.join(missing)}")
    return markdown
