"""Curves with both ends at the origin, fitted by one least-squares solve.

A slerp residual curve starts and ends at the identity, so in the tangent
space it starts and ends at the origin.  It is approximated by a curve
``C(t) = sum_m P_m b_m(t)`` whose basis functions ``b_m`` all vanish at
``t = 0`` and ``t = 1``; only the coefficients ("interior control points")
``P_m`` in R^3 are free.  Two bases are offered:

``"bezier"`` (the paper's choice, Faraway & Choe 2009, section 3.4)
    The interior Bernstein polynomials ``B_1^d .. B_{d-1}^d`` of degree ``d``:
    the Bezier curve with ``P_0 = P_d = 0``; ``d - 1`` control points.
``"bspline"`` (the paper's suggestion for more complex trajectories, section 5)
    A clamped B-spline of degree ``d`` on ``[0, 1]`` with ``n_knots``
    equally spaced interior knots ``j / (n_knots + 1)``: knot vector ``0``
    repeated ``d + 1`` times, the interior knots, ``1`` repeated ``d + 1``
    times.  Of its ``n_knots + d + 1`` basis functions the first and last
    (the only ones that are non-zero at ``0`` and ``1``) are dropped, which
    fixes ``C(0) = C(1) = 0`` and leaves ``n_knots + d - 1`` control points.
    With ``n_knots = 0`` it *is* the Bezier basis of degree ``d``.

All curves on a common grid share the design matrix, so one least-squares
solve fits every curve at once (:func:`fit_curves`), and evaluation is one
matrix product (:func:`eval_curves`).  :class:`BezierCurves` carries fitted
control points with their basis, grid and trial table.
"""

import functools
import re

import numpy as np
import pandas as pd
from scipy.interpolate import BSpline
from scipy.special import comb

from orientreg._ragged import curve_distance
from orientreg._validation import BASES, DEFAULT_N_KNOTS, check_basis, first_ids, integer, trial_table

__all__ = [
    "BASES",
    "bernstein",
    "knots",
    "n_control_points",
    "design_matrix",
    "fit_curves",
    "fit_degrees",
    "eval_curves",
    "fit_bezier",
    "eval_bezier",
    "control_point_names",
    "BezierCurves",
    # curve_distance (from orientreg._ragged) is public as orientreg.diagnostics.curve_distance
]

def _degree(d):
    return integer(d, "degree", 1)


def _as_t(t):
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"t must be one-dimensional; got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("t contains NaN or infinite values")
    if t.size and (t.min() < 0.0 or t.max() > 1.0):
        raise ValueError(f"t must lie in [0, 1]; got values in [{t.min()}, {t.max()}]")
    return t


def _grid(n):
    return np.linspace(0.0, 1.0, n)


def bernstein(t, d):
    """Bernstein polynomials of degree ``d`` at ``t``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Points, normally in ``[0, 1]``.
    d : int
        Degree, ``d >= 1``.

    Returns
    -------
    ndarray, shape (n, d + 1)
        Column ``m`` holds ``B_m^d(t) = C(d, m) t^m (1 - t)^(d - m)``.

    Examples
    --------
    >>> bernstein([0.0, 0.5, 1.0], 2)
    array([[1.  , 0.  , 0.  ],
           [0.25, 0.5 , 0.25],
           [0.  , 0.  , 1.  ]])
    """
    d = _degree(d)
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"t must be one-dimensional; got shape {t.shape}")
    m = np.arange(d + 1)
    return comb(d, m) * t[:, None] ** m * (1.0 - t[:, None]) ** (d - m)


def knots(degree, n_knots=None):
    """Full knot vector of the clamped B-spline basis used by ``basis="bspline"``.

    Parameters
    ----------
    degree : int
        Spline degree, ``>= 1``.
    n_knots : int, optional
        Number of equally spaced interior knots (default 1).

    Returns
    -------
    ndarray, shape (n_knots + 2 * degree + 2,)
        ``0`` repeated ``degree + 1`` times, ``j / (n_knots + 1)`` for
        ``j = 1 .. n_knots``, ``1`` repeated ``degree + 1`` times.

    Examples
    --------
    >>> knots(2, 1)
    array([0. , 0. , 0. , 0.5, 1. , 1. , 1. ])
    """
    degree = _degree(degree)
    _, n_knots = check_basis("bspline", n_knots)
    inner = np.arange(1, n_knots + 1) / (n_knots + 1)
    return np.concatenate([np.zeros(degree + 1), inner, np.ones(degree + 1)])


