"""Large databases on dask: the Table 1 analysis and the regression, same numbers as in memory.

The convention of ``xgboost.dask`` and ``lightgbm.dask``: the data stay in a
dask DataFrame (read from parquet by pyarrow), the per-trial work runs
partition by partition with the in-memory kernels
(:meth:`TrajectorySet.from_frame` on each partition, then its residuals and
Bezier fits), and only small summaries reach the client: sums by group, the
sufficient statistics ``X'Y``, ``Y'Y`` of the regression, and, for the
medians of Table 1, histograms and the few values near each median
(``_exact_medians``).  Medians are exact (never ``median_approximate``),
so every figure equals the in-memory one to rounding (1e-15 relative: sums
are added in another order).

Needs the optional extra ``pip install "orientreg[dask]"`` (dask[dataframe],
distributed, pyarrow); ``import orientreg`` never imports dask.

Workers: distributed sets ``MALLOC_TRIM_THRESHOLD_`` in every worker, which
turns off glibc's dynamic mmap threshold and about doubles the CPU time of
the passes (numpy temporaries page-faulted in again block after block); the
large-data guide's "Worker settings" says how to start workers without it.

Cost model (``n`` trials, ``P`` partitions; a model of the work, not a
measurement: the measured figures are in ``docs/benchmarks.rst``):

* opening: one pass over the frames (the trial ids and the columns constant
  within each trial, the lifted trial table); both stay on the workers, one
  persisted table per partition, and the client receives per partition its
  count, smallest and largest id and column names.  Disjoint id ranges prove
  the ids unique; otherwise one task compares them all on a worker, and
  when a trial spans partitions one hash shuffle on the trial column (every
  frame moves once) and the pass again.  :attr:`DaskTrajectorySet.trials`
  is gathered to the client only when asked for (:meth:`~DaskTrajectorySet.fit`
  and :meth:`~DaskTrajectorySet.fit_mixed` build their designs from it);
* :meth:`DaskTrajectorySet.error_table`: no per-trial array on the client.
  Two light passes over the trial tables make every trial's codes (subject,
  task, fold) on the workers, and bring the levels, the counts by level and
  the cells (subject x task, group x fold) that span partitions; then two
  passes over the frames.  The first moves the speed-profile sums
  (``n_points`` floats per partition) and the sums of the curves and
  control points by level and by split cell (one row of ``3 n_points`` or
  ``3 sum(d - 1)`` floats per level present in the partition); the second
  computes one distance per trial and cell (about 20), which stay in the
  partitions (persisted: ``8 x 20`` bytes per trial on the workers); the
  medians then take three light passes over them (count and range, one
  histogram of ``_MEDIAN_BINS`` bins per cell, the values of the bins
  holding the median: about ``n / 4096`` per cell).  The client holds
  arrays by level (subjects, tasks, folds) and by split cell, and the task
  graph (a few tasks per partition);
* :meth:`DaskTrajectorySet.fit`: one pass; per partition ``X'Y`` and ``Y'Y``
  (``p x 3k`` and ``3k x 3k`` floats).  ``X'X`` is built on the client, from
  the trial table (gathered: one row per trial).  The results are a
  :class:`~orientreg.BezierRegressionResults` made from these moments; their
  ``summary()`` makes one more pass (four floats per trial, its curve errors).
"""

import ctypes
import ctypes.util

import numpy as np
import pandas as pd

try:
    import dask
    import dask.dataframe as dd
except ImportError as err:  # pragma: no cover - depends on the environment
    raise ImportError(
        "orientreg.dask needs the dask extra: pip install 'orientreg[dask]' "
        f"(dask[dataframe], distributed, pyarrow); {err}"
    ) from None

from orientreg import bezier
from orientreg import _errors
from orientreg import _synthesis as synth
from orientreg import diagnostics as dg
from orientreg._groups import level_codes
from orientreg._ragged import QUAT_COLUMNS, curve_distance
from orientreg._render import render_summaries
from orientreg._validation import align_trials, check_n_points, integer
from orientreg._design import formula_columns, formula_design, patsy_frame
from orientreg.mixed import MixedBezierRegression, MixedBezierRegressionResults
from orientreg.model import BezierRegression
from orientreg._pipeline import grid_profiles
from orientreg.results import BezierRegressionResults
from orientreg.trajectory import TrajectorySet

__all__ = ["DaskTrajectorySet", "DaskBezierRegressionResults", "DaskMixedBezierRegressionResults",
           "read_parquet", "from_dask_dataframe", "scheduler", "report_tables"]

_SPLIT_EVERY = 8  # partitions combined per node of the reduction trees


def read_parquet(path, trial="trial", time="time", quat=QUAT_COLUMNS, trials=None, **kw):
    """Open a long frame stored as parquet (a file or a directory of files).

    Parameters
    ----------
    path : str or list of str
        Passed to :func:`dask.dataframe.read_parquet` (local paths, ``s3://``
        and the other fsspec protocols).
    trial, time, quat, trials
        As in :meth:`orientreg.TrajectorySet.from_frame`; ``trials`` is a
        pandas DataFrame (one row per trial, small) or None (every column
        constant within every trial is lifted, as in memory).
    **kw
        Further arguments of :func:`dask.dataframe.read_parquet`.

    Returns
    -------
    DaskTrajectorySet

    Examples
    --------
    >>> import tempfile, os
    >>> frame = pd.DataFrame({"trial": [1, 1, 1, 2, 2, 2], "time": [0, 1, 2] * 2,
    ...                       "qx": 0.0, "qy": 0.0, "qz": [0, .1, .3, 0, .2, .3], "qw": 1.0})
    >>> path = os.path.join(tempfile.mkdtemp(), "frames.parquet")
    >>> frame.to_parquet(path)
    >>> read_parquet(path).n_trials
    2
    """
    columns = kw.pop("columns", None)
    ddf = dd.read_parquet(path, columns=columns, **kw)
    return from_dask_dataframe(ddf, trial=trial, time=time, quat=quat, trials=trials)


def from_dask_dataframe(ddf, trial="trial", time="time", quat=QUAT_COLUMNS, trials=None):
    """A :class:`DaskTrajectorySet` from a dask DataFrame in the long layout.

    Parameters
    ----------
    ddf : dask.dataframe.DataFrame
        One row per frame, rows in any order.  The trial id may be a column
        or the index (as after ``set_index(trial)``).
    trial, time, quat, trials
        As in :meth:`orientreg.TrajectorySet.from_frame`.

    Returns
    -------
    DaskTrajectorySet
        Its partitions hold whole trials.  When the input's partitions
        already do (one file per recording, say, or a frame indexed by trial
        with known divisions) they are kept; this is checked by one pass
        that reads the trial column only.  Otherwise the frame is
        repartitioned by ``ddf.shuffle(on=trial)``: one hash shuffle, which
        moves every row once, then the check again.

    Raises
    ------
    ValueError
        Missing columns, missing trial ids, a ``trials`` table that misses
        trials of the frame or holds trials with no frames (named).

    Examples
    --------
    >>> import dask.dataframe as dd
    >>> frame = pd.DataFrame({"trial": [2, 1, 1, 2, 1, 2], "time": [1, 0, 1, 0, 2, 2],
    ...                       "qx": 0.0, "qy": 0.0, "qz": [.1, 0, .1, 0, .2, .2], "qw": 1.0})
    >>> dts = from_dask_dataframe(dd.from_pandas(frame, npartitions=2, sort=False))
    >>> dts.trials.index.tolist()
    [1, 2]
    """
    return DaskTrajectorySet(ddf, trial=trial, time=time, quat=quat, trials=trials)


# --------------------------------------------------------------------------
# per-partition work (module level: pickled to the workers)


def _as_long(part, trial):
    if part.index.name == trial and trial not in part.columns:
        part = part.reset_index()
    return part


def _scan(part, trial, lift):
    """Sorted trial ids of a partition; with ``lift`` (the time and quaternion
    columns) also the columns constant within each of its trials, one row per trial."""
    part = _as_long(part, trial)
    if part[trial].isna().any():
        raise ValueError(f"column {trial!r} has missing trial ids")
    col = pd.Index(part[trial])
    extra = [c for c in part.columns if c not in (trial, lift[0], *lift[1])] if lift else []
    if col.is_monotonic_increasing:  # rows by trial (as written): no hash or sort
        tr = col.to_numpy()
        starts = np.flatnonzero(np.r_[True, tr[1:] != tr[:-1]]) if len(tr) else \
            np.zeros(0, dtype=np.intp)
        ids = col[starts].rename(trial)
        if not lift or not len(part):
            return ids, None
        return ids, _lift_sorted(part, extra, starts, ids)
    ids = pd.Index(pd.unique(part[trial]), name=trial).sort_values()
    if not lift or not len(part):
        return ids, None
    return ids, _lift_grouped(part, trial, extra)


def _lift_grouped(part, trial, extra):
    """The columns of ``extra`` constant within every trial, one row per trial (sorted)."""
    groups = part.groupby(trial, sort=True)[extra]
    constant = (groups.nunique(dropna=False) <= 1).all(axis=0)
    return groups.first()[[c for c in extra if constant[c]]]


