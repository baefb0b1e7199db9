"""Timing models: how fast and how long, from covariates.

A predicted motion needs more than the path's shape.  Faraway & Choe (2009,
section 3.3, steps 3 and 6) model each trial's speed profile with a Beta
distribution function and keep its clock duration "for separate modelling".
This module holds those two separate models:

* :class:`SpeedProfileModel` regresses the per-trial Beta parameters
  ``(a, b)`` on covariates, on a scale that keeps them valid (default
  ``(log a, log b)``, by bivariate least squares);
* :class:`DurationModel` regresses ``log(duration)`` on covariates by OLS.

Both follow the statsmodels pattern: ``from_formula`` builds the model (a
patsy right-hand side over the trial table), ``fit()`` returns a results
object with ``params``, ``bse``, ``summary()``, ``predict(exog)`` and
``simulate(exog, n_sims, seed)``; these last two are the *timing models
protocol* used by ``BezierRegressionResults.predict_trajectory`` and by
:class:`orientreg.predictor.TrajectoryModel`.
"""

import warnings

import numpy as np
import pandas as pd
from scipy import stats

from orientreg import _synthesis as synth
from orientreg._synthesis import SPEED_SCALES, check_speed_scale, speed_from_linear, speed_to_linear
from orientreg._display import SummaryDisplay
from orientreg._validation import first_ids, integer
from orientreg.compat import OLS, fit_multivariate_ls
from orientreg._design import as_rows, check_design, check_finite, design_for, formula_design, formula_variables
from orientreg.speed import BetaSpeedProfile

__all__ = [
    "SpeedProfileModel",
    "SpeedProfileResults",
    "DurationModel",
    "DurationResults",
    "SPEED_SCALES",
]

# --------------------------------------------------------------------------
# Designs: a patsy right-hand side over the trial table, built and checked by
# orientreg.formula (unknown columns, missing values, unseen levels -> ValueError).
# --------------------------------------------------------------------------
#: scipy's small-sample warning of kurtosistest, old and new wording (a regex
#: matched at the start of the message, as ``warnings.filterwarnings`` does).
_KURTOSIS_WARNING = r"`?kurtosistest`?( only valid for n>=20| p-value may be inaccurate)"


class _Design:
    """A fitted patsy design: the formula, its variables and its design info.

    Built by :func:`orientreg.formula.formula_design` and checked by
    :func:`orientreg.formula.check_design` (full rank, residual degrees of
    freedom), as :class:`~orientreg.BezierRegression` does; this adds the
    check for infinite covariate values.  New rows go through
    :func:`orientreg.formula.design_for`.
    """

    def __init__(self, formula, data):
        X = formula_design(formula, data, "the trial table")
        self.formula = formula
        self.columns = set(map(str, data.columns))
        self.variables = formula_variables([f.code for f in X.design_info.factor_infos], self.columns)
        check_finite(data, self.variables, "the trial table", "trials")
        # full rank and residual degrees of freedom, as BezierRegression checks them
        check_design(X.to_numpy(dtype=float), list(map(str, X.columns)), data.index)
        self.design_info = X.design_info
        self.exog = X
        self.exog_names = list(X.columns)

    def matrix(self, exog):
        """Design matrix (m, k) for new rows, validated."""
        return design_for(exog, self.design_info, self.exog_names, self.formula, self.columns)[0]


