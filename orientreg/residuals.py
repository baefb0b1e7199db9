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
from orientreg._ragged import blocks, check_offsets
from orientreg._validation import first_ids, integer, trial_table
from orientreg.speed import (
    _check_n_points,
    _grid_index,
    _interp_ragged,
    relative_time,
    speed_profile,
)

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
#: vectorised code, with temporaries that stay in cache (a block's
#: component arrays are 128 kB) and memory that does not grow with the set.
BLOCK_FRAMES = 1 << 14


def _check_chunk_size(chunk_size):
    return None if chunk_size is None else integer(chunk_size, "chunk_size", 1, why=" (trials per block) or None")


def _speed_profiles(q, off, chunk_size=None):
    """Empirical speed profiles of validated trials in any signs, block by block.

    :func:`orientreg.speed.speed_profile` aligns the signs of each pair of
    successive frames before measuring the step, which is what making the
    trajectory continuous first (step 2) does for that pair: no continuous
    copy of ``q`` is needed.
    """
    alpha = np.empty(q.shape[0])
    for k0, k1 in blocks(off, BLOCK_FRAMES, chunk_size):  # blocks of thousands of trials
        sl = slice(off[k0], off[k1])
        alpha[sl] = speed_profile(q[sl], off[k0:k1 + 1] - off[k0])
    return alpha


def _grid_profiles(alpha, off, n_points, chunk_size=None):
    """Per-frame values (speed profiles) resampled onto the grid, block by block.

    :func:`orientreg.speed._interp_ragged` on one block of trials at a time,
    into one ``(n_trials, n_points)`` result: the same numbers, with a
    block's temporaries instead of whole-set ones (which, at 100k trials,
    cost a first touch of fresh memory on every run).
    """
    out = np.empty((off.size - 1, n_points))
    for k0, k1 in blocks(off, BLOCK_FRAMES, chunk_size):
        sl = slice(off[k0], off[k1])
        out[k0:k1] = _interp_ragged(alpha[sl], off[k0:k1 + 1] - off[k0], n_points)
    return out


def _tangent_block(q, o, alphas, n_points, outs):
    """Steps 4-7 for one block of trials: ``q`` (F, 4) in any signs -> (B, n_points, 3).

    One pass over the block's frames, component by component, for every
    speed in ``alphas`` (per-frame speed profiles of the block) at once:
    what does not depend on the speed (the components, the endpoints, the
    grid positions) is computed once.  For each speed: slerp weights
    ``sin((1 - alpha) phi) / sin(phi)`` and ``sin(alpha phi) / sin(phi)``
    (``phi`` half the angle between the sign-aligned endpoints; equal
    endpoints give ``S = q_0``), ``S = w1 q_0 + w2 q_{N-1}``, ``r = S^* q``;
    at each grid point the two neighbouring frames of ``r`` are sign-aligned
    (what making ``r`` continuous does for them), interpolated linearly and
    mapped by the log map, which needs no renormalisation (it does not see
    the norm) and no sign (it does not see that either).  The same values as
    :func:`slerp_at_speed`, :func:`slerp_residual`, :func:`resample` and
    :func:`tangent_map` in turn, to rounding.  Writes the curves of
    ``alphas[k]`` into ``outs[k]`` (B, n_points, 3).
    """
    Q = np.ascontiguousarray(q.T)  # (4, F): contiguous components
    lengths = np.diff(o)
    q0 = Q[:, o[:-1]]
    q1 = Q[:, o[1:] - 1]
    q1 = q1 * np.where((q0 * q1).sum(axis=0) < 0, -1.0, 1.0)
    phi = 2.0 * np.arctan2(np.sqrt(((q0 - q1) ** 2).sum(axis=0)),
                           np.sqrt(((q0 + q1) ** 2).sum(axis=0)))
    # sin(x phi) / sin(phi) keeps full precision down to tiny phi (below the
    # floor it is the linear weight x); equal endpoints give the constant path
    still = phi == 0
    phi = np.maximum(phi, 1e-150)
    inv = np.repeat(1.0 / np.sin(phi), lengths)
    phi = np.repeat(phi, lengths)
    still = np.repeat(still, lengths) if still.any() else None
    q0 = [np.repeat(c, lengths) for c in q0]
    q1 = [np.repeat(c, lengths) for c in q1]
    lo, f = _grid_index(o, n_points)
    grid = (lo, lo + 1, f, 1.0 - f, -f)  # shared by the speeds
    for alpha, out in zip(alphas, outs):
        w2 = alpha * phi
        w1 = phi - w2
        np.sin(w1, out=w1)
        np.sin(w2, out=w2)
        w1 *= inv
        w2 *= inv
        if still is not None:
            w1[still] = 1.0
            w2[still] = 0.0
        S = [_fma(w1, a, w2, b) for a, b in zip(q0, q1)]
        _log_on_grid(_conj_mul(S, Q, tmp=w1), grid, out)  # w1 is free: scratch


# Arithmetic in place: numpy elides temporaries only for arrays of 256 kB and
# more, and a block's component arrays are smaller (they stay in cache), so
# the helpers below write into arrays they own.  They do the operations of
# the plain expressions they stand for (``a * b + c * d``, ``t0 - t1 + t2``)
# in the same order, so the results are the same to the bit.


def _fma(a, b, c, d):
    """``a * b + c * d``."""
    out = a * b
    out += c * d
    return out


