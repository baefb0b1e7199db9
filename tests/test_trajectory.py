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


def loop_oracle(frame, n_points=50, speed="empirical", beta=None):
    """The pipeline written plainly, trial by trial, with scipy as the geometry.

    ``speed="beta"`` needs ``beta``: per-trial (a, b) in sorted trial order.
    """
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
    for k, ((_, g), alpha) in enumerate(zip(frame.sort_values(["trial", "time"]).groupby("trial"),
                                            alphas)):
        q = g[QCOLS].to_numpy()
        R = Rotation.from_quat(q)
        t = np.linspace(0, 1, len(q))
        if speed == "average":
            alpha = np.interp(t, grid, avg)
        elif speed == "beta":
            alpha = betainc(beta[k][0], beta[k][1], t)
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


def test_beta_pipeline_equals_per_trial_loop(ts, frame):
    fit = ts.beta_fit()
    sr = ts.slerp_residuals(speed="beta")
    np.testing.assert_allclose(sr.tangent,
                               loop_oracle(frame, speed="beta", beta=fit.to_numpy()), atol=1e-10)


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


def test_from_frame_copy_false_shares_memory(frame):
    # copy=False keeps views of the frame's columns when nothing needs changing
    # (sorted rows, float64, unit quaternions), with the same pipeline results
    # to the bit; otherwise (a quaternion to normalise, unsorted rows) the set
    # copies as usual and the frame is left as it was
    cols = np.empty((5, len(frame)))  # one float block: time, then the quaternion
    cols[0] = frame["time"]
    cols[1:] = oq.normalize(frame[QCOLS].to_numpy()).T
    f = pd.DataFrame(cols.T, columns=["time"] + QCOLS, copy=False)
    f.insert(0, "trial", frame["trial"].to_numpy())
    for c in ("task", "height", "marker"):
        f[c] = frame[c].to_numpy()
    ref = TrajectorySet.from_frame(f)
    ts = TrajectorySet.from_frame(f, copy=False)
    qcol = f["qx"].to_numpy()
    if np.shares_memory(f[QCOLS].to_numpy(), qcol):  # pandas gives a view (pandas >= 3)
        assert np.shares_memory(ts.quat, qcol)
    assert np.shares_memory(ts.time, f["time"].to_numpy())
    assert not np.shares_memory(ref.quat, qcol) and not ts.quat.flags.writeable
    np.testing.assert_array_equal(ts.quat, ref.quat)
    np.testing.assert_array_equal(ts.speed_profiles(), ref.speed_profiles())
    np.testing.assert_array_equal(ts.slerp_residuals().tangent, ref.slerp_residuals().tangent)
    pd.testing.assert_frame_equal(ts.trials, ref.trials)
    g = f.copy()
    g.loc[3, "qw"] *= 2.0  # one quaternion off unit length
    before = g.copy()
    ts2 = TrajectorySet.from_frame(g, copy=False)
    assert not np.shares_memory(ts2.quat, g["qx"].to_numpy())
    np.testing.assert_array_equal(ts2.quat, TrajectorySet.from_frame(g).quat)
    assert abs(np.linalg.norm(ts2.quat[3]) - 1.0) < 1e-15
    pd.testing.assert_frame_equal(g, before)
    shuffled = f.sample(frac=1.0, random_state=2)
    ts3 = TrajectorySet.from_frame(shuffled, copy=False)
    assert not np.shares_memory(ts3.quat, shuffled["qx"].to_numpy())
    np.testing.assert_array_equal(ts3.quat, ref.quat)


