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


def format_numbers(values, precision, kind="g"):
    """Numbers as text for a written file: ``repr`` (round trip) when ``precision``
    is None, else ``precision`` digits of the format ``kind`` ("g": significant,
    "f": after the point).

    Examples
    --------
    >>> format_numbers([0.1, 2.0], None), format_numbers([0.1, 2.0], 3, "f")
    (['0.1', '2.0'], ['0.100', '2.000'])
    """
    if precision is None:
        return [repr(float(v)) for v in values]
    return [f"{float(v):.{precision}{kind}}" for v in values]


def _breaks_line(text):
    r"""True when ``text`` holds a character that :meth:`str.splitlines` splits at
    (``\n``, ``\r``, ``\x0b``, ``\x0c``, ``\x1c``-``\x1e``, ``\x85``, ``\u2028``,
    ``\u2029``): :func:`read_sto` could not read such a line back."""
    return len(("a" + text + "a").splitlines()) > 1


def _check_label(label):
    """ValueError unless ``label`` reads back unchanged as a column label."""
    if (not label or label != label.strip() or "\t" in label or "," in label
            or _breaks_line(label)):
        raise ValueError(
            f"body label {label!r} is empty, has leading or trailing spaces, or holds a tab, "
            "comma or line break: read_sto could not read it back"
        )


def _check_header(head):
    for key, value in head.items():
        if (not key or "=" in key or key != key.strip() or value != value.strip()
                or _breaks_line(key + value) or key == "endheader"):
            raise ValueError(
                f"header item {key!r}={value!r} cannot be written so that read_sto reads it "
                "back (an empty key, '=' in the key, leading or trailing spaces, or a line "
                "break such as \\r, \\x0b or \\u2028)"
            )


def _write_file(path, head, names, T, Q, precision):
    """One .sto file: times T (n,), quaternions Q (n_bodies, n, 4) scalar last."""
    n = T.shape[0]
    tt = format_numbers(T, precision)
    wxyz = Q[..., [3, 0, 1, 2]].reshape(-1)
    cells = np.array(format_numbers(wxyz, precision), dtype=object).reshape(len(names), n, 4)
    out = [f"{k}={v}" for k, v in head.items()] + ["endheader", "\t".join(["time", *names])]
    joined = [[",".join(cells[b, i]) for i in range(n)] for b in range(len(names))]
    out += ["\t".join(row) for row in zip(tt, *joined)]
    path = os.fspath(path)
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write("\n".join(out) + "\n")
    return path


