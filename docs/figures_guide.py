"""Figures and computed sentences of the getting-started, mixed, bands and large pages.

The large page's comparison runs :mod:`orientreg.dask` (the docs extra includes
the dask extra's packages) on the synchronous scheduler, a few seconds.

Computed from the current code when the documentation is built, like
``figures.py``: the pages' ``.. plot::`` directives call the ``fig_*``
functions, and ``conf.py`` calls :func:`write_tables`, which writes the
sentences that state what a figure shows (``_generated/guide_*.inc``).  Every
function works on the embedded synthetic grasp study, prepared once per build
(:func:`figures_curvetest.residuals`, 50 points, the trials' own speeds).
"""

import functools
import os

import numpy as np

from figures_curvetest import residuals

#: The held-out person of the bands page and the task its band is drawn for.
BAND_SEED = 3


# ---------------------------------------------------------------- getting started
def _one_task():
    sr = residuals()
    task = sr.trials["task"].value_counts().index[0]
    return sr.select(sr.trials["task"] == task)


def fig_gs_residuals():
    """``plotting.plot_residuals(one_task)`` of the getting-started page."""
    from orientreg import plotting

    return plotting.plot_residuals(_one_task())


def fig_gs_speed_profiles():
    from orientreg import plotting

    return plotting.plot_speed_profiles(residuals())


def fig_gs_control_points():
    from orientreg import plotting

    return plotting.plot_control_points(residuals(), by="block", degree=2)


@functools.lru_cache(maxsize=1)
def _gs_prediction():
    """The getting-started page's prediction: the null model, its start and end."""
    import orientreg as orr
    from orientreg import quaternion as oq

    sr = residuals()
    null = orr.BezierRegression.from_formula("~ 1", data=sr, degree=2).fit()
    start, end = oq.expmap([0.0, 0.0, 0.2]), oq.expmap([0.4, -0.8, 0.3])
    exog = sr.trials.iloc[:1]
    q = null.predict_trajectory(exog, start, end, n_frames=50)
    sims = null.simulate(exog, start, end, n_sims=200, seed=1, n_frames=50)
    return q[0], sims[:, 0]


def fig_gs_prediction():
    from orientreg import plotting

    q, sims = _gs_prediction()
    return plotting.plot_prediction(q, sims)


def prediction_below_band_rst(mean, sims, t=0.5):
    """Why the prediction runs along the lower edge of its own bands, in numbers.

    Both panels of ``plot_prediction`` draw a *size* (an angle, never
    negative).  At ``t`` this compares the size of the prediction, the median
    size of the simulations, and the size of the simulations' *mean* rotation
    vector (relative to the start): the last equals the first when the
    simulations scatter about the prediction, while the median size is larger.
    """
    from orientreg import quaternion as oq

    k = int(round(t * (len(mean) - 1)))
    v_mean = oq.logmap(oq.qmul(oq.qconj(mean[0]), mean[k]))
    v_sims = oq.logmap(oq.qmul(oq.qconj(sims[:, 0]), sims[:, k]))
    size = np.linalg.norm(v_sims, axis=1)
    below = float(np.mean(size > np.linalg.norm(v_mean)))
    return (
        f"Why the prediction (black) runs along the lower edge of its own bands: both "
        f"panels draw a size, an angle that is never negative.  The simulations scatter "
        f"about the prediction in all three directions, and the size of a scattered "
        f"rotation is larger than the size of the rotation it scatters about.  At "
        f"relative time {t:g} the prediction is {np.linalg.norm(v_mean):.3f} rad from "
        f"the start; the simulations' median is {np.median(size):.3f} rad, and "
        f"{below:.0%} of them are farther, yet their *mean* rotation vector is "
        f"{np.linalg.norm(v_sims.mean(axis=0)):.3f} rad from the start, next to the "
        f"prediction.  The bands are quantiles of the simulations' sizes, not an "
        f"interval about the prediction; to see the scatter about the prediction, "
        f"plot the tangent-space curves (:func:`~orientreg.plotting.plot_band`, as on "
        f"the :doc:`bands` page), where the mean lies inside its bands.\n")


