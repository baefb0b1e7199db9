"""Tests of orientreg.mixed: the multivariate mixed model of the control points.

Oracles: statsmodels ``MixedLM`` fitted per coordinate, a dense
computation of the multivariate Gaussian (RE)ML written here with the full
``N p x N p`` covariance, finite differences of the criterion, and sampling
distributions of simulated truths.
"""

import warnings

import numpy as np
import pandas as pd
import pytest
import statsmodels.formula.api as smf
from scipy import stats
from statsmodels.tools.sm_exceptions import ConvergenceWarning

from orientreg import bezier
from orientreg._reml import criterion as _criterion
from orientreg.mixed import MixedBezierRegression
from orientreg.residuals import SlerpResiduals

GRID = np.linspace(0.0, 1.0, 15)
P = 3


def _cov(rng, scale, p=P):
    A = rng.normal(size=(p, p)) * scale
    return A @ A.T + (scale**2) * np.eye(p)


def make_study(n_subj=15, n_task=4, n_rep=3, drop=0.0, single=0.0, seed=3, covs=None):
    """Nested study with known covariances; degree-2 curves (p = 3)."""
    rng = np.random.default_rng(seed)
    s, t, r = (a.ravel() for a in np.meshgrid(np.arange(n_subj), np.arange(n_task), np.arange(n_rep),
                                              indexing="ij"))
    keep = rng.random(len(s)) >= drop
    # some cells keep a single trial
    cell = s * n_task + t
    one = rng.random(n_subj * n_task) < single
    keep &= ~(one[cell] & (r > 0))
    s, t, r = s[keep], t[keep], r[keep]
    cell = s * n_task + t
    Su, Sv, Se = covs if covs is not None else (_cov(rng, 0.05), _cov(rng, 0.04), _cov(rng, 0.03))
    h = rng.normal(1.7, 0.1, n_subj)
    Y = (0.2 + 0.05 * t[:, None] + 0.3 * (h[s] - 1.7)[:, None]
         + rng.multivariate_normal(np.zeros(P), Su, n_subj)[s]
         + rng.multivariate_normal(np.zeros(P), Sv, n_subj * n_task)[cell]
         + rng.multivariate_normal(np.zeros(P), Se, len(s)))
    Bm = bezier.design_matrix(GRID, 2)
    Z = Bm[None, :, 0, None] * Y[:, None, :]
    trials = pd.DataFrame({"subject": [f"S{i:03d}" for i in s], "task": [f"T{j}" for j in t],
                           "height": h[s]})
    return SlerpResiduals(Z, t=GRID, trials=trials), (Su, Sv, Se)


FORMULA = "~ C(task) + height"


def _mixedlm(mod, reml=True, nested=True):
    """MixedLM per coordinate with the same random structure: (fe, [var u, var v], scale, llf)."""
    df = mod.data.trials.copy()
    out = []
    for c in mod.endog_names:
        df["y"] = mod.endog[c].to_numpy()
        kw = dict(vc_formula={"st": "0 + C(task)"}) if nested else {}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = smf.mixedlm("y " + FORMULA, df, groups="subject", re_formula="1", **kw).fit(
                reml=reml, method=["lbfgs"], gtol=1e-10)
        var = [m.cov_re.iloc[0, 0]] + ([m.vcomp[0]] if nested else [])
        out.append((m.fe_params.to_numpy(), var, m.scale, m.llf))
    return out


@pytest.fixture(scope="module")
def balanced():
    sr, truth = make_study()
    mod = MixedBezierRegression.from_formula(FORMULA, sr, groups=["subject", "subject:task"])
    return mod, mod.fit(), truth


# ---------------------------------------------------------------------- criterion
@pytest.mark.parametrize("reml", [True, False])
def test_gradient_matches_finite_differences(reml):
    sr, (Su, Sv, Se) = make_study(n_subj=8, drop=0.3, seed=5)
    st = MixedBezierRegression.from_formula(FORMULA, sr, groups=["subject", "subject:task"])._stats
    L = [np.linalg.cholesky(S) for S in (Su, Sv, Se)]
    _, grads, _ = _criterion(st, *L, reml)
    eps = 1e-7
    for which in range(3):
        num = np.zeros((P, P))
        for a in range(P):
            for b in range(P):
                E = np.zeros((P, P))
                E[a, b] += 0.5
                E[b, a] += 0.5
                vals = []
                for sgn in (1, -1):
                    S = [Su, Sv, Se]
                    S[which] = S[which] + sgn * eps * E
                    vals.append(_criterion(st, *[np.linalg.cholesky(x) for x in S], reml, grad=False)[0])
                num[a, b] = (vals[0] - vals[1]) / (2 * eps)
        np.testing.assert_allclose(grads[which], num, rtol=1e-6, atol=1e-6 * np.abs(num).max())


