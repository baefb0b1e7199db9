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

Cost model (``n`` trials, ``P`` partitions):

* opening: one pass reading the trial column only (the ids of every
  partition, to check that no trial spans two partitions), and when one does,
  one hash shuffle on the trial column (every frame moves once) and the
  pass again;
* :meth:`DaskTrajectorySet.error_table`: two passes over the frames; the
  first moves the speed-profile sums (``n_points`` floats per partition) and
  the group sums of the curves and control points (per partition, one row of
  ``3 n_points`` or ``3 sum(d - 1)`` floats per group present), the second
  computes one distance per trial and cell (about 20), which stay in the
  partitions (persisted); the medians then take three light passes over
  them (count and range, one histogram of ``_MEDIAN_BINS`` bins per cell,
  the values of the bins holding the median: about ``n / 4096`` per cell);
* :meth:`DaskTrajectorySet.fit`: one pass; per partition ``X'Y`` and ``Y'Y``
  (``p x 3k`` and ``3k x 3k`` floats).  ``X'X`` is built on the client, from
  the trial table, which is small and kept in memory.  The results are a
  :class:`~orientreg.BezierRegressionResults` made from these moments; their
  ``summary()`` makes one more pass (four floats per trial, its curve errors).
"""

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
from orientreg import diagnostics as dg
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
    ids = pd.Index(pd.unique(part[trial]), name=trial).sort_values()
    if not lift or not len(part):
        return ids, None
    extra = [c for c in part.columns if c not in (trial, lift[0], *lift[1])]
    groups = part.groupby(trial, sort=True)[extra]
    constant = (groups.nunique(dropna=False) <= 1).all(axis=0)
    table = groups.first()[[c for c in extra if constant[c]]]
    return ids, table


def _part_set(part, table, spec):
    trial, time, quat = spec
    return TrajectorySet.from_frame(_as_long(part, trial), trial=trial, time=time, quat=quat,
                                    trials=table)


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


def _pass_sums(part, table, spec, n_points, degrees, requests):
    """Speed-profile sums and group sums of the curves ``Z`` and control points ``Y``."""
    ts = _part_set(part, table, spec)
    on_grid = grid_profiles(ts._cached_speed_profiles(), ts.offsets, n_points)
    Z, Y = _curves_and_points(ts, n_points, degrees)[:2]
    X = {"Z": Z, "Y": Y}
    return on_grid.sum(axis=0), [_sparse_sum(codes, X[name][rows] if rows is not None else X[name])
                                 for name, codes, rows in requests]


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


def _pass_distances(part, table, spec, n_points, degrees, avg, preds, within):
    """Distances of every trial to each prediction, shape (n_trials, n_preds + 2)."""
    ts = _part_set(part, table, spec)
    Z, _, P, t, Zavg = _curves_and_points(ts, n_points, degrees, avg)
    built = []
    for kind, a, b in preds:
        if kind == "own":
            built.append(_errors.Prediction(P[a]))
        else:
            built.append(_errors.Prediction(a, b, curves=kind == "curves"))
    out = np.column_stack(_errors.distances(Z, t, built) + _errors.distances(Zavg, t, [_errors.origin(Zavg)])
                          + [np.full(len(Z), np.nan)])
    rows, inv, total, spans = within  # replicate pairs: distance to the cell mean
    if len(rows):
        S = _errors.group_sum(inv, len(spans), Z[rows])
        S[spans] = total  # a pair split across partitions: the sum of both members
        out[rows, -1] = _errors.distances(Z[rows], t, [_errors.Prediction(0.5 * S, inv, curves=True)])[0]
    return out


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
        ids.append(codes[keep] + offset)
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


def _select_range(block, requests, n_series, levels):
    """Count, minimum and maximum of the candidates of every series in one partition."""
    x, sid = _series(block, requests)
    keep = _members(x, sid, levels)
    x, sid = x[keep], sid[keep]
    lo = np.full(n_series, np.inf)
    hi = np.full(n_series, -np.inf)
    np.minimum.at(lo, sid, x)
    np.maximum.at(hi, sid, x)
    return np.bincount(sid, minlength=n_series), lo, hi


def _select_hist(block, requests, n_series, levels, lo, scale):
    """Histogram (n_series, bins) of the candidates of every series in one partition."""
    x, sid = _series(block, requests)
    keep = _members(x, sid, levels)
    x, sid = x[keep], sid[keep]
    flat = sid * _MEDIAN_BINS + _bin(x, sid, lo, scale)
    return np.bincount(flat, minlength=n_series * _MEDIAN_BINS).reshape(n_series, _MEDIAN_BINS)


def _select_values(block, requests, levels, want):
    """The candidates of the series ``want`` (a mask) themselves, with their series ids."""
    x, sid = _series(block, requests)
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
    first.  The result is :func:`numpy.median` of each series exactly: the
    same two order statistics, averaged the same way.

    Parameters
    ----------
    blocks : list of dask.delayed
        One (n_p, C) float array per partition (persisted: every pass reads them).
    requests : list of list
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

    def run(fn, combine, *args):
        tasks = [dask.delayed(fn)(b, r, *args) for b, r in zip(blocks, requests)]
        return _tree(tasks, combine).compute()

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
        b_lo = np.array([np.searchsorted(c, rr, side="right") for c, rr in zip(cum, r[:, 0])])
        b_hi = np.array([np.searchsorted(c, rr, side="right") for c, rr in zip(cum, r[:, 1])])
        b_lo = np.where(live, np.minimum(b_lo, _MEDIAN_BINS - 1), 0)
        b_hi = np.where(live, np.minimum(b_hi, _MEDIAN_BINS - 1), _MEDIAN_BINS - 1)
        rows = np.arange(S)
        below = below + np.where(live, cum[rows, b_lo] - h[rows, b_lo], 0)
        left = np.where(live, cum[rows, b_hi] - cum[rows, b_lo] + h[rows, b_lo], left)
        levels.append((base, scale, b_lo, b_hi))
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
        ids = self._scan(ddf, trials)
        if ids is None:  # a trial spans partitions: one shuffle by trial id
            ddf = _by_trial(ddf, trial)
            self.repartitioned = True
            ids = self._scan(ddf, trials)
            if ids is None:  # pragma: no cover - a hash shuffle keeps equal keys together
                raise RuntimeError("the shuffle by trial id left a trial in two partitions")
        self.frame = ddf

    def _scan(self, ddf, trials):
        """Check the partitions hold whole trials; build the trial table and positions."""
        trial, time, quat = self._spec
        lift = (time, quat) if trials is None else None
        parts = dask.compute(*[dask.delayed(_scan)(p, trial, lift) for p in ddf.to_delayed()])
        all_ids = pd.Index(np.concatenate([np.asarray(p[0]) for p in parts]), name=trial)
        if pd.api.types.infer_dtype(all_ids, skipna=False) in ("mixed", "mixed-integer"):
            first = {}  # type name -> (partition, an id of that type)
            for i, p in enumerate(parts):
                for v in p[0]:
                    first.setdefault(type(v).__name__, (i, v))
            seen = ", ".join(f"{k} ({v!r} in partition {i})" for k, (i, v) in first.items())
            raise ValueError(
                f"column {trial!r} holds trial ids of several types across the files or "
                f"partitions: {seen}; give every file one type (all text or all integers)"
            )
        if not all_ids.is_unique:
            return None
        order = all_ids.sort_values()
        if not len(order):
            raise ValueError("the frame holds no trials (every partition is empty)")
        if trials is None:
            tables = [p[1] for p in parts if p[1] is not None]
            common = [c for c in tables[0].columns if all(c in t.columns for t in tables)] \
                if tables else []
            table = pd.concat([t[common] for t in tables]) if tables else pd.DataFrame(index=order)
            table = table.loc[order] if len(table) else table
            table.index.name = trial
        else:
            table = align_trials(trials, order, trial)
        self.trials = table
        self.n_trials = len(order)
        self._pos = [order.get_indexer(p[0]) for p in parts]  # positions of each partition
        return order

    def __len__(self):
        return self.n_trials

    def __repr__(self):
        return (f"<DaskTrajectorySet: {self.n_trials} trials in "
                f"{self.frame.npartitions} partitions>")

    def _tasks(self, fn, *args, per_part=()):
        """One delayed ``fn(part, table_p, spec, *args, *per_part[i])`` per non-empty partition."""
        out = []
        for p, pos in zip(self.frame.to_delayed(), self._pos):
            if len(pos) == 0:  # an empty partition
                continue
            extra = [x[len(out)] for x in per_part]
            # the partition's trial ids only: the kernels use no covariates (their
            # codes and designs come with ``per_part``), so none travel with the graph
            table = pd.DataFrame(index=self.trials.index[pos])
            out.append(dask.delayed(fn)(p, table, self._spec, *args, *extra))
        return out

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
        meta.index = pd.Index(self.trials.index[:0], name=self._spec[0])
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
            available here).

        Returns
        -------
        ErrorTable
            The same class, rows, columns, counts and notes as in memory.

        Notes
        -----
        Two passes over the frames.  The first sums, by partition and then
        by a tree reduction, the speed profiles (the average speed) and the
        curves and control points by the groups the table needs (task,
        subject, (group, fold) cells out of sample, and the replicate cells
        that span partitions); the second measures every trial against every
        prediction and keeps the distances in the partitions, whose medians
        are then selected exactly (``_exact_medians``: no per-trial
        distance reaches the client).  What is summed, predicted and
        measured is the in-memory table's plan (``orientreg._errors.Table1Plan``):
        this path only supplies the sums and the distances.
        """
        fixed_cols = [c for c in (subject, task) if isinstance(c, str)]
        for c in fixed_cols:
            if c not in self.trials.columns:
                raise ValueError(f"column {c!r} not in the trial table; columns are "
                                 f"{list(self.trials.columns)}")
        T = self.trials
        n = len(T)
        m = check_n_points(n_points)
        plan = _errors.Table1Plan(T, subject, task, degrees, m, cv, seed)
        degrees = plan.degrees
        (s, _), (j, j_levels) = plan.subject_codes, plan.task_codes

        # replicate pairs: cells of exactly two trials; only those spanning
        # two partitions need their sums moved
        cell, _ = pd.factorize(s * (len(j_levels)) + j, sort=True)
        n_cell = np.bincount(cell)
        pair = n_cell[cell] == 2
        part_of = np.empty(n, dtype=np.intp)
        for i, pos in enumerate(self._pos):
            part_of[pos] = i
        first_part = np.full(len(n_cell), -1)
        np.maximum.at(first_part, cell, part_of)
        last_part = np.full(len(n_cell), n)
        np.minimum.at(last_part, cell, part_of)
        spans_cell = first_part != last_part

        # first pass: the group sums the plan asks for, and the split pairs' sums
        span_rows = pair & spans_cell[cell]
        per_req = []
        for pos in self._pos:
            r = [(name, codes[pos], None) for name, codes, _ in plan.requests]
            mask = span_rows[pos]
            r.append(("Z", cell[pos][mask], np.flatnonzero(mask)))
            per_req.append(r)
        parts = self._tasks(_pass_sums, m, degrees, per_part=(
            [r for r, pos in zip(per_req, self._pos) if len(pos)],))
        prof_sum, sums = _tree(parts, _add).compute()
        avg = prof_sum / n
        dense = []
        for (_, _, k), (u, S) in zip(plan.requests, sums[:-1]):
            full = np.zeros((k,) + S.shape[1:])
            full[u] = S
            dense.append(full)
        span_u, span_S = sums[-1]  # sorted cell codes of the split pairs, their sums

        # the cells, in the order of the in-memory table; each keeps the
        # specification (kind, values, global index) of its prediction
        cells = _errors.Cells(list(dg.TABLE1_ROWS), plan.cols)
        plan.predict(cells, dense, lambda kind, values, index: (kind, values, index))

        # second pass: every distance of every trial
        ship, within = [], []
        for pos in self._pos:
            if not len(pos):
                continue
            ship.append([_local(spec, pos) for spec in cells.preds])
            rows_p = np.flatnonzero(pair[pos])
            u, inv = np.unique(cell[pos][rows_p], return_inverse=True)
            split_here = u[spans_cell[u]]
            within.append((rows_p, inv.astype(np.intp),
                           span_S[np.searchsorted(span_u, split_here)], spans_cell[u]))
        # the distances stay in the partitions (persisted: the selection reads them
        # three times); only the medians reach the client
        parts = dask.persist(*self._tasks(_pass_distances, m, degrees, avg,
                                          per_part=(ship, within)))
        # within subject: the first trial (in id order) of every pair
        order = np.argsort(cell, kind="stable")
        cs = cell[order]
        first = order[np.r_[True, cs[1:] != cs[:-1]]]
        first = first[n_cell[cell[first]] == 2]
        is_first = np.full(n, -1, dtype=np.intp)
        is_first[first] = 0
        # one series per cell (one per task for Between Subject), the average-speed
        # slerp and the within-subject pairs
        layout, offset = [], 0
        for c, (_, _, _, by) in enumerate(cells.keys):
            codes, k = (None, 1) if by is None else by
            layout.append((c, codes, offset, k))
            offset += k
        nc = len(cells.preds)
        layout += [(nc, None, offset, 1), (nc + 1, is_first, offset + 1, 1)]
        requests = [[(c, np.zeros(len(pos), dtype=np.intp) if codes is None else codes[pos], o)
                     for c, codes, o, _ in layout] for pos in self._pos if len(pos)]
        med, cnt = _exact_medians(list(parts), requests, offset + 2)
        del parts
        figures = [float(med[o]) if by is None else float(np.median(med[o:o + k]))
                   for (c, _, o, k), (_, _, _, by) in zip(layout, cells.keys)]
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


def _draw_block(exog, formula, train, key, params, n_sims, ss, L):
    mean = _predict_block(exog, formula, train, key, params).reshape(len(exog), -1)
    z = np.random.default_rng(ss).standard_normal((len(exog), n_sims, mean.shape[1]))
    return (mean[:, None, :] + z @ L.T).reshape(len(exog), n_sims, -1, 3)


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


def _local(spec, pos):
    """A prediction restricted to one partition's trials: the values it uses only."""
    kind, values, index = spec
    if kind == "own":
        return ("own", values, None)
    u, inv = np.unique(index[pos], return_inverse=True)
    return (kind, values[u], inv.astype(np.intp))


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
        w, V = np.linalg.eigh(self.cov_resid.to_numpy())
        L = V * np.sqrt(np.clip(w, 0.0, None))
        n_parts = exog.npartitions if isinstance(exog, dd.DataFrame) else 1
        streams = root.spawn(n_parts)
        return self._blocks(exog, _draw_block, lambda p, i: (n_sims, streams[i], L),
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
