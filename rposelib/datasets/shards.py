"""Frame shards: compact ``.npz`` files of many frames, and a torch Dataset over them.

Format ``rposelib-shard-v1`` (one ``.npz`` per shard, written with
``numpy.savez_compressed``, read with ``allow_pickle=False``). For N frames of
the same image size (H, W) holding M people in total:

=================  =====================  =====================================================
key                shape, dtype           content
=================  =====================  =====================================================
``format``         () str                 ``"rposelib-shard-v1"``
``depth_encoding`` () str                 ``"uint16_mm_dx_lzma"`` or ``"float32_m"``
``depth_shape``    (3,) int64             (N, H, W)
``depth``          (B,) uint8             ``uint16_mm_dx_lzma``: an LZMA (xz) stream of the
                   or (N, H, W) float32   uint16 millimetre depths, each row replaced by its
                                          differences mod 2**16 (first pixel kept); decoded
                                          exactly as ``cumsum(rows, dtype=uint16)``, then
                                          ``mm.astype(float32) / 1000``; ``float32_m``: metres
``instance``       (N, H, W) uint8        person index + 1 of the mask covering a pixel, 0 = none
``num_people``     (N,) int32             people per frame; frame k's people are the rows
                                          ``sum(num_people[:k])`` onward of the arrays below
``joints3d``       (M, J, 3) float32      metres, camera frame
``joints2d``       (M, J, 2) float32      pixels
``visible``        (M, J) bool
``valid``          (M, J) bool
``person_id``      (M,) int32
``has_mask``       (M,) bool              False where the person had no mask (``mask=None``)
``frames_json``    () str                 JSON ``{"cameras": [N camera dicts], "meta": [N dicts]}``
``shard_json``     () str                 JSON of the shard-level ``meta`` given to the writer
=================  =====================  =====================================================

The writer picks ``uint16_mm_dx_lzma`` when every depth value is exactly a whole
number of millimetres below 65.536 m (the synthetic sensor models quantise to
mm), so the round trip is exact either way. Masks are stored as an instance
map, so the people of a frame must not share mask pixels. A damaged, truncated
or foreign file raises :class:`~rposelib.errors.DataFormatError` naming the
file and the key; every array header is checked before anything is allocated.

A set written by :func:`write_shards` has a manifest, ``<prefix>-manifest.json``
(format ``rposelib-shard-manifest-v1``): the shard size, the writer's ``meta``,
and for every finished shard its file name, frame count and byte size, plus
``"complete": true`` once the last shard is written. The manifest is created
(incomplete) before the first shard and rewritten after each one, so a stopped
writer leaves a set that :func:`list_shards` (hence :func:`load_frames`,
:class:`ShardDataset` and ``rpose inspect``) refuses with a clear message, and
that :func:`shard_progress` describes for a writer that resumes it
(``write_shards(..., resume=True)``). Leftover ``<prefix>-*.npz.tmp`` files of
an interrupted write are removed by the next :func:`write_shards` into the folder.
Folders written before manifests existed are read as before, except that a set
whose shards say ``rpose generate`` was asked for more frames than they hold is
refused as incomplete.
"""

from __future__ import annotations

import hashlib
import json
import lzma
import os
import shutil
import time
import warnings
import zipfile
from collections import OrderedDict, deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rposelib.camera import Camera
from rposelib.config import DATA_DIR
from rposelib.datasets.files import MAX_ARRAY_BYTES, read_npz_arrays
from rposelib.errors import ConfigError, DataFormatError, ShapeError, ValueRangeError
from rposelib.frames import Frame, Person
from rposelib.skeleton import NUM_JOINTS

try:  # torch is a dependency, but keep the reader usable without it
    from torch.utils.data import Dataset as _TorchDataset
except ImportError:  # pragma: no cover
    _TorchDataset = object  # type: ignore[assignment,misc]

__all__ = [
    "FORMAT",
    "TINY_DATASETS",
    "frames_from_spec",
    "write_shards",
    "write_shard",
    "MANIFEST_FORMAT",
    "ShardProgress",
    "shard_progress",
    "manifest_path",
    "read_shard",
    "load_frames",
    "list_shards",
    "ShardDataset",
    "load_tiny",
    "tiny_path",
    "make_tiny",
    "missing_tiny_folder",
    "make_if_tiny_folder",
    "refresh_tiny_recipe",
    "tiny_recipe",
    "frame_fingerprints",
]

FORMAT = "rposelib-shard-v1"
MANIFEST_FORMAT = "rposelib-shard-manifest-v1"
_KEYS = (
    "format",
    "depth_encoding",
    "depth_shape",
    "depth",
    "instance",
    "num_people",
    "joints3d",
    "joints2d",
    "visible",
    "valid",
    "person_id",
    "has_mask",
    "frames_json",
    "shard_json",
)

#: The embedded tiny datasets, under ``data/synth/<name>/``.
TINY_DATASETS: tuple[str, ...] = ("itop_train", "itop_test", "panoptic_train", "panoptic_test")


# -- writing ------------------------------------------------------------------------------------
#: Default LZMA preset of the depth streams (0-9; 1 is fast, 6 is xz's default and about
#: 20% smaller; decoding speed hardly depends on it).
LZMA_PRESET = 1


def _encode_depth(depths: np.ndarray, level: int = LZMA_PRESET) -> tuple[str, np.ndarray]:
    mm = np.rint(depths.astype(np.float64) * 1000.0)
    if mm.max(initial=0.0) < 65536:
        mm16 = mm.astype(np.uint16)
        if np.array_equal(mm16.astype(np.float32) / np.float32(1000.0), depths):
            dx = mm16.copy()
            dx[..., 1:] = mm16[..., 1:] - mm16[..., :-1]  # wraps mod 2**16
            blob = lzma.compress(dx.astype("<u2").tobytes(), preset=level)
            return "uint16_mm_dx_lzma", np.frombuffer(blob, dtype=np.uint8)
    return "float32_m", depths.astype(np.float32)