def _lift_sorted(part, extra, starts, ids):
    """:func:`_lift_grouped` of a partition whose rows are sorted by trial: a column
    is constant when each row equals the one before it within its trial (equal
    factorized codes: missing values equal one another, as ``nunique(dropna=False)``
    counts them); the first row of each trial gives the value."""
    inner = np.ones(len(part), dtype=bool)
    inner[starts] = False
    inner = inner[1:]  # row i + 1 continues the trial of row i
    keep = []
    for c in extra:
        codes = pd.factorize(part[c], use_na_sentinel=True)[0]
        if np.array_equal(codes[1:][inner], codes[:-1][inner]):
            keep.append(c)
    table = part[keep].iloc[starts]
    table.index = ids
    return table


def _part_set(part, table, spec):
    trial, time, quat = spec
    return TrajectorySet.from_frame(_as_long(part, trial), trial=trial, time=time, quat=quat,
                                    trials=table.iloc[:, :0])


def _by_trial(ddf, trial):
    """``ddf`` with every trial in one partition: one hash shuffle on the trial column.

    ``shuffle(on=trial)`` sends each row to the partition of its trial id's
    hash, whatever the input's layout (a trial cut across files, rows
    alternating between files, a trial continued in a third file): unlike
    ``set_index``, which on parquet input may keep the partitions as they
    are when it believes them sorted.  The shuffle method follows the
    scheduler active when the set is opened: dask's choice (peer to peer)
    under a distributed client, task-based otherwise (the synchronous or
    local schedulers, even with a client open); later computations on the
    set should use the same kind of scheduler.
    """
    if trial == ddf.index.name:  # an index without known divisions
        ddf = ddf.reset_index()
    return ddf.shuffle(on=trial, npartitions=ddf.npartitions, shuffle_method=_shuffle_method())


def _shuffle_method():
    scheduler = dask.base.get_scheduler()
    owner = getattr(scheduler, "__self__", None)
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - distributed is part of the extra
        return "tasks"
    return None if isinstance(owner, Client) else "tasks"


def _sparse_sum(codes, X):
    """``(levels, sums)``: the sums of the rows of ``X`` by code, for the codes present."""
    u, inv = np.unique(codes, return_inverse=True)
    if not len(u):
        return u, np.zeros((0,) + X.shape[1:])
    return u, _errors.group_sum(inv.astype(np.intp), len(u), X)


def _add_sparse(*parts):
    codes = np.concatenate([p[0] for p in parts])
    sums = np.concatenate([p[1] for p in parts])
    return _sparse_sum(codes, sums)


def _add(*parts):
    """Sum of tuples of arrays (and of lists of sparse sums), elementwise."""
    out = []
    for items in zip(*parts):
        if isinstance(items[0], list):
            out.append([_add_sparse(*x) for x in zip(*items)])
        else:
            out.append(sum(items[1:], items[0]))
    return tuple(out)


def _curves_and_points(ts, n_points, degrees, avg=None):
    if avg is None:
        sets = ts._residual_sets(("empirical",), n_points, beta=False)
    else:  # the average profile of the whole set, not of this partition
        ts._cache[("average", n_points)] = avg
        sets = ts._residual_sets(("empirical", "average"), n_points, beta=False)
    Z, t = sets[0].tangent, sets[0].t
    P = bezier.fit_degrees(Z, t, degrees)
    Y = np.concatenate([P[d].reshape(len(Z), -1) for d in degrees], axis=1)
    return Z, Y, P, t, (sets[1].tangent if avg is not None else None)


def _pass_moments(part, table, spec, n_points, degree, basis, n_knots, X):
    ts = _part_set(part, table, spec)
    sr = ts.slerp_residuals(n_points, "empirical")
    P = bezier.fit_curves(sr.tangent, degree, t=sr.t, basis=basis, n_knots=n_knots)
    Y = P.reshape(len(P), -1)
    return X.T @ Y, Y.T @ Y, Y.sum(axis=0), sr.alpha.sum(axis=0)


def _tree(parts, combine):
    """Tree reduction of delayed values by ``combine(*values)``."""
    parts = list(parts)
    while len(parts) > 1:
        parts = [dask.delayed(combine)(*parts[i:i + _SPLIT_EVERY])
                 for i in range(0, len(parts), _SPLIT_EVERY)]
    return parts[0]


# --------------------------------------------------------------------------
# opening: what the client learns of each partition


def _scan_info(scan):
    """What the client keeps of a partition's scan: count, smallest and largest
    id, the lifted columns and one id of each type (never the ids)."""
    ids, table = scan
    cols = [] if table is None else list(table.columns)
    if not len(ids):
        return 0, None, None, cols, {}
    if pd.api.types.infer_dtype(ids, skipna=False) in ("mixed", "mixed-integer"):
        first = {}
        for v in ids:
            first.setdefault(type(v).__name__, v)
    else:
        v = ids[:1].tolist()[0]
        first = {type(v).__name__: v}
    return len(ids), ids[0], ids[-1], cols, first


def _ids_unique(*scans):
    return bool(pd.Index(np.concatenate([np.asarray(s[0]) for s in scans])).is_unique)


def _scan_table(scan, common):
    """A partition's trial table (index = its sorted ids, the columns common to all)."""
    ids, table = scan
    if table is None:
        return pd.DataFrame(index=ids)
    return table if list(table.columns) == common else table[common]  # no copy if it can


def _index_of(table):
    return table.index[:0]


def _ranks(table, *tables):
    """Positions of a partition's trials in the sorted order of every trial id."""
    ids = np.asarray(table.index)
    return sum(np.searchsorted(np.asarray(t.index), ids) for t in tables)


def _positions(n, start):
    return start + np.arange(n, dtype=np.int64)


# --------------------------------------------------------------------------
# Table 1 on the workers: codes, cells, predictions


_FOLDS = {}  # per worker process: the k-fold split of every trial (one per (n, k, seed))


def _kfold(n, k, seed):
    key = (n, k, seed)
    if key not in _FOLDS:
        _FOLDS.clear()
        _FOLDS[key] = _errors.cv_folds(n, k, seed)
    return _FOLDS[key]


def _local_codes(table, keys):
    """:func:`orientreg._groups.level_codes` of a partition's table for every ``(key, what)``."""
    return [level_codes(table, key, what) for key, what in keys]


def _local_levels(local):
    return [levels for _, levels in local]


def _global_codes(local, names, levels, kfold, pos):
    """The partition's codes against the levels of the whole set, by name
    (``zero`` and, for k-fold cross-validation, ``fold`` too)."""
    codes = {}
    for name, (c, lv), glob in zip(names, local, levels):  # int32: 4 bytes per trial and code
        codes[name] = glob.get_indexer(lv).astype(np.int32)[c]
    n = len(local[0][0])
    codes["zero"] = np.zeros(n, dtype=np.int32)  # calloc'd: no memory until written
    if kfold is not None:
        codes["fold"] = _kfold(*kfold)[pos]
    return codes


def _alias(codes, aliases):
    for name, to in aliases.items():
        codes[name] = codes[to]
    return codes


def _group_counts(codes, sizes):
    return tuple(np.bincount(codes[name], minlength=k) for name, k in sizes)


def _family_keys(codes, fam):
    g, h, H = fam
    return codes[g].astype(np.int64) * H + codes[h]


def _fine_keys(codes, fams, part):
    """Per family of cells, the keys present in the partition, their counts and its index."""
    out = {}
    for name, fam in fams.items():
        u, c = np.unique(_family_keys(codes, fam), return_counts=True)
        out[name] = (u, c.astype(np.int64), np.full(len(u), part, dtype=np.int64),
                     np.ones(len(u), dtype=np.int64))
    return out


def _merge_keys(*parts):
    """Cells of several partitions merged: counts summed, first partition, partitions."""
    out = {}
    for name in parts[0]:
        u, c, first, n_parts = (np.concatenate(x) for x in zip(*[p[name] for p in parts]))
        uu, inv = np.unique(u, return_inverse=True)
        inv = inv.ravel()
        cc = np.zeros(len(uu), dtype=np.int64)
        np.add.at(cc, inv, c)
        pp = np.zeros(len(uu), dtype=np.int64)
        np.add.at(pp, inv, n_parts)
        ff = np.full(len(uu), np.iinfo(np.int64).max)
        np.minimum.at(ff, inv, first)
        out[name] = (uu, cc, ff, pp)
    return out


def _fine_summary(root, fams, counts, names):
    """What the client needs of the cells: those spanning partitions (keys, counts,
    first partition), the levels of each fold family with every trial in one fold
    (``lost``), and the number of replicate pairs (``counts``: the counts by level
    of each grouping ``names``)."""
    n_g = dict(zip(names, counts))
    out = {}
    for name, (u, c, first, n_parts) in root.items():
        split = n_parts > 1
        entry = {"split": (u[split], c[split], first[split])}
        g, _, H = fams[name]
        if name == "W":
            entry["pairs"] = int(np.sum(c == 2))
        else:
            gc = u // H
            entry["lost"] = np.unique(gc[c == n_g[g][gc]])
        out[name] = entry
    return out


def _request_rows(codes, how, split):
    """Codes of a sum request on one partition: ``(codes, rows)`` (rows None: all)."""
    kind, name = how
    if kind == "code":
        return codes[name], None
    keys = _family_keys(codes, split[name][1])
    rows = np.flatnonzero(np.isin(keys, split[name][0]))
    return keys[rows], rows


