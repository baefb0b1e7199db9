"""Argument checks shared by every module (in the spirit of statsmodels'
``tools/validation/validation.py``): integers and the short lists of ids that
error messages name.

Internal to orientreg; signatures may change.
"""

import numpy as np

#: How many ids (trials, rows, frames) an error message lists at most.
N_IDS = 10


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
