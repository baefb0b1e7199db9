"""Tests of orientreg.model (BezierRegression), orientreg.results and orientreg.compat.

Oracles from outside the package: statsmodels (OLS per column, MultivariateLS
and MANOVA fitted from their own formulas on the same control points), a
closed-form Bernstein least-squares fit written here, scipy's Rotation/Slerp
for trajectories, and plain per-trial loops.
"""

import re
from math import comb

import numpy as np
import pandas as pd
import pytest
import statsmodels.api as sm
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp
from scipy.special import betainc
from statsmodels.iolib.summary import Summary
from statsmodels.multivariate.manova import MANOVA
from statsmodels.multivariate.multivariate_ols import MultivariateLS, MultivariateTestResults

from orientreg import bezier
from orientreg import quaternion as oq
from orientreg.bezier import control_point_names, design_matrix as basis_matrix
from orientreg.model import BezierRegression
from orientreg.residuals import SlerpResiduals
from orientreg.results import BezierRegressionResults, MarginalityWarning
from orientreg.trajectory import TrajectorySet
from orientreg.speed import BetaSpeedProfile

FORMULA = "~ C(pod) * C(block) + height"
STATS = ["Wilks' lambda", "Pillai's trace", "Hotelling-Lawley trace", "Roy's greatest root"]


# ----------------------------------------------------------------------------- data
def make_data(degree=3, n_points=30, reps=3, seed=0, noise=0.03):
    """Synthetic study: 4 subjects x 3 pods x 2 blocks x reps, known effects."""
    rng = np.random.default_rng(seed)
    rows = [
        (f"S{s}", pod, block, r)
        for s in range(4)
        for pod in ("p1", "p2", "p3")
        for block in ("b1", "b2")
        for r in range(reps)
    ]
    trials = pd.DataFrame(rows, columns=["subject", "pod", "block", "rep"])
    trials.index = pd.Index([f"T{i:03d}" for i in range(len(trials))], name="trial")
    trials["height"] = trials["subject"].map({"S0": 1.62, "S1": 1.71, "S2": 1.80, "S3": 1.77})
    n, k = len(trials), degree - 1
    base = rng.normal(0.0, 0.3, (k, 3))
    pod_eff = {"p1": 0.0, "p2": 0.15, "p3": -0.1}
    block_eff = {"b1": 0.0, "b2": 0.08}
    P = (
        base[None]
        + trials["pod"].map(pod_eff).to_numpy()[:, None, None]
        + trials["block"].map(block_eff).to_numpy()[:, None, None] * np.array([1.0, -1.0, 0.5])
        + (trials["height"].to_numpy() - 1.7)[:, None, None] * 0.5
        + rng.normal(0.0, 0.05, (n, k, 3))
    )
    t = np.linspace(0.0, 1.0, n_points)
    wiggle = np.sin(3 * np.pi * t)[None, :, None] * rng.normal(0.0, noise, (n, 1, 3))
    Z = bezier.eval_bezier(P, t) + wiggle
    trials["beta_a"] = rng.uniform(1.5, 3.0, n)
    trials["beta_b"] = rng.uniform(1.5, 3.0, n)
    alpha = betainc(trials["beta_a"].to_numpy()[:, None], trials["beta_b"].to_numpy()[:, None], t[None])
    return SlerpResiduals(Z, t=t, trials=trials, speed="empirical", alpha=alpha)


def oracle_control_points(Z, t, d):
    """Closed-form Bernstein design and one lstsq per curve (plain loop)."""
    B = np.array([[comb(d, m) * u**m * (1 - u) ** (d - m) for m in range(1, d)] for u in t[1:-1]])
    return np.array([np.linalg.lstsq(B, z[1:-1], rcond=None)[0] for z in Z])


def sm_frame(data, d):
    P = oracle_control_points(data.tangent, data.t, d)
    names = control_point_names(d - 1)
    df = data.trials.copy()
    for j, name in enumerate(names):
        df[name] = P.reshape(len(df), -1)[:, j]
    return df, names


@pytest.fixture(scope="module")
def data3():
    return make_data(degree=3)


@pytest.fixture(scope="module")
def res3(data3):
    return BezierRegression.from_formula(FORMULA, data3, degree=3).fit()


@pytest.fixture(scope="module")
def res2():
    return BezierRegression.from_formula("~ C(pod) + height", make_data(degree=2, seed=3), degree=2).fit()


class FakeSpeedModel:
    """Timing-models protocol: a Beta profile per row, random Beta parameters."""

    def predict(self, exog):
        return [BetaSpeedProfile(1.5 + 0.5 * i, 2.0) for i in range(len(exog))]

    def simulate(self, exog, n_sims, rng):
        m = len(exog)
        return 1.5 + rng.uniform(size=(n_sims, m)), 2.0 + rng.uniform(size=(n_sims, m))


class FakeDurationModel:
    def predict(self, exog):
        return np.linspace(0.8, 1.2, len(exog))

    def simulate(self, exog, n_sims, rng):
        return 0.9 + 0.2 * rng.uniform(size=(n_sims, len(exog)))


