"""Tests of orientreg.timing against statsmodels fitted outside the module.

The data are simulated with known covariate effects directly on the Beta
parameters and the duration (no Beta fitting involved).
"""

import numpy as np
import pandas as pd
import pytest
import statsmodels.api as sm
from scipy import special, stats
from statsmodels.iolib.summary import Summary

from orientreg.residuals import SlerpResiduals
from orientreg.speed import BetaSpeedProfile
from orientreg.timing import DurationModel, SpeedProfileModel

TASKS = ["t1", "t2", "t3"]
# design columns: Intercept, task t2, task t3, age (centred at 40, per decade)
B_TRUE = np.array(
    [
        [0.9, 0.7],  # log a, log b at task t1, age 40
        [0.3, -0.2],
        [-0.25, 0.15],
        [0.05, -0.04],
    ]
)
SIGMA = np.array([[0.04, 0.015], [0.015, 0.03]])
DUR_TRUE = np.array([0.1, 0.2, -0.15, 0.03])
SIGMA_DUR = 0.12


def _design(trials):
    t = trials["task"].to_numpy()
    return np.column_stack(
        [np.ones(len(t)), t == "t2", t == "t3", (trials["age"].to_numpy() - 40) / 10]
    ).astype(float)


def make_trials(n=1500, seed=0, scale="log"):
    rng = np.random.default_rng(seed)
    trials = pd.DataFrame(
        {"task": rng.choice(TASKS, n), "age": rng.uniform(20, 70, n)},
        index=pd.Index([f"r{k}" for k in range(n)], name="trial"),
    )
    trials["agec"] = (trials["age"] - 40) / 10
    X = _design(trials)
    eta = X @ B_TRUE + rng.multivariate_normal(np.zeros(2), SIGMA, n)
    if scale == "log":
        a, b = np.exp(eta[:, 0]), np.exp(eta[:, 1])
    else:
        mean, conc = special.expit(eta[:, 0]), np.exp(eta[:, 1] + 1.0)
        a, b = mean * conc, (1 - mean) * conc
    trials["beta_a"] = a
    trials["beta_b"] = b
    trials["duration"] = np.exp(X @ DUR_TRUE + rng.normal(0, SIGMA_DUR, n))
    return trials


FORMULA = "~ C(task) + agec"


@pytest.fixture(scope="module")
def trials():
    return make_trials()


@pytest.fixture(scope="module")
def speed(trials):
    sr = SlerpResiduals(np.zeros((len(trials), 3, 3)), trials=trials)
    return SpeedProfileModel.from_formula(FORMULA, sr).fit()


@pytest.fixture(scope="module")
def duration(trials):
    return DurationModel.from_formula(FORMULA, trials).fit()


# ---------------------------------------------------------------- speed model
def test_speed_matches_statsmodels_ols_per_column(trials, speed):
    X = _design(trials)
    for j, col in enumerate(["beta_a", "beta_b"]):
        ols = sm.OLS(np.log(trials[col].to_numpy()), X).fit()
        np.testing.assert_allclose(speed.params.iloc[:, j], ols.params, rtol=0, atol=1e-12)
        np.testing.assert_allclose(speed.bse.iloc[:, j], ols.bse, rtol=1e-10)
        np.testing.assert_allclose(speed.cov_resid.iloc[j, j], ols.scale, rtol=1e-10)
        np.testing.assert_allclose(speed.rsquared.iloc[j], ols.rsquared, rtol=1e-10)
        lo, hi = ols.conf_int().T
        ci = speed.conf_int().loc[speed.params.columns[j]]
        np.testing.assert_allclose(ci["lower"], lo, rtol=1e-10)
        np.testing.assert_allclose(ci["upper"], hi, rtol=1e-10)
    R = np.log(trials[["beta_a", "beta_b"]].to_numpy()) - X @ speed.params.to_numpy()
    np.testing.assert_allclose(speed.cov_resid, R.T @ R / (len(X) - 4), rtol=1e-10)


def test_speed_recovers_true_effects(speed):
    assert speed.params.index.tolist() == ["Intercept", "C(task)[T.t2]", "C(task)[T.t3]", "agec"]
    assert speed.params.columns.tolist() == ["log_a", "log_b"]
    z = (speed.params.to_numpy() - B_TRUE) / speed.bse.to_numpy()
    assert np.abs(z).max() < 4
    np.testing.assert_allclose(speed.cov_resid, SIGMA, atol=0.006)


