"""Tables of several bodies: one joint's orientation from two of them.

Re-exported as :func:`orientreg.io.joint_orientation`.  The readers return
long tables with one row per frame and body (:func:`orientreg.io.read_sto`:
column ``body``; :func:`orientreg.io.read_c3d` with ``rotations=True``:
column ``segment``; :func:`orientreg.io.read_bvh`: column ``body``); an
analysis is one joint, the child's orientation in its parent's frame.

Internal to orientreg; use it through :mod:`orientreg.io`.
"""

import numpy as np
import pandas as pd

from orientreg import quaternion as oq
from orientreg._gaps import find_gaps
from orientreg._ragged import QUAT_COLUMNS
from orientreg._validation import first_ids

__all__ = ["joint_orientation"]


def _body_column(table, body):
    if body is not None:
        if body not in table.columns:
            raise ValueError(f"the table has no column {body!r} (body=); its columns are "
                             f"{list(table.columns)}")
        return body
    for name in ("body", "segment"):
        if name in table.columns:
            return name
    raise ValueError("the table has neither a 'body' nor a 'segment' column; name the column "
                     f"of body names with body=; its columns are {list(table.columns)}")


def _names(labels):
    """Body names in the column's category order, else in order of appearance."""
    if isinstance(labels.dtype, pd.CategoricalDtype):
        have = set(pd.unique(labels.dropna().astype(str)))
        return [str(c) for c in labels.cat.categories if str(c) in have]
    return [str(x) for x in pd.unique(labels.dropna().astype(str))]


def _one_body(table, lab, name, key, time):
    """(keys, times, quaternions, rows) of one body, sorted by key; checks repeats."""
    rows = np.flatnonzero(lab == name)
    k = table[key].to_numpy()[rows]
    try:
        k = k.astype(float) if key == time else k.astype(np.int64)
    except (TypeError, ValueError):
        raise ValueError(f"column {key!r} of body {name!r} is not numeric") from None
    if key == time and not np.all(np.isfinite(k)):
        bad = rows[~np.isfinite(k)]
        raise ValueError(f"body {name!r} has a NaN or infinite time at rows {first_ids(bad)}")
    order = np.argsort(k, kind="stable")
    rows, k = rows[order], k[order]
    rep = np.flatnonzero(np.diff(k) == 0)
    if rep.size:
        raise ValueError(
            f"body {name!r} appears twice at {key} {k[rep[0]].item()!r} (rows {rows[rep[0]]} and "
            f"{rows[rep[0] + 1]}): one row per {key} and body"
        )
    t = table[time].to_numpy(dtype=float)[rows] if key != time else k
    try:
        q = table[list(QUAT_COLUMNS)].to_numpy(dtype=float, na_value=np.nan)[rows]
    except (TypeError, ValueError):
        raise ValueError(f"the quaternion columns {list(QUAT_COLUMNS)} are not numeric") from None
    return k, t, q, rows


