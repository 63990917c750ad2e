"""``rpose train2d``: train a 2D pose CNN (MPM, RPM, HG) on depth frames.

Pretraining on synthetic people generated on the fly, then fine-tuning on
real shards (the paper's recipe: 13 epochs synthetic, 100 epochs real)::

    rpose train2d --arch mpm --synth itop:4000,panoptic:4000 --epochs 13 \\
        --out build/mpm_synth.pt --seed 0
    rpose train2d --arch mpm --data data/itop/train --init build/mpm_synth.pt \\
        --epochs 100 --out build/mpm_itop.pt --seed 0

``--data`` takes shard folders (:class:`rposelib.datasets.shards.ShardDataset`)
or the names of the embedded tiny sets (``itop_train``, ``panoptic_train``, ...).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from rposelib.config import torch_device
from rposelib.errors import ConfigError
from rposelib.frames import Frame

__all__ = ["register", "run_train2d", "load_frames"]

TINY_NAMES = ("itop_train", "itop_test", "panoptic_train", "panoptic_test")


def load_frames(spec: str) -> list[Frame]:
    """Frames of a shard folder, or of an embedded tiny set named in :data:`TINY_NAMES`."""
    path = Path(spec)
    if path.exists():
        from rposelib.datasets.shards import load_frames as load_shards

        return list(load_shards(path))
    if spec in TINY_NAMES:
        from rposelib.datasets.shards import load_tiny

        return list(load_tiny(spec))
    raise ConfigError(
        f"--data {spec!r}: no such shard folder, and not one of the tiny sets {TINY_NAMES}"
    )


def _canvas(text: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"canvas must be HxW, e.g. 128x160, got {text!r}"
        ) from None
    if h < 8 or w < 8:
        raise argparse.ArgumentTypeError(f"canvas must be at least 8x8, got {text!r}")
    return h, w


def register(subparsers: Any) -> None:
    """Add ``train2d`` to the ``rpose`` sub-commands."""
    p = subparsers.add_parser(
        "train2d",
        help="train a 2D pose CNN (MPM / RPM / HG) on synthetic or real depth frames",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--arch", choices=("mpm", "rpm", "hg"), default="mpm")
    p.add_argument("--data", nargs="*", default=[], help="shard folders or tiny-set names")
    p.add_argument(
        "--synth",
        default=None,
        help="synthetic training frames generated on the fly, e.g. itop:4000,panoptic:4000",
    )
    p.add_argument("--val", nargs="*", default=[], help="validation shard folders / tiny sets")
    p.add_argument(
        "--val-synth", default=None, help="synthetic validation frames, e.g. itop:100,panoptic:100"
    )
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--init", default=None, help="checkpoint to fine-tune from")
    p.add_argument("--out", required=True, help="model checkpoint to write (every epoch)")
    p.add_argument("--resume", action="store_true", help="continue from OUT's state file")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--device", default="cpu", help="torch device to train on (cpu, cuda, mps)")
    p.add_argument("--max-minutes", type=float, default=None, help="wall-clock budget")
    p.add_argument("--steps-per-epoch", type=int, default=None)
    p.add_argument("--input-scale", type=float, default=0.5)
    p.add_argument("--canvas", type=_canvas, default=(128, 160), help="training canvas HxW")
    p.add_argument("--label", choices=("self", "visible", "valid"), default="self")
    p.add_argument("--no-augment", action="store_true")
    p.add_argument(
        "--pos-weight", type=float, default=1.0, help="loss weight of the people's pixels"
    )
    p.add_argument(
        "--stop-after", type=int, default=None, help="end this run after epoch N (resumable)"
    )
    p.add_argument(
        "--ema",
        type=float,
        default=0.0,
        help="decay of a moving average of the weights, e.g. 0.999 (0 = off); "
        "the model file then holds the average",
    )
    p.add_argument(
        "--cache", default=None, help="npz of the prepared --synth frames (made if missing)"
    )
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run_train2d)


def _synth_samples(spec: str, seed: int, input_scale: float, label: str, progress: bool):
    from rposelib.pose2d.train import parse_synth_spec, prepare_samples, synth_frames

    out = []
    for k, (preset, n) in enumerate(parse_synth_spec(spec)):
        out.extend(
            prepare_samples(
                synth_frames(preset, n, seed + 7919 * k, progress=progress), input_scale, label
            )
        )
    return out


def run_train2d(args: argparse.Namespace) -> int:
    """Run ``rpose train2d``; returns the exit status."""
    from rposelib.pose2d.augment import AugmentParams
    from rposelib.pose2d.train import (
        TrainConfig,
        parse_synth_spec,
        prepare_samples,
        synth_frames,
        train,
    )

    if not args.data and not args.synth:
        raise ConfigError("train2d needs --data and/or --synth")
    device = torch_device(args.device)  # fail before any frame is made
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
    )
    progress = not args.no_progress
    t0 = time.perf_counter()
    samples = []
    for spec in args.data:
        samples.extend(prepare_samples(load_frames(spec), cfg.input_scale, cfg.label))
    if args.synth:
        from rposelib.pose2d.train import load_samples, save_samples

        if args.cache and Path(args.cache).is_file():
            samples.extend(load_samples(args.cache))
        else:
            # training frames use seeds >= 1000 so they never repeat the validation ones
            syn = _synth_samples(args.synth, 1000 + args.seed, cfg.input_scale, cfg.label, progress)
            if args.cache:
                save_samples(args.cache, syn)
            samples.extend(syn)
    val: dict[str, Iterable[Frame]] = {}
    for spec in args.val:
        val[Path(spec).name or spec] = load_frames(spec)
    if args.val_synth:
        for preset, n in parse_synth_spec(args.val_synth):
            val[preset] = list(synth_frames(preset, n, 1 + args.seed, progress=progress))
    val_txt = ", ".join(f"{k}:{len(v)}" for k, v in val.items()) or "none"
    print(
        f"train2d: {len(samples)} training frames, validation {val_txt} "
        f"(prepared in {time.perf_counter() - t0:.0f} s)",
        file=sys.stderr,
    )
    trained_on = {
        "data": list(args.data),
        "synth": args.synth,
        "val": list(args.val),
        "val_synth": args.val_synth,
        "command": "rpose " + " ".join(sys.argv[1:]) if sys.argv else "",
    }
    _, history = train(
        cfg,
        samples,
        val,
        out=args.out,
        init=args.init,
        resume=args.resume,
        trained_on=trained_on,
        progress=progress,
        device=device,
    )
    print(f"train2d: wrote {args.out} after {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 0
