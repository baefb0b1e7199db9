"""Careless and hostile input on the second surfaces (issue 28): the work bound and
degenerate values, each refused with a one-line ValueError before numpy fails.

Each test is a case that used to end in MemoryError, LinAlgError, a KeyError, an
AttributeError, "zero-size array to reduction", or a silent NaN / zero-width band.
"""

import numpy as np
import pandas as pd
import pytest

import orientreg as orr
from orientreg import _synthesis as synth
from orientreg import bands, curvetest
from orientreg._validation import MAX_VALUES, probability, work
from orientreg.joint import joint_residual_cov
from orientreg.residuals import SlerpResiduals
from orientreg.timing import DurationModel, SpeedProfileModel

HUGE = 10**10


@pytest.fixture(scope="module")
def sr():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 11)
    Z = rng.normal(size=(24, 11, 3)) * np.sin(np.pi * t)[None, :, None] * 0.1
    trials = pd.DataFrame({"g": np.repeat(["a", "b"], 12),
                           "subject": np.tile(["s1", "s2", "s3", "s4"], 6),
                           "duration": rng.uniform(0.8, 1.2, 24),
                           "beta_a": rng.uniform(1.8, 2.2, 24), "beta_b": 2.0})
    return SlerpResiduals(Z, trials=trials)


@pytest.fixture(scope="module")
def fits(sr):
    return {
        "ols": orr.BezierRegression.from_formula("~ C(g)", sr, degree=3).fit(),
        "mixed": orr.MixedBezierRegression.from_formula("~ 1", sr, groups=["subject"]).fit(),
        "model": orr.TrajectoryModel.from_formulas(sr),
    }


def test_work_bound_counts_exactly():
    assert work([2, 3], "x") == 6
    assert work([MAX_VALUES], "x") == MAX_VALUES
    with pytest.raises(ValueError, match="exceed the work bound of 268435456"):
        work([MAX_VALUES + 1], "x")
    with pytest.raises(ValueError, match=r"1e\+20 cells"):  # Python ints: no overflow
        work([10**10, 10**10], "cells")


NEW = pd.DataFrame({"g": ["a"]})
Q0, Q1 = [0, 0, 0, 1.0], [0, 0, 0.6, 0.8]


@pytest.mark.parametrize("call", [
    lambda f: f["ols"].prediction_band(NEW, n_sims=HUGE),
    lambda f: f["ols"].simulate_curves(NEW, n_sims=HUGE),
    lambda f: f["ols"].simulate(NEW, Q0, Q1, n_sims=1, n_frames=HUGE),
    lambda f: f["ols"].simulate(NEW, Q0, Q1, n_sims=HUGE),
    lambda f: f["ols"].predict_trajectory(NEW, Q0, Q1, n_frames=HUGE),
    lambda f: f["mixed"].simulate(NEW, Q0, Q1, n_sims=HUGE),
    lambda f: f["mixed"].simulate(NEW, Q0, Q1, n_sims=1, n_frames=HUGE),
    lambda f: f["mixed"].prediction_band(NEW, n_sims=HUGE),
    lambda f: f["model"].prediction_band(pd.DataFrame(index=[0]), n_points=HUGE),
    lambda f: f["model"].prediction_band(pd.DataFrame(index=[0]), n_sims=HUGE),
    lambda f: f["model"].simulate_joint(pd.DataFrame(index=[0]), n_sims=HUGE),
], ids=["ols band", "ols curves", "ols n_frames", "ols n_sims", "ols predict", "mixed n_sims",
        "mixed n_frames", "mixed band", "model n_points", "model n_sims", "model joint"])
def test_counts_past_the_work_bound_are_refused_before_allocating(call, fits):
    with pytest.raises(ValueError, match="exceed the work bound"):
        call(fits)


def test_permutation_and_coverage_counts(sr):
    with pytest.raises(ValueError, match="n_perm x n_points permutation statistics"):
        curvetest.curve_test(sr, "~ C(g)", "C(g)", n_perm=HUGE)
    with pytest.raises(ValueError, match="n_perm x pairs x n_points"):
        curvetest.curve_posthoc(sr, "~ C(g)", "C(g)", n_perm=HUGE)
    with pytest.raises(ValueError, match="exceed the work bound"):
        orr.prediction_coverage("~ 1", sr, n_sims=HUGE)


def test_probabilities_of_any_real_type(sr):
    assert probability(np.float32(0.05), "alpha") == pytest.approx(0.05, rel=1e-7)
    res = curvetest.curve_test(sr, "~ C(g)", "C(g)", n_perm=40, seed=0, alpha=np.float32(0.05))
    assert res.alpha == pytest.approx(0.05, rel=1e-7)
    for bad in (True, "0.05", np.nan, 0, 1.0, [0.05]):
        with pytest.raises(ValueError, match=r"alpha must be a number in \(0, 1\)"):
            probability(bad, "alpha")


