"""Groupings of trials: the one parser of ``groups=``, fold and person labels.

Private.  Three kinds of argument name the groups of a trial table, and each
is parsed here once:

- a **grouping term** (``groups=`` of the mixed model, of the curve tests, of
  the joint covariances and of dask's ``fit_mixed``; the person levels of a
  saved model): a column (``"subject"``) or an interaction of columns
  (``"subject:task"``, the cells of a person), one term or a list of two
  nested terms, the person first (:func:`terms`, :func:`term_columns`,
  :func:`grouping`);
- a **label key** (``subject=``, ``task=`` and ``cv=`` of the error table and
  the coverage study): a column name or one label per trial
  (:func:`level_codes`);
- a **cluster key** (``groups=`` of cluster-robust errors): one or two
  columns or label arrays (:func:`cluster_codes`);
- the **people of new rows** (``simulate`` of the mixed results and of a saved
  model): the rows' values of a level's columns, or every row its own new
  person when ``exog`` lacks them (:func:`unit_codes`).

Codes are ``0..G-1`` over the sorted levels; a missing value is a one-line
ValueError naming the column and the rows, never a group of its own.
"""

import numpy as np
import pandas as pd

from orientreg._validation import first_ids

__all__ = ["TooManyTerms", "terms", "term_columns", "lacking", "missing_rows", "row_codes",
           "grouping", "Grouping", "level_codes", "cluster_codes", "nested_columns", "unit_codes"]

#: The most nested grouping terms a ``groups=`` argument may give.
MAX_TERMS = 2

_EXAMPLE = "such as 'subject', or a nested list of two grouping terms such as ['subject', 'subject:task']"


class TooManyTerms(NotImplementedError, ValueError):
    """More nested grouping terms than :data:`MAX_TERMS`: not implemented (for the
    mixed model), a bad argument (for the curve tests); either ``except`` catches it."""


def terms(groups):
    """The grouping terms of a ``groups=`` argument: a list of one or two strings.

    Examples
    --------
    >>> terms("subject"), terms(("subject", "subject:task"))
    (['subject'], ['subject', 'subject:task'])
    >>> terms([])
    Traceback (most recent call last):
    ...
    ValueError: groups must name at least one grouping term (a column of data.trials such as 'subject', or a nested list of two grouping terms such as ['subject', 'subject:task']); got []
    """
    glist = [groups] if isinstance(groups, str) else groups
    if isinstance(glist, (np.ndarray, pd.Index)):
        glist = glist.tolist()
    if not isinstance(glist, (list, tuple)) or not all(isinstance(g, str) for g in glist):
        raise ValueError(f"groups must name a column of data.trials {_EXAMPLE}; got {groups!r}")
    if len(glist) == 0:
        raise ValueError(f"groups must name at least one grouping term (a column of data.trials "
                         f"{_EXAMPLE}); got {groups!r}")
    if len(glist) > MAX_TERMS:
        raise TooManyTerms(f"groups={list(glist)}: at most two nested grouping terms are supported "
                           f"(a column {_EXAMPLE})")
    return [str(g) for g in glist]


def term_columns(term, trials=None):
    """The columns of a grouping term, checked against ``trials`` when given.

    ``"subject"`` -> ``["subject"]``, ``"subject:task"`` -> ``["subject", "task"]``.
    With ``trials``: every column must be in it and have no missing value.

    Examples
    --------
    >>> term_columns(" subject : task ")
    ['subject', 'task']
    >>> term_columns("s:nope", pd.DataFrame({"s": ["a", "b"]}))
    Traceback (most recent call last):
    ...
    ValueError: grouping term 's:nope' names column(s) ['nope'] that data.trials lacks; groups must name a column of data.trials or an 'a:b' interaction of columns; it has ['s']
    """
    cols = [c.strip() for c in term.split(":")] if isinstance(term, str) else []
    if not cols or not all(cols):
        raise ValueError(f"grouping term {term!r} is not a column name or an 'a:b' interaction")
    if trials is None:
        return cols
    missing = lacking(trials, cols)
    if missing:
        raise ValueError(
            f"grouping term {term!r} names column(s) {missing} that data.trials lacks; groups must "
            f"name a column of data.trials or an 'a:b' interaction of columns; it has "
            f"{list(trials.columns)}"
        )
    hole = missing_rows(trials, cols)
    if hole is not None:
        raise ValueError(f"grouping column {hole[0]!r} has missing values in the rows of trials "
                         f"{hole[1]}; every trial needs its group")
    return cols


