"""The report's renderers: one document, four output formats.

Private: :mod:`orientreg.report` (the whole report) and
:mod:`orientreg.dask` (its Table 1 on parquet) write through these.  A
document is a list of blocks ``(kind, x)``: ``("h1", text)``, ``("h2",
text)``, ``("p", text)``, ``("table", Table)``, ``("summary", Summary)`` (a
statsmodels ``Summary``) and ``("figure", path)`` (in HTML also ``(data URI,
name)``); :func:`render` writes it as text, Markdown, LaTeX (a fragment whose
tables use booktabs) or a standalone HTML page.  :func:`render_summaries`
writes a note and statsmodels summaries one after another, as the parquet
report prints them.
"""

import copy
import html
import os
import re
import textwrap

import numpy as np

from orientreg.compat import SimpleTable

FORMATS = ("text", "markdown", "latex", "html")


def format_or_blank(x, spec="{:.3f}"):
    """``spec`` applied to ``x``, or an empty string for None and non-finite values.

    Examples
    --------
    >>> format_or_blank(0.12345), format_or_blank(float("nan")), format_or_blank(None)
    ('0.123', '', '')
    """
    return "" if x is None or not np.isfinite(x) else spec.format(x)


class Table:
    """A captioned table of strings, rendered in each output format.

    Examples
    --------
    >>> import pandas as pd
    >>> t = Table(pd.DataFrame({"a": [1.5]}, index=["x"]), "Title", "Row")
    >>> print(t.render("markdown"))
    **Title**
    <BLANKLINE>
    | Row | a |
    |---|---:|
    | x | 1.5 |
    """

    def __init__(self, frame, title, stub_header=""):
        self.frame = frame.astype(str)
        self.title = title
        self.stub_header = stub_header

    def render(self, fmt):
        rows = self.frame.to_numpy().tolist()
        stubs = [str(i) for i in self.frame.index]
        headers = [str(c) for c in self.frame.columns]
        if fmt == "markdown":
            esc = lambda s: s.replace("|", "\\|")  # noqa: E731
            lines = [f"**{self.title}**", ""] if self.title else []
            lines.append("| " + " | ".join([self.stub_header] + headers) + " |")
            lines.append("|" + "---|" + "---:|" * len(headers))
            lines.extend("| " + " | ".join(esc(x) for x in [s] + r) + " |"
                         for s, r in zip(stubs, rows))
            return "\n".join(lines)
        if fmt == "html":
            e = html.escape
            tab = SimpleTable([[e(x) for x in r] for r in rows], headers=[e(h) for h in headers],
                              stubs=[e(s) for s in stubs], title=e(self.title))
            return tab.as_html()
        tab = SimpleTable(rows, headers=headers, stubs=stubs, title=self.title,
                          txt_fmt={"table_dec_above": "=", "table_dec_below": "-"})
        if fmt == "latex":
            body = "\n".join(line for line in tab.as_latex_tabular().splitlines()
                              if not line.startswith("%\\caption"))
            # LaTeX numbers its tables itself: drop a leading "Table 1: " from the caption
            caption = re.sub(r"^Table \d+:\s*", "", self.title)
            return ("\\begin{table}[htbp]\n\\caption{" + latex_escape(caption) + "}\n"
                    + body + "\n\\end{table}")
        return tab.as_text()


def latex_escape(s):
    r"""``s`` with LaTeX's special characters escaped.

    Examples
    --------
    >>> print(latex_escape("a_b & 50% ~"))
    a\_b \& 50\% \textasciitilde{}
    """
    rep = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#",
           "_": r"\_", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\^{}"}
    return "".join(rep.get(c, c) for c in str(s))


def render_text(blocks):
    out = []
    for kind, x in blocks:
        if kind == "h1":
            out += [x, "=" * len(x), ""]
        elif kind == "h2":
            out += ["", x, "-" * len(x), ""]
        elif kind == "p":
            out += [wrap(x), ""]
        elif kind == "table":
            out += [x.render("text"), ""]
        elif kind == "summary":
            out += [x.as_text(), ""]
        elif kind == "figure":
            out += [f"  {x}"]
    return "\n".join(out).rstrip() + "\n"


def wrap(text, width=88):
    """``text`` wrapped at ``width`` columns, never broken at a hyphen."""
    return "\n".join(textwrap.wrap(text, width=width, break_on_hyphens=False))


def render_markdown(blocks):
    out = []
    for kind, x in blocks:
        if kind == "h1":
            out += [f"# {x}", ""]
        elif kind == "h2":
            out += [f"## {x}", ""]
        elif kind == "p":
            out += [x, ""]
        elif kind == "table":
            out += [x.render("markdown"), ""]
        elif kind == "summary":
            out += ["```text", x.as_text(), "```", ""]
        elif kind == "figure":
            out += [f"![{os.path.basename(x)}]({x})", ""]
    return "\n".join(out).rstrip() + "\n"


