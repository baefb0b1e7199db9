"""Multivariate regression of Bezier control points on trial covariates.

Step 9 of the pipeline (Faraway & Choe 2009, section 3.4): every slerp
residual curve is compressed into the interior control points
``P_1 .. P_{d-1}`` of a Bezier curve fixed at the origin, the points are
flattened to one response row per trial (columns ``P1_x, P1_y, P1_z, P2_x,
...``) and regressed on a design built from the trial table,

.. math:: \\hat P_{m} = f(x_1, \\dots, x_p) + \\varepsilon, \\quad m = 1, \\dots, d - 1,

by multivariate least squares.  The fit is statsmodels' ``MultivariateLS``
(see :mod:`orientreg.compat`), so coefficients, standard errors and the MANOVA
tests are statsmodels' own.
"""

import io
import keyword
import tokenize

import numpy as np
import pandas as pd
import patsy

from orientreg import bezier
from orientreg.residuals import SlerpResiduals

__all__ = ["BezierRegression"]


def _names_in(codes):
    """Python identifiers used in formula factor codes (column candidates)."""
    names = set()
    for code in codes:
        try:
            for tok in tokenize.generate_tokens(io.StringIO(code).readline):
                if tok.type == tokenize.NAME and not keyword.iskeyword(tok.string):
                    names.add(tok.string)
        except (tokenize.TokenError, SyntaxError):  # patsy reports bad syntax itself
            pass
    return names


def _factor_codes(terms):
    return [f.code for term in terms for f in term.factors if hasattr(f, "code")]


