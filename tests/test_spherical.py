"""Tests for orientreg.spherical: simulated recovery and statsmodels OLS oracles."""

import numpy as np
import pandas as pd
import patsy
import pytest
import statsmodels.api as sm
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from orientreg.bezier import BezierCurves, bernstein, eval_curves, n_control_points
from orientreg.residuals import SlerpResiduals
from orientreg.spherical import (
    SphericalBezierRegression,
    SphericalBezierRegressionResults,
    tangent_basis,
)
from orientreg import spherical

T = np.linspace(0.0, 1.0, 50)
NAMES = ["Intercept", "C(g)[T.b]", "C(g)[T.c]", "x"]


# ---------------------------------------------------------------- oracles
def basis_oracle(mu):
    """The documented rule, one vector at a time."""
    a = np.eye(3)[np.argmin(np.abs(mu))]
    e1 = a - a.dot(mu) * mu
    e1 /= np.linalg.norm(e1)
    return np.array([e1, np.cross(mu, e1)])


def exp_oracle(mu, w):
    """Rotate mu by |w| about mu x w: the sphere's exponential map, via scipy."""
    n = np.linalg.norm(w, axis=-1, keepdims=True)
    axis = np.cross(mu, w)
    axis = axis / np.where(n > 0, np.linalg.norm(axis, axis=-1, keepdims=True), 1.0)
    rot = Rotation.from_rotvec((axis * n).reshape(-1, 3))
    return rot.apply(np.broadcast_to(mu, w.shape).reshape(-1, 3).copy()).reshape(w.shape)


def simulate(n=240, degree=3, basis="bezier", n_knots=None, noise_r=0.0, noise_dir=0.0, seed=1):
    rng = np.random.default_rng(seed)
    k = n_control_points(degree, basis, n_knots)
    trials = pd.DataFrame({"g": rng.choice(list("abc"), n), "x": rng.normal(size=n),
                           "subject": rng.integers(0, 5, n)},
                          index=pd.Index([f"trial{i:03d}" for i in range(n)], name="trial"))
    X = np.column_stack([np.ones(n), trials.g == "b", trials.g == "c", trials.x]).astype(float)
    mu = rng.normal(size=(k, 3))
    mu /= np.linalg.norm(mu, axis=1, keepdims=True)
    E = np.array([basis_oracle(m) for m in mu])  # (k, 2, 3)
    B_rad = np.vstack([np.log(rng.uniform(0.2, 0.6, k)), rng.normal(0, 0.2, (3, k))])
    B_dir = rng.normal(0, 0.15, (4, k, 2))
    logr = X @ B_rad + noise_r * rng.normal(size=(n, k))
    y = np.einsum("np,pkj->nkj", X, B_dir) + noise_dir * rng.normal(size=(n, k, 2))
    w = np.einsum("nkj,kjc->nkc", y, E)
    u = exp_oracle(mu[None], w)
    P = np.exp(logr)[..., None] * u
    Z = eval_curves(P, T, degree=degree, basis=basis, n_knots=n_knots)
    truth = dict(P=P, mu=mu, E=E, B_rad=B_rad, B_dir=B_dir, X=X, u=u)
    return SlerpResiduals(Z, trials=trials), truth


def lstsq_control_points(Z, degree):
    X = bernstein(T, degree)[1:-1, 1:-1]
    return np.stack([np.linalg.lstsq(X, z[1:-1], rcond=None)[0] for z in Z])


# ---------------------------------------------------------------- geometry
@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(
    lambda v: np.linalg.norm(v) > 1e-3))
def test_tangent_basis_orthonormal_right_handed(v):
    mu = np.array(v) / np.linalg.norm(v)
    E = tangent_basis(mu)
    np.testing.assert_allclose(E, basis_oracle(mu), atol=1e-14)
    F = np.vstack([E, mu])
    np.testing.assert_allclose(F @ F.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(F) > 0


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 1e-3),
       st.lists(st.floats(-2.0, 2.0), min_size=2, max_size=2))
