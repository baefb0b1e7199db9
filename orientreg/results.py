"""Results of a :class:`~orientreg.model.BezierRegression` fit.

Estimates and tests come from statsmodels' ``MultivariateLS`` (through
:mod:`orientreg.compat`) and are relabelled with the design's column names
(rows) and the control-point coordinates ``P1_x, P1_y, ...`` (columns).  On
top of them the results predict control points, quaternion trajectories
(step 10 of the pipeline, Faraway & Choe 2009):

.. math:: q(t) = \\mathrm{slerp}(q_{start}, q_{end}, \\alpha(t)) *
          \\exp\\Big(\\sum_{m=1}^{d-1} P_m B_m^d(t)\\Big),

and simulate the variation about them.
"""

import copy
import warnings

import numpy as np
import pandas as pd
from scipy import stats

from orientreg import _synthesis as synth
from orientreg._design import MarginalityWarning, term_hypotheses
from orientreg._display import SummaryDisplay
from orientreg._base import (ControlPointResults, TrajectoryPrediction, check_n_frames, header_rows,
                             median_max, summary_header)
from orientreg._ragged import curve_distance, layout
from orientreg._validation import first_ids, integer
from orientreg import compat
from orientreg import bands as _bands
from orientreg import quaternion as oq
from orientreg._progress import progress as _progress
from orientreg._checking import checked
from orientreg.contrast import results_contrast_curve

__all__ = ["BezierRegressionResults", "MarginalityWarning", "MVTestResults", "wald_f"]


def wald_f(W, r, p, nu):
    """F approximation of a multivariate Wald statistic: ``(F, df_denom, pvalue)``.

    ``W`` tests ``r`` rows of coefficients over ``p`` responses with a
    covariance estimated on ``nu`` degrees of freedom, so that ``W / nu`` is a
    Hotelling-Lawley trace.  One row (or one response): Hotelling's T2,
    ``F = W (nu - p + 1) / (r p nu)`` on ``(r p, nu - p + 1)``, exact for a
    balanced normal design.  Several rows: McKeon's (1974) approximation of the
    Hotelling-Lawley trace (statsmodels' and SAS's), with ``m = (nu - p - 1) / 2``,
    ``b = (p + 2m)(r + 2m) / (2 (2m + 1)(m - 1))``, ``c = (2 + (p r + 2) / (b - 1)) / (2m)``,
    ``F = (W / nu) / c (4 + (p r + 2) / (b - 1)) / (p r)`` on
    ``(p r, 4 + (p r + 2) / (b - 1))``; where ``m <= 1`` it is undefined and the
    Hotelling form is used (conservative).  The p-value is NaN when
    ``nu < p``.

    Parameters
    ----------
    W : float
        The Wald statistic.
    r : int
        Rows of the hypothesis (design columns of the term).
    p : int
        Response coordinates.
    nu : float
        Degrees of freedom of the covariance estimate (``df_resid``, or the
        containment df of a mixed model's level).

    Returns
    -------
    F, df_denom, pvalue : float
        On ``(r p, df_denom)`` degrees of freedom.

    Examples
    --------
    >>> F, d2, pv = wald_f(12.0, 1, 3, 20)
    >>> round(F, 4), d2
    (3.6, 18.0)
    """
    q = r * p
    d2 = nu - p + 1
    m = (nu - p - 1) / 2.0
    if r > 1 and p > 1 and m > 1:
        b = (p + 2 * m) * (r + 2 * m) / (2 * (2 * m + 1) * (m - 1))
        c = (2 + (q + 2) / (b - 1)) / (2 * m)
        d2 = 4 + (q + 2) / (b - 1)
        F = (W / nu) / c * d2 / q
        return float(F), float(d2), float(stats.f.sf(F, q, d2))
    if d2 <= 0:
        return float(W / q), float(d2), float("nan")
    F = W * d2 / (q * nu)
    return float(F), float(d2), float(stats.f.sf(F, q, d2))


class MVTestResults(SummaryDisplay, compat.MultivariateTestResults):
    """The MANOVA tests of :meth:`BezierRegressionResults.mv_test`.

    statsmodels' ``MultivariateTestResults`` (same attributes, ``res["C(task)"]["stat"]``,
    ``summary()``, ``summary_frame``), shown by its summary: as text by ``print`` and
    ``repr``, as HTML tables in a notebook (statsmodels' own class has no HTML form, so
    a notebook showed a bare repr).
    """

    def __init__(self, results, endog_names, exog_names, header=None):
        super().__init__(results, endog_names, exog_names)
        self._header = header

    def summary(self, show_contrast_L=False, show_transform_M=False, show_constant_C=False):
        """statsmodels' summary of the tests, after the header of the fitted model.

        Parameters are those of statsmodels' ``MultivariateTestResults.summary``.

        Returns
        -------
        statsmodels.iolib.summary2.Summary

        Examples
        --------
        >>> print(_example_results().mv_test().summary())  # doctest: +ELLIPSIS
                     BezierRegression MANOVA...
        Method:            MANOVA...
        """
        base = super().summary(show_contrast_L, show_transform_M, show_constant_C)
        return base if self._header is None else compat.summary2_header(base, *self._header)

    def __repr__(self):
        return self._text()