def _trim_heap():
    """Hand the heap's free memory back to the system (glibc's ``malloc_trim``; elsewhere nothing).

    Called after each partition's pass on the workers: with glibc's dynamic
    thresholds (see the module's notes on ``MALLOC_TRIM_THRESHOLD_``) the
    passes' numpy temporaries come from the heap, whose freed memory would
    otherwise stay resident between and around the persisted blocks.
    """
    global _MALLOC_TRIM
    if _MALLOC_TRIM is None:
        try:
            _MALLOC_TRIM = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
        except (OSError, AttributeError):  # pragma: no cover - not glibc
            _MALLOC_TRIM = False
    if _MALLOC_TRIM:
        _MALLOC_TRIM(0)


_MALLOC_TRIM = None


def _pass_sums(*args):
    """:func:`_sums_of_part`, then the freed memory returned (:func:`_trim_heap`)."""
    out = _sums_of_part(*args)
    _trim_heap()
    return out


def _pass_distances(*args):
    """:func:`_distances_of_part`, then the freed memory returned (:func:`_trim_heap`)."""
    out = _distances_of_part(*args)
    _trim_heap()
    return out


def _sums_of_part(part, table, spec, n_points, degrees, codes, shared):
    """Speed-profile sums and group sums of the curves ``Z`` and control points ``Y``."""
    requests, split = shared
    ts = _part_set(part, table, spec)
    on_grid = grid_profiles(ts._cached_speed_profiles(), ts.offsets, n_points)
    Z, Y = _curves_and_points(ts, n_points, degrees)[:2]
    X = {"Z": Z, "Y": Y}
    out = []
    for src, how in requests:
        c, rows = _request_rows(codes, how, split)
        out.append(_sparse_sum(c, X[src] if rows is None else X[src][rows]))
    return on_grid.sum(axis=0), out


class _FineValues:
    """The values of a group mean out of sample whose cells are (group, fold):
    ``(S_g - S_gf) / (n_g - n_gf)``, resolved on each partition from its own
    cells' sums (those spanning partitions come summed from the first pass)."""

    def __init__(self, S_g, n_g, fam, split, cols=None, shape=None):
        self.S_g, self.n_g, self.fam, self.split = S_g, n_g, fam, split
        self.cols, self.shape = cols, shape

    def by_degree(self, degrees):
        out, a = [], 0
        for d in degrees:
            b = a + 3 * (d - 1)
            keys, S, n = self.split
            out.append(_FineValues(self.S_g[:, a:b], self.n_g, self.fam, (keys, S[:, a:b], n),
                                   (a, b), (d - 1, 3)))
            a = b
        return out

    def resolve(self, codes, Y):
        """``(values, index)`` of the partition's trials."""
        g, _, H = self.fam
        keys = _family_keys(codes, self.fam)
        u, inv = np.unique(keys, return_inverse=True)
        inv = inv.ravel().astype(np.intp)
        a, b = self.cols
        S_c = _errors.group_sum(inv, len(u), Y[:, a:b])
        n_c = np.bincount(inv, minlength=len(u))
        skeys, sS, sn = self.split
        at = np.searchsorted(skeys, u)
        hit = (at < len(skeys)) & (skeys[np.minimum(at, len(skeys) - 1)] == u) if len(skeys) \
            else np.zeros(len(u), dtype=bool)
        S_c[hit] = sS[at[hit]]
        n_c[hit] = sn[at[hit]]
        gc = u // H
        S = self.S_g[gc] - S_c
        values = S / (self.n_g[gc] - n_c).reshape(-1, 1)
        return values.reshape((len(u),) + self.shape), inv


def _resolve(spec, codes, P, Y):
    """A prediction of Table 1 on one partition's trials."""
    kind, values, index = spec
    if kind == "own":
        return _errors.Prediction(P[values])
    if isinstance(values, _FineValues):
        v, inv = values.resolve(codes, Y)
        return _errors.Prediction(v, inv)
    u, inv = np.unique(codes[index if isinstance(index, str) else index[1]], return_inverse=True)
    return _errors.Prediction(values[u], inv.ravel().astype(np.intp), curves=kind == "curves")


def _distances_of_part(part, table, spec, n_points, degrees, avg, codes, shared, part_index):
    """Distances of every trial to each prediction, shape (n_trials, n_preds + 2), and
    the series of the medians: ``(column, codes, offset)`` per series (``_series``)."""
    preds, layout, (w_fam, w_keys, w_counts, w_first, w_sums) = shared
    ts = _part_set(part, table, spec)
    Z, Y, P, t, Zavg = _curves_and_points(ts, n_points, degrees, avg)
    built = [_resolve(s, codes, P, Y) for s in preds]
    out = np.column_stack(_errors.distances(Z, t, built) + _errors.distances(Zavg, t, [_errors.origin(Zavg)])
                          + [np.full(len(Z), np.nan)])
    # replicate pairs: cells (subject, task) of exactly two trials
    keys = _family_keys(codes, w_fam)
    u, first, inv, cnt = np.unique(keys, return_index=True, return_inverse=True,
                                   return_counts=True)
    inv = inv.ravel().astype(np.intp)
    at = np.searchsorted(w_keys, u)
    split = (at < len(w_keys)) & (w_keys[np.minimum(at, max(len(w_keys) - 1, 0))] == u) \
        if len(w_keys) else np.zeros(len(u), dtype=bool)
    total = cnt.copy()
    total[split] = w_counts[at[split]]
    pair = total == 2
    chosen = np.zeros(len(u), dtype=bool)  # this partition measures the pair
    chosen[pair & ~split] = True
    chosen[pair & split] = w_first[at[pair & split]] == part_index
    rows = first[chosen]
    S = _errors.group_sum(inv, len(u), Z)[chosen]
    S[split[chosen]] = w_sums[at[chosen & split]]
    if len(rows):
        out[rows, -1] = _errors.distances(Z[rows], t, [_errors.Prediction(
            0.5 * S, np.arange(len(rows)), curves=True)])[0]
    is_first = np.full(len(Z), -1, dtype=np.int8)
    is_first[rows] = 0
    series = dict(codes, is_first=is_first)
    return out, [(c, series[name], o) for c, name, o in layout]


class _PartLayout:
    """The groupings of Table 1 with their codes on the workers (a
    :class:`orientreg._errors.Table1Plan` layout).

    Made by passes over the partitions' trial tables only (no frames): the
    levels of subject, task and the folds (the union of each partition's
    levels), the codes of every trial (persisted, one dict per partition),
    the counts by level, and, for the cells (subject, task) and (group,
    fold), those that span partitions; everything else about a cell is
    computed where its trials are.  The client holds arrays by level and
    by split cell, none by trial.
    """

    def __init__(self, dts, subject, task, cv, seed):
        self.n = n = dts.n_trials
        full = [i for i in range(len(dts._counts)) if dts._counts[i]]
        cols = None
        keys, names = [], []

        def source(key, what):
            nonlocal cols
            if isinstance(key, str):
                cols = dts._columns() if cols is None else cols
                if key not in cols:
                    raise ValueError(f"column {key!r} not in the trial table; columns are {cols}")
                return [(key, what)] * len(full)
            values = np.asarray(key)  # one label per trial, in the order of .trials
            if values.shape != (n,):
                raise ValueError(f"{what} labels must have shape ({n},); got {values.shape}")
            return [(values[dts._pos[i]], what) for i in full]

        keys.append(source(subject, "subject"))
        names.append("subject")
        keys.append(source(task, "task"))
        names.append("task")
        aliases, kfold, self.folds = {}, None, None
        if cv is not None:
            if isinstance(cv, (int, np.integer)) and not isinstance(cv, bool):
                k = int(cv)
                _errors.check_folds(n, k)
                kfold = (n, k, seed)
                names_f, desc = range(k), f"{k}-fold cross-validation (seed {seed})"
            elif isinstance(cv, str):
                col = {"subject": subject, "task": task}.get(cv, cv)
                word = cv if cv in ("subject", "task") else col
                desc = f"leave one {word} out"
                if isinstance(col, str) and col in (subject, task):
                    aliases["fold"] = "subject" if col == subject else "task"
                else:
                    keys.append(source(col, "cv"))
                    names.append("fold")
            else:
                keys.append(source(cv, "cv fold"))
                names.append("fold")
                desc = "leave one fold out (given folds)"
        local = dask.persist(*[dask.delayed(_local_codes)(dts._tables[i], [k[q] for k in keys])
                               for q, i in enumerate(full)])
        parts = dask.compute(*[dask.delayed(_local_levels)(x) for x in local])
        levels = []
        for q, name in enumerate(names):
            lv = [p[q] for p in parts]
            label = lv[0].name
            levels.append(pd.Index(pd.factorize(np.concatenate([x.to_numpy() for x in lv]),
                                                sort=True)[1], name=label))
        self.subject, self.task = ("subject", levels[0]), ("task", levels[1])
        if cv is not None:
            if kfold is None:
                fold_levels = levels[names.index("fold")] if "fold" in names else \
                    levels[names.index(aliases["fold"])]
                names_f = fold_levels
            if len(names_f) < 2:
                raise ValueError(f"cross-validation needs at least two folds; {desc} gives "
                                 f"{len(names_f)}")
            self.folds = _errors.Folds(None, names_f, desc)
        pos = dts._positions_of(full) if kfold is not None else [None] * len(full)
        codes = [dask.delayed(_alias)(dask.delayed(_global_codes)(x, names, levels, kfold, p),
                                      aliases) for x, p in zip(local, pos)]
        self.codes = list(dask.persist(*codes))
        del local
        S, J = len(levels[0]), len(levels[1])
        sizes = [("zero", 1), ("subject", S), ("task", J)]
        F = None if self.folds is None else len(self.folds.names)
        if F is not None:
            sizes.append(("fold", F))
        counts = _tree([dask.delayed(_group_counts)(c, sizes) for c in self.codes], _sum)
        # cells: replicate pairs (subject, task); (group, fold) out of sample
        self.fams = {"W": ("subject", "task", J)}
        if F is not None:
            for g in ("subject", "task"):
                self.fams[g] = (g, "fold", F)
        root = _tree([dask.delayed(_fine_keys)(c, self.fams, q) for q, c in enumerate(self.codes)],
                     _merge_keys)
        names = [name for name, _ in sizes]
        counts, self.cells = dask.compute(  # one round trip for both
            counts, dask.delayed(_fine_summary)(root, self.fams, counts, names))
        self.group_counts = dict(zip(names, counts))
        self.n_pair_cells = self.cells["W"]["pairs"]
        self.zero = "zero"
        self.split = {name: (e["split"][0], self.fams[name]) for name, e in self.cells.items()}

    def means(self, g, n_groups, folds, what, levels=None):
        return _PartMeans(self, g, n_groups, folds, what, levels)


