"""Tests of orientreg.datasets: the synthetic grasp study.

Oracles come from outside the generator: scipy's Rotation and Beta CDF, a
plain per-trial loop for the arm frame and the trimming rule of CONTRACTS.md,
and the exported CSV files read back with pandas.
"""

import os
import time

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import beta as beta_dist

from orientreg import datasets
from orientreg.datasets import Dataset, grasp
from orientreg.datasets.grasp import export as grasp_export
from orientreg.datasets.grasp.generator import DEFAULT_PARAMS, generate
from orientreg.trajectory import TrajectorySet

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXPORTED = os.path.join(ROOT, "datasets_synthetic", "grasp")
QCOLS = ["qx", "qy", "qz", "qw"]


@pytest.fixture(scope="module")
def data():
    return grasp.load()


def _offsets(trial_column):
    sizes = pd.Series(trial_column).groupby(trial_column, sort=False).size().to_numpy()
    return np.concatenate([[0], np.cumsum(sizes)])


# ---------------------------------------------------------------- design
def test_load_returns_dataset(data):
    assert isinstance(data, Dataset)
    for key in ("trajectories", "trials", "subjects", "markers", "truth"):
        assert key in data
    for key in ("TITLE", "DESCRLONG", "NOTE", "COPYRIGHT", "SOURCE", "DESCRSHORT"):
        assert isinstance(getattr(data, key), str) and getattr(data, key).strip()
    assert list(data.trajectories.columns) == ["trial", "time"] + QCOLS
    assert list(data.trials.columns) == [
        "trial", "subject", "task", "pod", "block", "thumb", "action", "replicate",
        "duration", "sex", "age", "height", "weight",
    ]
    assert datasets.grasp is grasp


def test_subjects(data):
    s = data.subjects
    assert len(s) == 20 and s["subject"].is_unique
    assert (s["sex"] == "F").sum() == 10 and (s["sex"] == "M").sum() == 10
    assert s["age"].between(20, 70).all() and s["age"].max() - s["age"].min() >= 40
    assert s["height"].min() < 1.58 and s["height"].max() > 1.82
    bmi = s["weight"] / s["height"] ** 2
    assert bmi.between(18, 34).all()
    # the trial table carries each subject's covariates
    merged = data.trials.merge(s, on="subject", suffixes=("", "_s"))
    for c in ("sex", "age", "height", "weight"):
        assert (merged[c] == merged[c + "_s"]).all()


def test_counts_and_replicates(data):
    tr = data.trials
    assert len(tr) == 1088 and tr["trial"].is_unique
    assert tr["task"].nunique() == 35
    tasks = tr[["pod", "block", "thumb"]].drop_duplicates()
    assert len(tasks) == 35
    assert (tr["task"] == tr["pod"] + "-" + tr["block"] + "-" + tr["thumb"]).all()
    assert not (tr["thumb"] == "bottom").any()  # the left-out awkward set
    cells = tr.groupby(["subject", "task"]).size()
    assert cells.max() == 2 and (cells == 2).sum() == 414
    pairs = tr.groupby(["subject", "task"]).filter(lambda g: len(g) == 2)
    per_cell = pairs.groupby(["subject", "task"])
    assert (per_cell["action"].nunique() == 2).all()
    assert (per_cell["replicate"].nunique() == 2).all()
    assert set(tr["action"]) == {"push", "pull"} and set(tr["replicate"]) == {1, 2}


def test_frames_time_and_duration(data):
    traj, tr = data.trajectories, data.trials
    assert (traj["trial"].unique() == tr["trial"].to_numpy()).all()  # same order
    n = traj.groupby("trial", sort=False).size().to_numpy()
    first = traj.groupby("trial", sort=False)["time"].first().to_numpy()
    last = traj.groupby("trial", sort=False)["time"].last().to_numpy()
    np.testing.assert_array_equal(first, 0.0)
    np.testing.assert_allclose(last, (n - 1) / 25.0, atol=1e-12)
    np.testing.assert_allclose(tr["duration"], (n - 1) / 25.0, atol=1e-12)
    steps = np.diff(traj["time"].to_numpy())
    inside = np.diff(traj["trial"].to_numpy()) == 0
    np.testing.assert_allclose(steps[inside], 0.04, atol=1e-12)
    assert tr["duration"].between(0.85, 2.2).all()
    assert 1.2 < tr["duration"].median() < 1.7
    # duration varies with person and task
    assert tr.groupby("subject")["duration"].mean().std() > 0.05
    assert tr.groupby("pod")["duration"].mean().std() > 0.02
    q = traj[QCOLS].to_numpy()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)


