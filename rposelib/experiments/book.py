"""The executed notebooks as a book to browse offline: HTML copies and an index.

``rpose notebooks`` (and so ``make run``) executes every notebook into a build
folder; this module turns that folder into something a student opens with a
double click, without a network:

* :func:`notebook_html` exports one executed notebook with nbconvert, pointing
  its MathJax at the copy beside it (:func:`copy_mathjax`, from the
  ``jupyter-server-mathjax`` package) instead of a CDN, and without require.js
  (nothing in our outputs uses it: plotly figures carry their own plotly.js,
  progress bars are text);
* :func:`write_index` writes ``index.html``: the table of contents (each
  notebook's title and what it teaches), a link to each HTML copy and executed
  notebook, its run time and status, and the study's report when one exists.

Run times are kept in ``runs.json`` beside the copies, so that running a few
notebooks again (``rpose notebooks --only 03``) updates their rows only.
"""

from __future__ import annotations

import html
import json
import re
import shutil
from pathlib import Path

import jupyter_server_mathjax
import nbformat
from nbconvert import HTMLExporter
from nbconvert.filters.markdown_mistune import markdown2html_mistune

#: Folder (inside the book) that holds the MathJax copy.
MATHJAX_DIR = "mathjax"
#: MathJax 2's entry point with the configuration nbconvert's template expects.
MATHJAX_URL = f"{MATHJAX_DIR}/MathJax.js?config=TeX-AMS-MML_HTMLorMML-full,Safe"
RUNS_FILE = "runs.json"
INDEX_FILE = "index.html"
REPORT_HTML = "report.html"
_REQUIRE_JS = re.compile(r'<script src="https://[^"]*require(?:\.min)?\.js"></script>\s*')


def copy_mathjax(book_dir: Path) -> Path:
    """Copy MathJax (the ``jupyter-server-mathjax`` package's static files) into
    ``book_dir/mathjax`` unless a copy is there already; returns that folder."""
    src = Path(jupyter_server_mathjax.__file__).parent / "static"
    dst = Path(book_dir) / MATHJAX_DIR
    if not (dst / "MathJax.js").exists():
        tmp = dst.with_name(dst.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(src, tmp)
        shutil.rmtree(dst, ignore_errors=True)
        tmp.rename(dst)
    return dst


def notebook_html(nb: nbformat.NotebookNode) -> str:
    """nbconvert's HTML of an executed notebook, for a page beside :data:`MATHJAX_DIR`.

    The same export as ``jupyter nbconvert --to html``, except that MathJax is
    read from the book's own copy and the require.js tag (a CDN address) is left
    out, so the page needs no network.
    """
    body, _ = HTMLExporter(mathjax_url=MATHJAX_URL).from_notebook_node(nb)
    return _REQUIRE_JS.sub("", body, count=1)


def notebook_outline(path: Path) -> tuple[str, str]:
    """``(title, what it teaches)`` of a notebook: its first ``# `` heading, and the
    first bullet list after "What you will learn" joined into one line (or "")."""
    nb = nbformat.read(path, as_version=4)
    first = next((c.source for c in nb.cells if c.cell_type == "markdown"), "")
    title = next(
        (ln[2:].strip() for ln in first.splitlines() if ln.startswith("# ")), Path(path).stem
    )
    learn = first.split("What you will learn", 1)[1] if "What you will learn" in first else ""
    items, item = [], []
    for ln in learn.splitlines():
        s = ln.strip()
        if s.startswith(("* ", "- ")):
            if item:
                items.append(" ".join(item))
            item = [s[2:]]
        elif item and s and not s.startswith("**"):
            item.append(s)
        elif item:
            items.append(" ".join(item))
            item = []
            if s.startswith("**"):
                break
    if item:
        items.append(" ".join(item))
    return title, "; ".join(i.rstrip(";.") for i in items)


def record_runs(book_dir: Path, runs: list[tuple[str, float, str]], mode: str) -> dict:
    """Merge ``(name, seconds, status)`` rows into ``book_dir/runs.json``; returns all rows."""
    path = Path(book_dir) / RUNS_FILE
    table = json.loads(path.read_text()) if path.exists() else {}
    for name, seconds, status in runs:
        table[name] = {"seconds": round(float(seconds), 1), "status": status, "mode": mode}
    path.write_text(json.dumps(table, indent=1, sort_keys=True))
    return table


def write_index(book_dir: Path, notebook_dir: Path, report_md: Path | None = None) -> Path:
    """Write ``book_dir/index.html``: every notebook of ``notebook_dir`` with its title,
    what it teaches, links to its HTML copy and executed notebook (when they exist
    in ``book_dir``), its run time and status (from ``runs.json``); and, when
    ``report_md`` exists, the report rendered as ``report.html`` beside it.

    Returns:
        The index's path.
    """
    book_dir = Path(book_dir)
    runs_path = book_dir / RUNS_FILE
    runs = json.loads(runs_path.read_text()) if runs_path.exists() else {}
    rows = []
    for path in sorted(Path(notebook_dir).glob("*.ipynb")):
        title, learn = notebook_outline(path)
        page = path.with_suffix(".html").name
        run = runs.get(path.name)
        if (book_dir / page).exists():
            link = f'<a href="{html.escape(page)}">{html.escape(title)}</a>'
            link += f' <small>(<a href="{html.escape(path.name)}">.ipynb</a>)</small>'
        else:
            link = f"{html.escape(title)} <small>(not executed yet)</small>"
        when = f"{run['seconds']:.0f} s ({run['mode']})" if run else "-"
        status = html.escape(run["status"]) if run else "-"
        rows.append(
            f"<tr><td>{link}<br><span class='learn'>{html.escape(learn)}</span></td>"
            f"<td class='num'>{when}</td><td>{status}</td></tr>"
        )
    report = ""
    if report_md is not None and Path(report_md).exists():
        body = markdown2html_mistune(Path(report_md).read_text(encoding="utf-8"))
        (book_dir / REPORT_HTML).write_text(_page("rposelib: the study's report", body), "utf-8")
        report = (
            f'<p>The study behind <code>rpose reproduce</code>: <a href="{REPORT_HTML}">'
            "the report</a> (its tables, the real frames, the timings).</p>"
        )
    body = (
        "<h1>rposelib: the notebooks</h1>"
        "<p>Residual Pose (IROS 2020), taught step by step. Each notebook below was executed "
        "on this machine; open its HTML copy to read it with its figures, or the executed "
        "notebook in JupyterLab. Run times are wall-clock seconds; "
        "<em>smoke</em> marks a run on tiny data.</p>"
        f"{report}<table><thead><tr><th>notebook</th><th>run time</th><th>status</th></tr>"
        f"</thead><tbody>{''.join(rows)}</tbody></table>"
    )
    index = book_dir / INDEX_FILE
    index.write_text(_page("rposelib: the notebooks", body), encoding="utf-8")
    return index


def _page(title: str, body: str) -> str:
    style = (
        "body{font-family:sans-serif;max-width:60em;margin:2em auto;line-height:1.4}"
        "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:.3em .6em;"
        "vertical-align:top}.num{text-align:right;white-space:nowrap}"
        ".learn{color:#555;font-size:90%}"
    )
    return (
        f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}'
        f"</title><style>{style}</style></head><body>{body}</body></html>\n"
    )
