"""Control points in spherical coordinates: a radius model and a direction model.

Faraway & Choe (2009, section 3.4) propose, as an alternative to the
multivariate linear model for the interior control points ``P_m`` in R^3, to
write each point in spherical coordinates, ``P_m = r_m u_m`` with radius
``r_m = |P_m|`` and direction ``u_m = P_m / r_m`` on the unit sphere, to model
the radius "using ordinary linear modelling methods" and the direction "using
regression techniques for a spherical response", citing Mardia & Jupp (2000).
This module is that alternative:

Radius
    OLS (statsmodels) of ``log r_m`` on the design (``radius="log"``, the
    default) or of ``r_m`` itself (``radius="identity"``).  The log is the
    default because a radius is positive and right-skewed (it is the norm of a
    3-vector), effects on the size of a deviation are naturally relative, and
    ``exp`` of a prediction is always a valid radius; an identity fit can
    predict negative radii, which would flip the direction.  With the log,
    ``exp(x' beta)`` estimates the *median* radius (the geometric mean), not
    the mean.
Direction
    A tangent-plane linear model: each direction is mapped to the plane
    tangent to the sphere at a reference direction ``mu_m`` (by default the
    sample mean direction, the normalised resultant of the ``u_m``) with the
    sphere's log map (the azimuthal equidistant projection, which keeps the
    angle to ``mu_m`` as the length), written in an orthonormal basis
    ``(e1, e2)`` of that plane (:func:`tangent_basis`); the two coordinates
    are regressed on the design by OLS, and predictions are mapped back with
    the exp map.  This is the standard large-concentration approximation for
    a concentrated spherical response (Mardia & Jupp 2000, ch. 9-11): for a
    von Mises-Fisher distribution of concentration ``kappa`` the tangent
    coordinates are approximately ``N(0, I / kappa)``, which gives the
    :attr:`SphericalBezierRegressionResults.concentration` estimate.  It is
    *not* a maximum-likelihood von Mises-Fisher regression and becomes
    unreliable when directions spread over a hemisphere or more (a direction
    opposite to ``mu_m`` is refused).  It parallels the package's own tangent
    space treatment of orientations.

Each control point has its own radius and direction model; all share one
design.  The response columns are ``P1_logr`` (or ``P1_r``), ``P1_e1``,
``P1_e2``, ``P2_logr``, ...
"""

import numpy as np
import pandas as pd
import patsy

from orientreg import compat
from orientreg._base import ControlPointResults, DesignModel, select_subset, summary_header
from orientreg._display import SummaryDisplay
from orientreg.bezier import BezierCurves, control_point_names
from orientreg._checking import checked
from orientreg._design import exog_design, formula_design
from orientreg.residuals import SlerpResiduals

__all__ = ["tangent_basis", "SphericalBezierRegression", "SphericalBezierRegressionResults"]

_RADIUS = {"log": "logr", "identity": "r"}

#: Control points closer to the origin than this (radians) have no direction.
_ZERO_RADIUS = 1e-12


def _normalized(v, axis=-1):
    return v / np.linalg.norm(v, axis=axis, keepdims=True)


def tangent_basis(mu):
    """Orthonormal basis ``(e1, e2)`` of the plane tangent to the sphere at ``mu``.

    ``e1`` is the standard axis least aligned with ``mu`` (first of ties)
    projected onto the plane and normalised; ``e2 = mu x e1``, so
    ``(e1, e2, mu)`` is right-handed.

    Parameters
    ----------
    mu : array_like, shape (..., 3)
        Unit vectors.

    Returns
    -------
    ndarray, shape (..., 2, 3)

    Examples
    --------
    >>> tangent_basis([0.0, 0.0, 1.0])
    array([[1., 0., 0.],
           [0., 1., 0.]])
    """
    mu = _normalized(np.asarray(mu, dtype=float))
    a = np.zeros_like(mu)
    np.put_along_axis(a, np.argmin(np.abs(mu), axis=-1)[..., None], 1.0, axis=-1)
    e1 = _normalized(a - (a * mu).sum(-1, keepdims=True) * mu)
    e2 = np.cross(mu, e1) + 0.0  # no negative zeros
    return np.stack([e1, e2], axis=-2)


