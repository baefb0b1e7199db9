"""The install page's tables, read from the files that define them.

``conf.py`` calls :func:`write_tables` when the build starts: the extras and
the version floors come from ``pyproject.toml`` and the pins of the oldest
tested configuration from ``ci/constraints-oldest.txt``, so the install page
cannot drift from what is declared and tested.
"""

import os
import re

from rst_table import list_table

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: What each extra is for (the install page's wording); every extra of
#: pyproject.toml must have a line here (the build fails otherwise).
EXTRA_PURPOSE = {
    "plot": "the figures (:mod:`orientreg.plotting`, ``orientreg report --figures``)",
    "c3d": "reading C3D motion-capture files (:func:`orientreg.io.read_c3d`)",
    "dask": "the analysis on data larger than memory (:mod:`orientreg.dask`, :doc:`large`)",
    "numba": "the compiled engine, ``engine=\"numba\"`` of :func:`orientreg.error_table` and "
             ":meth:`orientreg.TrajectorySet.slerp_residuals`",
    "notebook": "running ``docs/examples/getting_started.ipynb``",
    "test": "the test suite (``pytest``)",
    "docs": "building this documentation",
}


def _toml_lists(text):
    """``{name: [requirement, ...]}`` for the dependency lists of pyproject.toml.

    A small reader for the two tables used here (``tomllib`` is Python 3.11+,
    the package supports 3.10): ``dependencies = [...]`` of ``[project]`` and
    each ``name = [...]`` of ``[project.optional-dependencies]``.
    """
    out = {}
    section = None
    for m in re.finditer(r"^\[([^\]]+)\]\s*$|^([A-Za-z0-9_-]+)\s*=\s*\[(.*?)\]\s*$", text,
                         flags=re.M | re.S):
        if m.group(1):
            section = m.group(1).strip()
            continue
        key, body = m.group(2), m.group(3)
        if section == "project" and key == "dependencies" or \
                section == "project.optional-dependencies":
            out[key] = re.findall(r'"([^"]+)"', body)
    return out


def _requires_python(text):
    m = re.search(r'^requires-python\s*=\s*"([^"]+)"', text, flags=re.M)
    return m.group(1) if m else "?"


def _pins(path):
    pins = {}
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            line = line.split("#", 1)[0].strip()
            if "==" in line:
                name, ver = line.split("==", 1)
                pins[name.strip().lower()] = ver.strip()
    return pins


def _name(req):
    return re.split(r"[<>=!\[ ;]", req, maxsplit=1)[0].lower()


def extras_rst(lists):
    extras = {k: v for k, v in lists.items() if k != "dependencies"}
    unknown = sorted(set(extras) - set(EXTRA_PURPOSE))
    if unknown:
        raise RuntimeError(f"docs/versions.py: say what the extras {unknown} of pyproject.toml are for")
    rows = [[f'``pip install "orientreg[{k}]"``', EXTRA_PURPOSE[k],
             ", ".join(f"``{r}``" for r in extras[k])] for k in EXTRA_PURPOSE if k in extras]
    return list_table(["Extra", "For", "Installs"], rows, widths=(25, 35, 40))


def versions_rst(lists, pins):
    rows = []
    for req in lists["dependencies"]:
        name = _name(req)
        rows.append([f"``{name}``", f"``{req[len(name):].strip() or 'any'}``",
                     f"``{pins.get(name, 'not pinned')}``"])
    return list_table(["Dependency", "Declared", "Oldest configuration (pinned)"], rows,
                       widths=(30, 35, 35))


def write_tables(outdir):
    """Write ``install_extras.inc``, ``install_versions.inc``, ``install_python.inc``."""
    with open(os.path.join(ROOT, "pyproject.toml"), encoding="utf-8") as fh:
        text = fh.read()
    lists = _toml_lists(text)
    pins = _pins(os.path.join(ROOT, "ci", "constraints-oldest.txt"))
    os.makedirs(outdir, exist_ok=True)
    pieces = {
        "install_extras.inc": extras_rst(lists),
        "install_versions.inc": versions_rst(lists, pins),
        "install_python.inc": f"``requires-python = \"{_requires_python(text)}\"``\n",
    }
    for name, body in pieces.items():
        with open(os.path.join(outdir, name), "w", encoding="utf-8") as fh:
            fh.write(body)
