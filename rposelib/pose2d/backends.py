"""Inference backends of the 2D pose CNN: eager PyTorch, channels-last, TorchScript, ONNX Runtime.

:class:`rposelib.pose2d.detector.Detector` runs its CNN through one of these
(``Detector.from_checkpoint(path, backend=...)``). Every backend computes the
same function: the **final stage** ``(heatmaps, pafs)`` of the CNN on
normalised depth that is already padded (right and bottom, with
:data:`rposelib.pose2d.base.PAD_VALUE`) to a multiple of the model's
``input_multiple``; the detector does the resizing, padding, flip test and
cropping around it, identically for every backend.

========================  ===============================================================
``"eager"``               the model's own ``forward``, as in training (the reference)
``"channels_last"``       the same module with its weights and input in NHWC memory format
``"traced"``              ``torch.jit.trace`` + ``torch.jit.freeze`` of the channels-last
                          module (BatchNorm folded into the convolutions), one per input shape
``"onnx"``                ONNX Runtime (CPU) on the exported graph (dynamic batch, height and
                          width); needs the ``onnx`` extra: ``pip install 'rposelib[onnx]'``
========================  ===============================================================

``"auto"`` picks the first *installed* backend of :data:`AUTO_ORDER` (ONNX
Runtime, else TorchScript), the order measured on the 2-core CPU of the
project (``rpose bench pipeline`` prints every backend side by side): on the
shipped MPM with flip test, ONNX Runtime ran the CNN 4-5x faster than eager,
the traced channels-last module 1.6-1.8x and channels-last alone 1.1x; all of
them give heatmaps and PAFs within 3e-6 of eager on synthetic frames. On a
GPU (``device="cuda"``) ``"auto"`` is ``"eager"``.

Threads: the ONNX Runtime session uses :func:`rposelib.config.inference_threads`
intra-op threads (2 by default, at most the CPU count) and does not spin while it waits
(``session.intra_op.allow_spinning = 0``), the ONNX Runtime counterpart of
``OMP_WAIT_POLICY=PASSIVE`` (see :mod:`rposelib.config`).

A backend snapshots the weights when it is built: after changing the model's
weights, call :meth:`Detector.set_backend` again.
"""

from __future__ import annotations

import copy
import hashlib
import importlib.util
import io
import json
import os
import tempfile
import warnings
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch
from torch import nn

from rposelib.config import inference_threads, spin_wait, torch_threads_spin
from rposelib.errors import ConfigError, RposeError
from rposelib.pose2d.base import PoseCNN

__all__ = [
    "BACKENDS",
    "AUTO_ORDER",
    "BackendUnavailableError",
    "CNNBackend",
    "available_backends",
    "resolve_backend",
    "make_backend",
    "export_onnx",
    "onnx_cache_dir",
    "onnx_session_options",
    "onnxruntime_installed",
    "ONNX_OPSET",
]

#: Every backend name (``"auto"`` resolves to one of them).
BACKENDS: Final[tuple[str, ...]] = ("eager", "channels_last", "traced", "onnx")
#: ``"auto"``: the first installed of these, fastest first (measured, see the module docstring).
AUTO_ORDER: Final[tuple[str, ...]] = ("onnx", "traced", "channels_last", "eager")
#: ONNX opset of the exported graph.
ONNX_OPSET: Final[int] = 17
#: Bumped whenever the exported graph changes, so that cached files are not reused.
_EXPORT_VERSION: Final[int] = 1
_ONNX_HINT = "pip install 'rposelib[onnx]'"


class BackendUnavailableError(RposeError, ImportError):
    """A backend was asked for whose package is not installed (the message says how to install)."""


def onnxruntime_installed() -> bool:
    """True when the ``onnxruntime`` package can be imported."""
    try:
        _import_onnxruntime()
    except BackendUnavailableError:
        return False
    return True


def _import_onnxruntime() -> Any:
    """The ``onnxruntime`` module, or a :class:`BackendUnavailableError` naming the extra."""
    try:
        # imported here: onnxruntime is an optional extra, only the "onnx" backend needs it
        import onnxruntime
    except ImportError as exc:
        raise BackendUnavailableError(
            f"the 'onnx' backend needs ONNX Runtime, which is not installed ({exc}); "
            f"install it with {_ONNX_HINT}, or choose backend='auto' / 'traced' / 'eager'"
        ) from None
    return onnxruntime


