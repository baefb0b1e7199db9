"""Tests of the ``orientreg`` command line and the report it prints."""

import importlib
import importlib.util
import re

import numpy as np
import pandas as pd
import pytest
from scipy import stats
from scipy.spatial.transform import Rotation, Slerp

from orientreg import __version__
from orientreg.cli import main

needs_pipeline = pytest.mark.skipif(
    any(importlib.util.find_spec(f"orientreg.{m}") is None
        for m in ("trajectory", "model", "diagnostics")),
    reason="the report needs orientreg.trajectory, model and diagnostics",
)


def _tiny_frame(seed=0, names=("trial", "time", "qx", "qy", "qz", "qw", "subject", "task")):
    """8 trials (2 subjects x 2 tasks x push/pull) of 15-25 frames, built with scipy."""
    rng = np.random.default_rng(seed)
    rows = []
    trial = 0
    tilt = np.array([0.05, -0.4, 0.02])
    for s in ("s1", "s2"):
        for task, end in (("t1", [0.3, 0.8, -0.2]), ("t2", [-0.5, 0.4, 0.6])):
            for action in ("push", "pull"):
                n = int(rng.integers(15, 26))
                u = np.linspace(0.0, 1.0, n)
                alpha = stats.beta.cdf(u, 2.0 + rng.uniform(-0.3, 0.3), 2.2)
                ends = Rotation.from_rotvec([[0.1, 0.0, 0.0], end])
                path = Slerp([0.0, 1.0], ends)(alpha)
                c = tilt + 0.05 * rng.standard_normal(3)
                res = Rotation.from_rotvec(4 * u[:, None] * (1 - u[:, None]) * c / 2)
                q = (path * res).as_quat()
                for i in range(n):
                    rows.append((trial, i / 25.0, *q[i], s, task, action))
                trial += 1
    cols = list(names) + ["action"]
    return pd.DataFrame(rows, columns=cols)


@pytest.fixture
def tiny_csv(tmp_path):
    path = tmp_path / "reaches.csv"
    _tiny_frame().to_csv(path, index=False)
    return path


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"orientreg {__version__}"


def test_help_lists_report_and_its_options(capsys):
    assert main([]) == 0
    assert "report" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        main(["report", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--data", "--trial", "--time", "--quat", "--subject", "--task", "--degrees",
                "--n-points", "--format", "--out", "--figures", "--cv"):
        assert opt in out


def test_console_script_points_at_main():
    import pathlib

    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    pyproject = pathlib.Path(__file__).resolve().parent.parent / "pyproject.toml"
    target = tomllib.loads(pyproject.read_text())["project"]["scripts"]["orientreg"]
    module, func = target.split(":")
    assert getattr(importlib.import_module(module), func) is main


def _one_line_error(capsys, argv):
    code = main(argv)
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if not x.startswith("orientreg: ")]  # progress lines
    assert code == 2
    assert len(lines) == 1, err
    assert lines[0].startswith("orientreg report: error: ")
    assert "Traceback" not in err
    return lines[0]


def test_missing_file_exit_2(capsys, tmp_path):
    msg = _one_line_error(capsys, ["report", "--data", str(tmp_path / "nope.csv")])
    assert "no such file" in msg and "nope.csv" in msg


def test_empty_and_garbage_files_exit_2(capsys, tmp_path):
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    assert "empty" in _one_line_error(capsys, ["report", "--data", str(empty)])
    binary = tmp_path / "bin.csv"
    binary.write_bytes(b"\xff\xfe\x00\x81\x82" * 50)
    _one_line_error(capsys, ["report", "--data", str(binary)])
    _one_line_error(capsys, ["report", "--data", str(tmp_path)])  # a directory


def test_bad_column_exit_2_names_it(capsys, tiny_csv):
    msg = _one_line_error(capsys, ["report", "--data", str(tiny_csv), "--subject", "person"])
    assert "'person'" in msg and "--subject" in msg
    msg = _one_line_error(capsys, ["report", "--data", str(tiny_csv),
                                   "--quat", "a", "qy", "qz", "qw"])
    assert "'a'" in msg


