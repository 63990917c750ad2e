"""``rpose export --onnx OUT.onnx [--detector CKPT]``: the 2D CNN as an ONNX graph.

The graph is the one the ``"onnx"`` backend runs (:func:`rposelib.pose2d.backends.export_onnx`:
normalised, padded depth in; the final stage's heatmaps and PAFs out; dynamic batch,
height and width); the detector's input scale, flip test and grouping thresholds
are in its metadata. With ONNX Runtime installed the file is checked against the
eager model.
"""

from __future__ import annotations

import argparse

from rposelib.cli.args import existing_file, output_file
from rposelib.cli.commands import add_command


def _cmd(args: argparse.Namespace) -> int:
    # here, not at the top: the detector imports torch
    from rposelib.pose2d.detector import Detector

    det = Detector.from_checkpoint(args.detector, backend="eager")
    res = det.export_onnx(args.onnx)
    check = (
        "not checked (ONNX Runtime is not installed: pip install 'rposelib[onnx]')"
        if res["max_abs_diff"] is None
        else f"largest difference from eager {res['max_abs_diff']:.2g}"
    )
    print(f"wrote {res['path']} ({res['bytes'] / 1e6:.2f} MB) from {det.meta['path']}; {check}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``rpose export``."""
    add_arguments(add_command(sub, "export"))


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Fill the parser of ``rpose export``."""
    p.add_argument(
        "--onnx", required=True, type=output_file, metavar="OUT.onnx", help="the ONNX file to write"
    )
    p.add_argument(
        "--detector",
        type=existing_file,
        default=None,
        metavar="CKPT",
        help="2D checkpoint (default: the shipped MPM)",
    )
    p.set_defaults(func=_cmd)
