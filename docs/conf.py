"""Sphinx configuration of the ehss documentation (``make docs``).

Why this stack: Sphinx with the PyData theme, numpydoc and sphinx-gallery is what the
python-control, SciPy, NumPy and scikit-learn documentation is built with, so a controls
researcher finds the layout (user guide, API reference, gallery) where they expect it; numpydoc
is the docstring standard ehss already follows; sphinx-gallery runs ``examples/`` and
``docs/tutorials/`` at build time, so every figure in the docs comes from the code as it is.

The build needs no network: MathJax is served from the build (``sphinx-mathjax-offline``),
there is no intersphinx, and the reference pages (API, CLI, TOML configuration, exit codes,
file formats) are generated from the code by :mod:`docs/reference/generate.py` before Sphinx
reads the sources. Cross-references into ehss are nitpicky: a reference to an ehss object that
does not exist fails the build (``-n -W``); references to other packages' objects are not
checked (no intersphinx inventories without network).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(DOCS / "reference"))
# the examples' plug-ins (custom_controller.py) import as they do beside their TOML files
sys.path.insert(0, str(ROOT / "examples"))

# headless figures; the gallery's short runs (see docs/_ext/gallery.py)
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("EHSS_DOCS", "1")

import generate  # noqa: E402  (docs/reference/generate.py)

import ehss  # noqa: E402

generate.write_all(DOCS / "reference" / "generated")

project = "ehss"
author = "the ehss authors"
copyright = "the ehss authors, MIT licence"
version = release = ehss.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.doctest",
    "sphinx.ext.viewcode",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
    "sphinx-mathjax-offline",
    "ehss_refs",
]

root_doc = "index"
exclude_patterns = ["_build", "tutorials/**", "**.ipynb_checkpoints", "auto_examples/*.ipynb",
                    "auto_tutorials/*.ipynb", "reference/generated/api/*.examples"]
templates_path = ["_templates"]
html_static_path = ["_static"]
html_css_files = ["ehss.css"]

# -- cross-references: every reference into ehss must resolve ------------------------------
nitpicky = True
nitpick_ignore_regex = [
    # other packages' objects (numpy, pathlib, control, pandas, ...): no inventories offline
    (r"py:.*", r"(?!ehss\b).*"),
    # numpydoc's type words in "Parameters" entries ("float or None", "array_like", "{'a','b'}")
    (r"py:.*", r"ehss\..*\.(optional|default)"),
]
default_role = "py:obj"

# -- autodoc / autosummary / numpydoc --------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = True
autosummary_ignore_module_all = False
autodoc_typehints = "none"  # the numpydoc "Parameters" give the types, with their units
autodoc_default_options: dict = {}  # a class page lists its members (templates/class.rst)
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_attributes_as_param_list = True
numpydoc_validation_checks = set()

# -- the galleries ---------------------------------------------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": ["../examples", "tutorials"],
    "gallery_dirs": ["auto_examples", "auto_tutorials"],
    # every script runs at build time but custom_controller.py: a plug-in module, not a
    # script; run as __main__ it would register SlidingMode under a second module name, and
    # scenario_files.py runs it through custom_controller.toml as ehss loads a plug-in
    "filename_pattern": r"/(?!custom_controller\.py$)[^/]+\.py$",
    "ignore_pattern": r"(__init__|conftest)\.py$",
    "image_scrapers": ("matplotlib", "gallery.ehss_figures"),
    "reset_argv": "gallery.reset_argv",
    "download_all_examples": False,
    "within_subsection_order": "FileNameSortKey",
    "remove_config_comments": True,
    "abort_on_example_error": False,
    "only_warn_on_example_error": False,
    "capture_repr": ("_repr_html_", "__repr__"),
    "matplotlib_animations": False,
    "show_memory": False,
    "plot_gallery": "True",
}

# -- HTML ------------------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"ehss {version}"
html_favicon = "_static/ehss-icon.svg"
html_logo = "_static/ehss-icon.svg"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "header_links_before_dropdown": 6,
    "secondary_sidebar_items": ["page-toc", "sourcelink"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version", "theme-version"],
}
html_context = {"default_mode": "light"}
html_show_sourcelink = True
html_copy_source = True
html_last_updated_fmt = None
