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

import functools
import warnings

import numpy as np
import pandas as pd
from scipy import optimize

from orientreg import compat
from orientreg.diagnostics import tangent_distortion
from orientreg._checking import unchecked
from orientreg._display import SummaryDisplay
from orientreg._validation import first_ids
from orientreg._design import design_variables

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
