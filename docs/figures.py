"""Figures and tables of the documentation, computed from the current code.

The reproduction, datasets and timing pages show what the package gives *now* on the
embedded synthetic grasp study, so nothing is pasted by hand:

- ``conf.py`` calls :func:`write_tables` when the build starts; it writes
  reStructuredText fragments (``docs/_generated/*.inc``, not under version
  control) that the pages ``.. include::``;
- the pages' ``.. plot::`` directives (matplotlib's plot directive) call the
  ``fig_*`` functions, so the PNGs are drawn at build time too.

The analysis runs once per build (about 2 s; :func:`report` caches it).  As a
script, it writes the tables and the figures to a folder, to look at them
without building the docs::

    python docs/figures.py OUTDIR
"""

import functools
import os
import sys

import numpy as np

from rst_table import list_table

#: The paper's Table 1 (HuMoSim data: 1088 reaches, 20 subjects, 35 tasks).
PAPER_TABLE1 = {
    "Within Subject": {"Error": 0.125},
    "Between Subject": {"Error": 0.265},
    "Slerp - Empirical": {"Error": 0.397},
    "Slerp - Average": {"Error": 0.448},
    "Approximation": {"d = 2": 0.126, "d = 3": 0.083, "d = 4": 0.049},
    "Null": {"d = 2": 0.296, "d = 3": 0.371, "d = 4": 0.294},
    "Null Average": {"Error": 0.288},
    "Subject Predictor": {"d = 2": 0.281, "d = 3": 0.375, "d = 4": 0.298},
    "Task Predictor": {"d = 2": 0.251, "d = 3": 0.377, "d = 4": 0.278},
}
COLUMNS = ("Error", "d = 2", "d = 3", "d = 4")


@functools.lru_cache(maxsize=1)
def report():
    """The report of the synthetic study, cross-validated by subject and by task."""
    from orientreg.report import run_report

    return run_report(cv=("subject", "task"))


# ---------------------------------------------------------------------- figures
def fig_residuals_task():
    """The paper's Fig. 5 on the synthetic study."""
    return report().figure_residuals_task()


def fig_residuals_subject():
    """The paper's Fig. 6 on the synthetic study."""
    return report().figure_residuals_subject()


def fig_speed_profiles():
    return report().figure_speed_profiles()


def fig_control_points():
    return report().figure_control_points()


def fig_prediction():
    return report().figure_prediction()


# ----------------------------------------------------------------------- tables
def _cell(x):
    return "" if x is None or not np.isfinite(x) else f"{x:.3f}"


def table1_rst(rep):
    """Table 1: the synthetic study beside the paper, in sample."""
    frame = rep.table.frame
    rows = []
    for name in frame.index:
        paper = PAPER_TABLE1.get(name, {})
        row = [name]
        for col in COLUMNS:
            ours = frame.loc[name, col] if col in frame.columns else np.nan
            p = paper.get(col)
            if np.isfinite(ours) or p is not None:
                row.append(f"{_cell(ours)} ({p:.3f})" if p is not None else _cell(ours))
            else:
                row.append("")
        rows.append(row)
    return list_table(["Model"] + list(COLUMNS), rows, widths=(24, 19, 19, 19, 19))


def cv_rst(rep):
    """Cross-validated figures of the model rows beside the in-sample ones."""
    frame = rep.table.frame
    rows = []
    model_rows = [r for r in ("Null", "Null Average", "Subject Predictor", "Task Predictor")
                  if r in frame.index]
    header = ["Model", "in sample"] + [f"{lab}" for lab in ("leave one subject out",
                                                            "leave one task out")]
    for name in model_rows:
        for col in COLUMNS:
            v = frame.loc[name, col]
            if not np.isfinite(v):
                continue
            cvs = []
            for c in ("subject", "task"):
                w = rep.cv_tables[c].cv_frame.loc[name, col]
                cvs.append(_cell(w) if np.isfinite(w) else "n/a")
            label = name if col == "Error" else f"{name} ({col})"
            rows.append([label, _cell(v)] + cvs)
    return list_table(header, rows, widths=(34, 22, 22, 22))


