"""docs/gallery.md: every stored image is shown once with one line on what to see, and is a
PNG; the page is in the site's navigation. That the gallery holds exactly the figures a run
draws is checked on the `reproduce --quick` run the suite already makes
(test_reproduce.py, through _gallery.check_gallery)."""

import re

import _gallery as g


def test_every_stored_image_is_shown_once_with_a_line():
    shown = g.shown()
    names = [n for n, _ in shown]
    assert len(names) == len(set(names)) >= 20
    assert set(names) == g.stored()
    for name, line in shown:
        assert len(line.split()) >= 6, (name, line)
        w, h = g.png_size(g.GALLERY / name)
        assert 200 < w < 3000 and 150 < h < 3000, (name, w, h)


def test_the_gallery_is_in_the_navigation():
    assert re.search(r"^\s+- Gallery: gallery\.md$", (g.ROOT / "mkdocs.yml").read_text(), flags=re.M)


def test_png_size_reads_the_header(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(3, 2), dpi=100)
    fig.savefig(tmp_path / "a.png")
    plt.close(fig)
    assert g.png_size(tmp_path / "a.png") == (300, 200)
