"""Slerp residuals: each trial's deviation from the slerp between its endpoints.

Holds the vectorised pipeline steps 4-7 of Faraway & Choe (2009, section 3.3)
and the :class:`SlerpResiduals` container that carries their result.  The
functions work on ragged storage (all frames concatenated, trial ``k`` in rows
``offsets[k]:offsets[k+1]``) and process every trial at once:

1. :func:`orientreg.quaternion.make_continuous` (step 2, with ``offsets``),
2. :func:`orientreg.speed.speed_profile` (step 3),
3. :func:`slerp_at_speed` (step 4), :func:`slerp_residual` (step 5),
4. :func:`resample` onto the grid (step 6), :func:`tangent_map` (step 7);

:func:`residual_curves` chains steps 2-7.  It, and
:meth:`orientreg.TrajectorySet.slerp_residuals`, run the same steps fused, in
blocks of trials (``_tangent_block``): every intermediate of a block stays in
cache and the working memory does not grow with the number of trials (see
the benchmarks page of the documentation).
"""

import numpy as np
import pandas as pd

from orientreg import _quat
from orientreg import quaternion as oq
from orientreg._pipeline import speed_profiles, tangent_curves
from orientreg._ragged import check_offsets, interp_ragged, positions
from orientreg._validation import check_n_points, first_ids, trial_table

__all__ = [
    "SlerpResiduals",
    "slerp_at_speed",
    "slerp_residual",
    "resample",
    "tangent_map",
    "residual_curves",
]


def _rownorm(x):
    return np.sqrt(np.einsum("...i,...i->...", x, x))


def slerp_at_speed(quat, offsets, alpha):
    """The slerp between each trial's first and last orientation, placed at ``alpha``.

    Parameters
    ----------
    quat : array_like, shape (n_frames, 4)
        Unit quaternions of all trials, concatenated.
    offsets : array_like of int, shape (n_trials + 1,)
    alpha : array_like, shape (n_frames,)
        Speed profile: the fraction of the path at every frame.

    Returns
    -------
    ndarray, shape (n_frames, 4)
        ``S_i = slerp(q_0, q_{N-1}, alpha_i)`` per trial; ``S_i`` lies in the
        hemisphere of ``q_0`` (the endpoint ``q_{N-1}`` is sign-aligned first,
        the shortest path).

    Notes
    -----
    Step 4 of section 3.3.  The same formula as
    :func:`orientreg.quaternion.slerp`, with the half angle between the
    endpoints computed once per trial rather than once per frame.

    Examples
    --------
    >>> from orientreg import quaternion as oq
    >>> q = oq.expmap([[0, 0, 0.0], [0, 0, 0.3], [0, 0, 1.0]])
    >>> S = slerp_at_speed(q, [0, 3], [0.0, 0.5, 1.0])
    >>> np.allclose(oq.logmap(S)[:, 2], [0.0, 0.5, 1.0])
    True
    """
    q = _quat.as_quat(quat, "quat", ragged=True)
    off = check_offsets(offsets, q.shape[0])
    alpha = np.asarray(alpha, dtype=float)
    if alpha.shape != (q.shape[0],):
        raise ValueError(f"alpha must have shape ({q.shape[0]},); got {alpha.shape}")
    lengths = np.diff(off)
    q0, q1 = q[off[:-1]], q[off[1:] - 1]
    q1 = _quat.aligned(q0, q1)
    phi = _quat.half_angle(q0, q1)  # once per trial
    return _quat.slerp_aligned(np.repeat(q0, lengths, axis=0), np.repeat(q1, lengths, axis=0),
                             np.repeat(phi, lengths, axis=0), alpha)


def slerp_residual(quat, slerp):
    """Slerp residual ``r_i = S_i^* * q_i``: the rotation from the slerp to the data.

    Parameters
    ----------
    quat : array_like, shape (..., 4)
        Observed unit quaternions ``q_i``.
    slerp : array_like, shape (..., 4)
        The slerp ``S_i`` at the same frames (see :func:`slerp_at_speed`).

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions; the identity wherever the data are on the slerp.

    Notes
    -----
    Step 5 of section 3.3.  For sign-continuous ``q`` and ``S`` starting at the
    same quaternion, ``r`` starts at ``[0, 0, 0, 1]`` and is continuous.

    Examples
    --------
    >>> from orientreg import quaternion as oq
    >>> q = oq.expmap([0.0, 0.2, 0.0])
    >>> slerp_residual(q, q)
    array([0., 0., 0., 1.])
    """
    return oq.qmul(oq.qconj(slerp), quat)