# ----------------------------------------------------------------------------- model
def test_response_is_fit_bezier_and_oracle(data3):
    mod = BezierRegression.from_formula(FORMULA, data3, degree=3)
    np.testing.assert_array_equal(mod.control_points, bezier.fit_bezier(data3.tangent, 3, t=data3.t))
    np.testing.assert_allclose(
        mod.control_points, oracle_control_points(data3.tangent, data3.t, 3), rtol=0, atol=1e-12
    )
    assert mod.endog_names == ["P1_x", "P1_y", "P1_z", "P2_x", "P2_y", "P2_z"]
    assert list(mod.endog.index) == list(data3.trials.index)
    assert mod.exog_names[:3] == ["Intercept", "C(pod)[T.p2]", "C(pod)[T.p3]"]
    assert "C(pod)[T.p2]:C(block)[T.b2]" in mod.exog_names


@pytest.mark.parametrize("degree", [2, 3, 4])
def test_params_bse_match_statsmodels_ols_per_column(degree):
    data = make_data(degree=degree, seed=degree)
    res = BezierRegression.from_formula(FORMULA, data, degree=degree).fit()
    df, names = sm_frame(data, degree)
    rhs = FORMULA.replace("~", "")
    for name in names:
        ols = sm.OLS.from_formula(f"{name} ~ {rhs}", df).fit()
        assert list(res.params.index) == list(ols.params.index)
        for attr in ("params", "bse", "tvalues", "pvalues"):
            np.testing.assert_allclose(
                getattr(res, attr)[name].to_numpy(), getattr(ols, attr).to_numpy(), rtol=1e-10, atol=1e-12
            )
        np.testing.assert_allclose(res.rsquared[name], ols.rsquared, rtol=1e-10)
        for alpha in (0.05, 0.1):
            ci = res.conf_int(alpha=alpha).loc[name]
            np.testing.assert_allclose(ci.to_numpy(), ols.conf_int(alpha=alpha).to_numpy(), rtol=1e-10, atol=1e-12)
    assert res.nobs == len(df)
    assert res.df_resid == ols.df_resid