def test_sphere_exp_log_against_scipy_rotation(v, y):
    mu = np.array(v) / np.linalg.norm(v)
    E = tangent_basis(mu)
    y = np.array(y)
    u = spherical._sphere_exp(y, mu, E)
    np.testing.assert_allclose(u, exp_oracle(mu, y @ E), atol=1e-12)
    # geodesic distance to mu is |y|, and log inverts exp
    ang = np.arctan2(np.linalg.norm(np.cross(u, mu)), u @ mu)
    np.testing.assert_allclose(ang, np.linalg.norm(y), atol=1e-12)
    np.testing.assert_allclose(spherical._sphere_log(u, mu, E), y, atol=1e-10)


# ---------------------------------------------------------------- recovery
@pytest.mark.parametrize("degree, basis, n_knots", [(2, "bezier", None), (3, "bezier", None),
                                                     (4, "bezier", None), (3, "bspline", 2)])
def test_noiseless_parameters_recovered_exactly(degree, basis, n_knots):
    sr, truth = simulate(degree=degree, basis=basis, n_knots=n_knots)
    mod = SphericalBezierRegression.from_formula("~ C(g) + x", sr, degree=degree, basis=basis,
                                                 n_knots=n_knots, reference=truth["mu"])
    res = mod.fit()
    assert mod.exog_names == NAMES
    k = truth["mu"].shape[0]
    params = res.params.to_numpy().reshape(4, k, 3)
    np.testing.assert_allclose(params[..., 0], truth["B_rad"], atol=1e-9)
    np.testing.assert_allclose(params[..., 1:], truth["B_dir"], atol=1e-9)
    np.testing.assert_allclose(mod.tangent_basis, truth["E"], atol=1e-14)
    np.testing.assert_allclose(res.fittedvalues, truth["P"], atol=1e-9)
    np.testing.assert_allclose(res.resid_angle, 0.0, atol=1e-7)


def test_noisy_parameters_recovered():
    sig_r, sig_d = 0.1, 0.05
    sr, truth = simulate(n=600, degree=3, noise_r=sig_r, noise_dir=sig_d, seed=3)
    res = SphericalBezierRegression.from_formula("~ C(g) + x", sr, degree=3,
                                                 reference=truth["mu"]).fit()
    params = res.params.to_numpy().reshape(4, 2, 3)
    bse = res.bse.to_numpy().reshape(4, 2, 3)
    z_rad = (params[..., 0] - truth["B_rad"]) / bse[..., 0]
    z_dir = (params[..., 1:] - truth["B_dir"]) / bse[..., 1:]
    assert np.abs(z_rad).max() < 4 and np.abs(z_dir).max() < 4
    np.testing.assert_allclose(res.scale.to_numpy().reshape(2, 3),
                               [[sig_r**2, sig_d**2, sig_d**2]] * 2, rtol=0.2)
    np.testing.assert_allclose(res.concentration, 1 / sig_d**2, rtol=0.15)


def test_noisy_default_reference_predicts_true_directions():
    sr, truth = simulate(n=600, degree=2, noise_r=0.05, noise_dir=0.03, seed=5)
    res = SphericalBezierRegression.from_formula("~ C(g) + x", sr, degree=2).fit()
    # default reference: the normalised resultant of the observed directions
    u = truth["P"] / np.linalg.norm(truth["P"], axis=-1, keepdims=True)
    mean = u.sum(0) / np.linalg.norm(u.sum(0), axis=-1, keepdims=True)
    np.testing.assert_allclose(res.model.mean_direction, mean, atol=1e-12)
    new = pd.DataFrame({"g": ["a", "b", "c"], "x": [-1.0, 0.0, 1.5]})
    Xn = np.array([[1, 0, 0, -1.0], [1, 1, 0, 0.0], [1, 0, 1, 1.5]])
    y = np.einsum("np,pkj->nkj", Xn, truth["B_dir"])
    u_true = exp_oracle(truth["mu"][None], np.einsum("nkj,kjc->nkc", y, truth["E"]))
    u_hat = res.predict_direction(new)
    ang = np.arccos(np.clip((u_hat * u_true).sum(-1), -1, 1))
    assert ang.max() < 0.02
    r_true = np.exp(Xn @ truth["B_rad"])
    np.testing.assert_allclose(res.predict_radius(new), r_true, rtol=0.03)


