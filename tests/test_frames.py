"""Tests for orientreg.frames: arm and cluster frames, relative orientation, trimming."""

import numpy as np
import pandas as pd
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from orientreg import frames
from orientreg.trajectory import TrajectorySet

coords = arrays(float, (3, 3), elements=st.floats(-10, 10, allow_nan=False))


def unit(v):
    return v / np.linalg.norm(v)


@settings(max_examples=50, deadline=None)
@given(coords, st.integers(0, 2**30))
def test_cluster_frame_construction_and_equivariance(m, seed):
    m1, m2, m3 = m
    assume(np.linalg.norm(m2 - m1) > 1e-3)
    assume(np.linalg.norm(np.cross(unit(m2 - m1), m3 - m1)) > 1e-3)
    R = frames.cluster_frame(m1, m2, m3)
    ex = unit(m2 - m1)
    ez = unit(np.cross(ex, m3 - m1))
    np.testing.assert_allclose(R, np.column_stack([ex, np.cross(ez, ex), ez]), atol=1e-12)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(R), 1.0)
    # rigid motion of the cluster rotates the frame: frame(Q m + t) = Q frame(m)
    Q = Rotation.random(random_state=seed)
    t = np.array([1.0, -2.0, 0.5])
    R2 = frames.cluster_frame(Q.apply(m1) + t, Q.apply(m2) + t, Q.apply(m3) + t)
    np.testing.assert_allclose(R2, Q.as_matrix() @ R, atol=1e-9)


def test_cluster_frame_degenerate():
    with pytest.raises(ValueError, match="coincident markers m1 and m2 at index 1"):
        frames.cluster_frame([[0, 0, 0], [1, 1, 1.0]], [[1, 0, 0], [1, 1, 1.0]], [0, 1, 0])
    with pytest.raises(ValueError, match="collinear"):
        frames.cluster_frame([0, 0, 0], [1, 0, 0], [3.0, 0, 0])
    with pytest.raises(ValueError, match=r"collinear.* at index \(0, 0\) \(and 3 more frames\)$"):
        frames.cluster_frame(np.zeros((2, 2, 3)), np.ones((2, 2, 3)), np.ones((2, 2, 3)))
    with pytest.raises(ValueError, match="NaN"):
        frames.cluster_frame([0, 0, np.nan], [1, 0, 0], [0.0, 1, 0])


def test_arm_frame_is_the_contract_construction():
    rng = np.random.default_rng(0)
    S, E, W = rng.normal(size=(3, 20, 3))
    R = frames.arm_frame(S, E, W)
    for k in range(20):  # the contract, written out
        x = unit(W[k] - E[k])
        z = unit(np.cross(x, S[k] - E[k]))
        np.testing.assert_allclose(R[k], np.stack([x, np.cross(z, x), z], axis=-1), atol=1e-12)
    np.testing.assert_array_equal(R, frames.cluster_frame(E, W, S))


def test_arm_frame_degenerate_names_trial_and_frame():
    S = np.array([[0.0, 0.3, 0]] * 6)
    E = np.zeros((6, 3))
    W = np.array([[0.25, 0.0, 0]] * 6)
    S[4] = -0.5 * W[4]  # shoulder on the forearm line: a straight arm
    with pytest.raises(ValueError, match="collinear.*trial 'b', frame 1"):
        frames.arm_frame(S, E, W, offsets=[0, 3, 6], ids=["a", "b"])
    W[0] = E[0]
    with pytest.raises(ValueError, match="coincident markers elbow and wrist at trial 'a', frame 0"):
        frames.arm_frame(S, E, W, offsets=[0, 3, 6], ids=["a", "b"])


def test_relative_orientation_matches_scipy():
    P = Rotation.random(10, random_state=1)
    C = Rotation.random(10, random_state=2)
    q = frames.relative_orientation(P.as_matrix(), C.as_matrix())
    expected = (P.inv() * C).as_quat()
    np.testing.assert_allclose(np.abs(np.sum(q * expected, axis=1)), 1.0, atol=1e-12)


def test_hand_in_arm_recovers_relative_rotation():
    rng = np.random.default_rng(3)
    S, E, W = rng.normal(size=(3, 8, 3))
    rel = Rotation.random(8, random_state=4)
    hand = Rotation.from_matrix(frames.arm_frame(S, E, W)) * rel
    for h in (hand.as_matrix(), hand.as_quat()):
        q = frames.hand_in_arm(S, E, W, h)
        np.testing.assert_allclose(np.abs(np.sum(q * rel.as_quat(), axis=1)), 1.0, atol=1e-12)


def trim_loop(w, off, thr):
    """The contract's trimming rule, trial by trial."""
    keep = np.zeros(len(w), bool)
    for k in range(len(off) - 1):
        seg = w[off[k]:off[k + 1]]
        D = np.linalg.norm(seg[-1] - seg[0])
        d0 = np.linalg.norm(seg - seg[0], axis=1)
        d1 = np.linalg.norm(seg - seg[-1], axis=1)
        start = int(np.argmax(d0 > thr * D)) - 1
        end = start + int(np.argmax(d1[start:] <= thr * D))
        keep[off[k] + start:off[k] + end + 1] = True
    return keep


