"""OpenSim / OpenSense quaternion ``.sto`` files (``DataType=Quaternion``).

Re-exported as :func:`orientreg.io.read_sto` and :func:`orientreg.io.write_sto`.

The layout, as OpenSense writes its ``*_orientations.sto`` files and as
OpenSim's ``STOFileAdapter`` reads them::

    DataRate=100.000000
    DataType=Quaternion
    version=3
    OpenSimVersion=4.5
    endheader
    time<TAB>torso_imu<TAB>pelvis_imu
    0<TAB>0.9999,0.0100,0.0000,0.0000<TAB>1,0,0,0
    0.01<TAB>...

Header lines up to ``endheader`` (``key=value``, blank lines ignored; a line
without ``=`` is the table's name, as older OpenSim files have), one line of
tab-separated column labels starting with ``time``, then one line per frame
whose cells are quaternions ``w,x,y,z``: **scalar first** in the file, scalar
last (``qx, qy, qz, qw``) in orientreg.
"""

import os
import re

import numpy as np
import pandas as pd

from orientreg._ragged import QUAT_COLUMNS
from orientreg._validation import work

#: A number as OpenSim prints one (C's ``%g``/``%f``, ``nan``, ``inf``): Python's
#: ``float`` alone would also take ``1_0`` (as 10.0) or full-width digits.
_NUMBER = re.compile(r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf(?:inity)?)", re.I)


def _number(text):
    """``float(text)`` for a number written as OpenSim writes them, else ValueError."""
    text = text.strip()
    if not _NUMBER.fullmatch(text):
        raise ValueError(text)
    return float(text)

__all__ = ["read_sto", "write_sto"]


