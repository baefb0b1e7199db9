"""Monte Carlo coverage of a band calibrated on few simulated curves (issues 28 and 27).

``bands.band_from_draws`` takes its limits as order statistics chosen for a new
draw: pointwise the values of rank ``floor((n + 1)(1 - level) / 2)`` and ``n + 1``
minus it, so that a new curve from the draws' law is inside a pointwise band with
probability exactly ``1 - 2 floor((n + 1)(1 - level) / 2) / (n + 1) >= level``
(distribution-free); simultaneous the value of rank ``ceil((n + 1) level)`` of
the draws' maxima, each draw studentised by the root mean square of the other
draws (leave-one-out), as a new curve is by all of them.  It refuses fewer draws
than ``bands.fewest_draws`` (39 pointwise / 19 simultaneous at 95%).

This script measures the share of new curves inside, with Gaussian curves of
known law (3 independent coordinates, 21 grid points), for that rule and, in
the same run, for the rule the package used before (``np.quantile``'s
interpolated quantiles, each draw studentised by the root mean square of all
draws including itself), written out here.

    python benchmarks/bench_band_draws.py [--reps 400] [--new 200]

The table in docs/input_handling.rst came from ``--reps 200 --new 100``.
"""

import argparse

import numpy as np

from orientreg.bands import band_from_draws, fewest_draws


def interpolated_band(draws, level, kind):
    """The earlier rule: (lower, upper) of shape (n_points, 3) for one row of draws (n, n_points, 3)."""
    if kind == "pointwise":
        return np.quantile(draws, [(1 - level) / 2, (1 + level) / 2], axis=0)
    sd = np.sqrt(np.mean(draws ** 2, axis=0))
    stat = np.abs(draws[:, 1:-1]) / sd[1:-1]
    c = np.quantile(stat.reshape(len(draws), -1).max(axis=1), level)
    return -c * sd, c * sd


def coverage(n, level, kind, reps, new, seed=0):
    """Mean share of new curves inside (pointwise: of their values) for both rules, with se."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, 21)
    shape = np.sin(np.pi * t)[None, None, :, None] + 0.2  # not zero at the ends
    inside = {"order statistics": [], "interpolated": []}
    for _ in range(reps):
        draws = shape * rng.normal(size=(n, 1, 21, 3))
        band = band_from_draws(np.zeros((1, 21, 3)), draws, t, level=level, kind=kind)
        fresh = shape[0] * rng.normal(size=(new, 21, 3))
        lims = {"order statistics": (band.lower[0], band.upper[0]),
                "interpolated": interpolated_band(draws[:, 0], level, kind)}
        for rule, (lo, hi) in lims.items():
            ok = (fresh >= lo) & (fresh <= hi)
            if kind == "simultaneous":  # the whole interior curve at once
                ok = ok[:, 1:-1].reshape(new, -1).all(axis=1)
            inside[rule].append(ok.mean())
    return {rule: (float(np.mean(v)), float(np.std(v) / np.sqrt(reps))) for rule, v in inside.items()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=400)
    ap.add_argument("--new", type=int, default=200)
    args = ap.parse_args(argv)
    print(f"{'level':>6} {'kind':>12} {'n_sims':>7} {'order stats':>11} {'(se)':>6} "
          f"{'exact':>6} {'interpolated':>12} {'(se)':>6}")
    for level in (0.9, 0.95):
        for kind in ("pointwise", "simultaneous"):
            need = fewest_draws(level, kind)
            for n in sorted({need, 40, 100, 200, 400}):
                if n < need:
                    continue
                c = coverage(n, level, kind, args.reps, args.new)
                lo = int(np.floor((n + 1) * (1 - level) / 2 + 1e-9))
                exact = f"{1 - 2 * lo / (n + 1):6.3f}" if kind == "pointwise" else f"{'':6}"
                (a, sa), (b, sb) = c["order statistics"], c["interpolated"]
                print(f"{level:6.2f} {kind:>12} {n:7d} {a:11.3f} {sa:6.3f} {exact} {b:12.3f} {sb:6.3f}")


if __name__ == "__main__":
    main()
