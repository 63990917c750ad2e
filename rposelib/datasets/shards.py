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
file and the key.
"""

from __future__ import annotations

import json
import lzma
import os
import zipfile
import zlib
from collections import OrderedDict
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from rposelib.camera import Camera
from rposelib.config import DATA_DIR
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
    "read_shard",
    "load_frames",
    "list_shards",
    "ShardDataset",
    "load_tiny",
    "tiny_path",
]

FORMAT = "rposelib-shard-v1"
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
    if encoding == "uint16_mm_dx_lzma" and blob.dtype == np.uint8 and blob.ndim == 1:
        try:
            raw = lzma.decompress(blob.tobytes())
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
        cover = np.zeros(shape, dtype=np.int16)
        for i, p in enumerate(f.people):
            if p.mask is not None:
                cover += p.mask
                instance[k][p.mask] = i + 1
        if cover.max(initial=0) > 1:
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
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    os.replace(tmp, path)
    return path


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"meta value of type {type(o).__name__} is not JSON serialisable")


def write_shards(
    frames: Iterable[Frame],
    out_dir: str | os.PathLike,
    shard_size: int = 100,
    meta: dict | None = None,
    *,
    prefix: str = "shard",
    overwrite: bool = False,
    compression: int = LZMA_PRESET,
) -> list[Path]:
    """Write frames (any iterable, consumed lazily) to ``out_dir/<prefix>-00000.npz``, ...

    Args:
        frames: the frames, e.g. :func:`rposelib.synth.iter_frames`.
        out_dir: the folder (created if missing).
        shard_size: frames per shard, >= 1.
        meta: JSON-serialisable provenance stored in every shard.
        prefix: file name prefix.
        overwrite: remove existing ``<prefix>-*.npz`` files in ``out_dir`` first;
            otherwise their presence is an error.
        compression: LZMA preset 0-9 of the depth streams.

    Returns:
        The shard paths, in order.
    """
    if (
        isinstance(shard_size, bool)
        or not isinstance(shard_size, (int, np.integer))
        or shard_size < 1
    ):
        raise ValueRangeError(f"shard_size must be an integer >= 1, got {shard_size!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    old = sorted(out.glob(f"{prefix}-*.npz"))
    if old:
        if not overwrite:
            raise ValueRangeError(
                f"{out} already holds {len(old)} shard(s) ({old[0].name}, ...); "
                "pass overwrite=True (rpose generate --overwrite) or choose another folder"
            )
        for p in old:
            p.unlink()
    paths: list[Path] = []
    buf: list[Frame] = []
    for f in frames:
        buf.append(f)
        if len(buf) == shard_size:
            name = out / f"{prefix}-{len(paths):05d}.npz"
            paths.append(write_shard(buf, name, meta, compression=compression))
            buf = []
    if buf:
        name = out / f"{prefix}-{len(paths):05d}.npz"
        paths.append(write_shard(buf, name, meta, compression=compression))
    if not paths:
        raise ValueRangeError(f"write_shards({out}): no frames to write")
    return paths


# -- reading ------------------------------------------------------------------------------------
_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, KeyError, TypeError)


class _Shard:
    """Raw arrays of one shard, validated."""

    def __init__(self, path: Path):
        self.path = path
        try:
            z = np.load(path, allow_pickle=False)
        except FileNotFoundError:
            raise DataFormatError(f"shard {path} does not exist") from None
        except _ERRORS as exc:
            raise DataFormatError(f"shard {path} is not a readable .npz file ({exc})") from None
        with z:
            missing = [k for k in _KEYS if k not in z.files]
            if missing:
                raise DataFormatError(
                    f"shard {path} lacks key(s) {missing}; "
                    f"expected a {FORMAT} file with keys {_KEYS}"
                )
            a = {k: self._get(z, k) for k in _KEYS}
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
        except (ValueError, KeyError, TypeError) as exc:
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

    def _get(self, z, key: str) -> np.ndarray:
        try:
            return z[key]
        except _ERRORS as exc:
            raise DataFormatError(
                f"shard {self.path}: key {key!r} cannot be read (truncated or damaged file: {exc})"
            ) from None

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
    """The shard files at ``path``: the file itself, or the sorted ``*.npz`` files of a folder."""
    p = Path(path)
    if p.is_dir():
        files = sorted(p.glob("*.npz"))
        if not files:
            raise DataFormatError(f"folder {p} holds no .npz shard files")
        return files
    if p.is_file():
        return [p]
    raise DataFormatError(f"shard path {p} does not exist")


def load_frames(path: str | os.PathLike) -> list[Frame]:
    """All frames of a shard file or of a folder of shards, in order."""
    return [f for s in list_shards(path) for f in read_shard(s)]


def _peek_count(path: Path) -> int:
    try:
        with np.load(path, allow_pickle=False) as z:
            if "num_people" not in z.files:
                raise DataFormatError(
                    f"shard {path} lacks key 'num_people'; expected a {FORMAT} file"
                )
            return int(z["num_people"].shape[0])
    except DataFormatError:
        raise
    except _ERRORS as exc:
        raise DataFormatError(f"shard {path} is not a readable .npz file ({exc})") from None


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
        counts = [_peek_count(f) for f in self.files]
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


def tiny_path(name: str) -> Path:
    """Folder of an embedded tiny dataset (``data/synth/<name>``)."""
    if name not in TINY_DATASETS:
        raise ValueRangeError(f"unknown tiny dataset {name!r}; expected one of {TINY_DATASETS}")
    return DATA_DIR / "synth" / name


def load_tiny(name: str) -> list[Frame]:
    """Frames of an embedded tiny dataset: ``itop_train``, ``itop_test``, ``panoptic_train``
    or ``panoptic_test`` (see ``data/README.md`` for how they were made)."""
    p = tiny_path(name)
    if not p.is_dir():
        raise DataFormatError(
            f"tiny dataset folder {p} is missing; regenerate it with the command in data/README.md"
        )
    return load_frames(p)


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
