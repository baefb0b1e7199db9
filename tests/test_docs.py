"""The documentation: its code examples run, and the README's docs command builds it.

The examples of ``docs/method.rst`` and ``docs/getting_started.rst`` run as
doctests on every test run.  With the ``docs`` extra installed, the README's
docs command (:data:`DOCS_COMMAND`, exactly) builds the site into
``docs/_build/html`` and the built pages are checked: no script or stylesheet
loaded from the network, MathJax shipped, the version in the navbar, a page
per API entry with its numpydoc sections, figures with captions on the pages
that show results, the notebook executed.  Without the extra these skip.

``.ci/run`` runs the README's command itself (in a venv with only the docs
extra) and points ``ORIENTREG_DOCS_BUILT`` at its output, so that the suite
checks that build instead of making a second one.
"""

import doctest
import importlib
import importlib.util
import os
import pathlib
import re
import shutil
import subprocess
import sys
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
#: The README's documentation command; .ci/run and the install page use it verbatim.
DOCS_COMMAND = 'pip install ".[docs]" && python -m sphinx -W -b html docs docs/_build/html'
#: What the docs extra brings (import names), without which the build tests skip.
DOCS_EXTRA = ("sphinx", "numpydoc", "matplotlib", "pydata_sphinx_theme", "myst_nb", "ipykernel",
              "sphinx-mathjax-offline", "dask.dataframe", "distributed", "pyarrow")
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
API_MODULES = ("quaternion", "frames", "speed", "residuals", "trajectory", "bezier", "formula", "model",
               "results", "spherical", "diagnostics", "timing", "predictor", "io", "cycles",
               "datasets.grasp", "plotting", "report", "cli", "curvetest", "contrast", "dask", "extrapolation")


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


def _docs_extra_missing():
    return [m for m in DOCS_EXTRA if not _have(m)]


@pytest.fixture(scope="module")
def site():
    """The built site: ``docs/_build/html`` made by the README's docs command."""
    missing = _docs_extra_missing()
    if missing:
        pytest.skip(f"needs the docs extra (missing {missing})")
    absent = _missing_api_modules()
    if absent:
        pytest.skip(f"the API reference documents modules not in this checkout: {absent}")
    built = os.environ.get("ORIENTREG_DOCS_BUILT")
    if built:  # .ci/run ran the README's command itself
        html = (ROOT / built).resolve()
        assert (html / "index.html").exists(), f"ORIENTREG_DOCS_BUILT={built}: no index.html there"
        return html
    # a full build (a stale environment would not repeat the warnings of unchanged pages)
    shutil.rmtree(DOCS / "_build", ignore_errors=True)
    args = DOCS_COMMAND.split(" && python ", 1)[1].split()
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True,
                         timeout=900)
    elapsed = time.perf_counter() - t0
    assert out.returncode == 0, out.stderr[-4000:]
    print(f"docs build: {elapsed:.0f} s")
    return ROOT / "docs" / "_build" / "html"


def test_docs_command_is_the_readmes_and_cis():
    for path in (ROOT / "README.md", ROOT / ".ci" / "run", DOCS / "install.rst",
                 DOCS / "contributing.rst"):
        assert DOCS_COMMAND in path.read_text(), f"{path.name} does not show {DOCS_COMMAND!r}"


def _pages(site):
    return {p: p.read_text(encoding="utf-8") for p in site.rglob("*.html")
            if "_static" not in p.parts}


def test_no_script_or_stylesheet_from_the_network(site):
    external = re.compile(r"<(?:script|link|img|iframe)\b[^>]*\b(?:src|href)=[\"'](?:https?:)?//",
                          re.I)
    offenders = {}
    for path, text in _pages(site).items():
        for m in external.finditer(text):
            tag = text[m.start():text.index(">", m.start()) + 1]
            if tag.lower().startswith("<link") and "stylesheet" not in tag and "preload" not in tag:
                continue  # a hyperlink relation (canonical, license), nothing is loaded
            offenders.setdefault(str(path.relative_to(site)), []).append(tag[:120])
    assert not offenders, offenders


def test_math_is_rendered_by_the_shipped_mathjax(site):
    method = (site / "method.html").read_text(encoding="utf-8")
    assert re.search(r'<script[^>]+src="_static/mathjax/tex-chtml\.js"', method)
    assert (site / "_static" / "mathjax" / "tex-chtml.js").stat().st_size > 100_000
    fonts = site / "_static" / "mathjax" / "output" / "chtml" / "fonts" / "woff-v2"
    assert len(list(fonts.glob("*.woff"))) > 10
    assert r"\(" in method or "math notranslate" in method  # math is there to render


def test_theme_version_and_search(site):
    import orientreg

    index = (site / "index.html").read_text(encoding="utf-8")
    assert "pydata-sphinx-theme" in index
    assert f'<span class="navbar-version" title="orientreg version">v{orientreg.__version__}</span>' \
        in index
    assert "search-button" in index and (site / "search.html").exists()
    assert (site / "searchindex.js").stat().st_size > 10_000
    for page in ("install.html", "changelog.html", "contributing.html"):
        assert (site / page).exists()
    changelog = (site / "changelog.html").read_text(encoding="utf-8")
    assert 'id="unreleased"' in changelog