def lacking(frame, columns):
    """The ``columns`` that ``frame`` lacks (the first check of every column argument)."""
    return [c for c in columns if c not in frame.columns]


def missing_rows(frame, columns):
    """``(column, ids)``: the first of ``columns`` with missing values and the first ids of
    their rows (:func:`orientreg._validation.first_ids`), or None when every value is there.

    Examples
    --------
    >>> missing_rows(pd.DataFrame({"a": [1, 2], "b": [None, "x"]}, index=[7, 8]), ["a", "b"])
    ('b', [7])
    """
    for c in columns:
        isna = pd.isna(frame[c]).to_numpy()
        if isna.any():
            return c, first_ids(frame.index[isna])
    return None


def row_codes(frame):
    """Codes (n,) of the distinct rows of ``frame`` over their sorted levels, and the levels.

    The levels are an Index (one column) or a MultiIndex (several), in the
    order of the codes.  ``frame`` must hold no missing value.

    Examples
    --------
    >>> codes, levels = row_codes(pd.DataFrame({"s": ["b", "a", "b"], "k": [2, 1, 1]}))
    >>> codes.tolist(), levels.tolist()
    ([2, 0, 1], [('a', 1), ('b', 1), ('b', 2)])
    """
    cols = list(frame.columns)
    parts = [pd.factorize(frame[c], sort=True) for c in cols]
    if len(cols) == 1:
        codes, labels = parts[0]
        return np.asarray(codes, dtype=np.intp), pd.Index(labels, name=cols[0])
    key = np.zeros(len(frame), dtype=np.int64)
    for codes, labels in parts:
        key = key * max(len(labels), 1) + codes
    uniq, codes = np.unique(key, return_inverse=True)
    level_codes_ = []
    for _, labels in reversed(parts):
        level_codes_.append(uniq % max(len(labels), 1))
        uniq = uniq // max(len(labels), 1)
    level_codes_.reverse()
    labels = pd.MultiIndex(levels=[pd.Index(lab) for _, lab in parts], codes=level_codes_, names=cols)
    return np.asarray(codes, dtype=np.intp).ravel(), labels


class Grouping:
    """One or two nested grouping terms of a trial table, parsed and coded.

    Attributes
    ----------
    terms : list of str
    columns : list of list of str
        Each term's columns, as written.
    codes : list of ndarray (n_trials,)
        Each term's codes over its sorted levels.
    levels : list of pandas.Index
        Each term's levels (a MultiIndex for ``"a:b"``).
    top_of : ndarray or None
        For two terms, the person (code of the first term) of each cell of the second.
    """

    def __init__(self, terms, columns, codes, levels, top_of):
        self.terms, self.columns, self.codes, self.levels, self.top_of = (
            terms, columns, codes, levels, top_of)

    @property
    def n_groups(self):
        """The number of levels of each term."""
        return [len(lv) for lv in self.levels]


