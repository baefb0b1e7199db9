"""Periodic recordings: segment orientations from marker clusters, cut into cycles.

A periodic task (wheelchair propulsion, gait, cycling) is recorded as one
long take.  To model it with the slerp-residual method each repetition must
become a trial.  The steps here:

1. :func:`cluster_orientation`: the orientation of one segment relative to
   another (the hand in the forearm) from two rigid three-marker clusters,
   frame by frame, with short gaps filled on the sphere (the gap policy of
   :mod:`orientreg.io`).
2. :func:`find_cuts`: the cut frames of a one-dimensional cycle signal, by
   :func:`scipy.signal.find_peaks`.
3. :func:`segment_cycles`: the cut rule applied to orientations (by default
   the successive minima of the rotation angle from a reference orientation),
   returning a :class:`~orientreg.trajectory.TrajectorySet` with one trial per
   cycle and a trial table recording side, cycle number and times.
"""

import warnings

import numpy as np
import pandas as pd
from scipy.signal import find_peaks

from orientreg import quaternion as oq
from orientreg._ragged import QUAT_COLUMNS
from orientreg._validation import first_ids
from orientreg.frames import cluster_frame, relative_orientation
from orientreg.io import GapWarning, fill_gaps, find_gaps, marker_array
from orientreg.trajectory import TrajectorySet

__all__ = ["cluster_orientation", "find_cuts", "cut_signal", "segment_cycles", "cut_events"]

QUAT = QUAT_COLUMNS  # the long table's quaternion columns


def _three(names, what):
    names = [str(n) for n in names]
    if len(names) != 3:
        raise ValueError(
            f"{what} must name exactly three cluster markers (m1, m2, m3); got {names}"
        )
    return names


