"""``rpose generate``: write synthetic frames to shards.

Example::

    rpose generate --preset itop --frames 300 --seed 1 --out data/synth/itop_train
    rpose generate --preset panoptic --frames 300 --seed 1 --sequence --out data/synth/pan_seq

With ``--sequence`` the frames are one synthetic sequence (the same people
moving over time, :mod:`rposelib.synth.sequence`): each frame's meta carries
``sequence``, ``fps``, ``time_s`` and ``track_ids``, and ``person_id`` is the
person's track identity.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from rposelib.datasets.shards import write_shards
from rposelib.errors import ValueRangeError
from rposelib.synth.generate import check_generate_args, iter_frames
from rposelib.synth.scene import PRESETS
from rposelib.synth.sequence import SEQUENCE_PRESETS, check_sequence_args, iter_sequence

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
    p.add_argument(
        "--sequence",
        action="store_true",
        help="write one sequence (people moving over time, stable person ids) instead of "
        f"independent frames; presets {', '.join(SEQUENCE_PRESETS)}",
    )
    p.add_argument(
        "--fps",
        type=float,
        default=None,
        help="frames per second of a --sequence (default: the sensor's, 30)",
    )
    p.add_argument("--shard-size", type=int, default=100, help="frames per shard (default 100)")
    p.add_argument(
        "--compression", type=int, default=1, help="LZMA preset 0-9 of the depth (default 1)"
    )
    p.add_argument("--overwrite", action="store_true", help="replace shards already in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_generate)


def run_generate(args: argparse.Namespace) -> int:
    """Run ``rpose generate``; returns the exit status."""

    sequence = bool(getattr(args, "sequence", False))
    fps = getattr(args, "fps", None)
    if sequence:
        fps = check_sequence_args(args.preset, args.frames, args.seed, fps)
    else:
        check_generate_args(args.preset, args.frames, args.seed)
        if fps is not None:
            raise ValueRangeError("--fps applies to a --sequence only")
    extra = f" --sequence --fps {fps:g}" if sequence else ""
    meta = {
        "command": (
            f"rpose generate --preset {args.preset} --frames {args.frames} --seed {args.seed} "
            f"--shard-size {args.shard_size} --compression {args.compression}{extra}"
        ),
        "preset": args.preset,
        "frames": args.frames,
        "seed": args.seed,
    }
    if sequence:
        meta.update(sequence=True, fps=fps)
        frames = iter_sequence(args.preset, args.frames, args.seed, fps=fps)
    else:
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
        f"wrote {len(people)} {args.preset} {'sequence ' if sequence else ''}frames "
        f"({sum(people)} people, "
        f"{100 * np.mean(visible):.1f}% joints visible) to {len(paths)} shard(s) in {args.out}, "
        f"{size / 1e6:.2f} MB, {dt:.1f} s"
    )
    return 0