def test_trial_table_duration_is_the_pipelines(data):
    """slerp_residuals overwrites duration and n_frames: the dataset's values agree."""
    ts = TrajectorySet.from_frame(data.trajectories, trials=data.trials)
    sr = ts.slerp_residuals(10)
    tr = data.trials.set_index("trial")
    np.testing.assert_allclose(sr.trials["duration"], tr.loc[sr.trials.index, "duration"],
                               rtol=0, atol=1e-12)
    n = data.trajectories.groupby("trial").size()
    np.testing.assert_array_equal(sr.trials["n_frames"], n.loc[sr.trials.index])
    np.testing.assert_array_equal(sr.trials["n_frames"],
                                  data.truth["trials"].set_index("trial").loc[sr.trials.index, "n_frames"])


def test_start_palm_down_end_by_task(data):
    traj, tr = data.trajectories, data.trials
    off = _offsets(traj["trial"].to_numpy())
    q = traj[QCOLS].to_numpy()
    start = Rotation.from_quat(q[off[:-1]])
    end = Rotation.from_quat(q[off[1:] - 1])
    # all starts are near the common palm-down posture
    base = Rotation.from_rotvec(DEFAULT_PARAMS["q0"])
    assert np.median((base.inv() * start).magnitude()) < 0.25
    # end orientations cluster by task: within-task spread well below between-task
    rv = end.as_rotvec()
    frame = pd.DataFrame(rv, columns=list("xyz")).assign(task=tr["task"].to_numpy())
    within = frame.groupby("task")[list("xyz")].std().pow(2).sum(axis=1).mean()
    between = frame.groupby("task")[list("xyz")].mean().var().sum()
    assert between > 4 * within


# ---------------------------------------------------------------- generating model
def test_trajectory_is_beta_slerp_times_expmap_residual(data):
    """Rebuild every trial from the truth with scipy, one trial at a time."""
    traj, truth = data.trajectories, data.truth
    tt = truth["trials"]
    coef, tilt = truth["coef"], truth["tilt"]
    off = _offsets(traj["trial"].to_numpy())
    q = traj[QCOLS].to_numpy()
    worst = 0.0
    for k in range(0, len(tt), 7):  # a plain loop over a seventh of the trials
        n = off[k + 1] - off[k]
        t = np.arange(n) / (n - 1)
        alpha = beta_dist.cdf(t, tt["beta_a"].iloc[k], tt["beta_b"].iloc[k])
        r0 = Rotation.from_quat(tt.loc[k, ["q0_x", "q0_y", "q0_z", "q0_w"]].to_numpy(float))
        r1 = Rotation.from_quat(tt.loc[k, ["q1_x", "q1_y", "q1_z", "q1_w"]].to_numpy(float))
        step = (r0.inv() * r1).as_rotvec()
        slerp = r0 * Rotation.from_rotvec(alpha[:, None] * step)
        m = np.arange(1, coef.shape[1] + 1)
        s = alpha  # the residual runs on the trial's own clock, like the slerp
        rho = np.sin(np.pi * np.outer(s, m)) @ coef[k] + (2 * s * (1 - s))[:, None] * tilt[k]
        rho += np.sin(2 * np.pi * s)[:, None] * np.asarray(truth["params"]["tilt_asymmetry"])
        expect = slerp * Rotation.from_rotvec(rho)
        worst = max(worst, (expect.inv() * Rotation.from_quat(q[off[k]:off[k + 1]])).magnitude().max())
    assert worst < 1e-10