def cluster_orientation(markers, parent, child, max_gap=5, frame="frame", time="time"):
    """Orientation of a child segment in a parent segment's frame, per frame.

    Parameters
    ----------
    markers : pandas.DataFrame
        Long marker table (:func:`orientreg.io.read_c3d`): columns ``frame``,
        ``time``, ``marker``, ``x``, ``y``, ``z``.
    parent, child : sequence of 3 str
        The markers ``(m1, m2, m3)`` of each rigid cluster (e.g. forearm and
        glove).  Each frame is :func:`orientreg.frames.cluster_frame`:
        ``x = unit(m2 - m1)``, ``z = unit(cross(x, m3 - m1))``,
        ``y = cross(z, x)``, columns are the axes.
    max_gap : int, default 5
        Longest gap, in frames, filled by slerp (see Notes).
    frame, time : str
        Column names of the frame number and time in ``markers``.

    Returns
    -------
    pandas.DataFrame
        One row per frame: ``frame``, ``time``, ``qx, qy, qz, qw`` (the
        relative orientation ``R_parent^T R_child`` as a quaternion, made
        continuous along the recording) and ``status``: ``"observed"``,
        ``"filled"`` (interpolated) or ``"missing"`` (a gap longer than
        ``max_gap`` or at either end of the recording: the quaternion is
        NaN there, and :func:`segment_cycles` splits the recording at it).
        ``attrs["gaps"]`` is the gap report (:func:`orientreg.io.fill_gaps`),
        one dict per gap with ``start``, ``stop`` (frame numbers, inclusive),
        ``length``, ``interior`` and ``filled``; ``pd.DataFrame(attrs["gaps"])``
        tabulates it.  (Plain records, so that ``pd.concat`` of several
        sides works.)

    Notes
    -----
    Gap policy.  A frame is missing when any of the six markers is missing.
    Orientations, not positions, are interpolated: an interior gap of at most
    ``max_gap`` frames is filled with the slerp between the relative
    orientations at its two ends, at the frames' times.  Interpolating the
    markers linearly and then building frames would not stay on a rigid
    motion; the slerp does.  Sign continuity (``q`` vs ``-q``) is made on
    the observed frames first, so the slerp takes the short way.

    Examples
    --------
    >>> rows = []
    >>> for f in range(3):  # the child cluster turns 0, 45, 90 degrees about z
    ...     c, s = np.cos(f * np.pi / 4), np.sin(f * np.pi / 4)
    ...     pts = {"p1": (0, 0, 0), "p2": (1, 0, 0), "p3": (0, 1, 0),
    ...            "c1": (0, 0, 0), "c2": (c, s, 0), "c3": (-s, c, 0)}
    ...     rows += [(f, f / 10, m, *xyz) for m, xyz in pts.items()]
    >>> mk = pd.DataFrame(rows, columns=["frame", "time", "marker", "x", "y", "z"])
    >>> q = cluster_orientation(mk, ["p1", "p2", "p3"], ["c1", "c2", "c3"])
    >>> np.degrees(oq.angle(q[list(QUAT)].to_numpy())).round(6)
    array([ 0., 45., 90.])
    """
    parent = _three(parent, "parent")
    child = _three(child, "child")
    pos, frames = marker_array(markers, parent + child, frame=frame)
    if time in markers.columns:
        t = markers.groupby(frame, sort=True)[time].first().reindex(frames).to_numpy(float)
    else:
        rate = markers.attrs.get("rate")
        if rate is None:
            raise ValueError(f"the marker table has no column {time!r} and no attrs['rate']")
        t = frames / float(rate)
    n = len(frames)
    if n and np.any(np.diff(frames) != 1):
        raise ValueError(
            "cluster_orientation needs one row per frame without jumps in the frame "
            f"numbers; frames jump after {frames[:-1][np.diff(frames) != 1][:5].tolist()}"
        )
    ok = np.isfinite(pos).all(axis=(1, 2))
    q = np.full((n, 4), np.nan)
    if ok.any():
        p = pos[ok]
        R = []
        for what, names, cl in (("parent", parent, p[:, :3]), ("child", child, p[:, 3:])):
            try:
                R.append(cluster_frame(cl[:, 0], cl[:, 1], cl[:, 2]))
            except ValueError as exc:
                # name the recording's frames (cluster_frame counts observed frames only)
                a, c = cl[:, 1] - cl[:, 0], cl[:, 2] - cl[:, 0]
                size = np.maximum(np.linalg.norm(a, axis=1), np.linalg.norm(c, axis=1))
                flat = np.linalg.norm(np.cross(a, c), axis=1) <= 1e-6 * size**2
                bad = frames[ok][flat | (size == 0)]
                raise ValueError(
                    f"degenerate {what} cluster {names} (coincident or collinear markers)"
                    + (f" at frames {first_ids(bad)}" if len(bad) else "")
                    + f": {exc}"
                ) from exc
        R_parent, R_child = R
        q[ok] = oq.make_continuous(relative_orientation(R_parent, R_child))
    filled, gaps = fill_gaps(q, max_gap=max_gap, method="slerp", time=t)
    was_filled = np.isfinite(filled).all(axis=1)
    status = np.where(ok, "observed", np.where(was_filled, "filled", "missing"))
    gaps = gaps.drop(columns="column")
    gaps["start"] = frames[gaps["start"].to_numpy()] if len(gaps) else gaps["start"]
    gaps["stop"] = frames[gaps["stop"].to_numpy()] if len(gaps) else gaps["stop"]
    out = pd.DataFrame({"frame": frames, "time": t})
    for k, name in enumerate(QUAT):
        out[name] = filled[:, k]
    out["status"] = pd.Categorical(status, categories=["observed", "filled", "missing"])
    out.attrs["gaps"] = gaps.to_dict("records")
    out.attrs["parent"] = parent
    out.attrs["child"] = child
    return out


