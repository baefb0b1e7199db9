"""Prediction bands for new curves: pointwise and simultaneous, from simulated draws.

A *prediction band* says where a new trial's slerp-residual curve ``Z(t)``
(tangent space, radians; :mod:`orientreg.residuals`) will lie.  Two kinds:

``"pointwise"``
    At every relative time and coordinate separately, the central ``level``
    interval of the simulated values: a new curve is inside *at a given
    time* with probability ``level``, but typically leaves the band somewhere.
``"simultaneous"``
    Calibrated by the maximum over time and coordinates of the *studentised*
    deviation ``|Z_s(t_k)_c - mean(t_k)_c| / sd(t_k)_c`` of each simulated
    curve (``sd`` the root mean square deviation of the draws about the mean
    at that time and coordinate): with ``c`` the ``level`` quantile of that
    maximum, the band ``mean +- c sd`` holds a *whole* new curve with
    probability ``level``.  The endpoints, where every curve is 0, are
    excluded from the maximum (their band has width 0).

Limits are order statistics chosen for a *new* draw (the rule of
prediction intervals from a sample, as in split conformal prediction), not
interpolated sample quantiles: with ``n`` draws, a pointwise band runs from
the draws' value of rank ``floor((n + 1)(1 - level) / 2)`` to that of rank
``n + 1`` minus it, so that a new curve from the draws' law is inside with
probability at least ``level`` for any ``n`` (:func:`fewest_draws`: 39 draws
at 95%); a simultaneous band's ``c`` is the rank ``ceil((n + 1) level)``
value of the draws' maxima, each draw studentised by the root mean square
of the *other* draws as a new curve is by all of them.  Interpolated
quantiles with in-sample studentisation made a 95% simultaneous band from 20
draws hold 0.60 of new curves (0.80 from 40, 0.90 from 100); this rule
holds 0.95 from 19 draws on (``benchmarks/bench_band_draws.py``,
docs/input_handling.rst).  Cones and ``reach`` (one-sided) use rank
``ceil((n + 1) level)``.

The machinery here is array-in, array-out and knows no model: a model gives
its mean curves and a sample of simulated curves (:func:`draw_curves` draws
them from control-point means, a covariance and a basis, plus bootstrapped
within-curve deviations), and :func:`band_from_draws` turns them into a
:class:`PredictionBand`.  Which level of variation a band covers is the
covariance it was drawn with: ``BezierRegressionResults.prediction_band``
uses the residual covariance of the fixed-effects fit (between trials *given*
the covariates), so with person-level variation in the data it is too narrow
for a new person; a mixed model passes the sum of its level covariances.

Orientation *cones* summarise a band as one angle per time: the angle between
``expmap(Z_s(t))`` and ``expmap(mean(t))``, which is the angle between the
two orientations whatever the slerp they are composed with (both at the same
speed); pointwise its ``level`` quantile, simultaneous the same studentised
maximum over time.
"""

import numpy as np
import pandas as pd

from orientreg import _synthesis as synth
from orientreg import quaternion as oq
from orientreg._validation import BAND_KINDS, check_level, choice, first_ids, integer, work

__all__ = ["PredictionBand", "band_from_draws", "bands_from_draws", "draw_curves", "fewest_draws"]

#: Largest absolute value (radians) a mean or simulated tangent curve may hold: residual
#: curves are rotation vectors of norm <= pi; a larger one comes from a broken model.
MAX_CURVE = 1e6


def _upper_rank(n, level):
    """1-based rank of the order statistic of ``n`` draws that a new draw stays at or
    below with probability at least ``level``: ``ceil((n + 1) level)`` (may exceed ``n``)."""
    return int(np.ceil((n + 1) * level - 1e-9))


def _lower_rank(n, level):
    """1-based rank of a two-sided interval's lower limit: ``floor((n + 1)(1 - level) / 2)``;
    the upper limit is rank ``n + 1 -`` it, and a new draw falls between the two with
    probability ``1 - 2 rank / (n + 1) >= level`` (0 means no such interval)."""
    return int(np.floor((n + 1) * (1.0 - level) / 2 + 1e-9))


