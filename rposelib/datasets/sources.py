"""Where `rpose run` reads depth from: one description in, a stream of frames out.

:func:`open_source` turns what a user points at into a :class:`DepthSource`,
an iterable of :class:`rposelib.frames.Frame` (depth in float32 metres) with
one camera each:

* ``frame.npy`` / ``.npz`` / ``.mat`` / 16-bit ``.png`` (one image or a (T, H, W)
  stack): :func:`rposelib.datasets.files.read_depth_frames`;
* a folder or a glob of such files: the same, file by file in natural order;
* ``ITOP_<view>_<split>_depth_map.h5`` (its labels file beside it), or a folder
  holding one such pair: :class:`rposelib.datasets.itop.ITOPDataset`;
* UTD-MHAD (Kinect v1): an ``aA_sS_tT_depth.mat`` (with its skeleton file beside
  it when there is one), a folder of them, or a mapped ``.npz``
  (:mod:`rposelib.datasets.utd`; the mirrored depth is flipped as the reader does);
* a CMU Panoptic sequence folder (one Kinect node):
  :class:`rposelib.datasets.panoptic.PanopticKinectSequence`;
* a RealSense recording ``.db3`` / ``.bag``:
  :class:`rposelib.datasets.realsense.RealSenseRecording`;
* ``live=True``: :func:`rposelib.datasets.realsense.open_live`.

**Camera.** A recording or dataset brings its own intrinsics. Plain depth
files do not: ``camera=`` gives them (a :class:`~rposelib.camera.Camera`, a
preset name ``"itop"`` / ``"panoptic"``, or the text ``"fx,fy,cx,cy"`` in
pixels, the image size taken from the frames); without it the preset whose
image size equals the frames' is used, and any other size is an error that
lists the sizes that fit.

**Units.** ``units="auto"`` decides from the dtype and the value range and
records the decision in each frame's ``meta["units_decision"]``; a range that
no sensor measures in the units given is an error that names the range and
the flag to pass (:func:`rposelib.datasets.files.check_depth_range`).

**Time stamps.** Each frame's ``meta`` carries ``index`` (its position in the
stream), ``frame_id`` (a name: the file stem, the dataset's id or the sensor's
frame number) and ``time_s`` (seconds from the recording's time stamps when it
has them, else ``index / fps``).
"""

from __future__ import annotations

import glob
import logging
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rposelib.camera import ITOP_XTION, PRESETS, Camera
from rposelib.datasets import realsense
from rposelib.datasets.files import DEPTH_SUFFIXES, load_raw_depth, read_depth_frames
from rposelib.datasets.itop import ITOPDataset
from rposelib.datasets.panoptic import PanopticKinectSequence
from rposelib.datasets.utd import (
    UTDDataset,
    find_utd_sequences,
    flip_depth,
    is_mapped_npz,
    is_utd_path,
    load_mapped_npz,
    parse_utd_name,
    read_utd_depth,
    utd_partner,
)
from rposelib.errors import ConfigError, DataFormatError, ValueRangeError
from rposelib.frames import Frame

__all__ = ["DepthSource", "open_source", "parse_camera", "list_depth_files", "SOURCE_KINDS"]

log = logging.getLogger(__name__)

#: The kinds of input :func:`open_source` recognises.
SOURCE_KINDS = ("file", "files", "itop", "panoptic", "utd", "realsense", "live")
_RECORDING_SUFFIXES = (".db3", ".bag")


@dataclass
class DepthSource:
    """A stream of depth frames (see the module docstring).

    Attributes:
        kind: one of :data:`SOURCE_KINDS`.
        description: what was opened, in words (for logs and summaries).
        count: frames it holds, when known before reading (None for live streams).
        fps: the frame rate used for frames without time stamps.
        camera: the intrinsics when known before reading (recordings, datasets).
    """

    kind: str
    description: str
    count: int | None
    fps: float
    camera: Camera | None
    _frames: Callable[[], Iterator[Frame]]

    def __iter__(self) -> Iterator[Frame]:
        for i, f in enumerate(self._frames()):
            meta = f.meta
            meta["index"] = i
            meta.setdefault("frame_id", str(i))
            if meta.get("time_s") is None:
                ms = meta.get("timestamp_ms")
                meta["time_s"] = float(ms) / 1000.0 if ms is not None else i / self.fps
            yield f

    def __len__(self) -> int:
        if self.count is None:
            raise TypeError(f"{self.description}: a live stream has no length")
        return self.count


