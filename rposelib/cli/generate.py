"""``rpose generate``: write synthetic frames to shards.

Example::

    rpose generate --preset itop --frames 300 --seed 1 --out data/synth/itop_train
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from rposelib.datasets.shards import write_shards
from rposelib.synth.generate import check_generate_args, iter_frames
from rposelib.synth.scene import PRESETS

__all__ = ["register", "run_generate"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``generate`` sub-command."""
    p = subparsers.add_parser(
        "generate",
        help="generate synthetic depth frames of people into shards",
        description="Render synthetic depth frames (rposelib.synth) and write them as "
        "rposelib-shard-v1 .npz files (rposelib.datasets.shards).",
    )
    p.add_argument(
        "--preset",
        required=True,
        choices=sorted(PRESETS),
        help="scene preset: itop, panoptic (the first world, what the shipped models were "
        "trained on) or itop_v2, panoptic_v2 (the realistic world)",
    )
    p.add_argument("--frames", required=True, type=int, help="number of frames (>= 1)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", required=True, type=Path, help="output folder for the shards")
    p.add_argument("--shard-size", type=int, default=100, help="frames per shard (default 100)")
    p.add_argument(
        "--compression", type=int, default=1, help="LZMA preset 0-9 of the depth (default 1)"
    )
    p.add_argument("--overwrite", action="store_true", help="replace shards already in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_generate)


def run_generate(args: argparse.Namespace) -> int:
    """Run ``rpose generate``; returns the exit status."""

    check_generate_args(args.preset, args.frames, args.seed)
    meta = {
        "command": (
            f"rpose generate --preset {args.preset} --frames {args.frames} --seed {args.seed} "
            f"--shard-size {args.shard_size} --compression {args.compression}"
        ),
        "preset": args.preset,
        "frames": args.frames,
        "seed": args.seed,
    }
    frames = iter_frames(args.preset, args.frames, args.seed)
    bar = tqdm(frames, total=args.frames, desc=f"generate {args.preset}", unit="frame",
               disable=args.quiet)  # fmt: skip
    people = []
    visible = []

    def counted():
        for f in bar:
            people.append(f.num_people)
            visible.append(float(np.mean(f.visible())) if f.num_people else 0.0)
            yield f

    t0 = time.perf_counter()
    paths = write_shards(
        counted(),
        args.out,
        args.shard_size,
        meta,
        overwrite=args.overwrite,
        compression=args.compression,
    )
    dt = time.perf_counter() - t0
    size = sum(p.stat().st_size for p in paths)
    print(
        f"wrote {len(people)} {args.preset} frames ({sum(people)} people, "
        f"{100 * np.mean(visible):.1f}% joints visible) to {len(paths)} shard(s) in {args.out}, "
        f"{size / 1e6:.2f} MB, {dt:.1f} s"
    )
    return 0
