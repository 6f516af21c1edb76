"""Sphinx configuration of mi-envmap's documentation (``make docs``).

Pages are Markdown (MyST) except the reference pages, which are reStructuredText
because the plugin doc blocks they pull in are (Mitsuba's form). The examples under
``examples/`` run on every build (sphinx-gallery) and their pictures are shown.
"""

from __future__ import annotations

import sys
from pathlib import Path

import mi_envmap  # first: it picks a libLLVM before Dr.Jit loads

sys.path.insert(0, str(Path(__file__).parent / "_ext"))
from mitsuba_plugins import RST_PROLOG  # noqa: E402 - found through the path above

rst_prolog = RST_PROLOG

project = "mi-envmap"
author = "the mi-envmap authors"
release = version = mi_envmap.__version__
copyright = "mi-envmap authors, BSD-3-Clause"

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinxarg.ext",
    "sphinx_gallery.gen_gallery",
    "sphinx_tabs.tabs",
    "mitsuba_plugins",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
# the gallery's own introduction is read from auto_examples/index, where sphinx-gallery puts it
exclude_patterns = ["examples/README.rst"]
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3
html_theme = "alabaster"
html_static_path: list[str] = []

# Every reference must resolve (the build runs with -n -W). Not checked: the types of
# the libraries the package builds on (named in docstrings, documented elsewhere), and
# bare names in docstrings (``:func:`read_map```), which a module writes for its own
# names and Sphinx cannot resolve from a re-exporting package; dotted names are checked.
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"[A-Za-z_][A-Za-z0-9_]*"),
    (r"py:.*", r"(mi|mitsuba|dr|drjit|np|numpy|ET|argparse|pathlib|os|typing|collections)\..*"),
    (r"py:.*", r"(mi|dr|np|ET|Path|Sequence|Callable|Iterable|Mapping|optional|default)"),
    (r"py:.*", r"(array_like|array-like|callable|iterable|str|int|float|bool|dict|list|tuple|bytes|None|object)"),
]
numpydoc_show_class_members = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()
autodoc_member_order = "bysource"
autodoc_typehints = "none"

sphinx_gallery_conf = {
    "examples_dirs": "examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "download_all_examples": False,
    "remove_config_comments": True,
    "image_scrapers": ("matplotlib",),
    "abort_on_example_error": True,
    "within_subsection_order": "FileNameSortKey",
}
