"""Contrast curves: where in the movement a contrast of the coefficients differs from zero.

The parametric counterpart of the permutation tests of
:mod:`orientreg.curvetest`, from the control points of a fitted model.  The
model curve is linear in the control points, so a contrast's effect curve
and its covariance at every time ``t`` follow exactly from ``params`` and
``cov_params()``:

- :func:`contrast_curve`: pointwise Wald statistics of a contrast at every
  ``t`` and simultaneous bands over all ``t`` and coordinates (max-t by
  default, or Scheffe-type), from coefficients, their covariance and the
  basis;
- :func:`results_contrast_curve`: the same for fitted results (what
  :meth:`BezierRegressionResults.contrast_curve
  <orientreg.results.BezierRegressionResults.contrast_curve>` and
  :meth:`MixedBezierRegressionResults.contrast_curve
  <orientreg.mixed.MixedBezierRegressionResults.contrast_curve>` call),
  with a contrast given as a matrix or as ``{term: levels}``;
- :class:`ContrastCurve`: the result, with ``summary()``, ``frame()`` and
  ``plot()``.

Also importable from :mod:`orientreg.curvetest`, where they were first.
"""

import numpy as np
import pandas as pd
from scipy import stats

from orientreg import compat
from orientreg._design import formula_variables, term_codes
from orientreg._display import SummaryDisplay
from orientreg._gaps import runs
from orientreg._validation import first_ids, probability
from orientreg.plotting import plot_contrast_curve

__all__ = ["contrast_curve", "results_contrast_curve", "ContrastCurve"]


def _lawley_hotelling_null(p, r, df, n_draws=20000):
    """Sorted draws of ``df * trace(S^-1 Z'Z)``, ``Z`` (r, p) standard normal,
    ``S ~ Wishart(df, I)``: the (pivotal) null distribution of the Wald
    statistic of an r-row contrast of a p-response OLS fit."""
    rng = np.random.default_rng(20240617)
    Z = rng.standard_normal((n_draws, r, p))
    W = stats.wishart(df=df, scale=np.eye(p), seed=rng).rvs(n_draws).reshape(n_draws, p, p)
    sol = np.linalg.solve(W, np.swapaxes(Z, 1, 2))
    return np.sort(df * np.einsum("nrp,npr->n", Z, sol))


def _wald_reference(dim, r, df, level):
    """The reference distribution of a Wald statistic of ``dim`` = p * r
    dimensions: ``(quantile at level, p-value function, description)``."""
    if df is None:
        return (stats.chi2.ppf(level, dim), lambda w: stats.chi2.sf(w, dim),
                f"chi2({dim})")
    p = dim // r
    if df - p + 1 <= 0:
        raise ValueError(f"df_resid={df} is too small for a {p}-dimensional contrast")
    if r == 1:  # Hotelling T2(p, df): exact
        c = p * df / (df - p + 1)
        return (c * stats.f.ppf(level, p, df - p + 1),
                lambda w: stats.f.sf(w / c, p, df - p + 1),
                f"Hotelling T2({p}, {df}), exact")
    null = _lawley_hotelling_null(p, r, df)
    return (float(np.quantile(null, level)),
            lambda w: (len(null) - np.searchsorted(null, w, side="left") + 1) / (len(null) + 1),
            f"Lawley-Hotelling ({p} x {r}, df {df}), Monte Carlo (2e4 draws)")


