"""UTD-MHAD (Chen, Jafari and Kehtarnavaz, ICIP 2015): Kinect v1 depth + skeleton sequences.

The dataset has 27 actions performed by 8 subjects, 4 trials each (861
sequences in the release, three corrupted ones removed). Every sequence is a
pair of MATLAB files, found in the release's ``Depth/`` and ``Skeleton/``
folders (or side by side):

* ``aA_sS_tT_depth.mat``: one variable ``d_depth`` (240, 320, T), whole
  millimetres, 0 = no reading. The release removed the background: only the
  person has readings. The files are MATLAB 5 (zlib-compressed) MAT-files
  whose variable is a MATLAB ``double`` array stored as ``uint16`` (MATLAB
  stores whole numbers in the smallest integer type), so
  ``scipy.io.loadmat`` returns ``uint16``; any integer type is accepted.
* ``aA_sS_tT_skeleton.mat``: one variable ``d_skel`` (20, 3, T), metres,
  MATLAB ``double`` holding the Kinect SDK's float32 values; the rows follow
  the Kinect SDK joint order of the release's ``Skeleton_joint_order.txt``
  (:data:`SDK_JOINT_NAMES`); columns are the SDK skeleton space's X, Y
  (up), Z (away from the sensor).

What this reader does (each convention checked against the 1,200 frames of
``../shared/real/utd_mhad_s1-4.npz``, which were mapped the same way; the
two sequences of ``../shared/real/utd_original/`` give identical depth and
joints, see ``tests/test_utd.py``):

* **Joints**: the 15 ITOP joints are picked from the 20 SDK joints by name
  (:data:`ITOP_FROM_SDK`: Head = head, Neck = shoulder_center, Torso = spine,
  Hands = hand, Feet = ankle, the rest by name) and converted to the OpenCV
  camera frame with ``(x, y, z) = (-X, -Y, Z)``: y flips because the SDK's y
  points up, x flips with the image (next point).
* **Handedness**: the Kinect v1 depth stream is mirrored: the SDK maps a
  joint to depth pixel ``u = 160 + f X / Z`` (Kinect for Windows SDK 1.x,
  ``NuiTransformSkeletonToDepthImage`` with the nominal 285.63 px focal
  length at 320x240), so the person's right side appears on the image's
  right. ITOP shows the person as a camera does (right side on the image's
  left), so the depth is flipped left-right about the principal point,
  ``u' = 320 - u`` (:func:`flip_depth`), and x is negated. Column 0 of the
  flipped image would come from the raw column 320, outside the image, so it
  is always 0 (the raw column 0 is dropped; with the background removed it
  is empty in the release).
* **One-frame lag**: the skeleton tracker runs one frame behind the depth
  stream: skeleton frame ``t`` matches depth frame ``t + 1``
  (:data:`SKELETON_LAG`). A sequence of T depth and T skeleton frames gives
  T - 1 frames: depth frame 0 has no skeleton (dropped) and skeleton frame
  T - 1 has no depth frame (dropped). Both are counted in ``report``. On the
  two sample sequences, lag 1 gives the reference mapping exactly (lag 0 is
  up to 12.5 cm off it) and puts the most projected joints on the person's
  pixels (95.9%, hands 87.1%; lag 0: 95.7%, 85.9%; lag 2: 94.9%, 82.8%).
* **Camera**: :data:`rposelib.camera.ITOP_XTION` (f = 285.71 px, c = (160,
  120)) by default, so real frames and the ITOP-trained models share one
  camera; the SDK's own constant (:data:`KINECT1_SDK_320`, f = 285.63 px)
  differs by 0.03% (< 0.05 px at the image border). ``joints2d`` is the
  projection of ``joints3d`` through the camera.
* **visible** is a heuristic (the release has no visibility labels): the
  joint projects into the image and, within :data:`VISIBLE_WINDOW_PX` pixels
  of its pixel, there is a depth reading not more than
  :data:`VISIBLE_NEAR_M` in front of the joint (no reading = off the
  silhouette; a much nearer reading = occluded). **valid** is False only for
  joints whose coordinates are not finite or have Z <= 0 (the SDK writes
  zeros for joints it does not track; the two sample sequences have none).
* **mask**: ``depth > 0`` (the background is removed, so every reading is
  the person).

Sources: UTD-MHAD page and paper (C. Chen, R. Jafari, N. Kehtarnavaz,
"UTD-MHAD: A Multimodal Dataset for Human Action Recognition Utilizing a
Depth Camera and a Wearable Inertial Sensor", ICIP 2015: actions, subjects,
trials, file names and variables); the release's ``Skeleton_joint_order.txt``;
the MathWorks "MAT-File Format" document (version 5 layout); Kinect for
Windows SDK 1.x documentation (skeleton space, skeleton-to-depth mapping).
"""

from __future__ import annotations

import logging
import re
import struct
import zipfile
import zlib
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io
from scipy.io.matlab import MatReadError

from rposelib.camera import ITOP_XTION, Camera
from rposelib.datasets.files import check_joints_range, log_report, new_report, note_skip
from rposelib.datasets.frame_sequence import FrameSequence
from rposelib.errors import DataFormatError, ValueRangeError, describe_array
from rposelib.frames import Frame, Person
from rposelib.skeleton import JOINT_NAMES, NUM_JOINTS

__all__ = [
    "MAPPED_NPZ_KEYS",
    "load_mapped_npz",
    "is_mapped_npz",
    "SDK_JOINT_NAMES",
    "ITOP_FROM_SDK",
    "SDK_TO_ITOP",
    "UTD_ACTIONS",
    "NUM_ACTIONS",
    "NUM_SUBJECTS",
    "NUM_TRIALS",
    "DEPTH_KEY",
    "SKELETON_KEY",
    "DEPTH_SHAPE",
    "SKELETON_LAG",
    "KINECT1_SDK_320",
    "VISIBLE_WINDOW_PX",
    "VISIBLE_NEAR_M",
    "utd_name",
    "parse_utd_name",
    "utd_partner",
    "find_utd_sequences",
    "is_utd_path",
    "sdk_to_camera",
    "camera_to_sdk",
    "flip_depth",
    "read_utd_depth",
    "read_utd_skeleton",
    "UTDDataset",
]

