"""read_trc against OpenSim's TRCFileAdapter (optional) and a plain parse in the test."""

import numpy as np
import pandas as pd
import pytest

from orientreg import io

HEAD = ("PathFileType\t4\t(X/Y/Z)\tt.trc\n"
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
        "\tOrigNumFrames\n"
        "100.00\t100.00\t4\t3\tmm\t100.00\t1\t4\n"
        "Frame#\tTime\tRASI\t\t\tLASI\t\t\tRKNE\t\t\n"
        "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\tX3\tY3\tZ3\n\n")
ROWS = ["1\t0.00\t1\t2\t3\t4\t5\t6\t7\t8\t9",
        "2\t0.01\t1.5\t2.5\t3.5\t\t\t\t7.5\t8.5\t9.5",   # LASI not seen
        "3\t0.02\t1.25\t2\t3\tNaN\tNaN\tNaN\t7\t8\t9",   # LASI NaN
        "4\t0.03\t-1e3\t2E-1\t3"]                        # LASI, RKNE cells left off


def _write(tmp_path, text, name="m.trc"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_against_a_plain_parse(tmp_path):
    mk = io.read_trc(_write(tmp_path, HEAD + "\n".join(ROWS) + "\n"))
    rows = []
    for f, line in enumerate(ROWS):  # a plain loop over the lines
        cells = line.split("\t") + [""] * 11
        for m, name in enumerate(["RASI", "LASI", "RKNE"]):
            xyz = [float(c) if c.strip() else np.nan for c in cells[2 + 3 * m:5 + 3 * m]]
            rows.append([f, float(cells[1]), name, *xyz])
    want = pd.DataFrame(rows, columns=["frame", "time", "marker", "x", "y", "z"])
    pd.testing.assert_frame_equal(mk.assign(marker=mk["marker"].astype(str)), want)
    assert mk.attrs["rate"] == 100.0 and mk.attrs["units"] == "mm"
    assert mk.attrs["n_frames"] == 4 and mk.attrs["first_frame"] == 1
    assert mk.attrs["labels"] == ["RASI", "LASI", "RKNE"]
    assert mk.attrs["header"]["OrigDataStartFrame"] == "1"
    # the same layout as read_c3d: marker_array and the gap filling take it
    pos, frames = io.marker_array(mk)
    assert pos.shape == (4, 3, 3) and frames.tolist() == [0, 1, 2, 3]
    filled = io.fill_marker_gaps(mk, max_gap=5)
    assert [(g["marker"], g["start"], g["stop"]) for g in filled.attrs["gaps"]] == [
        ("LASI", 1, 3), ("RKNE", 3, 3)]


_OPENSIM_WRITE = r"""
import json, sys
import opensim as osim
X = json.load(open(sys.argv[1]))
table = osim.TimeSeriesTableVec3()
labels = osim.StdVectorString()
for m in ("RASI", "LASI", "RKNE"):
    labels.append(m)
table.setColumnLabels(labels)
for i, frame in enumerate(X):
    row = osim.RowVectorVec3(3)
    for j, v in enumerate(frame):
        row[j] = osim.Vec3(*map(float, v))
    table.appendRow(i / 50.0, row)
table.addTableMetaDataString("DataRate", "50")
table.addTableMetaDataString("Units", "mm")
osim.TRCFileAdapter.write(table, sys.argv[2])
print(json.dumps("ok"))
"""

_OPENSIM_READ = r"""
import json, sys
import opensim as osim
t = osim.TimeSeriesTableVec3(sys.argv[1])
rows = []
for i in range(t.getNumRows()):
    row = t.getRowAtIndex(i)
    rows.append([[row.getElt(0, j).get(k) for k in range(3)] for j in range(t.getNumColumns())])
print(json.dumps(rows))
"""


def test_against_opensim(tmp_path, opensim_run):
    import json

    rng = np.random.default_rng(0)
    X = rng.normal(size=(6, 3, 3)) * 100
    X[2, 1] = np.nan
    (tmp_path / "x.json").write_text(json.dumps(X.tolist()))
    path = tmp_path / "opensim.trc"
    opensim_run(_OPENSIM_WRITE, tmp_path / "x.json", path)  # OpenSim writes the file
    mk = io.read_trc(path)
    np.testing.assert_allclose(mk[["x", "y", "z"]].to_numpy(), X.reshape(-1, 3), rtol=1e-14)
    np.testing.assert_allclose(mk["time"].unique(), np.arange(6) / 50.0, rtol=0, atol=1e-15)
    assert mk.attrs["rate"] == 50.0 and mk.attrs["units"] == "mm"
    # and OpenSim reads our test file as we do
    ours = (HEAD + "\n".join(ROWS[:3]).replace("NaN", "") + "\n").replace("\t4\t3\tmm",
                                                                        "\t3\t3\tmm")
    p = _write(tmp_path, ours, "ours.trc")
    theirs = np.array(opensim_run(_OPENSIM_READ, p), dtype=float).reshape(-1, 3)
    got = io.read_trc(p)[["x", "y", "z"]].to_numpy()
    np.testing.assert_array_equal(np.isnan(got), np.isnan(theirs))
    np.testing.assert_allclose(got[~np.isnan(got)], theirs[~np.isnan(got)], rtol=1e-15)


def _edited(part, old, new, count=-1):
    """HEAD and ROWS as a file, with ``old`` replaced by ``new`` in ``part`` ("head" or "rows")."""
    def edit(head, rows):
        body = "\n".join(rows)
        if part == "head":
            head = head.replace(old, new, count)
        else:
            body = body.replace(old, new, count)
        return head + body + "\n"
    return edit


@pytest.mark.parametrize("edit, match", [
    (lambda h, r: h + "\n".join(r[:3]) + "\n", "is truncated: NumFrames = 4, but 3 frame lines"),
    (lambda h, r: h + "\n".join(r + ["5\t0.04\t1\t2\t3"]) + "\n", "line 11: more frame lines"),
    (_edited("rows", "2.5", "two"), "line 8: marker 'RASI', Y: 'two' is not a number"),
    (_edited("rows", "\t7.5\t", "\tx\t"), "line 8: marker 'RKNE', X: 'x' is not a number"),
    (_edited("head", "\t4\t3\tmm", "\t4\t2\tmm"), "line 4: 3 marker names, but NumMarkers = 2"),
    (_edited("head", "DataRate\t", "Rate\t"), "line 2: no DataRate field"),
    (_edited("rows", "0.02", "0.005"), "line 9: time 0.005 does not increase"),
    (_edited("rows", "7\t8\t9\n", "7\t8\t9\t10\n", 1),
     "line 7: 12 cells, but Frame#, Time and 3 markers make 11"),
    (_edited("head", "PathFileType", "Path"), "line 1: a TRC file starts with 'PathFileType'"),
    (_edited("head", "LASI", "RASI"), "line 4: marker 'RASI' is named twice"),
    (_edited("head", "100.00\t100.00\t4", "fast\t100.00\t4"),
     "line 3: DataRate = 'fast' is not a number"),
    (_edited("rows", "3\t0.02", "3\t"), "line 9: column 'Time' is empty"),
])
def test_bad_files_name_the_line_and_marker(tmp_path, edit, match):
    with pytest.raises(ValueError, match=match):
        io.read_trc(_write(tmp_path, edit(HEAD, list(ROWS))))


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such TRC file"):
        io.read_trc(tmp_path / "none.trc")