def test_constant_curves_in_curve_test(sr):
    flat = SlerpResiduals(np.zeros_like(sr.tangent), trials=sr.trials)
    with pytest.raises(ValueError, match="constant curves.*no variation to test"):
        curvetest.curve_test(flat, "~ C(g)", "C(g)", n_perm=50)


@pytest.mark.parametrize("contrast", [[[0, 0]], [[np.nan, 1]], [[1, np.inf]], np.zeros((0, 2))])
def test_zero_or_nan_contrasts(contrast, fits):
    with pytest.raises(ValueError, match="contrast"):
        fits["ols"].contrast_curve(contrast)


def test_bands_refuse_too_few_nan_and_non_psd_draws():
    t = np.linspace(0, 1, 11)
    mean = np.zeros((1, 11, 3))
    rng = np.random.default_rng(0)
    ok = rng.normal(size=(39, 1, 11, 3))
    assert bands.band_from_draws(mean, ok, t, level=0.95).n_sims == 39  # 2 / (1 - 0.95) - 1
    with pytest.raises(ValueError, match="1 simulated curves cannot calibrate a level 0.95"):
        bands.band_from_draws(mean, ok[:1], t, level=0.95)
    nan = ok.copy()
    nan[3, 0, 5, 1] = np.nan
    with pytest.raises(ValueError, match=r"simulated curves are not finite .*\[3\]"):
        bands.band_from_draws(mean, nan, t)
    with pytest.raises(ValueError, match=r"mean curves are not finite"):
        bands.band_from_draws(mean + 1e150, ok, t)
    with pytest.raises(ValueError, match="give at least one level"):
        bands.bands_from_draws(mean, ok, t, [], "pointwise")
    B = np.ones((11, 1))
    with pytest.raises(ValueError, match="not a covariance: its smallest eigenvalue is -1"):
        bands.draw_curves(np.zeros((1, 3)), -np.eye(3), B, 10, seed=0)
    with pytest.raises(ValueError, match="not a covariance: it holds NaN"):
        synth.mvn_draw(np.zeros(3), np.full((3, 3), np.nan), 2, rng)
    # rounding-level negative eigenvalues are still a covariance
    tiny = np.diag([1.0, 1.0, -1e-12])
    assert np.isfinite(bands.draw_curves(np.zeros((1, 3)), tiny, B, 10, seed=0)).all()


def test_prediction_coverage_arguments(sr):
    with pytest.raises(ValueError, match="give at least one level"):
        orr.prediction_coverage("~ 1", sr, level=[], n_sims=20)
    with pytest.raises(ValueError, match="data must be a SlerpResiduals.*got DataFrame"):
        orr.prediction_coverage("~ 1", sr.trials, n_sims=20)


def test_mixed_band_for_no_rows(fits):
    with pytest.raises(ValueError, match="exog has no rows"):
        fits["mixed"].prediction_band(pd.DataFrame({"g": []}), n_sims=50)


@pytest.mark.parametrize("case", ["identical curves", "all zero", "identical within people"])
def test_zero_trial_level_variance_in_the_mixed_model(case, sr):
    Z = sr.tangent
    if case == "identical curves":
        Z = np.repeat(Z[:1], len(Z), axis=0)
    elif case == "all zero":
        Z = np.zeros_like(Z)
    else:  # each person's trials are one curve: the trial level has no variance
        Z = Z[np.tile(np.arange(4), 6)]
    mod = orr.MixedBezierRegression.from_formula("~ 1", SlerpResiduals(Z, trials=sr.trials),
                                                 groups=["subject"])
    with pytest.raises(ValueError, match=r"\(trial-level\) covariance .*singular.*against the "
                                         r"responses' mean square"):
        mod.fit()


def test_joint_arguments_swapped(sr, fits):
    speed = SpeedProfileModel.from_formula("~ 1", sr).fit()
    duration = DurationModel.from_formula("~ 1", sr).fit()
    with pytest.raises(ValueError, match="speed must be a fitted SpeedProfileResults.*got "
                                         "DurationResults"):
        joint_residual_cov(fits["ols"], duration, speed)
    with pytest.raises(ValueError, match="shape must be a fitted BezierRegressionResults"):
        joint_residual_cov(speed, fits["ols"])
    assert joint_residual_cov(fits["ols"], speed, duration).shape == (9, 9)