def _sphere_log(u, mu, E):
    """Tangent coordinates (..., 2) of unit vectors u (..., 3) at mu with basis E."""
    c = (u * mu).sum(-1)
    ab = np.einsum("...c,...jc->...j", u, E)
    s = np.hypot(ab[..., 0], ab[..., 1])
    theta = np.arctan2(s, c)
    scale = np.where(s > 0, theta / np.where(s > 0, s, 1.0), 1.0)
    return ab * scale[..., None]


def _sphere_exp(y, mu, E):
    """Unit vectors (..., 3) from tangent coordinates y (..., 2) at mu with basis E."""
    w = np.einsum("...j,...jc->...c", y, E)
    theta = np.linalg.norm(w, axis=-1, keepdims=True)
    return np.cos(theta) * mu + np.sinc(theta / np.pi) * w


class SphericalBezierRegression(DesignModel):
    """Regression of the interior control points in spherical coordinates.

    Parameters
    ----------
    residuals : SlerpResiduals or BezierCurves
        The slerp-residual curves (fitted here with ``degree``/``basis``), or
        curves already fitted (their degree and basis are used).
    exog : array_like (n_trials, p) or pandas.DataFrame
        Design matrix, including any intercept column.
    degree : int, default 2
        Curve degree (``>= 2``: there must be an interior control point).
    basis : {"bezier", "bspline"}, default "bezier"
    n_knots : int, optional
        B-spline interior knots.
    radius : {"log", "identity"}, default "log"
        Scale on which the radius is regressed (see the module docstring).
    reference : array_like (k, 3), optional
        Reference directions of the tangent planes, one per control point;
        default the sample mean directions.

    Attributes
    ----------
    curves : BezierCurves
        Observed control points.
    control_points : ndarray (n_trials, k, 3)
        ``curves.control_points``.
    data : SlerpResiduals or None
        The residual curves, when the model was built from them.
    endog : pandas.DataFrame (n_trials, 3 k)
        Responses ``P1_logr, P1_e1, P1_e2, ...``.
    exog : pandas.DataFrame (n_trials, p)
    mean_direction : ndarray (k, 3)
        The reference directions ``mu_m``.
    tangent_basis : ndarray (k, 2, 3)
        ``(e1, e2)`` per control point (:func:`tangent_basis`).

    Notes
    -----
    Faraway & Choe (2009), section 3.4: ``g(P_m) = f(x) + error`` with ``g``
    the spherical coordinates.  A control point within ``1e-12`` rad of the
    origin (a trial that follows its slerp exactly) has no direction and is
    refused with a ``ValueError`` naming the trial.  Mardia, K. V. and Jupp,
    P. E. (2000), *Directional Statistics*, Wiley, chapters 9-11.

    Examples
    --------
    Directions turning about the z axis by ``0.1 x`` radians and radii
    ``0.3 exp(0.2 x)``, with the reference direction fixed at the x axis
    (its tangent basis is ``e1 = y``, ``e2 = z``):

    >>> from orientreg.bezier import eval_bezier
    >>> x = np.linspace(-2, 2, 30)
    >>> P = 0.3 * np.exp(0.2 * x)[:, None] * np.c_[np.cos(0.1 * x), np.sin(0.1 * x), 0 * x]
    >>> sr = SlerpResiduals(eval_bezier(P[:, None, :], 20), trials=pd.DataFrame({"x": x}))
    >>> mod = SphericalBezierRegression.from_formula("~ x", sr, degree=2, reference=[[1, 0, 0]])
    >>> res = mod.fit()
    >>> res.params.round(3) + 0.0
               P1_logr  P1_e1  P1_e2
    Intercept   -1.204    0.0    0.0
    x            0.200    0.1    0.0
    >>> res.predict(pd.DataFrame({"x": [0.0]})).round(3) + 0.0
    array([[[0.3, 0. , 0. ]]])
    """

    def __init__(self, residuals, exog, degree=2, basis="bezier", n_knots=None,
                 radius="log", reference=None):
        if radius not in _RADIUS:
            raise ValueError(f"radius must be 'log' or 'identity'; got {radius!r}")
        if isinstance(residuals, BezierCurves):
            curves = residuals
        elif isinstance(residuals, SlerpResiduals):
            curves = BezierCurves.fit(residuals, degree, basis, n_knots)
        else:
            raise ValueError("residuals must be a SlerpResiduals or BezierCurves")
        P = curves.control_points
        n, k, _ = P.shape
        if k == 0:
            raise ValueError(f"degree {curves.degree} ({curves.basis}) has no interior "
                             "control point to model; use degree >= 2")
        ids = curves.trials.index
        Xv, names, design_info = exog_design(exog, ids)
        X = pd.DataFrame(Xv, index=ids, columns=names)

        r = np.linalg.norm(P, axis=-1)  # (n, k)
        # a trial that follows its slerp (no rotation at all, say) has control
        # points of rounding size, whose direction is noise and whose log radius
        # would be an enormous outlier: refuse it rather than fit nonsense
        zero = r <= _ZERO_RADIUS
        if zero.any():
            i, m = np.argwhere(zero)[0]
            raise ValueError(
                f"control point P{m + 1} of trial {ids[i]!r} is at the origin "
                f"(|P{m + 1}| = {r[i, m]:.3g} rad): its direction is undefined; leave such "
                "trials out (subset=) or model them with BezierRegression"
            )
        u = P / r[..., None]
        if reference is None:
            resultant = u.sum(axis=0)  # (k, 3)
            R = np.linalg.norm(resultant, axis=-1)
            if np.any(R < 1e-8 * n):
                m = int(np.argmin(R))
                raise ValueError(f"directions of P{m + 1} have no mean direction "
                                 "(resultant length 0); give reference=")
            mu = resultant / R[:, None]
        else:
            mu = np.array(reference, dtype=float)
            if mu.shape != (k, 3) or not np.all(np.isfinite(mu)) or np.any(
                    np.linalg.norm(mu, axis=-1) == 0):
                raise ValueError(f"reference must be {k} finite non-zero directions, shape ({k}, 3)")
            mu = _normalized(mu)
        E = tangent_basis(mu)  # (k, 2, 3)
        cosang = (u * mu).sum(-1)
        s = np.linalg.norm(np.cross(u, mu), axis=-1)
        anti = (cosang < 0) & (s < 1e-8)
        if anti.any():
            i, m = np.argwhere(anti)[0]
            raise ValueError(f"direction of P{m + 1} of trial {ids[i]!r} is opposite to the "
                             "reference direction; the tangent-plane model cannot represent it")
        y_dir = _sphere_log(u, mu, E)  # (n, k, 2)
        y_rad = np.log(r) if radius == "log" else r
        Y = np.concatenate([y_rad[..., None], y_dir], axis=-1).reshape(n, 3 * k)
        rname = _RADIUS[radius]
        names = control_point_names(k, (rname, "e1", "e2"))
        self.curves = curves
        self.endog = pd.DataFrame(Y, index=ids, columns=names)
        self.exog = X
        self.exog_names = list(X.columns)
        self.endog_names = names
        self.radius = radius
        self.mean_direction = mu
        self.tangent_basis = E
        self.design_info = design_info
        self.formula = None
        self._trial_columns = set(map(str, curves.trials.columns))
        self._grid = curves.t
        self.data = curves.residuals
        self.control_points = P
        self.degree = curves.degree
        self.basis = curves.basis
        self.n_knots = curves.n_knots
        self.nobs = n

    @classmethod
    def from_formula(cls, formula, data, degree=2, subset=None, basis="bezier",
                     n_knots=None, radius="log", reference=None):
        """Model from a patsy right-hand side evaluated on ``data.trials``.

        Parameters
        ----------
        formula : str
            Right-hand side only, e.g. ``"~ C(task) + height"``.
        data : SlerpResiduals
        degree, basis, n_knots, radius, reference
            As for the class.
        subset : array_like of bool or trial ids, optional
            Trials to use.

        Returns
        -------
        SphericalBezierRegression

        Examples
        --------
        >>> sr = SlerpResiduals(np.tile([0.0, 0.1, 0.2], (4, 5, 1)),
        ...                     trials=pd.DataFrame({"g": list("aabb")}))
        >>> SphericalBezierRegression.from_formula("~ C(g)", sr).exog_names
        ['Intercept', 'C(g)[T.b]']
        """
        if not isinstance(data, SlerpResiduals):
            raise ValueError(f"data must be a SlerpResiduals; got {type(data).__name__}")
        data = select_subset(data, subset)
        X = formula_design(formula, data.trials, "data.trials", patsy.EvalEnvironment.capture(1))
        mod = cls(data, X, degree, basis, n_knots, radius, reference)
        mod.formula = formula
        return mod

    def __repr__(self):
        what = self.formula if self.formula is not None else f"{len(self.exog_names)} columns"
        return (f"<SphericalBezierRegression: {what}, degree={self.degree}, "
                f"basis={self.basis!r}, radius={self.radius!r}, {self.nobs} trials>")

    def fit(self):
        """Fit the radius and direction models by OLS, one per response column.

        Returns
        -------
        SphericalBezierRegressionResults

        Examples
        --------
        >>> from orientreg.bezier import eval_bezier
        >>> rng = np.random.default_rng(0)
        >>> sr = SlerpResiduals(eval_bezier(rng.normal([0.3, 0.1, 0.2], 0.03, (20, 1, 3)), 10))
        >>> res = SphericalBezierRegression(sr, np.ones(20)).fit()
        >>> round(float(np.exp(res.params.loc["x1", "P1_logr"])), 3)  # median radius
        0.378
        """
        X = self.exog
        fits = {c: compat.OLS(self.endog[c], X).fit() for c in self.endog_names}
        with np.errstate(divide="ignore", invalid="ignore"):  # exact fits: t = inf
            return SphericalBezierRegressionResults(self, fits)


