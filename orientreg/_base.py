"""Shared bases of the control-point regressions: designs, results, trajectory synthesis.

Private, as linearmodels' ``shared/base.py``: the fixed-effects
(:mod:`orientreg.model`, :mod:`orientreg.results`), mixed
(:mod:`orientreg.mixed`) and spherical (:mod:`orientreg.spherical`) models and
their dask counterparts build on these, so that each rule is written once:

- :class:`DesignModel`: designs for new trials built as the fitted one was,
  and the evaluation of control points in the model's basis;
- :class:`PredictionChecks`: the extrapolation and distortion checks of the
  prediction entry points (:mod:`orientreg.extrapolation` computes them);
- :class:`ControlPointResults`: the base of the results that predict control
  points (the paper's curve-error figures, the training speed profile);
- :class:`TrajectoryPrediction`: the mixin that turns predicted control
  points into orientation trajectories (speed, composition, within-curve
  deviations, the generated trial table).
"""

import warnings

import numpy as np
import pandas as pd
from scipy import special

from orientreg import _synthesis as synth
from orientreg import bezier, compat
from orientreg._ragged import QUAT_COLUMNS, curve_distance, interp_curves
from orientreg._validation import first_ids, integer, work
from orientreg.extrapolation import (DISTORTION_TOLERANCE, DistortionWarning, Extrapolation,
                                     distortion_radius, training_summary)
from orientreg._design import as_rows, design_for
from orientreg.residuals import SlerpResiduals
from orientreg.speed import BetaSpeedProfile
from orientreg.trajectory import TrajectorySet


def select_subset(data, subset):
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


class DesignModel:
    """Builds designs for new trials the way the fitted design was built.

    Shared by the regression models of the control points
    (:class:`~orientreg.model.BezierRegression`,
    :class:`~orientreg.mixed.MixedBezierRegression` and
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
        >>> from orientreg.model import BezierRegression
        >>> sr = SlerpResiduals(np.zeros((4, 5, 3)))
        >>> BezierRegression(sr, np.ones((4, 1))).evaluate([[1.0, 0.0, 0.0]], [0.5])
        array([[0.5, 0. , 0. ]])
        """
        t = self._grid if t is None else t
        return bezier.eval_curves(control_points, t, self.degree, self.basis, self.n_knots)

    def _design_for(self, exog):
        """Design matrix (m, n_exog) for new trials, validated; and their index."""
        return design_for(exog, self.design_info, self.exog_names, self.formula,
                          self._trial_columns)


# trial-table columns that the pipeline derives from observed trajectories
DERIVED = ("duration", "n_frames", "beta_a", "beta_b")


def median_max(dist):
    return float(np.median(dist)) if dist.size else float("nan")


def check_n_frames(n_frames, n_trajectories=1):
    """``n_frames`` (an integer >= 2), with ``n_trajectories`` of that many frames
    within the work bound."""
    n = integer(n_frames, "n_frames", 2)
    work([n_trajectories, n, 4], "trajectories x n_frames x 4 quaternion values",
         "lower n_sims or n_frames, or simulate in batches of rows")
    return n


def is_profile(s):
    return hasattr(s, "a") and hasattr(s, "b") and hasattr(s, "alpha")


def beta_rows(profiles, m, what):
    profiles = list(profiles)
    if len(profiles) != m or not all(is_profile(p) for p in profiles):
        raise ValueError(f"{what} must give {m} BetaSpeedProfile objects, one per row of exog")
    return (np.array([p.a for p in profiles], dtype=float), np.array([p.b for p in profiles], dtype=float))


#: Share of a row's simulated curves that may pass :func:`distortion_radius`
#: before :class:`DistortionWarning` is emitted for simulations (a few tail draws
#: passing says little about the model).
DISTORTION_SHARE = 0.01