def render_latex(blocks):
    out = ["% orientreg report: paste into a LaTeX document.",
           "% Tables use \\toprule/\\midrule/\\bottomrule: \\usepackage{booktabs};",
           "% figures (with --figures) \\usepackage{graphicx}.", ""]
    for kind, x in blocks:
        if kind == "h1":
            out += [f"\\section*{{{latex_escape(x)}}}", ""]
        elif kind == "h2":
            out += [f"\\subsection*{{{latex_escape(x)}}}", ""]
        elif kind == "p":
            out += [latex_escape(x), ""]
        elif kind == "table":
            out += [x.render("latex"), ""]
        elif kind == "summary":
            # statsmodels leaves a formula's "~" raw: in LaTeX a non-breaking space;
            # and it puts its tabulars one after another, which LaTeX sets side
            # by side like words: a blank line stacks them as in the text form
            # its notes (extra_txt) are prose: escaped like the report's own
            bare = copy.copy(x)
            bare.extra_txt = None
            tex = bare.as_latex().replace("~", r"\textasciitilde{}")
            if x.extra_txt:
                tex += "\n\n" + latex_escape(x.extra_txt).replace("\n", " \\newline\n ")
            out += [tex.replace("\\end{tabular}\n\\begin{tabular}",
                                "\\end{tabular}\n\n\\begin{tabular}"), ""]
        elif kind == "figure":
            out += ["\\begin{figure}[htbp]", "\\centering",
                    f"\\includegraphics[width=\\linewidth]{{{x}}}",
                    f"\\caption{{{latex_escape(os.path.basename(x))}}}", "\\end{figure}", ""]
    return "\n".join(out).rstrip() + "\n"


def render_html(blocks):
    out = ["<!DOCTYPE html>", "<html>", "<head>", '<meta charset="utf-8">',
           "<title>orientreg report</title>",
           "<style>body{font-family:sans-serif;max-width:60em;margin:2em auto;}"
           "table{border-collapse:collapse;margin:1em 0;}"
           "td,th{padding:0.2em 0.6em;text-align:right;}"
           "caption{font-weight:bold;text-align:left;}</style>",
           "</head>", "<body>"]
    for kind, x in blocks:
        if kind == "h1":
            out.append(f"<h1>{html.escape(x)}</h1>")
        elif kind == "h2":
            out.append(f"<h2>{html.escape(x)}</h2>")
        elif kind == "p":
            out.append(f"<p>{html.escape(x)}</p>")
        elif kind == "table":
            out.append(x.render("html"))
        elif kind == "summary":
            # statsmodels joins its notes with <br/>: written as escaped paragraphs instead
            bare = copy.copy(x)
            bare.extra_txt = None
            out.append(bare.as_html())
            out.extend(f"<p>{html.escape(line)}</p>"
                       for line in (x.extra_txt or "").splitlines() if line.strip())
        elif kind == "figure":
            x, name = (x, os.path.basename(x)) if isinstance(x, str) else x  # (data URI, name)
            src = html.escape(x, quote=True)
            out.append(f'<figure><img src="{src}" alt="{html.escape(name)}" '
                       f'style="max-width:100%"><figcaption>{html.escape(name)}</figcaption>'
                       '</figure>')
    out += ["</body>", "</html>"]
    return "\n".join(out) + "\n"


RENDERERS = {"text": render_text, "markdown": render_markdown, "latex": render_latex,
             "html": render_html}


def render(blocks, fmt):
    """The document ``blocks`` written in the format ``fmt`` (one of :data:`FORMATS`).

    Examples
    --------
    >>> print(render([("h1", "Title"), ("p", "One paragraph.")], "text"))
    Title
    =====
    <BLANKLINE>
    One paragraph.
    <BLANKLINE>
    >>> print(render([("p", "50% & more")], "latex").splitlines()[-1])
    50\\% \\& more
    """
    if fmt not in RENDERERS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}; got {fmt!r}")
    return RENDERERS[fmt](blocks)


def render_summaries(note, summaries, fmt):
    """A note, then statsmodels summaries, one after another in the format ``fmt``.

    Each summary is written by its own ``as_latex``, ``as_html`` or (text and
    Markdown) ``as_text``; blank lines (in HTML ``<br>``) part them.

    Examples
    --------
    >>> from statsmodels.iolib.summary import Summary
    >>> from orientreg.compat import SimpleTable
    >>> s = Summary()
    >>> s.tables.append(SimpleTable([["1.5"]], headers=["a"], stubs=["x"], title="T"))
    >>> print(render_summaries("The note.", [s], "text"))
    The note.
    <BLANKLINE>
      T
    =====
       a
    -----
    x 1.5
    -----
    <BLANKLINE>
    """
    out = [s.as_latex() if fmt == "latex" else s.as_html() if fmt == "html" else s.as_text()
           for s in summaries]
    sep = "\n\n" if fmt != "html" else "\n<br>\n"
    return note + sep + sep.join(out) + "\n"
