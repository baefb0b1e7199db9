"""Tests of orientreg.diagnostics: closed forms, plain per-trial loops, refit-per-fold CV."""

import numpy as np
import pandas as pd
import patsy
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from orientreg import _errors
from orientreg import diagnostics as dg
from orientreg.bezier import bernstein, eval_bezier, fit_bezier
from orientreg.residuals import SlerpResiduals

ROWS = [
    "Within Subject", "Between Subject", "Slerp - Empirical", "Slerp - Average",
    "Approximation", "Null", "Null Average", "Subject Predictor", "Task Predictor",
]


# ---------------------------------------------------------------------------
# data


def closed_form():
    """Degree-2 curves C_l(u) = P_l 2u(1-u) on a 5-point grid.

    Each curve peaks at u = 1/2 with value P_l / 2, so the distance between
    two of them (or to the curve of a mean of control points) is |dP| / 2, and
    a Bezier fit of degree 2, 3 or 4 reproduces them exactly.
    """
    P = np.array([
        [0.2, 0.0, 0.0], [0.6, 0.0, 0.0],           # (A, 1): a replicate pair
        [0.0, 0.4, 0.0],                            # (A, 2): single
        [0.4, 0.0, 0.0], [0.4, 0.3, 0.0],           # (B, 1): a replicate pair
        [0.0, 0.8, 0.0], [0.0, 0.2, 0.0], [0.0, 0.5, 0.0],  # (B, 2): three trials
    ])
    trials = pd.DataFrame(
        {"subject": list("AAABBBBB"), "task": [1, 1, 2, 1, 1, 2, 2, 2]},
        index=pd.Index([f"t{i}" for i in range(8)], name="trial"),
    )
    Z = eval_bezier(P[:, None, :], np.linspace(0, 1, 5))
    return SlerpResiduals(Z, trials=trials), P


def random_study(n_subjects=4, n_tasks=5, n_points=21, seed=0):
    """Noisy curves with subject and task effects, unbalanced cells (0-3 trials)."""
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(n_subjects):
        for j in range(n_tasks):
            for _ in range(rng.integers(0, 4)):
                rows.append((f"s{s}", f"k{j}"))
    trials = pd.DataFrame(rows, columns=["subject", "task"])
    trials["x"] = rng.normal(size=len(trials))
    trials.index = pd.Index([f"r{i:03d}" for i in range(len(trials))], name="trial")
    n = len(trials)
    t = np.linspace(0, 1, n_points)
    subj = rng.normal(0, 0.1, (n_subjects, 3, 3))
    task = rng.normal(0, 0.1, (n_tasks, 3, 3))
    s_idx = trials["subject"].str[1:].astype(int).to_numpy()
    j_idx = trials["task"].str[1:].astype(int).to_numpy()
    P = subj[s_idx] + task[j_idx] + rng.normal(0, 0.05, (n, 3, 3))
    Z = eval_bezier(P, t) + rng.normal(0, 0.02, (n, n_points, 3)) * np.sin(np.pi * t)[:, None]
    return SlerpResiduals(Z, t=t, trials=trials)


def loop_dist(a, b):
    """Plain distance of two curves, one grid point at a time."""
    return max(float(np.sqrt(sum((a[k, c] - b[k, c]) ** 2 for c in range(3))))
               for k in range(a.shape[0]))


class FakeTrajectories:
    """Stands in for a TrajectorySet: gives residuals at two speeds."""

    def __init__(self, emp, avg):
        self.emp, self.avg, self.calls = emp, avg, []

    def slerp_residuals(self, n_points=50, speed="empirical"):
        self.calls.append((n_points, speed))
        return {"empirical": self.emp, "average": self.avg}[speed]


# ---------------------------------------------------------------------------
# curve distance


def test_curve_distance_hand_example():
    a = np.zeros((4, 3))
    b = np.zeros((4, 3))
    a[1] = [0.3, 0.4, 0.0]
    b[2] = [0.0, 0.0, 0.2]
    assert dg.curve_distance(a, b) == pytest.approx(0.5, abs=1e-15)
    assert dg.curve_distance(b) == pytest.approx(0.2, abs=1e-15)
    out = dg.curve_distance(np.stack([a, b]), a)  # broadcast
    assert out.shape == (2,)
    np.testing.assert_allclose(out, [0.0, 0.5], atol=1e-15)


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_curve_distance_is_a_metric_and_matches_loop(seed):
    rng = np.random.default_rng(seed)
    a, b, c = rng.normal(size=(3, 6, 3))
    assert dg.curve_distance(a, b) == pytest.approx(loop_dist(a, b), abs=1e-14)
    assert dg.curve_distance(a, b) == dg.curve_distance(b, a)
    assert dg.curve_distance(a, c) <= dg.curve_distance(a, b) + dg.curve_distance(b, c) + 1e-14


def test_curve_distance_bad_shape():
    with pytest.raises(ValueError, match="n_points, 3"):
        dg.curve_distance(np.zeros((4, 2)))


# ---------------------------------------------------------------------------
# every measure in closed form


def test_measures_closed_form():
    sr, P = closed_form()
    half = lambda v: np.linalg.norm(v, axis=-1) / 2  # noqa: E731  |dP| * max B_1^2
    # replicate pairs (A, 1) and (B, 1): |P1 - P2| / 2 from the mean, times 1/2
    assert dg.within_subject_error(sr) == pytest.approx(np.median([0.4 / 4, 0.3 / 4]), abs=1e-15)
    # task 1: trials 0, 1, 3, 4; task 2: trials 2, 5, 6, 7
    m1, m2 = P[[0, 1, 3, 4]].mean(0), P[[2, 5, 6, 7]].mean(0)
    between = np.median([np.median(half(P[[0, 1, 3, 4]] - m1)), np.median(half(P[[2, 5, 6, 7]] - m2))])
    assert dg.between_subject_error(sr) == pytest.approx(between, abs=1e-15)
    assert dg.slerp_error(sr) == pytest.approx(np.median(half(P)), abs=1e-15)
    null = np.median(half(P - P.mean(0)))
    for d in (2, 3, 4):
        assert dg.approximation_error(sr, d) == pytest.approx(0.0, abs=1e-14)
        assert dg.null_error(sr, d) == pytest.approx(null, abs=1e-14)
    assert dg.null_average_error(sr) == pytest.approx(null, abs=1e-15)
    subj = np.r_[np.repeat([P[:3].mean(0)], 3, 0), np.repeat([P[3:].mean(0)], 5, 0)]
    assert dg.group_mean_error(sr, "subject", 2) == pytest.approx(np.median(half(P - subj)), abs=1e-14)
    task = np.where(sr.trials["task"].to_numpy()[:, None] == 1, m1, m2)
    assert dg.group_mean_error(sr, "task", 3) == pytest.approx(np.median(half(P - task)), abs=1e-14)
    assert dg.model_error(sr, "~ C(task)", 4) == pytest.approx(np.median(half(P - task)), abs=1e-14)
    # fitted control points from elsewhere: the task means themselves
    assert dg.model_error(sr, task[:, None, :]) == pytest.approx(np.median(half(P - task)), abs=1e-15)


def test_null_cv_closed_form():
    sr, P = closed_form()
    half = lambda v: np.linalg.norm(v, axis=-1) / 2  # noqa: E731
    # leave one subject out: A's trials predicted by B's mean and vice versa
    pred = np.r_[np.repeat([P[3:].mean(0)], 3, 0), np.repeat([P[:3].mean(0)], 5, 0)]
    want = np.median(half(P - pred))
    assert dg.null_error(sr, 2, cv="subject") == pytest.approx(want, abs=1e-14)
    assert dg.null_average_error(sr, cv="subject") == pytest.approx(want, abs=1e-14)
    assert dg.model_error(sr, "~ 1", 2, cv="subject") == pytest.approx(want, abs=1e-14)


def test_closed_form_table():
    sr, P = closed_form()
    tab = dg.error_table(FakeTrajectories(sr, sr), degrees=(2, 3, 4))
    f = tab.frame
    assert f.loc["Within Subject", "Error"] == pytest.approx(0.0875, abs=1e-15)
    assert f.loc["Slerp - Average", "Error"] == f.loc["Slerp - Empirical", "Error"]
    np.testing.assert_allclose(f.loc["Approximation", ["d = 2", "d = 3", "d = 4"]], 0.0, atol=1e-14)
    assert dict(tab.counts) == {"trials": 8, "subjects": 2, "tasks": 2, "replicate cells": 2}


# ---------------------------------------------------------------------------
# against plain per-trial loops