# ---------------------------------------------------------------- statsmodels oracle
@pytest.mark.parametrize("radius", ["log", "identity"])
def test_columns_equal_statsmodels_ols(radius):
    sr, _ = simulate(n=120, degree=3, noise_r=0.1, noise_dir=0.1, seed=11)
    res = SphericalBezierRegression.from_formula("~ C(g) * x", sr, degree=3, radius=radius).fit()
    P = lstsq_control_points(sr.tangent, 3)  # independent control points
    r = np.linalg.norm(P, axis=-1)
    X = patsy.dmatrix("~ C(g) * x", sr.trials, return_type="dataframe")
    rname = "logr" if radius == "log" else "r"
    for m in range(2):
        y = np.log(r[:, m]) if radius == "log" else r[:, m]
        ols = sm.OLS(y, X.to_numpy()).fit()
        col = f"P{m + 1}_{rname}"
        np.testing.assert_allclose(res.params[col], ols.params, rtol=0, atol=1e-10)
        np.testing.assert_allclose(res.bse[col], ols.bse, rtol=0, atol=1e-10)
        np.testing.assert_allclose(res.pvalues[col], ols.pvalues, rtol=0, atol=1e-10)
        np.testing.assert_allclose(res.rsquared[col], ols.rsquared, atol=1e-10)
        np.testing.assert_allclose(res.conf_int().loc[col].to_numpy(), ols.conf_int(), atol=1e-10)
        # direction columns: tangent coordinates written out here
        mu, E = res.model.mean_direction[m], res.model.tangent_basis[m]
        u = P[:, m] / r[:, m, None]
        theta = np.arccos(np.clip(u @ mu, -1, 1))
        perp = u - np.outer(u @ mu, mu)
        coords = theta[:, None] * (perp @ E.T) / np.linalg.norm(perp, axis=1, keepdims=True)
        for j, name in enumerate(["e1", "e2"]):
            ols = sm.OLS(coords[:, j], X.to_numpy()).fit()
            np.testing.assert_allclose(res.params[f"P{m + 1}_{name}"], ols.params, atol=1e-9)
            np.testing.assert_allclose(res.bse[f"P{m + 1}_{name}"], ols.bse, atol=1e-9)
    assert list(res.params.index) == list(X.columns)


def test_array_form_and_curves_input_agree_with_formula():
    sr, _ = simulate(n=80, degree=2, noise_r=0.1, noise_dir=0.1, seed=2)
    f = SphericalBezierRegression.from_formula("~ x", sr, degree=2).fit()
    X = np.column_stack([np.ones(80), sr.trials.x])
    a = SphericalBezierRegression(sr, X, degree=2).fit()
    c = SphericalBezierRegression(BezierCurves.fit(sr, 2), X).fit()
    np.testing.assert_allclose(a.params.to_numpy(), f.params.to_numpy(), atol=1e-12)
    np.testing.assert_allclose(c.params.to_numpy(), f.params.to_numpy(), atol=1e-12)
    np.testing.assert_allclose(a.predict(X[:3]), f.predict(sr.trials.iloc[:3]), atol=1e-12)
    assert a.model.exog_names == ["x1", "x2"]  # as BezierRegression names them


