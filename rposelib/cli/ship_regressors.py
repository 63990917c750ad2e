"""``rpose ship-regressors``: slim int8 (or float16) regressor copies into ``data/regressor/``."""

from __future__ import annotations

import argparse

from rposelib.cli.args import existing_dir, name, output_dir
from rposelib.cli.commands import add_command
from rposelib.experiments.regressors import DEFAULT_OUT, SHIP_PRECISIONS, ship_regressors
from rposelib.pose3d.regressor import SHIPPED_DIR


def _cmd(args: argparse.Namespace) -> int:
    ship_regressors(args.src, args.dst, args.setting, args.preset, args.precision)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``rpose ship-regressors``."""
    add_arguments(add_command(sub, "ship-regressors"))


def add_arguments(s: argparse.ArgumentParser) -> None:
    """Fill the parser of ``rpose ship-regressors``."""
    s.add_argument(
        "--src", type=existing_dir, default=str(DEFAULT_OUT), help="folder of trained regressors"
    )
    s.add_argument("--dst", type=output_dir, default=str(SHIPPED_DIR), help="folder to write")
    s.add_argument("--setting", type=name, default="compact", help="checkpoint prefix")
    s.add_argument("--preset", type=name, default="itop", help="name prefix of the shipped files")
    s.add_argument(
        "--precision",
        choices=SHIP_PRECISIONS,
        default="int8",
        help="how the Linear weights are stored: int8 rows with a scale per row (LZMA-packed, "
        "7 bits in the hidden blocks; rposelib.pose3d.train.ship_bits), or float16",
    )
    s.set_defaults(func=_cmd)
