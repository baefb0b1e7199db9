"""The documentation: its code examples run, and Sphinx builds it without warnings.

The examples of ``docs/method.rst`` and ``docs/getting_started.rst`` run as
doctests on every test run.  The whole ``sphinx -W`` build is slower, so it runs
only with ``ORIENTREG_TEST_DOCS=1``::

    ORIENTREG_TEST_DOCS=1 pytest tests/test_docs.py
"""

import doctest
import importlib
import importlib.util
import os
import pathlib
import subprocess
import sys

import pytest

DOCS = pathlib.Path(__file__).resolve().parent.parent / "docs"
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
API_MODULES = ("quaternion", "frames", "speed", "residuals", "trajectory", "bezier", "formula", "model",
               "results", "spherical", "diagnostics", "timing", "predictor", "io", "cycles",
               "datasets.grasp", "plotting", "report", "cli", "curvetest", "dask", "extrapolation")


def _have(*modules):
    def one(m):
        try:
            return importlib.util.find_spec(m) is not None
        except ModuleNotFoundError:  # a parent package is missing
            return False

    return all(one(m) for m in modules)


def _run_doctests(name):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    try:
        result = doctest.testfile(str(DOCS / name), module_relative=False, optionflags=FLAGS,
                                  verbose=False, report=True)
    finally:
        plt.close("all")
    assert result.attempted > 0
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {name} failed"


@pytest.mark.skipif(not _have("matplotlib"), reason="needs the plot extra")
def test_method_page_examples():
    _run_doctests("method.rst")


@pytest.mark.skipif(
    not _have("orientreg.trajectory", "orientreg.model", "orientreg.diagnostics",
              "orientreg.datasets.grasp", "matplotlib"),
    reason="the walk-through needs the pipeline, the regression, the diagnostics and the data",
)
def test_getting_started_examples():
    _run_doctests("getting_started.rst")


def _missing_api_modules():
    return [m for m in API_MODULES if not _have(f"orientreg.{m}")]


@pytest.mark.skipif(not _have("sphinx", "numpydoc", "matplotlib"), reason="needs the docs extra")
@pytest.mark.skipif(os.environ.get("ORIENTREG_TEST_DOCS") != "1",
                    reason="the full Sphinx build takes 10-20 s: set ORIENTREG_TEST_DOCS=1")
def test_sphinx_build_has_no_warnings(tmp_path):
    missing = _missing_api_modules()
    if missing:
        pytest.skip(f"the API reference documents modules not in this checkout: {missing}")
    out = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
         "-d", str(tmp_path / "doctrees"), str(DOCS), str(tmp_path / "html")],
        capture_output=True, text=True, timeout=600,
    )
    assert out.returncode == 0, out.stderr[-4000:]
    assert (tmp_path / "html" / "index.html").exists()


def test_api_page_lists_every_public_function_and_class():
    import inspect

    text = (DOCS / "api.rst").read_text()
    missing = []
    for mod in API_MODULES:
        if not _have(f"orientreg.{mod}"):
            continue
        try:
            module = importlib.import_module(f"orientreg.{mod}")
        except ImportError:  # an optional extra (orientreg.dask) not installed
            continue
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            if not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue  # constants are described in their module's docs
            if f"{mod}.{name}" not in text:
                missing.append(f"{mod}.{name}")
    assert not missing, f"docs/api.rst does not list: {missing}"
