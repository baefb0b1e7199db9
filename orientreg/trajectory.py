"""The :class:`TrajectorySet` container: many orientation trajectories, stored ragged.

All frames of all trials live in one array, trial ``k`` in rows
``offsets[k]:offsets[k+1]``; a per-trial table ``trials`` (index = trial id,
in array order) carries the covariates.  The set reads and writes the tidy
long layout (one row per frame), selects trials, and runs the slerp-residual
pipeline of Faraway & Choe (2009, section 3.3) over all trials at once.
"""

import numpy as np
import pandas as pd
from scipy import special

from orientreg import _quat
from orientreg.frames import hand_in_arm, trim_reach
from orientreg._numba import check_engine
from orientreg._pipeline import grid_profiles, speed_profiles, tangent_curves
from orientreg.residuals import SlerpResiduals
from orientreg._ragged import QUAT_COLUMNS, check_offsets, positions, take
from orientreg._validation import align_trials, check_chunk_size, check_n_points, first_ids, trial_table
from orientreg.speed import (
    fit_beta,
    relative_time,
)

__all__ = ["TrajectorySet"]

_HAND_QUAT = ("hand_qx", "hand_qy", "hand_qz", "hand_qw")
_HAND_MATRIX = tuple(f"hand_r{r}{c}" for r in (1, 2, 3) for c in (1, 2, 3))
_SPEEDS = ("empirical", "average", "beta")


#: Frames per block of the validation passes: the checks' temporaries stay
#: small (a few MB) however many frames the set has.
_CHECK_FRAMES = 1 << 18


def _name_trials(ids, mask_over_trials, limit=10):
    bad = ids[np.flatnonzero(mask_over_trials)]
    names = ", ".join(repr(x) for x in bad[:limit].tolist())
    more = f" and {len(bad) - limit} more" if len(bad) > limit else ""
    return f"{names}{more}"


def _per_trial_any(flags, off):
    """Per-trial ``any`` of a boolean per-frame array."""
    return np.add.reduceat(flags.astype(np.intp), off[:-1]) > 0


def _readonly(a):
    """``a`` marked read-only: the set's arrays are validated once and cached
    results depend on them, so they are not to be changed in place."""
    a.flags.writeable = False
    return a


def _check_lengths(off, ids, what=""):
    """Every trial has at least 3 frames, or ValueError naming the short ones."""
    lengths = np.diff(off)
    short = lengths < 3
    if np.any(short):
        raise ValueError(
            f"trials with fewer than 3 frames{what}: {_name_trials(ids, short)} "
            f"(frame counts {first_ids(lengths[short])})"
        )


def _check_time(time, off, ids, time_name="time"):
    """Clock times finite and strictly increasing within every trial, or ValueError.

    One cheap pass per check; the per-trial report only on failure.
    """
    if not np.isfinite(time).all():
        raise ValueError(
            f"column {time_name!r} has NaN or infinite values in trials "
            f"{_name_trials(ids, _per_trial_any(~np.isfinite(time), off))}"
        )
    # one block of frames at a time; steps from one trial to the next do not count
    start = np.zeros(time.shape[0], dtype=bool)
    start[off[:-1]] = True
    n = time.shape[0]
    ok = True
    for a in range(0, n - 1, _CHECK_FRAMES):
        b = min(a + _CHECK_FRAMES, n - 1)  # the steps time[i + 1] - time[i], a <= i < b
        step = time[a + 1:b + 1] > time[a:b]
        step |= start[a + 1:b + 1]
        ok = ok and bool(step.all())
    if not ok:
        dt = np.diff(time)
        bad_dt = np.zeros(time.shape[0], dtype=bool)
        bad_dt[1:] = dt <= 0
        bad_dt[off[:-1]] = False
        raise ValueError(
            f"column {time_name!r} is not strictly increasing (duplicated or "
            f"decreasing times) in trials {_name_trials(ids, _per_trial_any(bad_dt, off))}"
        )


def _validate(quat, time, off, ids, time_name="time", quat_names=QUAT_COLUMNS, copy=True):
    """Check ragged trajectories; return the normalised quaternions.

    A new C-ordered array, or with ``copy=False`` ``quat`` itself when every
    quaternion is already unit to rounding (nothing to normalise).  The
    checks run over blocks of frames, so their temporaries do not grow with
    the set.  Raises ValueError naming the trials and columns at fault.
    """
    _check_lengths(off, ids)
    _check_time(time, off, ids, time_name)
    fix = []  # rows whose norm is off by more than rounding
    for a in range(0, quat.shape[0], _CHECK_FRAMES):
        block = quat[a:a + _CHECK_FRAMES]
        n2 = np.einsum("ij,ij->i", block, block)  # NaN and infinity propagate into it
        if not np.isfinite(n2).all():
            bad_q = ~np.isfinite(quat)
            if np.any(bad_q):
                cols = [quat_names[j] for j in range(4) if bad_q[:, j].any()]
                raise ValueError(
                    f"columns {cols} have NaN or infinite values in trials "
                    f"{_name_trials(ids, _per_trial_any(bad_q.any(axis=1), off))}"
                )
        if not n2.all():  # a zero squared norm: zero, or tiny components (rescaled below)
            cand = np.flatnonzero(n2 == 0) + a
            zero = np.zeros(len(quat), dtype=bool)
            zero[cand] = ~np.any(quat[cand] != 0, axis=1)
            if zero.any():
                raise ValueError(
                    f"zero-norm quaternions ({', '.join(quat_names)} all 0) in trials "
                    f"{_name_trials(ids, _per_trial_any(zero, off))}"
                )
        # a quaternion already unit to rounding is kept bit for bit
        dev = np.sqrt(n2, out=n2)
        dev -= 1.0
        np.abs(dev, out=dev)
        rows = np.flatnonzero(dev > 8 * np.finfo(float).eps)
        if rows.size:
            fix.append(rows + a)
    if copy or fix:
        out = np.array(quat, dtype=float, order="C")  # the stored copy, normalised below
    else:
        out = quat
    if fix:
        # huge or tiny components (squared norm infinite or underflowing) are
        # rescaled by their largest component first, never zeroed
        rows = np.concatenate(fix)
        out[rows] = _quat.unit(out[rows])
    return out


