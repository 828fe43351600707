"""docs/_ext/checklinks.py, the offline link check of ``make docs``, finds what it must: a
link to a missing page, a missing anchor, a missing or empty image; and passes a clean site.
(The built site itself is checked by ``make docs``.)"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "docs" / "_ext"))
import checklinks  # noqa: E402


def _site(root: Path, pages: dict[str, str]) -> Path:
    for name, body in pages.items():
        p = root / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(f"<html><body>{body}</body></html>") if name.endswith(".html") \
            else p.write_bytes(body.encode())
    return root


def _faults(root: Path) -> list[str]:
    faults, _, _ = checklinks.check(root)
    # the gallery pages of this repository's scripts are not part of the small site
    return [f for f in faults if "(the gallery did not run" not in f]


def test_a_clean_site_passes(tmp_path):
    site = _site(tmp_path, {
        "index.html": '<a href="a/page.html#sec">x</a><img src="img.png">'
                      '<a href="https://example.org/">out</a><a href="#top" id="top">t</a>',
        "a/page.html": '<h1 id="sec">s</h1><a href="../index.html">up</a>',
        "img.png": "png"})
    assert _faults(site) == []
    _, internal, external = checklinks.check(site)
    assert internal == 4 and external == 1


def test_broken_links_anchors_and_images_are_found(tmp_path):
    site = _site(tmp_path, {
        "index.html": '<a href="missing.html">x</a><a href="a/page.html#nope">y</a>'
                      '<img src="gone.png"><img src="empty.png"><a href="#here">z</a>',
        "a/page.html": '<h1 id="sec">s</h1>',
        "empty.png": ""})
    faults = _faults(site)
    assert any("missing.html: no such file" in f for f in faults)
    assert any("no id 'nope'" in f for f in faults)
    assert any("gone.png: no such file" in f for f in faults)
    assert any("empty.png: empty file" in f for f in faults)
    assert any("no id 'here'" in f for f in faults)
    assert len(faults) == 5
