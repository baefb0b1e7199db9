"""The Table 1 engine: predictions, distances, group operations and folds.

Private: :mod:`orientreg.diagnostics` (in memory) and :mod:`orientreg.dask`
(by partition) both run these kernels, so the two paths compute the same
figures the same way.  A prediction of every trial's residual curve is a
:class:`Prediction` (per-trial or per-group control points or curves);
:func:`distances` measures every trial against several predictions in one
blocked pass; :class:`Cells` gathers the predictions of a table and its
figures; :func:`group_mean_values` gives group means in sample and held-out
ones out of sample from group *sums* (so that a caller may compute the sums
elsewhere); :func:`ols_prediction` the held-out least-squares predictions of
a formula row without refitting per fold.
"""

import functools

import numpy as np
import pandas as pd
from scipy import sparse

from orientreg import _numba
from orientreg._groups import level_codes
from orientreg._validation import integer
from orientreg.bezier import bernstein


# Smallest eigenvalue of the complement's Gram matrix U_{-G}' U_{-G} (the
# eigenvalues lie in [0, 1]) below which leaving fold G out is unestimable.
RANK_TOL = 1e-10


class NotApplicableError(ValueError):
    """A measure that the data cannot provide (no replicates, an unseen level).

    Raised by the single-measure functions of :mod:`orientreg.diagnostics`;
    :func:`~orientreg.diagnostics.error_table` and
    :func:`~orientreg.diagnostics.compare_models` catch it, leave the cell
    empty and keep the message in
    :attr:`~orientreg.diagnostics.ErrorTable.notes`.

    Examples
    --------
    >>> from orientreg.diagnostics import group_mean_error
    >>> Z = np.zeros((2, 3, 3))
    >>> try:
    ...     group_mean_error(Z, ["a", "b"], cv=np.array([0, 1]))
    ... except NotApplicableError as err:
    ...     print(str(err)[:40])
    mean by group: not applicable under leav
    """


def check_degrees(degrees):
    degrees = [integer(d, "degree", 1) for d in np.atleast_1d(degrees).tolist()]
    if len(set(degrees)) != len(degrees) or not degrees:
        raise ValueError(f"degrees must be distinct and non-empty; got {degrees}")
    return degrees


def group_indicator(codes, n_groups):
    """The indicator matrix of :func:`group_sum`, (n_groups, n) in CSC form."""
    n = len(codes)
    return sparse.csc_array((np.ones(n), codes, np.arange(n + 1)), shape=(n_groups, n))


def group_sum(codes, n_groups, X, indicator=None):
    """Sums of the rows of ``X`` (n, ...) within groups, shape (n_groups, ...).

    One sparse indicator-matrix product: a single pass over ``X`` however
    wide its rows (curves have ``3 n_points`` numbers), no copy of ``X``.
    The indicator is built directly in CSC form (column ``i`` holds one 1 in
    row ``codes[i]``): no COO-to-CSR sort, and the rows are summed in the
    same order, so the sums are the same to the bit.  ``indicator``: that
    of :func:`group_indicator` for these codes, when already made (sums of
    several matrices by the same groups).
    """
    X = np.asarray(X, dtype=float)
    n = len(codes)
    ind = group_indicator(codes, n_groups) if indicator is None else indicator
    return np.asarray(ind @ X.reshape(n, -1)).reshape((n_groups,) + X.shape[1:])


def group_mean(codes, n_groups, X):
    counts = np.bincount(codes, minlength=n_groups)
    S = group_sum(codes, n_groups, X)
    return S / counts.reshape((-1,) + (1,) * (S.ndim - 1))