class TrajectorySet:
    """Orientation trajectories of many trials of different lengths, stored ragged.

    Parameters
    ----------
    quat : array_like, shape (n_frames, 4)
        Quaternions of all trials, scalar last, one trial after another.
        Every quaternion is normalised to unit length (a copy is stored).
    time : array_like, shape (n_frames,)
        Clock time of every frame in seconds, strictly increasing within
        each trial (timedelta and datetime values are converted to seconds,
        as in :meth:`from_frame`).
    offsets : array_like of int, shape (n_trials + 1,)
        Trial ``k`` holds rows ``offsets[k]:offsets[k+1]``; ``offsets[0] = 0``.
        Each trial needs at least 3 frames.
    trials : pandas.DataFrame, optional
        One row per trial in array order; its index holds the trial ids
        (unique).  Default: ids ``0 .. n_trials - 1`` and no columns.
    frame_data : pandas.DataFrame, optional
        Further per-frame columns (rows in frame order), kept for
        :meth:`to_frame`.

    Attributes
    ----------
    quat, time, offsets : ndarray
        Read-only (validated once; pipeline results are cached): build a new
        set to change them.
    trials, frame_data : pandas.DataFrame
    n_frames : ndarray of int, shape (n_trials,)
        Frames per trial.
    duration : ndarray, shape (n_trials,)
        Clock time from each trial's first frame to its last.

    See Also
    --------
    TrajectorySet.from_frame : build from a tidy DataFrame.

    Examples
    --------
    >>> from orientreg import quaternion as oq
    >>> q = oq.expmap([[0, 0, 0.0], [0, 0, 0.2], [0, 0, 0.5],
    ...                [0, 0.0, 0], [0, 0.1, 0], [0, 0.3, 0], [0, 0.4, 0]])
    >>> ts = TrajectorySet(q, [0, .04, .08, 0, .04, .08, .12], [0, 3, 7])
    >>> len(ts), ts.n_frames.tolist()
    (2, [3, 4])
    """

    def __init__(self, quat, time, offsets, trials=None, frame_data=None):
        self._build(quat, time, offsets, trials, frame_data, ("trial", "time", QUAT_COLUMNS))

    @classmethod
    def _from_parts(cls, quat, time, offsets, trials=None, frame_data=None,
                    names=("trial", "time", QUAT_COLUMNS), checked=False, copy=True,
                    own_trials=False):
        """A set from its parts: the one construction path besides ``__init__``.

        ``names`` (trial, time and quaternion column names) word the
        messages; ``checked=True`` takes parts that are already valid (taken
        from a valid set: the arrays are fresh copies) without validating or
        copying them again; ``copy=False`` keeps ``quat`` and ``time`` themselves
        when they need no change (see :meth:`from_frame`); ``own_trials=True``
        keeps ``trials`` itself (checked, not copied): a table just made for
        the set, shared with no one.
        """
        out = cls.__new__(cls)
        out._build(quat, time, offsets, trials, frame_data, names, checked, copy, own_trials)
        return out

    def _build(self, quat, time, offsets, trials, frame_data, names, checked=False, copy=True,
               own_trials=False):
        if checked:
            self.quat, self.time, self.offsets = _readonly(quat), _readonly(time), _readonly(offsets)
            self.trials, self.frame_data = trials, frame_data
            self._names, self._cache = names, {}
            return
        _names = names
        quat = _quat.as_quat(quat, "quat", ragged=True)
        time = _seconds(time, _names[1])
        off = np.asarray(offsets)
        if time.shape != (quat.shape[0],):
            raise ValueError(f"time must have shape ({quat.shape[0]},); got {time.shape}")
        off = check_offsets(off, quat.shape[0], min_frames=0)  # short trials: _validate
        n_trials = off.size - 1
        if n_trials == 0:
            raise ValueError("no trials: the data have no frames")
        trials = trial_table(trials, n_trials, name=_names[0])
        if frame_data is not None and len(frame_data) != quat.shape[0]:
            raise ValueError(f"frame_data has {len(frame_data)} rows for {quat.shape[0]} frames")
        ids = np.asarray(trials.index)
        self.quat = _readonly(_validate(quat, time, off, ids, _names[1], _names[2], copy))
        self.time = _readonly(time.copy() if copy else time)
        self.offsets = _readonly(off.copy())
        self.trials = trials if own_trials else trials.copy()
        self.frame_data = None if frame_data is None else frame_data.reset_index(drop=True)
        self._names = (_names[0], _names[1], tuple(_names[2]))
        self._cache = {}

    # ------------------------------------------------------------------ io
    @classmethod
    def from_frame(cls, frame, trial="trial", time="time", quat=QUAT_COLUMNS, trials=None,
                   copy=True):
        """Build a set from the tidy long layout: one row per frame.

        Parameters
        ----------
        frame : pandas.DataFrame
            Rows in any order; they are sorted by trial id, then time.
        trial, time : str
            Columns holding the trial id and the clock time.  Times are
            seconds; a timedelta column is converted to seconds and a datetime
            column to seconds since its earliest time (never read as
            nanoseconds).
        quat : sequence of 4 str, default ("qx", "qy", "qz", "qw")
            Quaternion columns, scalar last.
        trials : pandas.DataFrame, optional
            Per-trial covariates keyed by trial id, either as its index or as a
            column named ``trial``; aligned on the ids of ``frame`` (ids missing
            on either side are an error that names them).  Without it, every
            other column of ``frame`` that is constant within every trial is
            lifted into :attr:`trials`.  The remaining columns (with a
            ``trials`` table: every column of ``frame`` it does not hold) are
            kept per frame in :attr:`frame_data`.
        copy : bool, default True
            False shares memory with ``frame`` where it can: when the rows are
            already sorted by trial and time, the time and quaternion columns
            are float64 and every quaternion is unit to rounding, :attr:`quat`
            and :attr:`time` are read-only views of the frame's columns
            (pandas 3 gives a view of the four quaternion columns when they
            sit side by side in one float block, as in a frame built from one
            2-d array; older pandas copies them), so the set costs a few bytes
            per frame instead of 40.
            The frame must then not be changed in place while the set is in
            use: the set would see the change and its cached results would
            not.  Anything that needs a change (sorting, normalising,
            converting) is still done on a copy.

        Returns
        -------
        TrajectorySet
            Trials in sorted id order; quaternions normalised.  With
            ``copy=True`` :attr:`quat` is stored component by component (a
            Fortran-ordered ``(n_frames, 4)`` array): the layout the pipeline's
            kernels read.

        Raises
        ------
        ValueError
            Missing columns, NaN or infinite values, zero-norm quaternions,
            trials with fewer than 3 frames, duplicated times, missing ids;
            the message names the column and the trials.

        Examples
        --------
        >>> frame = pd.DataFrame({
        ...     "trial": [2, 1, 1, 2, 1, 2], "time": [0.1, 0.0, 0.1, 0.0, 0.2, 0.2],
        ...     "qx": 0.0, "qy": 0.0, "qz": [.1, 0, .1, 0, .2, .2], "qw": 1.0,
        ...     "task": ["b", "a", "a", "b", "a", "b"]})
        >>> ts = TrajectorySet.from_frame(frame)
        >>> ts.trials
              task
        trial
        1        a
        2        b
        """
        if not isinstance(frame, pd.DataFrame):
            raise ValueError("frame must be a pandas DataFrame in the long layout")
        quat = tuple(quat)
        if len(quat) != 4:
            raise ValueError(f"quat must name 4 columns (x, y, z, w); got {quat}")
        need = [trial, time, *quat]
        missing = [c for c in need if c not in frame.columns]
        if missing:
            raise ValueError(f"frame is missing columns {missing}")
        repeated = sorted({c for c in need if need.count(c) > 1}, key=str)
        if repeated:
            raise ValueError(f"the trial, time and quaternion columns must be distinct; "
                             f"{repeated} named more than once in {need}")
        if len(frame) == 0:
            raise ValueError("frame has no rows: no trials to read")
        uniques, order, off, tvals = _sort_long(frame, trial, time)
        try:
            if copy:  # a fresh array by component, (4, n_frames) filled row by row
                by_component = np.empty((4, len(frame)))
                for k, c in enumerate(quat):
                    by_component[k] = _float_values(frame[c])
                qvals = by_component.T  # (n_frames, 4), Fortran order: the kernels' layout
            else:  # the frame's own columns where pandas gives a view of them
                qvals = frame[list(quat)].to_numpy(dtype=float, na_value=np.nan)
        except (TypeError, ValueError) as err:
            raise ValueError(f"quaternion columns {list(quat)} must be numeric: {err}") from None
        if order is not None:
            qvals = qvals[order]
        elif copy:
            tvals = tvals.copy()  # possibly a view of the frame's column
        ids = pd.Index(uniques, name=trial)
        extra = [c for c in frame.columns if c not in need]

        def taken(col):
            s = frame[col]
            return s if order is None else s.iloc[order]

        if trials is None:
            lifted, per_frame = [], []
            inner = np.ones(off[-1], dtype=bool)
            inner[off[:-1]] = False
            inner = inner[1:]
            for col in extra:  # loop over columns, vectorised over frames
                c = pd.factorize(taken(col), use_na_sentinel=True)[0]
                (lifted if np.all(c[1:][inner] == c[:-1][inner]) else per_frame).append(col)
            starts = off[:-1] if order is None else order[off[:-1]]
            table = frame[lifted].iloc[starts].copy()
            table.index = ids
        else:
            table = align_trials(trials, ids, trial)
            per_frame = [c for c in extra if c not in table.columns]
        frame_data = None
        if per_frame:
            frame_data = frame[per_frame] if order is None else frame[per_frame].iloc[order]
        # with copy=True, qvals and tvals are fresh arrays already: not copied
        # again; the table is a new frame (set_index, copy, loc or iloc of the caller's)
        return cls._from_parts(qvals, tvals, off, trials=table, frame_data=frame_data,
                               names=(trial, time, quat), copy=False, own_trials=True)

    @classmethod
    def from_markers(cls, markers, trial="trial", time="time",
                     shoulder=("shoulder_x", "shoulder_y", "shoulder_z"),
                     elbow=("elbow_x", "elbow_y", "elbow_z"),
                     wrist=("wrist_x", "wrist_y", "wrist_z"),
                     hand=None, trim=0.05, trials=None, quat=QUAT_COLUMNS):
        """Build a set from marker data: the hand's orientation in the arm frame.

        Parameters
        ----------
        markers : pandas.DataFrame
            Long layout, one row per frame (rows in any order): trial id,
            time, shoulder, elbow and wrist positions (3 columns each) and the
            hand's global orientation.
        trial, time : str
            Trial-id and clock-time columns.
        shoulder, elbow, wrist : sequence of 3 str
            Position columns (x, y, z) of each marker.
        hand : sequence of 4 or 9 str, optional
            The hand's global orientation: quaternion columns (scalar last) or
            the 9 entries of its rotation matrix in row-major order.  Default:
            ``hand_qx, hand_qy, hand_qz, hand_qw`` when present, otherwise the
            matrix columns ``hand_r11, hand_r12, ..., hand_r33`` (the layout of
            :func:`orientreg.datasets.grasp.load`'s ``markers``).
        trim : float or None, default 0.05
            Trim each trial to the reach with
            :func:`orientreg.frames.trim_reach` at this threshold (a fraction
            of the wrist's displacement); None keeps every frame.
        trials : pandas.DataFrame, optional
            As for :meth:`from_frame`.
        quat : sequence of 4 str
            Names of the resulting quaternion columns (for :meth:`to_frame`).

        Returns
        -------
        TrajectorySet
            Quaternions ``R_arm^T R_hand`` (:func:`orientreg.frames.hand_in_arm`,
            the arm frame of :func:`orientreg.frames.arm_frame`); the remaining
            columns of ``markers`` are handled as in :meth:`from_frame` (the
            marker columns themselves are dropped).

        Raises
        ------
        ValueError
            Missing columns; NaN or infinite positions or times; times not
            strictly increasing, or fewer than 3 frames, in the raw capture
            (checked before trimming, so no bad frame is silently trimmed
            away) or fewer than 3 frames after trimming; a straight arm,
            coincident markers or a hand matrix that is not a rotation
            (naming trial and frame); and every check of :meth:`from_frame`.

        Examples
        --------
        >>> m = pd.DataFrame({"trial": 1, "time": [0.0, 0.1, 0.2, 0.3],
        ...     "shoulder_x": 0.0, "shoulder_y": 0.3, "shoulder_z": 0.0,
        ...     "elbow_x": 0.0, "elbow_y": 0.0, "elbow_z": 0.0,
        ...     "wrist_x": 0.25, "wrist_y": 0.0, "wrist_z": [0.0, 0.01, 0.02, 0.03],
        ...     "hand_qx": 0.0, "hand_qy": 0.0, "hand_qz": [0, .1, .2, .3], "hand_qw": 1.0})
        >>> ts = TrajectorySet.from_markers(m, trim=None)
        >>> len(ts), ts.n_frames.tolist()
        (1, [4])
        """
        if not isinstance(markers, pd.DataFrame):
            raise ValueError("markers must be a pandas DataFrame in the long layout")
        groups = {"shoulder": tuple(shoulder), "elbow": tuple(elbow), "wrist": tuple(wrist)}
        for name, cols in groups.items():
            if len(cols) != 3:
                raise ValueError(f"{name} must name 3 columns (x, y, z); got {cols}")
        if hand is None:
            hand = _HAND_QUAT if set(_HAND_QUAT) <= set(markers.columns) else _HAND_MATRIX
        hand = tuple(hand)
        if len(hand) not in (4, 9):
            raise ValueError(f"hand must name 4 quaternion or 9 matrix columns; got {hand}")
        marker_cols = [c for cols in groups.values() for c in cols] + list(hand)
        need = [trial, time] + marker_cols
        missing = [c for c in need if c not in markers.columns]
        if missing:
            raise ValueError(f"markers is missing columns {missing}")
        uniques, order, off, tvals = _sort_long(markers, trial, time)
        ids = np.asarray(uniques)

        def values(cols):
            v = markers[list(cols)].to_numpy(dtype=float, na_value=np.nan)
            return v if order is None else v[order]

        pos = {name: values(cols) for name, cols in groups.items()}
        H = values(hand)
        for name, v in list(pos.items()) + [("hand", H)]:
            bad = ~np.isfinite(v).all(axis=1)
            if np.any(bad):
                cols = groups.get(name, hand)
                raise ValueError(f"columns {list(cols)} have NaN or infinite values in trials "
                                 f"{_name_trials(ids, _per_trial_any(bad, off))}")
        if len(hand) == 9:
            H = H.reshape(-1, 3, 3)
        rows = np.arange(off[-1]) if order is None else order
        # the raw capture is checked before trimming drops any frame
        _check_lengths(off, ids)
        _check_time(tvals, off, ids, time)
        if trim is not None:
            keep, off = trim_reach(pos["wrist"], off, threshold=trim, ids=ids)
            _check_lengths(off, ids, what=f" after trimming the reach (trim={trim})")
            pos = {k: v[keep] for k, v in pos.items()}
            H, tvals, rows = H[keep], tvals[keep], rows[keep]
        try:
            q = hand_in_arm(pos["shoulder"], pos["elbow"], pos["wrist"], H, offsets=off, ids=ids)
        except ValueError as err:
            if trim is None:
                raise
            raise ValueError(f"{err} (frames counted from the start of the trimmed reach; "
                             "trim=None counts from the start of the capture)") from None
        frame = markers.drop(columns=marker_cols).iloc[rows].reset_index(drop=True)
        frame[time] = tvals
        for j, c in enumerate(quat):
            frame[c] = q[:, j]
        return cls.from_frame(frame, trial=trial, time=time, quat=quat, trials=trials)

    def to_frame(self, covariates=True):
        """The tidy long layout: one row per frame, sorted by trial then time.

        Parameters
        ----------
        covariates : bool, default True
            Repeat the columns of :attr:`trials` on every frame (so that
            :meth:`from_frame` lifts them back).

        Returns
        -------
        pandas.DataFrame
            Columns: the trial id, time, the four quaternion columns, any
            :attr:`frame_data` columns, then the covariates.

        Examples
        --------
        >>> from orientreg import quaternion as oq
        >>> ts = TrajectorySet(oq.identity(3), [0.0, 0.1, 0.2], [0, 3])
        >>> ts.to_frame().columns.tolist()
        ['trial', 'time', 'qx', 'qy', 'qz', 'qw']
        """
        trial, time, quat = self._names
        rep = np.repeat(np.arange(len(self)), self.n_frames)
        out = pd.DataFrame({trial: self.trials.index.take(rep).to_numpy(), time: self.time})
        for j, c in enumerate(quat):
            out[c] = self.quat[:, j]
        if self.frame_data is not None:
            out = pd.concat([out, self.frame_data.reset_index(drop=True)], axis=1)
        if covariates and self.trials.shape[1]:
            cov = self.trials.iloc[rep].reset_index(drop=True)
            cov = cov[[c for c in cov.columns if c not in out.columns]]
            out = pd.concat([out, cov], axis=1)
        return out

    @classmethod
    def from_rotations(cls, rotations, times, trials=None):
        """Build a set from scipy rotations, one :class:`~scipy.spatial.transform.Rotation` per trial.

        Parameters
        ----------
        rotations : sequence of scipy.spatial.transform.Rotation
            One stack of ``n_k >= 3`` rotations per trial (``len(R) == n_k``).
        times : sequence of array_like, or array_like
            Frame times per trial (``times[k]`` has ``n_k`` values, strictly
            increasing); one 1-d array serves every trial of that length.
        trials : pandas.DataFrame or sequence, optional
            The trial table (one row per trial, index = ids) or a sequence of
            trial ids; default ids ``0 .. n_trials - 1``.

        Returns
        -------
        TrajectorySet
            Quaternions ``Rotation.as_quat()`` (scalar last, as orientreg
            stores them).

        Raises
        ------
        ValueError
            Naming the trial: not a Rotation stack, or times of another length.

        Examples
        --------
        >>> from scipy.spatial.transform import Rotation
        >>> R = [Rotation.from_rotvec(np.outer(np.linspace(0, 1, 5), [0, 0, 0.4])),
        ...      Rotation.from_rotvec(np.outer(np.linspace(0, 1, 4), [0.3, 0, 0]))]
        >>> ts = TrajectorySet.from_rotations(R, [np.arange(5) / 25, np.arange(4) / 25],
        ...                                   trials=["a", "b"])
        >>> ts.n_frames.tolist(), bool(np.allclose(ts.rotations("b").as_quat(), R[1].as_quat()))
        ([5, 4], True)
        """
        from scipy.spatial.transform import Rotation

        if isinstance(rotations, Rotation):
            rotations = [rotations]
        rotations = list(rotations)
        ids = None
        if trials is not None and not isinstance(trials, pd.DataFrame):
            ids = list(trials)
            if len(ids) != len(rotations):
                raise ValueError(f"trials names {len(ids)} trials for {len(rotations)} rotations")
        name = lambda k: repr(ids[k]) if ids is not None else (  # noqa: E731
            repr(trials.index[k]) if isinstance(trials, pd.DataFrame) and k < len(trials) else k)
        shared = None  # one array of numbers for every trial
        if len(times) and np.ndim(times[0]) == 0:
            shared = np.asarray(times, dtype=float)
        elif len(times) != len(rotations):
            raise ValueError(f"times gives {len(times)} trials for {len(rotations)} rotations")
        quats, ts = [], []
        for k, R in enumerate(rotations):
            if not isinstance(R, Rotation) or R.single:
                raise ValueError(f"trial {name(k)}: expected a stack of scipy Rotations, "
                                 f"got {type(R).__name__}{' (a single rotation)' if isinstance(R, Rotation) else ''}")
            t = shared if shared is not None else np.asarray(times[k], dtype=float)
            if t.shape != (len(R),):
                raise ValueError(f"trial {name(k)}: {len(R)} rotations but times of shape {t.shape}")
            quats.append(R.as_quat())
            ts.append(t)
        n = np.array([len(t) for t in ts], dtype=np.intp)
        offsets = np.concatenate([[0], np.cumsum(n)])
        if ids is not None:
            trials = pd.DataFrame(index=pd.Index(ids, name="trial"))
        return cls(np.concatenate(quats) if quats else np.empty((0, 4)),
                   np.concatenate(ts) if ts else np.empty(0), offsets, trials=trials)

    def rotations(self, trial):
        """One trial's orientations as a scipy :class:`~scipy.spatial.transform.Rotation` stack.

        Parameters
        ----------
        trial : trial id
            A label of :attr:`trials`' index.

        Returns
        -------
        scipy.spatial.transform.Rotation
            ``Rotation.from_quat(q)`` of the trial's stored quaternions
            (scalar last, so ``.as_quat()`` gives them back, up to sign).

        Examples
        --------
        >>> from orientreg import quaternion as oq
        >>> ts = TrajectorySet(oq.expmap([[0, 0, 0.0], [0, 0, .1], [0, 0, .2]]), [0, 1, 2.0], [0, 3])
        >>> ts.rotations(0).as_rotvec()[:, 2]
        array([0. , 0.1, 0.2])
        """
        from scipy.spatial.transform import Rotation

        pos = self.trials.index.get_indexer([trial])
        if pos[0] < 0:
            raise ValueError(f"no trial {trial!r}; trials are {list(self.trials.index[:10])}"
                             + (" ..." if len(self) > 10 else ""))
        k = int(pos[0])
        return Rotation.from_quat(self.quat[self.offsets[k]:self.offsets[k + 1]])

    # ------------------------------------------------------------ container
    def __len__(self):
        return self.offsets.size - 1

    @property
    def n_trials(self):
        """Number of trials."""
        return len(self)

    @property
    def n_frames(self):
        """Frames per trial, ndarray of int (n_trials,)."""
        return np.diff(self.offsets)

    @property
    def duration(self):
        """Clock time from each trial's first frame to its last, ndarray (n_trials,)."""
        return self.time[self.offsets[1:] - 1] - self.time[self.offsets[:-1]]

    def __repr__(self):
        return (f"<TrajectorySet: {len(self)} trials, {self.offsets[-1]} frames, "
                f"covariates {list(self.trials.columns)}>")

    def select(self, key):
        """A subset of the trials, as a new :class:`TrajectorySet`.

        Parameters
        ----------
        key : array_like of bool, or trial id(s)
            A boolean mask over the trials (array, or Series aligned with
            :attr:`trials`, e.g. ``ts.trials.task == "a"``), a list of trial
            ids (the result keeps that order), or a single trial id.
            Unknown or repeated ids are an error (trial ids stay unique).

        Returns
        -------
        TrajectorySet

        Examples
        --------
        >>> from orientreg import quaternion as oq
        >>> ts = TrajectorySet(oq.identity(9), np.tile([0.0, 1, 2], 3), [0, 3, 6, 9])
        >>> ts[[2, 0]].trials.index.tolist(), len(ts.select(ts.trials.index > 0))
        ([2, 0], 2)
        """
        pos = positions(self.trials.index, key)
        new_off, rows = take(self.offsets, pos)
        frame_data = (None if self.frame_data is None
                      else self.frame_data.iloc[rows].reset_index(drop=True))
        return type(self)._from_parts(self.quat[rows], self.time[rows], new_off,
                                      self.trials.iloc[pos].copy(), frame_data, self._names,
                                      checked=True)

    __getitem__ = select

    # ------------------------------------------------------------- pipeline
    def _cached_speed_profiles(self, chunk_size=None):
        """The empirical speed profiles (ragged), computed once and cached; steps 2-3.

        Sign continuity needs no copy of the quaternions: every later step
        aligns the signs of the frames it combines (see
        :func:`orientreg._pipeline.speed_profiles`).  The cached array
        itself: callers must not write to it.
        """
        if "alpha" not in self._cache:
            self._cache["alpha"] = speed_profiles(self.quat, self.offsets, chunk_size)
        return self._cache["alpha"]

    def _known_speed_profiles(self):
        """The cached empirical speed profiles, or None when not computed yet (no work done)."""
        return self._cache.get("alpha")

    def speed_profiles(self):
        """Empirical speed profile of every trial (ragged, shape (n_frames,)).

        See :func:`orientreg.speed.speed_profile`.

        Examples
        --------
        >>> from orientreg import quaternion as oq
        >>> q = oq.expmap([[0, 0, 0.0], [0, 0, 0.1], [0, 0, 0.4], [0, 0, 0.5]])
        >>> TrajectorySet(q, [0, 1, 2, 3], [0, 4]).speed_profiles()
        array([0. , 0.2, 0.8, 1. ])
        """
        return self._cached_speed_profiles().copy()

    def _cached_beta_params(self):
        """``fit_beta`` of the set's speed profiles ``(a, b)``, fitted once and cached."""
        if "beta" not in self._cache:
            self._cache["beta"] = fit_beta(self._cached_speed_profiles(), self.offsets)
        return self._cache["beta"]

    def beta_fit(self):
        """Per-trial Beta fit of the speed profiles (:func:`orientreg.speed.fit_beta`).

        Returns
        -------
        pandas.DataFrame
            Columns ``a`` and ``b``, index = trial ids.

        Examples
        --------
        >>> from scipy.special import betainc
        >>> from orientreg import quaternion as oq
        >>> t = np.linspace(0, 1, 40)
        >>> q = oq.expmap(np.outer(betainc(2.0, 3.0, t), [0, 0, 1.0]))
        >>> TrajectorySet(q, t, [0, 40]).beta_fit().round(4)
                 a    b
        trial
        0      2.0  3.0
        """
        a, b = self._cached_beta_params()
        return pd.DataFrame({"a": a, "b": b}, index=self.trials.index)

    def _slerp_speed_spec(self, speed, n_points, chunk_size=None):
        """The per-frame speed placing the slerp, its label, and the same on the grid.

        For ``"average"`` the first item is None and the average profile on the
        grid is the third: the slerp is placed block by block from it.
        """
        off = self.offsets
        alpha = self._cached_speed_profiles(chunk_size)
        grid = np.linspace(0.0, 1.0, n_points)
        if isinstance(speed, str):
            if speed == "empirical":
                on_grid = grid_profiles(alpha, off, n_points, chunk_size)
                # the average profile, for speed="average" (the same numbers
                # as average_profile computes)
                self._cache.setdefault(("average", n_points), on_grid.mean(axis=0))
                return alpha, "empirical", on_grid
            if speed == "average":
                avg = self._cache.get(("average", n_points))
                if avg is None:  # average_profile, in blocks
                    avg = grid_profiles(alpha, off, n_points, chunk_size).mean(axis=0)
                # a read-only view: copied by _residual_sets when a set is made from it
                return None, "average", np.broadcast_to(avg, (len(self), n_points))
            if speed == "beta":
                a, b = self._cached_beta_params()
                n = self.n_frames
                out = special.betainc(np.repeat(a, n), np.repeat(b, n), relative_time(off))
                out[off[:-1]] = 0.0
                out[off[1:] - 1] = 1.0
                return out, "beta", special.betainc(a[:, None], b[:, None], grid)
            raise ValueError(
                f"speed must be one of {_SPEEDS} or a mapping from trial id to alpha; got {speed!r}"
            )
        if not hasattr(speed, "keys"):
            raise ValueError(
                f"speed must be one of {_SPEEDS} or a mapping from trial id to alpha; "
                f"got {type(speed).__name__}"
            )
        given = _given_alpha(speed, self.trials.index, self.n_frames)
        return given, "given", grid_profiles(given, off, n_points, chunk_size)

    def slerp_residuals(self, n_points=50, speed="empirical", chunk_size=None, beta=True,
                        engine="numpy"):
        """Slerp-residual curves of every trial in the tangent space (pipeline steps 2-7).

        Parameters
        ----------
        n_points : int, default 50
            Size of the relative-time grid ``u_k = k / (n_points - 1)``.
        speed : {"empirical", "average", "beta"} or mapping, default "empirical"
            How the slerp between each trial's endpoints is placed in time:
            the trial's own speed profile (the paper's default), the average
            profile over all trials of the set, the trial's fitted Beta CDF,
            or given values (a mapping from trial id to an array of that
            trial's length, 0 at its first frame and 1 at its last).
        chunk_size : int, optional
            Trials processed together.  Every step runs on one block of
            trials at a time, so the working memory beyond the inputs and the
            result is proportional to the block; the default blocks hold
            about 16384 frames (some 330 trials of 50 frames).  The result
            does not depend on it (to rounding, 1e-15).
        beta : bool, default True
            Add the columns ``beta_a`` and ``beta_b`` to the trial table: the
            per-trial Beta fit of the *empirical* profile (:meth:`beta_fit`,
            fitted once per set and shared by every residual set made from
            it).  False skips the fit (its cost is on the benchmarks page), as
            :func:`~orientreg.error_table` does unless a formula names a
            Beta column.
        engine : {"numpy", "numba"}, default "numpy"
            Who computes steps 4-7 (slerp, residual, resampling, log map):
            numpy, or a compiled loop over each trial's frames (the optional
            dependency numba: ``pip install "orientreg[numba]"``; an
            ImportError naming that command when it is missing).  The same
            curves to the bit, in about half the time of that step; the
            first call after an install compiles the kernels (a few seconds,
            then cached on disk).  The speed profiles stay numpy's.

        Returns
        -------
        SlerpResiduals
            ``tangent`` (n_trials, n_points, 3); ``trials`` adds ``duration``
            (clock time from first to last frame), ``n_frames`` and, with
            ``beta=True``, ``beta_a`` and ``beta_b`` (last), replacing any
            columns of those names; ``alpha`` (n_trials, n_points) is the
            speed used on the grid: the empirical or given profiles linearly
            resampled, the average profile itself, or the Beta CDFs at the grid.

        Notes
        -----
        Faraway & Choe (2009), section 3.3: continuity (step 2), speed
        profile (3), slerp at that speed (4), ``r_i = S_i^* q_i`` (5), linear
        interpolation onto the grid then renormalisation (6), log map (7).
        A trial that does not rotate has ``alpha = t`` and a zero residual.

        Examples
        --------
        >>> from orientreg import quaternion as oq
        >>> q = oq.expmap([[0, 0, 0.0], [0.1, 0, 0.3], [0, 0, 1.0]])
        >>> sr = TrajectorySet(q, [0, 1, 2], [0, 3]).slerp_residuals(n_points=3)
        >>> sr.tangent.shape, sr.trials.columns.tolist()
        ((1, 3, 3), ['duration', 'n_frames', 'beta_a', 'beta_b'])
        """
        return self._residual_sets((speed,), n_points, chunk_size, beta, engine=engine)[0]

    def _residual_sets(self, speeds, n_points=50, chunk_size=None, beta=True, max_norm=(),
                       table=True, engine="numpy"):
        """:meth:`slerp_residuals` at each of ``speeds``, from one pass over the frames.

        For the speeds whose positions are in ``max_norm``: only each curve's
        largest norm (n_trials,), the slerp's error at that speed
        (:func:`orientreg._pipeline.tangent_curves`), not a SlerpResiduals.
        ``table=False`` (for a caller that needs only the set's own columns:
        :func:`~orientreg.error_table` without formulas): the curves
        (n_trials, n_points, 3) themselves, no SlerpResiduals and no trial
        table (``beta`` is then ignored).
        """
        n_points = check_n_points(n_points)
        chunk_size = check_chunk_size(chunk_size)
        engine = check_engine(engine)
        off = self.offsets
        # the average profile is the mean of the empirical ones on the grid:
        # an empirical speed, when asked for too, gives it
        order = sorted(range(len(speeds)), key=lambda k: isinstance(speeds[k], str)
                       and speeds[k] == "average")
        specs = [None] * len(speeds)
        for k in order:
            specs[k] = self._slerp_speed_spec(speeds[k], n_points, chunk_size)
        jobs = [(alpha, grid[0] if alpha is None else None) for alpha, _, grid in specs]
        curves = tangent_curves(self.quat, off, jobs, n_points, chunk_size=chunk_size,
                                max_norm=max_norm, engine=engine)
        if not table:  # the curves (or largest norms) only, no residual sets
            return curves
        grid = np.linspace(0.0, 1.0, n_points)
        trials = self.trials.copy()
        trials["duration"] = self.duration
        trials["n_frames"] = self.n_frames
        if beta:  # the one place beta_a, beta_b enter a trial table
            a, b = self._cached_beta_params()
            trials = trials.drop(columns=["beta_a", "beta_b"], errors="ignore")
            trials["beta_a"] = a
            trials["beta_b"] = b
        return [tangent if k in max_norm else
                SlerpResiduals(tangent, t=grid, trials=trials, speed=label,
                               alpha=alpha_grid if alpha_grid.flags.writeable else alpha_grid.copy(),
                               copy=False)
                for k, (tangent, (_, label, alpha_grid)) in enumerate(zip(curves, specs))]


