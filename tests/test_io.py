"""Tests of orientreg.io: C3D reading, the long marker layout and the gap policy.

Oracles from outside the module: the C3D header parsed here with ``struct``,
files written by ezc3d with known contents, ``pandas.pivot_table``,
``numpy.interp``, ``scipy.spatial.transform.Slerp`` and plain loops.
"""

import os
import struct
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from orientreg import io
from orientreg import quaternion as oq



def need_ezc3d():
    return pytest.importorskip(
        "ezc3d", reason='the C3D extra is not installed (pip install "orientreg[c3d]")'
    )


def c3d_header(path):
    """Point count, first/last frame and rate from the 512-byte C3D header (Intel order)."""
    head = Path(path).read_bytes()[:512]
    n_points, _analog, first, last = struct.unpack("<hhhh", head[2:10])
    (rate,) = struct.unpack("<f", head[20:24])
    return n_points, first, last, rate


def write_c3d(path, xyz, labels, rate):
    """A C3D file with ezc3d: xyz (n_frames, n_markers, 3), NaN = not seen."""
    ezc3d = need_ezc3d()
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(rate)]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    pts = np.ones((4,) + xyz.shape[1::-1])
    pts[:3] = xyz.transpose(2, 1, 0)
    c["data"]["points"] = pts
    c.write(str(path))
    return path


# ---------------------------------------------------------------- the recording
class TestRealRecording:
    def test_counts_and_rate_as_the_file_states(self, wheelchair_c3d):
        need_ezc3d()
        path = wheelchair_c3d
        mk = io.read_c3d(path)
        n_points, first, last, rate = c3d_header(path)
        assert (n_points, last - first + 1) == (41, 700)
        assert mk["marker"].nunique() == n_points == len(mk.attrs["labels"])
        assert mk.attrs["n_frames"] == 700 and mk["frame"].nunique() == 700
        assert len(mk) == 41 * 700
        assert mk.attrs["rate"] == pytest.approx(rate, abs=1e-4)
        assert abs(mk.attrs["rate"] - 70.0) < 0.01
        assert mk.attrs["units"] == "m"
        assert list(mk.columns) == ["frame", "time", "marker", "x", "y", "z"]
        np.testing.assert_allclose(mk["time"], mk["frame"] / mk.attrs["rate"], rtol=0, atol=0)

    def test_marker_selection_and_gaps(self, wheelchair_c3d):
        need_ezc3d()
        names = ["GloveR1", "ForearmL1", "Head1"]
        mk = io.read_c3d(wheelchair_c3d, markers=names)
        assert list(mk["marker"].cat.categories) == names
        assert mk["marker"].iloc[:3].tolist() == names  # frame-major rows
        pos, frames = io.marker_array(mk)
        assert pos.shape == (700, 3, 3)
        missing = np.isnan(pos).any(axis=2).sum(axis=0)
        # README: a few frames with gaps on each side; the head cluster is complete
        assert missing[2] == 0 and 0 < missing[0] < 30 and 0 < missing[1] < 30
        # NaN is all-or-nothing per marker and frame
        assert np.array_equal(np.isnan(pos).any(axis=2), np.isnan(pos).all(axis=2))

    def test_unknown_marker_lists_labels(self, wheelchair_c3d):
        need_ezc3d()
        with pytest.raises(ValueError, match="no marker \\['Nose'\\].*GloveR1"):
            io.read_c3d(wheelchair_c3d, markers=["GloveR1", "Nose"])