def write_sto(path, table, rate=None, body=None, time="time", quat=QUAT_COLUMNS, precision=None,
              header=None, *, trial=None, imu_suffix=False, label=None):
    r"""Write orientations as OpenSim quaternion ``.sto`` files: one per trial.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write (overwritten).  To write every trial of a table
        with several, a pattern holding ``{trial}`` (e.g.
        ``"swing_{trial}.sto"``), formatted with each trial id.
    table : pandas.DataFrame or TrajectorySet
        Long layout, one row per frame and body (and trial): the frame of
        :func:`read_sto`, ``read_c3d(..., rotations=True)[1]``,
        :func:`orientreg.io.read_bvh`, :func:`orientreg.io.joint_orientation`
        or :func:`orientreg.cycles.cut_events`.  Bodies become the file's
        columns (labelled with their names) and must share their times
        within a trial; trials may differ in length.  A table with a
        ``trial`` column but no body column (a predictor's trajectory frame,
        ``TrajectorySet.to_frame()``, or a TrajectorySet, written through
        ``to_frame(covariates=False)``) is one file whose columns are the
        trials, as before; pass ``label=`` to write it one file per trial
        instead.  (The former order ``write_sto(table, path)`` is accepted.)
    rate : float, optional
        ``DataRate`` in Hz.  Default: ``table.attrs["rate"]`` when set (as
        :func:`read_sto` sets it), else ``1 / median time step`` of each file.
    body : str, optional
        The column naming the body (or IMU) of each row; default ``"body"``,
        else ``"segment"``, else (see ``table``) ``"trial"``.
    time : str, default "time"
    quat : sequence of 4 str, default ("qx", "qy", "qz", "qw")
        Quaternion columns, scalar last; written ``w,x,y,z``.
    precision : int, optional
        Significant digits (``%.{precision}g``).  Default: the shortest text
        that reads back to the same float (an exact round trip).
    header : dict, optional
        Further ``key=value`` header lines.  Default: the ``header`` attrs of
        a table read by :func:`read_sto` (its DataRate and DataType are
        rewritten).
    trial : optional
        With a ``trial`` column: write only this trial, to ``path``.
    imu_suffix : bool, default False
        Label the columns ``<body>_imu`` (unless they end so already), the
        names OpenSense's IMU placer and inverse kinematics expect.
    label : str, optional
        The column label of a table without a body column (one body per
        trial, e.g. a joint cut into trials by
        :func:`orientreg.cycles.cut_events`); default ``attrs["child"]`` when
        set.

    Returns
    -------
    str or list of str
        The path written; a list when a ``{trial}`` pattern wrote several.

    Raises
    ------
    ValueError
        On missing columns, NaN or infinite values (naming the trial, body
        and row), a body whose times differ from the first body's of its
        trial (or repeat), several trials without a ``{trial}`` pattern, an
        unknown ``trial``, or a label or header item that :func:`read_sto`
        could not read back (a tab, a comma in a label, ``=`` in a key,
        leading or trailing spaces, a line break of any kind: ``\n``,
        ``\r``, ``\x0b``, ``\u2028``, ...).

    Notes
    -----
    The header mirrors OpenSense's ``*_orientations.sto`` (``DataRate`` with
    six decimals, ``DataType=Quaternion``, ``version=3``,
    ``OpenSimVersion=4.5``, ``endheader``), cells are tab-separated and each
    quaternion is ``w,x,y,z``; OpenSim's ``STOFileAdapterQuaternion`` reads
    it with the scalar first, as it writes it.  Quaternions are written as
    given (not renormalised or sign-flipped).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from scipy.spatial.transform import Rotation
    >>> q = Rotation.from_rotvec([[0, 0, 0], [0, 0, np.pi / 2]]).as_quat()
    >>> f = pd.DataFrame({"time": [0.0, 0.01], "body": "hand_r",
    ...                   "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3]})
    >>> p = write_sto(pathlib.Path(tempfile.mkdtemp()) / "hand.sto", f, precision=7,
    ...               imu_suffix=True)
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

    Trials of unequal length, one file each:

    >>> two = pd.concat([f.assign(trial="a"), f.iloc[:1].assign(trial="b", time=0.5)])
    >>> [pathlib.Path(x).name for x in write_sto(pathlib.Path(p).parent / "hand_{trial}.sto",
    ...                                          two, rate=100)]
    ['hand_a.sto', 'hand_b.sto']
    """
    if isinstance(path, pd.DataFrame) or (hasattr(path, "to_frame") and hasattr(path, "offsets")):
        path, table = table, path  # the former order write_sto(table, path)
    if hasattr(table, "to_frame") and hasattr(table, "offsets"):  # a TrajectorySet
        tname, time_name, qnames = table._names
        table = table.to_frame(covariates=False)
        if tname != "trial":
            table = table.rename(columns={tname: "trial"})
        time, quat = time_name, qnames
    if not isinstance(table, pd.DataFrame):
        raise ValueError("table must be a pandas DataFrame (long layout) or a TrajectorySet")
    if len(table) == 0:
        raise ValueError("the table has no rows: nothing to write")
    quat = list(quat)
    if body is None:
        body = next((c for c in ("body", "segment") if c in table.columns), None)
        if body is None and label is None and "trial" in table.columns:
            body = "trial"  # a predictor's frame: its trials are the file's columns
    has_trial = "trial" in table.columns and body != "trial"
    cols = [time, *quat] + ([body] if body is not None else [])
    absent = [c for c in cols if c not in table.columns]
    if len(quat) != 4 or absent:
        raise ValueError(f"the table has no column {absent}; write_sto needs {cols}")
    if body is None:
        label = str(table.attrs.get("child", "orientation") if label is None else label)
        lab = pd.Series(np.full(len(table), label, dtype=object), index=table.index)
    else:
        lab = table[body]
    if lab.isna().any():
        r = int(np.flatnonzero(lab.isna().to_numpy())[0])
        raise ValueError(f"row {r}: the body ({body!r}) is missing")
    names = (list(lab.cat.categories[pd.unique(lab.cat.codes[lab.cat.codes >= 0])])
             if isinstance(lab.dtype, pd.CategoricalDtype) else list(pd.unique(lab)))
    names = [str(b) for b in names]
    shown = [b if not imu_suffix or b.endswith("_imu") else f"{b}_imu" for b in names]
    for b in shown:
        _check_label(b)
    if len(set(shown)) != len(shown):
        raise ValueError(f"body labels are not distinct as strings: {shown}")
    t = pd.to_numeric(table[time], errors="coerce").to_numpy(dtype=float)
    try:
        q = table[quat].to_numpy(dtype=float, na_value=np.nan)
    except (TypeError, ValueError):
        raise ValueError(f"the quaternion columns {quat} are not numeric") from None
    tr = table["trial"] if has_trial else None
    bad = ~(np.isfinite(t) & np.isfinite(q).all(axis=1))
    if bad.any():
        r = int(np.flatnonzero(bad)[0])
        where = f"trial {tr.iloc[r]!r}, " if has_trial else ""
        raise ValueError(
            f"row {r} ({where}body {str(lab.iloc[r])!r}) has a NaN or infinite time or "
            "quaternion (a gap: a .sto file has none)"
        )
    if has_trial:
        if tr.isna().any():
            r = int(np.flatnonzero(tr.isna().to_numpy())[0])
            raise ValueError(f"row {r}: the trial id is missing")
        tcodes, tids = pd.factorize(tr, sort=False)
        tids = list(tids)
        if trial is not None:
            if trial not in tids:
                raise ValueError(f"no trial {trial!r}; the trials are {tids[:20]}")
            want = [tids.index(trial)]
        else:
            want = list(range(len(tids)))
            if len(tids) > 1 and "{trial}" not in os.fspath(path):
                raise ValueError(
                    f"the table has {len(tids)} trials: give trial= to write one, or a path "
                    "holding '{trial}' to write one file per trial"
                )
    else:
        if trial is not None:
            raise ValueError("trial= needs a table with a 'trial' column (and a body column)")
        tcodes, tids, want = np.zeros(len(table), np.intp), [None], [0]
    code = pd.Index(names).get_indexer(lab.astype(str).to_numpy())
    extra = dict(table.attrs.get("header") or {}) if header is None else dict(header)
    given_rate = table.attrs.get("rate") if rate is None else rate
    written = []
    for k in want:  # one file per trial
        rows = np.flatnonzero(tcodes == k)
        what = "" if tids[k] is None else f" of trial {tids[k]!r}"
        c, tk, qk = code[rows], t[rows], q[rows]
        present = np.unique(c)
        counts = np.bincount(c, minlength=len(names))[present]
        if np.any(counts != counts[0]):
            b = int(np.flatnonzero(counts != counts[0])[0])
            raise ValueError(
                f"body {names[present[b]]!r}{what} has {counts[b]} frames, body "
                f"{names[present[0]]!r} {counts[0]}: every body of a .sto file needs the "
                "same times"
            )
        n = int(counts[0])
        order = np.lexsort((tk, c))
        T = tk[order].reshape(len(present), n)
        Q = qk[order].reshape(len(present), n, 4)
        if n > 1 and np.any(np.diff(T[0]) <= 0):
            raise ValueError(f"body {names[present[0]]!r}{what} has repeated times")
        mism = np.flatnonzero(np.any(T != T[0], axis=1))
        if mism.size:
            raise ValueError(
                f"body {names[present[int(mism[0])]]!r}{what} has other times than body "
                f"{names[present[0]]!r}: every body of a .sto file needs the same times"
            )
        r = given_rate
        if r is None:
            if n < 2:
                raise ValueError(f"rate is needed for a single frame{what}")
            r = 1.0 / float(np.median(np.diff(T[0])))
        r = float(r)
        if not (np.isfinite(r) and r > 0):
            raise ValueError(f"rate must be a positive number of Hz; got {r}")
        head = {"DataRate": f"{r:.6f}", "DataType": "Quaternion", "version": "3",
                "OpenSimVersion": "4.5"}
        for key, value in extra.items():
            if key not in ("DataRate", "DataType"):
                head[str(key)] = str(value)
        _check_header(head)
        target = os.fspath(path)
        if tids[k] is not None and "{trial}" in target:
            tid = str(tids[k])
            if not tid or any(ch in tid for ch in ("/", os.sep, "\0")) or tid in (".", ".."):
                raise ValueError(f"trial id {tid!r} cannot be part of a file name")
            target = target.replace("{trial}", tid)
        written.append(_write_file(target, head, [shown[i] for i in present], T[0], Q,
                                   precision))
    if has_trial and trial is None and "{trial}" in os.fspath(path):
        return written
    return written[0]