def _sort_long(frame, trial, time):
    """Sort a long frame by (trial, time); segment boundaries without groupby.

    Returns the sorted unique ids, the row order (None when the frame is
    already sorted), the offsets and the sorted times.  A frame that is
    already sorted is recognised by blocks of frames (:func:`_sorted_segments`):
    no per-frame array but the times (400 MB of trial codes and as much of
    their differences at 50 million frames).
    """
    tcol = frame[trial]
    numpy_int = isinstance(tcol.dtype, np.dtype) and tcol.dtype.kind in "iub"
    if not numpy_int and tcol.isna().any():  # numpy integers are never missing
        raise ValueError(f"column {trial!r} has missing trial ids")
    tvals = _seconds(frame[time], time)
    fast = _sorted_segments(tcol.to_numpy(), tvals)
    if fast is not None:
        return fast[0], None, fast[1], tvals
    codes, uniques = _factorize_sorted(tcol)
    dc = np.diff(codes)
    if np.all(dc >= 0) and np.all((dc > 0) | (np.diff(tvals) > 0)):
        order = None
    else:
        # by time, then stably by trial (faster than lexsort on large frames)
        order = np.argsort(tvals, kind="stable")
        key = codes[order]
        order = order[np.argsort(key.astype(np.int32) if len(uniques) < 2**31 else key,
                                 kind="stable")]
        codes, tvals = codes[order], tvals[order]
    counts = np.bincount(codes, minlength=len(uniques))
    off = np.concatenate([[0], np.cumsum(counts)]).astype(np.intp)
    return uniques, order, off, tvals


