"""The run figures of the README and of docs/*.md come from committed JSON files.

Every `<!-- tsfm:numbers NAME -->` part of a page is what docs/_hooks/run_numbers.py renders
now from its sources (docs/results/summary.json, the last full `tsfm-jax reproduce`, and
docs/benchmarks/*.json), and every number the part shows is, at its printed precision, a
number of those files or one the rendering derived from them (and lists). The check is
this file's own: it reads the numbers off the page text and looks them up in the parsed
JSON; a page quoting a number that is not there fails (tested on a mutated copy)."""

from __future__ import annotations

import importlib.util
import math
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"<!-- tsfm:numbers ([\w-]+) -->\n(.*?)<!-- /tsfm:numbers -->", flags=re.S)
#: words with a number that is a name, not a figure: Example 2, eq. (24), Lemma 3, H2, fig20
NAMES = re.compile(r"`[^`]*`|\]\([^)]*\)|\b(?:Example|Ex\.|eqs?\.|Lemma|Fig\.|Algorithm|section|ref\.)\s*\(?\[?\d+\)?\]?",
                   flags=re.I)
NUMBER = re.compile(r"(?<![\w.])[-+]?(\d+(?:\.\d+)?(?:e[-+]?\d+)?)(?:x|%)?(?![A-Za-z_]|\.?\d)")
#: lists longer than this (time series, histories, grids) are not where a page's figure comes from
MAX_LIST = 64