def parse_camera(
    camera: Camera | str | None, shape: tuple[int, int] | None = None
) -> Camera | str | None:
    """A ``--camera`` value as a Camera (or a preset name, or None).

    Args:
        camera: a Camera, a preset name (``"itop"``, ``"panoptic"``), the text
            ``"fx,fy,cx,cy"`` (pixels; needs ``shape``) or ``"fx,fy,cx,cy,width,height"``,
            or None.
        shape: (H, W) of the frames, for the four-number form.

    Returns:
        A :class:`Camera`, a preset name, or None.
    """
    if camera is None or isinstance(camera, Camera):
        return camera
    text = str(camera).strip()
    if text in PRESETS:
        return text
    parts = [p for p in re.split(r"[,\s]+", text) if p]
    try:
        nums = [float(p) for p in parts]
    except ValueError:
        nums = []
    if len(nums) == 4 and shape is not None:
        h, w = shape
        return Camera(*nums, width=int(w), height=int(h), name="user")
    if len(nums) == 6:
        fx, fy, cx, cy, w, h = nums
        if w != int(w) or h != int(h):
            raise ValueRangeError(f"camera {text!r}: width and height must be whole pixels")
        return Camera(fx, fy, cx, cy, int(w), int(h), name="user")
    if len(nums) == 4:
        return text  # resolved once the frames' size is known
    raise ConfigError(
        f"camera {text!r}: expected a preset name {sorted(PRESETS)}, 'fx,fy,cx,cy' or "
        "'fx,fy,cx,cy,width,height' in pixels"
    )


def _natural_key(path: Path) -> list:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def list_depth_files(spec: str | Path) -> list[Path]:
    """The depth files of a folder or a glob pattern, in natural order (frame2 before frame10).

    Raises:
        DataFormatError: nothing matches, or nothing with a depth suffix.
    """
    text = str(spec)
    if any(ch in text for ch in "*?["):
        paths = [Path(p) for p in glob.glob(text)]
        where = f"glob {text!r}"
    else:
        paths = [p for p in Path(text).iterdir()]
        where = f"folder {text}"
    files = sorted(
        (p for p in paths if p.is_file() and p.suffix.lower() in DEPTH_SUFFIXES), key=_natural_key
    )
    if not files:
        others = sorted({p.suffix.lower() or p.name for p in paths})[:8]
        raise DataFormatError(
            f"{where}: no depth files ({', '.join(DEPTH_SUFFIXES)}); found "
            f"{len(paths)} entries{' with ' + str(others) if others else ''}"
        )
    return files


def _file_frames(
    files: list[Path], units: str, camera: Camera | str | None, key: str
) -> Iterator[Frame]:
    if isinstance(camera, str) and camera not in PRESETS:
        # four numbers: the image size comes from the first file
        raw, _ = load_raw_depth(files[0], units, key)
        camera = parse_camera(camera, raw.shape[-2:])
    for path in files:
        for f in read_depth_frames(path, units=units, camera=camera, key=key):
            f.meta["frame_id"] = (
                path.stem if "index" not in f.meta else f"{path.stem}:{f.meta['index']}"
            )
            yield f


def _itop_pair(path: Path) -> tuple[Path, Path]:
    if path.is_dir():
        depth = sorted(path.glob("ITOP_*_depth_map.h5"))
        if len(depth) != 1:
            raise DataFormatError(
                f"{path}: expected one ITOP_<view>_<split>_depth_map.h5 in the folder, found "
                f"{[p.name for p in depth]}; point at the file you want"
            )
        path = depth[0]
    labels = path.with_name(path.name.replace("_depth_map.h5", "_labels.h5"))
    if not labels.is_file():
        raise DataFormatError(f"{path}: its ITOP labels file {labels.name} is not beside it")
    return path, labels


def _is_panoptic(path: Path) -> bool:
    name = path.name
    return path.is_dir() and (
        (path / f"kcalibration_{name}.json").is_file()
        or (path / "kinect_shared_depth" / f"kcalibration_{name}.json").is_file()
    )


