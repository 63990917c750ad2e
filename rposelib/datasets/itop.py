"""ITOP (Haque et al., ECCV 2016): single-person depth frames, front ("side") and top views.

Layout (verified against the sources listed at the end):

* Files ``ITOP_{side,top}_{train,test}_depth_map.h5`` and
  ``ITOP_{side,top}_{train,test}_labels.h5`` (plus an optional
  ``..._point_cloud.h5`` that this reader does not need). [ITOP page; A2J
  ``data/itop_side/data_preprosess.py``; V2V-PoseNet ``src/data/ITOP/data.lua``]
* Depth file: ``id`` (N,) byte strings ``b"XX_YYYYY"`` (XX the person, YYYYY
  the frame) and ``data`` (N, 240, 320) float16 depth in metres. [ITOP page;
  V2V-PoseNet reads ``data`` with a partial (lazy) slice per frame]
* Labels file: ``id`` (N,), ``is_valid`` (N,) (1 = clean, human-approved
  labels; 0 = noisy labels that should not be used), ``visible_joints`` (N, 15)
  (1 = visible, 0 = occluded), ``image_coordinates`` (N, 15, 2) integer pixels
  (x, y), ``real_world_coordinates`` (N, 15, 3) metres, ``segmentation``
  (N, 240, 320) body-part labels with -1 for background. [ITOP page; public
  loaders threshold ``segmentation >= 0`` for the person and keep
  ``is_valid`` frames]
* Joint order: Head, Neck, R/L Shoulder, R/L Elbow, R/L Hand, Torso, R/L Hip,
  R/L Knee, R/L Foot -- the library's order (V2V-PoseNet ``data.lua`` header).
* World coordinates have x right, **y up**, z forward: V2V-PoseNet's
  ``world2pixel`` is ``u = 160 + x / (0.0035 z)``, ``v = 120 - y / (0.0035 z)``
  and the Residual Pose config ``config/itop_config_file.json`` has
  ``fy = -285.7143``. The library's camera frame has y down, so a joint is
  converted with ``(x, y, z) -> (x, -y, z)`` (:func:`world_to_camera`); it then
  projects to ``image_coordinates`` through the Xtion intrinsics
  f = 1/0.0035 = 285.71 px, c = (160, 120) (:data:`rposelib.camera.ITOP_XTION`).
  The reader measures that reprojection error and reports it.

The label dtypes are not stated on the ITOP page (only shapes), so the reader
accepts any integer (or bool) type for ``is_valid``, ``visible_joints`` and
``segmentation``, any number type for ``image_coordinates`` and any float type
for ``real_world_coordinates``; ``data`` must be a float type (float16 in the
release).

Sources: ITOP page (Haque et al., "Towards Viewpoint Invariant 3D Human Pose
Estimation", ECCV 2016; data on Zenodo record 3932973, its file table and key
descriptions); zhangboshen/A2J ``data/itop_side/data_preprosess.py`` (file
names, ``data``/``is_valid``/``image_coordinates`` keys); mks0601/V2V-PoseNet_RELEASE
``src/data/ITOP/data.lua`` and ``vis/itop/world2pixel.py`` (joint order,
intrinsics, y-up world, 39795 train / 10501 test side frames);
idiap/residual_pose ``config/itop_config_file.json`` (camera matrix).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from rposelib.camera import ITOP_XTION, Camera
from rposelib.datasets.files import (
    check_depth_range,
    check_joints_range,
    log_report,
    new_report,
    note_skip,
)
from rposelib.datasets.frame_sequence import FrameSequence
from rposelib.errors import DataFormatError, describe_array
from rposelib.frames import Frame, Person, sanitize_depth
from rposelib.skeleton import NUM_JOINTS

__all__ = [
    "DEPTH_KEYS",
    "LABEL_KEYS",
    "ITOP_SPLITS",
    "ITOP_VIEWS",
    "itop_paths",
    "world_to_camera",
    "camera_to_world",
    "decode_ids",
    "ITOPDataset",
]

log = logging.getLogger(__name__)

#: Keys of ``ITOP_*_depth_map.h5``.
DEPTH_KEYS = ("id", "data")
#: Keys of ``ITOP_*_labels.h5``.
LABEL_KEYS = (
    "id",
    "is_valid",
    "visible_joints",
    "image_coordinates",
    "real_world_coordinates",
    "segmentation",
)
ITOP_SPLITS = ("train", "test")
ITOP_VIEWS = ("side", "top")
#: y-flip between ITOP's world frame (y up) and the camera frame (y down).
_FLIP_Y = np.array([1.0, -1.0, 1.0], dtype=np.float32)


def itop_paths(folder: str | Path, split: str = "test", view: str = "side") -> tuple[Path, Path]:
    """The ``(depth_map.h5, labels.h5)`` paths of one ITOP split and view inside ``folder``."""
    if split not in ITOP_SPLITS:
        raise DataFormatError(f"ITOP split must be one of {ITOP_SPLITS}, got {split!r}")
    if view not in ITOP_VIEWS:
        raise DataFormatError(f"ITOP view must be one of {ITOP_VIEWS}, got {view!r}")
    folder = Path(folder)
    stem = f"ITOP_{view}_{split}"
    return folder / f"{stem}_depth_map.h5", folder / f"{stem}_labels.h5"


def world_to_camera(xyz: np.ndarray) -> np.ndarray:
    """ITOP world (x right, y up, z forward, m) -> camera frame (y down), ``(..., 3)`` float32."""
    return (np.asarray(xyz, dtype=np.float32) * _FLIP_Y).astype(np.float32)


def camera_to_world(xyz: np.ndarray) -> np.ndarray:
    """Inverse of :func:`world_to_camera` (the same y flip)."""
    return world_to_camera(xyz)


def decode_ids(raw: np.ndarray, path: str | Path, key: str = "id") -> np.ndarray:
    """Decode an ITOP ``id`` array (bytes such as ``b"00_00000"``) to a numpy str array.

    Raises:
        DataFormatError: not a flat array of strings, or an id that is not ASCII
            (the message names the row).
    """
    arr = np.asarray(raw)
    if arr.ndim != 1:
        raise DataFormatError(f"{path} [{key}]: has {describe_array(arr)}, expected (N,) ids")
    if arr.dtype.kind == "U":
        return arr
    if arr.dtype.kind not in "SO":
        raise DataFormatError(
            f"{path} [{key}]: has dtype {arr.dtype}, expected byte strings like b'00_00000'"
        )
    out = []
    for row, v in enumerate(arr):
        if isinstance(v, bytes):
            try:
                v = v.decode("ascii")
            except UnicodeDecodeError:
                raise DataFormatError(
                    f"{path} [{key}][{row}]: id {v[:20]!r} is not ASCII; expected ids like "
                    "b'00_00000' (person_frame)"
                ) from None
        elif not isinstance(v, str):
            raise DataFormatError(
                f"{path} [{key}][{row}]: is a {type(v).__name__}, expected a byte string id"
            )
        out.append(v)
    return np.asarray(out, dtype=str) if out else np.zeros(0, dtype="U8")


#: What reading a damaged HDF5 file raises inside h5py.
_H5_ERRORS = (OSError, RuntimeError, KeyError, ValueError, TypeError, AttributeError)


def _read(f: Any, key: str, path: Path, index: Any = (), what: str = "") -> np.ndarray:
    """``f[key][index]`` as an array; any h5py failure becomes a DataFormatError naming it."""
    at = "" if index == () else f"[{index}]"
    try:
        return np.asarray(f[key][index])
    except _H5_ERRORS as exc:
        raise DataFormatError(
            f"{path} [{key}]{at}: cannot be read ({type(exc).__name__}: {exc}); the HDF5 file "
            f"is damaged (corrupt chunk or B-tree){what}"
        ) from None


def _open_h5(path: Path, keys: tuple[str, ...]):
    if not path.is_file():
        raise DataFormatError(f"{path}: no such file (expected an ITOP .h5 file)")
    try:
        f = h5py.File(path, "r")
    except _H5_ERRORS as exc:
        raise DataFormatError(f"{path}: not a readable HDF5 file ({exc})") from None
    try:
        _check_keys(f, path, keys)
    except BaseException:
        f.close()
        raise
    return f


def _check_keys(f: Any, path: Path, keys: tuple[str, ...]) -> None:
    try:
        found = sorted(f.keys())
    except _H5_ERRORS as exc:
        raise DataFormatError(
            f"{path}: cannot list its keys ({type(exc).__name__}: {exc}); the HDF5 file is damaged"
        ) from None
    missing = [k for k in keys if k not in found]
    if missing:
        raise DataFormatError(
            f"{path}: missing key(s) {missing}; expected {list(keys)}, found {found}"
        )
    for k in keys:
        try:
            link = f.get(k, getlink=True)
            if isinstance(link, h5py.ExternalLink):
                raise DataFormatError(
                    f"{path} [{k}]: is an external link to {link.filename}:{link.path}; expected "
                    "the data stored in this file"
                )
            obj = f.get(k)
        except DataFormatError:
            raise
        except _H5_ERRORS as exc:
            raise DataFormatError(
                f"{path} [{k}]: cannot be opened ({type(exc).__name__}: {exc}); a damaged or "
                "dangling link"
            ) from None
        if obj is None:
            raise DataFormatError(
                f"{path} [{k}]: is a dangling link (it points at nothing); expected a dataset"
            )
        if not isinstance(obj, h5py.Dataset):
            raise DataFormatError(
                f"{path} [{k}]: is a {type(obj).__name__} (e.g. a group); expected a dataset"
            )


def _check_shape(ds: Any, shape: tuple[int, ...], path: Path, key: str, kinds: str, what: str):
    if tuple(ds.shape) != shape:
        raise DataFormatError(
            f"{path} [{key}]: has {describe_array(ds)}, expected shape {shape} ({what})"
        )
    if ds.dtype.kind not in kinds:
        raise DataFormatError(f"{path} [{key}]: has dtype {ds.dtype}, expected {what}")


class ITOPDataset(FrameSequence):
    """One ITOP split and view, read lazily: a torch Dataset of :class:`Frame`.

    Only the small label arrays (ids, validity, joints) are loaded at
    construction; each depth map and segmentation is sliced from the h5 file
    when its frame is requested, so opening the 40k-frame train split costs a
    few megabytes.

    Args:
        depth_h5: ``ITOP_<view>_<split>_depth_map.h5``.
        labels_h5: ``ITOP_<view>_<split>_labels.h5``.
        valid_only: keep only frames with ``is_valid == 1`` (default); the
            number dropped is ``num_dropped_invalid`` and in ``report``. With
            False, invalid frames are kept with every joint marked not valid.
        camera: the intrinsics (default the Xtion preset).
        with_mask: read ``segmentation`` to fill ``Person.mask`` (``>= 0``).
        verify: read every kept depth map (and segmentation) once at
            construction, so a damaged chunk or a units error anywhere in the
            file is reported before any work starts (costs one pass over the
            file); by default nothing but the labels is read at construction
            and each frame is checked when it is read.

    Each item is a Frame whose depth is (240, 320) float32 metres (from
    float16; NaN/negative set to 0 and counted) with one Person: joints3d
    (15, 3) float32 metres in the camera frame (y down, converted from ITOP's
    y-up world), joints2d their projection through ``camera``, visible from
    ``visible_joints``, mask from ``segmentation >= 0`` and person_id the
    ``XX`` of the frame id. ``meta`` holds id, frame number, view, split,
    source files, ``image_coordinates`` and the frame's reprojection error.

    Attributes:
        ids: (N,) str ids of the kept frames, in file order.
        num_dropped_invalid: frames dropped because ``is_valid == 0``.
        reprojection_error_px: dict with max/mean/median pixel distance between
            the projected joints and ``image_coordinates`` over kept valid frames.
        report: what was read, skipped and why (see :func:`files.new_report`).

    Raises:
        DataFormatError: missing file or key, a key stored as a group or as a
            dangling or external link, wrong shape or dtype, non-ASCII ids, ids
            that do not match between the two files, NaN coordinates in a kept
            frame, a damaged chunk (at construction, or when the frame is read:
            the message names the file, key and row).
        UnitsError: joints or depth outside what a depth sensor sees (labels
            beyond 20 m or a person taller than 2.5 m; depth beyond 20 m): the
            file holds millimetres where ITOP has metres.
    """

    _label = "ITOP"
    _row_fields = (
        "_lab_idx",
        "_dep_idx",
        "ids",
        "_is_valid",
        "_joints3d",
        "_visible",
        "_image_coords",
        "_joints2d",
        "_joint_ok",
        "_reproj",
    )

    def __init__(
        self,
        depth_h5: str | Path,
        labels_h5: str | Path,
        *,
        valid_only: bool = True,
        camera: Camera = ITOP_XTION,
        with_mask: bool = True,
        verify: bool = False,
    ) -> None:
        self.depth_path = Path(depth_h5)
        self.labels_path = Path(labels_h5)
        self.camera = camera
        self.valid_only = valid_only
        self.with_mask = with_mask
        self.view, self.split = _view_split(self.depth_path)
        self._handles: tuple[Any, Any] | None = None
        self._pid = -1
        self._load_labels()
        if verify:
            for i in range(len(self)):
                self._frame(i)

    @classmethod
    def from_folder(
        cls, folder: str | Path, split: str = "test", view: str = "side", **kwargs: Any
    ) -> ITOPDataset:
        """Open ``ITOP_<view>_<split>_{depth_map,labels}.h5`` inside ``folder``."""
        d, l = itop_paths(folder, split, view)
        return cls(d, l, **kwargs)

    # -- construction ---------------------------------------------------------------
    def _load_labels(self) -> None:
        dp, lp = self.depth_path, self.labels_path
        fd, fl = self._files()
        H, W = self.camera.shape
        data = fd["data"]
        if data.ndim != 3 or tuple(data.shape[1:]) != (H, W):
            raise DataFormatError(
                f"{dp} [data]: has {describe_array(data)}, expected (N, {H}, {W}) depth in metres"
            )
        if data.dtype.kind != "f":
            raise DataFormatError(f"{dp} [data]: has dtype {data.dtype}, expected float16 metres")
        n_depth = int(data.shape[0])
        dep_ids = decode_ids(_read(fd, "id", dp), dp)
        if len(dep_ids) != n_depth:
            raise DataFormatError(
                f"{dp} [id]: has {len(dep_ids)} ids but [data] has {n_depth} frames; "
                "expected one id per frame"
            )
        lab_ids = decode_ids(_read(fl, "id", lp), lp)
        n = len(lab_ids)
        if n == 0 or n_depth == 0:
            raise DataFormatError(
                f"{dp} + {lp} [id]: empty ({n_depth} depth frames, {n} labels); expected frames"
            )
        J = NUM_JOINTS
        _check_shape(fl["is_valid"], (n,), lp, "is_valid", "iub", "(N,) integer 0/1 flags")
        _check_shape(fl["visible_joints"], (n, J), lp, "visible_joints", "iub", "(N, 15) 0/1")
        _check_shape(
            fl["image_coordinates"], (n, J, 2), lp, "image_coordinates", "iuf", "(N, 15, 2) pixels"
        )
        _check_shape(
            fl["real_world_coordinates"],
            (n, J, 3),
            lp,
            "real_world_coordinates",
            "f",
            "(N, 15, 3) float metres",
        )
        _check_shape(fl["segmentation"], (n, H, W), lp, "segmentation", "iu", f"(N, {H}, {W}) ints")

        # -- match ids between the two files
        dep_pos = _unique_index(dep_ids, dp)
        _unique_index(lab_ids, lp)
        missing_in_depth = [str(i) for i in lab_ids if str(i) not in dep_pos]
        extra_in_depth = sorted({str(i) for i in dep_ids} - {str(i) for i in lab_ids})
        if missing_in_depth or extra_in_depth:
            raise DataFormatError(
                f"ids do not match between {dp} and {lp} [id]: {len(missing_in_depth)} label ids "
                f"absent from the depth file (e.g. {missing_in_depth[:3]}), {len(extra_in_depth)} "
                f"depth ids absent from the labels (e.g. {extra_in_depth[:3]}); expected the "
                "same set of frame ids"
            )
        lab_to_dep = np.asarray([dep_pos[i] for i in lab_ids], dtype=np.int64)

        is_valid = _read(fl, "is_valid", lp).astype(bool)
        self.report = new_report(
            f"{dp} + {lp}",
            dataset="itop",
            view=self.view,
            split=self.split,
            frames_total=n,
            ids_reordered=bool(np.any(lab_to_dep != np.arange(n))),
        )
        keep = is_valid if self.valid_only else np.ones(n, dtype=bool)
        dropped = np.flatnonzero(~is_valid) if self.valid_only else np.zeros(0, np.int64)
        self.num_dropped_invalid = int(dropped.size)
        note_skip(
            self.report,
            "frames with is_valid == 0 (noisy labels)",
            example=None,
            count=self.num_dropped_invalid,
        )
        for k in dropped[:5]:
            self.report["skipped_examples"].setdefault(
                "frames with is_valid == 0 (noisy labels)", []
            ).append(str(lab_ids[k]))

        world = _read(fl, "real_world_coordinates", lp).astype(np.float32)
        nan_frames = np.flatnonzero(keep & ~np.all(np.isfinite(world), axis=(1, 2)))
        if nan_frames.size:
            k = int(nan_frames[0])
            raise DataFormatError(
                f"{lp} [real_world_coordinates]: {nan_frames.size} kept frame(s) have NaN or inf "
                f"coordinates (first: id {str(lab_ids[k])!r}, row {k}); expected finite metres"
            )
        if not keep.any():
            raise DataFormatError(
                f"{lp} [is_valid]: all {n} frames are invalid (is_valid == 0); nothing to read "
                "(pass valid_only=False to read them with every joint marked not valid)"
            )
        self._lab_idx = np.flatnonzero(keep)
        self._dep_idx = lab_to_dep[self._lab_idx]
        self.ids = lab_ids[self._lab_idx]
        self._is_valid = is_valid[self._lab_idx]
        self._joints3d = world_to_camera(world[self._lab_idx])
        check_joints_range(
            world[self._lab_idx],
            self._is_valid[:, None] & np.ones((1, J), bool),
            f"{lp} [real_world_coordinates]",
            units="metres (ITOP's unit)",
        )
        self._visible = _read(fl, "visible_joints", lp)[self._lab_idx].astype(bool)
        self._image_coords = _read(fl, "image_coordinates", lp).astype(np.float32)[self._lab_idx]
        self._joints2d, self._joint_ok, self._reproj = self._project()
        n_bad_z = int((~self._joint_ok & self._is_valid[:, None]).sum())
        note_skip(self.report, "valid-frame joints with z <= 0 (marked not valid)", count=n_bad_z)
        self.reprojection_error_px = _error_summary(self._reproj[self._is_valid])
        self.report.update(
            frames_kept=len(self._lab_idx),
            dropped_invalid=self.num_dropped_invalid,
            reprojection_error_px=self.reprojection_error_px,
            depth_pixels_sanitized=0,
        )
        log.info(
            "ITOP %s/%s: %d of %d frames kept, %d dropped as is_valid == 0; max reprojection "
            "error vs image_coordinates %.3g px",
            self.view,
            self.split,
            len(self._lab_idx),
            n,
            self.num_dropped_invalid,
            self.reprojection_error_px["max"],
        )
        log_report(self.report, "ITOP")

    def _project(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        j3 = self._joints3d
        ok = j3[..., 2] > 0
        ok &= self._is_valid[:, None]
        z = np.where(ok, j3[..., 2], 1.0)
        uv = np.stack(
            [
                self.camera.fx * j3[..., 0] / z + self.camera.cx,
                self.camera.fy * j3[..., 1] / z + self.camera.cy,
            ],
            axis=-1,
        ).astype(np.float32)
        uv = np.where(ok[..., None], uv, self._image_coords)
        err = np.linalg.norm(uv - self._image_coords, axis=-1)
        err = np.where(ok, err, np.nan)
        return uv, ok, err

    # -- h5 handles (reopened after fork, never pickled) ------------------------------
    def _files(self):
        if self._handles is None or self._pid != os.getpid():
            self._handles = (
                _open_h5(self.depth_path, DEPTH_KEYS),
                _open_h5(self.labels_path, LABEL_KEYS),
            )
            self._pid = os.getpid()
        return self._handles

    def close(self) -> None:
        """Close the h5 files (they reopen on the next access)."""
        if self._handles is not None and self._pid == os.getpid():
            for f in self._handles:
                f.close()
        self._handles = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_handles"] = None
        state["_pid"] = -1
        return state

    # -- frames (len, iteration, indexing and subsets: FrameSequence) ---------------
    def _frame(self, i: int) -> Frame:
        fd, fl = self._files()
        k_lab, k_dep = int(self._lab_idx[i]), int(self._dep_idx[i])
        fid = str(self.ids[i])
        raw = _read(fd, "data", self.depth_path, k_dep, f" (frame id {fid!r})")
        depth, n_bad = sanitize_depth(raw.astype(np.float32))
        check_depth_range(
            depth, "m", f"{self.depth_path} [data][{k_dep}] (frame id {fid!r})", float_input=True
        )
        if n_bad:
            self.report["depth_pixels_sanitized"] += n_bad
        mask = None
        if self.with_mask:
            seg = _read(fl, "segmentation", self.labels_path, k_lab, f" (frame id {fid!r})")
            mask = seg >= 0
        person_id = _person_id(fid)
        person = Person(
            joints3d=self._joints3d[i],
            joints2d=self._joints2d[i],
            visible=self._visible[i],
            mask=mask,
            valid=self._joint_ok[i].copy(),
            person_id=person_id,
        )
        meta = {
            "dataset": "itop",
            "id": fid,
            "frame_number": _frame_number(fid),
            "view": self.view,
            "split": self.split,
            "is_valid": bool(self._is_valid[i]),
            "source": str(self.depth_path),
            "labels": str(self.labels_path),
            "row": k_lab,
            "image_coordinates": self._image_coords[i].copy(),
            "reprojection_error_px": float(np.nanmax(self._reproj[i]))
            if np.any(np.isfinite(self._reproj[i]))
            else float("nan"),
            "depth_pixels_sanitized": n_bad,
        }
        return Frame(depth=depth, camera=self.camera, people=[person], meta=meta)

    # -- cheap whole-split accessors ----------------------------------------------------
    def joints3d(self) -> np.ndarray:
        """(N, 15, 3) float32 metres, camera frame, of all kept frames (no depth read)."""
        return self._joints3d.copy()

    def valid(self) -> np.ndarray:
        """(N, 15) bool joint validity of all kept frames."""
        return self._joint_ok.copy()

    def visible(self) -> np.ndarray:
        """(N, 15) bool ``visible_joints`` of all kept frames."""
        return self._visible.copy()

    def __repr__(self) -> str:
        return (
            f"ITOPDataset({self.view}/{self.split}: {len(self)} frames, "
            f"{self.num_dropped_invalid} invalid dropped)"
        )


def _view_split(path: Path) -> tuple[str, str]:
    parts = path.name.split("_")
    view = parts[1] if len(parts) > 2 and parts[1] in ITOP_VIEWS else "unknown"
    split = parts[2] if len(parts) > 3 and parts[2] in ITOP_SPLITS else "unknown"
    return view, split


def _unique_index(ids: np.ndarray, path: Path) -> dict[str, int]:
    pos = {str(v): i for i, v in enumerate(ids)}
    if len(pos) != len(ids):
        vals, counts = np.unique(ids, return_counts=True)
        dup = vals[counts > 1][:3].tolist()
        raise DataFormatError(f"{path} [id]: duplicated frame ids {dup}; expected unique ids")
    return pos


def _person_id(fid: str) -> int:
    head = fid.split("_", 1)[0]
    return int(head) if head.isdigit() else -1


def _frame_number(fid: str) -> int:
    tail = fid.split("_", 1)[-1]
    return int(tail) if tail.isdigit() else -1


def _error_summary(err: np.ndarray) -> dict[str, float]:
    e = err[np.isfinite(err)]
    if e.size == 0:
        return {"max": float("nan"), "mean": float("nan"), "median": float("nan"), "joints": 0}
    return {
        "max": float(e.max()),
        "mean": float(e.mean()),
        "median": float(np.median(e)),
        "joints": int(e.size),
    }
