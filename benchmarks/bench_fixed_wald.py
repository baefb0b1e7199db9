"""Size of the fixed-effects Wald F forms of ``BezierRegression.wald_test_terms`` (issue 24).

Degree-2 curves (one control point, ``p = 3`` coordinates, exact Bezier
curves on 11 points as ``bench_clustered.py``), a null factor ``g`` with
``L`` levels (``q = L - 1`` columns, ``J = 3 q`` constraints); the share of
studies in which it is rejected at 5%.

(a) Independent trials (``--iid``): ``N`` trials, ``g`` balanced over them,
    control points ``N(mu, Sigma_e)``.  Forms: ``F = W / J`` on
    ``(J, N - k)`` (statsmodels' ``wald_test``, the package's form before
    issue 24); the same ``W`` with the Hotelling / McKeon F
    (``orientreg.results.wald_f`` with ``nu = N - k``: Hotelling's T2 for
    one column, exact here; McKeon's approximation for several; the
    package's ``wald_test_terms()`` since); and ``mv_test`` (Wilks, exact
    for one column, Rao's F otherwise).
(b) People (default): ``G`` people x 6 trials, person effects (covariance
    ``Sigma_1``) and trial noise (``Sigma_e``, equal sizes), ``g`` a
    person-level factor (people balanced over its levels).  Forms:
    ``cov_type="cluster"`` by person with ``F = W / J`` on ``(J, G - 1)``
    (the package's and statsmodels' form); the same ``W`` with the
    Hotelling / McKeon F on ``nu = G - 1``; ``cov_type="cluster-cr2"`` (HTZ);
    and the exact test, the MANOVA of the person means (statsmodels
    ``MultivariateLS``, Wilks).

Run from the repository root::

    PYTHONPATH=. python benchmarks/bench_fixed_wald.py --n 400
    PYTHONPATH=. python benchmarks/bench_fixed_wald.py --n 400 --iid
"""

import argparse
import time
import warnings

import numpy as np
import pandas as pd
from scipy import stats
from statsmodels.multivariate.multivariate_ols import MultivariateLS

import orientreg as orr
from orientreg.results import wald_f

GRID = np.linspace(0.0, 1.0, 11)
B1 = 2.0 * GRID * (1.0 - GRID)
SE = np.array([[1.0, 0.3, 0.0], [0.3, 1.0, 0.2], [0.0, 0.2, 0.8]]) * 1e-2
SU = np.array([[1.0, 0.2, 0.1], [0.2, 1.2, 0.0], [0.1, 0.0, 0.9]]) * 1e-2


def _residuals(P, trials):
    return orr.SlerpResiduals(B1[None, :, None] * P[:, None, :], t=GRID, trials=trials)


def iid_pvalues(rng, n, levels):
    g = np.arange(n) % levels
    P = np.array([0.05, 0.4, 0.1]) + rng.multivariate_normal(np.zeros(3), SE, n)
    res = orr.BezierRegression.from_formula("~ C(g)", _residuals(P, pd.DataFrame({"g": g})), degree=2).fit()
    W, J = _wald(res, "C(g)")
    nu = res.df_resid
    wilks = res.mv_test()["C(g)"]["stat"].loc["Wilks' lambda", "Pr > F"]
    return [stats.f.sf(W / J, J, nu), wald_f(W, J // 3, 3, nu)[2], wilks]


def _wald(res, prefix):
    """Wald statistic ``W`` and ``J`` of the columns starting with ``prefix``, over all coordinates."""
    names = res.model.exog_names
    cols = [i for i, n in enumerate(names) if n.startswith(prefix)]
    sel = [r * len(names) + i for r in range(3) for i in cols]
    theta = res.params.to_numpy()[cols].T.ravel()
    return float(theta @ np.linalg.solve(res.cov_params().to_numpy()[np.ix_(sel, sel)], theta)), len(sel)


def people_pvalues(rng, n_people, levels, per_person=6):
    s = np.repeat(np.arange(n_people), per_person)
    grp = rng.permutation(np.arange(n_people) % levels)
    P = (np.array([0.05, 0.4, 0.1]) + rng.multivariate_normal(np.zeros(3), SU, n_people)[s]
         + rng.multivariate_normal(np.zeros(3), SE, len(s)))
    sr = _residuals(P, pd.DataFrame({"subject": s, "g": grp[s]}))
    fit = orr.BezierRegression.from_formula("~ C(g)", sr, degree=2).fit
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # rank-deficient cluster covariances with few people
        row = fit(cov_type="cluster", cov_kwds={"groups": "subject"}).wald_test_terms().table.loc["C(g)"]
        htz = fit(cov_type="cluster-cr2", cov_kwds={"groups": "subject"}).wald_test_terms().table
    J = int(row["df_constraint"])
    W = row["statistic"] * J  # robust covariance: the statistic is W / J
    means = pd.DataFrame(P).groupby(s).mean()
    X = pd.get_dummies(pd.Series(grp, name="g").astype(str), drop_first=True, dtype=float)
    X.insert(0, "Intercept", 1.0)
    L = np.c_[np.zeros((levels - 1, 1)), np.eye(levels - 1)]
    exact = MultivariateLS(means.to_numpy(), X.to_numpy()).fit().mv_test([["g", L, None]])
    return [row["pvalue"], wald_f(W, levels - 1, 3, n_people - 1)[2], htz.loc["C(g)", "pvalue"],
            exact["g"]["stat"].loc["Wilks' lambda", "Pr > F"]]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=400, help="simulated studies per row")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--iid", action="store_true", help="(a) independent trials instead of people")
    ap.add_argument("--sizes", type=int, nargs="+", default=None,
                    help="numbers of trials (--iid; default 12 24 60) or of people (default 12 20 30)")
    ap.add_argument("--levels", type=int, nargs="+", default=[2, 3, 5])
    a = ap.parse_args(argv)
    rng = np.random.default_rng(a.seed)
    se = 100 * np.sqrt(0.05 * 0.95 / a.n)
    if a.iid:
        sizes, names = a.sizes or [12, 24, 60], ["W/J on (J, N-k)", "Hotelling/McKeon", "mv_test Wilks"]
        what = "trials"
    else:
        sizes = a.sizes or [12, 20, 30]
        names = ["cluster W/J on (J, G-1)", "cluster Hotelling/McKeon", "cluster-cr2 HTZ", "person means (exact)"]
        what = "people x 6 trials"
    print(f"null rate at 5% of a null factor, {a.n} studies per row (MC SE {se:.1f}% at 5%), "
          f"seed {a.seed}", flush=True)
    out = {}
    for size in sizes:
        for levels in a.levels:
            t0 = time.process_time()
            p = np.array([iid_pvalues(rng, size, levels) if a.iid else people_pvalues(rng, size, levels)
                          for _ in range(a.n)])
            r = np.nanmean(p < 0.05, axis=0)
            out[(size, levels)] = r
            cells = "  ".join(f"{n} {100 * v:5.1f}%" for n, v in zip(names, r))
            print(f"  {size:3d} {what}, {levels} levels (J = {3 * (levels - 1):2d}): {cells}  "
                  f"({time.process_time() - t0:.0f} s CPU)", flush=True)
    return out


if __name__ == "__main__":
    main()
