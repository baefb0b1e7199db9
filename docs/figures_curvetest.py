"""Figures and tables of the "where in the movement" page (``curvetest.rst``).

Computed from the current code at build time, like ``figures.py``: ``conf.py``
calls :func:`write_tables`, which writes ``_generated/curvetest_*.inc``, and the
page's ``.. plot::`` directives call the ``fig_*`` functions.  The analyses run
once per build (about 10 s; :func:`analyses` caches them).
"""

import functools
import os

from rst_table import list_table

N_PERM = 1000
SEED = 17
NUISANCE = "~ C(pod) + C(block)"
PERSON = "~ C(pod) + C(block) + C(subject)"


@functools.lru_cache(maxsize=1)
def residuals():
    import orientreg as orr

    d = orr.datasets.grasp.load()
    ts = orr.TrajectorySet.from_frame(d.trajectories, trials=d.trials)
    return ts.slerp_residuals(n_points=50)


def _with_trial_ids(sr):
    """The curves with a column naming each trial, to show the earlier one-trial-cells scheme."""
    import numpy as np
    from orientreg.residuals import SlerpResiduals

    return SlerpResiduals(sr.tangent, t=sr.t, trials=sr.trials.assign(trial_id=np.arange(sr.n_trials)),
                          copy=False)


@functools.lru_cache(maxsize=1)
def analyses():
    import orientreg as orr

    sr = residuals()
    out = {}
    runs = {
        "pod": (NUISANCE, "C(pod)", None),
        "pod_subject": (PERSON, "C(pod)", "subject"),
        "pod_task": (PERSON, "C(pod)", ["subject", "subject:task"]),
        "pod_trials": (PERSON, "C(pod)", ["subject", "subject:trial_id"]),
        "height": (NUISANCE + " + height", "height", None),
        "height_subject": (NUISANCE + " + height", "height", "subject"),
    }
    ids = _with_trial_ids(sr)
    for key, (f, term, g) in runs.items():
        out[key] = orr.curve_test(ids, f, term, groups=g, n_perm=N_PERM, seed=SEED)
    out["posthoc"] = orr.curve_posthoc(sr, PERSON, "C(pod)", groups="subject",
                                       n_perm=N_PERM, seed=SEED)
    fit = orr.BezierRegression.from_formula(PERSON, sr, degree=4).fit()
    out["fit"] = fit
    for a, b in (("high", "low"), ("high", "mid"), ("low", "mid")):
        for band in ("scheffe", "max-t"):
            out[("cc", a, b, band)] = fit.contrast_curve({"C(pod)": [a, b]}, band=band)
    return out


def _runs_text(df):
    if not len(df):
        return "none"
    return "; ".join(f"{s:.2f}-{e:.2f}" for s, e in df[["start", "end"]].to_numpy())


# ---------------------------------------------------------------------- tables
def tests_rst(a):
    rows = []
    for key in ("pod", "pod_trials", "pod_subject", "pod_task", "height", "height_subject"):
        r = a[key]
        perm = {"trial": "trials", "within": "trials within subject",
                "between": "subjects",
                "cell": f"{r.n_units} cells ({str(r.cells).split(' (')[0]}) within subject"}[r.level]
        clusters = "; ".join(f"{c.start:.2f}-{c.end:.2f} (p {c.pvalue:.3f})"
                             for c in r.clusters.itertuples()) or "none"
        rows.append([f"``{r.term}`` in ``{r.formula}``", perm, f"{r.critical:.1f}",
                     f"{r.statistic.max():.1f}", f"{r.pvalue:.3f}", clusters])
    return list_table(["Test", "Permuted", "Critical", "Max", "p (global)", "Clusters (cluster-mass p)"],
                       rows, widths=(34, 16, 10, 8, 10, 22))


