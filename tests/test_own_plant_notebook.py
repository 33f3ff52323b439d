"""notebooks/04_own_plant.ipynb runs top to bottom in quick mode (TSFM_QUICK=1) on a fresh
kernel, importing this checkout of the package."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
NB = ROOT / "notebooks" / "04_own_plant.ipynb"


@pytest.mark.slow
def test_own_plant_notebook_executes(tmp_path, monkeypatch):
    monkeypatch.setenv("TSFM_QUICK", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("PYTHONPATH", str(ROOT))
    nb = nbformat.read(NB, as_version=4)
    NotebookClient(nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    assert "verified: True" in text and "held-out cost before / after" in text


def test_own_plant_notebook_uses_the_guides_plant():
    """The notebook's plant class is the guide's plant file, verbatim."""
    import re

    guide = (ROOT / "docs" / "OWN_PLANT.md").read_text()
    src = re.search(r"```python\n# file: my_pendulum.py\n(.*?)```", guide, re.S).group(1).strip()
    nb = nbformat.read(NB, as_version=4)
    assert any(c.source.strip() == src for c in nb.cells if c.cell_type == "code")
