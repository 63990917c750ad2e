"""The ``rpose`` command.

One module per sub-command, listed in :data:`rposelib.cli.commands.COMMANDS`
(name -> module and help line) and imported only when its command is chosen.
Each has ``add_arguments(parser)``, which fills its parser and sets
``set_defaults(func=...)``, and ``register(subparsers)``, which adds it to any
other parser; ``func(args)`` imports the library it needs, parses nothing more,
calls library functions and returns the exit status. A library error
(:class:`rposelib.errors.RposeError`) is printed as one line, not a traceback, and
exits 1; a usage error (an argument that fails its check in :mod:`rposelib.cli.args`)
exits 2 through argparse before any work starts.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from rposelib.cli.commands import COMMANDS, LazySubcommands, add_command
from rposelib.errors import RposeError

__all__ = ["COMMANDS", "build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    parser = argparse.ArgumentParser(
        prog="rpose",
        description="Residual Pose: depth-based multi-person 3D human pose estimation.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", action=LazySubcommands)
    for name in COMMANDS:
        add_command(sub, name)  # filled by its module when the command is chosen
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``rpose``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except RposeError as exc:
        print(f"rpose {args.command}: error: {_one_line(str(exc))}", file=sys.stderr)
        return 1
    except OSError as exc:
        # the arguments were checked when parsed; this is the file system changing under
        # the command (a full disk, a folder removed meanwhile): still one line, no traceback
        where = f" ({exc.filename})" if exc.filename else ""
        what = exc.strerror or str(exc) or type(exc).__name__
        print(f"rpose {args.command}: error: {_one_line(what)}{where}", file=sys.stderr)
        return 1


def _one_line(text: str) -> str:
    """``text`` on one line (line breaks of a library message joined with ``; ``)."""
    return "; ".join(line.strip() for line in text.strip().splitlines() if line.strip())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
