"""Error diagnostics: the paper's Table 1 and cross-validated model comparison.

Faraway & Choe (2009, section 4) judge every model of the slerp residuals by
one figure: the median over curves of the maximum over time of the distance
between an observed residual curve and its prediction::

    dist(a, b) = max_k |a(u_k) - b(u_k)|,

a Euclidean norm in the tangent space (radians of rotation).  This module
holds that distance (:func:`curve_distance`, shared with
:mod:`orientreg.bezier` and the regression results), each Table 1 measure as
a function, the
:class:`ErrorTable` that gathers them (:func:`error_table`,
:func:`compare_models`), out-of-sample versions of the model rows computed
without refitting per fold, and the tangent-space distortion check of the
paper's discussion (:func:`tangent_distortion`, :func:`distortion_report`).

Every measure is vectorised over trials: group means come from one
:func:`numpy.bincount`, group medians from one sort, and the Bezier fits from
one least-squares solve per degree.
"""

from collections import deque
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pandas as pd
from scipy import optimize

from orientreg import compat
from orientreg._display import SummaryDisplay
from orientreg._groups import level_codes
from orientreg._numba import check_engine
from orientreg._errors import (
    Cells, check_degrees, column_space, cv_folds, dcol, distances, group_indicator, group_mean,
    group_sum, group_mean_values, group_median, label_series, median, names_index,
    NotApplicableError,
    ols_prediction, origin, parse_folds, Prediction, Table1Plan, within_distances, within_error,
    zero_codes,
)
from orientreg import quaternion as oq
from orientreg._progress import progress as _progress
from orientreg._validation import check_n_points, first_ids, integer
from orientreg import _errors, _pipeline
from orientreg._pipeline import grid_profiles, speed_profiles, tangent_curves
from orientreg._ragged import blocks, curve_distance
from orientreg.bezier import fit_curves, fit_degrees
from orientreg._design import formula_design, uses_columns
from orientreg.residuals import SlerpResiduals
from orientreg.speed import relative_time
from orientreg.timing import SpeedProfileModel

__all__ = [
    "NotApplicableError",
    "curve_distance",
    "within_subject_error",
    "between_subject_error",
    "slerp_error",
    "approximation_error",
    "null_error",
    "null_average_error",
    "group_mean_error",
    "model_error",
    "cv_folds",
    "ErrorTable",
    "error_table",
    "compare_models",
    "preferred_model",
    "ModelChoice",
    "tangent_distortion",
    "distortion_report",
    "TABLE1_TITLE",
    "TABLE1_ROWS",
]

#: The caption of the paper's Table 1, used as the title of every summary.
TABLE1_TITLE = (
    "Median of maximum prediction errors for the orientation trajectory models "
    "considered. Models involving Bezier curve fits have errors given for degrees "
    "d = 2, 3, 4 while other models report a single error."
)

#: The fixed rows of :func:`error_table`, in the paper's order.
TABLE1_ROWS = (
    "Within Subject",
    "Between Subject",
    "Slerp - Empirical",
    "Slerp - Average",
    "Approximation",
    "Null",
    "Null Average",
    "Subject Predictor",
    "Task Predictor",
)


# --------------------------------------------------------------------------
# inputs


def _residual_curves(residuals):
    """``(Z, t, trials)`` from a SlerpResiduals or an array (n, m, 3)."""
    if isinstance(residuals, SlerpResiduals):
        return residuals.tangent, residuals.t, residuals.trials
    if hasattr(residuals, "slerp_residuals"):  # a TrajectorySet: which speed is not ours to guess
        raise ValueError(
            f"got a {type(residuals).__name__}; pass its residuals at the speed to judge, "
            "e.g. ts.slerp_residuals(n_points=50, speed='empirical') (error_table takes "
            "the TrajectorySet itself)"
        )
    try:
        Z = np.asarray(residuals, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            "residuals must be a SlerpResiduals or an array of shape (n_trials, n_points, 3); "
            f"got {type(residuals).__name__}"
        ) from None
    if Z.ndim != 3 or Z.shape[2] != 3:
        raise ValueError(
            "residuals must be a SlerpResiduals or an array of shape "
            f"(n_trials, n_points, 3); got shape {Z.shape}"
        )
    if Z.shape[1] < 3:
        raise ValueError(f"curves need at least 3 grid points; got {Z.shape[1]}")
    if not np.all(np.isfinite(Z)):
        bad = np.flatnonzero(~np.isfinite(Z).all(axis=(1, 2)))
        raise ValueError(f"curves of trials at positions {first_ids(bad)} are not finite")
    n, m, _ = Z.shape
    return Z, np.linspace(0.0, 1.0, m), pd.DataFrame(index=pd.RangeIndex(n, name="trial"))


# --------------------------------------------------------------------------
# the distance and the measures


def within_subject_error(residuals, subject="subject", task="task"):
    """Within-subject error: replicate pairs against their own mean.

    Parameters
    ----------
    residuals : SlerpResiduals or array_like, shape (n_trials, n_points, 3)
        Slerp-residual curves.
    subject, task : str or array_like
        Columns of ``residuals.trials`` or one label per trial.

    Returns
    -------
    float
        ``median_{i,j} max_t |r_ijk(t) - r_ij.(t)|`` over the (subject
        ``i``, task ``j``) cells holding exactly two trials ``k = 1, 2``.

    Raises
    ------
    NotApplicableError
        If no cell holds exactly two trials.

    Notes
    -----
    Faraway & Choe (2009, section 4; 0.125 rad in their Table 1).  Cells with
    one trial have no replicate; cells with three or more are left out, as
    in the paper, which treats the push and pull versions of a grasp as a
    replicate pair.  For a pair both members are at the same distance
    ``max_t |r_ij1(t) - r_ij2(t)| / 2`` from the cell mean, so each cell
    counts once.  (The paper prints the mean as ``r_i.``; it is the mean over
    the replicates ``k``.)

    Examples
    --------
    >>> Z = np.zeros((3, 3, 3)); Z[0, 1] = [0.2, 0, 0]
    >>> within_subject_error(Z, subject=[1, 1, 2], task=[1, 1, 1])
    0.1
    """
    Z, _, trials = _residual_curves(residuals)
    s, _ = level_codes(trials, subject, "subject")
    j, _ = level_codes(trials, task, "task")
    return within_error(within_distances(Z, s, j))


def between_subject_error(residuals, task="task"):
    """Between-subject error: trials against the mean of their task.

    Parameters
    ----------
    residuals : SlerpResiduals or array_like, shape (n_trials, n_points, 3)
        Slerp-residual curves.
    task : str or array_like
        Column of ``residuals.trials`` or one label per trial.

    Returns
    -------
    float
        ``median_j median_{i,k} max_t |r_ijk(t) - r_.j.(t)|``: for each task
        ``j`` the median over its trials of the distance to the task's mean
        curve, then the median of those over tasks.

    Notes
    -----
    Faraway & Choe (2009, section 4; 0.242 rad in their text, 0.265 in
    Table 1).  A median of medians, not the median over all trials: every
    task weighs the same however many trials it has.

    Examples
    --------
    >>> Z = np.zeros((4, 3, 3)); Z[:, 1, 0] = [0.0, 0.2, 0.0, 0.6]
    >>> between_subject_error(Z, task=["a", "a", "b", "b"])
    0.2
    """
    Z, t, trials = _residual_curves(residuals)
    j, levels = level_codes(trials, task, "task")
    G = len(levels)
    (d,) = distances(Z, t, [Prediction(group_mean(j, G, Z), j, curves=True)])
    return float(np.median(group_median(j, G, d)))


def slerp_error(residuals):
    """Error of the slerp itself: each residual curve against the origin.

    Parameters
    ----------
    residuals : SlerpResiduals or array_like, shape (n_trials, n_points, 3)
        Slerp-residual curves, computed at the speed whose slerp is judged
        (empirical or average, see :meth:`TrajectorySet.slerp_residuals`).

    Returns
    -------
    float
        ``median_ijk max_t |r_ijk(t)|``.

    Notes
    -----
    Faraway & Choe (2009, section 4): 0.397 rad at each trial's empirical
    speed, 0.448 rad at the average speed profile.

    Examples
    --------
    >>> Z = np.zeros((3, 3, 3)); Z[:, 1, 2] = [0.1, 0.2, 0.4]
    >>> slerp_error(Z)
    0.2
    """
    Z, t, _ = _residual_curves(residuals)
    return median(distances(Z, t, [origin(Z)])[0], "Slerp")


def approximation_error(residuals, degree=2):
    """Error of each curve's own Bezier fit (not a prediction).

    Parameters
    ----------
    residuals : SlerpResiduals or array_like, shape (n_trials, n_points, 3)
        Slerp-residual curves.
    degree : int, default 2
        Bezier degree ``d``.

    Returns
    -------
    float
        ``median_l max_t |r_l(t) - r^(t, P_l)|`` with ``P_l`` the
        least-squares interior control points of curve ``l``.

    Notes
    -----
    Faraway & Choe (2009, section 4; 0.126, 0.083, 0.049 rad for d = 2, 3, 4).

    Examples
    --------
    >>> from orientreg.bezier import eval_bezier
    >>> Z = eval_bezier(np.array([[[0.2, 0.0, 0.1]]]), 5)  # a degree-2 curve
    >>> approximation_error(Z, 2) < 1e-15
    True
    """
    Z, t, _ = _residual_curves(residuals)
    d = integer(degree, "degree", 1)
    return median(distances(Z, t, [Prediction(fit_curves(Z, d, t=t))])[0], "Approximation")


def null_error(residuals, degree=2, cv=None, seed=0):
    """Error of the null model: the control points averaged over all trials.

    Parameters
    ----------
    residuals : SlerpResiduals or array_like, shape (n_trials, n_points, 3)
        Slerp-residual curves.
    degree : int, default 2
        Bezier degree ``d``.
    cv : None, str, int or array_like, optional
        Out-of-sample folds (see :func:`cv_folds`): each fold's trials are
        predicted by the mean control points of the other folds.
    seed : int, default 0
        Seed of the k-fold split when ``cv`` is an integer.

    Returns
    -------
    float
        ``median_l max_t |r_l(t) - r^(t, P_.)|`` with ``P_.`` the mean of the
        fitted control points.

    Notes
    -----
    Faraway & Choe (2009, section 4; 0.296, 0.371, 0.294 rad for d = 2, 3, 4).
    The same as :func:`group_mean_error` with a single group and as
    :func:`model_error` with the formula ``"~ 1"``.

    Examples
    --------
    >>> from orientreg.bezier import eval_bezier
    >>> Z = eval_bezier(np.array([[[0.2, 0, 0]], [[0.6, 0, 0]]]), 5)
    >>> round(null_error(Z, 2), 12)  # |0.2 - 0.4| * max B_1^2 = 0.2 / 2
    0.1
    """
    Z, _, _ = _residual_curves(residuals)
    return group_mean_error(residuals, np.zeros(len(Z), dtype=int), degree, cv=cv, seed=seed)


