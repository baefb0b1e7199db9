"""joint_orientation (a joint from a table of bodies) and cut_events (trials from events)."""

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

import orientreg as orr
from orientreg.cycles import cut_events
from orientreg.io import joint_orientation

Q = ["qx", "qy", "qz", "qw"]


def _bodies_table(n=40, names=("pelvis", "femur_r", "tibia_r"), seed=0, frame=True):
    rng = np.random.default_rng(seed)
    rows = []
    rots = {}
    for b in names:
        # smooth motion, random signs per frame (q and -q are one orientation)
        rv = np.cumsum(rng.normal(0, 0.1, (n, 3)), axis=0)
        q = Rotation.from_rotvec(rv).as_quat() * rng.choice([-1.0, 1.0], (n, 1))
        rots[b] = q
    for f in range(n):
        for b in names:
            rows.append((f, f / 100.0, b, *rots[b][f]))
    t = pd.DataFrame(rows, columns=["frame", "time", "segment", *Q])
    t["segment"] = pd.Categorical(t["segment"], categories=list(names))
    if not frame:
        t = t.drop(columns="frame").rename(columns={"segment": "body"})
    return t, rots


def test_joint_orientation_against_scipy_loop():
    table, rots = _bodies_table()
    # drop frames 10-12 of the femur and 30 of the pelvis (untracked: no row)
    drop = ((table["segment"] == "femur_r") & table["frame"].between(10, 12)) | (
        (table["segment"] == "pelvis") & (table["frame"] == 30))
    table = table[~drop].reset_index(drop=True)
    before = table.copy()
    j = joint_orientation(table, "pelvis", "femur_r")
    pd.testing.assert_frame_equal(table, before)  # input untouched
    assert list(j.columns) == ["frame", "time", *Q]
    assert j["frame"].tolist() == list(range(40))
    gap = np.zeros(40, bool)
    gap[[10, 11, 12, 30]] = True
    q = j[Q].to_numpy()
    assert np.isnan(q[gap]).all() and np.isfinite(q[~gap]).all()
    prev = None
    for f in range(40):  # a plain loop with scipy
        if gap[f]:
            continue
        want = (Rotation.from_quat(rots["pelvis"][f]).inv()
                * Rotation.from_quat(rots["femur_r"][f])).as_quat()
        got = q[f]
        s = np.sign(np.dot(got, want))
        np.testing.assert_allclose(got, s * want, atol=1e-14)
        np.testing.assert_allclose(np.linalg.norm(got), 1.0, atol=1e-14)
        if prev is not None:  # continuous across the gaps too
            assert np.dot(prev, got) >= 0
        prev = got
    assert j.attrs["gaps"] == [
        {"start": 0.10, "stop": 0.12, "length": 3, "interior": True},
        {"start": 0.30, "stop": 0.30, "length": 1, "interior": True},
    ]
    assert (j.attrs["parent"], j.attrs["child"]) == ("pelvis", "femur_r")


def test_joint_orientation_without_frames_nan_rows_and_body_column():
    table, rots = _bodies_table(n=12, frame=False)
    table.loc[(table["body"] == "tibia_r") & (table["time"] == 0.05), Q] = np.nan
    j = joint_orientation(table, "femur_r", "tibia_r")
    assert list(j.columns) == ["time", *Q]
    np.testing.assert_array_equal(j["time"].to_numpy(), np.arange(12) / 100.0)
    assert np.isnan(j.loc[5, Q].to_numpy(float)).all()
    want = (Rotation.from_quat(rots["femur_r"][7]).inv()
            * Rotation.from_quat(rots["tibia_r"][7]))
    got = Rotation.from_quat(j.loc[7, Q].to_numpy(float))
    assert (got.inv() * want).magnitude() < 1e-14
    # a time only one body has, on the shared clock, is a gap of the other
    short = table[~((table["body"] == "femur_r") & (table["time"] == 0.08))]
    j2 = joint_orientation(short, "femur_r", "tibia_r")
    assert len(j2) == 12 and np.isnan(j2.loc[8, Q].to_numpy(float)).all()


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_joint_orientation_composes(seed):
    # (pelvis -> femur) * (femur -> tibia) == (pelvis -> tibia)
    table, _ = _bodies_table(n=5, seed=seed)
    a = joint_orientation(table, "pelvis", "femur_r")[Q].to_numpy()
    b = joint_orientation(table, "femur_r", "tibia_r")[Q].to_numpy()
    c = joint_orientation(table, "pelvis", "tibia_r")[Q].to_numpy()
    assert np.all(orr.quaternion.angle(orr.quaternion.qmul(a, b), c) < 1e-12)