def _trial_table(data, need):
    """The trial table of ``data`` with the timing columns ``need`` present.

    ``data``: a SlerpResiduals or anything with ``.trials``; a TrajectorySet
    (computes ``beta_a, beta_b`` by ``beta_fit()`` and ``duration`` from its
    clock times when absent); or a DataFrame.
    """
    if isinstance(data, pd.DataFrame):
        trials = data.copy()
    elif hasattr(data, "trials") and isinstance(data.trials, pd.DataFrame):
        trials = data.trials.copy()
    else:
        raise ValueError(
            "data must be a SlerpResiduals, a TrajectorySet or a DataFrame with one row per trial"
        )
    if {"beta_a", "beta_b"} & set(need) and not {"beta_a", "beta_b"} <= set(trials.columns):
        if hasattr(data, "beta_fit"):
            fit = data.beta_fit()
            trials["beta_a"] = np.asarray(fit["a"], dtype=float)
            trials["beta_b"] = np.asarray(fit["b"], dtype=float)
    if "duration" in need and "duration" not in trials.columns:
        if hasattr(data, "time") and hasattr(data, "offsets"):
            time = np.asarray(data.time, dtype=float)
            off = np.asarray(data.offsets)
            trials["duration"] = time[off[1:] - 1] - time[off[:-1]]
    missing = [c for c in need if c not in trials.columns]
    if missing:
        raise ValueError(
            f"the trial table lacks the columns {missing}; the residual pipeline adds "
            "duration, beta_a and beta_b (TrajectorySet.slerp_residuals)"
        )
    for c in need:
        val = pd.to_numeric(trials[c], errors="coerce").to_numpy(dtype=float, na_value=np.nan)
        bad = ~(np.isfinite(val) & (val > 0))
        if bad.any():
            ids = first_ids(trials.index[bad])
            raise ValueError(
                f"column {c!r} must be finite and positive; it is not for trials {ids}"
            )
    return trials


def _frame_params(values, index, columns):
    return pd.DataFrame(np.asarray(values, dtype=float), index=index, columns=columns)


# --------------------------------------------------------------------------
# Shared model machinery
# --------------------------------------------------------------------------
class _TimingModel:
    """What both timing models share: the trial table and the validated design."""

    def _setup(self, trials, formula, need):
        self.trials = _trial_table(trials, need)
        self.design = _Design(formula, self.trials)
        self.exog = self.design.exog

    @property
    def formula(self):
        """The patsy right-hand side of the model."""
        return self.design.formula


# --------------------------------------------------------------------------
# Shared results machinery
# --------------------------------------------------------------------------
class _TimingResults(SummaryDisplay):
    """What both timing results share: the design, the linear predictor and draws."""

    def __init__(self, model, fit):
        self.model = model
        self._fit = fit
        self.nobs = int(fit.nobs)
        self.df_resid = float(fit.df_resid)

    @property
    def formula(self):
        return self.model.design.formula

    @property
    def design_info(self):
        """The patsy ``DesignInfo`` of the fit (rebuilds designs on new data)."""
        return self.model.design.design_info

    @property
    def exog_names(self):
        return list(self.model.design.exog_names)

    def _linear(self, exog):
        X = self.model.design.matrix(exog)
        return X @ self._coef

    def _draw_linear(self, exog, n_sims, rng, parameter_uncertainty):
        n_sims = integer(n_sims, "n_sims", 1)
        X = self.model.design.matrix(exog)
        if parameter_uncertainty:
            # vec(B) in column-major order ~ N(vec(B_hat), cov_params)
            flat = self._coef.reshape(-1, order="F")
            B = synth.mvn_draw(flat[None], self._cov_params, n_sims, rng)[:, 0]
            B = B.reshape((n_sims,) + self._coef.shape, order="F")
            eta = np.einsum("mk,skj->smj", X, B)
            return eta + synth.mvn_draw(np.zeros(eta.shape[1:]), self._cov, n_sims, rng)
        return synth.mvn_draw(X @ self._coef, self._cov, n_sims, rng)

    def _simulate_linear(self, exog, n_sims, seed, parameter_uncertainty, rng, params_uncertainty):
        """The linear predictor plus draws, with the deprecated keywords resolved."""
        where = f"{type(self).__name__}.simulate"
        if params_uncertainty is not None:
            warnings.warn(f"{where}: the keyword params_uncertainty= is deprecated; use "
                          "parameter_uncertainty=", DeprecationWarning, stacklevel=3)
            parameter_uncertainty = params_uncertainty
        gen = synth.rng_from(seed, rng, where, stacklevel=4)
        return self._draw_linear(as_rows(exog), n_sims, gen, parameter_uncertainty)

    def __repr__(self):
        return f"<{type(self).__name__}: {self.formula!r}, {self.nobs} trials>"