def find_cuts(signal, cut="minima", prominence=None, min_distance=2):
    """Cut frames of a cycle signal: its prominent minima (or maxima).

    Parameters
    ----------
    signal : array_like, shape (n_frames,)
        A finite signal with one marked extreme per cycle.
    cut : {"minima", "maxima", "both"}
        Which extremes mark the cycle boundaries.  ``"both"`` cuts at minima
        and maxima, so each piece is a half cycle from one extreme to the
        other; where two cuts of one kind follow each other, the more extreme
        is kept, so that minima and maxima alternate.
    prominence : float, optional
        Minimum prominence (:func:`scipy.signal.find_peaks`) of a cut, in the
        signal's units.  Default: half the signal's 5-95 % range, which keeps
        the main extreme of each cycle and ignores wiggles.
    min_distance : int, default 2
        Minimum number of frames between cuts (so every cycle has at least
        ``min_distance + 1`` frames).

    Returns
    -------
    ndarray of int
        Increasing frame positions of the cuts; cycle ``k`` runs from cut
        ``k`` to cut ``k + 1``, both inclusive.

    Examples
    --------
    >>> t = np.arange(0, 3, 0.01)
    >>> find_cuts(np.cos(2 * np.pi * t))  # minima at t = 0.5, 1.5, 2.5
    array([ 50, 150, 250])
    >>> find_cuts(np.cos(2 * np.pi * t), cut="both")  # half cycles
    array([ 50, 100, 150, 200, 250])
    """
    if cut not in ("minima", "maxima", "both"):
        raise ValueError(f'cut must be "minima", "maxima" or "both"; got {cut!r}')
    x = np.asarray(signal, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"signal must be 1-d; got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        bad = np.flatnonzero(~np.isfinite(x))
        raise ValueError(f"signal is not finite at frames {first_ids(bad)}")
    if len(x) < 3:
        return np.zeros(0, dtype=np.intp)
    if prominence is None:
        lo, hi = np.percentile(x, [5, 95])
        prominence = 0.5 * (hi - lo)
        if prominence <= 0:
            return np.zeros(0, dtype=np.intp)
    dist = max(int(min_distance), 1)
    if cut != "both":
        y = -x if cut == "minima" else x
        peaks, _ = find_peaks(y, prominence=prominence, distance=dist)
        return peaks.astype(np.intp)
    lows, _ = find_peaks(-x, prominence=prominence, distance=dist)
    highs, _ = find_peaks(x, prominence=prominence, distance=dist)
    at = np.concatenate([lows, highs])
    is_high = np.concatenate([np.zeros(len(lows), bool), np.ones(len(highs), bool)])
    order = np.argsort(at, kind="stable")
    at, is_high = at[order], is_high[order]
    # runs of one kind -> keep the most extreme member of each run
    run = np.cumsum(np.concatenate([[True], is_high[1:] != is_high[:-1]])) - 1
    score = np.where(is_high, x[at], -x[at])
    best = pd.Series(score).groupby(run).idxmax().to_numpy()
    return at[best].astype(np.intp)


def _chordal_mean(q):
    """Principal eigenvector of sum q q^T: the sign-invariant mean orientation."""
    _, vec = np.linalg.eigh(q.T @ q)
    return vec[:, -1]


def cut_signal(quat, reference="extreme"):
    """The default cycle signal: rotation angle from a reference orientation.

    Parameters
    ----------
    quat : array_like, shape (n_frames, 4)
        Finite orientations of one periodic recording.
    reference : "extreme", "first" or array_like of shape (4,)
        ``"extreme"``: the observed orientation farthest (in rotation angle)
        from the recording's mean orientation (the principal eigenvector of
        ``sum q q^T``), i.e. one end of the swing, so the angle has a single
        minimum per cycle; ``"first"``: the first frame; or a quaternion.
        ``"extreme"`` is one frame: an outlying frame (a marker swap) would
        become the reference, so pass one explicitly for noisy data.

    Returns
    -------
    angle : ndarray, shape (n_frames,)
        Radians in ``[0, pi]``.
    reference : ndarray, shape (4,)

    Examples
    --------
    A swing between 0 and 1 radian about z, twice:

    >>> swing = 0.5 * (1 - np.cos(np.linspace(0, 4 * np.pi, 9)))
    >>> q = oq.expmap(np.outer(swing, [0, 0, 1.0]))
    >>> ang, ref = cut_signal(q, reference="first")
    >>> ang.round(3)
    array([0. , 0.5, 1. , 0.5, 0. , 0.5, 1. , 0.5, 0. ])
    """
    q = oq.normalize(quat)
    if q.ndim != 2:
        raise ValueError(f"quat must have shape (n_frames, 4); got {q.shape}")
    if isinstance(reference, str):
        if reference == "extreme":
            ref = q[np.argmax(oq.angle(q, _chordal_mean(q)))]
        elif reference == "first":
            ref = q[0]
        else:
            raise ValueError(
                f'reference must be "extreme", "first" or a quaternion; got {reference!r}'
            )
    else:
        ref = oq.normalize(np.asarray(reference, dtype=float).reshape(4))
    return oq.angle(q, ref), ref


def _report_gaps(fr, valid, jump, where, on_gap):
    """Warn (``on_gap="drop"``) or raise about one group's unfilled gaps.

    ``fr`` the frame numbers, ``valid`` the usable frames, ``jump`` True
    where the frame numbers jump (a gap between rows).
    """
    gaps = find_gaps(~valid)
    gap_text = [f"{fr[a]}-{fr[b]}" if a != b else f"{fr[a]}"
                for a, b in zip(gaps["start"], gaps["stop"])]
    gap_text += [f"{fr[i - 1] + 1}-{fr[i] - 1}" for i in np.flatnonzero(jump)]
    if gap_text:
        msg = (
            f"unfilled gaps{where} at frames {', '.join(gap_text)}: the recording is split "
            "there, so no cycle spans a gap (the cycle around each gap is dropped)"
        )
        if on_gap == "raise":
            raise ValueError(msg)
        warnings.warn(msg, GapWarning, stacklevel=4)  # segment_cycles' caller


def _first_half(sig, a, c0, c1, prom, dist):
    """True when ``sig[a:c0 + 1]``, before a run's first cut ``c0``, is a complete half cycle.

    It is when the run's first frame is the segment's opposite extreme and
    would pass as a cut itself: ``|sig[c0] - sig[a]| >= prom`` and at least
    ``dist`` frames before ``c0``.  ``c1`` (the next cut, or -1) only says
    which kind of extreme ``c0`` is when the segment is flat.
    """
    if c0 - a < dist:
        return False
    seg = sig[a:c0 + 1]
    high = sig[c0] >= seg.max() if c1 < 0 else sig[c0] > sig[c1]
    start_extreme = sig[a] <= seg.min() if high else sig[a] >= seg.max()
    return bool(start_extreme and abs(sig[c0] - sig[a]) >= prom)


def _segment_group(g, key, *, by, time, quat, frame, signal, reference, cut, prominence,
                   min_period, max_period, on_gap):
    """The cycles of one group's recording, for :func:`segment_cycles`.

    ``g`` holds the group's rows (all of ``orientations`` without ``by``),
    ``key`` its level (None without ``by``); the keywords are those of
    :func:`segment_cycles`.  Returns ``(piece, tab)``, the long frame table
    and the trial rows of its complete cycles, or None when it has none.
    """
    has_frame = frame is not None and frame in g.columns
    has_status = "status" in g.columns
    where = "" if by is None else f" ({by} = {key})"
    g = g.sort_values(frame if has_frame else time, kind="stable")
    t = g[time].to_numpy(dtype=float)
    q = g[quat].to_numpy(dtype=float)
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError(f"times must be finite and strictly increasing{where}")
    fr = g[frame].to_numpy() if has_frame else np.arange(len(g))
    valid = np.isfinite(q).all(axis=1)
    zero = valid & ~(np.linalg.norm(np.where(valid[:, None], q, 1.0), axis=1) > 0)
    if zero.any():
        raise ValueError(f"zero-norm quaternions{where} at frames {first_ids(fr[zero])}")
    if signal is not None:
        valid &= np.isfinite(g[signal].to_numpy(dtype=float))
    jump = np.concatenate([[False], np.diff(fr) != 1]) if has_frame else np.zeros(len(g), bool)
    _report_gaps(fr, valid, jump, where, on_gap)
    if valid.sum() < 3:
        return None
    qv = oq.normalize(q[valid])
    if signal is None:
        ref = reference
        if isinstance(reference, dict):
            if key not in reference:
                raise ValueError(f"reference has no entry for {by} = {key!r}")
            ref = reference[key]
        sig_v, _ = cut_signal(qv, ref)
    else:
        sig_v = g[signal].to_numpy(dtype=float)[valid]
    # runs of consecutive valid frames: positions in the valid subset
    pos = np.flatnonzero(valid)
    new_run = np.concatenate([[True], (np.diff(pos) != 1) | jump[pos[1:]]])
    run_start = np.flatnonzero(new_run)
    run_stop = np.append(run_start[1:], len(pos))
    dt = np.median(np.diff(t)) if len(t) > 1 else 1.0
    dist = 2 if min_period is None else max(2, int(np.ceil(float(min_period) / dt)))
    if prominence is None:
        lo, hi = np.percentile(sig_v, [5, 95])
        prom = 0.5 * (hi - lo)
    else:
        prom = prominence
    starts = []
    for a, b in zip(run_start, run_stop):  # a few runs, split at long gaps
        cuts = find_cuts(sig_v[a:b], cut=cut, prominence=prom, min_distance=dist) + a
        if cut == "both" and len(cuts) and _first_half(
                sig_v, a, cuts[0], cuts[1] if len(cuts) > 1 else -1, prom, dist):
            cuts = np.concatenate([[a], cuts])  # the movement before the first cut
        starts.append(np.column_stack([cuts[:-1], cuts[1:]]))
    se = np.concatenate(starts) if starts else np.zeros((0, 2), np.intp)
    if max_period is not None and len(se):
        span = t[pos[se[:, 1]]] - t[pos[se[:, 0]]]
        long = span > float(max_period)
        if long.any():
            text = ", ".join(f"{t[pos[i]]:g}-{t[pos[j]]:g} s" for i, j in se[long][:10])
            warnings.warn(
                f"{int(long.sum())} cycles{where} longer than max_period = {float(max_period):g} s "
                f"dropped ({text}): a missed cut, or a pause in the movement",
                UserWarning, stacklevel=4)  # segment_cycles' caller
            se = se[~long]
    if len(se) == 0:
        return None
    first, last = pos[se[:, 0]], pos[se[:, 1]]  # rows of g
    length = last - first + 1
    idx = np.repeat(first, length) + (
        np.arange(length.sum()) - np.repeat(np.cumsum(length) - length, length)
    )
    cyc = np.arange(1, len(se) + 1)
    ids = [f"{key}-{c:02d}" for c in cyc] if by is not None else list(cyc)
    if has_status:
        filled = (g["status"].to_numpy() == "filled").astype(int)
    else:
        filled = np.zeros(len(g), int)
    nf = np.add.reduceat(filled[idx], np.cumsum(length) - length)
    piece = pd.DataFrame(
        {"trial": np.repeat(np.array(ids, dtype=object), length), "time": t[idx]}
    )
    qc = oq.normalize(q[idx])
    for k, name in enumerate(QUAT):
        piece[name] = qc[:, k]
    tab = pd.DataFrame(
        {
            "cycle": cyc,
            "start": t[first],
            "end": t[last],
            "start_frame": fr[first],
            "end_frame": fr[last],
            "n_filled": nf,
        },
        index=pd.Index(ids, name="trial"),
    )
    if cut == "both":
        tab["phase"] = np.where(sig_v[se[:, 1]] > sig_v[se[:, 0]], "rise", "fall")
    if by is not None:
        tab.insert(0, by, key)
    return piece, tab


def segment_cycles(
    orientations,
    by=None,
    *,
    time="time",
    quat=QUAT,
    frame="frame",
    signal=None,
    reference="extreme",
    cut="minima",
    prominence=None,
    min_period=None,
    max_period=None,
    on_gap="drop",
):
    """Cut a periodic recording of orientations into one trial per cycle.

    Parameters
    ----------
    orientations : pandas.DataFrame
        One row per frame (per group): ``time``, the ``quat`` columns, and
        optionally ``frame`` and the grouping column ``by``;
        :func:`cluster_orientation` gives it (concatenate the sides with a
        ``side`` column).  NaN quaternions mark unfilled gaps.
    by : str, optional
        Column whose groups (e.g. ``"side"``) are recorded and cut separately.
    time, quat, frame : column names
        ``frame`` is optional; when present, a jump in frame numbers is a gap
        too.
    signal : str, optional
        Cut on this column (e.g. a marker coordinate merged in) instead of
        the angle from a reference orientation.
    reference : "extreme", "first", array_like (4,) or dict
        Reference orientation of the default cut signal, found per group
        (:func:`cut_signal`); a dict gives one per group ``{level: reference}``.
    cut : {"minima", "maxima", "both"}
        Cycle boundaries at the signal's prominent minima (default) or
        maxima; ``"both"`` makes each trial a half cycle, from one extreme to
        the other (:func:`find_cuts`), and adds a ``phase`` column.
    prominence : float, optional
        Minimum prominence of a cut, in signal units (radians for the
        default signal); default half the signal's 5-95 % range.
    min_period : float, optional
        Minimum cycle duration in seconds (the peaks' minimum distance);
        default none beyond 2 frames.
    max_period : float, optional
        Maximum cycle duration in seconds: a longer "cycle" (a missed cut,
        a pause, several swings whose cuts were not prominent enough) is
        dropped, with a ``UserWarning`` naming its times.  Default: no
        maximum.
    on_gap : {"drop", "raise"}
        Unfilled gaps: ``"drop"`` splits the recording at each gap, so that
        the cycle spanning it is dropped, with a
        :class:`~orientreg.io.GapWarning` naming the gap's frames;
        ``"raise"`` raises ValueError instead.

    Returns
    -------
    TrajectorySet
        One trial per complete cycle, frames from one cut to the next (both
        inclusive: adjacent cycles share their cut frame), clock time kept.
        ``trials`` (index ``trial``: ``"<group>-<cycle:02d>"`` such as
        ``"L-01"``, or the cycle number without ``by``) has columns ``by``
        (when given), ``cycle``
        (1, 2, ... within the group, counting complete cycles in time order),
        ``start``, ``end`` (times of the two cuts, s), ``start_frame``,
        ``end_frame`` and ``n_filled`` (frames filled by interpolation); with
        ``cut="both"`` also ``phase``: ``"rise"`` where the signal rises over
        the half cycle (for the default signal: moving away from the
        reference orientation), ``"fall"`` where it falls.

    Notes
    -----
    Cut rule (default): per group, the angle ``angle(q_i, q_ref)`` from the
    reference orientation; cuts at its minima of prominence at least
    ``prominence`` and at least ``min_period`` apart
    (:func:`scipy.signal.find_peaks`).  Frames after the last cut are an
    incomplete cycle and are not returned; so are the frames before the
    first cut, except under ``cut="both"`` when they are a complete half
    cycle: the recording's first frame is the opposite extreme of that
    stretch and would pass as a cut (its difference from the first cut is
    at least ``prominence``, at least ``min_period`` before it), as when a
    recording starts at rest at one end of the movement.

    Which motions it suits: repeated movements whose cut signal has one
    prominent extreme per cycle (``"minima"``, ``"maxima"``), or two
    (``"both"``): gait, cycling, wheelchair propulsion, swings.  Movements
    whose repetitions differ much in amplitude, that pause between
    repetitions, or that are not repeated at all (single reaches, tasks
    with a start and stop signal) are better cut at explicit times with
    :func:`cut_events`; ``max_period`` guards against a missed cut.

    Examples
    --------
    >>> t = np.arange(0, 2.0, 0.02)
    >>> q = oq.expmap(np.outer(np.cos(2 * np.pi * t), [0, 0, 1.0]))
    >>> rec = pd.DataFrame(q, columns=list(QUAT)).assign(time=t)
    >>> ts = segment_cycles(rec, reference=oq.expmap([0, 0, -1.0]))
    >>> ts.trials[["cycle", "start", "end"]]
           cycle  start  end
    trial
    1          1    0.5  1.5
    """
    if on_gap not in ("drop", "raise"):
        raise ValueError(f'on_gap must be "drop" or "raise"; got {on_gap!r}')
    if not isinstance(orientations, pd.DataFrame):
        raise ValueError("orientations must be a pandas DataFrame (e.g. from cluster_orientation)")
    quat = list(quat)
    need = [time, *quat] + [c for c in (by, signal) if c is not None]
    absent = [c for c in need if c not in orientations.columns]
    if absent:
        raise ValueError(f"orientations has no column {absent}")
    if by is not None and orientations[by].isna().any():
        bad = first_ids(np.flatnonzero(orientations[by].isna().to_numpy()))
        raise ValueError(f"column {by!r} is missing at rows {bad}: every frame needs its group")
    if by is None:
        groups = [(None, orientations)]
    else:
        groups = list(orientations.groupby(by, sort=True, observed=True))
    pieces = []
    rows = []
    for key, g in groups:  # a handful of groups (sides), not trials
        out = _segment_group(
            g, key, by=by, time=time, quat=quat, frame=frame, signal=signal, reference=reference,
            cut=cut, prominence=prominence, min_period=min_period, max_period=max_period,
            on_gap=on_gap,
        )
        if out is not None:
            pieces.append(out[0])
            rows.append(out[1])
    if not pieces:
        raise ValueError(
            "no complete cycle found: check the cut rule (prominence, min_period, reference)"
        )
    frame_all = pd.concat(pieces, ignore_index=True)
    trials = pd.concat(rows)
    return TrajectorySet.from_frame(frame_all, trial="trial", time="time", quat=QUAT, trials=trials)


def _event_times(events, col):
    """Column ``col`` of the events table as finite floats, or ValueError naming the row."""
    raw = events[col]
    val = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=float)
    bad = ~np.isfinite(val)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"events row {events.index.tolist()[i]!r}, column {col!r}: {raw.iloc[i]!r} is not a finite "
            "number of seconds"
        )
    return val