def test_checks_by_blocks_of_frames(frame, monkeypatch):
    # the sortedness, time and norm checks run by blocks of frames: with tiny
    # blocks (every trial spans several) the same set, and the same errors
    import orientreg.trajectory as tr

    ref = TrajectorySet.from_frame(frame)
    monkeypatch.setattr(tr, "_CHECK_FRAMES", 7)
    ts = TrajectorySet.from_frame(frame)
    np.testing.assert_array_equal(ts.quat, ref.quat)
    np.testing.assert_array_equal(ts.offsets, ref.offsets)
    pd.testing.assert_frame_equal(ts.trials, ref.trials)
    g = frame.copy()
    g.loc[20, QCOLS] *= 3.0  # off unit length, in the third block
    assert abs(np.linalg.norm(TrajectorySet.from_frame(g).quat[20]) - 1.0) < 1e-15
    g = frame.copy()
    g.loc[14, "time"] = g.loc[13, "time"]  # a repeated time across a block boundary
    with pytest.raises(ValueError, match="not strictly increasing .* trials 100"):
        TrajectorySet.from_frame(g)
    g = frame.iloc[np.r_[30:60, 0:30, 60:len(frame)]]  # rows out of order: sorted first
    ts = TrajectorySet.from_frame(g)
    np.testing.assert_array_equal(ts.quat, ref.quat)
    np.testing.assert_array_equal(ts.time, ref.time)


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
    with pytest.raises(ValueError, match=r"repeated in the selection: \[101\]"):
        ts[[101, 104, 101]]


# ---------------------------------------------------------------- bad input
def small_frame():
    f = make_frame(n_trials=3, seed=9, lengths=[6, 7, 8])
    return f.drop(columns="marker")


@pytest.mark.parametrize("col", ["qx", "qw", "time"])
@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_non_finite_values_name_trial_and_column(col, value):
    f = small_frame()
    f.loc[8, col] = value  # a row of trial 101
    with pytest.raises(ValueError, match=rf"{col}.*NaN or infinite.*101"):
        TrajectorySet.from_frame(f)


def test_zero_norm_quaternion_names_trial():
    f = small_frame()
    f.loc[15, QCOLS] = 0.0
    with pytest.raises(ValueError, match="zero-norm.*102"):
        TrajectorySet.from_frame(f)


def test_missing_columns_named():
    with pytest.raises(ValueError, match=r"missing columns \['qw'\]"):
        TrajectorySet.from_frame(small_frame().drop(columns="qw"))
    with pytest.raises(ValueError, match=r"missing columns \['trial_id'\]"):
        TrajectorySet.from_frame(small_frame(), trial="trial_id")


def test_too_few_frames_names_trial():
    f = small_frame()
    f = f[~((f.trial == 101) & (f.time > 0.05))]
    with pytest.raises(ValueError, match="fewer than 3 frames: 101"):
        TrajectorySet.from_frame(f)


def test_duplicated_times_name_trial():
    f = small_frame()
    f.loc[9, "time"] = f.loc[8, "time"]
    with pytest.raises(ValueError, match="not strictly increasing.*101"):
        TrajectorySet.from_frame(f)


def test_missing_trial_ids_named():
    f = small_frame()
    with pytest.raises(ValueError, match="missing trial ids"):
        TrajectorySet.from_frame(f.astype({"trial": float}).assign(trial=lambda d: d.trial.where(d.index != 3)))


def test_n_points_and_speed_checked():
    ts = TrajectorySet.from_frame(small_frame())
    for bad in (2, 0, 2.5, True):
        with pytest.raises(ValueError, match="n_points must be an integer >= 3"):
            ts.slerp_residuals(n_points=bad)
    with pytest.raises(ValueError, match="speed must be one of"):
        ts.slerp_residuals(speed="fast")
    good = dict(zip(ts.trials.index, np.split(ts.speed_profiles(), ts.offsets[1:-1])))
    with pytest.raises(ValueError, match=r"missing \[102\]"):
        ts.slerp_residuals(speed={k: v for k, v in good.items() if k != 102})
    with pytest.raises(ValueError, match="frame counts for trials 101"):
        ts.slerp_residuals(speed={**good, 101: good[101][:-1]})
    with pytest.raises(ValueError, match="0 at the first frame and 1 at the last.*100"):
        ts.slerp_residuals(speed={**good, 100: good[100] * 0.5})
    with pytest.raises(ValueError, match="NaN or infinite values for trials 102"):
        ts.slerp_residuals(speed={**good, 102: np.full(8, np.nan)})
    np.testing.assert_array_equal(ts.slerp_residuals(speed=good).tangent,
                                  ts.slerp_residuals().tangent)


