"""Reading motion-capture recordings, and the policy for marker gaps.

Real recordings arrive as C3D files with gaps: frames where a marker was not
seen.  This module reads them into the package's long marker layout and fills
short gaps; what happens to long ones is decided where trials are formed
(:func:`orientreg.cycles.segment_cycles`), never silently.

The long marker layout
----------------------
One row per frame and marker, columns

``frame``  int, the frame's position in the file (0 for the first frame);
``time``   float, seconds from the first frame, ``frame / rate``;
``marker`` the marker label (a pandas ``Categorical`` in file or request order);
``x, y, z`` float, the position in the file's units (``attrs["units"]``).

A marker not seen in a frame has ``x, y, z`` = NaN in this table: that is the
raw recording, reported as it is.  Every consumer treats NaN as a gap and
either fills it (:func:`fill_gaps`) or refuses it with a message naming the
frames.

Gap policy
----------
A *gap* is a run of consecutive frames in which a marker (or an orientation)
is missing.  :func:`fill_gaps` fills an interior gap of at most ``max_gap``
frames by interpolating between the two frames that bracket it, in time:
linearly for positions (:func:`fill_marker_gaps` on the long table), by
:func:`orientreg.quaternion.slerp` for orientations (the geodesic between the
orientations at the gap's ends).
Longer gaps, and gaps touching the first or last frame (nothing to
interpolate from), stay missing and are listed in the report;
:func:`orientreg.cycles.segment_cycles` then splits the recording there and
drops the cycle that spans the gap, with a :class:`GapWarning` naming its
frames.
"""

import io as _io
import json
import os
import pickle
import signal
import struct
import subprocess
import sys
import tempfile
import warnings

import numpy as np
import pandas as pd

from orientreg import quaternion as oq
from orientreg._gaps import find_gaps  # also used by orientreg._c3d_rotations
from orientreg._sto import read_sto, write_sto  # OpenSim quaternion files
from orientreg._c3d_rotations import rotation_frame, rotations_from_c3d  # C3D ROTATION group
from orientreg._bodies import joint_orientation  # a joint from a table of bodies
from orientreg._bvh import BVHJoint, Skeleton, read_bvh, write_bvh  # Biovision hierarchy
from orientreg._trc import read_trc  # OpenSim marker files

__all__ = ["GapWarning", "read_c3d", "marker_array", "find_gaps", "fill_gaps", "fill_marker_gaps",
           "read_sto", "write_sto", "rotation_frame", "joint_orientation",
           "read_bvh", "write_bvh", "Skeleton", "BVHJoint",
           "read_trc"]

_C3D_SIGNATURE = 0x50  # byte 2 of every C3D header (parameter-section key)


class GapWarning(UserWarning):
    """Frames were dropped, or a recording split, because of unfilled gaps.

    Issued by :func:`orientreg.cycles.segment_cycles` (``on_gap="drop"``) with
    a message naming the gap's frames; ``on_gap="raise"`` makes it an error.

    Examples
    --------
    >>> import warnings
    >>> issubclass(GapWarning, UserWarning)
    True
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always", GapWarning)
    ...     warnings.warn("frames 10-14: gap longer than max_gap", GapWarning)
    >>> caught[0].category.__name__
    'GapWarning'
    """


def _import_ezc3d():
    try:
        import ezc3d
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "reading C3D files needs the optional dependency ezc3d; install it "
            'with  pip install "orientreg[c3d]"  (or  pip install ezc3d,  or '
            "conda install -c conda-forge ezc3d)"
        ) from exc
    return ezc3d


