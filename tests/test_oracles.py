"""Frozen outside oracles (``tests/results/``): R's nlme on the stacked mixed model, spm1d.

The values were produced by the scripts beside them (``make_mixed_data.py``
writes the data, ``nlme_oracle.R`` the nlme fits); the suite does not need R.
"""

import json
import pathlib
import warnings

import numpy as np
import pandas as pd
import pytest

from orientreg import bezier
from orientreg.mixed import MixedBezierRegression
from orientreg.residuals import SlerpResiduals

RESULTS = pathlib.Path(__file__).parent / "results"
FORMULA = "~ C(A, Sum) * C(B, Sum) + height"
# orientreg's design column -> nlme's name of the coordinate-specific coefficient
NLME_NAMES = {"Intercept": "", "C(A, Sum)[S.a1]": ":A1", "C(B, Sum)[S.b1]": ":B1",
              "C(B, Sum)[S.b2]": ":B2", "C(A, Sum)[S.a1]:C(B, Sum)[S.b1]": ":A1:B1",
              "C(A, Sum)[S.a1]:C(B, Sum)[S.b2]": ":A1:B2", "height": ":height"}
NLME_TERMS = {"Intercept": "coord", "C(A, Sum)": "coord:A", "C(B, Sum)": "coord:B",
              "C(A, Sum):C(B, Sum)": "coord:A:B", "height": "coord:height"}


def mixed_data():
    """The oracle study as exact degree-2 curves of its control points."""
    d = pd.read_csv(RESULTS / "mixed_data.csv")
    t = np.linspace(0.0, 1.0, 7)
    Y = d[["P1_x", "P1_y", "P1_z"]].to_numpy()
    Z = bezier.design_matrix(t, 2)[None, :, 0, None] * Y[:, None, :]
    return SlerpResiduals(Z, t=t, trials=d)


@pytest.fixture(scope="module")
def nlme():
    return json.loads((RESULTS / "nlme_oracle.json").read_text())


@pytest.fixture(scope="module")
def fits():
    mod = MixedBezierRegression.from_formula(FORMULA, mixed_data(), groups=["subject", "cell"])
    return {"REML": mod.fit(), "ML": mod.fit(reml=False)}


def _by_name(values, res):
    return np.array([[values[f"coord{c}{NLME_NAMES[n]}"] for c in res.params.columns]
                     for n in res.params.index])


@pytest.mark.parametrize("method", ["REML", "ML"])
def test_mixed_model_equals_nlme(nlme, fits, method):
    res, r = fits[method], nlme[method]
    # nlme stops with "false convergence" at the same optimum: the criteria agree to 1e-9
    assert res.llf == pytest.approx(r["loglik"], rel=1e-9)
    np.testing.assert_allclose(res.params.to_numpy(), _by_name(r["fixef"], res), rtol=0, atol=1e-7)
    np.testing.assert_allclose(res.bse.to_numpy(), _by_name(r["se"], res), rtol=2e-6)
    for mine, key in [(res.cov_re["subject"], "cov_subject"), (res.cov_re["cell"], "cov_cell"),
                      (res.cov_resid, "cov_resid")]:
        ref = np.array(r[key])
        np.testing.assert_allclose(mine.to_numpy(), ref, rtol=0, atol=5e-6 * np.abs(ref).max())