def test_joint_orientation_bad_input():
    table, _ = _bodies_table(n=6)
    with pytest.raises(ValueError, match=r"no body 'knee' in column 'segment'; the bodies are "
                                         r"\['pelvis', 'femur_r', 'tibia_r'\]"):
        joint_orientation(table, "pelvis", "knee")
    with pytest.raises(ValueError, match="same body 'pelvis'"):
        joint_orientation(table, "pelvis", "pelvis")
    twice = pd.concat([table, table.iloc[[3]]], ignore_index=True)
    with pytest.raises(ValueError, match=r"body 'pelvis' appears twice at frame 1 \(rows 3 and 18\)"):
        joint_orientation(twice, "pelvis", "femur_r")
    shifted = table.copy()
    shifted.loc[shifted["segment"] == "femur_r", "time"] += 0.001
    with pytest.raises(ValueError, match="frame 0 has time 0.0 for 'pelvis' but 0.001 for "
                                         "'femur_r': the two bodies' times differ"):
        joint_orientation(shifted, "pelvis", "femur_r")
    with pytest.raises(ValueError, match="not on one clock"):
        joint_orientation(shifted.drop(columns="frame"), "pelvis", "femur_r", body="segment")
    with pytest.raises(ValueError, match="neither a 'body' nor a 'segment'"):
        joint_orientation(table.rename(columns={"segment": "imu"}), "pelvis", "femur_r")
    with pytest.raises(ValueError, match=r"no column \['qw'\]"):
        joint_orientation(table.drop(columns="qw"), "pelvis", "femur_r")
    zero = table.copy()
    zero.loc[4, Q] = 0.0
    with pytest.raises(ValueError, match="body 'femur_r' has a zero-norm quaternion at times"):
        joint_orientation(zero, "pelvis", "femur_r")


def _recording(n=101, rate=50.0):
    t = np.arange(n) / rate
    q = Rotation.from_rotvec(np.outer(0.8 * np.sin(2 * np.pi * t), [1.0, 0, 0])).as_quat()
    rec = pd.DataFrame(q, columns=Q)
    rec.insert(0, "time", t)
    rec.insert(0, "frame", np.arange(n))
    return rec


def test_cut_events_against_loop():
    rec = _recording()
    events = pd.DataFrame({"trial": ["a", "b", "c"], "start": [1.0, 0.1, 0.5],
                           "end": [1.9, 0.5, 0.98], "speed": ["slow", "fast", "fast"]})
    before = (rec.copy(), events.copy())
    frame, trials = cut_events(rec, events)
    pd.testing.assert_frame_equal(rec, before[0])
    pd.testing.assert_frame_equal(events, before[1])
    parts = []
    for _, ev in events.iterrows():  # a plain loop
        keep = rec[(rec["time"] >= ev["start"]) & (rec["time"] <= ev["end"])]
        parts.append(keep.assign(trial=ev["trial"]))
    want = pd.concat(parts, ignore_index=True)[["trial", "frame", "time", *Q]]
    pd.testing.assert_frame_equal(frame, want)
    assert trials.index.tolist() == ["a", "b", "c"]
    assert trials["speed"].tolist() == ["slow", "fast", "fast"]
    assert trials["n_frames"].tolist() == [46, 21, 25]
    assert trials["start_frame"].tolist() == [50, 5, 25]
    assert trials["end_frame"].tolist() == [95, 25, 49]
    ts = orr.TrajectorySet.from_frame(frame, trials=trials)
    assert ts.n_frames.tolist() == [46, 21, 25]
    # b and c share frame 25: allowed


