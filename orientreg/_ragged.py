"""Ragged storage: many trials of different lengths in one array.

Frames of all trials are concatenated, trial ``k`` in rows
``offsets[k]:offsets[k + 1]``; the long table has the columns ``trial``,
``time`` and the quaternion columns :data:`QUAT_COLUMNS`.  The offset helpers
every module on ragged storage uses live here, with what is done to curves
once they are on the common grid: their interpolation onto it
(:func:`interp_ragged`), from it (:func:`interp_curves`) and their distance
(:func:`curve_distance`).

Internal to orientreg; signatures may change.
"""

import numpy as np
import pandas as pd

from orientreg._validation import first_ids

#: The default quaternion columns of a long trajectory table (scalar last).
QUAT_COLUMNS = ("qx", "qy", "qz", "qw")


def check_offsets(offsets, n_frames, min_frames=2):
    """Validate ragged offsets (trial ``k`` in rows ``offsets[k]:offsets[k+1]``).

    The one check used by every module on ragged storage.  Returns the
    offsets as an intp array; ``min_frames`` is the fewest frames a trial may
    have (0 allows empty trials).

    Examples
    --------
    >>> check_offsets([0, 3, 5], 5).tolist()
    [0, 3, 5]
    """
    off = np.asarray(offsets)
    if off.ndim != 1 or off.size < 1 or not np.issubdtype(off.dtype, np.integer):
        raise ValueError("offsets must be a one-dimensional integer array (n_trials + 1,)")
    off = off.astype(np.intp)
    if off[0] != 0 or off[-1] != n_frames:
        raise ValueError(
            f"offsets must start at 0 and end at the number of frames ({n_frames}); "
            f"got {off[0]} .. {off[-1]}"
        )
    lengths = np.diff(off)
    if np.any(lengths < 0):
        raise ValueError("offsets must be non-decreasing")
    short = np.flatnonzero(lengths < min_frames)
    if short.size:
        raise ValueError(
            f"trials at positions {first_ids(short)} have fewer than {min_frames} frames"
        )
    return off


def offsets_from_counts(counts):
    """Offsets (R + 1,) of trials with ``counts`` frames each.

    Examples
    --------
    >>> offsets_from_counts([2, 3]).tolist()
    [0, 2, 5]
    """
    return np.concatenate([[0], np.cumsum(counts)]).astype(np.intp)


def take(off, pos):
    """Offsets and frame rows of the trials at positions ``pos``.

    Examples
    --------
    >>> new_off, rows = take(np.array([0, 2, 5, 6]), [2, 0])
    >>> new_off.tolist(), rows.tolist()
    ([0, 1, 3], [5, 0, 1])
    """
    n = np.diff(off)[pos]
    new_off = offsets_from_counts(n)
    rows = np.repeat(off[pos] - new_off[:-1], n) + np.arange(new_off[-1])
    return new_off, rows


def blocks(off, max_frames, chunk_size=None):
    """Consecutive trial ranges ``(k0, k1)``.

    Blocks of ``chunk_size`` trials when given, else of at most
    ``max_frames`` frames each (at least one trial per block).

    Examples
    --------
    >>> blocks(np.array([0, 4, 8, 12]), 8)
    [(0, 2), (2, 3)]
    """
    n_trials = off.size - 1
    if chunk_size is not None:
        edges = np.unique(np.r_[np.arange(0, n_trials, chunk_size), n_trials])
    else:
        cuts = np.searchsorted(off, np.arange(max_frames, off[-1], max_frames), side="right") - 1
        edges = np.unique(np.concatenate([[0], cuts, [n_trials]]))
    return list(zip(edges[:-1].tolist(), edges[1:].tolist()))


def layout(n_frames):
    """Ragged frame layout of trajectories of ``n_frames[r]`` frames each.

    Returns
    -------
    row : ndarray (F,)
        The trajectory of each frame.
    i : ndarray (F,)
        The frame's position within its trajectory (clock time ``i / fs``).
    t : ndarray (F,)
        Relative time ``i / (N - 1)``.
    offsets : ndarray (R + 1,)

    Examples
    --------
    >>> row, i, t, off = layout([2, 3])
    >>> row.tolist(), t.tolist(), off.tolist()
    ([0, 0, 1, 1, 1], [0.0, 1.0, 0.0, 0.5, 1.0], [0, 2, 5])
    """
    n_frames = np.asarray(n_frames, dtype=np.intp)
    offsets = offsets_from_counts(n_frames)
    row = np.repeat(np.arange(len(n_frames)), n_frames)
    i = np.arange(offsets[-1]) - offsets[row]
    t = i / (n_frames[row] - 1.0)
    return row, i, t, offsets


