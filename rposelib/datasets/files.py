"""Single depth files: ``.npy``, ``.npz`` or ``.mat`` (key ``depth``), 16-bit PNG; units checked.

Every reader here returns a :class:`rposelib.frames.Frame` (depth in float32
metres, ``0`` = no reading, no people) and never guesses units silently:

* ``units="mm"`` or ``units="m"`` says what the numbers are;
* ``units="auto"`` accepts only the unambiguous cases: an integer array is
  millimetres (the way ITOP frames are commonly shared as ``.npy`` and the way
  the Kinect v2 writes depth), a float array whose largest finite value is
  below :data:`AUTO_METRES_MAX` (20 m, beyond any indoor depth sensor) is
  metres; anything else raises :class:`~rposelib.errors.DataFormatError`
  asking for explicit units. The decision is written into ``frame.meta``.

Whatever the units, the result must look like what a depth sensor measures:
a frame whose readings all lie below :data:`MIN_PLAUSIBLE_MAX_M` (10 cm, nearer
than any sensor's minimum range) was metres read as millimetres (or an integer
array of metres), and float depth declared as metres with readings beyond
:data:`AUTO_METRES_MAX` was millimetres; both raise
:class:`~rposelib.errors.DataFormatError` naming the range seen and the units
to pass. An empty frame (no reading at all) passes.

Sources for the layouts:

* ``.npy`` uint16 millimetres: the ITOP samples of the official Residual Pose
  repository (``idiap/residual_pose``, ``img_samples/itop/*.npy``), whose
  ``Utils.load_depth_image`` divides ``.npy`` by 1000 to get metres.
* ``.mat`` with key ``depth`` in metres, 512x424 (width x height): the CMU
  Panoptic samples of the same repository (``img_samples/panoptic/*.mat``),
  read with ``scipy.io.loadmat(...)['depth']`` and used without rescaling
  (the 2D network then normalises by an 8 m far plane).
* 16-bit PNG in millimetres: the usual OpenCV depth export
  (``cv2.imread(path, cv2.IMREAD_UNCHANGED)`` gives ``uint16``).

Every reader also fills a ``report`` dict (in ``frame.meta["report"]``) with
what it changed: pixels set to 0 because they were NaN, inf or negative.

The :func:`new_report` / :func:`note_skip` helpers define the report dict that
all dataset readers in :mod:`rposelib.datasets` share.
"""

from __future__ import annotations

import logging
import struct
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import scipy.io

from rposelib.camera import PRESETS, SIZE_RANGE, Camera, get_camera
from rposelib.errors import DataFormatError, UnitsError, ValueRangeError, describe_array
from rposelib.frames import Frame, sanitize_depth

__all__ = [
    "AUTO_METRES_MAX",
    "MIN_PLAUSIBLE_MAX_M",
    "MAX_ARRAY_BYTES",
    "MAX_PERSON_EXTENT_M",
    "check_depth_range",
    "check_joints_range",
    "read_npz_arrays",
    "DEPTH_SUFFIXES",
    "new_report",
    "note_skip",
    "resolve_camera",
    "depth_to_metres",
    "read_depth_file",
    "read_depth_frames",
    "load_raw_depth",
    "png_header",
    "read_npy_array",
]

log = logging.getLogger(__name__)

#: ``units="auto"`` treats a float array as metres only if its maximum is below this.
AUTO_METRES_MAX = 20.0
#: A frame whose largest reading is below this (metres) cannot come from a depth sensor.
MIN_PLAUSIBLE_MAX_M = 0.1
#: Largest array a reader decodes from one file (bytes); a header claiming more is refused
#: before anything is allocated.
MAX_ARRAY_BYTES = 1 << 30
#: No person is taller (or wider, arms spread) than this many metres.
MAX_PERSON_EXTENT_M = 2.5
#: A person (8 or more valid joints) spans at least this many metres along some axis.
MIN_PERSON_EXTENT_M = 0.2
#: File suffixes :func:`read_depth_file` understands.
DEPTH_SUFFIXES = (".npy", ".npz", ".mat", ".png")
#: How many example ids a report keeps per skip reason.
_MAX_EXAMPLES = 5


