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

import numpy as np
import pandas as pd
from scipy import special

from orientreg import _synthesis as synth
from orientreg._ragged import QUAT_COLUMNS, layout
from orientreg._validation import first_ids, integer
from orientreg import bezier, compat
from orientreg import quaternion as oq
from orientreg.residuals import SlerpResiduals
from orientreg.speed import BetaSpeedProfile

__all__ = ["BezierRegressionResults"]

# trial-table columns that the pipeline derives from observed trajectories
_DERIVED = ("duration", "n_frames", "beta_a", "beta_b")


def _example_results():
    """A small fitted model for the examples: 30 trials, ``~ C(g)``, degree 2."""
    from orientreg.model import BezierRegression
    from orientreg.residuals import SlerpResiduals

    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 1.0, 20)
    Z = np.sin(np.pi * t)[None, :, None] * rng.normal(0.2, 0.05, (30, 1, 3))
    Z = Z + 0.01 * np.sin(3 * np.pi * t)[None, :, None] * rng.normal(size=(30, 1, 3))
    trials = pd.DataFrame({"g": ["a", "b", "c"] * 10})
    return BezierRegression.from_formula("~ C(g)", SlerpResiduals(Z, trials=trials)).fit()


def _median_max(dist):
    return float(np.median(dist)) if dist.size else float("nan")


def _n_frames(n_frames):
    return integer(n_frames, "n_frames", 2)


def _is_profile(s):
    return hasattr(s, "a") and hasattr(s, "b") and hasattr(s, "alpha")


def _beta_rows(profiles, m, what):
    profiles = list(profiles)
    if len(profiles) != m or not all(_is_profile(p) for p in profiles):
        raise ValueError(f"{what} must give {m} BetaSpeedProfile objects, one per row of exog")
    return (np.array([p.a for p in profiles], dtype=float), np.array([p.b for p in profiles], dtype=float))


class _CurveErrors:
    """The paper's curve-error figures for results that predict control points.

    Shared by :class:`BezierRegressionResults` and
    :class:`~orientreg.spherical.SphericalBezierRegressionResults`: needs
    ``fittedvalues``, ``predict(exog)`` and a model with ``data``
    (SlerpResiduals or None), ``control_points`` and ``evaluate(P, t)``.
    """

    def curve_errors(self):
        """Per-trial maximum distances of the residual curves to the model's curves.

        Returns
        -------
        pandas.DataFrame
            Index: trial ids.  ``approximation``: ``max_k |Z_k - C(u_k; P)|``
            with the trial's own least-squares control points ``P``;
            ``model``: the same with the model's fitted control points.  The
            paper's Table 1 figures are their medians.

        Examples
        --------
        >>> res = _example_results()
        >>> err = res.curve_errors()
        >>> list(err.columns), len(err) == res.nobs
        (['approximation', 'model'], True)
        """
        mod = self.model
        data = mod.data
        if data is None:
            raise ValueError("the model was built from control points alone: no residual "
                             "curves to measure (pass data= to error())")
        approx = bezier.curve_distance(data.tangent, mod.evaluate(mod.control_points))
        model = bezier.curve_distance(data.tangent, mod.evaluate(self.fittedvalues))
        return pd.DataFrame({"approximation": approx, "model": model}, index=data.trials.index)

    def error(self, data=None):
        """Median over trials of the max distance to the predicted residual curve.

        Parameters
        ----------
        data : SlerpResiduals, optional
            Trials to predict (from ``data.trials``) and compare with their
            curves; default the training trials (the in-sample figure).

        Returns
        -------
        float
            Radians.

        Examples
        --------
        >>> res = _example_results()
        >>> round(res.error(), 12) == round(float(res.curve_errors()["model"].median()), 12)
        True
        """
        if data is None:
            return _median_max(self.curve_errors()["model"].to_numpy())
        if not isinstance(data, SlerpResiduals):
            raise ValueError(
                f"data must be a SlerpResiduals (curves plus their trial table); "
                f"got {type(data).__name__}"
            )
        P = self.predict(data.trials)
        return _median_max(bezier.curve_distance(data.tangent, self.model.evaluate(P, data.t)))


