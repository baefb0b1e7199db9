"""Stability of predictions beyond the training data (issue 30).

The paper prefers simple models because "stable extrapolation is an important
concern" (Faraway & Choe 2009, section 2).  This study moves the grasp study's
predictions out of its data two ways and records how the null, task and
body-size models answer:

``height``
    One task (its pod, block and thumb fixed), height from 1.2 to 2.4 m (the
    training people span about 1.52 to 1.93 m).  Per model and height: the
    leverage over the largest training leverage, the predicted residual
    curve's largest angle ``max_t |C(t)|``, and the pointwise 95% band
    (``prediction_band``, Gaussian control points with coefficient
    uncertainty plus bootstrapped within-curve deviations, 2000 draws, one
    call per height with the same seed): its widest point's width and the
    residual angle its curves reach there (``PredictionBand.reach``, the 95%
    quantile of ``|Z(t)|``), against
    ``orientreg.extrapolation.distortion_radius()``.  The body-size model is
    also fitted as the mixed model (people and person x task levels), whose
    coefficient uncertainty counts people rather than trials.
``cell``
    Every pod x block combination in turn removed from the training data
    (all its trials), the models fitted on the rest and asked for the
    removed combination: the null model, the additive task model
    ``~ C(pod) + C(block) + C(thumb)`` (the interaction model cannot estimate
    a combination it has not seen) and, for reference, the interaction model
    ``~ C(pod) * C(block) + C(thumb)`` fitted *with* the cell.  Per cell: the
    median over its trials of the max-over-time distance to the prediction
    (the paper's error), and the share of its curves inside the simultaneous
    95% band (fixed effects: trials given the covariates, no person level).

Run from the repository root (``PYTHONPATH=.``)::

    python benchmarks/bench_extrapolation.py                 # both parts, about 1 minute idle
    python benchmarks/bench_extrapolation.py --figures docs/_static
    python benchmarks/bench_extrapolation.py --parts height --n-sims 500

Prints the tables; ``--figures DIR`` writes ``extrapolation_height.png`` and
``extrapolation_cell.png`` there (the figures of ``docs/extrapolation.rst``).
"""

import argparse
import os
import time
import warnings

import numpy as np
import pandas as pd

import orientreg as orr
from orientreg import extrapolation as ex
from orientreg.datasets import grasp
from orientreg.mixed import MixedBezierRegression

MODELS = {"null": "~ 1", "task": "~ C(pod) * C(block) + C(thumb)", "body size": "~ height"}


def residuals():
    d = grasp.load()
    ts = orr.TrajectorySet.from_frame(d["trajectories"], trials=d["trials"])
    return ts.slerp_residuals()


def height_sweep(sr, heights, n_sims, seed):
    """Rows (model, height) of leverage ratio, predicted angle, band width and reach."""
    trials = sr.trials
    task = trials["task"].mode().iloc[0]
    base = trials[trials["task"] == task].iloc[[0]][["pod", "block", "thumb"]]
    rows = pd.concat([base] * len(heights), ignore_index=True)
    rows["height"] = heights
    out = []
    fits = {name: orr.BezierRegression.from_formula(f, sr).fit() for name, f in MODELS.items()}
    fits["body size, mixed"] = MixedBezierRegression.from_formula(
        MODELS["body size"], sr, groups=["subject", "subject:task"]).fit()
    for name, res in fits.items():
        e = res.extrapolation(rows)
        with ex.unchecked():  # the point is to go beyond the data
            curve = res.model.evaluate(res.predict(rows))
            # one call per row with the same seed: common random numbers, so that the
            # band's change with height is the model's, not Monte Carlo noise
            w = pd.concat([res.prediction_band(rows.iloc[[i]], n_sims=n_sims, seed=seed).widest()
                           for i in range(len(rows))])
        out.append(pd.DataFrame({
            "model": name, "height": heights,
            "leverage / max": (e.leverage["shape"] / e.max_leverage["shape"]).to_numpy(),
            "beyond": e.extrapolated.to_numpy(),
            "predicted angle": np.linalg.norm(curve, axis=-1).max(axis=1),
            "band width": w["width"].to_numpy(), "band angle": w["angle"].to_numpy(),
        }))
    return pd.concat(out, ignore_index=True), task


def cell_study(sr, n_sims, seed):
    """Rows (cell, model): error and band coverage of a held-out pod x block combination."""
    trials = sr.trials
    cells = trials[["pod", "block"]].drop_duplicates().itertuples(index=False)
    forms = {"null": "~ 1", "task (additive)": "~ C(pod) + C(block) + C(thumb)"}
    out = []
    for pod, block in cells:
        held = (trials["pod"] == pod) & (trials["block"] == block)
        test = sr.select(held.to_numpy())
        train = sr.select(~held.to_numpy())
        fits = {name: orr.BezierRegression.from_formula(f, train).fit() for name, f in forms.items()}
        fits["task (interaction, cell seen)"] = orr.BezierRegression.from_formula(
            MODELS["task"], sr).fit()
        for name, res in fits.items():
            rows = test.trials
            e = res.extrapolation(rows)
            with ex.unchecked():
                err = res.error(test)
                band = res.prediction_band(rows.iloc[[0]], n_sims=n_sims, seed=seed,
                                           kind="simultaneous")
            covered = band.contains(test.tangent, row=np.zeros(test.n_trials, dtype=int))
            out.append({"pod": pod, "block": block, "model": name, "trials": test.n_trials,
                        "flagged": float(e.extrapolated.mean()), "error": err,
                        "inside band": float(covered.mean())})
    return pd.DataFrame(out)


