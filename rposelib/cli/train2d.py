"""``rpose train2d``: train a 2D pose CNN (MPM, RPM, HG) on depth frames.

Pretraining on synthetic people generated on the fly, then fine-tuning on
real shards (the paper's recipe: 13 epochs synthetic, 100 epochs real)::

    rpose train2d --arch mpm --synth itop:4000,panoptic:4000 --epochs 13 \\
        --out build/mpm_synth.pt --seed 0
    rpose train2d --arch mpm --data data/itop/train --init build/mpm_synth.pt \\
        --epochs 100 --out build/mpm_itop.pt --seed 0

``--data`` takes shard folders (:class:`rposelib.datasets.shards.ShardDataset`)
or the names of the embedded tiny sets (``itop_train``, ``panoptic_train``, ...).
The work is :func:`rposelib.experiments.detectors.train_detector`.
"""

from __future__ import annotations

import argparse
import os
import sys

from rposelib.cli.args import (
    add_workers_argument,
    device,
    existing_file,
    float_in,
    frame_spec,
    int_in,
    output_file,
    positive_float,
    positive_int,
    seed,
    synth_spec,
)
from rposelib.cli.commands import add_command
from rposelib.experiments.detectors import train_detector
from rposelib.pose2d.augment import AugmentParams
from rposelib.pose2d.detector import INPUT_SCALE_RANGE
from rposelib.pose2d.train import TrainConfig

__all__ = ["add_arguments", "register"]


#: Largest training canvas side, pixels (a 640x480 frame at the largest input scale fits).
MAX_CANVAS = 4096
#: Most canvases per step (what the detector takes in one batch).
MAX_BATCH = 1024


def _canvas(text: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"canvas must be HxW, e.g. 128x160, got {text!r}"
        ) from None
    if h < 8 or w < 8:
        raise argparse.ArgumentTypeError(f"canvas must be at least 8x8, got {text!r}")
    if h > MAX_CANVAS or w > MAX_CANVAS:
        raise argparse.ArgumentTypeError(
            f"canvas must be at most {MAX_CANVAS}x{MAX_CANVAS}, got {text!r}"
        )
    return h, w


def _cmd(args: argparse.Namespace) -> int:
    cfg = TrainConfig(
        arch=args.arch,
        epochs=args.epochs,
        batch_size=args.batch_size,
        lr=args.lr,
        canvas=tuple(args.canvas),
        input_scale=args.input_scale,
        label=args.label,
        augment=AugmentParams(enabled=not args.no_augment),
        seed=args.seed,
        threads=args.threads,
        max_minutes=args.max_minutes,
        steps_per_epoch=args.steps_per_epoch,
        pos_weight=args.pos_weight,
        stop_after=args.stop_after,
        ema=args.ema,
        sync_bn=not args.local_bn,
    )
    train_detector(
        cfg,
        args.out,
        data=args.data,
        synth=args.synth,
        val=args.val,
        val_synth=args.val_synth,
        init=args.init,
        resume=args.resume,
        cache=args.cache,
        device=args.device,
        progress=not args.no_progress,
        command="rpose " + " ".join(sys.argv[1:]) if sys.argv else "",
        workers=args.workers or os.cpu_count() or 1,
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``rpose train2d``."""
    add_arguments(add_command(sub, "train2d"))


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Fill the parser of ``rpose train2d``."""
    p.description = __doc__
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--arch", choices=("mpm", "rpm", "hg"), default="mpm")
    p.add_argument(
        "--data", nargs="*", type=frame_spec, default=[], help="shard folders or tiny-set names"
    )
    p.add_argument(
        "--synth",
        type=synth_spec,
        default=None,
        help="synthetic training frames generated on the fly, e.g. itop:4000,panoptic:4000",
    )
    p.add_argument(
        "--val", nargs="*", type=frame_spec, default=[], help="validation shard folders / tiny sets"
    )
    p.add_argument(
        "--val-synth",
        type=synth_spec,
        default=None,
        help="synthetic validation frames, e.g. itop:100,panoptic:100",
    )
    p.add_argument("--epochs", type=positive_int, default=10)
    p.add_argument(
        "--batch-size", type=int_in(1, MAX_BATCH), default=16, help="canvases per step (per rank)"
    )
    p.add_argument("--lr", type=positive_float, default=1e-3, help="Adam learning rate (> 0)")
    p.add_argument("--init", type=existing_file, default=None, help="checkpoint to fine-tune from")
    p.add_argument(
        "--out", type=output_file, required=True, help="model checkpoint to write (every epoch)"
    )
    p.add_argument("--resume", action="store_true", help="continue from OUT's state file")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--threads", type=int_in(1, 1024), default=2, help="torch CPU threads")
    p.add_argument(
        "--device", type=device, default="cpu", help="torch device to train on (cpu, cuda, mps)"
    )
    p.add_argument(
        "--max-minutes", type=positive_float, default=None, help="wall-clock budget (> 0)"
    )
    p.add_argument(
        "--steps-per-epoch", type=positive_int, default=None, help="cap on the steps of an epoch"
    )
    p.add_argument(
        "--input-scale",
        type=float_in(*INPUT_SCALE_RANGE),
        default=TrainConfig.input_scale,
        help="depth resized by this factor before the CNN (default %(default)s)",
    )
    p.add_argument("--canvas", type=_canvas, default=(128, 160), help="training canvas HxW")
    p.add_argument("--label", choices=("self", "visible", "valid"), default="self")
    p.add_argument("--no-augment", action="store_true")
    p.add_argument(
        "--pos-weight",
        type=positive_float,
        default=1.0,
        help="loss weight of the people's pixels (> 0; 1 = plain MSE)",
    )
    p.add_argument(
        "--stop-after",
        type=positive_int,
        default=None,
        help="end this run after epoch N (resumable)",
    )
    p.add_argument(
        "--ema",
        type=float_in(0.0, 1.0, hi_open=True),
        default=0.0,
        help="decay of a moving average of the weights, e.g. 0.999 (0 = off); "
        "the model file then holds the average",
    )
    p.add_argument(
        "--local-bn",
        action="store_true",
        help="under torchrun: batch norm over each rank's own batch (no per-layer "
        "communication, so it scales further, but a step no longer equals one process "
        "with the ranks' batches together); default: synchronised over the ranks",
    )
    p.add_argument(
        "--cache",
        type=output_file,
        default=None,
        help="npz of the prepared --synth frames (made if missing)",
    )
    # under torchrun each rank renders its own share of the --synth frames instead
    add_workers_argument(p, "the --synth frames are")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_cmd)
