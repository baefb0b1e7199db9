"""How far new covariate rows lie from the data a model was fitted on.

The paper's purpose is prediction inside digital human models, whose users
"may attempt to use the model under circumstances quite different from the
data from which the model was derived" (Faraway & Choe 2009, section 2).
This module tells them when they do.  For every new row it measures

* the **leverage** of its design row, ``h = x' (X'X)^{-1} x`` with ``X`` the
  training design (the diagonal of the hat matrix for the training rows);
  a row is beyond the data when ``h`` exceeds the largest training leverage
  (for an intercept-only model every row has ``h = 1/n``: never beyond);
* the **position of each numeric covariate** (``height``, ``age``) against
  its training range, in training standard deviations beyond the range
  (0 inside, positive above, negative below);
* whether its **cell**, the combination of its factor levels (``pod``,
  ``block``), was observed in the training data (a level never seen is
  already refused by ``predict`` with a ``ValueError``; an unseen
  *combination* of seen levels is an extrapolation of the additive or
  interaction structure).

A row is an *extrapolation* when any of the three holds.  Every prediction
entry point of the results (``predict``, ``predict_trajectory``,
``simulate``, ``prediction_band``, ...) and of
:class:`~orientreg.predictor.TrajectoryModel` then emits an
:class:`ExtrapolationWarning` naming the rows and the reason; pass
``check_extrapolation=False`` (or use the standard warnings filter) to
silence it.

The same entry points check credibility (section 5 of the paper): when a
predicted residual curve reaches residual angles ``max_t |C(t)|`` beyond
:func:`distortion_radius` (the size at which the slerp through the tangent
space departs from the slerp on the sphere by more than
:data:`DISTORTION_TOLERANCE`), the prediction is computed in a region where
the tangent-space approximation distorts and a :class:`DistortionWarning`
says so.

What the check needs of the training data is a small plain dict
(:func:`training_summary`), which a saved
:class:`~orientreg.predictor.TrajectoryModel` carries in its file, so that a
loaded model warns as the in-memory one, with identical numbers.
"""

import contextlib
import contextvars
import functools
import inspect
import re
import warnings

import numpy as np
import pandas as pd
from scipy import optimize

from orientreg import compat
from orientreg.diagnostics import tangent_distortion
from orientreg._display import SummaryDisplay
from orientreg._validation import first_ids
from orientreg._design import as_rows, design_variables

__all__ = ["Extrapolation", "ExtrapolationWarning", "DistortionWarning", "DISTORTION_TOLERANCE",
           "distortion_radius", "training_summary", "unchecked"]


class ExtrapolationWarning(UserWarning):
    """A prediction for covariate rows beyond the training data.

    Beyond means: a leverage above the largest training leverage, a numeric
    covariate outside its training range, or a combination of factor levels
    the training data never held.  See :mod:`orientreg.extrapolation`.
    """


class DistortionWarning(UserWarning):
    """A predicted or simulated residual curve reaches angles at which the
    tangent-space approximation distorts (beyond :func:`distortion_radius`)."""


#: The largest gap (radians) between the slerp on the sphere and the same slerp
#: through the tangent space that a prediction may carry without a
#: :class:`DistortionWarning`: 1 degree, a small fraction of the paper's smallest
#: error figure (within-subject, 0.125 rad = 7 degrees).
DISTORTION_TOLERANCE = float(np.radians(1.0))

#: Share of a row's simulated curves that may pass :func:`distortion_radius`
#: before :class:`DistortionWarning` is emitted for simulations (a few tail draws
#: passing says little about the model).
DISTORTION_SHARE = 0.01


#: ``distortion_radius(DISTORTION_TOLERANCE)`` as its root finding gives it (46.3
#: degrees); ``tests/test_extrapolation.py`` recomputes it.
_DEFAULT_RADIUS = 0.8073889065539382


