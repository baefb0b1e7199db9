"""The one reStructuredText table writer of the docs' generated pages.

``figures.py``, ``figures_curvetest.py`` and ``versions.py`` write their tables
(``docs/_generated/*.inc``) with :func:`list_table`.  No import beyond the
standard library, so that the install page's tables need neither numpy nor
orientreg.
"""


def list_table(header, rows, widths=None):
    """A reStructuredText ``list-table`` with one header row.

    Examples
    --------
    >>> print(list_table(["a", "b"], [["1", "2"]], widths=(50, 50)))
    .. list-table::
       :header-rows: 1
       :widths: 50 50
    <BLANKLINE>
       * - a
         - b
       * - 1
         - 2
    <BLANKLINE>
    """
    out = [".. list-table::", "   :header-rows: 1"]
    if widths:
        out.append(f"   :widths: {' '.join(map(str, widths))}")
    out.append("")
    for row in [header] + rows:
        out.append(f"   * - {row[0]}")
        out.extend(f"     - {x}" for x in row[1:])
    return "\n".join(out) + "\n"
