"""Multivariate mixed model of the Bezier control points: random person effects.

Trials are nested in people and, within a person, in person-by-task cells
with replicates.  :class:`MixedBezierRegression` models the flattened control
points ``y`` (a p-vector, ``p = 3 (d - 1)``, columns ``P1_x, P1_y, ...`` as in
:class:`~orientreg.model.BezierRegression`) of trial ``j`` in cell ``c`` of
group ``i`` (two nested grouping terms, e.g. ``["subject", "subject:task"]``)
as

.. math:: y_{icj} = B' x_{icj} + u_i + v_{ic} + e_{icj}, \\quad
          u_i \\sim N(0, \\Sigma_1), \\; v_{ic} \\sim N(0, \\Sigma_2), \\;
          e_{icj} \\sim N(0, \\Sigma_e),

with unstructured ``p x p`` covariances (one grouping term: no ``v``).

Everything is computed from sufficient statistics: within-cell cross
products, and cell means grouped by cell size (the covariance of a cell mean,
``D_s = Sigma_2 + Sigma_e / s``, depends on the cell only through its size
``s``), summed per group.  The group-level inverse uses Woodbury's identity
batched over groups, so one evaluation of the (RE)ML criterion and its
gradient costs a few stacked ``p x p`` solves per group and two products of
the size of the fixed-effects information; no loop over trials or levels.
"""

import warnings

import numpy as np
import pandas as pd
import patsy
from scipy import stats

from orientreg import _reml
from orientreg import _synthesis as synth
from orientreg import bands as _bands
from orientreg import compat
from orientreg._display import FrameDisplay, SummaryDisplay
from orientreg._groups import grouping, nested_columns
from orientreg._ragged import layout
from orientreg._validation import first_ids, integer, work
from orientreg._checking import checked
from orientreg._base import (ControlPointResults, DesignModel, TrajectoryPrediction, check_n_frames,
                             select_subset, summary_header)
from orientreg.contrast import results_contrast_curve
from orientreg.model import BezierRegression
from orientreg.residuals import SlerpResiduals
from orientreg._design import MarginalityWarning, formula_design, term_hypotheses
from orientreg.results import wald_f

__all__ = ["MixedBezierRegression", "MixedBezierRegressionResults", "MixedSpec"]

