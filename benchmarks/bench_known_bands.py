"""Whole-curve coverage of known-person prediction bands (issue 24, item 4).

A known mixed model of degree-2-shaped curves (person, person x task cell and
trial covariances as in ``bench_coverage.py --known-truth``): 20 people with
3 tasks x 2 replicates, plus *sparse* people seen in one task only, with one
trial or two replicates.  For each sparse person, new trials are drawn from
the truth (the person's own realised effect ``u_i``): in the person's own cell
(``v_ic`` realised too) and in a task the person never did (a new cell,
``v`` drawn afresh); and trials of new people (``u`` and ``v`` afresh,
``people="new"``).  Counted: the share of new curves inside the 95%
simultaneous band of ``prediction_band(people="known")`` at every interior
time and coordinate: the default band (multivariate t with moment-matched
df for the covariances' estimation error), the same with the covariances
plugged in (``cov_uncertainty=False``), and the earlier band that plugs in
the BLUPs without their prediction error (trial covariance, plus the cell
covariance for a new cell, plus ``x' Var(B) x``).  Target 93-97%.

``--tails 4``: person and cell effects t with 4 df (scaled to the same
covariance).

Run from the repository root::

    PYTHONPATH=. python benchmarks/bench_known_bands.py --n 200
    PYTHONPATH=. python benchmarks/bench_known_bands.py --n 200 --tails 4
"""

import argparse
import time

import numpy as np
import pandas as pd

import orientreg as orr
from orientreg import bands
from orientreg.residuals import SlerpResiduals

SU = np.array([[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]]) * 1e-3
SV = np.diag([1.0, 1.5, 0.8]) * 1e-3
SE = np.array([[1.0, 0.3, 0.0], [0.3, 1.0, 0.0], [0.0, 0.0, 0.5]]) * 1e-3
MU = np.array([[0.2, 0.1, 0.0], [0.25, 0.05, 0.02], [0.15, 0.12, -0.02]])
GRID = np.linspace(0.0, 1.0, 21)
SHAPE = 2 * GRID * (1 - GRID)
KINDS = ("1 trial, own cell", "1 trial, new cell", "2 trials, own cell", "2 trials, new cell",
         "new person")


def _effects(rng, S, n, tails):
    if tails is None:
        return rng.multivariate_normal(np.zeros(3), S, n)
    w = rng.standard_t(tails, size=(n, 3)) / np.sqrt(tails / (tails - 2))
    return w @ np.linalg.cholesky(S).T