def figures(sweep, cells, task, directory, radius):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(directory, exist_ok=True)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), layout="constrained")
    colours = {"null": "0.2", "task": "tab:orange", "body size": "tab:blue",
               "body size, mixed": "tab:purple"}
    for name, g in sweep.groupby("model", sort=False):
        c = colours[name]
        axes[0].plot(g["height"], g["leverage / max"], color=c, label=name)
        axes[1].plot(g["height"], np.degrees(g["predicted angle"]), color=c, label=name)
        axes[2].plot(g["height"], np.degrees(g["band angle"]), color=c, label=name)
    lo, hi = sweep.attrs["range"]
    for ax in axes:
        ax.axvspan(lo, hi, color="0.9", zorder=0)
        ax.set_xlabel("height (m)")
    axes[0].axhline(1.0, color="k", lw=0.8, ls=":")
    axes[0].set(yscale="log", ylabel="leverage / largest training leverage",
                title="how far from the data")
    axes[1].set(ylabel="max_t |C(t)| (deg)", title="predicted residual")
    axes[2].axhline(np.degrees(radius), color="tab:red", lw=0.8, ls="--",
                    label="distortion radius")
    axes[2].set(ylabel="residual angle at widest point (deg)", title="95% band reach")
    axes[1].legend(fontsize="small", loc="lower left")
    axes[2].legend(handles=axes[2].lines[-1:], fontsize="small", loc="lower left")
    fig.suptitle(f"Task {task}: predictions for heights beyond the training people (shaded)")
    fig.savefig(os.path.join(directory, "extrapolation_height.png"), dpi=100)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
    order = list(dict.fromkeys(cells["model"]))
    for j, name in enumerate(order):
        g = cells[cells["model"] == name]
        x = np.arange(len(g)) + (j - 1) * 0.25
        axes[0].bar(x, np.degrees(g["error"]), width=0.25, label=name)
        axes[1].bar(x, g["inside band"], width=0.25, label=name)
    labels = [f"{p}/{b}" for p, b in cells.loc[cells["model"] == order[0], ["pod", "block"]].values]
    for ax in axes:
        ax.set_xticks(np.arange(len(labels)), labels, rotation=60, fontsize="small")
        ax.set_xlabel("held-out pod / block")
    axes[0].set(ylabel="median max-over-time error (deg)", title="error on the unseen combination")
    axes[1].axhline(0.95, color="k", lw=0.8, ls=":")
    axes[1].set(ylabel="share of curves inside", title="simultaneous 95% band")
    axes[0].legend(fontsize="small", loc="lower right", framealpha=0.9)
    fig.savefig(os.path.join(directory, "extrapolation_cell.png"), dpi=100)
    plt.close(fig)


def animation(sr, directory, seed):
    """The null model's prediction for one task's endpoints and four simulated reaches, as a GIF."""
    d = grasp.load()
    ts = orr.TrajectorySet.from_frame(d["trajectories"], trials=d["trials"])
    q = np.asarray(ts.quat)
    off = np.asarray(ts.offsets)
    start, end = q[off[0]], q[off[1] - 1]
    res = orr.BezierRegression.from_formula("~ 1", sr).fit()
    row = sr.trials.iloc[[0]]
    mean = res.predict_trajectory(row, start, end, n_frames=30)[0]
    sims = res.simulate(row, start, end, n_sims=4, seed=seed, n_frames=30)[:, 0]
    path = os.path.join(directory, "extrapolation_animation.gif")
    orr.plotting.animate([mean] + list(sims), path, fps=15, figsize=(3.6, 3.6), dpi=60,
                         labels=["prediction", "simulated", "", "", ""],
                         title="null model: hand in the arm frame")
    return path


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--parts", nargs="+", default=["height", "cell"], choices=["height", "cell"])
    p.add_argument("--n-sims", type=int, default=2000)
    p.add_argument("--n-heights", type=int, default=25)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--figures", default=None, help="directory for the PNG figures")
    args = p.parse_args(argv)
    t0, c0 = time.perf_counter(), time.process_time()
    sr = residuals()
    radius = ex.distortion_radius()
    print(f"distortion radius (1 deg of tangent distortion): {radius:.4f} rad = "
          f"{np.degrees(radius):.1f} deg")
    sweep = cells = task = None
    pd.set_option("display.width", 160)
    if "height" in args.parts:
        heights = np.round(np.linspace(1.2, 2.4, args.n_heights), 4)
        sweep, task = height_sweep(sr, heights, args.n_sims, args.seed)
        h = sr.trials["height"]
        sweep.attrs["range"] = (float(h.min()), float(h.max()))
        print(f"\nheight sweep, task {task}; training heights {h.min():.3f} to {h.max():.3f} m")
        show = sweep.copy()
        for c in ("predicted angle", "band width", "band angle"):
            show[c] = np.degrees(show[c]).round(2)
        print(show.round(3).to_string(index=False))
    if "cell" in args.parts:
        cells = cell_study(sr, args.n_sims, args.seed)
        print("\nheld-out pod x block combinations (error in degrees)")
        show = cells.copy()
        show["error"] = np.degrees(show["error"]).round(2)
        print(show.round(3).to_string(index=False))
        print("\nmedian over cells:")
        print(cells.groupby("model", sort=False)[["error", "inside band", "flagged"]].median()
              .assign(error=lambda f: np.degrees(f["error"])).round(3).to_string())
    if args.figures and sweep is not None and cells is not None:
        figures(sweep, cells, task, args.figures, radius)
        animation(sr, args.figures, args.seed)
        print(f"\nfigures written to {args.figures}")
    print(f"\n{time.perf_counter() - t0:.1f} s wall, {time.process_time() - c0:.1f} s CPU")


if __name__ == "__main__":
    with warnings.catch_warnings():
        main()
