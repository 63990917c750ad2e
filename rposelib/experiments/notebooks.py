"""Notebook execution: every notebook under ``notebooks/`` into a build folder.

:func:`execute_notebooks` runs them with outputs (``rpose notebooks``, and the
last step of ``rpose reproduce``), in default mode or under the smoke switch,
and writes a static HTML copy of each beside it, with an ``index.html`` that opens
offline (:mod:`rposelib.experiments.book`). :func:`figures_in_html` checks
that every figure a notebook produced is one the HTML copy can show: a figure
output (a matplotlib PNG, a plotly figure) needs a representation that
nbconvert renders (``text/html``, an image), not only a MIME type that needs a
JupyterLab extension (plotly's JSON).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellTimeoutError, DeadKernelError
from nbconvert.preprocessors.coalescestreams import CoalesceStreamsPreprocessor

from rposelib.config import BUILD_DIR, REPO_ROOT, SMOKE_ENV, set_environment_defaults
from rposelib.errors import ConfigError
from rposelib.experiments.book import copy_mathjax, notebook_html, record_runs, write_index

NOTEBOOK_DIR = REPO_ROOT / "notebooks"

#: MIME types of figure outputs: images, and plotly's JSON (drawn by JupyterLab only).
FIGURE_MIME_TYPES = ("image/png", "image/jpeg", "image/svg+xml", "application/vnd.plotly.v1+json")
#: What nbconvert's HTML export can show of an output (its display priority, less text).
HTML_SHOWABLE = ("text/html", "image/svg+xml", "image/png", "image/jpeg")


def figures_in_html(nb: nbformat.NotebookNode) -> tuple[int, int]:
    """``(figures, shown)``: figure outputs of an executed notebook, and how many of them
    its HTML export shows (see the module docstring)."""
    figures = shown = 0
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            data = out.get("data", {})
            if any(m in data for m in FIGURE_MIME_TYPES):
                figures += 1
                shown += any(m in data for m in HTML_SHOWABLE)
    return figures, shown


def execute_notebooks(
    out_dir: Path = BUILD_DIR / "notebooks",
    smoke: bool = False,
    only: list[str] | None = None,
    timeout: int | None = None,
    notebook_dir: Path = NOTEBOOK_DIR,
) -> list[tuple[str, float, str]]:
    """Execute the notebooks into ``out_dir``.

    A notebook whose cell times out, or whose kernel dies, is run once more with a
    fresh kernel: the kernel channels of a long job on a busy machine have been
    seen to lose a reply, which leaves the client waiting on an idle kernel.

    Args:
        out_dir: folder for the executed copies.
        smoke: run under the smoke switch (tiny work).
        only: name prefixes (e.g. ``["00", "03"]``) to run; default all.
        timeout: per-cell timeout, seconds (default 300 under the smoke switch,
            where every cell takes seconds, else 1800).
        notebook_dir: the folder of notebooks to run (default ``notebooks/``).

    The book's ``index.html`` in ``out_dir`` (see :func:`rposelib.experiments.book.write_index`)
    lists every notebook with its run time and links the report
    ``out_dir/../report/report.md`` when it exists.

    Returns:
        ``(name, seconds, status)`` per notebook; status is ``"ok"``, ``"ok (second
        try: ...)"`` or the error, which includes figures the HTML copy (written as
        ``<name>.html`` beside the executed notebook) could not show.
    """
    if timeout is None:
        timeout = 300 if smoke else 1800
    paths = sorted(Path(notebook_dir).glob("*.ipynb"))
    if only:
        paths = [p for p in paths if any(p.name.startswith(o) for o in only)]
        if not paths:
            raise ConfigError(f"no notebook in {notebook_dir} starts with any of {only}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    copy_mathjax(out_dir)
    saved = os.environ.get(SMOKE_ENV)
    os.environ[SMOKE_ENV] = "1" if smoke else "0"
    set_environment_defaults()  # the kernels inherit them (Open3D quiet)
    os.environ.setdefault("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    results = []
    try:
        for path in paths:
            t0 = time.perf_counter()
            nb, status = _execute(path, timeout)
            dt = time.perf_counter() - t0
            _tidy_streams(nb)
            nbformat.write(nb, out_dir / path.name)
            (out_dir / path.name).with_suffix(".html").write_text(
                notebook_html(nb), encoding="utf-8"
            )
            figures, shown = figures_in_html(nb)
            if shown < figures:
                status = f"only {shown} of {figures} figures show in the HTML copy ({status})"
            print(f"  {path.name:<45s} {dt:7.1f} s  {status}  [{figures} figures]", flush=True)
            results.append((path.name, dt, status))
            record_runs(out_dir, results[-1:], "smoke" if smoke else "default")
            write_index(out_dir, notebook_dir, out_dir.parent / "report" / "report.md")
    finally:
        if saved is None:
            os.environ.pop(SMOKE_ENV, None)
        else:
            os.environ[SMOKE_ENV] = saved
    return results


def _execute(path: Path, timeout: int) -> tuple[nbformat.NotebookNode, str]:
    """Run one notebook (a second time with a fresh kernel after a cell timeout or a dead
    kernel); returns the executed notebook and its status."""
    retried = ""
    for attempt in (1, 2):
        nb = nbformat.read(path, as_version=4)
        client = NotebookClient(
            nb,
            timeout=timeout,
            kernel_name="python3",
            resources={"metadata": {"path": str(path.parent)}},
        )
        try:
            client.execute()
            return nb, f"ok (second try: {retried})" if retried else "ok"
        except (CellTimeoutError, DeadKernelError) as exc:
            status = _short_error(exc)
            if attempt == 1:
                retried = type(exc).__name__
                print(f"  {path.name}: {status}; running it again", flush=True)
        except Exception as exc:  # noqa: BLE001 - reported per notebook
            return nb, _short_error(exc)
    return nb, status


def _tidy_streams(nb: nbformat.NotebookNode) -> None:
    """Keep one text line per progress bar: consecutive stream outputs merged, carriage
    returns applied (nbconvert's coalescing), then blank stream outputs dropped (a bar's
    closing newline that a ``print`` between its updates left alone)."""
    CoalesceStreamsPreprocessor().preprocess(nb, {})
    for cell in nb.cells:
        if "outputs" in cell:
            cell.outputs = [o for o in cell.outputs if o.output_type != "stream" or o.text.strip()]


def _short_error(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines() or [""]
    return f"{type(exc).__name__}: {lines[-1][:200]}"