def null_average_error(residuals, cv=None, seed=0):
    """Error of the mean residual curve as the prediction of every curve.

    Parameters
    ----------
    residuals : SlerpResiduals or array_like, shape (n_trials, n_points, 3)
        Slerp-residual curves.
    cv : None, str, int or array_like, optional
        Out-of-sample folds (see :func:`cv_folds`): each fold's trials are
        predicted by the mean curve of the other folds.
    seed : int, default 0
        Seed of the k-fold split when ``cv`` is an integer.

    Returns
    -------
    float
        ``median_l max_t |r_l(t) - r_.(t)|``.

    Notes
    -----
    Faraway & Choe (2009, section 4; 0.288 rad).

    Examples
    --------
    >>> Z = np.zeros((3, 3, 3)); Z[:, 1, 0] = [0.0, 0.3, 0.6]
    >>> round(null_average_error(Z), 12)
    0.3
    """
    Z, t, trials = _residual_curves(residuals)
    values, index = group_mean_values(zero_codes(len(Z)), 1, Z, parse_folds(trials, cv, seed),
                                       "Null Average")
    return median(distances(Z, t, [Prediction(values, index, True)])[0], "Null Average")


def group_mean_error(residuals, group, degree=2, cv=None, seed=0):
    """Error of the group-mean model: control points averaged within groups.

    Parameters
    ----------
    residuals : SlerpResiduals or array_like, shape (n_trials, n_points, 3)
        Slerp-residual curves.
    group : str or array_like
        Column of ``residuals.trials`` (``"subject"`` gives the paper's
        Subject Predictor, ``"task"`` its Task Predictor) or one label per trial.
    degree : int, default 2
        Bezier degree ``d``.
    cv : None, str, int or array_like, optional
        Out-of-sample folds (see :func:`cv_folds`).  A held-out trial is
        predicted by the mean control points of the trials of its group in the
        other folds only.
    seed : int, default 0
        Seed of the k-fold split when ``cv`` is an integer.

    Returns
    -------
    float
        ``median_l max_t |r_l(t) - r^(t, P_g(l))|`` with ``P_g`` the mean of the
        fitted control points within group ``g``.

    Raises
    ------
    NotApplicableError
        If a held-out trial's group has no trial in the other folds (a subject
        factor under leave-one-subject-out): such a level cannot be predicted
        out of sample.

    Notes
    -----
    Faraway & Choe (2009, section 4): Subject Predictor 0.281, 0.375, 0.298
    and Task Predictor 0.251, 0.377, 0.278 rad for d = 2, 3, 4.  Equal to
    :func:`model_error` with the formula ``"~ C(group)"`` (least squares on a
    factor fits the group means), computed from group sums.  Out of sample,
    the prediction of trial ``l`` in group ``g`` and fold ``f`` is
    ``(S_g - S_gf) / (n_g - n_gf)`` from the sums ``S`` and counts ``n`` of
    the control points over groups and (group, fold) cells.

    Examples
    --------
    >>> from orientreg.bezier import eval_bezier
    >>> Z = eval_bezier(np.array([[[0.2, 0, 0]], [[0.6, 0, 0]]]), 5)
    >>> group_mean_error(Z, ["a", "b"], 2)
    0.0
    """
    Z, t, trials = _residual_curves(residuals)
    d = integer(degree, "degree", 1)
    g, levels = level_codes(trials, group, "group")
    name = group if isinstance(group, str) else "group"
    P = fit_curves(Z, d, t=t)
    values, index = group_mean_values(g, len(levels), P, parse_folds(trials, cv, seed),
                                       f"mean by {name}", levels)
    return median(distances(Z, t, [Prediction(values, index)])[0], f"mean by {name}")


def model_error(residuals, model, degree=2, cv=None, seed=0):
    """Error of a regression model of the control points.

    Parameters
    ----------
    residuals : SlerpResiduals or array_like, shape (n_trials, n_points, 3)
        Slerp-residual curves.
    model : str or array_like
        A patsy formula over ``residuals.trials`` (right-hand side, e.g.
        ``"~ C(task) + height"``), fitted here by multivariate least squares on
        the ``3(d - 1)`` flattened control points; or fitted control points
        of shape ``(n_trials, d - 1, 3)`` from any model (then ``degree`` is
        ``d`` implied by the shape and ``cv`` is not available).
    degree : int, default 2
        Bezier degree ``d`` (formulas only).
    cv : None, str, int or array_like, optional
        Out-of-sample folds (see :func:`cv_folds`), formulas only.
    seed : int, default 0
        Seed of the k-fold split when ``cv`` is an integer.

    Returns
    -------
    float
        ``median_l max_t |r_l(t) - r^(t, P^_l)|`` with ``P^_l`` the fitted (or,
        with ``cv``, the held-out predicted) control points of trial ``l``.

    Raises
    ------
    NotApplicableError
        If leaving a fold out makes the design unestimable (for instance it
        removes every trial of a factor level); the message names the fold
        and the design columns concerned.

    Notes
    -----
    The fitted values of a multivariate OLS are the per-column OLS fits, so
    one projection ``H Y`` with ``H = U U'`` (``U`` an orthonormal basis of the
    design's column space) fits every control-point column.  Leaving out a
    block ``G`` of trials changes its residuals to
    ``e_G(out) = (I - H_GG)^{-1} e_G``, computed in the design's own dimension
    as ``e_G + U_G (U_{-G}' U_{-G})^{-1} U_G' e_G`` (Woodbury), batched over
    all folds: no refit per fold (blocks smaller than the design's rank use
    ``(I - H_GG)^{-1}`` itself).  ``U_{-G}' U_{-G} = I - U_G' U_G`` is
    singular exactly when the design without ``G`` has lower rank, i.e. the
    held-out rows cannot be predicted.

    Unlike :class:`~orientreg.model.BezierRegression`, which refuses a
    rank-deficient design (its coefficients are not identified), a formula
    here may have aliased columns: only fitted values are needed, and the
    projection onto the column space defines them uniquely (the same figure
    as the formula with the aliased columns dropped).

    Examples
    --------
    >>> from orientreg.bezier import eval_bezier
    >>> Z = eval_bezier(np.array([[[0.2, 0, 0]], [[0.6, 0, 0]]]), 5)
    >>> sr = SlerpResiduals(Z, trials=pd.DataFrame({"x": [0.0, 1.0]}))
    >>> model_error(sr, "~ x", 2)
    0.0
    """
    Z, t, trials = _residual_curves(residuals)
    if not isinstance(model, str):
        P = np.asarray(model, dtype=float)
        if P.ndim != 3 or P.shape[0] != len(Z) or P.shape[2] != 3:
            raise ValueError(
                f"fitted control points must have shape ({len(Z)}, d - 1, 3); got {P.shape}"
            )
        if cv is not None:
            raise ValueError("cv needs a formula: fitted control points cannot be refitted")
        return median(distances(Z, t, [Prediction(P)])[0], "model")
    d = integer(degree, "degree", 1)
    X, cols = _design(model, trials)
    P = fit_curves(Z, d, t=t)
    pred = ols_prediction(X, P.reshape(len(Z), -1), parse_folds(trials, cv, seed), model, cols)
    return median(distances(Z, t, [Prediction(pred.reshape(P.shape))])[0], model)


# --------------------------------------------------------------------------
# predictions, in and out of sample


def _design(formula, trials):
    """The design matrix (n, p) and column names of a right-hand-side formula.

    Built by :func:`orientreg.formula.formula_design`, so a formula fails
    here exactly as in :meth:`BezierRegression.from_formula`.
    """
    X = formula_design(formula, trials, "the trial table")
    return X.to_numpy(dtype=float), list(X.columns)


# --------------------------------------------------------------------------
# the table


def _format_cell(x, float_format):
    return "" if not np.isfinite(x) else float_format % x