def _decode_depth(path: Path, encoding: str, blob: np.ndarray, shape: np.ndarray) -> np.ndarray:
    if shape.shape != (3,) or np.any(shape < 0):
        raise DataFormatError(
            f"shard {path}: key 'depth_shape' is {shape.tolist()}, expected (N, H, W)"
        )
    shp = tuple(int(x) for x in shape)
    need = 2 * int(np.prod(shp, dtype=object))
    if need > MAX_ARRAY_BYTES or (shp[0] > 0 and (shp[1] > 16384 or shp[2] > 16384)):
        raise DataFormatError(
            f"shard {path}: key 'depth_shape' claims {shp} ({need / 2**30:.3g} GiB of uint16), "
            "more than a shard holds; refused before decoding"
        )
    if encoding == "uint16_mm_dx_lzma" and blob.dtype == np.uint8 and blob.ndim == 1:
        try:
            raw = lzma.LZMADecompressor().decompress(blob.tobytes(), max_length=need + 1)
        except lzma.LZMAError as exc:
            raise DataFormatError(
                f"shard {path}: key 'depth' is not a valid LZMA stream ({exc})"
            ) from None
        if len(raw) != 2 * int(np.prod(shp)):
            raise DataFormatError(
                f"shard {path}: key 'depth' decodes to {len(raw)} bytes, expected "
                f"{2 * int(np.prod(shp))} for depth_shape {shp} uint16"
            )
        dx = np.frombuffer(raw, dtype="<u2").reshape(shp)
        mm = np.cumsum(dx, axis=-1, dtype=np.uint16)
        return mm.astype(np.float32) / np.float32(1000.0)
    if encoding == "float32_m" and blob.dtype == np.float32 and blob.shape == shp:
        return blob
    raise DataFormatError(
        f"shard {path}: key 'depth' has shape {blob.shape} {blob.dtype} with depth_encoding "
        f"{encoding!r}; expected uint8 bytes with 'uint16_mm_dx_lzma' or float32 {shp} with "
        "'float32_m'"
    )


