"""Tests for orientreg.trajectory: the TrajectorySet container and the pipeline."""

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation, Slerp
from scipy.special import betainc

from orientreg import quaternion as oq
from orientreg.trajectory import TrajectorySet
from orientreg.residuals import SlerpResiduals

QCOLS = ["qx", "qy", "qz", "qw"]


def make_frame(n_trials=6, seed=0, lengths=None, fs=25.0):
    """Random smooth trajectories in the long layout, with covariates."""
    rng = np.random.default_rng(seed)
    if lengths is None:
        lengths = rng.integers(20, 45, n_trials)
    rows = []
    for k, n in enumerate(lengths):
        t = np.linspace(0, 1, n)
        q0 = Rotation.random(random_state=rng.integers(1 << 30))
        q1 = q0 * Rotation.from_rotvec(rng.normal(size=3) * 0.8)
        alpha = betainc(rng.uniform(1.5, 3), rng.uniform(1.5, 3), t)
        base = Slerp([0, 1], Rotation.concatenate([q0, q1]))(alpha)
        bump = np.sin(np.pi * t)[:, None] * rng.normal(size=3) * 0.3
        bump += np.sin(2 * np.pi * t)[:, None] * rng.normal(size=3) * 0.1
        q = (base * Rotation.from_rotvec(bump)).as_quat()
        q *= rng.choice([-1.0, 1.0], size=(n, 1))  # random signs
        df = pd.DataFrame(q, columns=QCOLS)
        df.insert(0, "time", np.arange(n) / fs)
        df.insert(0, "trial", 100 + k)
        df["task"] = "abc"[k % 3]
        df["height"] = 1.6 + 0.01 * k
        df["marker"] = rng.normal(size=n)  # varies within trial
        rows.append(df)
    return pd.concat(rows, ignore_index=True)


def loop_oracle(frame, n_points=50, speed="empirical"):
    """The pipeline written plainly, trial by trial, with scipy as the geometry."""
    out, alphas = [], []
    for _, g in frame.sort_values(["trial", "time"]).groupby("trial"):
        q = g[QCOLS].to_numpy()
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
        for i in range(1, len(q)):
            if q[i] @ q[i - 1] < 0:
                q[i] = -q[i]
        R = Rotation.from_quat(q)
        steps = (R[:-1].inv() * R[1:]).magnitude()
        alpha = np.concatenate([[0.0], np.cumsum(steps)])
        alpha /= alpha[-1]
        alphas.append(alpha)
    if speed == "average":
        grid = np.linspace(0, 1, n_points)
        avg = np.mean([np.interp(grid, np.linspace(0, 1, len(a)), a) for a in alphas], axis=0)
    for (_, g), alpha in zip(frame.sort_values(["trial", "time"]).groupby("trial"), alphas):
        q = g[QCOLS].to_numpy()
        R = Rotation.from_quat(q)
        t = np.linspace(0, 1, len(q))
        if speed == "average":
            alpha = np.interp(t, grid, avg)
        S = Slerp([0, 1], Rotation.concatenate([R[0], R[-1]]))(alpha)
        r = (S.inv() * R).as_quat()
        for i in range(1, len(r)):
            if r[i] @ r[i - 1] < 0:
                r[i] = -r[i]
        if r[0, 3] < 0:
            r = -r
        u = np.linspace(0, 1, n_points)
        g = np.column_stack([np.interp(u, t, r[:, j]) for j in range(4)])
        out.append(Rotation.from_quat(g).as_rotvec())
    return np.array(out)


@pytest.fixture(scope="module")
def frame():
    return make_frame()


@pytest.fixture(scope="module")
def ts(frame):
    return TrajectorySet.from_frame(frame)


def test_from_frame_lifts_constant_columns(ts, frame):
    assert list(ts.trials.columns) == ["task", "height"]
    assert ts.trials.index.name == "trial"
    assert ts.trials.index.tolist() == sorted(frame.trial.unique())
    assert list(ts.frame_data.columns) == ["marker"]
    assert ts.n_frames.tolist() == frame.groupby("trial").size().tolist()
    np.testing.assert_allclose(np.linalg.norm(ts.quat, axis=1), 1.0, atol=1e-15)


@pytest.mark.parametrize("speed", ["empirical", "average"])
def test_pipeline_equals_per_trial_loop(ts, frame, speed):
    sr = ts.slerp_residuals(speed=speed)
    assert isinstance(sr, SlerpResiduals)
    assert sr.tangent.shape == (len(ts), 50, 3)
    assert sr.speed == speed
    np.testing.assert_allclose(sr.tangent, loop_oracle(frame, speed=speed), atol=1e-10)