def _check_columns(frame, columns, what):
    """ValueError for missing columns or NaN in the columns a formula uses."""
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ValueError(
            f"{what} lacks the column(s) {missing} used by the formula; "
            f"it has {list(frame.columns)}"
        )
    for c in columns:
        isna = pd.isna(frame[c]).to_numpy()
        if isna.any():
            ids = frame.index[isna][:10].tolist()
            raise ValueError(
                f"column {c!r} of {what} has missing values (rows {ids}); "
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


def _aliased_columns(X):
    """Positions of columns that are zero or linear combinations of earlier ones.

    Gram-Schmidt with reorthogonalisation, skipping dependent columns; a
    column is dependent when less than ``1e-9`` of its norm lies outside the
    span of the columns before it.  Loops over columns, not trials.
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


def _formula_design(formula, trials, what="data.trials", eval_env=0):
    """The design of a one-sided patsy formula over a trial table.

    The one place where formulas become design matrices (the regression
    models and :mod:`orientreg.diagnostics` use it), so that every formula
    fails the same way, with a ``ValueError`` naming the problem.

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
    >>> _formula_design("~ C(g)", pd.DataFrame({"g": ["a", "b", "a"]})).columns.tolist()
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
    used = sorted(_names_in(_factor_codes(desc.rhs_termlist)) & set(map(str, trials.columns)))
    _check_columns(trials, used, what)
    if not isinstance(eval_env, patsy.EvalEnvironment):
        eval_env = patsy.EvalEnvironment.capture(int(eval_env) + 1)
    try:
        return patsy.dmatrix(desc, trials, eval_env=eval_env, NA_action="raise",
                             return_type="dataframe")
    except patsy.PatsyError as err:
        raise _translate_patsy(err, formula, what) from None
    except SyntaxError as err:  # patsy hands factor text to Python's parser
        raise ValueError(
            f"formula {formula!r} is not valid: its terms are Python expressions "
            f"({err.msg}); quote a column name that is not a Python identifier "
            "(spaces, dashes, dots, a keyword, a leading digit) as Q(\"subject id\")"
        ) from None


def _check_design(X, exog_names, index):
    """ValueError unless the design ``X`` (n, p) is finite, named and of full rank.

    Parameters
    ----------
    X : ndarray, shape (n, p)
    exog_names : list of str
    index : pandas.Index
        Trial ids of the rows, for messages.

    Examples
    --------
    >>> _check_design(np.c_[np.ones(3), [1.0, 2, 3], [2.0, 4, 6]], ["a", "b", "c"], pd.RangeIndex(3))
    Traceback (most recent call last):
    ...
    ValueError: the design is rank deficient (rank 2 < 3 columns): aliased columns: ['c'] ...
    """
    if X.shape[1] == 0:
        raise ValueError("exog has no columns; use '~ 1' for the mean model")
    if not np.all(np.isfinite(X)):
        rows = np.flatnonzero(~np.isfinite(X).all(axis=1))
        raise ValueError(
            f"exog has NaN or infinite values in the rows of trials {index[rows[:10]].tolist()}"
        )
    if len(set(exog_names)) != len(exog_names):
        raise ValueError(f"exog column names are not unique: {exog_names}")
    aliased = _aliased_columns(X)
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


def _design_matrix(exog, index):
    """A validated design ``(X, names, design_info)`` with one row per trial of ``index``.

    ``exog`` is a DataFrame (its columns name the coefficients; a patsy
    DataFrame also brings its ``design_info``) or an array (columns ``x1, x2,
    ...``; a patsy DesignMatrix keeps its names).  See :func:`_check_design`.

    Examples
    --------
    >>> X, names, info = _design_matrix(np.c_[np.ones(3), [0.0, 1, 3]], pd.RangeIndex(3))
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
    _check_design(X, names, index)
    return X, names, design_info


def _subset(data, subset):
    """The trials of ``data`` selected by a boolean mask or by trial ids.

    :meth:`SlerpResiduals.select` does the selecting (and keeps whatever the
    container carries); this only words its errors for ``subset=``.
    """
    if subset is None:
        return data
    try:
        out = data.select(subset)
    except ValueError as err:
        raise ValueError(f"subset: {err}") from None
    if out.n_trials == 0:
        raise ValueError("subset selects no trials")
    return out


class _DesignModel:
    """Builds designs for new trials the way the fitted design was built.

    Shared by the regression models of the control points (this module's
    :class:`BezierRegression` and
    :class:`~orientreg.spherical.SphericalBezierRegression`), with the
    evaluation of control points in the model's basis.  A subclass sets
    ``design_info`` (patsy, or None), ``formula``, ``exog_names``,
    ``_trial_columns`` (the training trial table's column names), ``degree``,
    ``basis``, ``n_knots`` and ``_grid`` (the training curves' grid).
    """

    def evaluate(self, control_points, t=None):
        """Curves of control points in the model's basis.

        Parameters
        ----------
        control_points : array_like, shape (..., n_control, 3)
        t : array_like, shape (n,), optional
            Relative times; default the grid of the training curves.

        Returns
        -------
        ndarray, shape (..., n, 3)

        Examples
        --------
        >>> sr = SlerpResiduals(np.zeros((4, 5, 3)))
        >>> BezierRegression(sr, np.ones((4, 1))).evaluate([[1.0, 0.0, 0.0]], [0.5])
        array([[0.5, 0. , 0. ]])
        """
        t = self._grid if t is None else t
        return bezier.eval_curves(control_points, t, self.degree, self.basis, self.n_knots)

    def _design_for(self, exog):
        """Design matrix (m, n_exog) for new trials, validated; and their index."""
        if isinstance(exog, pd.Series):
            exog = exog.to_frame().T.infer_objects()
        elif isinstance(exog, dict):
            exog = pd.DataFrame(exog) if any(np.ndim(v) for v in exog.values()) else pd.DataFrame([exog])
        if self.design_info is not None:
            if not isinstance(exog, pd.DataFrame):
                raise ValueError(
                    "exog must be a DataFrame of trial covariates for a formula model; "
                    f"got {type(exog).__name__}"
                )
            codes = [f.code for f in self.design_info.factor_infos if hasattr(f, "code")]
            used = sorted(_names_in(codes) & self._trial_columns)
            _check_columns(exog, used, "exog")
            for factor, info in self.design_info.factor_infos.items():
                code = getattr(factor, "code", None)
                if (
                    info.type == "numerical"
                    and code in exog.columns
                    and not pd.api.types.is_numeric_dtype(exog[code])
                ):
                    raise ValueError(
                        f"column {code!r} of exog must be numeric, as in the fit; "
                        f"got dtype {exog[code].dtype}"
                    )
            try:
                (X,) = patsy.build_design_matrices(
                    [self.design_info], exog, NA_action="raise", return_type="dataframe"
                )
            except patsy.PatsyError as err:
                raise _translate_patsy(err, self.formula, "exog") from None
            except (TypeError, AttributeError, ValueError) as err:
                raise ValueError(
                    f"cannot build the design for exog from formula {self.formula!r}: {err}"
                ) from None
            X = X.to_numpy(dtype=float)
            index = exog.index
        elif isinstance(exog, pd.DataFrame):
            missing = [c for c in self.exog_names if c not in exog.columns]
            if missing:
                raise ValueError(f"exog lacks the design column(s) {missing}")
            X = exog[self.exog_names].to_numpy(dtype=float)
            index = exog.index
        else:
            X = np.array(exog, dtype=float)
            if X.ndim == 1:
                X = X[None, :]
            index = pd.RangeIndex(X.shape[0])
        k = len(self.exog_names)
        if X.ndim != 2 or X.shape[1] != k:
            raise ValueError(f"exog must give {k} design columns {self.exog_names}; got shape {X.shape}")
        if not np.all(np.isfinite(X)):
            rows = np.flatnonzero(~np.isfinite(X).all(axis=1))
            raise ValueError(f"exog has NaN or infinite values in rows {index[rows[:10]].tolist()}")
        return X, index


class BezierRegression(_DesignModel):
    """Multivariate least-squares regression of Bezier control points.

    Parameters
    ----------
    residuals : SlerpResiduals
        Slerp-residual curves in the tangent space; one trial per row of
        ``residuals.trials``.
    exog : array_like or pandas.DataFrame, shape (n_trials, k)
        Design matrix, rows in the order of the trials.  DataFrame columns name
        the coefficients (otherwise ``x1, x2, ...``); a DataFrame from
        ``patsy.dmatrix(..., return_type="dataframe")`` also brings its
        ``design_info``, which enables prediction from covariates and one
        MANOVA test per formula term.  No intercept is added.
    degree : int, default 2
        Degree ``d >= 2`` of the curves: ``d - 1`` interior control points.
    basis : {"bezier", "bspline"}, default "bezier"
        Curve basis; see :func:`orientreg.bezier.design_matrix`.
    n_knots : int, optional
        Interior knots of the B-spline basis.

    Attributes
    ----------
    data : SlerpResiduals
        The trials used in the fit.
    endog : pandas.DataFrame, shape (n_trials, 3 k)
        Flattened control points, columns ``P1_x, P1_y, P1_z, P2_x, ...``.
    exog : pandas.DataFrame, shape (n_trials, n_exog)
    control_points : ndarray, shape (n_trials, k, 3)
    endog_names, exog_names : list of str
    design_info : patsy.DesignInfo or None
    formula : str or None
    degree, basis, n_knots, nobs, n_control

    Notes
    -----
    The response is ``bezier.fit_bezier(residuals.tangent, degree)``: the
    least-squares interior control points with ``P_0 = P_d = 0``.

    A rank-deficient design (for example a subject-by-task interaction with
    empty cells) raises a ``ValueError`` naming the aliased columns: the fit
    is never done with a pseudo-inverse.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> trials = pd.DataFrame({"task": ["a", "b"] * 10})
    >>> sr = SlerpResiduals(rng.normal(scale=0.1, size=(20, 11, 3)), trials=trials)
    >>> mod = BezierRegression.from_formula("~ C(task)", sr, degree=2)
    >>> mod.exog_names
    ['Intercept', 'C(task)[T.b]']
    >>> mod.endog_names
    ['P1_x', 'P1_y', 'P1_z']
    >>> res = mod.fit()
    >>> res.params.shape
    (2, 3)
    """

    def __init__(self, residuals, exog, degree=2, basis="bezier", n_knots=None):
        if not isinstance(residuals, SlerpResiduals):
            raise ValueError(
                f"residuals must be a SlerpResiduals; got {type(residuals).__name__}"
            )
        if basis not in bezier.BASES:
            raise ValueError(f"basis must be one of {bezier.BASES}; got {basis!r}")
        low = 2 if basis == "bezier" else 1
        bezier._integer(degree, "degree", low,
                        f" for basis={basis!r} (a Bezier curve of degree 1 has no control "
                        "points to regress: it is the slerp itself)")
        k = bezier.n_control_points(degree, basis, n_knots)
        if k == 0:
            raise ValueError(f"basis={basis!r}, degree {degree}, n_knots={n_knots} has no control points")
        n = residuals.n_trials
        X, exog_names, design_info = _design_matrix(exog, residuals.trials.index)

        P = bezier.fit_curves(residuals.tangent, degree, t=residuals.t, basis=basis,
                              n_knots=n_knots)
        self.data = residuals
        self.degree = int(degree)
        self.basis = basis
        # the knots in use (bezier.DEFAULT_N_KNOTS when not given), None for Bezier
        self.n_knots = bezier._basis(basis, n_knots)[1] if basis == "bspline" else None
        self.design_info = design_info
        self.formula = None
        self.control_points = P
        self.n_control = P.shape[1]
        self.endog_names = bezier.control_point_names(self.n_control)
        self.exog_names = exog_names
        index = residuals.trials.index
        self.endog = pd.DataFrame(P.reshape(n, -1), index=index, columns=self.endog_names)
        self.exog = pd.DataFrame(X, index=index, columns=exog_names)
        self.nobs = n
        self._trial_columns = set(map(str, residuals.trials.columns))
        self._grid = residuals.t

    @classmethod
    def from_formula(cls, formula, data, degree=2, subset=None, basis="bezier", n_knots=None):
        """Build the model from a one-sided formula over the trial table.

        Parameters
        ----------
        formula : str
            Right-hand side only, e.g. ``"~ C(pod) * C(block) + height"``,
            evaluated by patsy on ``data.trials`` (names from the caller's
            namespace, such as ``np``, can be used).
        data : SlerpResiduals
        degree : int, default 2
        subset : array_like of bool or of trial ids, optional
            Trials to use; factor levels are those present in the subset
            (unless the column is a pandas Categorical).
        basis : {"bezier", "bspline"}, default "bezier"
        n_knots : int, optional
            Interior knots of the B-spline basis.

        Returns
        -------
        BezierRegression

        Raises
        ------
        ValueError
            A left-hand side in the formula, unknown or missing columns,
            missing values in the columns used, a rank-deficient design.

        Examples
        --------
        >>> trials = pd.DataFrame({"h": np.linspace(1.5, 1.9, 12)})
        >>> sr = SlerpResiduals(np.zeros((12, 5, 3)), trials=trials)
        >>> BezierRegression.from_formula("~ h", sr, degree=3).exog_names
        ['Intercept', 'h']
        """
        if not isinstance(data, SlerpResiduals):
            raise ValueError(f"data must be a SlerpResiduals; got {type(data).__name__}")
        data = _subset(data, subset)
        X = _formula_design(formula, data.trials, "data.trials", patsy.EvalEnvironment.capture(1))
        mod = cls(data, X, degree=degree, basis=basis, n_knots=n_knots)
        mod.formula = formula
        return mod

    def basis_matrix(self, t):
        """The model's interior basis functions at relative times ``t``.

        Parameters
        ----------
        t : array_like, shape (n,)
            Relative times in ``[0, 1]``.

        Returns
        -------
        ndarray, shape (n, n_control)
            :func:`orientreg.bezier.design_matrix` with the model's degree and basis.

        Examples
        --------
        >>> sr = SlerpResiduals(np.zeros((4, 5, 3)))
        >>> BezierRegression(sr, np.ones((4, 1)), degree=3).basis_matrix([0.5]).round(3)
        array([[0.375, 0.375]])
        """
        return bezier.design_matrix(np.asarray(t, dtype=float), self.degree, self.basis, self.n_knots)

    def fit(self):
        """Fit by multivariate least squares (statsmodels ``MultivariateLS``).

        Returns
        -------
        BezierRegressionResults

        Examples
        --------
        >>> sr = SlerpResiduals(np.zeros((4, 5, 3)))
        >>> BezierRegression(sr, np.ones((4, 1))).fit().df_resid
        3
        """
        from orientreg import compat
        from orientreg.results import BezierRegressionResults

        try:
            sm = compat.fit_multivariate_ls(self.endog, self.exog)
        except ValueError as err:  # statsmodels' absolute singular-value check
            raise ValueError(
                f"statsmodels could not fit the design {self.exog_names}: {err} "
                "(a column with a tiny scale? rescale it)"
            ) from None
        return BezierRegressionResults(self, sm)

    def __repr__(self):
        what = self.formula if self.formula is not None else f"{len(self.exog_names)} columns"
        return (
            f"<BezierRegression: {what}, degree={self.degree}, basis={self.basis!r}, "
            f"{self.nobs} trials>"
        )
