"""``rpose reproduce``: the main job (every stage of the paper on the embedded data, a report).

The work is :func:`rposelib.experiments.study.run_study`; see its module for the stages.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from rposelib.cli.args import (
    device,
    existing_dir,
    existing_file,
    output_dir,
    positive_float,
    positive_int,
    seed,
)
from rposelib.cli.commands import add_command
from rposelib.config import BUILD_DIR
from rposelib.experiments.study import SETTINGS, StudyOptions, run_study


def _panoptic_dirs(text: str) -> str:
    """``TRAIN[,TEST]``: one or two existing Panoptic sequence folders (argparse type)."""
    parts = [t for t in text.split(",") if t.strip()]
    if not 1 <= len(parts) <= 2:
        raise argparse.ArgumentTypeError(f"{text!r}: expected TRAIN or TRAIN,TEST folders")
    for t in parts:
        existing_dir(t)
    return text


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out", type=output_dir, default=str(BUILD_DIR), help="build folder (report in OUT/report)"
    )
    p.add_argument("--seed", type=seed, default=0, help="seed of every stage")
    p.add_argument("--smoke", action="store_true", help="tiny work (as the test command)")
    p.add_argument("--paper", action="store_true", help="the paper's training settings (GPU)")
    p.add_argument("--settings", nargs="*", default=list(SETTINGS), choices=SETTINGS)
    p.add_argument(
        "--detector",
        type=existing_file,
        default=None,
        help="2D detector checkpoint (default: shipped)",
    )
    p.add_argument("--train2d", action="store_true", help="train a fresh MPM first")
    p.add_argument("--train2d-minutes", type=positive_float, default=30.0, help="its time budget")
    p.add_argument(
        "--itop", type=existing_dir, default=None, help="folder with the ITOP side-view .h5 files"
    )
    p.add_argument(
        "--panoptic",
        type=_panoptic_dirs,
        default=None,
        help="Panoptic sequence folders TRAIN[,TEST] (Kinect data)",
    )
    p.add_argument(
        "--max-real-frames",
        type=positive_int,
        default=None,
        help="limit real frames per split (default all)",
    )
    p.add_argument(
        "--real",
        type=existing_dir,
        default=None,
        help="folder of real reference frames for the report's real-frames section "
        "(default ../shared/real beside the checkout, when it exists)",
    )
    p.add_argument(
        "--frames", type=positive_int, nargs=3, default=None, metavar=("TRAIN", "VAL", "TEST")
    )
    p.add_argument(
        "--device", type=device, default="cpu", help="torch device (2D CNN and regressor training)"
    )
    p.add_argument("--no-notebooks", action="store_true", help="do not execute the notebooks")
    p.add_argument(
        "--full-notebooks",
        action="store_true",
        help="execute the notebooks in default mode (minutes each) instead of the smoke mode",
    )


def _cmd(args: argparse.Namespace) -> int:
    names = {f.name for f in dataclasses.fields(StudyOptions)}
    opts = {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items() if k in names}
    return run_study(StudyOptions(**opts))


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``rpose reproduce``."""
    add_arguments(add_command(sub, "reproduce"))


def add_arguments(r: argparse.ArgumentParser) -> None:
    """Fill the parser of ``rpose reproduce``."""
    _add_arguments(r)
    r.set_defaults(func=_cmd)
