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
    python benchmarks/bench_coverage.py --known-truth 200    # a known mixed model, about 1.5 minutes
"""

import argparse
import time

import numpy as np
import pandas as pd

import orientreg as orr
from orientreg.datasets import grasp
from orientreg.residuals import SlerpResiduals


def residuals(study):
    ts = orr.TrajectorySet.from_frame(study["trajectories"], trials=study["trials"])
    return ts.slerp_residuals()


def _known_truth(n_rep, n_s=30, n_t=2, n_r=3, n_new=200, n_sims=2000, seed=0):
    """Coverage from a known mixed model: contrast bands of the task effect, new people's bands."""
    rng = np.random.default_rng(seed)
    grid = np.linspace(0.0, 1.0, 21)
    s, t, _ = (a.ravel() for a in np.meshgrid(np.arange(n_s), np.arange(n_t), np.arange(n_r),
                                              indexing="ij"))
    Su = np.array([[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]]) * 1e-3
    Sv = np.diag([1.0, 1.5, 0.8]) * 1e-3
    Se = np.array([[1.0, 0.3, 0.0], [0.3, 1.0, 0.0], [0.0, 0.0, 0.5]]) * 1e-3
    mu = np.array([[0.2, 0.1, 0.0], [0.25, 0.05, 0.02]])
    shape = 2 * grid * (1 - grid)
    trials = pd.DataFrame({"subject": [f"S{i}" for i in s], "task": [f"T{j}" for j in t]})
    true_effect = shape[:, None] * (mu[1] - mu[0])[None, :]
    counts = {"scheffe": 0, "max-t": 0, "pointwise t=0.5": 0}
    band_whole, band_point = [], []
    for _ in range(n_rep):
        P = (mu[t] + rng.multivariate_normal(np.zeros(3), Su, n_s)[s]
             + rng.multivariate_normal(np.zeros(3), Sv, n_s * n_t)[s * n_t + t]
             + rng.multivariate_normal(np.zeros(3), Se, len(s)))
        sr = SlerpResiduals(shape[None, :, None] * P[:, None, :], t=grid, trials=trials)
        res = orr.MixedBezierRegression.from_formula("~ C(task)", sr,
                                                     groups=["subject", "subject:task"]).fit()
        inner = slice(1, -1)
        for band in ("scheffe", "max-t"):
            cc = res.contrast_curve({"C(task)": ["T0", "T1"]}, band=band)
            ok = ((cc.simultaneous_lower[inner, 0] <= true_effect[inner])
                  & (true_effect[inner] <= cc.simultaneous_upper[inner, 0])).all()
            counts[band] += bool(ok)
            if band == "scheffe":
                j = len(grid) // 2
                counts["pointwise t=0.5"] += bool(((cc.pointwise_lower[j, 0] <= true_effect[j])
                                                   & (true_effect[j] <= cc.pointwise_upper[j, 0])).all())
        exog = pd.DataFrame({"task": ["T0"]})
        sim = res.prediction_band(exog, kind="simultaneous", n_sims=n_sims, seed=rng, within=False)
        pw = res.prediction_band(exog, kind="pointwise", n_sims=n_sims, seed=rng, within=False)
        new = mu[0] + rng.multivariate_normal(np.zeros(3), Su + Sv + Se, n_new)
        curves = shape[None, :, None] * new[:, None, :]
        band_whole.append(sim.contains(curves).mean())
        band_point.append(pw.contains(curves, pointwise=True)[:, inner].mean())
    return {k: v / n_rep for k, v in counts.items()}, float(np.mean(band_whole)), float(np.mean(band_point))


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
    p.add_argument("--known-truth", type=int, default=0, metavar="N",
                   help="only: N data sets simulated from a known mixed model, coverage of its "
                        "contrast_curve and new-person prediction_band (about 0.4 s each)")
    args = p.parse_args(argv)
    levels, kinds = (0.5, 0.9, 0.95), ("pointwise", "simultaneous")
    if args.known_truth:
        t0 = time.perf_counter()
        cc, whole, point = _known_truth(args.known_truth)
        mc = np.sqrt(0.95 * 0.05 / args.known_truth)
        print(f"== known mixed model (30 subjects x 2 tasks x 3 replicates, {args.known_truth} "
              f"data sets, {time.perf_counter() - t0:.1f} s, shared machine)")
        print(f"  contrast_curve T1 - T0 at 95%: whole true curve inside the simultaneous band: "
              f"Scheffe {cc['scheffe']:.3f}, max-t {cc['max-t']:.3f}; all three coordinates "
              f"inside the pointwise intervals at t = 0.5: {cc['pointwise t=0.5']:.3f} "
              f"(Monte Carlo sd of a 0.95 rate {mc:.3f})")
        print(f"  prediction_band, new people (200 per data set): whole-curve coverage of the 95% "
              f"simultaneous band {whole:.3f}; pointwise coverage of the 95% pointwise band "
              f"{point:.3f}")
        return cc, whole, point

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