def joint_orientation(table, parent, child, *, body=None, time="time"):
    """The child's orientation in the parent's frame, from a long table of bodies.

    Parameters
    ----------
    table : pandas.DataFrame
        One row per frame and body, columns ``time``, a body column and
        ``qx, qy, qz, qw`` (scalar last; optional ``frame``): the table of
        :func:`orientreg.io.read_sto`, ``read_c3d(..., rotations=True)[1]``
        or :func:`orientreg.io.read_bvh`.
    parent, child : str
        Body names (values of the body column).
    body : str, optional
        The column of body names; default ``"body"`` if the table has it,
        else ``"segment"``.
    time : str, default "time"

    Returns
    -------
    pandas.DataFrame
        One row per frame of either body, in time order: ``frame`` (when the
        table has one), ``time``, ``qx, qy, qz, qw``: the unit quaternion
        ``q_parent^-1 q_child`` (``R_parent^T R_child``), made continuous
        along the recording.  Frames where either body is missing (no row, or
        a NaN quaternion) are gaps: NaN there, as the gap policy of
        :mod:`orientreg.io` says (fill short ones with
        :func:`orientreg.io.fill_gaps`; :func:`orientreg.cycles.segment_cycles`
        splits at the rest, :func:`orientreg.cycles.cut_events` refuses an
        event over one).  ``attrs``: ``parent``, ``child``, ``gaps`` (one dict
        per run of missing frames: ``start``, ``stop`` (times, inclusive),
        ``length`` (frames), ``interior``) and the input's ``rate`` and
        ``path`` when it has them.

    Raises
    ------
    ValueError
        A name that is not a body of the table (the message lists the valid
        ones), ``parent == child``, a body with two rows at one frame (or
        time), a frame whose two bodies have different times, times of the two
        bodies that do not lie on one clock (without a ``frame`` column),
        a zero-norm quaternion, or missing columns.

    Notes
    -----
    With a ``frame`` column the two bodies are matched on it, and a frame's
    two times must be equal.  Without it they are matched on equal times; a
    time that only one body has is a gap of the other, provided the two sets
    of times lie on one clock: no two distinct times closer than half the
    smaller of the two bodies' median steps.  Continuity (``q`` vs ``-q``) is
    made over the observed frames, across gaps.

    Examples
    --------
    >>> from scipy.spatial.transform import Rotation
    >>> pelvis = Rotation.from_rotvec([[0, 0, 0.1], [0, 0, 0.2], [0, 0, 0.3]]).as_quat()
    >>> femur = Rotation.from_rotvec([[0, 0, 0.6], [0, 0, 0.9], [0, 0, 1.2]]).as_quat()
    >>> table = pd.DataFrame({"time": [0.0, 0.0, 0.01, 0.01, 0.02, 0.02],
    ...                       "body": ["pelvis_imu", "femur_r_imu"] * 3})
    >>> table[["qx", "qy", "qz", "qw"]] = np.stack([pelvis, femur], axis=1).reshape(-1, 4)
    >>> hip = joint_orientation(table, "pelvis_imu", "femur_r_imu")
    >>> hip.round(6)
       time   qx   qy        qz        qw
    0  0.00  0.0  0.0  0.247404  0.968912
    1  0.01  0.0  0.0  0.342898  0.939373
    2  0.02  0.0  0.0  0.434966  0.900447
    >>> np.degrees(oq.angle(hip[["qx", "qy", "qz", "qw"]].to_numpy())).round(4)
    array([28.6479, 40.107 , 51.5662])

    A name that is not a body of the table:

    >>> joint_orientation(table, "pelvis_imu", "tibia_r_imu")
    Traceback (most recent call last):
    ...
    ValueError: no body 'tibia_r_imu' in column 'body'; the bodies are ['pelvis_imu', 'femur_r_imu']
    """
    if not isinstance(table, pd.DataFrame):
        raise ValueError("table must be a pandas DataFrame: one row per frame and body")
    bcol = _body_column(table, body)
    need = [time, *QUAT_COLUMNS]
    absent = [c for c in need if c not in table.columns]
    if absent:
        raise ValueError(f"the table has no column {absent}; joint_orientation needs "
                         f"{[time, bcol, *QUAT_COLUMNS]}")
    labels = table[bcol]
    names = _names(labels)
    parent, child = str(parent), str(child)
    for name in (parent, child):
        if name not in names:
            raise ValueError(f"no body {name!r} in column {bcol!r}; the bodies are {names}")
    if parent == child:
        raise ValueError(f"parent and child are the same body {parent!r}: a joint needs two")
    lab = labels.astype(str).to_numpy()
    has_frame = "frame" in table.columns and bcol != "frame" and time != "frame"
    key = "frame" if has_frame else time
    kp, tp, qp, _ = _one_body(table, lab, parent, key, time)
    kc, tc, qc, _ = _one_body(table, lab, child, key, time)
    keys = np.union1d(kp, kc)
    ip = np.searchsorted(keys, kp)
    ic = np.searchsorted(keys, kc)
    t = np.full(len(keys), np.nan)
    t[ip] = tp
    if has_frame:
        both = np.isin(kc, kp)
        t_par = t[ic[both]]
        differ = t_par != tc[both]
        if differ.any():
            j = int(np.flatnonzero(differ)[0])
            raise ValueError(
                f"frame {kc[both][j]} has time {float(t_par[j])!r} for {parent!r} but "
                f"{float(tc[both][j])!r} for {child!r}: the two bodies' times differ"
            )
        t[ic] = tc
        if not np.all(np.isfinite(t)):
            raise ValueError(f"the {time!r} column has NaN or infinite values")
        if len(t) > 1 and np.any(np.diff(t) <= 0):
            raise ValueError(f"the times do not increase with the frame numbers ({time!r})")
    else:
        t = keys
        if len(keys) > max(len(kp), len(kc)) and len(kp) > 1 and len(kc) > 1:
            step = min(np.median(np.diff(kp)), np.median(np.diff(kc)))
            close = np.flatnonzero(np.diff(keys) <= 0.5 * step)
            if close.size:
                a, b = float(keys[close[0]]), float(keys[close[0] + 1])
                raise ValueError(
                    f"the times of {parent!r} and {child!r} differ (e.g. {a!r} and {b!r}, "
                    f"closer than half a step of {step:g} s): they are not on one clock; "
                    "resample one body or give a frame column"
                )
    n = len(keys)
    Qp = np.full((n, 4), np.nan)
    Qc = np.full((n, 4), np.nan)
    Qp[ip] = qp
    Qc[ic] = qc
    ok = np.isfinite(Qp).all(axis=1) & np.isfinite(Qc).all(axis=1)
    for name, Q in ((parent, Qp), (child, Qc)):
        norm = np.linalg.norm(np.where(ok[:, None], Q, 1.0), axis=1)
        if np.any(norm == 0):
            at = t[norm == 0]
            raise ValueError(f"body {name!r} has a zero-norm quaternion at times {first_ids(at)}")
    rel = np.full((n, 4), np.nan)
    if ok.any():
        r = oq.qmul(oq.qconj(oq.normalize(Qp[ok])), oq.normalize(Qc[ok]))
        rel[ok] = oq.make_continuous(r)
    out = pd.DataFrame({"frame": keys} if has_frame else {})
    out[time] = t
    for j, col in enumerate(QUAT_COLUMNS):
        out[col] = rel[:, j]
    gaps = find_gaps(~ok)
    out.attrs["parent"] = parent
    out.attrs["child"] = child
    out.attrs["gaps"] = [
        {"start": float(t[a]), "stop": float(t[b]), "length": int(m), "interior": bool(i)}
        for a, b, m, i in zip(gaps["start"], gaps["stop"], gaps["length"], gaps["interior"])
    ]
    for k in ("rate", "path"):
        if k in table.attrs:
            out.attrs[k] = table.attrs[k]
    return out