# ---------------------------------------------------------------------- mixed
@functools.lru_cache(maxsize=1)
def _control_points():
    import orientreg as orr

    sr = residuals()
    model = orr.BezierRegression.from_formula("~ 1", data=sr, degree=2)
    return sr.trials, model.endog


def fig_mixed_people():
    """Each trial's control point against its person's height: 20 heights, not 1088."""
    import matplotlib.pyplot as plt

    trials, P = _control_points()
    fig, axes = plt.subplots(1, 3, figsize=(12.0, 3.6), sharey=True)
    people = trials.groupby("subject", sort=True)
    order = np.argsort(people["height"].first().to_numpy())
    for c, ax in zip(("P1_x", "P1_y", "P1_z"), axes):
        ax.scatter(trials["height"], P[c], s=4, color="0.6", alpha=0.5, lw=0,
                   label="one trial")
        means = P[c].groupby(trials["subject"].to_numpy()).mean()
        h = people["height"].first()
        ax.plot(h.to_numpy()[order], means.loc[h.index].to_numpy()[order], "o", color="C3",
                ms=5, label="the person's mean")
        ax.set_title(c)
        ax.set_xlabel("height of the trial's person (m)")
    axes[0].set_ylabel("control point (rad)")
    axes[0].legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return fig


def mixed_people_rst():
    trials, P = _control_points()
    n_people = trials["subject"].nunique()
    within = P.groupby(trials["subject"].to_numpy()).transform("mean")
    share = float(((within - P.mean()) ** 2).to_numpy().sum() / ((P - P.mean()) ** 2).to_numpy().sum())
    return (f"The {len(trials)} trials sit at {n_people} heights, one per person; the "
            f"person means (red) carry {share:.0%} of the control points' variance about "
            f"their overall mean (computed when this page was built).  A test of height "
            f"has {n_people} values to go on, whatever the number of trials.\n")


# ---------------------------------------------------------------------- bands
@functools.lru_cache(maxsize=1)
def _band_fit():
    """The null model ``~ 1``, d = 2, fitted without one person; that person's curves."""
    import orientreg as orr

    sr = residuals()
    people = np.sort(sr.trials["subject"].unique())
    held = people[BAND_SEED % len(people)]
    out = (sr.trials["subject"] == held).to_numpy()
    train, test = sr.select(~out), sr.select(out)
    task = None
    curves = test.tangent
    res = orr.BezierRegression.from_formula("~ 1", data=train, degree=2).fit()
    new = test.trials.iloc[:1]
    bands = {kind: res.prediction_band(new, level=0.95, kind=kind, n_sims=2000, seed=1)
             for kind in ("pointwise", "simultaneous")}
    return held, task, curves, bands


def fig_band():
    import matplotlib.pyplot as plt
    from orientreg import plotting

    held, task, curves, bands = _band_fit()
    fig, axes = plt.subplots(1, 3, figsize=(12.0, 3.6))
    plotting.plot_band(bands["simultaneous"], curves=curves, ax=axes, cone=False, color="C0",
                       alpha=0.25, title=f"95% bands of the null model for a new person ({held}), and their trials")
    for c, ax in enumerate(axes):
        b = bands["pointwise"]
        ax.plot(b.t, b.lower[0, :, c], color="C1", lw=1.0, ls="--")
        ax.plot(b.t, b.upper[0, :, c], color="C1", lw=1.0, ls="--",
                label="95% pointwise" if c == 0 else None)
    axes[0].legend(loc="best", fontsize=8)
    return fig


def band_rst():
    held, task, curves, bands = _band_fit()
    inside = {k: b.contains(curves, row=np.zeros(len(curves), dtype=int)) for k, b in bands.items()}
    return (f"Person {held} was left out of the fit; of their {len(curves)} trials, "
            f"{int(np.sum(inside['simultaneous']))} lie inside the 95% "
            f"simultaneous band at every time and coordinate, "
            f"{int(np.sum(inside['pointwise']))} inside the pointwise one (computed when "
            f"this page was built; the coverage over all people is in the table below).\n")