def cut_events(orientations, events, *, time="time"):
    """Trials cut from one recording at explicit event times.

    Parameters
    ----------
    orientations : pandas.DataFrame
        One recording, one row per frame: ``time``, ``qx, qy, qz, qw``
        (scalar last) and optionally ``frame`` and ``status`` (as
        :func:`orientreg.io.joint_orientation` and
        :func:`cluster_orientation` give it).  NaN quaternions, and jumps in
        the frame numbers, are gaps.
    events : pandas.DataFrame
        One row per trial: ``start`` and ``end`` in seconds on the
        recording's clock, an optional ``trial`` column of distinct ids
        (default ``1, 2, ...`` in row order) and any trial-level columns
        (condition, side, ...).  Read from a CSV with
        ``pd.read_csv("events.csv")``.
    time : str, default "time"

    Returns
    -------
    frame : pandas.DataFrame
        The long layout :meth:`orientreg.TrajectorySet.from_frame` reads:
        ``trial``, ``time`` (clock time kept), ``qx, qy, qz, qw`` and
        ``frame`` when the recording has it; trial ``k`` holds the frames
        with ``start <= time <= end``, in the events' row order.
    trials : pandas.DataFrame
        Index ``trial``: the events' other columns (``start``, ``end`` as
        given, and every trial-level column) plus ``first_time``,
        ``last_time`` (of the frames kept), ``n_frames``, and
        ``start_frame``, ``end_frame`` (with a ``frame`` column) and
        ``n_filled`` (with a ``status`` column: frames filled by
        interpolation).

    Raises
    ------
    ValueError
        Naming the events row: a missing, non-numeric or infinite start or
        end, ``end <= start``, an event outside the recording (before its
        first or after its last time), two events that overlap (sharing one
        boundary frame is allowed, as adjacent cycles of
        :func:`segment_cycles` do), an event holding a gap or fewer than 3
        frames, or a repeated or missing trial id.  Also the recording's
        own faults: missing columns, times not strictly increasing.

    See Also
    --------
    segment_cycles : cuts periodic motion automatically.

    Examples
    --------
    >>> t = np.round(np.arange(0, 3.0, 0.1), 10)
    >>> rec = pd.DataFrame(oq.expmap(np.outer(np.sin(t), [1.0, 0, 0])), columns=list(QUAT))
    >>> rec.insert(0, "time", t)
    >>> events = pd.DataFrame({"trial": ["swing-1", "swing-2"], "start": [0.2, 1.2],
    ...                        "end": [1.0, 2.5], "speed": ["slow", "fast"]})
    >>> frame, trials = cut_events(rec, events)
    >>> trials
             start  end speed  first_time  last_time  n_frames
    trial
    swing-1    0.2  1.0  slow         0.2        1.0         9
    swing-2    1.2  2.5  fast         1.2        2.5        14
    >>> ts = TrajectorySet.from_frame(frame, trials=trials)
    >>> ts.n_trials, ts.n_frames.tolist()
    (2, [9, 14])

    An event that reaches past the recording is refused, naming its row:

    >>> cut_events(rec, pd.DataFrame({"start": [0.5], "end": [3.5]}))
    Traceback (most recent call last):
    ...
    ValueError: events row 0 (trial 1): end 3.5 s is after the recording's last time 2.9 s
    """
    if not isinstance(orientations, pd.DataFrame):
        raise ValueError("orientations must be a pandas DataFrame: one row per frame")
    if not isinstance(events, pd.DataFrame):
        raise ValueError("events must be a pandas DataFrame with columns start and end (s)")
    quat = list(QUAT)
    absent = [c for c in (time, *quat) if c not in orientations.columns]
    if absent:
        raise ValueError(f"orientations has no column {absent}")
    absent = [c for c in ("start", "end") if c not in events.columns]
    if absent:
        raise ValueError(f"events has no column {absent}; it needs start and end (seconds), "
                         f"and has {list(events.columns)}")
    has_frame = "frame" in orientations.columns
    rec = orientations.sort_values("frame" if has_frame else time, kind="stable")
    t = pd.to_numeric(rec[time], errors="coerce").to_numpy(dtype=float)
    if len(t) == 0:
        raise ValueError("orientations has no rows")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        bad = np.flatnonzero(~np.isfinite(t) | np.concatenate([[False], np.diff(t) <= 0]))
        raise ValueError(
            f"the recording's times must be finite and strictly increasing; not at rows "
            f"{first_ids(rec.index[bad])}"
        )
    q = rec[quat].to_numpy(dtype=float, na_value=np.nan)
    missing = ~np.isfinite(q).all(axis=1)
    if has_frame:
        fr = rec["frame"].to_numpy()
        jump = np.concatenate([[False], np.diff(fr) != 1])  # a gap just before this row
    else:
        fr = None
        jump = np.zeros(len(t), bool)
    n_ev = len(events)
    rowname = events.index.tolist()
    if n_ev == 0:
        raise ValueError("events has no rows: no trials to cut")
    if "trial" in events.columns:
        ids = events["trial"]
        if ids.isna().any():
            i = int(np.flatnonzero(ids.isna().to_numpy())[0])
            raise ValueError(f"events row {rowname[i]!r}: the trial id is missing")
        dup = ids.duplicated(keep="first").to_numpy()
        if dup.any():
            i = int(np.flatnonzero(dup)[0])
            raise ValueError(
                f"events row {rowname[i]!r}: trial id {ids.iloc[i]!r} is repeated"
            )
        ids = ids.tolist()
    else:
        ids = list(range(1, n_ev + 1))
    start = _event_times(events, "start")
    end = _event_times(events, "end")

    def where(i):
        return f"events row {rowname[i]!r} (trial {ids[i]!r})"

    rev = np.flatnonzero(end <= start)
    if rev.size:
        i = int(rev[0])
        raise ValueError(f"{where(i)}: end {end[i]:g} s is not after start {start[i]:g} s")
    before = np.flatnonzero(start < t[0])
    if before.size:
        i = int(before[0])
        raise ValueError(f"{where(i)}: start {start[i]:g} s is before the recording's first "
                         f"time {t[0]:g} s")
    after = np.flatnonzero(end > t[-1])
    if after.size:
        i = int(after[0])
        raise ValueError(f"{where(i)}: end {end[i]:g} s is after the recording's last "
                         f"time {t[-1]:g} s")
    lo = np.searchsorted(t, start, side="left")
    hi = np.searchsorted(t, end, side="right")  # rows lo .. hi-1
    by_start = np.argsort(start, kind="stable")
    # overlapping: the next event (in time) starts before this one's last frame
    over = np.flatnonzero(lo[by_start[1:]] < hi[by_start[:-1]] - 1)
    if over.size:
        a, b = int(by_start[over[0]]), int(by_start[over[0] + 1])
        raise ValueError(
            f"{where(b)} overlaps events row {rowname[a]!r} (trial {ids[a]!r}): "
            f"{start[b]:g} s < {end[a]:g} s; events may share a boundary frame, no more"
        )
    length = hi - lo
    short = np.flatnonzero(length < 3)
    if short.size:
        i = int(short[0])
        raise ValueError(f"{where(i)}: {int(length[i])} frames between {start[i]:g} and "
                         f"{end[i]:g} s; a trial needs at least 3")
    # a gap inside [lo, hi): a missing row, or a frame jump between two of its rows
    miss_c = np.concatenate([[0], np.cumsum(missing)])
    jump_c = np.concatenate([[0], np.cumsum(jump)])
    holes = (miss_c[hi] - miss_c[lo]) + (jump_c[hi] - jump_c[lo + 1])
    gap = np.flatnonzero(holes > 0)
    if gap.size:
        i = int(gap[0])
        rows = np.arange(lo[i], hi[i])
        bad = rows[missing[rows] | np.concatenate([[False], jump[rows[1:]]])]
        at = (f"frames {first_ids(fr[bad])}" if has_frame else f"times {first_ids(t[bad])}")
        raise ValueError(
            f"{where(i)}: the event spans a gap (missing orientations at {at}); fill short "
            "gaps first (orientreg.io.fill_gaps) or move the event"
        )
    idx = np.repeat(lo, length) + (
        np.arange(length.sum()) - np.repeat(np.cumsum(length) - length, length)
    )
    frame = pd.DataFrame({"trial": np.repeat(events["trial"].to_numpy() if "trial" in events
                                             else np.asarray(ids), length), time: t[idx]})
    if has_frame:
        frame.insert(1, "frame", fr[idx])
    for k, name in enumerate(quat):
        frame[name] = q[idx, k]
    trials = events.drop(columns=[c for c in ("trial",) if c in events.columns]).copy()
    trials.index = pd.Index(ids, name="trial")
    trials["first_time"] = t[lo]
    trials["last_time"] = t[hi - 1]
    trials["n_frames"] = length
    if has_frame:
        trials["start_frame"] = fr[lo]
        trials["end_frame"] = fr[hi - 1]
    if "status" in rec.columns:
        filled = np.concatenate([[0], np.cumsum(rec["status"].to_numpy() == "filled")])
        trials["n_filled"] = filled[hi] - filled[lo]
    return frame, trials