def test_speed_predict_training_rows_equal_fitted(trials, speed):
    lin = speed.predict(trials, which="linear")
    np.testing.assert_allclose(lin, speed.fittedvalues, rtol=0, atol=1e-12)
    shape = speed.predict(trials, which="shape")
    np.testing.assert_allclose(shape["a"], np.exp(speed.fittedvalues["log_a"]), rtol=1e-12)
    profs = speed.predict(trials.iloc[:5])
    assert all(isinstance(p, BetaSpeedProfile) for p in profs)
    np.testing.assert_allclose([p.b for p in profs], shape["b"].iloc[:5], rtol=1e-14)
    np.testing.assert_allclose(
        profs[0].alpha([0.3]),
        stats.beta.cdf(0.3, shape["a"].iloc[0], shape["b"].iloc[0]),
        rtol=1e-12,
    )
    assert speed.predict(trials.iloc[:0], which="shape").shape == (0, 2)


def test_speed_mean_concentration_scale():
    tr = make_trials(n=1500, seed=3, scale="mc")
    res = SpeedProfileModel.from_formula(FORMULA, tr, scale="mean_concentration").fit()
    X = _design(tr)
    a, b = tr["beta_a"].to_numpy(), tr["beta_b"].to_numpy()
    for j, y in enumerate([special.logit(a / (a + b)), np.log(a + b)]):
        np.testing.assert_allclose(res.params.iloc[:, j], sm.OLS(y, X).fit().params, atol=1e-12)
    truth = B_TRUE.copy()
    truth[0, 1] += 1.0
    assert np.abs((res.params.to_numpy() - truth) / res.bse.to_numpy()).max() < 4
    shape = res.predict(tr.iloc[:4], which="shape")
    fit = res.fittedvalues.iloc[:4].to_numpy()
    mean = shape["a"] / (shape["a"] + shape["b"])
    np.testing.assert_allclose(mean, special.expit(fit[:, 0]), rtol=1e-12)
    np.testing.assert_allclose(shape["a"] + shape["b"], np.exp(fit[:, 1]), rtol=1e-12)


def test_speed_simulate_moments(trials, speed):
    rows = trials.iloc[:3]
    a, b = speed.simulate(rows, n_sims=20000, seed=np.random.default_rng(5))
    assert a.shape == b.shape == (20000, 3)
    assert (a > 0).all() and (b > 0).all()
    L = np.stack([np.log(a[:, 0]), np.log(b[:, 0])], axis=1)
    np.testing.assert_allclose(L.mean(0), speed.fittedvalues.iloc[0], atol=0.006)
    np.testing.assert_allclose(np.cov(L.T), speed.cov_resid, atol=0.002)
    a2, b2 = speed.simulate(rows, n_sims=20000, seed=5)
    np.testing.assert_array_equal(a, a2)
    np.testing.assert_array_equal(b, b2)


def test_speed_simulate_parameter_uncertainty(trials, speed):
    row = trials.iloc[:1]
    a, _ = speed.simulate(row, n_sims=20000, seed=1, parameter_uncertainty=True)
    x = _design(row)[0]
    cov = speed.cov_params.loc["log_a", "log_a"].to_numpy()
    expect = speed.cov_resid.iloc[0, 0] + x @ cov @ x
    assert abs(np.var(np.log(a[:, 0])) - expect) < 0.05 * expect


# ------------------------------------------------------------- duration model
def test_duration_matches_statsmodels(trials, duration):
    X = _design(trials)
    ols = sm.OLS(np.log(trials["duration"].to_numpy()), X).fit()
    np.testing.assert_allclose(duration.params, ols.params, atol=1e-12)
    np.testing.assert_allclose(duration.bse, ols.bse, rtol=1e-10)
    assert duration.sigma2 == pytest.approx(ols.scale, rel=1e-12)
    np.testing.assert_allclose(duration.conf_int(), ols.conf_int(), rtol=1e-10)
    gp = duration.get_prediction(trials.iloc[:7], alpha=0.1)
    sf = ols.get_prediction(X[:7]).summary_frame(alpha=0.1)
    np.testing.assert_allclose(gp["median"], np.exp(sf["mean"]), rtol=1e-12)
    np.testing.assert_allclose(gp["median_ci_lower"], np.exp(sf["mean_ci_lower"]), rtol=1e-12)
    np.testing.assert_allclose(gp["obs_ci_upper"], np.exp(sf["obs_ci_upper"]), rtol=1e-12)
    assert gp.index.equals(trials.index[:7])