log = logging.getLogger(__name__)

#: The 20 Kinect SDK joints, in the rows' order of ``d_skel`` (``Skeleton_joint_order.txt``).
SDK_JOINT_NAMES: tuple[str, ...] = (
    "head",
    "shoulder_center",
    "spine",
    "hip_center",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "left_hand",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "right_hand",
    "left_hip",
    "left_knee",
    "left_ankle",
    "left_foot",
    "right_hip",
    "right_knee",
    "right_ankle",
    "right_foot",
)
#: ITOP-15 joint -> the SDK joint it is read from.
ITOP_FROM_SDK: dict[str, str] = {
    "Head": "head",
    "Neck": "shoulder_center",
    "R_Shoulder": "right_shoulder",
    "L_Shoulder": "left_shoulder",
    "R_Elbow": "right_elbow",
    "L_Elbow": "left_elbow",
    "R_Hand": "right_hand",
    "L_Hand": "left_hand",
    "Torso": "spine",
    "R_Hip": "right_hip",
    "L_Hip": "left_hip",
    "R_Knee": "right_knee",
    "L_Knee": "left_knee",
    "R_Foot": "right_ankle",
    "L_Foot": "left_ankle",
}
#: (15,) int: row of ``d_skel`` for each ITOP joint, in :data:`rposelib.skeleton.JOINT_NAMES` order.
SDK_TO_ITOP: np.ndarray = np.asarray(
    [SDK_JOINT_NAMES.index(ITOP_FROM_SDK[n]) for n in JOINT_NAMES], dtype=np.int64
)
#: The 27 actions (1-based number -> name), from the UTD-MHAD page.
UTD_ACTIONS: dict[int, str] = dict(
    enumerate(
        (
            "right arm swipe to the left",
            "right arm swipe to the right",
            "right hand wave",
            "two hand front clap",
            "right arm throw",
            "cross arms in the chest",
            "basketball shoot",
            "right hand draw x",
            "right hand draw circle (clockwise)",
            "right hand draw circle (counter clockwise)",
            "draw triangle",
            "bowling (right hand)",
            "front boxing",
            "baseball swing from right",
            "tennis right hand forehand swing",
            "arm curl (two arms)",
            "tennis serve",
            "two hand push",
            "right hand knock on door",
            "right hand catch an object",
            "right hand pick up and throw",
            "jogging in place",
            "walking in place",
            "sit to stand",
            "stand to sit",
            "forward lunge (left foot forward)",
            "squat (two arms stretch out)",
        ),
        start=1,
    )
)
NUM_ACTIONS = 27
NUM_SUBJECTS = 8
NUM_TRIALS = 4
DEPTH_KEY = "d_depth"
SKELETON_KEY = "d_skel"
#: (H, W) of a UTD-MHAD depth frame.
DEPTH_SHAPE = (240, 320)
#: Skeleton frame ``t`` pairs with depth frame ``t + SKELETON_LAG``.
SKELETON_LAG = 1
#: The Kinect v1 SDK's nominal depth intrinsics at 320x240 (f = 285.63 px, c = (160, 120)).
KINECT1_SDK_320 = Camera(285.63, 285.63, 160.0, 120.0, 320, 240, "kinect1_sdk_320")
#: Half-size of the window searched for a depth reading near a joint's pixel (pixels).
VISIBLE_WINDOW_PX = 2
#: A reading this much nearer than the joint (metres) means something hides the joint.
VISIBLE_NEAR_M = 0.30

_NAME_RE = re.compile(r"^a(\d+)_s(\d+)_t(\d+)_(depth|skeleton)\.mat$")
_FLIP_XY = np.array([-1.0, -1.0, 1.0], dtype=np.float32)
#: What scipy's MAT-file parser raises on damaged files (bit flips reach all of these).
_MAT_ERRORS = (
    ValueError,
    OSError,
    NotImplementedError,
    MatReadError,
    zlib.error,
    struct.error,
    TypeError,
    EOFError,
    IndexError,
    KeyError,
    AttributeError,
    UnicodeDecodeError,
    MemoryError,
    OverflowError,
)
# MAT-file v5 data-type codes of the real part -> numpy dtype (MathWorks "MAT-File Format").
_MI_DTYPES = {
    1: np.int8,
    2: np.uint8,
    3: np.int16,
    4: np.uint16,
    5: np.int32,
    6: np.uint32,
    7: np.float32,
    9: np.float64,
    12: np.int64,
    13: np.uint64,
}


# -- names and folders -----------------------------------------------------------------------------
def utd_name(action: int, subject: int, trial: int, kind: str) -> str:
    """The release's file name, e.g. ``utd_name(1, 2, 3, "depth") == "a1_s2_t3_depth.mat"``."""
    if kind not in ("depth", "skeleton"):
        raise ValueRangeError(f"kind must be 'depth' or 'skeleton', got {kind!r}")
    return f"a{int(action)}_s{int(subject)}_t{int(trial)}_{kind}.mat"


def parse_utd_name(path: str | Path) -> tuple[int, int, int, str] | None:
    """``(action, subject, trial, kind)`` of ``aA_sS_tT_{depth,skeleton}.mat``, else None."""
    m = _NAME_RE.match(Path(path).name)
    if m is None:
        return None
    return int(m.group(1)), int(m.group(2)), int(m.group(3)), m.group(4)