def _dense_llf(mod, Su, Sv, Se, reml):
    """The multivariate (RE)ML and GLS B with the full covariance, by brute force."""
    Y = mod.endog.to_numpy()
    X = mod.exog.to_numpy()
    n, p = Y.shape
    s, c = mod.group_codes
    same_s = (s[:, None] == s[None, :]).astype(float)
    same_c = (c[:, None] == c[None, :]).astype(float)
    V = np.kron(same_s, Su) + np.kron(same_c, Sv) + np.kron(np.eye(n), Se)  # trial-major
    Xf = np.kron(X, np.eye(p))  # row (trial, coord), column (k, coord)
    y = Y.ravel()
    Vi = np.linalg.inv(V)
    A = Xf.T @ Vi @ Xf
    beta = np.linalg.solve(A, Xf.T @ Vi @ y)
    r = y - Xf @ beta
    ld = np.linalg.slogdet(V)[1]
    q = r @ Vi @ r
    kp = Xf.shape[1]
    if reml:
        llf = -0.5 * ((n * p - kp) * np.log(2 * np.pi) + ld + np.linalg.slogdet(A)[1] + q)
    else:
        llf = -0.5 * (n * p * np.log(2 * np.pi) + ld + q)
    return llf, beta.reshape(X.shape[1], p)


@pytest.mark.parametrize("reml", [True, False])
def test_loglike_and_gls_equal_dense_computation(reml):
    sr, (Su, Sv, Se) = make_study(n_subj=6, n_task=3, drop=0.25, single=0.3, seed=11)
    mod = MixedBezierRegression.from_formula(FORMULA, sr, groups=["subject", "subject:task"])
    llf, B = _dense_llf(mod, Su, Sv, Se, reml)
    assert mod.loglike([Su, Sv], Se, reml=reml) == pytest.approx(llf, abs=1e-9)
    res = mod.fit(reml=reml)
    llf_hat, B_hat = _dense_llf(mod, *res.cov_re.values(), res.cov_resid.to_numpy(), reml)
    assert res.llf == pytest.approx(llf_hat, abs=1e-9)
    np.testing.assert_allclose(res.params.to_numpy(), B_hat, atol=1e-10)
    assert res.llf >= llf - 1e-9  # the optimum is at least the truth


# ---------------------------------------------------------------------- MixedLM oracle
def test_balanced_equals_mixedlm_per_coordinate(balanced):
    mod, res, _ = balanced
    assert res.converged
    for j, (fe, var, scale, _) in enumerate(_mixedlm(mod)):
        c = mod.endog_names[j]
        np.testing.assert_allclose(res.params[c].to_numpy(), fe, atol=1e-5)
        assert res.cov_re["subject"].loc[c, c] == pytest.approx(var[0], abs=1e-5)
        assert res.cov_re["subject:task"].loc[c, c] == pytest.approx(var[1], abs=1e-5)
        assert res.cov_resid.loc[c, c] == pytest.approx(scale, abs=1e-5)


def test_one_grouping_term_equals_mixedlm():
    sr, _ = make_study(n_subj=12, n_task=3, n_rep=2, seed=8)
    mod = MixedBezierRegression.from_formula(FORMULA, sr, groups="subject")
    res = mod.fit()
    for j, (fe, var, scale, _) in enumerate(_mixedlm(mod, nested=False)):
        c = mod.endog_names[j]
        np.testing.assert_allclose(res.params[c].to_numpy(), fe, atol=1e-5)
        assert res.cov_re["subject"].loc[c, c] == pytest.approx(var[0], abs=1e-5)
        assert res.cov_resid.loc[c, c] == pytest.approx(scale, abs=1e-5)