def loop_measures(sr, degrees):
    """Table 1 written the plain way: one trial at a time."""
    Z, t, tr = sr.tangent, sr.t, sr.trials
    n = len(Z)
    subj, task = tr["subject"].tolist(), tr["task"].tolist()
    out = {}
    cells = {}
    for i in range(n):
        cells.setdefault((subj[i], task[i]), []).append(i)
    within = [loop_dist(Z[m[0]], (Z[m[0]] + Z[m[1]]) / 2) for m in cells.values() if len(m) == 2]
    out["Within Subject"] = np.median(within)
    per_task = []
    for j in sorted(set(task)):
        members = [i for i in range(n) if task[i] == j]
        mean = sum(Z[i] for i in members) / len(members)
        per_task.append(np.median([loop_dist(Z[i], mean) for i in members]))
    out["Between Subject"] = np.median(per_task)
    out["Slerp"] = np.median([loop_dist(Z[i], np.zeros_like(Z[i])) for i in range(n)])
    mean_curve = sum(Z) / n
    out["Null Average"] = np.median([loop_dist(Z[i], mean_curve) for i in range(n)])
    for d in degrees:
        X = bernstein(t[1:-1], d)[:, 1:-1]
        B = bernstein(t, d)[:, 1:-1]
        Ps = [np.linalg.lstsq(X, Z[i, 1:-1], rcond=None)[0] for i in range(n)]
        out["Approximation", d] = np.median([loop_dist(Z[i], B @ Ps[i]) for i in range(n)])
        Pbar = sum(Ps) / n
        out["Null", d] = np.median([loop_dist(Z[i], B @ Pbar) for i in range(n)])
        for name, lab in (("Subject Predictor", subj), ("Task Predictor", task)):
            errs = []
            for i in range(n):
                members = [k for k in range(n) if lab[k] == lab[i]]
                errs.append(loop_dist(Z[i], B @ (sum(Ps[k] for k in members) / len(members))))
            out[name, d] = np.median(errs)
    return out


def test_measures_match_plain_loop():
    sr = random_study(seed=3)
    want = loop_measures(sr, (2, 3, 4))
    assert dg.within_subject_error(sr) == pytest.approx(want["Within Subject"], abs=1e-12)
    assert dg.between_subject_error(sr) == pytest.approx(want["Between Subject"], abs=1e-12)
    assert dg.slerp_error(sr) == pytest.approx(want["Slerp"], abs=1e-12)
    assert dg.null_average_error(sr) == pytest.approx(want["Null Average"], abs=1e-12)
    tab = dg.error_table(sr, degrees=(2, 3, 4))
    for d in (2, 3, 4):
        assert dg.approximation_error(sr, d) == pytest.approx(want["Approximation", d], abs=1e-12)
        assert dg.null_error(sr, d) == pytest.approx(want["Null", d], abs=1e-12)
        for row, col in (("Subject Predictor", "subject"), ("Task Predictor", "task")):
            assert dg.group_mean_error(sr, col, d) == pytest.approx(want[row, d], abs=1e-12)
            assert tab.frame.loc[row, f"d = {d}"] == pytest.approx(want[row, d], abs=1e-12)
            # least squares on the factor gives the same group means
            assert dg.model_error(sr, f"~ C({col})", d) == pytest.approx(want[row, d], abs=1e-12)
        assert tab.frame.loc["Approximation", f"d = {d}"] == pytest.approx(want["Approximation", d], abs=1e-12)
        assert tab.frame.loc["Null", f"d = {d}"] == pytest.approx(want["Null", d], abs=1e-12)
    for row in ("Within Subject", "Between Subject", "Null Average"):
        assert tab.frame.loc[row, "Error"] == pytest.approx(want[row], abs=1e-12)
    assert tab.frame.loc["Slerp - Empirical", "Error"] == pytest.approx(want["Slerp"], abs=1e-12)


def test_group_labels_as_arrays_and_column_names_agree():
    sr = random_study(seed=4)
    a = dg.group_mean_error(sr, "task", 3)
    b = dg.group_mean_error(sr.tangent, sr.trials["task"].to_numpy(), 3)
    assert a == b
    assert dg.within_subject_error(sr.tangent, sr.trials["subject"].to_numpy(),
                                   sr.trials["task"].to_numpy()) == dg.within_subject_error(sr)


# ---------------------------------------------------------------------------
# cross-validation against a refit-per-fold loop


def refit_cv(sr, formula, d, folds):
    """Plain refit per fold: fit on the other folds, predict the held-out ones."""
    Z, t, tr = sr.tangent, sr.t, sr.trials
    X = patsy.dmatrix(formula, tr, return_type="matrix")
    X = np.asarray(X)
    P = fit_bezier(Z, d, t).reshape(len(Z), -1)
    B = bernstein(t, d)[:, 1:-1]
    pred = np.empty_like(P)
    for f in np.unique(folds):
        test = folds == f
        coef = np.linalg.lstsq(X[~test], P[~test], rcond=None)[0]
        pred[test] = X[test] @ coef
    errs = [loop_dist(Z[i], B @ pred[i].reshape(d - 1, 3)) for i in range(len(Z))]
    return np.median(errs)


def refit_group_cv(sr, group, d, folds):
    """Plain per-trial loop: the mean of the trial's group over the other folds."""
    Z, t, tr = sr.tangent, sr.t, sr.trials
    lab = np.zeros(len(Z)) if group is None else tr[group].to_numpy()
    P = fit_bezier(Z, d, t)
    B = bernstein(t, d)[:, 1:-1]
    errs = []
    for i in range(len(Z)):
        train = [k for k in range(len(Z)) if folds[k] != folds[i] and lab[k] == lab[i]]
        errs.append(loop_dist(Z[i], B @ (sum(P[k] for k in train) / len(train))))
    return np.median(errs)


@pytest.mark.parametrize("cv", ["subject", "task", 5])
def test_cv_table_matches_refit_loop(cv):
    sr = random_study(seed=1)
    models = {"Task + x": "~ C(task) + x", "Linear x": "~ x"}
    tab = dg.error_table(sr, degrees=(2, 3), models=models, cv=cv, seed=7)
    tr = sr.trials
    folds = (dg.cv_folds(len(tr), 5, seed=7) if isinstance(cv, int)
             else pd.factorize(tr[cv])[0])
    for d in (2, 3):
        col = f"d = {d}"
        assert tab.cv_frame.loc["Null", col] == pytest.approx(refit_cv(sr, "1", d, folds), abs=1e-12)
        assert tab.cv_frame.loc["Null", col] == pytest.approx(refit_group_cv(sr, None, d, folds), abs=1e-12)
        for name, f in models.items():
            if cv == "task" and "task" in f:  # every task level is held out once
                assert np.isnan(tab.cv_frame.loc[name, col])
                assert any(f"{f!r}: not estimable under leave one task out; leaving out 'k0'"
                           in note for note in tab.notes)
                continue
            assert tab.cv_frame.loc[name, col] == pytest.approx(refit_cv(sr, f, d, folds), abs=1e-12)
        for row, g in (("Subject Predictor", "subject"), ("Task Predictor", "task")):
            if g == cv:
                assert np.isnan(tab.cv_frame.loc[row, col])
            else:
                assert tab.cv_frame.loc[row, col] == pytest.approx(refit_group_cv(sr, g, d, folds), abs=1e-12)
                assert tab.cv_frame.loc[row, col] == pytest.approx(
                    refit_cv(sr, f"C({g})", d, folds), abs=1e-12)
    # Null Average: the mean curve of the other folds
    Z = sr.tangent
    errs = [loop_dist(Z[i], Z[folds != folds[i]].mean(0)) for i in range(len(Z))]
    assert tab.cv_frame.loc["Null Average", "Error"] == pytest.approx(np.median(errs), abs=1e-12)
    # only the model rows are cross-validated
    for row in ("Within Subject", "Between Subject", "Slerp - Empirical", "Slerp - Average",
                "Approximation"):
        assert tab.cv_frame.loc[row].isna().all()


def test_cv_rank_deficient_design_matches_refit_loop():
    sr = random_study(seed=2)
    sr.trials["x2"] = 2.0 * sr.trials["x"]  # a duplicated column: the design has lower rank
    folds = dg.cv_folds(len(sr), 4, seed=0)
    got = dg.model_error(sr, "~ x + x2", 2, cv=folds)
    assert got == pytest.approx(refit_cv(sr, "x + x2", 2, folds), abs=1e-12)
    assert got == pytest.approx(dg.model_error(sr, "~ x", 2, cv=folds), abs=1e-12)


def test_unseen_level_is_not_applicable_not_faked():
    sr = random_study(seed=1)
    with pytest.raises(dg.NotApplicableError, match=r"C\(subject\).*leave one subject out"):
        dg.model_error(sr, "~ C(subject)", 2, cv="subject")
    with pytest.raises(dg.NotApplicableError, match="not applicable under leave one subject out"):
        dg.group_mean_error(sr, "subject", 2, cv="subject")
    tab = dg.compare_models(sr, {"subject": "~ C(subject)", "null": "~ 1"}, degrees=(2,), cv="subject")
    assert np.isnan(tab.cv_frame.loc["subject", "d = 2"])
    assert np.isfinite(tab.cv_frame.loc["null", "d = 2"])
    assert np.isfinite(tab.frame.loc["subject", "d = 2"])
    assert any("C(subject)" in note for note in tab.notes)
    assert "C(subject)" in tab.summary().as_text()