# --------------------------------------------------------------------------
# Speed profile model
# --------------------------------------------------------------------------
class SpeedProfileModel(_TimingModel):
    """Regression of per-trial Beta speed-profile parameters on covariates.

    Each trial's speed profile is summarised by its fitted Beta parameters
    ``(a, b)`` (``alpha(t) ~ I_t(a, b)``).  The model is a bivariate linear
    regression with a common design ``X`` (from a patsy formula over the trial
    table) of a transform of ``(a, b)`` that maps the valid region
    ``a, b > 0`` onto the plane:

    * ``scale="log"`` (default): responses ``(log a, log b)``;
    * ``scale="mean_concentration"``: responses
      ``(logit(a / (a + b)), log(a + b))``, the Beta mean (the average
      relative time of the rotation) and its concentration (how peaked the
      angular speed is).

    The errors are bivariate normal with a free 2 x 2 covariance, estimated
    by multivariate least squares (``statsmodels`` ``MultivariateLS``; with a
    shared design this equals OLS per column, and the residual covariance
    captures the correlation of the two responses).

    Parameters
    ----------
    trials : pandas.DataFrame
        One row per trial with positive columns ``beta_a`` and ``beta_b``
        and the covariates.
    formula : str
        Right-hand side, such as ``"~ C(task) + age"``.
    scale : {"log", "mean_concentration"}

    Examples
    --------
    >>> import pandas as pd
    >>> trials = pd.DataFrame({"beta_a": [2.0, 2.2, 3.0, 3.3],
    ...                        "beta_b": [2.0, 2.1, 2.5, 2.4],
    ...                        "task": ["a", "a", "b", "b"]})
    >>> res = SpeedProfileModel.from_formula("~ task", trials).fit()
    >>> res.params.columns.tolist()
    ['log_a', 'log_b']
    >>> prof = res.predict(pd.DataFrame({"task": ["b"]}))[0]
    >>> round(prof.a, 4)  # geometric mean of 3.0 and 3.3
    3.1464
    """

    def __init__(self, trials, formula="~ 1", scale="log"):
        self.scale = check_speed_scale(scale)
        self._setup(trials, formula, ["beta_a", "beta_b"])
        self.endog_names = list(SPEED_SCALES[self.scale])
        self.endog = pd.DataFrame(
            speed_to_linear(self.trials["beta_a"], self.trials["beta_b"], self.scale),
            index=self.trials.index,
            columns=self.endog_names,
        )

    @classmethod
    def from_formula(cls, formula, data, scale="log"):
        """Build the model from a patsy right-hand side and the trials.

        Parameters
        ----------
        formula : str
            Covariates, such as ``"~ C(task) + age"`` (no left-hand side).
        data : SlerpResiduals, TrajectorySet or pandas.DataFrame
            Anything whose ``.trials`` (or itself, for a DataFrame) has the
            columns ``beta_a``, ``beta_b`` and the covariates; a
            TrajectorySet without them fits the Beta parameters
            (``beta_fit()``).
        scale : {"log", "mean_concentration"}
            Modelling scale of ``(a, b)``; see the class docstring.

        Returns
        -------
        SpeedProfileModel

        Examples
        --------
        >>> import pandas as pd
        >>> tr = pd.DataFrame({"beta_a": [2.0, 2.5, 3.0], "beta_b": [2.0, 2.0, 2.5]})
        >>> SpeedProfileModel.from_formula("~ 1", tr).fit().params.shape
        (1, 2)
        """
        return cls(data, formula=formula, scale=scale)

    def fit(self):
        """Fit by multivariate least squares (statsmodels ``MultivariateLS``).

        Returns
        -------
        SpeedProfileResults

        Examples
        --------
        >>> import pandas as pd
        >>> tr = pd.DataFrame({"beta_a": [2.0, 2.5, 3.0], "beta_b": [2.0, 2.0, 2.5]})
        >>> SpeedProfileModel.from_formula("~ 1", tr).fit().nobs
        3
        """
        fit = fit_multivariate_ls(self.endog, self.exog)
        return SpeedProfileResults(self, fit)


