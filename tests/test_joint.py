"""Joint residual covariance of shape, speed and duration, and joint draws (issue 16, item 1)."""

import json

import numpy as np
import pandas as pd
import pytest
import statsmodels.api as sm

from orientreg.joint import joint_residual_cov
from orientreg.model import BezierRegression
from orientreg.predictor import TrajectoryModel
from orientreg.residuals import SlerpResiduals
from orientreg.timing import DurationModel, SpeedProfileModel


@pytest.fixture(scope="module")
def data():
    """Trials whose shape, speed and duration residuals are correlated by construction."""
    rng = np.random.default_rng(5)
    n = 300
    g = np.array(["a", "b", "c"])[rng.integers(0, 3, n)]
    common = rng.normal(size=n)
    t = np.linspace(0, 1, 20)
    amp = 0.2 + 0.05 * (g == "b") + 0.03 * common + rng.normal(0, 0.02, n)
    Z = np.sin(np.pi * t)[None, :, None] * np.stack([amp, 0.5 * amp, -amp], axis=1)[:, None, :]
    Z = Z + np.sin(2 * np.pi * t)[None, :, None] * rng.normal(0, 0.02, (n, 1, 3))
    trials = pd.DataFrame({
        "g": g, "x": rng.normal(size=n),
        "beta_a": np.exp(0.7 - 0.2 * common + rng.normal(0, 0.1, n)),
        "beta_b": np.exp(0.8 + 0.1 * common + rng.normal(0, 0.1, n)),
        "duration": np.exp(0.1 * common + rng.normal(0, 0.1, n)),
    })
    return SlerpResiduals(Z, t=t, trials=trials)


def test_joint_cov_equals_stacked_ols_residuals(data):
    # shape ~ C(g) (degree 3), speed ~ x, duration ~ C(g) + x: different designs
    shape = BezierRegression.from_formula("~ C(g)", data, degree=3).fit()
    speed = SpeedProfileModel.from_formula("~ x", data).fit()
    dur = DurationModel.from_formula("~ C(g) + x", data).fit()
    cov = joint_residual_cov(shape, speed, dur)
    # oracle: statsmodels OLS per response column, residuals stacked, df per model
    tr = data.trials
    Xs = sm.add_constant(pd.get_dummies(tr["g"], drop_first=True, dtype=float))
    Xd = Xs.assign(x=tr["x"])
    Xv = sm.add_constant(tr[["x"]])
    P = shape.model.endog.to_numpy()
    cols = [sm.OLS(P[:, j], Xs).fit() for j in range(P.shape[1])]
    cols += [sm.OLS(np.log(tr[c]), Xv).fit() for c in ("beta_a", "beta_b")]
    cols += [sm.OLS(np.log(tr["duration"]), Xd).fit()]
    E = np.column_stack([np.asarray(f.resid) for f in cols])
    df = np.array([f.df_resid for f in cols])
    expected = E.T @ E / np.sqrt(np.outer(df, df))
    np.testing.assert_allclose(cov.to_numpy(), expected, rtol=1e-10, atol=1e-14)
    # diagonal blocks: each model's own residual covariance
    np.testing.assert_allclose(cov.iloc[:6, :6], shape.cov_resid, rtol=1e-10)
    np.testing.assert_allclose(cov.iloc[6:8, 6:8], speed.cov_resid, rtol=1e-10)
    assert cov.iloc[8, 8] == pytest.approx(dur.sigma2, rel=1e-10)
    assert cov.columns[-1] == "log(duration)"


def test_joint_draws_sample_covariance(data):
    tm = TrajectoryModel.from_formulas(data, shape="~ C(g)", speed="~ x", duration="~ x")
    Sigma = tm._joint
    exog = pd.DataFrame({"g": ["b"], "x": [0.3]})
    draws = tm.simulate_joint(exog, n_sims=20000, seed=1).to_numpy()
    S = np.cov(draws.T)
    # Monte Carlo sd of a sample covariance entry: sqrt((s_ii s_jj + s_ij^2) / n); 4.5 sd
    # over 15 entries (a 1-in-10^4 chance of failing per entry for a correct draw)
    sd = np.sqrt((np.outer(np.diag(Sigma), np.diag(Sigma)) + Sigma ** 2) / 20000)
    assert np.all(np.abs(S - Sigma) < 4.5 * sd)
    mean = np.concatenate([tm._shape.linear(exog), tm._speed.linear(exog),
                           tm._duration.linear(exog)], axis=1)[0]
    assert np.all(np.abs(draws.mean(axis=0) - mean) < 4.5 * np.sqrt(np.diag(Sigma) / 20000))
    # the correlation built into the data is there (speed log a against duration: negative)
    r = Sigma[3, 5] / np.sqrt(Sigma[3, 3] * Sigma[5, 5])
    assert r < -0.3


def test_joint_is_default_and_independent_is_one_flag(data):
    tm = TrajectoryModel.from_formulas(data, shape="~ C(g)")
    assert tm._joint is not None
    ind = TrajectoryModel.from_formulas(data, shape="~ C(g)", joint=False)
    assert ind._joint is None
    exog = pd.DataFrame({"g": ["a"]})
    d_ind = ind.simulate_joint(exog, 20000, seed=2).to_numpy()
    off = np.cov(d_ind.T)[:3, 3:]
    assert np.all(np.abs(off) < 5 * np.sqrt(np.outer(np.diag(tm._joint)[:3], np.diag(tm._joint)[3:]) / 20000))
    # simulate and simulate_joint draw the same numbers (same generator, same order)
    q0 = [0, 0, 0, 1.0]
    sims = tm.simulate(exog, q0, q0, n_sims=3, seed=7)
    j = tm.simulate_joint(exog, n_sims=3, seed=7)
    n_frames = sims.groupby("sim").size().to_numpy()
    expected = np.maximum(np.round(np.exp(j["log(duration)"].to_numpy()) * tm.fs).astype(int) + 1, 2)
    np.testing.assert_array_equal(n_frames, expected)


def test_file_round_trip_versions(data, tmp_path):
    tm = TrajectoryModel.from_formulas(data, shape="~ C(g)", speed="~ x", duration="~ x")
    path = tmp_path / "m.json"
    tm.save(path)
    spec = json.loads(path.read_text())
    assert spec["format_version"] == 2 and spec["joint_cov"]["blocks"] == ["shape", "speed", "duration"]
    loaded = TrajectoryModel.load(path)
    exog = pd.DataFrame({"g": ["c", "a"], "x": [0.1, -1.0]})
    pd.testing.assert_frame_equal(loaded.simulate_joint(exog, 50, seed=3), tm.simulate_joint(exog, 50, seed=3),
                                  rtol=1e-12)
    # a version-1 file (no joint covariance) still loads and draws independently
    old = {k: v for k, v in spec.items() if k not in ("joint_cov", "within")}
    old["format_version"] = 1
    v1 = TrajectoryModel.from_dict(old)
    assert v1._joint is None and v1._within is None and v1.to_dict()["format_version"] == 1
    pd.testing.assert_frame_equal(v1.predict(exog, [0, 0, 0, 1.0], [0, 0, 0.6, 0.8]),
                                  tm.predict(exog, [0, 0, 0, 1.0], [0, 0, 0.6, 0.8]))
    ind = TrajectoryModel.from_formulas(data, shape="~ C(g)", speed="~ x", duration="~ x", joint=False)
    assert "joint_cov" not in ind.to_dict()
    bad = dict(spec, joint_cov={"cov": [[1.0]]})
    with pytest.raises(ValueError, match=r"joint_cov(\.cov)? must"):
        TrajectoryModel.from_dict(bad)