def _study(rng, n_reg, n_sparse, tails):
    s, t, _ = (a.ravel() for a in np.meshgrid(np.arange(n_reg), np.arange(3), np.arange(2),
                                              indexing="ij"))
    # sparse people: task T0 only, one trial (first half) or two replicates
    sp = np.arange(n_reg, n_reg + n_sparse)
    reps = np.where(np.arange(n_sparse) < n_sparse // 2, 1, 2)
    s = np.concatenate([s, np.repeat(sp, reps)])
    t = np.concatenate([t, np.zeros(reps.sum(), dtype=int)])
    n_s = n_reg + n_sparse
    u = _effects(rng, SU, n_s, tails)
    v = _effects(rng, SV, n_s * 3, tails)
    P = MU[t] + u[s] + v[s * 3 + t] + rng.multivariate_normal(np.zeros(3), SE, len(s))
    trials = pd.DataFrame({"subject": [f"S{i:02d}" for i in s], "task": [f"T{j}" for j in t]})
    sr = SlerpResiduals(SHAPE[None, :, None] * P[:, None, :], t=GRID, trials=trials)
    return sr, u, v, sp, reps


def _old_band(res, exog, n_sims, rng):
    """The band without the BLUPs' prediction error (the earlier people="known")."""
    mod = res.model
    X, _ = mod._design_for(exog)
    _, _, mean, _ = res._band_parts(exog, "known")  # the BLUP mean (x B + u + v, v = 0 in a new cell)
    p, k = mod.k_endog, mod.k_exog
    new_cell = ~(exog["subject"] + ":" + exog["task"]).isin(
        mod.data.trials["subject"] + ":" + mod.data.trials["task"]).to_numpy()
    V4 = res._cov.reshape(p, k, p, k)
    cov = (res.cov_resid.to_numpy()[None] + np.einsum("mk,akbl,ml->mab", X, V4, X)
           + new_cell[:, None, None] * res.cov_re["subject:task"].to_numpy()[None])
    basis = mod.basis_matrix(GRID)
    draws = bands.draw_curves(mean, cov, basis, n_sims, seed=rng)
    curves = mod.evaluate(mean.reshape(len(exog), mod.n_control, 3))
    return bands.band_from_draws(curves, draws, GRID, level=0.95, kind="simultaneous")


def run(n_sets, seed, n_reg=20, n_sparse=4, n_new=20, n_sims=2000, tails=None):
    rng = np.random.default_rng(seed)
    hits = {k: np.zeros(3) for k in KINDS}
    counts = dict.fromkeys(KINDS, 0)
    for _ in range(n_sets):
        sr, u, v, sp, reps = _study(rng, n_reg, n_sparse, tails)
        res = orr.MixedBezierRegression.from_formula("~ C(task)", sr,
                                                     groups=["subject", "subject:task"]).fit()
        rows, kinds, truth = [], [], []
        for i, r in zip(sp, reps):
            for task, what in ((0, "own cell"), (1, "new cell")):
                rows.append({"subject": f"S{i:02d}", "task": f"T{task}"})
                kinds.append(f"{r} trial{'s' if r == 2 else ''}, {what}")
                vv = v[i * 3] if task == 0 else _effects(rng, SV, n_new, tails)
                P = MU[task] + u[i] + vv + rng.multivariate_normal(np.zeros(3), SE, n_new)
                truth.append(SHAPE[None, :, None] * P[:, None, :])
        exog = pd.DataFrame(rows)
        bands_ = [res.prediction_band(exog, kind="simultaneous", people="known", n_sims=n_sims,
                                      seed=rng, within=False, cov_uncertainty=c) for c in (True, False)]
        bands_.append(_old_band(res, exog, n_sims, rng))
        for j, (kind, curves) in enumerate(zip(kinds, truth)):
            row = np.full(len(curves), j)
            hits[kind] += [b.contains(curves, row=row).mean() for b in bands_]
            counts[kind] += 1
        # new people: u, v and e afresh, one band
        t0 = pd.DataFrame({"task": ["T0"]})
        P = (MU[0] + _effects(rng, SU, n_new, tails) + _effects(rng, SV, n_new, tails)
             + rng.multivariate_normal(np.zeros(3), SE, n_new))
        curves = SHAPE[None, :, None] * P[:, None, :]
        got = [res.prediction_band(t0, kind="simultaneous", n_sims=n_sims, seed=rng, within=False,
                                   cov_uncertainty=c).contains(curves).mean() for c in (True, False)]
        hits["new person"] += got + [got[1]]
        counts["new person"] += 1
    print(f"known-person bands: {n_sets} studies ({n_reg} people x 3 tasks x 2 replicates + "
          f"{n_sparse} sparse people), {n_new} new trials per sparse person and condition, "
          f"{'Gaussian' if tails is None else f't({tails})'} person and cell effects; whole-curve "
          f"coverage of the 95% simultaneous band (Monte-Carlo SE about "
          f"{100 * np.sqrt(0.05 * 0.95 / (n_sets * n_sparse / 2)):.1f}% or less; new people "
          f"{100 * np.sqrt(0.05 * 0.95 / n_sets):.1f}% or less); columns: default (t, df for the "
          f"covariances' error) / covariances plugged in / BLUPs plugged in (earlier)")
    out = {}
    for kind in KINDS:
        c = hits[kind] / counts[kind]
        out[kind] = c
        print(f"  {kind:20}: {100 * c[0]:5.1f}%  {100 * c[1]:5.1f}%  {100 * c[2]:5.1f}%", flush=True)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=200, help="simulated studies")
    ap.add_argument("--n-sims", type=int, default=2000, help="draws per band")
    ap.add_argument("--tails", type=float, default=None, help="t df of person and cell effects")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    run(a.n, a.seed, n_sims=a.n_sims, tails=a.tails)
    print(f"  ({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