def _check_c3d_header(path):
    """Raise FileNotFoundError / ValueError unless ``path`` looks like a C3D file.

    Returns ``(stated, layout)``: the frame count stated by the header
    (``last - first + 1``) and ``(data_start, frame_bytes)``, the byte offset
    of the data block and the size of one frame (points and analog samples);
    both None where the header cannot state them (big-endian files, or more
    than 65535 frames, which C3D keeps in the parameters instead).
    """
    if os.path.isdir(path):
        raise ValueError(f"{path!r} is a directory, not a C3D file")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no such C3D file: {path!r}")
    with open(path, "rb") as fh:
        head = fh.read(512)
        if len(head) == 512 and head[0] >= 2:
            fh.seek((head[0] - 1) * 512)
            param = fh.read(4)
        else:
            param = b""
    if len(head) < 512 or head[1] != _C3D_SIGNATURE or head[0] < 2:
        got = head[1] if len(head) > 1 else None
        raise ValueError(
            f"{path!r} is not a C3D file: a C3D header is a 512-byte block whose "
            f"second byte is 0x50 (got {len(head)} bytes"
            + ("" if got is None else f", second byte 0x{got:02x}")
            + ")"
        )
    if len(param) == 4 and param[3] in (84, 85):  # Intel or DEC: little-endian words
        word = [int.from_bytes(head[i:i + 2], "little") for i in range(0, 20, 2)]
        first, last = word[3], word[4]
        if 0 < first <= last < 65535:
            # the scale factor's sign says float (4 bytes) or integer (2 bytes) data;
            # its sign bit is bit 7 of byte 3 (Intel, IEEE) or of byte 1 (DEC, VAX F)
            negative = head[12 + (3 if param[3] == 84 else 1)] & 0x80
            size = 4 if negative else 2
            frame_bytes = (4 * word[1] + word[2]) * size
            layout = ((word[8] - 1) * 512, frame_bytes) if word[8] >= 1 and frame_bytes else None
            return last - first + 1, layout
    return None, None


def _whole_frames(path, layout):
    """``(whole, rest)``: whole frames in the data block, and the bytes after them
    that are not a frame (0 also when they are the zero padding to a 512-byte
    block at the end of the file)."""
    start, frame_bytes = layout
    size = os.path.getsize(path)
    avail = max(size - start, 0)
    whole, rest = divmod(avail, frame_bytes)
    if rest and size % 512 == 0:
        with open(path, "rb") as fh:
            fh.seek(size - rest)
            if not any(fh.read(rest)):
                rest = 0  # padding, not a cut frame
    return whole, rest


def _frames_parameter(path):
    """``(offset, kind, value)`` of the scalar ``POINT:FRAMES`` parameter of a
    little-endian C3D file (byte offset, 2 for int16 or 4 for float32, the
    count), or None where it is absent or not such a scalar; the walk through
    the parameter section is bounded by the section."""
    with open(path, "rb") as fh:
        first = fh.read(1)
        if not first or first[0] < 2:
            return None
        start = (first[0] - 1) * 512
        fh.seek(start)
        head = fh.read(4)
        if len(head) < 4 or head[3] not in (84, 85):
            return None
        raw = head + fh.read(max(head[2], 1) * 512 - 4)
    groups, pos = {}, 4
    while pos + 4 <= len(raw):
        size = raw[pos] if raw[pos] < 128 else 256 - raw[pos]  # negative: locked
        gid = raw[pos + 1] - 256 if raw[pos + 1] >= 128 else raw[pos + 1]
        at = pos + 2 + size
        if size == 0 or at + 4 > len(raw):
            return None
        name = raw[pos + 2:at].upper()
        step = int.from_bytes(raw[at:at + 2], "little", signed=True)
        if gid < 0:
            groups[-gid] = name
        elif name == b"FRAMES" and groups.get(gid) == b"POINT":
            kind, ndim = raw[at + 2], raw[at + 3]
            off = at + 4 + ndim
            if (kind not in (2, 4) or ndim != 0 or off + kind > len(raw)
                    or (kind == 4 and head[3] != 84)):  # DEC floats are not IEEE
                return None
            value = struct.unpack("<H" if kind == 2 else "<f", raw[off:off + kind])[0]
            return start + off, kind, value
        if step <= 0:
            return None
        pos = at + step
    return None