# ------------------------------------------------------------------ .sto files
@pytest.mark.parametrize("text, match", [
    ("DataRate=nan\nendheader\ntime\ta\n0\t1,0,0,0\n", r"DataRate='nan' is not a positive"),
    ("DataRate=-5\nendheader\ntime\ta\n0\t1,0,0,0\n", r"DataRate='-5' is not a positive"),
    ("DataRate=0\nendheader\ntime\ta\n0\t1,0,0,0\n", r"DataRate='0' is not a positive"),
    ("DataRate=1_00\nendheader\ntime\ta\n0\t1,0,0,0\n", r"DataRate='1_00'"),
    ("endheader\ntime\ta\n1_0\t1,0,0,0\n", r"line 3, column 'time': '1_0'"),
    ("endheader\ntime\ta\nnan\t1,0,0,0\n", r"line 3, column 'time': 'nan' is not a finite"),
    ("endheader\ntime\ta\n0\t1_0,0,0,0\n", r"line 3, column 'a': '1_0,0,0,0'"),
    ("endheader\ntime\ta\n0\t0x1,0,0,0\n", r"line 3, column 'a'"),
])
def test_sto_numbers_and_rates(text, match, tmp_path):
    path = tmp_path / "bad.sto"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        orr.io.read_sto(path)


def test_sto_numbers_as_opensim_prints_them(tmp_path):
    path = tmp_path / "ok.sto"
    path.write_text("DataRate=1e2\nendheader\ntime\ta\n 0 \t1.,-0,.5e-1,+0\n0.01\t1,0,0,0\n")
    f = orr.io.read_sto(path)
    assert f.attrs["rate"] == 100.0
    assert f[["qx", "qy", "qz", "qw"]].iloc[0].tolist() == [0.0, 0.05, 0.0, 1.0]


def test_malformed_sto_sizes_are_checked_before_allocating(tmp_path):
    # 100 000 labels and 100 000 one-cell rows: 0.9 MB asking for 298 GiB before issue 28
    labels = "\t".join(f"b{i}" for i in range(100_000))
    path = tmp_path / "huge.sto"
    path.write_text("endheader\ntime\t" + labels + "\n" + "0\n" * 100_000)
    with pytest.raises(ValueError, match="line 3: 1 tab-separated cells, expected 100001"):
        orr.io.read_sto(path)


# ------------------------------------------------------------------ C3D ROTATION
@pytest.fixture(scope="module")
def theia(tmp_path_factory):
    from test_c3d_rotations import as_ezc3d, poses, write

    R, p = poses(20)
    return write(tmp_path_factory.mktemp("c3d") / "theia.c3d", as_ezc3d(R, p))


@pytest.mark.parametrize("cut", [9, 68, 257])
def test_rotation_block_cut_short(cut, theia, tmp_path):
    data = theia.read_bytes()
    assert len(orr.io.read_c3d(theia, rotations=True)[1]) == 40  # the whole file reads
    short = tmp_path / "short.c3d"
    short.write_bytes(data[:-cut])
    with pytest.raises(ValueError, match=rf"truncated or corrupt: its ROTATION block .* ends at "
                                         rf"byte {len(data)}, but the file has {len(data) - cut}"):
        orr.io.read_c3d(short, rotations=True)


def test_rotation_ratio_and_labels():
    from test_c3d_rotations import as_ezc3d, poses

    rot = as_ezc3d(*poses(4))
    for ratio in (2.7, 0, -1, True, "2"):
        with pytest.raises(ValueError, match="ROTATION:RATIO must be a positive integer"):
            orr.io.rotation_frame(rot, ["a", "b"], point_rate=50.0, ratio=ratio)
    assert orr.io.rotation_frame(rot, ["a", "b"], 50.0, ratio=2.0).attrs["rate"] == 100.0
    with pytest.raises(ValueError, match=r"ROTATION:LABELS names the segment\(s\) \['a'\] more "):
        orr.io.rotation_frame(rot, ["a", "a"], point_rate=50.0)


# ------------------------------------------------------------------ model files
def _tampered(doc, **within):
    import copy

    out = copy.deepcopy(doc)
    out["within"].update(within)
    return out