def test_trials_gain_pipeline_columns(ts, frame):
    sr = ts.slerp_residuals(n_points=20)
    assert list(sr.trials.columns) == ["task", "height", "duration", "n_frames", "beta_a", "beta_b"]
    dur = frame.groupby("trial").time.agg(lambda x: x.max() - x.min())
    np.testing.assert_allclose(sr.trials.duration, dur.to_numpy())
    assert sr.alpha.shape == (len(ts), 20)
    np.testing.assert_array_equal(sr.alpha[:, 0], 0.0)
    np.testing.assert_array_equal(sr.alpha[:, -1], 1.0)


def test_row_order_does_not_matter(ts, frame):
    shuffled = frame.sample(frac=1.0, random_state=3)
    ts2 = TrajectorySet.from_frame(shuffled)
    np.testing.assert_array_equal(ts2.quat, ts.quat)
    pd.testing.assert_frame_equal(ts2.trials, ts.trials)
    np.testing.assert_array_equal(ts2.slerp_residuals().tangent, ts.slerp_residuals().tangent)


def test_to_frame_round_trip(ts):
    ts2 = TrajectorySet.from_frame(ts.to_frame())
    np.testing.assert_array_equal(ts2.quat, ts.quat)
    np.testing.assert_array_equal(ts2.time, ts.time)
    np.testing.assert_array_equal(ts2.offsets, ts.offsets)
    pd.testing.assert_frame_equal(ts2.trials, ts.trials)
    pd.testing.assert_frame_equal(ts2.frame_data, ts.frame_data)


def test_inputs_not_modified(frame):
    copy = frame.copy()
    ts = TrajectorySet.from_frame(frame.sample(frac=1.0, random_state=1))
    ts.slerp_residuals()
    pd.testing.assert_frame_equal(frame, copy)


def test_generated_residual_recovered_with_true_alpha():
    rng = np.random.default_rng(5)
    n, n_trials = 50, 4
    t = np.linspace(0, 1, n)
    quats, speeds, truths = [], {}, []
    for k in range(n_trials):
        q0, q1 = oq.normalize(rng.normal(size=(2, 4)))
        alpha = betainc(2.0 + k, 3.0, t)
        r = np.sin(np.pi * t)[:, None] * rng.normal(size=3) * 0.4
        quats.append(oq.qmul(oq.slerp(q0, q1, alpha), oq.expmap(r)))
        speeds[k] = alpha
        truths.append(r)
    off = np.arange(n_trials + 1) * n
    ts = TrajectorySet(np.concatenate(quats), np.tile(t, n_trials), off)
    sr = ts.slerp_residuals(n_points=n, speed=speeds)
    assert sr.speed == "given"
    np.testing.assert_allclose(sr.tangent, np.array(truths), atol=1e-12)
    # off-grid: interpolation accuracy (second order in the frame spacing)
    sr = ts.slerp_residuals(n_points=37, speed=speeds)
    u = np.linspace(0, 1, 37)
    r_true = np.array([np.column_stack([np.interp(u, t, r[:, j]) for j in range(3)])
                       for r in truths])
    err = np.abs(sr.tangent - r_true).max()
    assert err < 5e-4


def test_non_rotating_trial():
    q = np.tile([0.0, 0.0, 0.6, 0.8], (5, 1))
    ts = TrajectorySet(q, np.arange(5.0), [0, 5])
    np.testing.assert_array_equal(ts.speed_profiles(), np.linspace(0, 1, 5))
    sr = ts.slerp_residuals(n_points=7)
    np.testing.assert_array_equal(sr.tangent, 0.0)


def test_select(ts):
    sub = ts[[104, 101]]
    assert sub.trials.index.tolist() == [104, 101]
    sr_all = ts.slerp_residuals()
    sr_sub = sub.slerp_residuals()
    np.testing.assert_allclose(sr_sub.tangent, sr_all.tangent[[4, 1]], atol=1e-15)
    mask = ts.trials.task == "a"
    assert ts.select(mask).trials.task.eq("a").all()
    assert len(ts.select(mask.to_numpy())) == mask.sum()
    sr_m = sr_all.select(sr_all.trials.task == "b")
    assert sr_m.trials.index.tolist() == ts.trials.index[ts.trials.task == "b"].tolist()
    np.testing.assert_array_equal(sr_all[101].tangent, sr_all.tangent[[1]])
    with pytest.raises(ValueError, match="unknown trial ids"):
        ts[[999]]