def grouping(trials, groups):
    """Parse ``groups=`` (one term or two nested ones) against the trial table.

    Raises a ValueError naming the column for an unknown column or a missing
    value, and naming the rows when the second term is not nested in the
    first (a level of it in two people).

    Examples
    --------
    >>> tr = pd.DataFrame({"s": ["a", "a", "b", "b"], "task": ["x", "y", "x", "y"]})
    >>> g = grouping(tr, ["s", "s:task"])
    >>> g.codes[1].tolist(), g.top_of.tolist()
    ([0, 1, 2, 3], [0, 0, 1, 1])
    >>> grouping(tr, ["s", "task"])
    Traceback (most recent call last):
    ...
    ValueError: grouping term 'task' is not nested in 's': its levels occur in several levels of 's' (rows [0, 1]); crossed terms are not supported; write 's:task' for the cells within each level
    """
    glist = terms(groups)
    columns = [term_columns(g, trials) for g in glist]
    coded = [row_codes(trials[c]) for c in columns]
    codes = [c for c, _ in coded]
    levels = [lv for _, lv in coded]
    top_of = None
    if len(glist) == 2:
        top_of = np.full(len(levels[1]), -1, dtype=np.intp)
        top_of[codes[1]] = codes[0]
        bad = top_of[codes[1]] != codes[0]
        if bad.any():
            raise ValueError(
                f"grouping term {glist[1]!r} is not nested in {glist[0]!r}: its levels occur in "
                f"several levels of {glist[0]!r} (rows {first_ids(trials.index[bad])}); crossed "
                f"terms are not supported; write '{glist[0]}:{glist[1]}' for the cells within "
                "each level"
            )
    return Grouping(glist, columns, codes, levels, top_of)


def _category_codes(col):
    """``pd.factorize(col.to_numpy(), sort=True)`` of a categorical column from its codes.

    No hashing of the labels (a fifth of the table's set-up at paper size):
    the categories already sorted, the unused ones dropped, the same codes
    and levels.  None when it does not apply (not categorical, categories
    not sorted, missing values).
    """
    if not isinstance(col.dtype, pd.CategoricalDtype):
        return None
    cats = col.dtype.categories
    cc = col.array.codes  # the Categorical's codes, without a Series around them
    if not cats.is_monotonic_increasing or not cats.is_unique or (cc.size and cc.min() < 0):
        return None
    used = np.bincount(cc, minlength=len(cats)) > 0
    if used.all():  # every category used: the codes as they are
        return cc.astype(np.intp), cats
    return (np.cumsum(used) - 1)[cc].astype(np.intp), cats[used]


def level_codes(trials, key, what):
    """Integer codes ``0..G-1`` (sorted levels) and the levels for a grouping.

    ``key`` names a column of ``trials`` or is an array with one label per trial.

    Examples
    --------
    >>> codes, levels = level_codes(pd.DataFrame({"s": ["b", "a", "b"]}), "s", "subject")
    >>> codes.tolist(), levels.tolist()
    ([1, 0, 1], ['a', 'b'])
    """
    n = len(trials)
    if isinstance(key, str):
        if key not in trials.columns:
            raise ValueError(
                f"{what} column {key!r} not in the trial table: there is no such column among "
                f"{list(trials.columns)}"
            )
        col = trials[key]
        name = key
        fast = _category_codes(col)
        if fast is not None:  # (rename: the same Index, without building it again)
            return fast[0], fast[1].rename(name)
        values = col.to_numpy()
    else:
        values = np.asarray(key)
        name = what
        if values.shape != (n,):
            raise ValueError(f"{what} labels must have shape ({n},); got {values.shape}")
    codes, levels = pd.factorize(values, sort=True)
    if np.any(codes < 0):
        bad = first_ids(trials.index[codes < 0])
        raise ValueError(f"{name} is missing for trials {bad}")
    return codes.astype(np.intp), pd.Index(levels, name=name)


def nested_columns(columns):
    """Each level's columns with the person's first: the columns that identify a unit of it.

    Examples
    --------
    >>> nested_columns([["subject"], ["task"]]), nested_columns([["s"], ["s", "t"]])
    ([['subject'], ['subject', 'task']], [['s'], ['s', 't']])
    """
    first = list(columns[0])
    return [first + [c for c in cols if c not in first] for cols in columns]