@needs_pipeline
def test_bad_values_exit_2(capsys, tmp_path):
    frame = _tiny_frame()
    frame.loc[5, "qx"] = np.nan
    path = tmp_path / "nan.csv"
    frame.to_csv(path, index=False)
    msg = _one_line_error(capsys, ["report", "--data", str(path), "--quiet"])
    assert "0" in msg  # names the trial (trial 0 holds row 5)
    # a subject column that varies within a trial is not a trial-level factor
    frame = _tiny_frame()
    frame.loc[3, "subject"] = "s9"
    frame.to_csv(path, index=False)
    msg = _one_line_error(capsys, ["report", "--data", str(path), "--quiet"])
    assert "'subject' is not constant" in msg
    assert f"(trials [{frame.loc[3, 'trial']}])" in msg  # names the trial holding row 3


@needs_pipeline
def test_report_on_tiny_csv(capsys, tiny_csv):
    from orientreg.bezier import fit_bezier
    from orientreg.report import read_trajectories, run_report

    assert main(["report", "--data", str(tiny_csv), "--degrees", "2", "3", "--n-points", "20",
                 "--cv", "task"]) == 0
    cap = capsys.readouterr()
    out = cap.out
    assert "orientreg: " in cap.err  # progress on stderr
    for row in ("Within Subject", "Between Subject", "Slerp - Empirical", "Slerp - Average",
                "Approximation", "Null", "Null Average", "Subject Predictor", "Task Predictor"):
        assert row in out
    assert "d = 3 CV" in out and "d = 4" not in out
    assert "leave one task out" in out
    assert "C(subject)" in out and "C(task)" in out and "Wilks' lambda" in out
    assert "BezierRegression" in out
    # the tilt: half the mean degree-2 control point, computed here from bezier alone
    rep = run_report(read_trajectories(tiny_csv), degrees=(2,), n_points=20, cv=())
    P1 = fit_bezier(rep.residuals.tangent, 2, rep.residuals.t).mean(axis=0)[0]
    assert rep.tilt_angle == pytest.approx(np.linalg.norm(P1) / 2, abs=1e-12)
    assert f"{np.linalg.norm(P1) / 2:.3f} rad" in " ".join(out.split())
    np.testing.assert_allclose(rep.tilt_axis, P1 / np.linalg.norm(P1), atol=1e-12)


@needs_pipeline
def test_report_custom_columns_and_formats(capsys, tmp_path):
    names = ("id", "secs", "a", "b", "c", "w", "person", "job")
    path = tmp_path / "custom.csv"
    _tiny_frame(names=names).to_csv(path, index=False)
    base = ["report", "--data", str(path), "--trial", "id", "--time", "secs",
            "--quat", "a", "b", "c", "w", "--subject", "person", "--task", "job",
            "--degrees", "2", "--n-points", "15", "--quiet"]
    assert main(base + ["--format", "latex", "--out", str(tmp_path / "r.tex")]) == 0
    tex = (tmp_path / "r.tex").read_text()
    assert capsys.readouterr().out == ""
    assert "\\begin{tabular}" in tex and "\\toprule" in tex
    for env in ("table", "tabular", "center"):
        assert tex.count(f"\\begin{{{env}}}") == tex.count(f"\\end{{{env}}}") > 0
    # consecutive tabulars would sit side by side on one line: each is its own paragraph
    assert "\\end{tabular}\n\\begin{tabular}" not in tex
    # booktabs rules only inside a tabular
    depth = 0
    for ln in tex.splitlines():
        depth += ln.count("\\begin{tabular}") - ln.count("\\end{tabular}")
        if not ln.startswith("%") and re.search(r"\\(top|mid|bottom)rule", ln):
            assert depth > 0, ln
    # paragraphs and captions are escaped: no bare _ & % outside the statsmodels tables
    prose = [ln for ln in tex.splitlines() if not ln.startswith(("%", "\\", " ")) and "&" not in ln]
    assert all(not re.search(r"(?<!\\)[_%#]", ln) for ln in prose)
    assert main(base + ["--format", "markdown"]) == 0
    md = capsys.readouterr().out
    assert "| Model | Error | d = 2 |" in md and "\n|---|" in md
    assert main(base + ["--format", "html"]) == 0
    page = capsys.readouterr().out
    assert page.startswith("<!DOCTYPE html>") and page.count("<table") >= 3


