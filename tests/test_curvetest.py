"""Tests of orientreg.curvetest against plain loops and statsmodels."""

import numpy as np
import pandas as pd
import pytest
from statsmodels.multivariate.manova import MANOVA

from orientreg import curvetest
from orientreg.curvetest import curve_posthoc, curve_test
from orientreg.residuals import SlerpResiduals


def _data(n=60, m=9, seed=1, n_subj=12):
    rng = np.random.default_rng(seed)
    Z = rng.normal(size=(n, m, 3))
    Z[:, 0] = Z[:, -1] = 0.0
    subj = np.repeat(np.arange(n_subj), n // n_subj)
    trials = pd.DataFrame({
        "g": rng.choice(list("abc"), n),
        "two": np.tile(["u", "v"], n // 2),
        "x": rng.normal(size=n),
        "s": [f"S{i:02d}" for i in subj],
        "h": rng.normal(size=n_subj)[subj],
        "sex": np.array(["F", "M"] * (n_subj // 2))[subj],
    })
    return SlerpResiduals(Z, trials=trials)


def _hotelling_two_sample(Y, g):
    """Two-sample Hotelling T2 with pooled covariance, written out."""
    a, b = Y[g], Y[~g]
    na, nb = len(a), len(b)
    d = a.mean(axis=0) - b.mean(axis=0)
    S = ((na - 1) * np.cov(a.T) + (nb - 1) * np.cov(b.T)) / (na + nb - 2)
    return na * nb / (na + nb) * d @ np.linalg.solve(S, d)


def test_hotelling_two_sample_equals_loop():
    sr = _data()
    res = curve_test(sr, "~ C(two)", "C(two)", n_perm=20, seed=0)
    g = (sr.trials["two"] == "v").to_numpy()
    for k in range(sr.n_points):
        want = 0.0 if k in (0, sr.n_points - 1) else _hotelling_two_sample(sr.tangent[:, k], g)
        assert res.statistic[k] == pytest.approx(want, rel=1e-10, abs=1e-12)
    # effect size: the Mahalanobis distance between the two mean curves
    k = 4
    Y = sr.tangent[:, k]
    d = Y[g].mean(axis=0) - Y[~g].mean(axis=0)
    S = ((g.sum() - 1) * np.cov(Y[g].T) + ((~g).sum() - 1) * np.cov(Y[~g].T)) / (len(g) - 2)
    assert res.effect_size[k, 0] == pytest.approx(np.sqrt(d @ np.linalg.solve(S, d)), rel=1e-10)
    np.testing.assert_allclose(res.effect[k, 0], d, rtol=1e-10)


@pytest.mark.parametrize("formula,term", [("~ C(g) + x", "C(g)"), ("~ C(g) * x", "C(g):x"),
                                          ("~ x + C(two)", "x")])
def test_general_term_equals_manova_per_point(formula, term):
    sr = _data()
    res = curve_test(sr, formula, term, n_perm=20, seed=0)
    p = {"~ C(g) + x": 4, "~ C(g) * x": 6, "~ x + C(two)": 3}[formula]
    for k in range(1, sr.n_points - 1):
        df = sr.trials.copy()
        df[["y1", "y2", "y3"]] = sr.tangent[:, k]
        mt = MANOVA.from_formula("y1 + y2 + y3 " + formula, df).mv_test()
        hl = mt.results[term]["stat"].loc["Hotelling-Lawley trace", "Value"]
        assert res.statistic[k] == pytest.approx((sr.n_trials - p) * hl, rel=1e-10)


def _refit_stat(Y, X, cols):
    """df * trace(H E^-1) per point by two least-squares fits (a plain loop)."""
    X0 = np.delete(X, cols, axis=1)
    out = []
    for k in range(1, Y.shape[1] - 1):
        y = Y[:, k]
        r = y - X @ np.linalg.lstsq(X, y, rcond=None)[0]
        r0 = y - X0 @ np.linalg.lstsq(X0, y, rcond=None)[0]
        E = r.T @ r
        H = r0.T @ r0 - E
        out.append((len(y) - X.shape[1]) * np.trace(np.linalg.solve(E, H)))
    return np.array(out)


def _design(sr, formula):
    import patsy
    return patsy.dmatrix(formula, sr.trials, return_type="dataframe")


@pytest.mark.parametrize("groups,term", [(None, "C(g)"), ("s", "x"), ("s", "h"), ("s", "C(g)"),
                                         (["s", "s:g"], "C(g)")])
def test_permuted_statistics_equal_refits(groups, term):
    sr = _data()
    formula = "~ C(g) + h + x"
    des = curvetest._Design(sr, formula, term, groups)
    setup = curvetest._perm_setup(des)
    rng = np.random.default_rng(3)
    perm = curvetest._draw(des, setup, 4, rng)
    A, T, E = curvetest._block_stats(des, setup, perm)
    got = curvetest._wald(A, E, des.df_resid)
    Xdf = _design(sr, formula)
    X = Xdf.to_numpy()
    sl = Xdf.design_info.term_name_slices[term]
    cols = list(range(sl.start, sl.stop))
    Y = sr.tangent.reshape(sr.n_trials, -1)
    codes = pd.factorize(sr.trials["s"], sort=True)[0]
    level = "trial" if groups is None else {"x": "within", "h": "between", "C(g)": "cell"}[term]
    assert des.level == level
    if level == "cell":
        # the split-plot test: cell means (person x level of g) by a plain loop
        key = list(zip(sr.trials["s"], sr.trials["g"]))
        cells = sorted(set(key))
        assert des.n == len(cells) < sr.n_trials
        members = [[i for i, k in enumerate(key) if k == c] for c in cells]
        X = np.array([X[m].mean(axis=0) for m in members])
        Y = np.array([Y[m].mean(axis=0) for m in members])
        codes = np.array([codes[m[0]] for m in members])
    X0 = np.delete(X, cols, axis=1)
    fit0 = X0 @ np.linalg.lstsq(X0, Y, rcond=None)[0]
    R0 = Y - fit0
    for b in range(len(perm)):
        if level == "between":
            # person g takes the term's values of person perm[b, g]
            first = np.array([np.flatnonzero(codes == j)[0] for j in range(codes.max() + 1)])
            Xp = X.copy()
            Xp[:, cols] = X[first[perm[b]][codes]][:, cols]
            want = _refit_stat(sr.tangent, Xp, cols)
        else:
            pi = perm[b]
            assert sorted(pi) == list(range(len(Y)))
            if groups is not None:  # within people
                assert (codes[pi] == codes).all()
            Ys = (fit0 + R0[pi]).reshape((len(Y),) + sr.tangent.shape[1:])
            want = _refit_stat(Ys, X, cols)
        np.testing.assert_allclose(got[b], want, rtol=1e-10)


def test_clusters_and_effect():
    rng = np.random.default_rng(5)
    t = np.linspace(0, 1, 41)
    n = 40
    Z = rng.normal(scale=0.5, size=(n, 41, 3)) * np.sin(np.pi * t)[None, :, None]
    bump = np.where((t > 0.6) & (t < 0.9), np.sin(np.pi * (t - 0.6) / 0.3), 0.0)
    Z[n // 2:, :, 1] += 1.5 * bump
    sr = SlerpResiduals(Z, t=t, trials=pd.DataFrame({"g": np.repeat(["a", "b"], n // 2)}))
    res = curve_test(sr, "~ C(g)", "C(g)", n_perm=199, seed=1)
    assert res.pvalue <= 0.01
    cl = res.clusters
    assert len(cl) >= 1
    inside = cl[(cl.start <= 0.75) & (cl.end >= 0.75)]
    assert len(inside) == 1 and inside.pvalue.iloc[0] <= 0.01
    assert (cl.start > 0.5).all()
    # crossings interpolate the statistic to the critical value
    s = np.interp(inside.start.iloc[0], t, res.statistic)
    assert s == pytest.approx(res.critical, rel=1e-9)
    assert res.effect.shape == (41, 1, 3) and res.effect_size.shape == (41, 1)
    assert np.argmax(np.abs(res.effect[:, 0, 1])) in range(26, 37)
    txt = res.summary().as_text()
    assert "Hotelling T2" in txt and "Clusters" in txt


def test_critical_and_pvalue_rule():
    # 20 labellings: the observed maximum (the largest) is the only one above the
    # critical value, and p = 1/20 <= alpha
    crit, p = curvetest._critical(np.arange(1.0, 20.0), 20.0, 0.05)
    assert p == pytest.approx(1 / 20) and crit == 19.0
    # 40 labellings: two of them may exceed the critical value
    crit, p = curvetest._critical(np.arange(1.0, 40.0), 10.0, 0.05)
    assert crit == 37.0 and p == pytest.approx(31 / 40)


def test_max_mass_matches_loop():
    rng = np.random.default_rng(2)
    S = rng.normal(size=(30, 25)) + 1
    dt = curvetest._weights(np.linspace(0, 1, 25))
    got = curvetest._max_mass(S, 1.2, dt)
    for b in range(30):
        best, cur = 0.0, 0.0
        for k in range(25):
            cur = cur + (S[b, k] - 1.2) * dt[k] if S[b, k] > 1.2 else 0.0
            best = max(best, cur)
        assert got[b] == pytest.approx(best, rel=1e-12, abs=1e-15)


def test_bad_input():
    sr = _data()
    with pytest.raises(ValueError, match="not a term of formula"):
        curve_test(sr, "~ C(g)", "C(two)", n_perm=50)
    one = sr.trials.assign(c="z")
    with pytest.raises(ValueError, match="one level"):
        curve_test(SlerpResiduals(sr.tangent, trials=one), "~ C(g) + C(c)", "C(c)", n_perm=50)
    with pytest.raises(ValueError, match="n_perm=10 < 1/alpha"):
        curve_test(sr, "~ C(g)", "C(g)", n_perm=10)
    with pytest.raises(ValueError, match="groups must name a column"):
        curve_test(sr, "~ C(g)", "C(g)", groups="nope", n_perm=50)
    # a term constant within some people and varying within others
    mixed = sr.trials.copy()
    mixed["m"] = mixed["h"]
    mixed.loc[mixed.index[:5], "m"] = np.arange(5.0)
    with pytest.raises(ValueError, match="inconsistent with term 'm'"):
        curve_test(SlerpResiduals(sr.tangent, trials=mixed), "~ m", "m", groups="s", n_perm=50)
    # a person-level term with too few people to permute
    few = sr.trials.assign(s=np.where(np.arange(60) < 30, "A", "B"), k=lambda d: (d.s == "A") * 1.0)
    with pytest.raises(ValueError, match="2 groups allow only 2 permutations"):
        curve_test(SlerpResiduals(sr.tangent, trials=few), "~ k", "k", groups="s", n_perm=50)
    with pytest.raises(ValueError, match="SlerpResiduals"):
        curve_test(sr.tangent, "~ C(g)", "C(g)")
    flat = sr.tangent.copy()
    flat[:, :, 2] = 0.5 * flat[:, :, 0]
    with pytest.raises(ValueError, match="singular there"):
        curve_test(SlerpResiduals(flat, trials=sr.trials), "~ C(g)", "C(g)", n_perm=50)


def test_does_not_mutate_and_seed_reproducible():
    sr = _data()
    before = sr.tangent.copy(), sr.trials.copy()
    a = curve_test(sr, "~ C(g) + x", "C(g)", groups="s", n_perm=50, seed=7)
    b = curve_test(sr, "~ C(g) + x", "C(g)", groups="s", n_perm=50, seed=7)
    np.testing.assert_array_equal(a.null_max, b.null_max)
    np.testing.assert_array_equal(sr.tangent, before[0])
    pd.testing.assert_frame_equal(sr.trials, before[1])


def test_posthoc_pairs():
    sr = _data()
    ph = curve_posthoc(sr, "~ C(g) + x", "C(g)", n_perm=50, seed=0)
    assert list(ph.pairs.columns[:2]) == ["level_a", "level_b"]
    assert len(ph.pairs) == 3
    # each pair's statistic: two-level Hotelling on the pair's contrast of the full model
    import patsy
    X = patsy.dmatrix("~ C(g) + x", sr.trials, return_type="dataframe").to_numpy()
    XtXi = np.linalg.inv(X.T @ X)
    k = 3
    y = sr.tangent[:, k]
    B = XtXi @ X.T @ y
    r = y - X @ B
    S = r.T @ r / (len(y) - X.shape[1])
    levels = ["a", "b", "c"]
    for i, row in enumerate(ph.pairs.itertuples()):
        c = np.zeros(X.shape[1])
        ia, ib = levels.index(row.level_a), levels.index(row.level_b)
        if ib:
            c[ib] += 1
        if ia:
            c[ia] -= 1
        d = c @ B
        want = d @ np.linalg.solve(S, d) / (c @ XtXi @ c)
        assert ph.statistic[i, k] == pytest.approx(want, rel=1e-10)
    assert (ph.pairs["pvalue"] >= 1 / 51).all()


def test_plot_runs():
    pytest.importorskip("matplotlib")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = curvetest._example_test()
    fig = res.plot()
    assert len(fig.axes) == 2
    plt.close(fig)
    fig = curvetest._example_posthoc().plot()
    assert len(fig.axes) == 2
    plt.close(fig)
    fig = _fit().contrast_curve({"C(g)": ["c", "b"]}).plot()
    assert len(fig.axes) == 3
    plt.close(fig)


# ------------------------------------------------------------ contrast curves
def _fit(degree=3, seed=0, n=45):
    from orientreg.model import BezierRegression

    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, 21)
    Z = rng.normal(scale=0.1, size=(n, 21, 3)) * np.sin(np.pi * t)[None, :, None]
    trials = pd.DataFrame({"g": np.tile(["a", "b", "c"], n // 3), "x": rng.normal(size=n)})
    Z[trials.g.to_numpy() == "b", :, 2] += 0.1 * np.sin(np.pi * t) ** 2
    sr = SlerpResiduals(Z, t=t, trials=trials)
    return BezierRegression.from_formula("~ C(g) + x", sr, degree=degree).fit()


def test_statsmodels_cov_params_is_kronecker():
    res = _fit()
    X = res.model.exog.to_numpy()
    want = np.kron(res.cov_resid.to_numpy(), np.linalg.inv(X.T @ X))
    np.testing.assert_allclose(res.cov_params().to_numpy(), want, rtol=1e-10, atol=1e-16)


@pytest.mark.parametrize("degree", [2, 3])
def test_contrast_curve_pointwise_wald_equals_loop(degree):
    from scipy import stats

    res = _fit(degree)
    cc = res.contrast_curve({"C(g)": ["c", "b"]}, band="scheffe")
    names = res.model.exog_names
    l = np.zeros(len(names))
    l[names.index("C(g)[T.b]")] = 1.0
    l[names.index("C(g)[T.c]")] = -1.0
    V = res.cov_params()
    P = res.params.to_numpy()
    k = res.model.n_control
    df = res.df_resid
    assert cc.df_scheffe == 3 * k
    for i, t in enumerate(cc.t):
        Bt = res.model.basis_matrix([t])[0]
        # the effect at t, coordinate j: sum_m B_m(t) l' params[:, (m, j)]; its
        # gradient in the stacked (response, term) coefficients, built by a loop
        G = np.zeros((3, V.shape[0]))
        for j in range(3):
            for m in range(k):
                y = res.model.endog_names.index(f"P{m + 1}_{'xyz'[j]}")
                for e in range(len(names)):
                    G[j, y * len(names) + e] = Bt[m] * l[e]
        theta = P.T.reshape(-1)  # response major
        eff = G @ theta
        np.testing.assert_allclose(cc.effect[i, 0], eff, rtol=1e-10, atol=1e-14)
        C = G @ V.to_numpy() @ G.T
        if np.trace(C) < 1e-20:
            assert cc.statistic[i] == 0 and cc.pvalue[i] == 1
            continue
        w = eff @ np.linalg.solve(C, eff)
        assert cc.statistic[i] == pytest.approx(w, rel=1e-10)
        f = (df - 2) / (3 * df) * w
        assert cc.pvalue[i] == pytest.approx(stats.f.sf(f, 3, df - 2), rel=1e-8)
        se = np.sqrt(np.diag(C))
        np.testing.assert_allclose(cc.pointwise_upper[i, 0] - eff, stats.t.ppf(0.975, df) * se,
                                   rtol=1e-10)
        p = 3 * k
        crit = p * df / (df - p + 1) * stats.f.ppf(0.95, p, df - p + 1)
        np.testing.assert_allclose(cc.simultaneous_upper[i, 0] - eff, np.sqrt(crit) * se,
                                   rtol=1e-10)
    ex = ((cc.simultaneous_lower > 0) | (cc.simultaneous_upper < 0)).any(axis=(1, 2))
    np.testing.assert_array_equal(cc.excludes_zero, ex)


def test_contrast_curve_matrix_and_bad_input():
    res = _fit()
    L = np.zeros((1, 4))
    L[0, 3] = 1.0
    cc = res.contrast_curve(L, band="scheffe")
    assert cc.names == ["1*x"]
    two = res.contrast_curve({"C(g)": ["a", "b", "c"]}, band="scheffe")
    assert two.effect.shape == (21, 2, 3) and "Monte Carlo" in two.simultaneous_reference
    with pytest.raises(ValueError, match="not a term of the model"):
        res.contrast_curve({"C(h)": ["a", "b"]})
    with pytest.raises(ValueError, match="level 'z' of 'g' is not in the data"):
        res.contrast_curve({"C(g)": ["a", "z"]})
    with pytest.raises(ValueError, match="contrast must have 4 columns"):
        res.contrast_curve(np.ones((1, 3)))
    txt = cc.summary().as_text()
    assert "Scheffe" in txt and "Hotelling T2(6, 41), exact" in txt
    assert cc.frame().shape == (21 * 3, 8)


def test_max_t_band_between_pointwise_and_scheffe():
    res = _fit()
    sch = res.contrast_curve({"C(g)": ["a", "b"]}, band="scheffe")
    mt = res.contrast_curve({"C(g)": ["a", "b"]}, band="max-t")
    np.testing.assert_allclose(mt.effect, sch.effect, rtol=0, atol=0)
    w_pt = (sch.pointwise_upper - sch.effect)[1:-1]
    w_mt = (mt.simultaneous_upper - mt.effect)[1:-1]
    w_sc = (sch.simultaneous_upper - sch.effect)[1:-1]
    assert (w_pt < w_mt).all() and (w_mt < w_sc).all()
    assert "max-t" in mt.simultaneous_reference
    with pytest.raises(ValueError, match="band must be"):
        res.contrast_curve({"C(g)": ["a", "b"]}, band="bonferroni")


def test_contrast_curve_plugs_in_other_results_with_asymptotic_references():
    """A mixed model's results need only model, params and cov_params()."""
    from types import SimpleNamespace

    from scipy import stats

    from orientreg.curvetest import results_contrast_curve

    res = _fit()
    duck = SimpleNamespace(model=res.model, params=res.params, cov_params=res.cov_params,
                           contrast_variation="person and trial (mixed model)")
    cc = results_contrast_curve(duck, {"C(g)": ["a", "c"]}, band="scheffe")
    ols = res.contrast_curve({"C(g)": ["a", "c"]}, band="scheffe")
    np.testing.assert_allclose(cc.statistic, ols.statistic, rtol=1e-12)
    live = cc.statistic > 0
    np.testing.assert_allclose(cc.pvalue[live], stats.chi2.sf(cc.statistic[live], 3), rtol=1e-10)
    assert cc.critical == pytest.approx(stats.chi2.ppf(0.95, 6))
    se = (ols.pointwise_upper - ols.effect) / stats.t.ppf(0.975, res.df_resid)
    np.testing.assert_allclose(cc.pointwise_upper - cc.effect, stats.norm.ppf(0.975) * se,
                               rtol=1e-10, atol=1e-15)
    assert "mixed model" in cc.summary().as_text()


@pytest.mark.parametrize("term,groups", [("C(two)", None), ("C(sex)", "s"), ("C(two)", "s")])
def test_posthoc_of_two_levels_is_the_curve_test(term, groups):
    sr = _data()
    formula = f"~ {term} + x"
    a = curve_test(sr, formula, term, groups=groups, n_perm=40, seed=4)
    b = curve_posthoc(sr, formula, term, groups=groups, n_perm=40, seed=4)
    np.testing.assert_allclose(b.statistic[0], a.statistic, rtol=1e-10)
    np.testing.assert_allclose(b.null_max, a.null_max, rtol=1e-10)
    assert b.pairs.pvalue.iloc[0] == pytest.approx(a.pvalue)
    np.testing.assert_allclose(np.abs(b.effect[0]), np.abs(a.effect[:, 0]), rtol=1e-10, atol=1e-15)


def _split(n_subj=8, reps=2, seed=5, cell_sd=1.0):
    """People x 4 tasks (a function of a two-level factor) x replicates."""
    rng = np.random.default_rng(seed)
    m = 9
    subj = np.repeat(np.arange(n_subj), 4 * reps)
    task = np.tile(np.repeat(np.arange(4), reps), n_subj)
    Z = rng.normal(size=(len(subj), m, 3)) + cell_sd * rng.normal(size=(n_subj * 4, m, 3))[subj * 4 + task]
    Z[:, 0] = Z[:, -1] = 0.0
    trials = pd.DataFrame({"s": [f"S{i}" for i in subj], "task": [f"T{j}" for j in task],
                           "f": np.where(task < 2, "a", "b"), "rep": np.tile(np.arange(reps), len(subj) // reps)})
    return SlerpResiduals(Z, trials=trials)


def test_split_plot_levels_and_summary():
    sr = _split()
    # cells from the term's levels within people (s x f), or given (s:task)
    a = curve_test(sr, "~ C(f)", "C(f)", groups="s", n_perm=50, seed=0)
    b = curve_test(sr, "~ C(f)", "C(f)", groups=["s", "s:task"], n_perm=50, seed=0)
    assert (a.level, a.n_units, b.level, b.n_units) == ("cell", 16, "cell", 32)
    txt = a.summary().as_text()
    assert "s x f (found from the term's levels within each s)" in txt
    assert "cell means within s" in txt and "Cells (units)" in txt
    assert "s:task (given)" in b.summary().as_text()
    # the cell-mean statistic: the two-sample Hotelling T2 of the cell means
    cm = sr.trials.assign(k=np.arange(sr.n_trials)).groupby(["s", "f"]).k.apply(list)
    Y = np.array([sr.tangent[i].mean(axis=0) for i in cm])
    g = np.array([f == "b" for _, f in cm.index])
    for k in range(1, sr.n_points - 1):
        assert a.statistic[k] == pytest.approx(_hotelling_two_sample(Y[:, k], g), rel=1e-10)
    # a term varying within the given cells: trials permuted within cells
    c = curve_test(sr, "~ C(rep)", "C(rep)", groups=["s", "s:task"], n_perm=50, seed=0)
    assert (c.level, c.n_units) == ("within", sr.n_trials)
    assert "trials within s:task" in c.summary().as_text()
    # one trial per cell: trials within people, as before
    one = SlerpResiduals(sr.tangent[::2], trials=sr.trials.iloc[::2].reset_index(drop=True))
    assert curve_test(one, "~ C(f)", "C(f)", groups=["s", "s:task"], n_perm=50, seed=0).level == "within"
    # a person seen at one level of f only (missing data) stays a within-person design
    part = ~((sr.trials["s"] == "S0") & (sr.trials["f"] == "b")).to_numpy()
    miss = SlerpResiduals(sr.tangent[part], trials=sr.trials[part].reset_index(drop=True))
    assert curve_test(miss, "~ C(f)", "C(f)", groups="s", n_perm=50, seed=0).n_units == 15
    ph = curve_posthoc(sr, "~ C(f)", "C(f)", groups=["s", "s:task"], n_perm=50, seed=0)
    np.testing.assert_allclose(ph.statistic[0], b.statistic, rtol=1e-10)


def test_split_plot_bad_groups():
    sr = _split()
    with pytest.raises(ValueError, match="'task' is not nested in 's'"):
        curve_test(sr, "~ C(f)", "C(f)", groups=["s", "task"], n_perm=50)
    with pytest.raises(ValueError, match="nested list of two grouping terms"):
        curve_test(sr, "~ C(f)", "C(f)", groups=["s", "s:task", "rep"], n_perm=50)
    with pytest.raises(ValueError, match="names column\\(s\\) \\['nope'\\]"):
        curve_test(sr, "~ C(f)", "C(f)", groups=["s", "s:nope"], n_perm=50)
    # two people with two cells each: 4 permutations
    few = SlerpResiduals(sr.tangent[:16], trials=sr.trials.iloc[:16])
    with pytest.raises(ValueError, match="fewer than 20 permutations within 's'"):
        curve_test(few, "~ C(f)", "C(f)", groups="s", n_perm=50)
    # a balanced replicate factor in the formula is constant over the cell means: dropped
    a = curve_test(sr, "~ C(rep) + C(f)", "C(f)", groups=["s", "s:task"], n_perm=50, seed=1)
    b = curve_test(sr, "~ C(f)", "C(f)", groups=["s", "s:task"], n_perm=50, seed=1)
    np.testing.assert_allclose(a.statistic, b.statistic, rtol=1e-10)
    assert a.df_resid == b.df_resid == 30


def test_contrast_curves_keep_their_old_imports():
    """The contrast half moved to orientreg.contrast; curvetest re-exports it."""
    from orientreg import contrast

    for name in ("contrast_curve", "results_contrast_curve", "ContrastCurve"):
        assert getattr(curvetest, name) is getattr(contrast, name)