def open_source(
    spec: str | Path | None,
    *,
    camera: Camera | str | None = None,
    units: str = "auto",
    key: str = "depth",
    fps: float = 30.0,
    live: bool = False,
    nodes: tuple[int, ...] = (1,),
    max_frames: int | None = None,
) -> DepthSource:
    """Open what ``spec`` names as a stream of depth frames.

    Args:
        spec: a depth file, a folder or glob of them, an ITOP ``*_depth_map.h5``
            (or its folder), a Panoptic sequence folder, or a RealSense
            ``.db3`` / ``.bag`` recording; None with ``live=True``.
        camera: intrinsics for plain depth files (see :func:`parse_camera`);
            recordings and datasets use their own (a different one given here
            is logged and ignored).
        units: ``"auto"``, ``"mm"`` or ``"m"`` for plain depth files.
        key: array name inside ``.npz`` / ``.mat`` files.
        fps: frame rate of inputs without time stamps.
        live: stream from a connected RealSense camera.
        nodes: Panoptic Kinect nodes to read.
        max_frames: stop after this many frames (None: all).

    Returns:
        A :class:`DepthSource`.

    Raises:
        DataFormatError: a path that does not exist or that no reader knows,
            an empty folder, a broken file (raised by the reader).
        ConfigError: ``live=True`` without a RealSense camera or without pyrealsense2.
    """
    if not (fps > 0):
        raise ValueRangeError(f"fps must be > 0, got {fps!r}")
    if max_frames is not None and max_frames < 1:
        raise ValueRangeError(f"max_frames must be >= 1 or None, got {max_frames!r}")
    if units not in ("auto", "mm", "m"):
        raise ValueRangeError(f"units must be 'auto', 'mm' or 'm', got {units!r}")
    cam = parse_camera(camera)

    def capped(it: Iterator[Frame]) -> Iterator[Frame]:
        for i, f in enumerate(it):
            if max_frames is not None and i >= max_frames:
                return
            yield f

    def cap(n: int | None) -> int | None:
        return n if max_frames is None or n is None else min(n, max_frames)

    def files_source(kind: str, description: str, files: list[Path]) -> DepthSource:
        return DepthSource(
            kind,
            description,
            cap(_count_frames(files, key)),
            fps,
            cam if isinstance(cam, Camera) else None,
            lambda: capped(_file_frames(files, units, cam, key)),
        )

    if live:
        if spec is not None:
            raise ConfigError(f"give either an input ({spec}) or live=True, not both")
        it = realsense.open_live(fps=int(round(fps)), max_frames=max_frames)
        return DepthSource("live", "a live RealSense camera", None, fps, None, lambda: it)
    if spec is None:
        raise ConfigError("no input given: pass a depth file, folder, glob or recording (or live)")
    text = str(spec)
    if any(ch in text for ch in "*?["):
        files = list_depth_files(text)
        return files_source("files", f"{len(files)} depth files matching {text!r}", files)
    path = Path(text)
    if not path.exists():
        raise DataFormatError(f"{path}: no such file or folder")
    suffix = path.suffix.lower()
    if suffix in _RECORDING_SUFFIXES:
        rec = realsense.RealSenseRecording(path)
        _warn_camera_ignored(cam, rec.camera, path)
        return DepthSource(
            "realsense",
            f"RealSense recording {path} ({rec.format}, {rec.camera.width}x{rec.camera.height} "
            f"@ {rec.fps:g} fps)",
            cap(rec.frame_count),
            rec.fps or fps,
            rec.camera,
            lambda: rec.frames(max_frames),
        )
    if (path.is_file() and path.name.endswith("_depth_map.h5")) or (
        path.is_dir() and any(path.glob("ITOP_*_depth_map.h5"))
    ):
        depth, labels = _itop_pair(path)
        ds = ITOPDataset(depth, labels, valid_only=False)
        _warn_camera_ignored(cam, ds.camera, path)

        def itop_frames() -> Iterator[Frame]:
            for f in capped(iter(ds)):
                f.meta.setdefault("frame_id", str(f.meta.get("id", "")))
                yield f

        return DepthSource(
            "itop",
            f"ITOP {depth.name} ({len(ds)} frames)",
            cap(len(ds)),
            fps,
            ds.camera,
            itop_frames,
        )
    if is_utd_path(path) or (suffix == ".npz" and path.is_file() and is_mapped_npz(path)):
        return _utd_source(path, fps, cap, capped)
    if _is_panoptic(path):
        seq = PanopticKinectSequence(path, nodes=nodes)
        if len(seq.nodes) != 1:
            raise ConfigError(
                f"{path}: one Kinect node per run (its own camera); got nodes {seq.nodes}"
            )
        pcam = seq.cameras[seq.nodes[0]]
        _warn_camera_ignored(cam, pcam, path)

        def panoptic_frames() -> Iterator[Frame]:
            t0 = None
            for f in capped(iter(seq)):
                t0 = f.meta["univ_time"] if t0 is None else t0
                f.meta["frame_id"] = str(f.meta["depth_index"])
                f.meta["time_s"] = (f.meta["univ_time"] - t0) / 1000.0  # univ_time is in ms
                yield f

        return DepthSource(
            "panoptic",
            f"CMU Panoptic {seq.seq_name} node {seq.nodes[0]} ({len(seq)} frames)",
            cap(len(seq)),
            fps,
            pcam,
            panoptic_frames,
        )
    if path.is_dir():
        files = list_depth_files(path)
        return files_source("files", f"{len(files)} depth files in {path}", files)
    if suffix in DEPTH_SUFFIXES:
        return files_source("file", f"depth file {path}", [path])
    raise DataFormatError(
        f"{path}: no reader for it; expected a depth file ({', '.join(DEPTH_SUFFIXES)}), a "
        "folder or glob of them, an ITOP *_depth_map.h5, a CMU Panoptic sequence folder, or a "
        f"RealSense recording ({', '.join(_RECORDING_SUFFIXES)})"
    )


