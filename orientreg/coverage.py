"""Coverage of prediction bands for held-out trials, by cross-validation.

:func:`prediction_coverage` refits a model on all folds but one (by default
leaving one subject out), computes prediction bands for the held-out trials'
covariates and counts how often the held-out curves lie inside: at each
interior time and coordinate (*pointwise coverage*) and at all of them at once
(*whole-curve coverage*).  A band whose pointwise coverage is below its level
misses variation that new trials have (for a fixed-effects model left one
person out: the person level); a pointwise band's whole-curve coverage says
how often users reading it as a band for the whole movement are wrong.
"""

import numpy as np
import pandas as pd

from orientreg import compat
from orientreg._display import SummaryDisplay
from orientreg._groups import level_codes
from orientreg._validation import BAND_KINDS, check_level, choice, integer, work
from orientreg.residuals import SlerpResiduals
from orientreg.extrapolation import unchecked
from orientreg.bands import bands_from_draws
from orientreg.mixed import MixedBezierRegression, MixedBezierRegressionResults
from orientreg.model import BezierRegression
from orientreg.results import BezierRegressionResults

__all__ = ["CoverageResults", "prediction_coverage"]

#: Largest number of simulated values (rows x sims x points x 3) in one band call.
_CHUNK_VALUES = 4_000_000


def _fitter(model_or_formula, degree):
    """A function ``train -> fitted results with prediction_band``, and its description."""

    if isinstance(model_or_formula, str):
        formula = model_or_formula
        return (lambda train: BezierRegression.from_formula(formula, train, degree=degree).fit(),
                f"BezierRegression {formula} (degree {degree})")
    model = model_or_formula
    if isinstance(model, BezierRegressionResults):
        model = model.model
    if isinstance(model, BezierRegression):
        if model.formula is None:
            raise ValueError("prediction_coverage refits the model: give one made by from_formula")
        f, d, b, nk = model.formula, model.degree, model.basis, model.n_knots
        return (lambda train: BezierRegression.from_formula(f, train, degree=d, basis=b,
                                                            n_knots=nk).fit(),
                f"BezierRegression {f} (degree {d})")

    if isinstance(model, MixedBezierRegressionResults):
        model = model.model
    if isinstance(model, MixedBezierRegression):
        if model.formula is None:
            raise ValueError("prediction_coverage refits the model: give one made by from_formula")
        f, g, d, b, nk = model.formula, list(model.groups), model.degree, model.basis, model.n_knots
        return (lambda train: MixedBezierRegression.from_formula(f, train, groups=g, degree=d,
                                                                 basis=b, n_knots=nk).fit(),
                f"MixedBezierRegression {f} (degree {d}), groups {g}, new people")
    if callable(model):
        # any fit(train) -> results whose prediction_band(exog, level, kind, n_sims, seed)
        # returns an orientreg.bands.PredictionBand (e.g. a mixed model)
        return model, getattr(model, "__name__", "user-supplied fit")
    raise ValueError(
        "model_or_formula must be a formula string, a BezierRegression (or its results) or a "
        f"function fit(train) -> results; got {type(model_or_formula).__name__}"
    )


def _fold_codes(trials, cv):
    codes, names = level_codes(trials, cv, "cv fold")
    desc = f"leave one {cv} out" if isinstance(cv, str) else "leave one fold out (given folds)"
    if len(names) < 2:
        raise ValueError(f"cross-validation needs at least two folds; {desc} gives {len(names)}")
    return codes, list(names), desc


def _unique_rows(res, exog):
    """Positions of distinct design rows of ``exog`` and each trial's one."""
    design = getattr(getattr(res, "model", None), "_design_for", None)
    if design is None:
        return np.arange(len(exog)), np.arange(len(exog))
    X, _ = design(exog)
    _, first, inverse = np.unique(np.round(X, 12), axis=0, return_index=True, return_inverse=True)
    return first, inverse.ravel()