def fewest_draws(level, kind="pointwise"):
    """The fewest simulated curves from which a ``kind`` band at ``level`` exists.

    Bands are order statistics of the draws (see the module's notes):
    a pointwise band needs a draw below and above it at every point,
    ``2 / (1 - level) - 1`` draws (39 for a 95% band); a simultaneous band
    needs ``level / (1 - level)`` (19), and at least 2 (its studentisation
    leaves each draw out).

    Examples
    --------
    >>> fewest_draws(0.95), fewest_draws(0.95, "simultaneous"), fewest_draws(0.9)
    (39, 19, 19)
    """
    level = check_level(level)
    kind = choice(kind, "kind", BAND_KINDS)
    if kind == "pointwise":
        return max(int(np.ceil(2.0 / (1.0 - level) - 1e-9)) - 1, 1)
    return max(int(np.ceil(level / (1.0 - level) - 1e-9)), 2)


def _check_draws(mean, draws, levels, kind):
    """The one check of band input: enough draws for the levels, finite, bounded curves."""
    n_sims = draws.shape[0]
    need, lv = max((fewest_draws(lv, kind), lv) for lv in levels)
    if n_sims < need:
        raise ValueError(
            f"{n_sims} simulated curves cannot calibrate a level {lv:g} band: a {kind} "
            f"band needs at least {need} (its limits are order statistics of the draws; "
            "the default n_sims is 2000)"
        )
    for what, x in (("mean curves", mean), ("simulated curves", draws)):
        ok = np.abs(x) <= MAX_CURVE  # False for NaN and inf
        if not ok.all():
            bad = np.flatnonzero(~ok.reshape(-1, *mean.shape[1:]).all(axis=(1, 2)))
            raise ValueError(
                f"the {what} are not finite and within {MAX_CURVE:g} rad (at curves "
                f"{first_ids(bad)}): check the model's coefficients, covariances and "
                "within-curve deviations"
            )


