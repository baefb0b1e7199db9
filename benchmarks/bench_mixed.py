"""Benchmarks of the mixed model (orientreg.mixed.MixedBezierRegression).

(a) Null rate: simulated grasp-like studies (20 people x 12 tasks x 3
    replicates, control points with person, person-by-task and replicate
    variation of the grasp study's size and a null person-level covariate
    "height").  The share of studies in which height is rejected at 5% by
    ``MixedBezierRegression(...).fit().wald_test_terms()`` and by the
    fixed-effects ``BezierRegression(...).fit().mv_test()`` (Wilks).
(b) Fit times: the 1088-trial grasp study at degree 2, 3, 4, and a synthetic
    study of 100k trials (2000 people x 35 tasks), beside statsmodels
    ``MixedLM`` fitted per coordinate (same random structure).

Usage::

    python benchmarks/bench_mixed.py            # 500 studies, all timings
    python benchmarks/bench_mixed.py --n 50     # a quick check
    python benchmarks/bench_mixed.py --skip-null --no-large-mixedlm

BLAS runs single-threaded (set before numpy is imported): the machine these
figures come from is shared, and threads only add contention at these sizes.
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

import orientreg as orr  # noqa: E402
from orientreg import bezier  # noqa: E402

GRID = np.linspace(0.0, 1.0, 15)


def _cov(rng, sd, rho=0.4):
    """A covariance with standard deviations ``sd`` and random correlations about ``rho``."""
    p = len(sd)
    A = rng.normal(size=(p, p)) * 0.3 + rho * np.ones((p, p))
    C = A @ A.T + 0.5 * np.eye(p)
    d = np.sqrt(np.diag(C))
    return (C / np.outer(d, d)) * np.outer(sd, sd)


def person_effects(rng, S, n, tails=None):
    """``n`` person effects of covariance ``S``: Gaussian, or t with ``tails`` df scaled to ``S``."""
    if tails is None:
        return rng.multivariate_normal(np.zeros(S.shape[0]), S, n)
    return (rng.standard_t(tails, (n, S.shape[0])) / np.sqrt(tails / (tails - 2))) @ np.linalg.cholesky(S).T


def simulate_study(n_subj, n_task, n_rep, rng, covs, degree=2, single=0.0, tails=None, effect=0.0,
                   return_control_points=False):
    """SlerpResiduals whose least-squares control points follow the nested model.

    ``single``: the share of cells that keep one replicate; ``tails``: t
    person effects (:func:`person_effects`); ``effect``: a person-level
    ``height`` effect (per unit of ``height - 1.7``, on every coordinate);
    ``return_control_points``: also the simulated control points ``Y``.
    """
    Su, Sv, Se = covs
    p = Su.shape[0]
    s, t, r = (a.ravel() for a in np.meshgrid(np.arange(n_subj), np.arange(n_task), np.arange(n_rep),
                                              indexing="ij"))
    if single:
        drop = (rng.random(n_subj * n_task) < single)[s * n_task + t] & (r > 0)
        s, t, r = s[~drop], t[~drop], r[~drop]
    cell = s * n_task + t
    task_mean = rng.normal(0.0, 0.2, (n_task, p))
    Y = (task_mean[t] + person_effects(rng, Su, n_subj, tails)[s]
         + rng.multivariate_normal(np.zeros(p), Sv, n_subj * n_task)[cell]
         + rng.multivariate_normal(np.zeros(p), Se, len(s)))
    height = rng.normal(1.7, 0.1, n_subj)
    Y = Y + effect * (height[s] - 1.7)[:, None]
    Bm = bezier.design_matrix(GRID, degree)  # (n_points, d - 1)
    Z = np.einsum("fm,nmc->nfc", Bm, Y.reshape(len(s), degree - 1, 3))
    trials = pd.DataFrame({"subject": s, "task": t, "height": height[s]})
    sr = orr.SlerpResiduals(Z, t=GRID, trials=trials)
    return (sr, Y) if return_control_points else sr


def grasp_covs(rng, p=3):
    """Per-coordinate sd of the grasp study's P1: person 0.11, cell 0.18, replicate 0.16."""
    return (_cov(rng, np.full(p, 0.11)), _cov(rng, np.full(p, 0.18)), _cov(rng, np.full(p, 0.16)))