class ErrorTable(SummaryDisplay):
    """The Table 1 error figures, in sample and out of sample.

    Parameters
    ----------
    frame : pandas.DataFrame
        In-sample median maximum errors: one row per measure or model, columns
        ``"Error"`` (measures with a single figure) and ``"d = 2"``, ... (one per
        Bezier degree); NaN where a cell does not apply.
    cv_frame : pandas.DataFrame, optional
        The same rows and columns, holding the cross-validated figures of the
        model rows; NaN elsewhere.  Default all NaN.
    counts : pandas.Series, optional
        Sizes of the data (trials, subjects, tasks, replicate cells).
    cv : str, optional
        How the out-of-sample figures were made (``"leave one subject out"``).
    notes : sequence of str, optional
        Why some cells are missing.

    distances, cv_distances : pandas.DataFrame, optional
        Per-trial maximum errors (one row per trial, columns ``(row, col)``)
        of the cells that are medians over curves, in sample and out of
        sample: what :meth:`preferred_model` resamples.
    units : pandas.Series, optional
        The held-out unit of each trial (its fold: the person under leave one
        subject out) when cross-validation ran, else the subject (or None).
    formulas : dict, optional
        ``{row: formula}`` of the model rows (``"Null": "~ 1"``, ...).
    n_params : dict, optional
        ``{row: number of regression parameters}`` (per control-point
        coordinate: the rank of the row's design).

    Attributes
    ----------
    frame : pandas.DataFrame
        The in-sample columns, then, when cross-validation ran, the
        cross-validated ones beside them, labelled ``"d = 2 CV"``, ...
        (``"Error CV"`` for the Null Average row).
    in_sample : pandas.DataFrame
        The in-sample columns only (the ``frame`` argument).
    cv_frame, counts, cv, notes, distances, cv_distances, units, formulas, n_params
    model_rows : list of str
        The model rows (see :attr:`model_rows`).

    Examples
    --------
    >>> f = pd.DataFrame({"Error": [0.3], "d = 2": [np.nan]}, index=["Slerp"])
    >>> print(ErrorTable(f).summary().as_text())  # doctest: +ELLIPSIS
                   Median of maximum prediction errors ...
    """

    def __init__(self, frame, cv_frame=None, counts=None, cv=None, notes=(), distances=None,
                 cv_distances=None, units=None, formulas=None, n_params=None):
        self.in_sample = frame.copy()
        if cv_frame is None:
            cv_frame = pd.DataFrame(np.nan, index=frame.index, columns=frame.columns)
        if not (cv_frame.index.equals(frame.index) and cv_frame.columns.equals(frame.columns)):
            raise ValueError("cv_frame must have the rows and columns of frame")
        self.cv_frame = cv_frame.copy()
        self.counts = pd.Series(dtype=int) if counts is None else pd.Series(counts).copy()
        self.cv = cv
        self.notes = list(notes)
        self.distances, self.cv_distances, self.units = distances, cv_distances, units
        self.formulas = dict(formulas or {})
        self.n_params = dict(n_params or {})

    @classmethod
    def _of_parts(cls, frame, cv_frame, counts, cv, notes, rule, formulas, n_params):
        """A table from parts just made for it (not copied), its rule frames made on demand.

        ``rule`` is ``(cells, index, folds, units)`` of :func:`_rule_kwargs`:
        :attr:`distances`, :attr:`cv_distances` and :attr:`units` (pandas
        objects the table itself does not need: only
        :meth:`preferred_model` reads them) are built from it at the first
        access, the same objects the constructor would hold; ``counts`` is
        a dict, made the Series :attr:`counts` when first read.
        """
        out = cls.__new__(cls)
        out.in_sample, out.cv_frame, out._count_parts = frame, cv_frame, counts
        out.cv, out.notes = cv, list(notes)
        out._rule = rule
        out.formulas, out.n_params = dict(formulas), dict(n_params)
        return out

    def _rule_frames(self):
        """``(distances, cv_distances, units)``, built from the parts at the first call."""
        rule = self.__dict__.pop("_rule", None)
        if rule is not None:
            cells, index, folds, units = rule
            kw = _rule_kwargs(cells, index, folds, None, units)
            self._distances, self._cv_distances, self._units = (
                kw["distances"], kw["cv_distances"], kw["units"])
        d = self.__dict__
        return d.get("_distances"), d.get("_cv_distances"), d.get("_units")

    @property
    def counts(self):
        """pandas.Series: sizes of the data (trials, subjects, tasks, replicate cells)."""
        parts = self.__dict__.pop("_count_parts", None)
        if parts is not None:  # = pd.Series(parts), with the index of the names made once
            self._counts = pd.Series(list(parts.values()), index=names_index(list(parts)))
        return self._counts

    @counts.setter
    def counts(self, value):
        self.__dict__.pop("_count_parts", None)
        self._counts = value

    distances = property(lambda self: self._rule_frames()[0],
                         lambda self, v: self._set_rule_frame("_distances", v),
                         doc="pandas.DataFrame or None: per-trial maximum errors of the "
                             "in-sample cells.")
    cv_distances = property(lambda self: self._rule_frames()[1],
                            lambda self, v: self._set_rule_frame("_cv_distances", v),
                            doc="pandas.DataFrame or None: per-trial maximum errors of the "
                                "out-of-sample cells.")
    units = property(lambda self: self._rule_frames()[2],
                     lambda self, v: self._set_rule_frame("_units", v),
                     doc="pandas.Series or None: each trial's held-out unit (or subject).")

    def _set_rule_frame(self, name, value):
        self._rule_frames()  # the others made from the parts first
        setattr(self, name, value)

    @property
    def frame(self):
        """pandas.DataFrame: in-sample columns, then the ``"<col> CV"`` columns when CV ran."""
        if self.cv is None:
            return self.in_sample.copy()
        cv = self.cv_frame.rename(columns=lambda c: f"{c} CV")
        return pd.concat([self.in_sample, cv], axis=1)

    def preferred_model(self, rows=None, criterion=None, n_boot=1000, seed=0):
        """The simplest model row within one standard error of the best: see :func:`preferred_model`."""
        return preferred_model(self, rows=rows, criterion=criterion, n_boot=n_boot, seed=seed)

    def summary(self, float_format="%.3f", title=None):
        """The table as a statsmodels :class:`~statsmodels.iolib.summary.Summary`.

        Parameters
        ----------
        float_format : str, default "%.3f"
            Format of the figures; empty cells do not apply, and ``n/a`` in the
            out-of-sample table marks a model that cannot be predicted out of
            sample (the reason is in the notes).
        title : str, optional
            Default: the caption of the paper's Table 1.

        Returns
        -------
        statsmodels.iolib.summary.Summary
            In-sample table first; when cross-validated figures exist, a second
            table of the model rows headed by how they were made.  Renders with
            ``as_text()``, ``as_latex()`` and ``as_html()``.

        Examples
        --------
        >>> f = pd.DataFrame({"Error": [0.3]}, index=["Slerp"])
        >>> "0.300" in ErrorTable(f).summary().as_html()
        True
        """
        smry = compat.Summary()
        smry.tables.append(self._simple_table(
            self.in_sample, "In sample" if self.cv is not None else "",
            TABLE1_TITLE if title is None else title, float_format))
        if self.cv is not None:
            has_cv = np.isfinite(self.cv_frame.to_numpy(dtype=float)).any(axis=1)
            rows = self.cv_frame.index[has_cv | self.cv_frame.index.isin(self.model_rows)]
            # a cell with an in-sample figure but none out of sample could not be
            # predicted (a level seen only in the held-out fold): say so
            na = (np.isfinite(self.in_sample.loc[rows].to_numpy(dtype=float))
                  & ~np.isfinite(self.cv_frame.loc[rows].to_numpy(dtype=float)))
            smry.tables.append(self._simple_table(
                self.cv_frame.loc[rows], f"Out of sample: {self.cv}", "", float_format, na))
        extra = ["In-sample figures measure the fit; out-of-sample ones predict each "
                 "held-out trial from the other folds only."] if self.cv is not None else []
        if len(self.counts):
            extra.append(", ".join(f"{k}: {v}" for k, v in self.counts.items()))
        extra.extend(self.notes)
        if extra:
            smry.add_extra_txt(extra)
        return smry

    @staticmethod
    def _simple_table(frame, corner, title, float_format, na=None):
        cells = [[_format_cell(x, float_format) for x in row]
                 for row in frame.to_numpy(dtype=float)]
        if na is not None:
            for i, j in zip(*np.nonzero(na)):
                cells[i][j] = "n/a"
        table = compat.SimpleTable(
            cells,
            headers=list(frame.columns),
            stubs=[str(i) for i in frame.index],
            title=title,
        )
        table[0][0].data = corner  # the stub's header says which figures these are
        table[0][0].datatype = "stub"
        return table

    @property
    def model_rows(self):
        """list of str: the rows that predict curves from a model (Null, Null
        Average, Subject and Task Predictor, the ``models=`` rows), which
        cross-validation can judge; the measures of the data (Within and
        Between Subject, the slerps, Approximation) are not among them.

        Examples
        --------
        >>> f = pd.DataFrame({"Error": [0.3, 0.2]}, index=["Approximation", "Null"])
        >>> ErrorTable(f).model_rows
        ['Null']
        """
        fixed = set(TABLE1_ROWS) - {"Null", "Null Average", "Subject Predictor", "Task Predictor"}
        return [r for r in self.in_sample.index if r not in fixed]

    def __repr__(self):
        cv = f", cv={self.cv!r}" if self.cv is not None else ""
        return (f"<ErrorTable: {len(self.in_sample)} rows x {len(self.in_sample.columns)} "
                f"columns{cv}>")


def _predict_model_rows(cells, Z, trials, P, rows, folds):
    """Predictions of the group-mean and formula rows at every degree, in and out of sample.

    ``rows`` maps a row name to ``("group", (codes, levels))`` (see
    :func:`level_codes`) or ``("formula", f)``.
    The control points of all degrees are stacked side by side, so each row
    costs one group sum (or one projection and one batched fold solve).
    """
    n = len(Z)
    degrees = list(P)
    split = np.cumsum([3 * (d - 1) for d in degrees])[:-1]
    Y = np.concatenate([P[d].reshape(n, -1) for d in degrees], axis=1)
    for row, (kind, spec) in rows.items():
        if kind == "mixed":
            X, _ = _design(spec[0].formula, trials)
            cells.n_params[row] = column_space(X).shape[1]
            _mixed_rows(cells, row, spec, degrees, folds)
            continue
        if kind == "group":
            g, levels = spec
            cells.n_params[row] = len(levels)
        else:
            X, cols = _design(spec, trials)
            U = column_space(X)  # one SVD per formula, shared in and out of sample
            cells.n_params[row] = U.shape[1]  # the rank: aliased columns are not parameters
        for f, target in ((None, cells.frame), (folds, cells.cv_frame)):
            if target is cells.cv_frame and folds is None:
                continue
            try:
                if kind == "group":
                    values, index = group_mean_values(g, len(levels), Y, f, row, levels)
                else:
                    values, index = ols_prediction(X, Y, f, spec, cols, U), None
            except NotApplicableError as err:
                cells.note(err)
                continue
            for d, block in zip(degrees, np.split(values, split, axis=1)):
                pred = Prediction(block.reshape(len(block), d - 1, 3), index)
                cells.add_prediction(target, row, dcol(d), pred)


def _is_mixed(spec):
    """Whether a ``models`` entry is a model spec (:class:`orientreg.mixed.MixedSpec`) rather
    than a formula: it has ``fit(data, degree)`` and ``predict_known(results, exog)``."""
    return callable(getattr(spec, "fit", None)) and callable(getattr(spec, "predict_known", None))


def _mixed_rows(cells, row, spec, degrees, folds):
    """Predictions of a mixed-model row (``spec = (MixedSpec, SlerpResiduals)``).

    In sample the conditional prediction (fixed effects plus BLUPs); out of
    sample one fit per training fold and degree, the held-out trials predicted
    with the BLUPs of the levels the training folds saw, zero for new ones
    (the marginal prediction for a new person under leave one subject out).
    """
    mspec, data = spec
    trials = data.trials
    for f, target in ((None, cells.frame), (folds, cells.cv_frame)):
        if target is cells.cv_frame and folds is None:
            continue
        preds = {d: np.empty((len(trials), d - 1, 3)) for d in degrees}
        try:
            if f is None:
                for d in degrees:
                    res = mspec.fit(data, d)
                    preds[d][...] = res.predict(trials, kind="conditional")
            else:
                for k, name in enumerate(f.names):  # one fit per fold and degree
                    test = f.codes == k
                    for d in degrees:
                        try:
                            res = mspec.fit(data.select(~test), d)
                            preds[d][test] = mspec.predict_known(res, trials[test])
                        except ValueError as err:
                            raise NotApplicableError(
                                f"{row}: not applicable under {f.desc}: fold {name!r}: {err}"
                            ) from None
        except NotApplicableError as err:
            cells.note(err)
            continue
        for d in degrees:
            cells.add_prediction(target, row, dcol(d), Prediction(preds[d]))