def test_duration_recovers_truth_and_fitted(trials, duration):
    assert np.abs((duration.params.to_numpy() - DUR_TRUE) / duration.bse.to_numpy()).max() < 4
    assert np.sqrt(duration.sigma2) == pytest.approx(SIGMA_DUR, rel=0.05)
    med = duration.predict(trials)
    np.testing.assert_allclose(med, np.exp(duration.fittedvalues), rtol=1e-12)
    mean = duration.predict(trials, kind="mean")
    np.testing.assert_allclose(mean, med * np.exp(duration.sigma2 / 2), rtol=1e-12)
    smear = duration.predict(trials, kind="smearing")
    np.testing.assert_allclose(smear, med * np.mean(np.exp(duration.resid)), rtol=1e-12)


def test_duration_prediction_interval_coverage(duration):
    fresh = make_trials(n=4000, seed=11)
    gp = duration.get_prediction(fresh)
    inside = (fresh["duration"] > gp["obs_ci_lower"]) & (fresh["duration"] < gp["obs_ci_upper"])
    assert abs(inside.mean() - 0.95) < 0.015


def test_duration_simulate(trials, duration):
    rows = trials.iloc[:4]
    d = duration.simulate(rows, n_sims=20000, seed=2)
    assert d.shape == (20000, 4) and (d > 0).all()
    np.testing.assert_allclose(np.log(d).mean(0), duration.fittedvalues.iloc[:4], atol=0.005)
    np.testing.assert_allclose(np.log(d).std(0), np.sqrt(duration.sigma2), rtol=0.03)
    np.testing.assert_array_equal(d, duration.simulate(rows, 20000, np.random.default_rng(2)))
    dp = duration.simulate(rows, n_sims=20000, seed=2, parameter_uncertainty=True)
    x = _design(rows)
    expect = duration.sigma2 + np.einsum("mi,ij,mj->m", x, duration.cov_params.to_numpy(), x)
    np.testing.assert_allclose(np.log(dp).var(0), expect, rtol=0.05)


# ------------------------------------------------------------------ reporting
def test_summaries(speed, duration):
    for res in (speed, duration):
        smry = res.summary()
        assert isinstance(smry, Summary)
        text = str(smry)
        assert "C(task)[T.t2]" in text and "agec" in text
        assert "<table" in res._repr_html_()
    assert "log_a" in str(speed.summary())
    assert "log(duration)" in str(duration.summary())


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("model", [SpeedProfileModel, DurationModel])
def test_unknown_formula_columns(trials, model):
    with pytest.raises(ValueError, match=r"refers to '(sex|height)', which is not a column"):
        model.from_formula("~ C(sex) + height + age", trials)


@pytest.mark.parametrize("formula", ["~ C(sex) + age", "~ C(task", "agec ~ 1", 3])
def test_formula_errors_as_the_regression(trials, formula):
    # one formula parser for every model: the timing models fail exactly as
    # BezierRegression does on the same trial table
    from orientreg.model import BezierRegression

    sr = SlerpResiduals(np.zeros((len(trials), 3, 3)), trials=trials)
    with pytest.raises(ValueError) as ref:
        BezierRegression.from_formula(formula, sr)
    for model in (SpeedProfileModel, DurationModel):
        with pytest.raises(ValueError) as err:
            model.from_formula(formula, trials)
        assert str(err.value).replace("the trial table", "data.trials").split(";")[0] == (
            str(ref.value).split(";")[0]
        )


@pytest.mark.parametrize("fixture", ["speed", "duration"])
@pytest.mark.parametrize("call, match", [
    pytest.param(lambda res, new: res.predict(new.drop(columns="agec")), "agec",
                 id="missing-column"),
    pytest.param(lambda res, new: res.predict(new.assign(task=["t1", "t9", "t2"])),
                 r"'task'.*\['t9'\]", id="unseen-level"),
    pytest.param(lambda res, new: res.predict(new.assign(agec=[1.0, np.nan, 2.0])),
                 r"'agec'.*\['r1'\]", id="missing-value"),
    pytest.param(lambda res, new: res.predict(np.zeros((3, 2))), "DataFrame", id="not-a-frame"),
    pytest.param(lambda res, new: res.simulate(new, n_sims=0), "n_sims", id="n_sims-0"),
])
def test_predict_validation(trials, fixture, request, call, match):
    res = request.getfixturevalue(fixture)
    new = trials.iloc[:3].copy()
    with pytest.raises(ValueError, match=match):
        call(res, new)


def _negative_beta_a(trials):
    bad = trials.copy()
    bad.loc["r4", "beta_a"] = -1.0
    return SpeedProfileModel.from_formula(FORMULA, bad)


