"""How often the one-standard-error rule picks the true model (issue 23's ``preferred_model``).

Synthetic studies with a known truth: ``--people`` people x 3 tasks x 3
replicates, degree-2 curves (one control point, exact Bezier curves on 11
points) with a task effect (task means ``effect`` x the trial sd apart on each
coordinate), person effects and trial noise (equal variances), and a trial
covariate ``x`` that is pure noise.  Candidates: ``~ 1`` (under-fitted),
``~ C(task)`` (the truth), ``~ C(task) + x`` and ``~ C(task) * x``
(over-fitted), each at d = 2 (the truth) and d = 3 (over-fitted), compared
by ``compare_models(..., cv="subject")`` (leave one person out) and
:func:`orientreg.diagnostics.preferred_model` (its default: cross-validated
median maximum error, paired bootstrap over the people, 1000 resamples).
Counted: the share of studies in which the choice is the truth, under-fitted,
or over-fitted (more parameters or a higher degree), beside the lowest-error
row (the rule without its one standard error).

Run from the repository root::

    PYTHONPATH=. python benchmarks/bench_preferred_model.py --n 200
"""

import argparse
import time

import numpy as np
import pandas as pd

from orientreg.diagnostics import compare_models, preferred_model
from orientreg.residuals import SlerpResiduals

GRID = np.linspace(0.0, 1.0, 11)
B1 = 2.0 * GRID * (1.0 - GRID)
SD = 0.05  # trial and person sd per coordinate
MODELS = {"null": "~ 1", "task": "~ C(task)", "task + x": "~ C(task) + x", "task * x": "~ C(task) * x"}
TRUTH = ("~ C(task)", 2)


def study(rng, n_people, effect):
    s, t, _ = (a.ravel() for a in np.meshgrid(np.arange(n_people), np.arange(3), np.arange(3),
                                              indexing="ij"))
    task_mean = effect * SD * np.array([[-1.0, 0.0, 1.0]]).T * np.ones((1, 3))
    P = (np.array([0.05, 0.4, 0.1]) + task_mean[t] + rng.normal(0, SD, (n_people, 3))[s]
         + rng.normal(0, SD, (len(s), 3)))
    trials = pd.DataFrame({"subject": s, "task": t, "x": rng.normal(size=len(s))})
    return SlerpResiduals(B1[None, :, None] * P[:, None, :], t=GRID, trials=trials)


def classify(formula, degree, n_params):
    if (formula, degree) == TRUTH:
        return "truth"
    return "under-fitted" if n_params < 3 else "over-fitted"


def run(n_sets, seed, n_people, effect):
    rng = np.random.default_rng(seed)
    counts = {"rule": {}, "lowest error": {}}
    t0 = time.process_time()
    for _ in range(n_sets):
        tab = compare_models(study(rng, n_people, effect), MODELS, degrees=(2, 3), cv="subject")
        choice = preferred_model(tab)
        best = choice.best
        for how, (f, d, k) in (("rule", (choice.formula, choice.degree, choice.n_params)),
                               ("lowest error", (best["formula"], int(best["degree"]),
                                                 int(best["n_params"])))):
            c = classify(f, d, k)
            counts[how][c] = counts[how].get(c, 0) + 1
    print(f"{n_sets} studies of {n_people} people x 3 tasks x 3 replicates, task effect {effect:g} "
          f"trial sd ({time.process_time() - t0:.0f} s CPU, seed {seed}; MC SE <= "
          f"{100 * np.sqrt(0.25 / n_sets):.1f}%)", flush=True)
    for how, c in counts.items():
        cells = "  ".join(f"{k} {100 * c.get(k, 0) / n_sets:5.1f}%"
                          for k in ("truth", "under-fitted", "over-fitted"))
        print(f"  {how:13}: {cells}", flush=True)
    return counts


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--people", type=int, default=10)
    ap.add_argument("--effects", type=float, nargs="+", default=[0.5, 2.0])
    a = ap.parse_args(argv)
    for e in a.effects:
        run(a.n, a.seed, a.people, e)


if __name__ == "__main__":
    main()