# ---------------------------------------------------------------------- model
class MixedBezierRegression(DesignModel):
    """Multivariate linear mixed model of Bezier control points (random person effects).

    Parameters
    ----------
    residuals : SlerpResiduals
        Slerp-residual curves; one trial per row of ``residuals.trials``.
    exog : array_like or pandas.DataFrame, shape (n_trials, k)
        Fixed-effects design, as for :class:`~orientreg.model.BezierRegression`.
    groups : str or list of str
        One or two grouping terms, columns of ``residuals.trials`` or ``a:b``
        interactions, the second nested in the first, e.g.
        ``["subject", "subject:task"]``.  Every level of a term gets a random
        p-vector with an unstructured ``p x p`` covariance.
    degree, basis, n_knots
        As :class:`~orientreg.model.BezierRegression`.

    Attributes
    ----------
    endog, exog, control_points, endog_names, exog_names, design_info, formula,
    degree, basis, n_knots, nobs, n_control, data
        As :class:`~orientreg.model.BezierRegression`.
    groups : list of str
        The grouping terms.
    group_codes : list of ndarray
        Integer level (sorted labels) of every trial, per term.
    group_levels : list of pandas.Index
        The level labels per term.
    n_groups : list of int

    Notes
    -----
    The model of trial ``j`` in cell ``c`` of group ``i`` is
    ``y_icj = B' x_icj + u_i + v_ic + e_icj`` (see :mod:`orientreg.mixed`).
    Crossed grouping terms (a task effect shared across people) are not
    supported: a second term must be nested in the first.

    Examples
    --------
    >>> sr = _example_data()
    >>> mod = MixedBezierRegression.from_formula("~ C(task)", sr, groups=["subject", "subject:task"])
    >>> mod.n_groups
    [8, 24]
    >>> res = mod.fit()
    >>> res.converged
    True
    >>> list(res.cov_re)
    ['subject', 'subject:task']
    """

    _moments = None  # the moments path (from_moments): no per-trial responses
    _results_class = None  # set by from_response, from_moments

    def __init__(self, residuals, exog, groups, degree=2, basis="bezier", n_knots=None):
        fixed = BezierRegression(residuals, exog, degree=degree, basis=basis, n_knots=n_knots)
        self._set_design(fixed, groups)
        self._set_response(self.endog)

    @classmethod
    def from_response(cls, design, groups, endog, results_class=None):
        """The mixed model of another per-trial response on a model's design and grouping.

        Parameters
        ----------
        design : BezierRegression
            Gives the trial table, the fixed-effects design and the grid.
        groups : str or list of str
            Grouping terms, as for :class:`MixedBezierRegression`.
        endog : pandas.DataFrame (n_trials, q)
            The response of every trial of ``design``, in its order; its
            columns name the response (e.g. control points, speed parameters
            and log duration: :func:`orientreg.joint.joint_person_covs`).
        results_class : callable, optional
            Called as ``results_class(model, extra, llf, reml, info)`` by
            :meth:`fit` (the arguments of :class:`MixedBezierRegressionResults`,
            the default, which needs control points as the response):
            ``extra`` holds the estimates ``B`` (k, q), ``Su``, ``Sv``,
            ``Se`` and ``Ainv`` (see :func:`orientreg._reml.fit`).

        Returns
        -------
        MixedBezierRegression

        Examples
        --------
        >>> base = MixedBezierRegression.from_formula("~ 1", _example_data(), groups="subject")
        >>> Y = base.endog.iloc[:, :2] * 10
        >>> mod = MixedBezierRegression.from_response(base, "subject", Y)
        >>> mod.k_endog, mod.endog_names
        (2, ['P1_x', 'P1_y'])
        """
        self = cls.__new__(cls)
        self._set_design(design, groups)
        self.endog_names = [str(c) for c in endog.columns]
        self._set_response(endog)
        self._results_class = results_class
        return self

    @classmethod
    def from_moments(cls, design, groups, cell_moments, results_class=None):
        """The model from per-cell sums of the control points: no per-trial responses.

        The path of :meth:`orientreg.dask.DaskTrajectorySet.fit_mixed`.

        Parameters
        ----------
        design : BezierRegression
            The design only: its ``data`` has the trial table and the grid;
            ``endog`` and ``control_points`` may be None.
        groups : str or list of str
            Grouping terms, checked before ``cell_moments`` is called.
        cell_moments : callable
            ``cell_moments(cell, n_cell, Xw)`` with the cell of every trial
            (codes of the last grouping term; the trials themselves for one
            term), the number of cells and the within-cell deviations ``Xw``
            (n_trials, k) of the design returns ``(ysum, Wxy, Wyy,
            alpha_mean)``: the sums of the control points ``Y`` in every cell
            (n_cell, p), ``Xw' Y``, ``sum_c (Y_c - ybar_c)' (Y_c - ybar_c)``
            (see :meth:`orientreg._reml.Stats.from_cell_sums`) and the mean
            speed profile on the grid.
        results_class : class, optional
            A :class:`MixedBezierRegressionResults` subclass; :meth:`fit`
            returns ``results_class._from_moments(...)``.

        Returns
        -------
        MixedBezierRegression

        Examples
        --------
        >>> mem = MixedBezierRegression.from_formula("~ C(task)", _example_data(), groups="subject")
        >>> Y = mem.endog.to_numpy()
        >>> def cell_moments(cell, n_cell, Xw):  # the cells are the trials here
        ...     return Y, Xw.T @ Y, np.zeros((Y.shape[1],) * 2), mem.data.t  # speed: uniform
        >>> mod = MixedBezierRegression.from_moments(mem, "subject", cell_moments)
        >>> bool(abs(mod.fit().llf - mem.fit().llf) < 1e-8)
        True
        """
        self = cls.__new__(cls)
        self._set_design(design, groups)
        top, cell, n_top, n_cell = self._cells()
        X = self.exog.to_numpy()
        _, _, Xw = _reml.Stats.within_design(X, cell, n_cell)
        ysum, Wxy, Wyy, alpha_mean = cell_moments(cell, n_cell, Xw)
        self._stats = _reml.Stats.from_cell_sums(X, top, cell, n_top, n_cell, ysum, Wxy, Wyy)
        self.k_exog = len(self.exog_names)
        self.k_endog = len(self.endog_names)
        self._moments = dict(alpha_mean=np.asarray(alpha_mean, dtype=float))
        self._results_class = results_class or MixedBezierRegressionResults
        return self

    def _set_response(self, endog):
        Y = endog.to_numpy(dtype=float)
        X = self.exog.to_numpy()
        self.endog = endog
        self._stats = _reml.Stats(Y, X, *self._cells())
        self.k_exog = X.shape[1]
        self.k_endog = Y.shape[1]

    def _cells(self):
        """(group codes, cell codes, number of groups, number of cells); with one
        grouping term the cells are the trials."""
        two = len(self.groups) == 2
        cell = self.group_codes[1] if two else np.arange(self.nobs)
        n_cell = self.n_groups[1] if two else self.nobs
        return self.group_codes[0], cell, self.n_groups[0], n_cell

    def _set_design(self, fixed, groups):
        for name in ("data", "degree", "basis", "n_knots", "design_info", "formula",
                     "control_points", "n_control", "endog_names", "exog_names", "endog",
                     "exog", "nobs", "_trial_columns", "_grid"):
            setattr(self, name, getattr(fixed, name))
        self._fixed = fixed
        trials = fixed.data.trials
        grp = grouping(trials, groups)
        groups, cols, codes, levels = grp.terms, grp.columns, grp.codes, grp.levels
        for g, lv in zip(groups, levels):
            if len(lv) < 2:
                raise ValueError(
                    f"grouping term {g!r} has one level only ({lv[0]!r}) in rows "
                    f"{first_ids(trials.index)}...; a random effect needs at least two levels"
                )
        if len(groups) == 2:
            if len(levels[1]) == len(levels[0]):
                raise ValueError(
                    f"every level of {groups[0]!r} holds a single level of {groups[1]!r}: "
                    "the two covariances cannot be told apart; drop one term"
                )
            if len(levels[1]) == self.nobs:
                raise ValueError(
                    f"every level of {groups[1]!r} holds one trial: its covariance cannot "
                    "be told apart from the residual one; drop that term"
                )
        elif len(levels[0]) == self.nobs:
            raise ValueError(
                f"every level of {groups[0]!r} holds one trial: its covariance cannot be "
                "told apart from the residual one"
            )
        self.groups = groups
        self._group_cols = cols
        self.group_codes = codes
        self.group_levels = levels
        self.n_groups = [len(lv) for lv in levels]

    @classmethod
    def from_formula(cls, formula, data, groups, degree=2, subset=None, basis="bezier",
                     n_knots=None):
        """Build the model from a one-sided formula over the trial table.

        Parameters
        ----------
        formula : str
            Fixed effects, right-hand side only, e.g. ``"~ C(task) + height"``.
        data : SlerpResiduals
        groups : str or list of str
            Grouping terms, e.g. ``["subject", "subject:task"]``.
        degree, subset, basis, n_knots
            As :meth:`BezierRegression.from_formula`.

        Returns
        -------
        MixedBezierRegression

        Examples
        --------
        >>> MixedBezierRegression.from_formula("~ 1", _example_data(), groups="subject").groups
        ['subject']
        """
        if not isinstance(data, SlerpResiduals):
            raise ValueError(f"data must be a SlerpResiduals; got {type(data).__name__}")
        data = select_subset(data, subset)
        X = formula_design(formula, data.trials, "data.trials", patsy.EvalEnvironment.capture(1))
        mod = cls(data, X, groups, degree=degree, basis=basis, n_knots=n_knots)
        mod.formula = formula
        return mod

    basis_matrix = BezierRegression.basis_matrix

    # ------------------------------------------------------------------ criterion
    def loglike(self, cov_re, cov_resid, reml=True):
        """The (RE)ML log-likelihood at given covariances, profiled over ``B``.

        Parameters
        ----------
        cov_re : sequence of array_like (p, p)
            One covariance per grouping term, in the order of :attr:`groups`
            (positive semi-definite).
        cov_resid : array_like (p, p)
            Residual covariance (positive definite).
        reml : bool, default True

        Returns
        -------
        float
            The log-likelihood with ``B`` at its GLS estimate; for REML, the
            restricted log-likelihood
            ``-0.5 [(n p - k p) log 2 pi + log|V| + log|X'V^-1 X| + r'V^-1 r]``
            (statsmodels ``MixedLM``'s convention).

        Examples
        --------
        >>> res = MixedBezierRegression.from_formula("~ 1", _example_data(), groups="subject").fit()
        >>> bool(abs(res.model.loglike([res.cov_re["subject"]], res.cov_resid) - res.llf) < 1e-8)
        True
        """
        if len(cov_re) != len(self.groups):
            raise ValueError(f"cov_re needs {len(self.groups)} covariances, one per grouping term")
        params = _reml.CovParams.from_covs(cov_re, cov_resid, [f"cov_re[{g!r}]" for g in self.groups])
        llf, _, _ = _reml.criterion(self._stats, *params.factors, reml, grad=False)
        return float(llf)

    def _start_params(self):
        """Moment starting values (:func:`orientreg._reml.moment_start`)."""
        Y = None if self._moments is not None else self.endog.to_numpy()
        return _reml.moment_start(self._stats, self.exog.to_numpy(), Y, len(self.groups),
                                  self.endog_names)

    def _start(self):
        """The moment starting factors ``(Lu, Lv, Le)``."""
        return self._start_params().factors

    def _results(self, extra, llf, reml, info):
        if self._moments is not None:
            return self._results_class._from_moments(self, extra, llf, reml, info,
                                                     self._moments["alpha_mean"])
        return (self._results_class or MixedBezierRegressionResults)(self, extra, llf, reml, info)

    def fit(self, reml=True, maxiter=2000, em_iter=0, gtol=1e-6, tol_grad=1e-4, start=None,
            disp=False, score_iter=50):
        """Fit by REML (default) or ML.

        Parameters
        ----------
        reml : bool, default True
            Restricted maximum likelihood; ``False`` for ML.
        maxiter : int, default 2000
            Iterations in all (Newton-type steps, then BFGS).
        em_iter : int, default 0
            EM iterations from the moment starting values before the Newton
            steps (not needed with them; kept for difficult starts).
        gtol : float, default 1e-6
            Stopping tolerance of BFGS on the scaled gradient (see Notes).
        tol_grad : float, default 1e-4
            Convergence criterion (see Notes).
        start : tuple (cov_re list, cov_resid), optional
            Starting covariances instead of the moment ones.
        disp : bool, default False
            Print the optimiser's messages.
        score_iter : int, default 50
            Most Newton-type (Fisher scoring) steps before BFGS takes over.

        Returns
        -------
        MixedBezierRegressionResults

        Notes
        -----
        The criterion is the (restricted) log-likelihood profiled over the
        fixed effects (``B`` is the GLS estimate given the covariances).  It
        is maximised over the lower Cholesky factors ``theta`` of the
        covariances (so that semi-definite covariances on the boundary are
        reachable): first up to ``em_iter`` EM steps from moment starting
        values (each ``Sigma <- Sigma + (2 / n) Sigma G Sigma``, ``G`` the
        gradient in ``Sigma``, ``n`` the number of levels, or of trials for
        the residual; they stop early when the relative change in the
        criterion is below ``1e-10``), then Newton-type steps on ``theta``:
        the analytic gradient, and as Hessian the expected ML information of
        the covariances (``0.5 tr(V^-1 dV V^-1 dV)``, from the same
        per-(group, cell size) blocks as the criterion) carried to ``theta``
        through the Jacobian of ``Sigma = L L'``, plus the exact second
        derivative of that map (which makes a singular component converge
        fast), eigenvalues made positive, each step at most half a starting
        standard deviation per parameter and halved until the criterion
        increases; they stop when the convergence figure below is under
        ``0.01 tol_grad sqrt(n_trials)`` (or under ``tol_grad sqrt(n_trials)``
        with the criterion no longer changing).  Should they stop short
        (at most ``score_iter`` steps), BFGS with the analytic gradient
        continues, on ``theta`` divided by the starting standard deviations,
        until the largest component of that scaled gradient is below ``gtol``
        (up to two restarts).  The fit is *converged* when the largest
        ``|dl/dtheta_j| max(|theta_j|, 1e-3 sd_j)`` (the first-order change
        of the criterion for a 100% change of a parameter) is below
        ``tol_grad * sqrt(n_trials)``, i.e. about ``tol_grad`` times the
        change over one standard error; otherwise a statsmodels
        ``ConvergenceWarning`` gives the figures.

        Examples
        --------
        >>> mod = MixedBezierRegression.from_formula("~ C(task)", _example_data(), groups="subject")
        >>> res_ml = mod.fit(reml=False)
        >>> res_ml.method
        'ML'
        """
        if start is None:
            params = self._start_params()
        else:
            cov_re, cov_resid = start
            params = _reml.CovParams.from_covs(cov_re, cov_resid, ["start"] * len(cov_re))
        llf, extra, info = _reml.fit(self._stats, params, reml=reml, maxiter=maxiter,
                                     em_iter=em_iter, gtol=gtol, tol_grad=tol_grad, disp=disp,
                                     score_iter=score_iter)
        return self._results(extra, llf, reml, info)

    def __repr__(self):
        what = self.formula if self.formula is not None else f"{len(self.exog_names)} columns"
        return (f"<MixedBezierRegression: {what}, groups={self.groups}, degree={self.degree}, "
                f"basis={self.basis!r}, {self.nobs} trials>")


def _example_data(seed=0):
    """A small nested study for the examples: 8 subjects x 3 tasks x 3 replicates."""
    rng = np.random.default_rng(seed)
    n_s, n_t, n_r = 8, 3, 3
    s, t, r = (a.ravel() for a in np.meshgrid(np.arange(n_s), np.arange(n_t), np.arange(n_r), indexing="ij"))
    grid = np.linspace(0.0, 1.0, 15)
    P = (0.2 + 0.05 * t[:, None] + rng.normal(0, 0.04, (n_s, 3))[s]
         + rng.normal(0, 0.03, (n_s * n_t, 3))[s * n_t + t] + rng.normal(0, 0.02, (len(s), 3)))
    Z = 2 * grid[None, :, None] * (1 - grid[None, :, None]) * P[:, None, :]
    trials = pd.DataFrame({"subject": [f"S{i}" for i in s], "task": [f"T{j}" for j in t],
                           "height": rng.normal(1.7, 0.1, n_s)[s]})
    return SlerpResiduals(Z, t=grid, trials=trials)


