"""``rpose ship-regressors``: slim float16 copies of trained regressors into ``data/regressor/``."""

from __future__ import annotations

import argparse

from rposelib.experiments.regressors import DEFAULT_OUT, ship_regressors
from rposelib.pose3d.regressor import SHIPPED_DIR


def _cmd(args: argparse.Namespace) -> int:
    ship_regressors(args.src, args.dst, args.setting, args.preset)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``rpose ship-regressors``."""
    s = sub.add_parser("ship-regressors", help="copy slim fp16 regressor checkpoints to data/")
    s.add_argument("--src", default=str(DEFAULT_OUT))
    s.add_argument("--dst", default=str(SHIPPED_DIR))
    s.add_argument("--setting", default="compact")
    s.add_argument("--preset", default="itop", help="name prefix of the shipped files")
    s.set_defaults(func=_cmd)
