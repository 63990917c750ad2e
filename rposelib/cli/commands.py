"""The table of ``rpose`` sub-commands: name -> module and help line, nothing imported.

``rpose --help`` lists the commands from :data:`COMMANDS` alone; a command's
module (``rposelib.cli.<module>``) is imported only when that command is chosen,
and then fills its parser with ``add_arguments(parser)``. A module's heavy
imports (torch, the synthetic world, nbformat, the benchmarks) sit inside its
command function, so ``rpose COMMAND --help`` and a usage error pay only for
what the parser itself needs (``rpose bench cli_startup`` measures it).
"""

from __future__ import annotations

import argparse
import importlib
from typing import Any

__all__ = ["COMMANDS", "LazySubcommands", "add_command", "fill_command"]

#: Sub-commands in the order ``rpose --help`` lists them: name -> (module, help line).
COMMANDS: dict[str, tuple[str, str]] = {
    "run": (
        "rposelib.cli.run",
        "find and track people in your own depth frames, recordings or a live RealSense",
    ),
    "generate": ("rposelib.cli.generate", "generate synthetic depth frames of people into shards"),
    "inspect": (
        "rposelib.cli.inspect",
        "summarise a dataset (ITOP, CMU Panoptic Kinect, UTD-MHAD, depth file, RealSense "
        "recording, shards)",
    ),
    "train2d": (
        "rposelib.cli.train2d",
        "train a 2D pose CNN (MPM / RPM / HG) on synthetic or real depth frames",
    ),
    "publish2d": (
        "rposelib.cli.publish2d",
        "publish a trained 2D CNN (model only, tuned grouping)",
    ),
    "prior": ("rposelib.cli.prior", "fit the limb prior on synthetic training poses"),
    "train3d": (
        "rposelib.cli.train3d",
        "train the 3D regressors (R-Pose, R-Pose*, R-Pose-, C-Reg)",
    ),
    "evaluate": (
        "rposelib.cli.evaluate",
        "print the Table 2 analogue (AP@10cm, MPJPE per part)",
    ),
    "person-score": (
        "rposelib.cli.person_score",
        "fit the person score (false-person rejection) for a 2D detector",
    ),
    "ship-regressors": (
        "rposelib.cli.ship_regressors",
        "copy slim int8 regressor checkpoints to data/",
    ),
    "reproduce": (
        "rposelib.cli.reproduce",
        "the main job: data, 2D detector, lifting, regressors, Table 1/2 analogues, report",
    ),
    "notebooks": ("rposelib.cli.notebooks", "execute the notebooks into build/notebooks"),
    "export": ("rposelib.cli.export", "export the 2D CNN to ONNX"),
    "bench": ("rposelib.cli.bench", "run the speed/accuracy benchmarks and print their tables"),
}


def add_command(sub: argparse._SubParsersAction, name: str, **kw: Any) -> argparse.ArgumentParser:
    """The empty parser of command ``name`` (help line from :data:`COMMANDS`), added to ``sub``."""
    return sub.add_parser(name, help=COMMANDS[name][1], **kw)


def fill_command(name: str, parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``parser`` with command ``name``'s arguments (its module imported here, once)."""
    if not getattr(parser, "_rpose_filled", False):
        importlib.import_module(COMMANDS[name][0]).add_arguments(parser)
        parser._rpose_filled = True  # type: ignore[attr-defined]
    return parser


class LazySubcommands(argparse._SubParsersAction):
    """Sub-parsers that stay empty until their command is chosen on the command line."""

    def __call__(self, parser, namespace, values, option_string=None):  # noqa: ANN001
        name = values[0] if values else None
        if name in self._name_parser_map and name in COMMANDS:
            fill_command(name, self._name_parser_map[name])
        return super().__call__(parser, namespace, values, option_string)