def _chain(terms, tmp):
    """``t0 +- t1 +- ...`` for ``terms`` = [(sign, x, y), ...] of products ``x * y``."""
    (_, x, y), *rest = terms
    out = x * y
    for sign, x, y in rest:
        np.multiply(x, y, out=tmp)
        if sign > 0:
            out += tmp
        else:
            out -= tmp
    return out


def _conj_mul(S, Q, tmp):
    """``conj(S) * q`` by components (lists or arrays of x, y, z, w); ``tmp`` is scratch."""
    sx, sy, sz, sw = S
    qx, qy, qz, qw = Q
    return (_chain([(1, sz, qy), (-1, sy, qz), (1, sw, qx), (-1, qw, sx)], tmp),  # x
            _chain([(1, sx, qz), (-1, sz, qx), (1, sw, qy), (-1, qw, sy)], tmp),  # y
            _chain([(1, sy, qx), (-1, sx, qy), (1, sw, qz), (-1, qw, sz)], tmp),  # z
            _chain([(1, sw, qw), (1, sx, qx), (1, sy, qy), (1, sz, qz)], tmp))  # w


def _log_on_grid(r, grid, out):
    """Frames ``r`` (components) interpolated onto the grid and log-mapped into ``out``.

    ``grid`` is ``(lo, hi, f, 1 - f, -f)``: the neighbouring frames of every
    grid point and the fraction of the way from ``lo`` to ``hi``.

    The two frames are sign-aligned first; the log map is that of
    :func:`orientreg.quaternion.logmap` (``w >= 0`` representative), and the
    first and last grid points are pinned to the origin.
    """
    lo, hi, f, f0, nf = grid
    a = [c[lo] for c in r]
    b = [c[hi] for c in r]
    tmp = np.empty_like(f)
    dot = _chain([(1, a[0], b[0]), (1, a[1], b[1]), (1, a[2], b[2]), (1, a[3], b[3])], tmp)
    fs = np.where(dot < 0, nf, f)
    gx, gy, gz, gw = (_fma(f0, x, fs, y) for x, y in zip(a, b))
    s = _chain([(1, gx, gx), (1, gy, gy), (1, gz, gz)], tmp)
    np.sqrt(s, out=s)
    sg = np.where(gw < 0, -1.0, 1.0)
    wa = gw * sg
    with np.errstate(divide="ignore", invalid="ignore"):
        factor = np.arctan2(s, wa)
        factor /= s
        factor *= 2.0
    small = np.flatnonzero(s < 1e-6 * wa)  # near the identity (the pinned ends at least)
    if small.size:
        ws = wa.ravel()[small]
        x2 = (s.ravel()[small] / ws) ** 2
        factor.ravel()[small] = 2.0 / ws * (1.0 - x2 / 3.0)
    factor *= sg
    if not np.all(gw):  # w = 0 exactly (half turns): first non-zero of x, y, z positive
        first = np.where(gx != 0, gx, np.where(gy != 0, gy, gz))
        factor = np.where((gw == 0) & (first < 0), -factor, factor)
    np.multiply(gx, factor, out=out[..., 0])
    np.multiply(gy, factor, out=out[..., 1])
    np.multiply(gz, factor, out=out[..., 2])
    out[:, 0] = 0.0
    out[:, -1] = 0.0


def _tangent_curves(q, off, speeds, n_points, chunk_size=None):
    """Steps 4-7 for validated trials in any signs, block by block, at several speeds.

    ``speeds`` is a list of ``(alpha, profile)`` pairs, one of each None:
    ``alpha`` (n_frames,) places the slerp frame by frame; ``profile``
    (n_points,) is a speed profile on the grid (the average profile),
    interpolated to each block's frames as the block is processed.  Every
    speed is done in the same pass over the frames.  Returns the list of
    curves (n_trials, n_points, 3), one per speed.
    """
    n_trials = off.size - 1
    outs = [np.empty((n_trials, n_points, 3)) for _ in speeds]
    grid = np.linspace(0.0, 1.0, n_points)
    for k0, k1 in blocks(off, BLOCK_FRAMES, chunk_size):  # blocks of thousands of trials
        sl = slice(off[k0], off[k1])
        o = off[k0:k1 + 1] - off[k0]
        t = None
        alphas = []
        for alpha, profile in speeds:
            if alpha is None:
                t = relative_time(o) if t is None else t
                alphas.append(np.interp(t, grid, profile))
            else:
                alphas.append(alpha[sl])
        _tangent_block(q[sl], o, alphas, n_points, [out[k0:k1] for out in outs])
    return outs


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
    n_points = _check_n_points(n_points)
    if alpha is None:
        alpha = _speed_profiles(q, off)
    else:
        alpha = np.asarray(alpha, dtype=float)
        if alpha.shape != (q.shape[0],):
            raise ValueError(f"alpha must have shape ({q.shape[0]},); got {alpha.shape}")
    return _tangent_curves(q, off, [(alpha, None)], n_points)[0]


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
        raise ValueError(f"unknown trial ids: {first_ids(missing)}")
    seen = np.zeros(len(index), dtype=np.intp)
    np.add.at(seen, pos, 1)
    if np.any(seen > 1):
        rep = index[seen > 1].tolist()
        raise ValueError(f"trial ids repeated in the selection: {first_ids(rep)} "
                         "(trial ids must stay unique; relabel copies to resample)")
    return pos
