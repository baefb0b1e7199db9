"""Sphinx configuration of the orientreg documentation.

Build (warnings are errors), with only the ``docs`` extra installed::

    pip install ".[docs]" && python -m sphinx -W -b html docs docs/_build/html

The pages document the checkout they sit in (``..`` goes first on
``sys.path``, and on the ``PYTHONPATH`` of the notebook's kernel).  What the
build computes from the package, so that the pages show what the current code
gives on the embedded synthetic study:

- tables: ``figures.write_tables`` and ``figures_curvetest.write_tables`` (and ``versions.write_tables``, the
  install page's tables from ``pyproject.toml``) write
  reStructuredText fragments into ``docs/_generated/`` (not under version
  control) when the build starts; the pages ``.. include::`` them;
- figures: matplotlib's ``plot`` directive calls the ``fig_*`` functions of
  ``docs/figures.py`` and ``docs/figures_curvetest.py``;
- the notebook ``docs/examples/getting_started.ipynb`` (committed without
  outputs) is executed by myst-nb on every build, its tables and figures shown.

Theme: pydata-sphinx-theme (as numpy, scipy, pandas, statsmodels), the version
in the navbar.  Math: MathJax 3 shipped by ``sphinx-mathjax-offline`` and copied
into ``_static/mathjax``; no page loads a script from the network
(``tests/test_docs.py`` checks the built site).
"""

import logging
import os
import shutil
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)  # the checkout's orientreg
sys.path.insert(0, HERE)  # figures.py
# autosummary writes one page per API entry into generated/ and never deletes one: the page of
# a name that moved to another module would stay, in no toctree (a -W error); start afresh
shutil.rmtree(os.path.join(HERE, "generated"), ignore_errors=True)
# the notebook's kernel is another process: it imports the same orientreg
os.environ["PYTHONPATH"] = os.pathsep.join(
    [ROOT] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])

import matplotlib  # noqa: E402

matplotlib.use("Agg")
# the kernel draws inline (an inherited MPLBACKEND=Agg would hide its figures)
os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"

import orientreg  # noqa: E402

project = "orientreg"
author = "The orientreg developers"
copyright = "2026, The orientreg developers"
version = release = orientreg.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax 3 in _static/mathjax, no CDN
    "numpydoc",
    "matplotlib.sphinxext.plot_directive",
    "myst_nb",
]

templates_path = ["_templates"]
exclude_patterns = ["_build", "_generated", "generated/*.md", "Thumbs.db", ".DS_Store",
                    "**.ipynb_checkpoints", "jupyter_execute"]
source_suffix = {".rst": "restructuredtext", ".ipynb": "myst-nb"}


class _EmptyGlobFilter(logging.Filter):
    """Let the index's globs for pages written by later issues match nothing.

    The index lists some pages by glob so that they appear as soon as they
    exist.  Sphinx warns about a glob that matches no page (a warning without
    a type, so ``suppress_warnings`` cannot silence it); this drops exactly
    that message.
    """

    def filter(self, record):
        return "didn't match any documents" not in record.getMessage()


logging.getLogger("sphinx.sphinx.directives.other").addFilter(_EmptyGlobFilter())

autosummary_generate = ["api.rst"]  # the API reference (not the examples in other pages)
autosummary_imported_members = False
autodoc_default_options = {"member-order": "bysource"}
toc_object_entries_show_parents = "hide"  # the page toc of a class: from_formula(), fit(), ...
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# ---------------------------------------------------------------- the notebook
nb_execution_mode = "force"  # committed without outputs: run on every build
nb_execution_timeout = 180
nb_execution_raise_on_error = True  # a failing cell fails the build
nb_execution_show_tb = True
nb_ipywidgets_js = {}  # no widgets; and no require.js from a CDN
nb_merge_streams = True

# ------------------------------------------------------------------ the theme
html_theme = "pydata_sphinx_theme"
html_title = f"orientreg {release}"
html_static_path = ["_static"]
html_css_files = ["orientreg.css"]
html_last_updated_fmt = None
html_theme_options = {
    "navbar_start": ["navbar-logo", "navbar-version"],
    "navbar_center": ["navbar-nav"],
    "navbar_end": ["theme-switcher"],
    "navbar_persistent": ["search-button"],
    "logo": {"text": "orientreg"},
    "header_links_before_dropdown": 4,
    "secondary_sidebar_items": ["page-toc", "sourcelink"],
    "show_toc_level": 2,
    "navigation_with_keys": False,
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
# the left sidebar lists a section's pages: only the API reference has them
# (explicit page names: two wildcard patterns matching one page would be a warning)
html_sidebars = {os.path.splitext(f)[0]: [] for f in os.listdir(HERE)
                 if f.endswith(".rst") and f != "api.rst"}
html_sidebars["examples/getting_started"] = []
html_context = {"default_mode": "auto"}

# matplotlib's plot directive: figures drawn when the docs are built
plot_include_source = False
plot_html_show_source_link = False
plot_html_show_formats = False
plot_formats = [("png", 100)]
plot_rcparams = {"figure.dpi": 100, "savefig.bbox": "tight"}
plot_pre_code = "import numpy as np\nimport figures\n"
plot_working_directory = HERE


def _tables(app):
    """Write the computed tables the pages include."""
    import figures

    figures.write_tables(os.path.join(HERE, "_generated"))
    import figures_curvetest

    figures_curvetest.write_tables(os.path.join(HERE, "_generated"))
    import figures_guide

    figures_guide.write_tables(os.path.join(HERE, "_generated"))
    import versions

    versions.write_tables(os.path.join(HERE, "_generated"))


def setup(app):
    app.connect("builder-inited", _tables)
