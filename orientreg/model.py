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

import numpy as np
import pandas as pd
import patsy

from orientreg import bezier, compat
from orientreg._validation import check_basis, integer
from orientreg._base import DesignModel, select_subset
from orientreg._design import exog_design, formula_design
from orientreg._groups import cluster_codes
from orientreg.residuals import SlerpResiduals
from orientreg.results import BezierRegressionResults

__all__ = ["BezierRegression"]


class BezierRegression(DesignModel):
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
        self._set_design(residuals, exog, degree, basis, n_knots)
        P = bezier.fit_curves(residuals.tangent, degree, t=residuals.t, basis=basis,
                              n_knots=n_knots)
        self.control_points = P
        self.endog = pd.DataFrame(P.reshape(self.nobs, -1), index=residuals.trials.index,
                                  columns=self.endog_names)

    @classmethod
    def from_design(cls, data, exog, degree=2, basis="bezier", n_knots=None, formula=None):
        """The model's design without responses, for a fit from sufficient statistics.

        The path of :meth:`orientreg.dask.DaskTrajectorySet.fit` and
        :meth:`~orientreg.dask.DaskTrajectorySet.fit_mixed`
        (:meth:`orientreg.mixed.MixedBezierRegression.from_moments`): the
        curves stay on the cluster, so ``endog`` and ``control_points`` are
        None.

        Parameters
        ----------
        data : object
            Has ``trials`` (the trial table, one row per trial) and ``t``
            (the grid of the residual curves), as a SlerpResiduals has.
        exog, degree, basis, n_knots
            As :class:`BezierRegression`.
        formula : str, optional
            The formula ``exog`` was built from.

        Returns
        -------
        BezierRegression

        Examples
        --------
        >>> sr = SlerpResiduals(np.zeros((4, 5, 3)))
        >>> mod = BezierRegression.from_design(sr, np.ones((4, 1)), degree=3)
        >>> mod.endog is None, mod.endog_names
        (True, ['P1_x', 'P1_y', 'P1_z', 'P2_x', 'P2_y', 'P2_z'])
        """
        self = cls.__new__(cls)
        self._set_design(data, exog, degree, basis, n_knots)
        self.formula = formula
        self.endog = self.control_points = None
        return self

    def _set_design(self, data, exog, degree, basis, n_knots):
        basis, knots_in_use = check_basis(basis, n_knots)
        low = 2 if basis == "bezier" else 1
        integer(degree, "degree", low,
                why=f" for basis={basis!r} (a Bezier curve of degree 1 has no control "
                "points to regress: it is the slerp itself)")
        k = bezier.n_control_points(degree, basis, n_knots)
        if k == 0:
            raise ValueError(f"basis={basis!r}, degree {degree}, n_knots={n_knots} has no control points")
        index = data.trials.index
        X, exog_names, design_info = exog_design(exog, index)
        self.data = data
        self.degree = int(degree)
        self.basis = basis
        # the knots in use (bezier.DEFAULT_N_KNOTS when not given), None for Bezier
        self.n_knots = knots_in_use if basis == "bspline" else None
        self.design_info = design_info
        self.formula = None
        self.n_control = k
        self.endog_names = bezier.control_point_names(k)
        self.exog_names = exog_names
        self.exog = pd.DataFrame(X, index=index, columns=exog_names)
        self.nobs = len(X)
        self._trial_columns = set(map(str, data.trials.columns))
        self._grid = data.t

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
        data = select_subset(data, subset)
        X = formula_design(formula, data.trials, "data.trials", patsy.EvalEnvironment.capture(1))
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

    def fit(self, cov_type="nonrobust", cov_kwds=None):
        """Fit by multivariate least squares (statsmodels ``MultivariateLS``).

        Parameters
        ----------
        cov_type : {"nonrobust", "cluster", "cluster-crv3", "cluster-cr2", "HC0", "HC1", "HC2", "HC3"}, default "nonrobust"
            Covariance of the coefficients, statsmodels' names.  "nonrobust"
            treats the trials as independent with one residual covariance
            (the paper's fit).  "cluster" (CRV1) allows any correlation among
            the trials of a group (a person, a person's task) and between the
            coordinates: use it when trials are nested in people.
            "cluster-crv3" is the leave-one-cluster-out jackknife (one-way
            only), more reliable with few clusters.  "cluster-cr2" is the
            bias-reduced CR2 covariance (Bell and McCaffrey 2002; one-way),
            with which :meth:`~BezierRegressionResults.wald_test_terms` uses
            the approximate Hotelling T2 test of Pustejovsky and Tipton
            (2018, "HTZ", estimated denominator df), as R's clubSandwich:
            the choice with few clusters (null rates by number of people in
            the docs' mixed-model page).  "HC*" are
            heteroscedasticity-robust (still independent trials).
        cov_kwds : dict, optional
            For "cluster": ``groups``, one or two trial-table column names
            (``"subject"``, ``["subject", "task"]``) or arrays with one label
            per trial (two-way clustering for two); ``use_correction``
            (default True: statsmodels' small-sample factor
            ``G / (G - 1) (n - 1) / (n - k)``); ``df_correction`` (default
            True: t and F tests with ``G - 1`` denominator degrees of
            freedom, ``G`` the number of groups, the smaller of the two for
            two-way).  "cluster-crv3": ``groups`` (one), ``use_correction``
            (default True: the factor ``(G - 1) / G``), ``df_correction``.
            "cluster-cr2": ``groups`` (one), ``df_correction`` (of the t
            tests; the term tests have the HTZ df).  For "HC1": ``use_correction``.

        Returns
        -------
        BezierRegressionResults
            Coefficients are the same for every ``cov_type``; ``bse``,
            ``tvalues``, ``pvalues``, ``conf_int()``, ``cov_params()``,
            ``wald_test_terms()`` and the summary use the chosen covariance.
            :meth:`~BezierRegressionResults.mv_test` (MANOVA) always assumes
            independent trials.

        Examples
        --------
        >>> sr = SlerpResiduals(np.zeros((4, 5, 3)))
        >>> BezierRegression(sr, np.ones((4, 1))).fit().df_resid
        3
        >>> rng = np.random.default_rng(0)
        >>> trials = pd.DataFrame({"subject": np.repeat(["a", "b", "c", "d"], 3)})
        >>> sr = SlerpResiduals(rng.normal(size=(12, 5, 3)), trials=trials)
        >>> res = BezierRegression.from_formula("~ 1", sr).fit(
        ...     cov_type="cluster", cov_kwds={"groups": "subject"})
        >>> res.cov_type, res.n_groups, res.df_resid_inference
        ('cluster', (4,), 3)
        """
        try:
            sm = compat.fit_multivariate_ls(self.endog, self.exog)
        except ValueError as err:  # statsmodels' absolute singular-value check
            raise ValueError(
                f"statsmodels could not fit the design {self.exog_names}: {err} "
                "(a column with a tiny scale? rescale it)"
            ) from None
        res = BezierRegressionResults(self, sm)
        if cov_type != "nonrobust" or cov_kwds:
            res._use_robust_cov(*self._robust_options(cov_type, cov_kwds))
        return res

    def _robust_options(self, cov_type, cov_kwds):
        """Validated ``(cov_type, groups, use_correction, df_correction)`` for :meth:`fit`."""
        types_ = ("nonrobust",) + compat.ROBUST_COV_TYPES
        if cov_type not in types_:
            raise ValueError(f"cov_type must be one of {types_}; got {cov_type!r}")
        kw = dict(cov_kwds or {})
        clu = {"groups", "use_correction", "df_correction"}
        allowed = {"cluster": clu, "cluster-crv3": clu, "cluster-cr2": {"groups", "df_correction"},
                   "HC1": {"use_correction"}}.get(cov_type, set())
        unknown = sorted(set(kw) - allowed)
        if unknown:
            raise ValueError(
                f"cov_kwds {unknown} are not used by cov_type={cov_type!r}"
                + (f"; it takes {sorted(allowed)}" if allowed else "; it takes none")
            )
        groups = None
        if cov_type.startswith("cluster"):
            if "groups" not in kw:
                raise ValueError(
                    f"cov_type={cov_type!r} needs cov_kwds={{'groups': ...}}: one or two "
                    "trial-table columns (e.g. 'subject' or ['subject', 'task']) or arrays"
                )
            groups = cluster_codes(kw["groups"], self.data.trials)
            if cov_type in ("cluster-crv3", "cluster-cr2") and len(groups) != 1:
                raise ValueError(f"cov_type={cov_type!r} is one-way: give one grouping")
        return (cov_type, groups, bool(kw.get("use_correction", True)),
                bool(kw.get("df_correction", True)))

    def __repr__(self):
        what = self.formula if self.formula is not None else f"{len(self.exog_names)} columns"
        return (
            f"<BezierRegression: {what}, degree={self.degree}, basis={self.basis!r}, "
            f"{self.nobs} trials>"
        )
