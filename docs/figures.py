"""Figures and tables of the documentation's reproduction page.

Used at documentation build time (``conf.py`` calls :func:`write_tables`; the
``plot`` directives of ``reproduction.rst`` call the ``fig_*`` functions), and
runnable as a script that writes the PNGs and tables to a folder::

    python docs/figures.py OUTDIR
"""

import os
import sys


def write_tables(outdir):
    """Write the computed tables (reStructuredText) included by the pages."""
    os.makedirs(outdir, exist_ok=True)


if __name__ == "__main__":  # pragma: no cover
    write_tables(sys.argv[1] if len(sys.argv) > 1 else "figures")