def resample(r, offsets, n_points=50):
    """Resample ragged residual quaternions onto the grid ``u_k = k / (n_points - 1)``.

    Parameters
    ----------
    r : array_like, shape (n_frames, 4)
        Sign-continuous unit quaternions per trial (as from
        :func:`slerp_residual` after :func:`orientreg.quaternion.make_continuous`).
    offsets : array_like of int, shape (n_trials + 1,)
    n_points : int, default 50

    Returns
    -------
    ndarray, shape (n_trials, n_points, 4)

    Notes
    -----
    Step 6 of section 3.3, the paper's "linear interpolation": frame ``i`` of
    a trial of ``N`` frames sits at relative time ``i / (N - 1)``; each grid
    point is the **component-wise linear interpolation** of the two
    neighbouring frames, **then renormalised** to unit length.  (For the
    small steps between frames this differs from slerp between neighbours by
    a term of third order in the step angle.)  A grid point that falls on a
    frame takes that frame exactly.

    Examples
    --------
    >>> from orientreg import quaternion as oq
    >>> r = oq.expmap([[0, 0, 0.0], [0, 0, 0.2], [0, 0, 0.0]])
    >>> g = resample(r, [0, 3], n_points=5)
    >>> np.round(oq.logmap(g)[0, :, 2], 4)
    array([0. , 0.1, 0.2, 0.1, 0. ])
    """
    r = _quat.as_quat(r, "r", ragged=True)
    off = check_offsets(offsets, r.shape[0])
    n_points = check_n_points(n_points)
    g = interp_ragged(r, off, n_points)
    return g / _rownorm(g)[..., None]


def tangent_map(r, pin_ends=True):
    """Map residual curves to the tangent space at the identity (rotation vectors).

    Parameters
    ----------
    r : array_like, shape (..., n_points, 4)
        Residual quaternions on the grid.
    pin_ends : bool, default True
        Set the first and last points exactly to the origin (the residual of
        a slerp through the data's own endpoints is the identity there up to
        rounding).

    Returns
    -------
    ndarray, shape (..., n_points, 3)
        ``Z_k = logmap(r(u_k))`` (step 7 of section 3.3), in radians.

    Examples
    --------
    >>> from orientreg import quaternion as oq
    >>> r = oq.expmap([[0, 0, 0.0], [0.1, 0, 0], [0, 0, 0.0]])
    >>> tangent_map(r)
    array([[0. , 0. , 0. ],
           [0.1, 0. , 0. ],
           [0. , 0. , 0. ]])
    """
    Z = oq.logmap(r)
    if pin_ends:
        Z[..., 0, :] = 0.0
        Z[..., -1, :] = 0.0
    return Z


# Arithmetic in place: numpy elides temporaries only for arrays of 256 kB and
# more, and a block's component arrays are smaller (they stay in cache), so
# the helpers below write into arrays they own.  They do the operations of
# the plain expressions they stand for (``a * b + c * d``, ``t0 - t1 + t2``)
# in the same order, so the results are the same to the bit.


def residual_curves(quat, offsets, alpha=None, n_points=50):
    """Pipeline steps 2-7 for ragged trials: tangent-space slerp residual curves.

    Parameters
    ----------
    quat : array_like, shape (n_frames, 4)
        Unit quaternions of all trials, concatenated (any signs).
    offsets : array_like of int, shape (n_trials + 1,)
    alpha : array_like, shape (n_frames,), optional
        Speed profile used to place the slerp; default the empirical profile
        :func:`orientreg.speed.speed_profile`.  It should be 0 at each trial's
        first frame and 1 at its last.
    n_points : int, default 50

    Returns
    -------
    ndarray, shape (n_trials, n_points, 3)
        ``Z_k = logmap(r(u_k))`` with ``Z_0 = Z_{n-1} = 0``.

    Examples
    --------
    >>> from orientreg import quaternion as oq
    >>> q = oq.expmap([[0, 0, 0.0], [0, 0, 0.5], [0, 0, 1.0]])  # uniform turn
    >>> bool(np.abs(residual_curves(q, [0, 3], n_points=5)).max() < 1e-15)
    True
    """
    q = _quat.as_quat(quat, "quat", ragged=True)
    off = check_offsets(offsets, q.shape[0], min_frames=2)
    n_points = check_n_points(n_points)
    if alpha is None:
        alpha = speed_profiles(q, off)
    else:
        alpha = np.asarray(alpha, dtype=float)
        if alpha.shape != (q.shape[0],):
            raise ValueError(f"alpha must have shape ({q.shape[0]},); got {alpha.shape}")
    return tangent_curves(q, off, [(alpha, None)], n_points)[0]


