"""Notebook 06 as static HTML: every plotly figure survives nbconvert, offline.

The notebook is executed once (smoke mode, as nbval runs it) in a kernel whose
environment lacks ``OPEN3D_DISABLE_WEB_VISUALIZER``, the way a student's
JupyterLab starts it, and exported with nbconvert's ``HTMLExporter``. The tests
check that each figure output carries offline HTML next to plotly's JSON, that
the HTML export holds one plot per figure output with plotly.js embedded once
(no CDN), that Open3D printed no web-visualiser banner, and, where headless
Chromium exists, that the exported page draws every figure without a network.
"""

from __future__ import annotations

import re
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from nbconvert import HTMLExporter
from support.browser import find_chromium, render_html

from rposelib.config import REPO_ROOT, SMOKE_ENV
from rposelib.experiments.notebooks import figures_in_html
from rposelib.viz.export import NOJS_NOTE_CLASS, inject_status_script

NOTEBOOK = REPO_ROOT / "notebooks" / "06_interactive_3d_inspection.ipynb"
PLOTLY_MIME = "application/vnd.plotly.v1+json"
_DIV_TAG = re.compile(r"<div\b[^>]*>")
_ID = re.compile(r'\bid="([^"]+)"')

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def executed(tmp_path_factory) -> nbformat.NotebookNode:
    """Notebook 06 executed in smoke mode, in a kernel without the Open3D switch."""
    build = tmp_path_factory.mktemp("build")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(SMOKE_ENV, "1")
        mp.setenv("RPOSE_BUILD_DIR", str(build))  # the notebook's exported view goes here
        mp.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
        mp.setenv("OMP_NUM_THREADS", "1")
        mp.delenv("OPEN3D_DISABLE_WEB_VISUALIZER", raising=False)  # as in a student's JupyterLab
        nb = nbformat.read(NOTEBOOK, as_version=4)
        client = NotebookClient(
            nb,
            timeout=600,
            kernel_name="python3",
            resources={"metadata": {"path": str(NOTEBOOK.parent)}},
        )
        client.execute()
    return nb


@pytest.fixture(scope="module")
def exported(executed, tmp_path_factory) -> Path:
    body, _ = HTMLExporter().from_notebook_node(executed)
    path = tmp_path_factory.mktemp("html") / "06.html"
    path.write_text(body, encoding="utf-8")
    return path


def figure_div_ids(html: str) -> list[str]:
    """Ids of the plotly figure ``<div>`` elements, in order (attribute order does not matter:
    nbconvert rewrites the tags)."""
    return [
        _ID.search(tag).group(1)
        for tag in _DIV_TAG.findall(html)
        if 'class="plotly-graph-div"' in tag and _ID.search(tag)
    ]


def figure_outputs(nb: nbformat.NotebookNode) -> list[dict]:
    """The outputs that hold a plotly figure, in notebook order."""
    return [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
        if o.output_type in ("display_data", "execute_result") and PLOTLY_MIME in o.data
    ]


def figure_cells(nb: nbformat.NotebookNode) -> list[int]:
    """Indices of the code cells that end by displaying a figure (last line ``fig_<name>``)."""
    return [
        i
        for i, c in enumerate(nb.cells)
        if c.cell_type == "code" and re.fullmatch(r"fig_\w+", c.source.strip().splitlines()[-1])
    ]


def test_every_figure_output_carries_offline_html(executed):
    figs = figure_outputs(executed)
    cells = figure_cells(executed)
    assert len(cells) >= 5 and len(figs) == len(cells), (len(figs), cells)
    for o in figs:
        html = o.data.get("text/html", "")
        assert len(figure_div_ids(html)) == 1, "a figure output without its HTML version"
        assert "https://" not in html and "http://" not in html  # nothing to fetch
        assert NOJS_NOTE_CLASS in html  # what a viewer without JavaScript shows instead
    # plotly.js itself is in the notebook exactly once (the set-up cell's output)
    scripts = [
        o
        for c in executed.cells
        if c.cell_type == "code"
        for o in c.outputs
        if "window.Plotly = Plotly" in o.get("data", {}).get("text/html", "")
    ]
    assert len(scripts) == 1


