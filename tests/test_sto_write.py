"""write_sto: several bodies, trials of unequal length, _imu labels, text read_sto reads back.

Oracles: read_sto (the round trip), a plain loop building each file's expected table,
OpenSim's own STOFileAdapter (optional: ``pip install opensim``; skipped without it)
and scipy's rotation matrices.
"""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from orientreg import io
from orientreg.cycles import cut_events

Q = ["qx", "qy", "qz", "qw"]


def _table(lengths=(5, 8), bodies=("pelvis", "femur_r", "tibia_r"), seed=0):
    rng = np.random.default_rng(seed)
    parts = []
    for k, n in enumerate(lengths):
        for b in bodies:
            q = Rotation.random(n, random_state=rng).as_quat()
            parts.append(pd.DataFrame(q, columns=Q).assign(
                trial=f"t{k + 1}", body=b, time=np.arange(n) / 100.0))
    return pd.concat(parts, ignore_index=True)


def test_one_file_per_trial_unequal_lengths_round_trip(tmp_path):
    table = _table()
    before = table.copy()
    paths = io.write_sto(tmp_path / "swing_{trial}.sto", table, imu_suffix=True)
    pd.testing.assert_frame_equal(table, before)
    assert [Path(p).name for p in paths] == ["swing_t1.sto", "swing_t2.sto"]
    for p, (tid, n) in zip(paths, [("t1", 5), ("t2", 8)]):
        got = io.read_sto(p)
        assert got.attrs["bodies"] == ["pelvis_imu", "femur_r_imu", "tibia_r_imu"]
        assert got.attrs["rate"] == 100.0
        rows = []
        for i in range(n):  # a plain loop: frame-major, bodies in order
            for b in ("pelvis", "femur_r", "tibia_r"):
                r = table[(table.trial == tid) & (table.body == b)].iloc[i]
                rows.append([r["time"], f"{b}_imu", *r[Q]])
        want = pd.DataFrame(rows, columns=["time", "body", *Q])
        pd.testing.assert_frame_equal(got.assign(body=got["body"].astype(str)), want)
    # one chosen trial
    one = io.read_sto(io.write_sto(tmp_path / "only.sto", table, trial="t2"))
    assert one.attrs["bodies"] == ["pelvis", "femur_r", "tibia_r"] and len(one) == 24


def test_a_joint_cut_into_trials(tmp_path):
    t = np.arange(101) / 50.0
    rec = pd.DataFrame(Rotation.from_rotvec(np.outer(np.sin(t), [0.8, 0, 0])).as_quat(),
                       columns=Q).assign(time=t)
    frame, trials = cut_events(rec, pd.DataFrame({"start": [0.1, 1.0], "end": [0.9, 1.9]}))
    paths = io.write_sto(tmp_path / "hip_{trial}.sto", frame, label="hip_flexion")
    back = [io.read_sto(p) for p in paths]
    assert [len(b) for b in back] == trials["n_frames"].tolist() == [41, 46]
    for b, (_, part) in zip(back, frame.groupby("trial")):
        np.testing.assert_array_equal(b[Q].to_numpy(), part[Q].to_numpy())
        np.testing.assert_array_equal(b["time"].to_numpy(), part["time"].to_numpy())
        assert b.attrs["bodies"] == ["hip_flexion"]


_OPENSIM_READ = r"""
import json, sys
import opensim as osim
ts = osim.TimeSeriesTableQuaternion(sys.argv[1])
out = {"labels": list(ts.getColumnLabels()), "time": list(ts.getIndependentColumn()),
       "wxyz": [], "matrix": []}
for i in range(ts.getNumRows()):
    row = ts.getRowAtIndex(i)
    for c in range(ts.getNumColumns()):
        q = row.getElt(0, c)
        rot = osim.Rotation(q)  # kept alive: asMat33 is a view into it
        mat = rot.asMat33()
        out["wxyz"].append([q.get(k) for k in range(4)])
        out["matrix"].append([[mat.get(r, k) for k in range(3)] for r in range(3)])
print(json.dumps(out))
"""


