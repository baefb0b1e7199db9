"""Sphinx configuration of the orientreg documentation.

Build (warnings are errors)::

    python -m sphinx -W -b html docs docs/_build/html

The pages document the checkout they sit in (``..`` goes first on
``sys.path``).  Figures of the reproduction page are drawn at build time by
matplotlib's ``plot`` directive from ``docs/figures.py``, and its tables are
written at build time by ``figures.write_tables`` into ``docs/_generated/``
(not under version control), so both always show what the current code gives
on the embedded synthetic study.
"""

import logging
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))  # the checkout's orientreg
sys.path.insert(0, HERE)  # figures.py

import matplotlib  # noqa: E402

matplotlib.use("Agg")

import orientreg  # noqa: E402

project = "orientreg"
author = "The orientreg developers"
copyright = "2026, The orientreg developers"
version = release = orientreg.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "matplotlib.sphinxext.plot_directive",
]

templates_path = ["_templates"]
exclude_patterns = ["_build", "_generated", "Thumbs.db", ".DS_Store"]


class _EmptyGlobFilter(logging.Filter):
    """Let the index's globs for pages written by later issues match nothing.

    ``realdata.rst`` and ``timing.rst`` come with later issues; the index
    lists them by glob so that they appear as soon as they exist.  Sphinx
    warns about a glob that matches no page (a warning without a type, so
    ``suppress_warnings`` cannot silence it); this drops exactly that message.
    """

    def filter(self, record):
        return "didn't match any documents" not in record.getMessage()


logging.getLogger("sphinx.sphinx.directives.other").addFilter(_EmptyGlobFilter())

try:  # orientreg.dask needs the dask extra; without it its page documents a mock
    import dask.dataframe  # noqa: F401, E402
    import distributed  # noqa: F401, E402
except ImportError:
    autodoc_mock_imports = ["dask", "distributed"]

autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {"member-order": "bysource"}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

html_theme = "alabaster"
html_static_path = []
html_title = f"orientreg {release}"
html_theme_options = {
    "description": "Statistical modelling of orientation trajectories",
    "fixed_sidebar": True,
}

# matplotlib's plot directive: figures drawn when the docs are built
plot_include_source = False
plot_html_show_source_link = False
plot_html_show_formats = False
plot_formats = [("png", 100)]
plot_rcparams = {"figure.dpi": 100, "savefig.bbox": "tight"}
plot_pre_code = "import numpy as np\nimport figures\n"
plot_working_directory = HERE


def _tables(app):
    """Write the computed tables the reproduction page includes."""
    import figures

    figures.write_tables(os.path.join(HERE, "_generated"))
    import figures_curvetest

    figures_curvetest.write_tables(os.path.join(HERE, "_generated"))


def _notebook(app):
    """Execute (with the notebook extra) and render the getting-started notebook.

    ``ORIENTREG_DOCS_NOTEBOOK=0`` renders it without executing (a faster build).
    """
    import notebook_rst

    notebook_rst.write(os.path.join(HERE, "examples", "getting_started.ipynb"),
                       os.path.join(HERE, "_generated"),
                       run=os.environ.get("ORIENTREG_DOCS_NOTEBOOK", "1") != "0",
                       link="examples/getting_started.ipynb")


def setup(app):
    app.connect("builder-inited", _tables)
    app.connect("builder-inited", _notebook)