def test_model_file_within_section(fits):
    doc = fits["model"].to_dict()
    w = doc["within"]
    assert doc["format_version"] == 2 and len(w["t"]) == 11 and len(w["variances"]) >= 1
    back = orr.TrajectoryModel.from_dict(doc)  # a saved file reads back
    band = back.prediction_band(pd.DataFrame(index=[0]), n_sims=200, seed=0)
    assert np.isfinite(band.upper).all()
    n, k = len(w["t"]), len(w["variances"])
    cases = [
        (dict(t=[0.0], mean=[[0.0] * 3], components=[[[1.0, 0, 0]]] * k),
         r"within.t must have 3 to 10000 points; got 1"),
        (dict(t=w["t"][:-1] + [w["t"][-2]]), r"within.t must increase strictly from 0 to 1"),
        (dict(t=[0.1] + w["t"][1:]), r"within.t must increase strictly from 0 to 1"),
        (dict(mean=[[1e300] * 3] * n), r"within.mean must lie within 1e\+06 rad"),
        (dict(variances=[1e300] * k), r"within.variances\[0\] must be from 0 to 1e\+12"),
        (dict(components=[[[1e300] * 3] * n] * k), r"within.components must be orthonormal"),
        (dict(variances=[1.0] * 21, components=[[[0.0] * 3] * n] * 21),
         r"within.variances must hold at most 20 components; got 21"),
        (dict(components=w["components"][:-1]), r"within.components must be a list of"),
    ]
    for change, match in cases:
        with pytest.raises(ValueError, match=match):
            orr.TrajectoryModel.from_dict(_tampered(doc, **change))


def test_model_file_with_100000_components_is_refused_quickly(fits):
    import time

    doc = _tampered(fits["model"].to_dict(), variances=[0.0] * 100_000,
                    components=[[[0.0] * 3] * 11] * 100_000)
    t0 = time.process_time()
    with pytest.raises(ValueError, match="at most 20 components; got 100000"):
        orr.TrajectoryModel.from_dict(doc)
    assert time.process_time() - t0 < 2.0  # the count, not the 3.3 million numbers


# ------------------------------------------------------------------ the command line
@pytest.mark.parametrize("argv, match", [
    (["--speed-model", "~ C(task)"], "--speed-model is used with --predicted-speed model only"),
    (["--predicted-speed", "average", "--speed-model", "~ 1"], "--speed-model is used with"),
    (["--parent", "a", "b", "c"], "--parent apply to a recording: give --c3d or --sto"),
    (["--child", "a", "b", "c"], "--child apply to a recording: give --c3d or --sto"),
    (["--c3d", "x.c3d", "--parent", "a", "b", "c", "--child", "d", "e", "f", "--scheduler",
      "synchronous"], "--scheduler is for parquet --data; --c3d and --sto are read in memory"),
    (["--data", "trials.parquet", "--predicted-speed", "average"],
     "--predicted-speed needs the in-memory path"),
    (["--data", "x.csv", "--scheduler", "processes", "--predicted-speed", "model"],
     "--predicted-speed needs the in-memory path"),
    (["--scheduler", "synchronous"],
     "--scheduler needs parquet --data (a file or a directory); got no --data"),
    (["--data", "trials.parquet", "--figures", "figs"], "--figures needs the in-memory path"),
    (["--data", "trials.parquet", "--figures"], "--figures needs the in-memory path"),
    (["--figures"], "--figures without DIR embeds the figures in --format html only"),
    (["--data", "x.sto"], "--data reads a CSV file in the long layout; for x.sto use --sto"),
])
def test_cli_options_ignored_in_combination_are_refused(argv, match, capsys):
    from orientreg.cli import main

    assert main(["report", "--quiet", *argv]) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1 and err.startswith("orientreg report: error:")


def test_cli_formula_text_is_parsed_not_evaluated(tmp_path, capsys):
    from orientreg.cli import main

    flag = tmp_path / "ran"
    code = f"~ __import__('pathlib').Path({str(flag)!r}).touch()"
    assert main(["report", "--quiet", "--predicted-speed", "model", "--speed-model", code]) == 2
    assert not flag.exists()
    err = capsys.readouterr().err
    assert "--speed-model: the term" in err and "may only name columns" in err
    for bad in ("~ I(__import__('os'))", "~ np.log(x).__class__", "~ C(x, eval('1'))"):
        with pytest.raises(ValueError, match="may only name columns"):
            orr.formula.text_formula(bad)
    for good in ("~ 1", "~ C(task, Treatment('b')) * center(agec)", "~ np.log(Q('body mass'))"):
        assert orr.formula.text_formula(good) == good


def test_cli_warnings_join_the_error_they_explain(capsys):
    from orientreg import cli
    from orientreg.io import GapWarning

    def command(args):
        import warnings

        warnings.warn("unfilled gaps at frames 10-14", GapWarning)
        return cli._fail("x.c3d: 1 complete cycle(s) found; the report needs several")

    assert cli._with_warnings(command, None) == 2
    err = capsys.readouterr().err
    assert err == ("orientreg report: error: x.c3d: 1 complete cycle(s) found; the report needs "
                   "several (after the warning: unfilled gaps at frames 10-14)\n")

    def ok(args):
        import warnings

        warnings.warn("unfilled gaps at frames 3", GapWarning)
        return 0

    assert cli._with_warnings(ok, None) == 0
    assert capsys.readouterr().err == "orientreg report: warning: unfilled gaps at frames 3\n"
