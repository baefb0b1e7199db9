"""OpenSim's TRC marker files (``.trc``): tab-separated marker trajectories.

Re-exported as :func:`orientreg.io.read_trc`.  The layout, as OpenSim's
``TRCFileAdapter`` writes and reads it::

    PathFileType<TAB>4<TAB>(X/Y/Z)<TAB>walk.trc
    DataRate<TAB>CameraRate<TAB>NumFrames<TAB>NumMarkers<TAB>Units<TAB>OrigDataRate<TAB>...
    100.00<TAB>100.00<TAB>2<TAB>2<TAB>mm<TAB>100.00<TAB>...
    Frame#<TAB>Time<TAB>RASI<TAB><TAB><TAB>LASI
    <TAB><TAB>X1<TAB>Y1<TAB>Z1<TAB>X2<TAB>Y2<TAB>Z2

    1<TAB>0.00<TAB>1.0<TAB>2.0<TAB>3.0<TAB>4.0<TAB>5.0<TAB>6.0
    2<TAB>0.01<TAB>...

Three header lines (the file type, then the names and values of the
``DataRate`` ... ``OrigNumFrames`` fields), two lines naming the markers
(each over three columns) and their X/Y/Z components, then one line per
frame: frame number, time and three coordinates per marker.  A marker not
seen in a frame has empty (or ``NaN``) cells, or none at the end of the line.
"""

import os
from itertools import chain

import numpy as np
import pandas as pd

__all__ = ["read_trc"]


