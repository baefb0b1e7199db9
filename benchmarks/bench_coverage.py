"""Coverage of prediction bands for new people, leave one subject out (issue 16).

For the synthetic grasp study (``orr.datasets.grasp.load()``) and other seeds
of its generator, fits ``~ C(task)`` (degree 2) on all subjects but one and
counts how many of the held-out subject's slerp-residual curves lie inside
the pointwise and simultaneous bands at 50/90/95% (``orr.prediction_coverage``).

On the grasp study the bands are also computed with ``residuals="bootstrap"``
(whole residual curves of training trials instead of Gaussian control points).
A last study, ``self``, is simulated from the fitted grasp model itself
(``res.simulate_curves`` for every trial's covariates: Gaussian control
points about the task means plus bootstrapped within-curve deviations, no
person level): there the bands must cover at their nominal rate, which
separates "the band machinery is right" from "the model misses a level of
variation".

Run from the repository root (``PYTHONPATH=.`` or orientreg installed)::

    python benchmarks/bench_coverage.py                      # grasp, seeds 1 and 2, self
    python benchmarks/bench_coverage.py --seeds 3 --n-sims 2000 --formula "~ C(task) + age"
    python benchmarks/bench_coverage.py --only-mixed         # the mixed model, about 10 minutes
"""

import argparse
import time

import numpy as np

import orientreg as orr
from orientreg.datasets import grasp
from orientreg.residuals import SlerpResiduals


def residuals(study):
    ts = orr.TrajectorySet.from_frame(study["trajectories"], trials=study["trials"])
    return ts.slerp_residuals()


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="*", default=[1, 2],
                   help="generator seeds besides the grasp study's default")
    p.add_argument("--formula", default="~ C(task)")
    p.add_argument("--degree", type=int, default=2)
    p.add_argument("--n-sims", type=int, default=1000)
    p.add_argument("--no-self", action="store_true", help="skip the study simulated from the model")
    p.add_argument("--mixed", action="store_true",
                   help="also the mixed model (random subject and subject:task effects, bands "
                        "for a new person); about 30 s per fold on a shared machine")
    p.add_argument("--only-mixed", action="store_true", help="the mixed model only (grasp study)")
    args = p.parse_args(argv)
    levels, kinds = (0.5, 0.9, 0.95), ("pointwise", "simultaneous")

    d = grasp.load()
    studies = [(f"grasp (seed {grasp.DEFAULT_SEED})", {"trajectories": d.trajectories, "trials": d.trials})]
    studies += [(f"generator seed {s}", grasp.generate(seed=s)) for s in args.seeds]
    rows = []
    if args.mixed or args.only_mixed:
        from orientreg.mixed import MixedBezierRegression

        def fit_mixed(train):
            return MixedBezierRegression.from_formula(
                args.formula, train, groups=["subject", "subject:task"], degree=args.degree).fit()

        fit_mixed.__name__ = f"MixedBezierRegression {args.formula} + (subject, subject:task)"
        sr = residuals(studies[0][1])
        t0 = time.perf_counter()
        cm = orr.prediction_coverage(fit_mixed, sr, cv="subject", level=levels, kind=kinds,
                                     n_sims=args.n_sims, seed=0)
        sec = time.perf_counter() - t0
        print(f"\n== mixed model, {studies[0][0]}: {sec:.1f} s")
        print(cm.summary(title=f"mixed: {args.formula} + (subject, subject:task), leave one "
                               "subject out"))
        rows.append(("mixed, " + studies[0][0], cm))
        if args.only_mixed:
            studies = []
    for name, study in studies:
        sr = residuals(study)
        t0 = time.perf_counter()
        cov = orr.prediction_coverage(args.formula, sr, cv="subject", level=levels, kind=kinds,
                                      degree=args.degree, n_sims=args.n_sims, seed=0)
        sec = time.perf_counter() - t0
        print(f"\n== {name}: {len(sr)} trials, {sr.trials['subject'].nunique()} subjects, "
              f"{sec:.1f} s")
        print(cov.summary(title=f"{name}: {args.formula}, leave one subject out"))
        rows.append((name, cov))
        if name.startswith("grasp"):
            t0 = time.perf_counter()
            cb = orr.prediction_coverage(args.formula, sr, cv="subject", level=levels, kind=kinds,
                                         degree=args.degree, n_sims=args.n_sims, seed=0,
                                         residuals="bootstrap")
            sec = time.perf_counter() - t0
            print(f"\n== {name}, residuals='bootstrap' (whole residual curves), {sec:.1f} s")
            print(cb.summary(title=f"{name}: {args.formula}, bootstrap residual curves"))
            rows.append((name + ", bootstrap", cb))
        if name.startswith("grasp") and not args.no_self:
            res = orr.BezierRegression.from_formula(args.formula, sr, degree=args.degree).fit()
            Z = res.simulate_curves(sr.trials, 1, seed=12345)[0]
            own = SlerpResiduals(Z, t=sr.t, trials=sr.trials)
            t0 = time.perf_counter()
            cs = orr.prediction_coverage(args.formula, own, cv="subject", level=levels, kind=kinds,
                                         degree=args.degree, n_sims=args.n_sims, seed=0)
            sec = time.perf_counter() - t0
            print(f"\n== self: curves simulated from the fitted grasp model (no person level), "
                  f"{sec:.1f} s")
            print(cs.summary(title=f"self: {args.formula}, leave one subject out"))
            rows.append(("self", cs))

    print("\nWhole-curve coverage of the 95% simultaneous band / pointwise coverage of the "
          "95% pointwise band, leave one subject out:")
    for name, cov in rows:
        sim = cov.frame.loc[("simultaneous", 0.95)]
        pw = cov.frame.loc[("pointwise", 0.95)]
        print(f"  {name:<33s} simultaneous whole {sim['whole curve']:.3f} "
              f"(folds {sim['whole curve, fold min']:.2f}-{sim['whole curve, fold max']:.2f}); "
              f"pointwise {pw['pointwise']:.3f}, its whole-curve {pw['whole curve']:.3f}")
    return rows


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
