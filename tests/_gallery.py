"""The gallery page (docs/gallery.md) against the figures `tsfm-jax reproduce` draws.

The stored images (docs/gallery/, copies of the last full run's figures, the same files a
`--quick` run writes with fewer cases and shorter horizons) are compared by name and by
pixel size, not by content: a PNG's bytes change with the data (the quick run's are not the
full run's), with matplotlib's and FreeType's versions and with the machine's fonts, so a
hash would fail on every other machine; the names and sizes fail where it matters: a figure
added, renamed or dropped, or one whose layout changed (panels, figure size)."""

from __future__ import annotations

import re
import struct
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GALLERY = ROOT / "docs" / "gallery"
PAGE = ROOT / "docs" / "gallery.md"
#: how far a stored image's width or height may lie from a fresh run's (the layout is
#: constrained and cropped to its content, so tick labels move the edges by a few pixels)
SIZE_TOL = 0.15


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) from a PNG's header."""
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR", f"{path} is not a PNG"
    return struct.unpack(">II", head[16:24])


def stored() -> set[str]:
    """The stored images, as paths relative to docs/gallery/ (as reproduce names them)."""
    return {p.relative_to(GALLERY).as_posix() for p in GALLERY.rglob("*.png")}


def shown() -> list[tuple[str, str]]:
    """(image path relative to docs/gallery/, the line under it) for every image the page shows."""
    return re.findall(r"^!\[[^\]]*\]\(gallery/([^)\s]+\.png)\)\n\n?(?:\*\*`[^`]+`\*\*: )?(.+)$", PAGE.read_text(),
                      flags=re.M)


def check_gallery(out: Path, figures: list[str]) -> None:
    """Every figure a run wrote (summary.json's `figures`, relative to `out`) is shown on the
    gallery page and stored, nothing else is, and each stored image has the size of the
    run's, within SIZE_TOL."""
    names = [n for n, _ in shown()]
    assert set(figures) == stored(), f"docs/gallery/ differs from the run: {sorted(set(figures) ^ stored())}"
    assert sorted(names) == sorted(figures), f"docs/gallery.md differs from the run: {sorted(set(figures) ^ set(names))}"
    for f in figures:
        (w, h), (W, H) = png_size(out / f), png_size(GALLERY / f)
        assert abs(W / w - 1) <= SIZE_TOL and abs(H / h - 1) <= SIZE_TOL, (f, (w, h), (W, H))
