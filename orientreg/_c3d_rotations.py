"""The C3D ``ROTATION`` group: segment poses of markerless (Theia3D) and Visual3D files.

Used by :func:`orientreg.io.read_c3d` with ``rotations=True``; the parsing
works on the arrays ezc3d returns, so that it does not depend on how the file
was opened.

The group (C-Motion's ROTATION_DATA_TYPE, read by ezc3d >= 1.5) stores, per
segment and rotation frame, a 4 x 4 homogeneous matrix ``[[R, p], [0, 1]]``:
``R`` the segment's orientation in the lab, ``p`` its origin (POINT units).
Parameters: ``ROTATION:LABELS`` (segment names), ``USED`` (count),
``RATIO`` (rotation frames per POINT frame; the rotation rate is
``POINT:RATE * RATIO``) and ``RATE``.  A frame whose segment was not tracked
comes back from ezc3d as a matrix of NaN (a negative reliability in the file).
"""

import numbers
import os

import numpy as np
import pandas as pd

from orientreg import quaternion as oq
from orientreg._gaps import find_gaps

__all__ = ["rotation_frame", "ROTATION_TOLERANCE"]

#: Bytes per rotation in the file's ROTATION block: 16 matrix entries and a
#: reliability, 4-byte floats (C-Motion's ROTATION_DATA_TYPE, as ezc3d reads it).
ROTATION_BYTES = 17 * 4

#: Largest ``|R^T R - I|`` (element-wise) and ``|det R - 1|`` accepted as a rotation;
#: single-precision files are orthonormal to about 1e-6.
ROTATION_TOLERANCE = 1e-4


def _param(group, name, default=None):
    entry = group.get(name)
    if entry is None:
        return default
    return entry["value"]


def rotation_frame(rotations, labels, point_rate, ratio=1, segments=None, units="",
                   first_frame=0, rate=None):
    """Segment orientations from C3D ROTATION matrices, as a long frame.

    Parameters
    ----------
    rotations : array_like, shape (4, 4, n_segments, n_rotation_frames)
        ``c3d["data"]["rotations"]`` as ezc3d returns it; NaN for a frame
        that was not tracked.
    labels : sequence of str
        ``ROTATION:LABELS``, one per segment.
    point_rate : float
        ``POINT:RATE`` in Hz.
    ratio : int, default 1
        ``ROTATION:RATIO``: rotation frames per POINT frame.
    segments : str or sequence of str, optional
        Segments to keep, in this order; default all, in file order.
    units : str
        Units of the translations (``POINT:UNITS``).
    first_frame : int
        The header's first POINT frame (0-based), kept in ``attrs``.
    rate : float, optional
        ``ROTATION:RATE`` as stated in the file, kept in ``attrs``
        (informative; the rate used is ``point_rate * ratio``).

    Returns
    -------
    pandas.DataFrame
        One row per *valid* rotation frame and segment, ordered by frame then
        segment: ``frame`` (0-based rotation frame), ``time``
        (``frame / (point_rate * ratio)``, on the same clock as the markers'
        ``time``), ``segment`` (Categorical), ``qx, qy, qz, qw`` (unit
        quaternion of ``R``, scalar last), ``x, y, z`` (origin).  Frames
        with a non-finite matrix or one that is not a rotation (see
        :data:`ROTATION_TOLERANCE`) have **no row**: they are missing, never
        NaN quaternions.  ``attrs``: ``rate`` (rotation rate, Hz), ``ratio``,
        ``point_rate``, ``n_frames`` (rotation frames in the file),
        ``units``, ``first_frame``, ``labels`` (all segments),
        ``stated_rate`` and ``gaps`` (one dict per run of missing frames:
        ``segment``, ``start``, ``stop`` inclusive, ``length``, ``reason``).

    Raises
    ------
    ValueError
        On a wrong array shape, a label count that differs from the
        segment count, a non-positive rate or ratio, or an unknown segment.

    Examples
    --------
    >>> from scipy.spatial.transform import Rotation
    >>> m = np.zeros((4, 4, 1, 4)); m[3, 3] = 1
    >>> m[:3, :3, 0] = Rotation.from_rotvec([[0, 0, a] for a in (0, .1, .2, .3)]
    ...                                    ).as_matrix().transpose(1, 2, 0)
    >>> m[..., 2] = np.nan                    # frame 2 not tracked
    >>> f = rotation_frame(m, ["pelvis"], point_rate=50.0, ratio=2)
    >>> f[["frame", "time", "segment"]].to_numpy().tolist()
    [[0, 0.0, 'pelvis'], [1, 0.01, 'pelvis'], [3, 0.03, 'pelvis']]
    >>> f.attrs["rate"], f.attrs["gaps"][0]["start"]
    (100.0, 2)
    """
    rot = np.asarray(rotations, dtype=float)
    if rot.ndim != 4 or rot.shape[:2] != (4, 4):
        raise ValueError(
            "ROTATION data must have the shape ezc3d gives, (4, 4, n_segments, n_frames); "
            f"got {rot.shape}"
        )
    labels = [str(s).strip() for s in labels]
    n_seg, n_frames = rot.shape[2], rot.shape[3]
    if len(labels) != n_seg:
        raise ValueError(f"ROTATION:LABELS has {len(labels)} labels for {n_seg} segments")
    twice = sorted({s for s in labels if labels.count(s) > 1})
    if twice:
        raise ValueError(f"ROTATION:LABELS names the segment(s) {twice} more than once")
    whole = (isinstance(ratio, numbers.Real) and not isinstance(ratio, (bool, np.bool_))
             and np.isfinite(ratio) and float(ratio) == int(ratio))
    if not whole or int(ratio) < 1:
        raise ValueError(f"ROTATION:RATIO must be a positive integer; got {ratio!r}")
    ratio = int(ratio)
    point_rate = float(point_rate)
    if not (np.isfinite(point_rate) and point_rate > 0):
        raise ValueError(f"POINT:RATE must be a positive rate; got {point_rate}")
    if segments is None:
        idx = np.arange(n_seg)
        names = labels
    else:
        names = [segments] if isinstance(segments, str) else [str(s) for s in segments]
        missing = [s for s in names if s not in labels]
        if missing or len(set(names)) != len(names):
            raise ValueError(
                f"no segment {missing} (or one named twice); the ROTATION labels are {labels}"
            )
        idx = np.array([labels.index(s) for s in names], dtype=np.intp)
    M = rot[:, :, idx, :].transpose(3, 2, 0, 1)  # (n_frames, n_sel, 4, 4)
    R = M[..., :3, :3]
    finite = np.isfinite(M[..., :3, :]).all(axis=(-2, -1))
    Rf = np.where(finite[..., None, None], R, np.eye(3))
    ortho = np.abs(np.swapaxes(Rf, -1, -2) @ Rf - np.eye(3)).max(axis=(-2, -1))
    proper = np.abs(np.linalg.det(Rf) - 1.0)
    is_rot = (ortho <= ROTATION_TOLERANCE) & (proper <= ROTATION_TOLERANCE)
    valid = finite & is_rot
    gaps = find_gaps(~valid)
    records = []
    for g in gaps.itertuples(index=False):
        span = slice(g.start, g.stop + 1)
        reason = ("not tracked (NaN)" if not finite[span, g.column].any()
                  else "not a rotation matrix" if finite[span, g.column].all()
                  else "not tracked, or not a rotation matrix")
        records.append({"segment": names[g.column], "start": int(g.start), "stop": int(g.stop),
                        "length": int(g.length), "reason": reason})
    fr, seg = np.nonzero(valid)  # frame-major, then segment
    q = oq.from_matrix(R[fr, seg]) if fr.size else np.empty((0, 4))
    p = M[fr, seg, :3, 3]
    rate_rot = point_rate * ratio
    out = pd.DataFrame(
        {
            "frame": fr.astype(np.int64),
            "time": fr / rate_rot,
            "segment": pd.Categorical.from_codes(seg, categories=pd.Index(names)),
            "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3],
            "x": p[:, 0], "y": p[:, 1], "z": p[:, 2],
        }
    )
    out.attrs.update(rate=rate_rot, ratio=ratio, point_rate=point_rate, n_frames=int(n_frames),
                     units=units, first_frame=int(first_frame), labels=labels,
                     stated_rate=None if rate is None else float(rate), gaps=records)
    return out