class SpeedProfileResults(_TimingResults):
    """Results of :class:`SpeedProfileModel`.

    Attributes
    ----------
    params, bse, tvalues, pvalues : pandas.DataFrame
        Rows the design columns (patsy names), columns the two responses
        (``log_a, log_b`` or ``logit_mean, log_concentration``).
    cov_resid : pandas.DataFrame
        2 x 2 residual covariance (divisor ``n - k``).
    cov_params : pandas.DataFrame
        Covariance of the coefficients, ``kron(cov_resid, (X'X)^-1)``, in the
        column-major order of ``params`` (all of the first response's
        coefficients, then the second's).
    fittedvalues, resid : pandas.DataFrame
        On the modelling scale.
    rsquared : pandas.Series
        Per response (centred); NaN for a response that is constant.
    scale : str

    Examples
    --------
    >>> import pandas as pd
    >>> tr = pd.DataFrame({"beta_a": [2.0, 2.5, 3.0], "beta_b": [2.0, 2.0, 2.5]})
    >>> res = SpeedProfileModel.from_formula("~ 1", tr).fit()
    >>> a, b = res.simulate(tr.iloc[:1], n_sims=4, seed=0)
    >>> a.shape, bool((a > 0).all())
    ((4, 1), True)
    """

    def __init__(self, model, fit):
        super().__init__(model, fit)
        self.scale = model.scale
        names, cols = model.design.exog_names, model.endog_names
        self._coef = np.asarray(fit.params, dtype=float)
        self._cov = np.asarray(fit.cov_resid, dtype=float)
        self._cov_params = np.asarray(fit.cov_params(), dtype=float)
        self.params = _frame_params(self._coef, names, cols)
        # statsmodels' bse takes the square root of the diagonal as it is: for an
        # exactly fitted column rounding can leave it at -1e-20 (numpy 1.x), a NaN
        # with a RuntimeWarning; clip at zero, then t and p as statsmodels forms them
        var = np.diag(self._cov_params).reshape(len(cols), len(names)).T
        bse = np.sqrt(np.clip(var, 0.0, None))
        with np.errstate(divide="ignore", invalid="ignore"):
            tvalues = self._coef / bse
        pvalues = 2.0 * stats.t.sf(np.abs(tvalues), float(fit.df_resid))
        self.bse = _frame_params(bse, names, cols)
        self.tvalues = _frame_params(tvalues, names, cols)
        self.pvalues = _frame_params(pvalues, names, cols)
        self.cov_resid = _frame_params(self._cov, cols, cols)
        pidx = pd.MultiIndex.from_product([cols, names], names=["response", "term"])
        self.cov_params = _frame_params(self._cov_params, pidx, pidx)
        self.fittedvalues = _frame_params(fit.fittedvalues, model.trials.index, cols)
        self.resid = _frame_params(fit.resid, model.trials.index, cols)
        Y = model.endog.to_numpy()
        tss = ((Y - Y.mean(axis=0)) ** 2).sum(axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            r2 = 1.0 - (self.resid.to_numpy() ** 2).sum(axis=0) / tss
        r2 = np.where(np.ptp(Y, axis=0) > 0, r2, np.nan)  # a constant response: undefined
        self.rsquared = pd.Series(r2, index=cols, name="rsquared")

    def conf_int(self, alpha=0.05):
        """Confidence intervals of the coefficients on the modelling scale.

        Parameters
        ----------
        alpha : float, default 0.05
            ``1 - alpha`` intervals from the t distribution with
            ``df_resid`` degrees of freedom.

        Returns
        -------
        pandas.DataFrame
            Indexed by (response, term); columns ``lower, upper``.

        Examples
        --------
        >>> import pandas as pd
        >>> tr = pd.DataFrame({"beta_a": [2.0, 2.5, 3.0], "beta_b": [2.0, 2.0, 2.5]})
        >>> SpeedProfileModel.from_formula("~ 1", tr).fit().conf_int().shape
        (2, 2)
        """
        q = stats.t.ppf(1.0 - alpha / 2.0, self.df_resid)
        est = self.params.T.stack()
        se = self.bse.T.stack()
        est.index.names = se.index.names = ["response", "term"]
        return pd.DataFrame({"lower": est - q * se, "upper": est + q * se})

    def summary(self, alpha=0.05):
        """A statsmodels ``Summary`` of the coefficients on the modelling scale.

        Parameters
        ----------
        alpha : float, default 0.05
            Level of the confidence intervals.

        Returns
        -------
        statsmodels.iolib.summary.Summary

        Examples
        --------
        >>> import pandas as pd
        >>> tr = pd.DataFrame({"beta_a": [2.0, 2.5, 3.0], "beta_b": [2.0, 2.0, 2.5]})
        >>> "log_a" in str(SpeedProfileModel.from_formula("~ 1", tr).fit().summary())
        True
        """
        smry = self._fit.summary(
            title=f"Speed profile model ({self.scale} scale): {self.formula}", alpha=alpha
        )
        smry.add_extra_txt(
            [
                f"Responses {', '.join(self.model.endog_names)} of the per-trial Beta "
                "speed profiles alpha(t) = I_t(a, b).",
                "Residual covariance: "
                + np.array2string(self._cov, precision=4, separator=", ").replace("\n", ""),
            ]
        )
        return smry

    def predict(self, exog, which="profile"):
        """Predicted speed profiles for new covariate rows.

        Parameters
        ----------
        exog : pandas.DataFrame
            One row per prediction, with the columns the formula uses.
        which : {"profile", "shape", "linear"}
            ``"profile"``: a list of :class:`BetaSpeedProfile`;
            ``"shape"``: a DataFrame with columns ``a, b``;
            ``"linear"``: the DataFrame of the linear predictor on the
            modelling scale.

        Returns
        -------
        list of BetaSpeedProfile or pandas.DataFrame

        Notes
        -----
        ``(a, b)`` is the back-transform of the linear predictor: on the
        log scale, the conditional *median* (geometric mean) of each shape
        parameter, not its mean.  It is the profile of a typical trial.

        Examples
        --------
        >>> import pandas as pd
        >>> tr = pd.DataFrame({"beta_a": [2.0, 2.5, 3.0], "beta_b": [2.0, 2.0, 2.5]})
        >>> res = SpeedProfileModel.from_formula("~ 1", tr).fit()
        >>> res.predict(tr.iloc[:1], which="shape").round(3)
               a      b
        0  2.466  2.154
        """
        exog = as_rows(exog)
        eta = self._linear(exog)
        if which == "linear":
            return pd.DataFrame(eta, index=exog.index, columns=self.model.endog_names)
        a, b = speed_from_linear(eta, self.scale)
        if which == "shape":
            return pd.DataFrame({"a": a, "b": b}, index=exog.index)
        if which == "profile":
            return [BetaSpeedProfile(ai, bi) for ai, bi in zip(a, b)]
        raise ValueError(f"which must be 'profile', 'shape' or 'linear'; got {which!r}")

    def simulate(self, exog, n_sims, seed=None, parameter_uncertainty=False, *, rng=None,
                 params_uncertainty=None):
        """Draw Beta parameters of new trials with the given covariates.

        Parameters
        ----------
        exog : pandas.DataFrame
            ``m`` rows of covariates.
        n_sims : int
        seed : None, int, numpy.random.SeedSequence or numpy.random.Generator
            Passed through :func:`numpy.random.default_rng` (a Generator is
            used as it is).  ``rng=`` is its deprecated name.
        parameter_uncertainty : bool, default False
            Also draw the coefficients from their estimated sampling
            distribution (one draw per simulation), before the residual.

        Returns
        -------
        a, b : ndarray, each (n_sims, m)
            Drawn as ``transform^-1(X B + e)`` with ``e ~ N(0, cov_resid)``:
            the variation of a new trial about the fitted profile.

        Examples
        --------
        >>> import pandas as pd
        >>> tr = pd.DataFrame({"beta_a": [2.0, 2.5, 3.0], "beta_b": [2.0, 2.0, 2.5]})
        >>> res = SpeedProfileModel.from_formula("~ 1", tr).fit()
        >>> [x.shape for x in res.simulate(tr, 5, seed=1)]
        [(5, 3), (5, 3)]
        """
        eta = self._simulate_linear(exog, n_sims, seed, parameter_uncertainty, rng, params_uncertainty)
        return speed_from_linear(eta, self.scale)


# --------------------------------------------------------------------------
# Duration model
# --------------------------------------------------------------------------
_DURATION_KINDS = ("median", "mean", "smearing")


class DurationModel(_TimingModel):
    """Regression of log clock duration on covariates (OLS).

    ``log(duration_i) = x_i' beta + e_i``, ``e_i ~ N(0, sigma^2)``: the
    duration is lognormal given the covariates, so predictions and
    simulated durations are always positive and covariate effects act
    multiplicatively.

    Parameters
    ----------
    trials : pandas.DataFrame
        One row per trial with a positive ``duration`` column (seconds) and
        the covariates.
    formula : str
        Right-hand side, such as ``"~ C(task) + age"``.

    Examples
    --------
    >>> import pandas as pd
    >>> tr = pd.DataFrame({"duration": [1.0, 1.2, 2.0, 2.2], "task": ["a", "a", "b", "b"]})
    >>> res = DurationModel.from_formula("~ task", tr).fit()
    >>> res.predict(pd.DataFrame({"task": ["a", "b"]})).round(4)
    array([1.0954, 2.0976])
    """

    def __init__(self, trials, formula="~ 1"):
        self._setup(trials, formula, ["duration"])
        self.endog_names = "log(duration)"
        self.endog = pd.Series(
            np.log(self.trials["duration"].to_numpy(dtype=float)),
            index=self.trials.index,
            name=self.endog_names,
        )

    @classmethod
    def from_formula(cls, formula, data):
        """Build the model from a patsy right-hand side and the trials.

        Parameters
        ----------
        formula : str
            Covariates, such as ``"~ C(task) + age"`` (no left-hand side).
        data : SlerpResiduals, TrajectorySet or pandas.DataFrame
            Anything whose ``.trials`` (or itself) has a ``duration`` column
            in seconds; a TrajectorySet without it uses its clock times
            (last minus first frame time).

        Returns
        -------
        DurationModel

        Examples
        --------
        >>> import pandas as pd
        >>> tr = pd.DataFrame({"duration": [1.0, 1.5, 2.0]})
        >>> float(DurationModel.from_formula("~ 1", tr).fit().params["Intercept"]) > 0
        True
        """
        return cls(data, formula=formula)

    def fit(self):
        """Fit by OLS on the log scale (statsmodels ``OLS``).

        Returns
        -------
        DurationResults

        Examples
        --------
        >>> import pandas as pd
        >>> tr = pd.DataFrame({"duration": [1.0, 1.5, 2.0, 1.2, 0.9, 1.1, 1.4, 1.3]})
        >>> DurationModel.from_formula("~ 1", tr).fit().nobs
        8
        """
        fit = OLS(self.endog, self.exog).fit()
        return DurationResults(self, fit)


class DurationResults(_TimingResults):
    """Results of :class:`DurationModel`.

    Attributes
    ----------
    params, bse, tvalues, pvalues : pandas.Series
        Coefficients on the log scale, indexed by the design columns.
    sigma2 : float
        Residual variance of ``log(duration)`` (divisor ``n - k``).
    smearing_factor : float
        Duan's smearing estimate of ``E exp(e)``: the mean of ``exp(resid)``.
    cov_params : pandas.DataFrame
    fittedvalues, resid : pandas.Series
        On the log scale.
    rsquared : float
        Centred R-squared of ``log(duration)``; NaN when every training
        duration is the same (nothing to explain).

    Examples
    --------
    >>> import pandas as pd
    >>> tr = pd.DataFrame({"duration": [1.0, 1.5, 2.0]})
    >>> res = DurationModel.from_formula("~ 1", tr).fit()
    >>> res.simulate(tr, n_sims=2, seed=0).shape
    (2, 3)
    """

    def __init__(self, model, fit):
        super().__init__(model, fit)
        names = model.design.exog_names
        self._coef = np.asarray(fit.params, dtype=float)[:, None]
        self.sigma2 = float(fit.scale)
        self._cov = np.array([[self.sigma2]])
        self._cov_params = np.asarray(fit.cov_params(), dtype=float)
        self.params = pd.Series(self._coef[:, 0], index=names, name="log(duration)")
        self.bse = pd.Series(np.asarray(fit.bse, dtype=float), index=names, name="bse")
        self.tvalues = pd.Series(np.asarray(fit.tvalues, dtype=float), index=names)
        self.pvalues = pd.Series(np.asarray(fit.pvalues, dtype=float), index=names)
        self.cov_params = _frame_params(self._cov_params, names, names)
        index = model.trials.index
        self.fittedvalues = pd.Series(np.asarray(fit.fittedvalues, dtype=float), index=index)
        self.resid = pd.Series(np.asarray(fit.resid, dtype=float), index=index)
        self.smearing_factor = float(np.mean(np.exp(self.resid.to_numpy())))
        y = model.endog.to_numpy()
        self.rsquared = float(fit.rsquared) if np.ptp(y) > 0 else np.nan  # constant durations

    def conf_int(self, alpha=0.05):
        """Confidence intervals of the log-scale coefficients.

        Parameters
        ----------
        alpha : float, default 0.05

        Returns
        -------
        pandas.DataFrame
            Indexed by the design columns; columns ``lower, upper``.

        Examples
        --------
        >>> import pandas as pd
        >>> tr = pd.DataFrame({"duration": [1.0, 1.5, 2.0, 1.2, 0.9, 1.1, 1.4, 1.3]})
        >>> DurationModel.from_formula("~ 1", tr).fit().conf_int().columns.tolist()
        ['lower', 'upper']
        """
        ci = np.asarray(self._fit.conf_int(alpha=alpha), dtype=float)
        return pd.DataFrame(ci, index=self.exog_names, columns=["lower", "upper"])

    def summary(self, alpha=0.05):
        """A statsmodels ``Summary`` of the log-duration regression.

        Parameters
        ----------
        alpha : float, default 0.05
            Level of the confidence intervals.

        Returns
        -------
        statsmodels.iolib.summary.Summary

        Examples
        --------
        >>> import pandas as pd
        >>> tr = pd.DataFrame({"duration": [1.0, 1.5, 2.0, 1.2, 0.9, 1.1, 1.4, 1.3]})
        >>> "log(duration)" in str(DurationModel.from_formula("~ 1", tr).fit().summary())
        True
        """
        # R-squared of constant durations; scipy < 1.16 warns for n < 20 that the
        # omnibus test's kurtosistest is approximate (and computes it anyway, as
        # newer scipy does silently): the same figures, no warning.  The text
        # changed ("kurtosistest only valid for n>=20" up to scipy 1.12,
        # "`kurtosistest` p-value may be inaccurate with fewer than 20
        # observations..." from 1.13): the pattern matches both.
        with np.errstate(divide="ignore", invalid="ignore"), warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=_KURTOSIS_WARNING, category=UserWarning)
            smry = self._fit.summary(
                title=f"Duration model (log seconds): {self.formula}", alpha=alpha
            )
        smry.add_extra_txt(
            [
                f"sigma^2 of log(duration) = {self.sigma2:.4g}; lognormal mean factor "
                f"exp(sigma^2/2) = {np.exp(self.sigma2 / 2):.4g}; smearing factor = "
                f"{self.smearing_factor:.4g}."
            ]
        )
        return smry

    def _factor(self, kind):
        if kind == "median":
            return 1.0
        if kind == "mean":
            return float(np.exp(self.sigma2 / 2.0))
        if kind == "smearing":
            return self.smearing_factor
        raise ValueError(f"kind must be one of {list(_DURATION_KINDS)}; got {kind!r}")

    def predict(self, exog, kind="median"):
        """Predicted durations in seconds.

        Parameters
        ----------
        exog : pandas.DataFrame
            One row per prediction, with the columns the formula uses.
        kind : {"median", "mean", "smearing"}
            ``"median"`` (default): ``exp(x' beta)``, the conditional median
            and geometric mean of the duration, the duration of a typical
            trial.  ``"mean"``: the lognormal mean ``exp(x' beta + sigma^2/2)``.
            ``"smearing"``: Duan's distribution-free mean,
            ``exp(x' beta) * mean(exp(resid))``.

        Returns
        -------
        ndarray, shape (m,)

        Examples
        --------
        >>> import pandas as pd
        >>> tr = pd.DataFrame({"duration": [1.0, 4.0]})
        >>> res = DurationModel.from_formula("~ 1", tr).fit()
        >>> float(res.predict(tr.iloc[:1])[0])  # geometric mean
        2.0
        """
        factor = self._factor(kind)
        return np.exp(self._linear(as_rows(exog))[:, 0]) * factor

    def get_prediction(self, exog, alpha=0.05):
        """Point predictions with confidence and prediction intervals, in seconds.

        The intervals are those of statsmodels' ``OLSResults.get_prediction``
        on the log scale, exponentiated: ``median_ci_*`` covers the
        conditional median ``exp(x' beta)``; ``obs_ci_*`` is the prediction
        interval of one new trial's duration.

        Parameters
        ----------
        exog : pandas.DataFrame
        alpha : float, default 0.05

        Returns
        -------
        pandas.DataFrame
            Columns ``median, median_ci_lower, median_ci_upper, obs_ci_lower,
            obs_ci_upper``; index that of ``exog``.

        Examples
        --------
        >>> import pandas as pd
        >>> tr = pd.DataFrame({"duration": [1.0, 1.5, 2.0, 1.2]})
        >>> res = DurationModel.from_formula("~ 1", tr).fit()
        >>> list(res.get_prediction(tr.iloc[:1]).columns)
        ['median', 'median_ci_lower', 'median_ci_upper', 'obs_ci_lower', 'obs_ci_upper']
        """
        exog = as_rows(exog)
        X = self.model.design.matrix(exog)
        sf = self._fit.get_prediction(X).summary_frame(alpha=alpha)
        cols = ["mean", "mean_ci_lower", "mean_ci_upper", "obs_ci_lower", "obs_ci_upper"]
        out = np.exp(sf[cols].to_numpy(dtype=float))
        return pd.DataFrame(
            out,
            index=exog.index,
            columns=["median", "median_ci_lower", "median_ci_upper"] + cols[3:],
        )

    def simulate(self, exog, n_sims, seed=None, parameter_uncertainty=False, *, rng=None,
                 params_uncertainty=None):
        """Draw durations (seconds) of new trials with the given covariates.

        Parameters
        ----------
        exog : pandas.DataFrame
            ``m`` rows of covariates.
        n_sims : int
        seed : None, int, numpy.random.SeedSequence or numpy.random.Generator
            As :func:`numpy.random.default_rng`; ``rng=`` is its deprecated name.
        parameter_uncertainty : bool, default False
            Also draw the coefficients from ``N(beta_hat, cov_params)`` (one
            draw per simulation); ``sigma^2`` stays at its estimate.

        Returns
        -------
        ndarray, shape (n_sims, m)
            ``exp(x' beta + e)``, ``e ~ N(0, sigma^2)``.

        Examples
        --------
        >>> import pandas as pd
        >>> tr = pd.DataFrame({"duration": [1.0, 1.5, 2.0]})
        >>> res = DurationModel.from_formula("~ 1", tr).fit()
        >>> bool((res.simulate(tr, 3, seed=0) > 0).all())
        True
        """
        eta = self._simulate_linear(exog, n_sims, seed, parameter_uncertainty, rng, params_uncertainty)
        return np.exp(eta[..., 0])