# -- reports ----------------------------------------------------------------------
def new_report(source: str | Path, **fields: Any) -> dict[str, Any]:
    """An empty reader report.

    Keys: ``source`` (file or folder), ``skipped`` (reason -> count),
    ``skipped_examples`` (reason -> a few ids), plus the reader's own fields.
    """
    rep: dict[str, Any] = {"source": str(source), "skipped": {}, "skipped_examples": {}}
    rep.update(fields)
    return rep


def note_skip(report: dict[str, Any], reason: str, example: Any = None, count: int = 1) -> None:
    """Count ``count`` skipped items under ``reason`` (keeping a few examples)."""
    if count <= 0:
        return
    report["skipped"][reason] = report["skipped"].get(reason, 0) + int(count)
    if example is not None:
        ex = report["skipped_examples"].setdefault(reason, [])
        if len(ex) < _MAX_EXAMPLES:
            ex.append(example)


def log_report(report: dict[str, Any], what: str) -> None:
    """Log the skip counts of a report (INFO), so nothing is dropped silently."""
    if report["skipped"]:
        parts = ", ".join(f"{n} {r}" for r, n in sorted(report["skipped"].items()))
        log.info("%s %s: skipped %s", what, report["source"], parts)


# -- cameras and units --------------------------------------------------------------
def resolve_camera(camera: Camera | str | None, shape: tuple[int, int], path: str | Path) -> Camera:
    """The camera for a depth array of ``shape`` (H, W).

    Args:
        camera: a :class:`Camera`, a preset name (``"itop"``, ``"panoptic"``) or
            ``None`` to pick the preset whose image size equals ``shape``
            (ITOP 240x320, Panoptic 424x512); ``None`` with any other shape raises.
        shape: (H, W) of the depth array.
        path: the file, for error messages.
    """
    if isinstance(camera, str):
        camera = get_camera(camera)
    if camera is None:
        matches = [c for c in PRESETS.values() if c.shape == tuple(shape)]
        if len(matches) != 1:
            raise DataFormatError(
                f"{path}: depth has shape {tuple(shape)} and no camera was given; "
                f"expected a camera (preset names {sorted(PRESETS)}) or one of the preset "
                f"shapes {[c.shape for c in PRESETS.values()]}"
            )
        camera = matches[0]
    if camera.shape != tuple(shape):
        raise DataFormatError(
            f"{path}: depth has shape {tuple(shape)} but camera {camera.name!r} expects "
            f"(H, W) = {camera.shape}"
        )
    return camera


def depth_to_metres(
    raw: np.ndarray, units: str, path: str | Path, key: str = "depth"
) -> tuple[np.ndarray, str, str]:
    """Convert a raw depth array to float32 metres (NaN/inf/negative left for the caller).

    Args:
        raw: (H, W) integer or float array.
        units: ``"mm"``, ``"m"`` or ``"auto"`` (see the module docstring).
        path, key: where the array came from (error messages).

    Returns:
        (depth float32 metres, the units used, how they were decided).
    """
    arr = np.asarray(raw)
    where = f"{path} [{key}]"
    if units not in ("mm", "m", "auto"):
        raise ValueRangeError(f"units must be 'mm', 'm' or 'auto', got {units!r}")
    is_int = np.issubdtype(arr.dtype, np.integer) or arr.dtype == bool
    is_float = np.issubdtype(arr.dtype, np.floating)
    if not (is_int or is_float):
        raise DataFormatError(f"{where}: has {describe_array(arr)}, expected integer mm or float m")
    how = "given"
    if units == "auto":
        if is_int:
            units, how = "mm", "auto: integer dtype -> millimetres"
        else:
            finite = arr[np.isfinite(arr)]
            vmax = float(finite.max()) if finite.size else 0.0
            if vmax < AUTO_METRES_MAX:
                units, how = "m", f"auto: float with max {vmax:.3g} < {AUTO_METRES_MAX:g} -> metres"
            else:
                raise DataFormatError(
                    f"{where}: float depth with max {vmax:.6g} is ambiguous (metres would be "
                    f">= {AUTO_METRES_MAX:g} m); pass units='mm' or units='m' explicitly"
                )
    if units == "m" and is_int:
        raise DataFormatError(
            f"{where}: has integer dtype {arr.dtype} but units='m'; integer depth is "
            "expected in millimetres (units='mm')"
        )
    out = arr.astype(np.float32)
    if units == "mm":
        out = out / np.float32(1000.0)
    check_depth_range(out, units, where, float_input=is_float)
    return out.astype(np.float32, copy=False), units, how