def test_compare_models_matches_model_error():
    sr = random_study(seed=5)
    models = {"null": "~ 1", "task": "~ C(task)", "x": "~ x"}
    tab = dg.compare_models(sr, models, degrees=(2, 4), cv=3, seed=11)
    assert list(tab.frame.index) == list(models)
    assert list(tab.in_sample.columns) == ["d = 2", "d = 4"]
    # .frame: the cross-validated columns beside the in-sample ones, .cv_frame kept
    assert list(tab.frame.columns) == ["d = 2", "d = 4", "d = 2 CV", "d = 4 CV"]
    assert tab.frame[["d = 2 CV", "d = 4 CV"]].to_numpy().tolist() == tab.cv_frame.to_numpy().tolist()
    for name, f in models.items():
        for d in (2, 4):
            assert tab.frame.loc[name, f"d = {d}"] == pytest.approx(dg.model_error(sr, f, d), abs=1e-15)
            assert tab.cv_frame.loc[name, f"d = {d}"] == pytest.approx(
                dg.model_error(sr, f, d, cv=3, seed=11), abs=1e-15)


# ---------------------------------------------------------------------------
# the table object


def test_table_rows_columns_and_nan_pattern():
    sr = random_study(seed=6)
    avg = SlerpResiduals(sr.tangent * 1.5, t=sr.t, trials=sr.trials)
    fake = FakeTrajectories(sr, avg)
    tab = dg.error_table(fake, degrees=(2, 3), n_points=21, models={"Height": "~ x"})
    assert fake.calls == [(21, "empirical"), (21, "average")]
    assert list(tab.frame.index) == ROWS + ["Height"]
    assert list(tab.frame.columns) == ["Error", "d = 2", "d = 3"]
    assert tab.frame.shape == tab.cv_frame.shape
    single = ["Within Subject", "Between Subject", "Slerp - Empirical", "Slerp - Average", "Null Average"]
    assert tab.frame.loc[single, "Error"].notna().all()
    assert tab.frame.loc[single, ["d = 2", "d = 3"]].isna().all().all()
    per_d = ["Approximation", "Null", "Subject Predictor", "Task Predictor", "Height"]
    assert tab.frame.loc[per_d, "Error"].isna().all()
    assert tab.frame.loc[per_d, ["d = 2", "d = 3"]].notna().all().all()
    assert tab.cv_frame.isna().all().all() and tab.cv is None
    assert tab.frame.loc["Slerp - Average", "Error"] == pytest.approx(dg.slerp_error(avg), abs=0)
    assert tab.notes == []


def test_table_from_residuals_notes_missing_average():
    sr = random_study(seed=6)
    tab = dg.error_table(sr, degrees=(2,))
    assert np.isnan(tab.frame.loc["Slerp - Average", "Error"])
    assert any("Slerp - Average" in n for n in tab.notes)


def test_no_replicates_gives_note():
    sr = random_study(seed=6)
    tr = sr.trials.copy()
    tr["subject"] = [f"u{i}" for i in range(len(tr))]  # every cell a single trial
    sr1 = SlerpResiduals(sr.tangent, t=sr.t, trials=tr)
    with pytest.raises(dg.NotApplicableError, match="exactly two"):
        dg.within_subject_error(sr1)
    tab = dg.error_table(sr1, degrees=(2,))
    assert np.isnan(tab.frame.loc["Within Subject", "Error"])
    assert tab.counts["replicate cells"] == 0
    assert any("exactly two" in n for n in tab.notes)


def test_summary_three_formats():
    sr = random_study(seed=7)
    tab = dg.error_table(sr, degrees=(2, 3, 4), cv="subject", models={"x": "~ x"})
    smry = tab.summary()
    text, latex, html = smry.as_text(), smry.as_latex(), smry.as_html()
    for out in (text, latex, html):
        assert "Median of maximum prediction errors" in out
        assert "Task Predictor" in out and "d = 4" in out
        assert "leave one subject out" in out
        assert f"{tab.frame.loc['Null', 'd = 2']:.3f}" in out
        assert f"{tab.cv_frame.loc['Null', 'd = 2']:.3f}" in out
    assert "\\begin{tabular}" in latex
    assert "<table" in html
    assert tab._repr_html_() == html
    assert str(tab) == text
    assert "nan" not in text.lower()
    assert "In sample" in text and "Out of sample: leave one subject out" in text


def test_inputs_not_modified():
    sr = random_study(seed=8)
    Z0, tr0 = sr.tangent.copy(), sr.trials.copy()
    dg.error_table(sr, degrees=(2, 3), cv=3, models={"x": "~ x"})
    dg.compare_models(sr, {"x": "~ C(task) + x"}, cv="task")
    np.testing.assert_array_equal(sr.tangent, Z0)
    pd.testing.assert_frame_equal(sr.trials, tr0)


def test_bad_input_messages():
    sr = random_study(seed=9)
    with pytest.raises(ValueError, match="'pod' not in the trial table"):
        dg.error_table(sr, task="pod")
    with pytest.raises(ValueError, match="degree"):
        dg.error_table(sr, degrees=(0,))
    with pytest.raises(ValueError, match="2 <= k"):
        dg.error_table(sr, cv=1)
    with pytest.raises(ValueError, match="formula '~ height'"):
        dg.compare_models(sr, {"h": "~ height"})
    with pytest.raises(ValueError, match="distinct"):
        dg.error_table(sr, models={"Null": "~ 1"})
    tr = sr.trials.copy()
    tr.loc["r002", "subject"] = None
    with pytest.raises(ValueError, match=r"subject is missing for trials \['r002'\]"):
        dg.within_subject_error(SlerpResiduals(sr.tangent, t=sr.t, trials=tr))
    with pytest.raises(ValueError, match="TrajectorySet"):
        dg.error_table(np.zeros((3, 5, 3)))
    with pytest.raises(ValueError, match="cv needs a formula"):
        dg.model_error(sr, np.zeros((len(sr), 1, 3)), cv=3)


# ---------------------------------------------------------------------------
# tangent-space distortion


def scipy_gap(r, phi, s):
    """The gap between the two slerps, computed with scipy.spatial.transform."""
    v1 = np.array([r, 0.0, 0.0])
    v2 = r * np.array([np.cos(phi), np.sin(phi), 0.0])
    sphere = Slerp([0.0, 1.0], Rotation.from_rotvec([v1, v2]))([s])[0]
    tangent = Rotation.from_rotvec((1 - s) * v1 + s * v2)
    return (sphere.inv() * tangent).magnitude()


@pytest.mark.parametrize("r", [0.3, 0.8, 1.2])
def test_tangent_distortion_against_scipy(r):
    value, phi, s = dg.tangent_distortion(r, return_config=True)
    assert scipy_gap(r, phi, s) == pytest.approx(value, rel=1e-9)
    # random configurations in 3D (not only in a plane) never beat it
    rng = np.random.default_rng(0)
    v = rng.normal(size=(400, 2, 3))
    v *= r / np.linalg.norm(v, axis=-1, keepdims=True)
    u = rng.uniform(size=400)
    rots = Rotation.from_rotvec(v.reshape(-1, 3))
    gaps = []
    for k in range(400):
        sph = Slerp([0.0, 1.0], rots[2 * k: 2 * k + 2])([u[k]])[0]
        tan = Rotation.from_rotvec((1 - u[k]) * v[k, 0] + u[k] * v[k, 1])
        gaps.append((sph.inv() * tan).magnitude())
    assert max(gaps) <= value * (1 + 1e-9)
    assert max(gaps) >= 0.8 * value  # the random search comes close to the maximum


def test_tangent_distortion_small_radius_is_cubic_and_vectorised():
    r = np.array([0.0, 0.01, 0.02, 0.04])
    out = dg.tangent_distortion(r)
    assert out.shape == (4,)
    assert out[0] == 0.0
    np.testing.assert_allclose(out[2:] / out[1:-1], 8.0, rtol=2e-3)
    with pytest.raises(ValueError, match=r"\[0, pi\]"):
        dg.tangent_distortion(4.0)


def test_distortion_report():
    sr = random_study(seed=10)
    rep = dg.distortion_report(sr, quantiles=(0.5, 0.9, 1.0))
    sizes = [loop_dist(z, np.zeros_like(z)) for z in sr.tangent]
    assert list(rep.index) == ["median", "90%", "max"]
    np.testing.assert_allclose(rep["radius"], np.quantile(sizes, [0.5, 0.9, 1.0]), atol=1e-15)
    np.testing.assert_allclose(rep["distortion"], dg.tangent_distortion(rep["radius"].to_numpy()))
    np.testing.assert_allclose(rep["distortion (deg)"], np.degrees(rep["distortion"]))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(8, 30), st.integers(2, 5),
       st.sampled_from(["~ 1", "~ x", "~ C(g)", "~ C(g) * x", "~ C(g) + C(h)"]))