@functools.lru_cache(maxsize=16)
def distortion_radius(tolerance=DISTORTION_TOLERANCE):
    """The residual size at which the tangent-space distortion reaches ``tolerance``.

    The inverse of :func:`orientreg.diagnostics.tangent_distortion` (the
    check the paper recommends in section 5: two orientations at a residual
    angle ``r`` from the identity, the slerp between them on the sphere and
    through the tangent space, their largest gap), found by root finding on
    ``[0, pi/2]`` (the distortion grows with ``r``, like ``r^3`` for small
    ``r``).

    Parameters
    ----------
    tolerance : float, default DISTORTION_TOLERANCE (1 degree)
        Radians, positive.

    Returns
    -------
    float
        Radians: residual curves whose largest angle ``max_t |Z(t)|`` stays
        below it carry at most ``tolerance`` of tangent-space distortion.

    Examples
    --------
    >>> from orientreg.diagnostics import tangent_distortion
    >>> r = distortion_radius()
    >>> round(float(np.degrees(r)))
    46
    >>> bool(abs(tangent_distortion(r) - np.radians(1.0)) < 1e-9)
    True
    """
    tol = float(tolerance)
    top = np.pi / 2
    if not tol > 0 or not np.isfinite(tol):
        raise ValueError(f"tolerance must be a positive number of radians; got {tolerance!r}")
    if tol == DISTORTION_TOLERANCE:  # the default, frozen (the root finding takes seconds)
        return _DEFAULT_RADIUS
    if float(tangent_distortion(top)) <= tol:
        return float(top)
    return float(optimize.brentq(lambda r: float(tangent_distortion(r)) - tol, 1e-6, top,
                                 xtol=1e-12, rtol=1e-12))


# --------------------------------------------------------------------------
# What the check needs of the training data
# --------------------------------------------------------------------------
def _plain(v):
    return v.item() if isinstance(v, np.generic) else v


def _split_variables(design_info, trials, exog_names, X):
    """``(numeric, factors)``: training-table columns checked by range and by cell."""
    if design_info is None or trials is None:
        return [], []
    variables, levels, _ = design_variables(design_info, set(map(str, trials.columns)))
    numeric, factors = [], []
    for v in variables:
        col = trials[v]
        if (v not in levels and pd.api.types.is_numeric_dtype(col)
                and not pd.api.types.is_bool_dtype(col)):
            numeric.append(v)
        else:
            factors.append(v)
    return numeric, factors


def training_summary(X, trials=None, design_info=None, exog_names=None):
    """What the extrapolation check needs of a training design, as plain JSON.

    Parameters
    ----------
    X : array_like, shape (n, k)
        The training design.
    trials : pandas.DataFrame, optional
        The training covariates (one row per row of ``X``), for the ranges
        and cells; with no ``design_info`` the design columns play that
        role.
    design_info : patsy.DesignInfo, optional
    exog_names : list of str, optional
        Names of the design columns (default ``x1, x2, ...``).

    Returns
    -------
    dict
        ``xtx_inv`` (k x k list), ``max_leverage``, ``numeric``
        (``{variable: {"min", "max", "sd"}}``), ``cells`` (``{"variables":
        [...], "observed": [[level, ...], ...]}``, or None without factors).

    Examples
    --------
    >>> X = np.c_[np.ones(4), [1.0, 2.0, 3.0, 4.0]]
    >>> s = training_summary(X)
    >>> round(s["max_leverage"], 6), s["numeric"]["x2"]["max"]
    (0.7, 4.0)
    """
    X = np.asarray(X, dtype=float)
    names = list(exog_names) if exog_names is not None else [f"x{j + 1}" for j in range(X.shape[1])]
    xtx_inv = np.linalg.inv(X.T @ X)
    h = np.einsum("ij,jk,ik->i", X, xtx_inv, X)
    numeric, factors = _split_variables(design_info, trials, names, X)
    if design_info is None or trials is None:  # the design columns are the covariates
        table = pd.DataFrame(X, columns=names)
        numeric = [c for c in names if np.ptp(table[c].to_numpy()) > 0]
    else:
        table = trials
    ranges = {}
    for v in numeric:
        x = table[v].to_numpy(dtype=float)
        ranges[str(v)] = {"min": float(x.min()), "max": float(x.max()),
                          "sd": float(x.std(ddof=1)) if len(x) > 1 else 0.0}
    cells = None
    if factors:
        combos = table[factors].drop_duplicates()
        cells = {"variables": [str(v) for v in factors],
                 "observed": [[_plain(v) for v in row] for row in combos.itertuples(index=False)]}
    return {"xtx_inv": xtx_inv.tolist(), "max_leverage": float(h.max()),
            "numeric": ranges, "cells": cells}