# ---------------------------------------------------------------- interface
def test_predict_training_rows_equals_fittedvalues_and_summary_renders():
    sr, _ = simulate(n=90, degree=3, noise_r=0.1, noise_dir=0.1, seed=4)
    res = SphericalBezierRegression.from_formula("~ C(g) + x", sr, degree=3).fit()
    assert isinstance(res, SphericalBezierRegressionResults)
    np.testing.assert_allclose(res.predict(sr.trials), res.fittedvalues, atol=1e-14)
    np.testing.assert_allclose(res.predict(), res.fittedvalues, atol=1e-14)
    assert res.fittedvalues.shape == res.resid.shape == (90, 2, 3)
    assert list(res.params.columns) == ["P1_logr", "P1_e1", "P1_e2", "P2_logr", "P2_e1", "P2_e2"]
    s = res.summary()
    txt = s.as_text()
    assert "Response P2_e2" in txt and "C(g)[T.b]" in txt and "~ C(g) + x" in txt
    assert "<table" in s.as_html() and "tabular" in s.as_latex()
    assert res._repr_html_().startswith("<table")


@pytest.fixture(scope="module")
def sr60():
    """The small study of the error tests: 60 trials, degree 2, noisy."""
    return simulate(n=60, degree=2, noise_r=0.1, noise_dir=0.1)[0]


@pytest.fixture(scope="module")
def sph60(sr60):
    return SphericalBezierRegression.from_formula("~ C(g) + x", sr60, degree=2).fit()


@pytest.mark.parametrize("exog, match", [
    pytest.param(pd.DataFrame({"g": ["d"], "x": [0.0]}), "'d'", id="unseen-level"),
    pytest.param(pd.DataFrame({"g": ["a"]}), "x", id="missing-column"),
    pytest.param(np.ones((1, 4)), "DataFrame", id="not-a-frame"),
])
def test_predict_errors(sph60, exog, match):
    with pytest.raises(ValueError, match=match):
        sph60.predict(exog)


def _with_h(sr):
    empty = sr.trials.assign(h=np.where(sr.trials.g == "a", "lo", "hi"))  # g = a only with lo
    return SphericalBezierRegression.from_formula("~ C(g) * C(h)",
                                                  SlerpResiduals(sr.tangent, trials=empty))


def _flat_trial(sr):
    Z = sr.tangent.copy()
    Z[7] = 0.0  # a trial that does not deviate: P1 = 0
    return SphericalBezierRegression.from_formula("~ x", SlerpResiduals(Z, trials=sr.trials))


def _opposite_trial(sr):
    mu = SphericalBezierRegression.from_formula("~ x", sr).mean_direction
    Z = sr.tangent.copy()
    Z[3] = bernstein(T, 2)[:, [1]] * (-0.3 * mu[0])  # P1 of trial 3 is -0.3 mu
    return SphericalBezierRegression.from_formula("~ x", SlerpResiduals(Z, trials=sr.trials),
                                                  reference=mu)


@pytest.mark.parametrize("build, match", [
    pytest.param(lambda sr: SphericalBezierRegression.from_formula("y ~ x", sr),
                 "left-hand side", id="lhs"),
    pytest.param(lambda sr: SphericalBezierRegression.from_formula("~ height", sr),
                 "height", id="unknown-variable"),
    pytest.param(lambda sr: SphericalBezierRegression.from_formula("~ x", sr, degree=1),
                 "degree >= 2", id="degree-1"),
    pytest.param(lambda sr: SphericalBezierRegression.from_formula("~ x", sr, radius="sqrt"),
                 "radius", id="bad-radius"),
    pytest.param(lambda sr: SphericalBezierRegression(
        sr, np.column_stack([np.ones(60), sr.trials.x, 2 * sr.trials.x])),
                 r"aliased columns: \['x3'\]", id="aliased-array"),
    pytest.param(lambda sr: SphericalBezierRegression(sr, np.ones(5)),
                 "one row per trial", id="design-rows"),
    pytest.param(lambda sr: SphericalBezierRegression(SlerpResiduals(sr.tangent[:3]), np.eye(3)),
                 "residual degrees of freedom", id="no-residual-df"),
    pytest.param(_with_h, r"aliased columns: \['C\(h\)\[T.lo\]', 'C\(g\)\[T.b\]:C\(h\)",
                 id="aliased-formula"),
    pytest.param(lambda sr: SphericalBezierRegression(sr.tangent, np.ones(60)),
                 "SlerpResiduals", id="not-slerp-residuals"),
    pytest.param(_flat_trial, "P1 of trial 'trial007'", id="zero-P1"),
    pytest.param(lambda sr: SphericalBezierRegression.from_formula(
        "~ x", sr, reference=[[0.0, 0.0, 0.0]]), "reference", id="bad-reference"),
    pytest.param(_opposite_trial, "opposite", id="P1-opposite-reference"),
])
def test_model_errors(sr60, build, match):
    with pytest.raises(ValueError, match=match):
        build(sr60)