def warn_distortion(angles, what, index, stacklevel=2, share=None):
    """Emit :class:`DistortionWarning` for rows whose residual angles pass the radius.

    ``angles`` (m,) are the rows' largest residual angles; with ``share``
    (m,), the fraction of each row's simulated curves that pass, the rule is
    ``share > DISTORTION_SHARE`` instead.
    """
    radius = distortion_radius()
    angles = np.asarray(angles, dtype=float)
    bad = angles > radius if share is None else np.asarray(share) > DISTORTION_SHARE
    if not bad.any():
        return
    idx = np.flatnonzero(bad)
    labels = first_ids(pd.Index(index)[idx])
    if share is None:
        detail = ", ".join(f"{lab!r} ({np.degrees(a):.0f} deg)" for lab, a in zip(labels, angles[idx]))
    else:
        detail = ", ".join(f"{lab!r} ({100 * s:.1f}%)" for lab, s in zip(labels, np.asarray(share)[idx]))
    warnings.warn(
        f"{what} of rows {detail} reach residual angles beyond "
        f"{np.degrees(radius):.0f} deg, where the tangent-space approximation distorts "
        f"by more than {np.degrees(DISTORTION_TOLERANCE):.0f} deg (the check of Faraway & "
        "Choe 2009, section 5): the prediction is not credible there",
        DistortionWarning, stacklevel=stacklevel + 1,
    )


def _row_index(exog):
    if isinstance(exog, (pd.DataFrame, pd.Series, dict)):
        return as_rows(exog).index
    return pd.RangeIndex(np.atleast_2d(np.asarray(exog)).shape[0])


class PredictionChecks:
    """Mixin of the results that predict control points from a design.

    Needs ``self.model`` with ``exog`` (the training design), ``exog_names``,
    ``design_info``, ``_design_for(exog)`` and ``evaluate(P)``, and a
    training table in ``model.data.trials`` (or ``model.curves.trials``).
    """

    def _training_summary(self):
        cached = self.__dict__.get("_extrapolation_training")
        if cached is None:
            mod = self.model
            data = getattr(mod, "data", None)
            trials = getattr(data, "trials", None)
            if trials is None:
                trials = getattr(getattr(mod, "curves", None), "trials", None)
            cached = training_summary(mod.exog.to_numpy(dtype=float), trials, mod.design_info,
                                      mod.exog_names)
            self.__dict__["_extrapolation_training"] = cached
        return cached

    def _extrapolation_parts(self, exog):
        """``(index, parts)`` for :class:`Extrapolation`: one part, the model's design."""
        X, index = self.model._design_for(exog)
        if self.model.design_info is not None:
            rows = as_rows(exog)
        else:
            rows = pd.DataFrame(X, columns=self.model.exog_names, index=index)
        return index, [("shape", self._training_summary(), X, rows)]

    def _predicted_curves(self, exog):
        """The predicted (mean) residual curves (m, n_points, 3) of the rows."""
        return self.model.evaluate(self.predict(exog))

    def extrapolation(self, exog):
        """How far new covariate rows lie from the training data.

        Parameters
        ----------
        exog : pandas.DataFrame
            New rows, as for ``predict``.

        Returns
        -------
        orientreg.extrapolation.Extrapolation
            Per row: the leverage ``x'(X'X)^{-1}x`` against the largest
            training leverage, each numeric covariate's position against its
            training range, whether its combination of factor levels was
            observed; ``to_frame()``, ``summary()``.

        Examples
        --------
        >>> res = _example_results()
        >>> res.extrapolation(pd.DataFrame({"g": ["a", "b"]})).extrapolated.tolist()
        [False, False]
        """
        parts = self._extrapolation_parts(exog)
        if parts is None:
            raise ValueError("this model carries no summary of its training data (a model file "
                             "written before the extrapolation check): nothing to compare with")
        return Extrapolation(*parts)

    def _check_extrapolation(self, exog):
        """Warn of rows beyond the data and of predicted curves beyond the distortion radius."""
        parts = self._extrapolation_parts(exog)
        if parts is not None:
            Extrapolation(*parts).warn(stacklevel=3)
        curves = self._predicted_curves(exog)
        angles = np.linalg.norm(curves, axis=-1).max(axis=-1)
        warn_distortion(angles, "the predicted residual curves", _row_index(exog), stacklevel=3)

    def _check_output(self, name, exog, out, args, kwargs):
        """Distortion of simulated curves (``simulate_curves``) and of bands (``prediction_band``)."""
        if name == "simulate_curves":
            ang = np.linalg.norm(out, axis=-1).max(axis=-1)  # (n_sims, m)
            share = (ang > distortion_radius()).mean(axis=0)
            warn_distortion(ang.max(axis=0), "the simulated residual curves", _row_index(exog),
                            stacklevel=3, share=share)
        elif name == "prediction_band":
            warn_distortion(out.widest()["angle"].to_numpy(), "the prediction band's widest points",
                            out.index, stacklevel=3)


