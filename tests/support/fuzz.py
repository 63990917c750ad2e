"""Malformed-input generator and judge for tests/test_fuzz_inputs.py (issue 19).

Each :class:`Case` makes one malformed (or deliberately odd but valid) input
from the fixture writers of :mod:`rposelib.testing.layouts` and the library's
own savers, then runs the reader on it and consumes everything it returns. The
outcome is one of:

* ``clear``: a :class:`rposelib.errors.RposeError` whose message names the file;
* ``ok``: data came back and passed the plausibility checks (depth in metres
  below 20 m and near the reference's, people within 20 m and at most 2.5 m tall);
* ``escaped``: any other exception, or a library error that does not name the file;
* ``wrong``: data came back that fails the plausibility checks (e.g. 1000x off);
* ``bomb``: the case allocated more than :data:`PEAK_LIMIT` bytes (tracemalloc,
  which numpy reports to);
* ``late``: a CLI usage-error case (:func:`cli_run`) that gave exit status 2 and a
  one-line message, but only after :data:`CLI_LATE_S` seconds (it did work first).

A CLI case runs ``rposelib.cli.main(argv)`` in-process and returns a
:class:`CliRun`: it is ``clear`` when the exit status is the expected one (2 for
usage errors, 1 for library errors), stderr holds no traceback and exactly one
line with ``error:`` (argparse's usage lines may precede it), and (for usage
errors) it returned within :data:`CLI_LATE_S`; a 0 status is ``wrong`` and any
other ``escaped``.
"""

from __future__ import annotations

import contextlib
import io
import time
import tracemalloc
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rposelib.cli import main
from rposelib.errors import RposeError
from rposelib.frames import Frame

#: A case whose peak Python/numpy allocation exceeds this counts as a resource bomb.
PEAK_LIMIT = 256 << 20
#: A CLI usage or library error that takes longer than this to come counts as late.
CLI_LATE_S = 2.0
#: The classes of issue 19 the harness covers, in table order.
CLASSES = {
    1: "resource bombs",
    2: "damaged files",
    3: "wrong units",
    4: "CLI arguments and output paths",
    5: "absurd values (cameras, checkpoints, API)",
    6: "half-written output",
    7: "unsafe formats (pickle)",
}
OUTCOMES = ("clear", "ok", "escaped", "wrong", "bomb", "late")


@dataclass
class Case:
    """One malformed input.

    Attributes:
        cls: the issue-19 class (1 to 7).
        where: the reader family for the table (``"ITOP h5"``, ...).
        name: what was done to the input.
        run: returns what the reader gave (frames, arrays or objects), or raises.
        files: the files (any of whose names) the error message must name.
        check: judges returned data; True when it is right (default :func:`plausible`).
        words: words the error message must hold as well (an unknown key, a frame index).
    """

    cls: int
    where: str
    name: str
    run: Callable[[], Any]
    files: Sequence[Path] = ()
    check: Callable[[Any], bool] | None = None
    words: Sequence[str] = ()


@dataclass
class CliRun:
    """What one in-process ``rpose`` call gave.

    Attributes:
        code: the exit status (``main``'s return value or ``SystemExit.code``).
        expected: the status the case expects (2 usage error, 1 library error).
        err: everything written to stderr.
        seconds: wall time of the call.
    """

    code: int
    expected: int
    err: str
    seconds: float


def cli_run(argv: Sequence[str], expected: int) -> Callable[[], CliRun]:
    """A case body: ``rposelib.cli.main(argv)`` with stdout/stderr captured and timed."""

    def run() -> CliRun:
        out, err = io.StringIO(), io.StringIO()
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(list(argv))
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else 1
        return CliRun(int(code or 0), expected, err.getvalue(), time.perf_counter() - t0)

    return run


def _judge_cli(got: CliRun) -> tuple[str, str]:
    lines = [ln for ln in got.err.strip().splitlines() if ln.strip()]
    errors = [ln for ln in lines if "error:" in ln]
    detail = f"exit {got.code} in {got.seconds:.2f} s: {(errors or lines or [''])[-1][:300]}"
    if got.code == 0:
        return "wrong", "exit 0 (the bad input was accepted); " + detail
    if "Traceback" in got.err or len(errors) != 1 or got.code != got.expected:
        return "escaped", f"expected exit {got.expected} with one error line; " + detail
    if got.expected == 2 and got.seconds > CLI_LATE_S:  # library errors may load models first
        return "late", detail
    return "clear", detail


@dataclass
class Result:
    case: Case
    outcome: str
    detail: str = ""
    peak: int = 0


@dataclass
class Table:
    results: list[Result] = field(default_factory=list)

    def rows(self, key: Callable[[Result], Any]) -> dict[Any, dict[str, int]]:
        out: dict[Any, dict[str, int]] = {}
        for r in self.results:
            row = out.setdefault(key(r), dict.fromkeys(OUTCOMES, 0))
            row[r.outcome] += 1
        return out

    def failures(self) -> list[Result]:
        return [r for r in self.results if r.outcome not in ("clear", "ok")]

    def markdown(self) -> str:
        """Two tables: per class and per reader (cases, clear error, correct data, ...)."""
        head = (
            "| {k} | cases | clear library error | correct data returned | other exception "
            "escaped | wrong data, no error | resource bombs | CLI late failures |\n"
            "|---|---|---|---|---|---|---|---|"
        )
        lines = [head.format(k="class")]
        for c, row in sorted(self.rows(lambda r: r.case.cls).items()):
            lines.append(_row(f"{c}. {CLASSES.get(c, '')}", row))
        lines += ["", head.format(k="where")]
        for w, row in sorted(self.rows(lambda r: r.case.where).items()):
            lines.append(_row(w, row))
        total = dict.fromkeys(OUTCOMES, 0)
        for r in self.results:
            total[r.outcome] += 1
        lines.append(_row("**all**", total))
        return "\n".join(lines)