# --------------------------------------------------------------------------
# The result
# --------------------------------------------------------------------------
def _fmt(v):
    return f"{v:.4g}" if isinstance(v, float) else str(v)


class Extrapolation(SummaryDisplay):
    """How far each new row lies from the training data (see the module).

    Built by ``res.extrapolation(exog)`` (fixed-effects, mixed and spherical
    results, :class:`~orientreg.predictor.TrajectoryModel`).

    Attributes
    ----------
    index : pandas.Index
        The new rows' labels.
    leverage : pandas.DataFrame
        ``x' (X'X)^{-1} x`` per row (index) and model part (columns: one,
        ``"shape"``, for results; ``"shape"``, ``"speed"``, ``"duration"``
        for a TrajectoryModel).
    max_leverage : pandas.Series
        The largest training leverage per part.
    ranges : pandas.DataFrame
        Index the numeric covariates; ``min``, ``max``, ``sd`` of the
        training data (several parts: the narrowest range).
    position : pandas.DataFrame
        Rows by numeric covariate: training sds beyond the range (0 inside,
        positive above, negative below).
    cell_observed : pandas.Series of bool or None
        Whether the row's combination of factor levels was observed (None:
        no factor in the design).
    extrapolated : pandas.Series of bool
    reason : pandas.Series of str
        Empty for rows inside the data.

    Examples
    --------
    >>> X = np.c_[np.ones(4), [1.0, 2.0, 3.0, 4.0]]
    >>> new = np.array([[1.0, 2.5], [1.0, 7.0]])
    >>> ex = Extrapolation(pd.Index(["in", "out"]),
    ...                    [("shape", training_summary(X), new, pd.DataFrame(new, columns=["x1", "x2"]))])
    >>> ex.extrapolated.tolist()
    [False, True]
    >>> print(ex.reason["out"])
    leverage 4.3 > largest training leverage 0.7; x2 = 7 is 2.32 training sds above the range [1, 4]
    """

    def __init__(self, index, parts):
        self.index = pd.Index(index)
        m = len(self.index)
        names = [p[0] for p in parts]
        lev, hmax = {}, {}
        numeric = {}  # variable -> (min, max, sd, values (m,))
        cells_ok = None
        cell_reason = [[] for _ in range(m)]
        for name, summary, X, rows in parts:
            X = np.asarray(X, dtype=float)
            xtx_inv = np.asarray(summary["xtx_inv"], dtype=float)
            with np.errstate(over="ignore", invalid="ignore"):  # a tampered file: inf, flagged
                lev[name] = np.einsum("ij,jk,ik->i", X, xtx_inv, X)
            hmax[name] = float(summary["max_leverage"])
            for v, r in summary["numeric"].items():
                lo, hi, sd = float(r["min"]), float(r["max"]), float(r["sd"])
                if v in numeric:  # several parts: the narrowest range
                    lo0, hi0, sd0, _ = numeric[v]
                    lo, hi, sd = max(lo, lo0), min(hi, hi0), min(sd, sd0)
                numeric[v] = (lo, hi, sd, rows[v].to_numpy(dtype=float))
            cells = summary.get("cells")
            if cells:
                cols = list(cells["variables"])
                seen = {tuple(c) for c in cells["observed"]}
                keys = [tuple(_plain(v) for v in row) for row in rows[cols].itertuples(index=False)]
                ok = np.array([k in seen for k in keys], dtype=bool)
                cells_ok = ok if cells_ok is None else cells_ok & ok
                for i in np.flatnonzero(~ok):
                    what = ", ".join(f"{c}={_fmt(v)}" for c, v in zip(cols, keys[i]))
                    if what not in cell_reason[i]:
                        cell_reason[i].append(what)
        self._single = len(names) == 1
        self.leverage = pd.DataFrame(lev, index=self.index, columns=names)
        self.max_leverage = pd.Series(hmax, name="max_leverage")
        self.ranges = pd.DataFrame({v: {"min": a, "max": b, "sd": s}
                                    for v, (a, b, s, _) in numeric.items()},
                                   index=["min", "max", "sd"]).T
        pos = {}
        for v, (lo, hi, sd, x) in numeric.items():
            gap = np.where(x > hi, x - hi, np.where(x < lo, x - lo, 0.0))
            with np.errstate(divide="ignore", invalid="ignore"):
                pos[v] = np.where(gap == 0, 0.0, gap / sd)
        self.position = pd.DataFrame(pos, index=self.index, columns=list(numeric))
        self._values = pd.DataFrame({v: x for v, (_, _, _, x) in numeric.items()},
                                    index=self.index, columns=list(numeric))
        self.cell_observed = None if cells_ok is None else pd.Series(cells_ok, index=self.index,
                                                                     name="cell observed")
        reasons = []
        for i in range(m):
            why = []
            for name in names:
                h, top = lev[name][i], hmax[name]
                if h > top * (1 + 1e-9) + 1e-12:
                    part = "" if self._single else f" ({name} model)"
                    why.append(f"leverage{part} {h:.3g} > largest training leverage {top:.3g}")
            for v, (lo, hi, sd, x) in numeric.items():
                b = self.position.iloc[i][v]
                if b != 0:
                    side = "above" if b > 0 else "below"
                    why.append(f"{v} = {x[i]:.4g} is {abs(b):.3g} training sds {side} the range "
                               f"[{lo:.4g}, {hi:.4g}]")
            why += [f"cell {c} never observed" for c in cell_reason[i]]
            reasons.append("; ".join(why))
        self.reason = pd.Series(reasons, index=self.index, name="reason")
        self.extrapolated = pd.Series(self.reason.str.len().to_numpy() > 0, index=self.index,
                                      name="extrapolated")

    def to_frame(self):
        """One row per new row: leverages, covariates and their positions, cell, verdict.

        Returns
        -------
        pandas.DataFrame
            Columns ``leverage`` and ``leverage / max`` (per part, named
            ``leverage (speed)`` ... for several parts), then per numeric
            covariate its value and ``<name>: sds beyond range``, then
            ``cell observed`` (when the design has factors),
            ``extrapolated`` and ``reason``.
        """
        cols = {}
        for name in self.leverage.columns:
            tag = "" if self._single else f" ({name})"
            cols[f"leverage{tag}"] = self.leverage[name]
            cols[f"leverage / max{tag}"] = self.leverage[name] / self.max_leverage[name]
        for v in self.position.columns:
            cols[v] = self._values[v]
            cols[f"{v}: sds beyond range"] = self.position[v]
        if self.cell_observed is not None:
            cols["cell observed"] = self.cell_observed
        cols["extrapolated"] = self.extrapolated
        cols["reason"] = self.reason
        return pd.DataFrame(cols, index=self.index)

    def summary(self, title=None):
        """The check as a statsmodels ``Summary``: the rule, the training data, each row.

        Returns
        -------
        statsmodels.iolib.summary.Summary
        """
        smry = compat.Summary()
        n_out = int(self.extrapolated.sum())
        rows = [["New rows", str(len(self.index))], ["Beyond the data", str(n_out)]]
        for name, top in self.max_leverage.items():
            tag = "" if self._single else f" ({name})"
            rows.append([f"Largest training leverage{tag}", f"{top:.4g}"])
        for v, r in self.ranges.iterrows():
            rows.append([f"Training range of {v}", f"[{r['min']:.4g}, {r['max']:.4g}], sd {r['sd']:.4g}"])
        smry.tables.append(compat.SimpleTable(rows, title=title or "Extrapolation check"))
        frame = self.to_frame()
        body = []
        for label, r in frame.iterrows():
            lev = "; ".join(f"{r[c]:.3g}" for c in frame.columns if c.startswith("leverage / max"))
            body.append([str(label), lev, "yes" if r["extrapolated"] else "no",
                         r["reason"] or "inside the data"])
        smry.tables.append(compat.SimpleTable(body, headers=["row", "leverage / max", "beyond",
                                                             "reason"]))
        smry.add_extra_txt([
            "A row is beyond the data when its leverage x'(X'X)^-1 x exceeds the largest "
            "training leverage, a numeric covariate lies outside its training range, or its "
            "combination of factor levels was never observed."])
        return smry

    def warn(self, stacklevel=2):
        """Emit :class:`ExtrapolationWarning` naming the rows beyond the data (if any)."""
        out = np.flatnonzero(self.extrapolated.to_numpy())
        if not out.size:
            return
        labels = self.index[out]
        parts = [f"row {lab!r}: {self.reason.iloc[i]}" for lab, i in zip(first_ids(labels), out)]
        more = f" (and {out.size - len(parts)} more rows)" if out.size > len(parts) else ""
        warnings.warn(
            f"{out.size} of {len(self.index)} rows lie beyond the training data, so their "
            f"predictions are extrapolations: {'; '.join(parts)}{more}. See "
            ".extrapolation(exog); check_extrapolation=False silences this",
            ExtrapolationWarning, stacklevel=stacklevel + 1,
        )

    def __repr__(self):
        return (f"<Extrapolation: {len(self.index)} rows, {int(self.extrapolated.sum())} beyond "
                "the training data>")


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


