"""Checkpoint files: one format for every model rposelib trains.

A checkpoint is a plain dict saved with :func:`torch.save` and read back with
``torch.load(..., weights_only=True)``, so loading never runs pickled code::

    {
        "format": "rposelib-checkpoint-v1",
        "kind": "pose2d" | "regressor" | ...,
        "model": "mpm" | "rpose" | ...,      # the model name
        "config": {...},                      # enough to rebuild the model
        "state_dict": {name: tensor},
        "stats": {...} | None,                # normalisation statistics (tensors)
        "trained_on": {...} | None,           # data, seeds, epochs, command
        "extra": {...} | None,                # history, metrics, optimiser, ...
    }

Numpy arrays and scalars are converted to tensors and Python numbers on save;
anything else that ``weights_only`` loading cannot read is refused up front.
Saving is atomic: the file is written beside its destination and renamed.
"""

from __future__ import annotations

import glob
import lzma
import os
import pickle
import re
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rposelib.errors import CheckpointError, ConfigError

__all__ = [
    "FORMAT",
    "save_checkpoint",
    "load_checkpoint",
    "to_plain",
    "quantize_rows",
    "dequantize_rows",
    "is_weight_matrix",
    "store_weights",
    "storage_flags",
    "PRECISIONS",
]

FORMAT = "rposelib-checkpoint-v1"
#: File mode of a written checkpoint (the same as the limb prior's ``prior.npz``).
FILE_MODE = 0o644
_GLOBAL_RE = re.compile(r"GLOBAL ([\w.]+)")
_KEYS = ("format", "kind", "model", "config", "state_dict", "stats", "trained_on", "extra")