class BezierRegressionResults(SummaryDisplay, TrajectoryPrediction, ControlPointResults):
    """Estimates, tests, summaries and predictions of a :class:`BezierRegression`.

    Not built directly: :meth:`BezierRegression.fit` returns it.

    Attributes
    ----------
    model : BezierRegression
    params, bse, tvalues, pvalues : pandas.DataFrame, shape (n_exog, 3 k)
        Rows are the design columns as patsy names them (``Intercept``,
        ``C(task)[T.t02]``), columns the control-point coordinates.
    fittedvalues, resid : ndarray, shape (n_trials, k, 3)
        Fitted control points and control points minus fit.
    cov_resid : pandas.DataFrame, shape (3 k, 3 k)
        Residual covariance, residual SSCP over ``df_resid``.
    rsquared : pandas.Series
        Per coordinate; centred when the design has a constant.
    nobs, df_resid, df_model : int
    cov_type : str
        ``"nonrobust"`` (trials independent), or the robust covariance of
        ``fit(cov_type=...)`` behind ``bse``, ``tvalues``, ``pvalues``,
        ``conf_int()``, ``cov_params()`` and ``wald_test_terms()``.
    cov_kwds : dict or None
    n_groups : tuple of int or None
        Clusters per grouping.
    df_resid_inference : int or None
        Denominator df of t and F tests under a robust covariance (``G - 1``
        for cluster covariance).
    speed_profile : pandas.Series
        The training data's average speed profile on its grid, used when no
        speed is given: the mean of ``data.alpha`` over trials, else the mean
        of the trials' Beta CDFs (columns ``beta_a``, ``beta_b``), else
        constant speed ``alpha(t) = t``.

    Examples
    --------
    >>> from orientreg.model import BezierRegression
    >>> from orientreg.residuals import SlerpResiduals
    >>> rng = np.random.default_rng(1)
    >>> t = np.linspace(0, 1, 20)
    >>> Z = np.sin(np.pi * t)[None, :, None] * rng.normal(0.2, 0.05, (30, 1, 3))
    >>> sr = SlerpResiduals(Z, trials=pd.DataFrame({"g": ["a", "b", "c"] * 10}))
    >>> res = BezierRegression.from_formula("~ C(g)", sr).fit()
    >>> list(res.params.columns)
    ['P1_x', 'P1_y', 'P1_z']
    >>> res.predict(pd.DataFrame({"g": ["b"]})).shape
    (1, 1, 3)
    >>> q = res.predict_trajectory(pd.DataFrame({"g": ["a", "c"]}),
    ...                            start=[0, 0, 0, 1.0], end=[0, 0, 0.6, 0.8])
    >>> q.shape
    (2, 50, 4)
    """

    # covariance of the coefficients, set by ``fit(cov_type=...)``
    cov_type = "nonrobust"
    # the options it was computed with (group names, corrections)
    cov_kwds = None
    # clusters per grouping (cluster covariance only)
    n_groups = None
    # denominator degrees of freedom of t and F tests under a robust
    # covariance: ``G - 1`` for cluster covariance, else ``df_resid``
    # (statsmodels' ``df_resid_inference``); None for "nonrobust"
    df_resid_inference = None
    _robust_cov = None

    def __init__(self, model, sm_results):
        self._set_estimates(model, sm_results)
        n, k = self.nobs, model.n_control
        X = model.exog.to_numpy()
        Y = model.endog.to_numpy()
        Yhat = X @ self.params.to_numpy()
        self.fittedvalues = Yhat.reshape(n, k, 3)
        self.resid = (Y - Yhat).reshape(n, k, 3)
        ssr = ((Y - Yhat) ** 2).sum(axis=0)
        tss = ((Y - Y.mean(axis=0)) ** 2).sum(axis=0) if self.k_constant else (Y**2).sum(axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.rsquared = pd.Series(1.0 - ssr / tss, index=model.endog_names, name="rsquared")
        self._xtx_inv = np.linalg.inv(X.T @ X)

        self._set_training_curves(model)

    @classmethod
    def _from_moments(cls, model, xtx, xty, yty, ysum, alpha_mean):
        """Results from the sufficient statistics of the fit, without per-trial data.

        The path of :meth:`orientreg.dask.DaskTrajectorySet.fit`: ``model``
        carries the design (``exog``, names, design info, basis) but no
        responses; ``xtx``, ``xty``, ``yty`` are ``X'X``, ``X'Y``, ``Y'Y``,
        ``ysum`` the column sums of ``Y`` (for ``rsquared``) and
        ``alpha_mean`` the training trials' mean speed profile on
        ``model.data.t``.  Estimates, covariances and MANOVA tests are
        statsmodels' (:func:`orientreg.compat.multivariate_ls_from_moments`);
        ``fittedvalues``, ``resid`` and the within-curve deviations are not
        set (a subclass says what needs them).
        """
        sm = compat.multivariate_ls_from_moments(xtx, xty, yty, model.nobs, model.exog,
                                                 model.endog_names)
        self = cls.__new__(cls)
        self._set_estimates(model, sm)
        ysum = np.asarray(ysum, dtype=float)
        ssr = np.diag(self.cov_resid.to_numpy()) * self.df_resid
        tss = np.diag(yty) - (ysum**2 / self.nobs if self.k_constant else 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.rsquared = pd.Series(1.0 - ssr / tss, index=model.endog_names, name="rsquared")
        self._xtx_inv = np.linalg.inv(xtx)
        self._set_speed_profile(model.data.t, alpha_mean)
        return self

    def _set_estimates(self, model, sm_results):
        """The estimates of a statsmodels ``MultivariateLS`` fit, relabelled."""
        self.model = model
        self._sm = sm_results
        xn, yn = model.exog_names, model.endog_names
        self.nobs = int(model.nobs)
        self.df_resid = int(sm_results.df_resid)
        self.df_model = int(len(xn) - sm_results.model.k_constant)
        self.k_constant = int(sm_results.model.k_constant)
        with np.errstate(divide="ignore", invalid="ignore"):  # zero-variance responses
            frames = {
                name: pd.DataFrame(np.asarray(getattr(sm_results, name), dtype=float), index=xn, columns=yn)
                for name in ("params", "bse", "tvalues", "pvalues")
            }
        self.params = frames["params"]
        self.bse = frames["bse"]
        self.tvalues = frames["tvalues"]
        self.pvalues = frames["pvalues"]
        self.cov_resid = pd.DataFrame(np.asarray(sm_results.cov_resid, dtype=float), index=yn, columns=yn)

    # ------------------------------------------------------------------ estimates

    def conf_int(self, alpha=0.05):
        """Confidence intervals for the coefficients (Student t, ``df_resid``).

        Parameters
        ----------
        alpha : float, default 0.05
            Coverage ``1 - alpha``.

        Returns
        -------
        pandas.DataFrame
            Index ``(response, term)`` (statsmodels' order: response major),
            columns ``lower``, ``upper``.

        Examples
        --------
        >>> res = _example_results()
        >>> res.conf_int().loc[("P1_x", "Intercept")].index.tolist()
        ['lower', 'upper']
        """
        if self._robust_cov is None:
            ci = np.asarray(self._sm.conf_int(alpha=alpha), dtype=float)
        else:  # t with df_resid_inference, as statsmodels' robust OLS with use_t
            q = stats.t.ppf(1.0 - alpha / 2.0, self.df_resid_inference)
            b, se = self.params.to_numpy().T.ravel(), self.bse.to_numpy().T.ravel()
            ci = np.c_[b - q * se, b + q * se]
        index = pd.MultiIndex.from_product(
            [self.model.endog_names, self.model.exog_names], names=["response", "term"]
        )
        return pd.DataFrame(ci.reshape(-1, 2), index=index, columns=["lower", "upper"])

    def cov_params(self):
        """Covariance of the stacked coefficients (statsmodels' ``cov_params``).

        Returns
        -------
        pandas.DataFrame, shape (3 k n_exog, 3 k n_exog)
            Index and columns ``(response, term)``, response major.  With
            ``fit(cov_type=...)`` the robust covariance, cross-response
            blocks included.

        Examples
        --------
        >>> res = _example_results()
        >>> res.cov_params().shape
        (9, 9)
        """
        index = pd.MultiIndex.from_product(
            [self.model.endog_names, self.model.exog_names], names=["response", "term"]
        )
        cov = self._sm.cov_params() if self._robust_cov is None else self._robust_cov
        return pd.DataFrame(np.asarray(cov, dtype=float), index=index, columns=index)

    def contrast_curve(self, contrast, level=0.95, t=None, band="max-t"):
        """Effect curve of a contrast, with pointwise and simultaneous bands.

        Parameters
        ----------
        contrast : array_like, shape (r, n_exog), or dict
            Rows of a contrast of the design columns, or ``{term: levels}``
            for a factor term: the curves of ``levels[1:]`` minus that of
            ``levels[0]``.
        level : float, default 0.95
        t : array_like, optional
            Times; default the training grid.
        band : {"max-t", "scheffe"}, default "max-t"
            Simultaneous band (see :func:`orientreg.contrast.contrast_curve`).

        Returns
        -------
        orientreg.contrast.ContrastCurve

        See Also
        --------
        orientreg.contrast.contrast_curve : the statistics and bands.

        Examples
        --------
        >>> res = _example_results()
        >>> res.contrast_curve({"C(g)": ["a", "b"]}).effect.shape
        (20, 1, 3)
        """
        return results_contrast_curve(self, contrast, level=level, t=t, band=band)

    def get_robustcov_results(self, cov_type="cluster", **kwargs):
        """The same fit with another covariance of the coefficients (no refit).

        Parameters
        ----------
        cov_type : str
            As :meth:`BezierRegression.fit`.
        **kwargs
            Its ``cov_kwds`` (``groups=``, ``use_correction=``,
            ``df_correction=``), as statsmodels'
            ``OLSResults.get_robustcov_results``.

        Returns
        -------
        BezierRegressionResults
            A new results object; this one is unchanged.

        Examples
        --------
        >>> res = _example_results()
        >>> rob = res.get_robustcov_results("HC1")
        >>> rob.cov_type, res.cov_type
        ('HC1', 'nonrobust')
        """
        out = copy.copy(self)
        opts = self.model._robust_options(cov_type, kwargs)
        if cov_type == "nonrobust":
            raise ValueError("cov_type='nonrobust' is the default fit: use model.fit()")
        out._use_robust_cov(*opts)
        return out

    def _use_robust_cov(self, cov_type, groups, use_correction=True, df_correction=True):
        """Replace the covariance of the coefficients by a robust one (see ``fit``)."""
        mod = self.model
        X = mod.exog.to_numpy()
        U = self.resid.reshape(self.nobs, -1)
        codes = None if groups is None else [c for _, c in groups]
        cov, n_groups = compat.robust_cov_vec(X, U, cov_type, codes, use_correction)
        k, p = len(mod.exog_names), len(mod.endog_names)
        self.cov_type = cov_type
        self.cov_kwds = {"use_correction": use_correction}
        if groups is not None:
            self.cov_kwds.update(groups=[name for name, _ in groups], df_correction=df_correction)
            self.n_groups = n_groups
        self.df_resid_inference = (
            min(n_groups) - 1 if groups is not None and df_correction else self.df_resid
        )
        self._robust_cov = cov
        self._cluster_codes = codes[0] if codes is not None and len(codes) == 1 else None
        xn, yn = mod.exog_names, mod.endog_names
        var = np.diag(cov).reshape(p, k).T
        if (var < 0).any():
            bad = [f"{yn[j]}:{xn[i]}" for i, j in np.argwhere(var < 0)]
            warnings.warn(
                f"the {cov_type} covariance has negative variances for {first_ids(bad)}"
                + (f" and {len(bad) - 10} more" if len(bad) > 10 else "")
                + " (two-way clustering V0 + V1 - V01 need not be positive definite, "
                "typically when a grouping has few clusters or is saturated by the "
                "design); their bse, tvalues and pvalues are NaN",
                compat.ValueWarning, stacklevel=3,
            )
        with np.errstate(divide="ignore", invalid="ignore"):
            bse = np.sqrt(np.where(var < 0, np.nan, var))
            tvalues = self.params.to_numpy() / bse
            pvalues = 2.0 * stats.t.sf(np.abs(tvalues), self.df_resid_inference)
        self.bse = pd.DataFrame(bse, index=xn, columns=yn)
        self.tvalues = pd.DataFrame(tvalues, index=xn, columns=yn)
        self.pvalues = pd.DataFrame(pvalues, index=xn, columns=yn)

    def _term_hypotheses(self, typ, skip_intercept_test, warn=True):
        """``[name, L]`` per term (see :func:`term_hypotheses`), Type II in the
        ``(X'X)^{-1}`` metric."""
        mod = self.model
        return term_hypotheses(mod.design_info, mod.exog_names, typ, self._xtx_inv,
                               skip_intercept_test, warn=warn)

    def mv_test(self, hypotheses=None, skip_intercept_test=False, typ=None):
        """MANOVA tests (Wilks, Pillai, Hotelling-Lawley, Roy) per formula term.

        Parameters
        ----------
        hypotheses : list, optional
            As statsmodels' ``MultivariateLSResults.mv_test``.  Default: one
            test per formula term (``"Intercept"``, ``"C(task)"``, ...), or per
            design column for the array form.
        skip_intercept_test : bool, default False
        typ : {None, 2, 3}, default None
            Which hypothesis per term (statsmodels' ``anova_lm(typ=...)``
            names).  None (today's default, statsmodels' ``mv_test``) and 3:
            the term's own coefficients are zero, given every other term
            (Type III; a main effect then means "averaged over the other
            factors" only under sum-to-zero contrasts, ``C(x, Sum)``).  2:
            Type II, the term adjusted for the terms that do not contain it
            (respects marginality, does not depend on the coding; no
            intercept test).

        Returns
        -------
        MVTestResults
            statsmodels' ``MultivariateTestResults``, shown as HTML tables in a
            notebook; ``res.mv_test()["C(task)"]["stat"]`` is the table of
            statistics.

        Warns
        -----
        MarginalityWarning
            ``typ`` None or 3 and a term is contained in a higher-order term
            whose other categorical factors have treatment contrasts: its
            test is then of a conditional effect (for ``~ C(block) * C(pod)``
            on the grasp study, C(pod)'s Wilks F is 1.6 under treatment
            coding, 16.4 under sum coding and 16.2 as Type II).

        Notes
        -----
        MANOVA assumes independent trials with one residual covariance,
        whatever ``fit(cov_type=...)`` was: with trials nested in people, a
        test of a person-level covariate is far too liberal (see
        :meth:`wald_test_terms` with cluster covariance, or the mixed model).

        Examples
        --------
        >>> res = _example_results()
        >>> mv = res.mv_test()
        >>> list(mv.results)
        ['Intercept', 'C(g)']
        >>> mv["C(g)"]["stat"].index[0]
        "Wilks' lambda"
        >>> list(res.mv_test(typ=2).results)
        ['C(g)']
        """
        mod = self.model
        p = len(mod.endog_names)
        if self.df_resid < p:
            raise ValueError(
                f"MANOVA needs at least as many residual degrees of freedom as response "
                f"columns ({p}); this fit has {self.df_resid}"
            )
        given = hypotheses is not None
        if hypotheses is None:
            hypotheses = [[n, L, None] for n, L in self._term_hypotheses(typ, skip_intercept_test)]
            empty = [n for n, L, _ in hypotheses if np.asarray(L).shape[0] == 0]
            if empty:
                raise ValueError(
                    f"term(s) {empty} have no columns in the design (a factor with a single "
                    "level, such as a study with one subject): there is nothing to test"
                )
        elif typ is not None:
            raise ValueError("give hypotheses or typ, not both")
        mv = self._sm.mv_test(hypotheses)
        method = ("MANOVA (given hypotheses)" if given else
                  {None: "MANOVA", 2: "MANOVA (Type II)", 3: "MANOVA (Type III)"}.get(typ, "MANOVA"))
        header = (f"{type(mod).__name__} MANOVA", header_rows(self, method),
                  [("No. Observations:", self.nobs), ("Df Residuals:", self.df_resid)])
        return MVTestResults(mv.results, mv.endog_names, mv.exog_names, header=header)

    def wald_test_terms(self, skip_intercept_test=False, typ=None):
        """Joint Wald F test of each formula term over all control-point coordinates.

        For a term with ``q`` design columns the hypothesis is ``L B = 0``
        for all ``p`` response columns at once (``q p`` constraints), tested
        with the covariance of ``fit(cov_type=...)``, cross-response blocks
        included.  With the default nonrobust covariance ``W / df_resid``
        (``W`` the Wald statistic) is the Hotelling-Lawley trace, referred to
        Hotelling's T2 for one column (``F = W (nu - p + 1) / (p nu)`` on
        ``(p, nu - p + 1)``, exact for normal trials) and to McKeon's F for
        several (:func:`wald_f`; equal to statsmodels' MANOVA row).  With
        a robust covariance: ``F = W / J``, ``J`` the rank of the
        constraints' covariance, on ``(J, df_resid_inference)`` degrees of
        freedom, as statsmodels' ``wald_test`` (for cluster covariance
        ``df_denom = G - 1``, ``G`` the number of clusters, the smaller for
        two-way).  ``F = W / J`` on ``(J, N - k)`` with the nonrobust
        covariance (the form used before) rejected a null factor in 11.8-14.8%
        of studies at 5% with 12 independent trials, 6.8-9.0% with 24;
        Hotelling / McKeon 4.2-6.8% (``benchmarks/bench_fixed_wald.py
        --iid``).

        Parameters
        ----------
        skip_intercept_test : bool, default False
        typ : {None, 2, 3}, default None
            The hypothesis per term, as in :meth:`mv_test`.

        Returns
        -------
        statsmodels.stats.contrast.WaldTestResults
            ``.table``: DataFrame indexed by term name with columns
            ``statistic``, ``pvalue``, ``df_constraint``, ``df_denom``.

        Warns
        -----
        statsmodels ValueWarning
            The constraints' covariance is rank deficient (a cluster
            covariance has rank at most ``G - 1``, so a term with
            ``q p > G - 1`` constraints cannot be tested fully): the test uses
            the generalised inverse and ``J`` = its rank.
        MarginalityWarning
            As :meth:`mv_test`.

        Notes
        -----
        With cluster covariance by person the test covers person-level
        variation, but it is approximate: with few clusters and several
        constraints the F reference over-rejects (a pure-noise person-level
        covariate with 20 people and 3 coordinates: about 20% at nominal 5%,
        16% with ``cov_type="cluster-crv3"``; ``benchmarks/bench_clustered.py``).
        With ``cov_type="cluster-cr2"`` each term gets the approximate
        Hotelling T2 test of Pustejovsky and Tipton (2018, "HTZ"): ``F = Q
        (eta - q + 1) / (eta q)`` on ``(q, eta - q + 1)`` df, ``Q`` the Wald
        statistic with the CR2 covariance and ``eta`` matched to that
        covariance's variability under independent homoscedastic errors
        (``df_denom`` is then not an integer; equal to R's clubSandwich
        ``Wald_test(..., test = "HTZ")``, ``tests/results/``).  With the default nonrobust
        covariance this is a Wald test assuming independent trials (not the
        MANOVA of :meth:`mv_test`).

        Examples
        --------
        >>> res = _example_results()
        >>> res.wald_test_terms().table.columns.tolist()
        ['statistic', 'pvalue', 'df_constraint', 'df_denom']
        >>> res.wald_test_terms().table.index.tolist()
        ['Intercept', 'C(g)']
        """
        mod = self.model
        p = len(mod.endog_names)
        B = self.params.to_numpy()
        V = self.cov_params().to_numpy()
        df_denom = self.df_resid if self.df_resid_inference is None else self.df_resid_inference
        rows = []
        names = []
        for name, L in self._term_hypotheses(typ, skip_intercept_test):
            R = np.kron(np.eye(p), L)  # on vec(B), response major
            theta = (L @ B).T.ravel()
            C = R @ V @ R.T
            J = int(np.linalg.matrix_rank(C))
            if J < R.shape[0]:
                warnings.warn(
                    f"term {name}: covariance of constraints does not have full rank. The "
                    f"number of constraints is {R.shape[0]}, but rank is {J}"
                    + (f" (at most G - 1 = {min(self.n_groups) - 1} with {min(self.n_groups)} clusters)"
                       if self.n_groups else ""),
                    compat.ValueWarning, stacklevel=2,
                )
            if J == 0:
                rows.append([np.nan, np.nan, 0, df_denom])
            elif self.cov_type == "cluster-cr2" and J == R.shape[0]:
                F, d2, pv, _ = compat.htz_test(mod.exog.to_numpy(), self._cluster_codes, R, theta, V)
                rows.append([F, pv, J, d2])
            elif self.cov_type == "nonrobust" and J == R.shape[0]:
                F, d2, pv = wald_f(float(theta @ np.linalg.solve(C, theta)), L.shape[0], p, df_denom)
                rows.append([F, pv, J, d2])
            else:
                F = float(theta @ np.linalg.pinv(C) @ theta) / J
                rows.append([F, float(stats.f.sf(F, J, df_denom)), J, df_denom])
            names.append(name)
        table = pd.DataFrame(rows, index=names,
                             columns=["statistic", "pvalue", "df_constraint", "df_denom"])
        table["df_constraint"] = table["df_constraint"].astype(int)
        return compat.WaldTestResults(None, "F", None, table=table)

    # ------------------------------------------------------------------ summary
    def summary(self, alpha=0.05, title=None):
        """Summary tables: model information, curve fit, coefficients.

        Parameters
        ----------
        alpha : float, default 0.05
            For the confidence intervals of the coefficient table.
        title : str, optional

        Returns
        -------
        statsmodels.iolib.summary.Summary
            With ``as_text()``, ``as_html()``, ``as_latex()``.

        Examples
        --------
        >>> res = _example_results()
        >>> print(res.summary().as_text())  # doctest: +ELLIPSIS
        BezierRegression Results...
        """
        mod = self.model
        approx, this, slerp, null = self._curve_error_figures()
        k = mod.n_control
        smry = compat.Summary()
        summary_header(smry, self, "Least Squares", [("Covariance Type:", self.cov_type)], [
            ("No. Observations:", self.nobs),
            ("Df Residuals:", self.df_resid),
            ("Df Model:", self.df_model),
            ("Control points:", k),
            ("Speed:", mod.data.speed),
            ("Trial grid:", f"{mod.data.n_points} points"),
        ], title=title, date=True)
        # the rows of the paper's Table 1 (orientreg.diagnostics.error_table)
        compat.summary_header(
            smry, "Curve error: median over trials of max over time (radians)",
            [("Approximation:", f"{approx:.4f}"), ("This model:", f"{this:.4f}")],
            [(f"Slerp - {str(mod.data.speed).capitalize()}:", f"{slerp:.4f}"),
             ("Null:", f"{null:.4f}")])
        rsq = compat.SimpleTable(
            [[f"{v:.4f}".replace("-0.0000", "0.0000") for v in self.rsquared.to_numpy()]],  # no "-0"
            headers=list(mod.endog_names),
            stubs=["R-squared"],
        )
        smry.tables.append(rsq)
        ci = self.conf_int(alpha=alpha).to_numpy().reshape(
            len(mod.endog_names), len(mod.exog_names), 2
        )
        smry.tables.append(
            compat.coefficient_table(
                self.params.to_numpy(), self.bse.to_numpy(), self.tvalues.to_numpy(),
                self.pvalues.to_numpy(), ci, mod.exog_names, mod.endog_names, alpha,
            )
        )
        smry.add_extra_txt([self._cov_note()])
        return smry

    def _curve_error_figures(self):
        """The summary's curve errors (medians over trials): approximation, this
        model, the slerp, the null model."""
        mod = self.model
        err = self.curve_errors()
        Z = mod.data.tangent
        null = mod.evaluate(mod.control_points.mean(axis=0))
        return (median_max(err["approximation"].to_numpy()), median_max(err["model"].to_numpy()),
                median_max(curve_distance(Z)), median_max(curve_distance(Z, null)))

    def _cov_note(self):
        """What the standard errors cover, for the summary."""
        if self.cov_type == "nonrobust":
            # no underscores or braces: the note reaches LaTeX reports as prose
            return ("Standard errors assume independent trials with one residual covariance: "
                    "they ignore person-level variation (trials nested in people); for "
                    "errors clustered by person, fit with the cluster covariance type.")
        if self.cov_type == "cluster-crv3":
            return (f"Standard errors by the leave-one-cluster-out jackknife (CRV3) over "
                    f"{self.cov_kwds['groups'][0]} ({self.n_groups[0]} clusters); t tests on "
                    f"{self.df_resid_inference} df. They allow any correlation of the trials "
                    "within a cluster and between coordinates.")
        if self.cov_type == "cluster-cr2":
            return (f"Standard errors by the bias-reduced cluster covariance CR2 (Bell and "
                    f"McCaffrey) over {self.cov_kwds['groups'][0]} ({self.n_groups[0]} clusters); "
                    f"t tests on {self.df_resid_inference} df; term tests: the approximate "
                    "Hotelling T2 (HTZ) of Pustejovsky and Tipton with estimated df.")
        if self.cov_type == "cluster":
            groups = " and ".join(f"{n} ({g} clusters)" for n, g in zip(self.cov_kwds["groups"], self.n_groups))
            way = "two-way " if len(self.n_groups) == 2 else ""
            return (f"Standard errors {way}cluster-robust by {groups} (CRV1"
                    + (", statsmodels' small-sample correction" if self.cov_kwds["use_correction"] else "")
                    + f"); t tests on {self.df_resid_inference} df. They allow any correlation "
                    "of the trials within a cluster and between coordinates.")
        return (f"Standard errors heteroscedasticity-robust ({self.cov_type}); trials still "
                "assumed independent.")

    def __repr__(self):
        return f"<BezierRegressionResults: {self.model!r}>"

    # ------------------------------------------------------------------ prediction
    @checked
    def predict(self, exog=None):
        """Predicted control points for new trials.

        Parameters
        ----------
        exog : pandas.DataFrame, optional
            Trial covariates (formula model: the columns the formula uses) or
            design columns (array model; an ndarray also works).  Default: the
            training trials.

        Returns
        -------
        ndarray, shape (m, k, 3)

        Raises
        ------
        ValueError
            Missing columns, factor levels the fit never saw, missing values.

        Examples
        --------
        >>> res = _example_results()
        >>> res.predict(pd.DataFrame({"g": ["a", "b"]})).shape
        (2, 1, 3)
        """
        if exog is None:
            return self.fittedvalues.copy()
        X, _ = self.model._design_for(exog)
        return (X @ self.params.to_numpy()).reshape(X.shape[0], self.model.n_control, 3)

    @checked
    def predict_trajectory(self, exog, start, end, n_frames=50, speed=None,
                           speed_model=None, duration_model=None, fs=25.0):
        """Predicted orientation trajectories between given endpoints.

        Parameters
        ----------
        exog : pandas.DataFrame, shape (m, ...)
            Covariates of the new trials (as for :meth:`predict`).
        start, end : array_like, shape (4,) or (m, 4)
            Start and end orientations ``[x, y, z, w]`` (normalised here),
            one for all rows or one per row.
        n_frames : int, default 50
            Frames per trajectory, at relative times ``i / (n_frames - 1)``;
            ignored with a ``duration_model``.
        speed : None, BetaSpeedProfile, (a, b) or list of BetaSpeedProfile
            Speed profile ``alpha(t)``.  None: the training data's average
            profile (:attr:`speed_profile`, interpolated linearly).
        speed_model : object, optional
            ``speed_model.predict(exog)`` gives one BetaSpeedProfile per row
            (the timing-models protocol); exclusive with ``speed``.
        duration_model : object, optional
            ``duration_model.predict(exog)`` gives durations in seconds; each
            row then has ``round(duration * fs) + 1`` frames.
        fs : float, default 25.0
            Frame rate for ``duration_model``.

        Returns
        -------
        ndarray, shape (m, n_frames, 4), or TrajectorySet
            ``q(t) = slerp(start, end, alpha(t)) * expmap(sum_m P_m B_m(t))``.
            A TrajectorySet (ragged; time ``i / fs``; trials = the rows of
            exog, with their labels in column ``row``; durations are
            ``ts.duration``) with a duration_model.  Trial-table columns the
            pipeline derives (``duration``, ``n_frames``, ``beta_a``,
            ``beta_b``) are not copied from exog.

        Notes
        -----
        The first frame is ``start`` and the last ``end`` (to rounding):
        ``alpha`` is exactly 0 and 1 there and the basis functions vanish.
        When ``start . end < 0`` the slerp takes the short way and ends at
        ``-end``, the same orientation; the trajectory stays continuous.

        Examples
        --------
        >>> res = _example_results()
        >>> q = res.predict_trajectory(pd.DataFrame({"g": ["a"]}), [0, 0, 0, 1.0],
        ...                             [0, 0.6, 0, 0.8], n_frames=11)
        >>> np.allclose(q[0, [0, -1]], [[0, 0, 0, 1], [0, 0.6, 0, 0.8]])
        True
        """
        P = self.predict(exog)
        m = P.shape[0]
        _, index = self.model._design_for(exog)
        start = synth.unit_quaternions(start, m, "start")
        end = synth.unit_quaternions(end, m, "end")
        fn = self._speed(speed, speed_model, exog, m)
        if duration_model is None:
            n = check_n_frames(n_frames, m)
            row, _, t, _ = layout(np.full(m, n))
            q = self._compose(P, start, end, row, t, fn)
            return q.reshape(m, n, 4)
        fs = float(fs)
        n = synth.frames_from_durations(duration_model.predict(exog), fs, "duration_model.predict(exog)", (m,))
        row, _, t, offsets = layout(n)
        q = self._compose(P, start, end, row, t, fn)
        trials = self._row_table(exog, index)
        trials.index = pd.RangeIndex(m, name="trial")
        return self._trajectory_set(q, row, offsets, fs, trials)

    @checked
    def simulate(self, exog, start, end, n_sims, seed=None, n_frames=50, speed=None,
                 speed_model=None, duration_model=None, fs=25.0, within=True,
                 parameter_uncertainty=False, return_control_points=False, progress=False):
        """Simulate trajectories with the variation the fitted model describes.

        Parameters
        ----------
        exog, start, end, n_frames, speed, speed_model, duration_model, fs
            As :meth:`predict_trajectory`; a speed or duration model is
            *simulated* (its ``simulate(exog, n_sims, seed)``, given this
            method's generator) rather than
            predicted.
        n_sims : int
            Simulations per row of exog.
        seed : None, int, numpy.random.SeedSequence or numpy.random.Generator
            As :func:`numpy.random.default_rng` (a Generator is used as it is).
        within : bool, default True
            Add within-curve variation (see Notes).
        parameter_uncertainty : bool, default False
            Scale the covariance by ``1 + x (X'X)^{-1} x'`` (the prediction
            variance of a new trial, including coefficient uncertainty).
        return_control_points : bool, default False
            Also return the drawn control points.
        progress : bool, default False
            Report the stages (drawing, composing) with elapsed times on stderr.

        Returns
        -------
        ndarray, shape (n_sims, m, n_frames, 4), or TrajectorySet
            A TrajectorySet of ``n_sims * m`` trials (columns ``sim``, ``row``,
            plus exog's as in :meth:`predict_trajectory`) with a duration_model.
        control_points : ndarray, shape (n_sims, m, k, 3)
            Only with ``return_control_points=True``.

        Notes
        -----
        Control points are drawn as ``N(predict(exog), cov_resid)``.  Curves
        are not exactly Bezier curves: with ``within=True`` each simulated
        curve also gets the *within-curve deviation* of a training trial drawn
        at random (with replacement), ``Z_l(u) - C(u; P_l)``, its residual curve
        minus its own least-squares fit, interpolated linearly in relative
        time.  This is a bootstrap of the approximation error, no Gaussian
        process: the deviations keep their real shape and size, are zero at
        both ends (so endpoints are still hit exactly) and are drawn
        independently of the control points.  Random numbers are drawn in a
        fixed order (normals, training trials, speed, duration), so a seed
        reproduces the result.

        Examples
        --------
        >>> res = _example_results()
        >>> sims = res.simulate(pd.DataFrame({"g": ["a"]}), [0, 0, 0, 1.0],
        ...                      [0, 0.6, 0, 0.8], n_sims=5, seed=1, n_frames=11)
        >>> sims.shape
        (5, 1, 11, 4)
        """
        integer(n_sims, "n_sims", 1)
        if speed is not None and speed_model is not None:
            raise ValueError("give speed or speed_model, not both")
        say = _progress(progress, "simulate")
        rng = synth.rng_from(seed)
        X, index = self.model._design_for(exog)
        mean = X @ self.params.to_numpy()  # (m, p)
        m, p = mean.shape
        k = self.model.n_control
        start = synth.unit_quaternions(start, m, "start")
        end = synth.unit_quaternions(end, m, "end")
        if duration_model is None:
            check_n_frames(n_frames, n_sims * m)

        scale = None
        if parameter_uncertainty:
            scale = np.sqrt(1.0 + np.einsum("ij,jk,ik->i", X, self._xtx_inv, X))
        draws = synth.mvn_draw(mean, self.cov_resid.to_numpy(), n_sims, rng, scale)
        P = draws.reshape(n_sims * m, k, 3)  # virtual row r = s * m + i
        pick = rng.integers(self._within.shape[0], size=n_sims * m) if within else None

        R = n_sims * m
        exog_row = np.tile(np.arange(m), n_sims)
        if speed_model is not None:
            a, b = speed_model.simulate(exog, n_sims, rng)
            a = np.asarray(a, dtype=float)
            b = np.asarray(b, dtype=float)
            if a.shape != (n_sims, m) or b.shape != (n_sims, m):
                raise ValueError(
                    f"speed_model.simulate must return (a, b) of shape {(n_sims, m)}; "
                    f"got {a.shape}, {b.shape}"
                )
            if not (np.isfinite(a).all() and np.isfinite(b).all() and (a > 0).all() and (b > 0).all()):
                raise ValueError("speed_model.simulate returned non-positive or non-finite Beta parameters")
            fn = synth.beta_alpha(a.ravel(), b.ravel())
        else:
            base = self._speed(speed, None, exog, m)
            fn = lambda row, t: base(exog_row[row], t)  # noqa: E731

        if duration_model is None:
            n = check_n_frames(n_frames, R)
            n_rows = np.full(R, n)
        else:
            fs = float(fs)
            n_rows = synth.frames_from_durations(
                duration_model.simulate(exog, n_sims, rng), fs,
                "duration_model.simulate(exog, n_sims, rng)", (n_sims, m),
            ).ravel()
        row, _, t, offsets = layout(n_rows)
        say(f"drew {n_sims} x {m} control points; composing {len(row)} frames")
        dev = self._deviation(pick[row], t) if within else None
        q = self._compose(P, start[exog_row], end[exog_row], row, t, fn, dev)
        say("done")

        if duration_model is None:
            out = q.reshape(n_sims, m, n, 4)
        else:
            base_tab = self._row_table(exog, index)
            trials = base_tab.iloc[exog_row].reset_index(drop=True)
            trials.insert(0, "sim", np.repeat(np.arange(n_sims), m))
            trials.index = pd.RangeIndex(R, name="trial")
            out = self._trajectory_set(q, row, offsets, fs, trials)
        if return_control_points:
            return out, draws.reshape(n_sims, m, k, 3)
        return out

    @checked
    def prediction_bands(self, exog, start, end, n_sims=1000, q=(0.05, 0.5, 0.95), seed=None,
                         n_frames=50, speed=None, speed_model=None, within=True,
                         parameter_uncertainty=False):
        """Quantiles of the angular deviation from the mean prediction, per time.

        The "variation that can be expected" about a predicted trajectory:
        :meth:`simulate` draws ``n_sims`` trajectories per row and at every
        relative time the rotation angle between each draw and
        :meth:`predict_trajectory` is summarised by its quantiles.

        Parameters
        ----------
        exog, start, end, n_frames, speed, speed_model, within, parameter_uncertainty
            As :meth:`simulate` (no duration model: bands live on relative time).
        n_sims : int, default 1000
        q : sequence of float, default (0.05, 0.5, 0.95)
        seed : None, int, numpy.random.SeedSequence or numpy.random.Generator

        Returns
        -------
        pandas.DataFrame
            Index ``(row, t)``: exog's row labels and relative times; one
            column per quantile (radians).

        Examples
        --------
        >>> res = _example_results()
        >>> bands = res.prediction_bands(pd.DataFrame({"g": ["a"]}), [0, 0, 0, 1.0],
        ...                               [0, 0.6, 0, 0.8], n_sims=50, seed=0, n_frames=5)
        >>> bands.shape
        (5, 3)
        >>> bool((bands.iloc[[0, -1]] < 1e-12).all().all())
        True
        """
        qs = np.atleast_1d(np.asarray(q, dtype=float))
        if qs.ndim != 1 or not ((qs >= 0) & (qs <= 1)).all():
            raise ValueError(f"q must be quantiles in [0, 1]; got {q!r}")
        sims = self.simulate(
            exog, start, end, n_sims, seed=seed, n_frames=n_frames, speed=speed,
            speed_model=speed_model, within=within, parameter_uncertainty=parameter_uncertainty,
        )
        if speed_model is not None:
            mean = self.predict_trajectory(exog, start, end, n_frames=n_frames, speed_model=speed_model)
        else:
            mean = self.predict_trajectory(exog, start, end, n_frames=n_frames, speed=speed)
        dev = oq.angle(sims, mean[None])  # (n_sims, m, n_frames)
        bands = np.quantile(dev, qs, axis=0)  # (nq, m, n_frames)
        _, index = self.model._design_for(exog)
        m, n = mean.shape[:2]
        t = np.arange(n) / (n - 1.0)
        mi = pd.MultiIndex.from_product([np.asarray(index), t], names=[index.name or "row", "t"])
        return pd.DataFrame(bands.reshape(len(qs), m * n).T, index=mi, columns=pd.Index(qs, name="quantile"))

    @checked
    def simulate_curves(self, exog, n_sims, seed=None, within=True, parameter_uncertainty=True,
                        residuals="gaussian"):
        """Simulated slerp-residual curves of new trials on the training grid.

        Parameters
        ----------
        exog : pandas.DataFrame
            ``m`` rows of covariates.
        n_sims : int
        seed : int, SeedSequence or Generator, optional
        within, parameter_uncertainty : bool, default True
            As :meth:`prediction_band`.
        residuals : {"gaussian", "bootstrap"}, default "gaussian"
            ``"bootstrap"``: instead of Gaussian control points plus a
            deviation, add the *whole* residual curve of a training trial
            drawn at random, ``Z_l - C(u; fitted_l)`` (its control-point
            residual and its within-curve deviation together), which keeps
            the residuals' real distribution (tails, dependence between
            times); with parameter uncertainty a Gaussian term with covariance
            ``x (X'X)^{-1} x' cov_resid`` is added.  ``within`` is then ignored.

        Returns
        -------
        ndarray, shape (n_sims, m, n_points, 3)
            ``C(u; P) + D(u)``: control points ``P ~ N(predict(exog), s^2
            cov_resid)`` (``s^2 = 1 + x (X'X)^{-1} x'`` with parameter
            uncertainty, else 1) evaluated on ``model.data.t``, plus a training
            trial's within-curve deviation drawn at random (with ``within``);
            see :func:`orientreg.bands.draw_curves`.

        Examples
        --------
        >>> res = _example_results()
        >>> res.simulate_curves(pd.DataFrame({"g": ["a"]}), 4, seed=0).shape
        (4, 1, 20, 3)
        """
        integer(n_sims, "n_sims", 1)
        if residuals not in ("gaussian", "bootstrap"):
            raise ValueError(f"residuals must be 'gaussian' or 'bootstrap'; got {residuals!r}")
        X, _ = self.model._design_for(exog)
        basis = self.model.basis_matrix(self.model.data.t)
        if residuals == "bootstrap":
            rng = np.random.default_rng(seed)
            R = self.model.data.tangent - self.model.evaluate(self.fittedvalues)
            R[:, 0] = 0.0
            R[:, -1] = 0.0
            mean = X @ self.params.to_numpy()
            Z = np.einsum("nk,mkc->mnc", basis, mean.reshape(len(mean), -1, 3))[None]
            Z = Z + R[rng.integers(R.shape[0], size=(n_sims, len(mean)))]
            if parameter_uncertainty:
                h = np.sqrt(np.einsum("ij,jk,ik->i", X, self._xtx_inv, X))
                Z += _bands.draw_curves(np.zeros_like(mean), self.cov_resid.to_numpy(), basis,
                                        n_sims, seed=rng, scale=h)
            return Z
        scale = None
        if parameter_uncertainty:
            scale = np.sqrt(1.0 + np.einsum("ij,jk,ik->i", X, self._xtx_inv, X))
        return _bands.draw_curves(X @ self.params.to_numpy(), self.cov_resid.to_numpy(), basis,
                                  n_sims, seed=seed, scale=scale,
                                  within=self._within if within else None)

    @checked
    def prediction_band(self, exog, level=0.95, kind="pointwise", n_sims=2000, seed=None,
                        within=True, parameter_uncertainty=True, cones=False, residuals="gaussian"):
        """Band for the slerp-residual curve of a new trial, pointwise or simultaneous.

        Parameters
        ----------
        exog : pandas.DataFrame
            ``m`` rows of covariates (as :meth:`predict`).
        level : float, default 0.95
        kind : {"pointwise", "simultaneous"}, default "pointwise"
            ``"simultaneous"``: a whole new curve lies inside with probability
            ``level`` (calibrated by the studentised max over time and
            coordinates, see :mod:`orientreg.bands`).
        n_sims : int, default 2000
            Simulated curves per row the band is computed from.
        seed : int, SeedSequence or Generator, optional
        within : bool, default True
            Include the within-curve deviations (bootstrapped from the training
            trials, as :meth:`simulate`).
        parameter_uncertainty : bool, default True
            Scale the control-point covariance by ``1 + x (X'X)^{-1} x'``.
        cones : bool, default False
            Also the orientation cones (largest angle from the mean orientation).
        residuals : {"gaussian", "bootstrap"}, default "gaussian"
            How new curves vary about the mean (see :meth:`simulate_curves`):
            Gaussian control points plus a bootstrapped within-curve
            deviation, or bootstrapped whole residual curves.

        Returns
        -------
        orientreg.bands.PredictionBand
            ``t`` (the training grid), ``mean``, ``lower``, ``upper`` of shape
            (m, n_points, 3).

        Notes
        -----
        The level of variation covered is that of ``cov_resid``: trials about
        the fixed-effects mean *given* the covariates.  When the data hold
        several trials per person and persons differ, a new person's curves
        vary more than that (person-level variation is in neither the
        residual nor the coefficients' uncertainty), so the band is too narrow
        for new people; ``orientreg.prediction_coverage`` measures by how much.
        The band lives in the tangent space of the slerp residuals the model
        was fitted on (relative time, at the speed those residuals used).

        Examples
        --------
        >>> res = _example_results()
        >>> band = res.prediction_band(pd.DataFrame({"g": ["a", "b"]}), kind="simultaneous",
        ...                            n_sims=500, seed=0)
        >>> band.lower.shape, band.kind
        ((2, 20, 3), 'simultaneous')
        >>> bool(np.all(band.lower <= band.mean) and np.all(band.mean <= band.upper))
        True
        """
        draws = self.simulate_curves(exog, n_sims, seed=seed, within=within,
                                     parameter_uncertainty=parameter_uncertainty,
                                     residuals=residuals)
        _, index = self.model._design_for(exog)
        mean = self.model.evaluate(self.predict(exog))
        t = self.model.data.t
        return _bands.band_from_draws(mean, draws, t, level=level, kind=kind, cones=cones, index=index)