def _check_short(path, stated, layout, short):
    """None for a whole file; the number of whole frames to read from a short one.

    Decided from the header, the ``POINT:FRAMES`` parameter and the file's
    size, before ezc3d reads, so that every ezc3d release behaves the same:
    all read as many frames as ``POINT:FRAMES`` states, and on a data block
    holding fewer, 1.5.16 crashes where later releases read the whole frames
    there.  A file whose ``POINT:FRAMES`` disagrees with its header is
    refused, and so is a data block with fewer whole frames than the header
    states (a frame cut in the middle always, whole frames unless
    ``short="read"``; those are then read from a copy that states them).
    """
    if stated is None or not layout:
        return None
    frames = _frames_parameter(path)
    if frames is not None and frames[2] != stated:
        raise ValueError(f"{path!r} is corrupt: its header states {stated} frames but its "
                         f"POINT:FRAMES parameter {frames[2]:g}")
    whole, rest = _whole_frames(path, layout)
    if whole >= stated:
        return None
    msg = (f"{path!r} is truncated or corrupt: its header states {stated} frames, "
           f"but {whole} could be read")
    if rest:
        raise ValueError(f"{msg}, and frame {whole + 1} is cut after {rest} of its "
                         f"{layout[1]} bytes (a truncated file)")
    if short == "raise":
        raise ValueError(f"{msg}: its data block holds {whole} whole frames and ends "
                         "there; read them with short=\"read\"")
    if whole == 0:
        raise ValueError(f"{msg}: its data block holds no whole frame")
    warnings.warn(f"{path!r}: its header states {stated} frames but its data block holds "
                  f"{whole} whole frames; read those (attrs['declared_frames'] = {stated})",
                  UserWarning, stacklevel=3)
    return whole


def _copy_stating_frames(path, copy, n_frames):
    """Copy ``path`` to ``copy`` with the header's last frame (word 5) and the
    ``POINT:FRAMES`` parameter set to state ``n_frames`` frames."""
    frames = _frames_parameter(path)
    with open(path, "rb") as src, open(copy, "wb") as dst:
        head = bytearray(src.read(512))
        first = int.from_bytes(head[6:8], "little")
        head[8:10] = (first + n_frames - 1).to_bytes(2, "little")
        dst.write(head)
        while chunk := src.read(1 << 20):
            dst.write(chunk)
    if frames is not None:
        with open(copy, "r+b") as dst:
            dst.seek(frames[0])
            dst.write(struct.pack("<H" if frames[1] == 2 else "<f", n_frames))


def _c3d_path(path):
    """``path`` as a str: str, bytes (file-system encoding) or os.PathLike; else ValueError."""
    if isinstance(path, bool) or not isinstance(path, (str, bytes, os.PathLike)):
        raise ValueError(
            f"path must be a file name (str, bytes or os.PathLike); got {type(path).__name__}"
        )
    path = os.fsdecode(os.fspath(path))
    if not path or "\0" in path:
        raise ValueError(f"path {path!r} is not a valid file name")
    return path


# ---------------------------------------------------------------- crash safety
# ezc3d is C++: some corrupted parameter sections crash it (segmentation
# fault), loop or ask for terabytes.  It therefore runs in a child process
# with a memory cap and a time limit; a crash, a limit or an exception there
# becomes a ValueError here, and the caller's interpreter is never at risk.
# The child sends back plain data (dicts, lists, numbers, strings, numpy
# arrays), unpickled with a loader that accepts nothing else.
C3D_TIMEOUT = 60.0  # seconds, plus one per MB of file
C3D_MEMORY = 2 * 2**30  # bytes of address space, plus 16 per byte of file

_C3D_CHILD = r"""
import sys
del sys.path[0]  # not the working directory: only installed modules
import json, pickle
try:
    import resource
    limit = int(sys.argv[3])
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
except (ImportError, ValueError, OSError):
    pass
import numpy as np
import ezc3d

def plain(v):
    if hasattr(v, "items"):
        return {str(k): plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return v if v.dtype.kind in "biufcUS" else [plain(x) for x in v.tolist()]
    if isinstance(v, np.generic):
        return v.item()
    if v is None or isinstance(v, (bool, int, float, str, bytes)):
        return v
    return str(v)

try:
    out = ("ok", plain(ezc3d.c3d(sys.argv[1], **json.loads(sys.argv[2]))))
except BaseException as exc:
    out = ("error", f"{type(exc).__name__}: {exc}")
sys.stdout.buffer.write(pickle.dumps(out, protocol=4))
"""

