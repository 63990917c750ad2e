"""Self-contained HTML export of plotly figures (opens offline, no CDN).

:func:`export_html` writes one HTML file that embeds plotly.js (about 4.8 MB)
and the figure's JSON, so it opens in any browser without a network. With
``test_hooks=True`` it also injects a small script, run before plotly.js,
that records JavaScript errors and, once the plot has rendered, writes a JSON
status into ``<pre id="rpose-status">`` (number of plots and traces, every
canvas with its WebGL context and how many of its pixels were drawn, the
errors, and how many "needs JavaScript" notes of figures that did not draw
remain). The project's browser test (``tests/support/browser.py``) reads that
status back from headless Chromium.

:func:`use_notebook_renderer` is the one place that chooses how notebooks show
plotly figures: every figure output carries plotly's JSON MIME type (which
JupyterLab's plotly extension renders) *and* an offline HTML version (which
nbconvert's HTML export and other static viewers use), with plotly.js embedded
once per notebook instead of fetched from a CDN.
"""

from __future__ import annotations

import uuid
from pathlib import Path
from typing import Any

import plotly
import plotly.graph_objects as go
import plotly.io as pio
from plotly.io.base_renderers import MimetypeRenderer
from plotly.offline import get_plotlyjs

from rposelib.errors import ValueRangeError

__all__ = [
    "NOJS_NOTE",
    "NOJS_NOTE_CLASS",
    "NOTEBOOK_RENDERERS",
    "OFFLINE_HTML_RENDERER",
    "OfflineHtmlRenderer",
    "STATUS_ELEMENT_ID",
    "STATUS_SCRIPT",
    "export_html",
    "inject_status_script",
    "plotlyjs_bundle",
    "use_notebook_renderer",
]

#: Name under which :class:`OfflineHtmlRenderer` is registered with plotly.
OFFLINE_HTML_RENDERER = "rpose_offline_html"

#: The renderer set notebooks use: plotly's JSON MIME type plus offline HTML.
NOTEBOOK_RENDERERS = f"plotly_mimetype+{OFFLINE_HTML_RENDERER}"

#: CSS class of the note an HTML figure shows where no JavaScript runs (e.g. GitHub).
NOJS_NOTE_CLASS = "rpose-nojs"

#: Text of that note; the figure's own script removes it once the plot is drawn.
NOJS_NOTE = (
    "[interactive plotly figure: it needs JavaScript. Open the notebook in Jupyter, "
    "or its HTML export (jupyter nbconvert --to html), to see it.]"
)

#: id of the ``<pre>`` element the test hooks fill with the JSON status.
STATUS_ELEMENT_ID = "rpose-status"

#: The test hook (a ``<script>`` element); it must run before plotly.js.
STATUS_SCRIPT = """<script>
(function () {
  var errors = [];
  window.__rposeErrors = errors;
  window.addEventListener('error', function (e) {
    var where = e.filename ? ' @' + e.filename + ':' + e.lineno : '';
    errors.push('error: ' + (e.message || String(e)) + where);
  });
  window.addEventListener('unhandledrejection', function (e) {
    errors.push('unhandledrejection: ' + String(e.reason));
  });
  var origError = console.error;
  console.error = function () {
    errors.push('console.error: ' + Array.prototype.map.call(arguments, String).join(' '));
    return origError.apply(console, arguments);
  };
  function canvasInfo(cv) {
    var gl = null, kind = null;
    ['webgl2', 'webgl', 'experimental-webgl'].forEach(function (k) {
      if (!gl) { try { var g = cv.getContext(k); if (g) { gl = g; kind = k; } } catch (err) {} }
    });
    var drawn = -1;
    if (gl) {
      var w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
      var px = new Uint8Array(w * h * 4);
      gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
      drawn = 0;
      for (var i = 3; i < px.length; i += 4) { if (px[i] > 0) drawn++; }
    }
    return {kind: kind, width: cv.width, height: cv.height, drawn_pixels: drawn};
  }
  function report(reason) {
    var plots = document.querySelectorAll('.js-plotly-plot');
    var traces = 0;
    plots.forEach(function (gd) { traces += (gd.data || []).length; });
    var canvases = [];
    document.querySelectorAll('.gl-container canvas').forEach(function (cv) {
      canvases.push(canvasInfo(cv));
    });
    var pre = document.getElementById('__STATUS_ID__');
    if (!pre) {
      pre = document.createElement('pre');
      pre.id = '__STATUS_ID__';
      document.body.appendChild(pre);
    }
    pre.textContent = JSON.stringify({
      reason: reason, plots: plots.length, traces: traces, canvases: canvases,
      plotly: (window.Plotly && window.Plotly.version) || null, errors: errors,
      nojs_notes: document.querySelectorAll('.__NOJS_CLASS__').length
    });
  }
  var tries = 0;
  function poll() {
    tries++;
    var plots = document.querySelectorAll('.js-plotly-plot');
    var ready = plots.length > 0 && Array.prototype.every.call(plots, function (gd) {
      return gd._fullLayout && gd.querySelector('.main-svg');
    });
    if (ready) { setTimeout(function () { report('rendered'); }, 500); }
    else if (tries < 50) { setTimeout(poll, 200); }
    else { report('timeout'); }
  }
  window.addEventListener('load', function () { setTimeout(poll, 100); });
})();
</script>""".replace("__STATUS_ID__", STATUS_ELEMENT_ID).replace("__NOJS_CLASS__", NOJS_NOTE_CLASS)


