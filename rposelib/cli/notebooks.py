"""``rpose notebooks``: execute the notebooks into ``build/notebooks/`` (with outputs)."""

from __future__ import annotations

import argparse
from pathlib import Path

from rposelib.cli.args import nonempty, output_dir
from rposelib.cli.commands import add_command
from rposelib.config import BUILD_DIR


def _prefix(text: str) -> str:
    """A prefix of at least one notebook's name in ``notebooks/`` (argparse type)."""
    # here, not at the top: the notebook runner imports nbformat (seconds)
    from rposelib.experiments.notebooks import NOTEBOOK_DIR

    text = nonempty(text)
    names = sorted(p.name for p in NOTEBOOK_DIR.glob("*.ipynb"))
    if not any(n.startswith(text) for n in names):
        raise argparse.ArgumentTypeError(
            f"no notebook starts with {text!r}; expected a prefix of {names}"
        )
    return text


def _cmd(args: argparse.Namespace) -> int:
    # here, not at the top: the notebook runner imports nbformat (seconds)
    from rposelib.experiments.notebooks import execute_notebooks

    print(f"executing notebooks into {args.out} ({'smoke' if args.smoke else 'default'} mode)")
    res = execute_notebooks(Path(args.out), smoke=args.smoke, only=args.only)
    failed = [r for r in res if not r[2].startswith("ok")]
    return 1 if failed else 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``rpose notebooks``."""
    add_arguments(add_command(sub, "notebooks"))


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Fill the parser of ``rpose notebooks``."""
    p.add_argument(
        "--out", type=output_dir, default=str(BUILD_DIR / "notebooks"), help="output folder"
    )
    p.add_argument("--smoke", action="store_true", help="run under the smoke switch")
    p.add_argument("--only", nargs="*", type=_prefix, help="notebook name prefixes, e.g. 00 03")
    p.set_defaults(func=_cmd)
