"""docs/examples/getting_started.ipynb runs from top to bottom without an error.

Needs the ``notebook`` extra (nbclient, nbformat, ipykernel); skipped without it.  The
notebook is kept without outputs; this executes a copy in memory (about 15 s).
"""

import os
import pathlib
import time

import pytest

NOTEBOOK = pathlib.Path(__file__).resolve().parent.parent / "docs" / "examples" / "getting_started.ipynb"


def test_getting_started_notebook_runs(tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    pytest.importorskip("matplotlib")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    # committed without outputs
    assert all(not c.get("outputs") and c.get("execution_count") is None
               for c in nb.cells if c.cell_type == "code")
    root = str(NOTEBOOK.parents[2])  # the checkout, for a kernel that runs it uninstalled
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    client = nbclient.NotebookClient(nb, timeout=120, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    t0 = time.perf_counter()
    client.execute()  # raises CellExecutionError on the first failing cell
    elapsed = time.perf_counter() - t0
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    html = [o for o in outputs if "text/html" in o.get("data", {})]
    pngs = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(html) >= 4  # the trial table, summary(), mv_test(), the ErrorTable
    assert any("Within Subject" in o["data"]["text/html"] for o in html)
    assert len(pngs) >= 2
    assert elapsed < 60, f"the notebook took {elapsed:.0f} s"
