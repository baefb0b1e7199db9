"""Monte Carlo coverage of a band calibrated on few simulated curves (issue 28).

``bands.band_from_draws`` refuses fewer than ``1 / (1 - level)`` draws: below
that no draw lies beyond the simultaneous band's critical value, so the band
cannot be calibrated at all.  Above it the band exists but is narrow: a new
curve from the same distribution falls inside a pointwise band from ``n``
draws with expected probability ``level * (n - 1) / (n + 1)`` (order
statistics of ``n`` uniforms under ``np.quantile``'s linear interpolation;
distribution-free).  This script measures both kinds against that rule, with
Gaussian curves (known truth: 3 independent coordinates, 21 grid points).

    python benchmarks/bench_band_draws.py [--reps 400] [--new 200]

The table in docs/input_handling.rst came from --reps 100 --new 100.
"""

import argparse

import numpy as np

from orientreg.bands import band_from_draws


def coverage(n, level, kind, reps, new, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, 21)
    shape = np.sin(np.pi * t)[None, None, :, None] + 0.2  # not zero at the ends
    inside = []
    for _ in range(reps):
        draws = shape * rng.normal(size=(n, 1, 21, 3))
        band = band_from_draws(np.zeros((1, 21, 3)), draws, t, level=level, kind=kind)
        fresh = shape[0] * rng.normal(size=(new, 21, 3))
        if kind == "pointwise":  # one time and coordinate at a time
            ok = (fresh >= band.lower[0]) & (fresh <= band.upper[0])
            inside.append(ok.mean())
        else:
            inside.append(band.contains(fresh).mean())
    return float(np.mean(inside)), float(np.std(inside) / np.sqrt(reps))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=400)
    ap.add_argument("--new", type=int, default=200)
    args = ap.parse_args(argv)
    print(f"{'level':>6} {'kind':>12} {'n_sims':>7} {'covered':>8} {'(se)':>7} "
          f"{'level(n-1)/(n+1)':>17}")
    for level in (0.9, 0.95):
        need = int(np.ceil(1 / (1 - level) - 1e-9))
        for n in (need, 2 * need, 5 * need, 20 * need, 100 * need):
            for kind in ("pointwise", "simultaneous"):
                c, se = coverage(n, level, kind, args.reps, args.new)
                print(f"{level:6.2f} {kind:>12} {n:7d} {c:8.3f} {se:7.3f} "
                      f"{level * (n - 1) / (n + 1):17.3f}")


if __name__ == "__main__":
    main()
