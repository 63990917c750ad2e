"""``rpose run``: people's 3D poses from your own depth files, recordings or a live camera.

Examples::

    rpose run recording.db3 --out results/            # a RealSense recording
    rpose run 'frames/*.png' --camera 365.0,365.0,256.0,212.0 --out results/
    rpose run depth.npy --units mm --camera itop --out results/
    rpose run --live --out results/ --frames 300      # a connected RealSense

Writes ``people.jsonl``, ``people.csv``, ``overlay.mp4``, ``browser.html`` and
``run.json`` into ``--out`` (see :mod:`rposelib.runner`) and prints a summary.
"""

from __future__ import annotations

import argparse
import logging

from rposelib.cli.args import (
    existing_file,
    existing_path_or_glob,
    int_in,
    nonempty,
    nonnegative_float,
    nonnegative_int,
    output_dir,
    positive_float,
    positive_int,
)
from rposelib.cli.choices import CNN_BACKENDS, PIPELINE_SETTINGS, PIPELINE_VARIANTS, RUN_OUTPUTS
from rposelib.cli.commands import add_command
from rposelib.errors import RposeError
from rposelib.pose3d.tracking import OneEuroParams, TrackerConfig

__all__ = ["add_arguments", "register", "run_run"]


def _camera(text: str) -> str:
    """A ``--camera`` value that :func:`~rposelib.datasets.sources.parse_camera` accepts."""
    # here, not at the top: the readers import torch, which `rpose run --help` must not pay for
    from rposelib.datasets.sources import parse_camera

    try:
        parse_camera(text)
    except RposeError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``run`` sub-command."""
    add_arguments(add_command(subparsers, "run"))


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Fill the parser of ``rpose run``."""
    p.description = (
        "Run the whole pipeline (2D CNN, lifting, limb prior, regressor) with "
        "tracking over a depth file, a folder or glob of them (.npy .npz .mat 16-bit .png), an "
        "ITOP *_depth_map.h5, a CMU Panoptic sequence folder, a RealSense recording "
        "(.db3/.bag) or a live RealSense camera, and write JSON Lines, CSV, an overlay video "
        "and a 3D HTML browser."
    )
    p.add_argument(
        "input",
        nargs="?",
        type=existing_path_or_glob,
        help="depth file, folder, glob (quoted) or recording",
    )
    p.add_argument("--out", required=True, type=output_dir, help="output folder")
    p.add_argument("--live", action="store_true", help="stream from a connected RealSense camera")
    p.add_argument(
        "--camera",
        type=_camera,
        help="intrinsics of plain depth files: itop, panoptic, 'fx,fy,cx,cy' or "
        "'fx,fy,cx,cy,width,height' (pixels); recordings use their own",
    )
    p.add_argument(
        "--units",
        choices=("auto", "mm", "m"),
        default="auto",
        help="units of plain depth files (auto: integers are mm, floats below 20 are m)",
    )
    p.add_argument(
        "--key", type=nonempty, default="depth", help="array name inside .npz/.mat files"
    )
    p.add_argument(
        "--fps", type=positive_float, default=30.0, help="frame rate of inputs without time stamps"
    )
    p.add_argument(
        "--frames",
        type=positive_int,
        default=None,
        help="stop after this many frames (default all)",
    )
    p.add_argument("--node", type=int_in(1, 10), default=1, help="Panoptic Kinect node (default 1)")
    p.add_argument(
        "--setting",
        choices=PIPELINE_SETTINGS,
        default=None,
        help="which shipped prior and regressor (default: panoptic for 512x424 frames, else "
        "itop; panoptic_v2: trained on the realistic world, joints as CMU Panoptic labels them)",
    )
    p.add_argument("--variant", choices=PIPELINE_VARIANTS, default="rpose")
    p.add_argument("--detector", type=existing_file, default=None, help="2D CNN checkpoint")
    p.add_argument("--regressor", type=existing_file, default=None, help="regressor checkpoint")
    p.add_argument("--prior", type=existing_file, default=None, help="limb prior file")
    p.add_argument(
        "--batch-size", type=int_in(1, 1024), default=1, help="frames per CNN batch (default 1)"
    )
    p.add_argument(
        "--backend",
        choices=("auto", *CNN_BACKENDS),
        default="auto",
        help="how the 2D CNN runs (default auto: the fastest installed, ONNX Runtime first)",
    )
    p.add_argument("--no-smoothing", action="store_true", help="no One-Euro smoothing of joints")
    p.add_argument(
        "--min-cutoff",
        type=positive_float,
        default=OneEuroParams().min_cutoff_hz,
        help="One-Euro Hz",
    )
    p.add_argument(
        "--beta", type=nonnegative_float, default=OneEuroParams().beta, help="One-Euro beta"
    )
    p.add_argument(
        "--min-hits",
        type=positive_int,
        default=TrackerConfig().min_hits,
        help="frames before a new track gets its identity",
    )
    p.add_argument(
        "--max-misses",
        type=nonnegative_int,
        default=TrackerConfig().max_misses,
        help="frames a track may be unseen before it ends",
    )
    for name in RUN_OUTPUTS:
        p.add_argument(f"--no-{name}", action="store_true", help=f"do not write the {name} output")
    p.add_argument(
        "--html-frames", type=positive_int, default=60, help="most frames in the 3D browser"
    )
    p.add_argument("--overwrite", action="store_true", help="replace outputs already in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_run)


def run_run(args: argparse.Namespace) -> int:
    """Run ``rpose run``; returns the exit status."""
    # here, not at the top: the pipeline, readers and writers import torch and the viewers
    from rposelib.datasets.sources import open_source
    from rposelib.pipeline import Pipeline  # the models (torch)
    from rposelib.runner import OUTPUTS, default_setting, run_source  # video, 3D browser

    logging.basicConfig(level=logging.INFO, format="rpose run: %(message)s")
    source = open_source(
        args.input,
        camera=args.camera,
        units=args.units,
        key=args.key,
        fps=args.fps,
        live=args.live,
        nodes=(args.node,),
        max_frames=args.frames,
    )
    print(f"rpose run: reading {source.description}")
    setting = args.setting or default_setting(source)
    pipe = Pipeline.from_pretrained(
        args.variant,
        setting,
        detector=args.detector,
        prior=args.prior,
        regressor=args.regressor,
        backend=args.backend,
    )
    smoothing = None if args.no_smoothing else OneEuroParams(args.min_cutoff, args.beta)
    tracker = TrackerConfig(min_hits=args.min_hits, max_misses=args.max_misses, smoothing=smoothing)
    outputs = tuple(k for k in OUTPUTS if not getattr(args, f"no_{k}"))
    summary = run_source(
        pipe,
        source,
        args.out,
        tracker=tracker,
        outputs=outputs,
        batch_size=args.batch_size,
        html_frames=args.html_frames,
        progress=not args.quiet,
        overwrite=args.overwrite,
    )
    print(
        f"rpose run: setting {setting}, variant {args.variant}, CNN backend {pipe.detector.backend}"
    )
    for line in summary.lines():
        print(f"rpose run: {line}")
    if summary.frames == 0:
        print("rpose run: the input gave no frame")
        return 1
    return 0