_PLAIN_GLOBALS = {
    ("numpy", "ndarray"), ("numpy", "dtype"),
    ("numpy.core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"), ("numpy._core.multiarray", "scalar"),
}


class _PlainUnpickler(pickle.Unpickler):
    def find_class(self, module, name):
        if (module, name) not in _PLAIN_GLOBALS:
            raise pickle.UnpicklingError(f"unexpected object {module}.{name}")
        return super().find_class(module, name)


def _isolated_c3d(path, shown=None, **kwargs):
    """``ezc3d.c3d(path, **kwargs)`` as nested plain dicts, read in a child process.

    Raises ValueError (naming ``shown``, default ``path``) when the reader fails, crashes, runs
    out of its memory cap or its time.
    """
    size = os.path.getsize(path)
    timeout = C3D_TIMEOUT + size / 1e6
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p),
               OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    cmd = [sys.executable, "-c", _C3D_CHILD, path, json.dumps(kwargs),
           str(int(C3D_MEMORY + 16 * size))]
    what = f"{path if shown is None else shown!r} could not be read as a C3D file"
    try:
        proc = subprocess.run(cmd, capture_output=True, timeout=timeout, env=env,
                              stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        raise ValueError(f"{what}: the reader took longer than {timeout:.0f} s "
                         "(a corrupt parameter section?)") from None
    if proc.returncode != 0:
        if proc.returncode < 0:
            try:
                sig = signal.Signals(-proc.returncode).name
            except ValueError:
                sig = f"signal {-proc.returncode}"
            reason = f"the reader crashed ({sig}); the file is corrupt"
        else:
            lines = proc.stderr.decode(errors="replace").strip().splitlines()
            reason = f"the reader failed ({lines[-1] if lines else proc.returncode})"
        raise ValueError(f"{what}: {reason}")
    try:
        status, payload = _PlainUnpickler(_io.BytesIO(proc.stdout)).load()
    except Exception as exc:  # noqa: BLE001 - any garbage from the child
        raise ValueError(f"{what}: the reader returned no data ({exc})") from None
    if status != "ok":
        if "bad_alloc" in payload or "MemoryError" in payload:
            payload += " (the file asks for more memory than a C3D file of its size can hold)"
        raise ValueError(f"{what}: {payload}")
    return payload


def _param(group, name, default=None):
    entry = group.get(name)
    if entry is None:
        return default
    return entry["value"]


def read_c3d(path, markers=None, rotations=False, segments=None, short="raise"):
    """Read the marker trajectories of a C3D file into the long marker layout.

    Parameters
    ----------
    path : str, bytes or os.PathLike
        A C3D file.
    markers : str or sequence of str, optional
        Labels to keep, in this order; default all markers of the file, in
        file order.  ``[]`` keeps none (a markerless file).
    rotations : bool, default False
        Also read the ``ROTATION`` group (segment poses written by Theia3D
        and Visual3D) and return ``(markers, rotations)``; see
        :func:`orientreg._c3d_rotations.rotation_frame` for the table
        (columns ``frame, time, segment, qx, qy, qz, qw, x, y, z``; one row per
        *valid* frame and segment, the rotation rate ``POINT:RATE *
        ROTATION:RATIO``; untracked frames have no row and are listed in
        ``attrs["gaps"]``).
    segments : str or sequence of str, optional
        With ``rotations=True``: segments to keep, in this order.
    short : {"raise", "read"}
        A file whose data block holds fewer whole frames than its header
        states (and nothing after them: an exporter's quirk, e.g. Optotrak
        files whose header and ``POINT:FRAMES`` state 1149 frames over a data
        block of 29): ``"raise"`` (default) refuses it, naming both counts;
        ``"read"`` reads the whole frames present, as ezc3d does, with a
        ``UserWarning``, and records the header's count in
        ``attrs["declared_frames"]``.  A frame cut in the middle (a truncated
        file) is refused either way.

    Returns
    -------
    pandas.DataFrame
        Columns ``frame`` (int, 0-based position in the file), ``time``
        (seconds, ``frame / rate``), ``marker`` (Categorical), ``x``, ``y``,
        ``z``; rows ordered by frame, then marker.  A marker not seen in a
        frame has NaN coordinates (see the module's gap policy).
        ``attrs`` holds ``rate`` (Hz, as the file states it), ``units`` (of
        the coordinates, e.g. ``"m"`` or ``"mm"``), ``n_frames``,
        ``first_frame`` (the header's first frame, 0-based as ezc3d reports
        it), ``labels``
        (every marker label in the file) and ``path``; with ``short="read"``
        also ``declared_frames`` (the header's count; equal to ``n_frames``
        for a whole file).

    Raises
    ------
    ImportError
        If the optional reader ezc3d is not installed
        (``pip install "orientreg[c3d]"``).
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If ``path`` is not a file name or is a directory, the file is not
        C3D, is corrupt (the reader fails, crashes, or exceeds its memory or
        time limit), is truncated (a frame cut in the middle, or, unless
        ``short="read"``, fewer whole frames than its header states), or
        ``markers`` names a label the file does not have (or has twice).

    Notes
    -----
    The file is read by ezc3d (pyomeca), a maintained C++ reader with binary
    wheels on PyPI and conda-forge.  It was preferred to the pure-Python
    ``c3d`` package (also on PyPI) because it reads the whole point block
    into numpy arrays in compiled code and exposes the parameter section
    (rate, units, labels) as a dict, where ``c3d`` yields the frames one at a
    time from a Python generator; ``c3d`` would be the fallback on a platform
    without an ezc3d wheel.  Points whose residual is negative (the
    C3D convention for "not seen") come back as NaN.  Coordinates are kept
    in the file's units; convert with ``attrs["units"]`` if needed.

    ezc3d is compiled code, and some corrupted parameter sections crash it
    (a segmentation fault), loop, or ask for terabytes.  It therefore runs in
    a child process (about 0.3 s per file) capped at :data:`C3D_MEMORY` bytes
    of address space plus 16 per byte of file and :data:`C3D_TIMEOUT` seconds
    plus one per MB; any failure there is a ``ValueError`` here and the
    calling interpreter is never at risk.

    Examples
    --------
    A file that is not C3D is refused before any reading:

    >>> import pathlib, tempfile
    >>> notes = pathlib.Path(tempfile.mkdtemp()) / "notes.c3d"
    >>> _ = notes.write_text("frame,x,y,z")
    >>> read_c3d(notes)
    Traceback (most recent call last):
    ...
    ValueError: '...notes.c3d' is not a C3D file: a C3D header is a 512-byte block ...

    The shared wheelchair recording (``docs/examples/wheelchair.py``):

    >>> mk = read_c3d("kinematics_racing_propulsion.c3d",
    ...               markers=["GloveR1", "GloveR2"])  # doctest: +SKIP
    >>> mk.attrs["rate"], mk.attrs["n_frames"]  # doctest: +SKIP
    (69.99..., 700)
    >>> list(mk.columns)  # doctest: +SKIP
    ['frame', 'time', 'marker', 'x', 'y', 'z']
    """
    if short not in ("raise", "read"):
        raise ValueError(f'short must be "raise" or "read"; got {short!r}')
    path = _c3d_path(path)
    stated, layout = _check_c3d_header(path)
    whole = _check_short(path, stated, layout, short)
    _import_ezc3d()
    if whole is None:
        c3d = _isolated_c3d(path, extract_forceplat_data=False)
    else:  # a copy whose header and POINT:FRAMES state the frames to read
        with tempfile.TemporaryDirectory(prefix="orientreg-c3d-") as tmp:
            copy = os.path.join(tmp, "short.c3d")
            _copy_stating_frames(path, copy, whole)
            c3d = _isolated_c3d(copy, shown=path, extract_forceplat_data=False)
    point = c3d["parameters"]["POINT"]
    labels = [str(s).strip() for s in _param(point, "LABELS", [])]
    rate = float(np.ravel(_param(point, "RATE", [np.nan]))[0])
    units = _param(point, "UNITS", [""])
    units = str(units[0]).strip() if len(units) else ""
    points = np.asarray(c3d["data"]["points"], dtype=float)  # (4, n_markers, n_frames)
    n_frames = points.shape[2] if points.ndim == 3 else 0
    expect = stated if whole is None else whole
    if expect is not None and n_frames != expect:
        raise ValueError(f"{path!r} is truncated or corrupt: its header states {stated} "
                         f"frames, but {n_frames} could be read")
    if not (np.isfinite(rate) and rate > 0):
        raise ValueError(f"{path!r}: the C3D POINT:RATE parameter is {rate}, not a positive rate")
    if markers is None:
        idx = np.arange(len(labels))
        names = labels
    else:
        names = [markers] if isinstance(markers, str) else [str(m) for m in markers]
        if len(set(names)) != len(names):
            raise ValueError(f"markers lists a label twice: {names}")
        lookup = {}
        for i, lab in enumerate(labels):
            lookup.setdefault(lab, []).append(i)
        missing = [m for m in names if m not in lookup]
        if missing:
            raise ValueError(
                f"{path!r} has no marker {missing}; its labels are {labels}"
            )
        dup = [m for m in names if len(lookup[m]) > 1]
        if dup:
            raise ValueError(f"{path!r} has several markers labelled {dup}")
        idx = np.array([lookup[m][0] for m in names], dtype=np.intp)
    xyz = points[:3, idx, :].transpose(2, 1, 0)  # (n_frames, n_markers, 3)
    n_mk = len(names)
    frame = np.repeat(np.arange(n_frames), n_mk)
    out = pd.DataFrame(
        {
            "frame": frame,
            "time": frame / rate,
            "marker": pd.Categorical.from_codes(
                np.tile(np.arange(n_mk), n_frames), categories=pd.Index(names)
            ),
            "x": xyz[..., 0].ravel(),
            "y": xyz[..., 1].ravel(),
            "z": xyz[..., 2].ravel(),
        }
    )
    header = c3d["header"]["points"]
    out.attrs.update(
        rate=rate,
        units=units,
        n_frames=int(n_frames),
        first_frame=int(header.get("first_frame", 0)),
        labels=labels,
        path=path,
    )
    if short == "read":
        out.attrs["declared_frames"] = int(n_frames if stated is None else stated)
    if rotations:
        return out, rotations_from_c3d(c3d, path, segments=segments)
    return out


def _marker_names(labels):
    """Marker labels that have rows: categories in their order, else first appearance."""
    present = [str(x) for x in pd.unique(labels.astype(str))]
    if isinstance(labels.dtype, pd.CategoricalDtype):
        have = set(present)
        return [str(c) for c in labels.cat.categories if str(c) in have]
    return present


def marker_array(markers, names=None, frame="frame", marker="marker", xyz=("x", "y", "z")):
    """Positions from the long marker layout as an array ``(n_frames, n_names, 3)``.

    Parameters
    ----------
    markers : pandas.DataFrame
        Long marker table (see the module docstring).
    names : sequence of str, optional
        Markers to extract, in this order; default every marker that has
        rows, in the order of the ``marker`` column's categories (or of
        first appearance).
    frame, marker : str
        Column names of the frame number and the marker label.
    xyz : sequence of 3 str
        Coordinate columns.

    Returns
    -------
    positions : ndarray, shape (n_frames, n_names, 3)
        Rows in increasing frame order; NaN where a marker has no row, or a
        NaN row, in a frame.
    frames : ndarray, shape (n_frames,)
        The sorted distinct frame numbers.

    Raises
    ------
    ValueError
        On missing columns, unknown marker names or a (frame, marker) pair
        that appears twice.

    Examples
    --------
    >>> mk = pd.DataFrame({"frame": [0, 0, 1], "marker": ["a", "b", "a"],
    ...                    "x": [1.0, 2.0, 3.0], "y": 0.0, "z": 0.0})
    >>> pos, frames = marker_array(mk, ["a", "b"])
    >>> pos[:, :, 0]
    array([[ 1.,  2.],
           [ 3., nan]])
    """
    if not isinstance(markers, pd.DataFrame):
        raise ValueError("markers must be a pandas DataFrame in the long marker layout")
    cols = [frame, marker, *xyz]
    absent = [c for c in cols if c not in markers.columns]
    if absent:
        raise ValueError(
            f"the marker table has no column {absent}; expected {cols} "
            "(the long layout returned by read_c3d)"
        )
    labels = markers[marker]
    names = _marker_names(labels) if names is None else [str(n) for n in names]
    lab = labels.astype(str).to_numpy()
    code = pd.Index(names).get_indexer(lab)
    known = set(lab)
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"the marker table has no marker {unknown}")
    keep = code >= 0
    fr = markers[frame].to_numpy()[keep]
    frames, row = np.unique(fr, return_inverse=True)
    code = code[keep]
    flat = row * len(names) + code
    if len(np.unique(flat)) != len(flat):
        dup = np.flatnonzero(np.bincount(flat) > 1)[0]
        raise ValueError(
            f"marker {names[dup % len(names)]!r} appears twice in frame {frames[dup // len(names)]}"
        )
    out = np.full((len(frames), len(names), 3), np.nan)
    out[row, code] = markers[list(xyz)].to_numpy(dtype=float)[keep]
    return out, frames