def utd_partner(path: str | Path) -> Path:
    """The other file of a sequence: the skeleton of a depth file or the depth of a skeleton.

    Looked up beside ``path``, then in the release's sibling folder (``Depth/``
    <-> ``Skeleton/``, any letter case).

    Raises:
        DataFormatError: ``path`` is not named ``aA_sS_tT_{depth,skeleton}.mat``
            or the partner is in neither place.
    """
    path = Path(path)
    parsed = parse_utd_name(path)
    if parsed is None:
        raise DataFormatError(
            f"{path}: not a UTD-MHAD file name; expected aA_sS_tT_depth.mat or "
            "aA_sS_tT_skeleton.mat"
        )
    a, s, t, kind = parsed
    other = "skeleton" if kind == "depth" else "depth"
    name = utd_name(a, s, t, other)
    candidates = [path.with_name(name)]
    parent = path.parent.parent
    if parent.is_dir():
        candidates += [
            d / name for d in sorted(parent.iterdir()) if d.is_dir() and d.name.lower() == other
        ]
    for c in candidates:
        if c.is_file():
            return c
    raise DataFormatError(
        f"{path}: its {other} file {name} is missing; looked in "
        f"{[str(c.parent) for c in candidates]} (a UTD-MHAD {kind} file needs its {other} file)"
    )


def _utd_files(folder: Path) -> list[Path]:
    files = [p for p in folder.glob("*.mat") if parse_utd_name(p)]
    files += [p for p in folder.glob("*/*.mat") if parse_utd_name(p)]
    return sorted(files)


def is_utd_path(path: str | Path) -> bool:
    """True for a UTD-MHAD ``.mat`` file name or a folder with such files (or one level below)."""
    p = Path(path)
    if p.is_file():
        return parse_utd_name(p) is not None
    return p.is_dir() and bool(_utd_files(p))