def test_opensim_reads_the_scalar_first(tmp_path, opensim_run):
    table = _table(lengths=(6,), seed=3)
    path = io.write_sto(tmp_path / "imu.sto", table, imu_suffix=True)
    got = opensim_run(_OPENSIM_READ, path)
    assert got["labels"] == ["pelvis_imu", "femur_r_imu", "tibia_r_imu"]
    np.testing.assert_array_equal(got["time"], np.arange(6) / 100.0)
    k = 0
    for i in range(6):
        for b in ("pelvis", "femur_r", "tibia_r"):
            want = table[table.body == b][Q].to_numpy()[i]  # x, y, z, w
            np.testing.assert_allclose(got["wxyz"][k], want[[3, 0, 1, 2]], rtol=0, atol=1e-15)
            np.testing.assert_allclose(got["matrix"][k], Rotation.from_quat(want).as_matrix(),
                                       atol=1e-14)
            k += 1


@pytest.mark.parametrize("bad", ["\r", "\x0b", "\x0c", "\x1c", "\x85", "\u2028", "\u2029", "\n"])
def test_line_breaks_refused_in_labels_and_header(tmp_path, bad):
    table = _table(lengths=(3,), bodies=("a",)).drop(columns="trial")
    with pytest.raises(ValueError, match="body label .* read_sto could not read it back"):
        io.write_sto(tmp_path / "x.sto", table.assign(body=f"a{bad}b"))
    with pytest.raises(ValueError, match=r"header item 'note'=.* line break"):
        io.write_sto(tmp_path / "x.sto", table, header={"note": f"one{bad}two"})
    with pytest.raises(ValueError, match="header item"):
        io.write_sto(tmp_path / "x.sto", table, header={f"k{bad}ey": "v"})


_TEXT = st.text(st.characters(blacklist_categories=("Cs",)), min_size=0, max_size=6)


@settings(max_examples=30, deadline=None)
@given(label=_TEXT, value=_TEXT)
def test_whatever_is_written_reads_back(tmp_path_factory, label, value):
    """Either write_sto refuses a label or header value, or read_sto reads it back unchanged."""
    path = tmp_path_factory.mktemp("sto") / "h.sto"
    table = pd.DataFrame({"time": [0.0, 0.5], "body": "b" + label + "b",
                          "qx": 0.0, "qy": 0.0, "qz": 0.0, "qw": 1.0})
    try:
        io.write_sto(path, table, header={"note": value})
    except ValueError:
        return
    back = io.read_sto(path)
    assert back.attrs["bodies"] == ["b" + label + "b"]
    assert back.attrs["header"]["note"] == value


def test_bad_input(tmp_path):
    table = _table()
    with pytest.raises(ValueError, match="has 2 trials: give trial= to write one, or a path "
                                         "holding '{trial}'"):
        io.write_sto(tmp_path / "x.sto", table)
    with pytest.raises(ValueError, match=r"no trial 't9'; the trials are \['t1', 't2'\]"):
        io.write_sto(tmp_path / "x.sto", table, trial="t9")
    gap = table.copy()
    gap.loc[7, "qw"] = np.nan
    with pytest.raises(ValueError, match=r"row 7 \(trial 't1', body 'femur_r'\) has a NaN"):
        io.write_sto(tmp_path / "{trial}.sto", gap)
    short = table.drop(index=[20])
    with pytest.raises(ValueError, match="body 'femur_r' of trial 't2' has 8 frames, body "
                                         "'pelvis' 7"):
        io.write_sto(tmp_path / "{trial}.sto", short)
    with pytest.raises(ValueError, match="leading or trailing spaces"):
        io.write_sto(tmp_path / "x.sto", table, trial="t1", header={"note": " padded"})
    with pytest.raises(ValueError, match="'=' in the key"):
        io.write_sto(tmp_path / "x.sto", table, trial="t1", header={"a=b": "c"})
    with pytest.raises(ValueError, match="the table has no rows: nothing to write"):
        io.write_sto(tmp_path / "x.sto", table.iloc[:0])