def _api_entries():
    """The ``:toctree: generated`` entries of docs/api.rst, as dotted names under orientreg."""
    entries, in_block, toctree = [], False, False
    for line in (DOCS / "api.rst").read_text().splitlines():
        if line.startswith(".. autosummary::"):
            in_block, toctree = True, False
            continue
        if in_block:
            if line.strip().startswith(":toctree:"):
                toctree = True
            elif line.strip() and not line.startswith(" "):
                in_block = False
            elif line.strip() and not line.strip().startswith(":") and toctree:
                entries.append(line.strip())
    return entries


FIELD_SECTIONS = ("Parameters", "Returns", "Raises", "Yields", "Attributes")
RUBRIC_SECTIONS = ("Examples", "Notes", "References")


def test_an_api_page_per_entry_with_its_numpydoc_sections(site):
    import inspect

    entries = _api_entries()
    assert len(entries) > 100
    problems = []
    for entry in entries:
        page = site / "generated" / f"orientreg.{entry}.html"
        if not page.exists():
            problems.append(f"{entry}: no page")
            continue
        text = page.read_text(encoding="utf-8")
        modname, _, name = f"orientreg.{entry}".rpartition(".")
        try:
            obj = getattr(importlib.import_module(modname), name)
        except ImportError:  # an extra the docs build mocks
            continue
        doc = inspect.getdoc(obj) or ""
        for section in FIELD_SECTIONS + RUBRIC_SECTIONS:
            if not re.search(rf"^{section}\n-{{{len(section)}}}$", doc, flags=re.M):
                continue
            rendered = (f'>{section}<span class="colon">:</span></dt>' if section in FIELD_SECTIONS
                        else f'<p class="rubric">{section}</p>')
            if rendered not in text:
                problems.append(f"{entry}: {section} not rendered")
    assert not problems, problems


def test_notebook_executed_and_listed_once(site):
    nb = (site / "examples" / "getting_started.html").read_text(encoding="utf-8")
    assert "Within Subject" in nb  # the ErrorTable's HTML output
    assert len(re.findall(r'<img[^>]+src="[^"]+\.png"', nb)) >= 2  # its figures
    assert not (site / "notebook.html").exists()
    index = (site / "index.html").read_text(encoding="utf-8")
    main = index[index.index('<article'):index.index('</article>')]
    assert main.count('href="examples/getting_started.html"') == 1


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


#: Pages whose text shows a result, and the fewest figures the build draws on each.
RESULT_PAGES = {"getting_started": 4, "mixed": 1, "bands": 1, "curvetest": 4, "reproduction": 5,
                "large": 1, "extrapolation": 2}


def test_result_pages_have_figures_with_captions(site):
    problems = []
    for page, n_min in RESULT_PAGES.items():
        text = (site / f"{page}.html").read_text(encoding="utf-8")
        figures = re.findall(r"<figure\b.*?</figure>", text, flags=re.S)
        drawn = [f for f in figures if re.search(r'<img[^>]+src="[^"]*_images/[^"]+\.png"', f)]
        if len(drawn) < n_min:
            problems.append(f"{page}: {len(drawn)} figures drawn, expected {n_min}")
        for f in drawn:
            m = re.search(r'<span class="caption-text">(.*?)</span>\s*<a class="headerlink"', f,
                          flags=re.S)
            caption = re.sub(r"<[^>]+>", "", m.group(1)).strip() if m else ""
            if len(caption.split()) < 8 or re.search(r"\.png\b", caption):
                problems.append(f"{page}: a figure without a caption saying what is drawn: "
                                f"{caption!r}")
        computed = "computed when this page" in text.lower() or "At relative time" in text
        if page in ("getting_started", "bands", "mixed", "large") and not computed:
            problems.append(f"{page}: the computed sentence under its figure is missing")
    assert not problems, problems


def test_bands_table_rows_are_whole(site):
    text = (site / "bands.html").read_text(encoding="utf-8")
    table = text[text.index("Coverage of held-out people"):]
    table = table[:table.index("</table>")]
    rows = re.findall(r"<tr\b.*?</tr>", table, flags=re.S)
    assert len(rows) == 5  # the header and four studies
    for row in rows:
        cells = [re.sub(r"<[^>]+>", "", c).strip()
                 for c in re.findall(r"<t[dh]\b.*?</t[dh]>", row, flags=re.S)]
        assert len(cells) == 4 and all(cells), cells


@pytest.mark.skipif(
    not _have("orientreg.trajectory", "orientreg.model", "orientreg.diagnostics", "ezc3d",
              "matplotlib"),
    reason="the report page needs the pipeline and the c3d extra",
)
def test_report_page_examples():
    """docs/report.rst: a .sto with events and a C3D ROTATION recording, end to end."""
    _run_doctests("report.rst")