def _fold_bands(res, exog, levels, kinds, n_sims, seed, band_kwargs):
    """``{(kind, level): (lower, upper)}`` for the rows of ``exog``, and the grid.

    Fast path for results with ``simulate_curves(exog, n_sims, seed=, **kw)``
    and ``model.evaluate(predict(exog))``: one set of draws for every kind and
    level.  Otherwise one ``prediction_band`` call per kind and level (same seed).
    """

    out = {}
    with unchecked():  # held-out rows: a measurement, not a prediction to warn about
        if hasattr(res, "simulate_curves") and hasattr(getattr(res, "model", None), "evaluate"):
            draws = res.simulate_curves(exog, n_sims, seed=seed, **band_kwargs)
            mean = res.model.evaluate(res.predict(exog))
            t = res.model.data.t
            for kind in kinds:
                for band in bands_from_draws(mean, draws, t, levels, kind):
                    out[(kind, band.level)] = (band.lower, band.upper)
            return out, t
        for kind in kinds:
            for level in levels:
                band = res.prediction_band(exog, level=level, kind=kind, n_sims=n_sims, seed=seed,
                                           **band_kwargs)
                out[(kind, band.level)] = (band.lower, band.upper)
                t = band.t
    return out, t


def _bands_inside(res, exog, curves, levels, kinds, n_sims, seed, band_kwargs):
    """Inside-the-band booleans (n_trials, n_interior, 3) per (kind, level)."""
    first, inverse = _unique_rows(res, exog)
    n_points = curves.shape[1]
    chunk = max(1, _CHUNK_VALUES // (n_sims * n_points * 3))
    lims = {}
    for lo in range(0, len(first), chunk):
        # one seed per chunk, so that chunks draw independently
        got, t = _fold_bands(res, exog.iloc[first[lo:lo + chunk]], levels, kinds, n_sims,
                             [seed, lo], band_kwargs)
        for key, val in got.items():
            lims.setdefault(key, []).append(val)
    if t.shape != (n_points,):
        raise ValueError(f"the bands' grid ({t.size} points) is not the data's ({n_points})")
    interior = (t > 0.0) & (t < 1.0)
    out = {}
    for key, parts in lims.items():
        lower = np.concatenate([p[0] for p in parts])[inverse]
        upper = np.concatenate([p[1] for p in parts])[inverse]
        inside = (curves >= lower - 1e-12) & (curves <= upper + 1e-12)
        out[key] = inside[:, interior]
    return out


def prediction_coverage(model_or_formula, data, cv="subject", level=(0.5, 0.9, 0.95),
                        kind=("pointwise", "simultaneous"), degree=2, n_sims=1000, seed=0,
                        **band_kwargs):
    """Coverage of prediction bands for held-out trials, by cross-validation.

    Parameters
    ----------
    model_or_formula : str, BezierRegression, MixedBezierRegression, their results, or callable
        A formula (fitted as ``BezierRegression.from_formula(formula, train,
        degree=degree)``), a formula model or its results (refitted with its
        formula, degree and basis; a mixed model also with its grouping
        terms, its bands for new people), or a function ``fit(train) -> results``
        whose ``prediction_band(exog, level=, kind=, n_sims=, seed=)`` returns
        an :class:`~orientreg.bands.PredictionBand` (the hook for other
        models, e.g. one with random person effects).
    data : SlerpResiduals
        The trials, with the columns the model and ``cv`` use.
    cv : str or array_like, default "subject"
        A column of ``data.trials`` (leave one level out) or one fold label
        per trial.
    level : float or sequence of float, default (0.5, 0.9, 0.95)
    kind : str or sequence, default ("pointwise", "simultaneous")
    degree : int, default 2
        Degree for a formula.
    n_sims : int, default 1000
        Simulated curves per band.
    seed : int, default 0
        Fold ``f`` draws from ``SeedSequence([seed + f, chunk])``, so a
        fold's bands do not depend on the other folds.
    **band_kwargs
        Passed to ``simulate_curves`` / ``prediction_band`` (e.g.
        ``within=False``).

    Returns
    -------
    CoverageResults

    Examples
    --------
    >>> from orientreg.residuals import SlerpResiduals
    >>> rng = np.random.default_rng(0)
    >>> t = np.linspace(0, 1, 20)
    >>> person = rng.normal(0, 0.05, (6, 1, 3))[np.repeat(np.arange(6), 10)]
    >>> Z = np.sin(np.pi * t)[None, :, None] * (0.2 + person + rng.normal(0, 0.02, (60, 1, 3)))
    >>> sr = SlerpResiduals(Z, trials=pd.DataFrame({"subject": np.repeat(np.arange(6), 10)}))
    >>> cov = prediction_coverage("~ 1", sr, level=0.9, kind="simultaneous", n_sims=200)
    >>> cov.frame.columns.tolist()
    ['nominal', 'pointwise', 'whole curve', 'whole curve, fold min', 'whole curve, fold max']
    >>> bool(cov.frame["whole curve"].iloc[0] < 0.9)  # person-level variation is missing
    True
    """
    if not isinstance(data, SlerpResiduals):
        raise ValueError("data must be a SlerpResiduals (TrajectorySet.slerp_residuals()); got "
                         f"{type(data).__name__}")
    levels = [check_level(x) for x in np.atleast_1d(np.asarray(level, dtype=object))]
    kinds = [choice(k, "kind", BAND_KINDS) for k in ([kind] if isinstance(kind, str) else list(kind))]
    if not levels or not kinds:
        raise ValueError(f"give at least one level and one kind; got level={level!r}, "
                         f"kind={kind!r}")
    n_sims = integer(n_sims, "n_sims", 10)
    work([n_sims, data.tangent.shape[1], 3], "n_sims x n_points x 3 simulated values of a row",
         "lower n_sims")
    fit, what = _fitter(model_or_formula, degree)
    codes, names, desc = _fold_codes(data.trials, cv)
    trials = data.trials
    inside = {key: [] for key in ((k, lv) for k in kinds for lv in levels)}
    fold_of = []
    for f in range(len(names)):
        test = codes == f
        res = fit(data.select(~test))
        got = _bands_inside(res, trials[test], data.tangent[test], levels, kinds, int(n_sims),
                            int(seed) + f, band_kwargs)
        for key, val in got.items():
            inside[key].append(val)
        fold_of.append(np.full(int(test.sum()), f))
    fold_of = np.concatenate(fold_of)
    rows, by_fold = [], {}
    for (k, lv), parts in inside.items():
        ins = np.concatenate(parts)
        whole = ins.all(axis=(1, 2))
        per_fold = pd.Series(whole).groupby(fold_of).mean()
        per_fold.index = [names[i] for i in per_fold.index]
        by_fold[(k, lv)] = per_fold
        rows.append({"kind": k, "level": lv, "nominal": lv, "pointwise": ins.mean(),
                     "whole curve": whole.mean(), "whole curve, fold min": per_fold.min(),
                     "whole curve, fold max": per_fold.max()})
    frame = pd.DataFrame(rows).set_index(["kind", "level"])
    by_fold = pd.DataFrame(by_fold)
    by_fold.columns.names = ["kind", "level"]
    return CoverageResults(frame, by_fold, desc, what, n_trials=len(trials), n_sims=int(n_sims))


class CoverageResults(SummaryDisplay):
    """Pointwise and whole-curve coverage of prediction bands for held-out trials.

    Attributes
    ----------
    frame : pandas.DataFrame
        Index ``(kind, level)``; columns ``nominal``, ``pointwise`` (fraction of
        held-out trials' interior points and coordinates inside), ``whole
        curve`` (fraction of held-out trials inside everywhere) and the
        smallest and largest whole-curve coverage over the folds.
    by_fold : pandas.DataFrame
        Whole-curve coverage per held-out fold (rows) and (kind, level).
    cv, model : str
        Descriptions of the cross-validation and of the model.
    n_trials, n_sims : int
    """

    def __init__(self, frame, by_fold, cv, model, n_trials, n_sims):
        self.frame, self.by_fold = frame, by_fold
        self.cv, self.model = cv, model
        self.n_trials, self.n_sims = n_trials, n_sims

    def summary(self, float_format="%.3f", title=None):
        """The coverage table as a statsmodels :class:`~statsmodels.iolib.summary.Summary`.

        Returns
        -------
        statsmodels.iolib.summary.Summary
        """
        f = self.frame
        cells = [[float_format % x for x in row] for row in f.to_numpy(dtype=float)]
        stubs = [f"{k} {lv:g}" for k, lv in f.index]
        table = compat.SimpleTable(
            cells, headers=list(f.columns), stubs=stubs,
            title=title or f"Prediction-band coverage, {self.cv}",
        )
        smry = compat.Summary()
        smry.tables.append(table)
        smry.add_extra_txt([
            f"Model: {self.model}; {self.n_trials} held-out trials; {self.n_sims} simulated "
            "curves per band.",
            "Pointwise: fraction of held-out interior points (and coordinates) inside the band; "
            "whole curve: fraction of held-out curves inside at every interior point.",
        ])
        return smry

    def __repr__(self):
        return f"<CoverageResults: {len(self.frame)} bands, {self.cv}, {self.n_trials} trials>"
