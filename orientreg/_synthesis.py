"""Trajectory synthesis: one path from predicted parts to quaternion frames.

Shared by :class:`~orientreg.BezierRegressionResults` (in memory),
:class:`~orientreg.TrajectoryModel` (in memory and from its JSON file) and
the timing results (:mod:`orientreg.timing`), in the spirit of statsmodels'
private ``regression/_prediction.py``: the two predictors cannot drift apart
because every step below is written once.

* :func:`rng_from`: the random-state argument ``seed`` (int, SeedSequence or
  Generator, as :func:`numpy.random.default_rng`), with the deprecated
  ``rng=`` keyword;
* :func:`mvn_draw`: the one multivariate-normal draw;
* :func:`person_draws`: the effects of new people (and cells), one rule for
  the mixed results and the saved model;
* :func:`frames_from_durations`: durations to frame counts (the ragged
  layout of predicted trials is :func:`orientreg._ragged.layout`);
* :func:`unit_quaternions`: the start and end rows;
* :func:`beta_alpha`, :func:`profile_alpha`, :func:`clip_alpha`: the speed
  ``alpha(row, t)``;
* :func:`compose`: ``q = slerp(q0, q1, alpha) * expmap(B P)``.

Internal to orientreg; signatures may change.
"""

import warnings

import numpy as np
from scipy import special

from orientreg import quaternion as oq
from orientreg._groups import unit_codes
from orientreg._validation import first_ids, work


# --------------------------------------------------------------------------
# Randomness
# --------------------------------------------------------------------------
def rng_from(seed, rng=None, where="simulate", stacklevel=3):
    """The generator for ``seed``; ``rng`` is its deprecated name.

    Parameters
    ----------
    seed : None, int, numpy.random.SeedSequence or numpy.random.Generator
        As :func:`numpy.random.default_rng` (a Generator is used as it is).
    rng : optional
        The old keyword: a ``DeprecationWarning``, then used as ``seed``.
    where : str
        Named in the warning.
    stacklevel : int
        Of the warning: 3 when the public method calls this directly.

    Examples
    --------
    >>> g = np.random.default_rng(0)
    >>> rng_from(g) is g
    True
    """
    if rng is not None:
        warnings.warn(f"{where}: the keyword rng= is deprecated; use seed= (an int, "
                      "SeedSequence or Generator)", DeprecationWarning, stacklevel=stacklevel)
        if seed is not None:
            raise ValueError(f"{where}: give seed= only (rng= is its deprecated name)")
        seed = rng
    return np.random.default_rng(seed)


def cov_factor(cov, what="cov"):
    """``L = V sqrt(w)`` with ``L L' = cov``, for one ``(k, k)`` or a stack ``(..., k, k)``.

    The one check of a covariance before it is drawn from: finite, and
    positive semidefinite up to rounding (smallest eigenvalue ``>= -1e-8``
    times the largest magnitude); the rounding-level negative eigenvalues
    are set to 0.  A covariance that is not one (a tampered file, a sum
    with a wrong sign) is a ValueError, never drawn as zero.

    Examples
    --------
    >>> cov_factor(np.diag([4.0, 0.0]))
    array([[0., 2.],
           [0., 0.]])
    >>> cov_factor(-np.eye(2), "cov_resid")
    Traceback (most recent call last):
    ...
    ValueError: cov_resid is not a covariance: its smallest eigenvalue is -1 (it must be positive semidefinite)
    """
    cov = np.asarray(cov, dtype=float)
    if not np.all(np.isfinite(cov)):
        raise ValueError(f"{what} is not a covariance: it holds NaN or infinite values")
    w, V = np.linalg.eigh(cov)
    scale = np.abs(w).max(axis=-1, initial=0.0)
    low = w.min(axis=-1, initial=0.0)
    bad = low < -1e-8 * np.maximum(scale, np.finfo(float).tiny)
    if np.any(bad):
        worst = float(np.min(np.where(bad, low, 0.0)))
        raise ValueError(f"{what} is not a covariance: its smallest eigenvalue is {worst:.3g} "
                         "(it must be positive semidefinite)")
    return V * np.sqrt(np.clip(w, 0.0, None))[..., None, :]