def group_median(codes, n_groups, x):
    """Median of ``x`` within each (non-empty) group, as :func:`numpy.median`."""
    order = np.lexsort((x, codes))
    xs = x[order]
    counts = np.bincount(codes, minlength=n_groups)
    starts = np.cumsum(counts) - counts
    return 0.5 * (xs[starts + (counts - 1) // 2] + xs[starts + counts // 2])


def median(x, what):
    if x.size == 0:
        raise NotApplicableError(f"{what}: no curves to take the median over")
    return median_of(x)


def median_of(x):
    """:func:`numpy.median` of a non-empty 1-d float array without NaN, the same number.

    One :func:`numpy.partition` (the middle one or two values, whose mean
    is taken as numpy takes it), without :func:`numpy.median`'s general
    machinery: a third of its time on a table's thousand distances.
    """
    n = x.size
    k = n // 2
    if n % 2:
        return float(np.partition(x, k)[k])
    p = np.partition(x, (k - 1, k))
    return float((p[k - 1] + p[k]) / 2)


def medians_of(X):
    """:func:`median_of` of every row of ``X`` (m, n), ``n >= 1``: the same numbers, in one
    :func:`numpy.partition` along the rows (a table's figures from its distances)."""
    n = X.shape[1]
    k = n // 2
    if n % 2:
        return np.partition(X, k, axis=1)[:, k]
    p = np.partition(X, (k - 1, k), axis=1)
    return (p[:, k - 1] + p[:, k]) / 2


# Trials per block in the distance passes: a block of 256 curves of 50
# points is 300 kB, so the curves, one prediction and the squared distances
# stay in the 4 MB second-level cache (with 2048 trials per block the table
# took 10% longer at 1k trials and 30% longer at 10k).
CHUNK = 256


class Prediction:
    """The predicted curve of every trial, stored compactly.

    Trial ``i`` is predicted by ``values[index[i]]`` (``values[i]`` when
    ``index`` is None): interior control points ``(G, d - 1, 3)``, or curves
    on the grid ``(G, n_points, 3)`` when ``curves`` is true.  Group means are
    kept once per group, never copied per trial.
    """

    def __init__(self, values, index=None, curves=False):
        self.values, self.index, self.curves = values, index, curves
        # group values by coordinate, point and group, (3, k or n_points, G):
        # a block's values are then a gather along the last axis (per-trial
        # values are not copied: a block is a transposed slice)
        self._by_coord = None if index is None else np.ascontiguousarray(
            values.transpose(2, 1, 0))
        # the zero curve (the slerp itself): the difference is the curve
        self._zero = curves and index is not None and not np.any(values)
        # one value for every trial (the in-sample Null rows): no take, and a
        # block's difference is a broadcast subtraction of one curve
        self._single = index is not None and len(values) == 1

    def block(self, a, b, bases, Zb, out):
        """``Z - prediction`` for trials ``a:b`` by component, (3, n_points, b - a).

        ``Zb`` is the block of curves laid out the same way; the result is
        ``out`` or, for the zero curve, ``Zb`` itself.  ``bases[k]`` is the
        design (n_points, k): control points become curves by one matrix
        product per coordinate.
        """
        if self._zero:
            return Zb
        if self._single:
            V = self._by_coord  # (3, k or n_points, 1)
            if not self.curves:
                V = np.matmul(bases[V.shape[1]], V)
            return np.subtract(Zb, V, out=out)
        if self.index is None:
            V = self.values[a:b].transpose(2, 1, 0)
        else:
            V = self._by_coord
            if self.curves:  # indexing (3 n_points, G) rows: faster than np.take then
                V = V.reshape(-1, V.shape[2])[:, self.index[a:b]].reshape(3, V.shape[1], b - a)
            else:
                V = np.take(V, self.index[a:b], axis=2)
        if not self.curves:
            V = np.matmul(bases[V.shape[1]], V, out=out)
        return np.subtract(Zb, V, out=out)

    def compiled(self, start, n, bases):
        """``(values, rows, basis)`` of trials ``start:start + n`` for the compiled engine
        (:func:`orientreg._numba.distances`); ``bases`` as in :meth:`block`."""
        rows = np.arange(start, start + n) if self.index is None else self.index[start:start + n]
        return self.values, rows, None if self.curves else bases[self.values.shape[1]]


def origin(Z):
    """The slerp itself: the zero curve for every trial."""
    return Prediction(np.zeros((1,) + Z.shape[1:]), np.zeros(len(Z), dtype=np.intp), curves=True)


def zero_codes(n):
    return np.zeros(n, dtype=np.intp)


def distances(Z, t, preds, start=0, engine="numpy"):
    """``dist(r_i, prediction_i)`` for every trial and prediction, shape (n,) each.

    ``Z`` holds the trials ``start, start + 1, ...`` of the predictions (a
    chunk of the set, in the streamed table).

    One pass over ``Z`` in blocks of trials, every prediction per block.  The
    block is laid out by coordinate and grid point, (3, n_points, trials),
    so that every operation runs on contiguous rows of trials: the norm over
    a trailing axis of length 3 is several times slower, and the maximum
    over the grid is then an elementwise maximum of rows (faster than
    reducing each trial's row of 50 points; figures in ``docs/benchmarks.rst``).  Every operation writes
    into one of three buffers of the block's size, which stay in cache.
    ``engine="numba"``: one compiled loop over the trials, every prediction
    per trial (:func:`orientreg._numba.distances`), the same distances to
    rounding.
    """
    n, m = Z.shape[:2]
    bases = {k: np.ascontiguousarray(bernstein(t, k + 1)[:, 1:-1])
             for k in {p.values.shape[1] for p in preds if not p.curves}}
    if engine == "numba":
        return _numba.distances(Z, [p.compiled(start, n, bases) for p in preds])
    out = [np.empty(n) for _ in preds]
    for a in range(0, n, CHUNK):  # blocks of trials, not trials
        b = min(a + CHUNK, n)
        if a == 0 or b - a != CHUNK:  # buffers for the first and a shorter last block
            Zb, E = np.empty((3, m, b - a)), np.empty((3, m, b - a))
            acc = np.empty((m, b - a))
        Zb[...] = Z[a:b].transpose(2, 1, 0)
        for p, o in zip(preds, out):
            np.square(p.block(start + a, start + b, bases, Zb, E), out=E)
            np.add(E[0], E[1], out=acc)
            acc += E[2]
            np.maximum.reduce(acc, axis=0, out=o[a:b])
    return [np.sqrt(o) for o in out]


def within_distances(Z, s, j, engine="numpy"):
    """Distances of the replicate pairs to their mean; ``s``, ``j`` subject and task codes."""
    cell = s * (j.max() + 1) + j
    order = np.argsort(cell, kind="stable")
    cs = cell[order]
    starts = np.flatnonzero(np.r_[True, cs[1:] != cs[:-1]])
    counts = np.diff(np.r_[starts, len(cs)])
    pairs = starts[counts == 2]
    first, second = order[pairs], order[pairs + 1]
    t = np.linspace(0.0, 1.0, Z.shape[1])
    out = np.empty(len(pairs))
    step = 16 * CHUNK  # pairs gathered at a time: no whole-set copies
    for a in range(0, len(pairs), step):
        # r_1 - (r_1 + r_2)/2 = (r_1 - r_2)/2: the same for both members
        half = 0.5 * (Z[first[a:a + step]] - Z[second[a:a + step]])
        out[a:a + step] = distances(half, t, [origin(half)], engine=engine)[0]
    return out


def within_error(d):
    if d.size == 0:
        raise NotApplicableError(
            "Within Subject: no (subject, task) cell holds exactly two trials"
        )
    return median_of(d)


def cv_folds(n_trials, k, seed=0):
    """A deterministic k-fold split of trials.

    Parameters
    ----------
    n_trials : int
        Number of trials.
    k : int
        Number of folds, ``2 <= k <= n_trials``.
    seed : int, default 0
        Seed of :func:`numpy.random.default_rng`.

    Returns
    -------
    ndarray of int, shape (n_trials,)
        Fold of each trial; the fold sizes differ by at most one.

    Examples
    --------
    >>> f = cv_folds(10, 3, seed=1)
    >>> np.bincount(f)
    array([4, 3, 3])
    >>> bool(np.all(f == cv_folds(10, 3, seed=1)))
    True
    """
    check_folds(n_trials, k)
    folds = np.empty(n_trials, dtype=np.intp)
    folds[np.random.default_rng(seed).permutation(n_trials)] = np.arange(n_trials) % k
    return folds


def check_folds(n_trials, k):
    """``k`` of a k-fold split of ``n_trials`` trials: an integer, ``2 <= k <= n_trials``."""
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 2 <= k <= n_trials:
        raise ValueError(f"k-fold cross-validation needs 2 <= k <= {n_trials} trials; got {k!r}")


def cv_list(cv):
    """The cross-validations a report asks for: a string or a list of them (or of ints).

    A string of digits is a k-fold count, anything else a column to leave
    out level by level; None or empty: in sample only.

    Examples
    --------
    >>> cv_list(["subject", "5"])
    ['subject', 5]
    >>> cv_list("task"), cv_list(None)
    (['task'], [])
    """
    if isinstance(cv, str):
        cv = [cv]
    out = []
    for c in cv or ():
        c = str(c)
        out.append(int(c) if c.isdigit() else c)
    return out


class Folds:
    """Fold of each trial (codes 0..F-1), the fold names and a description."""

    def __init__(self, codes, names, desc):
        # (an Index's labels as Python objects at once: iterating a string
        # Index boxes label by label)
        names = names.tolist() if hasattr(names, "tolist") else names
        self.codes, self.names, self.desc = codes, [str(x) for x in names], desc


def parse_folds(trials, cv, seed=0, aliases=None, known=None):
    """The :class:`Folds` of a ``cv`` argument (None for in-sample).

    ``cv`` is None, an int k (k-fold), a column name of ``trials`` (leave one
    level out; ``aliases`` maps "subject"/"task" to their columns) or an array
    of fold labels.  ``known`` maps column names to their :func:`level_codes`
    already computed.
    """
    if cv is None:
        return None
    n = len(trials)
    if isinstance(cv, (int, np.integer)) and not isinstance(cv, bool):
        k = int(cv)
        return Folds(cv_folds(n, k, seed), range(k), f"{k}-fold cross-validation (seed {seed})")
    if isinstance(cv, str):
        col = (aliases or {}).get(cv, cv)
        hit = (known or {}).get(col) if isinstance(col, str) else None
        codes, levels = hit or level_codes(trials, col, "cv")
        word = cv if cv in (aliases or {}) else col
        desc = f"leave one {word} out"
    else:
        codes, levels = level_codes(trials, cv, "cv fold")
        desc = "leave one fold out (given folds)"
    if len(levels) < 2:
        raise ValueError(f"cross-validation needs at least two folds; {desc} gives {len(levels)}")
    return Folds(codes, levels, desc)


def not_applicable(what, folds, lost, n_groups, levels=None):
    """The error of a group-mean row out of sample: levels ``lost`` (codes) have no
    trial outside a held-out fold."""
    if levels is not None:  # (an Index's labels at once: a string Index boxes label by label)
        picked = (levels.take(lost[:5]).tolist() if hasattr(levels, "take")
                  else [levels[i] for i in lost[:5]])
    names = "" if levels is None else " (" + ", ".join(
        repr(str(x)) for x in picked) + (", ..." if lost.size > 5 else "") + ")"
    return NotApplicableError(
        f"{what}: not applicable under {folds.desc}: {lost.size} of {n_groups} levels"
        f"{names} have no trial outside the held-out fold to predict them from"
    )


def sorted_codes(x, size):
    """``pd.factorize(x, sort=True)`` of integers ``0 <= x < size``: codes and the values present.

    By counting when ``size`` is not much larger than ``x`` (no hashing: the
    (group, fold) cells of a table at paper size), else by
    :func:`pandas.factorize`.
    """
    if size > 4 * x.size + 4096:
        codes, values = pd.factorize(x, sort=True)
        return codes.astype(np.intp, copy=False), np.asarray(values)
    present = np.bincount(x, minlength=size) > 0
    return (np.cumsum(present) - 1)[x], np.flatnonzero(present)


class GroupMeans:
    """Group means of the rows of a matrix, in or out of sample, made from group sums.

    Trial ``i`` is predicted by ``values(sums)[index[i]]``.  In sample the
    values are the group means; out of sample there is one per (group, fold)
    cell, ``(S_g - S_gf) / (n_g - n_gf)``.  :attr:`sums_needed` lists the
    ``(codes, n_codes)`` of the group sums to compute (``group_sum(codes,
    n_codes, X)``, in memory or by partition).

    Raises
    ------
    NotApplicableError
        Out of sample, when a level has no trial outside a held-out fold
        (``what`` and ``levels`` name it).
    """

    def __init__(self, g, n_groups, folds, what, levels=None):
        self.folds = folds
        n_g = np.bincount(g, minlength=n_groups)
        if folds is None:
            self.sums_needed = [(g, n_groups)]
            self.index, self._rest = g, n_g
            return
        F = len(folds.names)
        cell = g * F + folds.codes
        cell_codes, cells = sorted_codes(cell, n_groups * F)
        n_c = np.bincount(cell_codes, minlength=len(cells))
        rest = n_g[g] - n_c[cell_codes]
        if np.any(rest == 0):
            raise not_applicable(what, folds, np.unique(g[rest == 0]), n_groups, levels)
        self._cell_g = np.asarray(cells) // F
        self.sums_needed = [(g, n_groups), (cell_codes, len(cells))]
        self.index, self._rest = cell_codes, n_g[self._cell_g] - n_c

    def values(self, sums):
        """The predicting values from the sums of :attr:`sums_needed`, in its order."""
        S = sums[0] if self.folds is None else sums[0][self._cell_g] - sums[1]
        return S / self._rest.reshape((-1,) + (1,) * (S.ndim - 1))


def group_mean_values(g, n_groups, X, folds, what, levels=None):
    """Group means of the rows of ``X`` (n, ...), in or out of sample (:class:`GroupMeans`).

    Returns ``(values, index)``: trial ``i`` is predicted by ``values[index[i]]``.
    """
    means = GroupMeans(g, n_groups, folds, what, levels)
    return means.values([group_sum(c, k, X) for c, k in means.sums_needed]), means.index


def column_space(X):
    """Orthonormal basis ``U`` (n, r) of the column space of ``X``."""
    U, s, _ = np.linalg.svd(X, full_matrices=False)
    tol = s[0] * max(X.shape) * np.finfo(float).eps if s.size and s[0] > 0 else 0.0
    # C order: the fold solves gather rows of U (faster than from the
    # column-major U that LAPACK returns; docs/benchmarks.rst)
    return np.ascontiguousarray(U[:, s > tol])


def ols_prediction(X, Y, folds, formula, columns, U=None):
    """OLS fitted values of ``Y`` (n, q) on ``X`` (n, p), or held-out predictions.

    ``U`` is the orthonormal basis of ``X`` if already known.
    """
    U = column_space(X) if U is None else U
    e = Y - U @ (U.T @ Y)
    if folds is None:
        return Y - e
    n, r = U.shape
    order = np.argsort(folds.codes, kind="stable")
    counts = np.bincount(folds.codes, minlength=len(folds.names))
    F, L = len(counts), counts.max()
    fs = folds.codes[order]
    pos = np.arange(n) - np.repeat(np.cumsum(counts) - counts, counts)
    Upad = np.zeros((F, L, r))
    Upad[fs, pos] = U[order]
    Epad = np.zeros((F, L, Y.shape[1]))
    Epad[fs, pos] = e[order]
    Ut = np.swapaxes(Upad, 1, 2)
    if L <= r:  # small blocks: (I - H_GG)^{-1} e_G directly, (F, L, L) systems
        A = np.eye(L) - Upad @ Ut  # padded rows give identity rows
    else:  # large blocks: Woodbury in the design's dimension, (F, r, r) systems
        A = np.eye(r) - Ut @ Upad  # U_{-G}' U_{-G}
    # The non-unit eigenvalues of the two forms agree; zero means unestimable.
    bad = np.flatnonzero(np.linalg.eigvalsh(A)[:, 0] < RANK_TOL) if r else []
    if len(bad):
        raise NotApplicableError(unestimable_message(X, folds, bad, formula, columns))
    if L <= r:
        Eout = np.linalg.solve(A, Epad)
    else:
        Eout = Epad + Upad @ np.linalg.solve(A, Ut @ Epad)
    e_out = np.empty_like(e)
    e_out[order] = Eout[fs, pos]
    return Y - e_out


def unestimable_message(X, folds, bad, formula, columns):
    """Say which held-out folds leave the design unestimable and why."""
    parts = []
    for f in bad[:3]:  # only the folds reported, never the trials
        keep = folds.codes != f
        empty = np.flatnonzero(~np.any(X[keep] != 0, axis=0))
        if empty.size:
            why = f"no trial outside it has column(s) {[columns[i] for i in empty[:5]]}"
        else:
            rank = np.linalg.matrix_rank(X[keep])
            why = f"the design of the other trials has rank {rank} < {np.linalg.matrix_rank(X)}"
        parts.append(f"{folds.names[f]!r}: {why}")
    more = f" (and {len(bad) - 3} more folds)" if len(bad) > 3 else ""
    return (
        f"formula {formula!r}: not estimable under {folds.desc}; leaving out "
        + "; ".join(parts) + more
        + ". A factor level seen only in the held-out fold cannot be predicted."
    )


def dcol(d):
    return f"d = {d}"


@functools.lru_cache(maxsize=256)
def _cached_names(names, name):
    return pd.Index(list(names), name=name)


def names_index(names, name=None):
    """``pd.Index(list(names), name=name)`` of a table's row or column names, made once.

    pandas infers the dtype of a list of strings each time (a fifth of a
    millisecond for a table's few rows, columns and pairs); the index of
    the same names is kept and each caller gets a view of it (a new Index
    object: renaming it does not change the kept one).  Names that cannot
    be hashed are indexed directly.
    """
    try:
        return _cached_names(tuple(names), name).view()
    except TypeError:
        return pd.Index(list(names), name=name)


#: the dtype pandas gives a list of strings (``str`` in pandas 3, object before)
_INFERRED_STR = pd.Index(["a"]).dtype


def label_series(levels, codes, **kw):
    """``pd.Series(np.asarray(levels)[codes], **kw)``: each trial's label, the same Series.

    Labels of pandas' inferred string dtype are taken from the index itself:
    building the Series from an object array makes pandas infer the dtype of
    every label again (a fifth of a millisecond at a thousand trials).
    """
    if isinstance(levels.dtype, pd.StringDtype) and levels.dtype == _INFERRED_STR:
        return pd.Series(levels.take(codes).array, **kw)
    return pd.Series(np.asarray(levels)[codes], **kw)


@functools.lru_cache(maxsize=64)
def _cached_pairs(pairs):
    return _make_pair_index(pairs)


def _pair_index(pairs):
    """:func:`_make_pair_index`, made once for the same pairs (a view each time)."""
    try:
        return _cached_pairs(tuple(pairs)).view()
    except TypeError:
        return _make_pair_index(pairs)


def _make_pair_index(pairs):
    """``pd.MultiIndex.from_tuples(pairs, names=["row", "col"])``, without factorizing.

    The same index (levels sorted, as ``from_tuples`` makes them) from the
    few distinct names of a table's rows and columns: about 10 times faster
    at 20 pairs, which matters at paper size.
    """
    try:
        levels = [sorted({p[i] for p in pairs}) for i in (0, 1)]
    except TypeError:  # names that do not sort together: let pandas order them
        return pd.MultiIndex.from_tuples(pairs, names=["row", "col"])
    at = [{v: j for j, v in enumerate(lv)} for lv in levels]
    codes = [[at[i][p[i]] for p in pairs] for i in (0, 1)]
    return pd.MultiIndex(levels=[names_index(lv) for lv in levels], codes=codes,
                         names=["row", "col"], verify_integrity=False)


class Cells:
    """The cells of a table: predictions are gathered first, then measured in one pass.

    A :class:`NotApplicableError` met while predicting leaves the cell NaN and
    keeps its message as a note.  ``engine``: that of :func:`distances`.
    """

    def __init__(self, rows, cols, engine="numpy"):
        self.engine = engine
        self.rows, self.cols = names_index(rows, "Model"), list(cols)
        self._col_index = names_index(self.cols)
        self._at = ({r: i for i, r in enumerate(rows)}, {c: j for j, c in enumerate(cols)})
        # the in-sample and out-of-sample cells, made DataFrames by tables()
        self.frame = np.full((len(rows), len(cols)), np.nan)
        self.cv_frame = self.frame.copy()
        self.notes, self.keys, self.preds = [], [], []
        # per-trial distances of the cells that are medians over curves:
        # {("in" or "cv", row, col): (n,)}, what the selection rule resamples
        self.distances = {}
        self.n_params = {}  # regression parameters of each model row (per coordinate)

    def note(self, err):
        if str(err) not in self.notes:
            self.notes.append(str(err))

    def _set(self, target, row, col, value):
        target[self._at[0][row], self._at[1][col]] = value

    def store(self, target, row, col, fn):
        """Store the figure ``fn()`` now (a cell that is not a prediction to measure)."""
        try:
            self._set(target, row, col, fn())
        except NotApplicableError as err:
            self.note(err)

    def add_prediction(self, target, row, col, pred, by=None):
        """Measure ``pred`` later.

        The figure is the median of the distances over the trials, or, with
        ``by=(codes, n_groups)``, the median over the groups of each group's
        median (the Between Subject row: the median over tasks).
        """
        self.keys.append((target, row, col, by))
        self.preds.append(pred)

    def measure(self, Z, t):
        """Measure every prediction against the curves ``Z`` (n, n_points, 3) on grid ``t``."""
        self.set_distances(distances(Z, t, self.preds, engine=self.engine))

    def set_distances(self, dists):
        """The figures from the distances of every trial to each prediction, in order."""
        figures = [None if by is None and d.size else median(d, row) if by is None
                   else median_of(group_median(*by, d))
                   for (_, row, _, by), d in zip(self.keys, dists)]
        sizes = {}  # the medians over trials, by number of trials: one partition each
        for i, f in enumerate(figures):
            if f is None:
                sizes.setdefault(dists[i].size, []).append(i)
        for at in sizes.values():
            for i, v in zip(at, medians_of(np.stack([dists[i] for i in at])).tolist()):
                figures[i] = v
        self.set_figures(figures)
        for (target, row, col, by), d in zip(self.keys, dists):
            if by is None:  # a median over trials: kept for the selection rule
                self.distances["in" if target is self.frame else "cv", row, col] = d

    def set_figures(self, figures):
        """The figure of every prediction, in order (medians taken elsewhere: the dask path)."""
        for (target, row, col, _), v in zip(self.keys, figures):
            self._set(target, row, col, v)

    def distance_frames(self, index):
        """The per-trial distances as two DataFrames (in sample, out of sample).

        Columns ``(row, col)``; ``index`` labels the trials.
        """
        out = []
        for which in ("in", "cv"):
            keys = [k for k in self.distances if k[0] == which]
            cols = _pair_index([k[1:] for k in keys])
            out.append(pd.DataFrame(np.column_stack([self.distances[k] for k in keys])
                                    if keys else np.empty((len(index), 0)),
                                    index=index, columns=cols, copy=False))  # a fresh array
        return out

    def tables(self):
        """The in-sample and out-of-sample cells as DataFrames."""
        return tuple(pd.DataFrame(v, index=self.rows, columns=self._col_index)
                     for v in (self.frame, self.cv_frame))


class TrialCodes:
    """The groupings of a :class:`Table1Plan` from a trial table in memory.

    ``subject``, ``task``: ``(codes, levels)``; ``folds``: :class:`Folds` or
    None; ``zero``: the one-group codes; ``means``: :class:`GroupMeans`.
    Another layout (the dask path's, whose codes stay on the workers) supplies
    the same attributes, with ``means`` building its own group means.
    """

    means = GroupMeans

    def __init__(self, trials, subject, task, cv, seed):
        self.n = len(trials)
        s, s_levels = level_codes(trials, subject, "subject")
        j, j_levels = level_codes(trials, task, "task")
        self.subject, self.task = (s, s_levels), (j, j_levels)
        known = {k: v for k, v in ((subject, (s, s_levels)), (task, (j, j_levels)))
                 if isinstance(k, str)}
        self.folds = parse_folds(trials, cv, seed, {"subject": subject, "task": task}, known)
        self.n_pair_cells = int(np.sum(np.bincount(s * len(j_levels) + j) == 2))
        self.zero = zero_codes(self.n)


class Table1Plan:
    """The computation of the paper's Table 1 rows, apart from the data.

    Built from the trial table alone; the caller supplies the data blocks.
    :func:`orientreg.diagnostics.error_table` (in memory) and
    :meth:`orientreg.dask.DaskTrajectorySet.error_table` (by partition) run
    the same plan in three steps:

    1. :attr:`requests`: the group sums to compute, ``(source, codes,
       n_codes)`` with ``source`` ``"Z"`` (the residual curves, (n,
       n_points, 3)) or ``"Y"`` (the fitted interior control points of every
       degree of :attr:`degrees`, side by side, (n, sum 3 (d - 1)));
    2. :meth:`predict`: from those sums, the predictions of every row, added
       to a :class:`Cells` through ``make(kind, values, index)``, ``kind``
       ``"curves"`` or ``"points"`` (a :class:`Prediction` with ``values``
       and ``index``) or ``"own"`` (``values`` a degree: each trial's own fit
       at that degree), which returns what the cells keep (a
       :class:`Prediction` in memory);
    3. :meth:`finish`: the figures that are not predictions (within-subject
       pairs, the average-speed slerp) and the notes of the rows that do not
       apply.

    Parameters
    ----------
    trials : pandas.DataFrame
    subject, task : str or array_like
        Columns of ``trials`` or one label per trial.
    degrees : sequence of int
    n_points : int
        Points of the residual curves.
    cv, seed
        As :func:`orientreg.diagnostics.error_table`.
    layout : optional
        Where the codes come from: :class:`TrialCodes` of ``trials``
        (default), or an object with the same attributes (the dask path's:
        ``trials``, ``subject``, ``task``, ``cv`` and ``seed`` are then unused).

    Attributes
    ----------
    degrees, folds, counts, cols, desc
        The checked degrees, the :class:`Folds` (None in sample), the
        table's counts, its columns and the description of its folds.
    subject_codes, task_codes : tuple (codes, levels)
    group_rows : dict
        ``{row: (codes, levels)}`` of the group-mean rows (Null, Subject
        Predictor, Task Predictor).
    """

    def __init__(self, trials, subject, task, degrees, n_points, cv, seed, layout=None):
        self.n_points = int(n_points)
        self.degrees = check_degrees(degrees)
        self.cols = ["Error"] + [dcol(d) for d in self.degrees]
        if layout is None:
            layout = TrialCodes(trials, subject, task, cv, seed)
        n = self.n = layout.n
        (s, s_levels), (j, j_levels) = layout.subject, layout.task
        self.subject_codes, self.task_codes = layout.subject, layout.task
        self.folds = layout.folds
        self.desc = None if self.folds is None else self.folds.desc
        self.counts = {"trials": n, "subjects": len(s_levels), "tasks": len(j_levels),
                       "replicate cells": layout.n_pair_cells}
        # codes with their levels: notes name the levels
        self._zero, means = layout.zero, layout.means
        self.group_rows = {"Null": (self._zero, names_index([0], "Null")),
                           "Subject Predictor": (s, s_levels), "Task Predictor": (j, j_levels)}
        # (row, in or out of sample, source, GroupMeans); the rows that do not apply
        self._means, self._notes = [], []
        self._means.append(("Between Subject", None, "Z", means(j, len(j_levels), None, None)))
        for f in self._samples():
            self._means.append(("Null Average", f, "Z", means(self._zero, 1, f, "Null Average")))
        for row, (g, levels) in self.group_rows.items():
            for f in self._samples():
                try:
                    self._means.append((row, f, "Y", means(g, len(levels), f, row, levels)))
                except NotApplicableError as err:
                    self._notes.append(err)
        self.requests = [(src, codes, k) for _, _, src, means in self._means
                         for codes, k in means.sums_needed]

    def _samples(self):
        return (None,) if self.folds is None else (None, self.folds)

    def predict(self, cells, sums, make):
        """Add the predictions of Table 1's rows to ``cells``, from the sums of :attr:`requests`."""
        it = iter(sums)
        values = [means.values([next(it) for _ in means.sums_needed])
                  for _, _, _, means in self._means]
        by_row = {(row, f is None): (v, m.index) for (row, f, _, m), v in zip(self._means, values)}

        def target(f):
            return cells.frame if f is None else cells.cv_frame

        j, j_levels = self.task_codes
        v, index = by_row["Between Subject", True]
        cells.add_prediction(cells.frame, "Between Subject", "Error", make("curves", v, index),
                             by=(j, len(j_levels)))
        cells.add_prediction(cells.frame, "Slerp - Empirical", "Error",
                             make("curves", np.zeros((1, self.n_points, 3)), self._zero))
        for d in self.degrees:
            cells.add_prediction(cells.frame, "Approximation", dcol(d), make("own", d, None))
        for f in self._samples():
            v, index = by_row["Null Average", f is None]
            cells.add_prediction(target(f), "Null Average", "Error", make("curves", v, index))
        split = np.cumsum([3 * (d - 1) for d in self.degrees])[:-1]
        for row, f, src, _ in self._means:
            if src != "Y":
                continue
            v, index = by_row[row, f is None]
            blocks = v.by_degree(self.degrees) if hasattr(v, "by_degree") else [
                b.reshape(len(b), d - 1, 3) for d, b in zip(self.degrees, np.split(v, split, axis=1))]
            for d, block in zip(self.degrees, blocks):
                cells.add_prediction(target(f), row, dcol(d), make("points", block, index))

    def finish(self, cells, d_within, slerp_average):
        """Store the within-subject and average-speed figures, and note the rows not applicable.

        ``d_within`` holds the distance of one member of every replicate pair
        to the pair's mean; ``slerp_average`` returns the Slerp - Average
        figure, or is None when the raw trajectories are not there.
        """
        cells.store(cells.frame, "Within Subject", "Error", lambda: within_error(d_within))
        if slerp_average is None:
            cells.notes.append("Slerp - Average: needs the raw trajectories (pass a TrajectorySet)")
        else:
            cells.store(cells.frame, "Slerp - Average", "Error", slerp_average)
        for err in self._notes:
            cells.note(err)