def test_block_deletion_equals_refit_per_fold(seed, n, k, formula):
    rng = np.random.default_rng(seed)
    trials = pd.DataFrame({"x": rng.normal(size=n), "g": rng.integers(0, 3, n),
                           "h": rng.integers(0, 2, n)})
    Z = eval_bezier(rng.normal(0, 0.2, (n, 2, 3)), 9) + rng.normal(0, 0.01, (n, 9, 3))
    sr = SlerpResiduals(Z, trials=trials)
    folds = dg.cv_folds(n, k, seed=seed % 1000)
    X = np.asarray(patsy.dmatrix(formula.lstrip("~ "), trials))
    full = np.linalg.matrix_rank(X)
    if any(np.linalg.matrix_rank(X[folds != f]) < full for f in range(k)):
        with pytest.raises(dg.NotApplicableError, match="not estimable"):
            dg.model_error(sr, formula, 3, cv=folds)
    else:
        got = dg.model_error(sr, formula, 3, cv=folds)
        assert got == pytest.approx(refit_cv(sr, formula.lstrip("~ "), 3, folds), abs=1e-10)


@pytest.mark.parametrize("n_points", [3, 4])
def test_too_few_grid_points_for_the_degrees(n_points):
    rng = np.random.default_rng(n_points)
    Z = rng.normal(size=(7, n_points, 3))
    t = np.linspace(0, 1, n_points)
    with pytest.raises(ValueError, match="cannot be determined"):
        dg.error_table(SlerpResiduals(Z, t=t, trials=pd.DataFrame(
            {"subject": [1] * 7, "task": [1] * 7})), degrees=(2, 3, 4))


def test_blocked_distance_pass_spans_blocks(monkeypatch):
    monkeypatch.setattr(_errors, "CHUNK", 7)  # several blocks, a ragged last one
    sr = random_study(seed=11)
    want = loop_measures(sr, (2,))
    assert dg.null_error(sr, 2) == pytest.approx(want["Null", 2], abs=1e-12)
    assert dg.between_subject_error(sr) == pytest.approx(want["Between Subject"], abs=1e-12)
    tab = dg.error_table(sr, degrees=(2,))
    assert tab.frame.loc["Task Predictor", "d = 2"] == pytest.approx(want["Task Predictor", 2], abs=1e-12)


# ---------------------------------------------------------------------------
# with a real TrajectorySet


def test_error_table_from_trajectory_set_closed_form():
    """Trials that return to their start: the slerp is the identity at any speed,
    so the residual is the trajectory itself, known in closed form."""
    from orientreg import quaternion as oq
    from orientreg.trajectory import TrajectorySet

    sr, P = closed_form()
    n_frames = 5  # frames at relative times 0, 1/4, ..., 1: the grid itself
    curves = sr.tangent  # (8, 5, 3), P_l 2u(1-u)
    quat = oq.expmap(curves.reshape(-1, 3))
    time = np.tile(np.linspace(0.0, 0.4, n_frames), len(P))
    ts = TrajectorySet(quat, time, np.arange(len(P) + 1) * n_frames, trials=sr.trials)
    tab = dg.error_table(ts, degrees=(2, 3, 4), n_points=n_frames, cv="subject")
    want = dg.error_table(sr, degrees=(2, 3, 4), cv="subject")
    pd.testing.assert_frame_equal(tab.cv_frame, want.cv_frame, atol=1e-12, rtol=0)
    rows = [r for r in ROWS if r != "Slerp - Average"]
    pd.testing.assert_frame_equal(tab.frame.loc[rows], want.frame.loc[rows], atol=1e-12, rtol=0)
    half = np.median(np.linalg.norm(P, axis=1) / 2)
    assert tab.frame.loc["Slerp - Average", "Error"] == pytest.approx(half, abs=1e-12)
    assert tab.frame.loc["Slerp - Empirical", "Error"] == pytest.approx(half, abs=1e-12)


def rotating_set(n_trials, n_frames, seed, end_scale=0.5, k=2, wobble_scale=0.2, trials=None):
    """Trajectories of equal length: slerp at speed u**p times a Bezier wobble.

    Returns the TrajectorySet and its quaternions (n_trials, n_frames, 4).
    """
    from orientreg import quaternion as oq
    from orientreg.trajectory import TrajectorySet

    rng = np.random.default_rng(seed)
    u = np.linspace(0, 1, n_frames)
    start = oq.expmap(rng.normal(0, 0.5, (n_trials, 3)))
    end = oq.expmap(rng.normal(0, end_scale, (n_trials, 3)))
    speed = u[None, :] ** rng.uniform(0.6, 1.6, (n_trials, 1))
    wobble = eval_bezier(rng.normal(0, wobble_scale, (n_trials, k, 3)), u)
    q = oq.qmul(oq.slerp(start[:, None], end[:, None], speed), oq.expmap(wobble))
    ts = TrajectorySet(q.reshape(-1, 4), np.tile(u, n_trials),
                       np.arange(n_trials + 1) * n_frames, trials=trials)
    return ts, q


def test_error_table_from_rotating_trajectory_set():
    trials = pd.DataFrame({"subject": np.repeat(["a", "b", "c"], 4), "task": [1, 1, 2, 2] * 3})
    ts, _ = rotating_set(12, 30, seed=12, trials=trials)
    tab = dg.error_table(ts, degrees=(2, 3), n_points=25)
    emp = ts.slerp_residuals(n_points=25, speed="empirical")
    avg = ts.slerp_residuals(n_points=25, speed="average")
    assert tab.frame.loc["Slerp - Average", "Error"] == pytest.approx(dg.slerp_error(avg), abs=0)
    assert tab.frame.loc["Slerp - Empirical", "Error"] == pytest.approx(dg.slerp_error(emp), abs=1e-15)
    assert tab.frame.loc["Null", "d = 3"] == pytest.approx(dg.null_error(emp, 3), abs=1e-15)
    assert tab.counts["replicate cells"] == 6


@pytest.mark.parametrize("formula", ["~ x", "~ C(task) + x"])
def test_leave_one_out_matches_refit_loop(formula):
    sr = random_study(seed=13)
    folds = np.arange(len(sr))  # every block smaller than the design's rank
    got = dg.model_error(sr, formula, 2, cv=folds)
    assert got == pytest.approx(refit_cv(sr, formula.lstrip("~ "), 2, folds), abs=1e-12)
    # and the k-fold route with k = n trials agrees
    assert dg.model_error(sr, formula, 2, cv=len(sr)) == pytest.approx(got, abs=1e-12)


def test_not_applicable_notes_name_the_levels():
    # the table's notes name the subject and task labels, not integer codes
    sr = random_study(seed=1)
    for cv, row, level in (("subject", "Subject Predictor", "'s0'"), ("task", "Task Predictor", "'k0'")):
        tab = dg.error_table(sr, degrees=(2,), cv=cv)
        (note,) = [n for n in tab.notes if n.startswith(row)]
        assert f"leave one {cv} out" in note and level in note
        assert "'0'" not in note


def test_model_formulas_fail_as_in_the_regression():
    # a left-hand side used to be dropped silently; formulas now go through the
    # regression's formula layer and fail with the same messages
    from orientreg.model import BezierRegression

    sr = random_study(seed=3)
    tr = sr.trials.copy()
    tr.loc["r004", "x"] = np.nan
    bad = SlerpResiduals(sr.tangent, t=sr.t, trials=tr)
    for data, formula, pattern in ((sr, "y ~ x", "left-hand side"),
                                   (sr, "~ weight", "refers to 'weight'"),
                                   (bad, "~ x", r"'x'.*missing values.*r004")):
        with pytest.raises(ValueError, match=pattern):
            BezierRegression.from_formula(formula, data)
        with pytest.raises(ValueError, match=pattern):
            dg.error_table(data, degrees=(2,), models={"m": formula})
        with pytest.raises(ValueError, match=pattern):
            dg.model_error(data, formula, 2)


def test_one_curve_distance_for_the_package():
    from orientreg import bezier

    assert dg.curve_distance is bezier.curve_distance