def write_tables(outdir):
    """Write the computed sentences the pages include."""
    os.makedirs(outdir, exist_ok=True)
    q, sims = _gs_prediction()
    pieces = {
        "guide_prediction.inc": prediction_below_band_rst(q, sims),
        "guide_mixed.inc": mixed_people_rst(),
        "guide_band.inc": band_rst(),
        "guide_large.inc": large_rst(),
    }
    for name, text in pieces.items():
        with open(os.path.join(outdir, name), "w", encoding="utf-8") as fh:
            fh.write(text)


# ---------------------------------------------------------------------- large
#: Partition counts of the large page's comparison.
PARTITIONS = (1, 4, 16)


@functools.lru_cache(maxsize=1)
def _dask_tables():
    """Table 1 in memory and on dask (synchronous scheduler) for each partition count."""
    import dask.dataframe as dd

    import orientreg as orr
    from orientreg import dask as odk

    d = orr.datasets.grasp.load()
    ts = orr.TrajectorySet.from_frame(d.trajectories, trials=d.trials)
    kw = dict(subject="subject", task="task", degrees=(2, 3, 4), cv="subject")
    memory = orr.error_table(ts, **kw)
    on_dask = {}
    with odk.scheduler("synchronous"):
        for p in PARTITIONS:
            dts = odk.from_dask_dataframe(dd.from_pandas(d.trajectories, npartitions=p),
                                          trials=d.trials)
            on_dask[p] = dts.error_table(**kw)
    return memory, on_dask


def _cells(tab):
    """The finite cells of the in-sample and cross-validated frames, labelled."""
    out = {}
    for which, frame in (("", tab.frame), (" (CV)", tab.cv_frame)):
        for row in frame.index:
            for col in frame.columns:
                v = frame.loc[row, col]
                if np.isfinite(v):
                    out[f"{row}{'' if col == 'Error' else ', ' + col}{which}"] = float(v)
    return out


def fig_large_same_numbers():
    import matplotlib.pyplot as plt

    memory, on_dask = _dask_tables()
    ref = _cells(memory)
    names = list(ref)
    floor = 1e-19
    fig, ax = plt.subplots(figsize=(12.0, 3.8))
    x = np.arange(len(names))
    for i, p in enumerate(PARTITIONS):
        got = _cells(on_dask[p])
        diff = np.array([abs(got[n] - ref[n]) for n in names])
        ax.semilogy(x + (i - 1) * 0.2, np.maximum(diff, floor), "o", ms=4, color=f"C{i}",
                    label=f"{p} partition{'s' if p > 1 else ''}")
    ax.axhline(1e-10, color="C3", ls="--", lw=1, label="the tests' tolerance (1e-10)")
    ax.axhline(np.finfo(float).eps, color="0.4", ls=":", lw=1, label="machine epsilon")
    ax.axhline(floor, color="0.8", lw=6, zorder=0)
    ax.text(len(names) - 0.5, floor * 3, "identical", ha="right", va="bottom", fontsize=8,
            color="0.3")
    ax.set_xticks(x)
    ax.set_xticklabels(names, rotation=75, ha="right", fontsize=7)
    ax.set_ylabel("|dask - in memory| (rad)")
    ax.set_ylim(floor / 3, 1e-8)
    ax.legend(fontsize=8, ncol=4, loc="upper left")
    fig.tight_layout()
    return fig


def large_rst():
    memory, on_dask = _dask_tables()
    ref = _cells(memory)
    worst = max(abs(_cells(on_dask[p])[n] - ref[n]) for p in PARTITIONS for n in ref)
    same = sum(_cells(on_dask[p])[n] == ref[n] for p in PARTITIONS for n in ref)
    total = len(ref) * len(PARTITIONS)
    return (f"Computed when this page was built, on the synthetic grasp study (1088 trials, "
            f"the frames split into {', '.join(map(str, PARTITIONS))} partitions, the "
            f"synchronous scheduler): {same} of {total} cells equal the in-memory ones "
            f"exactly, and the largest difference is {worst:.1e} rad.\n")
