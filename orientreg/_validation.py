"""Argument checks shared by every module (in the spirit of statsmodels'
``tools/validation/validation.py``): integers, probabilities, the work bound
and the short lists of ids that error messages name.

Internal to orientreg; signatures may change.
"""

import numbers

import numpy as np

#: How many ids (trials, rows, frames) an error message lists at most.
N_IDS = 10

#: The work bound: the most numbers one array built for a call may hold
#: (2**28 float64 values, 2 GiB).  Every count a user or a file sets --
#: ``n_sims``, ``n_frames``, ``n_points``, ``n_perm``, the rows and columns of
#: a ``.sto`` file -- is checked against it (:func:`work`) before anything is
#: allocated, so a careless or hostile count is a ValueError, not a
#: MemoryError after minutes.  Work that needs more goes in batches.
MAX_VALUES = 2**28


def integer(value, name, low, high=None, *, why=""):
    """``int(value)`` if it is an integer (not a bool) in ``[low, high]``, else a ValueError.

    The package's one check of integer arguments (degrees, knots, frame,
    point and simulation counts, folds, chunk sizes); ``why`` is appended to
    the message.

    Examples
    --------
    >>> integer(np.int64(3), "degree", 1)
    3
    >>> integer(True, "n_sims", 1)
    Traceback (most recent call last):
    ...
    ValueError: n_sims must be an integer >= 1; got True
    >>> integer(7, "k", 2, 5, why=" (folds)")
    Traceback (most recent call last):
    ...
    ValueError: k must be an integer >= 2 and <= 5 (folds); got 7
    """
    if (isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low
            or (high is not None and value > high)):
        bound = f">= {low}" if high is None else f">= {low} and <= {high}"
        raise ValueError(f"{name} must be an integer {bound}{why}; got {value!r}")
    return int(value)


def work(counts, what, advice="ask for less, or work in batches"):
    """The product of ``counts`` (the sizes of one array), or a ValueError past :data:`MAX_VALUES`.

    Parameters
    ----------
    counts : sequence of int
        The array's dimensions (integers already checked).
    what : str
        The array, for the message: ``"n_sims x rows x n_points x 3 band draws"``.
    advice : str
        What to do instead.

    Examples
    --------
    >>> work([2000, 4, 50, 3], "n_sims x rows x n_points x 3 draws")
    1200000
    >>> work([10**9, 1, 50, 3], "n_sims x rows x n_points x 3 draws")
    Traceback (most recent call last):
    ...
    ValueError: 1.5e+11 n_sims x rows x n_points x 3 draws (1.1e+03 GiB) exceed the work bound of 268435456 numbers (orientreg._validation.MAX_VALUES); ask for less, or work in batches
    """
    n = 1
    for c in counts:
        n *= int(c)  # Python integers: no overflow
    if n > MAX_VALUES:
        raise ValueError(
            f"{n:.2g} {what} ({n * 8 / 2**30:.2g} GiB) exceed the work bound of {MAX_VALUES} "
            f"numbers (orientreg._validation.MAX_VALUES); {advice}"
        )
    return n


def probability(value, name, *, closed=False):
    """``float(value)`` if it is a real number in ``(0, 1)`` (``[0, 1]`` if ``closed``).

    Any real type is accepted (``np.float32(0.05)``, ``np.float64``, a
    ``Fraction``); booleans, strings, NaN and arrays are refused.

    Examples
    --------
    >>> probability(np.float32(0.05), "alpha")
    0.05000000074505806
    >>> probability(1, "level")
    Traceback (most recent call last):
    ...
    ValueError: level must be a number in (0, 1); got 1
    """
    ok = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
    v = float(value) if ok else np.nan
    if not (0.0 <= v <= 1.0 if closed else 0.0 < v < 1.0):
        interval = "[0, 1]" if closed else "(0, 1)"
        raise ValueError(f"{name} must be a number in {interval}; got {value!r}")
    return v


def first_ids(values, n=N_IDS):
    """The first ``n`` items of ``values`` as a plain list, for messages.

    Examples
    --------
    >>> first_ids(np.arange(20))
    [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
    >>> first_ids(["a", "b"])
    ['a', 'b']
    """
    head = values[:n]
    return head.tolist() if hasattr(head, "tolist") else list(head)


