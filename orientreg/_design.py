"""The design layer every model goes through: formulas over a trial table, designs of new rows.

Private: the shared engine behind :mod:`orientreg.formula`, whose public names
(:func:`~orientreg.formula.quote_name`, :func:`~orientreg.formula.design_spec`,
:func:`~orientreg.formula.design_matrix_from_spec`) are defined here.  The one
place that turns a patsy right-hand side plus a trial table into a validated
design, and a fitted design plus new covariate rows into the design of those
rows, so that every model fails the same way with the same messages:
:class:`~orientreg.BezierRegression`,
:class:`~orientreg.SphericalBezierRegression`, the mixed and timing models,
:class:`~orientreg.TrajectoryModel` (in memory and from its JSON file) and
:func:`~orientreg.error_table` (``models=``).

* :func:`formula_variables` / :func:`design_variables`: which trial-table
  columns a formula uses (one parser, over patsy's factor codes), the levels
  of its categorical factors and which factors must be numeric;
* :func:`formula_design`, :func:`check_design`, :func:`exog_design`: the
  design of a fit, validated (missing values, rank, residual df);
* :func:`design_for`: the design of new rows from a fitted patsy design;
  :func:`design_spec` / :func:`design_matrix_from_spec`: the same from a
  plain, JSON-ready recipe (the saved :class:`~orientreg.TrajectoryModel`);
  both check new rows with :func:`check_rows`;
* :func:`quote_name`: a column name as patsy's ``Q("...")``, for formula
  text built from user-supplied names;
* :func:`term_hypotheses`: the hypotheses ``L B = 0`` of the formula's terms
  (Type II and III), with the :class:`MarginalityWarning` of conditional
  tests (public as :class:`orientreg.results.MarginalityWarning`), for the
  fixed-effects and the mixed results.

Its plain names are its interface to the package's modules; their signatures
may change.
"""

import ast
import builtins
import warnings

import numpy as np
import pandas as pd
import patsy
import patsy.builtins
from scipy import linalg

from orientreg._groups import lacking, missing_rows
from orientreg._validation import first_ids

#: Names a factor code may use that are not trial-table columns.
KNOWN_NAMES = set(vars(builtins)) | set(vars(patsy.builtins)) | {"np", "numpy"}


# --------------------------------------------------------------------------
# Names
# --------------------------------------------------------------------------
def quote_name(name):
    """A column name as patsy's ``Q("...")``, safe inside a formula.

    Parameters
    ----------
    name : str
        Any column name (spaces, quotes, backslashes, operators, newlines).

    Returns
    -------
    str
        ``Q("...")`` with the name as a double-quoted Python string literal
        (quotes, backslashes and control characters escaped), which patsy
        evaluates to a lookup of exactly that column.

    Examples
    --------
    >>> print(quote_name('arm "L" \\\\ 2'))
    Q("arm \\"L\\" \\\\ 2")
    >>> import patsy
    >>> patsy.dmatrix("~ 0 + " + quote_name("a + b"), {"a + b": [1.0, 2.0]}).ravel().tolist()
    [1.0, 2.0]
    """
    if not isinstance(name, str):
        raise ValueError(f"a column name to quote must be a string; got {name!r}")
    # repr escapes backslashes, control characters and its own quote, and keeps
    # characters outside the BMP whole (json.dumps would split them into
    # surrogate pairs, another string for Python); switch it to double quotes.
    literal = repr(name)
    body = literal[1:-1]
    if literal[0] == "'":
        body = body.replace('"', '\\"')
    return f'Q("{body}")'



def _quoted(node):
    """The column of a ``Q("name")`` call node, else None."""
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "Q"
            and len(node.args) == 1 and not node.keywords
            and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
        return node.args[0].value
    return None


def _parse(code):
    try:
        return ast.parse(code, mode="eval").body
    except SyntaxError:  # patsy reports bad syntax itself
        return None


def plain_column(code):
    """The column a factor code is, if it is a bare name or ``Q("name")``; else None.

    Examples
    --------
    >>> plain_column("age"), plain_column('Q("my age")'), plain_column("np.log(age)")
    ('age', 'my age', None)
    """
    node = _parse(code)
    if isinstance(node, ast.Name):
        return node.id
    return _quoted(node)


def _categorical_column(code):
    """The column of ``v`` or ``C(v, ...)`` (v a plain column), else None."""
    node = _parse(code)
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "C"
            and node.args):
        node = node.args[0]
    if isinstance(node, ast.Name):
        return node.id
    return _quoted(node)


def _names(code):
    """Python names and ``Q("...")`` columns in one factor code."""
    tree = _parse(code)
    if tree is None:
        return set()
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            names.add(node.id)
        q = _quoted(node)
        if q is not None:
            names.add(q)
    return names


