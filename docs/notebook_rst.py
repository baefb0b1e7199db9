"""Render a notebook as reStructuredText for the docs, without nbsphinx or pandoc.

``conf.py`` calls :func:`write` at build time: the notebook is executed with
nbclient when it is installed (the ``notebook`` extra), so the page shows the
outputs the current code gives (HTML tables as raw HTML, figures as PNG files
beside the page, text as literal blocks); without nbclient the page shows the
code only and says so.  Markdown cells use a small subset that maps to rst:
``#``/``##`` headings, paragraphs, inline ``code`` in backticks.
"""

import base64
import os
import re

UNDERLINE = {1: "=", 2: "-", 3: "~"}


def _markdown(text):
    out = []
    for line in text.splitlines():
        m = re.match(r"^(#{1,3})\s+(.*)$", line)
        if m:
            title = _inline(m.group(2))
            out += [title, UNDERLINE[len(m.group(1))] * len(title), ""]
        else:
            out.append(_inline(line))
    return out + [""]


def _inline(line):
    return re.sub(r"(?<!`)`([^`]+)`(?!`)", r"``\1``", line)


def _indent(text, pad="   "):
    return [pad + ln if ln.strip() else "" for ln in text.splitlines()]


def execute(nb, cwd, timeout=180):
    """Execute ``nb`` in place with nbclient; False if nbclient is not installed."""
    try:
        import nbclient  # noqa: F401
        import ipykernel  # noqa: F401
    except ImportError:
        return False
    from nbclient import NotebookClient

    NotebookClient(nb, timeout=timeout, kernel_name="python3",
                   resources={"metadata": {"path": cwd}}).execute()
    return True


def write(notebook, outdir, name="notebook", run=True, link=None):
    """Write ``<outdir>/<name>.inc`` (rst) and its figures; returns the rst path."""
    import nbformat

    nb = nbformat.read(notebook, as_version=4)
    os.makedirs(outdir, exist_ok=True)
    ran = execute(nb, outdir) if run else False
    lines = []
    if link:
        lines += [f"Download the notebook: :download:`{os.path.basename(notebook)} <{link}>`.", ""]
    if not ran:
        lines += [".. note::", "", "   Shown without outputs: install the ``notebook`` extra "
                  "(nbclient, ipykernel) to execute it when the documentation is built.", ""]
    n_fig = 0
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            lines += _markdown(cell.source)
            continue
        if cell.cell_type != "code":
            continue
        lines += [".. code-block:: python", ""] + _indent(cell.source) + [""]
        for out in cell.get("outputs", []):
            data = out.get("data", {})
            if out.get("output_type") == "stream":
                lines += ["::", ""] + _indent(out.get("text", "")) + [""]
            elif "image/png" in data:
                n_fig += 1
                png = f"{name}_{n_fig}.png"
                with open(os.path.join(outdir, png), "wb") as fh:
                    fh.write(base64.b64decode(data["image/png"]))
                lines += [f".. image:: /{os.path.basename(outdir)}/{png}", ""]
            elif "text/html" in data:
                lines += [".. raw:: html", ""] + _indent(data["text/html"]) + [""]
            elif "text/plain" in data:
                lines += ["::", ""] + _indent(data["text/plain"]) + [""]
    path = os.path.join(outdir, f"{name}.inc")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")
    return path