def test_subset_and_no_mutation():
    sr, _ = simulate(n=60, degree=2, noise_r=0.1, noise_dir=0.1)
    trials0 = sr.trials.copy()
    Z0 = sr.tangent.copy()
    mask = (sr.trials.g != "c").to_numpy()
    a = SphericalBezierRegression.from_formula("~ x", sr, subset=mask).fit()
    ids = sr.trials.index[mask]
    b = SphericalBezierRegression.from_formula("~ x", sr, subset=ids).fit()
    sub = SlerpResiduals(sr.tangent[mask], trials=sr.trials[mask])
    c = SphericalBezierRegression.from_formula("~ x", sub).fit()
    np.testing.assert_allclose(a.params.to_numpy(), c.params.to_numpy(), atol=1e-12)
    np.testing.assert_allclose(b.params.to_numpy(), c.params.to_numpy(), atol=1e-12)
    assert a.nobs == mask.sum()
    with pytest.raises(ValueError, match=r"subset: unknown trial ids: \[.nope.\]"):
        SphericalBezierRegression.from_formula("~ x", sr, subset=["nope"])
    pd.testing.assert_frame_equal(sr.trials, trials0)
    np.testing.assert_array_equal(sr.tangent, Z0)


@pytest.mark.parametrize("exog", [
    pytest.param(pd.DataFrame({"g": ["a"], "x": ["tall"]}), id="text-for-numbers"),
    pytest.param(pd.DataFrame({"g": ["a"], "x": [np.nan]}), id="missing-value"),
    pytest.param(pd.DataFrame({"g": ["zz"], "x": [0.0]}), id="unseen-level"),
    pytest.param(pd.DataFrame({"g": ["a"]}), id="missing-column"),
])
def test_new_data_errors_as_in_bezier_regression(sr60, sph60, exog):
    # the spherical model builds its designs through the regression's layer:
    # the same ValueError, never a patsy or pandas error, for the same bad input
    from orientreg.model import BezierRegression

    lin = BezierRegression.from_formula("~ C(g) + x", sr60, degree=2).fit()
    with pytest.raises(ValueError) as a:
        sph60.predict(exog)
    with pytest.raises(ValueError) as b:
        lin.predict(exog)
    assert str(a.value) == str(b.value)


def _missing_x(sr):
    tr = sr.trials.copy()
    tr.iloc[4, tr.columns.get_loc("x")] = np.nan
    return SphericalBezierRegression.from_formula("~ x", SlerpResiduals(sr.tangent, trials=tr))


@pytest.mark.parametrize("build, match", [
    pytest.param(_missing_x, r"'x'.*missing values.*trial004", id="missing-value"),
    pytest.param(lambda sr: SphericalBezierRegression.from_formula("~ weight", sr),
                 "refers to 'weight'", id="unknown-variable"),
])
def test_formula_errors_as_in_bezier_regression(sr60, build, match):
    with pytest.raises(ValueError, match=match):
        build(sr60)


def test_formula_sees_the_callers_names():
    sr, _ = simulate(n=60, degree=2, noise_r=0.1, noise_dir=0.1)

    def double(v):  # a function only the caller knows
        return 2 * v

    a = SphericalBezierRegression.from_formula("~ double(x)", sr)
    b = SphericalBezierRegression(sr, np.column_stack([np.ones(60), 2 * sr.trials.x]))
    np.testing.assert_allclose(a.fit().params.to_numpy(), b.fit().params.to_numpy(), atol=1e-12)
    assert repr(a).startswith("<SphericalBezierRegression: ~ double(x), degree=2")