def to_plain(obj: Any, where: str = "checkpoint") -> Any:
    """Convert ``obj`` to what ``torch.load(weights_only=True)`` can read.

    Numpy arrays become tensors, numpy scalars Python numbers, tuples lists,
    paths strings. Raises :class:`CheckpointError` naming the key for anything else.
    """
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(obj))
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, Mapping):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, (str, int)):
                raise CheckpointError(f"{where}: key {k!r} is not a str or int")
            out[k] = to_plain(v, f"{where}[{k!r}]")
        return out
    if isinstance(obj, (list, tuple)):
        return [to_plain(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    raise CheckpointError(
        f"{where} holds a {type(obj).__name__}, which weights_only loading cannot read; "
        "expected tensors, numpy arrays, numbers, strings, lists or dicts"
    )


#: A temporary checkpoint file older than this (seconds) was left by a stopped writer.
STALE_TMP_S = 600.0


def _remove_stale_temporaries(path: Path, min_age_s: float = STALE_TMP_S) -> int:
    """Delete the ``.<name>.*.tmp`` files a killed :func:`save_checkpoint` left beside ``path``.

    A younger file may be another process's write in progress and is kept. Returns
    how many were removed.
    """
    now = time.time()
    n = 0
    for tmp in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
        try:
            if now - tmp.stat().st_mtime >= min_age_s:
                tmp.unlink()
                n += 1
        except OSError:
            continue
    return n


def save_checkpoint(
    path: str | os.PathLike,
    model_name: str,
    config: Mapping[str, Any],
    state_dict: Mapping[str, torch.Tensor],
    stats: Mapping[str, Any] | None = None,
    trained_on: Mapping[str, Any] | None = None,
    extra: Mapping[str, Any] | None = None,
    *,
    kind: str = "model",
) -> Path:
    """Write a checkpoint atomically.

    Args:
        path: destination file (parent folders are created).
        model_name: the model's name, e.g. ``"mpm"``.
        config: keyword arguments that rebuild the model.
        state_dict: the model's ``state_dict()``.
        stats: normalisation statistics the model needs at inference.
        trained_on: provenance (data, seed, epochs, command line).
        extra: anything else (training history, metrics, optimiser state).
        kind: the family, e.g. ``"pose2d"`` or ``"regressor"``.

    Returns:
        The path written.
    """
    path = Path(path)
    bad = [k for k, v in state_dict.items() if not isinstance(v, torch.Tensor)]
    if bad:
        raise CheckpointError(f"state_dict entries {bad[:5]} are not tensors")
    payload = {
        "format": FORMAT,
        "kind": str(kind),
        "model": str(model_name),
        "config": to_plain(dict(config), "config"),
        "state_dict": {k: v.detach().cpu() for k, v in state_dict.items()},
        "stats": to_plain(dict(stats), "stats") if stats is not None else None,
        "trained_on": to_plain(dict(trained_on), "trained_on") if trained_on is not None else None,
        "extra": to_plain(dict(extra), "extra") if extra is not None else None,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            torch.save(payload, fh)
        os.chmod(tmp, FILE_MODE)  # mkstemp makes it private; readable like any data file
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _unsafe_message(path: Path, exc: Exception) -> str:
    """One line for a file ``weights_only`` loading refused (pickled code or objects)."""
    text = str(exc)
    found = _GLOBAL_RE.search(text)
    what = f" (it refers to {found.group(1)})" if found else ""
    lower = text.lower()
    if found or any(w in lower for w in ("global", "reduce", "build", "class", "object")):
        return (
            f"{path} holds code or objects that are not weights{what} and will not be "
            "loaded; expected an rposelib checkpoint of tensors, numbers, strings, lists "
            "and dicts"
        )
    op = re.search(r"Unsupported operand \d+", text)
    detail = f": {op.group(0).lower()}" if op else ""
    return (
        f"{path} is not a readable rposelib checkpoint (damaged or foreign pickle{detail}); "
        "expected a file written by rposelib.checkpoints.save_checkpoint"
    )


def load_checkpoint(
    path: str | os.PathLike,
    kind: str | None = None,
    model: str | None = None,
) -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint`.

    Args:
        path: the file.
        kind: if given, the required ``kind`` (e.g. ``"pose2d"``).
        model: if given, the required model name (or a tuple of allowed names).

    Returns:
        The checkpoint dict (see the module docstring).

    Raises:
        CheckpointError: missing file, not a checkpoint, wrong format tag, kind or model.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    if path.stat().st_size == 0:
        raise CheckpointError(f"{path} is empty (0 bytes); expected an rposelib checkpoint")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(_unsafe_message(path, exc)) from None
    except Exception as exc:  # noqa: BLE001 - any unreadable file is reported the same way
        first = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else ""
        raise CheckpointError(
            f"{path} is not a readable rposelib checkpoint ({type(exc).__name__}: {first}); "
            "expected a file written by rposelib.checkpoints.save_checkpoint"
        ) from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        tag = ckpt.get("format") if isinstance(ckpt, dict) else type(ckpt).__name__
        raise CheckpointError(f"{path} has format {tag!r}; expected {FORMAT!r}")
    missing = [k for k in _KEYS if k not in ckpt]
    if missing:
        raise CheckpointError(f"{path} lacks keys {missing}; expected keys {list(_KEYS)}")
    for key, types in (("kind", str), ("model", str), ("config", dict), ("state_dict", dict)):
        if not isinstance(ckpt[key], types):
            raise CheckpointError(
                f"{path} [{key}]: is a {type(ckpt[key]).__name__}, expected a {types.__name__}"
            )
    bad = [k for k, v in ckpt["state_dict"].items() if not isinstance(v, torch.Tensor)]
    if bad:
        raise CheckpointError(
            f"{path} [state_dict]: entries {bad[:5]} are not tensors; expected tensors only"
        )
    for key in ("stats", "trained_on", "extra"):
        if ckpt[key] is not None and not isinstance(ckpt[key], dict):
            raise CheckpointError(
                f"{path} [{key}]: is a {type(ckpt[key]).__name__}, expected a dict or None"
            )
    if kind is not None and ckpt["kind"] != kind:
        raise CheckpointError(f"{path} holds a {ckpt['kind']!r} checkpoint; expected {kind!r}")
    if model is not None:
        allowed = (model,) if isinstance(model, str) else tuple(model)
        if ckpt["model"] not in allowed:
            raise CheckpointError(
                f"{path} holds model {ckpt['model']!r}; expected one of {list(allowed)}"
            )
    return ckpt


# -- int8 rows: compact weights for shipped checkpoints -------------------------------------------
#: Suffix of the per-row scale stored beside an int8 weight (``<name>`` + this).
INT8_SCALE_SUFFIX = ".int8_scale"
#: Suffix of the shape stored beside an LZMA-packed int8 weight (``<name>`` + this).
INT8_SHAPE_SUFFIX = ".int8_shape"
#: LZMA preset of packed int8 weights (9 + extreme: about 12% below the raw int8 bytes).
INT8_LZMA_PRESET = 9 | lzma.PRESET_EXTREME


def is_weight_matrix(key: str, t: torch.Tensor) -> bool:
    """A float weight of at least 2 dimensions (Linear or convolution), not a ``*mean`` /
    ``*std`` standardisation buffer: what :func:`quantize_rows` stores as int8 rows."""
    return t.is_floating_point() and t.ndim >= 2 and not key.endswith(("mean", "std"))


def quantize_rows(
    state_dict: Mapping[str, torch.Tensor],
    select: Callable[[str, torch.Tensor], bool] = is_weight_matrix,
    pack: bool = True,
    bits: int | Callable[[str], int] = 8,
) -> dict[str, torch.Tensor]:
    """The weights ``select`` picks as int8 with one float32 scale per output row.

    A weight of shape ``(R, ...)`` (a Linear ``(out, in)`` or a convolution ``(out, in, kh,
    kw)``) is seen as R rows: ``W[i] ≈ q[i] * scale[i]`` with ``scale[i] = max |W[i]| / L``
    (1 for a zero row), ``L = 2**(bits - 1) - 1`` (127 for 8 bits) and ``q = round(W /
    scale)``, so each weight is off by at most half a step of its row's largest weight. The
    scale of ``<name>`` is stored as ``<name>.int8_scale``. With ``pack`` the int8 bytes are
    LZMA-compressed into a 1-D uint8 tensor and the shape is stored as ``<name>.int8_shape``
    (lossless; 3-12% smaller at 8 bits, where the weights are nearly incompressible; each bit
    fewer saves about one more bit per weight). Other tensors (biases, batch-norm buffers,
    standardisation statistics) are kept as they are. :func:`dequantize_rows` undoes it
    whatever ``bits`` was.

    Args:
        state_dict: the weights.
        select: which tensors to quantise.
        pack: LZMA-pack the int8 bytes.
        bits: 2-8, or a function of the tensor's name giving it.
    """

    out: dict[str, torch.Tensor] = {}
    for k, t in state_dict.items():
        if not select(k, t):
            out[k] = t
            continue
        if t.ndim < 2 or t.shape[0] == 0 or t.numel() == 0:
            raise CheckpointError(
                f"quantize_rows: {k!r} of shape {tuple(t.shape)} has no rows to quantise; "
                "select weights of at least 2 dimensions"
            )
        b = bits(k) if callable(bits) else bits
        if not (isinstance(b, int) and 2 <= b <= 8):
            raise CheckpointError(f"quantize_rows: bits for {k!r} must be 2-8, got {b!r}")
        top = float(2 ** (b - 1) - 1)
        w = t.float().reshape(t.shape[0], -1)
        scale = w.abs().amax(dim=1) / top
        scale = torch.where(scale > 0, scale, torch.ones_like(scale))
        q = torch.round(w / scale[:, None]).clamp_(-top, top).to(torch.int8).reshape(t.shape)
        out[k + INT8_SCALE_SUFFIX] = scale.float()
        if pack:
            blob = lzma.compress(q.numpy().tobytes(), preset=INT8_LZMA_PRESET)
            out[k] = torch.frombuffer(bytearray(blob), dtype=torch.uint8)
            out[k + INT8_SHAPE_SUFFIX] = torch.tensor(tuple(t.shape), dtype=torch.int64)
        else:
            out[k] = q
    return out


def _unpack_int8(where: str, k: str, blob: torch.Tensor, shape: torch.Tensor) -> torch.Tensor:
    ok = shape.dtype == torch.int64 and shape.ndim == 1
    dims = tuple(int(d) for d in shape.tolist()) if ok else ()
    if not ok or len(dims) < 2 or min(dims) < 1 or blob.dtype != torch.uint8:
        raise CheckpointError(
            f"{where}[{k}]: a packed int8 weight needs a 1-D uint8 stream and an int64 shape "
            f"{k + INT8_SHAPE_SUFFIX!r} of >= 2 positive sizes; got {blob.dtype} and "
            f"{shape.dtype} {shape.tolist()}"
        )
    need = int(np.prod(dims))
    dec = lzma.LZMADecompressor()
    try:
        raw = dec.decompress(blob.numpy().tobytes(), max_length=need + 1)
    except lzma.LZMAError as exc:
        raise CheckpointError(f"{where}[{k}]: the packed int8 stream is damaged ({exc})") from None
    if len(raw) == need and not dec.eof:
        raise CheckpointError(f"{where}[{k}]: the packed int8 stream is damaged (truncated)")
    if len(raw) != need:
        raise CheckpointError(
            f"{where}[{k}]: the packed int8 stream holds {len(raw)} bytes, its shape {dims} "
            f"needs {need}"
        )
    return torch.from_numpy(np.frombuffer(raw, dtype=np.int8).reshape(dims).copy())


def dequantize_rows(
    state_dict: Mapping[str, torch.Tensor], where: str = "state_dict"
) -> dict[str, torch.Tensor]:
    """Float32 weights from :func:`quantize_rows`' int8 ones, packed or not (a no-op
    without any).

    Raises:
        CheckpointError: an int8 tensor of fewer than 2 dimensions, an int8 weight without
            its scale, a scale of another shape or with values that are not finite and
            positive, a scale or shape without its weight, a damaged packed stream.
    """

    scales = {k for k in state_dict if k.endswith(INT8_SCALE_SUFFIX)}
    shapes = {k for k in state_dict if k.endswith(INT8_SHAPE_SUFFIX)}
    if not scales and not shapes and not any(t.dtype == torch.int8 for t in state_dict.values()):
        return dict(state_dict)
    out = {k: t for k, t in state_dict.items() if k not in scales and k not in shapes}
    done: set[str] = set()
    for k, t in state_dict.items():
        if k + INT8_SHAPE_SUFFIX in shapes:
            t = _unpack_int8(where, k, t, state_dict[k + INT8_SHAPE_SUFFIX])
        elif t.dtype != torch.int8 or k in scales or k in shapes:
            continue
        if t.ndim < 2:
            raise CheckpointError(
                f"{where}[{k}]: an int8 tensor of shape {tuple(t.shape)}; only weights of at "
                "least 2-D (Linear, convolution) are stored as int8 rows"
            )
        scale = state_dict.get(k + INT8_SCALE_SUFFIX)
        if scale is None or scale.shape != (t.shape[0],) or not scale.is_floating_point():
            got = "missing" if scale is None else f"{tuple(scale.shape)} {scale.dtype}"
            raise CheckpointError(
                f"{where}[{k}]: an int8 weight of shape {tuple(t.shape)} needs a float scale "
                f"{k + INT8_SCALE_SUFFIX!r} of shape ({t.shape[0]},); got {got}"
            )
        if not bool((torch.isfinite(scale) & (scale > 0)).all()):
            raise CheckpointError(
                f"{where}[{k + INT8_SCALE_SUFFIX}]: holds NaN, inf or values <= 0; expected "
                "one positive scale per row"
            )
        out[k] = t.float() * scale.float().reshape(-1, *([1] * (t.ndim - 1)))
        done.add(k)
    orphans = sorted(k for k in scales | shapes if k.rsplit(".int8_", 1)[0] not in done)
    if orphans:
        raise CheckpointError(f"{where}: {orphans} have no int8 weight beside them")
    return out


#: How :func:`store_weights` may store the weights of a shipped checkpoint.
PRECISIONS = ("float32", "float16", "int8")


def store_weights(
    state_dict: Mapping[str, torch.Tensor],
    precision: str,
    where: str = "state_dict",
    select: Callable[[str, torch.Tensor], bool] = is_weight_matrix,
    bits: int | Callable[[str], int] = 8,
) -> dict[str, torch.Tensor]:
    """The weights ``select`` picks stored as ``precision``, whatever the source held.

    ``"float32"``, ``"float16"`` (half the size; loading casts back) or ``"int8"``
    (:func:`quantize_rows` with ``bits``, packed). Int8 rows in the source are dequantised
    first; other tensors are kept as they are.

    Raises:
        ConfigError: an unknown ``precision``.
        CheckpointError: malformed int8 weights in the source (``where`` names them).
    """
    if precision not in PRECISIONS:
        raise ConfigError(f"precision must be one of {PRECISIONS}, got {precision!r}")
    sd = dequantize_rows(state_dict, where)
    if precision == "int8":
        return quantize_rows(sd, select=select, bits=bits)
    dtype = torch.float16 if precision == "float16" else torch.float32
    return {k: (t.to(dtype) if select(k, t) else t) for k, t in sd.items()}


def storage_flags(extra: Mapping[str, Any] | None, state_dict: Mapping[str, torch.Tensor]) -> dict:
    """A copy of a checkpoint's ``extra`` whose ``stored_int8`` / ``stored_half`` say what
    ``state_dict`` holds (int8 rows, else any float16 tensor), whatever they said before."""
    out = {k: v for k, v in (extra or {}).items() if k not in ("stored_int8", "stored_half")}
    if any(k.endswith(INT8_SCALE_SUFFIX) for k in state_dict):
        out["stored_int8"] = True
    elif any(t.dtype == torch.float16 for t in state_dict.values()):
        out["stored_half"] = True
    return out