@pytest.mark.parametrize("reml", [True, False])
def test_unbalanced_against_mixedlm(reml):
    """Missing cells and single-trial cells.

    At MixedLM's per-coordinate covariances (zero cross-covariances) the
    joint criterion is the sum of MixedLM's and the GLS fixed effects are
    MixedLM's; the joint optimum is never below it; the jointly estimated
    fixed effects differ from the per-coordinate ones (the cross-covariances
    change the GLS weights when the design is unbalanced) by well under
    their standard errors.
    """
    sr, _ = make_study(drop=0.3, single=0.3, seed=4)
    mod = MixedBezierRegression.from_formula(FORMULA, sr, groups=["subject", "subject:task"])
    res = mod.fit(reml=reml)
    ref = _mixedlm(mod, reml=reml)
    Su = np.diag([r[1][0] for r in ref])
    Sv = np.diag([r[1][1] for r in ref])
    Se = np.diag([r[2] for r in ref])
    at_ref = mod.loglike([Su, Sv], Se, reml=reml)
    assert at_ref == pytest.approx(sum(r[3] for r in ref), abs=1e-7)
    extra = _criterion(mod._stats, *[np.linalg.cholesky(S) for S in (Su, Sv, Se)], reml,
                       grad=False, keep=True)[2]
    np.testing.assert_allclose(extra["B"], np.column_stack([r[0] for r in ref]), atol=1e-8)
    assert res.llf >= at_ref - 1e-9
    diff = np.abs(res.params.to_numpy() - np.column_stack([r[0] for r in ref]))
    assert (diff < 0.5 * res.bse.to_numpy()).all()


def test_cross_covariances_recovered_within_sampling_error():
    """Known truth, 150 people x 4 tasks x 3 replicates.

    The estimate of a covariance from ``n`` independent units has standard
    deviation about ``sqrt((s_aa s_bb + s_ab^2) / n)``; with ``n`` the number
    of people (150), of cells beyond people (450) and of replicates beyond
    cells (1200), every entry is within 4 of them.
    """
    rng = np.random.default_rng(0)
    truth = (_cov(rng, 0.06), _cov(rng, 0.05), _cov(rng, 0.04))
    sr, _ = make_study(n_subj=150, covs=truth, seed=21)
    res = MixedBezierRegression.from_formula(FORMULA, sr, groups=["subject", "subject:task"]).fit()
    est = [*res.cov_re.values(), res.cov_resid]
    for S, E, n in zip(truth, est, (150, 450, 1200)):
        d = np.sqrt(np.diag(S))
        sd = np.sqrt((np.outer(d, d) ** 2 + S**2) / n)
        assert (np.abs(E.to_numpy() - S) < 4 * sd).all()
        off = ~np.eye(P, dtype=bool)
        assert np.abs(S[off]).max() > 4 * sd[off].max() / 2  # the truth is not trivially zero