def fill_gaps(values, max_gap=5, method="linear", time=None):
    """Fill short gaps by interpolation between the frames that bracket them.

    Parameters
    ----------
    values : array_like, shape (n_frames, ..., k)
        Frames along axis 0; a frame of a column (an index into the middle
        axes) is missing when any of its ``k`` components is NaN or infinite.
        For ``method="slerp"``, ``k`` must be 4 (quaternions, scalar last).
    max_gap : int, default 5
        Longest gap, in frames, that is filled.  ``0`` fills nothing.
    method : {"linear", "slerp"}
        ``"linear"`` for positions; ``"slerp"`` for orientations, along the
        geodesic between the orientations at the gap's ends
        (:func:`orientreg.quaternion.slerp`, shortest path).
    time : array_like, shape (n_frames,), optional
        Increasing frame times; interpolation weights are
        ``(t - t_before) / (t_after - t_before)``.  Default: equally spaced.

    Returns
    -------
    filled : ndarray
        A new array: the input with every filled gap replaced.  Gaps longer
        than ``max_gap``, and gaps touching the first or last frame, are NaN
        in all ``k`` components.
    gaps : pandas.DataFrame
        :func:`find_gaps` of the input (columns flattened over the middle
        axes, C order) plus a ``filled`` column.

    Examples
    --------
    >>> x = np.array([[0.0], [np.nan], [np.nan], [3.0], [np.nan]])
    >>> filled, gaps = fill_gaps(x, max_gap=2)
    >>> filled.ravel()
    array([ 0.,  1.,  2.,  3., nan])
    >>> gaps[["start", "stop", "filled"]]
       start  stop  filled
    0      1     2    True
    1      4     4   False

    Orientations are filled on the sphere:

    >>> q = np.array([oq.expmap([0, 0, 0.0]), [np.nan] * 4, oq.expmap([0, 0, 1.0])])
    >>> bool(np.allclose(fill_gaps(q, method="slerp")[0][1], oq.expmap([0, 0, 0.5])))
    True
    """
    if method not in ("linear", "slerp"):
        raise ValueError(f'method must be "linear" or "slerp"; got {method!r}')
    max_gap = int(max_gap)
    if max_gap < 0:
        raise ValueError(f"max_gap must be >= 0 frames; got {max_gap}")
    x = np.array(values, dtype=float)
    if x.ndim < 2:
        raise ValueError(f"values must have shape (n_frames, ..., k); got {x.shape}")
    n, k = x.shape[0], x.shape[-1]
    if method == "slerp" and k != 4:
        raise ValueError(f'method="slerp" needs quaternions (..., 4); got last axis {k}')
    shape = x.shape
    x = x.reshape(n, -1, k)
    if time is None:
        t = np.arange(n, dtype=float)
    else:
        t = np.asarray(time, dtype=float)
        if t.shape != (n,):
            raise ValueError(f"time must have shape ({n},); got {t.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)):
            raise ValueError("time must be finite and strictly increasing")
    missing = ~np.isfinite(x).all(axis=-1)  # (n, c)
    gaps = find_gaps(missing)
    gaps["filled"] = gaps["interior"] & (gaps["length"] <= max_gap)
    x[missing] = np.nan  # a missing frame is missing in all k components
    if gaps["filled"].any():
        g = gaps[gaps["filled"]]
        col = np.repeat(g["column"].to_numpy(), g["length"].to_numpy())
        within = np.arange(len(col)) - np.repeat(
            np.cumsum(g["length"].to_numpy()) - g["length"].to_numpy(), g["length"].to_numpy()
        )
        row = np.repeat(g["start"].to_numpy(), g["length"].to_numpy()) + within
        before = np.repeat(g["start"].to_numpy() - 1, g["length"].to_numpy())
        after = np.repeat(g["stop"].to_numpy() + 1, g["length"].to_numpy())
        w = (t[row] - t[before]) / (t[after] - t[before])
        a = x[before, col]
        b = x[after, col]
        if method == "linear":
            x[row, col] = a + w[:, None] * (b - a)
        else:
            x[row, col] = oq.slerp(oq.normalize(a), oq.normalize(b), w)
    return x.reshape(shape), gaps


def fill_marker_gaps(markers, max_gap=5, frame="frame", time="time", marker="marker",
                     xyz=("x", "y", "z")):
    """Fill short marker gaps in the long layout by linear interpolation in time.

    Parameters
    ----------
    markers : pandas.DataFrame
        Long marker table (:func:`read_c3d`).
    max_gap : int, default 5
        Longest gap, in frames, that is filled (see :func:`fill_gaps`).
    frame, time, marker : str
        Column names; ``time`` is optional (default: frames equally spaced).
    xyz : sequence of 3 str
        Coordinate columns.

    Returns
    -------
    pandas.DataFrame
        A copy of ``markers``, rows in the same order, with short gaps filled
        and a boolean column ``filled``.  Longer gaps, and gaps at either end
        of the recording, stay NaN.  ``attrs["gaps"]`` lists every gap as a
        dict with ``marker``, ``start``, ``stop`` (frame numbers, inclusive),
        ``length``, ``interior`` and ``filled``.

    Notes
    -----
    Positions only: for orientations interpolate on the sphere instead
    (:func:`fill_gaps` with ``method="slerp"``, as
    :func:`orientreg.cycles.cluster_orientation` does); rigid-cluster frames
    built from linearly interpolated markers need not stay rigid.

    Examples
    --------
    >>> mk = pd.DataFrame({"frame": [0, 1, 2, 0, 1, 2], "marker": list("aaabbb"),
    ...                    "x": [0.0, np.nan, 2.0, 5.0, 5.0, np.nan], "y": 0.0, "z": 0.0})
    >>> out = fill_marker_gaps(mk)
    >>> out["x"].tolist(), out["filled"].tolist()
    ([0.0, 1.0, 2.0, 5.0, 5.0, nan], [False, True, False, False, False, False])
    """
    pos, frames = marker_array(markers, frame=frame, marker=marker, xyz=xyz)
    labels = markers[marker].astype(str).to_numpy()
    names = _marker_names(markers[marker])
    t = None
    if time in markers.columns:
        t = markers.groupby(frame, sort=True)[time].first().reindex(frames).to_numpy(float)
    filled, gaps = fill_gaps(pos, max_gap=max_gap, method="linear", time=t)
    row = np.searchsorted(frames, markers[frame].to_numpy())
    col = pd.Index(names).get_indexer(labels)
    out = markers.copy()
    out[list(xyz)] = filled[row, col]
    was = ~np.isfinite(markers[list(xyz)].to_numpy(dtype=float)).all(axis=1)
    out["filled"] = was & np.isfinite(filled[row, col]).all(axis=1)
    records = gaps.assign(
        marker=np.asarray(names, dtype=object)[gaps["column"].to_numpy()],
        start=frames[gaps["start"].to_numpy()],
        stop=frames[gaps["stop"].to_numpy()],
    ).drop(columns="column")
    out.attrs = dict(markers.attrs)
    cols = ["marker", "start", "stop", "length", "interior", "filled"]
    out.attrs["gaps"] = records[cols].to_dict("records")
    return out
