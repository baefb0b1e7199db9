"""progress=True: stage lines on stderr, same results as without."""

import numpy as np
import pandas as pd

import orientreg as orr
from orientreg import diagnostics
from orientreg.bezier import eval_bezier
from orientreg.residuals import SlerpResiduals


def test_error_table_and_compare_models_report(capsys):
    rng = np.random.default_rng(0)
    Z = eval_bezier(rng.normal(0, 0.2, (8, 1, 3)), 11)
    trials = pd.DataFrame({"subject": np.repeat([1, 2], 4), "task": [1, 1, 2, 2] * 2})
    sr = SlerpResiduals(Z, trials=trials)
    quiet = orr.error_table(sr, degrees=(2, 3), cv="task")
    assert capsys.readouterr().err == ""
    loud = orr.error_table(sr, degrees=(2, 3), cv="task", progress=True)
    err = capsys.readouterr().err.splitlines()
    assert [ln.split(": ")[1] for ln in err] == ["error_table"] * 3
    assert "cross-validated ('task')" in err[1] and err[-1].startswith("orientreg: error_table: done")
    pd.testing.assert_frame_equal(quiet.frame, loud.frame)
    pd.testing.assert_frame_equal(quiet.cv_frame, loud.cv_frame)
    diagnostics.compare_models(sr, {"null": "~ 1"}, degrees=(2,), progress=True)
    assert capsys.readouterr().err.count("compare_models") == 2


def test_simulate_reports(capsys):
    from orientreg.results import _example_results

    res = _example_results()
    args = (pd.DataFrame({"g": ["a"]}), [0, 0, 0, 1.0], [0, 0.6, 0, 0.8])
    a = res.simulate(*args, n_sims=4, seed=1, n_frames=11)
    b = res.simulate(*args, n_sims=4, seed=1, n_frames=11, progress=True)
    np.testing.assert_array_equal(a, b)
    err = capsys.readouterr().err
    assert "simulate: drew 4 x 1 control points" in err and "simulate: done" in err