# ---------------------------------------------------------------------- results
def test_results_attributes_and_tests(balanced):
    mod, res, _ = balanced
    k, p = len(mod.exog_names), P
    assert res.params.shape == res.bse.shape == res.pvalues.shape == (k, p)
    cov = res.cov_params()
    assert cov.shape == (k * p, k * p)
    np.testing.assert_allclose(np.sqrt(np.diag(cov)).reshape(p, k).T, res.bse.to_numpy())
    ci = res.conf_int()
    assert ((ci["lower"] < ci["upper"]).all())
    vc = res.variance_components
    np.testing.assert_allclose(vc["share"].sum(axis=1), 1.0)
    assert list(vc["variance"].columns) == ["subject", "subject:task", "residual"]
    assert res.random_effects["subject"].shape == (15, p)
    assert res.random_effects["subject:task"].shape == (60, p)
    tab = res.wald_test_terms().table
    assert list(tab.index) == ["Intercept", "C(task)", "height"]
    assert {"statistic", "pvalue", "df_constraint", "df_denom"} <= set(tab.columns)
    # containment: height and the intercept vary between people (15 - 2 = 13 df),
    # C(task) between cells (60 - 15 - 3 = 42 df); Hotelling: nu - p + 1 for one row,
    # McKeon's for the three rows of C(task)
    from orientreg.mixed import wald_f

    assert tab.loc["height", "df_denom"] == 13 - p + 1
    assert tab.loc["C(task)", "df_denom"] == pytest.approx(
        wald_f(tab.loc["C(task)", "wald"], 3, p, 42)[1], rel=1e-12)
    assert tab.loc["C(task)", "df_denom"] != 42 - p + 1
    assert tab.loc["C(task)", "df_constraint"] == 3 * p
    # the Wald statistic by hand
    idx = [a * k + k - 1 for a in range(p)]
    th = res.params.loc["height"].to_numpy()
    W = th @ np.linalg.solve(cov.to_numpy()[np.ix_(idx, idx)], th)
    assert tab.loc["height", "wald"] == pytest.approx(W, rel=1e-12)
    text = res.summary().as_text()
    assert "Variance components" in text and "Wald tests" in text
    assert "<table" in res._repr_html_()
    # information criteria as statsmodels' MixedLM: NaN for REML, counted for ML
    assert res.reml and np.isnan(res.aic) and np.isnan(res.bic)
    assert "AIC and BIC are not given for a REML fit" in text
    ml = mod.fit(reml=False)
    n_par = k * p + 3 * p * (p + 1) // 2
    assert ml.aic == pytest.approx(-2 * ml.llf + 2 * n_par, rel=1e-12)
    assert ml.bic == pytest.approx(-2 * ml.llf + np.log(ml.nobs) * n_par, rel=1e-12)


def test_blups_equal_dense_conditional_means():
    sr, _ = make_study(n_subj=6, n_task=3, drop=0.2, seed=13)
    mod = MixedBezierRegression.from_formula(FORMULA, sr, groups=["subject", "subject:task"])
    res = mod.fit()
    Su, Sv = (c.to_numpy() for c in res.cov_re.values())
    Se = res.cov_resid.to_numpy()
    Y = mod.endog.to_numpy()
    X = mod.exog.to_numpy()
    s, c = mod.group_codes
    n = len(s)
    V = (np.kron((s[:, None] == s).astype(float), Su) + np.kron((c[:, None] == c).astype(float), Sv)
         + np.kron(np.eye(n), Se))
    w = np.linalg.solve(V, (Y - X @ res.params.to_numpy()).ravel()).reshape(n, P)
    u = np.stack([Su @ w[s == i].sum(axis=0) for i in range(mod.n_groups[0])])
    v = np.stack([Sv @ w[c == j].sum(axis=0) for j in range(mod.n_groups[1])])
    np.testing.assert_allclose(res.random_effects["subject"].to_numpy(), u, atol=1e-10)
    np.testing.assert_allclose(res.random_effects["subject:task"].to_numpy(), v, atol=1e-10)
    # conditional prediction = marginal + BLUPs
    tr = mod.data.trials
    marg = res.predict(tr).reshape(n, P)
    cond = res.predict(tr, kind="conditional").reshape(n, P)
    np.testing.assert_allclose(marg, X @ res.params.to_numpy(), atol=1e-12)
    np.testing.assert_allclose(cond, marg + u[s] + v[c], atol=1e-12)
    with pytest.raises(ValueError, match="never saw"):
        res.predict(pd.DataFrame({"subject": ["nobody"], "task": ["T0"], "height": [1.7]}),
                    kind="conditional")


