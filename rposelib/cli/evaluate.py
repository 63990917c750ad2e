"""``rpose evaluate``: the Table 2 analogue (AP@10cm, MPJPE per part) of trained regressors.

For the lifted-only baseline and every variant found, on the synthetic test
stream, the embedded tiny test set (``--tiny``) or ITOP files (``--itop DIR``).
The work is :func:`rposelib.experiments.regressors.evaluate_regressors`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rposelib.cli.args import (
    add_data_arguments,
    existing_dir,
    name,
    output_file,
    positive_int,
)
from rposelib.cli.commands import add_command


def _cmd(args: argparse.Namespace) -> int:
    # here, not at the top: the experiments import torch and the synthetic world
    from rposelib.experiments.regressors import evaluate_regressors

    text = evaluate_regressors(
        checkpoints=args.checkpoints,
        setting=args.setting,
        preset=args.preset,
        seed=args.seed,
        keypoints=args.keypoints,
        detector=args.detector,
        n_test=args.n_test,
        tiny=args.tiny,
        itop=args.itop,
        max_frames=args.max_frames,
        cache=args.cache,
    )
    if args.markdown:
        Path(args.markdown).write_text(text)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``rpose evaluate``."""
    add_arguments(add_command(sub, "evaluate"))


def add_arguments(e: argparse.ArgumentParser) -> None:
    """Fill the parser of ``rpose evaluate``."""
    e.add_argument(
        "--checkpoints",
        type=existing_dir,
        default=None,
        help="folder with <setting>-<variant>.pt [and prior.npz] (default build/regressor if it "
        "has them, else the shipped data/regressor/<preset>_<variant>.pt)",
    )
    e.add_argument(
        "--setting", type=name, default="compact", help="checkpoint prefix (compact, paper)"
    )
    e.add_argument("--n-test", type=positive_int, default=1000, help="synthetic test frames")
    e.add_argument("--tiny", action="store_true", help="the embedded tiny test set instead")
    e.add_argument(
        "--itop",
        type=existing_dir,
        default=None,
        help="folder with the ITOP side-view test .h5 files",
    )
    e.add_argument(
        "--max-frames", type=positive_int, default=None, help="limit ITOP frames (default all)"
    )
    e.add_argument(
        "--markdown", type=output_file, default=None, help="also write the tables to this file"
    )
    add_data_arguments(e)
    e.set_defaults(func=_cmd)