def _utd_source(path: Path, fps: float, cap: Callable, capped: Callable) -> DepthSource:
    """UTD-MHAD: labelled sequences (depth + skeleton), a depth file alone, or a mapped .npz."""
    if path.suffix.lower() == ".npz":
        frames = load_mapped_npz(path)
        for f in frames:
            f.meta["frame_id"] = str(f.meta.get("id", ""))
        return DepthSource(
            "utd", f"UTD-MHAD mapped frames {path} ({len(frames)})", cap(len(frames)), fps,
            frames[0].camera, lambda: capped(iter(frames)),
        )  # fmt: skip
    if path.is_dir():
        pairs = list(find_utd_sequences(path).values())
    else:
        name = parse_utd_name(path)
        depth_file = path if name[3] == "depth" else utd_partner(path)
        try:
            skel = utd_partner(depth_file)
        except DataFormatError:  # a depth file alone: frames without labels
            skel = None
        if skel is None:
            raw = read_utd_depth(depth_file)  # (240, 320, T) millimetres, mirrored

            def depth_only() -> Iterator[Frame]:
                for t in range(raw.shape[2]):
                    depth = flip_depth(raw[:, :, t]).astype(np.float32) / np.float32(1000.0)
                    meta = {"source": str(depth_file), "dataset": "utd_mhad", "frame_id": str(t)}
                    meta["units_decision"] = "UTD-MHAD depth: millimetres"
                    yield Frame(depth=depth, camera=ITOP_XTION, people=[], meta=meta)

            return DepthSource(
                "utd", f"UTD-MHAD depth {depth_file.name} ({raw.shape[2]} frames, no skeleton)",
                cap(raw.shape[2]), fps, ITOP_XTION, lambda: capped(depth_only()),
            )  # fmt: skip
        pairs = [(depth_file, skel)]
    ds = UTDDataset(pairs)

    def utd_frames() -> Iterator[Frame]:
        for f in capped(iter(ds)):
            f.meta["frame_id"] = str(f.meta.get("id", ""))
            yield f

    return DepthSource(
        "utd", f"UTD-MHAD {len(pairs)} sequence(s) ({len(ds)} frames)", cap(len(ds)), fps,
        ds.camera, utd_frames,
    )  # fmt: skip


def _count_frames(files: list[Path], key: str) -> int | None:
    """Frames in the files when cheap to know (.npy headers); None otherwise."""
    total = 0
    for p in files:
        if p.suffix.lower() == ".npy":
            try:  # the header only: a memory map reads no data
                arr = np.load(p, mmap_mode="r", allow_pickle=False)
            except (ValueError, OSError):
                return None
            total += arr.shape[0] if arr.ndim == 3 else 1
        elif p.suffix.lower() == ".png":
            total += 1
        else:
            return None
    return total


def _warn_camera_ignored(given: Camera | str | None, own: Camera, path: Path) -> None:
    if given is None:
        return
    log.warning(
        "%s: carries its own camera (%s, fx=%.2f fy=%.2f cx=%.2f cy=%.2f); --camera %s is ignored",
        path,
        own.name,
        own.fx,
        own.fy,
        own.cx,
        own.cy,
        given if isinstance(given, str) else given.name,
    )
