"""Person levels of the joint vector (issue 16): estimates and new-person coverage from a known truth.

Data sets from a known multivariate mixed model of the joint per-trial vector
``y = (P1_x, P1_y, P1_z, log a, log b, log duration)``: ``--people`` people x
3 tasks x 3 replicates, ``y = task mean + u_person + v_cell + e`` with fixed
covariances ``S_u, S_v, S_e`` (correlated across shape, speed and duration).
The curves are exact degree-2 Bezier curves of the control points, so the
fitted per-trial responses are ``y`` itself.  Per data set:
``TrajectoryModel.from_formulas(..., groups=["subject", "subject:task"])``,
saved to JSON and loaded again (the file path), then

* the stored levels against the truth (mean over data sets of the ratio of
  traces, and of the largest entrywise error relative to the largest entry);
* coverage for a new person: the mean of that person's 3 replicates of one
  task, drawn from the truth, inside the 95% ellipsoid of the loaded model
  (covariance estimated from 4000 ``simulate_joint`` draws of 3 rows of one
  person), beside the same with ``groups=None`` (one joint residual
  covariance, rows independent), which treats the replicates as independent.

Usage::

    python benchmarks/bench_joint_people.py            # 200 data sets
    python benchmarks/bench_joint_people.py --n 5      # a quick check
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from scipy import stats  # noqa: E402

from orientreg.predictor import TrajectoryModel  # noqa: E402
from orientreg.residuals import SlerpResiduals  # noqa: E402

GROUPS = ["subject", "subject:task"]
T = np.linspace(0.0, 1.0, 15)


def _cov(sd, corr):
    return np.outer(sd, sd) * corr


def truth():
    rng = np.random.default_rng(123)
    A = rng.normal(size=(6, 6))
    corr = np.corrcoef(A @ A.T + 6 * np.eye(6))  # a fixed, clearly correlated matrix
    Su = _cov(np.array([0.05, 0.04, 0.03, 0.15, 0.1, 0.12]), corr)
    Sv = _cov(np.array([0.03, 0.02, 0.02, 0.08, 0.06, 0.06]), np.eye(6) * 0.5 + 0.5 * corr)
    Se = _cov(np.array([0.02, 0.02, 0.02, 0.1, 0.1, 0.08]), np.eye(6) * 0.7 + 0.3 * corr)
    return Su, Sv, Se


def make_data(rng, n_people, Su, Sv, Se, n_t=3, n_r=3):
    subj = np.repeat(np.arange(n_people), n_t * n_r)
    task = np.tile(np.repeat(np.arange(n_t), n_r), n_people)
    cell = subj * n_t + task
    n = len(subj)
    mean = np.array([0.2, -0.1, 0.05, 0.7, 0.8, 0.0]) + 0.05 * (task == 1)[:, None]
    y = (mean + rng.multivariate_normal(np.zeros(6), Su, n_people)[subj]
         + rng.multivariate_normal(np.zeros(6), Sv, n_people * n_t)[cell]
         + rng.multivariate_normal(np.zeros(6), Se, n))
    Z = (2 * T * (1 - T))[None, :, None] * y[:, None, :3]  # exact degree-2 Bezier curves
    trials = pd.DataFrame({"subject": [f"S{i}" for i in subj], "task": [f"T{k}" for k in task],
                           "beta_a": np.exp(y[:, 3]), "beta_b": np.exp(y[:, 4]),
                           "duration": np.exp(y[:, 5])})
    return SlerpResiduals(Z, t=T, trials=trials)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="data sets")
    ap.add_argument("--people", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    Su, Sv, Se = truth()
    levels = {"subject": Su, "subject:task": Sv, "trial": Se}
    rng = np.random.default_rng(args.seed)
    ratio = {k: [] for k in levels}
    err = {k: [] for k in levels}
    hit = {"groups": [], "no groups": []}
    crit = stats.chi2.ppf(0.95, 6)
    new = pd.DataFrame({"subject": ["new"] * 3, "task": ["T0"] * 3})
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "m.json")
        for i in range(args.n):
            sr = make_data(rng, args.people, Su, Sv, Se)
            fits = {}
            for name, groups in (("groups", GROUPS), ("no groups", None)):
                tm = TrajectoryModel.from_formulas(sr, shape="~ C(task)", speed="~ C(task)",
                                                   duration="~ C(task)", groups=groups)
                tm.save(path)
                fits[name] = TrajectoryModel.load(path)
            tmg = fits["groups"]
            est = {term: cov for term, _, cov in tmg._person}
            est["trial"] = tmg._joint
            for k, S in levels.items():
                ratio[k].append(np.trace(est[k]) / np.trace(S))
                err[k].append(np.abs(est[k] - S).max() / np.abs(S).max())
            # a new person's 3 replicates of T0, from the truth; their mean against each model
            mu = np.array([0.2, -0.1, 0.05, 0.7, 0.8, 0.0])
            y_new = (mu + rng.multivariate_normal(np.zeros(6), Su + Sv)
                     + rng.multivariate_normal(np.zeros(6), Se, 3)).mean(axis=0)
            for name, tm in fits.items():
                d = tm.simulate_joint(new, 4000, seed=rng).to_numpy().reshape(4000, 3, 6).mean(axis=1)
                r = y_new - d.mean(axis=0)
                hit[name].append(float(r @ np.linalg.solve(np.cov(d.T), r)) <= crit)
    secs = time.perf_counter() - start
    print(f"{args.n} data sets, {args.people} people x 3 tasks x 3 replicates, {secs:.1f} s")
    for k in levels:
        print(f"  level {k:13s} trace ratio est/true mean {np.mean(ratio[k]):.3f}, "
              f"median largest entry error {np.median(err[k]):.3f} of the largest entry")
    se = np.sqrt(0.95 * 0.05 / args.n)
    for name, h in hit.items():
        print(f"  coverage of a new person's 3-replicate mean at 95% ({name}): "
              f"{100 * np.mean(h):.1f}% (Monte Carlo s.e. {100 * se:.1f} points)")


if __name__ == "__main__":
    main()