def _missing_agec(trials):
    bad = trials.copy()
    bad.loc["r2", "agec"] = np.nan
    return DurationModel.from_formula(FORMULA, bad)


@pytest.mark.parametrize("build, match", [
    pytest.param(_negative_beta_a, r"'beta_a'.*\['r4'\]", id="negative-beta_a"),
    pytest.param(_missing_agec, r"'agec'.*\['r2'\]", id="missing-value"),
    pytest.param(lambda trials: DurationModel.from_formula("~ 1", trials.drop(columns="duration")),
                 "duration", id="no-duration-column"),
    pytest.param(lambda trials: SpeedProfileModel.from_formula(
        "~ 1", SlerpResiduals(np.zeros((3, 3, 3)))), "beta_a", id="no-beta-columns"),
    pytest.param(lambda trials: SpeedProfileModel.from_formula("beta_a ~ agec", trials),
                 "left-hand side", id="lhs"),
    pytest.param(lambda trials: SpeedProfileModel.from_formula("~ 1", trials, scale="probit"),
                 "scale", id="bad-scale"),
    pytest.param(lambda trials: SpeedProfileModel.from_formula("~ 1", trials).fit().predict(
        trials, which="mean"), "which", id="bad-which"),
    pytest.param(lambda trials: DurationModel.from_formula("~ 1", trials).fit().predict(
        trials, kind="mode"), "kind", id="bad-kind"),
    pytest.param(lambda trials: DurationModel.from_formula(
        "~ agec + agec2", trials.assign(agec2=2 * trials["agec"])),
                 r"rank deficient.*agec2", id="rank-deficient"),
    pytest.param(lambda trials: DurationModel.from_formula(FORMULA, trials.iloc[:4]),
                 "4 trials for 4 design columns leave no residual", id="no-residual-df"),
])
def test_fit_validation(trials, build, match):
    with pytest.raises(ValueError, match=match):
        build(trials)


def test_inputs_not_mutated(trials):
    before = trials.copy()
    res = SpeedProfileModel.from_formula(FORMULA, trials).fit()
    res.predict(trials)
    DurationModel.from_formula(FORMULA, trials).fit().simulate(trials, 2, seed=0)
    pd.testing.assert_frame_equal(trials, before)


class _TrajectorySetLike:
    """Duck type of TrajectorySet: trial table without timing columns, clock times, beta_fit()."""

    def __init__(self, trials, seed=0):
        rng = np.random.default_rng(seed)
        self.trials = trials[["task", "agec"]].copy()
        n_frames = rng.integers(20, 40, len(trials))
        self.offsets = np.concatenate([[0], np.cumsum(n_frames)])
        rows = np.repeat(np.arange(len(trials)), n_frames)
        step = (trials["duration"].to_numpy() / (n_frames - 1))[rows]
        i = np.arange(self.offsets[-1]) - self.offsets[rows]
        self.time = 3.0 + i * step
        self._ab = trials[["beta_a", "beta_b"]].rename(columns={"beta_a": "a", "beta_b": "b"})

    def beta_fit(self):
        return self._ab.copy()


def test_trajectory_set_data(trials):
    ts = _TrajectorySetLike(trials)
    res = SpeedProfileModel.from_formula(FORMULA, ts).fit()
    ref = SpeedProfileModel.from_formula(FORMULA, trials).fit()
    np.testing.assert_allclose(res.params, ref.params, atol=1e-13)
    dur = DurationModel.from_formula(FORMULA, ts).fit()
    ref = DurationModel.from_formula(FORMULA, trials).fit()
    np.testing.assert_allclose(dur.params, ref.params, atol=1e-12)
    assert "duration" not in ts.trials.columns


