"""mkdocs hook: the notebooks of notebooks/ as pages notebooks/<name>.ipynb of the site.

They stay where the tests execute them (notebooks/, outside docs/); this adds each one to
the site's files before mkdocs-jupyter wraps them (priority above its default), and
mkdocs-jupyter renders them from their stored outputs (`execute: false` in mkdocs.yml).
"""

from __future__ import annotations

from pathlib import Path

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[2]


@event_priority(100)
def on_files(files, config):
    # a File rooted at the repository (not File.generated: mkdocs-jupyter's wrapper reads the
    # source path through the wrapped file's src_dir, which a generated file lacks)
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        files.append(File(f"notebooks/{nb.name}", src_dir=str(ROOT), dest_dir=config.site_dir,
                          use_directory_urls=config.use_directory_urls))
    return files