def test_simulate_shares_person_and_cell_effects(balanced):
    mod, res, _ = balanced
    new = pd.DataFrame({"subject": ["a", "a", "a", "b"], "task": ["T0", "T0", "T1", "T0"],
                        "height": [1.7, 1.7, 1.7, 1.8]})
    n = 4000
    start, end = [0, 0, 0, 1.0], [0, 0.6, 0, 0.8]
    q, Pc = res.simulate(new, start, end, n_sims=n, seed=1, n_frames=5, return_control_points=True)
    q2 = res.simulate(new, start, end, n_sims=n, seed=1, n_frames=5)
    np.testing.assert_array_equal(q, q2)
    Y = Pc.reshape(n, 4, P)
    Su, Sv = (c.to_numpy() for c in res.cov_re.values())
    Se = res.cov_resid.to_numpy()
    D = Y - Y.mean(axis=0)

    def cv(i, j):
        return D[:, i].T @ D[:, j] / (n - 1)

    def tol(S1, S2):  # 5 standard deviations of a sample cross-covariance
        d1, d2 = np.sqrt(np.diag(S1)), np.sqrt(np.diag(S2))
        return 5 * np.outer(d1, d2) / np.sqrt(n)

    tot = Su + Sv + Se
    assert np.all(np.abs(cv(0, 0) - tot) < tol(tot, tot))  # a new person's trial
    assert np.all(np.abs(cv(0, 1) - (Su + Sv)) < tol(tot, tot))  # replicates of one cell
    assert np.all(np.abs(cv(0, 2) - Su) < tol(tot, tot))  # two tasks of one person
    assert np.all(np.abs(cv(0, 3)) < tol(tot, tot))  # two people
    np.testing.assert_allclose(Y.mean(axis=0), res.predict(new).reshape(4, P),
                               atol=float(5 * np.sqrt(tot.diagonal().max() / n)))
    pc = res.prediction_cov(new)
    assert pc.shape == (4, P, P)
    assert np.all(np.linalg.eigvalsh(pc[0] - tot) > -1e-15)
    traj = res.predict_trajectory(new, start, end, n_frames=5)
    np.testing.assert_allclose(traj[:, 0], np.broadcast_to(start, (4, 4)), atol=1e-12)


# ---------------------------------------------------------------------- bad input
def test_bad_groups():
    sr, _ = make_study(n_subj=5, n_task=2, n_rep=2, seed=2)
    with pytest.raises(ValueError, match="'person'"):
        MixedBezierRegression.from_formula(FORMULA, sr, groups=["person"])
    with pytest.raises(ValueError, match="not nested.*rows"):
        MixedBezierRegression.from_formula(FORMULA, sr, groups=["subject", "task"])
    tr = sr.trials.copy()
    tr.loc[tr.index[[3, 7]], "subject"] = np.nan
    bad = SlerpResiduals(sr.tangent, t=sr.t, trials=tr)
    with pytest.raises(ValueError, match=r"'subject' has missing values in the rows of trials \[3, 7\]"):
        MixedBezierRegression.from_formula("~ C(task)", bad, groups=["subject"])
    tr = sr.trials.copy()
    tr["subject"] = "S"
    one = SlerpResiduals(sr.tangent, t=sr.t, trials=tr)
    with pytest.raises(ValueError, match="'subject' has one level only"):
        MixedBezierRegression.from_formula("~ C(task)", one, groups=["subject"])
    with pytest.raises(NotImplementedError, match="at most two"):
        MixedBezierRegression.from_formula(FORMULA, sr, groups=["subject", "subject:task", "x:y"])
    tr = sr.trials.copy()
    tr["trial_id"] = np.arange(len(tr))
    every = SlerpResiduals(sr.tangent, t=sr.t, trials=tr)
    with pytest.raises(ValueError, match="one trial"):
        MixedBezierRegression.from_formula(FORMULA, every, groups=["subject", "subject:trial_id"])


def test_convergence_warning():
    sr, _ = make_study(n_subj=8, seed=6)
    mod = MixedBezierRegression.from_formula(FORMULA, sr, groups=["subject", "subject:task"])
    with pytest.warns(ConvergenceWarning, match="scaled gradient"):
        res = mod.fit(em_iter=0, maxiter=1)
    assert not res.converged
    assert "did not converge" in res.summary().as_text()


def test_bspline_basis_and_singular_residual_covariance():
    sr, _ = make_study(n_subj=6, n_task=3, seed=9)
    with pytest.raises(ValueError, match="residual .* covariance of the control points is singular"):
        # the curves are exact quadratic Bezier curves: 6 B-spline coefficients, rank 3
        MixedBezierRegression.from_formula(FORMULA, sr, groups=["subject", "subject:task"],
                                           basis="bspline", n_knots=1).fit()
    rng = np.random.default_rng(0)
    noisy = SlerpResiduals(sr.tangent + rng.normal(0, 0.01, sr.tangent.shape), t=sr.t, trials=sr.trials)
    mod = MixedBezierRegression.from_formula(FORMULA, noisy, groups=["subject", "subject:task"],
                                             basis="bspline", n_knots=1)
    res = mod.fit()
    assert res.converged and res.params.shape[1] == mod.k_endog == 3 * mod.n_control
    assert res.predict(noisy.trials.iloc[:2]).shape == (2, mod.n_control, 3)


