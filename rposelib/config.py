"""Run-time switches read in one place.

``RPOSE_SMOKE``: when set to anything but ``""``/``"0"``, notebooks and the main
job shrink their work (fewer frames, epochs, ...) so that the test command runs
every notebook on tiny data in minutes. The default gives real results.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from rposelib.errors import ConfigError

if TYPE_CHECKING:
    import torch

T = TypeVar("T")

SMOKE_ENV = "RPOSE_SMOKE"

#: Repository root (the folder that holds ``data/`` and ``notebooks/``).
REPO_ROOT = Path(__file__).resolve().parent.parent
#: The embedded tiny datasets and checkpoints.
DATA_DIR = Path(os.environ.get("RPOSE_DATA_DIR", REPO_ROOT / "data"))
#: Where the main job writes its outputs.
BUILD_DIR = Path(os.environ.get("RPOSE_BUILD_DIR", REPO_ROOT / "build"))


def is_smoke() -> bool:
    """True when the smoke switch ``RPOSE_SMOKE`` is on."""
    return os.environ.get(SMOKE_ENV, "").strip() not in ("", "0", "false", "False")


def pick(default: T, smoke: T) -> T:
    """``smoke`` under the smoke switch, else ``default`` (for notebook parameters)."""
    return smoke if is_smoke() else default


def torch_device(name: str) -> torch.device:
    """The torch device called ``name`` (``"cpu"``, ``"cuda"``, ``"cuda:1"``, ``"mps"``).

    Raises :class:`rposelib.errors.ConfigError` naming the device when it is not
    a valid device string or is not available on this machine.
    """
    # imported here: this ground-floor module (the smoke switch, the folders) needs no torch
    import torch

    try:
        dev = torch.device(name)
    except (RuntimeError, TypeError) as exc:
        raise ConfigError(f"--device {name!r} is not a torch device ({exc})") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"--device {name!r}: this torch ({torch.__version__}) sees no CUDA GPU")
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        raise ConfigError(
            f"--device {name!r}: only {torch.cuda.device_count()} CUDA device(s) are visible"
        )
    if dev.type == "mps" and not torch.backends.mps.is_available():
        raise ConfigError(f"--device {name!r}: MPS is not available on this machine")
    return dev
