"""``rpose publish2d``: the model-only copy of a trained 2D CNN, grouping tuned on fresh frames.

The command behind every ``data/pose2d/mpm_synth.pt``::

    rpose publish2d build/pose2d/stage9b.pt data/pose2d/mpm_synth.pt --tune-frames 25 --tune-seed 99
    rpose publish2d data/pose2d/mpm_synth.pt data/pose2d/mpm_synth.pt --precision float16
"""

from __future__ import annotations

import argparse

from rposelib.cli.args import existing_file, float_in, nonnegative_int, output_file, seed
from rposelib.cli.commands import add_command
from rposelib.errors import RposeError
from rposelib.experiments.detectors import PRECISIONS, publish_detector
from rposelib.pose2d.detector import INPUT_SCALE_RANGE
from rposelib.synth.scene import get_preset


def _preset(text: str) -> str:
    """A synthetic preset name, ``NAME`` or ``NAME@JOINTS`` (argparse type)."""
    try:
        get_preset(text)
    except RposeError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _cmd(args: argparse.Namespace) -> int:
    res = publish_detector(
        args.src,
        args.dst,
        tune_frames=args.tune_frames,
        tune_seed=args.tune_seed,
        presets=tuple(args.presets),
        input_scale=args.input_scale,
        precision=args.precision,
    )
    print(
        f"wrote {args.dst}: input scale {res['input_scale']}, grouping {res['grouping']}, "
        f"flip test {res['flip_test']}, tuning-frame F {res['val_f']}"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``rpose publish2d``."""
    add_arguments(add_command(sub, "publish2d"))


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Fill the parser of ``rpose publish2d``."""
    p.add_argument("src", type=existing_file, help="checkpoint written by rpose train2d")
    p.add_argument("dst", type=output_file, help="the published copy to write")
    p.add_argument(
        "--tune-frames",
        type=nonnegative_int,
        default=0,
        help="fresh synthetic frames per preset (0 = no tuning)",
    )
    p.add_argument("--tune-seed", type=seed, default=99, help="their seed (off the test seeds)")
    p.add_argument(
        "--presets",
        nargs="+",
        type=_preset,
        default=["itop", "panoptic"],
        help="synthetic presets of the tuning frames (e.g. itop_v2 panoptic_v2@itop for a "
        "detector of the realistic world)",
    )
    p.add_argument(
        "--input-scale",
        type=float_in(*INPUT_SCALE_RANGE),
        default=None,
        help="resize factor of the depth before the CNN in the published copy (default: the "
        "checkpoint's)",
    )
    p.add_argument(
        "--precision",
        choices=PRECISIONS,
        default=None,
        help="how the weights are stored: float32, float16 (half the size; the shipped "
        "file's) or int8 with one scale per output channel (LZMA-packed, about a quarter). "
        "Default: as the source holds them",
    )
    p.set_defaults(func=_cmd)
