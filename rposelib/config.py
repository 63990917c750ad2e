"""Run-time switches read in one place.

``RPOSE_SMOKE``: when set to anything but ``""``/``"0"``, notebooks and the main
job shrink their work (fewer frames, epochs, ...) so that the test command runs
every notebook on tiny data in minutes. The default gives real results.

``RPOSE_THREADS``: intra-op threads of the 2D CNN's ONNX Runtime session and of
``rpose bench pipeline`` (:func:`inference_threads`, default
:data:`DEFAULT_INFERENCE_THREADS` = 2, capped at the CPU count).

``OMP_WAIT_POLICY``: importing :mod:`rposelib` sets it to ``PASSIVE`` unless it is
already set (:data:`DEFAULT_WAIT_POLICY`), so that torch's OpenMP threads sleep
instead of spinning while they wait; it only takes effect when ``rposelib`` is
imported before ``torch`` (the OpenMP runtime reads it once, when torch loads it).
Under load a spinning thread steals the core its partner needs: measured on a
2-core CPU beside a CPU hog, 2 spinning threads ran the pipeline at a fraction of
1 thread's speed, and PASSIVE brought them back (``rpose bench pipeline`` and
:mod:`rposelib.pose2d.backends`). ``OMP_WAIT_POLICY=ACTIVE`` keeps the spinning
(and ONNX Runtime's, see :func:`spin_wait`).

:data:`ENVIRONMENT_DEFAULTS`: variables a run sets unless the user did
(:func:`set_environment_defaults`, called where a run starts, for example by
:func:`rposelib.benchmarks.run_benchmark`; not when a module is imported).
"""

from __future__ import annotations

import functools
import importlib
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from rposelib.errors import ConfigError

if TYPE_CHECKING:
    import torch

T = TypeVar("T")