def mvn_draw(mean, cov, n_sims, rng, scale=None):
    """``mean`` (..., k) plus ``N(0, cov)`` noise: (n_sims, ..., k).

    The noise is ``z @ L.T`` with ``z`` standard normal of shape
    ``(n_sims,) + mean.shape`` drawn in C order and ``L = V sqrt(w)`` the
    symmetric eigen factor of ``cov`` (valid for semi-definite ``cov`` too).
    ``cov`` is one (k, k) covariance, or one per row of a (m, k) ``mean``:
    (m, k, k).  ``scale`` (shape ``mean.shape[:-1]``) multiplies the noise
    of each row.  Every multivariate-normal draw of the package is this one.

    Examples
    --------
    >>> x = mvn_draw(np.zeros((2, 3)), np.eye(3), 4, np.random.default_rng(0))
    >>> x.shape
    (4, 2, 3)
    >>> y = mvn_draw(np.zeros((2, 3)), np.stack([np.eye(3), 4 * np.eye(3)]), 4,
    ...              np.random.default_rng(0))
    >>> bool(np.allclose(y, x * [[1.0], [2.0]]))
    True
    """
    mean = np.asarray(mean, dtype=float)
    cov = np.atleast_2d(np.asarray(cov, dtype=float))
    k = cov.shape[-1]
    if cov.ndim == 3 and (mean.ndim != 2 or cov.shape[0] != mean.shape[0]):
        raise ValueError(f"one covariance per row needs mean (m, k) and cov (m, k, k); got "
                         f"{mean.shape} and {cov.shape}")
    work([n_sims, *mean.shape], "n_sims x rows x values of simulated draws",
         "lower n_sims, or simulate in batches of rows")
    if k == 0:  # nothing to draw (degree 1: no control points)
        return np.broadcast_to(mean, (n_sims,) + mean.shape).copy()
    L = cov_factor(cov)
    z = rng.standard_normal((n_sims,) + mean.shape[:-1] + (k,))
    noise = z @ L.T if cov.ndim == 2 else np.einsum("mab,smb->sma", L, z)
    if scale is not None:
        noise = np.asarray(scale, dtype=float)[..., None] * noise
    return mean + noise


# --------------------------------------------------------------------------
# Frames
# --------------------------------------------------------------------------
def person_draws(exog, levels, n_sims, rng):
    """New-person (and cell) effects of the rows of ``exog``: one (n_sims, m, k) array a level.

    ``levels`` lists ``(columns, cov)`` per grouping level, the person first:
    the level's columns (a nested level's include the person's) and the
    (k, k) covariance of its effects.  Rows that share the values of a
    level's columns (:func:`orientreg._groups.unit_codes`) are one new unit
    and share one ``N(0, cov)`` draw; without those columns every row is its
    own; a missing value is a ValueError.  The rule of both
    ``MixedBezierRegressionResults.simulate`` and ``TrajectoryModel.simulate``.

    Examples
    --------
    >>> import pandas as pd
    >>> ex = pd.DataFrame({"s": ["p", "q", "p"]})
    >>> (u,) = person_draws(ex, [(["s"], np.eye(2))], 5, np.random.default_rng(0))
    >>> u.shape, bool(np.array_equal(u[:, 0], u[:, 2])), bool(np.array_equal(u[:, 0], u[:, 1]))
    ((5, 3, 2), True, False)
    """
    m = len(exog)
    out = []
    for columns, cov in levels:
        unit = unit_codes(exog, columns)
        n_u = int(unit.max()) + 1 if m else 0
        out.append(mvn_draw(np.zeros((n_u, np.shape(cov)[-1])), cov, n_sims, rng)[:, unit])
    return out


def frames_from_durations(durations, fs, what, shape=None):
    """Frame counts ``round(duration * fs) + 1`` (at least 3), validated.

    Parameters
    ----------
    durations : array_like
        Seconds.
    fs : float
        Frames per second.
    what : str
        Named in messages.
    shape : tuple, optional
        The shape ``durations`` must have.

    Returns
    -------
    ndarray of intp, the shape of ``durations``

    Examples
    --------
    >>> frames_from_durations([1.0, 0.5], 10.0, "d")
    array([11,  6])
    """
    d = np.asarray(durations, dtype=float)
    if shape is not None and d.shape != shape:
        raise ValueError(f"{what} must have shape {shape}; got {d.shape}")
    bad = ~np.isfinite(d) | (d <= 0)
    if bad.any():
        raise ValueError(f"{what} gives non-positive or non-finite durations at {first_ids(np.argwhere(bad))}")
    n = np.rint(d * fs).astype(np.intp) + 1
    if (n < 3).any():
        raise ValueError(
            f"{what} gives durations under 1.5 frames at fs={fs}, i.e. trajectories "
            f"of fewer than 3 frames (positions {first_ids(np.argwhere(n < 3))})"
        )
    return n