class SlerpResiduals:
    """Slerp-residual curves in the tangent space, one per trial, on a common grid.

    Parameters
    ----------
    tangent : array_like, shape (n_trials, n_points, 3)
        Rotation vectors of the residual ``logmap(r(u_k))``; the first and
        last points are the origin.
    t : array_like, shape (n_points,), optional
        Relative-time grid; default ``k / (n_points - 1)``.
    trials : pandas.DataFrame, optional
        One row per trial, in the order of ``tangent``; its index holds the
        trial ids.  Default: a range index and no columns.
    speed : str, default "given"
        How the slerp was timed (``"empirical"``, ``"average"``, ``"beta"``,
        ``"given"``).
    alpha : array_like, shape (n_trials, n_points), optional
        Each trial's speed profile resampled onto ``t``.
    copy : bool, default True
        Store copies of ``tangent`` and ``alpha``; with False, float arrays
        are kept as given (no copy of a large result the caller has just
        made and will not modify).

    Attributes
    ----------
    tangent, t, trials, speed, alpha
    n_trials, n_points : int

    Examples
    --------
    >>> sr = SlerpResiduals(np.zeros((2, 5, 3)))
    >>> sr.n_trials, sr.n_points
    (2, 5)
    """

    def __init__(self, tangent, t=None, trials=None, speed="given", alpha=None, copy=True):
        tangent = (np.array if copy else np.asarray)(tangent, dtype=float)  # numpy 1.x: no copy=None
        if tangent.ndim != 3 or tangent.shape[2] != 3:
            raise ValueError(
                f"tangent must have shape (n_trials, n_points, 3); got {tangent.shape}"
            )
        n, m, _ = tangent.shape
        if m < 3:
            raise ValueError(f"n_points must be at least 3; got {m}")
        if not (np.isfinite(tangent.min(initial=0.0)) and np.isfinite(tangent.max(initial=0.0))):
            # (NaN propagates into min and max, infinities are one of them)
            bad = np.flatnonzero(~np.isfinite(tangent).all(axis=(1, 2)))
            raise ValueError(f"tangent curves of trials at positions {first_ids(bad)} are not finite")
        t = np.linspace(0.0, 1.0, m) if t is None else np.array(t, dtype=float)
        if t.shape != (m,):
            raise ValueError(f"t must have shape ({m},); got {t.shape}")
        trials = trial_table(trials, n, count="curves")
        if alpha is not None:
            alpha = (np.array if copy else np.asarray)(alpha, dtype=float)
            if alpha.shape != (n, m):
                raise ValueError(f"alpha must have shape ({n}, {m}); got {alpha.shape}")
        self.tangent = tangent
        self.t = t
        self.trials = trials.copy()
        self.speed = speed
        self.alpha = alpha

    @property
    def n_trials(self):
        """Number of trials (curves)."""
        return self.tangent.shape[0]

    @property
    def n_points(self):
        """Number of grid points per curve."""
        return self.tangent.shape[1]

    def __len__(self):
        return self.n_trials

    def _positions(self, key):
        return positions(self.trials.index, key)

    def select(self, key):
        """A subset of the trials, as a new :class:`SlerpResiduals`.

        Parameters
        ----------
        key : array_like of bool, or trial id(s)
            A boolean mask over the trials (array or Series aligned with
            ``trials``), a list of trial ids (result in that order), or one
            trial id.
            Unknown or repeated ids are an error (trial ids stay unique).

        Returns
        -------
        SlerpResiduals

        Examples
        --------
        >>> sr = SlerpResiduals(np.zeros((3, 5, 3)))
        >>> len(sr.select([True, False, True])), len(sr[[2, 0]]), len(sr[1])
        (2, 2, 1)
        """
        pos = self._positions(key)
        return SlerpResiduals(
            self.tangent[pos],
            t=self.t,
            trials=self.trials.iloc[pos],
            speed=self.speed,
            alpha=None if self.alpha is None else self.alpha[pos],
        )

    __getitem__ = select

    def to_spm1d(self, by=None, drop_ends=False):
        """The curves as spm1d arrays: ``(J, Q, 3)``, responses x nodes x components.

        Parameters
        ----------
        by : str, optional
            Column of ``trials``: one array per level (for spm1d's
            ``hotellings2(YA, YB)`` or ``manova1``).  Default: one array of
            all trials.
        drop_ends : bool, default False
            Leave out the grid points where every curve takes the same value
            (the pinned ends of slerp residuals), where a covariance-based
            statistic is undefined.

        Returns
        -------
        ndarray, shape (J, Q, 3), or dict of level to ndarray
            Copies, in the order of ``trials`` (levels sorted).

        Examples
        --------
        >>> sr = SlerpResiduals(np.ones((4, 5, 3)), trials=pd.DataFrame({"g": list("abab")}))
        >>> {k: v.shape for k, v in sr.to_spm1d(by="g").items()}
        {'a': (2, 5, 3), 'b': (2, 5, 3)}
        >>> Z = np.zeros((4, 5, 3))
        >>> Z[:, 1:-1] = np.arange(4.0)[:, None, None]  # pinned ends
        >>> SlerpResiduals(Z).to_spm1d(drop_ends=True).shape
        (4, 3, 3)
        """
        Y = self.tangent
        if drop_ends:
            Y = Y[:, np.ptp(Y, axis=0).max(axis=1) > 0] if len(Y) > 1 else Y
        if by is None:
            return Y.copy()
        if by not in self.trials.columns:
            raise ValueError(f"by={by!r} is not a column of trials; it has {list(self.trials.columns)}")
        col = self.trials[by]
        if col.isna().any():
            raise ValueError(f"column {by!r} has missing values")
        codes, levels = pd.factorize(col, sort=True)
        return {lev: Y[codes == i].copy() for i, lev in enumerate(levels)}

    def __repr__(self):
        return (
            f"<SlerpResiduals: {self.n_trials} trials x {self.n_points} points, "
            f"speed={self.speed!r}>"
        )