# --------------------------------------------------------------------------
# The check of every prediction entry point
# --------------------------------------------------------------------------
_CHECKING = contextvars.ContextVar("orientreg_extrapolation_checking", default=False)


@contextlib.contextmanager
def unchecked():
    """Context manager: prediction entry points inside do not check extrapolation.

    For code that predicts held-out rows to *measure* a model (cross-validation,
    coverage studies), where rows beyond the training folds are the point.

    Examples
    --------
    >>> res = _example_results()
    >>> with unchecked():
    ...     res.predict(pd.DataFrame({"g": ["a"]})).shape
    (1, 1, 3)
    """
    token = _CHECKING.set(True)
    try:
        yield
    finally:
        _CHECKING.reset(token)


def checked(method):
    """Decorate a prediction entry point ``method(self, exog, ...)``.

    Adds the keyword ``check_extrapolation=True``: before the call,
    ``self._check_extrapolation(exog)`` warns of rows beyond the data and of
    predictions beyond the distortion radius.  Calls made inside the
    entry point (``prediction_band`` calling ``predict``, a TrajectoryModel
    calling its shape results) are not checked again.
    """
    sig = inspect.signature(method)
    params = list(sig.parameters.values())
    kw = inspect.Parameter("check_extrapolation", inspect.Parameter.KEYWORD_ONLY, default=True)
    if params and params[-1].kind == inspect.Parameter.VAR_KEYWORD:
        params.insert(len(params) - 1, kw)
    else:
        params.append(kw)

    @functools.wraps(method)
    def wrapper(self, *args, check_extrapolation=True, **kwargs):
        if _CHECKING.get():
            return method(self, *args, **kwargs)
        exog = args[0] if args else kwargs.get("exog")
        with unchecked():
            if check_extrapolation and exog is not None:
                self._check_extrapolation(exog)
            out = method(self, *args, **kwargs)
            if check_extrapolation and exog is not None:
                self._check_output(method.__name__, exog, out, args, kwargs)
        return out

    wrapper.__signature__ = sig.replace(parameters=params)
    wrapper.__doc__ = _document_keyword(method.__doc__)
    return wrapper


_KEYWORD_DOC = """check_extrapolation : bool, default True
    Warn (:class:`~orientreg.extrapolation.ExtrapolationWarning`) of rows beyond
    the training data and (:class:`~orientreg.extrapolation.DistortionWarning`) of
    predictions beyond the distortion radius; see :mod:`orientreg.extrapolation`."""


def _document_keyword(doc):
    """``doc`` with the ``check_extrapolation`` entry at the end of its Parameters section."""
    if not doc:
        return doc
    match = re.search(r"\n([ \t]*)Returns\n[ \t]*-+\n", doc)
    if match is None or "Parameters" not in doc[:match.start()]:
        return doc
    indent = match.group(1)
    entry = "\n".join(indent + line for line in _KEYWORD_DOC.splitlines())
    head = doc[:match.start()]
    return head + ("" if head.endswith("\n") else "\n") + entry + "\n" + doc[match.start():]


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