def test_boundary_covariance_reported():
    """No person variation at all: the person covariance is estimated singular, and said so."""
    rng = np.random.default_rng(0)
    covs = (np.zeros((P, P)), _cov(rng, 0.04), _cov(rng, 0.03))
    sr, _ = make_study(n_subj=10, covs=covs, seed=0)
    res = MixedBezierRegression.from_formula(FORMULA, sr, groups=["subject", "subject:task"]).fit()
    assert res.converged
    assert res.boundary == {"subject": True, "subject:task": False}
    assert "'subject' is singular" in res.summary().as_text()


@pytest.mark.parametrize("nested", [True, False])
def test_information_equals_dense_trace_formula(nested, dense_information):
    """Expected ML information 0.5 tr(V^-1 dV_a V^-1 dV_b) against the dense N p x N p one."""
    from orientreg._reml import information as _information

    sr, (Su, Sv, Se) = make_study(n_subj=4, n_task=3, drop=0.3, single=0.3, seed=11)
    groups = ["subject", "subject:task"] if nested else ["subject"]
    mod = MixedBezierRegression.from_formula(FORMULA, sr, groups=groups)
    F = _information(mod._stats, Su, Sv if nested else None, Se)
    dense = dense_information(mod, [Su, Sv, Se] if nested else [Su, Se])
    np.testing.assert_allclose(F, dense, rtol=1e-10, atol=1e-10 * np.abs(dense).max())


def test_cholesky_jacobian_and_curvature_equal_finite_differences():
    from orientreg._reml import chol_curvature as _chol_curvature
    from orientreg._reml import chol_jacobian as _chol_jacobian

    rng = np.random.default_rng(2)
    i, j = np.tril_indices(P)
    L = np.tril(rng.normal(size=(P, P)))
    Gm = rng.normal(size=(P, P))
    Gm = Gm + Gm.T

    def sig(th):
        M = np.zeros((P, P))
        M[i, j] = th
        return (M @ M.T)[i, j]

    def quad(th):
        M = np.zeros((P, P))
        M[i, j] = th
        return np.sum(Gm * (M @ M.T))

    th0, eps = L[i, j], 1e-6
    num = np.column_stack([(sig(th0 + eps * e) - sig(th0 - eps * e)) / (2 * eps) for e in np.eye(len(th0))])
    np.testing.assert_allclose(_chol_jacobian(L), num, atol=1e-8)
    E = np.eye(len(th0))
    eps = 1e-3  # quad is quadratic: central second differences are exact up to rounding
    hess = np.array([[(quad(th0 + eps * (a + b)) - quad(th0 + eps * (a - b)) - quad(th0 - eps * (a - b))
                       + quad(th0 - eps * (a + b))) / (4 * eps**2) for b in E] for a in E])
    np.testing.assert_allclose(_chol_curvature(Gm), hess, atol=1e-8)


@pytest.mark.parametrize("reml", [True, False])
def test_newton_optimum_equals_bfgs_optimum(reml):
    """The Newton-type steps reach the optimum that BFGS alone (score_iter=0) reaches."""
    sr, _ = make_study(n_subj=10, drop=0.2, single=0.3, seed=4)
    mod = MixedBezierRegression.from_formula(FORMULA, sr, groups=["subject", "subject:task"])
    new = mod.fit(reml=reml)
    old = mod.fit(reml=reml, score_iter=0, em_iter=10)
    assert new.converged and old.converged
    assert new.fit_info["score_iter"] > 0 and new.fit_info["n_iter"] == 0
    assert old.fit_info["score_iter"] == 0 and old.fit_info["n_iter"] > 0
    assert new.llf >= old.llf - 1e-8 * abs(old.llf)
    np.testing.assert_allclose(new.params, old.params, atol=1e-6)
    for g in mod.groups:
        np.testing.assert_allclose(new.cov_re[g], old.cov_re[g], atol=1e-6)
    np.testing.assert_allclose(new.cov_resid, old.cov_resid, atol=1e-6)