def trial_table(trials, n, unit="trial", count="trials", name="trial", unique=True):
    """The trial table of ``n`` trials, checked (not copied); a default one for None.

    The one check of a trial table handed to a container (a DataFrame, one
    row per trial in array order, unique ids): :class:`~orientreg.TrajectorySet`,
    :class:`~orientreg.SlerpResiduals`, :class:`~orientreg.BezierCurves`.

    Parameters
    ----------
    trials : pandas.DataFrame or None
    n : int
        Rows it must have.
    unit, count : str
        How messages name a row and the things counted (``"curve"``,
        ``"curves"``).
    name : str
        Index name of the default table.
    unique : bool
        Whether the index must be unique.

    Examples
    --------
    >>> import pandas as pd
    >>> trial_table(None, 2).index
    RangeIndex(start=0, stop=2, step=1, name='trial')
    >>> trial_table(pd.DataFrame(index=["a", "a"]), 2)
    Traceback (most recent call last):
    ...
    ValueError: trial ids must be unique; repeated: ['a'] (the index of trials)
    """
    import pandas as pd

    if trials is None:
        return pd.DataFrame(index=pd.RangeIndex(n, name=name))
    if not isinstance(trials, pd.DataFrame):
        raise ValueError(f"trials must be a pandas DataFrame with one row per {unit}")
    if len(trials) != n:
        raise ValueError(f"trials has {len(trials)} rows for {n} {count}")
    if unique and not trials.index.is_unique:
        dup = trials.index[trials.index.duplicated()].unique()
        raise ValueError(f"trial ids must be unique; repeated: {first_ids(dup)} (the index of trials)")
    return trials


def align_trials(trials, ids, trial):
    """The per-trial table keyed and ordered like ``ids`` (a pandas Index of trial ids)."""
    import pandas as pd

    if not isinstance(trials, pd.DataFrame):
        raise ValueError("trials must be a pandas DataFrame keyed by trial id")
    table = trials.set_index(trial) if trial in trials.columns else trials.copy()
    table.index.name = trial
    if not table.index.is_unique:
        dup = table.index[table.index.duplicated()].unique()
        raise ValueError(f"trials table repeats trial ids {first_ids(dup)}")
    if table.index.equals(ids):  # the same ids in the same order: nothing to look up
        table.index = ids
        return table
    in_frame = table.index.isin(ids)
    in_table = ids.isin(table.index)
    if not in_table.all() or not in_frame.all():
        parts = []
        if not in_table.all():
            parts.append(f"trials missing from the trials table: {first_ids(ids[~in_table])}")
        if not in_frame.all():
            parts.append(f"trials with no frames: {first_ids(table.index[~in_frame])}")
        raise ValueError("; ".join(parts))
    out = table if table.index.equals(ids) else table.loc[ids]  # table is our own copy
    out.index = ids
    return out


def check_n_points(n_points):
    """``n_points`` of a grid of curves: an integer, at least 3."""
    return integer(n_points, "n_points", 3)


def check_chunk_size(chunk_size):
    """Trials per block of the residual passes: a positive integer, or None (all at once)."""
    return None if chunk_size is None else integer(chunk_size, "chunk_size", 1,
                                                   why=" (trials per block) or None")


def check_level(level):
    """A band's or interval's coverage level: :func:`probability` in (0, 1)."""
    return probability(level, "level")


def choice(value, name, options):
    """``value`` if it is one of ``options``, else a ValueError naming them.

    As statsmodels' ``string_like(..., options=)``.

    Examples
    --------
    >>> choice("pointwise", "kind", BAND_KINDS)
    'pointwise'
    >>> choice("both", "kind", BAND_KINDS)
    Traceback (most recent call last):
    ...
    ValueError: kind must be 'pointwise' or 'simultaneous'; got 'both'
    """
    if value not in options:
        if len(options) == 2:
            allowed = f"{options[0]!r} or {options[1]!r}"
        else:
            allowed = f"one of {list(options)}"
        raise ValueError(f"{name} must be {allowed}; got {value!r}")
    return value


#: The kinds of prediction band.
BAND_KINDS = ("pointwise", "simultaneous")


#: Names accepted by ``basis=``.
BASES = ("bezier", "bspline")

#: Interior knots used by ``basis="bspline"`` when ``n_knots`` is not given.
DEFAULT_N_KNOTS = 1


def check_basis(basis, n_knots):
    """Validate ``basis`` and ``n_knots``; return them (``n_knots`` 0 for Bezier).

    The one check of :mod:`orientreg.bezier` and :mod:`orientreg.model`;
    ``n_knots=None`` with ``basis="bspline"`` is :data:`DEFAULT_N_KNOTS`.

    Examples
    --------
    >>> check_basis("bspline", None)
    ('bspline', 1)
    >>> check_basis("bezier", 2)
    Traceback (most recent call last):
    ...
    ValueError: n_knots applies to basis='bspline' only; got n_knots=2 with basis='bezier'
    """
    if basis not in BASES:
        raise ValueError(f"basis must be one of {BASES}; got {basis!r}")
    if basis == "bezier":
        if n_knots not in (None, 0):
            raise ValueError(
                f"n_knots applies to basis='bspline' only; got n_knots={n_knots!r} "
                "with basis='bezier'"
            )
        return basis, 0
    if n_knots is None:
        return basis, DEFAULT_N_KNOTS
    return basis, integer(n_knots, "n_knots", 0)
