"""error_table(..., predicted_speed=...): end-to-end rows, against a plain per-trial loop."""

import numpy as np
import pandas as pd
import pytest
from scipy.special import betainc

import orientreg as orr
from orientreg.bezier import eval_bezier, fit_bezier


@pytest.fixture(scope="module")
def ts():
    d = orr.datasets.grasp.load()
    keep = d.trials["subject"].isin(sorted(d.trials["subject"].unique())[:5])
    trials = d.trials[keep]
    frame = d.trajectories[d.trajectories["trial"].isin(trials.index if trials.index.name == "trial"
                                                        else trials["trial"])]
    return orr.TrajectorySet.from_frame(frame, trials=trials)


def _loop_rows(ts, alpha_of, cv_folds, degree=2):
    """Oracle: per-trial residuals at the given speed; control-point means in loops."""
    ids = list(ts.trials.index)
    emp = ts.slerp_residuals()
    P = fit_bezier(emp.tangent, degree)
    mapping = {}
    for k, tid in enumerate(ids):
        n = int(ts.n_frames[k])
        mapping[tid] = alpha_of(k, np.arange(n) / (n - 1))
    Z_alt = ts.slerp_residuals(speed=mapping).tangent
    out = {}
    tasks = ts.trials["task"].to_numpy()
    for name in ("Null", "Task Predictor", "Null Average"):
        errs = []
        for i in range(len(ids)):
            train = [j for j in range(len(ids)) if cv_folds is None or cv_folds[j] != cv_folds[i]]
            if name == "Task Predictor":
                train = [j for j in train if tasks[j] == tasks[i]]
            if name == "Null Average":
                curve = emp.tangent[train].mean(axis=0)
            else:
                curve = eval_bezier(P[train].mean(axis=0), emp.t)
            errs.append(np.max(np.linalg.norm(Z_alt[i] - curve, axis=-1)))
        out[name] = np.median(errs)
    return out


def test_model_speed_rows_match_loop_in_and_out_of_sample(ts):
    tab = orr.error_table(ts, degrees=(2,), cv="subject", predicted_speed="model",
                          speed_model="~ C(task)")
    tr = ts.slerp_residuals().trials
    subj = tr["subject"].to_numpy()
    for cv in (None, "subject"):
        folds = None if cv is None else subj
        a, b = np.empty(len(tr)), np.empty(len(tr))
        for i in range(len(tr)):  # the speed model by hand: cell means of log a, log b
            train = np.ones(len(tr), bool) if folds is None else folds != folds[i]
            same = train & (tr["task"].to_numpy() == tr["task"].iloc[i])
            a[i] = np.exp(np.log(tr["beta_a"].to_numpy()[same]).mean())
            b[i] = np.exp(np.log(tr["beta_b"].to_numpy()[same]).mean())
        ref = _loop_rows(ts, lambda k, t: betainc(a[k], b[k], t), folds)
        got = tab.frame if cv is None else tab.cv_frame
        lab = " [model speed ~ C(task)]"
        assert got.loc["Null" + lab, "d = 2"] == pytest.approx(ref["Null"], abs=1e-10)
        assert got.loc["Task Predictor" + lab, "d = 2"] == pytest.approx(ref["Task Predictor"], abs=1e-10)
        assert got.loc["Null Average" + lab, "Error"] == pytest.approx(ref["Null Average"], abs=1e-10)


def test_average_speed_rows_match_loop(ts):
    tab = orr.error_table(ts, degrees=(2,), cv="subject", predicted_speed="average")
    emp = ts.slerp_residuals()
    subj = emp.trials["subject"].to_numpy()
    g = emp.t
    # in sample: the slerp-residual "average" speed of the set
    avg = emp.alpha.mean(axis=0)
    ref = _loop_rows(ts, lambda k, t: np.interp(t, g, avg), None)
    assert tab.frame.loc["Null [average speed]", "d = 2"] == pytest.approx(ref["Null"], abs=1e-10)
    # out of sample: the average profile of the other subjects
    ref = _loop_rows(ts, lambda k, t: np.interp(t, g, emp.alpha[subj != subj[k]].mean(axis=0)), subj)
    assert tab.cv_frame.loc["Task Predictor [average speed]", "d = 2"] == pytest.approx(
        ref["Task Predictor"], abs=1e-10)
    # the paper's rows are unchanged by the option
    plain = orr.error_table(ts, degrees=(2,), cv="subject")
    pd.testing.assert_frame_equal(tab.frame.loc[plain.frame.index], plain.frame)
    assert "[average speed]" in tab.summary().as_text()


def test_predicted_speed_bad_input(ts):
    with pytest.raises(ValueError, match="predicted_speed must be"):
        orr.error_table(ts, degrees=(2,), predicted_speed="own")
    with pytest.raises(ValueError, match="raw trajectories"):
        orr.error_table(ts.slerp_residuals(), degrees=(2,), predicted_speed="average")


def test_report_and_cli_print_the_labelled_rows(ts):
    from orientreg import report
    from orientreg.cli import build_parser

    frame = ts.to_frame() if hasattr(ts, "to_frame") else None
    # mixed=False: the report's mixed-model section is tested in test_cli.py, not here
    rep = report.run_report(frame, ts.trials, degrees=(2,), n_points=20, cv=("subject",),
                            predicted_speed="average", mixed=False)
    text = rep.render("text")
    assert "Null [average speed]" in text and "Task Predictor [average speed]" in text
    args = build_parser().parse_args(["report", "--predicted-speed", "model", "--speed-model", "~ C(task)"])
    assert (args.predicted_speed, args.speed_model) == ("model", "~ C(task)")