def _check_models(models, fixed_rows=()):
    """The ``models`` dict of a table, checked, and the table's row names.

    ``fixed_rows`` are the rows the table has before the models (Table 1's).
    """
    models = {} if models is None else dict(models)
    for name, formula in models.items():
        if not isinstance(formula, str) and not _is_mixed(formula):
            raise ValueError(f"model {name!r}: the formula must be a string or an "
                             f"orientreg.mixed.MixedSpec; got {formula!r}")
    row_names = list(fixed_rows) + [str(k) for k in models]
    if len(set(row_names)) != len(row_names):
        raise ValueError(
            f"model names must be distinct and differ from the Table 1 rows; got {list(models)}"
        )
    return models, row_names


def _paper_table(emp, avg, subject, task, degrees, models, cv, seed, alt=None, engine="numpy"):
    """The table of :func:`error_table`: Table 1's rows, then the ``models`` rows.

    ``emp``: the residuals at the empirical speed, a SlerpResiduals or
    ``(curves, grid, trials)``.

    Table 1's rows are those of :class:`orientreg._errors.Table1Plan` (the
    plan that the dask path runs too), on the curves in memory.
    ``alt``: optional predicted-speed residuals (see :func:`_predicted_speed_rows`).
    ``avg``: the residuals at the average speed, or only their curves'
    distances to 0 (n,), or None.  ``engine``: that of the distance pass.
    """
    Z, t, trials = emp if isinstance(emp, tuple) else _residual_curves(emp)
    n = len(Z)
    plan = Table1Plan(trials, subject, task, degrees, Z.shape[1], cv, seed)
    models, row_names = _check_models(models, TABLE1_ROWS)
    cells = Cells(row_names, plan.cols, engine)
    P = fit_degrees(Z, t, plan.degrees)
    data = {"Z": Z, "Y": np.concatenate([P[d].reshape(n, -1) for d in plan.degrees], axis=1)}
    sums = {}  # a sum asked for twice (in sample and out of sample) is made once
    indicators = {}  # and the indicator of the same groups once (the curves' and the points')
    for src, codes, k in plan.requests:
        if (src, id(codes), k) not in sums:
            key = (k, codes.tobytes())
            if key not in indicators:
                indicators[key] = group_indicator(codes, k)
            sums[src, id(codes), k] = group_sum(codes, k, data[src], indicators[key])
    plan.predict(cells, [sums[src, id(codes), k] for src, codes, k in plan.requests],
                 lambda kind, values, index: Prediction(P[values]) if kind == "own"
                 else Prediction(values, index, curves=kind == "curves"))
    plan.finish(cells, within_distances(Z, *[c for c, _ in (plan.subject_codes, plan.task_codes)],
                                        engine=engine),
                None if avg is None else (lambda: median(avg, "Slerp")) if isinstance(
                    avg, np.ndarray) else (lambda: slerp_error(avg)))
    alt_rows = {row: ("group", spec) for row, spec in plan.group_rows.items()}
    formulas, units = _plan_rule_inputs(plan, cells, subject, task)
    return _finish_table(cells, emp, Z, t, trials, P, models, plan.folds, plan.counts, plan.cols,
                         alt, alt_rows, formulas=formulas, units=units)


#: Frames per chunk of ``error_table(ts, chunk_size="auto")``: about 5000
#: trials of 50 frames, whose arrays (some 100 bytes per frame) take about
#: 25 MB; the per-chunk costs are then under 2% of the time (figures in
#: ``docs/benchmarks.rst``).
AUTO_CHUNK_FRAMES = 1 << 18

#: Largest size of the whole set's residual curves (at the empirical speed,
#: ``n_trials x n_points x 24`` bytes) for which ``error_table(ts)`` (the
#: default ``chunk_size=None``) holds them; above it the table runs by chunks
#: of ``chunk_size="auto"``, which gives the same figures to the bit.  256 MiB:
#: about 220 000 trials at 50 points, where the whole-set path's peak is some
#: 650 MB beyond the set (2.4 times the curves); the chunks need a quarter of
#: it and about 1.1 times the CPU time (figures in ``docs/benchmarks.rst``).
WHOLE_SET_BYTES = 1 << 28