def check_depth_range(
    depth_m: np.ndarray, units: str, where: str, float_input: bool = True
) -> None:
    """Raise when converted depth cannot be a depth sensor's (see the module docstring).

    Args:
        depth_m: depth already converted to metres (any shape; NaN/inf ignored).
        units: the units it was read with (``"mm"`` or ``"m"``), for the message.
        where: the file and key, for the message.
        float_input: whether the raw numbers were floats (only then is a reading
            beyond :data:`AUTO_METRES_MAX` a units error: integer millimetres reach
            65.5 m by construction and some sensors write far readings).
    """
    finite = depth_m[np.isfinite(depth_m) & (depth_m > 0)]
    if finite.size == 0:
        return
    lo, hi = float(finite.min()), float(finite.max())
    seen = f"after reading it as {units!r} the depth spans {lo:.4g} to {hi:.4g} m"
    if hi < MIN_PLAUSIBLE_MAX_M:
        raise UnitsError(
            f"{where}: {seen}, nearer than any depth sensor measures (all readings < "
            f"{MIN_PLAUSIBLE_MAX_M:g} m); the numbers look like metres: pass units='m' "
            "(rpose run --units m)"
        )
    if float_input and units == "m" and hi >= AUTO_METRES_MAX:
        raise UnitsError(
            f"{where}: {seen}, beyond any indoor depth sensor (>= {AUTO_METRES_MAX:g} m); "
            "the numbers look like millimetres: pass units='mm' (rpose run --units mm)"
        )


def check_joints_range(
    joints_m: np.ndarray,
    valid: np.ndarray | None,
    where: str,
    units: str = "metres",
    max_distance: float = AUTO_METRES_MAX,
    max_extent: float = MAX_PERSON_EXTENT_M,
    min_extent: float = MIN_PERSON_EXTENT_M,
) -> None:
    """Raise :class:`UnitsError` when joints cannot be a person in front of a depth sensor.

    A valid joint farther than ``max_distance`` metres from the camera on any
    axis, or a person whose valid joints span more than ``max_extent`` metres
    along an axis (taller than any person), is a units error: millimetres or
    centimetres read as metres. A person with at least 8 valid joints that
    span less than ``min_extent`` metres on every axis is the opposite error
    (metres read as centimetres).

    Args:
        joints_m: (..., J, 3) joints already converted to metres (camera or world frame).
        valid: (..., J) bool, joints to look at (None: all finite joints).
        where: the file and key, for the message.
        units: the units the file was read in, for the message.
        max_distance, max_extent: the limits, metres.
    """
    j = np.asarray(joints_m, dtype=np.float64)
    if j.ndim < 2 or j.shape[-1] != 3:
        raise DataFormatError(f"{where}: joints have {describe_array(j)}, expected (..., J, 3)")
    ok = np.all(np.isfinite(j), axis=-1)
    if valid is not None:
        ok &= np.asarray(valid, dtype=bool)
    if not ok.any():
        return
    far = np.abs(np.where(ok[..., None], j, 0.0)).max()
    if far > max_distance:
        raise UnitsError(
            f"{where}: a joint lies {far:.6g} m from the camera after reading the coordinates "
            f"as {units}, beyond any depth sensor's range ({max_distance:g} m); the numbers look "
            "like millimetres (or centimetres), expected metres"
        )
    flat = j.reshape(-1, j.shape[-2], 3)
    okf = ok.reshape(-1, j.shape[-2])
    lo = np.where(okf[..., None], flat, np.inf).min(axis=1)
    hi = np.where(okf[..., None], flat, -np.inf).max(axis=1)
    has = okf.sum(axis=1) >= 2
    if has.any():
        extent = (hi - lo)[has].max(axis=1)
        k = int(np.argmax(extent))
        many = okf[has].sum(axis=1) >= 8
        if many.any() and extent[many].min() < min_extent:
            small = float(extent[many].min())
            raise UnitsError(
                f"{where}: a person spans only {small:.4g} m after reading the coordinates as "
                f"{units}, smaller than any person ({min_extent:g} m); the numbers look like "
                "metres where the file should hold its own units"
            )
        if extent[k] > max_extent:
            person = int(np.flatnonzero(has)[k])
            raise UnitsError(
                f"{where}: person {person} spans {extent[k]:.4g} m after reading the "
                f"coordinates as {units}, taller than any person ({max_extent:g} m); the numbers "
                "look like millimetres (or centimetres), expected metres"
            )