def hook():
    spec = importlib.util.spec_from_file_location("_tsfm_docs_run_numbers", ROOT / "docs" / "_hooks" / "run_numbers.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def stored_numbers(obj, max_list: int = MAX_LIST) -> list[float]:
    """The numbers of a parsed JSON value: its numbers, and the numbers written in its strings
    (a run's date, its conditions: "load average 6-7"), lists longer than `max_list` left out."""
    if isinstance(obj, str):  # an ISO timestamp's date and time: "2026-12-25T06:34:30" reads as "2026-12-25 06:34:30"
        return [float(t) for t in NUMBER.findall(re.sub(r"(?<=\d)T(?=\d)", " ", obj))]
    if isinstance(obj, bool) or obj is None:
        return []
    if isinstance(obj, (int, float)):
        return [abs(float(obj))] if math.isfinite(obj) else []
    if isinstance(obj, dict):  # keys too: a table's rows may be keyed by a size ("256": {...})
        return [x for k, v in obj.items() for x in stored_numbers(str(k), max_list) + stored_numbers(v, max_list)]
    if isinstance(obj, list) and len(obj) <= max_list:
        return [x for v in obj for x in stored_numbers(v, max_list)]
    return []


class Known:
    """The numbers of a block's sources, looked up at a printed precision."""

    def __init__(self, values):
        self.values = [abs(v) for v in values]
        self._fixed: dict[int, set[str]] = {}
        self._sci: dict[int, set[float]] = {}

    def __contains__(self, token: str) -> bool:
        if "e" in token.lower():
            mant = token.lower().split("e")[0]
            k = len(mant.split(".")[1]) if "." in mant else 0
            if k not in self._sci:
                self._sci[k] = {float(f"{v:.{k}e}") for v in self.values}
            return float(token) in self._sci[k]
        k = len(token.split(".")[1]) if "." in token else 0
        token = token if k else str(int(token))  # a clock's "05" is 5
        if k not in self._fixed:
            self._fixed[k] = {f"{v:.{k}f}" for v in self.values}
        return token in self._fixed[k]


def figures(text: str) -> list[str]:
    """The numbers a part of a page shows (names such as Example 2 or H2 left out)."""
    return NUMBER.findall(NAMES.sub(" ", text))


def unexplained(text: str, known: Known) -> list[str]:
    return [t for t in figures(text) if t not in known]


def blocks():
    return [(page, name, body) for page in PAGES for name, body in BLOCK.findall(page.read_text())]


def known_for(h, name: str) -> Known:
    _, data, derived = h.render(name)
    return Known([x for d in data.values() for x in stored_numbers(d)] + derived)


def test_the_readme_headline_figures_are_generated():
    names = {(p.name, n) for p, n, _ in blocks()}
    assert ("README.md", "headline") in names
    assert "## Headline figures" in (ROOT / "README.md").read_text()


@pytest.mark.parametrize("page", [p for p in PAGES if "<!-- tsfm:numbers " in p.read_text()], ids=lambda p: p.name)
def test_numbers_blocks_are_current(page):
    gen = hook()
    text = page.read_text()
    assert gen.regenerate(text) == text, f"{page.name} is stale: run python docs/_hooks/generate.py"


@pytest.mark.parametrize("block", blocks(), ids=lambda b: f"{b[0].name}:{b[1]}")
def test_every_number_of_a_block_is_in_its_sources(block):
    page, name, body = block
    shown = figures(body)
    assert len(shown) >= 5, (page.name, name, shown)
    missing = unexplained(body, known_for(hook(), name))
    assert not missing, f"{page.name}, block {name}: numbers not in its sources: {missing}"


BENCH = re.compile(r"<!-- tsfm:benchmarks (\w+)( optional)? -->\n(.*?)<!-- /tsfm:benchmarks -->", flags=re.S)


@pytest.mark.parametrize("name", [n for n, _, _ in BENCH.findall((ROOT / "docs" / "benchmarks.md").read_text())
                                  if (ROOT / "docs" / "benchmarks" / f"{n}.json").exists()])
def test_every_number_of_a_benchmark_table_is_in_its_json(name):
    """docs/benchmarks.md's generated tables (docs/_hooks/benchmark_tables.py): the same check,
    against the benchmark's JSON file and its entry in runs.json (date, command, conditions)."""
    import json

    (body,) = [b for n, _, b in BENCH.findall((ROOT / "docs" / "benchmarks.md").read_text()) if n == name]
    runs = json.loads((ROOT / "docs" / "benchmarks" / "runs.json").read_text())
    data = json.loads((ROOT / "docs" / "benchmarks" / f"{name}.json").read_text())
    known = Known(stored_numbers(data, max_list=10**6) + stored_numbers(runs.get(name, {})))
    assert len(figures(body)) >= 10
    assert unexplained(body, known) == [], name


def test_a_page_quoting_a_number_not_in_the_json_fails():
    h = hook()
    text = (ROOT / "README.md").read_text()
    (body,) = [b for n, b in BLOCK.findall(text) if n == "headline"]
    known = known_for(h, "headline")
    assert unexplained(body, known) == []
    # a figure changed by hand: the first decimal number of the table, off by a factor
    first = next(t for t in figures(body) if "." in t)
    k = len(first.split(".")[1])
    for factor in (1.37, 1.91, 2.53, 3.17):
        fake = f"{float(first) * factor:.{k}f}"
        if fake not in known:
            break
    assert fake not in known
    mutated = body.replace(first, fake, 1)
    assert unexplained(mutated, known) == [fake]
    assert h.regenerate(text.replace(first, fake, 1)) == text  # the generator writes the JSON's number back
    # a hand-typed sentence with a run figure in the block
    assert unexplained(body + "\nthe design takes 12345.678 s\n", known) == ["12345.678"]


def test_number_reading():
    assert figures("| Example 2, lambda = -30 | 0.94-1.00x, eq. (24), H2 `grad.json` 5.2e-05 and -95.7%. |") == \
        ["30", "0.94", "1.00", "5.2e-05", "95.7"]  # unsigned: a sign is the page's wording
    k = Known([0.153128, 7464.31, 2.0e-5, -95.71])
    assert "0.153" in k and "7464" in k and "2.00e-05" in k and "95.7" in k
    assert "0.154" not in k and "7465" not in k


def test_the_own_plant_guide_quotes_its_run_from_blocks():
    """docs/OWN_PLANT.md's run figures are the blocks of experiments/own_plant_guide.py's run
    (docs/results/own_plant.json), one per quoted paragraph."""
    names = {n for p, n, _ in blocks() if p.name == "OWN_PLANT.md"}
    assert names == {n for n in hook().BLOCKS if n.startswith("own-plant-")}
    assert {"own-plant-peak", "own-plant-region", "own-plant-limits"} <= names


# ------------------------------------------- no run figure typed into a page's prose
#: the pages whose prose is written by hand (cli.md, api.md and benchmarks.md are generated)
PROSE_PAGES = [p for p in PAGES if p.name not in ("cli.md", "api.md", "benchmarks.md")]
#: a decimal figure, a power of ten, a percent or a ratio ("3x"): what a measured number is written as
TYPED = re.compile(r"(?<![\w.])(\d+\.\d+(?:e[-+]?\d+)?%?|\d+e[-+]?\d+|\d+%|\d+x\b)")
GENERATED = re.compile(r"<!-- tsfm:([\w-]+)[^>]*-->\n.*?<!-- /tsfm:\1 -->", flags=re.S)
#: the decimal numbers a page writes outside its blocks, each an input or a constant (a model's
#: parameter, a setting, a tolerance, a threshold, a version), never what a run measured. A
#: figure a run produced belongs in a `tsfm:numbers` block rendered from that run's JSON.
INPUTS = {
    "README.md": {"3.11": "the Python version"},
    "getting_started.md": {"3.11": "the Python version"},
    "index.md": {"3.11": "the Python version"},
    "METHOD.md": {
        "0.1": "Example 1's matched term and region, Example 2's bump height and stroke limit",
        "0.01": "Example 1's disturbance amplitude", "39.6": "muf's box", "40.4": "muf's box",
        "44.55": "mur's box", "45.45": "mur's box", "0.5": "Example 2's matched term, a design setting of alpha",
        "2.5": "the bump's length", "1.5": "a cap factor asked", "0.3": "a test's declared box",
        "0.99": "a test's asserted face ratio", "0.5%": "a test's tolerance", "1%": "the rates' widening",
        "0.10": "a jax version", "1e-3": "an order of magnitude of the pendulum's gamma",
        "1e-5": "a tolerance", "1e-6": "a tolerance", "1e-7": "a margin", "1e-9": "a shrink",
        "1e-10": "a solver tolerance", "0.005": "the alternation's smallest slack (synthesis/alternation.py)",
        # the pendulum's open-loop eigenvalues, checked against the model below
        "4.34": "an open-loop eigenvalue of the pendulum's rules",
        "3.90": "an open-loop eigenvalue of the pendulum's rules"},
    "OWN_PLANT.md": {"2.0": "the guide's default mass", "0.1": "a declared box, the cost's weight",
                     "0.2": "the reference's amplitude", "0.3": "the declared initial box",
                     "0.5": "the region, the declared initial box", "1e-12": "a tolerance", "1e-10": "a tolerance"},
    "READING.md": {"0.5": "Example 1's damping, the reference's frequency", "0.2": "Example 1's initial state",
                   "0.1": "Example 1's initial state, the stroke limit", "0.3": "the reference's amplitude",
                   "1.3": "ref. [30]'s l1", "1.5": "ref. [30]'s l2", "7.71": "the paper's gamma"},
    "SOLVERS.md": {"1e-7": "a solver's default tolerance"},
    "gallery.md": {"0.1": "the stroke limit"},
    "reproduce.md": {"0.5": "a stability guard, the pendulum's region", "0.01": "the default guard",
                     "1.5": "the pendulum's mass box", "2.5": "the pendulum's mass box",
                     "0.3": "an initial angle", "0.2": "the reference's amplitude"},
    "usage.md": {"1e-3": "a range of magnitudes", "5e3": "a range of magnitudes", "1e-6": "a tolerance",
                 "1e-7": "a threshold", "0.10": "a JAX version", "0.13": "an equinox version"},
}
#: (page, start, end): parts of a page left out of the check (none: every page is checked whole)
UNRENDERED: list[tuple[str, str, str]] = []


def prose(page: Path) -> str:
    """The hand-written prose of a page: its generated parts, code blocks (fenced or indented:
    the equations), inline code and link targets taken out."""
    text = GENERATED.sub(" ", page.read_text())
    for name, start, end in UNRENDERED:
        if page.name == name and start in text:
            i = text.index(start)
            assert end in text[i:], f"{name}: the unrendered part starting {start!r} no longer ends at {end!r}"
            text = text[:i] + text[text.index(end, i):]
    text = re.sub(r"```.*?```", " ", text, flags=re.S)
    text = re.sub(r"^(?: {4}|\t).*$", "", text, flags=re.M)
    return re.sub(r"`[^`\n]*`|\]\([^)]*\)", " ", text)


def typed(text: str, allowed: dict[str, str]) -> list[str]:
    return [t for t in TYPED.findall(text) if t not in allowed]


@pytest.mark.parametrize("page", PROSE_PAGES, ids=lambda p: p.name)
def test_no_run_figure_is_typed_outside_a_block(page):
    found = typed(prose(page), INPUTS.get(page.name, {}))
    assert not found, (f"{page.name}: decimal figures outside a tsfm:numbers block: {found}; render them from "
                       "the run's committed JSON (docs/_hooks/run_numbers.py), or, for an input or a constant, "
                       "list them in INPUTS with what they are")


def test_a_typed_figure_in_the_bump_paragraph_fails():
    """METHOD section 12's bump certificate: its measured figures are blocks; a sentence with
    one typed back in is caught, and the allowed inputs are not figures of its JSON."""
    text = prose(ROOT / "docs" / "METHOD.md")
    part = text[text.index("**The bump itself"):text.index("## 13.")]
    assert typed(part, INPUTS["METHOD.md"]) == []
    assert {"method-bump-measured", "method-bump-findings", "method-bump-scan"} <= {
        n for p, n, _ in blocks() if p.name == "METHOD.md"}
    fake = part + "\nDense solves give at most force 0.9524 and a remainder of 0.0088 (2.7% of it, 3x less).\n"
    assert typed(fake, INPUTS["METHOD.md"]) == ["0.9524", "0.0088", "2.7%", "3x"]


def test_the_pendulums_open_loop_eigenvalues_are_the_models():
    """METHOD section 13 quotes two rules' real open-loop eigenvalues of the pendulum (lambda's
    default box): they are the model's, recomputed here with NumPy."""
    import numpy as np

    from tsfm_jax.plants import InvertedPendulum
    from tsfm_jax.synthesis import as_system

    text = " ".join((ROOT / "docs" / "METHOD.md").read_text().split())
    m = re.search(r"rules' eigenvalues -(\d+\.\d+) and -(\d+\.\d+)", text)
    assert m, "METHOD section 13: the pendulum's eigenvalues are no longer quoted (drop them from INPUTS)"
    eig = sorted({round(float(v), 2) for A in as_system(InvertedPendulum()).A for v in np.linalg.eigvals(np.asarray(A))
                  if abs(v.imag) < 1e-12 and v.real < 0})
    assert [f"{-v:.2f}" for v in eig] == [m.group(1), m.group(2)]
