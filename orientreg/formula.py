"""Formulas over a trial table: designs, and designs for new rows.

The user-facing names of the design layer that every model goes through
(``orientreg._design``, the one place that turns a patsy right-hand side plus
a trial table into a validated design, and a fitted design plus new covariate
rows into the design of those rows, so that every model fails the same way
with the same messages):

* :func:`quote_name`: a column name as patsy's ``Q("...")``, for formula
  text built from user-supplied names;
* :func:`text_formula`: a formula given as text from an untrusted source
  (the command line), checked to name columns only, without evaluating it;
* :func:`design_spec` / :func:`design_matrix_from_spec`: the design of new
  rows from a plain, JSON-ready recipe (the saved
  :class:`~orientreg.TrajectoryModel`).

The layer's other names (``formula_design``, ``design_for``, ...) are internal
to orientreg; they stay importable from here for code written against this
module's earlier layout.
"""

from orientreg._design import (  # noqa: F401 (the layer's internal names, kept importable)
    aliased_columns, as_rows, check_design, check_finite, check_rows, design_for,
    design_matrix_from_spec, design_spec, design_variables, exog_design, formula_columns,
    formula_design, formula_variables, KNOWN_NAMES, plain_column, quote_name, TEXT_CODINGS,
    text_formula, TEXT_TRANSFORMS, uses_columns,
)

__all__ = ["quote_name", "text_formula", "design_spec", "design_matrix_from_spec"]