def n_control_points(degree, basis="bezier", n_knots=None):
    """Number of interior control points (free coefficients) of a basis.

    Parameters
    ----------
    degree : int
        Degree, ``>= 1``.
    basis : {"bezier", "bspline"}
    n_knots : int, optional
        Interior knots of the B-spline (default 1); not allowed for Bezier.

    Returns
    -------
    int
        ``degree - 1`` for Bezier, ``n_knots + degree - 1`` for the B-spline.

    Examples
    --------
    >>> n_control_points(3), n_control_points(3, "bspline", n_knots=2)
    (2, 4)
    """
    degree = _degree(degree)
    basis, n_knots = check_basis(basis, n_knots)
    return n_knots + degree - 1


def design_matrix(t, degree, basis="bezier", n_knots=None):
    """Interior basis functions (all zero at ``t = 0`` and ``t = 1``) at ``t``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Points in ``[0, 1]``.
    degree : int
        Degree of the Bezier curve or of the B-spline, ``>= 1``.
    basis : {"bezier", "bspline"}, default "bezier"
        See the module docstring.
    n_knots : int, optional
        Number of equally spaced interior knots of the B-spline (default 1).

    Returns
    -------
    ndarray, shape (n, k)
        Column ``m - 1`` holds basis function ``m`` of the curve
        ``C(t) = sum_{m=1}^{k} P_m b_m(t)``, with ``k`` =
        :func:`n_control_points`.  For Bezier ``b_m = B_m^d``; for the
        B-spline, ``b_m`` is the clamped B-spline ``N_{m, d}`` on
        :func:`knots` (computed by :meth:`scipy.interpolate.BSpline.design_matrix`).

    Examples
    --------
    >>> design_matrix([0.0, 0.5, 1.0], 2)
    array([[0. ],
           [0.5],
           [0. ]])
    >>> design_matrix([0.0, 0.25, 1.0], 1, "bspline", n_knots=1)  # a hat at 1/2
    array([[0. ],
           [0.5],
           [0. ]])
    """
    degree = _degree(degree)
    basis, n_knots = check_basis(basis, n_knots)
    t = _as_t(t)
    if basis == "bezier":
        return bernstein(t, degree)[:, 1:-1]
    full = BSpline.design_matrix(t, knots(degree, n_knots), degree).toarray()
    return full[:, 1:-1]


def _check_P(P):
    P = np.asarray(P, dtype=float)
    if P.ndim < 2 or P.shape[-1] != 3:
        raise ValueError(f"control points must have shape (..., k, 3); got {P.shape}")
    if not np.all(np.isfinite(P)):
        raise ValueError("control points contain NaN or infinite values")
    return P


def _check_Z(Z, t):
    Z = np.asarray(Z, dtype=float)
    if Z.ndim < 2 or Z.shape[-1] != 3:
        raise ValueError(f"Z must have shape (..., n, 3); got {Z.shape}")
    n = Z.shape[-2]
    if n < 3:
        raise ValueError(f"curves need at least 3 grid points (n_points >= 3); got {n}")
    t = _grid(n) if t is None else _as_t(t)
    if t.shape != (n,):
        raise ValueError(f"t must have shape ({n},) to match Z; got {t.shape}")
    if not np.all(np.isfinite(Z)):
        bad = np.argwhere(~np.isfinite(Z).all(axis=(-2, -1)).reshape(Z.shape[:-2]))
        where = f" at curve index {tuple(int(i) for i in bad[0])}" if bad.size else ""
        raise ValueError(f"Z contains NaN or infinite values{where}")
    return Z, t


