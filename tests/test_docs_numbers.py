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
    if isinstance(obj, str):
        return [float(t) for t in NUMBER.findall(obj)]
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