def test_trials_table_aligned_and_checked():
    f = small_frame().drop(columns=["task", "height"])
    table = pd.DataFrame({"trial": [102, 100, 101], "age": [30, 40, 50]})
    ts = TrajectorySet.from_frame(f, trials=table)
    assert ts.trials.index.tolist() == [100, 101, 102]
    assert ts.trials.age.tolist() == [40, 50, 30]
    ts2 = TrajectorySet.from_frame(f, trials=table.set_index("trial"))
    pd.testing.assert_frame_equal(ts.trials, ts2.trials)
    with pytest.raises(ValueError, match=r"missing from the trials table: \[101\]"):
        TrajectorySet.from_frame(f, trials=table[table.trial != 101])
    with pytest.raises(ValueError, match=r"trials with no frames: \[7\]"):
        TrajectorySet.from_frame(f, trials=pd.concat([table, pd.DataFrame({"trial": [7], "age": [1]})]))


# --------------------------------------------------------- invariances
def test_unnormalised_sign_flipped_shuffled_copies_same_residual(frame):
    rng = np.random.default_rng(11)
    f = frame.copy()
    f[QCOLS] = f[QCOLS].to_numpy() * rng.uniform(0.5, 3.0, size=(len(f), 1)) \
        * rng.choice([-1.0, 1.0], size=(len(f), 1))
    f = f.sample(frac=1.0, random_state=4)
    a = TrajectorySet.from_frame(frame).slerp_residuals()
    b = TrajectorySet.from_frame(f).slerp_residuals()
    np.testing.assert_allclose(b.tangent, a.tangent, atol=1e-13)
    pd.testing.assert_frame_equal(a.trials, b.trials, atol=1e-9)


def test_beta_speed(ts):
    sr = ts.slerp_residuals(speed="beta")
    assert sr.speed == "beta"
    a, b = sr.trials.beta_a.to_numpy(), sr.trials.beta_b.to_numpy()
    np.testing.assert_allclose(sr.alpha, betainc(a[:, None], b[:, None], sr.t), atol=1e-15)
    fit = ts.beta_fit()
    np.testing.assert_array_equal(fit.a, a)
    assert fit.index.equals(ts.trials.index)


def test_average_speed_alpha_is_common(ts):
    sr = ts.slerp_residuals(speed="average", n_points=30)
    np.testing.assert_allclose(sr.alpha, np.broadcast_to(sr.alpha[0], sr.alpha.shape), atol=1e-15)


def test_string_ids_and_constructor_checks():
    f = small_frame().assign(trial=lambda d: "s" + d.trial.astype(str))
    ts = TrajectorySet.from_frame(f)
    assert ts.trials.index.tolist() == ["s100", "s101", "s102"]
    assert ts["s101"].n_frames.tolist() == [7]
    with pytest.raises(ValueError, match="offsets"):
        TrajectorySet(np.tile([0, 0, 0, 1.0], (4, 1)), np.arange(4.0), [0, 5])
    with pytest.raises(ValueError, match="trial ids must be unique"):
        TrajectorySet(np.tile([0, 0, 0, 1.0], (6, 1)), np.tile([0.0, 1, 2], 2), [0, 3, 6],
                      trials=pd.DataFrame(index=[1, 1]))


def test_mixed_set_with_still_trial():
    f = small_frame()
    still = f.trial == 101
    f.loc[still, QCOLS] = [0.0, 0.0, 0.6, -0.8]
    f.loc[still & (f.index % 2 == 0), QCOLS] = [0.0, 0.0, -1.2, 1.6]  # sign and scale
    ts = TrajectorySet.from_frame(f)
    k = 1
    sl = slice(ts.offsets[k], ts.offsets[k + 1])
    np.testing.assert_allclose(ts.speed_profiles()[sl], np.linspace(0, 1, 7), atol=1e-15)
    for speed in ("empirical", "average", "beta"):
        sr = ts.slerp_residuals(n_points=11, speed=speed)
        np.testing.assert_allclose(sr.tangent[k], 0.0, atol=1e-15)
    fit = ts.beta_fit()
    np.testing.assert_allclose(fit.loc[101], [1.0, 1.0], rtol=1e-6)