def fit_curves(Z, degree, t=None, basis="bezier", n_knots=None):
    """Least-squares interior control points of curves fixed at the origin.

    Parameters
    ----------
    Z : array_like, shape (..., n, 3)
        Curves on a common grid of ``n >= 3`` points; their first and last
        points are taken to be the origin (they are not used).
    degree : int
        Degree, ``>= 1``.
    t : array_like, shape (n,), optional
        The grid, in ``[0, 1]``; default ``k / (n - 1)``.
    basis : {"bezier", "bspline"}, default "bezier"
    n_knots : int, optional
        Interior knots of the B-spline (default 1).

    Returns
    -------
    ndarray, shape (..., k, 3)
        ``P_1 .. P_k`` (``k`` = :func:`n_control_points`) minimising
        ``sum_{i=1}^{n-2} |Z_i - sum_m P_m b_m(t_i)|^2`` for every curve.

    Raises
    ------
    ValueError
        Bad shapes, NaN, ``degree < 1``, ``n < 3``, or a design without full
        column rank (too few grid points for the number of control points, or
        a B-spline basis function with no interior grid point in its support).

    Notes
    -----
    Faraway & Choe (2009), section 3.4.  The design is the ``(n - 2) x k``
    matrix :func:`design_matrix` at the interior grid points; it is shared by
    all curves and coordinates, so the fit is one product of its
    pseudo-inverse with every curve.

    Examples
    --------
    >>> t = np.linspace(0, 1, 50)
    >>> P = np.array([[0.2, -0.1, 0.05], [0.1, 0.0, 0.3]])
    >>> Z = eval_curves(P, t, degree=2, basis="bspline")
    >>> np.allclose(fit_curves(Z, 2, basis="bspline"), P)
    True
    """
    degree = _degree(degree)
    basis, n_knots = check_basis(basis, n_knots)
    Z, t = _check_Z(Z, t)
    return _apply_fit(_fit_matrix(t, degree, basis, n_knots), Z)


def _fit_matrix(t, degree, basis="bezier", n_knots=0):
    """Pseudo-inverse ``(k, n - 2)`` of the interior design: control points from curve values.

    Checked to have full column rank (the least-squares solution is then
    unique).  Read-only and cached by grid, degree and basis: tables fit the
    same few designs many times.
    """
    t = np.ascontiguousarray(t, dtype=float)
    return _fit_matrix_cached(t.tobytes(), degree, basis, n_knots)


@functools.lru_cache(maxsize=64)
def _fit_matrix_cached(t_bytes, degree, basis, n_knots):
    t = np.frombuffer(t_bytes)
    n = t.shape[0]
    k = n_knots + degree - 1
    if k == 0:
        A = np.zeros((0, n - 2))
        A.flags.writeable = False
        return A
    X = design_matrix(t[1:-1], degree, basis, n_knots)  # (n - 2, k)
    rank = np.linalg.matrix_rank(X)
    if rank < k:
        raise ValueError(
            f"{k} control points ({basis}, degree {degree}"
            + (f", {n_knots} interior knots" if basis == "bspline" else "")
            + f") cannot be determined from {n - 2} interior grid points "
            f"(design rank {rank}); use more grid points or fewer control points"
        )
    A = np.linalg.pinv(X)
    A.flags.writeable = False
    return A


def _apply_fit(A, Z):
    """Control points ``A @ Z_interior`` of every curve: ``(..., k, 3)`` for ``A`` (k, n - 2).

    Full column rank: the pseudo-inverse gives the least-squares solution,
    applied to every curve by one matrix product without copying ``Z``.
    """
    return np.matmul(A, Z[..., 1:-1, :])


def fit_degrees(Z, t, degrees):
    """Least-squares Bezier fits of the same curves at several degrees, in one product.

    Parameters
    ----------
    Z : ndarray, shape (n_curves, n_points, 3)
        Curves that start and end at the origin (slerp residuals).
    t : ndarray, shape (n_points,)
        Their grid.
    degrees : sequence of int
        Bezier degrees (each at least 2).

    Returns
    -------
    dict of int to ndarray (n_curves, d - 1, 3)
        The interior control points at every degree ``d``, equal to
        :func:`fit_curves` ``(Z, d, t=t)``.

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 11)
    >>> Z = np.stack([t * (1 - t), t**2 * (1 - t), np.zeros_like(t)], axis=-1)[None]
    >>> P = fit_degrees(Z, t, [2, 3])
    >>> [P[d].shape for d in (2, 3)]
    [(1, 1, 3), (1, 2, 3)]
    >>> bool(np.allclose(P[3], fit_curves(Z, 3, t=t)))
    True
    """
    A = [_fit_matrix(t, d) for d in degrees]
    P = _apply_fit(np.concatenate(A), Z)
    return dict(zip(degrees, np.split(P, np.cumsum([a.shape[0] for a in A])[:-1], axis=-2)))


