"""Bezier curves with both ends at the origin, fitted by one least-squares solve.

A slerp residual curve starts and ends at the identity, so in the tangent
space it starts and ends at the origin: the Bezier curve of degree ``d`` that
approximates it has ``P_0 = P_d = 0`` and only the interior control points
``P_1 .. P_{d-1}`` (each in R^3) are free.  All curves on a common grid share
the design matrix, so one least-squares solve fits every curve at once.
"""

import numpy as np
from scipy.special import comb

__all__ = ["bernstein", "fit_bezier", "eval_bezier"]


def _degree(d):
    if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 1:
        raise ValueError(f"degree must be an integer >= 1; got {d!r}")
    return int(d)


def bernstein(t, d):
    """Bernstein polynomials of degree ``d`` at ``t``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Points in ``[0, 1]``.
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


def _grid(n):
    return np.linspace(0.0, 1.0, n)


def fit_bezier(Z, d, t=None):
    """Least-squares interior control points of Bezier curves fixed at the origin.

    Parameters
    ----------
    Z : array_like, shape (..., n, 3)
        Curves on a common grid of ``n >= 3`` points; their first and last
        points are taken to be the origin (they are not used).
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

    Notes
    -----
    Faraway & Choe (2009), section 3.4.  The design is the ``(n - 2) x (d - 1)``
    matrix of interior Bernstein polynomials at the interior grid points; it is
    shared by all curves and coordinates, so the fit is one
    :func:`numpy.linalg.lstsq` call with ``3 * prod(...)`` right-hand sides.

    Examples
    --------
    >>> t = np.linspace(0, 1, 50)
    >>> P = np.array([[0.2, -0.1, 0.05]])
    >>> Z = eval_bezier(P, t)
    >>> np.allclose(fit_bezier(Z, 2), P)
    True
    """
    d = _degree(d)
    Z = np.asarray(Z, dtype=float)
    if Z.ndim < 2 or Z.shape[-1] != 3:
        raise ValueError(f"Z must have shape (..., n, 3); got {Z.shape}")
    n = Z.shape[-2]
    if n < 3:
        raise ValueError(f"curves need at least 3 grid points; got {n}")
    t = _grid(n) if t is None else np.asarray(t, dtype=float)
    if t.shape != (n,):
        raise ValueError(f"t must have shape ({n},) to match Z; got {t.shape}")
    if not np.all(np.isfinite(Z)):
        raise ValueError("Z contains NaN or infinite values")
    lead = Z.shape[:-2]
    if d == 1:
        return np.zeros(lead + (0, 3))
    X = bernstein(t[1:-1], d)[:, 1:-1]  # (n - 2, d - 1)
    Y = np.moveaxis(Z[..., 1:-1, :], -2, 0).reshape(n - 2, -1)
    coef, *_ = np.linalg.lstsq(X, Y, rcond=None)
    return np.moveaxis(coef.reshape((d - 1,) + lead + (3,)), 0, -2)


def eval_bezier(P, t):
    """Evaluate Bezier curves with ``P_0 = P_d = 0`` from their interior points.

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
    P = np.asarray(P, dtype=float)
    if P.ndim < 2 or P.shape[-1] != 3:
        raise ValueError(f"P must have shape (..., d - 1, 3); got {P.shape}")
    if np.ndim(t) == 0:
        t = _grid(int(t))
    d = P.shape[-2] + 1
    B = bernstein(t, d)[:, 1:-1]  # (n, d - 1)
    return np.einsum("km,...mc->...kc", B, P)
