"""Self-contained HTML export of plotly figures (opens offline, no CDN).

:func:`export_html` writes one HTML file that embeds plotly.js (about 4.8 MB)
and the figure's JSON, so it opens in any browser without a network. With
``test_hooks=True`` it also injects a small script, run before plotly.js,
that records JavaScript errors and, once the plot has rendered, writes a JSON
status into ``<pre id="rpose-status">`` (number of plots and traces, every
canvas with its WebGL context and how many of its pixels were drawn, and the
errors). The project's browser test (``tests/support/browser.py``) reads that
status back from headless Chromium.
"""

from __future__ import annotations

from pathlib import Path

import plotly.graph_objects as go

from rposelib.errors import ValueRangeError

__all__ = ["STATUS_ELEMENT_ID", "STATUS_SCRIPT", "export_html", "inject_status_script"]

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
      plotly: (window.Plotly && window.Plotly.version) || null, errors: errors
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
</script>""".replace("__STATUS_ID__", STATUS_ELEMENT_ID)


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
