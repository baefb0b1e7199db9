"""Person-level Wald tests of the mixed model at the boundary (issue 24, item 3).

Grasp-like studies (person, person x task and replicate covariances of the
grasp study's size, ``bench_mixed.grasp_covs``) with few people (8 and 12),
6 tasks x 2 replicates, a person-level covariate ``height``.  Null: no height
effect; the share of studies with ``height`` rejected at 5% by

- ``wald_test_terms()`` (default ``boundary="person means"``: the Hotelling
  regression of person means when the person covariance is on the boundary),
- ``wald_test_terms(boundary="truncated")`` (the GLS test with the truncated
  person covariance, the earlier behaviour),
- the exact test: Hotelling's T2 of the person means regressed on height
  (written out here), exact in the balanced Gaussian design;

with the share of fits on the boundary.  Designs: balanced Gaussian,
unbalanced (a quarter of the cells keep one replicate), and t(4) person
effects.  ``--power E`` adds a height effect of E rad per m in the balanced
Gaussian case.  ``--columns``: the null rate of a person-level factor of 5
levels (4 columns, 20 people) with McKeon's F (the default for several rows)
and with the Hotelling-type F used before.

Run from the repository root::

    PYTHONPATH=. python benchmarks/bench_mixed_boundary.py --n 400
    PYTHONPATH=. python benchmarks/bench_mixed_boundary.py --n 200 --power 1.0
    PYTHONPATH=. python benchmarks/bench_mixed_boundary.py --n 400 --columns
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from scipy import stats  # noqa: E402

import orientreg as orr  # noqa: E402

from bench_mixed import grasp_covs, simulate_study  # noqa: E402

FORMULA = "~ C(task) + height"


def study(rng, n_subj, covs, n_task=6, n_rep=2, **kw):
    """A study and its control points (:func:`bench_mixed.simulate_study`)."""
    return simulate_study(n_subj, n_task, n_rep, rng, covs, return_control_points=True, **kw)


def exact_pvalue(sr, Y):
    """Hotelling T2 of height in the regression of the person means (written out)."""
    tr = sr.trials
    g = tr.groupby("subject")
    Yb = pd.DataFrame(Y).groupby(tr["subject"].to_numpy()).mean().to_numpy()
    X = np.c_[np.ones(len(Yb)), g["height"].first().to_numpy()]
    n, k = X.shape
    B, *_ = np.linalg.lstsq(X, Yb, rcond=None)
    R = Yb - X @ B
    p = Yb.shape[1]
    S = R.T @ R / (n - k)
    c = np.linalg.inv(X.T @ X)[1, 1]
    T2 = B[1] @ np.linalg.solve(S, B[1]) / c
    nu = n - k
    return float(stats.f.sf(T2 * (nu - p + 1) / (p * nu), p, nu - p + 1))


def run(n_sets, seed, sizes=(8, 12), effect=0.0, designs=None):
    rng = np.random.default_rng(seed)
    covs = grasp_covs(rng)
    designs = designs or [("balanced Gaussian", {}), ("unbalanced", {"single": 0.25}),
                          ("t(4) person effects", {"tails": 4})]
    se = np.sqrt(0.05 * 0.95 / n_sets)
    what = "null rate" if effect == 0 else f"power (height effect {effect} rad per m)"
    print(f"{what} of height at 5%, {n_sets} studies per row, 6 tasks x 2 replicates "
          f"(Monte-Carlo SE {100 * se:.1f}% at 5%)", flush=True)
    out = {}
    for n_subj in sizes:
        for label, kw in designs:
            rej = np.zeros(3)
            n_bnd = 0
            for _ in range(n_sets):
                sr, Y = study(rng, n_subj, covs, effect=effect, **kw)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    res = orr.MixedBezierRegression.from_formula(
                        FORMULA, sr, groups=["subject", "subject:task"]).fit()
                n_bnd += res.boundary["subject"]
                a = res.wald_test_terms().table.loc["height", "pvalue"]
                b = res.wald_test_terms(boundary="truncated").table.loc["height", "pvalue"]
                rej += np.array([a, b, exact_pvalue(sr, Y)]) < 0.05
            r = rej / n_sets
            out[(n_subj, label)] = r
            print(f"  {n_subj:2d} people, {label:20}: person means {100 * r[0]:5.1f}%  "
                  f"truncated {100 * r[1]:5.1f}%  exact T2 {100 * r[2]:5.1f}%  "
                  f"(boundary in {100 * n_bnd / n_sets:.0f}% of fits)", flush=True)
    return out


def run_columns(n_sets, seed, n_subj=20, levels=5):
    """Null rate of a person-level factor of ``levels`` levels (``levels - 1`` columns):
    McKeon's F (the default) against the Hotelling-type F on ``(q, nu - p + 1)``."""
    rng = np.random.default_rng(seed)
    covs = grasp_covs(rng)
    rej = np.zeros(2)
    for _ in range(n_sets):
        sr, _ = study(rng, n_subj, covs)
        grp = rng.permutation(np.arange(n_subj) % levels)
        tr = sr.trials.assign(grp=grp[sr.trials["subject"].to_numpy()])
        sr = orr.SlerpResiduals(sr.tangent, t=sr.t, trials=tr)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = orr.MixedBezierRegression.from_formula(
                "~ C(task) + C(grp)", sr, groups=["subject", "subject:task"]).fit()
        row = res.wald_test_terms().table.loc["C(grp)"]
        q, p = int(row["df_constraint"]), 3
        nu = n_subj - levels
        F = row["wald"] * (nu - p + 1) / (q * nu)
        rej += np.array([row["pvalue"], stats.f.sf(F, q, nu - p + 1)]) < 0.05
    r = rej / n_sets
    print(f"person-level factor, {levels} levels ({levels - 1} columns), {n_subj} people, "
          f"{n_sets} studies: McKeon F {100 * r[0]:5.1f}%   Hotelling-type F {100 * r[1]:5.1f}%",
          flush=True)
    return r


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=400)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--power", type=float, default=0.0, help="height effect for a power run")
    ap.add_argument("--columns", action="store_true",
                    help="only: null rate of a 5-level person-level factor, McKeon against Hotelling F")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    if a.columns:
        run_columns(a.n, a.seed + 2)
    elif a.power:
        run(a.n, a.seed + 1, effect=a.power, designs=[("balanced Gaussian", {})])
    else:
        run(a.n, a.seed)
    print(f"  ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
