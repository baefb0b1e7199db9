"""Null rejection rate of a person-level covariate, by test (issue 15).

Simulates grasp-like studies with person effects and asks how often a
subject-level covariate that is pure noise (a random "height" per person) is
declared significant at 5%.  Each study: 20 subjects x 35 tasks x 2
replicates (1400 trials), degree 2 (one control point P1 in R^3), with

    P1 = task mean + subject effect + subject x task effect + replicate noise,

standard deviations by coordinate (x, y, z) as measured on the grasp study
(issue 15): subject 0.09, 0.11, 0.13; subject x task 0.17, 0.18, 0.20;
replicate 0.13, 0.15, 0.18 (each level with a random correlation between the
coordinates).  The tangent curves are exact Bezier curves of P1 on 11 points,
so the control points the model fits are the simulated ones.

Tests of ``height`` in ``~ C(task) + height``:

* ``mv_test``: today's MANOVA (Wilks; trials independent);
* cluster Wald (subject): ``fit(cov_type="cluster", cov_kwds={"groups":
  "subject"}).wald_test_terms()``, F(3, G - 1) as statsmodels;
* cluster Wald (subject, task): two-way clustering, F(3, min(G) - 1);
* cluster-crv3 Wald (subject): the jackknife covariance
  (``cov_type="cluster-crv3"``), F(3, G - 1);
* cluster-cr2 HTZ (subject): the bias-reduced CR2 covariance with the
  approximate Hotelling T^2 test of Pustejovsky and Tipton (2018)
  (``cov_type="cluster-cr2"``, issue 24);
* cluster Wald, Hotelling reference: the one-way Wald statistic ``W`` referred
  to Hotelling's T^2, ``F = (G - J) / ((G - 1) J) W`` on ``(J, G - J)`` df (a
  small-sample alternative, computed here, not offered by the package);
* subject means: MANOVA of the 20 subject-mean control points on height
  (statsmodels ``MultivariateLS``, 20 observations), the exact test here.

Run from the repository root::

    python benchmarks/bench_clustered.py            # 500 studies
    python benchmarks/bench_clustered.py --n 50     # a quick run
    python benchmarks/bench_clustered.py --n 400 --people 8 12 20 30   # by number of people

Prints the rejection rate of each test with its Monte Carlo standard error.
"""

import argparse
import os
import sys
import time
import warnings

import numpy as np
import pandas as pd
from scipy import stats
from statsmodels.multivariate.multivariate_ols import MultivariateLS

sys.path.insert(0, os.environ.get("ORIENTREG_ROOT", os.path.join(os.path.dirname(__file__), "..")))

from orientreg.model import BezierRegression  # noqa: E402
from orientreg.residuals import SlerpResiduals  # noqa: E402

N_SUBJECTS, N_TASKS, N_REPS = 20, 35, 2
SD = {
    "subject": np.array([0.09, 0.11, 0.13]),
    "cell": np.array([0.17, 0.18, 0.20]),
    "replicate": np.array([0.13, 0.15, 0.18]),
}
GRID = np.linspace(0.0, 1.0, 11)
B1 = 2.0 * GRID * (1.0 - GRID)  # the interior Bernstein polynomial of degree 2


def _cov(sd, rng):
    """A covariance with the given sds and a random correlation (|r| about 0.3)."""
    A = rng.normal(size=(3, 3)) * 0.35 + np.eye(3)
    C = A @ A.T
    d = np.sqrt(np.diag(C))
    return (C / np.outer(d, d)) * np.outer(sd, sd)


def simulate(rng, n_subjects=N_SUBJECTS):
    """One study: SlerpResiduals of 1400 trials with subject, task and height."""
    N_SUBJECTS = n_subjects
    s, j, r = np.meshgrid(np.arange(N_SUBJECTS), np.arange(N_TASKS), np.arange(N_REPS),
                          indexing="ij")
    s, j = s.ravel(), j.ravel()
    n = s.size
    task_mean = rng.normal(0.0, 0.2, (N_TASKS, 3)) + np.array([0.05, 0.45, 0.12])
    L = {k: np.linalg.cholesky(_cov(v, rng)) for k, v in SD.items()}
    subj = rng.standard_normal((N_SUBJECTS, 3)) @ L["subject"].T
    cell = rng.standard_normal((N_SUBJECTS, N_TASKS, 3)) @ L["cell"].T
    rep = rng.standard_normal((n, 3)) @ L["replicate"].T
    P1 = task_mean[j] + subj[s] + cell[s, j] + rep
    height = rng.normal(1.72, 0.09, N_SUBJECTS)  # pure noise: no effect on P1
    trials = pd.DataFrame({
        "subject": np.char.add("S", s.astype(str)),
        "task": np.char.add("T", j.astype(str)),
        "height": height[s],
    })
    Z = B1[None, :, None] * P1[:, None, :]
    return SlerpResiduals(Z, trials=trials), P1, height