SMOKE_ENV = "RPOSE_SMOKE"
THREADS_ENV = "RPOSE_THREADS"
#: Intra-op threads for inference unless ``RPOSE_THREADS`` says otherwise (at most the CPU
#: count). Measured beside a CPU hog on the 2-core CPU, with waiting threads asleep (PASSIVE),
#: ITOP-like pipeline frames/s: ONNX Runtime 1 thread 11.0 / 9.6, 2 threads 15.4 / 12.2
#: (two runs); eager 2.1 vs 4.3. With spinning waits, 2 threads collapsed (ONNX Runtime
#: 7.1 / 3.1 frames/s; eager did not finish 30 frames in 120 s).
DEFAULT_INFERENCE_THREADS = 2
#: ``OMP_WAIT_POLICY`` that ``import rposelib`` sets when it is not set.
DEFAULT_WAIT_POLICY = "PASSIVE"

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
    a valid device string or is not available on this machine (a torch built
    without CUDA raises a bare ``AssertionError`` later, on the first tensor).
    """
    # imported here: this ground-floor module (the smoke switch, the folders) needs no torch
    import torch

    if isinstance(name, torch.device):
        name = str(name)
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(
            f"device {name!r} is not a torch device; expected 'cpu', 'cuda', 'cuda:N' or 'mps'"
        )
    try:
        dev = torch.device(name)
    except (RuntimeError, TypeError, ValueError):
        raise ConfigError(
            f"device {name!r} is not a torch device; expected 'cpu', 'cuda', 'cuda:N' or 'mps'"
        ) from None
    if dev.type not in ("cpu", "cuda", "mps"):
        raise ConfigError(
            f"device {name!r}: rposelib runs on 'cpu', 'cuda', 'cuda:N' or 'mps', not {dev.type!r}"
        )
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(
            f"device {name!r}: this torch ({torch.__version__}) sees no CUDA GPU; use 'cpu'"
        )
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        raise ConfigError(
            f"device {name!r}: only {torch.cuda.device_count()} CUDA device(s) are visible"
        )
    if dev.type == "mps" and not torch.backends.mps.is_available():
        raise ConfigError(f"device {name!r}: MPS is not available on this machine; use 'cpu'")
    return dev


def inference_threads() -> int:
    """Intra-op threads for inference: ``RPOSE_THREADS`` or :data:`DEFAULT_INFERENCE_THREADS`.

    Raises :class:`rposelib.errors.ConfigError` when ``RPOSE_THREADS`` is not an integer >= 1.
    """
    raw = os.environ.get(THREADS_ENV, "").strip()
    if not raw:
        return max(1, min(DEFAULT_INFERENCE_THREADS, os.cpu_count() or 1))
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        raise ConfigError(f"{THREADS_ENV}={raw!r}: expected an integer >= 1 (threads)")
    return n


def spin_wait() -> bool:
    """True when waiting threads should spin (``OMP_WAIT_POLICY=ACTIVE``), else they sleep."""
    return os.environ.get("OMP_WAIT_POLICY", DEFAULT_WAIT_POLICY).strip().upper() == "ACTIVE"


#: Set by :func:`set_default_wait_policy`: torch was imported before rposelib with no
#: ``OMP_WAIT_POLICY`` in the environment, so its OpenMP threads spin after each op.
_TORCH_SPINS: list[bool] = [False]


def set_default_wait_policy() -> None:
    """Set ``OMP_WAIT_POLICY`` to :data:`DEFAULT_WAIT_POLICY` unless it is already set.

    Called by ``import rposelib``; effective only before torch is imported (when torch
    came first, :func:`torch_threads_spin` says so).
    """
    if "OMP_WAIT_POLICY" not in os.environ and "torch" in sys.modules:
        _TORCH_SPINS[0] = True
    os.environ.setdefault("OMP_WAIT_POLICY", DEFAULT_WAIT_POLICY)


def torch_threads_spin() -> bool:
    """True when torch's OpenMP threads keep spinning after each op.

    That is when torch was imported before rposelib without ``OMP_WAIT_POLICY`` set,
    and torch runs more than one intra-op thread: the spinning threads then take the
    cores from ONNX Runtime's sessions (measured: the shipped MPM's flip test at
    320x240 took 10.7-13 ms instead of 7.2-7.4 ms per frame on the 2-core machine).
    """
    if not _TORCH_SPINS[0]:
        return False
    import torch  # already imported: the case this function is about

    return torch.get_num_threads() > 1


#: Environment variables a run sets unless they are set: ``OPEN3D_DISABLE_WEB_VISUALIZER``
#: keeps Open3D from starting its web visualiser (and printing its banner) when imported
#: in a child process or a notebook kernel that the run starts.
ENVIRONMENT_DEFAULTS: dict[str, str] = {"OPEN3D_DISABLE_WEB_VISUALIZER": "true"}


def set_environment_defaults() -> None:
    """Set each of :data:`ENVIRONMENT_DEFAULTS` that is not set (a user's value stays).

    Called where a run starts (:func:`rposelib.benchmarks.run_benchmark`), so that
    importing a module leaves the environment alone.
    """
    for name, value in ENVIRONMENT_DEFAULTS.items():
        os.environ.setdefault(name, value)


#: ``RPOSE_NUMBA=0`` turns the compiled (numba) kernels off: lifting runs its numpy
#: path and the realistic world is ray-cast with Embree instead of rasterised.
NUMBA_ENV = "RPOSE_NUMBA"


@functools.cache
def _import_compiled(module: str, name: str) -> Any:
    try:
        return getattr(importlib.import_module(module), name)
    except ImportError:  # numba (the optional numba extra) is not installed
        return None


def compiled_kernel(module: str, name: str) -> Any:
    """The numba-compiled function ``module.name``, or None without numba or with ``RPOSE_NUMBA=0``.

    :data:`NUMBA_ENV` is read on every call (a dictionary look-up); the import is
    tried once per function.
    """
    if os.environ.get(NUMBA_ENV, "1").strip() == "0":
        return None
    return _import_compiled(module, name)
