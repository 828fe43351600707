"""Check the built docs' internal links and images, offline (``make docs`` runs it).

Every ``href`` and ``src`` of every HTML page that points inside the site must name a file that
exists, and its ``#fragment`` an ``id`` on that page; every ``<img>`` must be a non-empty file;
every gallery script (``examples/*.py``, ``docs/tutorials/*.py``) must have its page. Links to
other sites are counted, not fetched (the build machine has no network). Exit status 1 and one
line per fault when anything is broken.

    python docs/_ext/checklinks.py docs/_build/html
"""

from __future__ import annotations

import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

DOCS = Path(__file__).resolve().parents[1]


class _Page(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.ids: set[str] = set()
        self.links: list[tuple[str, str]] = []  # (tag, url)

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("id", "name"):
            if a.get(key) and (key == "id" or tag == "a"):
                self.ids.add(a[key])
        if tag in ("a", "link") and a.get("href"):
            self.links.append((tag, a["href"]))
        if tag in ("img", "script", "source") and a.get("src"):
            self.links.append((tag, a["src"]))


def check(root: Path) -> tuple[list[str], int, int]:
    """``(faults, internal links checked, external links skipped)`` of the site in ``root``."""
    root = root.resolve()
    pages: dict[Path, _Page] = {}
    for f in sorted(root.rglob("*.html")):
        if f.relative_to(root).parts[0] == "_static":  # the theme's templates, not pages
            continue
        p = _Page()
        p.feed(f.read_text(encoding="utf-8", errors="replace"))
        pages[f] = p
    faults, internal, external = [], 0, 0
    for f, page in pages.items():
        rel = f.relative_to(root)
        for tag, url in page.links:
            parts = urlsplit(url)
            if parts.scheme or url.startswith("//"):
                if parts.scheme in ("http", "https", "mailto"):
                    external += 1
                    continue
                if parts.scheme not in ("data",):
                    faults.append(f"{rel}: {tag} {url}: unexpected scheme")
                continue
            internal += 1
            target = f if not parts.path else (f.parent / unquote(parts.path)).resolve()
            if target.is_dir():
                target = target / "index.html"
            if not str(target).startswith(str(root)):
                faults.append(f"{rel}: {tag} {url}: points outside the site")
                continue
            if not target.exists():
                faults.append(f"{rel}: {tag} {url}: no such file")
                continue
            if tag == "img" and target.stat().st_size == 0:
                faults.append(f"{rel}: img {url}: empty file")
            frag = unquote(parts.fragment)
            # viewcode's "[docs]" links from the highlighted sources name an object by the
            # module that defines it, not where the reference documents it: file checked only
            if rel.parts[0] == "_modules" and target.parts[-2:-1] != ("_modules",):
                frag = ""
            if frag and target.suffix == ".html":
                ids = pages[target].ids if target in pages else set()
                if frag not in ids:
                    faults.append(f"{rel}: {tag} {url}: no id {frag!r} in "
                                  f"{target.relative_to(root)}")
    for src, gallery in ((DOCS.parent / "examples", "auto_examples"),
                         (DOCS / "tutorials", "auto_tutorials")):
        for script in sorted(src.glob("*.py")):
            page = root / gallery / f"{script.stem}.html"
            if not page.exists():
                faults.append(f"{gallery}/{script.stem}.html: missing (the gallery did not "
                              f"run {script.name})")
    if not (root / "index.html").exists():
        faults.append("index.html: missing")
    return faults, internal, external


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    root = Path(argv[0] if argv else DOCS / "_build" / "html")
    faults, internal, external = check(root)
    for line in faults:
        print(f"checklinks: {line}", file=sys.stderr)
    print(f"checklinks: {internal} internal links and images checked in {root}, "
          f"{len(faults)} broken; {external} links to other sites not fetched")
    return 1 if faults else 0


if __name__ == "__main__":
    raise SystemExit(main())