def counts_rst(rep):
    c = rep.table.counts
    return ", ".join(f"{v} {k}" for k, v in c.items())


def manova_rst(rep):
    out = []
    for term, df in rep.manova.items():
        rows = [[stat, f"{r['Value']:.4f}", f"{r['Num DF']:.0f}", f"{r['Den DF']:.1f}",
                 f"{r['F Value']:.2f}", f"{r['Pr > F']:.3g}"] for stat, r in df.iterrows()]
        out.append(f"**{term}**\n")
        out.append(list_table(["Statistic", "Value", "Num DF", "Den DF", "F", "Pr > F"], rows))
    return "\n".join(out)


def null_rst(rep):
    P1 = ", ".join(f"{x:+.3f}" for x in rep.P1)
    axis = ", ".join(f"{x:+.3f}" for x in rep.tilt_axis)
    text = [
        f"The null model's control point is :math:`P_1 = ({P1})` rad, so at mid-time "
        f"the predicted trajectory is the slerp turned by :math:`\\exp(P_1/2)`: a tilt "
        f"of **{rep.tilt_angle:.3f} rad ({np.degrees(rep.tilt_angle):.1f} degrees)** "
        f"about the axis :math:`({axis})` of the arm frame.",
        "",
        "::",
        "",
    ]
    text += ["    " + line for line in rep.null.summary().as_text().splitlines()]
    return "\n".join(text) + "\n"


def speed_rst(rep):
    """The speed-profile model against the average profile, on the synthetic study.

    Each candidate gives every trial a profile on the grid; the figure is the
    median over trials of ``max_k |alpha_i(u_k) - profile(u_k)|`` (in sample),
    the paper's "median of maximum" criterion applied to the speed profiles.
    """
    from orientreg.speed import BetaSpeedProfile
    from orientreg.timing import SpeedProfileModel

    sr = rep.residuals
    A, u, trials = sr.alpha, sr.t, sr.trials

    def err(profiles):
        return float(np.median(np.max(np.abs(A - profiles), axis=1)))

    def beta_curves(a, b):
        return np.array([BetaSpeedProfile(ai, bi).alpha(u) for ai, bi in zip(a, b)])

    avg = A.mean(axis=0)
    errors = {"average": err(avg[None])}
    rows = [["average profile (one curve for all)", f"{errors['average']:.3f}"]]
    for formula in ("~ 1", f"~ C({rep.task})", f"~ C({rep.subject}) + C({rep.task})"):
        res = SpeedProfileModel.from_formula(formula, sr).fit()
        shape = res.predict(trials, which="shape")
        errors[formula] = err(beta_curves(shape["a"], shape["b"]))
        rows.append([f"speed model ``{formula}``, typical profile", f"{errors[formula]:.3f}"])
    # docs/timing.rst says: without covariates the two are close; with them the
    # model does better than the one average curve
    close = abs(errors["~ 1"] - errors["average"]) < 0.02
    better = errors[f"~ C({rep.task})"] < errors["average"]
    if not (close and better):
        raise RuntimeError(f"docs/timing.rst states what the data no longer show: {errors}")
    rows.append(["each trial's own Beta fit (the floor)",
                 f"{err(beta_curves(trials['beta_a'], trials['beta_b'])):.3f}"])
    typical = SpeedProfileModel.from_formula("~ 1", sr).fit().predict(trials.iloc[:1])[0]
    inner = np.linspace(0.005, 0.995, 199)
    text = [
        f"On the synthetic study ({len(trials)} trials, computed when these pages are "
        "built): median over trials of the maximum over the grid of "
        ":math:`|\\alpha_i(u_k) - \\text{profile}(u_k)|`, in sample.",
        "",
        list_table(["Profile given to every trial", "Median max error"], rows, widths=(70, 30)),
        f"The intercept-only model's typical profile is Beta({typical.a:.2f}, "
        f"{typical.b:.2f}), peak speed {float(typical.density(inner).max()):.2f} times the "
        f"mean speed; the average profile peaks at {float(np.gradient(avg, u).max()):.2f}.",
        "",
    ]
    return "\n".join(text)