# ---------------------------------------------------------------- small files
class TestReadC3D:
    def test_round_trip_known_values(self, tmp_path):
        rng = np.random.default_rng(1)
        xyz = rng.normal(size=(6, 3, 3))
        xyz[2, 1] = np.nan
        xyz[4:, 0] = np.nan
        path = write_c3d(tmp_path / "small.c3d", xyz, ["a", "b", "c"], rate=50.0)
        mk = io.read_c3d(path)
        assert mk.attrs["rate"] == 50.0 and mk.attrs["n_frames"] == 6
        oracle = mk.pivot_table(index="frame", columns="marker", values=["x", "y", "z"],
                                dropna=False, observed=False)
        for k, c in enumerate("xyz"):
            np.testing.assert_allclose(oracle[c][["a", "b", "c"]].to_numpy(), xyz[..., k],
                                       rtol=1e-6, atol=1e-6)  # C3D stores float32
        np.testing.assert_array_equal(mk["time"].to_numpy()[::3], np.arange(6) / 50.0)
        assert io.read_c3d(path, markers="b")["marker"].tolist() == ["b"] * 6
        sub = io.read_c3d(path, markers=["c", "a"])
        assert sub["marker"].tolist()[:2] == ["c", "a"] and len(sub) == 12

    def test_not_a_c3d_file(self, tmp_path):  # refused before the reader is needed
        bad = tmp_path / "notes.c3d"
        bad.write_text("frame,x,y,z\n0,1,2,3\n")
        with pytest.raises(ValueError, match="is not a C3D file"):
            io.read_c3d(bad)
        with pytest.raises(FileNotFoundError, match="no such C3D file"):
            io.read_c3d(tmp_path / "absent.c3d")

    def test_truncated_file(self, tmp_path):
        need_ezc3d()
        xyz = np.random.default_rng(6).normal(size=(40, 3, 3))
        path = write_c3d(tmp_path / "full.c3d", xyz, ["a", "b", "c"], rate=50.0)
        assert len(io.read_c3d(path)) == 120
        cut = tmp_path / "cut.c3d"
        cut.write_bytes(path.read_bytes()[:-400])
        with pytest.raises(ValueError, match="truncated or corrupt: its header states 40 frames"):
            io.read_c3d(cut)

    def test_missing_extra(self, monkeypatch, tmp_path):
        header = bytearray(512)
        header[0], header[1] = 2, 0x50  # what a C3D header starts with
        (tmp_path / "any.c3d").write_bytes(bytes(header))
        monkeypatch.setitem(sys.modules, "ezc3d", None)  # import ezc3d -> ImportError
        with pytest.raises(ImportError, match=r'pip install "orientreg\[c3d\]"'):
            io.read_c3d(tmp_path / "any.c3d")

    def test_duplicate_request(self, tmp_path):
        path = write_c3d(tmp_path / "s.c3d", np.zeros((3, 2, 3)), ["a", "b"], 10)
        with pytest.raises(ValueError, match="twice"):
            io.read_c3d(path, markers=["a", "a"])


# ---------------------------------------------------------------- marker_array
def test_marker_array_against_pivot():
    rng = np.random.default_rng(2)
    rows = [(f, m, *rng.normal(size=3)) for f in range(5) for m in "pqr" if (f, m) != (3, "q")]
    mk = pd.DataFrame(rows, columns=["frame", "marker", "x", "y", "z"]).sample(frac=1, random_state=0)
    before = mk.copy()
    pos, frames = io.marker_array(mk, ["r", "p", "q"])
    piv = mk.pivot(index="frame", columns="marker", values=["x", "y", "z"])
    for k, c in enumerate("xyz"):
        np.testing.assert_array_equal(pos[..., k], piv[c][["r", "p", "q"]].to_numpy())
    np.testing.assert_array_equal(frames, np.arange(5))
    assert np.isnan(pos[3, 2]).all()
    pd.testing.assert_frame_equal(mk, before)
    with pytest.raises(ValueError, match="appears twice in frame 0"):
        io.marker_array(pd.concat([mk, mk[(mk.frame == 0) & (mk.marker == "p")]]))
    with pytest.raises(ValueError, match="no marker \\['s'\\]"):
        io.marker_array(mk, ["s"])
    with pytest.raises(ValueError, match="no column \\['z'\\]"):
        io.marker_array(mk.drop(columns="z"))


# ---------------------------------------------------------------- gaps
def loop_gaps(col):
    """Plain loop: (start, stop) of runs of True."""
    out, start = [], None
    for i, v in enumerate(col):
        if v and start is None:
            start = i
        if not v and start is not None:
            out.append((start, i - 1))
            start = None
    if start is not None:
        out.append((start, len(col) - 1))
    return out


def test_find_gaps_against_loop():
    rng = np.random.default_rng(3)
    m = rng.random((200, 4)) < 0.3
    gaps = io.find_gaps(m)
    expect = [(c, a, b) for c in range(4) for a, b in loop_gaps(m[:, c])]
    got = list(zip(gaps["column"], gaps["start"], gaps["stop"]))
    assert got == expect
    assert (gaps["length"] == gaps["stop"] - gaps["start"] + 1).all()
    assert (gaps["interior"] == (gaps["start"] > 0) & (gaps["stop"] < 199)).all()
    assert len(io.find_gaps(np.zeros(5, bool))) == 0


