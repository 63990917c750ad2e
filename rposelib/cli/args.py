"""Argument types of the ``rpose`` sub-commands: every value checked when it is parsed.

Each helper is an argparse ``type=`` function (or makes one): it returns the
parsed value or raises :class:`argparse.ArgumentTypeError`, which argparse turns
into a one-line usage error and exit status 2 before any work starts::

    p.add_argument("--epochs", type=positive_int, default=10)
    p.add_argument("--lr", type=positive_float, default=1e-3)
    p.add_argument("--dropout", type=float_in(0.0, 1.0, hi_open=True))
    p.add_argument("--device", type=device, default="cpu")
    p.add_argument("--out", type=output_dir, default="build/x")
    p.add_argument("--detector", type=existing_file)

Output paths are checked for writability (the nearest existing folder takes a
probe file); folders that do not exist yet are fine: the commands create them.
"""

from __future__ import annotations

import argparse
import glob
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from rposelib.cli.choices import SYNTH_PRESETS
from rposelib.config import BUILD_DIR, torch_device
from rposelib.errors import ConfigError, RposeError

__all__ = [
    "int_in",
    "positive_int",
    "nonnegative_int",
    "seed",
    "float_in",
    "positive_float",
    "nonnegative_float",
    "probability",
    "device",
    "nonempty",
    "name",
    "int_list",
    "existing_path",
    "existing_file",
    "existing_dir",
    "existing_path_or_glob",
    "output_file",
    "output_dir",
    "frame_spec",
    "synth_spec",
    "add_data_arguments",
    "add_workers_argument",
]

#: Largest integer a count argument takes (frames, epochs, ...): a typo, not a plan.
MAX_COUNT = 10**9


def _named(fn: Callable, label: str) -> Callable:
    fn.__name__ = label  # argparse names the type in its fallback message
    return fn


def int_in(lo: int, hi: int = MAX_COUNT) -> Callable[[str], int]:
    """A type for an integer in ``[lo, hi]``."""

    def parse(text: str) -> int:
        try:
            value = int(str(text).strip())
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not an integer (expected {lo}..{hi})"
            ) from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{value} is out of range (expected {lo}..{hi})")
        return value

    return _named(parse, f"integer in [{lo}, {hi}]")


#: An integer >= 1 (counts of frames, epochs, workers, ...).
positive_int = _named(int_in(1), "positive integer")
#: An integer >= 0 (0 has a meaning the option's help states, e.g. "no tuning").
nonnegative_int = _named(int_in(0), "non-negative integer")
#: A seed: an integer in [0, 2**32 - 1] (what numpy's generators take).
seed = _named(int_in(0, 2**32 - 1), "seed")


def float_in(
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> Callable[[str], float]:
    """A type for a finite number in ``[lo, hi]`` (``lo_open``/``hi_open``: excluding that end)."""
    left, right = "(" if lo_open else "[", ")" if hi_open else "]"
    span = f"{left}{lo:g}, {hi:g}{right}"

    def parse(text: str) -> float:
        try:
            value = float(str(text).strip())
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a number (expected {span})"
            ) from None
        ok = math.isfinite(value)
        ok = ok and (value > lo if lo_open else value >= lo)
        ok = ok and (value < hi if hi_open else value <= hi)
        if not ok:
            raise argparse.ArgumentTypeError(f"{text} is out of range (expected {span})")
        return value

    return _named(parse, f"number in {span}")


#: A finite number > 0 (learning rates, minutes, frame rates, ...).
positive_float = _named(float_in(0.0, lo_open=True), "positive number")
#: A finite number >= 0.
nonnegative_float = _named(float_in(0.0), "non-negative number")
#: A probability or share in [0, 1].
probability = _named(float_in(0.0, 1.0), "probability")


def device(text: str) -> str:
    """A torch device that exists on this machine (``cpu``, ``cuda``, ``cuda:N``, ``mps``)."""
    try:
        torch_device(text)
    except RposeError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return str(text)


