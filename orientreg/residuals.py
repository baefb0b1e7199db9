"""Slerp residuals: each trial's deviation from the slerp between its endpoints.

Holds the vectorised pipeline steps 4-7 of Faraway & Choe (2009, section 3.3)
and the :class:`SlerpResiduals` container that carries their result.  The
functions work on ragged storage (all frames concatenated, trial ``k`` in rows
``offsets[k]:offsets[k+1]``) and process every trial at once:

1. :func:`orientreg.quaternion.make_continuous` (step 2, with ``offsets``),
2. :func:`orientreg.speed.speed_profile` (step 3),
3. :func:`slerp_at_speed` (step 4), :func:`slerp_residual` (step 5),
4. :func:`resample` onto the grid (step 6), :func:`tangent_map` (step 7);

:func:`residual_curves` chains steps 2-7.
"""

import numpy as np
import pandas as pd

from orientreg import quaternion as oq
from orientreg.quaternion import _check_offsets
from orientreg.speed import _check_n_points, _interp_ragged, speed_profile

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
    q = oq._quat(quat, "quat", ragged=True)
    off = _check_offsets(offsets, q.shape[0])
    alpha = np.asarray(alpha, dtype=float)
    if alpha.shape != (q.shape[0],):
        raise ValueError(f"alpha must have shape ({q.shape[0]},); got {alpha.shape}")
    lengths = np.diff(off)
    q0, q1 = q[off[:-1]], q[off[1:] - 1]
    q1 = oq._aligned(q0, q1)
    phi = oq._half_angle(q0, q1)  # once per trial
    return oq._slerp_aligned(np.repeat(q0, lengths, axis=0), np.repeat(q1, lengths, axis=0),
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
    r = oq._quat(r, "r", ragged=True)
    off = _check_offsets(offsets, r.shape[0])
    n_points = _check_n_points(n_points)
    g = _interp_ragged(r, off, n_points)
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


#: Trials are processed in blocks of about this many frames: the same
#: vectorised code, with temporaries that stay in cache.
BLOCK_FRAMES = 1 << 15


def _blocks(off, max_frames=BLOCK_FRAMES):
    """Consecutive trial ranges ``(k0, k1)`` of at most ``max_frames`` frames each."""
    n_trials = off.size - 1
    cuts = np.searchsorted(off, np.arange(max_frames, off[-1], max_frames), side="right") - 1
    edges = np.unique(np.concatenate([[0], cuts, [n_trials]]))
    return list(zip(edges[:-1].tolist(), edges[1:].tolist()))


def _continuous_speed(q, off):
    """Sign-continuous quaternions and empirical speed profiles, block by block."""
    qc = np.empty_like(q)
    alpha = np.empty(q.shape[0])
    for k0, k1 in _blocks(off):  # blocks of thousands of trials
        sl = slice(off[k0], off[k1])
        o = off[k0:k1 + 1] - off[k0]
        qc[sl] = oq.make_continuous(q[sl], offsets=o)
        alpha[sl] = speed_profile(qc[sl], o)
    return qc, alpha


def _tangent_curves(q, off, alpha, n_points):
    """Steps 4-7 on sign-continuous ``q`` (validated), block by block."""
    out = np.empty((off.size - 1, n_points, 3))
    for k0, k1 in _blocks(off):  # blocks of thousands of trials
        sl = slice(off[k0], off[k1])
        o = off[k0:k1 + 1] - off[k0]
        qb = q[sl]
        r = slerp_residual(qb, slerp_at_speed(qb, o, alpha[sl]))
        r = oq.make_continuous(r, offsets=o)
        out[k0:k1] = tangent_map(resample(r, o, n_points))
    return out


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
    q = oq._quat(quat, "quat", ragged=True)
    off = _check_offsets(offsets, q.shape[0], min_frames=2)
    n_points = _check_n_points(n_points)
    q, emp = _continuous_speed(q, off)
    if alpha is None:
        alpha = emp
    else:
        alpha = np.asarray(alpha, dtype=float)
        if alpha.shape != (q.shape[0],):
            raise ValueError(f"alpha must have shape ({q.shape[0]},); got {alpha.shape}")
    return _tangent_curves(q, off, alpha, n_points)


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

    def __init__(self, tangent, t=None, trials=None, speed="given", alpha=None):
        tangent = np.array(tangent, dtype=float)
        if tangent.ndim != 3 or tangent.shape[2] != 3:
            raise ValueError(
                f"tangent must have shape (n_trials, n_points, 3); got {tangent.shape}"
            )
        n, m, _ = tangent.shape
        if m < 3:
            raise ValueError(f"n_points must be at least 3; got {m}")
        if not np.all(np.isfinite(tangent)):
            bad = np.flatnonzero(~np.isfinite(tangent).all(axis=(1, 2)))
            raise ValueError(f"tangent curves of trials at positions {bad[:10].tolist()} are not finite")
        t = np.linspace(0.0, 1.0, m) if t is None else np.array(t, dtype=float)
        if t.shape != (m,):
            raise ValueError(f"t must have shape ({m},); got {t.shape}")
        if trials is None:
            trials = pd.DataFrame(index=pd.RangeIndex(n, name="trial"))
        elif not isinstance(trials, pd.DataFrame):
            raise ValueError("trials must be a pandas DataFrame with one row per trial")
        if len(trials) != n:
            raise ValueError(f"trials has {len(trials)} rows for {n} curves")
        if not trials.index.is_unique:
            dup = trials.index[trials.index.duplicated()].unique()
            raise ValueError(f"trial ids (the index of trials) must be unique; repeated: {list(dup[:10])}")
        if alpha is not None:
            alpha = np.array(alpha, dtype=float)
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
        return _positions(self.trials.index, key)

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

    def __repr__(self):
        return (
            f"<SlerpResiduals: {self.n_trials} trials x {self.n_points} points, "
            f"speed={self.speed!r}>"
        )


def _positions(index, key):
    """Row positions selected by a boolean mask or trial ids over ``index``."""
    if isinstance(key, pd.Series) and key.dtype == bool:
        if not key.index.equals(index):
            key = key.reindex(index)
            if key.isna().any():
                raise ValueError("boolean mask does not cover every trial id")
        return np.flatnonzero(key.to_numpy(dtype=bool))
    if isinstance(key, slice):
        return np.arange(len(index))[key]
    arr = np.asarray(key)
    if arr.dtype == bool:
        if arr.shape != (len(index),):
            raise ValueError(
                f"boolean mask must have one entry per trial ({len(index)}); got shape {arr.shape}"
            )
        return np.flatnonzero(arr)
    ids = [key] if arr.ndim == 0 else list(key)
    pos = index.get_indexer(ids)
    if np.any(pos < 0):
        missing = [i for i, p in zip(ids, pos) if p < 0]
        raise ValueError(f"unknown trial ids: {missing[:10]}")
    seen = np.zeros(len(index), dtype=np.intp)
    np.add.at(seen, pos, 1)
    if np.any(seen > 1):
        rep = index[seen > 1].tolist()
        raise ValueError(f"trial ids repeated in the selection: {rep[:10]} "
                         "(trial ids must stay unique; relabel copies to resample)")
    return pos