def test_slerp_rows_of_a_trajectory_set_against_scipy():
    # the two slerp rows from raw trajectories, recomputed trial by trial with
    # scipy: speed alpha_i = cumulative step angle / total; the average speed is
    # the mean of the alpha curves (frames on the grid already, n_points = n_frames)
    n_trials, n = 9, 31
    trials = pd.DataFrame({"subject": np.repeat(["a", "b", "c"], 3), "task": [1, 1, 2] * 3})
    ts, q = rotating_set(n_trials, n, seed=21, end_scale=0.9, k=1, wobble_scale=0.15,
                         trials=trials)
    tab = dg.error_table(ts, degrees=(2,), n_points=n)

    rots = [Rotation.from_quat(q[k]) for k in range(n_trials)]
    alphas = []
    for R in rots:
        steps = (R[:-1].inv() * R[1:]).magnitude()
        alphas.append(np.r_[0.0, np.cumsum(steps)] / steps.sum())
    average = np.mean(alphas, axis=0)

    def slerp_error(alpha_of):
        worst = []
        for k, R in enumerate(rots):
            S = Slerp([0.0, 1.0], R[[0, n - 1]])(np.clip(alpha_of(k), 0, 1))
            worst.append((S.inv() * R).magnitude().max())
        return np.median(worst)

    assert tab.frame.loc["Slerp - Empirical", "Error"] == pytest.approx(
        slerp_error(lambda k: alphas[k]), abs=1e-11)
    assert tab.frame.loc["Slerp - Average", "Error"] == pytest.approx(
        slerp_error(lambda k: average), abs=1e-11)


def test_summary_marks_unpredictable_cells_not_applicable():
    sr = random_study(seed=1)
    tab = dg.error_table(sr, degrees=(2, 3), cv="subject")
    text = tab.summary().as_text()
    out_of_sample = text[text.index("Out of sample: leave one subject out"):]
    (line,) = [ln for ln in out_of_sample.splitlines() if ln.startswith("Subject Predictor ")]
    assert line.split()[2:] == ["n/a", "n/a"]
    (line,) = [ln for ln in out_of_sample.splitlines() if ln.startswith("Null Average ")]
    assert "n/a" not in line
    assert np.isnan(tab.cv_frame.loc["Subject Predictor"]).all()  # the frame keeps NaN


def test_measures_name_what_they_need():
    from orientreg import quaternion as oq
    from orientreg.trajectory import TrajectorySet

    q = oq.expmap(np.outer(np.linspace(0, 1, 5), [0.0, 0.0, 0.5]))
    ts = TrajectorySet(np.tile(q, (2, 1)), np.tile(np.arange(5.0), 2), [0, 5, 10])
    for call in (lambda: dg.slerp_error(ts), lambda: dg.compare_models(ts, {"a": "~ 1"})):
        with pytest.raises(ValueError, match=r"ts.slerp_residuals\(n_points=50"):
            call()
    with pytest.raises(ValueError, match="got dict"):
        dg.slerp_error({"a": 1})


@pytest.mark.parametrize("cv", [None, "subject", "task", 5])
def test_error_table_end_to_end_on_a_trajectory_set(cv):
    import statsmodels.api as sm

    from orientreg import quaternion as oq
    from orientreg.trajectory import TrajectorySet

    rng = np.random.default_rng(30)
    rows = [(f"s{s}", f"k{j}") for s in range(4) for j in range(3) for _ in range(2)]
    trials = pd.DataFrame(rows, columns=["subject", "task"],
                          index=pd.Index([f"T{i:02d}" for i in range(len(rows))], name="trial"))
    height = dict(zip(["s0", "s1", "s2", "s3"], [1.6, 1.7, 1.75, 1.9]))
    trials["height"] = trials["subject"].map(height)
    n_trials = len(trials)
    sizes = rng.integers(20, 35, n_trials)
    offsets = np.r_[0, np.cumsum(sizes)]
    u = np.concatenate([np.linspace(0, 1, m) for m in sizes])
    k = np.repeat(np.arange(n_trials), sizes)
    start = oq.expmap(rng.normal(0, 0.4, (n_trials, 3)))[k]
    end = oq.expmap(rng.normal(0, 0.8, (n_trials, 3)))[k]
    P = (0.3 * (trials["height"].to_numpy() - 1.7)[:, None, None]
         + rng.normal(0.1, 0.05, (n_trials, 1, 3)))
    wobble = 2 * u[:, None] * (1 - u[:, None]) * P[k, 0]
    q = oq.qmul(oq.slerp(start, end, u ** 1.2), oq.expmap(wobble))
    ts = TrajectorySet(q, u * 1.3, offsets, trials=trials)
    trials0 = ts.trials.copy()

    tab = dg.error_table(ts, degrees=(2, 3), cv=cv, models={"Height": "~ height"})
    sr = ts.slerp_residuals(50)
    ref = dg.error_table(sr, degrees=(2, 3), cv=cv, models={"Height": "~ height"})
    rows = [r for r in tab.frame.index if r != "Slerp - Average"]
    pd.testing.assert_frame_equal(tab.frame.loc[rows], ref.frame.loc[rows], rtol=0, atol=1e-14)
    pd.testing.assert_frame_equal(tab.cv_frame, ref.cv_frame, rtol=0, atol=1e-14)
    assert np.isfinite(tab.frame.loc["Slerp - Average", "Error"])
    pd.testing.assert_frame_equal(ts.trials, trials0)

    # the Height row: statsmodels OLS per control-point column, refitted per fold
    folds = (np.zeros(n_trials, int) if cv is None else dg.cv_folds(n_trials, 5, seed=0)
             if cv == 5 else pd.factorize(sr.trials[cv])[0])
    for d in (2, 3):
        Pfit = fit_bezier(sr.tangent, d).reshape(n_trials, -1)
        B = bernstein(sr.t, d)[:, 1:-1]
        X = sm.add_constant(sr.trials["height"].to_numpy())
        pred = np.empty_like(Pfit)
        for f in np.unique(folds):
            test = folds == f
            train = ~test if cv is not None else np.ones(n_trials, bool)
            for j in range(Pfit.shape[1]):
                pred[test, j] = sm.OLS(Pfit[train, j], X[train]).fit().predict(X[test])
        want = np.median([loop_dist(z, B @ p.reshape(-1, 3)) for z, p in zip(sr.tangent, pred)])
        got = tab.frame if cv is None else tab.cv_frame
        assert got.loc["Height", f"d = {d}"] == pytest.approx(want, abs=1e-12)


def test_error_table_chunk_size_same_table():
    from orientreg.trajectory import TrajectorySet

    rng = np.random.default_rng(3)
    n_frames = rng.integers(8, 15, 16)
    q = np.concatenate([Rotation.from_rotvec(np.outer(np.linspace(0, 1, k), rng.normal(size=3))
                                             + rng.normal(0, 0.05, (k, 3))).as_quat()
                        for k in n_frames])
    off = np.concatenate([[0], np.cumsum(n_frames)])
    trials = pd.DataFrame({"subject": np.repeat([1, 2], 8), "task": np.tile([1, 1, 2, 2], 4)})
    ts = TrajectorySet(q, np.concatenate([np.arange(k) for k in n_frames]) * 0.1, off,
                       trials=trials)
    ref = dg.error_table(ts, cv="task")
    tab = dg.error_table(ts, cv="task", chunk_size=3)
    pd.testing.assert_frame_equal(tab.frame, ref.frame, atol=1e-14)
    pd.testing.assert_frame_equal(tab.cv_frame, ref.cv_frame, atol=1e-14)