def test_fill_gaps_linear_against_interp():
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.5, 1.5, 40))
    x = rng.normal(size=(40, 2, 3))
    holes = {0: [5, 6, 7], 1: [20, 30, 31]}  # column -> missing frames
    xin = x.copy()
    for c, fr in holes.items():
        xin[fr, c] = np.nan
    xin[38:, 1, 0] = np.nan  # touches the end: never filled
    keep = xin.copy()
    filled, gaps = io.fill_gaps(xin, max_gap=3, method="linear", time=t)
    np.testing.assert_array_equal(xin, keep)  # input untouched
    for c, fr in holes.items():
        ok = np.isfinite(xin[:, c]).all(axis=1)
        for k in range(3):
            np.testing.assert_allclose(filled[fr, c, k], np.interp(t[fr], t[ok], x[ok, c, k]),
                                       rtol=0, atol=1e-13)
    assert np.isnan(filled[38:, 1]).all()
    assert gaps["filled"].tolist() == [True, True, True, False]
    assert gaps["column"].tolist() == [0, 1, 1, 1]


def test_fill_gaps_slerp_against_scipy():
    rng = np.random.default_rng(5)
    n = 30
    t = np.cumsum(rng.uniform(0.5, 1.5, n))
    rot = Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.2, size=(n, 3)), axis=0))
    q = rot.as_quat()
    q[12] *= -1  # a sign flip at a bracket must not send the slerp the long way
    qin = q.copy()
    short, long_ = [9, 10, 11], list(range(15, 25))
    qin[short] = np.nan
    qin[long_] = np.nan
    filled, gaps = io.fill_gaps(qin, max_gap=4, method="slerp", time=t)
    ok = np.isfinite(qin).all(axis=1)
    oracle = Slerp(t[ok], Rotation.from_quat(q[ok]))(t[short]).as_quat()
    d = np.abs(np.sum(filled[short] * oracle, axis=1))
    np.testing.assert_allclose(d, 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(filled[short], axis=1), 1.0, atol=1e-14)
    assert np.isnan(filled[long_]).all()
    assert gaps[["start", "stop", "filled"]].values.tolist() == [[9, 11, True], [15, 24, False]]


def test_fill_gaps_bad_input():
    with pytest.raises(ValueError, match="slerp.*needs quaternions"):
        io.fill_gaps(np.zeros((4, 3)), method="slerp")
    with pytest.raises(ValueError, match="method must be"):
        io.fill_gaps(np.zeros((4, 3)), method="cubic")
    with pytest.raises(ValueError, match="strictly increasing"):
        io.fill_gaps(np.zeros((3, 3)), time=[0, 1, 1])
    x = np.array([[0.0], [np.nan], [2.0]])
    assert np.isnan(io.fill_gaps(x, max_gap=0)[0][1, 0])


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), length=st.integers(1, 6), angle=st.floats(0.0, 3.0))
def test_filled_orientations_lie_on_the_geodesic(seed, length, angle):
    """Every filled frame is on the short arc between the gap's ends, in time order."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    a = Rotation.random(random_state=seed)
    b = a * Rotation.from_rotvec(angle * axis / np.linalg.norm(axis))
    q = np.full((length + 2, 4), np.nan)
    q[0], q[-1] = a.as_quat(), b.as_quat() * rng.choice([-1.0, 1.0])
    f, _ = io.fill_gaps(q, max_gap=length, method="slerp")
    total = oq.angle(q[0], q[-1])
    d0, d1 = oq.angle(q[0], f), oq.angle(f, q[-1])
    np.testing.assert_allclose(d0 + d1, total, atol=1e-9)
    np.testing.assert_allclose(d0, total * np.arange(length + 2) / (length + 1), atol=1e-9)


def test_fill_marker_gaps_against_interp_loop():
    rng = np.random.default_rng(8)
    t = np.cumsum(rng.uniform(0.01, 0.02, 30))
    rows = []
    truth = {}
    for m in ("s", "e", "w"):
        xyz = rng.normal(size=(30, 3))
        truth[m] = xyz
        rows.append(pd.DataFrame({"frame": np.arange(30), "time": t, "marker": m,
                                  "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2]}))
    mk = pd.concat(rows, ignore_index=True).sample(frac=1, random_state=1)
    holes = {"e": [4, 5], "w": list(range(10, 20)) + [29]}
    for m, fr in holes.items():
        mk.loc[(mk.marker == m) & mk.frame.isin(fr), ["x", "y", "z"]] = np.nan
    before = mk.copy()
    out = io.fill_marker_gaps(mk, max_gap=3)
    pd.testing.assert_frame_equal(mk, before)
    pd.testing.assert_index_equal(out.index, mk.index)
    e = out[out.marker == "e"].sort_values("frame")
    seen = ~np.isin(np.arange(30), holes["e"])
    for k, c in enumerate("xyz"):
        np.testing.assert_allclose(e[c].to_numpy()[holes["e"]],
                                   np.interp(t[holes["e"]], t[seen], truth["e"][seen, k]),
                                   rtol=0, atol=1e-13)
    w = out[out.marker == "w"].sort_values("frame")
    assert w[["x", "y", "z"]].iloc[10:20].isna().all().all() and w["x"].isna().iloc[29]
    assert out["filled"].sum() == 2
    assert [(g["marker"], g["start"], g["stop"], g["filled"]) for g in out.attrs["gaps"]] == [
        ("e", 4, 5, True), ("w", 10, 19, False), ("w", 29, 29, False)]


# ------------------------------------------------ corrupted files never crash the caller
_FUZZ = r"""
import json, sys
import numpy as np
from orientreg import io