class _PartMeans:
    """:class:`orientreg._errors.GroupMeans` of the dask path: the same values
    (in sample; out of sample, ``(S_g - S_gf) / (n_g - n_gf)``), from sums
    by level (reduced to the client) and, for the cells (group, fold), sums
    made where the cells' trials are (:class:`_FineValues`)."""

    def __init__(self, layout, g, n_groups, folds, what, levels=None):
        self.folds, self._g = folds, g
        n_g = layout.group_counts[g]
        self._fine = None
        if folds is None:
            self.sums_needed = [(("code", g), n_groups)]
            self.index, self._rest = ("code", g), n_g
            return
        if g == "zero":  # the cells are the folds
            n_f = layout.group_counts["fold"]
            self.sums_needed = [(("code", "zero"), 1), (("code", "fold"), len(n_f))]
            self._cell_g = np.zeros(len(n_f), dtype=np.intp)
            self.index, self._rest = ("code", "fold"), n_g[self._cell_g] - n_f
            return
        cells = layout.cells[g]
        if len(cells["lost"]):
            raise _errors.not_applicable(what, folds, cells["lost"], n_groups, levels)
        self.sums_needed = [(("code", g), n_groups), (("split", g), None)]
        self.index = ("cell", g)
        self._fine = (n_g, layout.fams[g], cells["split"])

    def values(self, sums):
        if self._fine is not None:
            n_g, fam, (keys, counts, _) = self._fine
            u, S = sums[1]
            full = np.zeros((len(keys),) + S.shape[1:])
            full[np.searchsorted(keys, u)] = S
            return _FineValues(sums[0], n_g, fam, (keys, full, counts))
        S = sums[0] if self.folds is None else sums[0][self._cell_g] - sums[1]
        return S / self._rest.reshape((-1,) + (1,) * (S.ndim - 1))


# --------------------------------------------------------------------------
# exact medians of values that stay in the partitions

#: Bins per group and level of the selection's histograms.
_MEDIAN_BINS = 4096
#: Values per group brought to the client at the end of a selection: a group
#: whose bins around the median hold more is narrowed by one more histogram.
_MEDIAN_GATHER = 65536
#: Histogram levels at most (each divides the candidates' range by _MEDIAN_BINS).
_MEDIAN_LEVELS = 8


def _series(block, requests):
    """``(x, sid)`` of one partition: every request's values and series ids.

    ``block`` (n_p, C) holds the partition's values; request ``r`` is
    ``(column, codes, offset)``: row ``i`` is in series ``offset + codes[i]``
    of column ``column``, or in none when ``codes[i] < 0``.
    """
    xs, ids = [], []
    for col, codes, offset in requests:
        keep = codes >= 0
        xs.append(block[keep, col])
        ids.append(codes[keep].astype(np.intp) + offset)
    if not xs:
        return np.zeros(0), np.zeros(0, dtype=np.intp)
    return np.concatenate(xs), np.concatenate(ids).astype(np.intp)


def _members(x, sid, levels):
    """Which of ``x`` are still candidates: inside the kept bins of every level so far."""
    keep = np.ones(len(x), dtype=bool)
    for lo, scale, b_lo, b_hi in levels:
        b = _bin(x, sid, lo, scale)
        keep &= (b >= b_lo[sid]) & (b <= b_hi[sid])
    return keep


def _bin(x, sid, lo, scale):
    """The bin of every value in its series' histogram (the same arithmetic everywhere)."""
    b = np.floor((x - lo[sid]) * scale[sid])
    return np.clip(np.nan_to_num(b), 0, _MEDIAN_BINS - 1).astype(np.intp)


def _select_range(part, n_series, levels):
    """Count, minimum and maximum of the candidates of every series in one partition
    (``part``: its ``(block, requests)``)."""
    x, sid = _series(*part)
    keep = _members(x, sid, levels)
    x, sid = x[keep], sid[keep]
    lo = np.full(n_series, np.inf)
    hi = np.full(n_series, -np.inf)
    np.minimum.at(lo, sid, x)
    np.maximum.at(hi, sid, x)
    return np.bincount(sid, minlength=n_series), lo, hi


def _select_hist(part, n_series, levels, lo, scale):
    """Histogram (n_series, bins) of the candidates of every series in one partition."""
    x, sid = _series(*part)
    keep = _members(x, sid, levels)
    x, sid = x[keep], sid[keep]
    flat = sid * _MEDIAN_BINS + _bin(x, sid, lo, scale)
    return np.bincount(flat, minlength=n_series * _MEDIAN_BINS).reshape(n_series, _MEDIAN_BINS)


def _select_values(part, levels, want):
    """The candidates of the series ``want`` (a mask) themselves, with their series ids."""
    x, sid = _series(*part)
    keep = _members(x, sid, levels) & want[sid]
    return x[keep], sid[keep]


def _add_range(*parts):
    return (sum(p[0] for p in parts), np.minimum.reduce([p[1] for p in parts]),
            np.maximum.reduce([p[2] for p in parts]))


