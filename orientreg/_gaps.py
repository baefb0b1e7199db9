"""Runs of True values: gaps of missing frames per column, and the one run kernel.

:func:`runs` finds the runs of True along the last axis (the gaps here, the
clusters above a threshold and the times a band excludes zero in
:mod:`orientreg.curvetest` and :mod:`orientreg.contrast`).
:func:`find_gaps` is public as :func:`orientreg.io.find_gaps`; it lives here,
below both :mod:`orientreg.io` and ``orientreg._c3d_rotations`` (which
``io`` imports), so that neither imports the other's caller.

Internal to orientreg; signatures may change.
"""

import numpy as np
import pandas as pd


def runs(mask):
    """Where the runs of True start and end along the last axis of ``mask``.

    Returns
    -------
    starts, ends : tuple of ndarray
        ``np.nonzero`` of the runs' first positions and of their ends (one
        past the last True), ordered by the leading indices, then position.

    Examples
    --------
    >>> (s,), (e,) = runs([True, True, False, True])
    >>> s.tolist(), e.tolist()
    ([0, 3], [2, 4])
    >>> (r, s), (_, e) = runs([[False, True], [True, False]])
    >>> r.tolist(), s.tolist(), e.tolist()
    ([0, 1], [1, 0], [2, 1])
    """
    a = np.asarray(mask, dtype=np.int8)
    pad = np.zeros(a.shape[:-1] + (1,), dtype=np.int8)
    d = np.diff(np.concatenate([pad, a, pad], axis=-1), axis=-1)
    return np.nonzero(d == 1), np.nonzero(d == -1)


def find_gaps(missing):
    """Runs of consecutive missing frames, per column.

    Parameters
    ----------
    missing : array_like of bool, shape (n_frames,) or (n_frames, n_columns)
        True where a value is missing.

    Returns
    -------
    pandas.DataFrame
        One row per gap, ordered by column then start: ``column`` (index
        into the columns; 0 for 1-d input), ``start`` and ``stop`` (first and
        last missing frame, inclusive, as positions along axis 0),
        ``length`` (frames), ``interior`` (False when the gap touches the
        first or last frame).

    Examples
    --------
    >>> find_gaps([False, True, True, False, False, True])
       column  start  stop  length  interior
    0       0      1     2       2      True
    1       0      5     5       1     False
    """
    m = np.asarray(missing, dtype=bool)
    if m.ndim == 1:
        m = m[:, None]
    if m.ndim != 2:
        raise ValueError(f"missing must be 1-d or 2-d; got shape {m.shape}")
    n = m.shape[0]
    (cs, start), (_, stop) = runs(m.T)  # ordered by column, then frame
    stop = stop - 1
    return pd.DataFrame(
        {
            "column": cs.astype(np.intp),
            "start": start.astype(np.intp),
            "stop": stop.astype(np.intp),
            "length": (stop - start + 1).astype(np.intp),
            "interior": (start > 0) & (stop < n - 1),
        }
    )
