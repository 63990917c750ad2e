"""The exported 3D view opens and renders in a real (headless) Chromium.

Chromium is Debian's ``chromium`` package; ``scripts/install_chromium.sh``
installs it (the test command runs it first). When it is missing this test
tries that script once (as root) and skips, saying why, only if Chromium is
still absent afterwards. The screenshot is kept under build/test-artifacts/.
"""

from __future__ import annotations

import json
import os
import subprocess

import pytest
import torch
from support.browser import find_chromium, render_html, screenshot_stats
from support.frames import stick_frame as demo_frame

from rposelib.config import BUILD_DIR, REPO_ROOT
from rposelib.viz import export_html, fake_predictions, frame_figure

torch.set_num_threads(1)
pytestmark = pytest.mark.browser

ARTIFACTS = BUILD_DIR / "test-artifacts"


@pytest.fixture(scope="module")
def chromium() -> str:
    path = find_chromium()
    if path:
        return path
    script = REPO_ROOT / "scripts" / "install_chromium.sh"
    why = "chromium is not installed"
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        pytest.skip(f"{why} and installing it needs root (run: sudo bash {script})")
    try:
        proc = subprocess.run(
            ["bash", str(script)], capture_output=True, text=True, timeout=900, check=False
        )
        log = proc.stdout + proc.stderr
    except subprocess.TimeoutExpired:
        log = "apt-get took more than 900 s"
    path = find_chromium()
    if not path:
        tail = log.strip().splitlines()[-3:]
        pytest.skip(f"{why} and {script.name} could not install it: {' | '.join(tail)}")
    return path


def test_exported_view_renders_webgl_without_js_errors(chromium):
    frame = demo_frame("itop", n_people=2, seed=0)
    pred = fake_predictions([frame], noise_cm=8, seed=0)[0]
    fig = frame_figure(frame, pred, max_points=4000)
    html = export_html(fig, ARTIFACTS / "browser_view.html", test_hooks=True)
    shot = ARTIFACTS / "browser_view.png"
    report = render_html(html, shot, chromium=chromium)
    print(f"\nscreenshot: {shot}\nstatus: {report.status}")
    assert report.returncode == 0, report.stderr[-2000:]
    assert report.status is not None, "the page wrote no status (did the script run?)"
    assert report.status["reason"] == "rendered", report.status
    assert report.js_errors == []
    assert report.status["plots"] == 1 and report.status["traces"] == len(fig.data)
    gl = report.webgl_canvases
    assert gl, f"no WebGL canvas: {report.status['canvases']}"
    assert max(c["drawn_pixels"] for c in gl) > 10_000, gl  # the scene drew something
    stats = screenshot_stats(shot)
    print(f"screenshot stats: {stats}")
    summary = {"screenshot": str(shot), "html": str(html), "status": report.status}
    summary |= {"screenshot_stats": stats, "command": report.command}
    (ARTIFACTS / "browser_report.json").write_text(json.dumps(summary, indent=1))
    assert stats["width"] > 0 and stats["std"] > 10 and stats["non_white"] > 0.02
    assert stats["colours"] > 50  # the error colour scale, the cloud, the text


def test_javascript_errors_are_reported(chromium, tmp_path):
    frame = demo_frame("itop", n_people=1, seed=0)
    html = export_html(frame_figure(frame, max_points=200), tmp_path / "e.html", test_hooks=True)
    broken = html.read_text().replace(
        "</body>", '<script>console.error("rpose-boom-1"); nosuchfunction();</script></body>'
    )
    html.write_text(broken)
    report = render_html(html, tmp_path / "e.png", chromium=chromium)
    assert report.status is not None and report.status["reason"] == "rendered"
    errors = " ".join(report.js_errors)
    assert "rpose-boom-1" in errors and "nosuchfunction" in errors