# -- safe array files ---------------------------------------------------------------------------
def _npy_header(fh: Any, where: str, available: int) -> tuple[tuple[int, ...], bool, np.dtype]:
    """Read and check a ``.npy`` header from ``fh`` (positioned at the start of the array).

    ``available`` is the number of bytes the array's file (or zip member) holds,
    header included; the data the header claims must fit in it, and in
    :data:`MAX_ARRAY_BYTES`, before anything is allocated.
    """
    try:
        start = fh.tell()
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
        else:
            raise ValueError(f"unsupported .npy version {version}")
        header = fh.tell() - start
    except (ValueError, OSError, EOFError, SyntaxError, TypeError, struct.error) as exc:
        raise DataFormatError(f"{where}: not a readable .npy array (bad header: {exc})") from None
    if dtype.hasobject or dtype.fields is not None:
        raise DataFormatError(
            f"{where}: holds dtype {dtype} (Python objects or records); expected plain numbers"
        )
    count = 1
    for d in shape:
        count *= int(d)
    need = count * dtype.itemsize
    if need > MAX_ARRAY_BYTES:
        raise DataFormatError(
            f"{where}: the header claims a {shape} {dtype} array ({need / 2**30:.3g} GiB), more "
            f"than a reader decodes ({MAX_ARRAY_BYTES / 2**30:.3g} GiB); refused before reading"
        )
    if header + need > available:
        raise DataFormatError(
            f"{where}: the header claims a {shape} {dtype} array of {need} bytes but only "
            f"{max(available - header, 0)} follow; the file is truncated or damaged"
        )
    return tuple(int(d) for d in shape), bool(fortran), dtype


def _read_npy_body(fh: Any, where: str, shape, fortran: bool, dtype: np.dtype) -> np.ndarray:
    count = int(np.prod(shape, dtype=np.int64)) if shape else 1
    data = bytearray(count * dtype.itemsize)
    got = fh.readinto(data) if data else 0
    while got < len(data):
        more = fh.readinto(memoryview(data)[got:])
        if not more:
            break
        got += more
    if got != count * dtype.itemsize:
        raise DataFormatError(
            f"{where}: holds {got} bytes of array data, expected {count * dtype.itemsize} "
            f"for {shape} {dtype}; the file is truncated or damaged"
        )
    arr = np.frombuffer(data, dtype=dtype, count=count)
    order = "F" if fortran else "C"
    return arr.reshape(shape, order=order)