def test_deterministic_by_seed():
    a = generate(7)
    b = generate(7)
    c = generate(8)
    for key in ("trajectories", "trials", "subjects", "markers"):
        pd.testing.assert_frame_equal(a[key], b[key])
    assert not np.allclose(a["trajectories"]["qx"].to_numpy()[:100], c["trajectories"]["qx"].to_numpy()[:100])
    # every seed keeps the design
    assert len(c["trials"]) == 1088
    assert (c["trials"].groupby(["subject", "task"]).size() == 2).sum() == 414


def test_generation_is_fast():
    t0 = time.process_time()
    generate()
    assert time.process_time() - t0 < 2.0


def test_unknown_parameter_raises():
    with pytest.raises(ValueError, match="unknown generator parameters"):
        generate(params={"no_such_knob": 1.0})


def test_load_returns_copies():
    a = grasp.load()
    a.trials.loc[0, "age"] = -1
    a.truth["params"]["n_terms"] = 99
    b = grasp.load()
    assert b.trials.loc[0, "age"] != -1
    assert b.truth["params"]["n_terms"] == DEFAULT_PARAMS["n_terms"]


def test_dataset_attribute_access():
    ds = Dataset(x=1, TITLE="t")
    assert ds.x == 1 and ds["TITLE"] == "t" and "x" in dir(ds)
    with pytest.raises(AttributeError, match="no item 'y'"):
        ds.y
    ds.z = 3
    assert ds["z"] == 3
    assert repr(Dataset(a=pd.DataFrame({"c": [1]}), TITLE="t")) == "<Dataset 't': a (1, 1)>"


# ---------------------------------------------------------------- markers
def _trim_reach_loop(wrist, offsets, threshold=0.05):
    """The trimming rule of CONTRACTS.md, written as a plain loop per trial."""
    starts, ends = [], []
    for k in range(len(offsets) - 1):
        w = wrist[offsets[k]:offsets[k + 1]]
        D = np.linalg.norm(w[-1] - w[0])
        d0 = np.linalg.norm(w - w[0], axis=1)
        d1 = np.linalg.norm(w - w[-1], axis=1)
        start = int(np.flatnonzero(d0 > threshold * D)[0]) - 1
        end = start + int(np.flatnonzero(d1[start:] <= threshold * D)[0])
        starts.append(start)
        ends.append(end)
    return np.array(starts), np.array(ends)


def _arm_frame(S, E, W):
    """The arm frame of CONTRACTS.md, written out here (columns x, y, z)."""
    x = (W - E) / np.linalg.norm(W - E, axis=1, keepdims=True)
    z = np.cross(x, S - E)
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    return np.stack([x, np.cross(z, x), z], axis=2)


def test_markers_layout(data):
    mk = data.markers
    cols = ["trial", "frame", "time"] + [f"{s}_{c}" for s in ("shoulder", "elbow", "wrist") for c in "xyz"]
    cols += [f"hand_r{r}{c}" for r in (1, 2, 3) for c in (1, 2, 3)]
    assert list(mk.columns) == cols
    assert (mk["trial"].unique() == data.trials["trial"].to_numpy()).all()
    R = mk[cols[12:]].to_numpy().reshape(-1, 3, 3)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    off = _offsets(mk["trial"].to_numpy())
    n_traj = data.trajectories.groupby("trial", sort=False).size().to_numpy()
    assert (np.diff(off) >= n_traj + 8).all()  # rest frames on both sides
    # segment lengths are constant within a subject
    S = mk[cols[3:6]].to_numpy()
    E = mk[cols[6:9]].to_numpy()
    W = mk[cols[9:12]].to_numpy()
    sub = np.repeat(data.trials["subject"].to_numpy(), np.diff(off))
    for name, seg in (("upper_arm", np.linalg.norm(E - S, axis=1)), ("forearm", np.linalg.norm(W - E, axis=1))):
        spread = pd.Series(seg).groupby(sub).agg(["min", "max"])
        np.testing.assert_allclose(spread["min"], spread["max"], atol=1e-12)
        expect = data.subjects.set_index("subject").loc[spread.index, name].to_numpy()
        np.testing.assert_allclose(spread["min"], expect, atol=1e-12)