def eval_curves(P, t, degree=None, basis="bezier", n_knots=None):
    """Evaluate curves fixed at the origin from their interior control points.

    Parameters
    ----------
    P : array_like, shape (..., k, 3)
        Interior control points.
    t : array_like, shape (n,) or int
        Points in ``[0, 1]``, or a number of grid points ``i / (n - 1)``.
    degree : int, optional
        Degree.  Bezier: default ``k + 1`` (checked when given).  B-spline:
        default 3 unless ``n_knots`` is given, in which case
        ``k - n_knots + 1``.
    basis : {"bezier", "bspline"}, default "bezier"
    n_knots : int, optional
        B-spline interior knots; default ``k - degree + 1``.

    Returns
    -------
    ndarray, shape (..., n, 3)
        ``C(t) = sum_{m=1}^{k} P_m b_m(t)``.

    Examples
    --------
    >>> eval_curves([[1.0, 0.0, 0.0]], [0.0, 0.5, 1.0])  # Bezier d = 2
    array([[0. , 0. , 0. ],
           [0.5, 0. , 0. ],
           [0. , 0. , 0. ]])
    """
    P = _check_P(P)
    if np.ndim(t) == 0:
        t = _grid(int(t))
    k = P.shape[-2]
    if basis == "bezier":
        if degree is None:
            degree = k + 1
        elif _degree(degree) != k + 1:
            raise ValueError(f"a Bezier curve of degree {degree} has {degree - 1} "
                             f"interior control points; got {k}")
    elif basis == "bspline":
        if degree is None:
            degree = 3 if n_knots is None else k - int(n_knots) + 1
        degree = _degree(degree)
        if n_knots is None:
            n_knots = k - degree + 1
            if n_knots < 0:
                raise ValueError(f"a B-spline of degree {degree} has at least "
                                 f"{degree - 1} interior control points; got {k}")
        if n_control_points(degree, basis, n_knots) != k:
            raise ValueError(f"a B-spline of degree {degree} with {n_knots} interior "
                             f"knots has {degree + n_knots - 1} control points; got {k}")
    B = design_matrix(t, degree, basis, n_knots)  # (n, k)
    return np.einsum("km,...mc->...kc", B, P)


def fit_bezier(Z, d, t=None):
    """Interior control points of Bezier curves fixed at the origin.

    ``fit_curves(Z, d, t, basis="bezier")``; see :func:`fit_curves`.

    Parameters
    ----------
    Z : array_like, shape (..., n, 3)
        Curves on a common grid of ``n >= 3`` points (first and last unused).
    d : int
        Degree, ``d >= 1``; ``d - 1`` interior control points are fitted
        (none for ``d = 1``: the slerp itself).
    t : array_like, shape (n,), optional
        The grid; default ``k / (n - 1)``.

    Returns
    -------
    ndarray, shape (..., d - 1, 3)
        ``P_1 .. P_{d-1}`` minimising
        ``sum_{k=1}^{n-2} |Z_k - sum_m P_m B_m^d(t_k)|^2`` for every curve.

    Examples
    --------
    >>> t = np.linspace(0, 1, 50)
    >>> P = np.array([[0.2, -0.1, 0.05]])
    >>> Z = eval_bezier(P, t)
    >>> np.allclose(fit_bezier(Z, 2), P)
    True
    """
    return fit_curves(Z, d, t, basis="bezier")


def eval_bezier(P, t):
    """Evaluate Bezier curves with ``P_0 = P_d = 0`` from their interior points.

    ``eval_curves(P, t, basis="bezier")``; see :func:`eval_curves`.

    Parameters
    ----------
    P : array_like, shape (..., d - 1, 3)
        Interior control points; the degree is ``d = P.shape[-2] + 1``.
    t : array_like, shape (n,) or int
        Points in ``[0, 1]``, or a number of grid points ``k / (n - 1)``.

    Returns
    -------
    ndarray, shape (..., n, 3)
        ``C(t) = sum_{m=1}^{d-1} P_m B_m^d(t)``.

    Examples
    --------
    >>> eval_bezier([[1.0, 0.0, 0.0]], [0.0, 0.5, 1.0])  # d = 2: halfway at t = 1/2
    array([[0. , 0. , 0. ],
           [0.5, 0. , 0. ],
           [0. , 0. , 0. ]])
    """
    return eval_curves(P, t, basis="bezier")