def _depth_shape(shape: tuple[int, ...], dtype: np.dtype, where: str) -> None:
    """Refuse, from its header, an array that cannot be a depth image or a stack of them."""
    lo, hi = SIZE_RANGE
    if len(shape) not in (2, 3) or not all(lo <= s <= hi for s in shape[-2:]):
        raise DataFormatError(
            f"{where}: the header claims a {shape} {dtype} array; expected a depth image (H, W) "
            f"or a stack (T, H, W) with {lo}..{hi} pixels per side (refused before reading)"
        )


def read_npy_array(path: str | Path, shape_check=None) -> np.ndarray:
    """A ``.npy`` file's array, its header checked before anything is allocated.

    Raises:
        DataFormatError: missing, empty, truncated or damaged file, an object or
            record dtype, or a header claiming more than :data:`MAX_ARRAY_BYTES`.
    """
    path = Path(path)
    size = path.stat().st_size if path.is_file() else -1
    if size < 0:
        raise DataFormatError(f"{path}: no such file")
    if size == 0:
        raise DataFormatError(f"{path}: empty file (0 bytes); expected a .npy array")
    where = f"{path}"
    with open(path, "rb") as fh:
        shape, fortran, dtype = _npy_header(fh, where, size)
        if shape_check is not None:
            shape_check(shape, dtype, where)
        return _read_npy_body(fh, where, shape, fortran, dtype)


def read_npz_arrays(
    path: str | Path,
    keys: tuple[str, ...] | None = None,
    what: str = ".npz archive",
    shape_check=None,
) -> dict[str, np.ndarray]:
    """Arrays of an ``.npz`` archive (all, or only ``keys``), every header checked first.

    Each member's header must claim no more bytes than the member holds (and no
    more than :data:`MAX_ARRAY_BYTES`), so a damaged or hostile archive is
    refused before anything large is allocated.

    Args:
        path: the archive.
        keys: the arrays to read (without ``.npy``); missing ones are simply absent
            from the result. None reads all.
        what: what the file should be, for messages (``"shard"``, ``"limb prior"``).
        shape_check: optional ``f(shape, dtype, where)`` that raises for a header
            the caller cannot use, called before the data is read.

    Raises:
        DataFormatError: not a zip archive, a damaged member (CRC, zlib, truncation),
            an object dtype, or an oversized header; the message names the file and key.
    """
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(f"{path}: no such file (expected a {what})")
    if path.stat().st_size == 0:
        raise DataFormatError(f"{path}: empty file (0 bytes); expected a {what}")
    out: dict[str, np.ndarray] = {}
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, struct.error) as exc:
        raise DataFormatError(f"{path}: not a readable {what} (not a zip archive: {exc})") from None
    with zf:
        members = {i.filename[:-4]: i for i in zf.infolist() if i.filename.endswith(".npy")}
        for key, info in members.items():
            if keys is not None and key not in keys:
                continue
            where = f"{path} [{key}]"
            try:
                with zf.open(info) as fh:
                    shape, fortran, dtype = _npy_header(fh, where, int(info.file_size))
                    if shape_check is not None:
                        shape_check(shape, dtype, where)
                    out[key] = _read_npy_body(fh, where, shape, fortran, dtype)
            except DataFormatError:
                raise
            except (
                zipfile.BadZipFile,
                zlib.error,
                EOFError,
                OSError,
                ValueError,
                NotImplementedError,
                RuntimeError,
                struct.error,
            ) as exc:
                raise DataFormatError(
                    f"{where}: cannot be read from the {what} (truncated or damaged: {exc})"
                ) from None
    return out


# -- readers ----------------------------------------------------------------------------
def _load_npy(path: Path) -> np.ndarray:
    return read_npy_array(path, _depth_shape)