@needs_pipeline
def test_report_figures(tmp_path, tiny_csv):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    out = tmp_path / "figs"
    md = tmp_path / "report" / "r.md"
    md.parent.mkdir()
    assert main(["report", "--data", str(tiny_csv), "--degrees", "2", "--n-points", "15",
                 "--quiet", "--cv", "none", "--figures", str(out), "--format", "markdown",
                 "--out", str(md)]) == 0
    names = sorted(p.name for p in out.iterdir())
    links = re.findall(r"!\[[^]]*\]\(([^)]+)\)", md.read_text())
    assert len(links) == 5 and all((md.parent / link).resolve().is_file() for link in links)
    assert names == sorted(["fig5_residuals_task.png", "fig6_residuals_subject.png",
                            "speed_profiles.png", "control_points.png", "prediction_preferred.png"])
    assert all((out / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for n in names)


@needs_pipeline
def test_default_report_on_the_synthetic_study(capsys):
    pytest.importorskip("orientreg.datasets.grasp")
    assert main(["report", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "synthetic grasp study" in out
    assert "1088 trials" in out and "414 replicate cells" in out
    assert "leave one subject out" in out
    assert "Mixed-model Wald tests" in out
    assert all(re.search(rf"^{c}\s+[0-9.]+\s+3\s+1[0-9]\s", out, re.M)
               for c in ("sex", "age", "height", "weight"))  # 3 and ~20 - k df
    # the preferred model by the stated rule, not the paper's choice printed as a finding
    assert re.search(r"^Preferred model: ~ C\(task\) at d = [234]$", out, re.M)
    assert "within one standard error" in out and "runner-up" in out
    assert "The paper (Faraway & Choe 2009, section 4) preferred the null model" in out
    assert "Tilt at mid-time by task" in out and "Axes of the arm frame" in out


@needs_pipeline
def test_self_contained_html_report(tmp_path, tiny_csv, capsys):
    """--format html --figures: one file, figures as base64 PNG, nothing fetched."""
    pytest.importorskip("matplotlib")
    import base64
    from html.parser import HTMLParser

    import matplotlib

    matplotlib.use("Agg")

    class Page(HTMLParser):
        def __init__(self):
            super().__init__()
            self.stack, self.tags, self.imgs, self.external, self.errors = [], [], [], [], []

        def handle_starttag(self, tag, attrs):
            a = dict(attrs)
            self.tags.append(tag)
            if tag == "img":
                self.imgs.append(a)
            for key in ("src", "href"):
                if key in a and not a[key].startswith(("data:", "#")):
                    self.external.append(a[key])
            if tag not in ("meta", "img", "br", "hr", "link"):
                self.stack.append(tag)

        def handle_startendtag(self, tag, attrs):  # <br/>: a void element, nothing to close
            self.handle_starttag(tag, attrs)
            if tag not in ("meta", "img", "br", "hr", "link"):
                self.stack.pop()

        def handle_endtag(self, tag):
            if not self.stack or self.stack.pop() != tag:
                self.errors.append(tag)

    page_file = tmp_path / "report.html"
    assert main(["report", "--data", str(tiny_csv), "--degrees", "2", "--n-points", "15",
                 "--quiet", "--cv", "none", "--format", "html", "--figures",
                 "--out", str(page_file)]) == 0
    assert not list(tmp_path.rglob("*.png"))  # nothing beside the page
    page = Page()
    page.feed(page_file.read_text(encoding="utf-8"))
    page.close()
    assert page.errors == [] and page.stack == []  # every element closed, in order
    assert page.external == []  # readable offline
    assert page.tags.count("table") >= 3 and "figure" in page.tags
    assert len(page.imgs) == 5
    for img in page.imgs:
        assert img["src"].startswith("data:image/png;base64,")
        png = base64.b64decode(img["src"].split(",", 1)[1], validate=True)
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and img["alt"].endswith(".png")
    # without DIR, figures embed in html only
    assert main(["report", "--data", str(tiny_csv), "--quiet", "--cv", "none",
                 "--figures"]) == 2
    assert "html only" in capsys.readouterr().err


@needs_pipeline
def test_report_on_a_c3d_recording(capsys):
    """--c3d FILE --parent ... --child ...: the shipped wheelchair recording, one side."""
    pytest.importorskip("ezc3d")
    from orientreg.datasets import wheelchair

    parent, child = wheelchair.CLUSTERS["R"]
    assert main(["report", "--quiet", "--degrees", "2", "--cv", "none", "--c3d", wheelchair.path(),
                 "--parent", *parent, "--child", *child]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "(17 cycles)" in out and "Within Subject" in out
    assert main(["report", "--quiet", "--c3d", wheelchair.path(), "--parent", *parent]) == 2
    assert "--c3d needs --parent and --child" in capsys.readouterr().err
    assert main(["report", "--quiet", "--c3d", wheelchair.path(), "--parent", *parent,
                 "--child", "GloveR1", "GloveR2", "Nose"]) == 2
    assert "no marker ['Nose']" in capsys.readouterr().err


@needs_pipeline
def test_report_mixed_section_in_every_format(tmp_path):
    """Variance decomposition and Wald tests: the mixed model's own figures, in each format."""
    import warnings

    from orientreg.formula import quote_name
    from orientreg.mixed import MixedBezierRegression
    from orientreg.report import run_report

    frame = _tiny_frame(seed=1).rename(columns={"task": "job (kind)"})
    frame["height"] = frame["subject"].map({"s1": 1.62, "s2": 1.80})
    rep = run_report(frame, task="job (kind)", degrees=(2,), n_points=15, cv=())
    m = rep.mixed
    assert m["groups"] == ["subject", "subject:job (kind)"]
    assert m["covariates"] == ["height"]
    # the oracle: the same fits made here (names quoted, never pasted raw)
    sr = rep.residuals
    fixed = f"~ C({quote_name('job (kind)')})"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = MixedBezierRegression.from_formula(fixed, sr, groups=m["groups"]).fit()
        tests = MixedBezierRegression.from_formula(fixed + " + " + quote_name("height"), sr,
                                                   groups=m["groups"]).fit().wald_test_terms()
    pd.testing.assert_frame_equal(m["components"], res.variance_components)
    np.testing.assert_array_equal(m["tests"].loc["height", "statistic"],
                                  tests.table.loc[quote_name("height"), "statistic"])
    sd = np.sqrt(res.variance_components["variance"]).to_numpy()
    for fmt in ("text", "markdown", "latex", "html"):
        out = rep.render(fmt)
        assert "variance decomposition" in out and "replicate (residual)" in out
        assert f"{sd[0, 0]:.3f}" in out and "Mixed-model Wald tests" in out
        assert "height" in out and "C(job (kind))" in out and 'Q("' not in out
        # the test each term got (GLS, or the person means on the boundary)
        assert "method" in out and tests.table.loc[quote_name("height"), "method"] in out
        assert ("the Hotelling regression of the person means" in out) == \
            (tests.table.loc[quote_name("height"), "method"] != "GLS")
    # a report without the covariates says so; mixed=False leaves the section out
    rep2 = run_report(_tiny_frame(seed=1), degrees=(2,), n_points=15, cv=(), mixed=False)
    assert rep2.mixed is None and "variance decomposition" not in rep2.render("text")


# ------------------------------------------------------------ hostile and careless names
def _hostile(marker):
    """A column name that, pasted into patsy formula text, would create ``marker``."""
    return f"__import__('pathlib').Path({str(marker)!r}).touch()"


@needs_pipeline
def test_column_name_that_would_run_code_runs_nothing(tmp_path):
    import os
    import subprocess
    import sys

    marker = tmp_path / "PWNED"
    for col in ("subject", "task"):
        name = _hostile(marker.with_name(f"PWNED_{col}"))
        frame = _tiny_frame().rename(columns={col: name})
        path = tmp_path / f"{col}.csv"
        frame.to_csv(path, index=False)
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        env = {**os.environ, "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", "")}
        proc = subprocess.run(
            [sys.executable, "-m", "orientreg.cli", "report", "--data", str(path), f"--{col}",
             name, "--degrees", "2", "--n-points", "15", "--cv", "none", "--quiet"],
            cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120,
        )
        assert proc.returncode == 0, proc.stderr
        assert not list(tmp_path.glob("PWNED*")), "a column name was executed"
        assert "Wilks' lambda" in proc.stdout  # the MANOVA ran on the quoted name


@needs_pipeline
@pytest.mark.parametrize("name", ["subject id", "Subject-ID", "class", "1st subject", "subj.id",
                                  'say "hi"', "it's", "back\\slash", "tab\there", "émigré"])
def test_report_accepts_any_subject_column_name(capsys, tmp_path, name):
    path = tmp_path / "named.csv"
    _tiny_frame().rename(columns={"subject": name}).to_csv(path, index=False)
    assert main(["report", "--data", str(path), "--subject", name, "--degrees", "2",
                 "--n-points", "15", "--cv", "subject", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "Wilks' lambda" in out and "MANOVA not" not in out


@needs_pipeline
def test_labels_named_like_missing_values_are_labels(capsys, tmp_path):
    from orientreg.report import read_trajectories

    frame = _tiny_frame()
    frame["subject"] = frame["subject"].map({"s1": "NA", "s2": "None"})
    frame["task"] = frame["task"].map({"t1": "null", "t2": "nan"})
    path = tmp_path / "na.csv"
    frame.to_csv(path, index=False)
    read = read_trajectories(path)
    assert sorted(read["subject"].unique()) == ["NA", "None"]
    assert sorted(read["task"].unique()) == ["nan", "null"]
    assert read["trial"].dtype == np.int64  # integer ids stay numbers
    assert main(["report", "--data", str(path), "--degrees", "2", "--n-points", "15",
                 "--quiet"]) == 0
    assert "2 subjects, 2 tasks" in " ".join(capsys.readouterr().out.split())
    # labels as written: leading zeros and spaces kept; an empty cell is missing
    text = path.read_text().replace(",NA,", ",007,", 3)
    path.write_text(text)
    assert "007" in set(read_trajectories(path)["subject"])
    frame.loc[3, "subject"] = ""
    frame.to_csv(path, index=False)
    assert pd.isna(read_trajectories(path).loc[3, "subject"])
    msg = _one_line_error(capsys, ["report", "--data", str(path), "--quiet"])
    assert "'subject'" in msg


def test_help_says_labels_are_read_verbatim(capsys):
    with pytest.raises(SystemExit):
        main(["report", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "NA, None or null are names, not missing values" in text


@needs_pipeline
def test_empty_and_degenerate_inputs_one_line(capsys, tmp_path):
    path = tmp_path / "header.csv"
    _tiny_frame().iloc[:0].to_csv(path, index=False)
    assert "no rows" in _one_line_error(capsys, ["report", "--data", str(path)])
    _tiny_frame().to_csv(path, index=False)
    msg = _one_line_error(capsys, ["report", "--data", str(path), "--quat", "qx", "qx", "qz",
                                   "qw", "--quiet"])
    assert "'qx'" in msg and "more than once" in msg
    for flag, value in (("--n-points", "10000000000"), ("--n-points", "2"), ("--degrees", "0"),
                        ("--degrees", "1000")):
        with pytest.raises(SystemExit) as exc:
            main(["report", "--data", str(path), flag, value])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "must be from" in err and "Traceback" not in err
    one = _tiny_frame()
    one["subject"] = "s1"
    one.to_csv(path, index=False)
    assert main(["report", "--data", str(path), "--degrees", "2", "--n-points", "15",
                 "--cv", "none", "--quiet"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "MANOVA not available: term(s) ['C(subject)'] have no columns" in out
    assert "zero-size array" not in out


@needs_pipeline
def test_report_notes_units_and_frame_note(capsys, tmp_path, monkeypatch):
    """Warnings become `note:` lines (stderr and a Notes section), --quiet keeps them in the
    report; a CV scheme that cannot run falls back to in-sample figures with a note."""
    import warnings

    from orientreg.model import BezierRegression

    fit = BezierRegression.fit

    def noisy_fit(self, *args, **kwargs):
        warnings.warn("a demonstration warning", RuntimeWarning)
        return fit(self, *args, **kwargs)

    monkeypatch.setattr(BezierRegression, "fit", noisy_fit)
    frame = _tiny_frame()
    frame["task"] = "t1"  # one task: leave one task out cannot run
    path = tmp_path / "one_task.csv"
    frame.to_csv(path, index=False)
    base = ["report", "--data", str(path), "--degrees", "2", "3", "--n-points", "15", "--cv",
            "task", "--units", "deg", "--frame-note", "pelvis frame: x forward"]
    assert main(base) == 0
    cap = capsys.readouterr()
    notes = [ln for ln in cap.err.splitlines() if ln.startswith("note: ")]
    assert "note: a demonstration warning (RuntimeWarning)" in notes
    assert any("leave one task out cannot run" in n and "--cv" in n for n in notes)
    assert not any(".py:" in ln for ln in cap.err.splitlines())  # no source paths
    out = cap.out
    assert "\nNotes\n-----\n" in out and "note: a demonstration warning" in out
    assert "(degrees)" in out and "Chosen on the in-sample figures" in out
    assert re.search(r"^Preferred model: ~ 1 at d = [23]$", out, re.M)
    flat = " ".join(out.split())
    assert "Axes of the pelvis frame: x forward." in flat and "arm frame" not in flat
    assert main(base + ["--quiet", "--format", "html"]) == 0
    cap = capsys.readouterr()
    assert "<h2>Notes</h2>" in cap.out and cap.err == ""  # --quiet: notes in the report only
    # every format has the Notes section and the preferred-model line; degrees = rad x 180 / pi
    from orientreg.report import read_trajectories, run_report

    rep = run_report(read_trajectories(path), degrees=(2, 3), n_points=15, cv=("task",),
                     units="deg")
    for fmt, head, tilde in (("markdown", "## Notes", "~"), ("latex", "\\subsection*{Notes}",
                                                          "\\textasciitilde{}")):
        page = rep.render(fmt)
        assert head in page and f"Preferred model: {tilde} 1 at d = " in page
    null = rep.table.in_sample.loc["Null", "d = 2"]
    assert rep.error_frame().loc["Null", ("in sample", "d = 2")] == f"{np.degrees(null):.2f}"


@needs_pipeline
def test_report_legends_and_non_monotone_note():
    from orientreg.report import run_report

    rep = run_report(_tiny_frame(), degrees=(2, 3, 4), n_points=15, cv=("subject",), mixed=False)
    text = " ".join(rep.render("text").split())
    for row in ("Within Subject", "Between Subject", "Slerp - Empirical", "Slerp - Average",
                "Approximation", "Null", "Null Average", "Subject Predictor", "Task Predictor"):
        assert f"{row}: each " in text  # one sentence per row
    assert "in radians of rotation" in text
    # a row whose figure rises with the degree gets the note saying why that can happen
    tab = rep.table.in_sample
    d = tab[["d = 2", "d = 3", "d = 4"]].to_numpy(dtype=float)
    rising = [r for r, v in zip(tab.index, d) if np.any(np.diff(v[np.isfinite(v)]) > 0)]
    assert ("need not fall" in text) == bool(rising)
    rep.table.in_sample.loc["Approximation", "d = 4"] = 1.0  # force a rise
    assert "Approximation" in " ".join(rep._monotone_notes()) and "need not fall" in " ".join(
        rep._monotone_notes())