class SphericalBezierRegressionResults(SummaryDisplay, ControlPointResults):
    """Results of :class:`SphericalBezierRegression`.

    Attributes
    ----------
    model : SphericalBezierRegression
    params, bse, tvalues, pvalues : pandas.DataFrame
        Rows: design columns; columns: ``P1_logr, P1_e1, P1_e2, ...``.
    rsquared : pandas.Series
        Per response column.
    column_results : dict
        statsmodels ``RegressionResults`` of each response column.
    fittedvalues : ndarray (n_trials, k, 3)
        Fitted control points ``r_hat u_hat``.
    resid : ndarray (n_trials, k, 3)
        Observed minus fitted control points (Cartesian).
    resid_angle : ndarray (n_trials, k)
        Angle (radians) between observed and fitted directions.
    concentration : pandas.Series
        Approximate von Mises-Fisher concentration of the directions about
        their fitted mean, ``2 (n - p) / sum theta^2`` per control point
        (large-concentration approximation, ``kappa theta^2 ~ chi^2_2``).
    scale : pandas.Series
        Residual variance of each response column.
    nobs, df_resid, df_model : int
        As for :class:`~orientreg.results.BezierRegressionResults` (``df_model``
        counts the design columns other than a constant).

    Examples
    --------
    >>> from orientreg.bezier import eval_bezier
    >>> rng = np.random.default_rng(0)
    >>> sr = SlerpResiduals(eval_bezier(rng.normal([0.3, 0.1, 0.2], 0.03, (20, 1, 3)), 10))
    >>> res = SphericalBezierRegression(sr, np.ones(20)).fit()
    >>> res.fittedvalues.shape, res.concentration.round(-1).tolist()
    ((20, 1, 3), [270.0])
    """

    def __init__(self, model, fits):
        self.model = model
        self.column_results = fits
        cols = model.endog_names
        idx = model.exog_names
        frame = lambda attr: pd.DataFrame(
            {c: np.asarray(getattr(fits[c], attr)) for c in cols}, index=idx)
        self.params = frame("params")
        self.bse = frame("bse")
        self.tvalues = frame("tvalues")
        self.pvalues = frame("pvalues")
        self.rsquared = pd.Series({c: fits[c].rsquared for c in cols}, name="rsquared")
        self.scale = pd.Series({c: fits[c].scale for c in cols}, name="scale")
        self.df_resid = int(fits[cols[0]].df_resid)
        X = model.exog.to_numpy()
        k_constant = int(np.any(np.all(X == X[:1], axis=0) & (X[0] != 0)))
        self.df_model = len(idx) - k_constant
        self.nobs = model.nobs
        self.fittedvalues = self._control_points(model.exog.to_numpy(dtype=float))
        u_obs = model.curves.control_points / np.linalg.norm(
            model.curves.control_points, axis=-1, keepdims=True)
        u_fit = _normalized(self.fittedvalues)
        self.resid_angle = np.arctan2(np.linalg.norm(np.cross(u_obs, u_fit), axis=-1),
                                      (u_obs * u_fit).sum(-1))
        k = len(model.mean_direction)
        self.concentration = pd.Series(
            2 * self.df_resid / (self.resid_angle ** 2).sum(axis=0),
            index=[f"P{m}" for m in range(1, k + 1)], name="kappa")
        self.resid = model.curves.control_points - self.fittedvalues

    # -- prediction ---------------------------------------------------------
    def _control_points(self, X):
        m = self.model
        k = len(m.mean_direction)
        Y = (X @ self.params.to_numpy()).reshape(len(X), k, 3)
        r = np.exp(Y[..., 0]) if m.radius == "log" else Y[..., 0]
        u = _sphere_exp(Y[..., 1:], m.mean_direction, m.tangent_basis)
        return r[..., None] * u

    def _exog(self, exog):
        if exog is None:
            return self.model.exog.to_numpy(dtype=float)
        return self.model._design_for(exog)[0]

    @checked
    def predict(self, exog=None):
        """Predicted interior control points for new trials.

        Parameters
        ----------
        exog : pandas.DataFrame or array_like, optional
            New trials (a DataFrame with the formula's columns for a formula
            model, else design rows); default the training design.

        Returns
        -------
        ndarray, shape (m, k, 3)
            ``r_hat * exp_mu(y_hat)``: with ``radius="log"`` the radius is
            ``exp`` of the fitted log radius (a median, not a mean).

        Examples
        --------
        >>> from orientreg.bezier import eval_bezier
        >>> rng = np.random.default_rng(0)
        >>> sr = SlerpResiduals(eval_bezier(rng.normal([0.3, 0.1, 0.2], 0.03, (20, 1, 3)), 10))
        >>> res = SphericalBezierRegression(sr, np.ones(20)).fit()
        >>> res.predict([[1.0]]).round(2)
        array([[[0.3 , 0.1 , 0.21]]])
        """
        return self._control_points(self._exog(exog))

    @checked
    def predict_radius(self, exog=None):
        """Predicted radii ``|P_m|`` of the control points.

        Parameters
        ----------
        exog : pandas.DataFrame or array_like, optional
            As :meth:`predict`.

        Returns
        -------
        ndarray, shape (m, k)

        Examples
        --------
        >>> from orientreg.bezier import eval_bezier
        >>> rng = np.random.default_rng(0)
        >>> sr = SlerpResiduals(eval_bezier(rng.normal([0.3, 0.1, 0.2], 0.03, (20, 1, 3)), 10))
        >>> SphericalBezierRegression(sr, np.ones(20)).fit().predict_radius().shape
        (20, 1)
        """
        return np.linalg.norm(self.predict(exog), axis=-1)

    @checked
    def predict_direction(self, exog=None):
        """Predicted unit directions ``P_m / |P_m|`` of the control points.

        Parameters
        ----------
        exog : pandas.DataFrame or array_like, optional
            As :meth:`predict`.

        Returns
        -------
        ndarray, shape (m, k, 3)

        Examples
        --------
        >>> from orientreg.bezier import eval_bezier
        >>> rng = np.random.default_rng(0)
        >>> sr = SlerpResiduals(eval_bezier(rng.normal([0.0, 0.0, 0.5], 0.01, (20, 1, 3)), 10))
        >>> SphericalBezierRegression(sr, np.ones(20)).fit().predict_direction([[1.0]]).round(2)
        array([[[0., 0., 1.]]])
        """
        return _normalized(self.predict(exog))

    def conf_int(self, alpha=0.05):
        """Confidence intervals of the parameters.

        Returns
        -------
        pandas.DataFrame
            Rows ``(response column, design column)``; columns ``lower, upper``.

        Examples
        --------
        >>> from orientreg.bezier import eval_bezier
        >>> rng = np.random.default_rng(0)
        >>> sr = SlerpResiduals(eval_bezier(rng.normal([0.3, 0.1, 0.2], 0.03, (20, 1, 3)), 10))
        >>> SphericalBezierRegression(sr, np.ones(20)).fit().conf_int().shape
        (3, 2)
        """
        parts = {c: self.column_results[c].conf_int(alpha).set_axis(["lower", "upper"], axis=1)
                 for c in self.model.endog_names}
        return pd.concat(parts, names=["response", "term"])

    # -- reporting ----------------------------------------------------------
    def summary(self, alpha=0.05, title=None):
        """A statsmodels :class:`~statsmodels.iolib.summary.Summary`.

        Model information, the curve-error figures (as in
        :meth:`BezierRegressionResults.summary`), the reference directions,
        and one coefficient table per response column.

        Parameters
        ----------
        alpha : float, default 0.05
            For the confidence intervals of the coefficient tables.
        title : str, optional
            Default ``"SphericalBezierRegression Results"``.

        Returns
        -------
        statsmodels.iolib.summary.Summary
            With ``as_text()``, ``as_html()``, ``as_latex()``.

        Examples
        --------
        >>> from orientreg.bezier import eval_bezier
        >>> rng = np.random.default_rng(0)
        >>> sr = SlerpResiduals(eval_bezier(rng.normal([0.3, 0.1, 0.2], 0.03, (20, 1, 3)), 10))
        >>> res = SphericalBezierRegression(sr, np.ones(20)).fit()
        >>> "Response P1_logr" in res.summary().as_text()
        True
        """
        m = self.model
        smry = compat.Summary()
        left = [("Radius scale:", m.radius), ("Direction model:", "tangent plane")]
        right = [("No. Observations:", self.nobs),
                 ("Df Residuals:", self.df_resid),
                 ("Df Model:", self.df_model),
                 ("Control points:", len(m.mean_direction))]
        if m.data is not None:  # the paper's figures, median over trials of max over time
            err = self.curve_errors().median()
            right += [("Approximation:", f"{err['approximation']:.4f}"),
                      ("This model:", f"{err['model']:.4f}")]
        summary_header(smry, self, "Least Squares", left, right,
                       title=title)
        drow = [[f"P{j + 1}", *[f"{v:.4f}" for v in m.mean_direction[j]],
                 f"{self.concentration.iloc[j]:.3g}",
                 f"{np.median(self.resid_angle[:, j]):.4f}"]
                for j in range(len(m.mean_direction))]
        smry.tables.append(compat.SimpleTable(drow, headers=["", "mu_x", "mu_y", "mu_z", "kappa",
                                                      "median angle"],
                                       title="Reference directions"))
        for c in m.endog_names:
            smry.add_table_params(self.column_results[c], yname=c, xname=m.exog_names,
                                  alpha=alpha, use_t=True)
            smry.tables[-1].title = f"Response {c}"
        smry.add_extra_txt([
            "Radius: OLS of " + ("log |P_m|" if m.radius == "log" else "|P_m|")
            + "; direction: OLS of the tangent-plane coordinates (e1, e2) of P_m/|P_m| "
            "at the reference direction mu (Mardia & Jupp 2000). kappa: approximate "
            "von Mises-Fisher concentration about the fitted directions; median angle in radians."])
        return smry

    def __repr__(self):
        return f"<SphericalBezierRegressionResults: {self.model!r}>"