def _concat_values(*parts):
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def _exact_medians(blocks, requests, n_series):
    """Exact medians of series of values held in delayed blocks, by selection.

    The values never reach the client together: a pass counts every series
    and finds its range, one histogram pass (``_MEDIAN_BINS`` bins per
    series, summed by a tree reduction) locates the bins holding the two
    middle order statistics, and a last pass brings only the values in those
    bins to the client, where they are sorted and the middle ones picked.  A
    series whose middle bins hold more than ``_MEDIAN_GATHER`` values (heavy
    ties or a long tail) is narrowed by another histogram of those bins
    first, after a pass finding the remaining candidates' range (when every
    series' middle bins are small enough that pass is skipped: three passes
    in all).  The result is :func:`numpy.median` of each series exactly: the
    same two order statistics, averaged the same way.

    Parameters
    ----------
    blocks : list of dask.delayed
        One (n_p, C) float array per partition (persisted: every pass reads
        them); with ``requests`` None, one delayed ``(block, requests)`` pair
        per partition (each pass's task then reads the pair where it is, with
        no task to take it apart).
    requests : list of list or None
        Per block, the ``(column, codes, offset)`` of :func:`_series`.
    n_series : int

    Returns
    -------
    medians : ndarray, shape (n_series,)
        NaN for an empty series.
    counts : ndarray, shape (n_series,)
    """
    S = int(n_series)
    if S == 0:
        return np.zeros(0), np.zeros(0, dtype=np.intp)
    levels = []
    parts = blocks if requests is None else [(b, r) for b, r in zip(blocks, requests)]

    def run(fn, combine, *args):
        return _tree([dask.delayed(fn)(p, *args) for p in parts], combine).compute()

    n, lo, hi = run(_select_range, _add_range, S, [])
    k = np.stack([(n - 1) // 2, n // 2], axis=1)  # the two middle ranks (0-based)
    below = np.zeros(S, dtype=np.int64)  # candidates' rank offset: values ruled out below
    left = n.copy()  # candidates per series
    out = np.full((S, 2), np.nan)
    live = n > 0
    while True:
        same = live & (lo == hi)  # every candidate equal: that is the answer
        out[same] = lo[same, None]
        live &= ~same
        if not live.any() or left[live].max() <= _MEDIAN_GATHER or len(levels) == _MEDIAN_LEVELS:
            break
        width = np.where(live, hi - lo, 1.0)
        scale = np.where(live, _MEDIAN_BINS / width, 0.0)
        base = np.where(live, lo, 0.0)
        h = run(_select_hist, _sum, S, levels, base, scale)
        cum = np.cumsum(h, axis=1)
        r = k - below[:, None]  # ranks among the candidates
        # per series, searchsorted(cum, rank, side="right"): the bins of the two ranks
        b_lo = (cum <= r[:, :1]).sum(axis=1)
        b_hi = (cum <= r[:, 1:]).sum(axis=1)
        b_lo = np.where(live, np.minimum(b_lo, _MEDIAN_BINS - 1), 0)
        b_hi = np.where(live, np.minimum(b_hi, _MEDIAN_BINS - 1), _MEDIAN_BINS - 1)
        rows = np.arange(S)
        below = below + np.where(live, cum[rows, b_lo] - h[rows, b_lo], 0)
        left = np.where(live, cum[rows, b_hi] - cum[rows, b_lo] + h[rows, b_lo], left)
        levels.append((base, scale, b_lo, b_hi))
        if left[live].max() <= _MEDIAN_GATHER:  # the values pass follows
            break
        # the candidates' range, for the next level (tighter than the bin edges)
        _, lo2, hi2 = run(_select_range, _add_range, S, levels)
        lo, hi = np.where(live, lo2, lo), np.where(live, hi2, hi)
    if live.any():
        x, sid = run(_select_values, _concat_values, levels, live)
        order = np.lexsort((x, sid))
        x, sid = x[order], sid[order]
        start = np.searchsorted(sid, np.arange(S))
        for j in range(2):
            pos = start + k[:, j] - below
            out[live, j] = x[pos[live]]
    return 0.5 * (out[:, 0] + out[:, 1]), n


# --------------------------------------------------------------------------
# the set


class DaskTrajectorySet:
    """Trajectories in a dask DataFrame, every trial in one partition.

    Made by :func:`read_parquet` or :func:`from_dask_dataframe`.

    Attributes
    ----------
    frame : dask.dataframe.DataFrame
        The long frame, partitions aligned with trials.
    trials : pandas.DataFrame
        One row per trial, index = trial id, sorted (the order of
        :meth:`orientreg.TrajectorySet.from_frame` on the whole frame).
    n_trials : int
    repartitioned : bool
        Whether opening the set needed a shuffle.
    """

    def __init__(self, ddf, trial="trial", time="time", quat=QUAT_COLUMNS, trials=None):
        if not isinstance(ddf, dd.DataFrame):
            raise ValueError(f"expected a dask DataFrame; got {type(ddf).__name__}")
        quat = tuple(quat)
        if len(quat) != 4:
            raise ValueError(f"quat must name 4 columns (x, y, z, w); got {quat}")
        cols = list(ddf.columns) + ([ddf.index.name] if ddf.index.name else [])
        missing = [c for c in (trial, time, *quat) if c not in cols]
        if missing:
            raise ValueError(f"frame is missing columns {missing}")
        self._spec = (trial, time, quat)
        self.repartitioned = False
        if not self._scan(ddf, trials):  # a trial spans partitions: one shuffle by trial id
            ddf = _by_trial(ddf, trial)
            self.repartitioned = True
            if not self._scan(ddf, trials):  # pragma: no cover - a hash shuffle keeps equal keys together
                raise RuntimeError("the shuffle by trial id left a trial in two partitions")
        self.frame = ddf

    def _scan(self, ddf, trials):
        """Check that the partitions hold whole trials; keep each one's trial table.

        Returns False when a trial id occurs in two partitions.  The trial
        ids and the lifted trial tables stay where they were computed (one
        persisted table per partition); the client receives per partition
        its count, smallest and largest id, column names and one id of each
        type.  Disjoint id ranges prove the ids unique; otherwise a task on
        the workers compares them all (one bool comes back).
        """
        trial, time, quat = self._spec
        lift = (time, quat) if trials is None else None
        scans = dask.persist(*[dask.delayed(_scan)(p, trial, lift) for p in ddf.to_delayed()])
        info = dask.compute(*[dask.delayed(_scan_info)(s) for s in scans])
        examples = []  # (type name, partition, id): one of each type per partition
        for i, (_, _, _, _, first) in enumerate(info):
            examples += [(k, i, v) for k, v in first.items()]
        kinds = {k for k, _, _ in examples}
        if len(kinds) > 1 and pd.api.types.infer_dtype(
                [v for _, _, v in examples], skipna=False) in ("mixed", "mixed-integer"):
            first = {}
            for k, i, v in examples:
                first.setdefault(k, (i, v))
            seen = ", ".join(f"{k} ({v!r} in partition {i})" for k, (i, v) in first.items())
            raise ValueError(
                f"column {trial!r} holds trial ids of several types across the files or "
                f"partitions: {seen}; give every file one type (all text or all integers)"
            )
        counts = np.array([x[0] for x in info], dtype=np.int64)
        if not counts.sum():
            raise ValueError("the frame holds no trials (every partition is empty)")
        full = [i for i in range(len(info)) if counts[i]]
        by_min = sorted(full, key=lambda i: info[i][1])
        disjoint = all(info[a][2] < info[b][1] for a, b in zip(by_min[:-1], by_min[1:]))
        if not disjoint and not dask.delayed(_ids_unique)(*[scans[i] for i in full]).compute():
            return False
        self._counts = counts
        # the first position of every partition in the sorted order, when the
        # ranges are disjoint (None: positions are ranks, computed on the workers)
        self._starts = None
        if disjoint:
            self._starts = np.zeros(len(info), dtype=np.int64)
            self._starts[by_min] = np.cumsum(counts[by_min]) - counts[by_min]
        self._trials = None
        if trials is None:
            common = [c for c in info[full[0]][3] if all(c in info[i][3] for i in full)]
            self._tables = list(dask.persist(*[dask.delayed(_scan_table)(s, common)
                                               for s in scans]))
        else:  # the user's table is in memory already: align it there
            ids = [x[0] for x in dask.compute(*scans)]
            order = pd.Index(np.concatenate([np.asarray(x) for x in ids]), name=trial).sort_values()
            table = align_trials(trials, order, trial)
            self._trials = table
            self._tables = [dask.delayed(table.loc[x], pure=True) for x in ids]
        self.n_trials = int(counts.sum())
        return True

    @property
    def trials(self):
        """The trial table, gathered from the workers at the first use (one row per trial).

        :meth:`error_table` does not need it on the client; :meth:`fit`,
        :meth:`fit_mixed` and :meth:`slerp_residuals` do (their designs are
        built in memory).
        """
        if self._trials is None:
            table = pd.concat(dask.compute(*self._tables)).sort_index()
            self._trials = table
        return self._trials

    @property
    def _pos(self):
        """Positions in :attr:`trials` of each partition's trials (per-trial arrays, on the client)."""
        if getattr(self, "_pos_cache", None) is None:
            order = self.trials.index
            self._pos_cache = [order.get_indexer(t.index) for t in dask.compute(*self._tables)]
        return self._pos_cache

    def _columns(self):
        """Column names of the trial table (from one partition's table)."""
        if self._trials is not None:
            return list(self._trials.columns)
        i = int(np.flatnonzero(self._counts)[0])
        return list(dask.delayed(lambda t: list(t.columns))(self._tables[i]).compute())

    def __len__(self):
        return self.n_trials

    def __repr__(self):
        return (f"<DaskTrajectorySet: {self.n_trials} trials in "
                f"{self.frame.npartitions} partitions>")

    def _frames(self):
        """``(partition, its trial table)`` of every non-empty partition (delayed)."""
        return [(p, t) for p, t, n in zip(self.frame.to_delayed(), self._tables, self._counts) if n]

    def _positions_of(self, full):
        """Positions in the sorted order of the trials of partitions ``full`` (delayed, on the workers)."""
        if self._starts is not None:
            return [dask.delayed(_positions)(int(self._counts[i]), int(self._starts[i]))
                    for i in full]
        tables = [self._tables[i] for i in full]
        return [dask.delayed(_ranks)(t, *tables) for t in tables]

    def _tasks(self, fn, *args, per_part=()):
        """One delayed ``fn(part, table_p, spec, *args, *per_part[i])`` per non-empty partition."""
        # the kernels use no covariates (their codes and designs come with
        # ``per_part``); ``_part_set`` keeps the table's ids only
        return [dask.delayed(fn)(p, table, self._spec, *args, *[x[i] for x in per_part])
                for i, (p, table) in enumerate(self._frames())]

    # ------------------------------------------------------------------ residuals
    def average_profile(self, n_points=50):
        """The average speed profile on the grid, by a tree reduction (one pass).

        Returns
        -------
        ndarray, shape (n_points,)
            The mean over trials of the empirical profiles resampled to the
            grid: the ``speed="average"`` of the in-memory set.
        """
        parts = self._tasks(_profile_sum, n_points)
        return _tree(parts, _sum).compute() / self.n_trials

    def slerp_residuals(self, n_points=50, speed="empirical"):
        """Slerp-residual curves of every trial, as a lazy dask DataFrame.

        Parameters
        ----------
        n_points : int, default 50
        speed : {"empirical", "average", "beta"}
            As in :meth:`orientreg.TrajectorySet.slerp_residuals`;
            ``"average"`` first computes the average profile of the whole
            set (:meth:`average_profile`, one pass).

        Returns
        -------
        dask.dataframe.DataFrame
            One row per trial (index = trial id, sorted within each
            partition; partitions in their order, so after the shuffle of
            a set whose trials spanned partitions ``.compute().sort_index()``
            gives the in-memory order), columns ``duration``,
            ``n_frames`` then the curve flattened by grid point and
            coordinate: ``x0, y0, z0, x1, ...``, so that
            ``out.iloc[:, 2:].to_numpy().reshape(-1, n_points, 3)`` is the
            in-memory ``SlerpResiduals.tangent``.  Each partition is
            :meth:`TrajectorySet.slerp_residuals` of its trials (built by
            ``dask.dataframe.from_delayed`` with explicit ``meta``).
        """
        if speed not in ("empirical", "average", "beta"):
            raise ValueError(f"speed must be 'empirical', 'average' or 'beta'; got {speed!r}")
        n_points = check_n_points(n_points)
        avg = self.average_profile(n_points) if speed == "average" else None
        cols = ["duration", "n_frames"] + [f"{c}{k}" for k in range(n_points) for c in "xyz"]
        meta = pd.DataFrame({c: pd.Series(dtype=float) for c in cols})
        meta["n_frames"] = meta["n_frames"].astype(np.int64)
        meta.index = dask.delayed(_index_of)(self._frames()[0][1]).compute().rename(self._spec[0])
        parts = self._tasks(_residual_frame, n_points, speed, avg, cols)
        return dd.from_delayed(parts, meta=meta, verify_meta=False)

    # ------------------------------------------------------------------ Table 1
    def error_table(self, subject="subject", task="task", degrees=(2, 3, 4), n_points=50,
                    cv=None, seed=0):
        """The paper's Table 1, equal to :func:`orientreg.error_table` on the same data.

        Parameters
        ----------
        subject, task, degrees, n_points, cv, seed
            As in :func:`orientreg.error_table` (formula ``models`` are not
            available here).  Labels given as arrays (one per trial, in the
            order of :attr:`trials`) are sliced on the client; give column
            names to keep every per-trial array on the workers.

        Returns
        -------
        ErrorTable
            The same class, rows, columns, counts and notes as in memory.

        Notes
        -----
        No per-trial array reaches or leaves the client.  A pass over the
        partitions' trial tables makes the codes of every trial on the
        workers (persisted) and sends the client the levels, the counts by
        level and the cells (subject x task, group x fold) that span
        partitions (``_PartLayout``).  Then two passes over the frames.
        The first sums, by partition and then by a tree reduction, the
        speed profiles (the average speed), the curves and control points
        by level (task, subject, fold) and by the cells that span
        partitions; the second rebuilds every prediction on each partition
        (the sums of the cells it holds whole are made there), measures
        every trial against it and keeps the distances in the partitions,
        whose medians are then selected exactly (``_exact_medians``).  What
        is summed, predicted and measured is the in-memory table's plan
        (``orientreg._errors.Table1Plan``): this path only supplies the
        codes, the sums and the distances.
        """
        m = check_n_points(n_points)
        layout = _PartLayout(self, subject, task, cv, seed)
        plan = _errors.Table1Plan(None, subject, task, degrees, m, cv, seed, layout=layout)
        degrees = plan.degrees
        split = layout.split
        w_keys, w_counts, w_first = layout.cells["W"]["split"]

        # first pass: the sums by level the plan asks for, those of the cells
        # spanning partitions, and the split replicate pairs' sums
        requests = [(src, how) for src, how, _ in plan.requests] + [("Z", ("split", "W"))]
        shared = dask.delayed((requests, split), pure=True)
        parts = [dask.delayed(_pass_sums)(p, tab, self._spec, m, degrees, codes, shared)
                 for (p, tab), codes in zip(self._frames(), layout.codes)]
        prof_sum, sums = _tree(parts, _add).compute()
        avg = prof_sum / layout.n
        dense = []
        for (_, how, k), (u, S) in zip(plan.requests, sums[:-1]):
            if how[0] == "split":
                dense.append((u, S))
                continue
            full = np.zeros((k,) + S.shape[1:])
            full[u] = S
            dense.append(full)
        u, S = sums[-1]
        w_sums = np.zeros((len(w_keys),) + S.shape[1:])
        w_sums[np.searchsorted(w_keys, u)] = S

        # the cells, in the order of the in-memory table; each keeps the
        # specification (kind, values, index) of its prediction
        cells = _errors.Cells(list(dg.TABLE1_ROWS), plan.cols)
        plan.predict(cells, dense, lambda kind, values, index: (kind, values, index))

        # one series per cell (one per task for Between Subject), the
        # average-speed slerp and the within-subject pairs
        layout_s, offset = [], 0
        for c, (_, _, _, by) in enumerate(cells.keys):
            name, k = ("zero", 1) if by is None else by
            layout_s.append((c, name, offset, k))
            offset += k
        nc = len(cells.preds)
        layout_s += [(nc, "zero", offset, 1), (nc + 1, "is_first", offset + 1, 1)]
        shared = dask.delayed((cells.preds, [(c, name, o) for c, name, o, _ in layout_s],
                               (layout.fams["W"], w_keys, w_counts, w_first, w_sums)), pure=True)
        # second pass: every distance of every trial; they stay in the partitions
        # (persisted: the selection reads them three times), only medians come back
        out = dask.persist(*[dask.delayed(_pass_distances)(
            p, tab, self._spec, m, degrees, avg, codes, shared, q)
            for q, ((p, tab), codes) in enumerate(zip(self._frames(), layout.codes))])
        med, cnt = _exact_medians(list(out), None, offset + 2)
        del out
        figures = [float(med[o]) if by is None else float(np.median(med[o:o + k]))
                   for (c, _, o, k), (_, _, _, by) in zip(layout_s, cells.keys)]
        n_pairs = int(cnt[offset + 1])
        plan.finish(cells, np.full(min(n_pairs, 1), med[offset + 1]),
                    lambda: float(med[offset]))
        cells.set_figures(figures)
        return dg.ErrorTable(*cells.tables(), pd.Series(plan.counts), plan.desc, cells.notes)

    # ------------------------------------------------------------------ regression
    def _moment_design(self, formula, degree, basis, n_knots, n_points, env):
        """A :class:`~orientreg.BezierRegression` with the design and no responses
        (``endog``, ``control_points`` None; ``data`` the trial table and grid)."""
        n_points = check_n_points(n_points)
        X = formula_design(formula, self.trials, "the trial table", env)
        return BezierRegression.from_design(_MomentData(self.trials, n_points), X, degree, basis,
                                            n_knots, formula)

    def fit(self, formula, degree=2, basis="bezier", n_knots=None, n_points=50):
        """Multivariate least squares of the control points, from sufficient statistics.

        Parameters
        ----------
        formula : str
            Right-hand side over :attr:`trials`, as in
            :meth:`orientreg.BezierRegression.from_formula`.
        degree, basis, n_knots
            As there.
        n_points : int, default 50
            Grid of the residual curves (empirical speed).

        Returns
        -------
        DaskBezierRegressionResults
            A :class:`~orientreg.BezierRegressionResults` equal to
            ``BezierRegression.from_formula(formula, sr, degree).fit()`` on
            ``sr = ts.slerp_residuals(n_points)`` in memory: ``params``,
            ``bse``, ``tvalues``, ``pvalues``, ``conf_int()``,
            ``cov_params()``, ``cov_resid``, ``rsquared``, ``mv_test()``,
            ``wald_test_terms()``, ``summary()``, ``predict()``,
            ``predict_trajectory()``; what needs per-trial curves raises
            (see :class:`DaskBezierRegressionResults`).

        Notes
        -----
        One pass: each partition sends ``X'Y`` and ``Y'Y`` of its trials,
        the sums of ``Y`` and of the speed profiles; ``X'X`` and ``n`` come
        from the design, which patsy builds on the trial table in memory.
        The estimates are statsmodels' formulas on these moments
        (:func:`orientreg.compat.multivariate_ls_from_moments`), so they
        equal the in-memory fit to rounding.  :meth:`summary` makes one more
        pass (its curve errors: four floats per trial).
        """
        import patsy

        mod = self._moment_design(formula, degree, basis, n_knots, n_points,
                                  patsy.EvalEnvironment.capture(1))
        Xa, n_points, k = mod.exog.to_numpy(), mod.data.n_points, mod.n_control
        parts = self._tasks(_pass_moments, n_points, degree, basis, n_knots,
                            per_part=([Xa[pos] for pos in self._pos if len(pos)],))
        XtY, YtY, Ysum, alpha_sum = _tree(parts, _sum).compute()
        res = DaskBezierRegressionResults._from_moments(mod, Xa.T @ Xa, XtY, YtY, Ysum,
                                                        alpha_sum / len(Xa))
        res._dts = self
        res._mean_points = (Ysum / len(Xa)).reshape(k, 3)
        res._train = self.trials[formula_columns(formula, self.trials.columns)]
        return res

    def fit_mixed(self, formula, groups=("subject", "subject:task"), degree=2, reml=True,
                  basis="bezier", n_knots=None, n_points=50, **fit_kw):
        """The multivariate mixed model of the control points, from per-cell sums.

        Parameters
        ----------
        formula : str
            Fixed effects, right-hand side over :attr:`trials`.
        groups : str or sequence of str, default ("subject", "subject:task")
            One or two nested grouping terms, as in
            :class:`orientreg.MixedBezierRegression`.
        degree, basis, n_knots
            As there.
        reml : bool, default True
            REML (default) or ML.
        n_points : int, default 50
            Grid of the residual curves (empirical speed).
        **fit_kw
            Further arguments of :meth:`orientreg.MixedBezierRegression.fit`
            (``maxiter``, ``tol_grad``, ``start``...).

        Returns
        -------
        DaskMixedBezierRegressionResults
            A :class:`~orientreg.MixedBezierRegressionResults` equal to
            ``MixedBezierRegression.from_formula(formula, sr, groups=groups,
            degree=degree).fit(reml=reml)`` on ``sr = ts.slerp_residuals(n_points)``
            in memory (the same starting values and, to rounding, the same
            sufficient statistics, so the same iterates): ``params``, ``bse``,
            ``cov_re``, ``cov_resid``, ``llf``, ``random_effects``,
            ``wald_test_terms()``, ``summary()``, ``predict()`` (marginal and
            conditional), ``prediction_cov()``, ``contrast_curve()``,
            ``simulate(..., within=False)``.  What needs per-trial curves or
            responses raises (see :class:`DaskMixedBezierRegressionResults`).

        Notes
        -----
        One pass.  The grouping codes and the design are built on the client
        from the trial table; every partition fits its trials' control
        points ``Y`` and sends, keyed by cell (the levels of the last
        grouping term), the sums of ``Y`` of its trials in each cell, and in
        all ``Xw' Y`` (``Xw`` the within-cell deviations of the design,
        shipped with the partition's task), ``sum (Y - m_f)' (Y - m_f)``
        about the partition's own cell means ``m_f``, and the speed-profile
        sum.  The tree reduction sums the cell sums by key (cells may span
        partitions); for a cell that does, the partition's part of it also
        travels unsummed, so that the client adds its between-part spread
        ``sum_f n_f (m_f - ybar_c)(m_f - ybar_c)'`` exactly (no difference of
        large sums).  Bytes moved: ``p`` floats per cell (``p = 3 (d - 1)``),
        ``p (p + k)`` per partition.  With a single grouping term the cells
        are the trials: every trial's ``p`` control points then travel to the
        client (``8 p`` bytes per trial, 72 MB for a million trials at degree
        4), which is what the model's per-cell statistics are.  The fit itself
        runs on the client, from the statistics, at the in-memory cost.
        """
        import patsy

        design = self._moment_design(formula, degree, basis, n_knots, n_points,
                                     patsy.EvalEnvironment.capture(1))

        def cell_moments(cell, n_cell, Xw):
            n_c = np.bincount(cell, minlength=n_cell).astype(float)
            part_of = np.empty(len(Xw), dtype=np.intp)
            for i, pos in enumerate(self._pos):
                part_of[pos] = i
            lo = np.full(n_cell, len(self._pos))
            hi = np.full(n_cell, -1)
            np.minimum.at(lo, cell, part_of)
            np.maximum.at(hi, cell, part_of)
            spans = lo != hi
            nonempty = [pos for pos in self._pos if len(pos)]
            parts = self._tasks(_pass_cell_moments, design.data.n_points, degree, basis, n_knots,
                                per_part=([cell[pos] for pos in nonempty],
                                          [Xw[pos] for pos in nonempty],
                                          [spans[np.unique(cell[pos])] for pos in nonempty]))
            (u, S), RR, Wxy, alpha_sum, (fu, fS, fn) = _tree(parts, _add_cells).compute()
            ysum = np.zeros((n_cell, S.shape[1]))
            ysum[u] = S
            d = fS / fn[:, None] - (ysum / n_c[:, None])[fu]  # part means about their cell's mean
            Wyy = RR + (d * fn[:, None]).T @ d
            return ysum, Wxy, 0.5 * (Wyy + Wyy.T), alpha_sum / len(Xw)

        # checks the groups before the pass
        mod = MixedBezierRegression.from_moments(design, groups, cell_moments,
                                                 DaskMixedBezierRegressionResults)
        return mod.fit(reml=reml, **fit_kw)


def _pass_cell_moments(part, table, spec, n_points, degree, basis, n_knots, cell, Xw, spans):
    """Per-cell sums of the control points, within moments and the split cells' parts."""
    ts = _part_set(part, table, spec)
    sr = ts.slerp_residuals(n_points, "empirical")
    P = bezier.fit_curves(sr.tangent, degree, t=sr.t, basis=basis, n_knots=n_knots)
    Y = P.reshape(len(P), -1)
    u, inv = np.unique(cell, return_inverse=True)
    inv = inv.astype(np.intp).ravel()
    S = _errors.group_sum(inv, len(u), Y)
    n_f = np.bincount(inv, minlength=len(u)).astype(float)
    R = Y - (S / n_f[:, None])[inv]
    return ((u, S), R.T @ R, Xw.T @ Y, sr.alpha.sum(axis=0),
            (u[spans], S[spans], n_f[spans]))


def _add_cells(*parts):
    """Combine :func:`_pass_cell_moments`: sums by cell, totals, split parts concatenated."""
    sums = _add_sparse(*[p[0] for p in parts])
    totals = [sum(x[1:], x[0]) for x in zip(*[p[1:4] for p in parts])]
    split = tuple(np.concatenate(x) for x in zip(*[p[4] for p in parts]))
    return (sums, *totals, split)


_DESIGNS = {}  # per worker process: patsy design infos cannot be pickled


def _design_rows(exog, formula, train, key):
    """The fit's design for new rows, rebuilt on a worker from the training table.

    patsy's DesignInfo cannot be pickled, so each worker process rebuilds it
    once (from the same formula and training columns: the same levels and
    stateful transforms) and keeps it.
    """
    import patsy
    info = _DESIGNS.get(key)
    if info is None:
        info = formula_design(formula, train, "the trial table").design_info
        if len(_DESIGNS) > 8:
            _DESIGNS.clear()
        _DESIGNS[key] = info
    return patsy.build_design_matrices([info], patsy_frame(exog), NA_action="raise")[0]


def _predict_block(exog, formula, train, key, params):
    X = np.asarray(_design_rows(exog, formula, train, key), dtype=float)
    return (X @ params).reshape(len(X), -1, 3)


def _draw_block(exog, formula, train, key, params, n_sims, ss, cov):
    mean = _predict_block(exog, formula, train, key, params).reshape(len(exog), -1)
    rows = np.repeat(mean[:, None, :], n_sims, axis=1)  # (m, n_sims, p): drawn row by row
    return synth.mvn_draw(rows, cov, 1, np.random.default_rng(ss))[0].reshape(len(exog), n_sims, -1, 3)


def _sum(*parts):
    if isinstance(parts[0], tuple):
        return tuple(sum(x[1:], x[0]) for x in zip(*parts))
    return sum(parts[1:], parts[0])


def _profile_sum(part, table, spec, n_points):
    ts = _part_set(part, table, spec)
    return grid_profiles(ts._cached_speed_profiles(), ts.offsets, n_points).sum(axis=0)


def _residual_frame(part, table, spec, n_points, speed, avg, cols):
    ts = _part_set(part, table, spec)
    if avg is not None:
        ts._cache[("average", n_points)] = avg
    sr = ts.slerp_residuals(n_points, speed)
    out = pd.DataFrame(sr.tangent.reshape(len(sr.tangent), -1), columns=cols[2:],
                       index=sr.trials.index)
    out.insert(0, "n_frames", sr.trials["n_frames"].to_numpy(dtype=np.int64))
    out.insert(0, "duration", sr.trials["duration"].to_numpy(dtype=float))
    return out


_NOT_KEPT = ("{what} needs the per-trial control points or residual curves, which a fit "
             "from moments on dask does not keep (its partitions send X'Y and Y'Y only); "
             "use the in-memory BezierRegression for it")


class _MomentData:
    """What a fit from moments knows of its training data: the trial table and
    the grid (the stand-in for the model's SlerpResiduals)."""

    speed = "empirical"

    def __init__(self, trials, n_points):
        self.trials = trials
        self.n_trials = len(trials)
        self.n_points = int(n_points)
        self.t = np.linspace(0.0, 1.0, self.n_points)

    @property
    def tangent(self):
        raise ValueError(_NOT_KEPT.format(what="this (the residual curves: curve_errors(), "
                                          "residuals='bootstrap')"))

    @property
    def alpha(self):
        raise ValueError(_NOT_KEPT.format(what="the per-trial speed profiles"))


def _pass_curve_errors(part, table, spec, n_points, degree, basis, n_knots, params, mean, X):
    """The summary's four distances of each trial (approximation, model, slerp, null)."""
    ts = _part_set(part, table, spec)
    sr = ts.slerp_residuals(n_points, "empirical")
    Z, t = sr.tangent, sr.t

    def ev(P):
        return bezier.eval_curves(P, t, degree, basis, n_knots)

    P = bezier.fit_curves(Z, degree, t=t, basis=basis, n_knots=n_knots)
    fitted = (X @ params).reshape(len(X), -1, 3)
    return np.column_stack([curve_distance(Z, ev(P)), curve_distance(Z, ev(fitted)),
                            curve_distance(Z), curve_distance(Z, ev(mean))])


class DaskBezierRegressionResults(BezierRegressionResults):
    """:class:`~orientreg.BezierRegressionResults` of :meth:`DaskTrajectorySet.fit`.

    Built from the sufficient statistics (``BezierRegressionResults._from_moments``);
    estimates, covariances, tests, the summary and predictions are the
    in-memory ones.  Beyond them, :meth:`predict` also takes a dask
    DataFrame and :meth:`simulate_control_points` draws control points for
    many new rows as a dask array.

    What needs per-trial data raises a ``ValueError`` saying so:
    ``fittedvalues``, ``resid``, ``curve_errors()``, robust covariances
    (``get_robustcov_results``), ``simulate``/``prediction_bands``/
    ``prediction_band`` with ``within=True`` (the within-curve bootstrap)
    and ``residuals="bootstrap"``.  :meth:`summary` computes its curve
    errors with one more pass over the frames (four floats per trial), once.
    """

    @property
    def fittedvalues(self):
        raise ValueError(_NOT_KEPT.format(what="fittedvalues (and predict() without exog)"))

    @property
    def resid(self):
        raise ValueError(_NOT_KEPT.format(what="resid (and robust covariances)"))

    @property
    def _within(self):
        raise ValueError(_NOT_KEPT.format(
            what="the within-curve bootstrap (simulate, prediction_bands, prediction_band, "
                 "simulate_curves with within=True)") + "; pass within=False")

    def _curve_error_figures(self):
        cached = getattr(self, "_figures", None)
        if cached is not None:
            return cached
        mod, dts = self.model, self._dts
        X = mod.exog.to_numpy()
        mean = self._mean_points
        parts = dts._tasks(_pass_curve_errors, mod.data.n_points, mod.degree, mod.basis,
                           mod.n_knots, self.params.to_numpy(), mean,
                           per_part=([X[pos] for pos in dts._pos if len(pos)],))
        D = np.empty((self.nobs, 4))
        for pos, block in zip([p for p in dts._pos if len(p)], dask.compute(*parts)):
            D[pos] = block
        self._figures = tuple(float(np.median(d)) if d.size else float("nan") for d in D.T)
        return self._figures

    def predict(self, exog=None):
        """Predicted control points for new trials, shape (m, k, 3).

        ``exog`` as in :meth:`orientreg.BezierRegressionResults.predict`
        (a pandas DataFrame: the same validation and result), or a dask
        DataFrame: a dask array, one block per partition, each built by
        patsy from the fit's design info on its worker.
        """
        if not isinstance(exog, dd.DataFrame):
            return super().predict(exog)
        return self._blocks(exog, _predict_block, lambda p, i: (), (3,))

    def simulate_control_points(self, exog, n_sims, seed=None):
        """Control points drawn from the fitted model, ``N(predict(exog), cov_resid)``.

        Parameters
        ----------
        exog : pandas.DataFrame or dask.dataframe.DataFrame
            Covariates of the new trials (``m`` rows).
        n_sims : int
            Draws per row.
        seed : int or numpy.random.SeedSequence, optional
            Partition ``i`` of ``exog`` draws from
            ``np.random.default_rng(SeedSequence(seed).spawn(P)[i])``: the draws
            depend on the seed and the partitioning only, not on the
            scheduler, the workers or the order the partitions run in.  A
            pandas ``exog`` is one partition.

        Returns
        -------
        ndarray or dask.array.Array, shape (m, n_sims, k, 3)
            A dask array (one block per partition) for a dask ``exog``.

        Notes
        -----
        The between-trial variation of the fixed-effects model
        (:meth:`orientreg.BezierRegressionResults.simulate` with
        ``within=False``, drawn per row instead of per simulation); the
        within-curve bootstrap needs the training curves and is not offered
        here.
        """
        integer(n_sims, "n_sims", 1)
        if isinstance(seed, np.random.Generator):
            raise ValueError("seed must be an int or a SeedSequence here (one stream is spawned "
                             "per partition); got a Generator")
        root = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        cov = self.cov_resid.to_numpy()
        n_parts = exog.npartitions if isinstance(exog, dd.DataFrame) else 1
        streams = root.spawn(n_parts)
        return self._blocks(exog, _draw_block, lambda p, i: (n_sims, streams[i], cov),
                            (n_sims, 3))

    def _blocks(self, exog, fn, extra, shape):
        """``fn`` on ``exog`` (pandas) or on each of its partitions (a dask array)."""
        params = self.params.to_numpy()
        key = dask.base.tokenize(self.model.formula, self._train)
        k = len(self.model.endog_names) // 3
        if not isinstance(exog, dd.DataFrame):
            if not isinstance(exog, pd.DataFrame):
                raise ValueError("exog must be a pandas or dask DataFrame; got "
                                 f"{type(exog).__name__}")
            _DESIGNS[key] = self.model.design_info  # the client's own process needs no rebuild
            return fn(exog, self.model.formula, self._train, key, params, *extra(exog, 0))
        import dask.array as da
        _DESIGNS[key] = self.model.design_info
        train = dask.delayed(self._train, pure=True)
        blocks = [da.from_delayed(dask.delayed(fn, pure=True)(p, self.model.formula, train, key,
                                                             params, *extra(p, i)),
                                  (np.nan,) + shape[:-1] + (k, 3), dtype=float)
                  for i, p in enumerate(exog.to_delayed())]
        return da.concatenate(blocks, axis=0, allow_unknown_chunksizes=True)


_NOT_KEPT_MIXED = ("{what} needs the per-trial control points or residual curves, which "
                   "DaskTrajectorySet.fit_mixed does not keep (its partitions send per-cell "
                   "sums only); use the in-memory MixedBezierRegression for it")


class DaskMixedBezierRegressionResults(MixedBezierRegressionResults):
    """:class:`~orientreg.MixedBezierRegressionResults` of :meth:`DaskTrajectorySet.fit_mixed`.

    Built from per-cell sufficient statistics
    (``MixedBezierRegressionResults._from_moments``): estimates, covariances,
    BLUPs, tests, the summary, marginal ``fittedvalues`` (``X B``) and
    predictions (marginal and conditional) are the in-memory ones.

    What needs per-trial data raises a ``ValueError`` saying so: ``resid``,
    ``curve_errors()`` and ``error()`` on the training data, and the
    within-curve bootstrap (``simulate``, ``simulate_curves`` and
    ``prediction_band`` with ``within=True``; pass ``within=False``).
    """

    @property
    def resid(self):
        raise ValueError(_NOT_KEPT_MIXED.format(what="resid"))

    @property
    def _within(self):
        raise ValueError(_NOT_KEPT_MIXED.format(
            what="the within-curve bootstrap (simulate, simulate_curves, prediction_band "
                 "with within=True)") + "; pass within=False")

    def curve_errors(self):
        """Not available from moments: raises ``ValueError``."""
        raise ValueError(_NOT_KEPT_MIXED.format(what="curve_errors() (and error() on the "
                                                "training data)"))


# --------------------------------------------------------------------------
# the command line: orientreg report --data frames.parquet --scheduler ...


def scheduler(name=None):
    """A context manager running dask work on the named scheduler.

    Parameters
    ----------
    name : str, optional
        ``"synchronous"`` (one thread, in process: the least memory),
        ``"threads"``, ``"processes"`` (dask's local schedulers), or the
        address of a running distributed scheduler (``"tcp://host:8786"``),
        to which a :class:`distributed.Client` connects.  None: dask's
        default (a distributed client if one is open, else threads).

    Examples
    --------
    >>> with scheduler("synchronous"):
    ...     dask.config.get("scheduler")
    'synchronous'
    """
    import contextlib

    if name is None:
        return contextlib.nullcontext()
    if name in ("synchronous", "sync", "single-threaded", "threads", "processes"):
        return dask.config.set(scheduler=name)
    if "://" not in name:
        raise ValueError(f"scheduler must be synchronous, threads, processes or an address "
                         f"such as tcp://host:8786; got {name!r}")
    import distributed

    return distributed.Client(name)


def report_tables(path, trial="trial", time="time", quat=QUAT_COLUMNS, subject="subject", task="task",
                  degrees=(2, 3, 4), n_points=50, cv=("subject",), fmt="text", scheduler_name=None):
    """The report's Table 1 (in sample and per cross-validation) from parquet on dask.

    What ``orientreg report --data frames.parquet`` prints: the error tables
    of :func:`orientreg.error_table`, computed by
    :meth:`DaskTrajectorySet.error_table`.  The MANOVA, the preferred model
    and the figures of the in-memory report need the curves in memory and
    are left out (a note says so).

    Returns
    -------
    str
    """
    with scheduler(scheduler_name):
        dts = read_parquet(path, trial=trial, time=time, quat=tuple(quat))
        tables = [dts.error_table(subject=subject, task=task, degrees=degrees, n_points=n_points)]
        for c in _errors.cv_list(cv):
            tab = dts.error_table(subject=subject, task=task, degrees=degrees,
                                  n_points=n_points, cv=c)
            tables.append(tab)
    note = (f"orientreg report on {path} ({dts.n_trials} trials, {dts.frame.npartitions} "
            "partitions, dask): Table 1 only; the MANOVA, the preferred model and the "
            "figures need the in-memory path (a CSV --data).")
    return render_summaries(note, [tab.summary() for tab in tables], fmt)
