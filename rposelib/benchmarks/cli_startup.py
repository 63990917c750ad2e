"""How fast ``rpose`` answers ``--help``, ``run --help`` and a usage error, in fresh processes.

Each command runs as ``python -m rposelib.cli ...`` (what the ``rpose`` script
runs) in a new interpreter, timed from its start to its exit (wall clock),
``runs`` times; the table gives the median, the fastest and the slowest. One
more run of each, under the same arguments, lists which heavy modules
(:data:`HEAVY`) the command imported on the way. Targets (issue 32): ``rpose
--help`` <= 0.5 s, ``rpose run --help`` <= 1 s, a usage error
(``rpose run --no-such-flag``) <= 1 s.

Run: ``.venv/bin/python -m rposelib.benchmarks.cli_startup [--quick] [--runs N]``.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

#: The commands timed: (argument list, target wall seconds).
COMMANDS: tuple[tuple[tuple[str, ...], float], ...] = (
    (("--help",), 0.5),
    (("run", "--help"), 1.0),
    (("run", "--no-such-flag"), 1.0),
)
#: Modules that a command's help or usage error should not need (seconds each to import).
HEAVY = ("torch", "nbformat", "open3d", "rposelib.synth", "rposelib.benchmarks")

#: Runs ``rposelib.cli.main`` on its arguments, then prints the heavy modules it imported.
_PROBE = """
import sys
from rposelib.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
print("HEAVY:" + ",".join(m for m in {heavy!r} if m in sys.modules))
"""


def _wall(argv: tuple[str, ...]) -> float:
    """Wall seconds of one fresh ``python -m rposelib.cli *argv``."""
    cmd = [sys.executable, "-m", "rposelib.cli", *argv]
    t0 = time.perf_counter()
    subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    return time.perf_counter() - t0


def heavy_imports(argv: tuple[str, ...]) -> tuple[str, ...]:
    """The modules of :data:`HEAVY` that ``rpose *argv`` imports, in a fresh interpreter."""
    code = _PROBE.format(heavy=HEAVY)
    out = subprocess.run(
        [sys.executable, "-c", code, *argv], capture_output=True, text=True, check=False
    ).stdout
    line = next((ln for ln in out.splitlines()[::-1] if ln.startswith("HEAVY:")), "HEAVY:?")
    return tuple(m for m in line.removeprefix("HEAVY:").split(",") if m)


def run(quick: bool = False, runs: int | None = None) -> str:
    """Run the benchmark and return its table (markdown) as text."""
    runs = runs or (3 if quick else 5)
    lines = [
        f"`rpose` start-up, fresh process, wall seconds over {runs} runs (after one warm-up)",
        "",
        "| command | median s | min s | max s | target | met | heavy modules imported |",
        "|---|---|---|---|---|---|---|",
    ]
    for argv, target in COMMANDS:
        _wall(argv)  # warm-up: the file cache, not the interpreter
        times = [_wall(argv) for _ in range(runs)]
        med = statistics.median(times)
        heavy = ", ".join(heavy_imports(argv)) or "none"
        lines.append(
            f"| `rpose {' '.join(argv)}` | {med:.2f} | {min(times):.2f} | {max(times):.2f} | "
            f"<= {target:g} s | {'yes' if med <= target else 'NO'} | {heavy} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 runs of each command, not 5")
    ap.add_argument("--runs", type=int, default=None, help="runs of each command")
    args = ap.parse_args()
    print(run(quick=args.quick, runs=args.runs))


if __name__ == "__main__":
    main()