def _auto_chunk_size(ts):
    """Trials per chunk for ``chunk_size="auto"``: about :data:`AUTO_CHUNK_FRAMES` frames."""
    per_trial = max(1.0, ts.offsets[-1] / len(ts))
    return max(1, int(AUTO_CHUNK_FRAMES // per_trial))


def _whole_set_bytes(n_trials, n_points):
    """Bytes of the whole set's residual curves (the whole-set path's largest array)."""
    return n_trials * int(n_points) * 3 * 8


class _ChunkCurves:
    """Residual curves of chunks of trials of a TrajectorySet: numpy arrays only.

    Made once, before any thread starts, from the set's arrays (no pandas
    object is touched afterwards, so the chunks may run on threads).  The
    curves of trials ``a:b`` are those of the whole set to the bit: the speed
    profiles (whose sums restart at each trial, with rounding that depends on
    the block of trials computed together) are computed by the whole-set
    path's blocks of frames (:data:`orientreg._pipeline.BLOCK_FRAMES`), the
    first and last block of a chunk whole; the later steps are per trial.
    A speed profile the set has already cached is used as it is.
    """

    def __init__(self, ts, n_points, engine="numpy"):
        self.q, self.off, self.m, self.engine = ts.quat, ts.offsets, int(n_points), engine
        self.alpha = ts._known_speed_profiles()  # what the whole-set path would use
        self.starts = np.array([k0 for k0, _ in blocks(self.off, _pipeline.BLOCK_FRAMES)]
                               + [len(self.off) - 1])

    def profiles(self, a, b):
        """The empirical speed profiles of the frames of trials ``a:b``."""
        off, s = self.off, self.starts
        if self.alpha is not None:
            return self.alpha[off[a]:off[b]]
        i0, i1 = np.searchsorted(s, a, "right") - 1, np.searchsorted(s, b, "left")
        base = off[s[i0]]
        out = np.empty(off[s[i1]] - base)
        for k0, k1 in zip(s[i0:i1].tolist(), s[i0 + 1:i1 + 1].tolist()):
            o = off[k0:k1 + 1]  # one block of the whole set, as one block
            out[o[0] - base:o[-1] - base] = speed_profiles(self.q[o[0]:o[-1]], o - o[0], k1 - k0)
        return out[off[a] - base:off[b] - base]

    def curves(self, a, b, average=None):
        """``(alpha, offsets, curves)`` of trials ``a:b``: per-frame empirical profiles,
        the chunk's offsets and the residual curves at the empirical speed (and, at the
        ``average`` profile on the grid when given, each curve's largest norm: the
        slerp's error at that speed, without the curves)."""
        off = self.off
        alpha = self.profiles(a, b)
        o = off[a:b + 1] - off[a]
        jobs = [(alpha, None)] + ([] if average is None else [(None, average)])
        return alpha, o, tangent_curves(self.q[off[a]:off[b]], o, jobs, self.m, max_norm=(1,),
                                        engine=self.engine)


def _in_order(fn, items, n_jobs):
    """``fn(item)`` for every item, yielded in order.

    With ``n_jobs > 1`` the calls run on that many threads (numpy releases
    the GIL in its loops), at most ``n_jobs + 1`` results held at a time.
    """
    if n_jobs == 1:
        for item in items:
            yield fn(item)
        return
    with ThreadPoolExecutor(n_jobs) as pool:
        pending = deque()
        for item in items:
            pending.append(pool.submit(fn, item))
            if len(pending) > n_jobs:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()


def _local_sums(codes, X, acc=None):
    """Group sums of the rows of ``X`` over the groups present: ``(groups, sums)``.

    The same sums as :func:`group_sum` over every group (the rows of a group
    added in the same order), without a result row for each absent group:
    a chunk of trials touches a few of the (task, held-out subject) cells.
    With ``acc`` (the sums of the earlier rows, every group) the sums go on
    from them: each group's running sum continues with this chunk's rows, so
    that chunk by chunk the sums are :func:`group_sum`'s over all the rows to
    the bit (``acc[g]`` first, then the rows, added one by one in order).
    """
    u, inv = np.unique(codes, return_inverse=True)
    inv = inv.reshape(-1)
    if acc is None:
        return u, group_sum(inv, len(u), X)
    return u, group_sum(np.r_[np.arange(len(u)), inv], len(u), np.concatenate([acc[u], X]))


def _by_chunk(idx, chunk_size, n_chunks):
    """``idx`` split by the chunk of trials each falls in (``idx // chunk_size``)."""
    order = np.argsort(idx // chunk_size, kind="stable")
    cuts = np.searchsorted(idx[order] // chunk_size, np.arange(n_chunks + 1))
    return [order[cuts[c]:cuts[c + 1]] for c in range(n_chunks)]


def _streamed_table(ts, subject, task, degrees, n_points, cv, seed, chunk_size, n_jobs=1,
                    engine="numpy"):
    """Table 1 of a TrajectorySet by chunks of trials: no whole-set residual curves.

    The plan of :func:`_paper_table` (:class:`orientreg._errors.Table1Plan`),
    run in two passes over the frames, as the dask path runs it over
    partitions.  The first computes each chunk's residuals at the empirical
    speed and their fits, and sums the speed profiles on the grid (the
    average speed), the curves and the control points by the plan's groups;
    the second computes the residuals at both speeds and the fits again and
    measures every trial against every prediction (one float per trial and
    cell: all that is kept for every trial).  The same table as
    :func:`_paper_table` to the bit, for any chunk size and ``n_jobs``: the
    curves and fits are the whole set's (:class:`_ChunkCurves`), and every
    sum goes on chunk by chunk, in chunk order, from the earlier chunks' sums
    (:func:`_local_sums`), the rows added in the whole-set order.  The
    threads compute curves, fits and distances on numpy arrays only; the
    sums are taken in this thread, in chunk order.  ``engine``: that of the
    residual kernel and the distance pass.
    """
    n, m = len(ts), n_points
    # whole blocks of the distance pass (blocks of _errors.CHUNK trials from the
    # first trial): its matrix products then see the whole-set path's blocks
    chunk_size = -(-chunk_size // _errors.CHUNK) * _errors.CHUNK
    plan = Table1Plan(ts.trials, subject, task, degrees, m, cv, seed)
    cells = Cells(list(TABLE1_ROWS), plan.cols)
    t = np.linspace(0.0, 1.0, m)
    ranges = [(a, min(a + chunk_size, n)) for a in range(0, n, chunk_size)]
    shapes = {"Z": (m, 3), "Y": (sum(3 * (d - 1) for d in plan.degrees),)}
    source = _ChunkCurves(ts, m, engine)

    def fits(Z):  # every degree's control points, side by side (the plan's "Y")
        P = fit_degrees(Z, t, plan.degrees)
        return P, np.concatenate([P[d].reshape(len(Z), -1) for d in plan.degrees], axis=1)

    def first_pass(ab):  # one chunk's profiles on the grid, curves and fits
        a, b = ab
        alpha, o, (Z,) = source.curves(a, b)
        return grid_profiles(alpha, o, m), {"Z": Z, "Y": fits(Z)[1]}

    sums = {}  # a sum asked for twice (in sample and out of sample) is made once
    for src, codes, k in plan.requests:
        sums.setdefault((src, id(codes), k), (src, codes, np.zeros((k,) + shapes[src])))
    prof = np.zeros((1, m))
    for (a, b), (grid, data) in zip(ranges, _in_order(first_pass, ranges, n_jobs)):
        # running sums in trial order: the whole set's mean and group sums to the bit
        prof = np.add.reduce(np.concatenate([prof, grid]), axis=0, keepdims=True)
        for src, codes, acc in sums.values():
            u, S = _local_sums(codes[a:b], data[src], acc)
            acc[u] = S
    avg = prof[0] / n
    own = {}  # positions in cells.preds of each trial's own fits: made per chunk

    def make(kind, values, index):
        if kind == "own":
            own[len(cells.preds)] = values
            return None
        return Prediction(values, index, curves=kind == "curves")

    plan.predict(cells, [sums[src, id(codes), k][2] for src, codes, k in plan.requests], make)
    del sums
    shared = [k for k in range(len(cells.preds)) if k not in own]
    # replicate pairs (as within_distances): both members in one chunk, or kept aside
    s, j = plan.subject_codes[0], plan.task_codes[0]
    cell = s * (j.max() + 1) + j
    order = np.argsort(cell, kind="stable")
    cs = cell[order]
    starts = np.flatnonzero(np.r_[True, cs[1:] != cs[:-1]])
    pairs = starts[np.diff(np.r_[starts, len(cs)]) == 2]
    first, second = order[pairs], order[pairs + 1]
    del cell, order, cs, starts
    inside = first // chunk_size == second // chunk_size
    aside = np.flatnonzero(~inside)
    members = np.r_[first[aside], second[aside]]
    here_by = _by_chunk(first[inside], chunk_size, len(ranges))
    inside_pos = np.flatnonzero(inside)
    mine_by = _by_chunk(members, chunk_size, len(ranges))
    preds = [cells.preds[k] for k in shared]

    def second_pass(c):  # one chunk's distances to every prediction
        a, b = ranges[c]
        _, _, (Z, d_av) = source.curves(a, b, avg)
        P = fits(Z)[0]
        here = inside_pos[here_by[c]]
        half = 0.5 * (Z[first[here] - a] - Z[second[here] - a])
        mine = mine_by[c]
        return (distances(Z, t, preds, start=a, engine=engine),
                distances(Z, t, [Prediction(P[d]) for d in own.values()], engine=engine),
                d_av,
                here, distances(half, t, [origin(half)], engine=engine)[0], mine,
                Z[members[mine] - a])

    kept = np.empty((len(members), m, 3))
    D, frames = _distance_buffers(cells, n, ts.trials.index)
    d_avg = np.empty(n)
    d_within = np.empty(len(pairs))
    for (a, b), (Dc, Do, dav, here, dw, mine, Zm) in zip(
            ranges, _in_order(second_pass, range(len(ranges)), n_jobs)):
        for k, d in zip(shared, Dc):
            D[k][a:b] = d
        for k, d in zip(own, Do):
            D[k][a:b] = d
        d_avg[a:b] = dav
        d_within[here] = dw
        kept[mine] = Zm
    preds = None  # the predictions are measured: their memory (per cell) goes
    cells.preds.clear()
    half = 0.5 * (kept[:len(aside)] - kept[len(aside):])
    d_within[aside] = distances(half, t, [origin(half)], engine=engine)[0]
    plan.finish(cells, d_within, lambda: median(d_avg, "Slerp"))
    cells.set_distances(D)
    formulas, units = _plan_rule_inputs(plan, cells, subject, task)
    return ErrorTable(*cells.tables(), pd.Series(plan.counts), plan.desc, cells.notes,
                      **_rule_kwargs(cells, ts.trials.index, plan.folds, formulas, units, frames))


def _distance_buffers(cells, n, index):
    """Arrays for the per-trial distances to each of ``cells.preds``, and the frames
    that hold them.

    The distances that :meth:`Cells.distance_frames` would gather (the medians
    over trials, in sample and out of sample) are the columns of two
    column-major arrays, which become the two DataFrames without a copy (the
    same frames as :meth:`Cells.distance_frames`'s): the streamed table writes
    every chunk's distances into their final place, and the per-trial
    results are held once, not twice.
    """
    cols, where = {"in": [], "cv": []}, []
    for target, row, col, by in cells.keys:  # the order of Cells.set_distances
        which = "in" if target is cells.frame else "cv"
        where.append(None if by is not None else (which, len(cols[which])))
        if by is None:
            cols[which].append((row, col))
    bufs = {w: np.empty((n, len(c)), order="F") for w, c in cols.items()}
    D = [np.empty(n) if w is None else bufs[w[0]][:, w[1]] for w in where]
    frames = [pd.DataFrame(bufs[w], index=index, copy=False,
                           columns=pd.MultiIndex.from_tuples(cols[w], names=["row", "col"]))
              if cols[w] else None for w in ("in", "cv")]  # none out of sample: no folds
    return D, frames


def _plan_rule_inputs(plan, cells, subject, task):
    """What the selection rule needs of a Table 1 plan's rows: formulas and the subject units
    (as ``(levels, codes)``: the Series is made by :func:`_rule_kwargs`, when needed)."""
    cells.n_params.update({row: len(levels) for row, (_, levels) in plan.group_rows.items()})
    formulas = {"Null": "~ 1"}
    formulas.update({r: f"~ C({k})" for r, k in (("Subject Predictor", subject),
                                                  ("Task Predictor", task)) if isinstance(k, str)})
    s, s_levels = plan.subject_codes
    return formulas, (s_levels, s)


def _rule_kwargs(cells, index, folds, formulas, units, frames=None):
    """The ErrorTable arguments of the selection rule: per-trial errors, units, formulas.

    ``index`` labels the trials.  ``units``: labels of each trial, or
    ``(levels, codes)`` (ignored when there are folds: the units are then
    the folds).  ``frames``: the distance frames (in and out of sample) if
    already made (the streamed table writes the distances into them), else
    :meth:`Cells.distance_frames`.
    """
    if folds is not None:
        units = label_series(names_index(folds.names), folds.codes, index=index,
                             name=folds.desc)
    elif isinstance(units, tuple):
        levels, codes = units
        units = label_series(levels, codes, index=index, name=levels.name)
    elif units is not None:
        units = pd.Series(np.asarray(units), index=index, name=getattr(units, "name", None))
    dist, cv_dist = cells.distance_frames(index) if frames is None else frames
    return dict(distances=dist, cv_distances=cv_dist if folds is not None else None, units=units,
                formulas=formulas, n_params=cells.n_params)


def _models_table(residuals, degrees, models, cv, seed):
    """The table of :func:`compare_models`: one row per model."""
    Z, t, trials = _residual_curves(residuals)
    degrees = check_degrees(degrees)
    models, row_names = _check_models(models)
    cols = [dcol(d) for d in degrees]
    cells = Cells(row_names, cols)
    folds = parse_folds(trials, cv, seed, None, {})
    P = fit_degrees(Z, t, degrees)
    return _finish_table(cells, residuals, Z, t, trials, P, models, folds,
                         {"trials": len(Z)}, cols)


def _finish_table(cells, emp, Z, t, trials, P, models, folds, counts, cols, alt=None,
                  alt_rows=None, formulas=None, units=None):
    """The ``models`` rows, predicted and measured with the rows already in ``cells``.

    ``alt_rows``: the row specifications ``{name: (kind, spec)}`` of
    :func:`_predict_model_rows` of the table's other rows, measured again,
    with the models, against the predicted-speed residuals ``alt``.
    ``formulas`` names the formula of the fixed rows (``{"Null": "~ 1", ...}``);
    ``units`` labels each trial's unit when there are no folds (the subject).
    """
    if any(_is_mixed(v) for v in models.values()):
        data = emp if isinstance(emp, SlerpResiduals) else SlerpResiduals(Z, t=t, trials=trials)
    rows = {k: ("mixed", (v, data)) if _is_mixed(v) else ("formula", v)
            for k, v in models.items()}
    _predict_model_rows(cells, Z, trials, P, rows, folds)
    cells.measure(Z, t)
    cells.preds.clear()  # measured: the table keeps the cells (see ErrorTable._of_parts), not them
    desc = None if folds is None else folds.desc
    tables = cells.tables()
    if alt is not None:
        tables = _predicted_speed_rows(tables, alt, Z, t, trials, P, {**(alt_rows or {}), **rows},
                                       folds, cols, cells.notes, cells.engine)
    formulas = dict(formulas or {})
    formulas.update({k: getattr(v, "formula", v) for k, v in models.items()})
    # the counts, per-trial distances and units as pandas objects only if asked for
    return ErrorTable._of_parts(*tables, dict(counts), desc, cells.notes,
                                (cells, trials.index, folds, units), formulas, cells.n_params)


def _predicted_speed_rows(tables, alt, Z, t, trials, P, rows, folds, cols, notes,
                          engine="numpy"):
    """Append the model rows measured against residuals at a *predicted* speed.

    The predictions are those of the paper's rows (control points fitted to
    the empirical-speed residuals ``Z``, in sample or from the other folds);
    each is compared with the trial's residual recomputed with the slerp
    placed at the predicted speed profile (``alt["in"]`` in sample,
    ``alt["cv"]`` with the speed predicted from the other folds), so the
    figure is the error of the whole prediction, shape and timing.
    """
    label = alt["label"]
    names = {r: f"{r} [{label}]" for r in ["Null Average"] + list(rows)}
    frame, cv_frame = tables
    n = len(Z)
    for f, Z_alt, which in ((None, alt["in"], 0), (folds, alt.get("cv"), 1)):
        if which == 1 and folds is None:
            continue
        c = Cells(list(names.values()), cols, engine)
        target = c.frame if f is None else c.cv_frame
        values, index = group_mean_values(zero_codes(n), 1, Z, f, names["Null Average"])
        c.add_prediction(target, names["Null Average"], "Error",
                         Prediction(values, index, curves=True))
        _predict_model_rows(c, Z, trials, P, {names[r]: v for r, v in rows.items()}, f)
        c.measure(Z_alt, t)
        notes.extend(x for x in c.notes if x not in notes)
        extra = c.tables()[which]
        if which == 0:
            frame = pd.concat([frame, extra])
        else:
            cv_frame = pd.concat([cv_frame, extra])
    if folds is None:
        cv_frame = pd.DataFrame(np.nan, index=frame.index, columns=frame.columns)
    return frame, cv_frame


def _predicted_speed_residuals(ts, emp, avg, predicted_speed, speed_model, cv, seed, subject,
                               task, n_points, chunk_size):
    """Residual curves with the slerp at a predicted speed: in sample and out of fold.

    ``"average"``: the average empirical profile (in sample: over all trials;
    out of sample: over the trials of the other folds).  ``"model"``: the
    Beta CDF at the median ``(a, b)`` of a :class:`~orientreg.timing.SpeedProfileModel`
    with formula ``speed_model`` (out of sample: fitted on the other folds).
    """
    if predicted_speed not in ("average", "model"):
        raise ValueError(f"predicted_speed must be None, 'average' or 'model'; got {predicted_speed!r}")
    if isinstance(ts, SlerpResiduals) or not hasattr(ts, "offsets"):
        raise ValueError("predicted_speed needs the raw trajectories: pass a TrajectorySet")
    trials = emp.trials
    if predicted_speed == "model" and not {"beta_a", "beta_b"} <= set(trials.columns):
        fit = ts.beta_fit()  # the residual sets of error_table skip the Beta fit
        trials = trials.assign(beta_a=np.asarray(fit["a"], dtype=float),
                               beta_b=np.asarray(fit["b"], dtype=float))
    off = np.asarray(ts.offsets)
    n_frames = np.diff(off)
    rows = np.repeat(np.arange(len(n_frames)), n_frames)
    rel = relative_time(off)
    folds = parse_folds(trials, cv, seed, {"subject": subject, "task": task})

    def residuals(alpha):
        alpha = alpha.copy()
        alpha[off[:-1]] = 0.0
        alpha[off[1:] - 1] = 1.0
        mapping = dict(zip(ts.trials.index, np.split(alpha, off[1:-1])))
        kw = {} if chunk_size is None else {"chunk_size": chunk_size}
        return ts.slerp_residuals(n_points=n_points, speed=mapping, **kw).tangent

    if predicted_speed == "average":
        label = "average speed"
        out = {"in": avg.tangent}
        if folds is not None:
            grid = emp.alpha  # (n_trials, n_points): empirical profiles on the grid
            F = len(folds.names)
            sums = np.zeros((F, grid.shape[1]))
            np.add.at(sums, folds.codes, grid)
            counts = np.bincount(folds.codes, minlength=F)
            prof = (grid.sum(axis=0) - sums) / (len(grid) - counts)[:, None]  # (F, n_points)
            prof = prof[folds.codes]  # each trial: the other folds' average
            x = rel * (grid.shape[1] - 1)
            k = np.minimum(np.floor(x).astype(int), grid.shape[1] - 2)
            w = x - k
            out["cv"] = residuals((1 - w) * prof[rows, k] + w * prof[rows, k + 1])
    else:
        if not isinstance(speed_model, str):
            raise ValueError(f"speed_model must be a formula string; got {speed_model!r}")
        label = f"model speed {speed_model}"
        if not {"beta_a", "beta_b"} <= set(trials.columns):  # the table's passes skip the Beta fit
            fit = ts.beta_fit()
            trials = trials.assign(beta_a=fit["a"].to_numpy(), beta_b=fit["b"].to_numpy())

        def ab(train, test):
            res = SpeedProfileModel.from_formula(speed_model, trials.iloc[train]).fit()
            sh = res.predict(trials.iloc[test], which="shape")
            return sh["a"].to_numpy(), sh["b"].to_numpy()

        def alpha_at(a, b):
            from scipy import special
            return special.betainc(a[rows], b[rows], rel)

        everyone = np.arange(len(trials))
        out = {"in": residuals(alpha_at(*ab(everyone, everyone)))}
        if folds is not None:
            a, b = np.empty(len(trials)), np.empty(len(trials))
            for f in range(len(folds.names)):  # one speed fit per fold
                test = np.flatnonzero(folds.codes == f)
                a[test], b[test] = ab(np.flatnonzero(folds.codes != f), test)
            out["cv"] = residuals(alpha_at(a, b))
    out["label"] = label
    return out


def error_table(ts, subject="subject", task="task", degrees=(2, 3, 4), n_points=50,
                models=None, cv=None, seed=0, chunk_size=None, predicted_speed=None,
                speed_model="~ 1", progress=False, n_jobs=1, engine="numpy"):
    """The paper's Table 1 for a set of trajectories, optionally cross-validated.

    Parameters
    ----------
    ts : TrajectorySet or SlerpResiduals
        The trials, with ``subject`` and ``task`` columns in ``ts.trials``.  A
        TrajectorySet gives the residuals at the empirical and at the average
        speed (``ts.slerp_residuals(n_points, speed=...)``); with a
        SlerpResiduals (taken as the empirical ones) the "Slerp - Average"
        row is left empty, with a note.
    subject, task : str, default "subject", "task"
        Columns of the trial table identifying subjects and tasks.
    degrees : sequence of int, default (2, 3, 4)
        Bezier degrees; one column ``"d = <d>"`` each.
    n_points : int, default 50
        Grid of the residual curves made from a TrajectorySet (a SlerpResiduals
        keeps its own grid).
    models : dict, optional
        Extra rows ``{row name: formula}``: patsy right-hand sides over the
        trial table, fitted by multivariate least squares on the control points;
        or a :class:`~orientreg.mixed.MixedSpec` (formula and grouping terms),
        fitted as a :class:`~orientreg.mixed.MixedBezierRegression` at every
        degree: conditional predictions (with the BLUPs) in sample, and out
        of sample one fit per training fold with the BLUPs of the levels that
        fold saw (the marginal prediction for a held-out subject).
    cv : None, "subject", "task", str, int or array_like, optional
        Out-of-sample figures for the model rows (Null, Null Average, Subject
        Predictor, Task Predictor, ``models``): ``"subject"`` leaves one subject
        out, ``"task"`` one task out, another column name one of its levels,
        an int ``k`` gives a k-fold split (:func:`cv_folds` with ``seed``), an
        array gives the fold of each trial.
    seed : int, default 0
        Seed of the k-fold split.
    chunk_size : int or "auto", optional
        Trials per block when the residuals are computed from a TrajectorySet
        (see :meth:`TrajectorySet.slerp_residuals`).  With a TrajectorySet and
        neither ``models`` nor ``predicted_speed``, the table itself then runs
        by chunks of ``chunk_size`` trials (rounded up to a multiple of 256,
        the distance pass's block), in two passes over the frames (the plan
        of the dask path): the residual curves are never held for the whole
        set, so the memory beyond the set is about 660 bytes per trial at the
        peak (the grouping codes, the predictions of every group and fold,
        and one float per trial and cell of the table: the per-trial
        distances that :meth:`ErrorTable.preferred_model` resamples, 22 with
        ``cv="subject"``) and each chunk's arrays (about 100 bytes per frame
        of the chunk).  The trade-off: the
        empirical-speed residuals are computed twice (about 1.1 times the
        CPU time of the whole-set path), against holding the residual curves
        of the whole set (``24 n_points`` bytes per trial, 1200 at 50 points,
        and about 1.4 times that again in the whole-set path's other
        arrays).  ``"auto"`` takes chunks of about 2^18 frames
        (some 5000 trials of 50 frames, 25 MB of arrays): smaller chunks add
        per-chunk costs, larger ones only memory.  The figures and the
        per-trial distances are the whole-set path's to the bit, for any
        chunk size and ``n_jobs`` (the curves are computed by the same
        blocks, and every sum goes on chunk by chunk in trial order).  The
        default (None) holds the whole set's curves when they take at most
        :data:`WHOLE_SET_BYTES` (256 MiB: about 220 000 trials at 50 points)
        and runs by chunks of ``"auto"`` above it.
    predicted_speed : {None, "average", "model"}, optional
        Add end-to-end rows (needs a TrajectorySet): every model row's
        prediction (Null Average, Null, Subject and Task Predictor, ``models``)
        is placed at a *predicted* speed profile instead of the trial's own,
        and measured against the trial (its residual with the slerp at that
        speed).  ``"average"``: the average empirical profile; ``"model"``: the
        Beta CDF at the median ``(a, b)`` of a
        :class:`~orientreg.timing.SpeedProfileModel` with formula
        ``speed_model``.  Out of sample, the average or the speed model comes
        from the other folds as well.  The rows are labelled
        ``"<row> [average speed]"`` or ``"<row> [model speed <formula>]"``
        and follow the paper's rows.
    speed_model : str, default "~ 1"
        Formula of the speed model for ``predicted_speed="model"``.
    progress : bool, default False
        Report each stage (residual curves, the table) with its elapsed time on
        stderr.
    n_jobs : int, default 1
        Threads computing the chunks of a chunked table (their residual
        curves, fits and distances: numpy code only, on arrays made before
        the threads start; the sums are taken in the calling thread, in chunk
        order).  The table is the same to the bit for any ``n_jobs``; memory
        grows by one chunk's arrays per thread.  On the 2-core machine of
        ``docs/benchmarks.rst`` two threads gave no gain in wall time (the
        figures are there): leave it at 1 unless a measurement on your
        machine says otherwise.  Ignored when the table is not chunked.
    engine : {"numpy", "numba"}, default "numpy"
        Who runs the two passes that take most of the time: the residual
        kernel (slerp, residual, resampling and log map of every frame, at
        both speeds) and the distance pass (every trial against every
        prediction of the table).  ``"numba"`` runs them as compiled loops
        over each trial's frames and grid points (the optional dependency
        numba: ``pip install "orientreg[numba]"``; without it an
        ImportError names that command): the residual curves are the numpy
        engine's to the bit, the distances and figures the same to rounding
        (1e-16 seen), the chunked table the whole-set one to the bit, and
        the compiled loops release the GIL, so ``n_jobs`` threads run them
        side by side.  The trade-off: an optional dependency, and the first
        call after installing or upgrading orientreg compiles the kernels
        (a few seconds; numba caches them on disk, later processes load
        them in a fraction of a second).  The speed profiles, the fits and
        the pandas work stay numpy's; the figures are on
        ``docs/benchmarks.rst``.

    Returns
    -------
    ErrorTable
        ``.frame`` with rows "Within Subject", "Between Subject", "Slerp -
        Empirical", "Slerp - Average", "Approximation", "Null", "Null Average",
        "Subject Predictor", "Task Predictor" then the ``models``, columns
        "Error" and one per degree; ``.cv_frame`` the same shape; ``.counts``;
        ``.summary()``.

    Notes
    -----
    Each measure is described by its own function (:func:`within_subject_error`,
    ...).  Cross-validation refits nothing (mixed models excepted: one fit per
    fold and degree): group-mean models use group sums
    minus (group, fold) sums, formula models the block-deletion identity of
    the hat matrix (see :func:`model_error`).  A row that cannot be predicted
    out of sample (the subject means under leave-one-subject-out) is left
    empty and the reason is listed in ``.notes``.

    Examples
    --------
    >>> from orientreg.bezier import eval_bezier
    >>> rng = np.random.default_rng(0)
    >>> Z = eval_bezier(rng.normal(0, 0.2, (8, 1, 3)), 11)
    >>> trials = pd.DataFrame({"subject": np.repeat([1, 2], 4), "task": [1, 1, 2, 2] * 2})
    >>> tab = error_table(SlerpResiduals(Z, trials=trials), degrees=(2, 3), cv="task")
    >>> tab.frame.loc["Approximation"].round(12).tolist()  # in sample, then the CV columns
    [nan, 0.0, 0.0, nan, nan, nan]
    >>> tab.frame.columns[3:].tolist()
    ['Error CV', 'd = 2 CV', 'd = 3 CV']
    >>> int(tab.counts["replicate cells"])
    4
    """
    say = _progress(progress, "error_table")
    say("residual curves")
    n_jobs = integer(n_jobs, "n_jobs", 1, why=" (threads)")
    engine = check_engine(engine)
    if isinstance(chunk_size, str):
        if chunk_size != "auto":
            raise ValueError(f"chunk_size must be a positive integer, 'auto' or None; "
                             f"got {chunk_size!r}")
        chunk_size = _auto_chunk_size(ts) if hasattr(ts, "offsets") else None
    streamable = (hasattr(ts, "_residual_sets") and not models and predicted_speed is None
                  and all(g in ts.trials.columns for g in (subject, task, cv)
                          if isinstance(g, str)))
    if streamable:
        n_points = check_n_points(n_points)
    if (streamable and chunk_size is None
            and _whole_set_bytes(len(ts), n_points) > WHOLE_SET_BYTES):
        chunk_size = _auto_chunk_size(ts)  # too large to hold whole: the same table by chunks
    if isinstance(ts, SlerpResiduals):
        emp, avg = ts, None
    elif streamable and chunk_size is not None:
        # a TrajectorySet by chunks of trials: the residual curves are never held whole
        chunk_size = integer(chunk_size, "chunk_size", 1, why=" (trials per chunk) or None")
        say("table by chunks of trials" + ("" if cv is None else f", cross-validated ({cv!r})"))
        out = _streamed_table(ts, subject, task, degrees, n_points, cv, seed, chunk_size, n_jobs,
                              engine)
        say("done")
        return out
    elif hasattr(ts, "_residual_sets"):  # a TrajectorySet: both speeds in one pass
        # the Beta columns (a fit per trial) only when a formula or a grouping names them
        beta_cols = ("beta_a", "beta_b")
        beta = (any(uses_columns(getattr(f, "formula", f), beta_cols)
                    for f in (models or {}).values())
                or any(isinstance(g, str) and g in beta_cols for g in (subject, task, cv)))
        # the average speed's curves serve only the Slerp - Average row (its
        # distances to 0), unless the predicted-speed rows need them
        # without formulas the table reads only the set's own columns: its trial
        # table as it is, beside the curves (no residual sets, no table with the
        # added columns)
        table = not (streamable and not beta)
        emp, avg = ts._residual_sets(("empirical", "average"), n_points, chunk_size, beta,
                                     max_norm=(1,) if predicted_speed is None else (),
                                     table=table, engine=engine)
        if not table:
            emp = (emp, np.linspace(0.0, 1.0, n_points), ts.trials)
    elif hasattr(ts, "slerp_residuals"):  # anything else that gives residuals
        kw = {} if chunk_size is None else {"chunk_size": chunk_size}
        emp = ts.slerp_residuals(n_points=n_points, speed="empirical", **kw)
        avg = ts.slerp_residuals(n_points=n_points, speed="average", **kw)
    else:
        raise ValueError(
            f"error_table needs a TrajectorySet (or SlerpResiduals); got {type(ts).__name__}"
        )
    alt = None
    if predicted_speed is not None:
        say(f"residuals at the predicted speed ({predicted_speed!r})")
        alt = _predicted_speed_residuals(ts, emp, avg, predicted_speed, speed_model, cv, seed,
                                         subject, task, n_points, chunk_size)
    say("table" + ("" if cv is None else f", cross-validated ({cv!r})"))
    out = _paper_table(emp, avg, subject, task, degrees, models, cv, seed, alt=alt, engine=engine)
    say("done")
    return out


def compare_models(residuals, models, degrees=(2, 3, 4), cv=None, seed=0, progress=False):
    """Median maximum errors of several formula models of the control points.

    Parameters
    ----------
    residuals : SlerpResiduals
        Slerp-residual curves with the covariates in ``residuals.trials``.
    models : dict
        ``{row name: formula}``; patsy right-hand sides (``"~ 1"`` is the null
        model, ``"~ C(subject)"`` the subject means), or
        :class:`~orientreg.mixed.MixedSpec` mixed models (see
        :func:`error_table`; they need a SlerpResiduals with the grouping
        columns).
    degrees : sequence of int, default (2, 3, 4)
        Bezier degrees, one column ``"d = <d>"`` each.
    cv : None, str, int or array_like, optional
        Out-of-sample folds: a column name (leave one level out), an int k
        (k-fold with ``seed``) or the fold of each trial.
    seed : int, default 0
        Seed of the k-fold split.
    progress : bool, default False
        Report the start and end with the elapsed time on stderr.

    Returns
    -------
    ErrorTable
        One row per model; a model that cannot be estimated out of sample is
        left empty in ``cv_frame`` with the reason in ``notes``.

    Examples
    --------
    >>> from orientreg.bezier import eval_bezier
    >>> rng = np.random.default_rng(1)
    >>> Z = eval_bezier(rng.normal(0, 0.2, (6, 1, 3)), 11)
    >>> sr = SlerpResiduals(Z, trials=pd.DataFrame({"x": np.arange(6.0)}))
    >>> tab = compare_models(sr, {"null": "~ 1", "linear": "~ x"}, degrees=(2,), cv=3)
    >>> list(tab.cv_frame.index), list(tab.cv_frame.columns)
    (['null', 'linear'], ['d = 2'])
    """
    if not isinstance(models, dict) or not models:
        raise ValueError("models must be a non-empty dict {row name: formula}")
    say = _progress(progress, "compare_models")
    say(f"{len(models)} models" + ("" if cv is None else f", cross-validated ({cv!r})"))
    out = _models_table(residuals, degrees, models, cv, seed)
    say("done")
    return out


# --------------------------------------------------------------------------
# the preferred model: a stated rule


def _boot_medians(d, unit, counts):
    """Medians of ``d`` (n,) over cluster-bootstrap samples: ``(B,)``.

    Sample ``b`` repeats every trial of unit ``u`` ``counts[b, u]`` times;
    its median is :func:`numpy.median` of that sample (the mean of the two
    middle values when the sample size is even), from one sort of ``d`` and
    cumulative weights, no sample materialised.
    """
    order = np.argsort(d, kind="stable")
    ds = d[order]
    w = counts[:, unit[order]]  # (B, n) multiplicities in sorted order
    cw = np.cumsum(w, axis=1)
    half = cw[:, -1:] / 2.0
    lo = np.argmax(cw >= half, axis=1)  # the middle value(s): first reaching, first passing half
    hi = np.argmax(cw > half, axis=1)
    return 0.5 * (ds[lo] + ds[hi])


class ModelChoice:
    """The model row :func:`preferred_model` picks, with the figures behind the pick.

    Attributes
    ----------
    row, formula, degree, n_params, error
        The chosen row (its name in the table, its formula, the Bezier degree,
        regression parameters per coordinate, its median maximum error).
    criterion : str
        Which figures were compared: the cross-validation scheme
        (``"leave one subject out"``) or ``"in sample"``.
    candidates : pandas.DataFrame
        One row per (model row, degree) compared: ``row, formula, degree,
        n_params, error, diff`` (error minus the best row's), ``se`` (standard
        error of that difference), ``within`` (``diff <= se``).
    best, runner_up : pandas.Series
        The lowest and second-lowest error rows of ``candidates`` (``runner_up``
        None with a single candidate).
    diff, se : float
        The runner-up's difference from the best and its standard error.
    rule : str
        The rule in one sentence, with the units of the standard error.
    n_units : int
        Units resampled by the paired bootstrap.
    """

    def __init__(self, candidates, chosen, criterion, rule, n_units):
        self.candidates = candidates
        c = candidates.loc[chosen]
        self.row, self.formula, self.degree = c["row"], c["formula"], int(c["degree"])
        self.n_params, self.error = int(c["n_params"]), float(c["error"])
        self.criterion, self.rule, self.n_units = criterion, rule, n_units
        by_error = candidates.sort_values(["error", "n_params", "degree"], kind="stable")
        self.best = by_error.iloc[0]
        self.runner_up = by_error.iloc[1] if len(by_error) > 1 else None
        self.diff = np.nan if self.runner_up is None else float(self.runner_up["diff"])
        self.se = np.nan if self.runner_up is None else float(self.runner_up["se"])

    @property
    def line(self):
        """str: ``"Preferred model: <formula> at d = <degree>"``."""
        return f"Preferred model: {self.formula} at d = {self.degree}"

    def __repr__(self):
        return f"<ModelChoice: {self.formula} at d = {self.degree} ({self.criterion})>"


def preferred_model(table, rows=None, criterion=None, n_boot=1000, seed=0):
    """Choose a model row of an error table by the one-standard-error rule.

    Among the model rows (at every degree of the table), the row with the
    lowest median maximum error is the *best*; the choice is the simplest
    row (fewest regression parameters, then the lowest degree) whose error
    exceeds the best's by at most one standard error of that difference.

    Parameters
    ----------
    table : ErrorTable
        From :func:`error_table` or :func:`compare_models` (which keep the
        per-trial errors).
    rows : sequence of str, optional
        Model rows to compare; default every row with a formula (for the
        Table 1 that includes the subject means, which cannot be predicted
        for a held-out person and so drop out under leave one subject out).
    criterion : {None, "cv", "in sample"}, optional
        Figures to compare: default the cross-validated ones when the table
        has them, else the in-sample ones.
    n_boot : int, default 1000
        Paired bootstrap resamples.
    seed : int, default 0
        Seed of :func:`numpy.random.default_rng` for the resamples.

    Returns
    -------
    ModelChoice

    Notes
    -----
    The standard error of the difference between two rows comes from a
    paired cluster bootstrap over the held-out units (the people under leave
    one subject out, the folds otherwise; in sample: the subjects when the
    table knows them, else the trials): each resample draws units with
    replacement, takes all their trials, and recomputes both rows' medians
    on that same sample, so the rows' shared variation cancels.  With fewer
    than two units the trials are resampled instead.

    Examples
    --------
    >>> from orientreg.bezier import eval_bezier
    >>> rng = np.random.default_rng(0)
    >>> g = np.repeat([0, 1], 20)
    >>> P = np.where(g[:, None, None] == 1, 0.5, -0.5) + rng.normal(0, 0.05, (40, 1, 3))
    >>> sr = SlerpResiduals(eval_bezier(P, 11), trials=pd.DataFrame({"g": g}))
    >>> tab = compare_models(sr, {"null": "~ 1", "group": "~ C(g)"}, degrees=(2, 3), cv=5)
    >>> preferred_model(tab).line
    'Preferred model: ~ C(g) at d = 2'
    """
    if (not isinstance(table, ErrorTable) or table.distances is None
            or table.distances.shape[1] == 0):
        raise ValueError("preferred_model needs an ErrorTable from error_table or compare_models "
                         "in memory (with its per-trial errors; the dask path keeps none)")
    if criterion is None:
        criterion = "cv" if table.cv is not None else "in sample"
    if criterion not in ("cv", "in sample"):
        raise ValueError(f'criterion must be None, "cv" or "in sample"; got {criterion!r}')
    if criterion == "cv" and table.cv is None:
        raise ValueError('criterion "cv": this table was not cross-validated')
    frame, dist = ((table.cv_frame, table.cv_distances) if criterion == "cv"
                   else (table.in_sample, table.distances))
    rows = [r for r in table.formulas if r in table.n_params] if rows is None else list(rows)
    unknown = [r for r in rows if r not in table.formulas or r not in table.n_params]
    if unknown:
        raise ValueError(f"rows {unknown} are not model rows of the table; model rows: "
                         f"{[r for r in table.formulas if r in table.n_params]}")
    cand = []
    for r in rows:
        for col in frame.columns:
            if not str(col).startswith("d = ") or (r, col) not in dist.columns:
                continue
            if np.isfinite(frame.loc[r, col]):
                cand.append((r, table.formulas[r], int(str(col)[4:]), table.n_params[r],
                             float(frame.loc[r, col]), col))
    if not cand:
        raise ValueError(f"no model row of {rows} has a {criterion} figure to compare")
    cands = pd.DataFrame(cand, columns=["row", "formula", "degree", "n_params", "error", "col"])
    if isinstance(n_boot, bool) or not isinstance(n_boot, (int, np.integer)) or n_boot < 2:
        raise ValueError(f"n_boot must be an integer >= 2; got {n_boot!r}")
    n = len(dist)
    units = table.units
    unit_codes, levels = (pd.factorize(np.asarray(units), sort=True) if units is not None
                          else (np.arange(n), np.arange(n)))
    U = len(levels)
    what = ((f"the {U} held-out units ({units.name})" if criterion == "cv"
             else f"the {U} levels of {units.name}") if units is not None else f"the {U} trials")
    if U < 2:
        unit_codes, levels = np.arange(n), np.arange(n)
        U = n
        what = f"the {U} trials (fewer than two units)"
    rng = np.random.default_rng(seed)
    counts = rng.multinomial(U, np.full(U, 1.0 / U), size=n_boot)
    D = np.column_stack([dist[(r, c)].to_numpy(dtype=float) for r, c in zip(cands["row"],
                                                                           cands["col"])])
    block = max(1, int(4e6 // max(n, 1)))  # resamples per block: (block, n) weights in memory
    boot = np.concatenate([
        np.column_stack([_boot_medians(D[:, k], unit_codes, counts[a:a + block])
                         for k in range(D.shape[1])])
        for a in range(0, n_boot, block)])
    order = np.lexsort((cands["degree"], cands["n_params"], cands["error"]))
    b = order[0]
    cands["diff"] = cands["error"] - cands["error"].iloc[b]
    cands["se"] = np.std(boot - boot[:, [b]], axis=0, ddof=1)
    cands["within"] = cands["diff"] <= cands["se"]
    chosen = cands.index[cands["within"]][np.lexsort((
        cands.loc[cands["within"], "error"], cands.loc[cands["within"], "degree"],
        cands.loc[cands["within"], "n_params"]))[0]]
    label = table.cv if criterion == "cv" else "in sample"
    rule = (f"Rule: among {', '.join(dict.fromkeys(cands['formula']))} at "
            f"d = {', '.join(map(str, sorted(set(cands['degree']))))}, the simplest row (fewest "
            f"regression parameters, then the lowest degree) whose "
            f"{'in-sample' if criterion != 'cv' else label} median maximum error "
            f"is within one standard error of the lowest; each standard error is that of the "
            f"row's difference from the lowest, by a paired bootstrap over {what}, "
            f"{n_boot} resamples.")
    return ModelChoice(cands.drop(columns="col"), chosen, label, rule, U)


# --------------------------------------------------------------------------
# tangent-space distortion


def _distortion(radius, phi, s):
    """Angle between the sphere slerp and the tangent-space slerp (broadcast)."""
    radius, phi, s = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (radius, phi, s)))
    v1 = np.stack([radius, np.zeros_like(radius), np.zeros_like(radius)], axis=-1)
    v2 = radius[..., None] * np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=-1)
    sphere = oq.slerp(oq.expmap(v1), oq.expmap(v2), s)
    tangent = oq.expmap((1.0 - s)[..., None] * v1 + s[..., None] * v2)
    return oq.angle(sphere, tangent)


def tangent_distortion(radius, return_config=False):
    """Largest gap between a slerp on the sphere and the same slerp via the tangent space.

    Parameters
    ----------
    radius : float or array_like
        Size of the residuals, as a rotation angle from the identity in
        radians, ``0 <= radius <= pi``.
    return_config : bool, default False
        Also return the maximising configuration.

    Returns
    -------
    float or ndarray
        For each radius, ``max angle(slerp(q1, q2, s), expmap((1-s) v1 + s v2))``
        over orientations ``q1 = expmap(v1)``, ``q2 = expmap(v2)`` with
        ``|v1| = |v2| = radius`` and over ``0 <= s <= 1``, in radians.
    phi, s : float or ndarray
        With ``return_config``: the angle between ``v1`` and ``v2`` and the
        fraction ``s`` at the maximum.

    Notes
    -----
    The check suggested in the paper's discussion (section 5).  Both paths
    are equivariant under conjugation ``q -> g q g*`` (which rotates tangent
    vectors, ``expmap(Rv) = g expmap(v) g*``, and preserves great circles
    and angles), so the gap depends only on the radius, the angle ``phi``
    between ``v1`` and ``v2`` and ``s``.  It is maximised over
    ``(phi, s) in [0, pi] x [0, 1]`` by a 91 x 51 grid and then a bounded
    L-BFGS-B polish from the best grid point.  For small radii the gap
    grows like ``radius^3`` (the second-order Baker-Campbell-Hausdorff terms
    of the two paths cancel); beyond ``radius = pi/2`` some pairs of
    endpoints are more than a half turn apart and the shortest-path slerp
    leaves the tangent-space path altogether.

    Examples
    --------
    >>> round(float(tangent_distortion(0.0)), 12)
    0.0
    >>> bool(tangent_distortion(0.5) < 0.01)
    True
    """
    r = np.asarray(radius, dtype=float)
    if not np.all(np.isfinite(r)) or np.any(r < 0) or np.any(r > np.pi):
        raise ValueError(f"radius must lie in [0, pi] radians; got {radius!r}")
    phi = np.linspace(0.0, np.pi, 91)
    s = np.linspace(0.0, 1.0, 51)
    flat = r.ravel()
    grid = _distortion(flat[:, None, None], phi[None, :, None], s[None, None, :])
    best = np.empty(flat.shape)
    arg = np.empty((flat.size, 2))
    for i, ri in enumerate(flat):  # one polish per radius asked for
        a, b = np.unravel_index(np.argmax(grid[i]), grid[i].shape)
        res = optimize.minimize(
            lambda x, ri=ri: -float(_distortion(ri, x[0], x[1])),
            x0=[phi[a], s[b]], method="L-BFGS-B", bounds=[(0.0, np.pi), (0.0, 1.0)],
            # to the last digits: scipy's default stopping rule (ftol 2.2e-9) ends
            # the polish 3e-9 short of the maximum on scipy 1.12, at it on 1.15+
            options={"ftol": 1e-15, "gtol": 1e-12},
        )
        if -res.fun >= grid[i, a, b]:
            best[i], arg[i] = -res.fun, res.x
        else:
            best[i], arg[i] = grid[i, a, b], (phi[a], s[b])
    shape = r.shape
    out = best.reshape(shape)
    out = out[()] if out.ndim == 0 else out
    if not return_config:
        return out
    ph, ss = arg[:, 0].reshape(shape), arg[:, 1].reshape(shape)
    return out, (ph[()] if ph.ndim == 0 else ph), (ss[()] if ss.ndim == 0 else ss)


def distortion_report(residuals, quantiles=(0.5, 0.9, 0.99, 1.0)):
    """Tangent-space distortion at the sizes of a data set's largest residuals.

    Parameters
    ----------
    residuals : SlerpResiduals or array_like, shape (n_trials, n_points, 3)
        Slerp-residual curves.
    quantiles : sequence of float, default (0.5, 0.9, 0.99, 1.0)
        Quantiles of the per-trial residual size ``max_t |r_l(t)|`` to check
        (1.0 is the largest observed residual).

    Returns
    -------
    pandas.DataFrame
        One row per quantile, columns ``"radius"`` (rad), ``"distortion"``
        (rad, :func:`tangent_distortion`), ``"relative"`` (distortion /
        radius) and ``"distortion (deg)"``.

    Notes
    -----
    Faraway & Choe (2009, section 5) recommend this check before trusting
    the method on data that strays far from the slerp.  Compare the
    distortion with the errors of :func:`error_table`: a distortion much
    smaller than the within-subject error is negligible.

    Examples
    --------
    >>> Z = np.zeros((2, 3, 3)); Z[:, 1, 0] = [0.2, 0.4]
    >>> distortion_report(Z, quantiles=(1.0,))["radius"].tolist()
    [0.4]
    """
    q = np.asarray(quantiles, dtype=float)
    if q.ndim != 1 or np.any((q < 0) | (q > 1)):
        raise ValueError(f"quantiles must lie in [0, 1]; got {quantiles!r}")
    Z, t, _ = _residual_curves(residuals)
    radius = np.quantile(distances(Z, t, [origin(Z)])[0], q)
    dist = np.atleast_1d(tangent_distortion(np.minimum(radius, np.pi)))
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.where(radius > 0, dist / np.where(radius > 0, radius, 1.0), 0.0)
    labels = ["max" if x == 1 else "median" if x == 0.5 else f"{100 * x:g}%" for x in q]
    return pd.DataFrame(
        {"radius": radius, "distortion": dist, "relative": rel,
         "distortion (deg)": np.degrees(dist)},
        index=pd.Index(labels, name="quantile"),
    )