def _load_mat(path: Path, key: str) -> np.ndarray:
    if path.stat().st_size == 0:
        raise DataFormatError(f"{path}: empty file (0 bytes); expected a MATLAB .mat file")
    try:
        mat = scipy.io.loadmat(path)
    except MemoryError:
        raise DataFormatError(
            f"{path}: its headers claim an array too large to read; the file is damaged"
        ) from None
    except Exception as exc:  # noqa: BLE001 - scipy's parser raises many types on damaged files
        raise DataFormatError(
            f"{path}: not a readable MATLAB .mat file ({type(exc).__name__}: {exc})"
        ) from None
    if key not in mat:
        keys = sorted(k for k in mat if not k.startswith("__"))
        raise DataFormatError(f"{path}: missing key {key!r}; found keys {keys}")
    arr = mat[key]
    if not isinstance(arr, np.ndarray) or arr.dtype.kind not in "biuf":
        raise DataFormatError(
            f"{path} [{key}]: holds {describe_array(arr)}, expected a numeric depth array"
        )
    return np.asarray(arr)


#: The eight bytes every PNG starts with.
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_header(path: str | Path) -> tuple[int, int, int, int]:
    """``(width, height, bit depth, colour type)`` from a PNG's IHDR chunk, without decoding.

    Raises:
        DataFormatError: not a PNG, or an IHDR chunk that is missing or damaged.
    """
    path = Path(path)
    with open(path, "rb") as fh:
        head = fh.read(33)
    if len(head) < 33 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise DataFormatError(
            f"{path}: not a PNG file (no PNG signature and IHDR chunk in its first 33 bytes)"
        )
    (length,) = struct.unpack(">I", head[8:12])
    width, height, bit_depth, colour = struct.unpack(">IIBB", head[16:26])
    if length != 13 or zlib.crc32(head[12:29]) != struct.unpack(">I", head[29:33])[0]:
        raise DataFormatError(f"{path} [IHDR]: damaged PNG header (bad length or CRC)")
    return int(width), int(height), int(bit_depth), int(colour)


def _load_png(path: Path) -> np.ndarray:
    width, height, bit_depth, colour = png_header(path)
    lo, hi = SIZE_RANGE
    if not (lo <= width <= hi and lo <= height <= hi):
        raise DataFormatError(
            f"{path} [IHDR]: the header claims a {width}x{height} image; expected a depth "
            f"image of {lo}..{hi} pixels per side (refused before decoding)"
        )
    if bit_depth != 16 or colour != 0:
        raise DataFormatError(
            f"{path} [IHDR]: a PNG of bit depth {bit_depth}, colour type {colour}; expected a "
            "single-channel 16-bit (grey, colour type 0) depth image in millimetres"
        )
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DataFormatError(f"{path}: OpenCV could not decode it (a damaged PNG)")
    if img.ndim != 2 or img.dtype != np.uint16 or img.shape != (height, width):
        raise DataFormatError(
            f"{path}: PNG has {describe_array(img)}, expected a single-channel 16-bit "
            f"(uint16) depth image in millimetres of shape {(height, width)}"
        )
    return img


def _load_npz(path: Path, key: str) -> np.ndarray:
    arrays = read_npz_arrays(path, (key,), what=".npz archive", shape_check=_depth_shape)
    if key not in arrays:
        try:
            with zipfile.ZipFile(path) as zf:
                found = sorted(n[:-4] for n in zf.namelist() if n.endswith(".npy"))
        except (zipfile.BadZipFile, OSError):  # pragma: no cover - read above
            found = []
        raise DataFormatError(f"{path}: missing key {key!r}; found keys {found}")
    return arrays[key]


