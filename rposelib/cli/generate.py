"""``rpose generate``: write synthetic frames to shards.

Example::

    rpose generate --preset itop --frames 300 --seed 1 --out build/synth/itop_train
    rpose generate --preset panoptic --frames 300 --seed 1 --sequence --out build/pan_seq
    rpose generate --tiny                 # (re)make the four tiny sets of data/synth/tiny.json

With ``--sequence`` the frames are one synthetic sequence (the same people
moving over time, :mod:`rposelib.synth.sequence`): each frame's meta carries
``sequence``, ``fps``, ``time_s`` and ``track_ids``, and ``person_id`` is the
person's track identity.

``--workers N`` renders independent frames in ``N`` processes: frame ``i`` depends
only on ``(preset, seed, i)`` (:func:`rposelib.synth.generate.make_frame`) and the
frames reach the shard writer in index order, so the shards hold the same bytes
as with one worker. A ``--sequence`` is simulated frame after frame and is always
made by one process (``--workers`` is then ignored, with a note).

``--resume`` continues a stopped run (same arguments): the shards its manifest
lists are kept and only the frames after them are rendered (a ``--sequence`` is
simulated from its start, and the frames already written are dropped), so the
folder ends up byte-identical to an uninterrupted run; a complete set is left
as it is.
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
import time

from rposelib.cli.args import add_workers_argument, float_in, int_in, output_dir, positive_int
from rposelib.cli.args import seed as seed_arg
from rposelib.cli.choices import SEQUENCE_PRESETS, SYNTH_PRESETS, TINY_DATASETS
from rposelib.cli.commands import add_command
from rposelib.errors import ValueRangeError

__all__ = ["add_arguments", "register", "run_generate"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``generate`` sub-command."""
    add_arguments(add_command(subparsers, "generate"))


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Fill the parser of ``rpose generate``."""
    p.description = (
        "Render synthetic depth frames (rposelib.synth) and write them as "
        "rposelib-shard-v1 .npz files (rposelib.datasets.shards)."
    )
    p.add_argument(
        "--preset",
        choices=SYNTH_PRESETS,
        help="scene preset: itop, panoptic (the first world, what the shipped models were "
        "trained on) or itop_v2, panoptic_v2 (the realistic world)",
    )
    p.add_argument("--frames", type=positive_int, help="number of frames (>= 1)")
    p.add_argument("--seed", type=seed_arg, default=0, help="random seed (default 0)")
    p.add_argument("--out", type=output_dir, help="output folder for the shards")
    p.add_argument(
        "--tiny",
        nargs="*",
        choices=TINY_DATASETS,
        metavar="NAME",
        help="instead of --preset/--frames/--out (and the options that shape a set: those "
        "come from the recipe): (re)make the tiny sets NAME (default all: "
        f"{', '.join(TINY_DATASETS)}) in data/synth/ from data/synth/tiny.json, checking "
        "each frame's fingerprints",
    )
    p.add_argument(
        "--refresh",
        action="store_true",
        help="with --tiny: record the current generator's fingerprints in data/synth/tiny.json "
        "(after a deliberate change to the itop or panoptic generator)",
    )
    p.add_argument(
        "--sequence",
        action="store_true",
        help="write one sequence (people moving over time, stable person ids) instead of "
        f"independent frames; presets {', '.join(SEQUENCE_PRESETS)}",
    )
    p.add_argument(
        "--fps",
        type=_fps,
        default=None,
        help="frames per second of a --sequence (> 0; default: the sensor's, 30)",
    )
    p.add_argument(
        "--shard-size", type=positive_int, default=100, help="frames per shard (default 100)"
    )
    add_workers_argument(p, "the shards are")
    p.add_argument(
        "--compression",
        type=int_in(0, 9),
        default=1,
        help="LZMA preset 0-9 of the depth (default 1)",
    )
    again = p.add_mutually_exclusive_group()
    again.add_argument("--overwrite", action="store_true", help="replace shards already in --out")
    again.add_argument(
        "--resume",
        action="store_true",
        help="continue a stopped run with the same arguments: keep the shards it finished "
        "and render only the rest (nothing to do when the set is complete)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_generate, parser=p)


def _fps(text: str) -> float:
    """``--fps``: a finite number (whether it is > 0 and fits the preset, the sequence checks)."""
    try:
        value = float_in()(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a finite number (expected frames per second > 0)"
        ) from None
    return value


def _run_tiny(args: argparse.Namespace) -> int:
    # here, not at the top: the shard writer and the generator import torch and the world
    from rposelib.datasets.shards import make_tiny, refresh_tiny_recipe

    names = list(args.tiny) or list(TINY_DATASETS)
    clash = [f"--{k}" for k in ("preset", "frames", "out") if getattr(args, k, None) is not None]
    if clash:
        args.parser.error(f"--tiny takes its settings from data/synth/tiny.json, not {clash}")
    t0 = time.perf_counter()
    if args.refresh:
        print(f"recorded new fingerprints in {refresh_tiny_recipe(names)}")
    else:
        for name in names:
            make_tiny(name)
    print(f"made tiny set(s) {', '.join(names)} in {time.perf_counter() - t0:.1f} s")
    return 0


def run_generate(args: argparse.Namespace) -> int:
    """Run ``rpose generate``; returns the exit status."""
    # here, not at the top: the shard writer and the generator import torch and the world
    import numpy as np
    from tqdm import tqdm  # the progress bar, needed once frames are made

    from rposelib.datasets.shards import shard_progress, write_shards  # torch
    from rposelib.synth.generate import check_generate_args, parallel_frames, pool_context  # world
    from rposelib.synth.sequence import check_sequence_args, iter_sequence  # the world

    if getattr(args, "tiny", None) is not None:
        return _run_tiny(args)
    if getattr(args, "refresh", False):
        args.parser.error("--refresh applies to --tiny only")
    missing = [f"--{k}" for k in ("preset", "frames", "out") if getattr(args, k, None) is None]
    if missing:
        args.parser.error(f"the following arguments are required: {', '.join(missing)} (or --tiny)")

    workers = int(getattr(args, "workers", 1) or 0)
    if workers < 0:
        raise ValueRangeError(f"--workers must be >= 0 (0 = one per CPU core), got {workers}")
    if workers == 0:
        workers = os.cpu_count() or 1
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
    resume = bool(getattr(args, "resume", False))
    start = 0
    if resume:
        prog = shard_progress(args.out)
        if prog.exists and prog.complete:
            # the same checks as a resumed write (shard size, meta), then nothing to do
            paths = write_shards(iter(()), args.out, args.shard_size, meta, resume=True)
            print(
                f"{args.out} is already complete: {prog.frames_done} frames in {len(paths)} "
                "shard(s); nothing to do"
            )
            return 0
        start = min(prog.frames_done, int(args.frames))
    if sequence:
        if workers > 1:
            print(
                f"note: a --sequence is simulated frame after frame; made by 1 process, not "
                f"{workers}",
                file=sys.stderr,
            )
        frames = iter_sequence(args.preset, args.frames, args.seed, fps=fps)
        if start:
            frames = itertools.islice(frames, start, None)  # simulated from its start
        pool = None
    else:
        # one pool renders the frames and encodes the shards (write_shards' pool)
        pool = pool_context().Pool(workers) if workers > 1 else None
        frames = parallel_frames(
            args.preset, args.frames, args.seed, workers, start=start, pool=pool
        )
    bar = tqdm(frames, total=args.frames, initial=start, desc=f"generate {args.preset}",
               unit="frame", disable=args.quiet)  # fmt: skip
    people = []
    visible = []

    def counted():
        for f in bar:
            people.append(f.num_people)
            visible.append(float(np.mean(f.visible())) if f.num_people else 0.0)
            yield f

    t0 = time.perf_counter()
    try:
        paths = write_shards(
            counted(),
            args.out,
            args.shard_size,
            meta,
            overwrite=args.overwrite,
            compression=args.compression,
            resume=resume,
            pool=pool,
        )
    finally:
        if pool is not None:
            pool.terminate()
    dt = time.perf_counter() - t0
    size = sum(p.stat().st_size for p in paths)
    seen = f"{100 * np.mean(visible):.1f}% joints visible" if visible else "no new frames"
    kept = f" after the {start} already written (resumed)" if start else ""
    print(
        f"wrote {len(people)} {args.preset} {'sequence ' if sequence else ''}frames{kept} "
        f"({sum(people)} people, {seen}) to {len(paths)} shard(s) in {args.out}, "
        f"{size / 1e6:.2f} MB, {dt:.1f} s"
    )
    return 0