#: Transforms a formula given as text (the command line) may apply to a column.
TEXT_TRANSFORMS = ("np.log", "np.exp", "np.sqrt", "center", "standardize")
#: Codings ``C(column, coding)`` may name in such a formula.
TEXT_CODINGS = ("Treatment", "Sum", "Helmert", "Poly", "Diff")


def _dotted(node):
    """``np.log`` for an ``Attribute(Name('np'), 'log')`` node, ``center`` for a Name."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
        return f"{node.value.id}.{node.attr}"
    return None


def _text_factor(node):
    """Whether a factor code's tree is a column, ``C(column[, coding])``, ``Q("...")``
    or a documented transform of a column -- nothing that runs other code."""
    if isinstance(node, ast.Name) or _quoted(node) is not None:
        return True
    if not isinstance(node, ast.Call) or node.keywords and _dotted(node.func) != "C":
        return False
    name = _dotted(node.func)
    if name in TEXT_TRANSFORMS:
        return len(node.args) == 1 and not node.keywords and _text_column(node.args[0])
    if name != "C" or not 1 <= len(node.args) <= 2 or not _text_column(node.args[0]):
        return False
    codings = list(node.args[1:]) + [k.value for k in node.keywords if k.arg == "contrast"]
    if len(codings) != len(node.args[1:]) + len(node.keywords):
        return False  # a keyword other than contrast=
    for c in codings:
        if _dotted(c) in TEXT_CODINGS:
            continue
        if not (isinstance(c, ast.Call) and _dotted(c.func) in TEXT_CODINGS
                and all(isinstance(a, ast.Constant) for a in c.args)
                and all(isinstance(k.value, ast.Constant) for k in c.keywords)):
            return False
    return True


def _text_column(node):
    return isinstance(node, ast.Name) or _quoted(node) is not None


def text_formula(formula, what="formula"):
    """``formula`` if, as text from an untrusted source, it only names columns; else ValueError.

    patsy evaluates every factor of a formula as Python code (with the
    builtins), so formula text from the command line or a web form could
    run anything (``~ __import__('os').system(...)``).  This parses the
    formula with patsy's parser, *without evaluating it*, and accepts a
    factor only if it is a column name, ``Q("column name")``,
    ``C(column)`` with an optional coding (``Treatment``, ``Sum``,
    ``Helmert``, ``Poly``, ``Diff``, with constant arguments) or one of the
    transforms ``np.log``, ``np.exp``, ``np.sqrt``, ``center`` and
    ``standardize`` of a column.

    Examples
    --------
    >>> text_formula("~ C(task, Treatment('a')) + np.log(age) + Q('body mass')")
    "~ C(task, Treatment('a')) + np.log(age) + Q('body mass')"
    >>> text_formula("~ __import__('os').system('true')", "--speed-model")
    Traceback (most recent call last):
    ...
    ValueError: --speed-model: the term "__import__('os').system('true')" is not a column, C(column), Q("name") or a documented transform (np.log, np.exp, np.sqrt, center, standardize); formula text from the command line may only name columns
    """
    if not isinstance(formula, str):
        raise ValueError(f"{what} must be a formula string; got {type(formula).__name__}")
    try:
        desc = patsy.ModelDesc.from_formula(formula)  # parses; evaluates nothing
    except patsy.PatsyError as err:
        raise ValueError(f"{what}: {formula!r} is not a formula ({' '.join(str(err).split())})") from None
    for term in desc.lhs_termlist + desc.rhs_termlist:
        for factor in term.factors:
            code = factor.code
            if not _text_factor(_parse(code)):
                raise ValueError(
                    f"{what}: the term {code!r} is not a column, C(column), Q(\"name\") or a "
                    f"documented transform ({', '.join(TEXT_TRANSFORMS)}); formula text from the "
                    "command line may only name columns"
                )
    return formula


def formula_variables(codes, columns=None):
    """The data columns that patsy factor codes refer to.

    Parameters
    ----------
    codes : str or iterable of str
        Factor codes (``"C(task)"``, ``"np.log(age)"``, ``'Q("x y")'``).
    columns : iterable of str, optional
        The trial table's columns: the names used that are columns.  Without
        it, the names that neither Python, numpy nor patsy define, falling
        back to the names patsy and numpy do not define (a column called
        ``id`` or ``round``).

    Returns
    -------
    list of str, sorted

    Examples
    --------
    >>> formula_variables(["C(task, Treatment('a'))", "np.log(age)"])
    ['age', 'task']
    >>> formula_variables(["np.log(age)", "round"], columns=["age", "round", "sex"])
    ['age', 'round']
    """
    if isinstance(codes, str):
        codes = [codes]
    names = set()
    for code in codes:
        names |= _names(code)
    if columns is not None:
        return sorted(names & set(map(str, columns)))
    found = names - KNOWN_NAMES
    if not found:
        found = names - set(vars(patsy.builtins)) - {"np", "numpy"}
    return sorted(found)


def _factor_codes(design_info):
    return [f.code for f in design_info.factor_infos if hasattr(f, "code")]


def term_codes(terms):
    """The patsy factor codes (``"C(task)"``, ``"height"``) of formula terms.

    Examples
    --------
    >>> desc = patsy.ModelDesc.from_formula("~ C(task) + height:age")
    >>> term_codes(desc.rhs_termlist)
    ['C(task)', 'height', 'age']
    """
    return [f.code for term in terms for f in term.factors if hasattr(f, "code")]


def formula_columns(formula, columns):
    """The items of ``columns`` (in their order) that a formula string uses.

    Raises
    ------
    ValueError
        If patsy cannot parse the formula.

    Examples
    --------
    >>> formula_columns("~ C(task) * np.log(age)", ["age", "sex", "task"])
    ['age', 'task']
    """
    try:
        desc = patsy.ModelDesc.from_formula(formula)
    except (patsy.PatsyError, TypeError, AttributeError) as err:
        raise ValueError(f"cannot parse formula {formula!r}: {err}") from None
    used = set(formula_variables(term_codes(desc.lhs_termlist + desc.rhs_termlist),
                                 map(str, columns)))
    return [c for c in columns if str(c) in used]


def uses_columns(formula, columns):
    """Whether a formula string may use any of ``columns`` (an unparsable one: True).

    Examples
    --------
    >>> uses_columns("~ C(task) + np.log(beta_a)", ["beta_a", "beta_b"])
    True
    >>> uses_columns("~ C(task)", ["beta_a", "beta_b"])
    False
    """
    try:
        return bool(formula_columns(formula, columns))
    except ValueError:  # reported where it is fitted
        return True


def design_variables(design_info, columns=None):
    """What new rows need for a fitted patsy design.

    Parameters
    ----------
    design_info : patsy.DesignInfo
    columns : iterable of str, optional
        The training trial table's columns (see :func:`formula_variables`).

    Returns
    -------
    variables : list of str
        Columns the design uses.
    levels : dict
        Column -> levels seen in the fit, for the categorical factors that
        are a column (``task``, ``C(task)``, ``C(task, Sum)``).
    numeric : list of str
        Columns that are numerical factors as they are (``age``).

    Examples
    --------
    >>> import patsy
    >>> info = patsy.dmatrix("~ C(g) + x", pd.DataFrame({"g": ["a", "b"], "x": [1.0, 2]})).design_info
    >>> design_variables(info)
    (['g', 'x'], {'g': ['a', 'b']}, ['x'])
    """
    variables = formula_variables(_factor_codes(design_info), columns)
    levels, numeric = {}, []
    for factor, info in design_info.factor_infos.items():
        code = getattr(factor, "code", None)
        if code is None:
            continue
        if info.type == "categorical":
            col = _categorical_column(code)
            if col is not None:
                levels.setdefault(col, list(info.categories))
        else:
            col = plain_column(code)
            if col is not None and col not in numeric:
                numeric.append(col)
    return variables, levels, numeric


# --------------------------------------------------------------------------
# The design of a fit
# --------------------------------------------------------------------------
def _check_columns(frame, columns, what):
    """ValueError for missing columns or NaN in the columns a formula uses."""
    missing = lacking(frame, columns)
    if missing:
        raise ValueError(
            f"{what} lacks the column(s) {missing} used by the formula; "
            f"it has {list(frame.columns)}"
        )
    hole = missing_rows(frame, columns)
    if hole is not None:
        raise ValueError(
            f"column {hole[0]!r} of {what} has missing values (rows {hole[1]}); "
            "drop those trials or fill the values first"
        )


def _translate_patsy(err, formula, what):
    """A ValueError for a patsy error: unknown names, unseen levels, syntax."""
    cause = err.__cause__ or err.__context__
    if isinstance(cause, NameError) and getattr(cause, "name", None):
        return ValueError(
            f"formula {formula!r} refers to {cause.name!r}, which is not a column of "
            f"{what} nor a known function (quote a column name that is not a Python "
            f"identifier, such as one with a dash or a space, as Q(\"subject-id\"))"
        )
    msg = str(err)
    if "does not match any of the expected levels" in msg:
        return ValueError(f"{what} has a factor level the fit never saw: {msg}")
    return ValueError(f"cannot build the design from formula {formula!r} on {what}: {msg}")


def aliased_columns(X):
    """Positions of columns that are zero or linear combinations of earlier ones.

    Gram-Schmidt with reorthogonalisation, skipping dependent columns; a
    column is dependent when less than ``1e-9`` of its norm lies outside the
    span of the columns before it.  Loops over columns, not trials.

    Examples
    --------
    >>> aliased_columns(np.c_[np.ones(3), [1.0, 2, 3], [2.0, 4, 6]])
    [2]
    """
    n, k = X.shape
    Q = np.zeros((n, k))  # filled left to right; Q[:, :len(kept)] spans the kept columns
    aliased, kept = [], []
    for j in range(k):
        v = X[:, j]
        nv = np.linalg.norm(v)
        Qk = Q[:, :len(kept)]
        r = v - Qk @ (Qk.T @ v)
        r = r - Qk @ (Qk.T @ r)
        nr = np.linalg.norm(r)
        if nv == 0 or nr <= 1e-9 * nv:
            aliased.append(j)
        else:
            Q[:, len(kept)] = r / nr
            kept.append(j)
    return aliased


class _LabelNAAction(patsy.NAAction):
    """patsy's ``NA_action="raise"``, except that a text label is never missing.

    patsy takes a categorical value for NaN when ``float(value)`` is NaN, so
    the labels ``"nan"`` or ``"NaN"`` (a subject's code, a task's name) would
    count as missing; only None and float NaN are missing here.
    """

    def is_categorical_NA(self, obj):
        if isinstance(obj, str):
            return False
        return super().is_categorical_NA(obj)


_LABELS_ARE_LABELS = _LabelNAAction(on_NA="raise")


def patsy_frame(frame):
    """``frame`` with its pandas string columns as object columns, for patsy.

    patsy 0.5.6 (the floor) cannot take pandas' ``string`` dtypes
    (``TypeError: Cannot interpret 'string[pyarrow]' as a data type``), which
    dask gives text columns by default; the caller's frame is not changed.

    Examples
    --------
    >>> patsy_frame(pd.DataFrame({"g": pd.array(["a", "b"], dtype="string")})).dtypes.tolist()
    [dtype('O')]
    """
    text = [c for c in frame.columns if isinstance(frame[c].dtype, pd.StringDtype)
            and frame[c].dtype.na_value is pd.NA]  # "string", not pandas 3's default "str"
    return frame.astype({c: object for c in text}) if text else frame


def formula_design(formula, trials, what="data.trials", eval_env=0):
    """The design of a one-sided patsy formula over a trial table.

    Parameters
    ----------
    formula : str
        Right-hand side, e.g. ``"~ C(task) + height"``.
    trials : pandas.DataFrame
        The trial table the formula is evaluated on.
    what : str
        How messages refer to ``trials``.
    eval_env : int or patsy.EvalEnvironment, default 0
        Where names that are not columns (``np``, user functions) are looked
        up: a patsy environment, or a depth counted from the caller.

    Returns
    -------
    pandas.DataFrame
        ``patsy.dmatrix(..., return_type="dataframe")``, with ``design_info``.

    Raises
    ------
    ValueError
        Not a string, bad syntax, a left-hand side, unknown names, missing
        values in the columns used, any other patsy error.

    Examples
    --------
    >>> formula_design("~ C(g)", pd.DataFrame({"g": ["a", "b", "a"]})).columns.tolist()
    ['Intercept', 'C(g)[T.b]']
    """
    if not isinstance(formula, str):
        raise ValueError(f"formula must be a string such as '~ C(task)'; got {formula!r}")
    try:
        desc = patsy.ModelDesc.from_formula(formula)
    except patsy.PatsyError as err:
        raise ValueError(f"cannot parse formula {formula!r}: {err}") from None
    if desc.lhs_termlist:
        raise ValueError(
            f"formula {formula!r} has a left-hand side; the response is always the "
            "control points, so give only the right-hand side, e.g. '~ C(task)'"
        )
    _check_columns(trials, formula_variables(term_codes(desc.rhs_termlist), trials.columns), what)
    if not isinstance(eval_env, patsy.EvalEnvironment):
        eval_env = patsy.EvalEnvironment.capture(int(eval_env) + 1)
    try:
        return patsy.dmatrix(desc, patsy_frame(trials), eval_env=eval_env,
                             NA_action=_LABELS_ARE_LABELS,
                             return_type="dataframe")
    except patsy.PatsyError as err:
        raise _translate_patsy(err, formula, what) from None
    except SyntaxError as err:  # patsy hands factor text to Python's parser
        raise ValueError(
            f"formula {formula!r} is not valid: its terms are Python expressions "
            f"({err.msg}); quote a column name that is not a Python identifier "
            "(spaces, dashes, dots, a keyword, a leading digit) as Q(\"subject id\")"
        ) from None


def check_design(X, exog_names, index):
    """ValueError unless the design ``X`` (n, p) is finite, named and of full rank.

    Parameters
    ----------
    X : ndarray, shape (n, p)
    exog_names : list of str
    index : pandas.Index
        Trial ids of the rows, for messages.

    Examples
    --------
    >>> check_design(np.c_[np.ones(3), [1.0, 2, 3], [2.0, 4, 6]], ["a", "b", "c"], pd.RangeIndex(3))
    Traceback (most recent call last):
    ...
    ValueError: the design is rank deficient (rank 2 < 3 columns): aliased columns: ['c'] ...
    """
    if X.shape[1] == 0:
        raise ValueError("exog has no columns; use '~ 1' for the mean model")
    if not np.all(np.isfinite(X)):
        rows = np.flatnonzero(~np.isfinite(X).all(axis=1))
        raise ValueError(
            f"exog has NaN or infinite values in the rows of trials {first_ids(index[rows])}"
        )
    if len(set(exog_names)) != len(exog_names):
        raise ValueError(f"exog column names are not unique: {exog_names}")
    aliased = aliased_columns(X)
    if aliased:
        names = [exog_names[j] for j in aliased]
        raise ValueError(
            f"the design is rank deficient (rank {X.shape[1] - len(aliased)} < "
            f"{X.shape[1]} columns): aliased columns: {names} are all zero or linear "
            "combinations of earlier columns (empty cells of an interaction, unused "
            "categories of a pandas Categorical, or a covariate constant within another "
            "factor's levels); drop or recode those terms"
        )
    if X.shape[0] <= X.shape[1]:
        raise ValueError(
            f"{X.shape[0]} trials for {X.shape[1]} design columns leave no residual "
            "degrees of freedom"
        )


def exog_design(exog, index):
    """A validated design ``(X, names, design_info)`` with one row per trial of ``index``.

    ``exog`` is a DataFrame (its columns name the coefficients; a patsy
    DataFrame also brings its ``design_info``) or an array (columns ``x1, x2,
    ...``; a patsy DesignMatrix keeps its names).  See :func:`check_design`.

    Examples
    --------
    >>> X, names, info = exog_design(np.c_[np.ones(3), [0.0, 1, 3]], pd.RangeIndex(3))
    >>> names, info is None
    (['x1', 'x2'], True)
    """
    design_info = getattr(exog, "design_info", None)
    if isinstance(exog, pd.DataFrame):
        names = [str(c) for c in exog.columns]
        X = exog.to_numpy(dtype=float)
    else:
        X = np.array(exog, dtype=float)
        if X.ndim == 1:
            X = X[:, None]
        names = (list(design_info.column_names) if design_info is not None
                 else [f"x{j + 1}" for j in range(X.shape[1] if X.ndim == 2 else 0)])
    n = len(index)
    if X.ndim != 2 or X.shape[0] != n:
        raise ValueError(f"exog must have shape ({n}, k), one row per trial; got {X.shape}")
    check_design(X, names, index)
    return X, names, design_info


# --------------------------------------------------------------------------
# The design of new rows (prediction)
# --------------------------------------------------------------------------
def as_rows(exog):
    """New covariate rows as a DataFrame (a Series or a dict of scalars is one row).

    Examples
    --------
    >>> as_rows({"g": "a", "x": 1.0})
       g    x
    0  a  1.0
    """
    if isinstance(exog, pd.Series):
        exog = exog.to_frame().T.infer_objects()
    elif isinstance(exog, dict):
        exog = pd.DataFrame(exog) if any(np.ndim(v) for v in exog.values()) else pd.DataFrame([exog])
    if not isinstance(exog, pd.DataFrame):
        raise ValueError(
            "exog must be a pandas DataFrame of covariates, one row per prediction; "
            f"got {type(exog).__name__}"
        )
    return exog


def check_finite(frame, variables, what="exog", rows="rows"):
    """ValueError naming the column and rows (trial ids) of missing or infinite values.

    Examples
    --------
    >>> check_finite(pd.DataFrame({"x": [1.0, np.inf]}, index=["a", "b"]), ["x"], "the trial table", "trials")
    Traceback (most recent call last):
    ...
    ValueError: column 'x' of the trial table has missing or infinite values in trials ['b']
    """
    for v in variables:
        col = frame[v]
        bad = np.array(col.isna(), dtype=bool)
        if col.dtype.kind == "f":
            bad = bad | ~np.isfinite(col.to_numpy(dtype=float, na_value=np.nan))
        if bad.any():
            ids = first_ids(frame.index[bad])
            raise ValueError(f"column {v!r} of {what} has missing or infinite values in {rows} {ids}")


def check_rows(exog, variables, levels=None, numeric=(), formula=None):
    """Validate new covariate rows for a fitted design; returns them as a DataFrame.

    Parameters
    ----------
    exog : pandas.DataFrame, Series or dict
    variables : list of str
        Columns the design uses (they must be present, finite, not missing).
    levels : dict, optional
        Column -> levels seen in the fit (others raise).
    numeric : list of str
        Columns that must be numeric.
    formula : str, optional
        Named in messages.

    Raises
    ------
    ValueError
        Missing columns, missing or infinite values, a non-numeric column
        where the fit had numbers, levels the fit never saw: naming the
        column, the rows and the levels.

    Examples
    --------
    >>> check_rows(pd.DataFrame({"g": ["a", "c"]}), ["g"], {"g": ["a", "b"]})
    Traceback (most recent call last):
    ...
    ValueError: column 'g' of exog has levels never seen in the fit: ['c']; known levels: ['a', 'b']
    """
    exog = as_rows(exog)
    missing = [v for v in variables if v not in exog.columns]
    if missing:
        raise ValueError(
            f"exog lacks the column(s) {missing} used by the formula {formula!r}; "
            f"it has {list(exog.columns)}"
        )
    check_finite(exog, variables)
    for v in numeric:
        if v in exog.columns and not pd.api.types.is_numeric_dtype(exog[v]):
            raise ValueError(
                f"column {v!r} of exog must be numeric, as in the fit; got dtype {exog[v].dtype}"
            )
    for v, known in (levels or {}).items():
        if v not in exog.columns:
            continue
        seen = np.array(exog[v].isin(known), dtype=bool)
        if not seen.all():
            new = pd.unique(exog[v][~seen]).tolist()
            raise ValueError(
                f"column {v!r} of exog has levels never seen in the fit: {new}; "
                f"known levels: {list(known)}"
            )
    return exog


def design_for(exog, design_info, exog_names, formula=None, columns=None):
    """The validated design matrix (m, k) of new rows, and their index.

    Parameters
    ----------
    exog : pandas.DataFrame, Series, dict or array_like
        With a ``design_info``: covariate rows (the columns the formula
        uses).  Without: the design columns ``exog_names`` (a DataFrame) or
        the design itself (an array, one row per prediction).
    design_info : patsy.DesignInfo or None
        The fitted design.
    exog_names : list of str
    formula : str, optional
    columns : iterable of str, optional
        The training trial table's columns (see :func:`design_variables`).

    Returns
    -------
    X : ndarray, shape (m, k)
    index : pandas.Index

    Examples
    --------
    >>> import patsy
    >>> info = patsy.dmatrix("~ C(g)", pd.DataFrame({"g": ["a", "b"]})).design_info
    >>> design_for(pd.DataFrame({"g": ["b"]}), info, info.column_names)[0]
    array([[1., 1.]])
    """
    if design_info is not None:
        exog = as_rows(exog)
        variables, levels, numeric = design_variables(design_info, columns)
        check_rows(exog, variables, levels, numeric, formula)
        try:
            (X,) = patsy.build_design_matrices(
                [design_info], patsy_frame(exog), NA_action=_LABELS_ARE_LABELS,
                return_type="dataframe"
            )
        except patsy.PatsyError as err:
            raise _translate_patsy(err, formula, "exog") from None
        except (TypeError, AttributeError, ValueError) as err:
            raise ValueError(
                f"cannot build the design for exog from formula {formula!r}: {err}"
            ) from None
        X = X.to_numpy(dtype=float)
        index = exog.index
    elif isinstance(exog, pd.DataFrame):
        missing = [c for c in exog_names if c not in exog.columns]
        if missing:
            raise ValueError(f"exog lacks the design column(s) {missing}")
        X = exog[exog_names].to_numpy(dtype=float)
        index = exog.index
    else:
        X = np.array(exog, dtype=float)
        if X.ndim == 1:
            X = X[None, :]
        index = pd.RangeIndex(X.shape[0])
    k = len(exog_names)
    if X.ndim != 2 or X.shape[1] != k:
        raise ValueError(f"exog must give {k} design columns {exog_names}; got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        rows = np.flatnonzero(~np.isfinite(X).all(axis=1))
        raise ValueError(f"exog has NaN or infinite values in rows {first_ids(index[rows])}")
    return X, index


# --------------------------------------------------------------------------
# Designs as plain column recipes (the saved TrajectoryModel)
# --------------------------------------------------------------------------
def _plain(value):
    return value.item() if isinstance(value, np.generic) else value


def design_spec(design_info, formula=None):
    """Describe a patsy design as plain, JSON-ready column recipes.

    Parameters
    ----------
    design_info : patsy.DesignInfo
        The design of a fitted model.
    formula : str, optional
        Recorded for the reader (default: ``design_info.describe()``).

    Returns
    -------
    dict
        ``formula``, ``column_names``, ``factors`` (per factor code: ``kind``
        ``"numerical"`` or ``"categorical"``, the data ``variable`` and, for
        categorical factors, the ``levels``) and ``columns``: per design
        column its ``name`` and ``factors``, a list of ``{"factor": code}``
        (numerical) or ``{"factor": code, "contrast": [...]}`` (categorical:
        the coding value of each level).  A column's value is the product of
        its factors' values; the intercept has no factors.

    Raises
    ------
    ValueError
        If a numerical factor is not a plain column (``np.log(age)``,
        ``center(age)``): put the transformed variable in the trial table.

    Examples
    --------
    >>> import patsy, pandas as pd
    >>> trials = pd.DataFrame({"task": ["a", "b"], "age": [30.0, 40.0]})
    >>> X = patsy.dmatrix("~ C(task) + age", trials)
    >>> spec = design_spec(X.design_info)
    >>> spec["columns"][1]
    {'name': 'C(task)[T.b]', 'factors': [{'factor': 'C(task)', 'contrast': [0.0, 1.0]}]}
    >>> design_matrix_from_spec(spec, pd.DataFrame({"task": ["b"], "age": [50.0]}))
    array([[ 1.,  1., 50.]])
    """
    factors = {}
    for factor, info in design_info.factor_infos.items():
        code = factor.code
        variables = formula_variables(code)
        if info.type == "numerical":
            if not code.isidentifier() or info.num_columns != 1:
                raise ValueError(
                    f"cannot describe the numerical factor {code!r} in plain JSON: only plain "
                    "columns are supported; add the transformed variable to the trial table"
                )
            factors[code] = {"kind": "numerical", "variable": code}
        else:
            if len(variables) != 1:
                raise ValueError(
                    f"cannot describe the categorical factor {code!r} in plain JSON: it must "
                    f"refer to exactly one column (it refers to {variables})"
                )
            factors[code] = {
                "kind": "categorical",
                "variable": variables[0],
                "levels": [_plain(c) for c in info.categories],
            }
    columns = []
    for subterms in design_info.term_codings.values():
        for sub in subterms:
            widths, parts = [], []
            for factor in sub.factors:
                if factor in sub.contrast_matrices:
                    mat = np.asarray(sub.contrast_matrices[factor].matrix, dtype=float)
                    widths.append(mat.shape[1])
                    parts.append((factor.code, mat))
                else:
                    widths.append(1)
                    parts.append((factor.code, None))
            # patsy's order: the left-most factor's columns vary fastest
            for combo in np.ndindex(*widths[::-1]) if widths else [()]:
                combo = combo[::-1]
                entry = []
                for (code, mat), j in zip(parts, combo):
                    item = {"factor": code}
                    if mat is not None:
                        item["contrast"] = mat[:, j].tolist()
                    entry.append(item)
                columns.append(entry)
    names = list(design_info.column_names)
    if len(columns) != len(names):  # pragma: no cover - guards the recipe above
        raise ValueError("internal error: design recipe does not match the design columns")
    return {
        "formula": formula if formula is not None else design_info.describe(),
        "column_names": names,
        "factors": factors,
        "columns": [{"name": n, "factors": c} for n, c in zip(names, columns)],
    }


def _spec_levels(spec):
    variables = sorted({f["variable"] for f in spec["factors"].values()})
    levels = {}
    for f in spec["factors"].values():
        if f["kind"] == "categorical":
            levels.setdefault(f["variable"], list(f["levels"]))
    return variables, levels


def design_matrix_from_spec(spec, exog):
    """Build the design matrix of new rows from a :func:`design_spec` dict.

    Parameters
    ----------
    spec : dict
        As returned by :func:`design_spec` (or read from a saved model).
    exog : pandas.DataFrame
        One row per prediction with the columns the design uses.

    Returns
    -------
    ndarray, shape (m, k)

    Examples
    --------
    >>> spec = {"formula": "~ 1", "column_names": ["Intercept"], "factors": {},
    ...         "columns": [{"name": "Intercept", "factors": []}]}
    >>> design_matrix_from_spec(spec, pd.DataFrame(index=range(2)))
    array([[1.],
           [1.]])
    """
    variables, levels = _spec_levels(spec)
    numeric = [f["variable"] for f in spec["factors"].values() if f["kind"] == "numerical"]
    exog = check_rows(exog, variables, levels, numeric, spec.get("formula", "the saved design"))
    values = {}
    for code, f in spec["factors"].items():
        col = exog[f["variable"]]
        if f["kind"] == "numerical":
            values[code] = col.to_numpy(dtype=float)
        else:
            values[code] = pd.Index(f["levels"]).get_indexer(col)
    X = np.ones((len(exog), len(spec["columns"])))
    for j, column in enumerate(spec["columns"]):
        for item in column["factors"]:
            v = values[item["factor"]]
            X[:, j] *= v if "contrast" not in item else np.asarray(item["contrast"])[v]
    return X


# --------------------------------------------------------------------------
# The hypotheses of a formula's terms (Wald and MANOVA tests, fixed and mixed)
# --------------------------------------------------------------------------
class MarginalityWarning(UserWarning):
    """A term is tested in a model that holds a higher-order term containing it,
    coded so that the test is of a conditional effect (treatment contrasts):
    use ``typ=2`` or sum-to-zero contrasts (``C(x, Sum)``) for ``typ=3``."""


def contains(big, small):
    """Whether the patsy term ``big`` contains ``small`` (its factors are a proper superset)."""
    return set(small.factors) < set(big.factors)


def zero_sum_factors(design_info):
    """Categorical factors whose reduced-rank codings all have zero column sums."""
    ok = {}
    for codings in design_info.term_codings.values():
        for sub in codings:
            for factor, cm in sub.contrast_matrices.items():
                m = np.asarray(cm.matrix, dtype=float)
                if m.shape[1] < m.shape[0]:  # reduced rank: a contrast, not indicators
                    ok[factor] = ok.get(factor, True) and bool(np.allclose(m.sum(axis=0), 0.0))
    return ok


def marginality_problems(design_info, names):
    """For each term of ``names``: the containing terms that make its test conditional.

    A main effect ``A`` in a model with ``A:B`` is the effect of ``A`` at
    ``B``'s reference level when ``B`` has treatment contrasts; with
    zero-sum contrasts (Sum, Helmert, Poly) it is averaged over ``B``'s
    levels (a Type III test).  Numeric covariates in the containing term are
    not checked (their main effect is at the value 0: centre them).
    """
    zero_sum = zero_sum_factors(design_info)
    infos = design_info.factor_infos
    terms = {t.name(): t for t in design_info.terms}
    out = {}
    for name in names:
        term = terms.get(name)
        if term is None or not term.factors:  # the intercept is no main effect
            continue
        bad = []
        for other in design_info.terms:
            if not contains(other, term):
                continue
            extra = set(other.factors) - set(term.factors)
            if any(infos[f].type == "categorical" and not zero_sum.get(f, True) for f in extra):
                bad.append(other.name())
        if bad:
            out[name] = bad
    return out

def term_hypotheses(design_info, exog_names, typ, metric, skip_intercept_test=False, warn=True,
                    stacklevel=4):
    """``[name, L]`` per formula term: the rows ``L`` (r, k) of the hypothesis ``L B = 0``.

    Parameters
    ----------
    design_info : patsy.DesignInfo or None
        None: one hypothesis per design column.
    exog_names : list of str
    typ : {None, 2, 3, "II", "III"}
        None and 3: the term's own coefficients (Type III, with the
        :class:`MarginalityWarning` when a term is contained in a
        higher-order term coded with treatment contrasts).  2: Type II, the
        term adjusted for every term that does not contain it (statsmodels'
        ``anova_lm(typ=2)``), as the rows of the term and of its containing
        terms orthogonal, in the metric ``metric`` (the coefficients'
        covariance up to a factor: ``(X'X)^{-1}`` for OLS), to the latter;
        no intercept test.
    metric : ndarray (k, k)
    skip_intercept_test, warn : bool
    stacklevel : int
        Of the warning (the user's call of the public test method).

    Returns
    -------
    list of [str, ndarray]
    """
    if typ not in (None, 2, 3, "II", "III"):
        raise ValueError(f"typ must be None, 2 or 3 (or 'II', 'III'); got {typ!r}")
    typ = {"II": 2, "III": 3}.get(typ, typ)
    k = len(exog_names)
    eye = np.eye(k)
    info = design_info
    if info is None:  # no terms: one test per design column
        hyps = [[name, eye[j:j + 1]] for j, name in enumerate(exog_names)]
        return [h for h in hyps if not (skip_intercept_test and h[0] == "Intercept")]
    slices = dict(info.term_name_slices)
    if typ != 2:
        if skip_intercept_test:
            slices.pop("Intercept", None)
        problems = marginality_problems(info, list(slices))
        if problems and warn:
            what = "; ".join(f"{t} (in {', '.join(c)})" for t, c in problems.items())
            warnings.warn(
                f"testing term(s) contained in higher-order terms coded with treatment "
                f"contrasts: {what}. Each such test is of the effect at the reference "
                "level of the other factors, not a main effect; use typ=2, or "
                "sum-to-zero contrasts (C(x, Sum)) for typ=3",
                MarginalityWarning, stacklevel=stacklevel,
            )
        return [[str(n), eye[sl, :]] for n, sl in slices.items()]
    V = metric
    terms = [t for t in info.terms if t.name() != "Intercept"]
    hyps = []
    for term in terms:
        rows = list(range(k))[info.slice(term)]
        cont = [j for other in info.terms if contains(other, term)
                for j in range(k)[info.slice(other)]]
        L1, L2 = eye[rows + cont], eye[cont]
        if cont:
            Q, _ = linalg.qr(L1 @ V @ L2.T)
            L = Q[:, -len(rows):].T @ L1
        else:
            L = L1
        hyps.append([term.name(), L])
    return hyps