def null_rate(n_studies, seed=0):
    rng = np.random.default_rng(seed)
    covs = grasp_covs(rng)
    rej_mixed = rej_fixed = 0
    n_conv = 0
    t0 = time.perf_counter()
    for _ in range(n_studies):
        sr = simulate_study(20, 12, 3, rng, covs)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = orr.MixedBezierRegression.from_formula(
                "~ C(task) + height", sr, groups=["subject", "subject:task"]).fit()
        n_conv += res.converged
        rej_mixed += res.wald_test_terms().table.loc["height", "pvalue"] < 0.05
        fixed = orr.BezierRegression.from_formula("~ C(task) + height", sr).fit()
        pv = fixed.mv_test()["height"]["stat"].loc["Wilks' lambda", "Pr > F"]
        rej_fixed += pv < 0.05
    el = time.perf_counter() - t0

    def fmt(k):
        r = k / n_studies
        return f"{r:6.1%} (+- {1.96 * np.sqrt(r * (1 - r) / n_studies):.1%})"

    print(f"(a) null rate at 5% over {n_studies} studies (20 people x 12 tasks x 3 replicates, "
          f"d=2, null person-level covariate), {el:.0f} s:")
    print(f"    MixedBezierRegression.wald_test_terms():  {fmt(rej_mixed)}   "
          f"[converged {n_conv}/{n_studies}]")
    print(f"    BezierRegression.mv_test() (Wilks):       {fmt(rej_fixed)}")


_CPU = []  # CPU seconds of the last _median_time (median), beside the wall time


def _median_time(fn, repeat):
    times, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    _CPU[:] = [float(np.median(cpu))]
    return float(np.median(times)), out


def mixedlm_per_coordinate(mod, formula):
    import statsmodels.formula.api as smf

    df = mod.data.trials.copy()
    for c in mod.endog_names:
        df["_y"] = mod.endog[c].to_numpy()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            smf.mixedlm("_y " + formula, df, groups="subject", re_formula="1",
                        vc_formula={"cell": "0 + C(task)"}).fit(reml=True)


def timings(large_mixedlm=True, repeat=3):
    from orientreg.datasets import grasp

    data = grasp.load()
    ts = orr.TrajectorySet.from_frame(data.trajectories, trial="trial", time="time",
                                      quat=("qx", "qy", "qz", "qw"), trials=data.trials)
    sr = ts.slerp_residuals(n_points=50, speed="empirical")
    formula = "~ C(task) + height"
    print(f"(b) fit times (median of {repeat}; shared 2-core machine, BLAS single-threaded)")
    print("    grasp study, 1088 trials, 20 people, 35 tasks, '~ C(task) + height', "
          "groups ['subject', 'subject:task'], REML:")
    for d in (2, 3, 4):
        mod = orr.MixedBezierRegression.from_formula(formula, sr, groups=["subject", "subject:task"],
                                                     degree=d)
        t_fit, res = _median_time(mod.fit, repeat)
        c_fit = _CPU[0]
        t_ml, _ = _median_time(lambda: mixedlm_per_coordinate(mod, formula), 1)
        print(f"      d={d} (p={mod.k_endog:2d}): {t_fit:6.2f} s (CPU {c_fit:.2f} s; converged {res.converged}, "
              f"{res.fit_info['score_iter']} Newton + {res.fit_info['n_iter']} BFGS iterations);  "
              f"MixedLM per coordinate ({mod.k_endog} fits, no cross-covariances): {t_ml:6.2f} s")
    rng = np.random.default_rng(1)
    big = simulate_study(2000, 35, 2, rng, grasp_covs(rng), single=0.57)
    t0 = time.perf_counter()
    mod = orr.MixedBezierRegression.from_formula(formula, big, groups=["subject", "subject:task"])
    t_build = time.perf_counter() - t0
    t_fit, res = _median_time(mod.fit, 1)
    c_fit = _CPU[0]
    print(f"    synthetic study: {mod.nobs} trials, 2000 people, 35 tasks, "
          f"{mod.n_groups[1]} cells, d=2:")
    print(f"      model (design, sufficient statistics) {t_build:.2f} s, fit {t_fit:.2f} s (CPU {c_fit:.2f} s) "
          f"(converged {res.converged}, {res.fit_info['score_iter']} Newton + {res.fit_info['n_iter']} BFGS)")
    if large_mixedlm:
        t_ml, _ = _median_time(lambda: mixedlm_per_coordinate(mod, formula), 1)
        print(f"      MixedLM per coordinate (3 fits): {t_ml:.1f} s")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=500, help="simulated studies for the null rate")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-null", action="store_true")
    ap.add_argument("--skip-timings", action="store_true")
    ap.add_argument("--no-large-mixedlm", action="store_true",
                    help="skip MixedLM on the 100k-trial study (minutes)")
    args = ap.parse_args(argv)
    if not args.skip_null:
        null_rate(args.n, args.seed)
    if not args.skip_timings:
        timings(large_mixedlm=not args.no_large_mixedlm)


if __name__ == "__main__":
    main()
