"""Runs of missing frames (gaps), per column.

:func:`find_gaps` is public as :func:`orientreg.io.find_gaps`; it lives here,
below both :mod:`orientreg.io` and ``orientreg._c3d_rotations`` (which
``io`` imports), so that neither imports the other's caller.

Internal to orientreg; signatures may change.
"""

import numpy as np
import pandas as pd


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
    pad = np.zeros((1, m.shape[1]), dtype=np.int8)
    d = np.diff(np.concatenate([pad, m.astype(np.int8), pad]), axis=0)
    # transpose so that nonzero orders by column, then frame
    cs, start = np.nonzero(d.T == 1)
    _, stop = np.nonzero(d.T == -1)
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