def test_cut_events_status_and_default_ids():
    rec = _recording().assign(status="observed")
    rec.loc[12, "status"] = "filled"
    frame, trials = cut_events(rec.drop(columns="frame"), pd.DataFrame({"start": [0.2],
                                                                        "end": [0.4]}))
    assert trials.index.tolist() == [1] and trials["n_filled"].tolist() == [1]
    assert "start_frame" not in trials and frame["trial"].tolist() == [1] * 11


def test_cut_events_bad_input():
    rec = _recording()
    ev = pd.DataFrame({"trial": ["a", "b"], "start": [0.1, 1.0], "end": [0.5, 1.5]})

    def bad(events, match, recording=rec):
        with pytest.raises(ValueError, match=match):
            cut_events(recording, events)

    bad(ev.assign(start=[0.1, 1.6]), r"events row 1 \(trial 'b'\): end 1.5 s is not after "
                                     "start 1.6 s")
    bad(ev.assign(start=[-0.1, 1.0]), r"events row 0 \(trial 'a'\): start -0.1 s is before "
                                      "the recording's first time 0 s")
    bad(ev.assign(end=[0.5, 2.5]), r"events row 1 \(trial 'b'\): end 2.5 s is after the "
                                   "recording's last time 2 s")
    bad(ev.assign(start=[0.1, 0.4]), r"events row 1 \(trial 'b'\) overlaps events row 0 "
                                     r"\(trial 'a'\)")
    bad(ev.assign(start=["0.1", "soon"]), "events row 1, column 'start': 'soon' is not a "
                                          "finite number")
    bad(ev.assign(trial=["a", "a"]), "events row 1: trial id 'a' is repeated")
    bad(ev.assign(end=[0.12, 1.5]), r"events row 0 \(trial 'a'\): 2 frames between")
    bad(ev.drop(columns="end"), r"events has no column \['end'\]")
    gappy = rec.copy()
    gappy.loc[60, Q] = np.nan
    bad(ev, r"events row 1 \(trial 'b'\): the event spans a gap \(missing orientations at "
            r"frames \[60\]\)", gappy)
    jumpy = rec.drop(index=[70, 71])
    bad(ev, r"trial 'b'\): the event spans a gap \(missing orientations at frames \[72\]\)",
        jumpy)
    # a gap outside every event is no problem
    frame, _ = cut_events(gappy, ev.iloc[[0]])
    assert len(frame) == 21


def test_joint_orientation_from_the_readers_tables(tmp_path):
    # a ROTATION group's table (column segment, untracked frames have no row) ...
    _, rots = _bodies_table(n=8, names=("thigh", "shank"))
    thigh, shank = Rotation.from_quat(rots["thigh"]), Rotation.from_quat(rots["shank"])
    m = np.zeros((4, 4, 2, 8))
    m[3, 3] = 1
    m[:3, :3, 0] = thigh.as_matrix().transpose(1, 2, 0)
    m[:3, :3, 1] = shank.as_matrix().transpose(1, 2, 0)
    m[:, :, 1, 5] = np.nan
    rot = orr.io.rotation_frame(m, ["thigh", "shank"], point_rate=100.0)
    j = joint_orientation(rot, "thigh", "shank")
    want = (thigh.inv() * shank).as_quat()
    ok = np.arange(8) != 5
    assert np.isnan(j[Q].to_numpy()[5]).all()
    assert np.max(orr.quaternion.angle(j[Q].to_numpy()[ok], want[ok])) < 1e-12
    # ... and read_sto's (column body), through a file
    table = pd.DataFrame({"time": np.repeat(np.arange(8) / 100.0, 2),
                          "body": ["thigh_imu", "shank_imu"] * 8})
    table[Q] = np.stack([thigh.as_quat(), shank.as_quat()], axis=1).reshape(-1, 4)
    sto = orr.io.read_sto(orr.io.write_sto(tmp_path / "legs.sto", table))
    j2 = joint_orientation(sto, "thigh_imu", "shank_imu")
    assert np.max(orr.quaternion.angle(j2[Q].to_numpy(), want)) < 1e-12