def _row(label: str, row: dict[str, int]) -> str:
    n = sum(row.values())
    return (
        f"| {label} | {n} | {row['clear']} | {row['ok']} | {row['escaped']} | {row['wrong']} "
        f"| {row['bomb']} | {row['late']} |"
    )


def run_case(case: Case) -> Result:
    """Run one case under tracemalloc and classify it."""
    tracemalloc.start()
    try:
        try:
            got = case.run()
            outcome, detail = "ok", ""
            if isinstance(got, CliRun):
                outcome, detail = _judge_cli(got)
                got = None
            elif isinstance(got, (list, tuple)) or hasattr(got, "__iter__"):
                got = list(got) if not isinstance(got, (np.ndarray, dict, str)) else got
            check = case.check or plausible
            if outcome == "ok" and not check(got):
                outcome, detail = "wrong", f"returned implausible data: {_short(got)}"
        except RposeError as exc:
            msg = str(exc)
            named = not case.files or any(Path(f).name in msg for f in case.files)
            named = named and all(w in msg for w in case.words)
            outcome = "clear" if named and "\n" not in msg.strip() else "escaped"
            detail = f"{type(exc).__name__}: {msg[:300]}"
        except Exception as exc:  # noqa: BLE001 - the harness counts every other exception
            outcome, detail = "escaped", f"{type(exc).__name__}: {str(exc)[:300]}"
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    if peak > PEAK_LIMIT:
        outcome, detail = "bomb", f"peak allocation {peak / 2**20:.0f} MiB; {detail}"
    return Result(case, outcome, detail, peak)


def _short(got: Any) -> str:
    if isinstance(got, list) and got and isinstance(got[0], Frame):
        f = got[0]
        d = f.depth[f.depth > 0]
        j = [float(np.abs(p.joints3d).max()) for p in f.people]
        return f"{len(got)} frames, depth max {d.max() if d.size else 0:.4g} m, joints {j}"
    return repr(got)[:120]


# -- plausibility ------------------------------------------------------------------------------
def plausible(got: Any, reference: Sequence[Frame] | None = None) -> bool:
    """Whether returned data can be what a depth sensor saw, in metres.

    Frames: depth finite, >= 0, readings below 65.6 m (what uint16 mm can hold)
    and, when there are readings, a median between 0.1 and 20 m; valid joints
    within 20 m of the camera, each person at most 2.5 m tall. With a
    ``reference`` of the same length, each frame's median depth is within a
    factor 2 of the reference frame's and its valid joints within 0.5 m.
    Other objects pass.
    """
    frames = got if isinstance(got, list) else [got]
    if not frames or not all(isinstance(f, Frame) for f in frames):
        return True
    for k, f in enumerate(frames):
        d = np.asarray(f.depth)
        if not np.all(np.isfinite(d)) or d.min(initial=0.0) < 0 or d.max(initial=0.0) > 65.6:
            return False
        nz = d[d > 0]
        if nz.size and not 0.1 <= float(np.median(nz)) <= 20.0:
            return False
        for p in f.people:
            j = np.asarray(p.joints3d)[np.asarray(p.valid)]
            if j.size and (np.abs(j).max() > 20.0 or (j.max(0) - j.min(0)).max() > 2.5):
                return False
        if reference is not None and len(reference) == len(frames):
            r = reference[k]
            rz = r.depth[r.depth > 0]
            if nz.size and rz.size:
                ratio = float(np.median(nz)) / float(np.median(rz))
                if not 0.5 <= ratio <= 2.0:
                    return False
            for p, q in zip(f.people, r.people, strict=False):
                both = np.asarray(p.valid) & np.asarray(q.valid)
                if both.any() and np.abs(p.joints3d[both] - q.joints3d[both]).max() > 0.5:
                    return False
    return True


# -- byte mutations --------------------------------------------------------------------------
def truncated(data: bytes, fraction: float) -> bytes:
    """The first ``fraction`` of ``data``."""
    return data[: int(len(data) * fraction)]


def bit_flipped(data: bytes, rng: np.random.Generator, flips: int, lo: int = 0) -> bytes:
    """``data`` with ``flips`` random bits flipped at byte offsets >= ``lo``."""
    b = bytearray(data)
    for pos in rng.integers(min(lo, len(b) - 1), len(b), size=flips):
        b[int(pos)] ^= 1 << int(rng.integers(0, 8))
    return bytes(b)


def byte_cases(
    src: Path,
    out_dir: Path,
    rng: np.random.Generator,
    *,
    fractions: Sequence[float] = (0.0, 0.1, 0.5, 0.9, 0.999),
    flips: Sequence[int] = (1, 8, 64),
    repeats: int = 2,
) -> list[tuple[str, bytes]]:
    """(name, bytes) variants of ``src``: truncations and random bit flips."""
    data = src.read_bytes()
    out = [(f"truncated to {f:g}", truncated(data, f)) for f in fractions]
    for n in flips:
        for r in range(repeats):
            out.append((f"{n} bit flip(s) #{r}", bit_flipped(data, rng, n)))
    return out


def write_variant(path: Path, content: bytes) -> Path:
    """Write ``content`` to ``path`` (parents created) and return it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(content)
    return path
