"""Tests of the honest options on BezierRegression: robust covariances, Wald
tests of terms, Type II / III MANOVA and the marginality warning.

Oracles from outside the package: statsmodels OLS per response column with
``cov_type="cluster"`` / ``"HC*"``, statsmodels OLS of the stacked (long)
regression for the cross-response blocks, a plain numpy sandwich written
here, nested-model SSCP matrices written here, and statsmodels
``anova_lm(typ=2 / typ=3)`` per response column.
"""

import warnings

import numpy as np
import pandas as pd
import pytest
import statsmodels.api as sm
from scipy import stats
from statsmodels.stats.anova import anova_lm
from statsmodels.tools.sm_exceptions import ValueWarning

from orientreg.bezier import control_point_names
from orientreg.model import BezierRegression
from orientreg.residuals import SlerpResiduals
from orientreg.results import MarginalityWarning

STATS = ["Wilks' lambda", "Pillai's trace", "Hotelling-Lawley trace", "Roy's greatest root"]


def make_study(degree=3, n_subjects=9, n_tasks=6, seed=0):
    """Subjects x tasks x 2 replicates; a task is a (pod, block) pair, repeated when
    ``n_tasks > 6``; person and task effects; a subject-level height."""
    rng = np.random.default_rng(seed)
    pods, blocks = ("p1", "p2", "p3"), ("b1", "b2")
    rows = [(f"S{s}", f"t{t:02d}", pods[t % 3], blocks[(t // 3) % 2], r)
            for s in range(n_subjects) for t in range(n_tasks) for r in range(2)]
    trials = pd.DataFrame(rows, columns=["subject", "task", "pod", "block", "rep"])
    trials.index = pd.Index([f"T{i:03d}" for i in range(len(trials))], name="trial")
    height = dict(zip([f"S{s}" for s in range(n_subjects)], rng.normal(1.7, 0.08, n_subjects)))
    trials["height"] = trials["subject"].map(height)
    n, k = len(trials), degree - 1
    person = {s: rng.normal(0.0, 0.1, (k, 3)) for s in height}
    task = {t: rng.normal(0.0, 0.1, (k, 3)) for t in trials["task"].unique()}
    P = (rng.normal(0.0, 0.3, (k, 3))[None]
         + np.stack([person[s] for s in trials["subject"]])
         + np.stack([task[t] for t in trials["task"]])
         + trials["pod"].map({"p1": 0.0, "p2": 0.1, "p3": -0.05}).to_numpy()[:, None, None]
         + rng.normal(0.0, 0.08, (n, k, 3)) * (1 + (trials["block"] == "b2").to_numpy())[:, None, None])
    t = np.linspace(0.0, 1.0, 25)
    B = np.stack([np.sin(np.pi * (m + 1) * t) * np.sin(np.pi * t) for m in range(k)], axis=1)
    Z = np.einsum("tm,nmc->ntc", B, P)
    Z[:, [0, -1]] = 0.0
    return SlerpResiduals(Z, trials=trials)


FORMULA = "~ C(pod) * C(block) + height"


@pytest.fixture(scope="module")
def study():
    return make_study()


def long_frame(res):
    df = res.model.data.trials.copy()
    for name in res.model.endog_names:
        df[name] = res.model.endog[name].to_numpy()
    return df


def codes(labels):
    return pd.factorize(pd.Series(np.asarray(labels, dtype=object)))[0]


# ------------------------------------------------------------ per-column oracle
@pytest.mark.parametrize("degree", [2, 3])
@pytest.mark.parametrize("groups", ["subject", ["subject", "task"]])
def test_cluster_matches_statsmodels_ols_per_column(degree, groups):
    data = make_study(degree=degree, n_tasks=18, seed=degree)
    formula = FORMULA if isinstance(groups, str) else "~ C(pod) + C(block) + height"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = BezierRegression.from_formula(formula, data, degree=degree).fit(
            cov_type="cluster", cov_kwds={"groups": groups})
    # two-way V0 + V1 - V01 need not be positive definite: NaN bse, with a warning
    negative = (np.diag(res.cov_params()) < 0).any()
    assert [str(w.message).startswith("the cluster covariance has negative variances")
            for w in caught] == ([True] if negative else [])
    df = long_frame(res)
    g = [groups] if isinstance(groups, str) else groups
    garr = np.column_stack([codes(df[c]) for c in g]).squeeze()
    rhs = formula.replace("~", "")
    ci = res.conf_int(alpha=0.1)
    for name in control_point_names(degree - 1):
        ols = sm.OLS.from_formula(f"{name} ~ {rhs}", df).fit(
            cov_type="cluster", cov_kwds={"groups": garr}, use_t=True)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # statsmodels' sqrt of a negative
            ols.bse
        for attr in ("params", "bse", "tvalues", "pvalues"):
            np.testing.assert_allclose(getattr(res, attr)[name].to_numpy(),
                                       getattr(ols, attr).to_numpy(), rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(ci.loc[name].to_numpy(), ols.conf_int(alpha=0.1).to_numpy(),
                                   rtol=1e-10, atol=1e-13)
        assert res.df_resid_inference == ols.df_resid_inference
    G = [df[c].nunique() for c in g]
    assert res.n_groups == tuple(G)
    assert res.df_resid_inference == min(G) - 1
    assert res.cov_kwds["groups"] == g


@pytest.mark.parametrize("cov_type", ["HC0", "HC1", "HC2", "HC3"])
def test_hc_matches_statsmodels_ols_per_column(study, cov_type):
    res = BezierRegression.from_formula(FORMULA, study, degree=3).fit(cov_type=cov_type)
    df = long_frame(res)
    for name in res.model.endog_names:
        ols = sm.OLS.from_formula(f"{name} ~ {FORMULA[1:]}", df).fit(cov_type=cov_type, use_t=True)
        for attr in ("bse", "tvalues", "pvalues"):
            np.testing.assert_allclose(getattr(res, attr)[name].to_numpy(),
                                       getattr(ols, attr).to_numpy(), rtol=1e-10, atol=1e-13)
    assert res.df_resid_inference == res.df_resid


def test_use_correction_and_df_correction_as_statsmodels(study):
    kw = {"groups": "subject", "use_correction": False, "df_correction": False}
    res = BezierRegression.from_formula("~ C(pod) + height", study, degree=3).fit(
        cov_type="cluster", cov_kwds=kw)
    df = long_frame(res)
    ols = sm.OLS.from_formula("P1_y ~ C(pod) + height", df).fit(
        cov_type="cluster", cov_kwds={"groups": codes(df["subject"]), "use_correction": False,
                                      "df_correction": False}, use_t=True)
    np.testing.assert_allclose(res.bse["P1_y"].to_numpy(), ols.bse.to_numpy(), rtol=1e-10)
    np.testing.assert_allclose(res.pvalues["P1_y"].to_numpy(), ols.pvalues.to_numpy(), rtol=1e-10)
    assert res.df_resid_inference == res.df_resid


# ------------------------------------------------------------ cross-column blocks
def numpy_sandwich(X, U, labels):
    """Plain CRV1 of vec(B) (response major), looping over the clusters."""
    n, k = X.shape
    p = U.shape[1]
    A = np.linalg.inv(X.T @ X)
    meat = np.zeros((p * k, p * k))
    labels = np.asarray(labels)
    levels = np.unique(labels)
    for g in levels:
        rows = labels == g
        s = np.concatenate([X[rows].T @ U[rows, j] for j in range(p)])
        meat += np.outer(s, s)
    bread = np.kron(np.eye(p), A)
    G = len(levels)
    return G / (G - 1) * (n - 1) / (n - k) * bread @ meat @ bread


def test_cross_column_blocks_match_numpy_sandwich(study):
    res = BezierRegression.from_formula(FORMULA, study, degree=3).fit(
        cov_type="cluster", cov_kwds={"groups": "subject"})
    X = res.model.exog.to_numpy()
    U = res.resid.reshape(res.nobs, -1)
    ref = numpy_sandwich(X, U, study.trials["subject"].to_numpy())
    V = res.cov_params()
    assert list(V.index[:2]) == [("P1_x", "Intercept"), ("P1_x", "C(pod)[T.p2]")]
    np.testing.assert_allclose(V.to_numpy(), ref, rtol=1e-10, atol=1e-13 * np.abs(ref).max())
    # two-way: V(subject) + V(task) - V(subject x task), each with its own factor
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValueWarning)  # negative variances: not what is tested
        res2 = BezierRegression.from_formula(FORMULA, study, degree=3).fit(
            cov_type="cluster", cov_kwds={"groups": ["subject", "task"]})
    tr = study.trials
    ref2 = (numpy_sandwich(X, U, tr["subject"]) + numpy_sandwich(X, U, tr["task"])
            - numpy_sandwich(X, U, (tr["subject"] + "|" + tr["task"]).to_numpy()))
    np.testing.assert_allclose(res2.cov_params().to_numpy(), ref2, rtol=1e-10,
                               atol=1e-13 * np.abs(ref2).max())


def test_cross_column_blocks_match_stacked_statsmodels_ols(study):
    """The long regression (responses stacked, design I (x) X) clustered by subject
    has exactly the multivariate sandwich (without the small-sample factor)."""
    kw = {"groups": "subject", "use_correction": False}
    res = BezierRegression.from_formula("~ C(pod) + height", study, degree=2).fit(
        cov_type="cluster", cov_kwds=kw)
    X = res.model.exog.to_numpy()
    Y = res.model.endog.to_numpy()
    p = Y.shape[1]
    ols = sm.OLS(Y.T.ravel(), np.kron(np.eye(p), X)).fit(
        cov_type="cluster",
        cov_kwds={"groups": np.tile(codes(study.trials["subject"]), p), "use_correction": False})
    np.testing.assert_allclose(res.cov_params().to_numpy(), ols.cov_params(), rtol=1e-10,
                               atol=1e-13 * np.abs(ols.cov_params()).max())
    # and the joint Wald test of height over all coordinates is statsmodels' wald_test
    j = res.model.exog_names.index("height")
    R = np.kron(np.eye(p), np.eye(X.shape[1])[[j]])
    ref = ols.wald_test(R, scalar=True, use_f=True)
    row = res.wald_test_terms().table.loc["height"]
    np.testing.assert_allclose(row["statistic"], ref.statistic, rtol=1e-10)
    np.testing.assert_allclose(row["pvalue"], ref.pvalue, rtol=1e-9)
    assert row["df_constraint"] == p
    assert row["df_denom"] == study.trials["subject"].nunique() - 1 == ref.df_denom


# ------------------------------------------------------------ Wald tests of terms
def test_wald_test_terms_against_numpy(study):
    res = BezierRegression.from_formula("~ C(pod) + C(block) + height", study, degree=2).fit(
        cov_type="cluster", cov_kwds={"groups": "subject"})
    wt = res.wald_test_terms()
    tab = wt.table
    assert list(tab.columns) == ["statistic", "pvalue", "df_constraint", "df_denom"]
    assert list(tab.index) == ["Intercept", "C(pod)", "C(block)", "height"]
    V = res.cov_params()
    B = res.params
    G = study.trials["subject"].nunique()
    for term, cols in [("C(pod)", ["C(pod)[T.p2]", "C(pod)[T.p3]"]), ("height", ["height"])]:
        idx = [(r, c) for r in res.model.endog_names for c in cols]
        theta = np.array([B.loc[c, r] for r, c in idx])
        C = V.loc[idx, idx].to_numpy()
        F = theta @ np.linalg.solve(C, theta) / len(idx)
        np.testing.assert_allclose(tab.loc[term, "statistic"], F, rtol=1e-10)
        np.testing.assert_allclose(tab.loc[term, "pvalue"], stats.f.sf(F, len(idx), G - 1), rtol=1e-9)
        assert tab.loc[term, "df_constraint"] == len(idx)
        assert tab.loc[term, "df_denom"] == G - 1
    np.testing.assert_allclose(wt.pvalues, tab["pvalue"].to_numpy())
    assert list(res.wald_test_terms(skip_intercept_test=True).table.index)[0] == "C(pod)"


def test_wald_test_terms_nonrobust_is_the_hotelling_lawley_f(study):
    """Trials independent: W / df_resid is the Hotelling-Lawley trace, so the F is statsmodels'
    MANOVA row (Hotelling's T2 for one column, McKeon's F for several)."""
    from statsmodels.multivariate.multivariate_ols import MultivariateLS

    res = BezierRegression.from_formula("~ C(pod) + height", study, degree=2).fit()
    tab = res.wald_test_terms().table
    X = res.model.exog
    ols = MultivariateLS(res.model.endog.to_numpy(), X.to_numpy()).fit()
    names = list(X.columns)
    for term, cols in (("height", ["height"]), ("C(pod)", ["C(pod)[T.p2]", "C(pod)[T.p3]"])):
        L = np.zeros((len(cols), len(names)))
        L[np.arange(len(cols)), [names.index(c) for c in cols]] = 1.0
        hl = ols.mv_test([[term, L, None]])[term]["stat"].loc["Hotelling-Lawley trace"]
        np.testing.assert_allclose(tab.loc[term, "statistic"], hl["F Value"], rtol=1e-10)
        np.testing.assert_allclose(tab.loc[term, "df_denom"], hl["Den DF"], rtol=1e-12)
        np.testing.assert_allclose(tab.loc[term, "pvalue"], hl["Pr > F"], rtol=1e-9)
        assert tab.loc[term, "df_constraint"] == 3 * len(cols) == hl["Num DF"]
    # one column: Hotelling's T2, F = W (nu - p + 1) / (p nu) on (p, nu - p + 1), W by hand
    V = res.cov_params().to_numpy()
    j = res.model.exog_names.index("height")
    sel = [r * len(res.model.exog_names) + j for r in range(3)]
    theta = res.params.loc["height"].to_numpy()
    W = theta @ np.linalg.solve(V[np.ix_(sel, sel)], theta)
    nu = res.df_resid
    np.testing.assert_allclose(tab.loc["height", "statistic"], W * (nu - 2) / (3 * nu), rtol=1e-10)
    assert tab.loc["height", "df_denom"] == nu - 2


def test_wald_rank_deficient_warns(study):
    # 9 subjects: a 2-column term over 6 coordinates has 12 constraints > G - 1 = 8
    res = BezierRegression.from_formula("~ C(pod) + height", study, degree=3).fit(
        cov_type="cluster", cov_kwds={"groups": "subject"})
    with pytest.warns(ValueWarning, match="C\\(pod\\).*rank is 8 \\(at most G - 1 = 8"):
        tab = res.wald_test_terms().table
    assert tab.loc["C(pod)", "df_constraint"] == 8


# ------------------------------------------------------------ options and errors
@pytest.mark.filterwarnings("ignore:the cluster covariance has negative variances")
def test_groups_as_names_arrays_and_frames_agree(study):
    mod = BezierRegression.from_formula("~ C(pod) + height", study, degree=2)
    a = mod.fit(cov_type="cluster", cov_kwds={"groups": ["subject", "task"]}).bse
    tr = study.trials
    for groups in (tr[["subject", "task"]], [tr["subject"].to_numpy(), tr["task"].to_numpy()],
                   np.column_stack([tr["subject"], tr["task"]])):
        b = mod.fit(cov_type="cluster", cov_kwds={"groups": groups}).bse
        np.testing.assert_allclose(b.to_numpy(), a.to_numpy(), rtol=1e-12)
    one = mod.fit(cov_type="cluster", cov_kwds={"groups": tr["subject"].to_numpy()})
    np.testing.assert_allclose(one.bse.to_numpy(),
                               mod.fit(cov_type="cluster", cov_kwds={"groups": "subject"}).bse.to_numpy())
    # params do not depend on the covariance; the default is today's fit
    np.testing.assert_array_equal(one.params.to_numpy(), mod.fit().params.to_numpy())
    assert mod.fit().cov_type == "nonrobust"


def test_inputs_not_mutated(study):
    trials = study.trials.copy()
    g = study.trials["subject"].to_numpy().copy()
    BezierRegression.from_formula("~ height", study).fit(cov_type="cluster", cov_kwds={"groups": g})
    pd.testing.assert_frame_equal(study.trials, trials)
    np.testing.assert_array_equal(g, study.trials["subject"].to_numpy())


def test_bad_options_raise(study):
    mod = BezierRegression.from_formula("~ height", study)
    with pytest.raises(ValueError, match="cov_type must be one of"):
        mod.fit(cov_type="robust")
    with pytest.raises(ValueError, match="needs cov_kwds"):
        mod.fit(cov_type="cluster")
    with pytest.raises(ValueError, match="'person' is not a column"):
        mod.fit(cov_type="cluster", cov_kwds={"groups": "person"})
    with pytest.raises(ValueError, match="not used by cov_type='HC0'"):
        mod.fit(cov_type="HC0", cov_kwds={"groups": "subject"})
    with pytest.raises(ValueError, match="one label per trial"):
        mod.fit(cov_type="cluster", cov_kwds={"groups": np.arange(5)})
    with pytest.raises(ValueError, match="single group"):
        mod.fit(cov_type="cluster", cov_kwds={"groups": np.zeros(study.n_trials)})
    g = study.trials["subject"].to_numpy().astype(object)
    g[[3, 7]] = None
    with pytest.raises(ValueError, match=r"missing labels \(trials \['T003', 'T007'\]\)"):
        mod.fit(cov_type="cluster", cov_kwds={"groups": g})


def test_summary_states_covariance(study):
    mod = BezierRegression.from_formula("~ height", study)
    text = mod.fit().summary().as_text()
    assert "Covariance Type:            nonrobust" in text
    assert "assume independent trials" in text
    text = mod.fit(cov_type="cluster", cov_kwds={"groups": ["subject", "task"]}).summary().as_text()
    assert "Covariance Type:              cluster" in text
    assert "two-way cluster-robust by subject (9 clusters) and task (6 clusters)" in text
    assert "t tests on 5 df" in text
    assert "HC3" in mod.fit(cov_type="HC3").summary().as_html()


# ------------------------------------------------------------ Type II / III MANOVA
def sscp_resid(X, Y):
    B = np.linalg.lstsq(X, Y, rcond=None)[0]
    U = Y - X @ B
    return U.T @ U


def test_type2_against_nested_models_and_anova_lm(study):
    mod = BezierRegression.from_formula("~ C(pod) * C(block) + height", study, degree=3)
    res = mod.fit()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # Type II raises no marginality warning
        mv = res.mv_test(typ=2)
    assert list(mv.results) == ["C(pod)", "C(block)", "C(pod):C(block)", "height"]
    X = mod.exog.to_numpy()
    Y = mod.endog.to_numpy()
    info = mod.design_info
    E = sscp_resid(X, Y)
    cols = {t: list(range(X.shape[1]))[s] for t, s in info.term_name_slices.items()}
    containing = {"C(pod)": ["C(pod):C(block)"], "C(block)": ["C(pod):C(block)"],
                  "C(pod):C(block)": [], "height": []}
    df = long_frame(res)
    uni = {name: anova_lm(sm.OLS.from_formula(f"{name} ~ C(pod) * C(block) + height", df).fit(), typ=2)
           for name in mod.endog_names}
    for term, cont in containing.items():
        drop_cont = [j for c in cont for j in cols[c]]
        keep_with = [j for j in range(X.shape[1]) if j not in drop_cont]
        keep_without = [j for j in keep_with if j not in cols[term]]
        H = sscp_resid(X[:, keep_without], Y) - sscp_resid(X[:, keep_with], Y)
        np.testing.assert_allclose(mv[term]["H"], H, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(mv[term]["E"], E, rtol=1e-10, atol=1e-12)
        wilks = np.linalg.det(E) / np.linalg.det(E + H)
        np.testing.assert_allclose(mv[term]["stat"].loc["Wilks' lambda", "Value"], wilks, rtol=1e-9)
        q = len(cols[term])
        for j, name in enumerate(mod.endog_names):  # one response column: anova_lm's F
            F = (H[j, j] / q) / (E[j, j] / res.df_resid)
            np.testing.assert_allclose(F, uni[name].loc[term, "F"], rtol=1e-9)


def test_type3_under_sum_coding_matches_anova_lm(study):
    f = "~ C(pod, Sum) * C(block, Sum) + height"
    res = BezierRegression.from_formula(f, study, degree=2).fit()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # zero-sum contrasts: no warning
        mv = res.mv_test(typ=3)
        default = res.mv_test()
    df = long_frame(res)
    terms = ["C(pod, Sum)", "C(block, Sum)", "C(pod, Sum):C(block, Sum)", "height"]
    for term in terms:
        np.testing.assert_allclose(mv[term]["stat"].to_numpy(float),
                                   default[term]["stat"].to_numpy(float), rtol=1e-12)
    for j, name in enumerate(res.model.endog_names):
        a3 = anova_lm(sm.OLS.from_formula(f"{name} {f}", df).fit(), typ=3)
        for term in terms:
            H, E = mv[term]["H"], mv[term]["E"]
            q = mv[term]["contrast_L"].shape[0]
            F = (H[j, j] / q) / (E[j, j] / res.df_resid)
            np.testing.assert_allclose(F, a3.loc[term, "F"], rtol=1e-9)


def test_type2_does_not_depend_on_coding(study):
    a = BezierRegression.from_formula("~ C(pod) * C(block)", study).fit().mv_test(typ=2)
    b = BezierRegression.from_formula("~ C(pod, Sum) * C(block, Sum)", study).fit().mv_test(typ="II")
    for ta, tb in zip(a.results, b.results):
        np.testing.assert_allclose(a[ta]["stat"].to_numpy(float), b[tb]["stat"].to_numpy(float),
                                   rtol=1e-9)


def test_marginality_warning(study):
    res = BezierRegression.from_formula("~ C(pod) * C(block) + height", study).fit()
    with pytest.warns(MarginalityWarning, match=r"C\(pod\) \(in C\(pod\):C\(block\)\)"):
        res.mv_test(typ=3)
    with pytest.warns(MarginalityWarning):
        res.wald_test_terms()
    # a model without interactions, or with sum coding of the other factor, is fine
    for f in ("~ C(pod) + C(block) + height", "~ C(pod, Sum) * C(block, Sum)"):
        r = BezierRegression.from_formula(f, study).fit()
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            r.mv_test()
            r.wald_test_terms()
    # only C(block) is conditional when C(pod) has zero-sum contrasts
    r = BezierRegression.from_formula("~ C(pod, Sum) * C(block)", study).fit()
    with pytest.warns(MarginalityWarning, match=r"contrasts: C\(pod, Sum\) \(in [^;]*\)\. Each"):
        r.mv_test()
    with pytest.raises(ValueError, match="typ must be"):
        res.mv_test(typ=1)
    with pytest.raises(ValueError, match="not both"):
        res.mv_test(hypotheses=[["x", np.eye(8)[:1], None]], typ=2)


def test_get_robustcov_results_equals_fit(study):
    mod = BezierRegression.from_formula("~ C(pod) + height", study, degree=2)
    res = mod.fit()
    rob = res.get_robustcov_results("cluster", groups="subject", use_correction=False)
    ref = mod.fit(cov_type="cluster", cov_kwds={"groups": "subject", "use_correction": False})
    np.testing.assert_array_equal(rob.cov_params().to_numpy(), ref.cov_params().to_numpy())
    np.testing.assert_array_equal(rob.pvalues.to_numpy(), ref.pvalues.to_numpy())
    assert res.cov_type == "nonrobust" and res.bse is not rob.bse
    np.testing.assert_array_equal(res.bse.to_numpy(), mod.fit().bse.to_numpy())
    with pytest.raises(ValueError, match="default fit"):
        res.get_robustcov_results("nonrobust")


@pytest.mark.parametrize("use_correction", [True, False])
def test_crv3_matches_statsmodels_ols_per_column(study, use_correction):
    kw = {"groups": "subject", "use_correction": use_correction}
    res = BezierRegression.from_formula(FORMULA, study, degree=3).fit(
        cov_type="cluster-crv3", cov_kwds=kw)
    df = long_frame(res)
    for name in res.model.endog_names:
        ols = sm.OLS.from_formula(f"{name} ~ {FORMULA[1:]}", df).fit(
            cov_type="cluster-crv3", use_t=True,
            cov_kwds={"groups": codes(df["subject"]), "use_correction": use_correction})
        for attr in ("bse", "tvalues", "pvalues"):
            np.testing.assert_allclose(getattr(res, attr)[name].to_numpy(),
                                       getattr(ols, attr).to_numpy(), rtol=1e-9, atol=1e-13)
    assert res.df_resid_inference == study.trials["subject"].nunique() - 1
    # cross-response blocks: the jackknife of vec(B) refitted without each subject, in a loop
    X, Y = res.model.exog.to_numpy(), res.model.endog.to_numpy()
    b = np.linalg.lstsq(X, Y, rcond=None)[0].T.ravel()
    subj = study.trials["subject"].to_numpy()
    D = np.array([np.linalg.lstsq(X[subj != s], Y[subj != s], rcond=None)[0].T.ravel() - b
                  for s in np.unique(subj)])
    G = len(D)
    ref = D.T @ D * ((G - 1) / G if use_correction else 1.0)
    np.testing.assert_allclose(res.cov_params().to_numpy(), ref, rtol=1e-8, atol=1e-12 * np.abs(ref).max())
    assert "jackknife (CRV3) over subject (9 clusters)" in res.summary().as_text()
    with pytest.raises(ValueError, match="one-way"):
        res.model.fit(cov_type="cluster-crv3", cov_kwds={"groups": ["subject", "task"]})
