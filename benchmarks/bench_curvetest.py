"""Time-resolved curve tests: error rates, detection, band coverage and speed.

Simulations from a known truth (issue 17), printed as figures:

``null``
    Curves with smooth noise and person effects, a person-level two-level
    term (``sex``, half the people) with no effect.  Share of data sets whose
    global p-value is below 0.05, with ``groups="subject"`` (people permuted;
    target 3-7%) and without (trials permuted: too many false positives,
    because trials of one person are correlated).
``detect``
    A within-person two-level condition whose effect is a smooth bump on
    ``t in [0.6, 0.9]`` in one coordinate (peak amplitude ``--amplitude``
    rad; the trial-level noise has pointwise SD about 0.05 rad there), tested
    with ``groups="subject"``: share of data sets with a cluster (cluster
    p-value < 0.05) covering t = 0.75 and no cluster starting below 0.45
    (target >= 90%).
``split``
    The split-plot check (issue 24): people, person x task cells with two
    replicates and three levels of variation of equal size (person, person x
    task, trial; Gaussian, or person and cell effects t with 4 df), a
    within-person factor ``pod`` (three levels, two tasks each) with no
    effect.  Null rate of ``C(pod)`` in ``~ C(pod)`` with ``groups="subject"``
    (cells found from pod within people: split-plot on cell means),
    ``groups=["subject", "subject:task"]`` (the task cells given) and the
    earlier scheme (trials permuted within people, reached here with
    one-trial cells ``["subject", "subject:trial"]``), balanced and
    unbalanced (a quarter of the trials dropped at random); then the
    localisation of a bump on ``t in [0.6, 0.9]`` of pod "c" (share of data
    sets with a cluster at p < 0.05 covering t = 0.75 and none starting below
    0.45).  Target: null rate 3-7%.
``coverage``
    Curves generated exactly by a degree-3 Bezier model (control points =
    group effect + independent trial noise, plus white noise on the grid):
    share of simulations whose simultaneous 95% band of
    ``BezierRegressionResults.contrast_curve`` covers the true effect curve
    at every time and coordinate (target 95% +/- 1.5%).
``speed``
    1000 permutations at 1088 trials x 50 points (the grasp study) and at
    100k trials x 50 points (synthetic), medians of ``--repeat`` runs.

Run from the repository root::

    PYTHONPATH=. python benchmarks/bench_curvetest.py            # everything, 1000 data sets
    PYTHONPATH=. python benchmarks/bench_curvetest.py null --n 200 --n-perm 199
    PYTHONPATH=. python benchmarks/bench_curvetest.py split --n 1000
    PYTHONPATH=. python benchmarks/bench_curvetest.py speed --repeat 3
"""

import argparse
import time

import numpy as np
import pandas as pd

import orientreg as orr
from orientreg.curvetest import curve_test
from orientreg.residuals import SlerpResiduals

M = 50
T = np.linspace(0.0, 1.0, M)
# smooth curves pinned at both ends: sine modes with decaying amplitudes
MODES = np.stack([np.sin(j * np.pi * T) / j for j in range(1, 7)], axis=1)  # (M, 6)


def _smooth(rng, n, scale):
    """``n`` smooth random curves (n, M, 3) vanishing at t = 0 and 1."""
    return scale * np.einsum("mj,njc->nmc", MODES, rng.standard_normal((n, 6, 3)))


def _people(rng, n_people, per_person, person_sd=0.05, trial_sd=0.05):
    subj = np.repeat(np.arange(n_people), per_person)
    Z = _smooth(rng, n_people, person_sd)[subj] + _smooth(rng, len(subj), trial_sd)
    return Z, subj