@pytest.mark.parametrize("thr", [0.02, 0.05, 0.2])
def test_trim_reach_matches_loop(thr):
    rng = np.random.default_rng(5)
    lengths = [30, 45, 12]
    parts = []
    for n in lengths:
        s = np.clip(np.linspace(-0.3, 1.3, n), 0, 1)
        s = 3 * s**2 - 2 * s**3
        parts.append(np.outer(s, rng.normal(size=3)) + rng.normal(size=3) + rng.normal(size=(n, 3)) * 1e-3)
    w = np.concatenate(parts)
    off = np.concatenate([[0], np.cumsum(lengths)])
    keep, new_off = frames.trim_reach(w, off, threshold=thr)
    np.testing.assert_array_equal(keep, trim_loop(w, off, thr))
    np.testing.assert_array_equal(np.diff(new_off),
                                  np.add.reduceat(keep.astype(int), off[:-1]))


def test_trim_reach_bad_input():
    w = np.zeros((4, 3))
    with pytest.raises(ValueError, match="trial 'x'.*ends where it started"):
        frames.trim_reach(w, [0, 4], ids=["x"])
    with pytest.raises(ValueError, match="threshold"):
        frames.trim_reach(np.eye(3), [0, 3], threshold=0.7)


def marker_table(seed=0, n_trials=3):
    """Markers of reaches whose hand-in-arm orientations are known."""
    rng = np.random.default_rng(seed)
    rows, truth = [], []
    for k in range(n_trials):
        n = 30 + 5 * k
        s = np.clip(np.linspace(-0.2, 1.2, n), 0, 1)
        s = 3 * s**2 - 2 * s**3
        S = np.array([0.0, 0.35, 0.0]) + 0.01 * rng.normal(size=3)
        E = np.outer(s, [0.05, 0.0, 0.02])
        W = np.column_stack([0.25 + 0.1 * s, 0.05 * s, 0.1 * s])
        rel = Rotation.from_rotvec(np.outer(s, rng.normal(size=3)))
        hand = Rotation.from_matrix(frames.arm_frame(S, E, W)) * rel
        df = pd.DataFrame({"trial": f"t{k}", "time": np.arange(n) / 25.0})
        for name, P in (("shoulder", np.broadcast_to(S, (n, 3))), ("elbow", E), ("wrist", W)):
            for j, ax in enumerate("xyz"):
                df[f"{name}_{ax}"] = P[:, j]
        for j, c in enumerate(["hand_qx", "hand_qy", "hand_qz", "hand_qw"]):
            df[c] = hand.as_quat()[:, j]
        df["subject"] = k % 2
        rows.append(df)
        truth.append(rel.as_quat())
    return pd.concat(rows, ignore_index=True), truth


def test_from_markers_recovers_orientation_and_trims():
    m, truth = marker_table()
    shuffled = m.sample(frac=1.0, random_state=0)
    ts = TrajectorySet.from_markers(shuffled, trim=None)
    assert list(ts.trials.columns) == ["subject"]
    for k in range(3):
        q = ts.quat[ts.offsets[k]:ts.offsets[k + 1]]
        np.testing.assert_allclose(np.abs(np.sum(q * truth[k], axis=1)), 1.0, atol=1e-12)
    tt = TrajectorySet.from_markers(m, trim=0.05)
    w = m[["wrist_x", "wrist_y", "wrist_z"]].to_numpy()
    keep, off = frames.trim_reach(w, ts.offsets, 0.05)
    np.testing.assert_array_equal(tt.offsets, off)
    np.testing.assert_allclose(tt.quat, ts.quat[keep], atol=1e-15)
    assert np.all(tt.n_frames < ts.n_frames)


def test_from_markers_bad_input():
    m, _ = marker_table()
    with pytest.raises(ValueError, match=r"missing columns \['elbow_y'\]"):
        TrajectorySet.from_markers(m.drop(columns="elbow_y"))
    bad = m.copy()
    bad.loc[40, "wrist_z"] = np.nan
    with pytest.raises(ValueError, match=r"wrist_x.*NaN.*'t1'"):
        TrajectorySet.from_markers(bad)
    straight = m.copy()
    row = straight.index[straight.trial == "t2"][3]
    for ax in "xyz":  # shoulder on the elbow-wrist line
        straight.loc[row, f"shoulder_{ax}"] = 2 * straight.loc[row, f"elbow_{ax}"] - straight.loc[row, f"wrist_{ax}"]
    with pytest.raises(ValueError, match="collinear.*trial 't2', frame 3"):
        TrajectorySet.from_markers(straight, trim=None)


def test_from_markers_hand_as_matrix_columns():
    m, truth = marker_table(seed=2, n_trials=2)
    Rh = Rotation.from_quat(m[["hand_qx", "hand_qy", "hand_qz", "hand_qw"]].to_numpy()).as_matrix()
    cols = [f"h{i}{j}" for i in range(3) for j in range(3)]
    mm = m.drop(columns=["hand_qx", "hand_qy", "hand_qz", "hand_qw"])
    mm[cols] = Rh.reshape(-1, 9)
    a = TrajectorySet.from_markers(m, trim=None)
    b = TrajectorySet.from_markers(mm, hand=cols, trim=None)
    np.testing.assert_allclose(np.abs(np.sum(a.quat * b.quat, axis=1)), 1.0, atol=1e-12)
    pd.testing.assert_frame_equal(a.trials, b.trials)


