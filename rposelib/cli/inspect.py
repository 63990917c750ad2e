"""``rpose inspect PATH``: summarise any dataset the readers understand.

The work is :func:`rposelib.datasets.inspect.inspect_path`; see its module for the layouts.
"""

from __future__ import annotations

import argparse

from rposelib.cli.args import existing_path, int_list, positive_int
from rposelib.cli.commands import add_command


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``rpose inspect``."""
    add_arguments(add_command(sub, "inspect"))


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Fill the parser of ``rpose inspect``."""
    p.description = (
        "Print frames, people, valid joints and the depth range of an ITOP h5 pair, a "
        "Panoptic sequence folder, a UTD-MHAD folder or aA_sS_tT_{depth,skeleton}.mat "
        "file, a depth file (.npy/.npz/.mat/.png/depthdata.dat), a RealSense recording "
        "(.db3/.bag) or a synthetic shard folder."
    )
    p.add_argument("path", type=existing_path, help="file or folder")
    p.add_argument(
        "--camera",
        choices=("itop", "panoptic"),
        default=None,
        help="camera preset for a single depth file (default: by image size) or UTD-MHAD "
        "(default: itop)",
    )
    p.add_argument(
        "--units",
        choices=("mm", "m"),
        default=None,
        help="units of a single depth file (default: auto, integers = mm, small floats = m)",
    )
    p.add_argument(
        "--nodes",
        type=int_list(1, 10),
        default=None,
        help="Panoptic Kinect nodes, e.g. 1,2 (default: every KINECTNODE folder present)",
    )
    p.add_argument(
        "--max-frames",
        type=positive_int,
        default=50,
        help="frames read for depth statistics (default 50)",
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    # here, not at the top: the readers import torch
    from rposelib.datasets.inspect import format_summary, inspect_path

    summary = inspect_path(
        args.path,
        camera=args.camera,
        units=args.units or "auto",
        nodes=args.nodes,
        max_frames=args.max_frames,
    )
    print(format_summary(summary))
    return 0