def grid_index(off, n_points):
    """Lower neighbouring frame and fraction of every grid point, both (n_trials, n_points).

    Grid point ``k`` of a trial of ``N`` frames sits at frame position
    ``k (N - 1) / (n_points - 1)``; integer arithmetic, so a grid point that
    falls on a frame takes that frame exactly.
    """
    lengths = np.diff(off)
    num = np.arange(n_points)[None, :] * (lengths[:, None] - 1)
    j = np.minimum(num // (n_points - 1), lengths[:, None] - 2)
    f = (num - j * (n_points - 1)) / (n_points - 1)
    return off[:-1, None] + j, f


def interp_ragged(values, off, n_points):
    """Linear interpolation of ragged per-frame values onto the grid ``k/(n-1)``.

    ``values`` has shape (n_frames, ...); the result (n_trials, n_points, ...).
    A grid point that falls on a frame takes that frame's value exactly
    (see :func:`grid_index`).
    """
    values = np.asarray(values, dtype=float)
    gi, f = grid_index(off, n_points)
    lo, hi = values[gi], values[gi + 1]
    f = f.reshape(f.shape + (1,) * (values.ndim - 1))
    return lo + f * (hi - lo) if values.ndim == 1 else (1.0 - f) * lo + f * hi


def interp_curves(curves, grid, t, rows=None):
    """Curves on ``grid`` linearly interpolated at times ``t``: the one grid interpolation.

    ``curves`` (R, n_grid, ...) are sampled on the increasing ``grid``; times
    outside it take the end values.  Without ``rows`` every curve is taken
    at every time: (R, len(t), ...); with ``rows`` (F,), curve ``rows[f]`` at
    ``t[f]`` (the frames of ragged trajectories): (F, ...).

    Examples
    --------
    >>> c = np.array([[[0.0], [1.0], [4.0]]])          # one curve on the grid 0, 0.5, 1
    >>> interp_curves(c, [0.0, 0.5, 1.0], [0.25, 0.75])[0, :, 0]
    array([0.5, 2.5])
    >>> interp_curves(c, [0.0, 0.5, 1.0], [1.0, 0.5], rows=[0, 0])[:, 0]
    array([4., 1.])
    """
    grid = np.asarray(grid, dtype=float)
    t = np.asarray(t, dtype=float)
    curves = np.asarray(curves, dtype=float)
    idx = np.clip(np.searchsorted(grid, t, side="right"), 1, len(grid) - 1)
    w = np.clip((t - grid[idx - 1]) / (grid[idx] - grid[idx - 1]), 0.0, 1.0)
    tail = (1,) * (curves.ndim - 2)
    if rows is None:
        w = w.reshape((1,) + w.shape + tail)
        return (1.0 - w) * curves[:, idx - 1] + w * curves[:, idx]
    w = w.reshape(w.shape + tail)
    return (1.0 - w) * curves[rows, idx - 1] + w * curves[rows, idx]


def positions(index, key):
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


def curve_distance(a, b=None):
    """Maximum over the grid of the distance between curves.

    Parameters
    ----------
    a : array_like, shape (..., n_points, 3)
        Curves in the tangent space.
    b : array_like, shape (..., n_points, 3), optional
        Curves to compare with, broadcast against ``a``; default the origin
        (the slerp itself).

    Returns
    -------
    ndarray, shape (...)
        ``dist(a, b) = max_k |a_k - b_k|``, in radians of rotation.

    Notes
    -----
    Faraway & Choe (2009, section 4) judge every model by the median over
    curves of this distance; :mod:`orientreg.diagnostics` (which re-exports
    it, as :mod:`orientreg.bezier` does) builds the paper's Table 1 from it.

    Examples
    --------
    >>> a = np.zeros((5, 3)); a[2] = [0.3, 0.4, 0.0]
    >>> float(curve_distance(a))
    0.5
    >>> curve_distance(np.stack([a, 2 * a]), a)
    array([0. , 0.5])
    """
    a = np.asarray(a, dtype=float)
    diff = a if b is None else a - np.asarray(b, dtype=float)
    if diff.ndim < 2 or diff.shape[-1] != 3:
        raise ValueError(f"curves must have shape (..., n_points, 3); got {diff.shape}")
    out = np.sqrt(np.einsum("...kc,...kc->...k", diff, diff).max(axis=-1))
    return out[()] if out.ndim == 0 else out
