"""Two checkouts of orientreg in one process: the Table 1 run of each, alternated.

The machine's speed changes from one minute to the next (``docs/benchmarks.rst``),
so a before/after figure is read from pairs of runs made a few milliseconds
apart: both versions are imported side by side (each keeps its own modules),
their tables are checked equal to the bit, then ``from_frame`` +
``error_table(ts, cv="subject")`` of each is timed (CPU) in alternation.
From the repository root::

    python benchmarks/ab_table1.py --before /path/to/old/checkout --trials 1088 --pairs 40

``--after`` defaults to this checkout.  Prints the medians of both and the
median (and quartiles) of the paired ratios after / before.
"""

import argparse
import importlib
import os
import sys
import time

import numpy as np
import pandas as pd

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from study import make_study  # noqa: E402


def _load(root):
    """orientreg's trajectory and diagnostics modules from ``root``, with all its modules."""
    for k in [k for k in sys.modules if k == "orientreg" or k.startswith("orientreg.")]:
        del sys.modules[k]
    sys.path.insert(0, root)
    try:
        T = importlib.import_module("orientreg.trajectory")
        D = importlib.import_module("orientreg.diagnostics")
    finally:
        sys.path.remove(root)
    return T, D, {k: v for k, v in sys.modules.items()
                  if k == "orientreg" or k.startswith("orientreg.")}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--before", required=True, help="checkout of the old version")
    p.add_argument("--after", default=os.path.dirname(HERE), help="default: this checkout")
    p.add_argument("--trials", type=int, default=1088)
    p.add_argument("--pairs", type=int, default=40)
    a = p.parse_args(argv)
    frame, trials = make_study(a.trials)
    versions = {"before": _load(a.before), "after": _load(a.after)}

    def run(v):
        T, D, mods = versions[v]
        sys.modules.update(mods)  # what the version imports at call time, its own
        return D.error_table(T.TrajectorySet.from_frame(frame, trials=trials), cv="subject")

    old, new = run("before"), run("after")
    for attr in ("frame", "distances", "cv_distances"):
        pd.testing.assert_frame_equal(getattr(old, attr), getattr(new, attr), check_exact=True)
    print("tables and per-trial distances equal to the bit")
    cpu = {"before": [], "after": []}
    for i in range(a.pairs):
        for v in ("before", "after") if i % 2 == 0 else ("after", "before"):
            c0 = time.process_time()
            run(v)
            cpu[v].append(time.process_time() - c0)
    b, n = np.array(cpu["before"]), np.array(cpu["after"])
    r = n / b
    print(f"{a.trials} trials, {a.pairs} pairs, load {os.getloadavg()[0]:.2f}: before median "
          f"{1e3 * np.median(b):.2f} ms, after {1e3 * np.median(n):.2f} ms CPU; paired ratio "
          f"after / before {np.median(r):.3f} (IQR {np.quantile(r, 0.25):.3f}-"
          f"{np.quantile(r, 0.75):.3f})")


if __name__ == "__main__":
    main()