def nonempty(text: str) -> str:
    """Any text that is not empty or blank."""
    if not str(text).strip():
        raise argparse.ArgumentTypeError("an empty value (expected some text)")
    return str(text)


def name(text: str) -> str:
    """A file-name part (setting, prefix): not empty, no path separator."""
    text = nonempty(text)
    if "/" in text or os.sep in text or text in (".", ".."):
        raise argparse.ArgumentTypeError(f"{text!r} is not a plain name (no '/' allowed)")
    return text


def int_list(lo: int = 1, hi: int = MAX_COUNT) -> Callable[[str], tuple[int, ...]]:
    """A type for comma-separated integers in ``[lo, hi]``, e.g. ``1,2``."""
    one = int_in(lo, hi)

    def parse(text: str) -> tuple[int, ...]:
        parts = [p for p in str(text).split(",") if p.strip()]
        if not parts:
            raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated integers")
        return tuple(one(p) for p in parts)

    return _named(parse, "comma-separated integers")


# -- input paths -----------------------------------------------------------------------------
def existing_path(text: str) -> Path:
    """A file or folder that exists (a tiny set's folder ``data/synth/<name>`` is made first)."""
    # here, not at the top: the shard reader imports torch, which a parser must not pay for
    from rposelib.datasets.shards import make_if_tiny_folder

    p = Path(nonempty(text)).expanduser()
    make_if_tiny_folder(p)  # generated from its recipe (data/synth/tiny.json)
    if not p.exists():
        raise argparse.ArgumentTypeError(f"{p} does not exist")
    return p


def existing_file(text: str) -> Path:
    """A file that exists (not a folder)."""
    p = existing_path(text)
    if not p.is_file():
        raise argparse.ArgumentTypeError(f"{p} is a folder; expected a file")
    return p


def existing_dir(text: str) -> Path:
    """A folder that exists."""
    p = existing_path(text)
    if not p.is_dir():
        raise argparse.ArgumentTypeError(f"{p} is a file; expected a folder")
    return p


def existing_path_or_glob(text: str) -> str:
    """A file or folder that exists, or a glob pattern (``*``, ``?``, ``[``) that matches one."""
    text = nonempty(text)
    if any(ch in text for ch in "*?["):
        if not glob.glob(os.path.expanduser(text)):
            raise argparse.ArgumentTypeError(f"the pattern {text!r} matches nothing")
        return text
    return str(existing_path(text))


def frame_spec(text: str) -> str:
    """A frame source of :func:`rposelib.datasets.shards.frames_from_spec`: an existing path
    or a tiny set's name, with optional filters ``#subjects=1,2&frames=N``; returned as given."""
    # here, not at the top: the shard reader imports torch, which a parser must not pay for
    from rposelib.datasets.shards import SPEC_FILTERS, TINY_DATASETS, missing_tiny_folder

    text = nonempty(text)
    base, sep, rest = text.partition("#")
    if sep:
        for item in rest.split("&"):
            key, eq, value = item.partition("=")
            if not eq or key not in SPEC_FILTERS:
                raise argparse.ArgumentTypeError(
                    f"{text!r}: bad filter {item!r}; expected #subjects=1,2 and/or #frames=N "
                    "(joined with &)"
                )
            try:
                int_list(1)(value) if key == "subjects" else positive_int(value)
            except argparse.ArgumentTypeError as exc:
                raise argparse.ArgumentTypeError(f"{text!r}: {key}= {exc}") from None
    if not Path(base).exists() and base not in TINY_DATASETS and not missing_tiny_folder(base):
        raise argparse.ArgumentTypeError(
            f"{base!r} does not exist and is not one of the tiny sets {list(TINY_DATASETS)}"
        )
    return text