def dataset_rst():
    from orientreg.datasets import grasp

    data = grasp.load()
    parts = [str(getattr(data, "DESCRLONG", "")).strip(), "",
             str(getattr(data, "NOTE", "")).strip(),
             "", f"*Source.* {str(getattr(data, 'SOURCE', '')).strip()}", "",
             f"*Licence.* {str(getattr(data, 'COPYRIGHT', '')).strip()}"]
    trials = data.trials
    if {"pod", "block", "thumb"} <= set(trials.columns):
        tab = (trials.groupby(["pod", "block"], sort=False)["thumb"]
               .apply(lambda s: ", ".join(sorted(s.unique()))))
        size = trials.groupby(["pod", "block"], sort=False).size()
        rows = [[pod, block, thumbs, str(int(size[(pod, block)]))]
                for (pod, block), thumbs in tab.items()]
        parts += ["", "The tasks performed (pod, block, thumb sides) and their trials:", "",
                  list_table(["Pod", "Block", "Thumb sides", "Trials"], rows)]
    return "\n".join(parts) + "\n"


def check_claims(rep):
    """Fail the build if the reproduction page's prose no longer matches the numbers.

    The page states the paper's orderings and that both MANOVA terms are
    significant; this checks them on the computed figures.
    """
    f = rep.table.frame
    err = f["Error"]
    d2 = f["d = 2"]
    approx = f.loc["Approximation", [c for c in COLUMNS[1:] if c in f.columns]].to_numpy()
    claims = {
        "within < between < slerp-empirical < slerp-average": (
            err["Within Subject"] < err["Between Subject"] < err["Slerp - Empirical"]
            < err["Slerp - Average"]),
        "approximation error falls with the degree": bool(np.all(np.diff(approx) < 0)),
        "subject and task predictors beat the null at d = 2": (
            d2["Task Predictor"] < d2["Null"] and d2["Subject Predictor"] < d2["Null"]),
        "both MANOVA terms significant at 5%": all(
            float(df.loc["Wilks' lambda", "Pr > F"]) < 0.05 for df in rep.manova.values())
        and len(rep.manova) == 2,
    }
    broken = [k for k, ok in claims.items() if not ok]
    if broken:
        raise RuntimeError(f"docs/reproduction.rst states what the data no longer show: {broken}")


def write_tables(outdir):
    """Write the fragments the pages include into ``outdir``; returns their paths."""
    os.makedirs(outdir, exist_ok=True)
    rep = report()
    check_claims(rep)
    pieces = {
        "table1.inc": table1_rst(rep),
        "cv.inc": cv_rst(rep),
        "counts.inc": counts_rst(rep) + "\n",
        "manova.inc": manova_rst(rep),
        "null.inc": null_rst(rep),
        "dataset.inc": dataset_rst(),
        "speed.inc": speed_rst(rep),
    }
    paths = []
    for name, text in pieces.items():
        path = os.path.join(outdir, name)
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)
        paths.append(path)
    return paths


def main(outdir):  # pragma: no cover - a convenience for authors
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for path in write_tables(outdir):
        print(path)
    for name in ("fig_residuals_task", "fig_residuals_subject", "fig_speed_profiles",
                 "fig_control_points", "fig_prediction"):
        fig = globals()[name]()
        path = os.path.join(outdir, name[4:] + ".png")
        fig.savefig(path, dpi=100)
        plt.close(fig)
        print(path)


if __name__ == "__main__":  # pragma: no cover
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    main(sys.argv[1] if len(sys.argv) > 1 else "figures")
