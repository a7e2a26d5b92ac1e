"""Sphinx configuration of curvskel's documentation site.

Build it with warnings as errors (``pip install '.[docs]'`` first)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html

The API reference (``docs/api/``) is written here from the packages' ``__all__``
at every build, so it lists what the code exports and nothing else; the
examples in ``examples/`` run during the build (sphinx-gallery) and make the
figures of the gallery.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(DOCS))  # _generate

from _generate import write_api_pages, write_benchmark_pages  # noqa: E402

import curvskel  # noqa: E402

project = "curvskel"
author = "the curvskel authors"
copyright = "2026, the curvskel authors"
release = curvskel.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.extlinks",
    "sphinx.ext.mathjax",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = [
    "_build",
    "**.ipynb_checkpoints",
    "gallery/*.md5",
    "gallery/*.py",
    "gallery/*.ipynb",
    "gallery/*.zip",
    "gallery/*.json",
]
templates_path = ["_templates"]
html_static_path: list[str] = []

# MyST: headings get anchors for links between pages; ```{eval-rst} where rst is needed.
myst_enable_extensions = ["colon_fence", "deflist", "dollarmath"]
myst_heading_anchors = 3

# The docstrings' :doi:`10.xxx/yyy` role, rendered as a link.
extlinks = {"doi": ("https://doi.org/%s", "doi:%s")}

# API reference: generated pages, numpydoc rendering.
write_api_pages(DOCS / "api")
write_benchmark_pages(ROOT / "benchmarks", DOCS / "benchmarks" / "results")
autosummary_generate = True
autosummary_imported_members = True
autodoc_default_options = {"members": False}
autodoc_typehints = "none"  # numpydoc's Parameters sections say the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()

html_theme = "pydata_sphinx_theme"
html_title = f"curvskel {release}"
# the theme's light/dark switch starts on the reader's system setting (empty: a console error)
html_context = {"default_mode": "auto"}
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "header_links_before_dropdown": 6,
}

sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": "gallery",
    "filename_pattern": r"/plot_",  # every example runs
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "abort_on_example_error": True,
    "image_scrapers": ("matplotlib",),
    "matplotlib_animations": False,
    "reference_url": {"curvskel": None},
}

os.environ.setdefault("MPLBACKEND", "Agg")

# The docstrings write an absolute value as |depth|; in reST that is a substitution,
# so each one used is defined as itself.
_ABSOLUTE = ["depth", "height", "displacement", "dh", "d(in-plane distance)", "volume"]
rst_prolog = "\n".join(f".. |{name}| replace:: \\|{name}\\|" for name in _ABSOLUTE) + "\n"