path, n, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
good = bytearray(open(path, "rb").read())
start = (good[0] - 1) * 512  # the parameter section
end = start + 512 * good[start + 2]
rng = np.random.default_rng(seed)
cases = []
ndims = good.index(b"DESCRIPTIONS") + len(b"DESCRIPTIONS") + 3  # a parameter's dimension count
crash = bytearray(good)
crash[ndims] = 148  # ezc3d crashes (segmentation fault) reading this in-process
cases.append(("ndims", crash))
for k in range(n):
    d = bytearray(good)
    kind = ("params", "params", "params", "anywhere", "truncate")[k % 5]
    if kind == "truncate":
        d = d[: int(rng.integers(512, len(d)))]
    else:
        lo, hi = (start, end) if kind == "params" else (2, len(d))
        for pos in rng.integers(lo, hi, size=int(rng.integers(1, 6))):
            d[pos] = int(rng.integers(0, 256))
    cases.append((kind, d))
out = []
for i, (kind, d) in enumerate(cases):
    p = f"{path}.{i}.c3d"
    open(p, "wb").write(bytes(d))
    try:
        mk = io.read_c3d(p)
        ok = list(mk.columns) == ["frame", "time", "marker", "x", "y", "z"]
        out.append([kind, "read" if ok else "bad frame", ""])
    except ValueError as exc:
        out.append([kind, "ValueError", str(exc)])
    except Exception as exc:
        out.append([kind, type(exc).__name__, str(exc)])