def available_backends(device: str | torch.device = "cpu") -> tuple[str, ...]:
    """The backends that can run on ``device`` with the packages installed here.

    Returns:
        A subset of :data:`BACKENDS`, in :data:`AUTO_ORDER` (fastest first).
    """
    if torch.device(device).type != "cpu":
        return ("eager", "channels_last")
    return tuple(b for b in AUTO_ORDER if b != "onnx" or onnxruntime_installed())


def resolve_backend(name: str, device: str | torch.device = "cpu") -> str:
    """The backend that ``name`` means on ``device``.

    Args:
        name: one of :data:`BACKENDS` or ``"auto"`` (the fastest installed one).
        device: the torch device of the model.

    Raises:
        ConfigError: for an unknown name, or a CPU-only backend on another device.
        BackendUnavailableError: for ``"onnx"`` when ONNX Runtime is not installed.
    """
    if name == "auto":
        return available_backends(device)[0]
    if name not in BACKENDS:
        raise ConfigError(f"unknown backend {name!r}; expected 'auto' or one of {BACKENDS}")
    if name == "onnx" and not onnxruntime_installed():
        _import_onnxruntime()  # raises with the install hint
    if name not in available_backends(device):
        raise ConfigError(
            f"backend {name!r} runs on the CPU only, not on {torch.device(device)}; "
            f"use one of {available_backends(device)}"
        )
    return name


class _FinalStage(nn.Module):
    """The final stage ``(heatmaps, pafs)`` of a PoseCNN on an already padded input."""

    def __init__(self, model: PoseCNN) -> None:
        super().__init__()
        self.model = model

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        hm, pf = self.model.forward_padded(x)[-1]
        return hm, pf


class CNNBackend:
    """One way of running a PoseCNN's final stage.

    Args:
        model: the CNN (weights are copied or exported when the backend is built).
        device: torch device of the inputs (``"eager"`` and ``"channels_last"`` only).

    Call it with ``x (N, 1, H, W) float32`` normalised depth, padded to a multiple
    of ``model.input_multiple``; it returns ``heatmaps (N, J+1, H/s, W/s)`` and
    ``pafs (N, 2L, H/s, W/s)`` float32 numpy arrays (``s = model.stride``).
    """

    name = ""

    def __init__(self, model: PoseCNN, device: torch.device) -> None:
        self.device = device

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError


class _TorchBackend(CNNBackend):
    name = "eager"
    channels_last = False

    def __init__(self, model: PoseCNN, device: torch.device) -> None:
        super().__init__(model, device)
        module = _FinalStage(model).eval()
        if self.channels_last:
            module = copy.deepcopy(module).to(memory_format=torch.channels_last)
        self.module: Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]] = module

    def _input(self, x: np.ndarray) -> torch.Tensor:
        t = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)).to(self.device)
        return t.contiguous(memory_format=torch.channels_last) if self.channels_last else t

    @torch.inference_mode()
    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        hm, pf = self.module(self._input(x))
        return hm.float().cpu().contiguous().numpy(), pf.float().cpu().contiguous().numpy()


class _ChannelsLastBackend(_TorchBackend):
    name = "channels_last"
    channels_last = True


class _TracedBackend(_TorchBackend):
    """TorchScript trace + freeze of the channels-last module, one per input shape."""

    name = "traced"
    channels_last = True

    def __init__(self, model: PoseCNN, device: torch.device) -> None:
        super().__init__(model, device)
        self._eager = self.module
        self._traced: dict[tuple[int, ...], Any] = {}

    @torch.inference_mode()
    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = self._input(x)
        key = tuple(t.shape)
        fn = self._traced.get(key)
        if fn is None:
            with torch.no_grad(), warnings.catch_warnings():
                # torch.jit is in maintenance mode: its deprecation notes are not for our users
                warnings.simplefilter("ignore")
                fn = torch.jit.freeze(torch.jit.trace(self._eager, t, check_trace=False))
            self._traced[key] = fn
        hm, pf = fn(t)
        return hm.float().contiguous().numpy(), pf.float().contiguous().numpy()


# ----------------------------------------------------------------------------- ONNX


def onnx_cache_dir() -> Path:
    """Where exported ONNX graphs are cached: ``$RPOSE_CACHE_DIR`` or ``~/.cache/rposelib/onnx``."""
    root = os.environ.get("RPOSE_CACHE_DIR")
    if root:
        return Path(root) / "onnx"
    base = os.environ.get("XDG_CACHE_HOME") or (Path.home() / ".cache")
    return Path(base) / "rposelib" / "onnx"