def synth_spec(text: str) -> str:
    """Synthetic frames made on the fly, ``PRESET:N[,PRESET:N...]`` (e.g. ``itop:4000``,
    ``panoptic_v2@itop:500``: any name :func:`~rposelib.synth.scene.get_preset` knows);
    returned as given."""
    # here, not at the top: the synthetic world (open3d, plotly) is too heavy for a parser
    from rposelib.synth.scene import PRESETS, get_preset

    parts = [part.strip() for part in nonempty(text).split(",") if part.strip()]
    for part in parts:
        preset, colon, n = part.partition(":")
        why = "" if colon else "no ':N'"
        if colon:
            try:
                get_preset(preset.strip())
            except ConfigError as exc:
                why = str(exc)
        if why:
            raise argparse.ArgumentTypeError(
                f"bad item {part!r} ({why}); expected PRESET:N with a preset of "
                f"{sorted(PRESETS)} or a realistic one as NAME@JOINTS (e.g. panoptic_v2@itop), "
                "e.g. itop:2000"
            )
        try:
            positive_int(n)
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentTypeError(f"bad item {part!r}: N {exc}") from None
    if not parts:
        raise argparse.ArgumentTypeError(f"{text!r}: expected e.g. itop:2000,panoptic:1000")
    return text


# -- output paths ----------------------------------------------------------------------------
def _writable_folder(folder: Path, target: Path) -> None:
    """Raise unless ``folder`` (the nearest existing ancestor of ``target``) takes new files."""
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{folder} is a file, so {target} cannot be created")
    try:
        fd, probe = tempfile.mkstemp(prefix=".rpose-write-probe-", dir=folder)
    except OSError as exc:
        raise argparse.ArgumentTypeError(
            f"cannot write in {folder} ({exc.strerror or exc}), needed for {target}"
        ) from None
    os.close(fd)
    os.unlink(probe)


def _nearest_existing(p: Path) -> Path:
    q = p
    while not q.exists() and q != q.parent:
        q = q.parent
    return q


def output_dir(text: str) -> Path:
    """A folder to write into: an existing writable folder, or one that can be created."""
    p = Path(nonempty(text)).expanduser()
    if p.exists() and not p.is_dir():
        raise argparse.ArgumentTypeError(f"{p} is an existing file; expected a folder")
    _writable_folder(_nearest_existing(p), p)
    return p


def output_file(text: str) -> Path:
    """A file to write: not a folder, in a folder that exists and is writable or can be created."""
    p = Path(nonempty(text)).expanduser()
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{p} is a folder; expected a file name")
    if p.exists() and not os.access(p, os.W_OK):
        raise argparse.ArgumentTypeError(f"{p} exists and is not writable")
    _writable_folder(_nearest_existing(p.parent), p)
    return p


# -- shared argument groups ------------------------------------------------------------------
def add_workers_argument(p: argparse.ArgumentParser, made: str) -> None:
    """``--workers N`` (0 = one per CPU core): processes rendering synthetic frames.

    ``made`` says what comes out the same whatever the number (e.g. "the shards").
    """
    p.add_argument(
        "--workers",
        type=int_in(0, 1024),
        default=1,
        help=f"processes rendering frames (default 1; 0 = one per CPU core); {made} "
        "the same whatever the number",
    )


def add_data_arguments(p: argparse.ArgumentParser) -> None:
    """Options of the 2D source, preset, seed and pair cache (train3d and evaluate), validated."""
    p.add_argument(
        "--keypoints",
        choices=("auto", "detector", "gt"),
        default="auto",
        help="2D source: pretrained detector, noisy ground truth, or auto (detector "
        "if data/pose2d/mpm*.pt exists)",
    )
    p.add_argument("--detector", type=existing_file, default=None, help="2D detector checkpoint")
    p.add_argument(
        "--preset",
        default="itop",
        choices=SYNTH_PRESETS,
        help="synthetic preset of the frames (itop_v2 / panoptic_v2: the realistic world)",
    )
    p.add_argument("--seed", type=seed, default=0, help="seed of data and training")
    p.add_argument(
        "--cache", type=output_dir, default=str(BUILD_DIR / "pairs"), help="pair cache folder"
    )