def unit_quaternions(q, m, name):
    """Unit quaternions (m, 4) from one quaternion or one per row.

    Examples
    --------
    >>> unit_quaternions([0, 0, 0, 2.0], 2, "start")
    array([[0., 0., 0., 1.],
           [0., 0., 0., 1.]])
    """
    q = np.asarray(q, dtype=float)
    if q.shape == (4,):
        q = np.broadcast_to(q, (m, 4))
    elif q.shape != (m, 4):
        raise ValueError(
            f"{name} must be one quaternion (4,) or one per row of exog ({m}, 4) "
            f"[x, y, z, w]; got shape {q.shape}"
        )
    bad = ~np.isfinite(q).all(axis=1)
    if bad.any():
        raise ValueError(f"{name} has NaN or infinite values in rows {first_ids(np.flatnonzero(bad))}")
    norm = np.linalg.norm(q, axis=1, keepdims=True)
    if (norm[:, 0] == 0).any():
        raise ValueError(f"{name} has zero quaternions in rows {first_ids(np.flatnonzero(norm[:, 0] == 0))}")
    return q / norm


# --------------------------------------------------------------------------
# Speed and composition
# --------------------------------------------------------------------------
def beta_alpha(a, b):
    """``alpha(row, t) = I_t(a[row], b[row])``: one Beta profile per trajectory."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return lambda row, t: special.betainc(a[row], b[row], t)


def profile_alpha(grid, alpha):
    """``alpha(row, t)``: one profile on ``grid`` for all, interpolated linearly."""
    grid = np.asarray(grid, dtype=float)
    alpha = np.asarray(alpha, dtype=float)
    return lambda row, t: np.interp(t, grid, alpha)


def clip_alpha(fn, row, t):
    """``fn(row, t)`` clipped to ``[0, 1]``, exactly 0 at ``t <= 0`` and 1 at ``t >= 1``."""
    alpha = np.clip(np.asarray(fn(row, t), dtype=float), 0.0, 1.0)
    return np.where(t <= 0.0, 0.0, np.where(t >= 1.0, 1.0, alpha))


def compose(start, end, alpha, basis, P, row, deviation=None):
    """``q = slerp(start, end, alpha) * expmap(B P (+ deviation))`` per frame.

    Parameters
    ----------
    start, end : ndarray (R, 4)
        Unit quaternions of each trajectory.
    alpha : ndarray (F,)
        Speed profile at each frame.
    basis : ndarray (F, k)
        Interior basis functions at each frame's relative time.
    P : ndarray (R, k, 3)
        Control points of each trajectory.
    row : ndarray (F,)
        The trajectory of each frame.
    deviation : ndarray (F, 3), optional
        Added to the tangent curve.

    Returns
    -------
    ndarray (F, 4)

    Examples
    --------
    >>> q0 = np.array([[0.0, 0, 0, 1]])
    >>> compose(q0, q0, np.zeros(1), np.ones((1, 1)), np.zeros((1, 1, 3)), np.zeros(1, int))
    array([[0., 0., 0., 1.]])
    """
    curve = np.einsum("fm,fmc->fc", basis, P[row])
    if deviation is not None:
        curve = curve + deviation
    return oq.qmul(oq.slerp(start[row], end[row], alpha), oq.expmap(curve))


#: Modelling scales of the speed model: name -> names of the two responses.
SPEED_SCALES = {
    "log": ("log_a", "log_b"),
    "mean_concentration": ("logit_mean", "log_concentration"),
}

# --------------------------------------------------------------------------
# Scales: (a, b) <-> the linear-predictor scale.  One pair of functions, used by
# the speed model's results (orientreg.timing) and by the predictor bundle (and described
# in its JSON).
# --------------------------------------------------------------------------
def speed_to_linear(a, b, scale):
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if scale == "log":
        return np.stack([np.log(a), np.log(b)], axis=-1)
    return np.stack([np.log(a) - np.log(b), np.log(a + b)], axis=-1)


def speed_from_linear(eta, scale):
    """``eta`` (..., 2) on the modelling scale -> ``(a, b)`` each (...)."""
    eta = np.asarray(eta, dtype=float)
    if scale == "log":
        return np.exp(eta[..., 0]), np.exp(eta[..., 1])
    mean = special.expit(eta[..., 0])
    conc = np.exp(eta[..., 1])
    return mean * conc, (1.0 - mean) * conc


def check_speed_scale(scale):
    if scale not in SPEED_SCALES:
        raise ValueError(f"scale must be one of {sorted(SPEED_SCALES)}; got {scale!r}")
    return scale