def test_trial_on_its_slerp_is_refused_not_fitted():
    # rounding-size control points (a trial that does not leave its slerp) used
    # to pass the "at the origin" check and enter the log-radius fit at ~ -37
    sr, _ = simulate(n=60, degree=2, noise_r=0.1, noise_dir=0.1)
    Z = sr.tangent.copy()
    Z[5] = 1e-17 * np.sin(np.pi * T)[:, None] * np.array([1.0, -2.0, 0.5])
    with pytest.raises(ValueError, match=r"P1 of trial 'trial005' is at the origin \(\|P1\| = "):
        SphericalBezierRegression.from_formula("~ x", SlerpResiduals(Z, trials=sr.trials))
    ok = SphericalBezierRegression.from_formula("~ x", SlerpResiduals(Z, trials=sr.trials),
                                                subset=sr.trials.index != "trial005")
    assert ok.nobs == 59


def test_curve_errors_and_error_against_a_plain_loop():
    sr, _ = simulate(n=60, degree=3, noise_r=0.1, noise_dir=0.1)
    res = SphericalBezierRegression.from_formula("~ C(g) + x", sr, degree=3).fit()
    B = bernstein(T, 3)[:, 1:-1]
    own = lstsq_control_points(sr.tangent, 3)
    fit = res.fittedvalues
    err = res.curve_errors()
    for i in (0, 13, 59):
        assert err["approximation"].iloc[i] == pytest.approx(
            max(np.linalg.norm(sr.tangent[i] - B @ own[i], axis=1)), abs=1e-12)
        assert err["model"].iloc[i] == pytest.approx(
            max(np.linalg.norm(sr.tangent[i] - B @ fit[i], axis=1)), abs=1e-12)
    assert res.error() == pytest.approx(np.median(err["model"]), abs=1e-15)
    held, _ = simulate(n=30, degree=3, noise_r=0.1, noise_dir=0.1, seed=9)
    P = res.predict(held.trials, check_extrapolation=False)  # held-out rows, some beyond the range
    ref = np.median([max(np.linalg.norm(z - B @ p, axis=1)) for z, p in zip(held.tangent, P)])
    assert res.error(held) == pytest.approx(ref, abs=1e-12)
    text = res.summary().as_text()
    assert text.lstrip().startswith("SphericalBezierRegression Results")
    assert f"{np.median(err['model']):.4f}" in text and "Df Model:" in text
    # built from control points alone: no curves to measure in sample
    X = patsy.dmatrix("~ C(g) + x", sr.trials, return_type="dataframe")  # with design_info
    from_curves = SphericalBezierRegression(BezierCurves(res.model.control_points, degree=3), X).fit()
    with pytest.raises(ValueError, match="no residual curves"):
        from_curves.error()
    assert from_curves.error(held) == pytest.approx(
        SphericalBezierRegression(sr, X, degree=3).fit().error(held), abs=1e-12)
    assert "Approximation:" not in from_curves.summary().as_text()


def test_degrees_of_freedom_as_statsmodels():
    sr, _ = simulate(n=60, degree=2, noise_r=0.1, noise_dir=0.1)
    res = SphericalBezierRegression.from_formula("~ C(g) + x", sr).fit()
    ols = sm.OLS(res.model.endog["P1_e1"], res.model.exog).fit()
    assert (res.nobs, res.df_resid, res.df_model) == (60, int(ols.df_resid), int(ols.df_model))
    assert isinstance(res.df_resid, int)
    no_const = SphericalBezierRegression(sr, sr.trials[["x"]]).fit()
    assert no_const.df_model == 1


def test_results_repr_like_bezier_regression():
    sr, _ = simulate(n=60, degree=2, noise_r=0.1, noise_dir=0.1)
    res = SphericalBezierRegression.from_formula("~ x", sr).fit()
    assert repr(res) == f"<SphericalBezierRegressionResults: {res.model!r}>"
    assert "radius='log', 60 trials" in repr(res)