def test_markers_trim_and_recover_trajectories(data):
    """Arm frame + trimming rule (written in this test) give back the trajectories."""
    mk, traj, tt = data.markers, data.trajectories, data.truth["trials"]
    off = _offsets(mk["trial"].to_numpy())
    W = mk[["wrist_x", "wrist_y", "wrist_z"]].to_numpy()
    start, end = _trim_reach_loop(W, off)
    np.testing.assert_array_equal(start, tt["reach_start"])
    np.testing.assert_array_equal(end, tt["reach_end"])
    n_traj = traj.groupby("trial", sort=False).size().to_numpy()
    np.testing.assert_array_equal(end - start + 1, n_traj)
    # the rule keeps a margin: thresholds are far from every frame's distance
    keep = np.concatenate([np.arange(off[k] + start[k], off[k] + end[k] + 1) for k in range(len(start))])
    sub = mk.iloc[keep]
    S = sub[["shoulder_x", "shoulder_y", "shoulder_z"]].to_numpy()
    E = sub[["elbow_x", "elbow_y", "elbow_z"]].to_numpy()
    Wk = sub[["wrist_x", "wrist_y", "wrist_z"]].to_numpy()
    R_hand = sub[[f"hand_r{r}{c}" for r in (1, 2, 3) for c in (1, 2, 3)]].to_numpy().reshape(-1, 3, 3)
    R_arm = _arm_frame(S, E, Wk)
    rel = Rotation.from_matrix(np.swapaxes(R_arm, 1, 2) @ R_hand)
    got = Rotation.from_quat(traj[QCOLS].to_numpy())
    assert (got.inv() * rel).magnitude().max() < 1e-9
    # the hand holds its start / end orientation relative to the arm at rest
    rest = mk.iloc[off[:-1]]
    R0 = _arm_frame(
        rest[["shoulder_x", "shoulder_y", "shoulder_z"]].to_numpy(),
        rest[["elbow_x", "elbow_y", "elbow_z"]].to_numpy(),
        rest[["wrist_x", "wrist_y", "wrist_z"]].to_numpy(),
    )
    Rh0 = rest[[f"hand_r{r}{c}" for r in (1, 2, 3) for c in (1, 2, 3)]].to_numpy().reshape(-1, 3, 3)
    q_first = Rotation.from_quat(traj.groupby("trial", sort=False)[QCOLS].first().to_numpy())
    rel0 = Rotation.from_matrix(np.swapaxes(R0, 1, 2) @ Rh0)
    assert (q_first.inv() * rel0).magnitude().max() < 1e-9


def test_trim_margin(data):
    """Boundary frames sit clearly inside / outside the 5% balls (robust to rounding)."""
    mk, tt = data.markers, data.truth["trials"]
    off = _offsets(mk["trial"].to_numpy())
    W = mk[["wrist_x", "wrist_y", "wrist_z"]].to_numpy()
    first, last = W[off[:-1]], W[off[1:] - 1]
    D = np.linalg.norm(last - first, axis=1)
    s = off[:-1] + tt["reach_start"].to_numpy()
    e = off[:-1] + tt["reach_end"].to_numpy()
    r_in0 = np.linalg.norm(W[s] - first, axis=1) / D
    r_out0 = np.linalg.norm(W[s + 1] - first, axis=1) / D
    r_out1 = np.linalg.norm(W[e - 1] - last, axis=1) / D
    r_in1 = np.linalg.norm(W[e] - last, axis=1) / D
    assert (r_in0 < 0.05 - 1e-4).all() and (r_out0 > 0.05 + 1e-4).all()
    assert (r_in1 < 0.05 - 1e-4).all() and (r_out1 > 0.05 + 1e-4).all()