_COLUMN = re.compile(r"^P(\d+)_([xyz])$")


def control_point_names(k, coords=("x", "y", "z")):
    """Column names ``P1_x, P1_y, P1_z, P2_x, ...`` for ``k`` control points.

    Parameters
    ----------
    k : int
        Number of interior control points.
    coords : sequence of str, default ("x", "y", "z")
        Names of the coordinates of one point (the spherical model uses
        ``("logr", "e1", "e2")``).

    Returns
    -------
    list of str
        ``k * len(coords)`` names ``P<m>_<coord>``, control point major.

    Examples
    --------
    >>> control_point_names(2)
    ['P1_x', 'P1_y', 'P1_z', 'P2_x', 'P2_y', 'P2_z']
    >>> control_point_names(1, ("r", "e1", "e2"))
    ['P1_r', 'P1_e1', 'P1_e2']
    """
    return [f"P{m}_{c}" for m in range(1, k + 1) for c in coords]


class BezierCurves:
    """Interior control points of curves fixed at the origin, one curve per trial.

    A container in the spirit of scikit-fda's ``FDataBasis``: coefficients plus
    the basis they refer to, the grid the curves were fitted on, and the trial
    table that labels them.

    Parameters
    ----------
    control_points : array_like, shape (n_curves, k, 3)
        Interior control points ``P_1 .. P_k``.
    degree : int, optional
        Degree; for Bezier default ``k + 1``.  Required for the B-spline
        unless ``n_knots`` is given (then ``k - n_knots + 1``).
    t : array_like, shape (n_points,) or int, optional
        Grid on which the curves live (used by :meth:`evaluate` and
        :meth:`residual_distance`); default 50 points ``i / 49``.
    basis : {"bezier", "bspline"}, default "bezier"
    trials : pandas.DataFrame, optional
        One row per curve; its index labels the curves.  Default: a range
        index named ``"trial"`` and no columns.
    n_knots : int, optional
        B-spline interior knots (see :mod:`orientreg.bezier`).

    Attributes
    ----------
    control_points : ndarray (n_curves, k, 3)
    degree, n_knots : int
    basis : str
    t : ndarray (n_points,)
    trials : pandas.DataFrame
    residuals : SlerpResiduals or None
        The data the curves were fitted to (set by :meth:`fit`).

    Examples
    --------
    >>> from orientreg.residuals import SlerpResiduals
    >>> t = np.linspace(0, 1, 20)
    >>> Z = eval_bezier(np.array([[[0.2, 0.0, -0.1]], [[0.0, 0.4, 0.0]]]), t)
    >>> curves = BezierCurves.fit(SlerpResiduals(Z), degree=2)
    >>> curves.to_frame().round(3)
           P1_x  P1_y  P1_z
    trial
    0       0.2   0.0  -0.1
    1       0.0   0.4   0.0
    >>> curves.evaluate([0.5]).round(3)
    array([[[ 0.1 ,  0.  , -0.05]],
    <BLANKLINE>
           [[ 0.  ,  0.2 ,  0.  ]]])
    """

    def __init__(self, control_points, degree=None, t=None, basis="bezier",
                 trials=None, n_knots=None):
        P = np.array(control_points, dtype=float)
        if P.ndim != 3 or P.shape[2] != 3:
            raise ValueError(
                f"control_points must have shape (n_curves, k, 3); got {P.shape}"
            )
        if not np.all(np.isfinite(P)):
            bad = np.flatnonzero(~np.isfinite(P).all(axis=(1, 2)))
            raise ValueError(
                f"control points of curves at positions {first_ids(bad)} are not finite"
            )
        n, k, _ = P.shape
        basis, n_knots_ = check_basis(basis, n_knots)
        if basis == "bezier":
            degree = k + 1 if degree is None else _degree(degree)
            if degree != k + 1:
                raise ValueError(f"a Bezier curve of degree {degree} has {degree - 1} "
                                 f"interior control points; got {k}")
        else:
            if degree is None:
                if n_knots is None:
                    raise ValueError("give degree (or n_knots) for basis='bspline'")
                degree = k - n_knots_ + 1
            degree = _degree(degree)
            if n_knots is None:
                n_knots_ = k - degree + 1
            if n_knots_ < 0 or n_control_points(degree, basis, n_knots_) != k:
                raise ValueError(
                    f"a B-spline of degree {degree} with {n_knots_} interior knots has "
                    f"{degree + n_knots_ - 1} control points; got {k}"
                )
        t = _grid(50) if t is None else (_grid(int(t)) if np.ndim(t) == 0 else _as_t(t))
        trials = trial_table(trials, n, "curve", "curves", unique=False)
        self.control_points = P
        self.degree = degree
        self.n_knots = n_knots_
        self.basis = basis
        self.t = t
        self.trials = trials.copy()
        self.residuals = None

    # -- construction -------------------------------------------------------
    @classmethod
    def fit(cls, residuals, degree, basis="bezier", n_knots=None):
        """Fit one curve per trial of a :class:`~orientreg.residuals.SlerpResiduals`.

        Parameters
        ----------
        residuals : SlerpResiduals
            Tangent curves ``(n_trials, n_points, 3)`` on the grid ``residuals.t``.
        degree : int
            Degree, ``>= 1``.
        basis : {"bezier", "bspline"}, default "bezier"
        n_knots : int, optional
            B-spline interior knots (default 1).

        Returns
        -------
        BezierCurves
            Labelled by ``residuals.trials``; ``.residuals`` keeps the data.

        Examples
        --------
        >>> from orientreg.residuals import SlerpResiduals
        >>> sr = SlerpResiduals(np.zeros((3, 10, 3)))
        >>> BezierCurves.fit(sr, 4).control_points.shape
        (3, 3, 3)
        """
        tangent = getattr(residuals, "tangent", None)
        if tangent is None:
            raise ValueError("residuals must be a SlerpResiduals (with .tangent, .t, .trials)")
        P = fit_curves(tangent, degree, residuals.t, basis, n_knots)
        out = cls(P, degree, residuals.t, basis, residuals.trials,
                  n_knots if basis == "bspline" else None)
        out.residuals = residuals
        return out

    @classmethod
    def from_frame(cls, frame, degree=None, t=None, basis=None, n_knots=None):
        """Rebuild curves from a frame with columns ``P1_x, P1_y, P1_z, P2_x, ...``.

        The inverse of :meth:`to_frame`: the index labels the curves, other
        columns become the trial table.  ``degree``, ``basis`` and ``n_knots``
        default to the values :meth:`to_frame` records in ``frame.attrs``
        (else Bezier of degree ``k + 1``).

        Parameters
        ----------
        frame : pandas.DataFrame
        degree : int, optional
        t : array_like or int, optional
        basis : {"bezier", "bspline"}, optional
        n_knots : int, optional

        Returns
        -------
        BezierCurves

        Examples
        --------
        >>> c = BezierCurves(np.arange(6.0).reshape(1, 2, 3))
        >>> BezierCurves.from_frame(c.to_frame()).control_points.tolist()
        [[[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]]]
        """
        if not isinstance(frame, pd.DataFrame):
            raise ValueError("frame must be a pandas DataFrame")
        attrs = frame.attrs.get("orientreg", {})
        found = {}
        for col in frame.columns:
            m = _COLUMN.match(str(col))
            if m:
                found[(int(m.group(1)), m.group(2))] = col
        k = max((m for m, _ in found), default=0)
        names = control_point_names(k)
        missing = [c for c in names if c not in frame.columns]
        if missing:
            raise ValueError(f"frame is missing control-point columns {missing}")
        P = frame[names].to_numpy(dtype=float).reshape(len(frame), k, 3)
        if not np.all(np.isfinite(P)):
            bad = frame.index[~np.isfinite(P).all(axis=(1, 2))]
            raise ValueError(f"control points of trials {first_ids(bad)} are not finite")
        trials = frame.drop(columns=names)
        if basis is None:
            basis = attrs.get("basis", "bezier")
        if degree is None:
            degree = attrs.get("degree")
        if n_knots is None and basis == "bspline":
            n_knots = attrs.get("n_knots")
        if t is None and "t" in attrs:
            t = np.asarray(attrs["t"])
        return cls(P, degree, t, basis, trials, n_knots)

    # -- views ----------------------------------------------------------------
    @property
    def n_curves(self):
        """Number of curves."""
        return self.control_points.shape[0]

    @property
    def n_control(self):
        """Number of interior control points ``k`` per curve."""
        return self.control_points.shape[1]

    @property
    def columns(self):
        """Flat column names ``P1_x, P1_y, P1_z, P2_x, ...``."""
        return control_point_names(self.n_control)

    def __len__(self):
        return self.n_curves

    def __repr__(self):
        extra = f", n_knots={self.n_knots}" if self.basis == "bspline" else ""
        return (f"<BezierCurves: {self.n_curves} curves, basis={self.basis!r}, "
                f"degree={self.degree}{extra}, {self.n_control} control points>")

    def design_matrix(self, t=None):
        """The basis of these curves at ``t`` (default ``self.t``).

        Parameters
        ----------
        t : array_like, shape (n,), or int, optional
            Points in ``[0, 1]`` or a number of grid points.

        Returns
        -------
        ndarray, shape (n, k)
            :func:`design_matrix` with this container's degree, basis and knots.

        Examples
        --------
        >>> BezierCurves(np.zeros((1, 1, 3))).design_matrix([0.5])
        array([[0.5]])
        """
        t = self.t if t is None else (_grid(int(t)) if np.ndim(t) == 0 else t)
        return design_matrix(t, self.degree, self.basis,
                             self.n_knots if self.basis == "bspline" else None)

    def evaluate(self, t=None):
        """Curves at ``t`` (default ``self.t``; an int means that many grid points).

        Returns
        -------
        ndarray, shape (n_curves, len(t), 3)

        Examples
        --------
        >>> BezierCurves(np.ones((2, 1, 3))).evaluate(3)[:, 1]
        array([[0.5, 0.5, 0.5],
               [0.5, 0.5, 0.5]])
        """
        return np.einsum("km,nmc->nkc", self.design_matrix(t), self.control_points)

    def to_frame(self, trials=False):
        """Control points flattened to columns ``P1_x, P1_y, P1_z, P2_x, ...``.

        Parameters
        ----------
        trials : bool, default False
            Also join the trial table's columns (on the right).

        Returns
        -------
        pandas.DataFrame
            Indexed like ``self.trials``; ``attrs["orientreg"]`` records the
            basis, degree, knots and grid for :meth:`from_frame`.

        Examples
        --------
        >>> BezierCurves(np.arange(6.0).reshape(2, 1, 3)).to_frame()
               P1_x  P1_y  P1_z
        trial
        0       0.0   1.0   2.0
        1       3.0   4.0   5.0
        """
        out = pd.DataFrame(
            self.control_points.reshape(self.n_curves, -1),
            index=self.trials.index.copy(), columns=self.columns,
        )
        if trials:
            clash = [c for c in self.trials.columns if c in out.columns]
            if clash:
                raise ValueError(
                    f"the trial table has column(s) {clash} named like control points; "
                    "rename them or call to_frame(trials=False)"
                )
            out = out.join(self.trials)
        out.attrs["orientreg"] = {"basis": self.basis, "degree": self.degree,
                                  "n_knots": self.n_knots, "t": self.t.tolist()}
        return out

    def residual_distance(self, residuals=None):
        """Per curve, the largest distance between the data and its fitted curve.

        ``max_k |Z_k - C(t_k)|`` over the grid: the paper's "Approximation"
        error before the median over curves (Faraway & Choe 2009, section 4).

        Parameters
        ----------
        residuals : SlerpResiduals or array_like (n_curves, n_points, 3), optional
            The data; default the residuals the curves were fitted to.

        Returns
        -------
        pandas.Series
            Indexed like ``self.trials``, in radians.

        Examples
        --------
        >>> from orientreg.residuals import SlerpResiduals
        >>> Z = np.zeros((1, 5, 3)); Z[0, 2, 0] = 0.3
        >>> c = BezierCurves.fit(SlerpResiduals(Z), 2)
        >>> float(c.residual_distance().iloc[0]) < 0.3
        True
        """
        if residuals is None:
            residuals = self.residuals
        if residuals is None:
            raise ValueError("no residuals: these curves were not fitted; pass residuals=")
        if hasattr(residuals, "tangent"):
            Z, t = residuals.tangent, residuals.t
        else:
            Z, t = np.asarray(residuals, dtype=float), self.t
        if Z.shape[0] != self.n_curves:
            raise ValueError(f"residuals have {Z.shape[0]} curves for {self.n_curves} fitted")
        Z, t = _check_Z(Z, t)
        d = curve_distance(Z, self.evaluate(t))
        return pd.Series(d, index=self.trials.index.copy(), name="distance")
