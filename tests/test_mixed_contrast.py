"""Contrast curves of MixedBezierRegressionResults and their bands checked against closed forms (issues 16, 17)."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from orientreg.mixed import MixedBezierRegression, _example_data
from orientreg.residuals import SlerpResiduals


def _study(n_s=40, n_t=2, n_r=3, seed=1):
    """Curves simulated from the mixed model itself (degree 2, no within-curve deviation)."""
    rng = np.random.default_rng(seed)
    s, t, r = (a.ravel() for a in np.meshgrid(np.arange(n_s), np.arange(n_t), np.arange(n_r),
                                              indexing="ij"))
    grid = np.linspace(0.0, 1.0, 15)
    Su = np.array([[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]]) * 1e-3
    Sv = np.diag([1.0, 1.5, 0.8]) * 1e-3
    Se = np.array([[1.0, 0.3, 0.0], [0.3, 1.0, 0.0], [0.0, 0.0, 0.5]]) * 1e-3
    mu = np.array([[0.2, 0.1, 0.0], [0.25, 0.05, 0.02]])
    P = (mu[t] + rng.multivariate_normal(np.zeros(3), Su, n_s)[s]
         + rng.multivariate_normal(np.zeros(3), Sv, n_s * n_t)[s * n_t + t]
         + rng.multivariate_normal(np.zeros(3), Se, len(s)))
    Z = 2 * grid[None, :, None] * (1 - grid[None, :, None]) * P[:, None, :]
    trials = pd.DataFrame({"subject": [f"S{i}" for i in s], "task": [f"T{j}" for j in t]})
    return SlerpResiduals(Z, t=grid, trials=trials)


@pytest.fixture(scope="module")
def fitted():
    sr = _study()
    return MixedBezierRegression.from_formula("~ C(task)", sr, groups=["subject", "subject:task"]).fit()


def _curve_sd(res, rows_cov):
    """sd (m, n, 3) of the curve from per-row control-point covariances (m, p, p): a loop."""
    B = res.model.basis_matrix(res.model.data.t)  # (n, k)
    m, n, k = rows_cov.shape[0], B.shape[0], B.shape[1]
    sd = np.zeros((m, n, 3))
    for i in range(m):
        for j in range(n):
            for c in range(3):
                a = np.zeros(3 * k)
                a[c::3] = B[j]
                sd[i, j, c] = np.sqrt(a @ rows_cov[i] @ a)
    return sd


def test_contrast_curve_wald_equals_loop():
    sr = _example_data()
    res = MixedBezierRegression.from_formula("~ C(task) + height", sr, groups="subject").fit()
    params = res.params.to_numpy()
    V = res.cov_params().to_numpy()
    names = res.model.exog_names
    B = res.model.basis_matrix(sr.t)
    n_exog, p = params.shape
    for spec in ({"C(task)": ["T0", "T1", "T2"]}, {"C(task)": ["T1", "T2"]}):
        cc = res.contrast_curve(spec)
        L = np.zeros((len(spec["C(task)"]) - 1, n_exog))
        for i, lev in enumerate(spec["C(task)"][1:]):
            L[i, names.index(f"C(task)[T.{lev}]")] = 1.0
            if spec["C(task)"][0] != "T0":
                L[i, names.index(f"C(task)[T.{spec['C(task)'][0]}]")] = -1.0
        for j in range(1, len(sr.t) - 1):
            # effect (r, 3) and its map from vec(params) (response major: column a = P_m coord c)
            A = np.zeros((L.shape[0] * 3, p * n_exog))
            for i in range(L.shape[0]):
                for c in range(3):
                    for mm in range(B.shape[1]):
                        a = 3 * mm + c
                        A[3 * i + c, a * n_exog:(a + 1) * n_exog] += B[j, mm] * L[i]
            e = A @ params.T.ravel()
            W = e @ np.linalg.solve(A @ V @ A.T, e)
            assert cc.statistic[j] == pytest.approx(W, rel=1e-10)
            assert np.allclose(cc.effect[j].ravel(), e, rtol=1e-10, atol=1e-14)
        assert cc.statistic[0] == 0.0 and cc.statistic[-1] == 0.0
        # task varies within people: trial-level containment df (72 trials - 8 people - 2 columns)
        assert cc.pointwise_reference == (
            "Hotelling T2(3, 62.0), exact" if L.shape[0] == 1
            else "Lawley-Hotelling (3 x 2, df 62.0), Monte Carlo (2e4 draws)")
    cc = res.contrast_curve(np.eye(n_exog)[[names.index("height")]])
    assert res.contrast_df(np.eye(n_exog)[[names.index("height")]]) == 6.0  # 8 people - 2
    assert cc.pointwise_reference == "Hotelling T2(3, 6.0), exact"
    assert "person-level" in cc.variation


def test_contrast_curve_small_df_falls_back_to_chi2():
    sr = _example_data()
    sr = sr.select(sr.trials["subject"].isin(["S0", "S1", "S2", "S3"]).to_numpy())
    res = MixedBezierRegression.from_formula("~ C(task) + height", sr, groups="subject").fit()
    L = np.zeros((1, len(res.model.exog_names)))
    L[0, res.model.exog_names.index("height")] = 1.0
    with pytest.warns(UserWarning, match="chi-square"):
        cc = res.contrast_curve(L)
    assert cc.pointwise_reference == "chi2(3)"


def test_pointwise_band_new_people_is_normal_quantile(fitted):
    res = fitted
    exog = pd.DataFrame({"task": ["T0", "T1"]})
    band = res.prediction_band(exog, level=0.95, kind="pointwise", n_sims=20000, seed=3,
                               within=False, cov_uncertainty=False)
    sd = _curve_sd(res, res.prediction_cov(exog))
    mean = res.model.evaluate(res.predict(exog))
    z = stats.norm.ppf(0.975)
    inner = slice(1, -1)
    # Monte Carlo sd of a 2.5% quantile of 20000 normals: 0.019 sd; tolerance 0.08 sd
    assert np.all(np.abs(band.upper - (mean + z * sd))[:, inner] <= 0.08 * sd[:, inner])
    assert np.all(np.abs(band.lower - (mean - z * sd))[:, inner] <= 0.08 * sd[:, inner])
    np.testing.assert_allclose(band.mean, mean, rtol=1e-12, atol=1e-15)


def test_pointwise_band_known_people(fitted):
    res = fitted
    exog = pd.DataFrame({"task": ["T0", "T1", "T0"], "subject": ["S3", "S3", "S5"]})
    band = res.prediction_band(exog, level=0.9, kind="pointwise", n_sims=20000, seed=4,
                               within=False, people="known", cov_uncertainty=False)
    np.testing.assert_allclose(band.mean, res.model.evaluate(res.predict(exog, kind="conditional")),
                               rtol=1e-12, atol=1e-15)
    X, _ = res.model._design_for(exog)
    V4 = res._cov.reshape(3, X.shape[1], 3, X.shape[1])
    plug = res.cov_resid.to_numpy()[None] + np.einsum("mk,akbl,ml->mab", X, V4, X)
    # the trial covariance plus the effects' prediction error (Henderson; checked
    # against dense matrices in test_mixed_bands.py): wider than the BLUPs plugged in
    cov = res._band_parts(exog, "known")[3]
    assert all(np.linalg.eigvalsh(c - c0).min() > 0 for c, c0 in zip(cov, plug))
    sd = _curve_sd(res, cov)
    z = stats.norm.ppf(0.95)
    inner = slice(1, -1)
    assert np.all(np.abs(band.upper - (band.mean + z * sd))[:, inner] <= 0.08 * sd[:, inner])
    # a cell the fit never saw (S3 in task T2 does not exist: new level of subject:task)
    new = pd.DataFrame({"task": ["T1"], "subject": ["S3"]})
    sr = res.model.data
    keep = ~((sr.trials["subject"] == "S3") & (sr.trials["task"] == "T1")).to_numpy()
    res2 = MixedBezierRegression.from_formula("~ C(task)", sr.select(keep),
                                              groups=["subject", "subject:task"]).fit()
    b2 = res2.prediction_band(new, level=0.9, n_sims=20000, seed=5, within=False, people="known", cov_uncertainty=False)
    X, _ = res2.model._design_for(new)
    mean = X @ res2.params.to_numpy() + res2.random_effects["subject"].loc["S3"].to_numpy()
    np.testing.assert_allclose(b2.mean[0], res2.model.evaluate(mean.reshape(1, 1, 3))[0],
                               rtol=1e-12, atol=1e-15)
    V4 = res2._cov.reshape(3, X.shape[1], 3, X.shape[1])
    plug = (res2.cov_resid.to_numpy() + res2.cov_re["subject:task"].to_numpy())[None] \
        + np.einsum("mk,akbl,ml->mab", X, V4, X)
    cov = res2._band_parts(new, "known")[3]
    assert np.linalg.eigvalsh(cov[0] - plug[0]).min() > 0
    sd = _curve_sd(res2, cov)
    assert np.all(np.abs(b2.upper - (b2.mean + z * sd))[:, inner] <= 0.08 * sd[:, inner])
    with pytest.raises(ValueError, match="never saw"):
        res.prediction_band(pd.DataFrame({"task": ["T0"], "subject": ["nobody"]}), people="known")
    with pytest.raises(ValueError, match="people must be"):
        res.prediction_band(exog, people="old")


def test_simultaneous_band_whole_curve_coverage_new_people(fitted):
    # new people's curves drawn from the model with its (fitted, so known) covariances:
    # N(x B, Sigma_1 + Sigma_2 + Sigma_e + x' Var(B) x), by plain multivariate normals
    res = fitted
    exog = pd.DataFrame({"task": ["T0"]})
    band = res.prediction_band(exog, level=0.95, kind="simultaneous", n_sims=4000, seed=6,
                               within=False, cov_uncertainty=False)
    rng = np.random.default_rng(7)
    P = rng.multivariate_normal(res.predict(exog).reshape(3), res.prediction_cov(exog)[0], 2000)
    curves = res.model.evaluate(P.reshape(2000, 1, 3))
    cover = band.contains(curves).mean()
    # Monte Carlo sd about 0.006 (2000 curves, 4000 draws for the critical value)
    assert abs(cover - 0.95) <= 0.015
    pw = res.prediction_band(exog, level=0.95, kind="pointwise", n_sims=4000, seed=6,
                             within=False, cov_uncertainty=False)
    assert pw.contains(curves).mean() < cover - 0.02


def test_prediction_coverage_takes_the_mixed_model():
    from orientreg.coverage import prediction_coverage

    sr = _study(n_s=4, n_t=2, n_r=2, seed=2)
    mod = MixedBezierRegression.from_formula("~ C(task)", sr, groups="subject")
    cov = prediction_coverage(mod, sr, level=0.9, kind="simultaneous", n_sims=200, within=False)

    def fit(train):
        return MixedBezierRegression.from_formula("~ C(task)", train,
                                                  groups="subject").fit()

    ref = prediction_coverage(fit, sr, level=0.9, kind="simultaneous", n_sims=200, within=False)
    pd.testing.assert_frame_equal(cov.frame, ref.frame)
    assert "MixedBezierRegression" in cov.model and "new people" in cov.model
    assert cov.n_trials == len(sr)