def test_person_level_wald_at_the_boundary_is_hotelling_of_person_means():
    covs = (np.zeros((P, P)), np.eye(P) * 0.002, np.eye(P) * 0.002)
    sr, _ = make_study(n_subj=8, n_task=4, n_rep=2, seed=0, covs=covs)
    res = MixedBezierRegression.from_formula(FORMULA, sr, groups=["subject", "subject:task"]).fit()
    assert res.boundary["subject"]
    tab = res.wald_test_terms().table
    assert tab.loc["height", "method"] == "person means (exact)"
    assert tab.loc["C(task)", "method"] == "GLS"
    # Hotelling's T2 of height in the regression of the person means, written out
    Y = res.model.endog.to_numpy()
    tr = sr.trials
    Yb = pd.DataFrame(Y).groupby(tr["subject"].to_numpy()).mean().to_numpy()
    X = np.c_[np.ones(8), tr.groupby("subject")["height"].first().to_numpy()]
    B = np.linalg.lstsq(X, Yb, rcond=None)[0]
    R = Yb - X @ B
    S = R.T @ R / 6
    T2 = B[1] @ np.linalg.solve(S, B[1]) / np.linalg.inv(X.T @ X)[1, 1]
    assert tab.loc["height", "wald"] == pytest.approx(T2, rel=1e-10)
    assert tab.loc["height", "pvalue"] == pytest.approx(stats.f.sf(T2 * 4 / 18, 3, 4), rel=1e-10)
    assert "person means (exact)" in res.summary().as_text()
    old = res.wald_test_terms(boundary="truncated").table
    assert old.loc["height", "method"] == "GLS" and old.loc["height", "wald"] < T2
    with pytest.raises(ValueError, match="boundary must be"):
        res.wald_test_terms(boundary="nobound")
    # unequal designs across people: the approximate version
    sr, _ = make_study(n_subj=8, n_task=4, n_rep=2, drop=0.2, seed=0, covs=covs)
    res = MixedBezierRegression.from_formula(FORMULA, sr, groups=["subject", "subject:task"]).fit()
    if res.boundary["subject"]:
        assert res.wald_test_terms().table.loc["height", "method"] == "person means (approximate)"


@pytest.mark.parametrize("n", [14, 40])
def test_wald_f_is_mckeon_as_statsmodels(n):
    """Several rows: McKeon's F of the Hotelling-Lawley trace, as statsmodels' mv_test."""
    from statsmodels.multivariate.manova import MANOVA

    from orientreg.mixed import wald_f

    rng = np.random.default_rng(n)
    df = pd.DataFrame(rng.normal(size=(n, 3)), columns=["y1", "y2", "y3"])
    df["g"] = np.tile(list("abcd"), n // 4 + 1)[:n]
    row = MANOVA.from_formula("y1 + y2 + y3 ~ C(g)", df).mv_test().results["C(g)"]["stat"]
    hl = row.loc["Hotelling-Lawley trace"]
    nu = n - 4
    F, d2, pv = wald_f(nu * hl["Value"], 3, 3, nu)
    assert F == pytest.approx(hl["F Value"], rel=1e-10)
    assert d2 == pytest.approx(hl["Den DF"], rel=1e-10) and hl["Num DF"] == 9
    assert pv == pytest.approx(hl["Pr > F"], rel=1e-8)
    # one row: Hotelling's T2, exact
    F1, d1, _ = wald_f(10.0, 1, 3, nu)
    assert (F1, d1) == (pytest.approx(10.0 * (nu - 2) / (3 * nu)), nu - 2)


def test_simulate_refuses_a_missing_person_as_the_saved_model_does(balanced):
    """One new-person rule (``_synthesis.person_draws``): a row with a missing person (or cell)
    is a ValueError in ``simulate`` as in ``TrajectoryModel.simulate_joint``; it was a new
    person of its own, shared by every such row."""
    _, res, _ = balanced
    start, end = [0, 0, 0, 1.0], [0, 0.6, 0, 0.8]
    new = pd.DataFrame({"subject": ["a", None], "task": ["T0", "T1"], "height": [1.7, 1.8]})
    with pytest.raises(ValueError, match=r"\['subject'\] \(a person level\) have missing values in rows \[1\]"):
        res.simulate(new, start, end, n_sims=2, seed=0, n_frames=5)
