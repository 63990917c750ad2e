"""``rpose bench``: run the benchmarks of :mod:`rposelib.benchmarks` and print their tables."""

from __future__ import annotations

import argparse
import importlib
import time

from rposelib.cli.commands import add_command

#: The benchmarks ``rpose bench`` runs, in order: those of
#: :data:`rposelib.benchmarks.BENCHMARKS` (named here, so that ``rpose bench --help``
#: and a usage error import none of them) and ``cli_startup``, this command's own start-up
#: (:mod:`rposelib.benchmarks.cli_startup`).
BENCHMARKS: tuple[str, ...] = (
    "cli_startup",
    "finetune_real",
    "grouping",
    "lifting",
    "lifting_guard",
    "people",
    "pipeline",
    "pose2d",
    "real2d",
    "real3d",
    "real_limbs",
    "realism",
    "regressor",
    "scaling",
    "synth",
    "tracking",
)


def _benchmark(text: str) -> str:
    """A benchmark name of :data:`BENCHMARKS` (argparse type)."""
    if text not in BENCHMARKS:
        raise argparse.ArgumentTypeError(
            f"unknown benchmark {text!r}; expected some of {list(BENCHMARKS)}"
        )
    return text


def _run_one(name: str, quick: bool) -> str:
    """One benchmark's table (through :func:`rposelib.benchmarks.run_benchmark` when it is
    in the library's table)."""
    # here, not at the top: the benchmarks package imports every benchmark (torch, synth)
    from rposelib import benchmarks

    if name in benchmarks.BENCHMARKS:
        return benchmarks.run_benchmark(name, quick=quick)
    return str(importlib.import_module(f"rposelib.benchmarks.{name}").run(quick=quick))


def _cmd(args: argparse.Namespace) -> int:
    names = args.names or list(BENCHMARKS)
    for name in names:
        t0 = time.perf_counter()
        print(f"## {name}\n")
        print(_run_one(name, args.quick))
        print(f"({name}: {time.perf_counter() - t0:.1f} s)\n", flush=True)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``rpose bench``."""
    add_arguments(add_command(sub, "bench"))


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Fill the parser of ``rpose bench``."""
    p.add_argument(
        "names",
        nargs="*",
        type=_benchmark,
        help=f"benchmarks to run (default all: {list(BENCHMARKS)})",
    )
    p.add_argument("--quick", action="store_true", help="smaller workloads")
    p.set_defaults(func=_cmd)