def test_marginal_wald_equals_nlme_anova(nlme, fits):
    """anova(fit, type = "marginal") with sum contrasts: each term given all others."""
    a = nlme["anova_marginal"]
    want = dict(zip(a["term"], np.array(a["F"]) * np.array(a["numDF"])))
    res = fits["REML"]
    # the person covariance is on the boundary here; nlme's anova is the GLS test
    # with the truncated estimate, wald_test_terms(boundary="truncated")
    assert res.boundary["subject"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # sum contrasts: no marginality warning
        tab = res.wald_test_terms(boundary="truncated").table
        assert (res.wald_test_terms().table.loc[["Intercept", "height"], "method"]
                == "person means (approximate)").all()
    for term, name in NLME_TERMS.items():
        assert tab.loc[term, "wald"] == pytest.approx(want[name], rel=1e-5)
        assert tab.loc[term, "df_constraint"] == dict(zip(a["term"], a["numDF"]))[name]


def test_type2_and_marginality_warning():
    from orientreg.results import MarginalityWarning

    sr = mixed_data()
    treat = MixedBezierRegression.from_formula("~ C(A) * C(B) + height", sr,
                                               groups=["subject", "cell"]).fit()
    with pytest.warns(MarginalityWarning, match=r"C\(A\) \(in C\(A\):C\(B\)\)"):
        t3 = treat.wald_test_terms().table
    with pytest.warns(MarginalityWarning):
        treat.wald_test_terms(typ=3)
    assert "wald_test_terms(typ=2)" in treat.summary().as_text()  # a note, not a warning
    summed = MixedBezierRegression.from_formula(FORMULA, sr, groups=["subject", "cell"]).fit()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a = treat.wald_test_terms(typ=2).table
        b = summed.wald_test_terms(typ=2).table
        s3 = summed.wald_test_terms(typ="III").table
    # Type II does not depend on the coding; the interaction is the same in every type
    assert list(a.index) == ["C(A)", "C(B)", "C(A):C(B)", "height"]
    np.testing.assert_allclose(a["wald"].to_numpy(), b["wald"].to_numpy(), rtol=1e-6)
    assert a.loc["C(A):C(B)", "wald"] == pytest.approx(t3.loc["C(A):C(B)", "wald"], rel=1e-6)
    assert b.loc["C(A, Sum):C(B, Sum)", "wald"] == pytest.approx(s3.loc["C(A, Sum):C(B, Sum)", "wald"], rel=1e-6)
    # treatment coding tests A at the reference level of B: a different hypothesis
    assert abs(t3.loc["C(A)", "wald"] - s3.loc["C(A, Sum)", "wald"]) > 1.0
    assert (a["level"].to_list() == ["cell", "cell", "cell", "subject"]
            and (a["df_constraint"].to_numpy() == [3, 6, 6, 3]).all())
    # no interaction: Type II is Type III
    add = MixedBezierRegression.from_formula("~ C(A) + C(B) + height", sr,
                                             groups=["subject", "cell"]).fit()
    np.testing.assert_allclose(add.wald_test_terms(typ=2).table["wald"].to_numpy(),
                               add.wald_test_terms().table["wald"].to_numpy()[1:], rtol=1e-10)


def test_cr2_and_htz_equal_clubsandwich():
    """vcovCR(type = "CR2") and Wald_test(test = "HTZ") on the stacked lm."""
    from orientreg.model import BezierRegression

    o = json.loads((RESULTS / "clubsandwich_oracle.json").read_text())
    res = BezierRegression.from_formula("~ C(A) + C(B) + height", mixed_data(), degree=2).fit(
        cov_type="cluster-cr2", cov_kwds={"groups": "subject"})
    k, p = len(res.model.exog_names), 3
    perm = np.array([a * k + j for j in range(k) for a in range(p)])  # R's (term, coord) order
    V = res.cov_params().to_numpy()[np.ix_(perm, perm)]
    ref = np.array(o["vcov_CR2"])
    np.testing.assert_allclose(V, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    tab = res.wald_test_terms().table
    for term, name in [("Intercept", "Intercept"), ("C(A)", "A"), ("C(B)", "B"), ("height", "height")]:
        t = o["tests"][name]
        i = t["test"].index("HTZ")
        assert tab.loc[term, "statistic"] == pytest.approx(t["Fstat"][i], rel=1e-9)
        assert tab.loc[term, "df_denom"] == pytest.approx(t["df_denom"][i], rel=1e-9)
        assert tab.loc[term, "pvalue"] == pytest.approx(t["p"][i], rel=1e-8)
        assert tab.loc[term, "df_constraint"] == t["df_num"][i]
    assert "HTZ" in res.summary().as_text()


# ------------------------------------------------------------------ spm1d
def test_curve_test_equals_spm1d_hotellings2():
    """spm1d 0.4.55's two-sample Hotelling T2 field (``results/spm1d_oracle.py``; spm1d is GPL
    and needs numpy < 2: run in a throwaway environment), and the permutation law of
    ``curve_test``: each permuted maximum is that of one of the 462 relabellings (enumerated
    here by a plain loop), drawn uniformly."""
    import itertools

    from scipy import stats

    from orientreg.curvetest import curve_test

    o = json.loads((RESULTS / "spm1d_oracle.json").read_text())
    d = pd.read_csv(RESULTS / "spm1d_data.csv")
    n, m = d["trial"].nunique(), d["point"].nunique()
    Z = d[["x", "y", "z"]].to_numpy().reshape(n, m, 3)
    sr = SlerpResiduals(Z, t=np.array(o["t"]), trials=pd.DataFrame({"g": d.groupby("trial")["g"].first()}))
    np.testing.assert_allclose(sr.to_spm1d(by="g", drop_ends=True)["a"], Z[:6, 1:-1])
    res = curve_test(sr, "~ C(g)", "C(g)", n_perm=2000, seed=0)
    z = np.array(o["z"])
    np.testing.assert_allclose(res.statistic[1:-1], z, rtol=1e-10, atol=1e-10 * z.max())

    def t2_max(in_a):
        A, B = Z[in_a, 1:-1], Z[~in_a, 1:-1]
        dm = A.mean(axis=0) - B.mean(axis=0)
        S = sum(np.einsum("nka,nkb->kab", X - X.mean(axis=0), X - X.mean(axis=0)) for X in (A, B))
        S = S / (n - 2)
        na = in_a.sum()
        return (na * (n - na) / n * np.einsum("ka,ka->k", dm, np.linalg.solve(S, dm[..., None])[..., 0])).max()

    atoms = []
    for idx in itertools.combinations(range(n), 6):
        in_a = np.zeros(n, dtype=bool)
        in_a[list(idx)] = True
        atoms.append(t2_max(in_a))
    atoms = np.sort(atoms)
    assert len(atoms) == o["n_perm_unique"] == 462
    near = atoms[np.abs(atoms[None] - res.null_max[:, None]).argmin(axis=1)]
    np.testing.assert_allclose(res.null_max, near, rtol=1e-9)
    cdf = lambda x: np.searchsorted(atoms, x * (1 + 1e-9), side="right") / len(atoms)  # noqa: E731
    assert stats.kstest(res.null_max, cdf).pvalue > 1e-3