def cluster_codes(groups, trials):
    """One or two ``(name, codes)`` groupings of the trials for cluster-robust errors.

    The ``groups=`` of ``fit(cov_type="cluster")``: codes in order of
    appearance (the covariance does not depend on their order).

    ``groups`` is a trial-table column name, a list of one or two names or
    arrays, one array of one label per trial, an ``(n_trials, 2)`` array or a
    pandas Series/DataFrame (aligned by position).

    Examples
    --------
    >>> t = pd.DataFrame({"s": ["a", "a", "b"], "k": [1, 2, 1]})
    >>> [name for name, _ in cluster_codes(["s", "k"], t)]
    ['s', 'k']
    """
    n = len(trials)
    cols = set(map(str, trials.columns))
    if isinstance(groups, str):
        items = [groups]
    elif isinstance(groups, pd.DataFrame):
        items = [groups[c] for c in groups.columns]
    elif isinstance(groups, (list, tuple)) and 1 <= len(groups) <= 2 and all(
        isinstance(g, str) or np.ndim(g) == 1 for g in groups
    ) and not (len(groups) == n and all(np.ndim(g) == 0 for g in groups)):
        items = list(groups)
    else:
        arr = np.asarray(groups.to_numpy() if isinstance(groups, pd.Series) else groups, dtype=object)
        if arr.ndim == 2 and arr.shape[0] == n and arr.shape[1] in (1, 2):
            items = [arr[:, j] for j in range(arr.shape[1])]
        else:
            items = [arr]
    if not 1 <= len(items) <= 2:
        raise ValueError(f"groups must name one or two groupings; got {len(items)}")
    out = []
    for j, g in enumerate(items):
        if isinstance(g, str):
            if g not in cols:
                raise ValueError(
                    f"groups: {g!r} is not a column of the trial table; it has {list(trials.columns)}"
                )
            name, labels = g, trials[g].to_numpy()
        else:
            name = str(getattr(g, "name", None) or f"groups[{j}]")
            labels = np.asarray(g.to_numpy() if isinstance(g, pd.Series) else g, dtype=object)
            if labels.ndim != 1 or labels.shape[0] != n:
                raise ValueError(
                    f"groups: {name} must give one label per trial ({n},); got shape {labels.shape}"
                )
        isna = pd.isna(labels)
        if isna.any():
            raise ValueError(
                f"groups: {name} has missing labels (trials {first_ids(trials.index[isna])}); "
                "every trial needs a group"
            )
        codes = pd.factorize(pd.Series(labels, dtype=object))[0]
        if codes.max() < 1:
            raise ValueError(f"groups: {name} has a single group; clustering needs at least 2")
        out.append((name, codes))
    return out


def unit_codes(exog, columns):
    """Codes (m,) of the people (or cells) of new rows: the rows sharing values of ``columns``.

    Rows with the same values are one new person (cell) and share its draw;
    when ``exog`` is not a DataFrame holding every column, every row is its
    own.  A missing value in a row of those columns is a ValueError (it is
    not a person of its own).

    Examples
    --------
    >>> unit_codes(pd.DataFrame({"s": ["p", "q", "p"]}), ["s"]).tolist()
    [0, 1, 0]
    >>> unit_codes(pd.DataFrame({"x": [1.0, 2.0]}), ["s"]).tolist()
    [0, 1]
    >>> unit_codes(pd.DataFrame({"s": ["p", None]}), ["s"])
    Traceback (most recent call last):
    ...
    ValueError: exog columns ['s'] (a person level) have missing values in rows [1]: give every row its person, or drop the columns (then every row is its own new person)
    """
    m = len(exog)
    columns = list(columns)
    if not (isinstance(exog, pd.DataFrame) and all(c in exog.columns for c in columns)):
        return np.arange(m)
    missing = exog[columns].isna().any(axis=1).to_numpy()
    if missing.any():
        raise ValueError(
            f"exog columns {columns} (a person level) have missing values in rows "
            f"{first_ids(exog.index[missing])}: give every row its person, or drop the columns "
            "(then every row is its own new person)"
        )
    return np.asarray(pd.MultiIndex.from_frame(exog[columns]).factorize()[0], dtype=np.intp)