def test_real_trajectory_set_and_its_residuals():
    from orientreg import quaternion as oq
    from orientreg.trajectory import TrajectorySet

    rng = np.random.default_rng(4)
    n = 24
    task = np.array(["t1", "t2"] * (n // 2))
    a = np.exp(np.where(task == "t1", 0.7, 1.1) + rng.normal(0, 0.1, n))
    b = np.exp(np.where(task == "t1", 1.0, 0.8) + rng.normal(0, 0.1, n))
    n_frames = rng.integers(30, 50, n)
    off = np.concatenate([[0], np.cumsum(n_frames)])
    row = np.repeat(np.arange(n), n_frames)
    t = (np.arange(off[-1]) - off[row]) / (n_frames[row] - 1)
    q = oq.expmap(special.betainc(a[row], b[row], t)[:, None] * np.array([0.3, -0.2, 1.0]))
    time = t * (n_frames[row] - 1) / 25.0
    ts = TrajectorySet(q, time, off, trials=pd.DataFrame({"task": task}))
    res = SpeedProfileModel.from_formula("~ task", ts).fit()
    fit = ts.beta_fit()
    X = np.column_stack([np.ones(n), task == "t2"])
    ref = sm.OLS(np.log(fit["a"].to_numpy()), X).fit()
    np.testing.assert_allclose(res.params["log_a"], ref.params, atol=1e-12)
    np.testing.assert_allclose(fit["a"], a, rtol=1e-3)  # the Beta fit recovers the truth
    dur = DurationModel.from_formula("~ task", ts).fit()
    np.testing.assert_allclose(dur.fittedvalues.groupby(task).mean().to_numpy(),
                               pd.Series(np.log((n_frames - 1) / 25.0)).groupby(task).mean(), atol=1e-12)
    sr = ts.slerp_residuals()
    res_sr = SpeedProfileModel.from_formula("~ task", sr).fit()
    np.testing.assert_allclose(res_sr.params, res.params, atol=1e-12)
    dur_sr = DurationModel.from_formula("~ task", sr).fit()
    np.testing.assert_allclose(dur_sr.params, dur.params, atol=1e-12)


def test_constant_durations_fit_without_warnings():
    # fixed-length trials: zero spread of log(duration); statsmodels' R-squared
    # would divide 0 by 0 (a RuntimeWarning, an error under this suite)
    tr = pd.DataFrame({"duration": [1.2] * 8, "task": ["a", "b"] * 4})
    res = DurationModel.from_formula("~ task", tr).fit()
    assert np.isnan(res.rsquared) and res.sigma2 == pytest.approx(0.0, abs=1e-25)
    np.testing.assert_allclose(res.predict(tr), 1.2, rtol=1e-13)
    np.testing.assert_allclose(res.simulate(tr, 3, seed=0), 1.2, rtol=1e-13)
    assert "log(duration)" in str(res.summary())


@pytest.mark.parametrize("text", [
    "kurtosistest only valid for n>=20 ... continuing anyway, n=8",  # scipy <= 1.12
    "`kurtosistest` p-value may be inaccurate with fewer than 20 observations; only n=8 "
    "observations were given.",  # scipy 1.13 - 1.15
])
def test_kurtosistest_filter_matches_every_scipy_wording(text):
    """Issue 28: on scipy 1.15 the old pattern let the warning through summary()."""
    import re
    import warnings

    from orientreg.timing import _KURTOSIS_WARNING

    assert re.match(_KURTOSIS_WARNING, text)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=_KURTOSIS_WARNING, category=UserWarning)
        warnings.warn(text, UserWarning)  # ignored, not an error


def test_constant_speed_shape_has_undefined_rsquared():
    # a = 2 for every trial: R-squared of log a is undefined (NaN, as for
    # constant durations), not -inf from rounding noise over a zero spread
    tr = pd.DataFrame({"beta_a": [2.0] * 8, "beta_b": np.linspace(1.5, 3.0, 8),
                       "task": ["a", "b"] * 4})
    res = SpeedProfileModel.from_formula("~ task", SlerpResiduals(np.zeros((8, 3, 3)),
                                                                  trials=tr)).fit()
    assert np.isnan(res.rsquared["log_a"])
    y = np.log(tr["beta_b"].to_numpy())
    X = np.column_stack([np.ones(8), tr["task"] == "b"])
    assert res.rsquared["log_b"] == pytest.approx(sm.OLS(y, X).fit().rsquared, rel=1e-10)


def test_old_keywords_of_simulate_warn_and_agree(trials):
    res = DurationModel.from_formula(FORMULA, trials).fit()
    rows = trials.iloc[:3]
    ref = res.simulate(rows, 4, seed=7, parameter_uncertainty=True)
    with pytest.warns(DeprecationWarning, match="rng= is deprecated"):
        old = res.simulate(rows, 4, rng=7, parameter_uncertainty=True)
    np.testing.assert_array_equal(old, ref)
    with pytest.warns(DeprecationWarning, match="params_uncertainty= is deprecated"):
        old = res.simulate(rows, 4, seed=7, params_uncertainty=True)
    np.testing.assert_array_equal(old, ref)
    # a SeedSequence is a seed too, as for numpy.random.default_rng
    np.testing.assert_array_equal(res.simulate(rows, 4, seed=np.random.SeedSequence(7)),
                                  res.simulate(rows, 4, seed=7))
    with pytest.raises(ValueError, match="seed= only"), pytest.warns(DeprecationWarning):
        res.simulate(rows, 4, seed=1, rng=1)
