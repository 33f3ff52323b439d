"""The generated parts of cli.md, api.md and benchmarks.md, committed as Markdown.

The three pages are readable on the repository host, without the site: each generated part
sits between two markers and is written by this script from the code and the committed
files,

    <!-- tsfm:cli -->                  ...  <!-- /tsfm:cli -->          every parser's --help
    <!-- tsfm:benchmarks NAME -->      ...  <!-- /tsfm:benchmarks -->   docs/benchmarks/NAME.json's tables
    <!-- tsfm:api tsfm_jax.x.NAME -->  ...  <!-- /tsfm:api -->          NAME's signature and docstring
    <!-- tsfm:numbers NAME -->         ...  <!-- /tsfm:numbers -->      run figures (README.md, docs/*.md),
                                                                        from docs/results/summary.json and
                                                                        docs/benchmarks/*.json (run_numbers.py)

`python docs/_hooks/generate.py` rewrites the parts in place (the numbers parts of the README
and of every page under docs/ too); `--check` only says which
page is stale (exit 1). tests/test_docs.py regenerates the pages and compares them with the
committed ones. On the site the hooks replace the parts again: the CLI's with the same
text, the benchmarks' with a local run's tables where one exists (results/benchmarks/), and
each API part with a `::: tsfm_jax.x.NAME` block that mkdocstrings renders.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import re
import sys
from pathlib import Path

HOOKS = Path(__file__).resolve().parent
DOCS = HOOKS.parent
ROOT = DOCS.parent
PAGES = ("cli.md", "api.md", "benchmarks.md")

CLI = re.compile(r"(<!-- tsfm:cli -->\n)(.*?)(<!-- /tsfm:cli -->)", flags=re.S)
BENCH = re.compile(r"(<!-- tsfm:benchmarks (\w+)( optional)? -->\n)(.*?)(<!-- /tsfm:benchmarks -->)", flags=re.S)
API = re.compile(r"(<!-- tsfm:api (tsfm_jax[\w.]*) -->\n)(.*?)(<!-- /tsfm:api -->)", flags=re.S)


def _hook(name: str):
    spec = importlib.util.spec_from_file_location(f"_tsfm_docs_{name}", HOOKS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ---------------------------------------------------------------- the API entries
def resolve(path: str):
    """The object of a dotted path `tsfm_jax.layer.NAME` (or `tsfm_jax.NAME`)."""
    mod, _, name = path.rpartition(".")
    return getattr(importlib.import_module(mod), name)


def _signature(name: str, obj) -> str:
    try:
        sig = str(inspect.signature(obj))
    except (TypeError, ValueError):
        return ""
    sig = re.sub(r" at 0x[0-9a-f]+", "", sig)  # object addresses differ from run to run
    sig = re.sub(r"\bjax(?:lib)?(?:\.\w+)*\.(Array|ArrayImpl)\b", "jax.Array", sig)  # its module moves between versions
    return f"{name}{sig}"


def _summary(obj) -> str:
    """The first paragraph of a docstring, on one line."""
    return " ".join(_doc(obj).split("\n\n")[0].split())


def _doc(obj) -> str:
    doc = inspect.getdoc(obj) or ""
    return doc.strip()


def _members(cls) -> list[tuple[str, object]]:
    """The public methods and properties a class defines itself (not inherited), in source order."""
    out = []
    for name, v in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(v, (staticmethod, classmethod)):
            v = v.__func__
        if isinstance(v, property) or inspect.isfunction(v):
            if inspect.getdoc(v if not isinstance(v, property) else v.fget):
                out.append((name, v))
    return out


def api_entry(path: str) -> str:
    """The Markdown of one API entry: heading, signature, docstring; for a class also its
    own public methods and properties."""
    obj = resolve(path)
    short = path.rpartition(".")[2]
    kind = "class" if inspect.isclass(obj) else ("function" if callable(obj) else "attribute")
    parts = [f"### `{path}`", "", f"*{kind}*", ""]
    sig = _signature(short, obj) if kind != "attribute" else ""
    if sig:
        parts += ["```python", sig, "```", ""]
    doc = _doc(obj) if kind != "attribute" or not isinstance(obj, (int, float, str, tuple)) else ""
    if doc:
        parts += [doc, ""]
    if kind == "attribute":
        parts += ["```python", f"{short} = {obj!r}", "```", ""]
    if kind == "class":
        for name, v in _members(obj):
            if isinstance(v, property):
                parts += [f"- **`{name}`** (property): {_summary(v.fget)}"]
            else:
                parts += [f"- **`{_signature(name, v) or name}`**: {_summary(v)}"]
        if _members(obj):
            parts.append("")
    return "\n".join(parts)


# ---------------------------------------------------------------- the pages
def regenerate(name: str, text: str) -> str:
    """`text` (the page `name`) with every generated part written again."""
    if name == "cli.md":
        cli = _hook("cli_reference")
        text = CLI.sub(lambda m: m.group(1) + cli.render(header=True) + "\n" + m.group(3), text)
    elif name == "benchmarks.md":
        bench = _hook("benchmark_tables")
        bench.LOCAL = DOCS / "no-local-runs"  # the committed copies only: the page shows what is committed
        text = BENCH.sub(lambda m: m.group(1) + bench.block(m.group(2), optional=bool(m.group(3))) + "\n\n"
                         + m.group(5), text)
    elif name == "api.md":
        text = API.sub(lambda m: m.group(1) + api_entry(m.group(2)) + "\n" + m.group(4), text)
    if "<!-- tsfm:numbers " in text:
        text = _hook("run_numbers").regenerate(text)
    return text


def pages() -> list[Path]:
    """Every page with generated parts to write: README.md and docs/*.md."""
    return [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]


def main(argv: list[str]) -> int:
    check = "--check" in argv
    stale = []
    for path in pages():
        old = path.read_text()
        new = regenerate(path.name if path.parent == DOCS else "", old)
        if new != old:
            stale.append(str(path.relative_to(ROOT)))
            if not check:
                path.write_text(new)
    if stale:
        print(("stale: " if check else "rewrote: ") + ", ".join(stale))
    return 1 if (check and stale) else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