def _model_key(model: PoseCNN) -> str:
    """A hash of the architecture, the weights and the exporter's version."""
    h = hashlib.sha256()
    meta = {"config": model.config(), "torch": torch.__version__, "opset": ONNX_OPSET}
    meta["export"] = _EXPORT_VERSION
    h.update(json.dumps(meta, sort_keys=True, default=str).encode())
    for name, tensor in model.state_dict().items():
        h.update(name.encode())
        h.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:32]


def export_onnx(
    model: PoseCNN,
    path: str | os.PathLike | None = None,
    metadata: dict[str, Any] | None = None,
) -> bytes:
    """Export a PoseCNN's final stage to ONNX with dynamic batch, height and width.

    The graph's input ``x`` is ``(N, 1, H, W)`` float32 depth normalised with
    :func:`rposelib.pose2d.base.normalize_depth` and padded on the right and
    bottom with :data:`~rposelib.pose2d.base.PAD_VALUE` to multiples of
    ``model.input_multiple``; its outputs are ``heatmaps (N, J+1, H/s, W/s)``
    and ``pafs (N, 2L, H/s, W/s)`` (background channel last, see
    :mod:`rposelib.pose2d.base`). The model's config, stride and ``metadata``
    are written into the file's metadata (``metadata_props``, JSON values).

    Args:
        model: the CNN (exported on the CPU in eval mode; the model is not changed).
        path: where to write the file (written atomically); None = only return the bytes.
        metadata: more string keys to record (e.g. the detector's input scale).

    Returns:
        The serialised ONNX model.
    """
    module = _FinalStage(copy.deepcopy(model).cpu().eval()).eval()
    m = int(model.input_multiple)
    x = torch.full((2, 1, 4 * m, 5 * m), -0.5)
    buf = io.BytesIO()
    axes = {0: "batch", 2: "height", 3: "width"}
    grid = {0: "batch", 2: "grid_h", 3: "grid_w"}
    with torch.no_grad(), warnings.catch_warnings():
        # the TorchScript-based exporter exports this plain conv net in seconds (the
        # dynamo exporter takes half a minute); its deprecation note is not for our users
        warnings.simplefilter("ignore")
        torch.onnx.export(
            module,
            (x,),
            buf,
            input_names=["x"],
            output_names=["heatmaps", "pafs"],
            dynamic_axes={"x": axes, "heatmaps": grid, "pafs": grid},
            opset_version=ONNX_OPSET,
            dynamo=False,
        )
    data = buf.getvalue()
    props = {
        "rposelib_config": model.config(),
        "stride": int(model.stride),
        "input_multiple": m,
        **(metadata or {}),
    }
    data = _with_metadata(data, {k: json.dumps(v, default=str) for k, v in props.items()})
    if path is not None:
        _write_atomic(Path(path), data)
    return data


def _with_metadata(data: bytes, props: dict[str, str]) -> bytes:
    """``data`` with ``props`` added to its ``metadata_props`` (unchanged without ``onnx``)."""
    if importlib.util.find_spec("onnx") is None:
        return data
    # imported here: the onnx package is optional (it comes with the onnx extra)
    import onnx

    proto = onnx.load_from_string(data)
    for k, v in props.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = k, v
    return proto.SerializeToString()