def write_shard(
    frames: list[Frame],
    path: str | os.PathLike,
    meta: dict | None = None,
    *,
    compression: int = LZMA_PRESET,
) -> Path:
    """Write frames to one shard file (atomically: a temporary file, then a rename).

    Args:
        frames: at least one frame, all of the same image size.
        path: the ``.npz`` file to write.
        meta: JSON-serialisable shard-level provenance (command, seed, ...).
        compression: LZMA preset 0-9 of the depth stream.

    Returns:
        The path written.

    Raises:
        ShapeError: frames of different sizes, or people whose masks overlap.
        ValueRangeError: no frames, or more than 254 people in a frame.
    """
    path = Path(path)
    if not frames:
        raise ValueRangeError(f"write_shard({path}): no frames to write")
    shape = frames[0].depth.shape
    for k, f in enumerate(frames):
        if f.depth.shape != shape:
            raise ShapeError(
                f"write_shard({path}): frame {k} has depth shape {f.depth.shape}, expected {shape} "
                "like frame 0 (a shard holds frames of one size)"
            )
        if f.num_people > 254:
            raise ValueRangeError(
                f"write_shard({path}): frame {k} has {f.num_people} people (max 254)"
            )
    depths = np.stack([f.depth for f in frames])
    if not (isinstance(compression, (int, np.integer)) and 0 <= compression <= 9):
        raise ValueRangeError(f"compression must be an LZMA preset 0-9, got {compression!r}")
    encoding, depth_arr = _encode_depth(depths, int(compression))
    instance = np.zeros(depths.shape, dtype=np.uint8)
    for k, f in enumerate(frames):
        instance[k], overlap = _instance_map(f)
        if overlap:
            raise ShapeError(
                f"write_shard({path}): frame {k} has people whose masks overlap; "
                "shards store masks as an instance map"
            )
    people = [p for f in frames for p in f.people]

    def stack(attr: str, tail: tuple[int, ...], dtype) -> np.ndarray:
        if not people:
            return np.zeros((0, *tail), dtype=dtype)
        return np.stack([np.asarray(getattr(p, attr)) for p in people]).astype(dtype)

    arrays: dict[str, Any] = {
        "format": np.array(FORMAT),
        "depth_encoding": np.array(encoding),
        "depth_shape": np.asarray(depths.shape, dtype=np.int64),
        "depth": depth_arr,
        "instance": instance,
        "num_people": np.asarray([f.num_people for f in frames], dtype=np.int32),
        "joints3d": stack("joints3d", (NUM_JOINTS, 3), np.float32),
        "joints2d": stack("joints2d", (NUM_JOINTS, 2), np.float32),
        "visible": stack("visible", (NUM_JOINTS,), bool),
        "valid": stack("valid", (NUM_JOINTS,), bool),
        "person_id": np.asarray([p.person_id for p in people], dtype=np.int32),
        "has_mask": np.asarray([p.mask is not None for p in people], dtype=bool),
        "frames_json": np.array(
            json.dumps(
                {"cameras": [f.camera.to_dict() for f in frames], "meta": [f.meta for f in frames]},
                default=_json_default,
            )
        ),
        "shard_json": np.array(json.dumps(meta or {}, default=_json_default)),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    try:
        _write_npz_compressed(tmp, arrays)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _instance_map(frame: Frame) -> tuple[np.ndarray, bool]:
    """(H, W) uint8 person index + 1 of the mask covering each pixel (0 = none), and whether
    the people's masks overlap (a later person's index then wins)."""
    inst = np.zeros(frame.depth.shape, dtype=np.uint8)
    cover = np.zeros(frame.depth.shape, dtype=np.int16)
    for i, p in enumerate(frame.people):
        if p.mask is not None:
            cover += p.mask
            inst[p.mask] = i + 1
    return inst, bool(cover.max(initial=0) > 1)


def _write_npz_compressed(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Like :func:`numpy.savez_compressed`, but byte-for-byte reproducible: the zip
    members carry a fixed time stamp instead of the time they were written, so the
    same frames always give the same file (``rpose generate --workers N`` included)."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, arr in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            with zf.open(info, "w") as fh:
                np.lib.format.write_array(fh, np.asanyarray(arr), allow_pickle=False)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"meta value of type {type(o).__name__} is not JSON serialisable")


def manifest_path(out_dir: str | os.PathLike, prefix: str = "shard") -> Path:
    """``out_dir/<prefix>-manifest.json``, the manifest of a shard set."""
    return Path(out_dir) / f"{prefix}-manifest.json"


@dataclass
class ShardProgress:
    """How far a shard set in a folder got (see :func:`shard_progress`).

    Attributes:
        manifest: the manifest file (it may not exist).
        exists: whether there is a manifest.
        complete: whether the manifest marks the set complete.
        shards: the finished shard files, in order.
        frames_done: frames in those shards: a resuming writer starts at this frame.
        shard_size: frames per shard of the set (None without a manifest).
        meta: the writer's meta (None without a manifest).
    """

    manifest: Path
    exists: bool = False
    complete: bool = False
    shards: list[Path] = field(default_factory=list)
    frames_done: int = 0
    shard_size: int | None = None
    meta: dict | None = None


def _read_manifest(path: Path) -> dict:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise DataFormatError(f"shard manifest {path} is not readable JSON ({exc})") from None
    ok = (
        isinstance(doc, dict)
        and doc.get("format") == MANIFEST_FORMAT
        and isinstance(doc.get("complete"), bool)
        and isinstance(doc.get("shards"), list)
        and all(
            isinstance(e, dict)
            and isinstance(e.get("name"), str)
            and "/" not in e["name"]
            and isinstance(e.get("frames"), int)
            and isinstance(e.get("bytes"), int)
            for e in doc["shards"]
        )
    )
    if not ok:
        raise DataFormatError(
            f"shard manifest {path} is not a {MANIFEST_FORMAT} file (expected format, complete, "
            "and shards: [{name, frames, bytes}])"
        )
    return doc


def _write_manifest(path: Path, doc: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(json.dumps(doc, indent=1, sort_keys=True), encoding="utf-8")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def shard_progress(out_dir: str | os.PathLike, prefix: str = "shard") -> ShardProgress:
    """What a shard set in ``out_dir`` holds, for a writer that resumes it.

    Only shards listed in the manifest count (a shard file renamed into place
    just before the writer stopped, but not yet listed, is redone).

    Raises:
        DataFormatError: an unreadable manifest, or a listed shard that is missing
            or whose size changed.
    """
    mpath = manifest_path(out_dir, prefix)
    if not mpath.is_file():
        return ShardProgress(mpath)
    doc = _read_manifest(mpath)
    shards = []
    for e in doc["shards"]:
        p = mpath.parent / e["name"]
        size = p.stat().st_size if p.is_file() else -1
        if size != e["bytes"]:
            found = "missing" if size < 0 else f"{size} bytes"
            raise DataFormatError(
                f"shard {p} is listed in {mpath} with {e['bytes']} bytes but is {found}; "
                "the set was changed after it was written (rewrite it with --overwrite)"
            )
        shards.append(p)
    return ShardProgress(
        mpath,
        exists=True,
        complete=bool(doc["complete"]),
        shards=shards,
        frames_done=int(sum(e["frames"] for e in doc["shards"])),
        shard_size=doc.get("shard_size"),
        meta=doc.get("meta"),
    )


def _plain_meta(meta: dict | None) -> dict:
    return json.loads(json.dumps(meta or {}, default=_json_default))


def write_shards(
    frames: Iterable[Frame],
    out_dir: str | os.PathLike,
    shard_size: int = 100,
    meta: dict | None = None,
    *,
    prefix: str = "shard",
    overwrite: bool = False,
    compression: int = LZMA_PRESET,
    resume: bool = False,
    pool: Any = None,
) -> list[Path]:
    """Write frames (any iterable, consumed lazily) to ``out_dir/<prefix>-00000.npz``, ...

    A manifest (``<prefix>-manifest.json``) is written before the first shard,
    updated after each and marked complete after the last (see the module
    docstring); leftover ``<prefix>-*.npz.tmp`` files are removed first.

    Args:
        frames: the frames, e.g. :func:`rposelib.synth.iter_frames`. With
            ``resume``, only the frames from ``shard_progress(out_dir).frames_done`` on.
        out_dir: the folder (created if missing).
        shard_size: frames per shard, >= 1.
        meta: JSON-serialisable provenance stored in every shard.
        prefix: file name prefix.
        overwrite: remove existing ``<prefix>-*.npz`` files (and the manifest) in
            ``out_dir`` first; otherwise their presence is an error.
        compression: LZMA preset 0-9 of the depth streams.
        resume: continue an incomplete set written with the same ``shard_size``
            and ``meta``: its finished shards are kept, shards it did not list are
            removed, and ``frames`` continue it. A complete set is returned as is
            (``frames`` is not consumed); no set at all starts a new one.
        pool: a :class:`multiprocessing.pool.Pool` that encodes the shards
            (:func:`write_shard`, the LZMA compression most of a shard's cost) while
            this process gathers the next ones; the files are the same bytes, the
            manifest still lists them in order and only once each is complete, and
            at most two shards wait to be encoded at a time.

    Returns:
        The shard paths of the whole set, in order.

    Raises:
        ValueRangeError: bad ``shard_size``, no frames, shards already there
            (without ``overwrite`` or ``resume``), or a set to resume that was
            written with another ``shard_size`` or ``meta``.
    """
    if (
        isinstance(shard_size, bool)
        or not isinstance(shard_size, (int, np.integer))
        or shard_size < 1
    ):
        raise ValueRangeError(f"shard_size must be an integer >= 1, got {shard_size!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for leftover in out.glob(f"{prefix}-*.npz.tmp"):
        leftover.unlink()
    mpath = manifest_path(out, prefix)
    plain = _plain_meta(meta)
    old = sorted(out.glob(f"{prefix}-*.npz"))
    paths: list[Path] = []
    entries: list[dict] = []
    progress = shard_progress(out, prefix) if resume and not overwrite else None
    if progress is not None and progress.exists:
        if progress.shard_size != int(shard_size) or progress.meta != plain:
            raise ValueRangeError(
                f"cannot resume the shard set in {out}: it was written with shard_size "
                f"{progress.shard_size} and meta {progress.meta}, not {int(shard_size)} and "
                f"{plain}; rewrite it with overwrite=True (rpose generate --overwrite)"
            )
        if progress.complete:
            return progress.shards
        doc = _read_manifest(mpath)
        entries = list(doc["shards"])
        paths = list(progress.shards)
        for p in old:
            if p not in paths:
                p.unlink()
    elif old or mpath.exists():
        if not overwrite and not resume:
            what = f"{len(old)} shard(s) ({old[0].name}, ...)" if old else f"a manifest {mpath}"
            raise ValueRangeError(
                f"{out} already holds {what}; pass overwrite=True (rpose generate --overwrite) "
                "or choose another folder"
            )
        if resume and not overwrite:
            raise ValueRangeError(
                f"cannot resume the shard set in {out}: it has shards but no manifest (written "
                "by an older rposelib); rewrite it with overwrite=True"
            )
        for p in old:
            p.unlink()
        if mpath.exists():
            mpath.unlink()
    doc = {
        "format": MANIFEST_FORMAT,
        "complete": False,
        "prefix": prefix,
        "shard_size": int(shard_size),
        "meta": plain,
        "shards": entries,
    }
    _write_manifest(mpath, doc)

    pending: deque[tuple[int, Any]] = deque()  # (frames, job) of shards the pool encodes

    def listed(path: Path, n: int) -> None:
        paths.append(path)
        entries.append({"name": path.name, "frames": n, "bytes": path.stat().st_size})
        _write_manifest(mpath, doc)

    def settle(wait: int) -> None:
        """List the encoded shards in order; block until at most ``wait`` are pending."""
        while pending and (len(pending) > wait or pending[0][1].ready()):
            n, job = pending.popleft()
            listed(job.get(), n)  # a worker's error is raised here

    def flush(buf: list[Frame]) -> None:
        name = out / f"{prefix}-{len(paths) + len(pending):05d}.npz"
        if pool is None:
            listed(write_shard(buf, name, meta, compression=compression), len(buf))
            return
        job = pool.apply_async(write_shard, (buf, name, meta), {"compression": compression})
        pending.append((len(buf), job))
        settle(wait=2)

    buf: list[Frame] = []
    for f in frames:
        buf.append(f)
        if len(buf) == shard_size:
            flush(buf)
            buf = []
    if buf:
        flush(buf)
    settle(wait=0)
    if not paths:
        mpath.unlink()
        raise ValueRangeError(f"write_shards({out}): no frames to write")
    doc["complete"] = True
    doc["frames"] = int(sum(e["frames"] for e in entries))
    _write_manifest(mpath, doc)
    return paths


# -- reading ------------------------------------------------------------------------------------
class _Shard:
    """Raw arrays of one shard, validated."""

    def __init__(self, path: Path):
        self.path = path
        if not path.is_file():
            raise DataFormatError(f"shard {path} does not exist")
        try:
            a = read_npz_arrays(path, _KEYS, what=f"{FORMAT} shard")
        except DataFormatError as exc:
            raise DataFormatError(f"shard {exc}") from None
        missing = [k for k in _KEYS if k not in a]
        if missing:
            raise DataFormatError(
                f"shard {path} lacks key(s) {missing}; expected a {FORMAT} file with keys {_KEYS}"
            )
        for key in ("format", "depth_encoding", "frames_json", "shard_json"):
            if a[key].shape != () or a[key].dtype.kind != "U":
                raise DataFormatError(
                    f"shard {path}: key {key!r} has shape {a[key].shape} {a[key].dtype}, "
                    "expected a () str"
                )
        if a["depth_shape"].dtype.kind not in "iu":
            raise DataFormatError(
                f"shard {path}: key 'depth_shape' has dtype {a['depth_shape'].dtype}, "
                "expected int64 (N, H, W)"
            )
        fmt = str(a["format"])
        if fmt != FORMAT:
            raise DataFormatError(f"shard {path}: key 'format' is {fmt!r}, expected {FORMAT!r}")
        depth = _decode_depth(path, str(a["depth_encoding"]), a["depth"], a["depth_shape"])
        if depth.ndim != 3:
            raise DataFormatError(
                f"shard {path}: key 'depth' has shape {depth.shape}, expected (N, H, W)"
            )
        n = depth.shape[0]
        self._expect(a, "instance", depth.shape, np.uint8)
        self._expect(a, "num_people", (n,), np.int32)
        m = int(a["num_people"].sum())
        if np.any(a["num_people"] < 0):
            raise DataFormatError(f"shard {path}: key 'num_people' has negative counts")
        self._expect(a, "joints3d", (m, NUM_JOINTS, 3), np.float32)
        self._expect(a, "joints2d", (m, NUM_JOINTS, 2), np.float32)
        self._expect(a, "visible", (m, NUM_JOINTS), np.bool_)
        self._expect(a, "valid", (m, NUM_JOINTS), np.bool_)
        self._expect(a, "person_id", (m,), np.int32)
        self._expect(a, "has_mask", (m,), np.bool_)
        try:
            fj = json.loads(str(a["frames_json"]))
            cams = fj["cameras"]
            metas = fj["meta"]
            self.shard_meta = json.loads(str(a["shard_json"]))
            if not (isinstance(cams, list) and isinstance(metas, list)):
                raise TypeError("'cameras' and 'meta' must be lists")
            if not all(isinstance(m, dict) for m in metas):
                raise TypeError("every 'meta' entry must be an object")
        except (ValueError, KeyError, TypeError, RecursionError) as exc:
            raise DataFormatError(
                f"shard {path}: key 'frames_json' is not valid JSON ({exc})"
            ) from None
        if len(cams) != n or len(metas) != n:
            raise DataFormatError(
                f"shard {path}: key 'frames_json' describes {len(cams)} cameras / {len(metas)} "
                f"meta dicts, expected {n} (one per frame)"
            )
        try:
            cache: dict[str, Camera] = {}
            self.cameras = []
            for c in cams:
                if not isinstance(c, dict):
                    raise TypeError(f"camera entry is a {type(c).__name__}, expected an object")
                key = json.dumps(c, sort_keys=True)
                if key not in cache:
                    cache[key] = Camera.from_dict(c)
                self.cameras.append(cache[key])
        except (ValueError, TypeError) as exc:
            raise DataFormatError(
                f"shard {path}: key 'frames_json' has a bad camera ({exc})"
            ) from None
        self.metas = metas
        self.depth = depth
        self.a = a
        self.offsets = np.concatenate([[0], np.cumsum(a["num_people"])]).astype(np.int64)

    def _expect(self, a: dict, key: str, shape: tuple, dtype) -> None:
        arr = a[key]
        if arr.shape != tuple(shape) or arr.dtype != dtype:
            raise DataFormatError(
                f"shard {self.path}: key {key!r} has shape {arr.shape} {arr.dtype}, "
                f"expected {tuple(shape)} {np.dtype(dtype)}"
            )

    def __len__(self) -> int:
        return int(self.depth.shape[0])

    def frame(self, k: int) -> Frame:
        a = self.a
        lo, hi = self.offsets[k], self.offsets[k + 1]
        inst = a["instance"][k]
        people = [
            Person(
                joints3d=a["joints3d"][i].copy(),
                joints2d=a["joints2d"][i].copy(),
                visible=a["visible"][i].copy(),
                mask=(inst == (i - lo + 1)) if a["has_mask"][i] else None,
                valid=a["valid"][i].copy(),
                person_id=int(a["person_id"][i]),
            )
            for i in range(lo, hi)
        ]
        try:
            return Frame(
                depth=self.depth[k].copy(),
                camera=self.cameras[k],
                people=people,
                meta=dict(self.metas[k]),
            )
        except (ShapeError, ValueRangeError) as exc:
            raise DataFormatError(f"shard {self.path}: frame {k} is inconsistent ({exc})") from None


def read_shard(path: str | os.PathLike) -> list[Frame]:
    """All frames of one shard file."""
    s = _Shard(Path(path))
    return [s.frame(k) for k in range(len(s))]


def list_shards(path: str | os.PathLike) -> list[Path]:
    """The shard files at ``path``: the file itself, or the shards of a folder.

    A folder with a manifest (written by :func:`write_shards`) gives the shards
    it lists, after checking that the set is complete, that every listed file
    has the size recorded, and that no other ``.npz`` file lies beside them. A
    folder without one (written before manifests) gives its sorted ``*.npz`` files.

    Raises:
        DataFormatError: no such path, no shards, an incomplete set (a writer
            that stopped, e.g. an interrupted ``rpose generate``), a shard missing
            or changed since it was written, or stray ``.npz`` files.
    """
    p = Path(path)
    if p.is_dir():
        files = sorted(p.glob("*.npz"))
        manifests = sorted(p.glob("*-manifest.json"))
        if not manifests:
            if not files:
                raise DataFormatError(f"folder {p} holds no .npz shard files")
            return files
        listed: list[Path] = []
        for m in manifests:
            prog = shard_progress(p, m.name[: -len("-manifest.json")])
            if not prog.complete:
                raise DataFormatError(
                    f"shard set {p} is incomplete: {m.name} lists {len(prog.shards)} finished "
                    f"shard(s), {prog.frames_done} frames, and is not marked complete (the writer "
                    "stopped, e.g. an interrupted rpose generate); resume it (write_shards(..., "
                    "resume=True)) or rewrite it (rpose generate --overwrite)"
                )
            listed.extend(prog.shards)
        stray = sorted(set(files) - set(listed))
        if stray:
            raise DataFormatError(
                f"shard set {p}: {len(stray)} .npz file(s) not listed in its manifest "
                f"({stray[0].name}, ...); expected only the shards {manifests[0].name} lists "
                "(remove them, or rewrite the set with --overwrite)"
            )
        if not listed:
            raise DataFormatError(f"folder {p} holds no .npz shard files")
        return listed
    if p.is_file():
        return [p]
    raise DataFormatError(f"shard path {p} does not exist")


def _check_generated_count(path: Path, metas: list[dict], total: int) -> None:
    """A folder without a manifest: refuse it when ``rpose generate`` meant more frames."""
    if not metas or not Path(path).is_dir() or any(Path(path).glob("*-manifest.json")):
        return
    m = metas[0]
    if not (isinstance(m, dict) and str(m.get("command", "")).startswith("rpose generate")):
        return
    want = m.get("frames")
    if isinstance(want, int) and not isinstance(want, bool) and want != total:
        raise DataFormatError(
            f"shard set {path} is incomplete: it holds {total} frames but its shards say "
            f"{m['command']!r} was asked for {want} (the writer stopped); rewrite it with "
            "rpose generate --overwrite"
        )


def load_frames(path: str | os.PathLike) -> list[Frame]:
    """All frames of a shard file or of a folder of shards, in order (see :func:`list_shards`)."""
    frames: list[Frame] = []
    metas = []
    for f in list_shards(path):
        s = _Shard(f)
        metas.append(s.shard_meta)
        frames.extend(s.frame(k) for k in range(len(s)))
    _check_generated_count(Path(path), metas, len(frames))
    return frames


def _peek(path: Path) -> tuple[int, dict]:
    """Frame count and shard meta of a shard, reading only two small arrays."""
    try:
        a = read_npz_arrays(path, ("num_people", "shard_json"), what=f"{FORMAT} shard")
    except DataFormatError as exc:
        raise DataFormatError(f"shard {exc}") from None
    if "num_people" not in a:
        raise DataFormatError(f"shard {path} lacks key 'num_people'; expected a {FORMAT} file")
    if a["num_people"].ndim != 1:
        raise DataFormatError(
            f"shard {path}: key 'num_people' has shape {a['num_people'].shape}, expected (N,)"
        )
    try:
        meta = json.loads(str(a["shard_json"])) if "shard_json" in a else {}
    except (ValueError, RecursionError):
        meta = {}
    return int(a["num_people"].shape[0]), meta


class ShardDataset(_TorchDataset):
    """A ``torch.utils.data.Dataset`` of :class:`~rposelib.frames.Frame` over shards.

    Shards are decoded lazily, on first access to one of their frames, and the
    ``cache_size`` most recently used ones are kept decoded. Items are Frames,
    so a DataLoader needs a ``collate_fn`` (e.g. ``lambda b: b``).

    Args:
        path: a shard file or a folder of shards.
        cache_size: decoded shards kept in memory, >= 1.
    """

    def __init__(self, path: str | os.PathLike, cache_size: int = 4):
        self.files = list_shards(path)
        peeks = [_peek(f) for f in self.files]
        counts = [c for c, _ in peeks]
        _check_generated_count(Path(path), [m for _, m in peeks], int(sum(counts)))
        self._starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self._cache: OrderedDict[int, _Shard] = OrderedDict()
        self.cache_size = max(1, int(cache_size))

    def __len__(self) -> int:
        return int(self._starts[-1])

    def _shard(self, s: int) -> _Shard:
        if s in self._cache:
            self._cache.move_to_end(s)
            return self._cache[s]
        shard = _Shard(self.files[s])
        expected = int(self._starts[s + 1] - self._starts[s])
        if len(shard) != expected:
            raise DataFormatError(
                f"shard {self.files[s]} changed: {len(shard)} frames, expected {expected}"
            )
        self._cache[s] = shard
        while len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return shard

    def __getitem__(self, index: int) -> Frame:
        n = len(self)
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
            raise TypeError(f"ShardDataset index must be an integer, got {type(index).__name__}")
        i = int(index) + n if index < 0 else int(index)
        if not 0 <= i < n:
            raise IndexError(f"frame index {index} out of range for {n} frames")
        s = int(np.searchsorted(self._starts, i, side="right") - 1)
        return self._shard(s).frame(i - int(self._starts[s]))

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self[i]


#: The recipe of the tiny datasets (``data/synth/tiny.json``): for each set its preset, frame
#: count, seed and shard size, and one fingerprint per frame (:func:`frame_fingerprints`).
TINY_RECIPE_FORMAT = "rposelib-tiny-recipe-v1"


def tiny_recipe_path() -> Path:
    """``data/synth/tiny.json``, the committed recipe the tiny sets are made from."""
    return DATA_DIR / "synth" / "tiny.json"


def _json_sha(doc: Any) -> str:
    text = json.dumps(doc, sort_keys=True, default=_json_default, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def frame_fingerprints(frame: Frame) -> tuple[str, str]:
    """Two short sha256 digests of a frame: ``(labels, depth)``.

    ``labels`` covers every person's joints (float32 bytes), visibility, validity and id,
    the camera and the frame's meta; ``depth`` covers the depth in whole millimetres
    (uint16) and the instance map, as a shard stores them. 16 hex digits each.
    """
    h = hashlib.sha256()
    for p in frame.people:
        h.update(np.ascontiguousarray(p.joints3d, dtype="<f4").tobytes())
        h.update(np.ascontiguousarray(p.joints2d, dtype="<f4").tobytes())
        h.update(np.ascontiguousarray(p.visible, dtype=bool).tobytes())
        valid = p.valid if p.valid is not None else np.ones(len(p.visible), bool)
        h.update(np.ascontiguousarray(valid, dtype=bool).tobytes())
        h.update(int(p.person_id).to_bytes(8, "little", signed=True))
    h.update(_json_sha([frame.camera.to_dict(), frame.meta]).encode())
    d = hashlib.sha256()
    d.update(np.rint(np.asarray(frame.depth, np.float64) * 1000.0).astype("<u2").tobytes())
    d.update(_instance_map(frame)[0].tobytes())
    return h.hexdigest()[:16], d.hexdigest()[:16]


def tiny_recipe(name: str) -> dict:
    """The recipe of one tiny set (``preset``, ``frames``, ``seed``, ``shard_size``,
    ``labels`` and ``depth``: one fingerprint per frame), read from ``data/synth/tiny.json``.

    Raises:
        ValueRangeError: ``name`` is not a tiny set.
        DataFormatError: the recipe file is missing, not JSON or lacks a key (named).
    """
    if name not in TINY_DATASETS:
        raise ValueRangeError(f"unknown tiny dataset {name!r}; expected one of {TINY_DATASETS}")
    path = tiny_recipe_path()
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise DataFormatError(f"tiny-set recipe {path} is not readable JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != TINY_RECIPE_FORMAT:
        raise DataFormatError(f"{path}: key 'format' is not {TINY_RECIPE_FORMAT!r}")
    entry = doc.get("sets", {}).get(name) if isinstance(doc.get("sets"), dict) else None
    if not isinstance(entry, dict):
        raise DataFormatError(f"{path}: no entry sets.{name}")
    for key, kind in (("preset", str), ("frames", int), ("seed", int), ("shard_size", int)):
        if not isinstance(entry.get(key), kind):
            raise DataFormatError(f"{path}: sets.{name}.{key} is missing or not {kind.__name__}")
    for key in ("labels", "depth"):
        fp = entry.get(key)
        if not (isinstance(fp, list) and len(fp) == entry["frames"]):
            raise DataFormatError(
                f"{path}: sets.{name}.{key} must list {entry['frames']} fingerprints"
            )
    return entry


def _age_s(path: Path) -> float:
    try:
        return time.time() - path.stat().st_mtime
    except OSError:
        return 0.0


def _tiny_is_current(folder: Path, recipe: dict) -> bool:
    try:
        prog = shard_progress(folder)
    except DataFormatError:  # a damaged set (a shard missing or changed) is made again
        return False
    return bool(
        prog.exists and prog.complete and (prog.meta or {}).get("recipe") == _json_sha(recipe)
    )


def make_tiny(name: str, out: str | os.PathLike | None = None) -> Path:
    """Generate the tiny set ``name`` from its recipe into ``out`` (default ``data/synth/<name>``).

    The frames come from :func:`rposelib.synth.generate.iter_frames` with the recipe's preset,
    count and seed, so they are the frames of ``rpose generate --preset P --frames N --seed S``.
    Each frame's fingerprints are compared with the recipe's:

    - a different **label** fingerprint (joints, visibility, camera, meta) means the
      generator of that preset changed: :class:`DataFormatError`, naming the set and frame;
    - a different **depth** fingerprint alone is reported with a warning: the depth of a few
      pixels can differ by 1 mm on another CPU or rasterizer (numba vs Embree).

    The set is written to a temporary folder beside ``out`` and renamed into place, so a
    stopped run leaves nothing half-written under the set's name.

    Args:
        name: one of :data:`TINY_DATASETS`.
        out: target folder; replaced if it holds an older shard set; anything else there
            is refused.

    Raises:
        DataFormatError: the labels differ from the recipe's (see above), or a bad recipe.
    """
    # imported here: only making a missing tiny set needs the generator, not reading shards
    from rposelib.synth.generate import iter_frames

    recipe = tiny_recipe(name)
    folder = Path(out) if out is not None else DATA_DIR / "synth" / name
    if folder.exists() and not (
        folder.is_dir()
        and all(p.name.startswith("shard-") and p.is_file() for p in folder.iterdir())
    ):
        raise DataFormatError(
            f"{folder} exists and holds more than a shard set (files other than shard-*); "
            "move it away before making the tiny set there"
        )
    folder.parent.mkdir(parents=True, exist_ok=True)
    leftovers = [*folder.parent.glob(f".{folder.name}.making-*")]
    leftovers += folder.parent.glob(f".{folder.name}.stale-*")
    for old in leftovers:
        # another process's temporary folder: ours, or left by a run that was killed
        if old.is_dir() and (old.name.endswith(f"-{os.getpid()}") or _age_s(old) > 3600):
            shutil.rmtree(old, ignore_errors=True)
    tmp = folder.parent / f".{folder.name}.making-{os.getpid()}"
    depth_off: list[int] = []

    def checked() -> Iterator[Frame]:
        frames = iter_frames(recipe["preset"], recipe["frames"], recipe["seed"])
        for i, frame in enumerate(frames):
            labels, depth = frame_fingerprints(frame)
            if labels != recipe["labels"][i]:
                raise DataFormatError(
                    f"tiny set {name}: frame {i} of preset {recipe['preset']!r}, seed "
                    f"{recipe['seed']} has labels {labels}, but {tiny_recipe_path()} records "
                    f"{recipe['labels'][i]}: the generator's output changed. If that is meant, "
                    "refresh the recipe with `rpose generate --tiny --refresh` and say so in "
                    "data/README.md"
                )
            if depth != recipe["depth"][i]:
                depth_off.append(i)
            yield frame

    meta = {
        "command": f"rpose generate --tiny {name}",
        "preset": recipe["preset"],
        "frames": recipe["frames"],
        "seed": recipe["seed"],
        "recipe": _json_sha(recipe),
    }
    try:
        write_shards(checked(), tmp, recipe["shard_size"], meta)
        if not _tiny_is_current(folder, recipe):  # else another process made it meanwhile
            if folder.exists():
                # moved aside first, so the folder's name never holds a half-deleted set
                stale = folder.parent / f".{folder.name}.stale-{os.getpid()}"
                os.replace(folder, stale)
                shutil.rmtree(stale, ignore_errors=True)
            try:
                os.replace(tmp, folder)
            except OSError:
                if not _tiny_is_current(folder, recipe):  # another process was quicker
                    raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    if depth_off:
        warnings.warn(
            f"tiny set {name}: the depth of {len(depth_off)} of {recipe['frames']} frames "
            f"(first: {depth_off[:5]}) differs bit-wise from {tiny_recipe_path()}; their labels "
            "are identical. Expected on another CPU or without numba (a few pixels 1 mm apart)",
            stacklevel=2,
        )
    return folder


def refresh_tiny_recipe(names: Iterable[str] = TINY_DATASETS) -> Path:
    """Record the fingerprints the current generator gives the tiny sets ``names``.

    For a deliberate change to the ``itop`` or ``panoptic`` generator: each set's frames are
    generated once (preset, count, seed and shard size stay as recorded) and their
    fingerprints replace the recipe's in ``data/synth/tiny.json``; the sets are then
    remade from the new recipe. Returns the recipe's path.
    """
    # imported here: only making a tiny set needs the generator, not reading shards
    from rposelib.synth.generate import iter_frames

    path = tiny_recipe_path()
    names = list(names)
    entries = {name: tiny_recipe(name) for name in names}  # every entry checked first
    doc = json.loads(path.read_text(encoding="utf-8"))
    for name, entry in entries.items():
        prints = [
            frame_fingerprints(f)
            for f in iter_frames(entry["preset"], entry["frames"], entry["seed"])
        ]
        entry["labels"] = [a for a, _ in prints]
        entry["depth"] = [b for _, b in prints]
        doc["sets"][name] = entry
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    os.replace(tmp, path)  # written once, whole
    for name in names:
        make_tiny(name)
    return path


def tiny_path(name: str, make: bool = True) -> Path:
    """Folder of an embedded tiny dataset (``data/synth/<name>``).

    The tiny sets are not committed: their recipe is (``data/synth/tiny.json``). With
    ``make`` (the default) a missing set, or one made from another recipe, is generated
    first (:func:`make_tiny`; a few seconds per set).
    """
    if name not in TINY_DATASETS:
        raise ValueRangeError(f"unknown tiny dataset {name!r}; expected one of {TINY_DATASETS}")
    folder = DATA_DIR / "synth" / name
    if make and not _tiny_is_current(folder, tiny_recipe(name)):
        make_tiny(name, folder)
    return folder


def missing_tiny_folder(path: str | os.PathLike) -> str | None:
    """The tiny set whose folder ``path`` is (``data/synth/<name>``) while it is not made yet,
    else None (see :func:`make_if_tiny_folder`)."""
    p = Path(path).expanduser()
    if p.exists():
        return None
    for name in TINY_DATASETS:
        if p.resolve() == (DATA_DIR / "synth" / name).resolve():
            return name
    return None


def make_if_tiny_folder(path: str | os.PathLike) -> None:
    """Make the tiny set whose not yet made folder ``path`` is, so that readers given the path
    find it (``rpose inspect data/synth/itop_test`` in a fresh clone); else nothing."""
    name = missing_tiny_folder(path)
    if name is not None:
        tiny_path(name)


def load_tiny(name: str) -> list[Frame]:
    """Frames of an embedded tiny dataset: ``itop_train``, ``itop_test``, ``panoptic_train``
    or ``panoptic_test`` (generated from ``data/synth/tiny.json`` on first use; see
    ``data/README.md``)."""
    return load_frames(tiny_path(name))


#: Filters a frame spec may end with, after ``#`` (see :func:`frames_from_spec`).
SPEC_FILTERS = ("subjects", "frames")


def _spec_filters(spec: str) -> tuple[str, dict[str, str]]:
    base, sep, rest = str(spec).partition("#")
    if not sep:
        return base, {}
    out: dict[str, str] = {}
    for item in rest.split("&"):
        key, eq, value = item.partition("=")
        if not eq or key not in SPEC_FILTERS or not value:
            raise ConfigError(
                f"{spec!r}: bad filter {item!r}; expected #subjects=1,2 and/or #frames=N "
                f"(joined with &), keys {list(SPEC_FILTERS)}"
            )
        out[key] = value
    return base, out


def _ints(spec: str, key: str, text: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ConfigError(f"{spec!r}: {key}= takes integers, got {text!r}") from None


def frames_from_spec(spec: str | Path) -> list[Frame]:
    """Frames of a shard folder, of an embedded tiny set named in :data:`TINY_DATASETS`, of
    a UTD-MHAD folder or ``aA_sS_tT_{depth,skeleton}.mat`` file, or of a mapped UTD-MHAD
    ``.npz`` (the layout of ``utd_mhad_s1-4.npz``, :func:`rposelib.datasets.utd.load_mapped_npz`);
    every frame, in memory (~0.3 MB each; use :class:`rposelib.datasets.utd.UTDDataset` to
    stream).

    Filters after ``#``, joined with ``&``: ``subjects=1,2`` keeps those subjects
    (UTD-MHAD sources only); ``frames=N`` keeps N frames spread evenly over the rest
    (deterministic: indices ``round(linspace(0, n - 1, N))``), e.g.
    ``../shared/real/utd_mhad_s1-4.npz#subjects=1,2&frames=300``.

    Raises:
        ConfigError: ``spec`` is neither an existing path nor a tiny set's name, or a
            filter is malformed or does not apply.
    """
    text, filters = _spec_filters(str(spec))
    path = Path(text)
    subjects = _ints(str(spec), "subjects", filters["subjects"]) if "subjects" in filters else None
    make_if_tiny_folder(path)
    if path.exists():
        # imported here: the UTD reader needs torch and scipy, which shards alone do not
        from rposelib.datasets.utd import UTDDataset, is_mapped_npz, is_utd_path, load_mapped_npz

        if is_mapped_npz(path):
            frames = load_mapped_npz(path, subjects=subjects)
            subjects = None
        elif is_utd_path(path) and not (path.is_dir() and any(path.glob("*.npz"))):
            if path.is_file():
                ds = UTDDataset.from_file(path)
            else:
                ds = UTDDataset.from_folder(path, subjects=subjects)
                subjects = None
            frames = list(ds)
            if subjects is not None:
                frames = [f for f in frames if f.meta.get("subject") in set(subjects)]
                subjects = None
        else:
            frames = list(load_frames(path))
    elif text in TINY_DATASETS:
        frames = list(load_tiny(text))
    else:
        raise ConfigError(
            f"{text!r}: no such shard folder, and not one of the tiny sets {list(TINY_DATASETS)}"
        )
    if subjects is not None:
        raise ConfigError(f"{spec!r}: subjects= applies to UTD-MHAD sources only")
    if "frames" in filters:
        counts = _ints(str(spec), "frames", filters["frames"])
        n = counts[0] if len(counts) == 1 else 0
        if not 1 <= n <= len(frames):
            raise ConfigError(f"{spec!r}: frames={n}, but the source holds {len(frames)} frames")
        idx = np.unique(np.rint(np.linspace(0, len(frames) - 1, n)).astype(np.int64))
        frames = [frames[i] for i in idx]
    return frames