class BezierRegressionResults(_CurveErrors):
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

    def __init__(self, model, sm_results):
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

        n, k = self.nobs, model.n_control
        X = model.exog.to_numpy()
        Y = model.endog.to_numpy()
        Yhat = X @ self.params.to_numpy()
        self.fittedvalues = Yhat.reshape(n, k, 3)
        self.resid = (Y - Yhat).reshape(n, k, 3)
        ssr = ((Y - Yhat) ** 2).sum(axis=0)
        tss = ((Y - Y.mean(axis=0)) ** 2).sum(axis=0) if self.k_constant else (Y**2).sum(axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.rsquared = pd.Series(1.0 - ssr / tss, index=yn, name="rsquared")
        self._xtx_inv = np.linalg.inv(X.T @ X)

        data = model.data
        within = data.tangent - model.evaluate(model.control_points)
        within[:, 0] = 0.0
        within[:, -1] = 0.0
        self._within = within
        prof, self._speed_bad = self._average_alpha(data)
        self.speed_profile = pd.Series(prof, index=pd.Index(data.t, name="t"), name="alpha")

    # ------------------------------------------------------------------ estimates
    @staticmethod
    def _average_alpha(data):
        """The mean speed profile of the training trials, and the ids of trials
        whose profile is not finite (they make the mean NaN)."""
        if data.alpha is not None:
            per_trial = data.alpha
        elif {"beta_a", "beta_b"} <= set(data.trials.columns):
            a = data.trials["beta_a"].to_numpy(dtype=float)
            b = data.trials["beta_b"].to_numpy(dtype=float)
            with np.errstate(invalid="ignore"):
                per_trial = special.betainc(a[:, None], b[:, None], data.t[None, :])
        else:
            per_trial = data.t[None, :]
        finite = np.isfinite(per_trial).all(axis=1)
        bad = [] if finite.all() else data.trials.index[~finite].tolist()
        prof = np.clip(per_trial.mean(axis=0), 0.0, 1.0)
        prof[0], prof[-1] = 0.0, 1.0
        return prof, bad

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
        ci = np.asarray(self._sm.conf_int(alpha=alpha), dtype=float)
        index = pd.MultiIndex.from_product(
            [self.model.endog_names, self.model.exog_names], names=["response", "term"]
        )
        return pd.DataFrame(ci.reshape(-1, 2), index=index, columns=["lower", "upper"])

    def cov_params(self):
        """Covariance of the stacked coefficients (statsmodels' ``cov_params``).

        Returns
        -------
        pandas.DataFrame, shape (3 k n_exog, 3 k n_exog)
            Index and columns ``(response, term)``, response major.

        Examples
        --------
        >>> res = _example_results()
        >>> res.cov_params().shape
        (9, 9)
        """
        index = pd.MultiIndex.from_product(
            [self.model.endog_names, self.model.exog_names], names=["response", "term"]
        )
        return pd.DataFrame(np.asarray(self._sm.cov_params(), dtype=float), index=index, columns=index)

    def contrast_curve(self, contrast, level=0.95, t=None, band="scheffe"):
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
        band : {"scheffe", "max-t"}, default "scheffe"
            Simultaneous band (see :func:`orientreg.curvetest.contrast_curve`).

        Returns
        -------
        orientreg.curvetest.ContrastCurve

        See Also
        --------
        orientreg.curvetest.contrast_curve : the statistics and bands.

        Examples
        --------
        >>> res = _example_results()
        >>> res.contrast_curve({"C(g)": ["a", "b"]}).effect.shape
        (20, 1, 3)
        """
        from orientreg.curvetest import results_contrast_curve

        return results_contrast_curve(self, contrast, level=level, t=t, band=band)

    def mv_test(self, hypotheses=None, skip_intercept_test=False):
        """MANOVA tests (Wilks, Pillai, Hotelling-Lawley, Roy) per formula term.

        Parameters
        ----------
        hypotheses : list, optional
            As statsmodels' ``MultivariateLSResults.mv_test``.  Default: one
            test per formula term (``"Intercept"``, ``"C(task)"``, ...), or per
            design column for the array form.
        skip_intercept_test : bool, default False

        Returns
        -------
        statsmodels.multivariate.multivariate_ols.MultivariateTestResults
            ``res.mv_test()["C(task)"]["stat"]`` is the table of statistics.

        Examples
        --------
        >>> res = _example_results()
        >>> mv = res.mv_test()
        >>> list(mv.results)
        ['Intercept', 'C(g)']
        >>> mv["C(g)"]["stat"].index[0]
        "Wilks' lambda"
        """
        mod = self.model
        p = len(mod.endog_names)
        if self.df_resid < p:
            raise ValueError(
                f"MANOVA needs at least as many residual degrees of freedom as response "
                f"columns ({p}); this fit has {self.df_resid}"
            )
        if hypotheses is None:
            if mod.design_info is not None:
                slices = dict(mod.design_info.term_name_slices)
            else:
                slices = {name: slice(j, j + 1) for j, name in enumerate(mod.exog_names)}
            if skip_intercept_test:
                slices.pop("Intercept", None)
            empty = [name for name, sl in slices.items() if sl.stop <= sl.start]
            if empty:
                raise ValueError(
                    f"term(s) {empty} have no columns in the design (a factor with a single "
                    "level, such as a study with one subject): there is nothing to test"
                )
            hypotheses = compat.term_hypotheses(slices, len(mod.exog_names))
        return self._sm.mv_test(hypotheses)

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
        err = self.curve_errors()
        k = mod.n_control
        smry = compat.Summary()
        dep = f"P1..P{k} (x, y, z)" if k > 1 else "P1 (x, y, z)"
        gleft = [
            ("Dep. Variable:", [dep]),
            ("Formula:", [mod.formula if mod.formula is not None else "(design matrix)"]),
            ("Model:", [type(mod).__name__]),
            ("Method:", ["Least Squares"]),
            ("Basis:", [f"{mod.basis}, degree {mod.degree}" + (f", knots {mod.n_knots}" if mod.n_knots is not None else "")]),
            ("Date:", None),
            ("Time:", None),
        ]
        gright = [
            ("No. Observations:", [str(self.nobs)]),
            ("Df Residuals:", [str(self.df_resid)]),
            ("Df Model:", [str(self.df_model)]),
            ("Control points:", [str(k)]),
            ("Speed:", [str(mod.data.speed)]),
            ("Trial grid:", [f"{mod.data.n_points} points"]),
        ]
        smry.add_table_2cols(
            self, gleft=gleft, gright=gright, yname=dep, xname=mod.exog_names,
            title=title or f"{type(mod).__name__} Results",
        )
        Z = mod.data.tangent
        null = mod.evaluate(mod.control_points.mean(axis=0))
        # the rows of the paper's Table 1 (orientreg.diagnostics.error_table)
        fit_left = [
            ("Approximation:", [f"{_median_max(err['approximation'].to_numpy()):.4f}"]),
            ("This model:", [f"{_median_max(err['model'].to_numpy()):.4f}"]),
        ]
        fit_right = [
            (f"Slerp - {str(mod.data.speed).capitalize()}:",
             [f"{_median_max(bezier.curve_distance(Z)):.4f}"]),
            ("Null:", [f"{_median_max(bezier.curve_distance(Z, null)):.4f}"]),
        ]
        smry.add_table_2cols(
            self, gleft=fit_left, gright=fit_right, yname=dep, xname=mod.exog_names,
            title="Curve error: median over trials of max over time (radians)",
        )
        rsq = compat.SimpleTable(
            [[f"{v:.4f}".replace("-0.0000", "0.0000") for v in self.rsquared.to_numpy()]],  # no "-0"
            headers=list(mod.endog_names),
            stubs=["R-squared"],
        )
        smry.tables.append(rsq)
        ci = np.asarray(self._sm.conf_int(alpha=alpha), dtype=float).reshape(
            len(mod.endog_names), len(mod.exog_names), 2
        )
        smry.tables.append(
            compat.coefficient_table(
                self.params.to_numpy(), self.bse.to_numpy(), self.tvalues.to_numpy(),
                self.pvalues.to_numpy(), ci, mod.exog_names, mod.endog_names, alpha,
            )
        )
        return smry

    def _repr_html_(self):
        return self.summary().as_html()

    def __repr__(self):
        return f"<BezierRegressionResults: {self.model!r}>"

    # ------------------------------------------------------------------ prediction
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

    def _speed(self, speed, speed_model, exog, m):
        """Per-row speed as ``alpha(row, t)``; rows index exog rows."""
        if speed is not None and speed_model is not None:
            raise ValueError("give speed or speed_model, not both")
        if speed_model is not None:
            return synth.beta_alpha(*_beta_rows(speed_model.predict(exog), m, "speed_model.predict(exog)"))
        if speed is None:
            if self._speed_bad:
                raise ValueError(
                    "the training data's average speed profile is not finite: trials "
                    f"{first_ids(self._speed_bad)} have NaN speed profiles (alpha or beta_a/beta_b); "
                    "pass speed= or speed_model="
                )
            return synth.profile_alpha(self.speed_profile.index.to_numpy(), self.speed_profile.to_numpy())
        if _is_profile(speed):
            return lambda row, t: speed.alpha(t)
        if (
            isinstance(speed, (tuple, list))
            and len(speed) == 2
            and all(np.ndim(s) == 0 and not _is_profile(s) for s in speed)
        ):
            prof = BetaSpeedProfile(*speed)
            return lambda row, t: prof.alpha(t)
        if isinstance(speed, (tuple, list)) and all(_is_profile(s) for s in speed):
            return synth.beta_alpha(*_beta_rows(speed, m, "speed"))
        raise ValueError(
            "speed must be None (the training data's average profile), a "
            "BetaSpeedProfile, an (a, b) pair, or one BetaSpeedProfile per row of exog; "
            f"got {speed!r}"
        )

    def _compose(self, P, start, end, row, t, fn, dev=None):
        """Quaternions (F, 4) of rows with control points P (R, k, 3) and speed ``fn``."""
        return synth.compose(start, end, synth.clip_alpha(fn, row, t), self.model.basis_matrix(t),
                             P, row, dev)

    @staticmethod
    def _trajectory_set(quat, row, offsets, fs, trials):
        from orientreg.trajectory import TrajectorySet  # lazy: the ragged container, kept out of import time

        i = np.arange(len(row)) - offsets[row]
        trial_ids = trials.index.to_numpy()
        frame = pd.DataFrame(
            {"trial": trial_ids[row], "time": i / fs,
             "qx": quat[:, 0], "qy": quat[:, 1], "qz": quat[:, 2], "qw": quat[:, 3]}
        )
        return TrajectorySet.from_frame(
            frame, trial="trial", time="time", quat=QUAT_COLUMNS, trials=trials
        )

    @staticmethod
    def _row_table(exog, index):
        """Trial table of generated trajectories: ``row`` (exog's label) and exog's
        columns, minus those the pipeline derives from observed trajectories
        (they would not describe the generated ones, and
        ``TrajectorySet.slerp_residuals`` adds them afresh)."""
        if isinstance(exog, pd.DataFrame):
            tab = exog.reset_index(drop=True).drop(columns=list(_DERIVED), errors="ignore")
        else:
            tab = pd.DataFrame(index=pd.RangeIndex(len(index)))
        tab.insert(0, "row", np.asarray(index))
        return tab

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
            n = _n_frames(n_frames)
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

    def simulate(self, exog, start, end, n_sims, seed=None, n_frames=50, speed=None,
                 speed_model=None, duration_model=None, fs=25.0, within=True,
                 parameter_uncertainty=False, return_control_points=False):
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
        rng = synth.rng_from(seed)
        X, index = self.model._design_for(exog)
        mean = X @ self.params.to_numpy()  # (m, p)
        m, p = mean.shape
        k = self.model.n_control
        start = synth.unit_quaternions(start, m, "start")
        end = synth.unit_quaternions(end, m, "end")

        scale = None
        if parameter_uncertainty:
            scale = np.sqrt(1.0 + np.einsum("ij,jk,ik->i", X, self._xtx_inv, X))
        draws = synth.mvn_draw(mean, self.cov_resid.to_numpy(), n_sims, rng, scale)
        P = draws.reshape(n_sims * m, k, 3)  # virtual row r = s * m + i
        n_train = self._within.shape[0]
        pick = rng.integers(n_train, size=n_sims * m) if within else None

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
            n = _n_frames(n_frames)
            n_rows = np.full(R, n)
        else:
            fs = float(fs)
            n_rows = synth.frames_from_durations(
                duration_model.simulate(exog, n_sims, rng), fs,
                "duration_model.simulate(exog, n_sims, rng)", (n_sims, m),
            ).ravel()
        row, _, t, offsets = layout(n_rows)
        dev = self._deviation(pick[row], t) if within else None
        q = self._compose(P, start[exog_row], end[exog_row], row, t, fn, dev)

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

    def _deviation(self, j, t):
        """Within-curve deviations of training trials ``j`` (F,) at times ``t`` (F,)."""
        grid = self.model.data.t
        idx = np.clip(np.searchsorted(grid, t, side="right"), 1, len(grid) - 1)
        w = np.clip((t - grid[idx - 1]) / (grid[idx] - grid[idx - 1]), 0.0, 1.0)[:, None]
        return (1.0 - w) * self._within[j, idx - 1] + w * self._within[j, idx]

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