class ContrastCurve(SummaryDisplay):
    """Result of :func:`contrast_curve`.

    Attributes
    ----------
    t : ndarray, shape (n_t,)
    effect : ndarray, shape (n_t, r, 3)
        The contrast's effect curves (one per contrast row).
    pointwise_lower, pointwise_upper : ndarray, shape (n_t, r, 3)
        Pointwise ``level`` intervals per coordinate (Student t with
        ``df_resid``, or normal without).
    simultaneous_lower, simultaneous_upper : ndarray, shape (n_t, r, 3)
        Scheffe-type bands holding jointly over all t, rows and coordinates.
    statistic, pvalue : ndarray, shape (n_t,)
        Pointwise Wald statistic of the whole contrast at each t and its
        p-value (0 and 1 where the curve is pinned).
    critical : float
        Scheffe critical value (of the squared standardised deviation).
    df_scheffe : int
        Rank of the contrast-times-basis map (dimension of the band family).
    excludes_zero : ndarray of bool, shape (n_t,)
        Where the simultaneous band excludes zero for some row and coordinate.
    intervals : pandas.DataFrame
        Runs of ``excludes_zero`` as ``start``, ``end`` (grid times).
    """

    def __init__(self, **kw):
        self.__dict__.update(kw)

    def __repr__(self):
        return (f"<ContrastCurve: {self.names}, {self.excludes_zero.sum()} of {len(self.t)} "
                "times with the simultaneous band excluding zero>")

    def frame(self):
        """Long table: one row per (t, row, coordinate) with the effect and the bands.

        Examples
        --------
        >>> cc = _example_contrast()
        >>> cc.frame().columns.tolist()[:4]
        ['t', 'contrast', 'coord', 'effect']
        """
        n_t, r, _ = self.effect.shape
        idx = pd.MultiIndex.from_product([self.t, self.names, list("xyz")],
                                         names=["t", "contrast", "coord"])
        cols = {"effect": self.effect, "pointwise_lower": self.pointwise_lower,
                "pointwise_upper": self.pointwise_upper,
                "simultaneous_lower": self.simultaneous_lower,
                "simultaneous_upper": self.simultaneous_upper}
        return pd.DataFrame({k: v.reshape(-1) for k, v in cols.items()}, index=idx).reset_index()

    def summary(self, title=None):
        """The contrast, its reference distributions and where the band excludes zero.

        Examples
        --------
        >>> "Scheffe" in _example_contrast().summary().as_text()
        True
        """
        smry = compat.Summary()
        compat.summary_header(
            smry, title or "Contrast curve from the control points",
            # one column: the references are long
            [("Contrast:", "; ".join(self.names)), ("Level:", f"{self.level:g}"),
             ("Pointwise reference:", self.pointwise_reference),
             ("Scheffe dimension:", self.df_scheffe),
             ("Simultaneous reference:", self.simultaneous_reference),
             ("Critical (squared):", f"{self.critical:.4g}"),
             ("Max pointwise Wald:", f"{self.statistic.max():.4g}")])
        iv = self.intervals
        cells = [[f"{a:.3f}", f"{b:.3f}"] for a, b in iv[["start", "end"]].to_numpy()] or [["", ""]]
        smry.tables.append(compat.SimpleTable(cells, headers=["start", "end"],
                                              title="Simultaneous band excludes zero"))
        smry.add_extra_txt([f"Level of variation: {self.variation}"])
        return smry

    def plot(self, ax=None, figsize=(10, 3.2)):
        """The effect curves with pointwise and simultaneous bands, one panel per coordinate.

        Returns
        -------
        matplotlib.figure.Figure
        """
        return plot_contrast_curve(self, ax=ax, figsize=figsize)


def _term_contrast(model, spec):
    """The contrast matrix (r, n_exog) and row names of ``{term: levels}``."""
    if not isinstance(spec, dict) or len(spec) != 1:
        raise ValueError("contrast must be an array (r, n_exog) or a dict {term: levels}")
    (term, levels), = spec.items()
    info = getattr(model, "design_info", None)
    if info is None:
        raise ValueError("a {term: levels} contrast needs a model built from a formula")
    slices = info.term_name_slices
    if term not in slices:
        raise ValueError(f"term {term!r} is not a term of the model; its terms are {list(slices)}")
    others = [tm.name() for tm in info.terms if tm.name() != term
              and set(tm.factors) & set(info.terms[list(slices).index(term)].factors)]
    if others:
        raise ValueError(
            f"term {term!r} takes part in {others}: the difference between its levels depends "
            "on the other factors there; give the contrast as a matrix"
        )
    tm = info.terms[list(slices).index(term)]
    trials = model.data.trials
    cols = formula_variables(term_codes([tm]), columns=trials.columns)
    if len(cols) != 1:
        raise ValueError(f"term {term!r} is not one factor of a column; give a contrast matrix")
    levels = list(levels)
    values = trials[cols[0]]
    X = model.exog.to_numpy()
    sl = slices[term]
    rows = []
    for lev in levels:
        hit = np.flatnonzero((values == lev).to_numpy())
        if not len(hit):
            raise ValueError(f"level {lev!r} of {cols[0]!r} is not in the data; levels: "
                             f"{sorted(values.unique().tolist())}")
        rows.append(X[hit[0], sl])
    if len(levels) < 2:
        raise ValueError(f"give at least two levels of {term!r} to compare; got {levels}")
    L = np.zeros((len(levels) - 1, X.shape[1]))
    L[:, sl] = np.array(rows[1:]) - rows[0]
    return L, [f"{lev} - {levels[0]}" for lev in levels[1:]]