def header_rows(results, method, left=()):
    """What a control-point model is, as the rows of its summary's header.

    ``Dep. Variable:``, ``Formula:``, ``Model:``, ``Method:``, ``Basis:``,
    then the rows ``left``: the left column of :func:`summary_header` and of
    the MANOVA's header (:meth:`BezierRegressionResults.mv_test
    <orientreg.results.BezierRegressionResults.mv_test>`).

    Parameters
    ----------
    results : ControlPointResults
        Fitted results; ``results.model`` has ``formula``, ``basis``,
        ``degree``, ``n_knots`` and ``endog_names`` (three per control point).
    method : str
        How the model was fitted (``"Least Squares"``, ``"REML"``, ...).
    left : sequence of (str, str)
        The model's own rows.

    Returns
    -------
    list of (str, str)

    Examples
    --------
    >>> header_rows(_example_results(), "Least Squares")[:2]
    [('Dep. Variable:', 'P1 (x, y, z)'), ('Formula:', '~ C(g)')]
    """
    mod = results.model
    k = len(mod.endog_names) // 3
    n_knots = getattr(mod, "n_knots", None)
    return [
        ("Dep. Variable:", f"P1..P{k} (x, y, z)" if k > 1 else "P1 (x, y, z)"),
        ("Formula:", mod.formula if mod.formula is not None else "(design matrix)"),
        ("Model:", type(mod).__name__),
        ("Method:", method),
        ("Basis:", f"{mod.basis}, degree {mod.degree}"
                   + (f", knots {n_knots}" if mod.basis == "bspline" and n_knots is not None
                      else "")),
    ] + list(left)


def summary_header(smry, results, method, left=(), right=(), title=None, date=False):
    """The header of a control-point model's summary, the same for every model.

    :func:`header_rows` (what the model is, then the model's own rows) and the
    rows ``right``, laid out by :func:`orientreg.compat.summary_header`
    (statsmodels' two columns).

    Parameters
    ----------
    smry : statsmodels.iolib.summary.Summary
    results, method, left
        As for :func:`header_rows`.
    right : sequence of (str, str)
        The right column.
    title : str, optional
        Default ``"<model class> Results"``.
    date : bool, default False
        Close the left column with the date and time.

    Returns
    -------
    SimpleTable

    Examples
    --------
    >>> smry = compat.Summary()
    >>> tab = summary_header(smry, _example_results(), "Least Squares",
    ...                      right=[("No. Observations:", "30")])
    >>> print(tab)
                                BezierRegression Results
    ==============================================================================
    Dep. Variable:           P1 (x, y, z)   No. Observations:                   30
    Formula:                       ~ C(g)
    Model:               BezierRegression
    Method:                 Least Squares
    Basis:               bezier, degree 2
    ==============================================================================
    """
    return compat.summary_header(smry, title or f"{type(results.model).__name__} Results",
                                 header_rows(results, method, left), right, date=date)