def pvalues(rng, n_subjects=N_SUBJECTS):
    N_SUBJECTS = n_subjects
    sr, P1, height = simulate(rng, n_subjects)
    mod = BezierRegression.from_formula("~ C(task) + height", sr, degree=2)
    out = {}
    res = mod.fit()
    mv = res.mv_test()
    out["mv_test (trials independent)"] = mv["height"]["stat"].loc["Wilks' lambda", "Pr > F"]
    with warnings.catch_warnings():
        # C(task) has 102 constraints and a rank <= 19 cluster covariance
        warnings.simplefilter("ignore")
        one = res.get_robustcov_results("cluster", groups="subject")
        row = one.wald_test_terms().table.loc["height"]
        two = res.get_robustcov_results("cluster", groups=["subject", "task"])
        row2 = two.wald_test_terms().table.loc["height"]
        jack = res.get_robustcov_results("cluster-crv3", groups="subject")
        row3 = jack.wald_test_terms().table.loc["height"]
        cr2 = res.get_robustcov_results("cluster-cr2", groups="subject")
        row4 = cr2.wald_test_terms().table.loc["height"]
    out["cluster Wald, subject, F(3, G-1)"] = row["pvalue"]
    out["cluster Wald, subject x task two-way"] = row2["pvalue"]
    out["cluster-crv3 Wald, subject, F(3, G-1)"] = row3["pvalue"]
    out["cluster-cr2 HTZ, subject"] = row4["pvalue"]
    G, J = N_SUBJECTS, int(row["df_constraint"])
    W = row["statistic"] * J
    out["cluster Wald, Hotelling T2 reference"] = stats.f.sf((G - J) / ((G - 1) * J) * W, J, G - J)
    means = pd.DataFrame(P1).groupby(sr.trials["subject"].to_numpy()).mean()
    h = pd.Series(height, index=[f"S{i}" for i in range(N_SUBJECTS)]).loc[means.index]
    X = pd.DataFrame({"Intercept": 1.0, "height": h.to_numpy()}, index=means.index)
    ref = MultivariateLS(means, X).fit().mv_test([["height", np.array([[0.0, 1.0]]), None]])
    out[f"subject means ({N_SUBJECTS} obs)"] = ref["height"]["stat"].loc["Wilks' lambda", "Pr > F"]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=500, help="simulated studies (default 500)")
    ap.add_argument("--seed", type=int, default=15)
    ap.add_argument("--alpha", type=float, default=0.05)
    ap.add_argument("--people", type=int, nargs="+", default=[N_SUBJECTS],
                    help="numbers of subjects (one table each)")
    args = ap.parse_args(argv)
    for n_subj in args.people:
        rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(args.seed).spawn(args.n)]
        t0 = time.perf_counter()
        rows = [pvalues(rng, n_subj) for rng in rngs]
        secs = time.perf_counter() - t0
        p = pd.DataFrame(rows)
        rate = (p < args.alpha).mean()
        se = np.sqrt(rate * (1 - rate) / args.n)
        print(f"null subject-level covariate, {args.n} studies of {n_subj} subjects x "
              f"{N_TASKS} tasks x {N_REPS} replicates, reject at {args.alpha:g} "
              f"({secs:.0f} s, seed {args.seed}, shared machine)")
        width = max(map(len, p.columns))
        for name in p.columns:
            print(f"  {name:<{width}}  {100 * rate[name]:5.1f}%  (MC s.e. {100 * se[name]:.1f})",
                  flush=True)
    return rate


if __name__ == "__main__":
    main()