def _write_atomic(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _cached_onnx(model: PoseCNN) -> bytes:
    """The exported graph of ``model``, from the cache when it was exported before."""
    path = onnx_cache_dir() / f"{model.arch}-{_model_key(model)}.onnx"
    if path.is_file():
        return path.read_bytes()
    data = export_onnx(model)
    try:
        _write_atomic(path, data)
    except OSError:  # a read-only home: export again next time
        pass
    return data


def onnx_session_options(threads: int | None = None) -> Any:
    """ONNX Runtime session options for low-latency inference beside other work.

    ``threads`` intra-op threads (default :func:`rposelib.config.inference_threads`),
    one inter-op thread, sequential execution, all graph optimisations, and no
    spinning while waiting unless :func:`rposelib.config.spin_wait` is on.
    """
    ort = _import_onnxruntime()
    so = ort.SessionOptions()
    so.intra_op_num_threads = int(threads or inference_threads())
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.log_severity_level = 3
    spin = "1" if spin_wait() else "0"
    so.add_session_config_entry("session.intra_op.allow_spinning", spin)
    return so


_SPIN_WARNED: list[bool] = []  # the spinning-threads warning is given once
#: samples per ONNX Runtime call when a batch is split across sessions
_PIECE = 2


class _OnnxBackend(CNNBackend):
    """ONNX Runtime, with a batch of two or more split across single-threaded sessions.

    One input (batch 1) runs on a session with ``threads`` intra-op threads. A
    larger batch (the frame and its mirror of the flip test, or an offline batch)
    is cut into pieces of at most two samples dealt round-robin to ``threads``
    sessions with one intra-op thread each, which run at the same time (ONNX
    Runtime releases the GIL while it runs). On the 2-core CPU the MPM's small
    layers gain little from a second intra-op thread (batch 1 at 176x132: 4.5 ms
    on 1 thread, 4.4 ms on 2), while the two halves of a batch of 2 on two
    sessions take the time of one (flip test: 4.3 ms against 7.8 ms for one
    2-thread session); ``rpose bench pipeline`` measures it. Each sample's maps
    are the same either way: the graph treats the samples of a batch independently.
    """

    name = "onnx"

    def __init__(self, model: PoseCNN, device: torch.device, threads: int | None = None) -> None:
        super().__init__(model, device)
        self._ort = _import_onnxruntime()
        if torch_threads_spin() and not _SPIN_WARNED:
            _SPIN_WARNED.append(True)
            warnings.warn(
                "torch was imported before rposelib with OMP_WAIT_POLICY unset, so torch's "
                "OpenMP threads spin after each op and take the cores from ONNX Runtime "
                "(the CNN can run 1.5-2x slower); import rposelib before torch, set "
                "OMP_WAIT_POLICY=PASSIVE before starting Python, or torch.set_num_threads(1)",
                RuntimeWarning,
                stacklevel=3,
            )
        self._graph = _cached_onnx(model)
        self.threads = int(threads or inference_threads())
        self.session = self._session(self.threads)
        self._split: list[Any] = []  # the single-threaded sessions, made on first use
        self._pool: ThreadPoolExecutor | None = None

    def _session(self, threads: int) -> Any:
        return self._ort.InferenceSession(
            self._graph, onnx_session_options(threads), providers=["CPUExecutionProvider"]
        )

    def _run(self, session: Any, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        hm, pf = session.run(None, {"x": x})
        return hm, pf

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.ascontiguousarray(x, dtype=np.float32)
        parts = min(len(x), self.threads)
        if parts < 2:
            return self._run(self.session, x)
        if not self._split:
            self._split = [self._session(1) for _ in range(self.threads)]
            self._pool = ThreadPoolExecutor(self.threads - 1, thread_name_prefix="rpose-onnx")
        assert self._pool is not None
        # pieces of at most _PIECE samples, dealt round-robin: a session runs its pieces
        # one after the other (a large batch per call is slower per sample once its
        # activations outgrow the cache: 512x424 frames, 8 per call, 21 ms a frame
        # against 14 ms for the flip pair alone)
        size = min(_PIECE, -(-len(x) // parts))  # every session gets a piece
        pieces = [x[i : i + size] for i in range(0, len(x), size)]
        lanes = [pieces[k::parts] for k in range(parts)]

        def lane(k: int) -> list[tuple[np.ndarray, np.ndarray]]:
            return [self._run(self._split[k], piece) for piece in lanes[k]]

        later = [self._pool.submit(lane, k) for k in range(1, parts)]
        done = [lane(0)] + [f.result() for f in later]
        outs = [done[i % parts][i // parts] for i in range(len(pieces))]
        return np.concatenate([o[0] for o in outs]), np.concatenate([o[1] for o in outs])


_CLASSES: Final[dict[str, type[CNNBackend]]] = {
    "eager": _TorchBackend,
    "channels_last": _ChannelsLastBackend,
    "traced": _TracedBackend,
    "onnx": _OnnxBackend,
}


def make_backend(
    name: str,
    model: PoseCNN,
    device: str | torch.device = "cpu",
    threads: int | None = None,
) -> CNNBackend:
    """Build backend ``name`` (or ``"auto"``) for ``model``.

    Args:
        name: ``"auto"`` or one of :data:`BACKENDS`.
        model: the CNN, in eval mode.
        device: its torch device.
        threads: ONNX Runtime intra-op threads (default
            :func:`rposelib.config.inference_threads`); the torch backends use
            torch's process-wide setting.

    Raises:
        ConfigError, BackendUnavailableError: see :func:`resolve_backend`.
    """
    dev = torch.device(device)
    name = resolve_backend(name, dev)
    if name == "onnx":
        return _OnnxBackend(model, dev, threads)
    return _CLASSES[name](model, dev)
