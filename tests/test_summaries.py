"""Every summary of the package renders as text, HTML and LaTeX (statsmodels' three forms).

statsmodels' own ``Summary.as_latex`` merges the tables into the first and
raises ``ValueError`` when a later table has fewer cells a row (the mixed
model's variance components after the header); ``compat.Summary`` sets each
table by its own tabular.  Here each results class's summary, with the
header of :func:`orientreg._base.summary_header` where it has one.
"""

import re

import numpy as np
import pandas as pd
import pytest
from statsmodels.iolib import summary2
from statsmodels.iolib.summary import Summary

from orientreg.bezier import eval_bezier
from orientreg.coverage import prediction_coverage
from orientreg.curvetest import curve_posthoc, curve_test
from orientreg.diagnostics import ErrorTable
from orientreg.extrapolation import Extrapolation, training_summary
from orientreg.mixed import MixedBezierRegression
from orientreg.model import BezierRegression
from orientreg.residuals import SlerpResiduals
from orientreg.spherical import SphericalBezierRegression
from orientreg.timing import DurationModel, SpeedProfileModel
from orientreg.contrast import results_contrast_curve


def _people(n_people=6, per=8, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, 11)
    subject = np.repeat(np.arange(n_people), per)
    g = np.tile(["a", "b"], n_people * per // 2)
    P = 0.2 + rng.normal(0, 0.05, (n_people, 1, 3))[subject] + rng.normal(0, 0.02, (len(subject), 1, 3))
    Z = np.sin(np.pi * t)[None, :, None] * P
    Z[g == "b", :, 0] += 0.1 * np.sin(np.pi * t)
    return SlerpResiduals(Z, trials=pd.DataFrame({"subject": subject, "g": g}))


def _summaries():
    sr = _people()
    fixed = BezierRegression.from_formula("~ C(g)", sr).fit()
    # two grouping levels: the variance components have fewer columns than the header
    nested = sr.trials.assign(task=np.tile(np.repeat(["x", "y"], 2), len(sr.trials) // 4))
    sr2 = SlerpResiduals(sr.tangent, trials=nested)
    rng = np.random.default_rng(1)
    X = np.c_[np.ones(4), [1.0, 2.0, 3.0, 4.0]]
    new = np.array([[1.0, 2.5], [1.0, 7.0]])
    one = SlerpResiduals(eval_bezier(rng.normal([0.3, 0.1, 0.2], 0.03, (20, 1, 3)), 10))
    return {
        "fixed effects": (fixed, "BezierRegression Results"),
        "mv_test": (fixed.mv_test(), "MANOVA"),
        "mixed": (MixedBezierRegression.from_formula("~ C(g)", sr, groups="subject").fit(),
                  "Variance components"),
        "mixed, two levels": (MixedBezierRegression.from_formula(
            "~ C(g)", sr2, groups=["subject", "subject:task"]).fit(), "Variance components"),
        "spherical": (SphericalBezierRegression(one, np.ones(20)).fit(), "SphericalBezierRegression Results"),
        "curve test": (curve_test(sr, "~ C(g)", "C(g)", n_perm=39, seed=0), "C(g)"),
        "pairwise": (curve_posthoc(sr, "~ C(g)", "C(g)", n_perm=39, seed=0), "C(g)"),
        "contrast": (results_contrast_curve(fixed, {"C(g)": ["a", "b"]}), "Scheffe"),
        "error table": (ErrorTable(pd.DataFrame({"Error": [0.3]}, index=["Slerp"])),
                        "Slerp"),
        "extrapolation": (Extrapolation(pd.Index(["in", "out"]), [
            ("shape", training_summary(X), new, pd.DataFrame(new, columns=["x1", "x2"]))]),
            "Beyond the data"),
        "speed profile": (SpeedProfileModel.from_formula("~ 1", pd.DataFrame(
            {"beta_a": [2.0, 2.5, 3.0], "beta_b": [2.0, 2.0, 2.5]})).fit(), "log_a"),
        "duration": (DurationModel.from_formula("~ 1", pd.DataFrame(
            {"duration": [1.0, 1.5, 2.0, 1.2, 0.9, 1.1, 1.4, 1.3]})).fit(), "duration"),
        "coverage": (prediction_coverage("~ 1", sr, level=0.9, kind="simultaneous",
                                         n_sims=20), "whole curve"),
    }


@pytest.fixture(scope="module")
def summaries():
    return _summaries()


NAMES = ["fixed effects", "mv_test", "mixed", "mixed, two levels", "spherical", "curve test",
         "pairwise", "contrast", "error table", "extrapolation", "speed profile", "duration",
         "coverage"]


@pytest.mark.parametrize("name", NAMES)
def test_summary_renders_as_text_html_and_latex(summaries, name):
    obj, word = summaries[name]
    smry = obj.summary()
    assert isinstance(smry, (Summary, summary2.Summary))
    text, html, latex = smry.as_text(), smry.as_html(), smry.as_latex()
    esc = word.replace("_", r"\_")
    assert word in text and word in html and esc in latex
    assert "<table" in html
    # each tabular closed, and in the order opened
    envs = re.findall(r"\\(begin|end)\{tabular\}", latex)
    assert envs and envs == ["begin", "end"] * (len(envs) // 2)
    assert latex.count(r"\begin{center}") == latex.count(r"\end{center}")


def test_every_class_with_a_summary_is_rendered(summaries):
    # every class of the package that defines summary() is (a base of) one rendered above
    import importlib
    import inspect
    import pkgutil

    import orientreg

    rendered = {c for obj, _ in summaries.values() for c in type(obj).__mro__}
    missing = []
    for info in pkgutil.iter_modules(orientreg.__path__):
        if info.name in ("dask", "cli") or info.name.startswith("datasets"):
            continue  # dask's results subclass the in-memory ones (their summary is theirs)
        mod = importlib.import_module(f"orientreg.{info.name}")
        for _, cls in inspect.getmembers(mod, inspect.isclass):
            if cls.__module__ == mod.__name__ and "summary" in vars(cls) and cls not in rendered:
                missing.append(cls.__qualname__)
    assert not missing