def read_sto(path):
    """Read an OpenSim quaternion ``.sto`` file into a long frame.

    Parameters
    ----------
    path : str or os.PathLike
        A ``DataType=Quaternion`` storage file (OpenSense orientations,
        OpenSim ``STOFileAdapter`` output, or :func:`write_sto`).

    Returns
    -------
    pandas.DataFrame
        One row per frame and body (ordered by frame, then body, as
        :func:`orientreg.io.read_c3d` orders frames and markers), columns
        ``time`` (float, as printed), ``body`` (Categorical, file column
        order), ``qx``, ``qy``, ``qz``, ``qw`` (scalar last; the values as
        printed, not renormalised).  ``attrs`` holds ``header`` (dict of the
        header's ``key=value`` lines, values as strings, in file order),
        ``name`` (a header line without ``=``, or None), ``rate`` (float
        ``DataRate``, or None), ``bodies`` (the column labels after
        ``time``) and ``path``.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        Naming the line (1-based) and column: no ``endheader`` line, a
        ``DataType`` other than ``Quaternion``, a first column not called
        ``time``, a repeated column label, a row with the wrong number of
        cells, a cell that is not four comma-separated numbers, a time
        that is not a finite number, or a ``DataRate`` that is not a
        positive, finite number.  Numbers are read as OpenSim writes them
        (``1.5``, ``-2e-3``, ``nan``): ``1_0`` or ``0x10`` are not numbers.

    See Also
    --------
    write_sto : the inverse.
    orientreg.TrajectorySet.from_frame : ``from_frame(f, trial="body")``
        makes each body a trial.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "imu_orientations.sto"
    >>> _ = p.write_text("DataRate=100.000000\\nDataType=Quaternion\\nversion=3\\n"
    ...                  "OpenSimVersion=4.5\\nendheader\\ntime\\ttorso_imu\\n"
    ...                  "0\\t1,0,0,0\\n0.01\\t0.7071068,0,0,0.7071068\\n")
    >>> f = read_sto(p)
    >>> f
       time       body   qx   qy        qz        qw
    0  0.00  torso_imu  0.0  0.0  0.000000  1.000000
    1  0.01  torso_imu  0.0  0.0  0.707107  0.707107
    >>> f.attrs["rate"], f.attrs["header"]["OpenSimVersion"]
    (100.0, '4.5')
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no such .sto file: {path!r}")
    with open(path, encoding="utf-8-sig") as fh:
        lines = fh.read().splitlines()
    header, name, end = {}, None, None
    for i, raw in enumerate(lines):
        line = raw.strip()
        if line == "endheader":
            end = i
            break
        if not line:
            continue
        if "=" in line:
            key, value = line.split("=", 1)
            header[key.strip()] = value.strip()
        elif name is None:
            name = line
        else:
            raise ValueError(
                f"{path!r} line {i + 1}: header line {line!r} is not key=value "
                "(is the endheader line missing?)"
            )
    if end is None:
        raise ValueError(f"{path!r} has no 'endheader' line: not an OpenSim .sto file")
    dtype = header.get("DataType")
    if dtype is not None and dtype != "Quaternion":
        raise ValueError(
            f"{path!r}: DataType={dtype}; read_sto reads DataType=Quaternion files only"
        )
    rate = None
    if "DataRate" in header:
        try:
            rate = _number(header["DataRate"])
        except ValueError:
            rate = None
        if rate is None or not (np.isfinite(rate) and rate > 0):
            raise ValueError(
                f"{path!r}: DataRate={header['DataRate']!r} is not a positive, finite rate in Hz"
            )
    k = end + 1
    while k < len(lines) and not lines[k].strip():
        k += 1
    if k == len(lines):
        raise ValueError(f"{path!r} has no column labels after line {end + 1} (endheader)")
    labels = [c.strip() for c in lines[k].rstrip("\r\n").split("\t")]
    if labels[0] != "time":
        raise ValueError(
            f"{path!r} line {k + 1}: the first column is {labels[0]!r}, expected 'time'"
        )
    bodies = labels[1:]
    if not bodies:
        raise ValueError(f"{path!r} line {k + 1}: no body columns after 'time'")
    seen = set()
    for b in bodies:
        if b in seen or not b:
            raise ValueError(f"{path!r} line {k + 1}: column label {b!r} is empty or repeated")
        seen.add(b)
    rows = [(j, lines[j]) for j in range(k + 1, len(lines)) if lines[j].strip()]
    n, m = len(rows), len(bodies)
    for j, line in rows:  # every row's size before anything is allocated
        if line.count("\t") != m:
            raise ValueError(
                f"{path!r} line {j + 1}: {line.count(chr(9)) + 1} tab-separated cells, expected "
                f"{m + 1} (time and {m} bodies)"
            )
    work([n, m, 4], "frames x bodies x 4 quaternion values of the .sto file")
    time = np.empty(n)
    q = np.empty((n, m, 4))
    for r, (j, line) in enumerate(rows):
        cells = line.split("\t")
        try:
            time[r] = _number(cells[0])
            if not np.isfinite(time[r]):
                raise ValueError
        except ValueError:
            raise ValueError(
                f"{path!r} line {j + 1}, column 'time': {cells[0]!r} is not a finite number"
            ) from None
        for c in range(m):
            parts = cells[c + 1].split(",")
            try:
                if len(parts) != 4:
                    raise ValueError
                q[r, c] = [_number(x) for x in parts]
            except ValueError:
                raise ValueError(
                    f"{path!r} line {j + 1}, column {bodies[c]!r}: {cells[c + 1]!r} is not "
                    "a quaternion w,x,y,z (four comma-separated numbers)"
                ) from None
    q = q[..., [1, 2, 3, 0]]  # file w,x,y,z -> x,y,z,w
    out = pd.DataFrame(
        {
            "time": np.repeat(time, m),
            "body": pd.Categorical.from_codes(np.tile(np.arange(m), n),
                                              categories=pd.Index(bodies)),
        }
    )
    for j, col in enumerate(QUAT_COLUMNS):
        out[col] = q[..., j].ravel()
    out.attrs.update(header=header, name=name, rate=rate, bodies=bodies, path=path)
    return out


def _format(values, precision):
    if precision is None:
        return [repr(float(v)) for v in values]
    return [f"{float(v):.{precision}g}" for v in values]


def write_sto(frame, path, rate=None, body=None, time="time", quat=QUAT_COLUMNS, precision=None,
              header=None):
    """Write orientations as an OpenSim quaternion ``.sto`` file.

    Parameters
    ----------
    frame : pandas.DataFrame or TrajectorySet
        Long layout, one row per frame and body: the frame of
        :func:`read_sto`, a trajectory frame from
        :meth:`orientreg.predictor.Predictor.predict` (column ``trial``: each
        trial becomes a column), or ``TrajectorySet.to_frame()``.  A
        TrajectorySet is written through ``to_frame(covariates=False)``.
        Every body must have the same times.
    path : str or os.PathLike
        The file to write (overwritten).
    rate : float, optional
        ``DataRate`` in Hz.  Default: ``frame.attrs["rate"]`` when set (as
        :func:`read_sto` sets it), else ``1 / median time step``.
    body : str, optional
        The column naming the body (or IMU) of each row; default ``"body"``
        if the frame has it, else ``"trial"``.  Its values become the column
        labels (as strings; a label with a tab, newline or comma is refused).
    time : str, default "time"
    quat : sequence of 4 str, default ("qx", "qy", "qz", "qw")
        Quaternion columns, scalar last; written ``w,x,y,z``.
    precision : int, optional
        Significant digits (``%.{precision}g``).  Default: the shortest text
        that reads back to the same float (an exact round trip).
    header : dict, optional
        Further ``key=value`` header lines.  Default: the ``header`` attrs of
        a frame read by :func:`read_sto` (its DataRate and DataType are
        rewritten).

    Returns
    -------
    str
        The path written.

    Raises
    ------
    ValueError
        On missing columns, NaN or infinite values, a body whose times differ
        from the first body's (or repeat), or a label OpenSim cannot read.

    Notes
    -----
    The header mirrors OpenSense's ``*_orientations.sto`` (``DataRate`` with
    six decimals, ``DataType=Quaternion``, ``version=3``,
    ``OpenSimVersion=4.5``, ``endheader``), cells are tab-separated and each
    quaternion is ``w,x,y,z``.  Quaternions are written as given (not
    renormalised or sign-flipped).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from scipy.spatial.transform import Rotation
    >>> q = Rotation.from_rotvec([[0, 0, 0], [0, 0, np.pi / 2]]).as_quat()
    >>> f = pd.DataFrame({"time": [0.0, 0.01], "body": "hand_r_imu",
    ...                   "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3]})
    >>> p = write_sto(f, pathlib.Path(tempfile.mkdtemp()) / "hand.sto", precision=7)
    >>> print(pathlib.Path(p).read_text())
    DataRate=100.000000
    DataType=Quaternion
    version=3
    OpenSimVersion=4.5
    endheader
    time	hand_r_imu
    0	1,0,0,0
    0.01	0.7071068,0,0,0.7071068
    <BLANKLINE>
    """
    if hasattr(frame, "to_frame") and hasattr(frame, "offsets"):  # a TrajectorySet
        trial, tname, qnames = frame._names
        frame = frame.to_frame(covariates=False)
        body = trial if body is None else body
        time, quat = tname, qnames
    if not isinstance(frame, pd.DataFrame):
        raise ValueError("frame must be a pandas DataFrame (long layout) or a TrajectorySet")
    if body is None:
        body = "body" if "body" in frame.columns else "trial"
    quat = list(quat)
    cols = [time, body, *quat]
    absent = [c for c in cols if c not in frame.columns]
    if len(quat) != 4 or absent:
        raise ValueError(f"the frame has no column {absent}; write_sto needs {cols}")
    lab = frame[body]
    names = (list(lab.cat.categories[pd.unique(lab.cat.codes[lab.cat.codes >= 0])])
             if isinstance(lab.dtype, pd.CategoricalDtype) else list(pd.unique(lab)))
    names = [str(b) for b in names]
    for b in names:
        if not b or any(ch in b for ch in "\t\n\r,"):
            raise ValueError(f"body label {b!r} is empty or holds a tab, newline or comma")
    if len(set(names)) != len(names):
        raise ValueError(f"body labels are not distinct as strings: {names}")
    t = frame[time].to_numpy(dtype=float)
    q = frame[quat].to_numpy(dtype=float)
    bad = ~(np.isfinite(t) & np.isfinite(q).all(axis=1))
    if bad.any():
        r = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"row {r} (body {str(lab.iloc[r])!r}) has a NaN or infinite time or quaternion"
        )
    code = pd.Index(names).get_indexer(lab.astype(str).to_numpy())
    order = np.lexsort((t, code))
    counts = np.bincount(code, minlength=len(names))
    if np.any(counts != counts[0]):
        b = int(np.flatnonzero(counts != counts[0])[0])
        raise ValueError(
            f"body {names[b]!r} has {counts[b]} frames, body {names[0]!r} {counts[0]}: "
            "every body of a .sto file needs the same times"
        )
    n = int(counts[0])
    T = t[order].reshape(len(names), n)
    Q = q[order].reshape(len(names), n, 4)
    if n > 1 and np.any(np.diff(T[0]) <= 0):
        raise ValueError(f"body {names[0]!r} has repeated times")
    mism = np.flatnonzero(np.any(T != T[0], axis=1))
    if mism.size:
        raise ValueError(
            f"body {names[int(mism[0])]!r} has other times than body {names[0]!r}: every "
            "body of a .sto file needs the same times"
        )
    if rate is None:
        rate = frame.attrs.get("rate")
    if rate is None:
        if n < 2:
            raise ValueError("rate is needed for a single frame")
        rate = 1.0 / float(np.median(np.diff(T[0])))
    rate = float(rate)
    if not (np.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be a positive number of Hz; got {rate}")
    extra = dict(frame.attrs.get("header") or {}) if header is None else dict(header)
    head = {"DataRate": f"{rate:.6f}", "DataType": "Quaternion", "version": "3",
            "OpenSimVersion": "4.5"}
    for key, value in extra.items():
        if key not in ("DataRate", "DataType"):
            head[str(key)] = str(value)
    for key, value in head.items():
        if "\n" in key + value or "=" in key or not key:
            raise ValueError(f"header item {key!r}={value!r} cannot be written on one line")
    tt = _format(T[0], precision)
    wxyz = Q[..., [3, 0, 1, 2]].reshape(-1)
    cells = np.array(_format(wxyz, precision), dtype=object).reshape(len(names), n, 4)
    out = [f"{k}={v}" for k, v in head.items()] + ["endheader", "\t".join(["time", *names])]
    for i in range(n):
        out.append("\t".join([tt[i]] + [",".join(cells[b, i]) for b in range(len(names))]))
    path = os.fspath(path)
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write("\n".join(out) + "\n")
    return path