def test_from_markers_recovers_trajectories(data):
    ts = TrajectorySet.from_markers(data.markers, trials=data.trials)  # hand_r11..r33 by default
    ref = TrajectorySet.from_frame(data.trajectories, trials=data.trials)
    assert len(ts) == len(ref)
    np.testing.assert_array_equal(ts.offsets, ref.offsets)
    got = Rotation.from_quat(ts.quat)
    assert (got.inv() * Rotation.from_quat(ref.quat)).magnitude().max() < 1e-9
    # times are from the capture start: the reach's clock duration is the same
    a, b = ts.slerp_residuals(20), ref.slerp_residuals(20)
    np.testing.assert_allclose(a.trials["duration"], b.trials["duration"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.tangent, b.tangent, atol=1e-9)


def test_exported_markers_give_the_trajectories():
    """The CSV (positions to 1 um, matrices to 1e-8) still trims to the same frames."""
    mk = pd.read_csv(os.path.join(EXPORTED, "markers.csv.gz"))
    traj = pd.read_csv(os.path.join(EXPORTED, "trajectories.csv.gz"))
    ts = TrajectorySet.from_markers(mk)
    ref = TrajectorySet.from_frame(traj)
    np.testing.assert_array_equal(ts.offsets, ref.offsets)
    got = Rotation.from_quat(ts.quat)
    assert (got.inv() * Rotation.from_quat(ref.quat)).magnitude().max() < 1e-4


# ---------------------------------------------------------------- export
def test_exported_files_equal_fresh_generation(data):
    # the files are part of the checkout: a missing file fails, it is not skipped
    assert os.path.isdir(EXPORTED), EXPORTED
    fresh = grasp_export.tables(
        {"trajectories": data.trajectories, "trials": data.trials, "subjects": data.subjects,
         "markers": data.markers, "truth": data.truth}
    )
    for name in grasp_export.FILES:
        disk = pd.read_csv(os.path.join(EXPORTED, f"{name}.csv.gz"))
        new = fresh[name]
        assert list(disk.columns) == list(new.columns), name
        assert len(disk) == len(new), name
        for col in new.columns:
            a, b = disk[col].to_numpy(), new[col].to_numpy()
            if np.issubdtype(np.asarray(b).dtype, np.floating):
                np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12, err_msg=f"{name}.{col}")
            else:
                assert (a.astype(str) == b.astype(str)).all(), f"{name}.{col}"


def test_export_is_byte_reproducible(tmp_path):
    names = ("trials", "subjects", "truth_trials")
    p1 = grasp_export.export(tmp_path / "a", names=names)
    p2 = grasp_export.export(tmp_path / "b", names=names)
    for a, b in zip(p1, p2):
        with open(a, "rb") as fa, open(b, "rb") as fb:
            assert fa.read() == fb.read()


# ---------------------------------------------------------------- calibration (Table 1)
PAPER_TABLE1 = {  # Faraway & Choe (2009), Table 1 and section 4
    "within": 0.125, "between": (0.242, 0.265), "slerp_empirical": 0.397, "slerp_average": 0.448,
    "approx_2": 0.126, "approx_3": 0.083, "approx_4": 0.049,
    "null_2": 0.296, "null_4": 0.294, "null_average": 0.288,
    "subject_2": 0.281, "subject_4": 0.298, "task_2": 0.251, "task_4": 0.278,
}