def find_utd_sequences(
    folder: str | Path, strict: bool = True, report: dict[str, Any] | None = None
) -> dict[tuple[int, int, int], tuple[Path, Path]]:
    """Pair the depth and skeleton files under ``folder`` (itself and one level of subfolders).

    Args:
        folder: a folder holding ``aA_sS_tT_{depth,skeleton}.mat`` files, side by
            side or in the release's ``Depth/`` and ``Skeleton/`` folders.
        strict: raise on a file without its partner (default); with False such
            files are skipped and counted in ``report``.
        report: a reader report to count skips in.

    Returns:
        ``{(action, subject, trial): (depth_path, skeleton_path)}``, sorted by key.

    Raises:
        DataFormatError: no such folder, no UTD-MHAD file, the same sequence
            twice, or (strict) a depth file without its skeleton or the reverse.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise DataFormatError(f"{folder}: no such folder (expected a UTD-MHAD folder)")
    found: dict[str, dict[tuple[int, int, int], Path]] = {"depth": {}, "skeleton": {}}
    for p in _utd_files(folder):
        a, s, t, kind = parse_utd_name(p)  # type: ignore[misc]
        key = (a, s, t)
        if key in found[kind]:
            raise DataFormatError(
                f"{folder}: sequence a{a}_s{s}_t{t} has two {kind} files, {found[kind][key]} and "
                f"{p}; expected one"
            )
        found[kind][key] = p
    if not found["depth"] and not found["skeleton"]:
        raise DataFormatError(
            f"{folder}: no UTD-MHAD file (aA_sS_tT_depth.mat / aA_sS_tT_skeleton.mat) in it or "
            "its subfolders"
        )
    out = {}
    for kind, other in (("depth", "skeleton"), ("skeleton", "depth")):
        lonely = sorted(set(found[kind]) - set(found[other]))
        if lonely and strict:
            k = lonely[0]
            raise DataFormatError(
                f"{found[kind][k]}: its {other} file {utd_name(*k, other)} is missing under "
                f"{folder} ({len(lonely)} {kind} file(s) without their {other} file); "
                "expected pairs (pass strict=False to skip them)"
            )
        if report is not None:
            for k in lonely:
                note_skip(report, f"{kind} files without their {other} file", found[kind][k].name)
    for key in sorted(set(found["depth"]) & set(found["skeleton"])):
        out[key] = (found["depth"][key], found["skeleton"][key])
    return out


# -- coordinate and image conventions --------------------------------------------------------------
def sdk_to_camera(skel: np.ndarray) -> np.ndarray:
    """Kinect SDK joints ``(..., 20, 3)`` (X, Y up, Z; m) -> ITOP-15 camera frame ``(..., 15, 3)``.

    Picks :data:`SDK_TO_ITOP` and applies ``(x, y, z) = (-X, -Y, Z)`` (OpenCV
    frame, y down, with the left-right flip of :func:`flip_depth`). float32.
    """
    a = np.asarray(skel)
    if a.ndim < 2 or a.shape[-2:] != (len(SDK_JOINT_NAMES), 3):
        raise ValueRangeError(f"SDK joints have {describe_array(a)}, expected (..., 20, 3)")
    return (a[..., SDK_TO_ITOP, :].astype(np.float32) * _FLIP_XY).astype(np.float32)


def camera_to_sdk(points: np.ndarray) -> np.ndarray:
    """Camera-frame points ``(..., 3)`` -> Kinect SDK axes ``(X, Y, Z) = (-x, -y, z)``, float32.

    The axis part of :func:`sdk_to_camera` undone (the flip is its own inverse).
    """
    a = np.asarray(points, dtype=np.float32)
    if a.ndim < 1 or a.shape[-1] != 3:
        raise ValueRangeError(f"points have {describe_array(a)}, expected (..., 3)")
    return (a * _FLIP_XY).astype(np.float32)


def flip_depth(depth: np.ndarray) -> np.ndarray:
    """Mirror (H, W) about the principal point ``c_x = W / 2``: ``out[:, u] = in[:, W - u]``.

    ``out[:, 0]`` has no source column and is 0; ``in[:, 0]`` is dropped. The
    flip is its own inverse on columns 1..W-1. Same dtype as the input.
    """
    d = np.asarray(depth)
    if d.ndim != 2:
        raise ValueRangeError(f"depth has {describe_array(d)}, expected (H, W)")
    out = np.zeros_like(d)
    out[:, 1:] = d[:, :0:-1]
    return out


# -- MAT-files -------------------------------------------------------------------------------------
def _peek_mat5(path: Path) -> tuple[str, tuple[int, ...], np.dtype | None] | None:
    """Name, dims and stored dtype of the first variable of a v5 MAT-file without reading its data.

    Returns None when the file is not the little-endian compressed v5 layout of
    the release (the caller then asks scipy). Raises DataFormatError for an
    empty, truncated or MATLAB 7.3 file.
    """
    with open(path, "rb") as f:
        head = f.read(136)
        if len(head) == 0:
            raise DataFormatError(f"{path}: empty file (0 bytes); expected a MATLAB 5 MAT-file")
        if head.startswith(b"\x89HDF") or head.startswith(b"MATLAB 7.3"):
            raise DataFormatError(
                f"{path}: a MATLAB 7.3 (HDF5) MAT-file; the UTD-MHAD release uses MATLAB 5 "
                "MAT-files (re-save with save(..., '-v7'))"
            )
        if len(head) < 136:
            raise DataFormatError(
                f"{path}: truncated ({len(head)} bytes); expected a MATLAB 5 MAT-file "
                "(128-byte header and at least one variable)"
            )
        if head[126:128] != b"IM" or not head.startswith(b"MATLAB 5.0"):
            return None
        typ, nbytes = struct.unpack("<II", head[128:136])
        if typ != 15:  # not miCOMPRESSED
            return None
        size = path.stat().st_size
        if size < 136 + nbytes:
            raise DataFormatError(
                f"{path}: truncated ({size} bytes, its first variable needs {136 + nbytes}); "
                "expected a complete MATLAB 5 MAT-file"
            )
        try:
            raw = zlib.decompressobj().decompress(f.read(min(nbytes, 4096)), 512)
        except zlib.error as exc:
            raise DataFormatError(
                f"{path}: not a readable MATLAB 5 MAT-file (its compressed variable is damaged: "
                f"{exc})"
            ) from None
    try:
        t, _ = struct.unpack("<II", raw[:8])
        if t != 14:  # miMATRIX
            return None
        o = 8
        t, n = struct.unpack("<II", raw[o : o + 8])  # array flags
        if t != 6 or n != 8:
            return None
        o += 16
        t, n = struct.unpack("<II", raw[o : o + 8])  # dimensions
        if t != 5:
            return None
        dims = struct.unpack(f"<{n // 4}i", raw[o + 8 : o + 8 + n])
        o += 8 + n + (-n) % 8
        t, n = struct.unpack("<II", raw[o : o + 8])  # name (maybe a small element)
        if t >> 16:
            n, t = t >> 16, t & 0xFFFF
            name = raw[o + 4 : o + 4 + n].decode("ascii")
            o += 8
        else:
            name = raw[o + 8 : o + 8 + n].decode("ascii")
            o += 8 + n + (-n) % 8
        t, _ = struct.unpack("<II", raw[o : o + 8])  # real part
        if t >> 16:
            t &= 0xFFFF
    except (struct.error, UnicodeDecodeError):
        return None
    dt = _MI_DTYPES.get(t)
    return name, tuple(int(d) for d in dims), (np.dtype(dt) if dt is not None else None)


def _mat_variables(path: Path, key: str) -> dict[str, tuple[tuple[int, ...], np.dtype | None]]:
    """``{name: (shape, dtype or None)}`` of a MAT-file, cheaply (raises DataFormatError).

    When ``key`` is the file's first variable (the release's files hold one)
    only the header is read; otherwise scipy lists every variable.
    """
    if not path.is_file():
        raise DataFormatError(f"{path}: no such file (expected a UTD-MHAD .mat file)")
    peek = _peek_mat5(path)
    if peek is not None and peek[0] == key:
        return {peek[0]: (peek[1], peek[2])}
    try:
        return {name: (tuple(shape), None) for name, shape, _ in scipy.io.whosmat(path)}
    except _MAT_ERRORS as exc:
        raise DataFormatError(f"{path}: not a readable MATLAB 5 MAT-file ({exc})") from exc


def _load_var(path: Path, key: str) -> np.ndarray:
    if not path.is_file():
        raise DataFormatError(f"{path}: no such file (expected a UTD-MHAD .mat file)")
    _peek_mat5(path)  # clear errors for empty / truncated / v7.3 files
    try:
        mat = scipy.io.loadmat(path)
    except _MAT_ERRORS as exc:
        raise DataFormatError(f"{path}: not a readable MATLAB 5 MAT-file ({exc})") from exc
    if key not in mat:
        found = sorted(k for k in mat if not k.startswith("__"))
        raise DataFormatError(f"{path}: missing key {key!r}; found keys {found}")
    return np.asarray(mat[key])


def _check_depth(shape: tuple[int, ...], dtype: np.dtype | None, path: Path) -> int:
    H, W = DEPTH_SHAPE
    if len(shape) == 2 and tuple(shape) == (H, W):
        raise DataFormatError(
            f"{path} [{DEPTH_KEY}]: has shape {tuple(shape)} (a single frame); expected "
            f"({H}, {W}, T) millimetres with T >= 2 (the one-frame skeleton lag needs two)"
        )
    if len(shape) != 3 or tuple(shape[:2]) != (H, W):
        raise DataFormatError(
            f"{path} [{DEPTH_KEY}]: has shape {tuple(shape)}"
            + (f" {dtype}" if dtype is not None else "")
            + f"; expected ({H}, {W}, T) uint16 millimetres"
        )
    if int(shape[2]) < 1 + SKELETON_LAG:
        raise DataFormatError(
            f"{path} [{DEPTH_KEY}]: has shape {tuple(shape)}, {shape[2]} frame(s); expected "
            f"({H}, {W}, T) with T >= {1 + SKELETON_LAG} (the one-frame skeleton lag needs two)"
        )
    if dtype is not None and dtype.kind not in "ui":
        raise DataFormatError(
            f"{path} [{DEPTH_KEY}]: has dtype {dtype}; expected uint16 millimetres (whole numbers, "
            "as in the release)"
        )
    return int(shape[2])


def _check_skeleton(shape: tuple[int, ...], dtype: np.dtype | None, path: Path) -> int:
    J = len(SDK_JOINT_NAMES)
    if len(shape) == 2 and tuple(shape) == (J, 3):
        raise DataFormatError(
            f"{path} [{SKELETON_KEY}]: has shape {tuple(shape)} (a single frame); expected "
            f"({J}, 3, T) metres with T >= 2"
        )
    if len(shape) != 3 or tuple(shape[:2]) != (J, 3):
        raise DataFormatError(
            f"{path} [{SKELETON_KEY}]: has shape {tuple(shape)}"
            + (f" {dtype}" if dtype is not None else "")
            + f"; expected ({J}, 3, T) float metres in the Kinect SDK joint order"
        )
    if int(shape[2]) < 1 + SKELETON_LAG:
        raise DataFormatError(
            f"{path} [{SKELETON_KEY}]: has shape {tuple(shape)}, {shape[2]} frame(s); expected "
            f"({J}, 3, T) with T >= {1 + SKELETON_LAG}"
        )
    if dtype is not None and dtype.kind != "f":
        raise DataFormatError(
            f"{path} [{SKELETON_KEY}]: has dtype {dtype}; expected float (double) metres"
        )
    return int(shape[2])


def read_utd_depth(path: str | Path) -> np.ndarray:
    """``d_depth`` of ``aA_sS_tT_depth.mat``: (240, 320, T) integer mm as stored (raw, unflipped).

    Raises:
        DataFormatError: unreadable or empty file, missing ``d_depth``, shape
            other than (240, 320, T >= 2), non-integer dtype or negative values.
    """
    path = Path(path)
    d = _load_var(path, DEPTH_KEY)
    _check_depth(d.shape, d.dtype, path)
    if d.dtype.kind == "i" and d.size and int(d.min()) < 0:
        raise DataFormatError(
            f"{path} [{DEPTH_KEY}]: has negative values (min {int(d.min())}); expected "
            "millimetres >= 0"
        )
    return d


def read_utd_skeleton(path: str | Path) -> np.ndarray:
    """``d_skel`` of ``aA_sS_tT_skeleton.mat``: (20, 3, T) float64 metres, Kinect SDK order/axes.

    Raises:
        DataFormatError: unreadable or empty file, missing ``d_skel``, shape
            other than (20, 3, T >= 2) or non-float dtype.
    """
    path = Path(path)
    s = _load_var(path, SKELETON_KEY)
    _check_skeleton(s.shape, s.dtype, path)
    return np.asarray(s, dtype=np.float64)


def _depth_frames(path: Path) -> tuple[int, np.dtype | None]:
    vars_ = _mat_variables(path, DEPTH_KEY)
    if DEPTH_KEY not in vars_:
        raise DataFormatError(f"{path}: missing key {DEPTH_KEY!r}; found keys {sorted(vars_)}")
    shape, dtype = vars_[DEPTH_KEY]
    return _check_depth(shape, dtype, path), dtype


# -- the dataset -----------------------------------------------------------------------------------
def _check_ids(name: str, values: Iterable[int] | None, top: int) -> set[int] | None:
    if values is None:
        return None
    out = {int(v) for v in values}
    bad = sorted(v for v in out if not 1 <= v <= top)
    if bad:
        raise ValueRangeError(f"UTD-MHAD {name} must be in 1..{top}, got {bad}")
    return out


class UTDDataset(FrameSequence):
    """UTD-MHAD sequences as a torch Dataset of :class:`Frame` (one person each).

    The skeleton files (a few kB each) are read and checked at construction;
    of each depth file only the header is read then (its name, shape and stored
    type), and the whole file (~7 MB decompressed) is loaded when one of its
    frames is requested; the ``cache_size`` most recent sequences stay loaded.

    Args:
        sequences: ``(depth_mat, skeleton_mat)`` pairs, in the order wanted.
        camera: the intrinsics (default the ITOP Xtion preset; see the module
            docstring); its image size must be 240x320.
        cache_size: depth sequences kept decoded, >= 1.

    Each item is a Frame with depth (240, 320) float32 metres (the raw
    millimetres flipped left-right, :func:`flip_depth`, then / 1000) and one
    Person: joints3d (15, 3) float32 metres in the camera frame
    (:func:`sdk_to_camera` of the skeleton frame one before the depth frame),
    joints2d their projection through ``camera``, visible and valid as in the
    module docstring, mask ``depth > 0`` and person_id the subject. ``meta``:
    ``source`` ``"utd_mhad"``, ``dataset`` ``"utd_mhad"``, ``id``
    ``"aA_sS_tT:k"`` (as in ``utd_mhad_s1-4.npz``), ``action``,
    ``action_name``, ``subject``, ``trial``, ``depth_frame`` k (0-based, 1..T-1),
    ``skeleton_frame`` k - 1, ``depth_file``, ``skeleton_file``.

    Attributes:
        ids: (N,) str frame ids. keys: the (action, subject, trial) of each sequence.
        report: what was read and skipped (the lag's two unpaired frames per sequence, ...).

    Raises:
        DataFormatError: a missing or unreadable file, a missing key, a wrong
            shape or dtype, different T in the two files of a sequence, file
            names of different sequences in one pair. A depth file's dtype is
            known from its header in the release's layout; in other layouts it
            is checked when the file is first loaded.
    """

    _label = "UTD-MHAD"
    _row_fields = ("_seq", "_k", "ids")

    def __init__(
        self,
        sequences: Sequence[tuple[str | Path, str | Path]],
        *,
        camera: Camera = ITOP_XTION,
        cache_size: int = 2,
        report: dict[str, Any] | None = None,
    ) -> None:
        if camera.shape != DEPTH_SHAPE:
            raise ValueRangeError(
                f"camera {camera.name!r} has (H, W) = {camera.shape}; UTD-MHAD frames are "
                f"{DEPTH_SHAPE}"
            )
        if int(cache_size) < 1:
            raise ValueRangeError(f"cache_size must be >= 1, got {cache_size}")
        self.camera = camera
        self.cache_size = int(cache_size)
        self._cache: dict[int, np.ndarray] = {}
        pairs = [(Path(d), Path(s)) for d, s in sequences]
        if not pairs:
            raise DataFormatError("UTDDataset: no sequences; expected (depth, skeleton) pairs")
        src = str(pairs[0][0].parent) if len(pairs) > 1 else f"{pairs[0][0]} + {pairs[0][1].name}"
        self.report = report if report is not None else new_report(src)
        self.report.update(dataset="utd_mhad", sequences=len(pairs))
        self.depth_paths, self.skeleton_paths, self.keys = [], [], []
        self._joints, self._valid, self._T = [], [], []
        seq_idx, frame_k = [], []
        n_bad_joints = 0
        for i, (dp, sp) in enumerate(pairs):
            key = _pair_key(dp, sp)
            T_depth, _ = _depth_frames(dp)
            skel = read_utd_skeleton(sp)
            T = int(skel.shape[2])
            if T != T_depth:
                raise DataFormatError(
                    f"{dp} [{DEPTH_KEY}] has {T_depth} frames but {sp} [{SKELETON_KEY}] has {T}; "
                    "expected the same T in both files of a sequence"
                )
            j3, ok = _map_skeleton(skel)
            check_joints_range(j3, ok, f"{sp} [{SKELETON_KEY}]", units="metres (the release's)")
            n_bad_joints += int((~ok[: T - SKELETON_LAG]).sum())
            self.depth_paths.append(dp)
            self.skeleton_paths.append(sp)
            self.keys.append(key)
            self._joints.append(j3)
            self._valid.append(ok)
            self._T.append(T)
            ks = np.arange(SKELETON_LAG, T, dtype=np.int64)
            seq_idx.append(np.full(ks.size, i, dtype=np.int64))
            frame_k.append(ks)
        self._seq = np.concatenate(seq_idx)
        self._k = np.concatenate(frame_k)
        self.ids = np.asarray(
            [_frame_id(self.keys[s], int(k)) for s, k in zip(self._seq, self._k, strict=True)]
        )
        n_seq = len(pairs)
        note_skip(
            self.report,
            "first depth frame of each sequence (no skeleton: the tracker lags one frame)",
            count=n_seq * SKELETON_LAG,
        )
        note_skip(
            self.report,
            "last skeleton frame of each sequence (its depth frame would be frame T)",
            count=n_seq * SKELETON_LAG,
        )
        note_skip(self.report, "joints not finite or Z <= 0 (marked not valid)", count=n_bad_joints)
        self.report.update(
            frames_total=int(sum(self._T)),
            frames_kept=len(self._seq),
            skeleton_lag=SKELETON_LAG,
            depth_pixels_sanitized=0,
        )
        log.info(
            "UTD-MHAD: %d sequences, %d frames (depth frame k with skeleton frame k - %d)",
            n_seq,
            len(self._seq),
            SKELETON_LAG,
        )
        log_report(self.report, "UTD-MHAD")

    @classmethod
    def from_pair(
        cls, depth_mat: str | Path, skeleton_mat: str | Path, **kwargs: Any
    ) -> UTDDataset:
        """One sequence: ``aA_sS_tT_depth.mat`` and its ``aA_sS_tT_skeleton.mat``."""
        return cls([(depth_mat, skeleton_mat)], **kwargs)

    @classmethod
    def from_file(cls, path: str | Path, **kwargs: Any) -> UTDDataset:
        """One sequence from either of its files; the other is found by :func:`utd_partner`."""
        path = Path(path)
        if not path.is_file():
            raise DataFormatError(f"{path}: no such file (expected a UTD-MHAD .mat file)")
        other = utd_partner(path)
        parsed = parse_utd_name(path)
        assert parsed is not None  # utd_partner checked the name
        pair = (path, other) if parsed[3] == "depth" else (other, path)
        return cls([pair], **kwargs)

    @classmethod
    def from_folder(
        cls,
        folder: str | Path,
        subjects: Iterable[int] | None = None,
        actions: Iterable[int] | None = None,
        trials: Iterable[int] | None = None,
        *,
        strict: bool = True,
        **kwargs: Any,
    ) -> UTDDataset:
        """Every sequence under ``folder`` (see :func:`find_utd_sequences`), optionally filtered.

        Args:
            folder: the release's folder (with ``Depth/`` and ``Skeleton/``) or a
                folder with both kinds of files side by side.
            subjects, actions, trials: keep only these (1-based numbers; None = all).
            strict: a file without its partner raises (default) or is skipped and reported.

        Raises:
            ValueRangeError: a filter value outside 1..8 / 1..27 / 1..4.
            DataFormatError: see :func:`find_utd_sequences` and the class; also
                when the filters leave no sequence.
        """
        sub = _check_ids("subjects", subjects, NUM_SUBJECTS)
        act = _check_ids("actions", actions, NUM_ACTIONS)
        tri = _check_ids("trials", trials, NUM_TRIALS)
        report = new_report(folder)
        found = find_utd_sequences(folder, strict=strict, report=report)
        keep = [
            key
            for key in found
            if (act is None or key[0] in act)
            and (sub is None or key[1] in sub)
            and (tri is None or key[2] in tri)
        ]
        report["sequences_found"] = len(found)
        report["sequences_filtered_out"] = len(found) - len(keep)
        if not keep:
            raise DataFormatError(
                f"{folder}: none of its {len(found)} UTD-MHAD sequences has subjects "
                f"{_fmt(sub)}, actions {_fmt(act)}, trials {_fmt(tri)}"
            )
        return cls([found[k] for k in keep], report=report, **kwargs)

    # -- frames (len, iteration and indexing: FrameSequence) ------------------------------------
    def _subset(self, idx: np.ndarray) -> UTDDataset:
        new = super()._subset(idx)
        new._cache = {}  # a sub-dataset decodes its own depth files
        return new

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_cache"] = {}
        return state

    def _depth(self, s: int) -> np.ndarray:
        if s in self._cache:
            d = self._cache.pop(s)
        else:
            path = self.depth_paths[s]
            d = read_utd_depth(path)
            if int(d.shape[2]) != self._T[s]:
                raise DataFormatError(
                    f"{path} [{DEPTH_KEY}]: has {d.shape[2]} frames now, {self._T[s]} when opened"
                )
            while len(self._cache) >= self.cache_size:
                self._cache.pop(next(iter(self._cache)))
        self._cache[s] = d  # most recent last
        return d

    def _frame(self, i: int) -> Frame:
        s, k = int(self._seq[i]), int(self._k[i])
        raw = self._depth(s)[:, :, k]
        depth = flip_depth(np.asarray(raw)).astype(np.float32) / np.float32(1000.0)
        t = k - SKELETON_LAG
        j3 = self._joints[s][t]
        ok = self._valid[s][t]
        z = np.where(ok, j3[:, 2], 1.0)
        uv, _ = self.camera.project(np.where(ok[:, None], j3, np.array([0.0, 0.0, 1.0])))
        uv = np.where(ok[:, None], uv, 0.0).astype(np.float32)
        vis = _visible(depth, uv, z, ok)
        a, subj, trial = self.keys[s]
        person = Person(
            joints3d=j3,
            joints2d=uv,
            visible=vis,
            mask=depth > 0,
            valid=ok.copy(),
            person_id=subj,
        )
        meta = {
            "source": "utd_mhad",
            "dataset": "utd_mhad",
            "id": str(self.ids[i]),
            "action": a,
            "action_name": UTD_ACTIONS.get(a, "unknown"),
            "subject": subj,
            "trial": trial,
            "depth_frame": k,
            "skeleton_frame": t,
            "depth_file": str(self.depth_paths[s]),
            "skeleton_file": str(self.skeleton_paths[s]),
        }
        return Frame(depth=depth, camera=self.camera, people=[person], meta=meta)

    # -- cheap whole-dataset accessors (no depth read) ------------------------------------------
    def joints3d(self) -> np.ndarray:
        """(N, 15, 3) float32 metres, camera frame, of every frame (invalid joints are 0)."""
        return self._gather(self._joints, (NUM_JOINTS, 3), np.float32)

    def valid(self) -> np.ndarray:
        """(N, 15) bool joint validity of every frame."""
        return self._gather(self._valid, (NUM_JOINTS,), bool)

    def _gather(self, per_seq: list[np.ndarray], tail: tuple[int, ...], dtype: Any) -> np.ndarray:
        out = np.zeros((len(self), *tail), dtype=dtype)
        for s in np.unique(self._seq):
            m = self._seq == s
            out[m] = per_seq[int(s)][self._k[m] - SKELETON_LAG]
        return out

    def sequence_keys(self) -> list[tuple[int, int, int]]:
        """The (action, subject, trial) of the sequences that have frames here, in order."""
        return [self.keys[int(s)] for s in np.unique(self._seq)]

    def subjects(self) -> np.ndarray:
        """(N,) int subject of every frame."""
        return np.asarray([self.keys[int(s)][1] for s in self._seq], dtype=np.int64)

    def actions(self) -> np.ndarray:
        """(N,) int action of every frame."""
        return np.asarray([self.keys[int(s)][0] for s in self._seq], dtype=np.int64)

    def __repr__(self) -> str:
        n_seq = len(np.unique(self._seq))
        return f"UTDDataset({n_seq} sequences, {len(self)} frames)"


def _pair_key(dp: Path, sp: Path) -> tuple[int, int, int]:
    pd, ps = parse_utd_name(dp), parse_utd_name(sp)
    if pd is not None and pd[3] != "depth":
        raise DataFormatError(f"{dp}: named as a skeleton file but given as the depth file")
    if ps is not None and ps[3] != "skeleton":
        raise DataFormatError(f"{sp}: named as a depth file but given as the skeleton file")
    if pd is not None and ps is not None and pd[:3] != ps[:3]:
        raise DataFormatError(
            f"{dp} and {sp} are files of different sequences; expected the same aA_sS_tT"
        )
    key = pd or ps
    return (key[0], key[1], key[2]) if key is not None else (-1, -1, -1)


def _map_skeleton(skel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(20, 3, T) SDK -> ((T, 15, 3) float32 camera frame, (T, 15) valid); invalid joints are 0."""
    frames = np.moveaxis(skel, 2, 0)  # (T, 20, 3)
    j3 = sdk_to_camera(np.nan_to_num(frames, nan=0.0, posinf=0.0, neginf=0.0))
    raw = frames[:, SDK_TO_ITOP, :]
    ok = np.all(np.isfinite(raw), axis=-1) & (np.nan_to_num(raw[..., 2]) > 0)
    j3[~ok] = 0.0
    return j3, ok


def _visible(depth: np.ndarray, uv: np.ndarray, z: np.ndarray, ok: np.ndarray) -> np.ndarray:
    H, W = depth.shape
    r = VISIBLE_WINDOW_PX
    u = np.floor(uv[:, 0] + 0.5).astype(np.int64)
    v = np.floor(uv[:, 1] + 0.5).astype(np.int64)
    inside = ok & (u >= 0) & (u < W) & (v >= 0) & (v < H)
    pad = np.pad(depth, r)
    du = np.arange(2 * r + 1)
    uu = np.clip(u, 0, W - 1)[:, None, None] + du[None, None, :]
    vv = np.clip(v, 0, H - 1)[:, None, None] + du[None, :, None]
    win = pad[vv, uu]  # (J, 2r+1, 2r+1)
    seen = (win > 0) & (win >= z[:, None, None] - VISIBLE_NEAR_M)
    return inside & seen.any(axis=(1, 2))


def _frame_id(key: tuple[int, int, int], k: int) -> str:
    a, s, t = key
    return f"a{a}_s{s}_t{t}:{k}"


def _fmt(v: set[int] | None) -> str:
    return "all" if v is None else str(sorted(v))


#: Arrays of the mapped layout (``../shared/real/utd_mhad_s1-4.npz``, see its README).
MAPPED_NPZ_KEYS = ("depth_mm", "joints3d", "frame")
_ID = re.compile(r"^a(\d+)_s(\d+)_t(\d+):(\d+)$")


def is_mapped_npz(path: str | Path) -> bool:
    """True for an ``.npz`` file holding :data:`MAPPED_NPZ_KEYS` (read from its zip index)."""
    path = Path(path)
    if path.suffix != ".npz" or not path.is_file():
        return False
    try:
        with zipfile.ZipFile(path) as z:
            names = {n.removesuffix(".npy") for n in z.namelist()}
    except (OSError, zipfile.BadZipFile):
        return False
    return set(MAPPED_NPZ_KEYS) <= names


def load_mapped_npz(
    path: str | Path,
    subjects: Iterable[int] | None = None,
    *,
    camera: Camera = ITOP_XTION,
) -> list[Frame]:
    """Frames of UTD-MHAD already mapped to ITOP-15 (the layout of ``utd_mhad_s1-4.npz``).

    The layout: ``depth_mm`` (N, 240, 320) uint16 millimetres (flipped as
    :func:`flip_depth` does), ``joints3d`` (N, 15, 3) float32 metres in the camera
    frame, ``frame`` (N,) ids ``aA_sS_tT:k``. Each frame gets the same Person as
    :class:`UTDDataset` gives (joints2d the projection through ``camera``,
    visibility by the same heuristic, mask ``depth > 0``, valid = finite with z > 0)
    and ``meta`` ``source`` / ``dataset`` ``"utd_mhad"``, ``id``, ``action``,
    ``action_name``, ``subject``, ``trial``, ``depth_frame``, ``file``.

    Args:
        path: the ``.npz`` file.
        subjects: keep only these subjects (1-8; default all).
        camera: intrinsics (240x320).

    Raises:
        DataFormatError: unreadable file, a missing array, wrong shapes or dtypes, a bad id.
    """
    path = Path(path)
    keep = _check_ids("subjects", subjects, NUM_SUBJECTS)
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in MAPPED_NPZ_KEYS if k not in z.files]
            if missing:
                raise DataFormatError(
                    f"{path}: no {missing} array(s); a mapped UTD-MHAD file holds "
                    f"{list(MAPPED_NPZ_KEYS)}, found {sorted(z.files)}"
                )
            depth_mm, joints, ids = z["depth_mm"], z["joints3d"], z["frame"]
    except DataFormatError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise DataFormatError(f"{path}: cannot read it as a mapped UTD-MHAD .npz ({exc})") from exc
    n = len(ids)
    if depth_mm.shape != (n, *DEPTH_SHAPE) or not np.issubdtype(depth_mm.dtype, np.integer):
        raise DataFormatError(
            f"{path}: depth_mm has shape {depth_mm.shape} dtype {depth_mm.dtype}, expected "
            f"({n}, {DEPTH_SHAPE[0]}, {DEPTH_SHAPE[1]}) integer millimetres"
        )
    if joints.shape != (n, NUM_JOINTS, 3) or not np.issubdtype(joints.dtype, np.floating):
        raise DataFormatError(
            f"{path}: joints3d has shape {joints.shape} dtype {joints.dtype}, expected "
            f"({n}, {NUM_JOINTS}, 3) float metres"
        )
    frames = []
    for i in range(n):
        m = _ID.match(str(ids[i]))
        if m is None:
            raise DataFormatError(f"{path}: frame[{i}] = {str(ids[i])!r}, expected 'aA_sS_tT:k'")
        a, subj, trial, k = (int(g) for g in m.groups())
        if keep is not None and subj not in keep:
            continue
        j3 = joints[i].astype(np.float32)
        ok = np.all(np.isfinite(j3), axis=-1) & (np.nan_to_num(j3[:, 2]) > 0)
        j3 = np.where(ok[:, None], j3, 0.0).astype(np.float32)
        depth = depth_mm[i].astype(np.float32) / np.float32(1000.0)
        uv = np.zeros((NUM_JOINTS, 2), np.float32)
        if ok.any():
            uv[ok] = camera.project(j3[ok])[0]
        vis = _visible(depth, uv, j3[:, 2], ok)
        person = Person(
            joints3d=j3, joints2d=uv, visible=vis, mask=depth > 0, valid=ok, person_id=subj
        )
        meta = {
            "source": "utd_mhad",
            "dataset": "utd_mhad",
            "id": str(ids[i]),
            "action": a,
            "action_name": UTD_ACTIONS.get(a, "unknown"),
            "subject": subj,
            "trial": trial,
            "depth_frame": k,
            "file": str(path),
        }
        frames.append(Frame(depth=depth, camera=camera, people=[person], meta=meta))
    return frames