def _sorted_segments(values, tvals):
    """``(sorted unique ids, offsets)`` of numeric trial ids already sorted, times
    strictly increasing within each trial; None otherwise (or for one frame).

    By blocks of :data:`_CHECK_FRAMES` frames: the temporaries do not grow
    with the frame.
    """
    n = values.size
    if values.dtype.kind not in "iuf" or n < 2:
        return None
    starts = [np.zeros(1, dtype=np.intp)]
    for a in range(0, n - 1, _CHECK_FRAMES):
        b = min(a + _CHECK_FRAMES, n - 1)  # the steps from frame i to i + 1, a <= i < b
        v0, v1 = values[a:b], values[a + 1:b + 1]
        if not (v1 >= v0).all():
            return None
        new = v1 != v0
        if not (new | (tvals[a + 1:b + 1] > tvals[a:b])).all():
            return None
        starts.append(np.flatnonzero(new) + (a + 1))
    starts = np.concatenate(starts)
    return values[starts], np.append(starts, n).astype(np.intp)


def _seconds(values, name):
    """Clock times as float seconds: numbers as they are, datetimes and durations converted.

    A timedelta column becomes its seconds; a datetime column (with or
    without a time zone) the seconds since its earliest time (only
    differences within a trial matter).  NaT becomes NaN, refused later with
    the trial named.  Anything else that is not numeric is a ValueError.
    """
    if isinstance(values, pd.Series) and isinstance(values.dtype, pd.DatetimeTZDtype):
        values = values.dt.tz_convert("UTC").dt.tz_localize(None)
    arr = values.to_numpy() if isinstance(values, (pd.Series, pd.Index)) else np.asarray(values)
    if arr.dtype == np.float64:  # seconds already (NaN for missing values)
        return arr
    if arr.dtype.kind == "M":
        arr = arr.astype("datetime64[ns]")
        ok = ~np.isnat(arr)
        origin = arr[ok].min() if ok.any() else np.datetime64(0, "ns")
        arr = arr - origin
    if arr.dtype.kind == "m":
        arr = arr.astype("timedelta64[ns]")
        out = arr.astype(np.int64).astype(float) / 1e9
        out[np.isnat(arr)] = np.nan
        return out
    try:
        if isinstance(values, (pd.Series, pd.Index)):
            return _float_values(values)
        return np.asarray(values, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"column {name!r} must be numeric seconds, datetimes or timedeltas; "
            f"got {arr.dtype} ({err})"
        ) from None