def posthoc_rst(a):
    ph = a["posthoc"]
    rows = []
    for r in ph.pairs.itertuples():
        cl = ph.clusters[(ph.clusters.level_a == r.level_a) & (ph.clusters.level_b == r.level_b)]
        perm = _runs_text(cl)
        sch = _runs_text(a[("cc", r.level_a, r.level_b, "scheffe")].intervals)
        mt = _runs_text(a[("cc", r.level_a, r.level_b, "max-t")].intervals)
        rows.append([f"{r.level_b} - {r.level_a}", f"{r.max:.1f}", f"{r.pvalue:.3f}", perm, sch, mt])
    return list_table(["Pair", "Max T2", "p (FWE)", "Permutation clusters",
                        "Scheffe band excludes 0", "max-t band excludes 0"],
                       rows, widths=(14, 10, 10, 22, 22, 22))


def numbers_rst(a):
    ph = a["posthoc"]
    cc = a[("cc", "high", "mid", "scheffe")]
    lines = [
        f".. |ph_critical| replace:: {ph.critical:.1f}",
        f".. |scheffe_crit| replace:: {cc.critical:.1f}",
        f".. |scheffe_dim| replace:: {cc.df_scheffe}",
        f".. |pt_crit| replace:: {a[('cc', 'high', 'mid', 'max-t')].critical:.1f}",
        f".. |n_perm| replace:: {N_PERM}",
    ]
    return "\n".join(lines) + "\n"


def write_tables(outdir):
    os.makedirs(outdir, exist_ok=True)
    a = analyses()
    for name, fn in (("curvetest_tests", tests_rst), ("curvetest_posthoc", posthoc_rst),
                     ("curvetest_numbers", numbers_rst)):
        with open(os.path.join(outdir, f"{name}.inc"), "w") as fh:
            fh.write(fn(a))


# --------------------------------------------------------------------- figures
def fig_pod():
    return analyses()["pod_task"].plot()


#: Null rates (%) of ``benchmarks/bench_curvetest.py split --n 400`` (12 people,
#: 6 tasks x 2 replicates, equal person, person x task and trial variation,
#: 199 permutations), by scheme and design; see the "Checked by simulation" section.
SPLIT_NULL = {
    "Gaussian,\nbalanced": {"subject (cells from pod)": 5.0, "subject / subject:task": 3.8,
                            "trials within subject (before)": 36.5},
    "Gaussian, 25%\ntrials dropped": {"subject (cells from pod)": 6.0, "subject / subject:task": 5.0,
                                      "trials within subject (before)": 20.0},
    "t(4) person and\ncell effects": {"subject (cells from pod)": 4.5, "subject / subject:task": 4.0,
                                      "trials within subject (before)": 36.2},
}


def fig_split_null():
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3), layout="constrained")
    designs = list(SPLIT_NULL)
    schemes = list(next(iter(SPLIT_NULL.values())))
    w = 0.8 / len(schemes)
    for j, s in enumerate(schemes):
        ax.bar([i + j * w for i in range(len(designs))], [SPLIT_NULL[d][s] for d in designs],
               width=w, label=s)
    ax.axhspan(3, 7, color="0.9", zorder=0, label="target 3-7%")
    ax.axhline(5, color="k", lw=0.5)
    ax.set_xticks([i + w * (len(schemes) - 1) / 2 for i in range(len(designs))], designs)
    ax.set_ylabel("null rate at 5% (%)")
    ax.set_yscale("symlog", linthresh=10)
    ax.legend(fontsize="small")
    return fig


def fig_height():
    import matplotlib.pyplot as plt

    a = analyses()
    fig = plt.figure(figsize=(10, 3.4), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    a["height"].plot(ax=axes[0], effect=False)
    a["height_subject"].plot(ax=axes[1], effect=False)
    axes[0].set_title("height: trials permuted")
    axes[1].set_title("height: subjects permuted")
    return fig


def fig_posthoc():
    return analyses()["posthoc"].plot()


def fig_contrast():
    return analyses()[("cc", "high", "mid", "max-t")].plot()