class OfflineHtmlRenderer(MimetypeRenderer):
    """A plotly renderer that gives each figure as ``text/html`` needing no network.

    Unlike plotly's ``"notebook"`` renderer it references no CDN (no MathJax
    script), and the HTML starts with a short note (:data:`NOJS_NOTE`) that the
    figure's script removes after ``Plotly.newPlot``: a viewer that runs no
    JavaScript (GitHub's preview, an untrusted notebook) shows the note instead
    of an empty space. plotly.js itself is not in the figure's HTML; it is
    embedded once by :func:`use_notebook_renderer`.

    Args:
        config: plotly config (e.g. ``{"displaylogo": False}``).
    """

    def __init__(self, config: dict[str, Any] | None = None) -> None:
        self.config = dict(config or {})

    def to_mimebundle(self, fig_dict: dict[str, Any]) -> dict[str, str]:
        """``{"text/html": note + <div> + <script>Plotly.newPlot(...)</script>}``."""
        div_id = str(uuid.uuid4())
        note_id = f"{NOJS_NOTE_CLASS}-{div_id}"
        remove_note = f"var n = document.getElementById('{note_id}'); if (n) {{ n.remove(); }}"
        html = pio.to_html(
            fig_dict,
            config=self.config,
            include_plotlyjs=False,
            include_mathjax=False,
            full_html=False,
            div_id=div_id,
            default_width="100%",
            default_height=525,
            post_script=[remove_note],
            validate=False,
        )
        note = f'<p id="{note_id}" class="{NOJS_NOTE_CLASS}">{NOJS_NOTE}</p>'
        return {"text/html": note + html}


def plotlyjs_bundle() -> dict[str, str]:
    """A display bundle that defines ``window.Plotly`` (plotly.js, about 4.8 MB, embedded).

    Returns:
        ``{"text/html": "<script>...</script>", "text/plain": "..."}``.
    """
    script = (
        "<script>window.PlotlyConfig = {MathJaxConfig: 'local'};</script>\n"
        f"<script>{get_plotlyjs()}</script>"
    )
    return {
        "text/html": script,
        "text/plain": f"plotly.js for plotly {plotly.__version__} (embedded, offline)",
    }


def use_notebook_renderer() -> str:
    """Make notebook figures render in JupyterLab *and* in static HTML, offline.

    Sets ``plotly.io.renderers.default`` to :data:`NOTEBOOK_RENDERERS`: every
    figure output then holds plotly's JSON MIME type (JupyterLab's plotly
    extension draws it) and the HTML of :class:`OfflineHtmlRenderer`
    (nbconvert's HTML export, VS Code and other viewers draw that). In an IPython
    kernel it also displays plotly.js once, as this cell's output, which is what
    the figures' HTML calls in an exported page; call it in the notebook's
    set-up cell, before the first figure. Outside IPython it only sets the
    default renderer.

    Returns:
        The renderer string now in use.
    """
    if OFFLINE_HTML_RENDERER not in pio.renderers:
        pio.renderers[OFFLINE_HTML_RENDERER] = OfflineHtmlRenderer(config={"displaylogo": False})
    pio.renderers.default = NOTEBOOK_RENDERERS
    try:  # IPython only where there is a kernel to display into
        from IPython import get_ipython
        from IPython.display import display  # (as above)
    except ImportError:  # no IPython: nothing to display into
        return NOTEBOOK_RENDERERS
    if get_ipython() is not None:
        display(plotlyjs_bundle(), raw=True)
    return NOTEBOOK_RENDERERS


def inject_status_script(html: str) -> str:
    """Insert :data:`STATUS_SCRIPT` at the start of ``<head>`` (before plotly.js)."""
    i = html.find("<head>")
    if i < 0:
        raise ValueRangeError("HTML has no <head> element; cannot inject the status script")
    i += len("<head>")
    return html[:i] + "\n" + STATUS_SCRIPT + "\n" + html[i:]


def export_html(
    fig: go.Figure,
    path: str | Path,
    title: str = "rposelib 3D view",
    test_hooks: bool = False,
) -> Path:
    """Write ``fig`` to a self-contained HTML file (plotly.js embedded, works offline).

    Args:
        fig: the figure.
        path: output file (parent folders are created).
        title: the page title.
        test_hooks: inject :data:`STATUS_SCRIPT` so a headless browser can
            report rendering status and JavaScript errors.

    Returns:
        The written path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    html = fig.to_html(
        include_plotlyjs=True,
        full_html=True,
        config={"displaylogo": False, "responsive": True},
        auto_play=False,  # an animated figure waits for its play button
    )
    html = html.replace("<head>", f"<head>\n<title>{_escape(title)}</title>", 1)
    if test_hooks:
        html = inject_status_script(html)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(html, encoding="utf-8")
    tmp.replace(path)
    return path


def _escape(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
