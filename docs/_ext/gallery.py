"""sphinx-gallery helpers of the ehss docs: the scripts' command line and their figures.

ehss draws its figures without pyplot (:mod:`ehss.reports` builds ``matplotlib.figure.Figure``
objects on the Agg canvas, so that nothing needs a display), and the example scripts write
their figures into a folder given on their command line (``python examples/X.py OUT_DIR``).
sphinx-gallery's own matplotlib scraper sees only pyplot's figures, so the gallery adds one that
shows, after each code block,

* every ``Figure`` bound to a name of the script (or held in a list, tuple or dict bound to
  one) that was not shown before, and
* every image the script wrote into its output folder since the last block.

Each script runs with ``sys.argv[1:] = [OUT_DIR]`` (:func:`reset_argv`), a fresh folder under
``docs/_build/gallery-out/``, and ``EHSS_GALLERY_OUT`` names the same folder.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path, PurePosixPath

BUILD = Path(__file__).resolve().parents[1] / "_build" / "gallery-out"
_IMAGES = (".png", ".svg", ".jpg", ".jpeg", ".gif", ".webp")
_written: dict[str, set[str]] = {}


def _out_dir(src_file: str) -> Path:
    return BUILD / Path(src_file).stem


def reset_argv(gallery_conf, script_vars) -> list[str]:
    """The command line of a gallery script: its (emptied) output folder."""
    out = _out_dir(script_vars["src_file"])
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    os.environ["EHSS_GALLERY_OUT"] = str(out)
    _written[str(out)] = set()
    return [str(out)]


def _figures(value, depth: int = 0):
    from matplotlib.figure import Figure

    if isinstance(value, Figure):
        yield value
    elif depth < 1 and isinstance(value, list | tuple):
        for v in value:
            yield from _figures(v, depth + 1)
    elif depth < 1 and isinstance(value, dict):
        for v in value.values():
            yield from _figures(v, depth + 1)


class EhssFigures:
    """sphinx-gallery image scraper for ehss's pyplot-free figures (module docstring)."""

    def __repr__(self) -> str:  # sphinx-gallery caches its configuration by repr
        return "EhssFigures()"

    def __call__(self, block, block_vars, gallery_conf) -> str:
        from sphinx_gallery.scrapers import figure_rst

        paths = block_vars["image_path_iterator"]
        shown: list[PurePosixPath] = []
        figures = []
        for value in list(block_vars["example_globals"].values()):
            for fig in _figures(value):
                if not getattr(fig, "_ehss_gallery_shown", False) and fig not in figures:
                    figures.append(fig)
        for fig in figures:
            fig._ehss_gallery_shown = True
            path = PurePosixPath(next(paths))
            fig.savefig(path, dpi=110)
            shown.append(path)
        out = _out_dir(block_vars["src_file"])
        seen = _written.setdefault(str(out), set())
        if out.is_dir():
            for f in sorted(out.rglob("*")):
                if f.suffix.lower() in _IMAGES and str(f) not in seen:
                    seen.add(str(f))
                    path = PurePosixPath(next(paths)).with_suffix(f.suffix.lower())
                    shutil.copyfile(f, path)
                    shown.append(path)
        if not shown:
            return ""
        rst = [figure_rst([p], gallery_conf["src_dir"]) for p in shown]
        return "".join(rst)


ehss_figures = EhssFigures()