def _table1(data):
    """Table 1 measures written out with numpy on the package's slerp residuals."""
    from orientreg.bezier import eval_bezier, fit_bezier

    ts = TrajectorySet.from_frame(data.trajectories, trials=data.trials)
    Z = ts.slerp_residuals(50, speed="empirical").tangent
    Za = ts.slerp_residuals(50, speed="average").tangent
    tr = ts.trials
    dist = lambda a, b: np.linalg.norm(a - b, axis=-1).max(axis=-1)  # noqa: E731

    def group_mean(X, labels):
        codes, uniq = pd.factorize(labels)
        sums = np.zeros((len(uniq),) + X.shape[1:])
        np.add.at(sums, codes, X)
        return (sums / np.bincount(codes).reshape((-1,) + (1,) * (X.ndim - 1)))[codes], codes

    out = {}
    cell = (tr["subject"] + "|" + tr["task"]).to_numpy()
    cm, codes = group_mean(Z, cell)
    pair = np.bincount(codes)[codes] == 2
    _, first = np.unique(codes[pair], return_index=True)
    out["within"] = np.median(dist(Z, cm)[pair][first])
    tm, tcodes = group_mean(Z, tr["task"].to_numpy())
    dt = dist(Z, tm)
    out["between"] = np.median([np.median(dt[tcodes == j]) for j in range(tcodes.max() + 1)])
    out["slerp_empirical"] = np.median(dist(Z, 0.0))
    out["slerp_average"] = np.median(dist(Za, 0.0))
    out["null_average"] = np.median(dist(Z, Z.mean(axis=0)))
    for d in (2, 3, 4):
        P = fit_bezier(Z, d)
        out[f"approx_{d}"] = np.median(dist(Z, eval_bezier(P, 50)))
        out[f"null_{d}"] = np.median(dist(Z, eval_bezier(P.mean(axis=0), 50)))
        out[f"subject_{d}"] = np.median(dist(Z, eval_bezier(group_mean(P, tr["subject"].to_numpy())[0], 50)))
        out[f"task_{d}"] = np.median(dist(Z, eval_bezier(group_mean(P, tr["task"].to_numpy())[0], 50)))
    return out


def test_calibrated_to_table1(data):
    got = _table1(data)
    for key, paper in PAPER_TABLE1.items():
        lo, hi = (min(paper), max(paper)) if isinstance(paper, tuple) else (paper, paper)
        assert 0.9 * hi <= got[key] <= 1.1 * lo, (key, got[key], paper)
    # the paper's orderings
    assert got["within"] < got["between"] < got["slerp_empirical"] < got["slerp_average"]
    assert got["task_2"] < got["subject_2"] < got["null_2"]
    assert got["approx_2"] > got["approx_3"] > got["approx_4"]


def test_error_table_reproduces_calibration(data):
    """The package's error_table gives the same Table 1 as the measures above."""
    from orientreg import diagnostics

    ts = TrajectorySet.from_frame(data.trajectories, trials=data.trials)
    frame = diagnostics.error_table(ts, degrees=(2, 3, 4)).frame
    ours = _table1(data)
    single = {"Within Subject": "within", "Between Subject": "between", "Slerp - Empirical": "slerp_empirical",
              "Slerp - Average": "slerp_average", "Null Average": "null_average"}
    for row, key in single.items():
        assert frame.loc[row, "Error"] == pytest.approx(ours[key], abs=1e-12), row
    for row, key in (("Approximation", "approx"), ("Null", "null"), ("Subject Predictor", "subject"),
                     ("Task Predictor", "task")):
        for d in (2, 3, 4):
            assert frame.loc[row, f"d = {d}"] == pytest.approx(ours[f"{key}_{d}"], abs=1e-12), (row, d)



class TestWheelchair:
    def test_load_is_the_shipped_file_with_its_licence(self):
        pytest.importorskip("ezc3d")
        from pathlib import Path

        from orientreg.datasets import wheelchair

        data = wheelchair.load()
        assert data.markers.attrs["n_frames"] == 700 and data.markers["marker"].nunique() == 41
        here = Path(data.path).parent
        assert (here / "LICENSE.txt").read_text().count("Apache License") >= 1
        assert "Chénier" in (here / "NOTICE.txt").read_text(encoding="utf-8")
        for key in ("TITLE", "SOURCE", "COPYRIGHT"):
            assert "kineticstoolkit" in (data[key] + data.SOURCE) and data[key].strip()
        assert "Apache" in data.COPYRIGHT and "Apache" in data.SOURCE
        sel = wheelchair.load(markers=list(data.clusters["R"][1]))
        assert list(sel.markers["marker"].cat.categories) == ["GloveR1", "GloveR2", "GloveR3"]
