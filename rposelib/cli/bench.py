"""``rpose bench``: run the benchmarks of :mod:`rposelib.benchmarks` and print their tables."""

from __future__ import annotations

import argparse
import time

from rposelib.benchmarks import BENCHMARKS, run_benchmark


def _benchmark(text: str) -> str:
    """A benchmark name of :data:`rposelib.benchmarks.BENCHMARKS` (argparse type)."""
    if text not in BENCHMARKS:
        raise argparse.ArgumentTypeError(
            f"unknown benchmark {text!r}; expected some of {list(BENCHMARKS)}"
        )
    return text


def _cmd(args: argparse.Namespace) -> int:
    names = args.names or list(BENCHMARKS)
    for name in names:
        t0 = time.perf_counter()
        print(f"## {name}\n")
        print(run_benchmark(name, quick=args.quick))
        print(f"({name}: {time.perf_counter() - t0:.1f} s)\n", flush=True)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``rpose bench``."""
    p = sub.add_parser("bench", help="run the speed/accuracy benchmarks and print their tables")
    p.add_argument(
        "names",
        nargs="*",
        type=_benchmark,
        help=f"benchmarks to run (default all: {list(BENCHMARKS)})",
    )
    p.add_argument("--quick", action="store_true", help="smaller workloads")
    p.set_defaults(func=_cmd)
