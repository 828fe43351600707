"""A document as a list of blocks (heading, paragraph, list, table, figure), rendered to
Markdown (figures linked) and to a self-contained HTML file (figures embedded as base64 PNG).

It knows nothing of what the document says: :mod:`ehss.paper.reproduction_report` builds the
reproduction report with it.
"""

from __future__ import annotations

import base64
import html
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ehss.reports.tables import html_table, markdown_table

__all__ = ["Block", "anchors", "render_html", "render_markdown"]


@dataclass
class Block:
    """One block of a document; ``kind`` says which fields it uses."""

    kind: str  # 'h1', 'h2', 'h3', 'p', 'ul', 'table', 'figure', 'pre', 'toc'
    text: str = ""
    items: list[str] = field(default_factory=list)
    header: list[str] = field(default_factory=list)
    rows: list[list[str]] = field(default_factory=list)
    path: Path | None = None  # figure PNG
    alt: Path | None = None  # figure SVG
    bold: set[tuple[int, int]] = field(default_factory=set)  # (row, col) cells to emphasise


def anchors(doc: Sequence[Block]) -> dict[int, str]:
    """Block index -> anchor of every h2 and h3 heading, as GitHub makes them from the text
    (lower case, punctuation dropped, spaces to hyphens, ``-1``, ``-2`` for repeats), so the
    table of contents links work in the rendered Markdown and in the HTML alike."""
    out: dict[int, str] = {}
    seen: dict[str, int] = {}
    for i, b in enumerate(doc):
        if b.kind in ("h1", "h2", "h3"):
            slug = re.sub(r"[^\w\- ]", "", b.text.lower(), flags=re.UNICODE).replace(" ", "-")
            n = seen.get(slug, 0)
            seen[slug] = n + 1
            if b.kind != "h1":
                out[i] = slug if n == 0 else f"{slug}-{n}"
    return out


def _toc(doc: Sequence[Block]) -> list[tuple[int, str, str]]:
    """(level, text, anchor) of the headings a table of contents lists (h2 and h3)."""
    return [(int(doc[i].kind[1]), doc[i].text, a) for i, a in anchors(doc).items()]


def render_markdown(doc: Sequence[Block], base: Path) -> str:
    """The document as Markdown; figure paths relative to ``base`` (the file's folder)."""
    lines: list[str] = []
    for b in doc:
        if b.kind == "toc":
            lines += ["**Contents**", ""]
            lines += [("  " * (lvl - 2)) + f"- [{text}](#{a})" for lvl, text, a in _toc(doc)]
            lines.append("")
        elif b.kind in ("h1", "h2", "h3"):
            lines += ["#" * int(b.kind[1]) + " " + b.text, ""]
        elif b.kind == "p":
            lines += [b.text, ""]
        elif b.kind == "ul":
            lines += [f"- {it}" for it in b.items] + [""]
        elif b.kind == "pre":
            lines += ["```", b.text, "```", ""]
        elif b.kind == "table":
            lines += [markdown_table(b.header, b.rows, b.bold), ""]
        elif b.kind == "figure":
            rel = _rel(b.path, base)
            lines.append(f"![{b.text}]({rel})")
            lines.append("")
            lines.append(f"*{b.text}*" + (f" ([SVG]({_rel(b.alt, base)}))" if b.alt else ""))
            lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def _rel(path: Path | None, base: Path) -> str:
    if path is None:
        return ""
    try:
        return str(Path(path).resolve().relative_to(Path(base).resolve()))
    except ValueError:
        return str(path)


_CSS = """
body { font-family: system-ui, sans-serif; max-width: 80em; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
table { border-collapse: collapse; margin: 0.8em 0 1.4em; font-size: 0.86em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.5em; text-align: left; vertical-align: top; }
th { background: #eef2f7; }
tr:nth-child(even) td { background: #fafafa; }
td.best { font-weight: bold; background: #e6f4ea; }
figure { margin: 1em 0 2em; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; }
code { background: #f3f3f3; padding: 0 0.2em; }
nav.toc ul { list-style: none; padding-left: 1em; margin: 0.3em 0 1.5em; }
nav.toc li.toc3 { padding-left: 1.5em; font-size: 0.95em; }
.scroll { overflow-x: auto; max-width: 100%; }
"""


def render_html(doc: Sequence[Block], base: Path, title: str = "ehss report") -> str:
    """The document as one HTML file (figures embedded, SVG links relative to ``base``)."""
    esc = html.escape
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             f"<title>{esc(title)}</title>", f"<style>{_CSS}</style></head><body>"]
    ids = anchors(doc)
    for i, b in enumerate(doc):
        if b.kind == "toc":
            parts.append('<nav class="toc"><strong>Contents</strong><ul>')
            parts += [f'<li class="toc{lvl}"><a href="#{esc(a)}">{esc(text)}</a></li>'
                      for lvl, text, a in _toc(doc)]
            parts.append("</ul></nav>")
        elif b.kind in ("h1", "h2", "h3"):
            anchor = f' id="{esc(ids[i])}"' if i in ids else ""
            parts.append(f"<{b.kind}{anchor}>{esc(b.text)}</{b.kind}>")
        elif b.kind == "p":
            parts.append(f"<p>{_inline_code(esc(b.text))}</p>")
        elif b.kind == "ul":
            parts.append("<ul>" + "".join(f"<li>{_inline_code(esc(it))}</li>" for it in b.items)
                         + "</ul>")
        elif b.kind == "pre":
            parts.append(f"<pre>{esc(b.text)}</pre>")
        elif b.kind == "table":
            # a wide table scrolls inside its box instead of widening the page
            parts.append('<div class="scroll">' + html_table(b.header, b.rows, b.bold)
                         + "</div>")
        elif b.kind == "figure":
            data = base64.b64encode(Path(b.path).read_bytes()).decode("ascii")
            link = (f' (<a href="{esc(_rel(b.alt, base))}">SVG</a>)' if b.alt else "")
            parts.append(f'<figure><img alt="{esc(b.text)}" src="data:image/png;base64,{data}">'
                         f"<figcaption>{esc(b.text)}{link}</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _inline_code(text: str) -> str:
    """`x` -> <code>x</code> (text already HTML-escaped)."""
    out, inside, buf = [], False, []
    for ch in text:
        if ch == "`":
            out.append(("<code>" + "".join(buf) + "</code>") if inside else "".join(buf))
            buf, inside = [], not inside
        else:
            buf.append(ch)
    out.append(("`" if inside else "") + "".join(buf))
    return "".join(out)