class ControlPointResults(PredictionChecks):
    """The base of the results that predict control points: the paper's curve-error figures.

    The results base of :class:`~orientreg.results.BezierRegressionResults`,
    :class:`~orientreg.mixed.MixedBezierRegressionResults` and
    :class:`~orientreg.spherical.SphericalBezierRegressionResults`: needs
    ``fittedvalues``, ``predict(exog)`` and a model with ``data``
    (SlerpResiduals or None), ``control_points`` and ``evaluate(P, t)``.
    The extrapolation and distortion checks of every prediction entry point
    (``extrapolation(exog)``) come from
    :class:`PredictionChecks`.
    """

    def _set_training_curves(self, model):
        """The within-curve deviations of the training trials from their own fits
        (``_within``, ends pinned at zero) and the training speed profile."""
        data = model.data
        within = data.tangent - model.evaluate(model.control_points)
        within[:, 0] = 0.0
        within[:, -1] = 0.0
        self._within = within
        self._set_speed_profile(data.t, *self._average_alpha(data))

    def _set_speed_profile(self, t, mean, bad=None):
        """The training speed profile: ``speed_profile`` and ``_speed_bad``.

        ``mean`` is the training trials' mean speed profile on the grid ``t``
        (clipped to [0, 1], its ends pinned at 0 and 1), ``bad`` the ids of
        the trials whose profile is not finite; ``bad=None`` is the path from
        sufficient statistics (the ``_from_moments`` constructors), where a
        non-finite mean says that some trials' profiles are NaN but not which.
        """
        mean = np.asarray(mean, dtype=float)
        if bad is None:
            bad = [] if np.isfinite(mean).all() else ["(ids not in the moments)"]
        prof = np.clip(mean, 0.0, 1.0)
        prof[0], prof[-1] = 0.0, 1.0
        self._speed_bad = bad
        self.speed_profile = pd.Series(prof, index=pd.Index(t, name="t"), name="alpha")

    @staticmethod
    def _average_alpha(data):
        """The mean speed profile of the training trials (not clipped), and the
        ids of trials whose profile is not finite (they make the mean NaN)."""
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
        return per_trial.mean(axis=0), bad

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
        approx = curve_distance(data.tangent, mod.evaluate(mod.control_points))
        model = curve_distance(data.tangent, mod.evaluate(self.fittedvalues))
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
            return median_max(self.curve_errors()["model"].to_numpy())
        if not isinstance(data, SlerpResiduals):
            raise ValueError(
                f"data must be a SlerpResiduals (curves plus their trial table); "
                f"got {type(data).__name__}"
            )
        P = self.predict(data.trials, check_extrapolation=False)  # a measurement, not a prediction
        return median_max(curve_distance(data.tangent, self.model.evaluate(P, data.t)))


class TrajectoryPrediction:
    """Mixin: orientation trajectories from predicted control points.

    For results with ``model`` (``basis_matrix(t)``, ``data.t``),
    ``speed_profile`` and ``_speed_bad`` (the training speed profile,
    :meth:`ControlPointResults._set_training_curves`) and ``_within`` (the
    training trials' within-curve deviations): the fixed-effects and the mixed
    results.
    """

    def _speed(self, speed, speed_model, exog, m):
        """Per-row speed as ``alpha(row, t)``; rows index exog rows."""
        if speed is not None and speed_model is not None:
            raise ValueError("give speed or speed_model, not both")
        if speed_model is not None:
            return synth.beta_alpha(*beta_rows(speed_model.predict(exog), m, "speed_model.predict(exog)"))
        if speed is None:
            if self._speed_bad:
                raise ValueError(
                    "the training data's average speed profile is not finite: trials "
                    f"{first_ids(self._speed_bad)} have NaN speed profiles (alpha or beta_a/beta_b); "
                    "pass speed= or speed_model="
                )
            return synth.profile_alpha(self.speed_profile.index.to_numpy(), self.speed_profile.to_numpy())
        if is_profile(speed):
            return lambda row, t: speed.alpha(t)
        if (
            isinstance(speed, (tuple, list))
            and len(speed) == 2
            and all(np.ndim(s) == 0 and not is_profile(s) for s in speed)
        ):
            prof = BetaSpeedProfile(*speed)
            return lambda row, t: prof.alpha(t)
        if isinstance(speed, (tuple, list)) and all(is_profile(s) for s in speed):
            return synth.beta_alpha(*beta_rows(speed, m, "speed"))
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
            tab = exog.reset_index(drop=True).drop(columns=list(DERIVED), errors="ignore")
        else:
            tab = pd.DataFrame(index=pd.RangeIndex(len(index)))
        tab.insert(0, "row", np.asarray(index))
        return tab

    def _deviation(self, j, t):
        """Within-curve deviations of training trials ``j`` (F,) at times ``t`` (F,)."""
        return interp_curves(self._within, self.model.data.t, t, rows=j)