print(json.dumps(out))
"""


def test_corrupted_c3d_files_give_value_error_or_a_read_never_a_crash(tmp_path):
    """Random corruptions of a small valid file, read in a subprocess (a crash fails the test)."""
    import json
    import os
    import subprocess

    need_ezc3d()
    rng = np.random.default_rng(3)
    path = write_c3d(tmp_path / "good.c3d", rng.normal(size=(12, 3, 3)), ["a", "b", "c"], 50.0)
    root = str(Path(__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.run([sys.executable, "-c", _FUZZ, str(path), "9", "20"], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout)
    assert len(out) == 10
    assert {o[1] for o in out} <= {"read", "ValueError"}, out
    assert all(str(tmp_path) in o[2] for o in out if o[1] == "ValueError")
    kind, result, msg = out[0]
    assert kind == "ndims" and result == "ValueError" and "crashed" in msg


def test_c3d_path_types(tmp_path):
    need_ezc3d()
    path = write_c3d(tmp_path / "p.c3d", np.zeros((4, 1, 3)), ["a"], 10.0)
    want = io.read_c3d(str(path))
    for p in (path, os.fsencode(str(path))):  # os.PathLike and bytes are accepted
        got = io.read_c3d(p)
        pd.testing.assert_frame_equal(got, want)
        assert got.attrs["path"] == str(path)
    for bad in (3, None, 1.5, ["p.c3d"], True):
        with pytest.raises(ValueError, match="path must be a file name"):
            io.read_c3d(bad)
    with pytest.raises(ValueError, match="is a directory"):
        io.read_c3d(tmp_path)
    with pytest.raises(FileNotFoundError):
        io.read_c3d(tmp_path / "absent.c3d")


# ------------------------------------------------ short files: fewer whole frames than declared
def test_short_file_read_with_short_read(tmp_path):
    """The header states 40 frames; the data block holds 29 whole frames and ends there."""
    need_ezc3d()
    xyz = np.random.default_rng(8).normal(size=(40, 3, 3))
    path = write_c3d(tmp_path / "full.c3d", xyz, ["a", "b", "c"], rate=50.0)
    raw = path.read_bytes()
    start = (struct.unpack("<h", raw[16:18])[0] - 1) * 512  # header word 9: data block
    frame = 3 * 4 * 4  # 3 points x (x, y, z, residual) x float32
    short = tmp_path / "short.c3d"
    short.write_bytes(raw[:start + 29 * frame])
    with pytest.raises(ValueError, match=r"its header states 40 frames, but 29 could be read: "
                                         r"its data block holds 29 whole frames and ends there; "
                                         r'read them with short="read"'):
        io.read_c3d(short)
    with pytest.warns(UserWarning, match="header states 40 frames but its data block holds 29"):
        mk = io.read_c3d(short, short="read")
    assert mk.attrs["n_frames"] == 29 and mk.attrs["declared_frames"] == 40
    full = io.read_c3d(path, short="read")
    assert full.attrs["declared_frames"] == 40
    pd.testing.assert_frame_equal(mk, full[full["frame"] < 29].reset_index(drop=True))
    np.testing.assert_allclose(mk[["x", "y", "z"]].to_numpy(), xyz[:29].reshape(-1, 3),
                               rtol=1e-6, atol=1e-6)  # float32 in the file
    # a frame cut in the middle is refused either way
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(raw[:start + 29 * frame + 20])
    for how in ("raise", "read"):
        with pytest.raises(ValueError, match=r"header states 40 frames, but 29 could be read, "
                                             r"and frame 30 is cut after 20 of its 48 bytes"):
            io.read_c3d(cut, short=how)
    with pytest.raises(ValueError, match='short must be "raise" or "read"'):
        io.read_c3d(path, short="yes")


def test_short_file_decided_before_ezc3d_reads(tmp_path):
    """ezc3d reads as many frames as POINT:FRAMES states (1.5.16 crashes past the data):
    the header, POINT:FRAMES and the file's size are compared before it reads."""
    need_ezc3d()
    xyz = np.random.default_rng(9).normal(size=(40, 2, 3))
    path = write_c3d(tmp_path / "full.c3d", xyz, ["a", "b"], rate=50.0)
    raw = bytearray(path.read_bytes())
    at, kind, value = io._frames_parameter(path)
    assert (kind, value) == (2, 40)  # as ezc3d wrote it
    assert struct.unpack("<h", raw[at:at + 2])[0] == 40
    raw[at:at + 2] = struct.pack("<h", 29)  # the parameter disagrees with the header
    bad = tmp_path / "frames29.c3d"
    bad.write_bytes(raw)
    for how in ("raise", "read"):
        with pytest.raises(ValueError, match=r"frames29.c3d' is corrupt: its header states 40 "
                                             r"frames but its POINT:FRAMES parameter 29$"):
            io.read_c3d(bad, short=how)
    start = (struct.unpack("<h", raw[16:18])[0] - 1) * 512
    empty = tmp_path / "empty.c3d"  # a header and parameters, no frame
    empty.write_bytes(path.read_bytes()[:start])
    with pytest.raises(ValueError, match=r"holds 0 whole frames and ends there"):
        io.read_c3d(empty)
    with pytest.raises(ValueError, match=r"but 0 could be read: its data block holds no whole "
                                         r"frame$"):
        io.read_c3d(empty, short="read")