def draw_curves(mean, cov, basis, n_sims, seed=None, scale=None, within=None, df=None):
    """Simulated curves ``basis @ (P + e) + D``: Gaussian control points plus deviations.

    Parameters
    ----------
    mean : array_like, shape (m, p)
        Mean interior control points per new row, flattened
        ``P1_x, P1_y, P1_z, P2_x, ...`` (``p = 3 k``).
    cov : array_like, shape (p, p) or (m, p, p)
        Covariance of a new curve's control points about ``mean``, one for all
        rows or one per row (for a mixed model, the sum of the level
        covariances a new person's trial varies by, plus the fixed effects'
        estimation variance).
    basis : array_like, shape (n_points, k)
        The interior basis functions on the grid (``BezierRegression.basis_matrix``).
    n_sims : int
    seed : int, SeedSequence or Generator, optional
    scale : array_like, shape (m,), optional
        Per-row factor on the standard deviation (e.g. ``sqrt(1 + x (X'X)^-1 x')``).
    within : array_like, shape (n_train, n_points, 3), or object, optional
        Within-curve deviations to add, one drawn at random (with replacement)
        per simulated curve, independently of the control points; or an
        object with ``draw(n, rng) -> (n, n_points, 3)`` (e.g.
        :class:`orientreg.within.WithinComponents`, the saved model's form).
    df : float or array_like, shape (m,), optional
        Degrees of freedom per row of a multivariate t for the control points
        (``numpy.inf``: Gaussian): each simulated row's Gaussian deviation is
        divided by ``sqrt(chi2_df / df)``, one chi-square per simulated curve
        (for a covariance estimated with about ``df`` degrees of freedom).

    Returns
    -------
    ndarray, shape (n_sims, m, n_points, 3)

    Notes
    -----
    Random numbers are drawn in a fixed order: ``(n_sims, m, p)`` standard
    normals, then ``n_sims * m`` deviation indices; the normals are mapped
    through the symmetric eigen factor of ``cov`` (as
    ``BezierRegressionResults.simulate``, so a seed gives the same control
    points there and here); with ``df``, ``(n_sims, m)`` chi-squares last.

    Examples
    --------
    >>> B = np.array([[0.0], [0.5], [0.0]])       # degree 2: one control point, 3 times
    >>> Z = draw_curves(np.zeros((1, 3)), 0.01 * np.eye(3), B, n_sims=4000, seed=0)
    >>> Z.shape
    (4000, 1, 3, 3)
    >>> round(float(Z[:, 0, 1, 0].std()), 2)        # 0.5 * sd 0.1
    0.05
    """
    n_sims = integer(n_sims, "n_sims", 1)
    rng = np.random.default_rng(seed)
    mean = np.atleast_2d(np.asarray(mean, dtype=float))
    cov = np.atleast_2d(np.asarray(cov, dtype=float))
    basis = np.asarray(basis, dtype=float)
    m, p = mean.shape
    if cov.shape not in ((p, p), (m, p, p)):
        raise ValueError(f"cov must have shape {(p, p)} or {(m, p, p)}; got {cov.shape}")
    if basis.ndim != 2 or 3 * basis.shape[1] != p:
        raise ValueError(f"basis must have shape (n_points, {p // 3}); got {basis.shape}")
    work([n_sims, m, max(basis.shape[0], p // 3), 3], "n_sims x rows x n_points x 3 simulated values",
         "lower n_sims, or draw in batches of rows")
    e = synth.mvn_draw(np.zeros_like(mean), cov, n_sims, rng, scale)  # (n_sims, m, p) noise
    W = 0.0
    if within is not None and hasattr(within, "draw"):
        W = within.draw(n_sims * m, rng).reshape(n_sims, m, basis.shape[0], 3)
    elif within is not None:
        within = np.asarray(within, dtype=float)
        pick = rng.integers(within.shape[0], size=n_sims * m).reshape(n_sims, m)
        W = within[pick]
    if df is not None:
        df = np.broadcast_to(np.asarray(df, dtype=float), (m,))
        if np.any(np.isnan(df) | (df <= 0)):
            raise ValueError(f"df must be positive (numpy.inf for Gaussian rows); got {df}")
        t = np.isfinite(df)
        chi2 = rng.chisquare(np.where(t, df, 1.0), size=(n_sims, m))
        e *= np.where(t, np.sqrt(np.where(t, df, 1.0) / chi2), 1.0)[:, :, None]
    P = (mean + e).reshape(n_sims, m, p // 3, 3)
    return np.einsum("nk,smkc->smnc", basis, P) + W


def _rotation_angle(Z, mean):
    """Angle between ``expmap(Z)`` and ``expmap(mean)``, shapes (..., n, 3) -> (..., n)."""
    return oq.angle(oq.expmap(Z), oq.expmap(np.broadcast_to(mean, Z.shape)))


def _order_stats(x, ranks):
    """The order statistics of ``x`` along axis 0 at the 1-based ``ranks`` (one array each)."""
    idx = sorted({r - 1 for r in ranks})
    part = np.partition(x, idx, axis=0)
    return [part[r - 1] for r in ranks]


def _simultaneous(dev, levels, interior):
    """Critical values per level and row of the studentised max of ``dev`` (n_sims, m, n, ...).

    Each draw is studentised by the root mean square of the *other* draws
    (leave-one-out), as a new curve is by all of them, so that the draws'
    maxima and a new curve's are alike; the critical value is their order
    statistic of rank ``ceil((n_sims + 1) level)``.  Returns a list (one
    array (m,) per level) and the root mean square ``sd`` of all draws
    (m, n, ...).
    """
    n = dev.shape[0]
    sq = dev * dev
    ms = np.mean(sq, axis=0)
    sd = np.sqrt(ms)
    floor = 1e-12 * max(float(sd.max(initial=0.0)), 1e-300)
    ok = sd > floor
    ok[:, ~interior] = False
    # leave-one-out: (n ms - dev^2) / (n - 1), floored where one draw holds all the variation
    loo = np.sqrt(np.maximum((n * ms[None] - sq) / (n - 1), 0.0))
    stat = np.where(ok, np.abs(dev) / np.where(ok, np.maximum(loo, floor), 1.0), 0.0)
    mx = stat.reshape(n, stat.shape[1], -1).max(axis=2)  # (n_sims, m)
    return _order_stats(mx, [_upper_rank(n, lv) for lv in levels]), sd


def band_from_draws(mean, draws, t, level=0.95, kind="pointwise", cones=False, index=None):
    """A prediction band from mean curves and simulated curves.

    Parameters
    ----------
    mean : array_like, shape (m, n_points, 3)
        The predicted (mean) curve per new row.
    draws : array_like, shape (n_sims, m, n_points, 3)
        Simulated new curves per row (e.g. from :func:`draw_curves`).
    t : array_like, shape (n_points,)
        Relative times of the grid.
    level : float, default 0.95
    kind : {"pointwise", "simultaneous"}
    cones : bool, default False
        Also compute orientation cones (see :class:`PredictionBand`).
    index : pandas.Index, optional
        Labels of the ``m`` rows.

    Returns
    -------
    PredictionBand

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> t = np.linspace(0, 1, 21)
    >>> shape = np.sin(np.pi * t)[None, None, :, None]
    >>> draws = shape * rng.normal(0, 0.1, (4000, 1, 1, 3))   # one random amplitude
    >>> pw = band_from_draws(np.zeros((1, 21, 3)), draws, t, kind="pointwise")
    >>> sim = band_from_draws(np.zeros((1, 21, 3)), draws, t, kind="simultaneous")
    >>> bool(np.all(sim.upper >= pw.upper - 1e-3))  # wider: three coordinates at once
    True
    >>> inside = sim.contains(draws[:, 0])
    >>> round(float(inside.mean()), 2)
    0.95
    """
    return bands_from_draws(mean, draws, t, [level], kind, cones, index)[0]


def bands_from_draws(mean, draws, t, levels, kind="pointwise", cones=False, index=None):
    """:func:`band_from_draws` at several levels from one pass over the draws.

    Parameters
    ----------
    mean, draws, t, kind, cones, index
        As for :func:`band_from_draws`.
    levels : sequence of float
        The bands' levels (at least one).

    Returns
    -------
    list of PredictionBand
        One band per level, in the order of ``levels``.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> t = np.linspace(0, 1, 21)
    >>> draws = np.sin(np.pi * t)[None, None, :, None] * rng.normal(0, 0.1, (4000, 1, 1, 3))
    >>> b80, b95 = bands_from_draws(np.zeros((1, 21, 3)), draws, t, [0.8, 0.95])
    >>> bool(np.all(b95.upper >= b80.upper))
    True
    """
    levels = [check_level(x) for x in levels]
    if not levels:
        raise ValueError("give at least one level")
    kind = choice(kind, "kind", BAND_KINDS)
    mean = np.asarray(mean, dtype=float)
    draws = np.asarray(draws, dtype=float)
    t = np.asarray(t, dtype=float)
    if mean.ndim != 3 or mean.shape[2] != 3 or draws.shape[1:] != mean.shape or t.shape != mean.shape[1:2]:
        raise ValueError(
            f"mean must be (m, n_points, 3), draws (n_sims, m, n_points, 3) and t (n_points,); "
            f"got {mean.shape}, {draws.shape}, {t.shape}"
        )
    _check_draws(mean, draws, levels, kind)
    n = draws.shape[0]
    interior = (t > 0.0) & (t < 1.0)
    n_lev = len(levels)
    crit = [None] * n_lev
    if kind == "pointwise":
        low = [_lower_rank(n, lv) for lv in levels]
        lims = _order_stats(draws, low + [n + 1 - r for r in low])
        lowers, uppers = lims[:n_lev], lims[n_lev:]
    else:
        crit, sd = _simultaneous(draws - mean[None], levels, interior)
        lowers = [mean - c[:, None, None] * sd for c in crit]
        uppers = [mean + c[:, None, None] * sd for c in crit]
    cone = [None] * n_lev
    if cones:
        ang = _rotation_angle(draws, mean[None])  # (n_sims, m, n)
        if kind == "pointwise":
            cone = _order_stats(ang, [_upper_rank(n, lv) for lv in levels])
        else:
            c, s = _simultaneous(ang, levels, interior)
            cone = [ci[:, None] * s for ci in c]
    # the residual size |Z(t)| (rotation angle from the identity) a level share of curves stay within
    reach = _order_stats(np.linalg.norm(draws, axis=-1), [_upper_rank(n, lv) for lv in levels])
    return [PredictionBand(t, mean, lowers[j], uppers[j], levels[j], kind, cone=cone[j],
                           critical=crit[j], n_sims=draws.shape[0], index=index, reach=reach[j])
            for j in range(n_lev)]


class PredictionBand:
    """Where new slerp-residual curves will lie: a band per new row, per time and coordinate.

    Built by :func:`band_from_draws` (``prediction_band`` of the results and of
    :class:`~orientreg.predictor.TrajectoryModel`).

    Attributes
    ----------
    t : ndarray, shape (n_points,)
        Relative times of the grid.
    mean, lower, upper : ndarray, shape (m, n_points, 3)
        Predicted curve and band limits per new row, in the tangent space
        (radians of rotation about the arm frame's axes).
    level : float
    kind : {"pointwise", "simultaneous"}
    cone : ndarray, shape (m, n_points), or None
        Orientation cones: the largest angle (radians) from the mean
        orientation at each time, at the band's level and kind.
    critical : ndarray, shape (m,), or None
        Simultaneous bands: the order statistic of rank ``ceil((n_sims + 1)
        level)`` of the draws' (leave-one-out) studentised
        max-over-time-and-coordinates statistic (the band is ``mean +-
        critical * sd``).
    n_sims : int
        Simulated curves the band was calibrated on.
    index : pandas.Index
        Labels of the rows.
    reach : ndarray, shape (m, n_points), or None
        Bands from simulated curves: at each time, the rank ``ceil((n_sims + 1)
        level)`` value over the curves of their residual angle ``|Z(t)|`` (rotation from the
        identity, radians): the residual size a ``level`` share of new
        curves stays within (the size the tangent-space distortion check is
        about).

    Examples
    --------
    >>> t = np.linspace(0, 1, 5)
    >>> band = PredictionBand(t, np.zeros((1, 5, 3)), -np.ones((1, 5, 3)), np.ones((1, 5, 3)),
    ...                       0.9, "pointwise")
    >>> band.contains(np.zeros((2, 5, 3))).tolist()
    [True, True]
    >>> band.to_frame().shape
    (5, 9)
    """

    def __init__(self, t, mean, lower, upper, level, kind, cone=None, critical=None, n_sims=None,
                 index=None, reach=None):
        self.t = np.asarray(t, dtype=float)
        self.mean = np.asarray(mean, dtype=float)
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.level = float(level)
        self.kind = choice(kind, "kind", BAND_KINDS)
        self.cone = None if cone is None else np.asarray(cone, dtype=float)
        self.critical = None if critical is None else np.asarray(critical, dtype=float)
        self.n_sims = n_sims
        self.index = pd.RangeIndex(self.mean.shape[0]) if index is None else pd.Index(index)
        self.reach = None if reach is None else np.asarray(reach, dtype=float)

    def contains(self, curves, row=None, pointwise=False, atol=1e-12):
        """Whether curves lie inside the band.

        Parameters
        ----------
        curves : array_like, shape (N, n_points, 3)
            Curves on the band's grid.
        row : array_like of int, shape (N,), optional
            The band row (position) each curve is compared with; default row
            ``i`` for curve ``i`` when ``N == m``, else row 0 for all when
            ``m == 1``.
        pointwise : bool, default False
            Return the per-point result (N, n_points, 3) instead of the whole-curve
            one.
        atol : float, default 1e-12
            Rounding allowance at the limits (the endpoints have width 0).

        Returns
        -------
        ndarray of bool, shape (N,) or (N, n_points, 3)
            Whole curve: inside at every interior time and coordinate.
        """
        curves = np.asarray(curves, dtype=float)
        m = self.mean.shape[0]
        if curves.ndim != 3 or curves.shape[1:] != self.mean.shape[1:]:
            raise ValueError(f"curves must have shape (N, {self.mean.shape[1]}, 3); got {curves.shape}")
        if row is None:
            if curves.shape[0] == m:
                row = np.arange(m)
            elif m == 1:
                row = np.zeros(curves.shape[0], dtype=int)
            else:
                raise ValueError("give row: which band row each curve is compared with")
        row = np.asarray(row, dtype=int)
        inside = (curves >= self.lower[row] - atol) & (curves <= self.upper[row] + atol)
        if pointwise:
            return inside
        interior = (self.t > 0.0) & (self.t < 1.0)
        return inside[:, interior].all(axis=(1, 2))

    def to_frame(self):
        """The band as a long DataFrame: index ``(row, t)``, columns mean/lower/upper per axis.

        Returns
        -------
        pandas.DataFrame
            Columns ``mean_x, mean_y, mean_z, lower_x, ..., upper_z`` and
            ``cone`` when cones were computed.
        """
        m, n = self.mean.shape[:2]
        mi = pd.MultiIndex.from_product([self.index, self.t], names=[self.index.name or "row", "t"])
        cols = {}
        for name in ("mean", "lower", "upper"):
            arr = getattr(self, name).reshape(m * n, 3)
            for c, ax in enumerate("xyz"):
                cols[f"{name}_{ax}"] = arr[:, c]
        if self.cone is not None:
            cols["cone"] = self.cone.reshape(m * n)
        return pd.DataFrame(cols, index=mi)

    def widest(self):
        """The band's widest point per row: where it is, how wide, how far it reaches.

        Returns
        -------
        pandas.DataFrame
            Index the rows.  ``t``: the relative time where the band is widest
            (largest ``|upper - lower|``, the Euclidean norm over the three
            coordinates); ``width`` (radians): that norm; ``angle`` (radians):
            the residual rotation angle the band's new curves reach there,
            :attr:`reach` at that time (bands from simulated curves), else
            (a band built from limits alone) the norm of the band's farthest
            corner ``max(|lower_c|, |upper_c|)`` per coordinate, an upper
            bound; the size the tangent-space distortion check,
            :func:`orientreg.extrapolation.distortion_radius`, is about;
            ``cone`` (radians) at that time when cones were computed.

        Examples
        --------
        >>> t = np.linspace(0, 1, 5)
        >>> up = np.sin(np.pi * t)[None, :, None] * np.array([0.3, 0.0, 0.4])
        >>> band = PredictionBand(t, np.zeros((1, 5, 3)), -up, up, 0.9, "pointwise")
        >>> band.widest().round(3).values.tolist()
        [[0.5, 1.0, 0.5]]
        """
        width = np.linalg.norm(self.upper - self.lower, axis=-1)  # (m, n)
        k = np.argmax(width, axis=1)
        rows = np.arange(len(k))
        if self.reach is not None:
            angle = self.reach[rows, k]
        else:
            corner = np.maximum(np.abs(self.lower[rows, k]), np.abs(self.upper[rows, k]))
            angle = np.linalg.norm(corner, axis=-1)
        out = {"t": self.t[k], "width": width[rows, k], "angle": angle}
        if self.cone is not None:
            out["cone"] = self.cone[rows, k]
        return pd.DataFrame(out, index=self.index)

    def __repr__(self):
        m, n = self.mean.shape[:2]
        return (f"PredictionBand(kind={self.kind!r}, level={self.level:g}, rows={m}, "
                f"n_points={n}, n_sims={self.n_sims}, cones={self.cone is not None})")