def read_trc(path):
    """Read an OpenSim TRC marker file into the long marker layout.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    pandas.DataFrame
        The layout :func:`orientreg.io.read_c3d` returns: one row per frame
        and marker, ``frame`` (int, 0 for the file's first frame), ``time``
        (s, the file's ``Time`` column), ``marker`` (Categorical, file
        order), ``x, y, z`` (in the file's units); NaN where a marker was
        not seen (empty or NaN cells, or cells missing at the end of a
        line).  ``attrs``: ``rate`` (``DataRate``, Hz), ``units``
        (``Units``, e.g. ``"mm"``), ``n_frames``, ``first_frame`` (the
        ``Frame#`` of the first frame, as the file numbers it), ``labels``,
        ``header`` (every header field as text) and ``path``.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        Naming the line (1-based) and the marker or column: a first line
        that is not ``PathFileType``, header names and values that do not
        pair up, a missing ``DataRate``, ``NumFrames`` or ``NumMarkers``
        (or one that is not a number), a marker count that differs from the
        names, a repeated marker name, fewer frame lines than ``NumFrames``
        (a truncated file) or more, a line with more cells than the markers
        have, a cell that is not a number, or times that do not increase.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "two.trc"
    >>> _ = p.write_text(
    ...     "PathFileType\\t4\\t(X/Y/Z)\\ttwo.trc\\n"
    ...     "DataRate\\tCameraRate\\tNumFrames\\tNumMarkers\\tUnits\\n"
    ...     "100\\t100\\t2\\t2\\tmm\\n"
    ...     "Frame#\\tTime\\tRASI\\t\\t\\tLASI\\n"
    ...     "\\t\\tX1\\tY1\\tZ1\\tX2\\tY2\\tZ2\\n\\n"
    ...     "1\\t0.00\\t1\\t2\\t3\\t4\\t5\\t6\\n"
    ...     "2\\t0.01\\t1.5\\t2\\t3\\n")      # LASI not seen in frame 2
    >>> mk = read_trc(p)
    >>> mk
       frame  time marker    x    y    z
    0      0  0.00   RASI  1.0  2.0  3.0
    1      0  0.00   LASI  4.0  5.0  6.0
    2      1  0.01   RASI  1.5  2.0  3.0
    3      1  0.01   LASI  NaN  NaN  NaN
    >>> mk.attrs["rate"], mk.attrs["units"]
    (100.0, 'mm')
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no such TRC file: {path!r}")
    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        lines = fh.read().splitlines()

    def fail(i, msg):
        raise ValueError(f"{path!r} line {i + 1}: {msg}")

    if len(lines) < 5:
        raise ValueError(f"{path!r} has {len(lines)} lines; a TRC file has at least five "
                         "header lines (a truncated file?)")
    if not lines[0].startswith("PathFileType"):
        fail(0, f"a TRC file starts with 'PathFileType'; got {lines[0][:40]!r}")
    keys = [c.strip() for c in lines[1].split("\t")]
    vals = [c.strip() for c in lines[2].split("\t")]
    while keys and not keys[-1]:
        keys.pop()
    if len(vals) < len(keys):
        fail(2, f"{len(vals)} header values for the {len(keys)} names of line 2")
    header = dict(zip(keys, vals))

    def number(key, kind):
        if key not in header:
            fail(1, f"no {key} field among the header names {keys}")
        try:
            v = kind(float(header[key])) if kind is int else float(header[key])
        except ValueError:
            fail(2, f"{key} = {header[key]!r} is not a number")
        if not np.isfinite(v) or v < 0 or (kind is int and float(header[key]) != v):
            fail(2, f"{key} = {header[key]!r} is not a " +
                 ("whole number" if kind is int else "positive number"))
        return v

    rate = number("DataRate", float)
    n_frames = number("NumFrames", int)
    n_markers = number("NumMarkers", int)
    if rate <= 0:
        fail(2, f"DataRate = {header['DataRate']!r} is not a positive rate")
    names_line = lines[3].split("\t")
    if len(names_line) < 2 or names_line[0].strip() != "Frame#" or names_line[1].strip() != "Time":
        fail(3, f"the marker names line starts with 'Frame#', 'Time'; got {lines[3][:40]!r}")
    names = [c.strip() for c in names_line[2:] if c.strip()]
    if len(names) != n_markers:
        fail(3, f"{len(names)} marker names, but NumMarkers = {n_markers}")
    seen = set()
    for m in names:
        if m in seen:
            fail(3, f"marker {m!r} is named twice")
        seen.add(m)
    body = [(i, ln) for i, ln in enumerate(lines[5:], 5) if ln.strip()]
    if len(body) < n_frames:
        raise ValueError(f"{path!r} is truncated: NumFrames = {n_frames}, but {len(body)} "
                         "frame lines follow")
    if len(body) > n_frames:
        fail(body[n_frames][0], f"more frame lines than NumFrames = {n_frames}")
    width = 2 + 3 * n_markers
    cells = [ln.rstrip("\r\n").split("\t") for _, ln in body]
    counts = np.fromiter((len(c) for c in cells), dtype=np.intp, count=len(cells))
    over = np.flatnonzero(counts > width)
    if over.size:
        i = int(over[0])
        extra = cells[i][width:]
        if any(x.strip() for x in extra):
            fail(body[i][0], f"{counts[i]} cells, but Frame#, Time and {n_markers} markers "
                             f"make {width}")
    short = np.flatnonzero(counts < 2)
    if short.size:
        fail(body[int(short[0])][0], "a frame line needs at least Frame# and Time")
    flat = list(chain.from_iterable(
        (c[:width] + [""] * (width - len(c))) if len(c) != width else c for c in cells))
    text = np.array(flat, dtype=object).reshape(len(cells), width)
    empty = np.char.strip(text.astype(str)) == ""
    try:
        values = np.where(empty, "nan", text).astype(float)
    except ValueError:
        values = None
    if values is None:
        for r in range(len(cells)):  # the error path only: find the cell
            for c in range(width):
                if empty[r, c]:
                    continue
                try:
                    float(text[r, c])
                except ValueError:
                    what = ("column 'Frame#'" if c == 0 else "column 'Time'" if c == 1 else
                            f"marker {names[(c - 2) // 3]!r}, {'XYZ'[(c - 2) % 3]}")
                    fail(body[r][0], f"{what}: {text[r, c]!r} is not a number")
    for c, what in ((0, "Frame#"), (1, "Time")):
        bad = np.flatnonzero(~np.isfinite(values[:, c]))
        if bad.size:
            fail(body[int(bad[0])][0], f"column {what!r} is empty or not finite")
    t = values[:, 1]
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        fail(body[int(back[0]) + 1][0], f"time {float(t[back[0] + 1])!r} does not increase "
                                         f"(after {float(t[back[0]])!r})")
    xyz = values[:, 2:].reshape(len(cells), n_markers, 3)
    frame = np.repeat(np.arange(len(cells)), n_markers)
    out = pd.DataFrame({
        "frame": frame,
        "time": np.repeat(t, n_markers),
        "marker": pd.Categorical.from_codes(np.tile(np.arange(n_markers), len(cells)),
                                            categories=pd.Index(names)),
        "x": xyz[..., 0].ravel(),
        "y": xyz[..., 1].ravel(),
        "z": xyz[..., 2].ravel(),
    })
    out.attrs.update(rate=rate, units=header.get("Units", ""), n_frames=int(n_frames),
                     first_frame=int(values[0, 0]) if len(values) else 0, labels=names,
                     header=header, path=path)
    return out