def load_raw_depth(
    path: str | Path, units: str = "auto", key: str = "depth"
) -> tuple[np.ndarray, str]:
    """The raw array of a depth file, before any conversion.

    Args:
        path: ``.npy``, ``.npz`` / ``.mat`` (array under ``key``) or 16-bit ``.png``.
        units: the units asked for (a PNG refuses ``"m"``).
        key: the array's name inside ``.npz`` / ``.mat``.

    Returns:
        (the array, where it was in the file: ``"array"``, ``key`` or ``"image"``).
    """
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        return _load_npy(path), "array"
    if suffix == ".npz":
        return _load_npz(path, key), key
    if suffix == ".mat":
        return _load_mat(path, key), key
    if suffix == ".png":
        if units == "m":
            raise DataFormatError(f"{path}: a 16-bit PNG holds millimetres; got units='m'")
        return _load_png(path), "image"
    raise DataFormatError(
        f"{path}: unknown depth file suffix {suffix!r}; expected one of {DEPTH_SUFFIXES}"
    )


def _frame(
    path: Path, raw: np.ndarray, where_key: str, units: str, camera: Camera | str | None
) -> Frame:
    depth, used, how = depth_to_metres(raw, units, path, where_key)
    given = camera is not None
    cam = resolve_camera(camera, depth.shape, path)
    depth, n_bad = sanitize_depth(depth)
    report = new_report(path, frames_total=1, frames_kept=1, pixels_sanitized=n_bad)
    if n_bad:
        note_skip(report, "depth pixels NaN/inf/negative set to 0", count=n_bad)
        log_report(report, "depth file")
    meta = {
        "source": str(path),
        "dataset": "file",
        "units": used,
        "units_decision": how,
        "camera_source": "given" if given else f"preset {cam.name!r} chosen by image size",
        "report": report,
    }
    return Frame(depth=depth, camera=cam, people=[], meta=meta)


def read_depth_file(
    path: str | Path,
    units: str = "auto",
    camera: Camera | str | None = None,
    key: str = "depth",
) -> Frame:
    """Read one depth image file into a :class:`Frame` (no people).

    Args:
        path: ``.npy`` (uint16 mm or float m), ``.npz`` / ``.mat`` (array under
            ``key``) or ``.png`` (16-bit, mm).
        units: ``"mm"``, ``"m"`` or ``"auto"`` (integer -> mm, float with max
            < 20 -> m, anything else is an error). A PNG is always millimetres.
        camera: a Camera, a preset name, or ``None`` to use the preset with the
            same image size (ITOP 320x240, Panoptic Kinect 512x424).
        key: the variable name inside a ``.npz`` or ``.mat`` file (the Residual
            Pose samples use ``depth``).

    Returns:
        Frame with ``depth`` (H, W) float32 metres (0 = no reading) and
        ``meta`` = {source, units, units_decision, camera_source, report}.

    Raises:
        DataFormatError: unknown suffix, unreadable file, missing key, not 2D,
            ambiguous or implausible units, or a shape that matches no camera.
    """
    path = Path(path)
    raw, where_key = load_raw_depth(path, units, key)
    if raw.ndim != 2:
        raise DataFormatError(
            f"{path} [{where_key}]: has {describe_array(raw)}, expected a 2D (H, W) depth image"
        )
    return _frame(path, raw, where_key, units, camera)


def read_depth_frames(
    path: str | Path,
    units: str = "auto",
    camera: Camera | str | None = None,
    key: str = "depth",
) -> Iterator[Frame]:
    """The frames of a depth file that holds one image (H, W) or a stack (T, H, W).

    Same arguments as :func:`read_depth_file`; each frame's ``meta["index"]`` is
    its position in the stack. Units are decided on the whole stack, so every
    frame is read the same way.
    """
    path = Path(path)
    raw, where_key = load_raw_depth(path, units, key)
    if raw.ndim == 2:
        yield _frame(path, raw, where_key, units, camera)
        return
    if raw.ndim != 3 or raw.shape[0] == 0:
        raise DataFormatError(
            f"{path} [{where_key}]: has {describe_array(raw)}, expected a depth image (H, W) "
            "or a non-empty stack of them (T, H, W)"
        )
    _, used, _ = depth_to_metres(raw, units, path, where_key)
    for t in range(raw.shape[0]):
        f = _frame(path, raw[t], f"{where_key}[{t}]", used, camera)
        f.meta["index"] = t
        yield f