def _scattered_set(n, n_subjects, seed, odd_cell=False):
    """A set of ``n`` short trials, ``n_subjects`` subjects, 5 tasks, the replicate
    pairs scattered over the trial order (``odd_cell``: trial 0 alone in a task)."""
    from orientreg.trajectory import TrajectorySet

    rng = np.random.default_rng(seed)
    n_frames = rng.integers(8, 15, n)
    q = np.concatenate([Rotation.from_rotvec(np.outer(np.linspace(0, 1, k), rng.normal(size=3))
                                             + rng.normal(0, 0.05, (k, 3))).as_quat()
                        for k in n_frames])
    off = np.concatenate([[0], np.cumsum(n_frames)])
    trials = pd.DataFrame({"subject": np.repeat(np.arange(1, n_subjects + 1), n // n_subjects),
                           "task": rng.permutation(np.repeat(np.arange(n // 2), 2)) % 5 + 0})
    if odd_cell:
        trials.loc[0, "task"] = 7  # a cell of one trial; some cells hold three or more
    return TrajectorySet(q, np.concatenate([np.arange(k) for k in n_frames]) * 0.1, off,
                         trials=trials)


@pytest.mark.parametrize("cv", [None, "subject", "task", 3])
def test_streamed_table_equals_whole_set(cv):
    # error_table(chunk_size=) runs the table by chunks of trials (two passes, no
    # whole-set residual curves): the whole-set table to rounding, and to the bit
    # with a single chunk.  The replicate pairs are scattered over the trial order,
    # so that most pairs span two chunks.
    n = 40
    ts = _scattered_set(n, 4, seed=11, odd_cell=True)
    ref = dg.error_table(ts, cv=cv)
    assert ref.counts["replicate cells"] > 3
    one = dg.error_table(ts, cv=cv, chunk_size=n)
    pd.testing.assert_frame_equal(one.frame, ref.frame, check_exact=True)
    pd.testing.assert_frame_equal(one.cv_frame, ref.cv_frame, check_exact=True)
    for chunk in (1, 7, 16):
        tab = dg.error_table(ts, cv=cv, chunk_size=chunk)
        pd.testing.assert_frame_equal(tab.frame, ref.frame, rtol=1e-13, atol=0)
        pd.testing.assert_frame_equal(tab.cv_frame, ref.cv_frame, rtol=1e-13, atol=0)
        assert tab.notes == ref.notes
        pd.testing.assert_series_equal(tab.counts, ref.counts)


def test_streamed_table_threads_and_auto_chunks():
    # n_jobs threads over the chunks: the same table to the bit (the chunks' sums
    # are added in chunk order); chunk_size="auto" is chunks of about 2^18 frames
    # (one chunk here: the whole-set table to the bit); bad values name themselves
    n = 60
    ts = _scattered_set(n, 6, seed=3)
    ref = dg.error_table(ts, cv="subject")
    one = dg.error_table(ts, cv="subject", chunk_size=7)
    for n_jobs in (2, 3):
        tab = dg.error_table(ts, cv="subject", chunk_size=7, n_jobs=n_jobs)
        pd.testing.assert_frame_equal(tab.frame, one.frame, check_exact=True)
        for key, d in one.distances.items():
            np.testing.assert_array_equal(tab.distances[key], d)
    pd.testing.assert_frame_equal(one.frame, ref.frame, rtol=1e-13, atol=0)
    auto = dg.error_table(ts, cv="subject", chunk_size="auto")
    pd.testing.assert_frame_equal(auto.frame, ref.frame, check_exact=True)
    assert dg._auto_chunk_size(ts) == (1 << 18) // (ts.offsets[-1] / n)
    with pytest.raises(ValueError, match="chunk_size must be a positive integer, 'auto' or None"):
        dg.error_table(ts, chunk_size="big")
    with pytest.raises(ValueError, match="n_jobs must be an integer >= 1"):
        dg.error_table(ts, chunk_size=7, n_jobs=0)


@pytest.mark.parametrize("values", [
    pd.Categorical(list("bacab"), categories=list("abcd")),  # an unused category
    pd.Categorical([3, 1, 2, 3, 1]),
    pd.Categorical(list("baab"), categories=list("ba")),  # categories not sorted
    np.array(["s2", "s1", "s2"], dtype=object),
])
def test_level_codes_equal_factorize(values):
    # the categorical shortcut gives pandas' sorted factorization exactly
    from orientreg._groups import level_codes

    trials = pd.DataFrame({"g": values})
    codes, levels = level_codes(trials, "g", "group")
    ref, uniques = pd.factorize(trials["g"].to_numpy(), sort=True)
    np.testing.assert_array_equal(codes, ref)
    assert codes.dtype == np.intp
    pd.testing.assert_index_equal(levels, pd.Index(uniques, name="g"), exact=True)
    with pytest.raises(ValueError, match=r"g is missing for trials \[1\]"):
        level_codes(pd.DataFrame({"g": pd.Categorical(["a", None])}), "g", "group")


def test_pair_index_equals_from_tuples():
    from orientreg._errors import _pair_index

    for pairs in ([("Null", "d = 2"), ("Between Subject", "Error"), ("Null", "d = 3")], [],
                  [("a", 1), (2, "b")]):
        got, ref = _pair_index(pairs), pd.MultiIndex.from_tuples(pairs, names=["row", "col"])
        pd.testing.assert_index_equal(got, ref, exact=True)
        for a, b in zip(got.levels, ref.levels):
            pd.testing.assert_index_equal(a, b, exact=True)


def test_local_sums_equal_group_sums():
    # the chunk's sums over the groups it touches: group_sum's rows, to the bit
    rng = np.random.default_rng(0)
    codes = rng.integers(0, 50, 300)[rng.permutation(300)] * 7
    X = rng.normal(size=(300, 4, 3))
    u, S = dg._local_sums(codes, X)
    full = dg.group_sum(codes, 350, X)
    np.testing.assert_array_equal(S, full[u])
    assert not np.any(np.delete(full, u, axis=0))


def test_error_table_fits_beta_only_for_formulas(monkeypatch):
    # the table reads only the grouping columns: the Beta fit behind
    # beta_a / beta_b runs only when a formula (or a grouping) names them
    import orientreg.trajectory as tr

    calls = []
    real = tr.fit_beta
    monkeypatch.setattr(tr, "fit_beta", lambda *a, **k: calls.append(1) or real(*a, **k))
    trials = pd.DataFrame({"subject": np.repeat(["a", "b", "c"], 4), "task": [1, 1, 2, 2] * 3})
    ts, _ = rotating_set(12, 30, seed=5, trials=trials)
    for cv in (None, "subject", "task", 3):
        dg.error_table(ts, degrees=(2,), n_points=25, cv=cv)
    assert calls == []
    tab = dg.error_table(ts, degrees=(2,), n_points=25, models={"speed": "~ beta_a"}, cv="task")
    assert calls == [1]
    emp = ts.slerp_residuals(n_points=25)  # the set's fit, made once
    assert calls == [1]
    assert tab.frame.loc["speed", "d = 2"] == pytest.approx(
        dg.model_error(emp, "~ beta_a", 2), abs=1e-15)
    assert tab.cv_frame.loc["speed", "d = 2"] == pytest.approx(
        dg.model_error(emp, "~ beta_a", 2, cv=emp.trials["task"].to_numpy()), abs=1e-15)
    # a grouping by a Beta column asks for the fit too
    fresh, _ = rotating_set(12, 30, seed=5, trials=trials)
    dg.error_table(fresh, degrees=(2,), n_points=25, cv="beta_a")
    assert calls == [1, 1]
    # without the columns, a grouping by one names it
    sr = fresh.slerp_residuals(n_points=25, beta=False)
    with pytest.raises(ValueError, match="beta_a"):
        dg.null_average_error(sr, cv="beta_a")


@pytest.mark.parametrize("cv", [None, "subject", "task", 3])
def test_error_table_groupings_as_arrays_equal_columns(cv):
    sr = random_study(seed=8)
    by_name = dg.error_table(sr, degrees=(2, 3), cv=cv)
    bare = SlerpResiduals(sr.tangent, t=sr.t, trials=sr.trials[["x"]])
    by_array = dg.error_table(bare, subject=sr.trials["subject"].to_numpy(),
                              task=sr.trials["task"].to_numpy(), degrees=(2, 3), cv=cv)
    pd.testing.assert_frame_equal(by_array.frame, by_name.frame, check_exact=True)
    pd.testing.assert_frame_equal(by_array.cv_frame, by_name.cv_frame, check_exact=True)


def test_model_rows_and_display_from_summary():
    sr = random_study(seed=2)
    tab = dg.error_table(sr, degrees=(2,), models={"h": "~ x"})
    assert tab.model_rows == ["Null", "Null Average", "Subject Predictor", "Task Predictor", "h"]
    assert str(tab) == tab.summary().as_text()
    assert tab._repr_html_() == tab.summary().as_html()


# ---------------------------------------------------------------------------
# mixed-model rows (orientreg.mixed.MixedSpec)


def _mixed_loop(sr, formula, groups, d, cv):
    """Plain loop: fit MixedBezierRegression per held-out subject, median max error by hand."""
    from orientreg.mixed import MixedBezierRegression

    errs = []
    subjects = sr.trials["subject"].unique() if cv else [None]
    for s in subjects:
        test = (sr.trials["subject"] == s).to_numpy() if cv else np.ones(len(sr), bool)
        train = ~test if cv else test
        res = MixedBezierRegression.from_formula(formula, sr.select(train), groups=groups,
                                                 degree=d).fit()
        kind = "marginal" if cv else "conditional"
        P = res.predict(sr.trials[test], kind=kind)
        curves = eval_bezier(P, sr.t)
        for i, k in enumerate(np.flatnonzero(test)):
            errs.append(loop_dist(sr.tangent[k], curves[i]))
    return float(np.median(errs))


@pytest.mark.slow  # deselected in .ci/run's extra configurations (pyproject)
def test_mixed_rows_match_refit_loop():
    from orientreg.mixed import MixedSpec

    sr = random_study(n_subjects=6, n_tasks=3, n_points=11, seed=4)
    groups = ["subject", "subject:task"]
    spec = MixedSpec("~ C(task)", groups=groups)
    # d = 2 only: a fit at d = 3 takes seconds on a shared machine
    tab = dg.error_table(sr, degrees=(2,), models={"mixed": spec}, cv="subject")
    ins = _mixed_loop(sr, "~ C(task)", groups, 2, cv=False)
    out = _mixed_loop(sr, "~ C(task)", groups, 2, cv=True)
    assert tab.frame.loc["mixed", "d = 2"] == pytest.approx(ins, abs=1e-10)
    assert tab.cv_frame.loc["mixed", "d = 2"] == pytest.approx(out, abs=1e-10)
    # compare_models: the same cells
    cmp = dg.compare_models(sr, {"mixed": spec, "ols": "~ C(task)"}, degrees=(2,))
    assert cmp.frame.loc["mixed", "d = 2"] == tab.frame.loc["mixed", "d = 2"]
    # in sample the BLUPs help: conditional beats the fixed-effects task model
    assert cmp.frame.loc["mixed", "d = 2"] < cmp.frame.loc["ols", "d = 2"]


def test_mixed_row_not_applicable_and_bad_spec():
    from orientreg.mixed import MixedSpec

    sr = random_study(n_subjects=5, n_tasks=3, n_points=11, seed=4)
    # leave one task out: C(task) of the held-out task is unseen, the cell is a note
    tab = dg.compare_models(sr, {"m": MixedSpec("~ C(task)", groups="subject")}, degrees=(2,),
                            cv="task")
    assert np.isnan(tab.cv_frame.loc["m", "d = 2"])
    assert any(n.startswith("m: not applicable under leave one task out") for n in tab.notes)
    with pytest.raises(ValueError, match="'nope'"):
        dg.compare_models(sr, {"m": MixedSpec("~ 1", groups="nope")}, degrees=(2,))
    with pytest.raises(ValueError, match="MixedSpec"):
        dg.compare_models(sr, {"m": 3}, degrees=(2,))


@pytest.mark.parametrize("names", [("subject id", "class"), ("Subject-ID", "1st task"),
                                   ('s"q', "back\\slash")])
def test_error_table_with_awkward_column_names(names):
    """Names that are not Python identifiers give the same table, CV and model rows."""
    sr = random_study(seed=5)
    ren = SlerpResiduals(sr.tangent, t=sr.t,
                         trials=sr.trials.rename(columns=dict(zip(("subject", "task"), names))))
    from orientreg.formula import quote_name

    models = {"subject model": f"~ C({quote_name(names[0])})"}
    want = dg.error_table(sr, degrees=(2, 3), cv="subject", models={"subject model": "~ C(subject)"})
    got = dg.error_table(ren, subject=names[0], task=names[1], degrees=(2, 3), cv="subject",
                         models=models)
    pd.testing.assert_frame_equal(got.frame, want.frame)
    pd.testing.assert_frame_equal(got.cv_frame, want.cv_frame)


# --------------------------------------------------------------------------
# the preferred model: the one-standard-error rule


def rule_study(effect, seed, n_subjects=8, n_tasks=4, reps=3, n_points=21):
    """Subjects x tasks x replicates; task effects of size ``effect`` on the control point."""
    rng = np.random.default_rng(seed)
    s, j = np.meshgrid(np.arange(n_subjects), np.arange(n_tasks), indexing="ij")
    s, j = np.repeat(s.ravel(), reps), np.repeat(j.ravel(), reps)
    trials = pd.DataFrame({"subject": [f"s{k}" for k in s], "task": [f"k{k}" for k in j]})
    t = np.linspace(0, 1, n_points)
    task = rng.normal(0, 1, (n_tasks, 1, 3))
    P = (0.3 + effect * task[j] + rng.normal(0, 0.05, (n_subjects, 1, 3))[s]
         + rng.normal(0, 0.1, (len(s), 1, 3)))
    Z = eval_bezier(P, t) + rng.normal(0, 0.01, (len(s), n_points, 3))
    return SlerpResiduals(Z, t=t, trials=trials)


def _choice(effect, seed):
    tab = dg.error_table(rule_study(effect, seed), degrees=(2, 3), cv="subject")
    return tab.preferred_model(rows=["Null", "Task Predictor"])


def test_rule_strong_task_effects_pick_the_task_model():
    ch = _choice(0.5, 0)
    assert ch.line == "Preferred model: ~ C(task) at d = 2"
    assert ch.criterion == "leave one subject out" and ch.n_units == 8
    null = ch.candidates[ch.candidates["row"] == "Null"]
    assert (null["diff"] > 10 * null["se"]).all()  # far outside one standard error


def test_rule_pure_null_picks_the_null_model():
    for seed in range(3):
        assert _choice(0.0, seed).line == "Preferred model: ~ 1 at d = 2"


def test_rule_tie_within_one_se_goes_to_the_simpler_row():
    ch = _choice(0.02, 0)
    assert ch.best["row"] == "Task Predictor"  # the task model has the lowest CV error ...
    null2 = ch.candidates[(ch.candidates["row"] == "Null") & (ch.candidates["degree"] == 2)].iloc[0]
    assert 0 < null2["diff"] <= null2["se"]  # ... by less than one standard error
    assert (ch.row, ch.formula, ch.degree) == ("Null", "~ 1", 2)


def test_rule_standard_error_is_the_paired_cluster_bootstrap():
    """The standard errors equal a plain loop: resample subjects, recompute both medians."""
    tab = dg.error_table(rule_study(0.02, 0), degrees=(2,), cv="subject")
    ch = dg.preferred_model(tab, rows=["Null", "Task Predictor"], n_boot=50, seed=3)
    units = tab.units.to_numpy()
    levels = np.unique(units)
    counts = np.random.default_rng(3).multinomial(len(levels), np.full(len(levels), 1 / len(levels)),
                                                  size=50)
    d = {r: tab.cv_distances[(r, "d = 2")].to_numpy() for r in ("Null", "Task Predictor")}
    diffs = []
    for c in counts:
        take = np.concatenate([np.flatnonzero(units == u) for u, k in zip(levels, c)
                               for _ in range(k)])
        diffs.append(np.median(d["Null"][take]) - np.median(d["Task Predictor"][take]))
    assert ch.best["row"] == "Task Predictor"
    se = ch.candidates.set_index("row").loc["Null", "se"]
    assert se == pytest.approx(np.std(diffs, ddof=1), abs=1e-14)
    assert ch.candidates.set_index("row").loc["Null", "error"] == tab.cv_frame.loc["Null", "d = 2"]


def test_rule_in_sample_without_cv_and_bad_input():
    tab = dg.error_table(rule_study(0.5, 1), degrees=(2,))
    ch = tab.preferred_model(rows=["Null", "Task Predictor"])
    assert ch.criterion == "in sample" and ch.formula == "~ C(task)"
    assert "levels of subject" in ch.rule
    with pytest.raises(ValueError, match="not model rows"):
        tab.preferred_model(rows=["Approximation"])
    with pytest.raises(ValueError, match="not cross-validated"):
        tab.preferred_model(criterion="cv")


def test_rule_on_a_streamed_table_equals_the_whole_set_table():
    from orientreg.datasets import grasp
    from orientreg.trajectory import TrajectorySet

    data = grasp.load()
    trials = data.trials[data.trials["subject"].isin(["S01", "S02", "S03", "S04"])]
    frame = data.trajectories[data.trajectories["trial"].isin(trials["trial"])]
    ts = TrajectorySet.from_frame(frame, trials=trials)
    rows = ["Null", "Task Predictor"]
    whole = dg.error_table(ts, degrees=(2, 3), n_points=20, cv="subject")
    streamed = dg.error_table(ts, degrees=(2, 3), n_points=20, cv="subject", chunk_size=50)
    a, b = whole.preferred_model(rows=rows), streamed.preferred_model(rows=rows)
    assert (a.formula, a.degree) == (b.formula, b.degree)
    np.testing.assert_allclose(a.candidates[["error", "diff", "se"]].to_numpy(),
                               b.candidates[["error", "diff", "se"]].to_numpy(), atol=1e-12)
    with pytest.raises(ValueError, match="per-trial errors"):
        dg.ErrorTable(whole.in_sample).preferred_model()


@pytest.mark.parametrize("cv", [None, "subject", 3])
def test_streamed_table_is_the_whole_set_table_to_the_bit(cv, monkeypatch):
    # with blocks of 64 frames the set spans many of the residual pass's blocks,
    # so that chunks start inside them (and chunks are rounded up to whole
    # blocks of the distance pass: 4 trials here): the speed profiles (whose rounding
    # depends on the block) are still the whole set's, and the sums go on chunk
    # by chunk in trial order, so every figure and every distance is the
    # whole-set path's to the bit, for any chunk size and number of threads
    from orientreg import _errors, _pipeline

    monkeypatch.setattr(_pipeline, "BLOCK_FRAMES", 64)
    monkeypatch.setattr(_errors, "CHUNK", 4)  # chunks are whole blocks of the distance pass
    ts = _scattered_set(40, 4, seed=11, odd_cell=True)
    ref = dg.error_table(ts, cv=cv)
    for chunk, n_jobs in ((1, 1), (7, 1), (16, 2), (40, 1), (9, 3), (5, 2)):
        tab = dg.error_table(_scattered_set(40, 4, seed=11, odd_cell=True), cv=cv,
                             chunk_size=chunk, n_jobs=n_jobs)  # a fresh set: nothing cached
        pd.testing.assert_frame_equal(tab.frame, ref.frame, check_exact=True)
        pd.testing.assert_frame_equal(tab.cv_frame, ref.cv_frame, check_exact=True)
        pd.testing.assert_frame_equal(tab.distances, ref.distances, check_exact=True)
        if cv is not None:
            pd.testing.assert_frame_equal(tab.cv_distances, ref.cv_distances, check_exact=True)
        assert tab.notes == ref.notes


def test_default_table_switches_to_chunks_above_the_budget(monkeypatch):
    # chunk_size=None holds the whole set's curves up to WHOLE_SET_BYTES
    # (n_trials x n_points x 24 bytes), and above it runs by chunks of
    # chunk_size="auto": the same table to the bit
    from orientreg import _errors, _pipeline

    monkeypatch.setattr(_pipeline, "BLOCK_FRAMES", 64)
    monkeypatch.setattr(_errors, "CHUNK", 4)
    ts = _scattered_set(40, 4, seed=5)
    assert dg._whole_set_bytes(40, 20) == 40 * 20 * 24
    calls = []
    streamed = dg._streamed_table

    def spy(*args, **kwargs):
        calls.append(args[7])  # the chunk size
        return streamed(*args, **kwargs)

    monkeypatch.setattr(dg, "_streamed_table", spy)
    ref = dg.error_table(ts, n_points=20, cv="subject")
    assert calls == []
    monkeypatch.setattr(dg, "WHOLE_SET_BYTES", 40 * 20 * 24 - 1)
    monkeypatch.setattr(dg, "AUTO_CHUNK_FRAMES", 100)  # several chunks
    tab = dg.error_table(ts, n_points=20, cv="subject")
    assert calls == [dg._auto_chunk_size(ts)] and calls[0] < 40
    pd.testing.assert_frame_equal(tab.frame, ref.frame, check_exact=True)
    pd.testing.assert_frame_equal(tab.cv_frame, ref.cv_frame, check_exact=True)
    pd.testing.assert_frame_equal(tab.distances, ref.distances, check_exact=True)
    pd.testing.assert_frame_equal(tab.cv_distances, ref.cv_distances, check_exact=True)
    with pytest.raises(ValueError, match="n_points"):
        dg.error_table(ts, n_points=2)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0, 10, allow_nan=False), min_size=1, max_size=40))
def test_median_of_equals_numpy_median(values):
    # the table's medians (distances: finite), ties and repeated values included
    x = np.asarray(values + values[: len(values) // 3])
    assert _errors.median_of(x) == float(np.median(x))
    assert _errors.median_of(x[:1]) == float(x[0])


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 5), st.lists(st.floats(0, 10, allow_nan=False), min_size=1, max_size=40))
def test_medians_of_equals_numpy_median_per_row(m, values):
    # the table's figures in one partition: numpy's median of every row, ties included
    x = np.asarray(values + values[: len(values) // 3])
    X = np.stack([np.roll(x, k) * (k + 1) for k in range(m)])
    assert _errors.medians_of(X).tolist() == [float(np.median(r)) for r in X]


def test_group_sum_with_its_indicator_is_a_plain_loop():
    # a sum by the indicator made once (for the curves and the points of a table)
    # is the sum of the rows of each group in trial order, as a plain loop adds them
    rng = np.random.default_rng(4)
    codes = rng.integers(0, 5, 60)
    ind = _errors.group_indicator(codes, 6)  # group 5 is empty
    for X in (rng.normal(size=(60, 7, 3)), rng.normal(size=(60, 4))):
        want = np.zeros((6,) + X.shape[1:])
        for i, g in enumerate(codes):
            want[g] = want[g] + X[i]
        np.testing.assert_array_equal(_errors.group_sum(codes, 6, X, ind), want)
        np.testing.assert_array_equal(_errors.group_sum(codes, 6, X), want)


@pytest.mark.parametrize("size", [7, 50, 10**6])  # by counting, and by pd.factorize
def test_sorted_codes_equals_factorize(size):
    x = np.random.default_rng(size).integers(0, 7, 200) * (size // 7)
    codes, values = _errors.sorted_codes(x, size)
    c, v = pd.factorize(x, sort=True)
    np.testing.assert_array_equal(codes, c)
    np.testing.assert_array_equal(values, v)
    assert codes.dtype == np.intp


@pytest.mark.parametrize("levels", [pd.Index(["b", "a", "c"]), pd.Index([3, 1, 2]),
                                    pd.Index(["x", 1, None], dtype=object),
                                    pd.Index(pd.to_datetime(["2020", "2021", "2022"]))])
def test_label_series_equals_object_array_series(levels):
    codes = np.array([2, 0, 0, 1, 2])
    got = _errors.label_series(levels, codes, name="subject", index=list("pqrst"))
    want = pd.Series(np.asarray(levels)[codes], name="subject", index=list("pqrst"))
    pd.testing.assert_series_equal(got, want)
    # a name index made once: callers get their own Index object
    a, b = _errors.names_index(["u", "v"], "Model"), _errors.names_index(["u", "v"], "Model")
    a.name = "changed"
    assert b.name == "Model" and _errors.names_index(("u", "v"), "Model").name == "Model"


@pytest.mark.parametrize("start", [0, 37])
def test_distances_equal_plain_loop(start):
    # every kind of prediction the table measures: per-trial control points,
    # group control points and curves (many groups, one group), the zero curve;
    # 300 trials: two blocks of _errors.CHUNK, the second shorter
    rng = np.random.default_rng(start)
    n, m, G = 300, 11, 7
    t = np.linspace(0.0, 1.0, m)
    Z = rng.normal(size=(n, m, 3))
    idx = rng.integers(0, G, start + n)
    preds = [_errors.Prediction(rng.normal(size=(start + n, 2, 3))),
             _errors.Prediction(rng.normal(size=(G, 3, 3)), idx),
             _errors.Prediction(rng.normal(size=(1, 1, 3)), np.zeros(start + n, np.intp)),
             _errors.Prediction(rng.normal(size=(1, 3, 3)), np.zeros(start + n, np.intp)),
             _errors.Prediction(rng.normal(size=(G, m, 3)), idx, curves=True),
             _errors.Prediction(rng.normal(size=(1, m, 3)), np.zeros(start + n, np.intp),
                                curves=True),
             _errors.origin(np.empty((start + n, m, 3)))]
    got = _errors.distances(Z, t, preds, start)
    for p, d in zip(preds, got):
        for i in range(n):
            v = p.values[i + start if p.index is None else p.index[i + start]]
            curve = v if p.curves else bernstein(t, len(v) + 1)[:, 1:-1] @ v
            want = np.linalg.norm(Z[i] - curve, axis=1).max()
            assert abs(d[i] - want) <= 1e-14 * want


@pytest.mark.parametrize("cv", [None, "subject"])
def test_table_without_formulas_keeps_its_rule_frames_for_later(cv):
    # error_table without formulas reads the set's own trial table (no copy with
    # the added columns) and builds the per-trial distance frames and units only
    # when they are read: the same table, distances and units as a table that
    # builds them at once (the streamed one) and as a formula table (which reads
    # the residual sets' full trial table); the units are pandas' own Series of
    # the held-out subject (or the subject) of each trial; a pickled table too
    import pickle

    ts = _scattered_set(40, 4, seed=3)
    tab = dg.error_table(ts, cv=cv)
    eager = dg.error_table(ts, cv=cv, chunk_size=40)
    wide = dg.error_table(ts, cv=cv, models={"one": "~ 1"})
    again = pickle.loads(pickle.dumps(tab))
    for other in (eager, again):
        pd.testing.assert_frame_equal(tab.frame, other.frame, check_exact=True)
        pd.testing.assert_frame_equal(tab.distances, other.distances, check_exact=True)
        if cv is not None:
            pd.testing.assert_frame_equal(tab.cv_distances, other.cv_distances, check_exact=True)
        pd.testing.assert_series_equal(tab.units, other.units)
    pd.testing.assert_frame_equal(tab.frame, wide.frame.drop(index="one"), check_exact=True)
    labels = ts.trials["subject"]
    want = (labels.astype(str).rename("leave one subject out") if cv else labels)
    pd.testing.assert_series_equal(tab.units, want, check_index_type=False)
    assert "duration" not in ts.trials.columns  # the set's table is not changed
    if cv:  # the note names the subjects that cannot be predicted, as labels
        assert "4 of 4 levels ('1', '2', '3', '4') have no trial" in " ".join(tab.notes)
    tab.units = None  # the attributes stay assignable
    assert tab.units is None and tab.distances is not None