def _max_t_critical(F, se, df, level, n_draws=20000):
    """``level`` quantile of ``max_i |z_i| / se_i`` for ``z ~ N(0, F F')``
    (scaled by an independent ``sqrt(chi2_df / df)`` when ``df`` is given),
    squared; by simulation with a fixed seed."""
    rng = np.random.default_rng(20240618)
    live = se > 1e-14 * max(se.max(), 1e-300)
    z = rng.standard_normal((n_draws, F.shape[1])) @ F[live].T
    if df is not None:
        z /= np.sqrt(rng.chisquare(df, size=(n_draws, 1)) / df)
    mx = np.abs(z / se[live]).max(axis=1)
    return float(np.quantile(mx, level)) ** 2


def contrast_curve(params, cov_params, basis, t, contrast, level=0.95, df_resid=None,
                   names=None, variation="trials independent (fixed-effects OLS)",
                   band="max-t"):
    """Pointwise Wald statistics and simultaneous bands of a contrast's effect curve.

    The model curve is linear in the control points: the effect of a
    contrast row ``l`` at time ``t`` is ``sum_m B_m(t) (l' Params)_m`` (3
    coordinates), a linear map of the coefficients, so its covariance follows
    exactly from ``cov_params``.  Works for any model with coefficients
    ``params`` over the interior control points, e.g. a fixed-effects
    :class:`~orientreg.results.BezierRegressionResults` (``df_resid`` given:
    Student t, Hotelling T2 and F references) or a mixed model's fixed
    effects (``df_resid=None``: normal and chi-square references).

    Parameters
    ----------
    params : array_like, shape (n_exog, 3 k)
        Coefficients, columns ``P1_x, P1_y, P1_z, P2_x, ...``.
    cov_params : array_like, shape (3 k n_exog, 3 k n_exog)
        Their covariance, response major (statsmodels' order: all design
        columns of ``P1_x``, then of ``P1_y``, ...).
    basis : array_like, shape (n_t, k)
        Interior basis functions at the times ``t``.
    t : array_like, shape (n_t,)
    contrast : array_like, shape (r, n_exog) or (n_exog,)
    level : float, default 0.95
    df_resid : int, optional
    names : list of str, optional
        Names of the contrast rows.
    variation : str
        Which level of variation the bands cover (shown by ``summary``).
    band : {"max-t", "scheffe"}, default "max-t"
        Simultaneous band.  ``"max-t"`` (the default): the ``level`` quantile
        of the maximum over times, rows and coordinates of
        ``|estimate - truth| / se`` (multivariate t with ``df_resid`` and the
        estimated correlation, or normal; simulated with a fixed seed), with
        coverage ``level`` up to the plug-in of the correlation (95.2% at a
        nominal 95% in ``benchmarks/bench_curvetest.py``).  ``"scheffe"``:
        Scheffe's band over every linear function of the contrast's
        coefficients, conservative for the curve values alone (99.9% there).

    Returns
    -------
    ContrastCurve

    Notes
    -----
    Stack the effect at all ``t``, rows and coordinates as ``M c`` with ``c``
    the contrast of the coefficients; with ``V = Cov(c)`` the Scheffe band is
    ``a' c_hat +- sqrt(crit * a' V a)`` for every row ``a`` of ``M``, where
    ``crit`` is the ``level`` quantile of ``sup_a (a'(c_hat - c))^2 / a' V a``
    over the span of ``M``, of dimension ``s = rank(M V M')``.  Without
    ``df_resid`` it is chi2(s).  For an OLS fit and a one-row contrast,
    ``V = Sigma_hat l'(X'X)^-1 l`` and the supremum over all of
    ``R^{3k}`` is Hotelling T2(3k, df_resid), exact; for ``r > 1`` rows it is
    the Lawley-Hotelling trace, whose (pivotal) quantile is simulated with a
    fixed seed.  When ``s < 3 k r`` the same reference is used (conservative).
    The pointwise Wald statistic at ``t`` (dimension 3 r) uses the same
    references with ``p = 3``.  Times where the curve is pinned (zero
    variance) get statistic 0 and p-value 1.

    Examples
    --------
    >>> cc = _example_contrast()
    >>> cc.effect.shape, cc.df_scheffe
    ((11, 1, 3), 3)
    >>> bool(cc.excludes_zero[5]), bool(cc.excludes_zero[0])
    (True, False)
    """
    params = np.asarray(params, dtype=float)
    V = np.asarray(cov_params, dtype=float)
    Bt = np.atleast_2d(np.asarray(basis, dtype=float))
    t = np.asarray(t, dtype=float)
    L = np.atleast_2d(np.asarray(contrast, dtype=float))
    n_exog, k3 = params.shape
    k = k3 // 3
    level = probability(level, "level")
    if L.ndim != 2 or L.shape[1] != n_exog or L.shape[0] == 0:
        raise ValueError(f"contrast must have {n_exog} columns (one per design column) and at "
                         f"least one row; got shape {L.shape}")
    bad = np.flatnonzero(~np.isfinite(L).all(axis=1) | ~L.any(axis=1))
    if bad.size:
        raise ValueError(f"contrast rows {first_ids(bad)} are zero or hold NaN or infinite "
                         "values: a contrast compares design columns with finite, not all "
                         "zero, weights")
    if Bt.shape != (len(t), k):
        raise ValueError(f"basis must have shape ({len(t)}, {k}); got {Bt.shape}")
    if V.shape != (k3 * n_exog, k3 * n_exog):
        raise ValueError(f"cov_params must have shape {(k3 * n_exog,) * 2}; got {V.shape}")
    r = L.shape[0]
    names = list(names) if names is not None else [f"c{i}" for i in range(r)]
    # c = (L params) flattened (r, 3k); its covariance from the response-major V
    K = np.kron(np.eye(k3), L)  # (3k r, 3k n_exog), rows (y, l)
    Vc = K @ V @ K.T
    Vc = Vc.reshape(k3, r, k3, r).transpose(1, 0, 3, 2).reshape(r * k3, r * k3)  # rows (l, y)
    c = (L @ params).reshape(-1)
    # M: rows (t, l, coord), columns (l, m, coord)
    n_t = len(t)
    M = np.einsum("tm,lL,ij->tliLmj", Bt, np.eye(r), np.eye(3)).reshape(n_t * r * 3, r * k3)
    eff = (M @ c).reshape(n_t, r, 3)
    # a square root of Vc (small), then F with F F' = Cov(effect at every t, row, coordinate)
    w, U = np.linalg.eigh((Vc + Vc.T) / 2)
    keep = w > 1e-12 * max(w.max(), 1e-300)
    F = M @ (U[:, keep] * np.sqrt(w[keep]))
    se = np.sqrt(np.einsum("ij,ij->i", F, F)).reshape(n_t, r, 3)
    sv = np.linalg.svd(F, compute_uv=False) if F.size else np.zeros(0)
    s = int(np.sum(sv > 1e-10 * max(sv.max(initial=0.0), 1e-300)))
    if band not in ("scheffe", "max-t"):
        raise ValueError(f"band must be 'scheffe' or 'max-t'; got {band!r}")
    crit, _, sim_ref = _wald_reference(k3 * r, r, df_resid, level)
    q = stats.norm.ppf(0.5 + level / 2) if df_resid is None else stats.t.ppf(0.5 + level / 2, df_resid)
    # pointwise Wald over the 3 r coordinates at each t
    _, pfun, pt_ref = _wald_reference(3 * r, r, df_resid, level)
    Ft = F.reshape(n_t, 3 * r, -1)
    blocks = np.einsum("tis,tjs->tij", Ft, Ft)
    scale = np.trace(blocks, axis1=1, axis2=2)
    live = scale > 1e-14 * max(scale.max(), 1e-300)
    stat = np.zeros(n_t)
    e2 = eff.reshape(n_t, 3 * r)
    stat[live] = np.einsum("ti,ti->t", e2[live], np.linalg.solve(blocks[live], e2[live][..., None])[..., 0])
    pval = np.ones(n_t)
    pval[live] = pfun(stat[live])
    if band == "max-t":
        crit = _max_t_critical(F, se.reshape(-1), df_resid, level)
        sim_ref = ("max-t over times, rows and coordinates, "
                   + ("normal" if df_resid is None else f"multivariate t({df_resid})")
                   + ", Monte Carlo (2e4 draws)")
    half = np.sqrt(crit) * se
    excl = ((eff - half > 0) | (eff + half < 0)).reshape(n_t, -1).any(axis=1)
    (st,), (en,) = runs(excl)
    intervals = pd.DataFrame({"start": t[st], "end": t[en - 1]})
    return ContrastCurve(
        t=t, effect=eff, pointwise_lower=eff - q * se, pointwise_upper=eff + q * se,
        simultaneous_lower=eff - half, simultaneous_upper=eff + half, statistic=stat, pvalue=pval,
        critical=float(crit), df_scheffe=s, excludes_zero=excl, intervals=intervals, names=names,
        level=float(level), contrast=L, pointwise_reference=pt_ref,
        simultaneous_reference=sim_ref + ("" if s == k3 * r or band != "scheffe"
                                          else f" (conservative: rank {s})"),
        variation=variation,
    )