# ---------------------------------------------------------------------- results
class MixedBezierRegressionResults(SummaryDisplay, TrajectoryPrediction, ControlPointResults):
    """Estimates, tests and predictions of a :class:`MixedBezierRegression`.

    Not built directly: :meth:`MixedBezierRegression.fit` returns it.

    Attributes
    ----------
    model : MixedBezierRegression
    params, bse, tvalues, pvalues : pandas.DataFrame, shape (n_exog, p)
        Fixed effects (GLS given the covariances), rows the design columns,
        columns ``P1_x, ...``.  ``bse`` from the inverse of the GLS
        information ``X' V^-1 X`` (covariances treated as known);
        ``pvalues`` from Student t with the containment degrees of freedom
        of the column's level (see :meth:`wald_test_terms`).
    cov_re : dict of str to pandas.DataFrame (p, p)
        Covariance of the random effects of every grouping term.
    cov_resid : pandas.DataFrame (p, p)
        Residual (trial) covariance.
    variance_components : pandas.DataFrame
        Rows the coordinates; columns ``("variance", level)`` and
        ``("share", level)`` for the grouping terms and ``"residual"``.
    random_effects : dict of str to pandas.DataFrame
        BLUPs (conditional means) of the random effects of every level.
    boundary : dict of str to bool
        Whether a grouping term's covariance is singular (on the boundary
        of the parameter space: its smallest eigenvalue below ``1e-6`` of its
        largest).
    llf, aic, bic : float
        (Restricted) log-likelihood; ``aic``, ``bic`` count the fixed
        effects and the covariance parameters of an ML fit, and are NaN for
        a REML fit (as statsmodels' ``MixedLM``: the restricted likelihood
        depends on the fixed-effects design, so it does not compare fixed
        effects; refit with ``fit(reml=False)`` to compare them).
    converged : bool
    method : {"REML", "ML"}
    fittedvalues : ndarray (n_trials, k, 3)
        Marginal fitted control points ``X B``.
    resid : ndarray (n_trials, k, 3)
    nobs : int

    Examples
    --------
    >>> res = MixedBezierRegression.from_formula("~ C(task) + height", _example_data(),
    ...                                          groups=["subject", "subject:task"]).fit()
    >>> res.params.shape
    (4, 3)
    >>> res.variance_components.shape
    (3, 6)
    >>> int(res.wald_test_terms().table.loc["height", "df_constraint"])
    3
    """

    def __init__(self, model, extra, llf, reml, info):
        self._set_estimates(model, extra, llf, reml, info)
        B = extra["B"]
        X = model.exog.to_numpy()
        Y = model.endog.to_numpy()
        n, kc = self.nobs, model.n_control
        Yhat = X @ B
        self.fittedvalues = Yhat.reshape(n, kc, 3)
        self.resid = (Y - Yhat).reshape(n, kc, 3)
        self._set_training_curves(model)

    @classmethod
    def _from_moments(cls, model, extra, llf, reml, info, alpha_mean):
        """Results of a model fitted from sufficient statistics, without per-trial data.

        The path of :meth:`orientreg.dask.DaskTrajectorySet.fit_mixed`
        (:meth:`MixedBezierRegression.from_moments`): estimates, tests, BLUPs
        and the marginal ``fittedvalues`` (``X B``, from the design) as
        :meth:`__init__`; ``alpha_mean`` is the training trials' mean speed
        profile on ``model.data.t``.  ``resid`` and the within-curve
        deviations are not set (a subclass says what needs them).
        """
        self = cls.__new__(cls)
        self._set_estimates(model, extra, llf, reml, info)
        X = model.exog.to_numpy()
        self.fittedvalues = (X @ extra["B"]).reshape(self.nobs, model.n_control, 3)
        self._set_speed_profile(model.data.t, alpha_mean)
        return self

    def _set_estimates(self, model, extra, llf, reml, info):
        self.model = model
        st = model._stats
        xn, yn = model.exog_names, model.endog_names
        p, k = st.p, st.k
        self.nobs = int(model.nobs)
        self.method = "REML" if reml else "ML"
        self.reml = bool(reml)
        self.converged = info["converged"]
        self.fit_info = info
        B = extra["B"]
        self.params = pd.DataFrame(B, index=xn, columns=yn)
        self._cov = extra["Ainv"]  # coordinate-major (a, k)
        se = np.sqrt(np.clip(np.diag(self._cov), 0.0, None)).reshape(p, k).T
        self.bse = pd.DataFrame(se, index=xn, columns=yn)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.tvalues = self.params / self.bse
        self._levels_of_columns()
        df = self._df_col[:, None] * np.ones((1, p))
        self.pvalues = pd.DataFrame(2 * stats.t.sf(np.abs(self.tvalues.to_numpy()), df), index=xn, columns=yn)
        names = list(model.groups)
        covs = [extra["Su"]] + ([extra["Sv"]] if len(names) == 2 else [])
        self.cov_re = {g: pd.DataFrame(c, index=yn, columns=yn) for g, c in zip(names, covs)}
        self.cov_resid = pd.DataFrame(extra["Se"], index=yn, columns=yn)
        self.boundary = {}
        for g, c in zip(names, covs):
            w = np.linalg.eigvalsh(c)
            self.boundary[g] = bool(w.min() <= 1e-6 * max(w.max(), 1e-300))
        var = pd.DataFrame({g: np.diag(c) for g, c in zip(names, covs)}, index=yn)
        var["residual"] = np.diag(extra["Se"])
        share = var.div(var.sum(axis=1), axis=0)
        self.variance_components = pd.concat({"variance": var, "share": share}, axis=1)
        n_cov = (len(names) + 1) * p * (p + 1) // 2
        self.k_fe = k * p
        self.k_re = n_cov
        self.llf = llf
        n_par = self.k_fe + n_cov
        self.aic = np.nan if reml else -2 * llf + 2 * n_par
        self.bic = np.nan if reml else -2 * llf + np.log(self.nobs) * n_par
        # BLUPs
        Su = extra["Su"]
        u = extra["a"] @ Su  # Su a_i (Su symmetric)
        self.random_effects = {names[0]: pd.DataFrame(u, index=model.group_levels[0], columns=yn)}
        self._blup = [u]
        if len(names) == 2:
            Dinv = extra["Dinv"][st.size_of_cell]  # (C, p, p)
            r = st.ybar - st.xbar @ B
            Gq = np.einsum("iab,ib->ia", extra["G"], extra["q"])[st.top_of_cell]
            ac = np.einsum("cab,cb->ca", Dinv, r - Gq)
            v = ac @ extra["Sv"]
            self.random_effects[names[1]] = pd.DataFrame(v, index=model.group_levels[1], columns=yn)
            self._blup.append(v)

    # ------------------------------------------------------------------ inference
    def _levels_of_columns(self):
        """Level at which every design column varies, and its containment df."""
        mod = self.model
        st = mod._stats
        X = mod.exog.to_numpy()
        scale = np.maximum(np.abs(X).max(axis=0), 1e-300)
        units = [mod.group_codes[0]]
        if len(mod.groups) == 2:
            units.append(mod.group_codes[1])
        level = np.full(X.shape[1], len(units), dtype=int)  # default: trial level
        for lev in range(len(units) - 1, -1, -1):
            codes = units[lev]
            n = mod.n_groups[lev]
            order = np.argsort(codes, kind="stable")  # every level occurs: no empty run
            starts = np.searchsorted(codes[order], np.arange(n))
            Xo = X[order]
            mx = np.maximum.reduceat(Xo, starts, axis=0)
            mn = np.minimum.reduceat(Xo, starts, axis=0)
            const = ((mx - mn) <= 1e-12 * scale).all(axis=0)
            level[const] = lev
        self._col_level = level
        n_units = mod.n_groups + [st.N] if len(mod.groups) == 2 else [mod.n_groups[0], st.N]
        above = [0] + n_units[:-1]
        df_level = np.array([n_units[lv] - above[lv] - np.sum(level == lv) for lv in range(len(n_units))],
                            dtype=float)
        self._df_level = df_level
        self._col_df = df_level[level]
        self._df_col = self._col_df
        self._level_names = list(mod.groups) + ["residual"]

    def cov_params(self):
        """Covariance of the stacked fixed effects, ``(X' V^-1 X)^-1``.

        Returns
        -------
        pandas.DataFrame, shape (p k, p k)
            Index and columns ``(response, term)``, response major (as
            :meth:`BezierRegressionResults.cov_params`).

        Examples
        --------
        >>> res = MixedBezierRegression.from_formula("~ 1", _example_data(), groups="subject").fit()
        >>> res.cov_params().shape
        (3, 3)
        """
        index = pd.MultiIndex.from_product([self.model.endog_names, self.model.exog_names],
                                           names=["response", "term"])
        return pd.DataFrame(self._cov, index=index, columns=index)

    def conf_int(self, alpha=0.05):
        """Confidence intervals of the fixed effects (Student t, containment df).

        Parameters
        ----------
        alpha : float, default 0.05

        Returns
        -------
        pandas.DataFrame
            Index ``(response, term)``, columns ``lower``, ``upper``.

        Examples
        --------
        >>> res = MixedBezierRegression.from_formula("~ 1", _example_data(), groups="subject").fit()
        >>> res.conf_int().columns.tolist()
        ['lower', 'upper']
        """
        q = stats.t.ppf(1 - alpha / 2, self._col_df)[:, None]
        P, S = self.params.to_numpy(), self.bse.to_numpy()
        lo, hi = (P - q * S).T.ravel(), (P + q * S).T.ravel()
        index = pd.MultiIndex.from_product([self.model.endog_names, self.model.exog_names],
                                           names=["response", "term"])
        return pd.DataFrame({"lower": lo, "upper": hi}, index=index)

    def wald_test_terms(self, typ=None, boundary="person means"):
        """Multivariate Wald test of every formula term, with an F approximation.

        Parameters
        ----------
        typ : {None, 2, 3}, default None
            The hypothesis per term, as :meth:`BezierRegressionResults.mv_test
            <orientreg.results.BezierRegressionResults.mv_test>`.  None and 3:
            the term's own coefficients are zero given every other term (Type
            III; under an interaction a main effect is then averaged over the
            other factors only with sum-to-zero contrasts, ``C(x, Sum)``, and
            a :class:`~orientreg.results.MarginalityWarning` says so for
            treatment contrasts).  2: Type II, the term adjusted for the terms
            that do not contain it (respects marginality, does not depend on
            the coding; no intercept test), built in the metric of the fixed
            effects' GLS covariance summed over the response coordinates.
        boundary : {"person means", "truncated"}, default "person means"
            The test of a term of the first grouping level (a person-level
            covariate) when that level's covariance is on the boundary
            (:attr:`boundary`).  ``"person means"``: the Hotelling regression
            of the person means on the person-level columns, whose
            covariance is left unconstrained (exact in a balanced Gaussian
            design, where it equals the GLS test on interior fits; with
            unequal designs across people the means are first corrected by
            the estimated within-person effects, an approximation).
            ``"truncated"``: the GLS test with the positive-semidefinite
            estimate, conservative there (size 0.000 at 8 people in
            ``benchmarks/bench_mixed_boundary.py``).  The ``method`` column
            says which test each term got.

        Returns
        -------
        WaldTestTerms
            ``.table``: DataFrame indexed by term name (``Intercept``,
            ``C(task)``, ``height``...; design columns without a formula),
            columns ``statistic`` (F), ``pvalue``, ``df_constraint``,
            ``df_denom``, ``wald`` (the chi-square statistic), ``level``
            (the grouping level the term varies at) and ``method`` (``"GLS"``,
            ``"person means (exact)"`` or ``"person means (approximate)"``).

        Warns
        -----
        MarginalityWarning
            ``typ`` None or 3 and a term is contained in a higher-order term
            whose other categorical factors have treatment contrasts (on the
            grasp study, ``~ C(pod) * C(block)`` tests pod at the reference
            block).

        Notes
        -----
        For a hypothesis ``L B = 0`` of ``r`` rows (a term's ``h`` design
        columns for Type III), the ``q = r p`` constraints ``theta`` give
        ``W = theta' Var(theta)^-1 theta`` with the GLS covariance.  Degrees
        of freedom are *containment* ones: a term varies at the coarsest
        level within whose units all its columns are constant (the first
        grouping term, the second, or the trials), and ``nu`` is that
        level's number of units, minus the number of units of the level
        above, minus the number of design columns that vary at that level
        (Type II: the level of the term's own columns).  So a subject-level
        covariate of a study of 20 people, beside an intercept, has
        ``nu = 18`` whatever the number of trials.  The F approximation is
        Hotelling's for one-row hypotheses, ``F = W (nu - p + 1) / (q nu)``
        on ``(q, nu - p + 1)`` degrees of freedom, exact for ``h = 1`` or
        ``p = 1`` in the balanced normal case, and McKeon's (1974) for
        several rows (:func:`wald_f`); the p-value is NaN when ``nu < p``.  Type III with sum
        contrasts equals nlme's ``anova(fit, type = "marginal")`` on the
        stacked model (``tests/results/nlme_oracle.R``).

        Examples
        --------
        >>> res = MixedBezierRegression.from_formula("~ C(task) + height", _example_data(),
        ...                                          groups=["subject", "subject:task"]).fit()
        >>> tab = res.wald_test_terms().table
        >>> int(tab.loc["height", "df_constraint"]), float(tab.loc["height", "df_denom"])
        (3, 4.0)
        >>> tab.loc["height", "level"]
        'subject'
        >>> list(res.wald_test_terms(typ=2).table.index)
        ['C(task)', 'height']
        """
        mod = self.model
        p, k = mod.k_endog, mod.k_exog
        info = mod.design_info
        # the (k, k) metric of the Type II contrasts: the coordinates' GLS blocks summed
        metric = np.einsum("akal->kl", self._cov.reshape(p, k, p, k))
        hyps = term_hypotheses(info, mod.exog_names, typ, metric, warn=True, stacklevel=4)
        if info is not None:
            slices = dict(info.term_name_slices)
        else:
            slices = {name: slice(j, j + 1) for j, name in enumerate(mod.exog_names)}
        if boundary not in ("person means", "truncated"):
            raise ValueError(f"boundary must be 'person means' or 'truncated'; got {boundary!r}")
        means = None
        if boundary == "person means" and self.boundary[mod.groups[0]]:
            means = self._person_means()
            Xb = means[0]
            if len(Xb) - Xb.shape[1] < p or np.linalg.matrix_rank(Xb) < Xb.shape[1]:
                means = None  # too few people for the regression of their means: GLS
        beta = self.params.to_numpy().T.ravel()  # coordinate-major (a, j), as self._cov
        rows = []
        for name, L in hyps:
            cols = np.arange(k)[slices[name]]
            lev = int(self._col_level[cols].max())
            nu = self._df_level[lev]
            person = self._col_level == 0
            if means is not None and lev == 0 and not np.abs(L[:, ~person]).any():
                W, method = self._person_means_wald(means, L[:, person])
                q = L.shape[0] * p
            else:
                K = np.kron(np.eye(p), L)
                theta = K @ beta
                V = K @ self._cov @ K.T
                W = float(theta @ np.linalg.solve(V, theta))
                q = len(theta)
                method = "GLS"
            F, d2, pv = wald_f(W, L.shape[0], p, nu)
            rows.append((name, F, pv, q, float(d2), W, self._level_names[lev], method))
        table = pd.DataFrame(rows, columns=["term", "statistic", "pvalue", "df_constraint",
                                            "df_denom", "wald", "level", "method"]).set_index("term")
        table.index.name = None
        return WaldTestTerms(table)

    def _person_means(self):
        """Person-level design (G, k_b) and person means (G, p) corrected by the
        within-person effects, and whether the design is the same for every person."""
        mod = self.model
        st = mod._stats
        G = st.n_top
        top = st.top_of_cell
        n_i = np.bincount(top, weights=st.n_c, minlength=G)
        ysum = np.zeros((G, st.p))
        xsum = np.zeros((G, st.k))
        np.add.at(ysum, top, st.ybar * st.n_c[:, None])
        np.add.at(xsum, top, st.xbar * st.n_c[:, None])
        ybar, xbar = ysum / n_i[:, None], xsum / n_i[:, None]
        person = self._col_level == 0
        B = self.params.to_numpy()
        xw = xbar[:, ~person]
        same_x = bool(np.all(np.abs(xw - xw[:1]) <= 1e-10 * max(1.0, np.abs(xw).max(initial=0.0))))
        order = np.lexsort((st.n_c, top))
        pattern = pd.Series(st.n_c[order]).groupby(top[order]).apply(tuple)
        balanced = same_x and pattern.nunique() == 1
        return xbar[:, person], ybar - xw @ B[~person], balanced

    def _person_means_wald(self, means, L):
        """Hotelling's Wald statistic of ``L B_person = 0`` from the regression
        of the person means (unconstrained covariance) and the method's name."""
        Xb, Yb, balanced = means
        G, kb = Xb.shape
        XtXi = np.linalg.inv(Xb.T @ Xb)
        Bb = XtXi @ Xb.T @ Yb
        R = Yb - Xb @ Bb
        S = R.T @ R / (G - kb)
        theta = L @ Bb  # (r, p)
        M = L @ XtXi @ L.T
        W = float(np.trace(np.linalg.solve(S, theta.T @ np.linalg.solve(M, theta))))
        return W, "person means (exact)" if balanced else "person means (approximate)"

    # ------------------------------------------------------------------ summary
    def summary(self, alpha=0.05, title=None):
        """Summary tables: model, variance components, term tests, coefficients.

        Parameters
        ----------
        alpha : float, default 0.05
        title : str, optional

        Returns
        -------
        statsmodels.iolib.summary.Summary

        Examples
        --------
        >>> res = MixedBezierRegression.from_formula("~ 1", _example_data(), groups="subject").fit()
        >>> print(res.summary().as_text())  # doctest: +ELLIPSIS
        MixedBezierRegression Results...
        """
        mod = self.model
        smry = compat.Summary()
        right = [("No. Observations:", self.nobs)]
        right += [(f"Levels {g}:"[:24], n) for g, n in zip(mod.groups, mod.n_groups)]
        right += [("Log-Likelihood:", f"{self.llf:.2f}"), ("AIC:", f"{self.aic:.2f}"),
                  ("BIC:", f"{self.bic:.2f}")]
        summary_header(smry, self, self.method, [("Converged:", "yes" if self.converged else "NO")],
                       right, title=title)
        sd = np.sqrt(self.variance_components["variance"])
        sh = self.variance_components["share"]
        data = [[f"{sd.iloc[i, j]:.4f} ({sh.iloc[i, j]:.0%})" for j in range(sd.shape[1])]
                for i in range(sd.shape[0])]
        smry.tables.append(compat.SimpleTable(data, headers=[f"sd {c}" for c in sd.columns],
                                              stubs=list(sd.index), title="Variance components (share)"))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", MarginalityWarning)
            wt = self.wald_test_terms().table
        marginality = [str(w.message) for w in caught if issubclass(w.category, MarginalityWarning)]
        data = [[f"{r.statistic:.3f}", f"{r.pvalue:.4f}", str(r.df_constraint), f"{r.df_denom:g}", r.level]
                for r in wt.itertuples()]
        smry.tables.append(compat.SimpleTable(data, headers=["F", "P>F", "df num", "df den", "level"],
                                              stubs=list(wt.index), title="Wald tests of terms"))
        ci = self.conf_int(alpha).to_numpy().reshape(len(mod.endog_names), len(mod.exog_names), 2)
        smry.tables.append(compat.coefficient_table(
            self.params.to_numpy(), self.bse.to_numpy(), self.tvalues.to_numpy(),
            self.pvalues.to_numpy(), ci, mod.exog_names, mod.endog_names, alpha))
        notes = ["Standard errors and tests: GLS given the estimated covariances; degrees of "
                 "freedom by containment (the level a term varies at)."]
        for g, b in self.boundary.items():
            if b:
                notes.append(f"The covariance of {g!r} is singular (on the boundary of the "
                             "parameter space).")
        pm = wt.index[wt["method"] != "GLS"].tolist()
        if pm:
            how = wt.loc[pm[0], "method"]
            notes.append(
                f"Wald tests of {', '.join(map(str, pm))}: {how}, the Hotelling regression of the "
                f"person means on the {mod.groups[0]!r}-level columns, its covariance "
                f"unconstrained (the GLS test would inherit the boundary truncation).")
        if not self.converged:
            notes.append("The fit did not converge.")
        if marginality:
            notes.append("Wald tests (Type III): " + marginality[0].replace("typ=2", "wald_test_terms(typ=2)"))
        if self.reml:
            notes.append("AIC and BIC are not given for a REML fit (the restricted likelihood "
                         "depends on the fixed effects); fit(reml=False) gives them.")
        smry.add_extra_txt(notes)
        return smry

    def __repr__(self):
        return f"<MixedBezierRegressionResults: {self.model!r}>"

    # ------------------------------------------------------------------ prediction
    def _person_levels(self):
        """``(columns, cov)`` per grouping level for :func:`orientreg._synthesis.person_draws`:
        a nested level's columns include the person's."""
        return [(cols, cov.to_numpy()) for cols, cov in
                zip(nested_columns(self.model._group_cols), self.cov_re.values())]

    def _level_rows(self, exog, index, lev, new_ok=False):
        """Codes (m,) of exog's rows at grouping level ``lev``; -1 for new levels."""
        mod = self.model
        cols = mod._group_cols[lev]
        if not isinstance(exog, pd.DataFrame):
            raise ValueError("exog must be a DataFrame with the grouping columns "
                             f"{cols} for conditional predictions")
        missing = [c for c in cols if c not in exog.columns]
        if missing:
            raise ValueError(f"exog lacks the grouping column(s) {missing} of {mod.groups[lev]!r}")
        labels = mod.group_levels[lev]
        keys = (pd.Index(exog[cols[0]]) if len(cols) == 1
                else pd.MultiIndex.from_frame(exog[cols]))
        pos = labels.get_indexer(keys)
        if (pos < 0).any() and not new_ok:
            bad = first_ids(index[pos < 0])
            raise ValueError(
                f"exog rows {bad} have levels of {mod.groups[lev]!r} that the fit never saw "
                f"({keys[pos < 0][:5].tolist()}); use kind='marginal' for new people"
            )
        return pos

    @checked
    def predict(self, exog=None, kind="marginal"):
        """Predicted control points.

        Parameters
        ----------
        exog : pandas.DataFrame, optional
            Trial covariates (as :meth:`BezierRegressionResults.predict`);
            default the training trials.
        kind : {"marginal", "conditional"}, default "marginal"
            ``"marginal"``: ``X B``, the prediction for a new person.
            ``"conditional"``: adds the BLUPs of the people (and cells) in
            the data; exog must hold the grouping columns and levels the fit
            saw.

        Returns
        -------
        ndarray, shape (m, k, 3)

        Notes
        -----
        The prediction covariance of a new person's trial (control points
        flattened) is ``Sigma_1 + Sigma_2 + Sigma_e + (I_p kron x') Var(B)
        (I_p kron x)``: the person, the person-by-task cell, the trial and
        the estimation error of the fixed effects.

        Examples
        --------
        >>> sr = _example_data()
        >>> res = MixedBezierRegression.from_formula("~ C(task)", sr, groups="subject").fit()
        >>> new = pd.DataFrame({"task": ["T1"], "subject": ["S0"]})
        >>> res.predict(new).shape, res.predict(new, kind="conditional").shape
        ((1, 1, 3), (1, 1, 3))
        """
        if kind not in ("marginal", "conditional"):
            raise ValueError(f"kind must be 'marginal' or 'conditional'; got {kind!r}")
        mod = self.model
        if exog is None:
            exog = mod.data.trials
        X, index = mod._design_for(exog)
        Y = X @ self.params.to_numpy()
        if kind == "conditional":
            for lev in range(len(mod.groups)):
                pos = self._level_rows(exog, index, lev)
                Y = Y + self._blup[lev][pos]
        return Y.reshape(X.shape[0], mod.n_control, 3)

    def prediction_cov(self, exog):
        """Covariance of a new person's trial (flattened control points), per row.

        Parameters
        ----------
        exog : pandas.DataFrame

        Returns
        -------
        ndarray, shape (m, p, p)
            ``Sigma_1 + Sigma_2 + Sigma_e + x' Var(B) x``.

        Examples
        --------
        >>> res = MixedBezierRegression.from_formula("~ 1", _example_data(), groups="subject").fit()
        >>> res.prediction_cov(pd.DataFrame({"x": [0]})).shape
        (1, 3, 3)
        """
        X, _ = self.model._design_for(exog)
        base = sum(c.to_numpy() for c in self.cov_re.values()) + self.cov_resid.to_numpy()
        return base[None] + self._fixed_error(X)

    def _fixed_error(self, X):
        """``x' Var(B) x`` per row of the design ``X``: (m, p, p)."""
        p, k = self.model.k_endog, self.model.k_exog
        return np.einsum("mk,akbl,ml->mab", X, self._cov.reshape(p, k, p, k), X)

    @checked
    def predict_trajectory(self, exog, start, end, n_frames=50, speed=None, kind="marginal"):
        """Predicted orientation trajectories between given endpoints.

        As :meth:`BezierRegressionResults.predict_trajectory` (no duration
        model), with the control points of :meth:`predict` (``kind``).

        Returns
        -------
        ndarray, shape (m, n_frames, 4)

        Examples
        --------
        >>> res = MixedBezierRegression.from_formula("~ 1", _example_data(), groups="subject").fit()
        >>> res.predict_trajectory(pd.DataFrame({"x": [0]}), [0, 0, 0, 1.0], [0, 0, 0.6, 0.8],
        ...                        n_frames=7).shape
        (1, 7, 4)
        """
        P = self.predict(exog, kind=kind)
        m = P.shape[0]
        start = synth.unit_quaternions(start, m, "start")
        end = synth.unit_quaternions(end, m, "end")
        fn = self._speed(speed, None, exog, m)
        n = check_n_frames(n_frames, m)
        row, _, t, _ = layout(np.full(m, n))
        return self._compose(P, start, end, row, t, fn).reshape(m, n, 4)

    @checked
    def simulate(self, exog, start, end, n_sims, seed=None, n_frames=50, speed=None,
                 new_people=True, within=True, parameter_uncertainty=False,
                 return_control_points=False):
        """Simulate trajectories with person, cell and trial variation.

        Parameters
        ----------
        exog : pandas.DataFrame, shape (m, ...)
            Rows to simulate.  Rows that share the value(s) of the first
            grouping term's column(s) are one person: in every simulation
            they share one drawn person effect (a consistent personal style);
            rows that also share the second term's value(s) share one drawn
            cell effect (the replicates of a person-by-task cell).  Without
            those columns every row is its own person (and cell).
        start, end, n_frames, speed, within
            As :meth:`BezierRegressionResults.simulate`.
        n_sims : int
        seed : int, SeedSequence or numpy.random.Generator, optional
        new_people : bool, default True
            True: draw new people, ``u ~ N(0, Sigma_1)``, ``v ~ N(0,
            Sigma_2)``.  False: the people of the data, at their BLUPs
            (conditional prediction), with new cells drawn only for
            person-by-task cells the fit never saw, and the trial variation.
        parameter_uncertainty : bool, default False
            Also draw the fixed effects from ``N(B, Var(B))`` once per
            simulation.
        return_control_points : bool, default False

        Returns
        -------
        ndarray, shape (n_sims, m, n_frames, 4)
        control_points : ndarray, shape (n_sims, m, k, 3)
            Only with ``return_control_points=True``.

        Notes
        -----
        For a new person the control points of a trial have covariance
        ``Sigma_1 + Sigma_2 + Sigma_e`` (plus ``x' Var(B) x`` with
        parameter uncertainty); two trials of one person share
        ``Sigma_1``, two replicates of one cell ``Sigma_1 + Sigma_2``.

        Examples
        --------
        >>> res = MixedBezierRegression.from_formula("~ C(task)", _example_data(),
        ...                                          groups=["subject", "subject:task"]).fit()
        >>> new = pd.DataFrame({"subject": ["new"] * 2, "task": ["T0", "T1"]})
        >>> q, P = res.simulate(new, [0, 0, 0, 1.0], [0, 0.6, 0, 0.8], n_sims=4, seed=0,
        ...                     n_frames=9, return_control_points=True)
        >>> q.shape, P.shape
        ((4, 2, 9, 4), (4, 2, 1, 3))
        """
        n_sims = integer(n_sims, "n_sims", 1)
        rng = synth.rng_from(seed)
        mod = self.model
        X, index = mod._design_for(exog)
        m, p = X.shape[0], mod.k_endog
        kc = mod.n_control
        start = synth.unit_quaternions(start, m, "start")
        end = synth.unit_quaternions(end, m, "end")
        n = check_n_frames(n_frames, n_sims * m)
        work([n_sims, m, p], "n_sims x rows x control-point values", "lower n_sims")
        mean = np.broadcast_to(X @ self.params.to_numpy(), (n_sims, m, p)).copy()
        if parameter_uncertainty:
            beta = synth.mvn_draw(np.zeros(self._cov.shape[0]), self._cov, n_sims, rng)
            mean += np.einsum("mk,sak->sma", X, beta.reshape(n_sims, p, -1))
        effects = synth.person_draws(exog, self._person_levels(), n_sims, rng)
        for lev, draw in enumerate(effects):
            if new_people:
                mean += draw
            else:
                pos = self._level_rows(exog, index, lev, new_ok=lev > 0)
                known = pos >= 0
                eff = np.where(known[:, None], self._blup[lev][np.maximum(pos, 0)], 0.0)
                if lev == 0 and not known.all():
                    raise ValueError("new_people=False needs people of the data")
                mean += eff[None] + np.where(known[None, :, None], 0.0, draw)
        draws = mean + synth.mvn_draw(np.zeros((m, p)), self.cov_resid.to_numpy(), n_sims, rng)
        P = draws.reshape(n_sims * m, kc, 3)
        pick = rng.integers(self._within.shape[0], size=n_sims * m) if within else None
        exog_row = np.tile(np.arange(m), n_sims)
        base = self._speed(speed, None, exog, m)
        fn = lambda row, t: base(exog_row[row], t)  # noqa: E731
        row, _, t, _ = layout(np.full(n_sims * m, n))
        dev = self._deviation(pick[row], t) if within else None
        q = self._compose(P, start[exog_row], end[exog_row], row, t, fn, dev)
        out = q.reshape(n_sims, m, n, 4)
        if return_control_points:
            return out, draws.reshape(n_sims, m, kc, 3)
        return out

    # ------------------------------------------------- contrast curves and prediction bands
    # (issues 16 and 17: the mixed model's hooks into orientreg.contrast and orientreg.bands)
    contrast_variation = (
        "person-level: GLS fixed effects given the estimated person, cell and trial "
        "covariances (a new person's trials vary by all three); Hotelling references "
        "with the containment df of the contrast's level"
    )

    def contrast_df(self, contrast):
        """Containment degrees of freedom of a contrast (r, n_exog), or None.

        The df of the coarsest level at which the contrast's design columns
        vary (as :meth:`wald_test_terms`).  None (chi-square and normal
        references), with a warning, when it is below the dimension of the
        Scheffe family (``3 k``), where the Hotelling reference is undefined.
        """
        L = np.atleast_2d(np.asarray(contrast, dtype=float))
        cols = np.flatnonzero(np.abs(L).max(axis=0) > 0)
        if not len(cols):
            return None
        lev = int(self._col_level[cols].max())
        nu = float(self._df_level[lev])
        if nu - self.model.k_endog + 1 <= 0:
            warnings.warn(
                f"the contrast varies at level {self._level_names[lev]!r} with containment df "
                f"{nu:g} < {self.model.k_endog}: using chi-square and normal references",
                UserWarning, stacklevel=3)
            return None
        return nu

    def contrast_curve(self, contrast, level=0.95, t=None, band="max-t"):
        """Effect curve of a contrast of the fixed effects, with pointwise and simultaneous bands.

        As :meth:`BezierRegressionResults.contrast_curve
        <orientreg.results.BezierRegressionResults.contrast_curve>`
        (:func:`orientreg.contrast.results_contrast_curve`), with the GLS
        covariance :meth:`cov_params` of the fixed effects.

        Parameters
        ----------
        contrast : array_like (r, n_exog) or dict {term: levels}
            A contrast matrix of the design columns, or levels of a factor to
            compare with the first.
        level : float, default 0.95
        t : array_like, optional
            Relative times; default the training grid.
        band : {"max-t", "scheffe"}, default "max-t"

        Returns
        -------
        orientreg.contrast.ContrastCurve

        Notes
        -----
        The bands cover the estimation error of the fixed effects when trials
        of one person are correlated (person and person-by-cell effects):
        the level of variation is the person.  References: Hotelling T2 /
        Student t with ``nu`` the containment df of the coarsest level the
        contrast's columns vary at (:meth:`contrast_df`; e.g. the number of
        people minus the person-level columns for a between-person
        contrast), an approximation that treats the covariances as known, as
        :meth:`wald_test_terms`; chi-square and normal when ``nu`` is too
        small.

        Examples
        --------
        >>> res = MixedBezierRegression.from_formula("~ C(task) + height", _example_data(),
        ...                                          groups="subject").fit()
        >>> cc = res.contrast_curve({"C(task)": ["T0", "T2"]})
        >>> cc.effect.shape, bool(cc.excludes_zero.any())
        ((15, 1, 3), True)
        """

        return results_contrast_curve(self, contrast, level=level, t=t, band=band)

    def _band_parts(self, exog, people, parameter_uncertainty=True):
        """Design, index, mean control points (m, p) and the covariance of a new
        trial about that mean, (p, p) for new people or (m, p, p) for known ones
        (the BLUPs' prediction error and, with ``parameter_uncertainty``, the
        fixed effects' estimation error included: :meth:`_effects_pev`)."""
        return self._band_rows(exog, people, parameter_uncertainty)[:4]

    def _band_rows(self, exog, people, parameter_uncertainty=True):
        """:meth:`_band_parts` and the rows of the person and cell levels (None for new people)."""
        if people not in ("new", "known"):
            raise ValueError(f"people must be 'new' or 'known'; got {people!r}")
        mod = self.model
        X, index = mod._design_for(exog)
        if X.shape[0] == 0:
            raise ValueError("exog has no rows: give one row of covariates per new trial")
        mean = X @ self.params.to_numpy()
        if people == "new":
            cov = sum(c.to_numpy() for c in self.cov_re.values()) + self.cov_resid.to_numpy()
            return X, index, mean, cov, None, None
        top = self._level_rows(exog, index, 0)
        mean = mean + self._blup[0][top]
        cell = None
        if len(mod.groups) == 2:
            cell = self._level_rows(exog, index, 1, new_ok=True)
            mean = mean + np.where((cell < 0)[:, None], 0.0, self._blup[1][np.maximum(cell, 0)])
        cov = self.cov_resid.to_numpy()[None] + self._effects_pev(X, top, cell, parameter_uncertainty)
        return X, index, mean, cov, top, cell

    def _effects_mean(self, top, cell, covs):
        """BLUPs ``u_i + v_ic`` (m, p) of the rows under the covariances ``covs``, ``B`` held at its estimate.

        ``u_i = P sum_c D_c^-1 r_c`` with ``r_c`` the cell's mean residual
        ``ybar_c - xbar_c B`` and ``P``, ``D_c`` as :meth:`_effects_pev`; in a
        cell of the data ``v = M_c (r_c - u_i)``; 0 in a new cell.
        """
        mod = self.model
        st = mod._stats
        p = mod.k_endog
        Su, Sv, Se = covs
        Sv = np.zeros((p, p)) if Sv is None else Sv
        Dinv = np.linalg.inv(Sv[None] + Se[None] / st.n_c[:, None, None])
        people, inv = np.unique(top, return_inverse=True)
        sel = np.isin(st.top_of_cell, people)
        where = np.searchsorted(people, st.top_of_cell[sel])
        r = st.ybar - st.xbar @ self.params.to_numpy()  # (C, p)
        A = np.zeros((len(people), p, p))
        np.add.at(A, where, Dinv[sel])
        s = np.zeros((len(people), p))
        np.add.at(s, where, np.einsum("cab,cb->ca", Dinv[sel], r[sel]))
        P = Su[None] @ np.linalg.inv(np.eye(p)[None] + A @ Su[None])
        u = np.einsum("iab,ib->ia", P, s)[inv]
        if cell is not None and (cell >= 0).any():
            own = cell >= 0
            M = Sv[None] @ Dinv[cell[own]]
            u[own] += np.einsum("mab,mb->ma", M, r[cell[own]] - u[own])
        return u

    def _level_covs(self):
        """``(Sigma_1, Sigma_2 or None, Sigma_e)`` as arrays."""
        g = self.model.groups
        Sv = self.cov_re[g[1]].to_numpy() if len(g) == 2 else None
        return self.cov_re[g[0]].to_numpy(), Sv, self.cov_resid.to_numpy()

    def _cov_uncertainty(self, X, top, cell, cov, parameter_uncertainty):
        """The prediction covariances (m, p, p) allowing for the covariances' estimation error, and their df (m,).

        ``cov = C(theta_hat)`` (trial covariance plus, for known people, the
        effects' prediction error and the fixed effects' error as it enters
        the prediction) is a function of the covariance elements ``theta``
        (lower triangles of ``Sigma_1``, ``Sigma_2``, ``Sigma_e``), whose
        estimation error is taken as ``N(0, I^-1)`` with ``I`` the expected
        information (:func:`orientreg._reml.information`).

        * Known people: the BLUPs ``u + v`` move with ``theta`` too; their
          variance from that, ``g3 = J I^-1 J'`` (``J`` the derivative of the
          BLUPs in ``theta``, ``B`` held at its estimate), is added twice,
          ``C + 2 g3``: Kackar and Harville's (1984) term, doubled as in
          Prasad and Rao (1990) for the downward bias of the plugged-in
          ``C(theta_hat)`` (Kenward and Roger's ``2 Lambda`` for linear
          covariance structures).  New people: the mean ``x B`` has no
          such term.
        * Degrees of freedom ``nu`` make a Wishart ``W_p(nu, C / nu)`` have
          the mean square relative error ``E tr((dC C^-1)^2) = p (p + 1) /
          nu`` that the delta method gives, ``sum_ab (I^-1)_ab tr(C^-1 C_a
          C^-1 C_b)`` (``C_a`` the derivative in ``theta_a``): Satterthwaite's
          (1946) df when ``p = 1``, invariant to linear maps of the
          coordinates.

        Derivatives are exact for new people (``C`` is the sum of the level
        covariances) and central differences for known people (``Var(B)``
        held fixed).  ``B``'s own dependence on ``theta`` is left out (a
        higher-order term).
        """
        mod = self.model
        p = mod.k_endog
        m = len(cov)
        covs = self._level_covs()
        levels = [lev for lev, c in enumerate(covs) if c is not None]
        i, j = _reml.tril_index(p)
        q = len(i)
        E = np.zeros((q, p, p))
        E[np.arange(q), i, j] = 1.0
        E[np.arange(q), j, i] = 1.0
        try:
            Finv = np.linalg.pinv(_reml.information(mod._stats, *covs), hermitian=True)
        except np.linalg.LinAlgError:
            return cov, np.full(m, np.inf)
        n_theta = len(levels) * q
        if top is None:
            D = np.broadcast_to(np.concatenate([E] * len(levels)), (m, n_theta, p, p))
        else:
            d = np.sqrt(np.diag(covs[2]))
            D = np.empty((m, n_theta, p, p))
            J = np.empty((m, p, n_theta))
            for n_lev, lev in enumerate(levels):
                for a in range(q):
                    h = 1e-5 * d[i[a]] * d[j[a]]
                    plus, minus = list(covs), list(covs)
                    plus[lev] = covs[lev] + h * E[a]
                    minus[lev] = covs[lev] - h * E[a]
                    D[:, n_lev * q + a] = (
                        plus[2] - minus[2]
                        + self._effects_pev(X, top, cell, parameter_uncertainty, plus)
                        - self._effects_pev(X, top, cell, parameter_uncertainty, minus)) / (2 * h)
                    J[:, :, n_lev * q + a] = (self._effects_mean(top, cell, plus)
                                              - self._effects_mean(top, cell, minus)) / (2 * h)
            g3 = J @ Finv[None] @ np.swapaxes(J, 1, 2)
            cov = cov + (g3 + np.swapaxes(g3, 1, 2))  # 2 g3, symmetric
        Q = np.linalg.solve(cov[:, None], D)  # C^-1 C_a
        msre = np.einsum("ij,mij->m", Finv, np.einsum("miab,mjba->mij", Q, Q))
        with np.errstate(divide="ignore"):
            nu = np.where(msre > 0, p * (p + 1) / np.maximum(msre, 1e-300), np.inf)
        return cov, nu

    def _effects_pev(self, X, top, cell, parameter_uncertainty, covs=None):
        """Prediction error covariance (m, p, p) of ``x B_hat + u_hat + v_hat`` for ``x B + u + v``.

        Henderson's (1975) formula in the nested model, from the cell means:
        with ``D_c = Sigma_2 + Sigma_e / n_c`` and ``A_i = sum_c D_c^-1`` over
        person ``i``'s cells, ``Var(u | y) = P = Sigma_1 (I + A_i Sigma_1)^-1``;
        in a cell of the data ``v`` given ``u`` and the cell mean has mean
        ``M (r_c - u)``, ``M = Sigma_2 D_c^-1``, and variance ``K = Sigma_2 - M
        Sigma_2``, so ``Var(u + v | y) = (I - M) P (I - M)' + K``; in a new
        cell ``P + Sigma_2``.  The estimation error of ``B`` adds ``F Var(B) F'``
        with ``F`` the derivative of the prediction in ``B``
        (``x - (I - M) P sum_c D_c^-1 xbar_c - M xbar_c``, coordinates
        kronecker the design).
        """
        mod = self.model
        st = mod._stats
        p, k = mod.k_endog, mod.k_exog
        Su, Sv, Se = self._level_covs() if covs is None else covs
        Sv = np.zeros((p, p)) if Sv is None else Sv
        Dinv = np.linalg.inv(Sv[None] + Se[None] / st.n_c[:, None, None])  # (C, p, p)
        people, inv = np.unique(top, return_inverse=True)
        sel = np.isin(st.top_of_cell, people)
        where = np.searchsorted(people, st.top_of_cell[sel])
        A = np.zeros((len(people), p, p))
        np.add.at(A, where, Dinv[sel])
        P = Su[None] @ np.linalg.inv(np.eye(p)[None] + A @ Su[None])  # (Su^-1 + A)^-1, Su singular too
        P = 0.5 * (P + np.swapaxes(P, 1, 2))
        m = len(top)
        Pr = P[inv]  # (m, p, p)
        own = np.zeros(m, dtype=bool) if cell is None else cell >= 0
        I = np.eye(p)
        M = np.zeros((m, p, p))
        if own.any():
            M[own] = Sv[None] @ Dinv[cell[own]]
        IM = I[None] - M
        pev = IM @ Pr @ np.swapaxes(IM, 1, 2)
        pev[own] += Sv[None] - M[own] @ Sv[None]
        pev[~own] += Sv[None] if cell is not None else 0.0
        if parameter_uncertainty:
            G = np.zeros((len(people), p, p, k))
            np.add.at(G, where, np.einsum("cab,cj->cabj", Dinv[sel], st.xbar[sel]))
            eye_x = np.einsum("ab,mj->mabj", I, X)  # (m, p, p, k): I_p kron x
            F = eye_x - np.einsum("mab,mbcj->macj", IM @ Pr, G[inv])
            if own.any():
                F[own] -= np.einsum("mab,mj->mabj", M[own], st.xbar[cell[own]])
            F = F.reshape(m, p, p * k)
            pev += F @ self._cov[None] @ np.swapaxes(F, 1, 2)
        return 0.5 * (pev + np.swapaxes(pev, 1, 2))

    @checked
    def simulate_curves(self, exog, n_sims, seed=None, within=True, parameter_uncertainty=True,
                        people="new", cov_uncertainty=True):
        """Simulated slerp-residual curves of new trials on the training grid.

        Parameters
        ----------
        exog : pandas.DataFrame
            ``m`` rows of covariates (with ``people="known"``, also the
            grouping column(s)).
        n_sims : int
        seed : int, SeedSequence or Generator, optional
        within : bool, default True
            Add a training trial's within-curve deviation drawn at random.
        parameter_uncertainty : bool, default True
            Add the estimation error of the fixed effects, ``x' Var(B) x``.
        people : {"new", "known"}, default "new"
            ``"new"``: each row a trial of a new person, control points
            ``N(x B, Sigma_1 + Sigma_2 + Sigma_e)``.  ``"known"``: a person
            of the data (``exog`` holds the person column(s)), about the
            conditional mean ``x B + u_i + v_ic`` (the BLUPs; ``v = 0`` in a
            person-by-cell level the fit never saw), with the trial
            covariance ``Sigma_e`` plus the prediction error of the effects,
            ``Var(u + v | data)`` (``Var(u | data) + Sigma_2`` in a new
            cell), and, with ``parameter_uncertainty``, the fixed effects'
            error as it enters the prediction (Henderson 1975).
        cov_uncertainty : bool, default True
            Allow for the estimation error of the covariances (see Notes):
            the control points of a row are drawn from a multivariate t
            (instead of a normal) with degrees of freedom that match the
            sampling variance of the covariance above, which for known
            people also gains the BLUPs' variation with the estimated
            covariances.  False: the covariances plugged in, normal
            control points.

        Returns
        -------
        ndarray, shape (n_sims, m, n_points, 3)

        Notes
        -----
        Rows are drawn independently (each row's band is for one trial).
        With ``cov_uncertainty`` the estimation error of the covariance
        elements ``theta`` is taken as ``N(0, I^-1)`` (``I`` the expected
        information) and carried by the delta method.  For known people the
        covariance gains ``2 J I^-1 J'`` (``J`` the derivative of the BLUPs
        in ``theta``; Kackar and Harville 1984, doubled as in Prasad and Rao
        1990 and Kenward and Roger 1997).  The degrees of freedom of a row's
        covariance ``C`` (``p x p``) are moment-matched to a Wishart: ``nu =
        p (p + 1) / sum_ab (I^-1)_ab tr(C^-1 C_a C^-1 C_b)`` (``C_a`` the
        derivative in ``theta_a``), for which ``W_p(nu, C / nu)`` has the
        delta method's mean square relative error; for ``p = 1`` this is
        Satterthwaite's (1946) df, the t reference SAS ``PROC MIXED`` gives
        predictions.  Few people or cells give few df and wider bands.
        Whole-curve coverage of the 95% simultaneous band from a known
        model (``benchmarks/bench_known_bands.py --n 400``): 94.4-94.9% for
        people seen in one or two trials (own and new cell) and for new
        people; 92.9-93.7% with the covariances plugged in.

        Examples
        --------
        >>> res = MixedBezierRegression.from_formula("~ C(task)", _example_data(),
        ...                                          groups="subject").fit()
        >>> res.simulate_curves(pd.DataFrame({"task": ["T0"]}), 4, seed=0).shape
        (4, 1, 15, 3)
        """
        n_sims = integer(n_sims, "n_sims", 1)
        rng = np.random.default_rng(seed)
        mod = self.model
        X, _, mean, cov, top, cell = self._band_rows(exog, people, parameter_uncertainty)
        m, p = mean.shape
        basis = mod.basis_matrix(mod.data.t)
        df = None
        if cov_uncertainty:
            if people == "new":  # one scale matrix: the fixed effects' error folded in
                cov = cov[None] + (self._fixed_error(X) if parameter_uncertainty else 0.0)
            cov, df = self._cov_uncertainty(X, top, cell, cov, parameter_uncertainty)
        Z = _bands.draw_curves(mean, cov, basis, n_sims, seed=rng,
                               within=self._within if within else None, df=df)
        if people == "known" or cov_uncertainty:  # cov holds the fixed effects' errors
            return Z
        e = np.zeros((n_sims, m, p))
        if parameter_uncertainty:
            beta = synth.mvn_draw(np.zeros((m, self._cov.shape[0])), self._cov, n_sims, rng)
            e += np.einsum("mk,smak->sma", X, beta.reshape(n_sims, m, p, -1))
        Z += np.einsum("nk,smkc->smnc", basis, e.reshape(n_sims, m, -1, 3))
        return Z

    @checked
    def prediction_band(self, exog, level=0.95, kind="pointwise", n_sims=2000, seed=None,
                        people="new", within=True, parameter_uncertainty=True, cones=False,
                        cov_uncertainty=True):
        """Band for the slerp-residual curve of a new trial, pointwise or simultaneous.

        Parameters
        ----------
        exog : pandas.DataFrame
            ``m`` rows of covariates (with ``people="known"``, also the
            grouping column(s)).
        level : float, default 0.95
        kind : {"pointwise", "simultaneous"}, default "pointwise"
            ``"simultaneous"``: a whole new curve lies inside with probability
            ``level`` (see :mod:`orientreg.bands`).
        n_sims : int, default 2000
        seed : int, SeedSequence or Generator, optional
        people : {"new", "known"}, default "new"
            A trial of a new person, or of a person of the data (see
            :meth:`simulate_curves`).
        within, parameter_uncertainty : bool, default True
            As :meth:`simulate_curves`.
        cones : bool, default False
            Also the orientation cones.
        cov_uncertainty : bool, default True
            As :meth:`simulate_curves`: multivariate t control points whose
            df allow for the estimation error of the covariances.

        Returns
        -------
        orientreg.bands.PredictionBand

        Notes
        -----
        Level of variation: ``people="new"`` covers the person, the
        person-by-cell and the trial levels (``Sigma_1 + Sigma_2 +
        Sigma_e``) and the fixed effects' estimation error ``x' Var(B) x``,
        i.e. :meth:`prediction_cov`.  ``people="known"``: the trial level
        and the prediction error of the person's (and cell's) effects given
        the data, about the BLUP mean (see :meth:`simulate_curves`).  With
        ``cov_uncertainty`` the estimation error of the covariances widens
        both (a multivariate t with moment-matched df); without it the
        covariances are plugged in.

        Examples
        --------
        >>> res = MixedBezierRegression.from_formula("~ C(task)", _example_data(),
        ...                                          groups="subject").fit()
        >>> band = res.prediction_band(pd.DataFrame({"task": ["T0", "T1"]}), kind="simultaneous",
        ...                            n_sims=500, seed=0)
        >>> band.lower.shape, band.kind
        ((2, 15, 3), 'simultaneous')
        """
        draws = self.simulate_curves(exog, n_sims, seed=seed, within=within,
                                     parameter_uncertainty=parameter_uncertainty, people=people,
                                     cov_uncertainty=cov_uncertainty)
        _, index, mean, _ = self._band_parts(exog, people, parameter_uncertainty)
        mod = self.model
        curves = mod.evaluate(mean.reshape(mean.shape[0], mod.n_control, 3))
        return _bands.band_from_draws(curves, draws, mod.data.t, level=level, kind=kind,
                                      cones=cones, index=index)


