# The documentation site: `pip install ".[docs]"`, then `mkdocs serve` (live preview) or
# `mkdocs build --strict` (what .ci/run does: a broken link, a missing page or an unknown
# API name fails the build). cli.md, api.md and benchmarks.md hold their generated parts as
# committed Markdown (`python docs/_hooks/generate.py` writes them; a test checks they are
# current); the hooks under docs/_hooks/ render those parts again on the site (the API
# entries with mkdocstrings, the benchmark tables from a local run where one exists) and
# add the notebooks (rendered from their stored outputs, never executed here).
site_name: tsfm_jax
site_description: >-
  T-S fuzzy output tracking by sliding mode control with H2 LMIs and generalized partial
  eigenstructure assignment, in JAX and cvxpy
docs_dir: docs
site_dir: site
strict: true

nav:
  - Home: index.md
  - Getting started: getting_started.md
  - Your own plant: OWN_PLANT.md
  - Reproducing the paper: reproduce.md
  - Gallery: gallery.md
  - Notebooks:
      - Example 1, quick start: notebooks/01_quickstart.ipynb
      - Example 2, sweeps: notebooks/02_half_car_sweeps.ipynb
      - Gain refinement: notebooks/03_gain_refinement.ipynb
      - Your own plant: notebooks/04_own_plant.ipynb
  - Background:
      - Method: METHOD.md
      - Readings of the paper: READING.md
      - Architecture: ARCHITECTURE.md
  - Using it:
      - Precision, cores, progress, plots: usage.md
      - Solvers: SOLVERS.md
      - File formats: formats.md
      - "Other tools: MATLAB, CSV, python-control, NumPy": recipes.md
      - Benchmarks: benchmarks.md
  - Reference:
      - Command line: cli.md
      - Python API: api.md
      - Glossary: glossary.md

exclude_docs: |
  /_hooks/
  /results/

hooks:
  - docs/_hooks/notebooks.py
  - docs/_hooks/cli_reference.py
  - docs/_hooks/benchmark_tables.py
  - docs/_hooks/api_check.py

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle:
        icon: material/brightness-7
        name: dark mode
    - scheme: slate
      toggle:
        icon: material/brightness-4
        name: light mode

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences

plugins:
  - search
  - mkdocs-jupyter:
      include: ["*.ipynb"]
      execute: false
      include_source: true
      cache: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_bases: true
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: false
            show_if_no_docstring: false
            heading_level: 3
            filters: ["!^_"]
