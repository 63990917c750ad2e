"""Open exported HTML in headless Chromium and read back what rendered.

Used by ``tests/test_browser.py`` and handy to check an exported view on a
machine without a display. Chromium runs once per call with ``--dump-dom``
(after a virtual-time budget) and ``--screenshot``; the page must carry the
test hooks of :func:`rposelib.viz.export.export_html` (``test_hooks=True``),
whose JSON status is parsed from the dumped DOM.

WebGL without a GPU: ``--disable-gpu`` plus ``--use-angle=swiftshader
--enable-unsafe-swiftshader`` gives a software WebGL context (SwiftShader,
bundled with Debian's chromium); without the last flag Chromium 13x+ warns
that the automatic software fallback is deprecated.
"""

from __future__ import annotations

import html as html_lib
import json
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rposelib.errors import RposeError
from rposelib.viz.export import STATUS_ELEMENT_ID

__all__ = [
    "CHROMIUM_FLAGS",
    "BrowserReport",
    "find_chromium",
    "render_html",
    "screenshot_stats",
]

#: Flags every run uses (a fresh ``--user-data-dir`` is added per run).
CHROMIUM_FLAGS: tuple[str, ...] = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--hide-scrollbars",
    "--mute-audio",
)


def find_chromium() -> str | None:
    """Path of a Chromium binary (``$RPOSE_CHROMIUM``, /usr/bin/chromium, then PATH), or None."""
    env = os.environ.get("RPOSE_CHROMIUM")
    for cand in (env, "/usr/bin/chromium", "/usr/bin/chromium-browser"):
        if cand and os.path.isfile(cand) and os.access(cand, os.X_OK):
            return cand
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        found = shutil.which(name)
        if found:
            return found
    return None


@dataclass
class BrowserReport:
    """What headless Chromium saw.

    Attributes:
        status: the page's JSON status (see :mod:`rposelib.viz.export`), or None
            when the page had no status element.
        screenshot: path of the PNG screenshot (may not exist if Chromium failed).
        returncode: Chromium's exit status.
        command: the command line that ran.
        stderr: Chromium's stderr (log noise included).
    """

    status: dict | None
    screenshot: Path
    returncode: int
    command: list[str] = field(default_factory=list)
    stderr: str = ""

    @property
    def js_errors(self) -> list[str]:
        """JavaScript errors the page recorded (empty when none or no status)."""
        return list((self.status or {}).get("errors", []))

    @property
    def webgl_canvases(self) -> list[dict]:
        """Canvases with a WebGL context."""
        return [c for c in (self.status or {}).get("canvases", []) if c.get("kind")]


_STATUS_RE = re.compile(f'<pre id="{re.escape(STATUS_ELEMENT_ID)}">(.*?)</pre>', re.S)


def render_html(
    html_path: str | Path,
    screenshot_path: str | Path,
    chromium: str | None = None,
    window_size: tuple[int, int] = (1100, 750),
    virtual_time_ms: int = 10000,
    timeout_s: float = 120.0,
    extra_flags: tuple[str, ...] = (),
) -> BrowserReport:
    """Load ``html_path`` in headless Chromium, dump its DOM and take a screenshot.

    Args:
        html_path: the HTML file (exported with ``test_hooks=True``).
        screenshot_path: where to write the PNG (parent folders are created).
        chromium: the browser binary (default :func:`find_chromium`).
        window_size: ``(width, height)`` of the window, px.
        virtual_time_ms: ``--virtual-time-budget``: virtual time the page gets
            before the DOM is dumped (timers run fast in virtual time).
        timeout_s: wall-clock limit of the Chromium process, seconds.
        extra_flags: more command-line flags.

    Returns:
        A :class:`BrowserReport`.

    Raises:
        RposeError: when no Chromium is found or it does not finish in time.
    """
    chromium = chromium or find_chromium()
    if chromium is None:
        raise RposeError("no chromium binary found; run scripts/install_chromium.sh")
    html_path = Path(html_path).resolve()
    shot = Path(screenshot_path).resolve()
    shot.parent.mkdir(parents=True, exist_ok=True)
    if shot.exists():
        shot.unlink()
    with tempfile.TemporaryDirectory(prefix="rpose-chromium-") as profile:
        cmd = [
            chromium,
            *CHROMIUM_FLAGS,
            *extra_flags,
            f"--user-data-dir={profile}",
            f"--window-size={window_size[0]},{window_size[1]}",
            f"--virtual-time-budget={int(virtual_time_ms)}",
            f"--screenshot={shot}",
            "--dump-dom",
            html_path.as_uri(),
        ]
        try:
            proc = subprocess.run(
                cmd, capture_output=True, text=True, timeout=timeout_s, check=False
            )
        except subprocess.TimeoutExpired as e:
            raise RposeError(
                f"chromium did not finish within {timeout_s} s: {' '.join(cmd)}"
            ) from e
    m = _STATUS_RE.search(proc.stdout)
    status = json.loads(html_lib.unescape(m.group(1))) if m else None
    return BrowserReport(status, shot, proc.returncode, cmd, proc.stderr)


def screenshot_stats(path: str | Path) -> dict[str, float]:
    """How much a screenshot shows.

    Returns:
        ``{"height", "width", "std"`` (pixel standard deviation over all
        channels), ``"non_white"`` (fraction of pixels that are not near-white),
        ``"colours"`` (number of distinct colours, quantised to 4 bits per channel)}.
    """
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise RposeError(f"cannot read screenshot {path}")
    flat = img.reshape(-1, 3)
    q = (flat >> 4).astype(np.int32)
    codes = q[:, 0] * 256 + q[:, 1] * 16 + q[:, 2]
    return {
        "height": float(img.shape[0]),
        "width": float(img.shape[1]),
        "std": float(img.std()),
        "non_white": float(np.mean(np.any(flat < 240, axis=1))),
        "colours": float(len(np.unique(codes))),
    }


def dump_dom(
    url: str, chromium: str | None = None, virtual_time_ms: int = 5000, timeout_s: float = 120.0
) -> str:
    """The DOM of ``url`` (a ``file://`` address) after ``virtual_time_ms`` of virtual time,
    as headless Chromium serialises it (scripts have run: MathJax's output is in it)."""
    chromium = chromium or find_chromium()
    if chromium is None:
        raise RposeError("no chromium binary found; run scripts/install_chromium.sh")
    with tempfile.TemporaryDirectory(prefix="rpose-chromium-") as profile:
        cmd = [
            chromium,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            f"--virtual-time-budget={int(virtual_time_ms)}",
            "--dump-dom",
            url,
        ]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        except subprocess.TimeoutExpired as e:
            raise RposeError(f"chromium did not finish within {timeout_s} s: {url}") from e
    if proc.returncode != 0:
        raise RposeError(f"chromium failed on {url}: {proc.stderr[-1000:]}")
    return proc.stdout