def _float_values(col):
    """``col.to_numpy(dtype=float, na_value=np.nan)``: the same values, without a copy of a
    float64 column (whose missing values are NaN already; possibly a read-only view)."""
    values = col.to_numpy()
    if values.dtype == np.float64:
        return values
    return col.to_numpy(dtype=float, na_value=np.nan)


def _factorize_sorted(col):
    """``pd.factorize(col, sort=True)``, without hashing when ``col`` is numeric and sorted.

    Long frames usually come sorted by trial: the codes are then a running
    count of the changes of id (the same codes and sorted uniques).
    """
    values = col.to_numpy()
    if values.dtype.kind in "iuf" and values.size > 1:
        step = values[1:] >= values[:-1]
        if step.all():
            new = np.empty(values.size, dtype=bool)
            new[0] = True
            np.not_equal(values[1:], values[:-1], out=new[1:])
            return np.cumsum(new, dtype=np.intp) - 1, values[new]
    return pd.factorize(col, sort=True)


def _given_alpha(speed, index, n_frames):
    """Concatenate a mapping {trial id: alpha} in array order, checking each trial."""
    keys = pd.Index(list(speed.keys()))
    missing = index[~index.isin(keys)]
    extra = keys[~keys.isin(index)]
    if len(missing) or len(extra):
        raise ValueError(
            f"speed mapping must have one entry per trial: missing {first_ids(missing)}, "
            f"unknown {first_ids(extra)}"
        )
    parts = [np.asarray(speed[i], dtype=float) for i in index]  # user data, one array per trial
    lengths = np.array([p.size for p in parts])
    bad = (lengths != n_frames) | np.array([p.ndim != 1 for p in parts])
    if np.any(bad):
        raise ValueError(
            f"speed arrays do not match the trials' frame counts for trials "
            f"{_name_trials(np.asarray(index), bad)}"
        )
    alpha = np.concatenate(parts)
    off = np.concatenate([[0], np.cumsum(n_frames)])
    ids = np.asarray(index)
    if not np.all(np.isfinite(alpha)):
        raise ValueError(f"speed has NaN or infinite values for trials "
                         f"{_name_trials(ids, _per_trial_any(~np.isfinite(alpha), off))}")
    ends = (np.abs(alpha[off[:-1]]) > 1e-8) | (np.abs(alpha[off[1:] - 1] - 1.0) > 1e-8)
    if np.any(ends):
        raise ValueError(f"speed must be 0 at the first frame and 1 at the last; not so for "
                         f"trials {_name_trials(ids, ends)}")
    return alpha