class WaldTestTerms(FrameDisplay):
    """Term-wise Wald tests of a mixed model (:meth:`MixedBezierRegressionResults.wald_test_terms`).

    Attributes
    ----------
    table : pandas.DataFrame
        Indexed by term; columns ``statistic``, ``pvalue``,
        ``df_constraint``, ``df_denom``, ``wald``, ``level``.
    """

    def __init__(self, table):
        self.table = table


class MixedSpec:
    """A mixed model named for the error tables, not yet fitted: formula and grouping terms.

    :func:`~orientreg.diagnostics.error_table` and
    :func:`~orientreg.diagnostics.compare_models` take it as a value of
    ``models=`` beside formula strings, and fit
    :class:`MixedBezierRegression` at every degree (and, out of sample, on
    every training fold) themselves.

    Parameters
    ----------
    formula : str
        Fixed effects, right-hand side, e.g. ``"~ C(task)"``.
    groups : str or list of str
        Grouping terms, e.g. ``["subject", "subject:task"]``.
    reml : bool, default True
        REML (default) or ML fit.

    Notes
    -----
    In sample, every trial is predicted *conditionally*: fixed effects plus
    the BLUPs of its person (and cell), the model's fitted values for the
    people it has seen (as statsmodels' ``MixedLMResults.fittedvalues``),
    comparable with the paper's in-sample rows such as the Subject
    Predictor.  Out of sample, a held-out trial gets the BLUPs of the levels
    the training folds saw and zero for the others: under leave one subject
    out that is the *marginal* prediction ``X B`` (a new person); under leave
    one task out it keeps the person's effect but not the unseen
    person-by-task cell's.

    Examples
    --------
    >>> MixedSpec("~ C(task)", groups=["subject", "subject:task"])
    MixedSpec('~ C(task)', groups=['subject', 'subject:task'])
    """

    def __init__(self, formula, groups, reml=True):
        if not isinstance(formula, str):
            raise ValueError(f"MixedSpec: the formula must be a string; got {formula!r}")
        if isinstance(groups, str):
            groups = [groups]
        groups = list(groups)
        if not groups or not all(isinstance(g, str) for g in groups):
            raise ValueError(f"MixedSpec: groups must be one or more column names; got {groups!r}")
        self.formula, self.groups, self.reml = formula, groups, bool(reml)

    def __repr__(self):
        reml = "" if self.reml else ", reml=False"
        return f"MixedSpec({self.formula!r}, groups={self.groups!r}{reml})"

    def fit(self, data, degree=2):
        """Fit the model to ``data`` (SlerpResiduals) at one degree.

        Returns
        -------
        MixedBezierRegressionResults
        """
        mod = MixedBezierRegression.from_formula(self.formula, data, groups=self.groups,
                                                 degree=degree)
        return mod.fit(reml=self.reml)

    @staticmethod
    def predict_known(res, exog):
        """Control points (m, k, 3): ``X B`` plus the BLUPs of the levels the fit saw.

        Levels of ``exog`` that the fit never saw contribute zero (a new
        person, a new cell): the conditional prediction where it exists,
        the marginal one elsewhere.
        """
        mod = res.model
        X, index = mod._design_for(exog)
        Y = X @ res.params.to_numpy()
        for lev in range(len(mod.groups)):
            pos = res._level_rows(exog, index, lev, new_ok=True)
            known = pos >= 0
            Y[known] += res._blup[lev][pos[known]]
        return Y.reshape(X.shape[0], mod.n_control, 3)