def test_hand_in_arm_rejects_non_rotations_naming_trial_and_frame():
    rng = np.random.default_rng(8)
    S, E, W = rng.normal(size=(3, 6, 3))
    good = Rotation.random(6, random_state=9).as_matrix()
    for k, bad in enumerate([np.zeros((3, 3)), np.diag([-1.0, 1, 1]), np.diag([1.5, 1, 1])]):
        H = good.copy()
        H[4] = bad
        with pytest.raises(ValueError, match=r"hand is not a rotation matrix.*trial 'b', frame 1"):
            frames.hand_in_arm(S, E, W, H, offsets=[0, 3, 6], ids=np.array(["a", "b"]))
    # slightly off matrices (rounded to 1e-8, as in a CSV) are accepted
    q = frames.hand_in_arm(S, E, W, np.round(good, 8))
    expected = (Rotation.from_matrix(frames.arm_frame(S, E, W)).inv() * Rotation.from_matrix(good)).as_quat()
    np.testing.assert_allclose(np.abs(np.sum(q * expected, axis=1)), 1.0, atol=1e-12)
    Q = Rotation.random(6, random_state=10).as_quat()
    Q[2] = 0.0
    with pytest.raises(ValueError, match="zero-norm hand quaternion at trial 'a', frame 2"):
        frames.hand_in_arm(S, E, W, Q, offsets=[0, 3, 6], ids=["a", "b"])
    Q[2] = np.nan
    with pytest.raises(ValueError, match="NaN or infinite at trial 'a', frame 2"):
        frames.hand_in_arm(S, E, W, Q, offsets=[0, 3, 6], ids=["a", "b"])


@pytest.mark.parametrize("scale", [1e200, 1e-200, 1e-300, 8e307])
def test_hand_quaternions_of_any_magnitude_keep_their_rotation(scale):
    """Squared norms overflow or underflow there: rescaled, never zeroed nor refused."""
    rng = np.random.default_rng(8)
    S, E, W = rng.normal(size=(3, 6, 3))
    Q = Rotation.random(6, random_state=10).as_quat()
    want = frames.hand_in_arm(S, E, W, Q)
    got = frames.hand_in_arm(S, E, W, Q * scale)
    np.testing.assert_allclose(np.abs(np.sum(got * want, axis=1)), 1.0, atol=1e-12)


def test_messages_print_plain_trial_ids():
    # numpy integer ids print as 7, not np.int64(7)
    with pytest.raises(ValueError, match=r"^trial 7: the wrist ends"):
        frames.trim_reach(np.zeros((4, 3)), [0, 4], ids=np.array([7]))
    S = np.array([[0.0, 0.3, 0]] * 3)
    E = np.zeros((3, 3))
    W = -S
    with pytest.raises(ValueError, match=r"at trial 7, frame 0"):
        frames.arm_frame(S, E, W, offsets=[0, 3], ids=np.array([7]))


def test_from_markers_checks_raw_times_before_trimming():
    m, _ = marker_table()
    rows = m.index[m.trial == "t1"]
    for value in (np.nan, np.inf):
        bad = m.copy()
        bad.loc[rows[0], "time"] = value  # a rest frame that trimming would drop
        with pytest.raises(ValueError, match=r"'time' has NaN or infinite values in trials 't1'"):
            TrajectorySet.from_markers(bad)
    bad = m.copy()
    bad.loc[rows[1], "time"] = bad.loc[rows[0], "time"]
    with pytest.raises(ValueError, match=r"'time' is not strictly increasing.*'t1'"):
        TrajectorySet.from_markers(bad)
    short = m[(m.trial != "t2") | (m.time < 0.07)]
    with pytest.raises(ValueError, match=r"fewer than 3 frames: 't2' \(frame counts \[2\]\)"):
        TrajectorySet.from_markers(short)


def test_from_markers_bad_hand_matrix_named():
    m, _ = marker_table(seed=4, n_trials=2)
    Rh = Rotation.from_quat(m[["hand_qx", "hand_qy", "hand_qz", "hand_qw"]].to_numpy()).as_matrix()
    cols = [f"hand_r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
    mm = m.drop(columns=["hand_qx", "hand_qy", "hand_qz", "hand_qw"])
    mm[cols] = Rh.reshape(-1, 9)
    row = mm.index[mm.trial == "t1"][17]  # inside the reach
    mm.loc[row, ["hand_r11", "hand_r12", "hand_r13"]] *= -1.0  # a reflection
    with pytest.raises(ValueError, match=r"not a rotation matrix.*trial 't1', frame 17$"):
        TrajectorySet.from_markers(mm, trim=None)
    with pytest.raises(ValueError, match=r"not a rotation matrix.*trial 't1'.*trimmed reach"):
        TrajectorySet.from_markers(mm)
