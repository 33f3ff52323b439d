"""The README and the documentation site (mkdocs.yml, docs/) agree with the code.

Fast checks, so that a renamed or moved public name fails here even where the docs extra is
not installed: the README's test command is .ci/run's; the README's Python example is the
getting-started page's; every name imported in a Python block of the pages and every
`::: tsfm_jax....` block of the API page exists; the command-line reference is generated
from the parsers; the benchmark tables show the numbers of their JSON files. The examples
themselves run under -m slow (docs/OWN_PLANT.md has its own test, test_own_plant_guide.py).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import logging
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
README = ROOT / "README.md"
PAGES = [README, *sorted(p for p in DOCS.glob("*.md") if p.name != "OWN_PLANT.md")]


def python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def load_hook(name: str):
    spec = importlib.util.spec_from_file_location(f"_docs_hook_{name}", DOCS / "_hooks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_readme_test_command_is_ci():
    ci = (ROOT / ".ci" / "run").read_text().strip().splitlines()[-1]
    assert ci.startswith("python -m pytest")
    readme = README.read_text()
    extras = re.search(r'pip install --quiet "\.\[([\w,]+)\]"', (ROOT / ".ci" / "run").read_text()).group(1)
    assert f'.venv/bin/pip install ".[{extras}]" && .venv/bin/{ci}\n' in readme
    assert ".venv/bin/pip install . && .venv/bin/tsfm-jax reproduce\n" in readme


def test_readme_example_is_the_getting_started_example():
    (readme,) = python_blocks(README)
    assert readme in python_blocks(DOCS / "getting_started.md")


def test_mkdocs_nav_pages_exist():
    nav = re.findall(r":\s+(\S+\.(?:md|ipynb))\s*$", (ROOT / "mkdocs.yml").read_text(), flags=re.M)
    assert "api.md" in nav and "notebooks/01_quickstart.ipynb" in nav
    for page in nav:
        where = ROOT / page if page.startswith("notebooks/") else DOCS / page
        assert where.exists(), page


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_names_imported_in_examples_exist(page):
    found = 0
    for code in python_blocks(page):
        for mod, names in re.findall(r"^from (tsfm_jax[\w.]*) import ([^\n(]+)$", code, flags=re.M):
            m = importlib.import_module(mod)
            for name in (n.strip().split(" as ")[0] for n in names.split(",")):
                assert hasattr(m, name) or importlib.util.find_spec(f"{mod}.{name}"), f"{page.name}: {mod}.{name}"
                found += 1
        if re.search(r"^import tsfm_jax as tj$", code, flags=re.M):  # names used through the flat face
            import tsfm_jax

            for name in set(re.findall(r"\btj\.(\w+)", code)):
                assert hasattr(tsfm_jax, name), f"{page.name}: tj.{name}"
                found += 1
    if page.name in ("README.md", "getting_started.md"):
        assert found >= 5


def test_api_page_names_exist():
    refs = load_hook("api_check").entries((DOCS / "api.md").read_text())
    assert len(refs) > 40
    for ref in refs:
        mod, _, name = ref.rpartition(".")
        assert hasattr(importlib.import_module(mod), name), ref


def test_api_page_covers_the_flat_face():
    hook = load_hook("api_check")
    import tsfm_jax

    names = hook.flat_face()
    assert "TSModel" in names and all(hasattr(tsfm_jax, n) for n in names)
    assert not [n for n in names if n not in hook.documented((DOCS / "api.md").read_text())]
    assert hook.documented("::: tsfm_jax.design\n::: tsfm_jax.synthesis.design\n") == {"design"}  # flat or in its layer


def test_cli_reference_is_every_parsers_help():
    from tsfm_jax.cli import build_parser

    text = load_hook("cli_reference").render()
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) >= {"design", "simulate", "sweep", "refine", "reproduce"}
    for name, parser in sub.choices.items():
        assert f"### `tsfm-jax {name}`" in text
        for action in parser._actions:
            for opt in action.option_strings:
                assert opt in text, (name, opt)


def test_benchmark_number_format():
    num = load_hook("benchmark_tables").num
    got = [num(0.15312), num(731.4), num(2.0e-5), num(2478.3), num(3.2e7), num(1630), num(None), num("inf"), num(True)]
    assert got == ["0.153", "731", "2.00e-05", "2478", "3.20e+07", "1630", "-", "inf", "yes"]


RUNS = json.loads((DOCS / "benchmarks" / "runs.json").read_text())


def test_every_required_benchmark_table_has_a_committed_run():
    marks = re.findall(r"<!-- tsfm:benchmarks (\w+)( optional)? -->", (DOCS / "benchmarks.md").read_text())
    assert {"design", "simulate"} <= {n for n, _ in marks}
    for name, optional in marks:
        assert optional or name in RUNS, name
    for name in RUNS:
        assert (DOCS / "benchmarks" / f"{name}.json").exists(), name


@pytest.mark.parametrize("name", sorted(RUNS))
def test_benchmark_tables_show_the_committed_numbers(name, monkeypatch):
    hook = load_hook("benchmark_tables")
    monkeypatch.setattr(hook, "LOCAL", DOCS / "no-such-folder")  # the committed copy, not a local run
    data = json.loads((DOCS / "benchmarks" / f"{name}.json").read_text())
    text = hook.block(name)
    assert text.startswith(f"Source: `docs/benchmarks/{name}.json`")
    expect = {
        "design": lambda d: [v["median_seconds"] for v in d["example2"]["solvers"].values()],
        "simulate": lambda d: [v["per_case_ms"] for v in d["sizes"].values()] + [d["grad"]["grad_over_forward"]],
        "profile_simulate": lambda d: [d["ms_per_case"], *d["variants_s"].values()],
        "grad": lambda d: [v["grad_over_forward"] for v in d["settings"].values()],
        "sweep": lambda d: [d["throughput_cpu"]["cases_per_s"], d["scale"]["peak_rss_gib"]],
        "saturation": lambda d: [v["ratio"] for v in d["variants"].values()] + [d["binding_limit_N"]],
        "refine_step": lambda d: [d["uncapped"]["median_step_s"], d["certified"]["median_step_s"], d["ratio"]],
        "compile": lambda d: [v[t][k] for v in d["rows"].values() for t in ("before", "after") if t in v
                              for k in ("first_s", "second_s")] + [d["cli_cache"]["cache_warm_s"]],
        "latency": lambda d: [d["model_build"]["InvertedPendulum"]["cached_median_seconds"],
                              d["design_pendulum"]["median_seconds"], d["help"]["median_seconds"],
                              d["design_half_car"]["ratio_auto_over_clarabel"]],
        "suite": lambda d: [d["suite"]["wall_seconds"], d["suite"]["cpu_seconds"], d["collection"]["wall_seconds"],
                            d["reference_before"]["cpu_seconds"], d["suite"]["slowest_tests"][0]["seconds"]],
        "nbclient_stall": lambda d: [v[k] for v in d["modes"].values() for k in ("wall_seconds", "stalls",
                                                                                 "max_gap_seconds")],
    }[name](data)
    for v in expect:
        assert hook.num(v) in text, (name, v)


def test_benchmark_tables_warn_on_a_missing_or_unreadable_file(tmp_path, monkeypatch, caplog):
    hook = load_hook("benchmark_tables")
    monkeypatch.setattr(hook, "LOCAL", tmp_path)
    monkeypatch.setattr(hook, "COMMITTED", tmp_path)
    with caplog.at_level(logging.WARNING):
        assert hook.block("grad") == ""
    assert "neither" in caplog.text
    (tmp_path / "grad.json").write_text('{"settings": 3}')
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        assert hook.block("grad") == ""
    assert "could not be rendered" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        assert hook.block("sweep", optional=True).startswith("No run of this benchmark is committed")
    assert caplog.text == ""


@pytest.mark.slow
def test_getting_started_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": "getting_started"}
    for code in python_blocks(DOCS / "getting_started.md"):
        exec(compile(code, "getting_started.md", "exec"), ns)  # noqa: S102 - the page's own code
    assert ns["d"].verified and (tmp_path / "design.json").exists() and (tmp_path / "trajectory.png").exists()
    assert set(ns["res"].status_names()) == {"ok"}


BOX = "what-certified-covers-and-what-it-does-not"
#: pages other work of this round is extending (METHOD.md section 13, OWN_PLANT.md): the
#: box's link is added to them with that work
BOX_PENDING: set[str] = set()


def _box(text: str) -> str:
    m = re.search(r"<!-- tsfm:certified-box -->\n(.*?)<!-- /tsfm:certified-box -->", text, flags=re.S)
    assert m, "no certified box"
    return m.group(1)


def test_the_certified_box_is_in_readme_and_getting_started():
    readme, guide = README.read_text(), (DOCS / "getting_started.md").read_text()
    assert _box(readme).replace("](docs/", "](") == _box(guide)
    for text in (readme, guide):
        assert "## What \"certified\" covers and what it does not\n\n<!-- tsfm:certified-box -->" in text
    for words in ("frozen", "PDC loop of the T-S model", "sampling", "margin", "switching term", "saturation",
                  "mis-estimated premises", "stays in the region"):
        assert words in _box(guide).replace("**", "").replace("\n", " "), words


@pytest.mark.parametrize("page", [README, *sorted(DOCS.glob("*.md"))], ids=lambda p: p.name)
def test_every_page_that_says_certified_links_the_box(page):
    text = page.read_text()
    if page.name in BOX_PENDING or not re.search(r"certified", text, flags=re.I):
        return
    if "<!-- tsfm:certified-box -->" in text:  # the box itself
        return
    assert f"getting_started.md#{BOX}" in text, f"{page.name} says 'certified' without linking the box"


#: words a user page does not use (they speak of the development, not of the package)
JARGON = re.compile(r"\b(today|today's|issues?|targets?|main job|flat face|dense route|carried certificate|"
                    r"carried certified)\b", flags=re.I)


@pytest.mark.parametrize("page", [README, *sorted(p for p in DOCS.glob("*.md") if p.name not in BOX_PENDING)],
                         ids=lambda p: p.name)
def test_user_pages_speak_of_the_package_not_its_development(page):
    # the generated parts of api.md, cli.md and benchmarks.md quote the code's docstrings and
    # help: their words are the API's (a registry row's `target`, `tune(..., dense=)`), checked
    # where they are written; the run-figure blocks (`tsfm:numbers`) are page prose and checked
    text = re.sub(r"<!-- tsfm:(cli|api|benchmarks)\b[^>]*-->\n.*?<!-- /tsfm:\1 -->", "", page.read_text(), flags=re.S)
    found = [m.group(0) for m in JARGON.finditer(text)]
    assert not found, f"{page.name}: {found}"
    if "PSD cone dimension" in text and page.name != "glossary.md":  # a solver's word: defined there
        assert "glossary.md#psd-cone-dimension" in text, page.name


@pytest.mark.parametrize("name", ["cli.md", "api.md", "benchmarks.md"])
def test_generated_pages_are_committed_and_current(name):
    """cli.md, api.md and benchmarks.md read on the repository host: their generated parts
    are committed, and are what `python docs/_hooks/generate.py` writes now (run it after
    changing a parser, a docstring or a committed benchmark JSON)."""
    gen = load_hook("generate")
    text = (DOCS / name).read_text()
    assert "<!-- tsfm:" in text and not re.search(r"^:::", text, flags=re.M)  # no bare placeholder
    if name == "cli.md":
        m = re.search(r"argparse of Python (\d+\.\d+) -->", text)
        assert m, "cli.md: no generated header"
        if m.group(1) != load_hook("cli_reference").python_version():
            pytest.skip(f"cli.md was generated with Python {m.group(1)}: argparse lays help out differently")
    new = gen.regenerate(name, text)
    assert new == text, f"docs/{name} is stale: run python docs/_hooks/generate.py"
    for m in re.finditer(r"<!-- tsfm:(cli|benchmarks \w+|api [\w.]+)( optional)? -->\n(.*?)<!-- /tsfm", text, flags=re.S):
        assert m.group(3).strip(), f"{name}: empty generated part {m.group(1)}"


def test_site_hooks_turn_api_entries_into_mkdocstrings_blocks():
    hook = load_hook("api_check")
    md = "a\n<!-- tsfm:api tsfm_jax.synthesis.design -->\n### x\n\ntext\n<!-- /tsfm:api -->\nb"
    assert hook.to_mkdocstrings(md) == "a\n::: tsfm_jax.synthesis.design\nb"
    assert hook.documented(md) == {"design"}
