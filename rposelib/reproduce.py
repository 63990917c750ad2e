"""The main job: ``rpose reproduce`` and ``rpose notebooks``.

``rpose notebooks`` executes every notebook under ``notebooks/`` into
``build/notebooks/`` (with outputs), in default mode or, with ``--smoke``,
under the smoke switch.

``rpose reproduce`` runs the study on the embedded synthetic data (see its
``--help``) and writes ``build/report/``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from rposelib.config import BUILD_DIR, REPO_ROOT, SMOKE_ENV
from rposelib.errors import ConfigError

NOTEBOOK_DIR = REPO_ROOT / "notebooks"


def execute_notebooks(
    out_dir: Path = BUILD_DIR / "notebooks",
    smoke: bool = False,
    only: list[str] | None = None,
    timeout: int | None = None,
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

    Returns:
        ``(name, seconds, status)`` per notebook; status is ``"ok"``, ``"ok (second
        try: ...)"`` or the error.
    """
    import nbformat
    from nbclient import NotebookClient
    from nbclient.exceptions import CellTimeoutError, DeadKernelError

    if timeout is None:
        timeout = 300 if smoke else 1800
    paths = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
    if only:
        paths = [p for p in paths if any(p.name.startswith(o) for o in only)]
        if not paths:
            raise ConfigError(f"no notebook in {NOTEBOOK_DIR} starts with any of {only}")
    out_dir.mkdir(parents=True, exist_ok=True)
    saved = os.environ.get(SMOKE_ENV)
    os.environ[SMOKE_ENV] = "1" if smoke else "0"
    os.environ.setdefault("OPEN3D_DISABLE_WEB_VISUALIZER", "true")
    os.environ.setdefault("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    results = []
    try:
        for path in paths:
            t0 = time.perf_counter()
            status, retried = "ok", ""
            for attempt in (1, 2):
                nb = nbformat.read(path, as_version=4)
                client = NotebookClient(
                    nb,
                    timeout=timeout,
                    kernel_name="python3",
                    resources={"metadata": {"path": str(NOTEBOOK_DIR)}},
                )
                try:
                    client.execute()
                    status = f"ok (second try: {retried})" if retried else "ok"
                    break
                except (CellTimeoutError, DeadKernelError) as exc:
                    status = _short_error(exc)
                    if attempt == 1:
                        retried = type(exc).__name__
                        print(f"  {path.name}: {status}; running it again", flush=True)
                except Exception as exc:  # noqa: BLE001 - reported per notebook
                    status = _short_error(exc)
                    break
            dt = time.perf_counter() - t0
            nbformat.write(nb, out_dir / path.name)
            print(f"  {path.name:<45s} {dt:7.1f} s  {status}", flush=True)
            results.append((path.name, dt, status))
    finally:
        if saved is None:
            os.environ.pop(SMOKE_ENV, None)
        else:
            os.environ[SMOKE_ENV] = saved
    return results


def _short_error(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines() or [""]
    return f"{type(exc).__name__}: {lines[-1][:200]}"


def _notebooks_cmd(args: argparse.Namespace) -> int:
    print(f"executing notebooks into {args.out} ({'smoke' if args.smoke else 'default'} mode)")
    res = execute_notebooks(Path(args.out), smoke=args.smoke, only=args.only)
    failed = [r for r in res if not r[2].startswith("ok")]
    return 1 if failed else 0


def _reproduce_cmd(args: argparse.Namespace) -> int:
    from rposelib.study import run_study

    return run_study(args)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("notebooks", help="execute the notebooks into build/notebooks")
    p.add_argument("--out", default=str(BUILD_DIR / "notebooks"), help="output folder")
    p.add_argument("--smoke", action="store_true", help="run under the smoke switch")
    p.add_argument("--only", nargs="*", help="notebook name prefixes, e.g. 00 03")
    p.set_defaults(func=_notebooks_cmd)

    r = sub.add_parser(
        "reproduce",
        help="the main job: data, 2D detector, lifting, regressors, Table 1/2 analogues, report",
    )
    from rposelib.study import add_study_arguments

    add_study_arguments(r)
    r.set_defaults(func=_reproduce_cmd)


if __name__ == "__main__":  # pragma: no cover
    from rposelib.cli import main

    sys.exit(main(["reproduce", *sys.argv[1:]]))