def results_contrast_curve(results, contrast, level=0.95, t=None, band="max-t"):
    """:func:`contrast_curve` for a fitted :class:`~orientreg.model.BezierRegression`.

    What :meth:`BezierRegressionResults.contrast_curve
    <orientreg.results.BezierRegressionResults.contrast_curve>` calls.
    Another model's results (the mixed model's) plug in when they have
    ``model`` (with ``basis_matrix(t)``, ``exog_names``, ``design_info``
    and ``data``), ``params`` (n_exog, 3 k) and ``cov_params()`` of the
    fixed effects in the response-major order; their references are normal
    and chi-square unless they set ``contrast_df`` (a residual df that makes
    the Student t / Hotelling references exact), and ``contrast_variation``
    says which level of variation their covariance covers.  ``contrast_df``
    may be a function of the contrast matrix ``L`` (r, n_exog) returning the
    df or None.  Without ``contrast_df``, a ``df_resid`` (the residual df of
    the OLS fit, as on :class:`~orientreg.results.BezierRegressionResults`)
    is used.
    """
    model = results.model
    if isinstance(contrast, dict):
        L, names = _term_contrast(model, contrast)
    else:
        L = np.atleast_2d(np.asarray(contrast, dtype=float))
        names = [" + ".join(f"{v:g}*{n}" for v, n in zip(row, model.exog_names) if v != 0) or "0"
                 for row in L]
    t = np.asarray(model.data.t if t is None else t, dtype=float)
    df = getattr(results, "contrast_df", getattr(results, "df_resid", None))
    if callable(df):  # a df that depends on the contrast (the mixed model's containment df)
        df = df(L)
    return contrast_curve(np.asarray(results.params, dtype=float),
                          np.asarray(results.cov_params(), dtype=float),
                          model.basis_matrix(t), t, L, level=level, df_resid=df, names=names,
                          variation=getattr(results, "contrast_variation",
                                            "trials independent (fixed-effects OLS)"),
                          band=band)