def test_constant_columns_with_missing_values_and_no_aliasing():
    f = small_frame()
    f["note"] = np.where(f.trial == 100, np.nan, 1.0)  # constant (NaN) within trials
    f["half"] = np.where((f.trial == 102) & (f.time > 0.1), np.nan, 2.0)  # varies in 102
    ts = TrajectorySet.from_frame(f)
    assert "note" in ts.trials.columns and "half" in ts.frame_data.columns
    assert np.isnan(ts.trials.note.loc[100])
    q = f[QCOLS].to_numpy()
    t = f.time.to_numpy()
    q0, t0 = q.copy(), t.copy()
    ts2 = TrajectorySet(q, t, [0, 6, 13, 21])
    ts2.slerp_residuals()
    np.testing.assert_array_equal(q, q0)
    np.testing.assert_array_equal(t, t0)
    assert not np.shares_memory(ts2.quat, q) and not np.shares_memory(ts2.time, t)


def test_pipeline_columns_replace_existing(ts):
    t2 = ts.select(np.ones(len(ts), bool))
    t2.trials["duration"] = -1.0
    sr = t2.slerp_residuals()
    np.testing.assert_allclose(sr.trials.duration, ts.duration)
    assert (t2.trials.duration == -1.0).all()  # the set's own table is untouched


def test_arrays_read_only_so_cached_results_stay_valid(ts):
    for name in ("quat", "time", "offsets"):
        arr = getattr(ts, name)
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 0
        with pytest.raises(ValueError, match="read-only"):
            getattr(ts[[101]], name)[0] = 0
    # copies are writable as usual
    q = ts.quat.copy()
    q[0] = 0.0


def test_constructor_checks_times_and_lengths_naming_trials():
    q = np.tile([0.0, 0.0, 0.0, 2.0], (7, 1))  # unnormalised: accepted, normalised
    ids = pd.DataFrame(index=pd.Index(["u", "v"], name="trial"))
    ok = TrajectorySet(q, [0, 1, 2, 0, 1, 2, 3.0], [0, 3, 7], trials=ids)
    np.testing.assert_array_equal(ok.quat, np.tile([0.0, 0, 0, 1], (7, 1)))
    with pytest.raises(ValueError, match="not strictly increasing.*'v'"):
        TrajectorySet(q, [0, 1, 2, 0, 2, 1, 3.0], [0, 3, 7], trials=ids)  # decreasing
    with pytest.raises(ValueError, match="NaN or infinite values in trials 'u'"):
        TrajectorySet(q, [0, np.nan, 2, 0, 1, 2, 3.0], [0, 3, 7], trials=ids)
    with pytest.raises(ValueError, match=r"fewer than 3 frames: 'u' \(frame counts \[2\]\)"):
        TrajectorySet(q, [0, 1, 0, 1, 2, 3, 4.0], [0, 2, 7], trials=ids)
    with pytest.raises(ValueError, match=r"offsets must start at 0 and end at the number of frames \(7\)"):
        TrajectorySet(q, np.arange(7.0), [0, 3, 6], trials=ids)


@pytest.mark.parametrize("speed", ["empirical", "average", "beta"])
def test_chunk_size_does_not_change_result(frame, speed):
    ref = TrajectorySet.from_frame(frame).slerp_residuals(speed=speed)
    for chunk_size in (1, 2, 5, 1000):
        sr = TrajectorySet.from_frame(frame).slerp_residuals(speed=speed, chunk_size=chunk_size)
        np.testing.assert_allclose(sr.tangent, ref.tangent, atol=1e-14)
        np.testing.assert_allclose(sr.alpha, ref.alpha, atol=1e-15)
        pd.testing.assert_frame_equal(sr.trials, ref.trials)


def test_chunk_size_checked(ts):
    for bad in (0, -3, 1.5, True, "2"):
        with pytest.raises(ValueError, match="chunk_size"):
            ts.slerp_residuals(chunk_size=bad)


def test_results_do_not_alias_the_set(ts):
    sr = ts.slerp_residuals()
    sr.alpha[:] = 0.5
    sr.tangent[:] = 1.0
    avg = ts.slerp_residuals(speed="average")
    fresh = TrajectorySet.from_frame(make_frame()).slerp_residuals(speed="average")
    np.testing.assert_array_equal(avg.tangent, fresh.tangent)
    np.testing.assert_array_equal(avg.alpha, fresh.alpha)