def run_null(n_sets, n_perm, seed, n_people=20, per_person=30):
    rng = np.random.default_rng(seed)
    hits = {"subject": 0, None: 0}
    within = 0
    for _ in range(n_sets):
        Z, subj = _people(rng, n_people, per_person)
        sex = rng.permutation(np.repeat(["F", "M"], n_people // 2))[subj]
        cond = rng.choice(["A", "B"], len(subj))
        trials = pd.DataFrame({"subject": [f"S{i:02d}" for i in subj], "sex": sex, "cond": cond,
                               "x": rng.normal(size=len(subj))})
        sr = SlerpResiduals(Z, t=T, trials=trials, copy=False)
        for g in hits:
            res = curve_test(sr, "~ C(sex)", "C(sex)", groups=g, n_perm=n_perm, seed=rng)
            hits[g] += res.pvalue <= 0.05
        res = curve_test(sr, "~ C(cond) + C(sex) + x", "C(cond)", groups="subject",
                         n_perm=n_perm, seed=rng)
        within += res.pvalue <= 0.05
    print(f"null: {n_sets} data sets ({n_people} people x {per_person} trials, person SD = "
          f"trial SD, {n_perm} permutations), person-level term C(sex)")
    for g, h in hits.items():
        rate = h / n_sets
        se = np.sqrt(0.05 * 0.95 / n_sets)
        print(f"  groups={g!r:10}: global p <= 0.05 in {100 * rate:5.1f}% "
              f"(+/- {100 * 1.96 * se:.1f}% at the nominal 5%)")
    print(f"  within-person term C(cond) in ~ C(cond) + C(sex) + x, groups='subject' "
          f"(Freedman-Lane within people): {100 * within / n_sets:5.1f}%")
    return {str(g): h / n_sets for g, h in hits.items()}


def _bump(t):
    return np.where((t > 0.6) & (t < 0.9), np.sin(np.pi * (t - 0.6) / 0.3) ** 2, 0.0)


def run_detect(n_sets, n_perm, seed, amplitude, n_people=20, per_person=30):
    rng = np.random.default_rng(seed)
    good, d_peak = 0, []
    for _ in range(n_sets):
        Z, subj = _people(rng, n_people, per_person)
        cond = np.tile(["A", "B"], len(subj) // 2)
        Z[cond == "B", :, 1] += amplitude * _bump(T)
        trials = pd.DataFrame({"subject": subj, "cond": cond})
        sr = SlerpResiduals(Z, t=T, trials=trials, copy=False)
        res = curve_test(sr, "~ C(cond)", "C(cond)", groups="subject", n_perm=n_perm, seed=rng)
        cl = res.clusters[res.clusters.pvalue < 0.05]
        covers = ((cl.start <= 0.75) & (cl.end >= 0.75)).any()
        early = (res.clusters.start < 0.45).any()
        good += bool(covers and not early)
        d_peak.append(res.effect_size[np.argmin(np.abs(T - 0.75)), 0])
    print(f"detect: {n_sets} data sets, bump of peak {amplitude} rad in y on t in [0.6, 0.9], "
          f"within-person condition, groups='subject', {n_perm} permutations")
    print(f"  Mahalanobis D at t = 0.75: median {np.median(d_peak):.2f}")
    print(f"  clusters cover 0.75 and none starts below 0.45: {100 * good / n_sets:.1f}%")
    return good / n_sets


def _split_data(rng, n_people, tasks_per_pod=2, reps=2, sd=0.05, tails=None, drop=0.0):
    """People x tasks (a function of pod) x replicates, three levels of variation."""
    n_task = 3 * tasks_per_pod
    subj = np.repeat(np.arange(n_people), n_task * reps)
    task = np.tile(np.repeat(np.arange(n_task), reps), n_people)
    cell = subj * n_task + task

    def eff(n):
        if tails is None:
            return _smooth(rng, n, sd)
        w = rng.standard_t(tails, size=(n, 6, 3)) / np.sqrt(tails / (tails - 2))
        return sd * np.einsum("mj,njc->nmc", MODES, w)

    Z = eff(n_people)[subj] + eff(n_people * n_task)[cell] + _smooth(rng, len(subj), sd)
    trials = pd.DataFrame({"subject": [f"S{i:02d}" for i in subj], "task": [f"T{j}" for j in task],
                           "pod": np.array(list("abc"))[task // tasks_per_pod],
                           "trial": np.arange(len(subj))})
    if drop:
        keep = rng.random(len(subj)) >= drop
        Z, trials = Z[keep], trials[keep].reset_index(drop=True)
    return Z, trials


SPLIT_GROUPS = {"subject (cells from pod)": "subject",
                "subject / subject:task": ["subject", "subject:task"],
                "trials within subject (before)": ["subject", "subject:trial"]}


def run_split(n_sets, n_perm, seed, n_people=12, amplitude=0.08):
    rng = np.random.default_rng(seed)
    se = np.sqrt(0.05 * 0.95 / n_sets)
    print(f"split: {n_sets} data sets per row, {n_people} people x 6 tasks (3 pods x 2) x 2 "
          f"replicates, person SD = person x task SD = trial SD, {n_perm} permutations; null "
          f"rate of C(pod) in ~ C(pod) at 5% (Monte-Carlo SE {100 * se:.1f}%)")
    out = {}
    for label, kw in [("Gaussian, balanced", {}), ("Gaussian, 25% trials dropped", {"drop": 0.25}),
                      ("t(4) person and cell effects", {"tails": 4})]:
        hits = dict.fromkeys(SPLIT_GROUPS, 0)
        for _ in range(n_sets):
            Z, trials = _split_data(rng, n_people, **kw)
            sr = SlerpResiduals(Z, t=T, trials=trials, copy=False)
            for name, g in SPLIT_GROUPS.items():
                res = curve_test(sr, "~ C(pod)", "C(pod)", groups=g, n_perm=n_perm, seed=rng)
                hits[name] += res.pvalue <= 0.05
        for name, h in hits.items():
            out[(label, name)] = h / n_sets
            print(f"  {label:30} groups={name:32}: {100 * h / n_sets:5.1f}%", flush=True)
    good = dict.fromkeys(list(SPLIT_GROUPS)[:2], 0)
    for _ in range(n_sets):
        Z, trials = _split_data(rng, n_people)
        Z[(trials.pod == "c").to_numpy(), :, 1] += amplitude * _bump(T)
        sr = SlerpResiduals(Z, t=T, trials=trials, copy=False)
        for name in good:
            res = curve_test(sr, "~ C(pod)", "C(pod)", groups=SPLIT_GROUPS[name], n_perm=n_perm,
                             seed=rng)
            cl = res.clusters[res.clusters.pvalue < 0.05]
            covers = ((cl.start <= 0.75) & (cl.end >= 0.75)).any()
            good[name] += bool(covers and not (res.clusters.start < 0.45).any())
    for name, g in good.items():
        out[("detect", name)] = g / n_sets
        print(f"  localisation, bump {amplitude} rad on pod c, groups={name}: cluster covers 0.75 "
              f"and none starts below 0.45 in {100 * g / n_sets:.1f}%")
    return out


def run_coverage(n_sims, seed, n=60, degree=3):
    from orientreg import bezier
    from orientreg.model import BezierRegression

    rng = np.random.default_rng(seed)
    B = bezier.design_matrix(T, degree)  # (M, k)
    k = B.shape[1]
    P0 = rng.normal(scale=0.1, size=(k, 3))
    D = rng.normal(scale=0.05, size=(k, 3))  # the true effect's control points
    true_effect = B @ D  # (M, 3)
    g = np.tile(["a", "b"], n // 2)
    trials = pd.DataFrame({"g": g})
    L = rng.normal(size=(3 * k, 3 * k)) * 0.02
    cover = {"scheffe": 0, "max-t": 0}
    for _ in range(n_sims):
        P = P0 + (g == "b")[:, None, None] * D + (rng.standard_normal((n, 3 * k)) @ L).reshape(n, k, 3)
        Z = np.einsum("mk,nkc->nmc", B, P) + rng.normal(scale=0.02, size=(n, M, 3)) * (
            np.sin(np.pi * T)[None, :, None] > 0)
        sr = SlerpResiduals(Z, t=T, trials=trials, copy=False)
        res = BezierRegression.from_formula("~ C(g)", sr, degree=degree).fit()
        for band in cover:
            cc = res.contrast_curve({"C(g)": ["a", "b"]}, band=band)
            lo, hi = cc.simultaneous_lower[:, 0], cc.simultaneous_upper[:, 0]
            cover[band] += bool(((lo <= true_effect + 1e-12) & (true_effect <= hi + 1e-12)).all())
    print(f"coverage: {n_sims} simulations, {n} trials, degree {degree} (Scheffe dimension "
          f"{3 * k}); share whose simultaneous 95% band covers the true effect curve at every "
          f"time and coordinate (+/- {100 * 1.96 * np.sqrt(0.0475 / n_sims):.1f}% at the nominal 95%):")
    for band, c in cover.items():
        print(f"  band={band!r:9}: {100 * c / n_sims:.1f}%")
    return {b: c / n_sims for b, c in cover.items()}


def _median_time(fn, repeat):
    """Median wall and CPU seconds (CPU summed over threads) of ``repeat`` runs."""
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return f"{np.median(wall):.2f} s wall, {np.median(cpu):.2f} s CPU"


def run_speed(repeat, n_big):
    d = orr.datasets.grasp.load()
    ts = orr.TrajectorySet.from_frame(d.trajectories, trials=d.trials)
    sr = ts.slerp_residuals(n_points=50)
    print(f"speed (1000 permutations, median of {repeat}; machine shared with other jobs):")
    import os
    if hasattr(os, "getloadavg"):
        print(f"  load average at start: {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    for f, term, g in [("~ C(pod)", "C(pod)", None),
                       ("~ C(pod) + C(block) + height", "C(pod)", "subject"),
                       ("~ C(pod) + height", "height", "subject")]:
        s = _median_time(lambda: curve_test(sr, f, term, groups=g, n_perm=1000, seed=0), repeat)
        print(f"  grasp study, {sr.n_trials} trials x 50 points, {term} in {f}, groups={g!r}: {s}")
    rng = np.random.default_rng(1)
    Z, subj = _people(rng, n_big // 50, 50)
    trials = pd.DataFrame({"subject": subj, "cond": np.tile(["A", "B"], len(subj) // 2),
                           "x": rng.normal(size=len(subj)),
                           "sex": np.where(subj % 2 == 0, "F", "M")})
    big = SlerpResiduals(Z, t=T, trials=trials, copy=False)
    for f, term, g in [("~ C(cond) + x", "C(cond)", None), ("~ C(cond) + x", "C(cond)", "subject"),
                       ("~ C(sex) + x", "C(sex)", "subject")]:
        s = _median_time(lambda: curve_test(big, f, term, groups=g, n_perm=1000, seed=0),
                         max(1, repeat // 3))
        print(f"  synthetic, {big.n_trials} trials x 50 points, {term} in {f}, groups={g!r}: {s}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("parts", nargs="*", help="null, detect, split, coverage, speed (default: all)")
    ap.add_argument("--n", type=int, default=1000, help="simulated data sets per check")
    ap.add_argument("--n-perm", type=int, default=199, help="permutations per simulated test")
    ap.add_argument("--amplitude", type=float, default=0.05, help="peak of the bump (rad)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--big", type=int, default=100_000, help="trials of the large speed run")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    parts = a.parts or ["null", "detect", "split", "coverage", "speed"]
    bad = set(parts) - {"null", "detect", "split", "coverage", "speed"}
    if bad:
        ap.error(f"unknown parts {sorted(bad)}")
    for part in parts:
        t0 = time.perf_counter()
        if part == "null":
            run_null(a.n, a.n_perm, a.seed)
        elif part == "detect":
            run_detect(a.n, a.n_perm, a.seed + 1, a.amplitude)
        elif part == "split":
            run_split(a.n, a.n_perm, a.seed + 3)
        elif part == "coverage":
            run_coverage(a.n, a.seed + 2)
        else:
            run_speed(a.repeat, a.big)
        print(f"  ({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