def test_html_export_holds_every_plotly_figure(executed, exported):
    html = exported.read_text(encoding="utf-8")
    ids = [figure_div_ids(o.data["text/html"])[0] for o in figure_outputs(executed)]
    assert figure_div_ids(html) == ids  # every figure, in order, nothing else
    for div_id in ids:
        assert re.search(rf'Plotly\.newPlot\(\s*"{div_id}"', html), div_id
    assert html.count("window.Plotly = Plotly") == 1  # plotly.js embedded once
    # and never fetched: the page's only remote scripts are nbconvert's own (require.js, MathJax)
    remote = re.findall(r'<script[^>]*\bsrc="(https?://[^"]+)"', html)
    assert not [u for u in remote if "plot" in u.lower()], remote
    assert html.index("window.Plotly = Plotly") < html.index(ids[0])  # defined before use


def test_no_open3d_web_visualiser_banner(executed):
    text = "\n".join(
        o.get("text", "") + str(o.get("data", {}).get("text/plain", ""))
        for c in executed.cells
        if c.cell_type == "code"
        for o in c.outputs
    )
    assert "WebVisualizer" not in text and "WebRTC" not in text
    assert "all checks passed" in text


@pytest.mark.browser
def test_exported_notebook_draws_every_figure_offline(executed, exported, tmp_path):
    chromium = find_chromium()
    if chromium is None:
        pytest.skip("chromium is not installed (scripts/install_chromium.sh installs it)")
    page = tmp_path / "06_hooked.html"
    page.write_text(inject_status_script(exported.read_text(encoding="utf-8")), encoding="utf-8")
    report = render_html(page, tmp_path / "06.png", chromium=chromium, virtual_time_ms=30000)
    assert report.returncode == 0, report.stderr[-2000:]
    assert report.status is not None and report.status["reason"] == "rendered", report.status
    assert report.status["plots"] == len(figure_outputs(executed)), report.status
    assert report.status["nojs_notes"] == 0, report.status  # every figure drew and removed it
    plotly_errors = [e for e in report.js_errors if "Plotly" in e or "plotly" in e]
    assert plotly_errors == [], plotly_errors


def test_figures_in_html_counts_what_nbconvert_can_show(executed) -> None:
    """The check ``rpose notebooks`` applies to every notebook, on 06 and on bare outputs."""
    figures, shown = figures_in_html(executed)
    assert figures >= 5 and shown == figures
    png = nbformat.v4.new_output("display_data", data={"image/png": "iVBOR", "text/plain": "x"})
    json_only = nbformat.v4.new_output("display_data", data={PLOTLY_MIME: {}, "text/plain": "x"})
    text = nbformat.v4.new_output("stream", text="hello")
    cell = nbformat.v4.new_code_cell(outputs=[png, json_only, text])
    assert figures_in_html(nbformat.v4.new_notebook(cells=[cell])) == (2, 1)


_PLOTLY_USERS = re.compile(
    r"\bplotly\b|frame_figure|browse_figure|compare_variants|FrameBrowser|skeleton_traces"
)


@pytest.mark.parametrize(
    "path", sorted((REPO_ROOT / "notebooks").glob("*.ipynb")), ids=lambda p: p.name
)
def test_a_notebook_that_draws_plotly_keeps_html(path: Path) -> None:
    """Matplotlib figures export as PNG; a plotly figure only with the notebook renderer."""
    nb = nbformat.read(path, as_version=4)
    code = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    if _PLOTLY_USERS.search(code):
        assert "use_notebook_renderer()" in code, (
            f"{path.name} draws plotly figures: call rposelib.viz.use_notebook_renderer() in its "
            "set-up cell, or its HTML export loses them"
        )