def test_beta_columns_are_an_explicit_choice(frame):
    # beta=True (the default) adds beta_a / beta_b, the set's Beta fit of the
    # empirical profile, to every residual set; beta=False leaves them out
    from orientreg.speed import fit_beta

    ts = TrajectorySet.from_frame(frame)
    emp = ts.slerp_residuals(n_points=20)
    avg = ts.slerp_residuals(n_points=20, speed="average")
    want = fit_beta(ts.speed_profiles(), ts.offsets)
    for sr in (emp, avg):
        assert list(sr.trials.columns) == ["task", "height", "duration", "n_frames",
                                           "beta_a", "beta_b"]
        np.testing.assert_array_equal(sr.trials.beta_a, want[0])
        np.testing.assert_array_equal(sr.trials.beta_b, want[1])
    np.testing.assert_array_equal(ts.beta_fit().a, want[0])
    plain = ts.slerp_residuals(n_points=20, beta=False)
    assert list(plain.trials.columns) == ["task", "height", "duration", "n_frames"]
    np.testing.assert_array_equal(plain.tangent, emp.tangent)
    # the trial table is a plain attribute: a table assigned by the user is kept as given
    emp.trials = frame.groupby("trial")[["task"]].first()
    assert list(emp.trials.columns) == ["task"]


def test_beta_columns_replace_existing(frame):
    trials = TrajectorySet.from_frame(frame).trials.assign(beta_a=-1.0, beta_b=-2.0)
    ts = TrajectorySet.from_frame(frame, trials=trials)
    sr = ts.slerp_residuals(n_points=20)
    fit = ts.beta_fit()
    np.testing.assert_array_equal(sr.trials.beta_a, fit.a)
    np.testing.assert_array_equal(sr.trials.beta_b, fit.b)
    assert (ts.trials.beta_a == -1.0).all()  # the set's own table is untouched
    sel = sr.select(sr.trials.index[:2])
    np.testing.assert_array_equal(sel.trials.beta_a, fit.a[:2])


@pytest.mark.parametrize("speeds", [("empirical", "average"), ("average", "empirical", "beta")])
def test_residual_sets_in_one_pass_equal_separate_calls(frame, speeds):
    many = TrajectorySet.from_frame(frame)._residual_sets(speeds, n_points=30)
    for speed, sr in zip(speeds, many):
        ref = TrajectorySet.from_frame(frame).slerp_residuals(n_points=30, speed=speed)
        assert sr.speed == ref.speed == speed
        np.testing.assert_array_equal(sr.tangent, ref.tangent)
        np.testing.assert_array_equal(sr.alpha, ref.alpha)
        pd.testing.assert_frame_equal(sr.trials, ref.trials)


@pytest.mark.parametrize("values", [
    [3, 3, 5, 7, 7, 7], [7, 3, 3, 5], [2.5, 2.5, -0.0, 0.0, 1.0], [-1.0, -0.0, 0.0, 4.0],
    [5], ["b", "a", "a"], np.repeat(np.arange(200, dtype=np.uint16), 3)])
def test_sorted_ids_factorised_as_pandas(values):
    from orientreg.trajectory import _factorize_sorted

    col = pd.Series(values)
    codes, uniques = _factorize_sorted(col)
    want_codes, want_uniques = pd.factorize(col, sort=True)
    np.testing.assert_array_equal(codes, want_codes)
    np.testing.assert_array_equal(np.asarray(uniques), np.asarray(want_uniques))


@pytest.mark.parametrize("scale", [1e200, 1e-200, 1.7e308 / 2, 1e-300])
def test_huge_and_tiny_quaternions_are_rescaled_not_zeroed(scale):
    """The squared norm overflows (or underflows) there; the stored rotation is the same."""
    f = small_frame()
    want = TrajectorySet.from_frame(f)
    g = f.copy()
    rows = [3, 8, 15]
    g.loc[rows, QCOLS] = g.loc[rows, QCOLS] * scale
    got = TrajectorySet.from_frame(g)
    np.testing.assert_allclose(got.quat, want.quat, rtol=0, atol=2e-16)
    assert np.all(np.isfinite(got.quat))
    np.testing.assert_array_equal(g.loc[rows, QCOLS].to_numpy(), f.loc[rows, QCOLS].to_numpy() * scale)