def test_against_multivariate_ls_and_manova(data3, res3):
    df, names = sm_frame(data3, 3)
    formula = " + ".join(names) + " " + FORMULA
    ref = MultivariateLS.from_formula(formula, df).fit()
    np.testing.assert_allclose(res3.params.to_numpy(), np.asarray(ref.params), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res3.bse.to_numpy(), np.asarray(ref.bse), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res3.cov_resid.to_numpy(), np.asarray(ref.cov_resid), rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(res3.cov_params().to_numpy(), np.asarray(ref.cov_params()), rtol=1e-10, atol=1e-16)
    resid = res3.resid.reshape(res3.nobs, -1)
    np.testing.assert_allclose(res3.cov_resid.to_numpy(), resid.T @ resid / res3.df_resid, rtol=1e-10, atol=1e-14)

    with pytest.warns(MarginalityWarning, match=r"C\(pod\) \(in C\(pod\):C\(block\)\)"):
        mine = res3.mv_test()
    assert isinstance(mine, MultivariateTestResults)
    terms = ["Intercept", "C(pod)", "C(block)", "C(pod):C(block)", "height"]
    assert list(mine.results) == terms
    for other in (ref.mv_test(), MANOVA.from_formula(formula, df).mv_test()):
        assert list(other.results) == terms
        for term in terms:
            a = mine[term]["stat"]
            b = other[term]["stat"]
            assert list(a.index) == STATS
            np.testing.assert_allclose(a.to_numpy(float), b.to_numpy(float), rtol=1e-10, atol=1e-12)
    with pytest.warns(MarginalityWarning):
        skipped = res3.mv_test(skip_intercept_test=True)
    assert "Intercept" not in skipped.results
    # in a notebook: HTML tables (statsmodels' summary as HTML), not a bare repr
    page = skipped._repr_html_()
    assert page == skipped.summary().as_html() and page.count("<table") >= len(skipped.results)
    wilks = f"{float(skipped['height']['stat']['Value'].iloc[0]):.4f}"  # Wilks' lambda
    assert wilks in page and repr(skipped) == str(skipped)


def test_array_form_matches_formula(data3, res3):
    import patsy

    X = np.asarray(patsy.dmatrix(FORMULA, data3.trials))
    res = BezierRegression(data3, X, degree=3).fit()
    np.testing.assert_allclose(res.params.to_numpy(), res3.params.to_numpy(), rtol=1e-10, atol=1e-12)
    assert list(res.params.index) == [f"x{j + 1}" for j in range(X.shape[1])]
    mv = res.mv_test()
    assert list(mv.results) == list(res.params.index)
    # a DataFrame from patsy brings its design_info: terms and prediction work
    Xdf = patsy.dmatrix(FORMULA, data3.trials, return_type="dataframe")
    res_df = BezierRegression(data3, Xdf, degree=3).fit()
    with pytest.warns(MarginalityWarning):
        assert list(res_df.mv_test().results) == list(res3.mv_test().results)
    np.testing.assert_allclose(res_df.predict(data3.trials.iloc[:3]), res3.fittedvalues[:3], atol=1e-12)
    # plain array prediction
    np.testing.assert_allclose(res.predict(X[:4]), res3.fittedvalues[:4], atol=1e-12)


def test_rsquared_without_intercept_matches_ols(data3):
    res = BezierRegression.from_formula("~ 0 + C(pod) + height", data3, degree=3).fit()
    df, names = sm_frame(data3, 3)
    for name in names:
        ols = sm.OLS.from_formula(f"{name} ~ 0 + C(pod) + height", df).fit()
        np.testing.assert_allclose(res.rsquared[name], ols.rsquared, rtol=1e-10)
    res1 = BezierRegression(data3, data3.trials[["height"]].to_numpy(), degree=3).fit()
    ols = sm.OLS(res1.model.endog["P1_x"].to_numpy(), data3.trials[["height"]].to_numpy()).fit()
    np.testing.assert_allclose(res1.rsquared["P1_x"], ols.rsquared, rtol=1e-10)


def test_subset_by_mask_and_ids(data3):
    mask = (data3.trials["subject"] != "S3").to_numpy()
    a = BezierRegression.from_formula("~ C(pod) + height", data3, degree=3, subset=mask).fit()
    ids = data3.trials.index[mask]
    b = BezierRegression.from_formula("~ C(pod) + height", data3, degree=3, subset=list(ids)).fit()
    sub = SlerpResiduals(data3.tangent[mask], t=data3.t, trials=data3.trials[mask], alpha=data3.alpha[mask])
    c = BezierRegression.from_formula("~ C(pod) + height", sub, degree=3).fit()
    np.testing.assert_allclose(a.params.to_numpy(), c.params.to_numpy(), rtol=1e-12)
    np.testing.assert_allclose(b.params.to_numpy(), c.params.to_numpy(), rtol=1e-12)
    assert a.nobs == mask.sum()
    with pytest.raises(ValueError, match=r"subset: unknown trial ids: \[.nope.\]"):
        BezierRegression.from_formula("~ 1", data3, subset=["nope"])
    with pytest.raises(ValueError, match="subset: boolean mask must have one entry per trial"):
        BezierRegression.from_formula("~ 1", data3, subset=mask[:-1])


def test_rank_deficient_design_names_aliased_columns():
    data = make_data(degree=2)
    keep = ~((data.trials["subject"] == "S0") & (data.trials["pod"] == "p3")).to_numpy()
    # the message names exactly the empty-cell column: S0 is the reference level, so
    # the empty cell S0 x p3 makes C(pod)[T.p3] collinear with the p3 interactions
    with pytest.raises(ValueError) as info:
        BezierRegression.from_formula("~ C(subject) * C(pod)", data, degree=2, subset=keep)
    assert "C(subject)[T.S3]:C(pod)[T.p3]" in str(info.value)
    # an exact duplicate column, array form
    X = np.column_stack([np.ones(data.n_trials), data.trials["height"], 2 * data.trials["height"]])
    with pytest.raises(ValueError, match=r"\['x3'\]"):
        BezierRegression(data, X)
    # a covariate constant within subject is aliased with the subject factor
    with pytest.raises(ValueError, match=r"\['height'\]"):
        BezierRegression.from_formula("~ C(subject) + height", data)


def test_bad_input_errors(data3):
    with pytest.raises(ValueError, match="left-hand side"):
        BezierRegression.from_formula("y ~ C(pod)", data3)
    with pytest.raises(ValueError, match="'weight'"):
        BezierRegression.from_formula("~ C(pod) + weight", data3)
    with pytest.raises(ValueError, match="cannot parse"):
        BezierRegression.from_formula("~ C(pod) +", data3)
    with pytest.raises(ValueError, match="degree"):
        BezierRegression.from_formula("~ 1", data3, degree=1)
    with pytest.raises(ValueError, match="basis"):
        BezierRegression.from_formula("~ 1", data3, basis="fourier")
    with pytest.raises(ValueError, match="SlerpResiduals"):
        BezierRegression.from_formula("~ 1", data3.trials)
    trials = data3.trials.copy()
    trials.loc["T004", "height"] = np.nan
    bad = SlerpResiduals(data3.tangent, t=data3.t, trials=trials)
    with pytest.raises(ValueError, match=r"'height'.*T004"):
        BezierRegression.from_formula("~ height", bad)
    with pytest.raises(ValueError, match="one row per trial"):
        BezierRegression(data3, np.ones((3, 1)))
    with pytest.raises(ValueError, match="degrees of freedom"):
        BezierRegression(SlerpResiduals(data3.tangent[:2], t=data3.t), np.eye(2))
    assert trials.loc["T004"].isna().any()  # caller's frame untouched by the failed fit


def test_inputs_not_mutated(data3):
    tangent = data3.tangent.copy()
    trials = data3.trials.copy()
    res = BezierRegression.from_formula(FORMULA, data3, degree=3).fit()
    exog = data3.trials.iloc[:3].copy()
    exog_copy = exog.copy()
    res.predict_trajectory(exog, [0, 0, 0, 1.0], [0, 0.2, 0, 0.98])
    np.testing.assert_array_equal(data3.tangent, tangent)
    pd.testing.assert_frame_equal(data3.trials, trials)
    pd.testing.assert_frame_equal(exog, exog_copy)


def test_bspline_basis(data3):
    with pytest.raises(ValueError, match="n_knots"):
        BezierRegression.from_formula("~ 1", data3, degree=3, n_knots=2)
    for degree, n_knots in [(1, 2), (3, None), (2, 3)]:
        res = BezierRegression.from_formula("~ C(pod)", data3, degree=degree, basis="bspline", n_knots=n_knots).fit()
        B = basis_matrix(data3.t, degree, "bspline", n_knots)
        Y = np.moveaxis(data3.tangent[:, 1:-1], 1, 0).reshape(len(B) - 2, -1)
        P = np.linalg.lstsq(B[1:-1], Y, rcond=None)[0]
        np.testing.assert_allclose(res.model.control_points, np.moveaxis(P.reshape(B.shape[1], -1, 3), 0, 1), atol=1e-10)
        assert res.model.endog_names == control_point_names(B.shape[1])
        s, e = oq.expmap([0.1, 0.2, 0.3]), oq.expmap([-0.4, 0.0, 0.5])
        q = res.predict_trajectory(data3.trials.iloc[:2], s, e, n_frames=17)
        np.testing.assert_allclose(q[:, 0], np.broadcast_to(s, (2, 4)), atol=1e-12)
        np.testing.assert_allclose(q[:, -1], np.broadcast_to(e, (2, 4)), atol=1e-12)
        assert "bspline" in res.summary().as_text()


# ----------------------------------------------------------------------------- results
def test_predict_training_rows_equals_fittedvalues(data3, res3):
    np.testing.assert_allclose(res3.predict(data3.trials), res3.fittedvalues, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(res3.predict(), res3.fittedvalues)
    assert res3.fittedvalues.shape == (data3.n_trials, 2, 3)
    np.testing.assert_allclose(res3.fittedvalues + res3.resid, res3.model.control_points, atol=1e-14)
    # only the columns the formula uses are needed, in any order
    exog = data3.trials[["height", "block", "pod"]].iloc[[5, 2]]
    np.testing.assert_allclose(res3.predict(exog), res3.fittedvalues[[5, 2]], atol=1e-13)


def test_formula_functions_and_stateful_transforms(data3):
    res = BezierRegression.from_formula("~ C(pod) + np.log(height) + center(height)", data3, degree=3)
    assert res.exog_names[-2:] == ["np.log(height)", "center(height)"]
    with pytest.raises(ValueError, match=r"\['center\(height\)'\]"):  # height - mean: aliased
        BezierRegression.from_formula("~ height + center(height)", data3, degree=3)
    fit = BezierRegression.from_formula("~ C(pod) + center(height)", data3, degree=3).fit()
    one = data3.trials.iloc[[10]]
    np.testing.assert_allclose(fit.predict(one), fit.fittedvalues[[10]], atol=1e-13)  # training mean kept
    np.testing.assert_allclose(fit.predict(one.iloc[0]), fit.fittedvalues[[10]], atol=1e-13)  # a Series row
    np.testing.assert_allclose(
        fit.predict({"pod": "p2", "height": 1.75}),
        fit.predict(pd.DataFrame({"pod": ["p2"], "height": [1.75]})),
        atol=1e-15,
    )


def test_predict_unseen_levels_and_missing_columns(res3):
    good = pd.DataFrame({"pod": ["p1"], "block": ["b2"], "height": [1.7]})
    assert res3.predict(good).shape == (1, 2, 3)
    with pytest.raises(ValueError, match="p9"):
        res3.predict(good.assign(pod="p9"))
    with pytest.raises(ValueError, match=r"\['height'\]"):
        res3.predict(good.drop(columns="height"))
    with pytest.raises(ValueError, match="height"):
        res3.predict(good.assign(height=np.nan))
    with pytest.raises(ValueError, match="'height' of exog must be numeric"):
        res3.predict(good.assign(height="tall"))
    with pytest.raises(ValueError, match="DataFrame"):
        res3.predict(np.ones((1, 8)))


def scipy_trajectory(start, end, alpha, curve):
    """One row by scipy: Slerp between the endpoints, times the rotation vectors."""
    key = Rotation.from_quat(np.stack([start, end]))
    S = Slerp([0.0, 1.0], key)(alpha)
    return (S * Rotation.from_rotvec(curve)).as_quat()


def test_predict_trajectory_against_scipy(data3, res3):
    exog = data3.trials.iloc[[0, 7, 20]]
    rng = np.random.default_rng(5)
    start = Rotation.random(3, random_state=1).as_quat()
    end = (Rotation.from_quat(start) * Rotation.from_rotvec(rng.normal(0, 0.6, (3, 3)))).as_quat()
    q = res3.predict_trajectory(exog, start, end, n_frames=40)
    assert q.shape == (3, 40, 4)
    t = np.linspace(0, 1, 40)
    alpha_avg = np.interp(t, data3.t, data3.alpha.mean(axis=0))
    P = res3.predict(exog)
    for i in range(3):
        curve = sum(P[i, m - 1] * comb(3, m) * t[:, None] ** m * (1 - t[:, None]) ** (3 - m) for m in (1, 2))
        ref = scipy_trajectory(start[i], end[i], alpha_avg, curve)
        np.testing.assert_allclose(oq.angle(q[i], ref), 0.0, atol=1e-9)
        np.testing.assert_allclose(q[i, 0], start[i], atol=1e-12)
        np.testing.assert_allclose(q[i, -1], end[i] * np.sign(start[i] @ end[i]), atol=1e-12)


def test_predict_trajectory_recovers_control_points(data3, res3):
    exog = data3.trials.iloc[[3, 4]]
    start = np.array([0.1, -0.2, 0.3, 0.9]) / np.linalg.norm([0.1, -0.2, 0.3, 0.9])
    end = oq.qmul(start, oq.expmap([0.4, 0.3, -0.5]))
    prof = BetaSpeedProfile(2.0, 3.0)
    q = res3.predict_trajectory(exog, start, end, n_frames=30, speed=prof)
    t = np.linspace(0, 1, 30)
    S = oq.slerp(start, end, prof.alpha(t))
    Z = oq.logmap(oq.qmul(oq.qconj(S), q))
    np.testing.assert_allclose(bezier.fit_bezier(Z, 3), res3.predict(exog), atol=1e-10)
    # (a, b) pair is the same profile; a per-row list too
    np.testing.assert_allclose(res3.predict_trajectory(exog, start, end, 30, speed=(2.0, 3.0)), q, atol=1e-15)
    np.testing.assert_allclose(res3.predict_trajectory(exog, start, end, 30, speed=[prof, prof]), q, atol=1e-15)


@pytest.mark.slow  # deselected in .ci/run's extra configurations (pyproject)
@settings(max_examples=50, deadline=None)
@given(
    st.integers(0, 10**6),
    st.integers(2, 60),
    st.sampled_from([None, (0.7, 4.0), "model"]),
)
def test_endpoints_exact(res2, seed, n_frames, speed):
    rng = np.random.default_rng(seed)
    m = 3
    exog = pd.DataFrame({"pod": rng.choice(["p1", "p2", "p3"], m), "height": rng.uniform(1.5, 1.9, m)})
    start = oq.normalize(rng.normal(size=(m, 4)))
    end = oq.normalize(rng.normal(size=4))  # broadcast
    kw = {"speed_model": FakeSpeedModel()} if speed == "model" else {"speed": speed}
    # random heights may lie beyond the training range: the endpoints are exact anyway
    q = res2.predict_trajectory(exog, start, end, n_frames=n_frames, check_extrapolation=False, **kw)
    assert q.shape == (m, n_frames, 4)
    np.testing.assert_allclose(q[:, 0], start, rtol=0, atol=1e-12)
    sign = np.sign(start @ end)[:, None]
    np.testing.assert_allclose(q[:, -1], sign * end, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-12)


def test_speed_defaults_and_models(data3, res3):
    exog = data3.trials.iloc[:2]
    s, e = [0, 0, 0, 1.0], [0, 0, np.sin(0.4), np.cos(0.4)]
    np.testing.assert_allclose(res3.speed_profile.to_numpy(), data3.alpha.mean(axis=0), atol=1e-15)
    # without alpha, the mean of the trials' Beta CDFs
    no_alpha = SlerpResiduals(data3.tangent, t=data3.t, trials=data3.trials)
    r = BezierRegression.from_formula("~ 1", no_alpha, degree=3).fit()
    ref = np.mean([betainc(a, b, data3.t) for a, b in zip(data3.trials.beta_a, data3.trials.beta_b)], axis=0)
    np.testing.assert_allclose(r.speed_profile.to_numpy(), ref, atol=1e-14)
    # a speed model gives one profile per row
    q = res3.predict_trajectory(exog, s, e, n_frames=21, speed_model=FakeSpeedModel())
    profs = FakeSpeedModel().predict(exog)
    for i in range(2):
        np.testing.assert_allclose(q[i], res3.predict_trajectory(exog.iloc[[i]], s, e, 21, speed=profs[i])[0], atol=1e-15)
    with pytest.raises(ValueError, match="not both"):
        res3.predict_trajectory(exog, s, e, speed=(2, 2), speed_model=FakeSpeedModel())
    with pytest.raises(ValueError, match="speed must be"):
        res3.predict_trajectory(exog, s, e, speed="fast")
    with pytest.raises(ValueError, match="start"):
        res3.predict_trajectory(exog, np.zeros((3, 4)), e)
    with pytest.raises(ValueError, match="zero"):
        res3.predict_trajectory(exog, np.zeros(4), e)
    with pytest.raises(ValueError, match="n_frames"):
        res3.predict_trajectory(exog, s, e, n_frames=1)


def test_duration_model_returns_trajectory_set(data3, res3):
    exog = data3.trials.iloc[[1, 2, 3]]
    s, e = [0, 0, 0, 1.0], [0, np.sin(0.3), 0, np.cos(0.3)]
    ts = res3.predict_trajectory(exog, s, e, duration_model=FakeDurationModel(), fs=25.0)
    assert isinstance(ts, TrajectorySet)
    trials = ts.trials
    n = np.rint(np.linspace(0.8, 1.2, 3) * 25).astype(int) + 1
    assert ts.n_frames.tolist() == n.tolist()
    assert list(trials["row"]) == list(exog.index)
    assert not {"duration", "beta_a", "beta_b"} & set(trials.columns)  # the pipeline's to add
    assert list(trials["pod"]) == list(exog["pod"])
    for i in range(len(trials)):
        rows = slice(ts.offsets[i], ts.offsets[i + 1])
        np.testing.assert_allclose(ts.time[rows], np.arange(n[i]) / 25.0)
        rect = res3.predict_trajectory(exog.iloc[[i]], s, e, n_frames=int(n[i]))[0]
        np.testing.assert_allclose(ts.quat[rows], rect, atol=1e-15)


def test_simulate_reproducible_and_shapes(data3, res3):
    exog = data3.trials.iloc[[0, 9]]
    s, e = [0, 0, 0, 1.0], [0, np.sin(0.3), 0, np.cos(0.3)]
    a = res3.simulate(exog, s, e, n_sims=7, seed=42, n_frames=25)
    b = res3.simulate(exog, s, e, n_sims=7, seed=42, n_frames=25)
    c = res3.simulate(exog, s, e, n_sims=7, seed=43, n_frames=25)
    assert a.shape == (7, 2, 25, 4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    np.testing.assert_allclose(a[:, :, 0], np.broadcast_to(s, (7, 2, 4)), atol=1e-12)
    np.testing.assert_allclose(a[:, :, -1], np.broadcast_to(e, (7, 2, 4)), atol=1e-12)
    g1 = res3.simulate(exog, s, e, 3, seed=np.random.default_rng(1), speed_model=FakeSpeedModel())
    g2 = res3.simulate(exog, s, e, 3, seed=np.random.default_rng(1), speed_model=FakeSpeedModel())
    np.testing.assert_array_equal(g1, g2)


def test_simulate_control_point_covariance(data3, res3):
    exog = data3.trials.iloc[[0]]
    s, e = [0, 0, 0, 1.0], [0, 0, 0, 1.0]
    _, P = res3.simulate(exog, s, e, n_sims=20000, seed=0, n_frames=3, within=False, return_control_points=True)
    flat = P[:, 0].reshape(20000, -1)
    cov = res3.cov_resid.to_numpy()
    np.testing.assert_allclose(np.cov(flat.T), cov, atol=0.04 * np.abs(np.diag(cov)).max())
    np.testing.assert_allclose(flat.mean(axis=0), res3.predict(exog)[0].ravel(), atol=0.03 * np.sqrt(cov.diagonal().max()))
    # with parameter uncertainty the covariance is scaled by 1 + x (X'X)^-1 x'
    X = res3.model.exog.to_numpy()
    x = X[0]
    h = x @ np.linalg.solve(X.T @ X, x)
    _, P2 = res3.simulate(exog, s, e, n_sims=20000, seed=0, n_frames=3, within=False,
                          parameter_uncertainty=True, return_control_points=True)
    np.testing.assert_allclose(P2[:, 0] - res3.predict(exog)[0], (P[:, 0] - res3.predict(exog)[0]) * np.sqrt(1 + h), atol=1e-12)


def test_simulated_trajectories_carry_their_control_points(data3, res3):
    exog = data3.trials.iloc[[4]]
    s = oq.expmap([0.2, 0.1, -0.3])
    e = oq.expmap([-0.5, 0.6, 0.2])
    prof = BetaSpeedProfile(2.0, 2.5)
    q, P = res3.simulate(exog, s, e, n_sims=4, seed=3, n_frames=30, speed=prof, within=False,
                         return_control_points=True)
    t = np.linspace(0, 1, 30)
    S = oq.slerp(s, e, prof.alpha(t))
    Z = oq.logmap(oq.qmul(oq.qconj(S), q))  # (4, 1, 30, 3)
    np.testing.assert_allclose(bezier.fit_bezier(Z, 3), P, atol=1e-10)
    # within-curve variation: the residual minus the Bezier curve is a training deviation
    qw, Pw = res3.simulate(exog, s, e, n_sims=4, seed=3, n_frames=30, speed=prof, return_control_points=True)
    np.testing.assert_array_equal(Pw, P)
    Zw = oq.logmap(oq.qmul(oq.qconj(S), qw))[:, 0]
    dev = Zw - bezier.eval_bezier(Pw[:, 0], t)
    train = data3.tangent - bezier.eval_bezier(res3.model.control_points, data3.t)
    interp = np.stack([np.stack([np.interp(t, data3.t, d[:, c]) for c in range(3)], -1) for d in train])
    for k in range(4):
        assert np.min(np.abs(interp - dev[k]).max(axis=(1, 2))) < 1e-9


def test_simulate_with_duration_model(data3, res3):
    exog = data3.trials.iloc[[0, 1]]
    ts = res3.simulate(exog, [0, 0, 0, 1.0], [0, 0, 0.1, 0.995], n_sims=3, seed=1,
                       speed_model=FakeSpeedModel(), duration_model=FakeDurationModel())
    assert list(ts.trials["sim"]) == [0, 0, 1, 1, 2, 2]
    assert list(ts.trials["row"]) == list(exog.index) * 3
    sizes = ts.n_frames
    rng = np.random.default_rng(1)  # same draw order: normals, trials, speed, duration
    rng.standard_normal((3, 2, 6))
    rng.integers(72, size=6)
    FakeSpeedModel().simulate(exog, 3, rng)
    d = FakeDurationModel().simulate(exog, 3, rng)
    np.testing.assert_array_equal(sizes, np.rint(d.ravel() * 25).astype(int) + 1)
    with pytest.raises(ValueError, match="fewer than 3 frames"):
        res3.predict_trajectory(exog, [0, 0, 0, 1.0], [0, 0, 0.1, 0.995], duration_model=FakeDurationModel(), fs=1.0)


def test_prediction_bands(data3, res3):
    exog = data3.trials.iloc[[0, 5]]
    s, e = [0, 0, 0, 1.0], oq.expmap([0.3, -0.2, 0.4])
    bands = res3.prediction_bands(exog, s, e, n_sims=200, q=(0.1, 0.5, 0.9), seed=7, n_frames=11)
    assert bands.shape == (22, 3)
    assert bands.index.names == ["trial", "t"]
    assert list(bands.columns) == [0.1, 0.5, 0.9]
    sims = res3.simulate(exog, s, e, 200, seed=7, n_frames=11)
    mean = res3.predict_trajectory(exog, s, e, n_frames=11)
    ang = np.stack([[oq.angle(sims[k, i], mean[i]) for i in range(2)] for k in range(200)])
    ref = np.quantile(ang, [0.1, 0.5, 0.9], axis=0)  # (3, 2, 11)
    np.testing.assert_allclose(bands.loc[exog.index[1]].to_numpy(), ref[:, 1].T, atol=1e-12)
    assert (bands.xs(0.0, level="t").to_numpy() < 1e-12).all()
    assert (bands.xs(1.0, level="t").to_numpy() < 1e-12).all()
    assert (np.diff(bands.to_numpy(), axis=1) >= 0).all()


def test_curve_errors_and_error(data3, res3):
    err = res3.curve_errors()
    own = oracle_control_points(data3.tangent, data3.t, 3)
    for i in (0, 17, 40):
        C = sum(own[i, m - 1] * comb(3, m) * data3.t[:, None] ** m * (1 - data3.t[:, None]) ** (3 - m) for m in (1, 2))
        assert err["approximation"].iloc[i] == pytest.approx(max(np.linalg.norm(data3.tangent[i] - C, axis=1)), abs=1e-12)
        F = sum(res3.fittedvalues[i, m - 1] * comb(3, m) * data3.t[:, None] ** m * (1 - data3.t[:, None]) ** (3 - m)
                for m in (1, 2))
        assert err["model"].iloc[i] == pytest.approx(max(np.linalg.norm(data3.tangent[i] - F, axis=1)), abs=1e-12)
    assert res3.error() == pytest.approx(np.median(err["model"]))
    held = make_data(degree=3, seed=11)
    P = res3.predict(held.trials)
    curves = bezier.eval_bezier(P, held.t)
    assert res3.error(held) == pytest.approx(np.median(np.linalg.norm(held.tangent - curves, axis=-1).max(axis=1)))


@pytest.mark.parametrize("degree", [2, 4])
def test_summary_renders_in_three_formats(degree):
    data = make_data(degree=degree, seed=degree)
    res = BezierRegression.from_formula("~ C(pod) + height", data, degree=degree).fit()
    smry = res.summary()
    assert isinstance(smry, Summary)  # statsmodels' class (compat.Summary: its LaTeX table by table)
    text = smry.as_text()
    html = smry.as_html()
    latex = smry.as_latex()
    clock = re.compile(r"\d\d:\d\d:\d\d|\w{3}, \d\d \w{3} \d{4}")  # Time:/Date: rows
    assert clock.sub("", res._repr_html_()) == clock.sub("", html)
    for out in (text, html, latex):
        assert "BezierRegression" in out
        assert "C(pod)[T.p2]" in out or r"C(pod)[T.p2]".replace("_", r"\_") in out
        assert "P1" in out
    assert "~ C(pod) + height" in text
    approx = np.median(res.curve_errors()["approximation"])
    assert f"{approx:.4f}" in text
    assert f"{np.median(res.curve_errors()['model']):.4f}" in text
    assert f"{res.params.loc['height', 'P1_x']:.4f}" in text
    assert "\\begin{tabular}" in latex and "<table" in html


def test_results_repr_and_types(res3):
    assert isinstance(res3, BezierRegressionResults)
    assert "BezierRegression" in repr(res3)
    for frame in (res3.params, res3.bse, res3.tvalues, res3.pvalues):
        assert list(frame.columns) == res3.model.endog_names
        assert list(frame.index) == res3.model.exog_names
    assert list(res3.rsquared.index) == res3.model.endog_names


def test_error_on_held_out_trials_against_statsmodels_and_diagnostics(data3):
    from orientreg import diagnostics as dg

    train = (data3.trials["subject"] != "S3").to_numpy()
    res = BezierRegression.from_formula("~ C(pod) + height", data3, degree=3, subset=train).fit()
    held = data3.select(~train)
    # oracle: statsmodels OLS per column on the training control points, a plain loop
    df, names = sm_frame(data3, 3)
    pred = np.column_stack([
        sm.OLS.from_formula(f"{name} ~ C(pod) + height", df[train]).fit().predict(df[~train])
        for name in names
    ]).reshape(-1, 2, 3)
    B = np.array([[comb(3, m) * u**m * (1 - u) ** (3 - m) for m in (1, 2)] for u in held.t])
    dist = [max(np.linalg.norm(z - B @ p, axis=1)) for z, p in zip(held.tangent, pred)]
    assert res.error(held) == pytest.approx(np.median(dist), abs=1e-12)
    # in sample: the same figure as the diagnostics module's
    full = BezierRegression.from_formula("~ C(pod) + height", data3, degree=3).fit()
    assert full.error() == pytest.approx(dg.model_error(data3, "~ C(pod) + height", 3), abs=1e-12)
    tab = dg.compare_models(data3, {"m": "~ C(pod) + height"}, degrees=(3,))
    assert full.error() == pytest.approx(tab.frame.loc["m", "d = 3"], abs=1e-12)
    with pytest.raises(ValueError, match="SlerpResiduals"):
        full.error(data3.trials)


def test_summary_curve_figures_are_the_table1_rows(data3, res3):
    from orientreg import diagnostics as dg

    text = res3.summary().as_text()
    for label, value in (("Approximation:", dg.approximation_error(data3, 3)),
                         ("This model:", dg.model_error(data3, FORMULA, 3)),
                         ("Slerp - Empirical:", dg.slerp_error(data3)),
                         ("Null:", dg.null_error(data3, 3))):
        assert re.search(re.escape(label) + rf"\s+{value:.4f}", text), label


def test_subset_as_series_and_empty(data3):
    keep = data3.trials["pod"] != "p3"  # a boolean Series aligned on trial ids
    a = BezierRegression.from_formula("~ C(pod)", data3, subset=keep).fit()
    ref = sm.OLS(a.model.endog["P1_x"].to_numpy(),
                 np.column_stack([np.ones(keep.sum()), data3.trials.loc[keep, "pod"] == "p2"])).fit()
    np.testing.assert_allclose(a.params["P1_x"].to_numpy(), ref.params, rtol=1e-10)
    assert list(a.model.endog.index) == list(data3.trials.index[keep])
    with pytest.raises(ValueError, match="selects no trials"):
        BezierRegression.from_formula("~ 1", data3, subset=np.zeros(data3.n_trials, bool))


def test_nan_training_speed_is_an_error_not_a_nan_trajectory(data3):
    alpha = data3.alpha.copy()
    alpha[5, 3] = np.nan
    bad = SlerpResiduals(data3.tangent, t=data3.t, trials=data3.trials, alpha=alpha)
    res = BezierRegression.from_formula("~ C(pod)", bad, degree=3).fit()
    exog = data3.trials.iloc[:2]
    with pytest.raises(ValueError, match=r"trials \['T005'\] have NaN speed profiles"):
        res.predict_trajectory(exog, [0, 0, 0, 1.0], [0, 0, 0.6, 0.8])
    q = res.predict_trajectory(exog, [0, 0, 0, 1.0], [0, 0, 0.6, 0.8], speed=(2.0, 2.0))
    assert np.isfinite(q).all()
    tr = data3.trials.copy()
    tr.loc["T007", "beta_a"] = np.nan
    res = BezierRegression.from_formula("~ C(pod)", SlerpResiduals(data3.tangent, t=data3.t, trials=tr),
                                        degree=3).fit()
    with pytest.raises(ValueError, match=r"\['T007'\]"):
        res.simulate(exog, [0, 0, 0, 1.0], [0, 0, 0.6, 0.8], n_sims=2, seed=0)


def test_bspline_knots_in_use_are_recorded(data3):
    res = BezierRegression.from_formula("~ 1", data3, degree=2, basis="bspline").fit()
    assert res.model.n_knots == bezier.DEFAULT_N_KNOTS == 1
    assert "bspline, degree 2, knots 1" in res.summary().as_text()
    assert BezierRegression.from_formula("~ 1", data3, degree=2).n_knots is None