def rotations_from_c3d(c3d, path, segments=None):
    """:func:`rotation_frame` of an opened ezc3d object (``path`` for messages)."""
    params = c3d["parameters"]
    data = c3d["data"].get("rotations") if "rotations" in c3d["data"] else None
    if "ROTATION" not in params or data is None or np.ndim(data) != 4 or np.shape(data)[2] == 0:
        raise ValueError(
            f"{path!r} has no ROTATION group (segment matrices, as Theia3D and Visual3D "
            "write them); read it with rotations=False"
        )
    group = params["ROTATION"]
    point = params["POINT"]
    labels = list(_param(group, "LABELS", []))
    point_rate = float(np.ravel(_param(point, "RATE", [np.nan]))[0])
    stated = np.ravel(_param(group, "RATE", [np.nan]))
    # RATIO as written (a float 2.7 is refused, not truncated to 2), else RATE / POINT:RATE
    ratio = np.ravel(_param(group, "RATIO", [stated[0] / point_rate if stated.size else 1]))[0]
    ratio = ratio.item() if hasattr(ratio, "item") else ratio
    units = _param(point, "UNITS", [""])
    units = str(units[0]).strip() if len(units) else ""
    used = int(np.ravel(_param(group, "USED", [len(labels)]))[0])
    rot = np.asarray(c3d["data"]["rotations"], dtype=float)
    if rot.ndim == 4 and used != rot.shape[2]:
        raise ValueError(f"{path!r}: ROTATION:USED is {used} but the file holds "
                         f"{rot.shape[2]} segments")
    # ezc3d reads a ROTATION block cut short without complaint (the last frames come
    # back wrong): the block must fit in the file
    block = int(np.ravel(_param(group, "DATA_START", [0]))[0])
    n_rot = rot.shape[3] if rot.ndim == 4 else 0
    need = (block - 1) * 512 + n_rot * used * ROTATION_BYTES
    size = os.path.getsize(path)
    if block < 2 or size < need:
        raise ValueError(
            f"{path!r} is truncated or corrupt: its ROTATION block (from 512-byte block "
            f"{block}, {n_rot} frames x {used} segments x {ROTATION_BYTES} bytes) ends at "
            f"byte {need}, but the file has {size} bytes"
        )
    try:
        out = rotation_frame(rot, labels, point_rate, ratio=ratio, segments=segments,
                             units=units, rate=stated[0] if stated.size else None,
                             first_frame=c3d["header"]["points"].get("first_frame", 0))
    except ValueError as err:
        raise ValueError(f"{path!r}: {err}") from None
    out.attrs["path"] = path
    return out