@pytest.mark.parametrize("kind", ["timedelta", "datetime", "datetime_tz", "datetime_us"])
def test_datetime_and_timedelta_times_are_seconds(kind):
    f = small_frame()
    want = TrajectorySet.from_frame(f)
    g = f.copy()
    delta = pd.to_timedelta(np.round(f["time"].to_numpy() * 1e6), unit="us")
    g["time"] = {
        "timedelta": delta,
        "datetime": pd.Timestamp("2024-03-01 12:00") + delta,
        "datetime_tz": pd.Timestamp("2024-03-31 00:59:59.9", tz="Europe/Paris") + delta,
        "datetime_us": (pd.Timestamp("1999-12-31 23:59:59") + delta).astype("datetime64[us]"),
    }[kind]
    got = TrajectorySet.from_frame(g)
    np.testing.assert_array_equal(got.quat, want.quat)
    def durations(ts):
        return ts.time[ts.offsets[1:] - 1] - ts.time[ts.offsets[:-1]]

    np.testing.assert_allclose(durations(got), durations(want), rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.diff(got.time), np.diff(want.time), atol=1e-9)


def test_missing_datetime_names_trial_and_text_times_refused():
    f = small_frame()
    g = f.copy()
    g["time"] = pd.Timestamp("2024-01-01") + pd.to_timedelta(f["time"], unit="s")
    g.loc[8, "time"] = pd.NaT
    with pytest.raises(ValueError, match=r"time.*NaN or infinite.*101"):
        TrajectorySet.from_frame(g)
    g["time"] = f["time"].astype(str) + "s"
    with pytest.raises(ValueError, match="'time' must be numeric seconds, datetimes or timedeltas"):
        TrajectorySet.from_frame(g)


def test_empty_frame_and_repeated_columns_refused():
    f = small_frame()
    with pytest.raises(ValueError, match="no rows"):
        TrajectorySet.from_frame(f.iloc[:0])
    with pytest.raises(ValueError, match="no trials"):
        TrajectorySet(np.zeros((0, 4)), np.zeros(0), [0])
    with pytest.raises(ValueError, match=r"distinct; \['qx'\] named more than once"):
        TrajectorySet.from_frame(f, quat=("qx", "qx", "qz", "qw"))
    with pytest.raises(ValueError, match=r"distinct; \['time'\]"):
        TrajectorySet.from_frame(f, trial="time")


def test_float_values_is_pandas_to_numpy():
    # from_frame reads a float64 column without copying it: the same values as
    # pandas' to_numpy(dtype=float, na_value=nan) for every kind of column
    from orientreg.trajectory import _float_values

    cols = [pd.Series([0.5, np.nan, 2.0]), pd.Series([1, 2, 3]),
            pd.Series([0.5, None, 2.0], dtype="Float64"), pd.Series([1, None, 3], dtype="Int64"),
            pd.Series([0.5, None, 2.0], dtype=object), pd.Series([True, False, True]),
            pd.Series(np.array([1.0, 2.0, 3.0], dtype=np.float32))]
    for col in cols:
        got, want = _float_values(col), col.to_numpy(dtype=float, na_value=np.nan)
        assert got.dtype == np.float64
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("keyed", ["column", "index", "shuffled"])
def test_from_frame_trial_table_is_its_own(keyed):
    # the set's trial table shares nothing the caller can change: changing the
    # caller's table afterwards (or the set's) leaves the other as it was
    frame = pd.DataFrame({"trial": np.repeat([1, 2, 3], 3), "time": np.tile([0.0, 0.1, 0.2], 3),
                          "qx": 0.0, "qy": 0.0, "qz": np.tile([0.0, 0.1, 0.2], 3), "qw": 1.0})
    trials = pd.DataFrame({"trial": [1, 2, 3], "g": ["a", "b", "c"], "x": [1.0, 2.0, 3.0]})
    if keyed == "index":
        trials = trials.set_index("trial")
    elif keyed == "shuffled":
        trials = trials.iloc[[2, 0, 1]]
    before = trials.copy()
    ts = TrajectorySet.from_frame(frame, trials=trials)
    assert ts.trials["g"].tolist() == ["a", "b", "c"]
    ts.trials.loc[1, "x"] = -1.0
    pd.testing.assert_frame_equal(trials, before)
    trials.iloc[0, trials.columns.get_loc("g")] = "z"
    assert ts.trials["g"].tolist() == ["a", "b", "c"] and ts.trials["x"].tolist() == [-1.0, 2, 3]
