"""CMU Panoptic Studio, Kinect v2 depth ("Kinoptic"): multi-person depth frames with 3D bodies.

Sequence folder, as the panoptic-toolbox downloads and reads it
(``scripts/getData_kinoptic.sh``, ``matlab/demo_kinoptic_gen_ptcloud.m``)::

    <seq>/kinect_shared_depth/KINECTNODE{1..10}/depthdata.dat
    <seq>/kcalibration_<seq>.json     per sensor: K_depth, M_depth, distCoeffs_depth,
                                      K_color, M_color, distCoeffs_color, M_world2sensor, ...
    <seq>/ksynctables_<seq>.json      kinect.{depth,color}.KINECTNODE<k>.univ_time
    <seq>/synctables_<seq>.json       hd.univ_time (and vga)
    <seq>/calibration_<seq>.json      cameras[] with name "50_<kk>" for Kinect colour k: K, R, t
    <seq>/hdPose3d_stage1_coco19/body3DScene_<hd:08d>.json
                                      {"bodies": [{"id", "joints19": [x, y, z, c] * 19}]}

(The download script fetches ``kcalibration``/``synctables``/``ksynctables``
from the server's ``kinect_shared_depth/`` folder and saves them at the
sequence root with the ``_<seq>`` suffix; ``README_kinoptic.md`` also shows
``kinect_shared_depth/ksynctables.json``, which this reader accepts too.)

Facts and where they come from (panoptic-toolbox unless stated):

* **depthdata.dat**: raw uint16 frames of 512x424 stored one after another,
  each row-major with 512 values per row; frame ``i`` (0-based) starts at byte
  ``2*512*424*i``; after reading, each frame is flipped left-right
  (``matlab/kinoptic-tools/readDepthIndex_1basedIdx.m``). Values are
  millimetres (``unproject.m`` multiplies by 0.001 to get metres). This reader
  memory-maps the file and flips each frame as it is read.
* **Calibration chain** (``demo_kinoptic_gen_ptcloud.m``, ``unprojectDepth_release.m``,
  ``unproject.m``): a depth pixel is unprojected with ``K_depth`` and the
  first five ``distCoeffs_depth`` (OpenCV order k1, k2, p1, p2, k3, undistorted
  iteratively), scaled by 0.001 to metres, then taken to the "Kinect local"
  frame with ``inv(M_depth)``; Kinect local goes to the Panoptic world with
  ``inv(T_world->color) * S(100) * inv(M_color)`` where ``T_world->color =
  [R t; 0 0 0 1]`` of camera ``50_<kk>`` in ``calibration_<seq>.json`` and
  ``S(100)`` scales metres to centimetres. Bodies are therefore brought into
  the depth camera frame (metres) by the inverse chain (:meth:`KinectCalibration.world_to_depth`)::

      X_color[m] = (R @ X_world[cm] + t) / 100
      X_local    = M_color @ [X_color; 1]
      X_depth    = M_depth @ [X_local; 1]

  The sensor entries of ``kcalibration`` are indexed by node (``sensors{k}``
  for KINECTNODE<k>).
* **Sync** (``demo_kinoptic_gen_ptcloud.m``): the HD frame ``h`` (the number
  in ``body3DScene_<h:08d>.json`` and ``hdImgs/00_XX_<h:08d>.jpg``, 0-based:
  ``scripts/hdImgsExtractor.sh`` uses ``-start_number 0``) has universal time
  ``synctables.hd.univ_time`` at MATLAB index ``h + 2`` (the demo's "-2
  offset"), i.e. python index ``h + 1`` -- :data:`HD_INDEX_OFFSET`. A depth
  frame is accepted when ``|t_depth - t_hd| <= 17`` ms (the demo skips a
  Kinect when ``time_distd > 17``); optionally also the demo's colour checks
  (nearest colour frame at ``univ_time - 6.25`` within 30 ms and depth-colour
  gap <= 6.5 ms). Unlike the demo, which picks for each HD frame the nearest
  depth frame, the reader goes the other way -- for each depth frame the
  nearest HD skeleton -- because its items are depth frames; the tolerance is
  the same. A non-positive ``univ_time`` marks a missing frame.
* **Bodies** (``README.md`` "Skeleton Output Format"): ``joints19`` is
  ``[x, y, z, c] * 19`` in centimetres in the Panoptic world frame (y points
  down, "Up-direction => negative Y axis" in the demos), order Neck, Nose,
  BodyCenter (centre of hips), lShoulder, lElbow, lWrist, lHip, lKnee, lAnkle,
  rShoulder, rElbow, rWrist, rHip, rKnee, rAnkle, lEye, lEar, rEye, rEar.
  Joints with ``c > 0.1`` are drawn as valid by ``python/demo_3Dkeypoints_reprojection_hd.py``;
  this reader marks joints with confidence below ``conf_threshold`` (default
  0.1) not valid.

COCO-19 -> the library's 15 joints (:data:`COCO19_TO_JOINTS`): Neck <- Neck,
Shoulders/Elbows/Hips/Knees <- the same joints, **Hands <- wrists**, **Feet <-
ankles**, **Torso <- BodyCenter** (the hip centre: the paper's Panoptic limb
prior in ``idiap/residual_pose`` ``stats/panoptic_stats/mean_pose_limb.txt``
has a Neck-Torso length of 0.497 m, the neck-to-pelvis distance, not ITOP's
mid-spine 0.24 m, so BodyCenter is what the paper trained on), and **Head <-
the midpoint of the two ears** when both are confident -- the ears bracket the
centre of the skull, the point ITOP's head joint marks, while nose and eyes lie
~8-10 cm in front of it; when an ear is missing the head is the mean of the
confident face points (nose, eyes, ears; counted as ``head_from_face_fallback``
in the report); with no confident face point it is not valid. A derived joint's
confidence is the smallest of the confidences it uses. Left/right are the
subject's, as in ITOP.

Depth intrinsics: the library :class:`~rposelib.camera.Camera` per node is
built from ``K_depth`` (fx, fy, cx, cy) for the flipped 512x424 image. The
camera model is a pinhole; ``distCoeffs_depth`` are kept in
``frame.meta["dist_coeffs"]`` and used, as the toolbox does, to place
``joints2d`` where the joints appear in the raw depth image
(``distort_joints2d=True``, the default); lifting with the pinhole camera then
ignores them (the paper's code does the same: ``config/panoptic_config_file.json``
holds one pinhole matrix, fx = fy = 364.85, c = (249.18, 202.52), the
library's ``PANOPTIC_KINECT2`` preset). The report gives the largest pixel
shift distortion caused over the frames read.

Also here: :func:`read_residual_pose_mat` for the official repository's
per-frame ``.mat`` files (``img_samples/panoptic/depth_02_000000005014.mat``:
key ``depth``, metres, 424 rows x 512 columns; read with ``scipy.io.loadmat``
in its ``Utils.load_mat_img``).
"""

from __future__ import annotations

import json
import logging
import os
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch.utils.data

from rposelib.camera import PANOPTIC_KINECT2, Camera
from rposelib.datasets.files import (
    check_joints_range,
    log_report,
    new_report,
    note_skip,
    read_depth_file,
)
from rposelib.errors import DataFormatError, ValueRangeError, describe_array
from rposelib.frames import Frame, Person
from rposelib.skeleton import JOINT_INDEX, NUM_JOINTS

__all__ = [
    "DEPTH_W",
    "DEPTH_H",
    "FRAME_BYTES",
    "HD_INDEX_OFFSET",
    "SYNC_TOLERANCE_MS",
    "CONF_THRESHOLD",
    "COCO19_NAMES",
    "COCO19_TO_JOINTS",
    "KinectCalibration",
    "sequence_files",
    "load_kinect_calibration",
    "open_depthdata",
    "read_depth_frame",
    "coco19_to_joints15",
    "sync_depth_to_hd",
    "PanopticKinectSequence",
    "read_residual_pose_mat",
]

log = logging.getLogger(__name__)

DEPTH_W, DEPTH_H = 512, 424
#: Bytes of one uint16 512x424 frame in depthdata.dat.
FRAME_BYTES = 2 * DEPTH_W * DEPTH_H
#: body3DScene_<h> has univ_time synctables.hd.univ_time[h + HD_INDEX_OFFSET] (python index).
HD_INDEX_OFFSET = 1
#: Largest |t_depth - t_hd| (ms) the toolbox accepts.
SYNC_TOLERANCE_MS = 17.0
#: The toolbox's colour-time shift and tolerances (ms), for ``require_color_sync``.
COLOR_TIME_SHIFT_MS = 6.25
COLOR_TOLERANCE_MS = 30.0
DEPTH_COLOR_GAP_MS = 6.5
#: Joints with confidence below this are not valid (toolbox demo draws c > 0.1).
CONF_THRESHOLD = 0.1

COCO19_NAMES: tuple[str, ...] = (
    "Neck",
    "Nose",
    "BodyCenter",
    "lShoulder",
    "lElbow",
    "lWrist",
    "lHip",
    "lKnee",
    "lAnkle",
    "rShoulder",
    "rElbow",
    "rWrist",
    "rHip",
    "rKnee",
    "rAnkle",
    "lEye",
    "lEar",
    "rEye",
    "rEar",
)
_C = {n: i for i, n in enumerate(COCO19_NAMES)}
#: Library joint name -> COCO-19 joint it is copied from (Head is derived, see module doc).
COCO19_TO_JOINTS: dict[str, str] = {
    "Neck": "Neck",
    "R_Shoulder": "rShoulder",
    "L_Shoulder": "lShoulder",
    "R_Elbow": "rElbow",
    "L_Elbow": "lElbow",
    "R_Hand": "rWrist",
    "L_Hand": "lWrist",
    "Torso": "BodyCenter",
    "R_Hip": "rHip",
    "L_Hip": "lHip",
    "R_Knee": "rKnee",
    "L_Knee": "lKnee",
    "R_Foot": "rAnkle",
    "L_Foot": "lAnkle",
}
_DIRECT_DST = np.asarray([JOINT_INDEX[k] for k in COCO19_TO_JOINTS], dtype=np.int64)
_DIRECT_SRC = np.asarray([_C[v] for v in COCO19_TO_JOINTS.values()], dtype=np.int64)
_EARS = np.asarray([_C["lEar"], _C["rEar"]])
_FACE = np.asarray([_C["Nose"], _C["lEye"], _C["rEye"], _C["lEar"], _C["rEar"]])
_HEAD = JOINT_INDEX["Head"]
_BODY_RE = re.compile(r"^body3DScene_(\d+)\.json$")


# -- files ----------------------------------------------------------------------------
def sequence_files(seq_dir: str | Path) -> dict[str, Path]:
    """Paths of the JSON files of a sequence (the first existing candidate of each)."""
    seq = Path(seq_dir)
    name = seq.name
    ksd = seq / "kinect_shared_depth"
    cands = {
        "kcalibration": [seq / f"kcalibration_{name}.json", ksd / f"kcalibration_{name}.json"],
        "ksynctables": [seq / f"ksynctables_{name}.json", ksd / "ksynctables.json"],
        "synctables": [seq / f"synctables_{name}.json", ksd / "synctables.json"],
        "calibration": [seq / f"calibration_{name}.json"],
    }
    out: dict[str, Path] = {}
    for key, paths in cands.items():
        found = next((p for p in paths if p.is_file()), None)
        if found is None:
            raise DataFormatError(
                f"{seq}: missing {key} file; expected one of {[str(p) for p in paths]}"
            )
        out[key] = found
    return out


#: Largest JSON file the reader parses (bytes); Panoptic's are well under 10 MB.
MAX_JSON_BYTES = 256 << 20


def _load_json(path: Path) -> Any:
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise DataFormatError(f"{path}: no such file") from None
    except OSError as exc:
        raise DataFormatError(f"{path}: cannot be read ({exc})") from None
    if size > MAX_JSON_BYTES:
        raise DataFormatError(
            f"{path}: {size} bytes, more than a Panoptic JSON file holds "
            f"({MAX_JSON_BYTES >> 20} MB at most); refused before parsing"
        )
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except FileNotFoundError:
        raise DataFormatError(f"{path}: no such file") from None
    except RecursionError:
        raise DataFormatError(
            f"{path}: not valid Panoptic JSON (nested too deeply to parse); expected the "
            "toolbox's flat objects and lists"
        ) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataFormatError(f"{path}: not valid JSON ({exc})") from None
    except (ValueError, OSError, MemoryError) as exc:
        raise DataFormatError(f"{path}: not valid JSON ({type(exc).__name__}: {exc})") from None


def _as_int(value: Any, path: Path, key: str, expected: str) -> int:
    """An integer field: an int, or a float with no fractional part; nothing else."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DataFormatError(
            f"{path} [{key}]: is {type(value).__name__} {value!r:.40}, expected {expected}"
        )
    if isinstance(value, float) and not (np.isfinite(value) and value == int(value)):
        raise DataFormatError(f"{path} [{key}]: is {value!r}, expected {expected}")
    v = int(value)
    if not -(2**31) <= v < 2**31:
        raise DataFormatError(f"{path} [{key}]: is {v}, expected {expected} (a 32-bit integer)")
    return v


def _get(obj: Any, keys: Sequence[str | int], path: Path, expected: str) -> Any:
    cur = obj
    trail = ""
    for k in keys:
        trail += f"[{k!r}]"
        try:
            cur = cur[k]
        except (KeyError, IndexError, TypeError):
            raise DataFormatError(f"{path}: missing key {trail}; expected {expected}") from None
    return cur


def _floats(value: Any, path: Path, key: str, expected: str) -> np.ndarray:
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataFormatError(f"{path} [{key}]: not a numeric array; expected {expected}") from None


def _matrix(value: Any, shape: tuple[int, ...], path: Path, key: str) -> np.ndarray:
    arr = _floats(value, path, key, f"shape {shape}")
    if arr.shape != shape:
        raise DataFormatError(f"{path} [{key}]: has {describe_array(arr)}, expected shape {shape}")
    if not np.all(np.isfinite(arr)):
        raise DataFormatError(f"{path} [{key}]: contains NaN or inf; expected finite numbers")
    return arr


def _homogeneous(value: Any, path: Path, key: str) -> np.ndarray:
    arr = _floats(value, path, key, "a 4x4 (or 3x4) matrix")
    if arr.shape == (3, 4):
        return np.vstack([_matrix(arr, (3, 4), path, key), [0.0, 0.0, 0.0, 1.0]])
    return _matrix(arr, (4, 4), path, key)


# -- calibration ------------------------------------------------------------------------
@dataclass(frozen=True)
class KinectCalibration:
    """Calibration of one Kinect node, from ``kcalibration`` and ``calibration`` JSON.

    Attributes:
        node: the KINECTNODE number (1..10).
        K_depth: (3, 3) depth intrinsics for the flipped 512x424 image.
        dist_depth: (5,) OpenCV k1, k2, p1, p2, k3 of the depth camera.
        M_depth: (4, 4) Kinect local -> depth camera (metres).
        M_color: (4, 4) Kinect colour camera -> Kinect local (metres).
        R_world2color: (3, 3) Panoptic world -> Kinect colour rotation.
        t_world2color: (3,) its translation, centimetres.
    """

    node: int
    K_depth: np.ndarray
    dist_depth: np.ndarray
    M_depth: np.ndarray
    M_color: np.ndarray
    R_world2color: np.ndarray
    t_world2color: np.ndarray

    def world_to_depth(self, xyz_cm: np.ndarray) -> np.ndarray:
        """Panoptic world points (..., 3) cm -> depth camera frame (..., 3) float64 metres."""
        p = np.asarray(xyz_cm, dtype=np.float64)
        color_m = (p @ self.R_world2color.T + self.t_world2color) / 100.0
        local = color_m @ self.M_color[:3, :3].T + self.M_color[:3, 3]
        return local @ self.M_depth[:3, :3].T + self.M_depth[:3, 3]

    def depth_to_world(self, xyz_m: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`world_to_depth`: depth camera (..., 3) m -> world (..., 3) cm."""
        p = np.asarray(xyz_m, dtype=np.float64)
        Md = np.linalg.inv(self.M_depth)
        Mc = np.linalg.inv(self.M_color)
        local = p @ Md[:3, :3].T + Md[:3, 3]
        color_cm = (local @ Mc[:3, :3].T + Mc[:3, 3]) * 100.0
        return (color_cm - self.t_world2color) @ self.R_world2color

    def camera(self) -> Camera:
        """The pinhole :class:`Camera` of the depth sensor (distortion not modelled)."""
        K = self.K_depth
        return Camera(
            float(K[0, 0]),
            float(K[1, 1]),
            float(K[0, 2]),
            float(K[1, 2]),
            DEPTH_W,
            DEPTH_H,
            f"panoptic_kinect_node{self.node}",
        )

    def project(self, xyz_m: np.ndarray, distort: bool = True) -> np.ndarray:
        """Depth-camera points (..., 3) m (z > 0) -> pixels (..., 2) float64, with distortion.

        The OpenCV model with k1, k2, p1, p2, k3, as the toolbox's
        ``PoseProject2D.m`` applies it.
        """
        p = np.asarray(xyz_m, dtype=np.float64)
        x, y = p[..., 0] / p[..., 2], p[..., 1] / p[..., 2]
        if distort:
            k1, k2, p1, p2, k3 = self.dist_depth
            r2 = x * x + y * y
            radial = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2
            xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
            yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
            x, y = xd, yd
        K = self.K_depth
        return np.stack([K[0, 0] * x + K[0, 1] * y + K[0, 2], K[1, 1] * y + K[1, 2]], axis=-1)


def load_kinect_calibration(
    seq_dir: str | Path, node: int, files: dict[str, Path] | None = None
) -> KinectCalibration:
    """Read the calibration chain of KINECTNODE<node> (see the module docstring)."""
    files = files or sequence_files(seq_dir)
    kp, cp = files["kcalibration"], files["calibration"]
    kcal = _load_json(kp)
    sensors = _get(kcal, ["sensors"], kp, "a list of 10 Kinect sensors")
    if not isinstance(sensors, list) or not 1 <= node <= len(sensors):
        n = len(sensors) if isinstance(sensors, list) else 0
        raise DataFormatError(
            f"{kp} ['sensors']: has {n} entries; expected an entry for KINECTNODE{node}"
        )
    s = sensors[node - 1]
    where = f"sensors[{node - 1}]"
    K = _matrix(_get(s, ["K_depth"], kp, "3x3 K_depth"), (3, 3), kp, f"{where}.K_depth")
    dist = _floats(
        _get(s, ["distCoeffs_depth"], kp, "distCoeffs_depth (>= 5 numbers)"),
        kp,
        f"{where}.distCoeffs_depth",
        ">= 5 numbers",
    ).ravel()
    if dist.size < 5 or not np.all(np.isfinite(dist)):
        raise DataFormatError(
            f"{kp} [{where}.distCoeffs_depth]: has {dist.size} values; expected >= 5 finite "
            "OpenCV coefficients (k1, k2, p1, p2, k3)"
        )
    Md = _homogeneous(_get(s, ["M_depth"], kp, "4x4 M_depth"), kp, f"{where}.M_depth")
    Mc = _homogeneous(_get(s, ["M_color"], kp, "4x4 M_color"), kp, f"{where}.M_color")
    cal = _load_json(cp)
    cams = _get(cal, ["cameras"], cp, "a list of cameras")
    if not isinstance(cams, list):
        raise DataFormatError(
            f"{cp} ['cameras']: is {type(cams).__name__} {cams!r:.40}, expected a list of "
            "camera objects"
        )
    name = f"50_{node:02d}"
    cam = next((c for c in cams if isinstance(c, dict) and c.get("name") == name), None)
    if cam is None:
        raise DataFormatError(
            f"{cp} ['cameras']: no camera named {name!r}; expected the Kinect colour camera "
            f"of KINECTNODE{node}"
        )
    R = _matrix(_get(cam, ["R"], cp, "3x3 R"), (3, 3), cp, f"cameras[{name}].R")
    t = _floats(_get(cam, ["t"], cp, "3x1 t"), cp, f"cameras[{name}].t", "3x1 centimetres")
    if t.size != 3 or not np.all(np.isfinite(t)):
        raise DataFormatError(f"{cp} [cameras[{name}].t]: has {describe_array(t)}, expected 3x1")
    out = KinectCalibration(node, K, dist[:5].copy(), Md, Mc, R, t.reshape(3))
    try:
        out.camera()
    except ValueRangeError as exc:
        raise DataFormatError(f"{kp} [{where}.K_depth]: not a usable depth camera: {exc}") from None
    return out


# -- depth ----------------------------------------------------------------------------------
def open_depthdata(path: str | Path) -> np.ndarray:
    """Memory-map ``depthdata.dat`` as (N, 424, 512) uint16 millimetres (not yet flipped).

    Raises:
        DataFormatError: missing, empty, or a size that is not a whole number of frames.
    """
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(f"{path}: no such file (expected a Kinect depthdata.dat)")
    size = path.stat().st_size
    if size == 0:
        raise DataFormatError(f"{path}: is empty; expected uint16 512x424 frames")
    if size % FRAME_BYTES:
        raise DataFormatError(
            f"{path}: has {size} bytes, not a whole number of {DEPTH_W}x{DEPTH_H} uint16 frames "
            f"({FRAME_BYTES} bytes each; {size / FRAME_BYTES:.3f} frames) -- truncated?"
        )
    n = size // FRAME_BYTES
    return np.memmap(path, dtype="<u2", mode="r", shape=(n, DEPTH_H, DEPTH_W))


def read_depth_frame(mm: np.ndarray, index: int) -> np.ndarray:
    """Frame ``index`` (0-based) of a memory-mapped depthdata.dat as (424, 512) float32 metres.

    Flipped left-right as the toolbox's ``readDepthIndex_1basedIdx.m`` does.
    """
    return (np.asarray(mm[index, :, ::-1], dtype=np.float32) / np.float32(1000.0)).astype(
        np.float32
    )


# -- bodies ------------------------------------------------------------------------------------
def coco19_to_joints15(
    joints19: np.ndarray, conf_threshold: float = CONF_THRESHOLD
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Map COCO-19 bodies to the library's 15 joints (see the module docstring).

    Args:
        joints19: (P, 19, 4) x, y, z (any unit), confidence.
        conf_threshold: points below it do not count as confident.

    Returns:
        joints: (P, 15, 3) float64, same unit.
        conf: (P, 15) float64 confidence of each joint (min over a derived joint's sources).
        head_source: (P,) int8: 2 = ears midpoint, 1 = mean of confident face points, 0 = none.
    """
    j = np.asarray(joints19, dtype=np.float64)
    P = j.shape[0]
    xyz, c = j[..., :3], j[..., 3]
    joints = np.zeros((P, NUM_JOINTS, 3))
    conf = np.zeros((P, NUM_JOINTS))
    joints[:, _DIRECT_DST] = xyz[:, _DIRECT_SRC]
    conf[:, _DIRECT_DST] = c[:, _DIRECT_SRC]
    ears_ok = np.all(c[:, _EARS] >= conf_threshold, axis=1)
    face_ok = c[:, _FACE] >= conf_threshold
    n_face = face_ok.sum(axis=1)
    face_mean = (xyz[:, _FACE] * face_ok[..., None]).sum(axis=1) / np.maximum(n_face, 1)[:, None]
    face_conf = np.where(face_ok, c[:, _FACE], np.inf).min(axis=1)
    head = np.where(ears_ok[:, None], xyz[:, _EARS].mean(axis=1), face_mean)
    hconf = np.where(ears_ok, c[:, _EARS].min(axis=1), np.where(n_face > 0, face_conf, 0.0))
    joints[:, _HEAD] = head
    conf[:, _HEAD] = hconf
    source = np.where(ears_ok, 2, np.where(n_face > 0, 1, 0)).astype(np.int8)
    return joints, conf, source


def _read_bodies(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(P, 19, 4) joints19 and (P,) ids of one body3DScene JSON."""
    data = _load_json(path)
    bodies = _get(data, ["bodies"], path, "a list of bodies with 'id' and 'joints19'")
    if not isinstance(bodies, list):
        raise DataFormatError(f"{path} ['bodies']: is {type(bodies).__name__}, expected a list")
    out = np.zeros((len(bodies), 19, 4))
    ids = np.full(len(bodies), -1, dtype=np.int64)
    for i, b in enumerate(bodies):
        if not isinstance(b, dict):
            raise DataFormatError(
                f"{path} [bodies[{i}]]: is {type(b).__name__}, expected an object with 'id' "
                "and 'joints19'"
            )
        key = f"bodies[{i}].joints19"
        raw = _get(b, ["joints19"], path, "joints19: [x, y, z, c] * 19")
        arr = _floats(raw, path, key, "76 numbers") if isinstance(raw, list) else None
        if arr is None or arr.shape != (76,):
            shape = None if arr is None else arr.shape
            raise DataFormatError(
                f"{path} [{key}]: has shape {shape}, expected 76 numbers ([x, y, z, c] * 19, cm)"
            )
        if not np.all(np.isfinite(arr)):
            raise DataFormatError(f"{path} [{key}]: contains NaN or inf; expected finite cm")
        out[i] = arr.reshape(19, 4)
        ids[i] = _as_int(b.get("id", -1), path, f"bodies[{i}].id", "an integer person id")
    return out, ids


# -- sync ------------------------------------------------------------------------------------------
def sync_depth_to_hd(
    depth_univ: np.ndarray,
    hd_univ: np.ndarray,
    hd_index_offset: int = HD_INDEX_OFFSET,
    tolerance_ms: float = SYNC_TOLERANCE_MS,
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest HD frame for every depth frame.

    Args:
        depth_univ: (D,) depth univ_time, ms (<= 0: missing frame).
        hd_univ: (T,) ``synctables.hd.univ_time``, ms.
        hd_index_offset: HD frame ``h`` has time ``hd_univ[h + offset]``.
        tolerance_ms: largest accepted time gap.

    Returns:
        hd_frame: (D,) int64 HD frame numbers, -1 where no frame is close enough
            or the depth time is missing.
        dt_ms: (D,) float64 signed gap ``t_depth - t_hd`` (NaN where unmatched).
    """
    d = np.asarray(depth_univ, dtype=np.float64)
    t = np.asarray(hd_univ, dtype=np.float64)[hd_index_offset:]
    frames = np.arange(t.size)
    ok_t = t > 0
    t, frames = t[ok_t], frames[ok_t]
    out = np.full(d.shape, -1, dtype=np.int64)
    dt = np.full(d.shape, np.nan)
    if t.size == 0:
        return out, dt
    order = np.argsort(t, kind="stable")
    ts, fs = t[order], frames[order]
    pos = np.clip(np.searchsorted(ts, d), 1, ts.size - 1) if ts.size > 1 else np.zeros_like(d, int)
    lo = np.clip(pos - 1, 0, ts.size - 1)
    hi = np.clip(pos, 0, ts.size - 1)
    pick = np.where(np.abs(d - ts[lo]) <= np.abs(d - ts[hi]), lo, hi)
    gap = d - ts[pick]
    good = (d > 0) & (np.abs(gap) <= tolerance_ms)
    out[good] = fs[pick][good]
    dt[good] = gap[good]
    return out, dt


# -- the dataset ---------------------------------------------------------------------------------
class PanopticKinectSequence(torch.utils.data.Dataset):
    """A Panoptic Kinoptic sequence read lazily: a torch Dataset of :class:`Frame`.

    Items are the depth frames of the chosen nodes (node order, then frame
    order) that have an HD skeleton file within the sync tolerance; the depth
    is memory-mapped and each body JSON is read when its frame is requested.

    Args:
        seq_dir: the sequence folder (its name is the sequence name).
        nodes: KINECTNODE numbers to read, e.g. ``(1,)`` or ``range(1, 11)``.
        conf_threshold: joints with confidence below it are not valid.
        sync_tolerance_ms: largest |t_depth - t_hd| accepted (toolbox: 17 ms).
        hd_index_offset: HD frame h has ``synctables.hd.univ_time[h + offset]``
            (toolbox: +2 in MATLAB's 1-based indexing, i.e. 1).
        require_color_sync: also apply the toolbox's colour-frame checks.
        distort_joints2d: place joints2d with the depth distortion coefficients
            (where they are in the raw image); False gives the pinhole projection.
        occlusion_margin: a valid joint in the image is ``visible`` unless the
            depth reading at its pixel is more than this many metres in front
            of the joint (something occludes it); a pixel without reading does
            not make it invisible (as in :mod:`rposelib.synth`). A heuristic:
            Panoptic has no visibility labels.
        drop_people_out_of_view: drop bodies with no valid joint projecting
            inside the image (other people in the dome); counted in the report.

    Frame: depth (424, 512) float32 metres; people with joints3d (15, 3)
    float32 metres in that node's depth camera frame, joints2d (15, 2) pixels,
    valid (confidence >= threshold and z > 0), visible (see above), mask None,
    person_id the body ``id``; meta with seq, node, depth_index, hd_frame,
    univ_time, dt_ms, body_file, dist_coeffs, confidences and head_source.

    Attributes:
        report: frames read/skipped and why (per reason counts), plus counts
            updated as frames are read (people dropped, head fallbacks, ...).
        items: (N, 3) int64 rows (node, depth_index, hd_frame).

    Raises:
        DataFormatError: missing files or keys, a depthdata.dat that is not a
            whole number of frames, NaN coordinates, or no usable frame at all.
    """

    def __init__(
        self,
        seq_dir: str | Path,
        nodes: Sequence[int] | int = (1,),
        *,
        conf_threshold: float = CONF_THRESHOLD,
        sync_tolerance_ms: float = SYNC_TOLERANCE_MS,
        hd_index_offset: int = HD_INDEX_OFFSET,
        require_color_sync: bool = False,
        distort_joints2d: bool = True,
        occlusion_margin: float = 0.3,
        drop_people_out_of_view: bool = True,
    ) -> None:
        self.seq_dir = Path(seq_dir)
        if not self.seq_dir.is_dir():
            raise DataFormatError(f"{self.seq_dir}: no such folder (expected a Panoptic sequence)")
        self.seq_name = self.seq_dir.name
        self.nodes = (int(nodes),) if isinstance(nodes, int) else tuple(int(n) for n in nodes)
        if not self.nodes:
            raise DataFormatError(f"{self.seq_dir}: no Kinect nodes requested; expected 1..10")
        self.conf_threshold = float(conf_threshold)
        self.distort_joints2d = distort_joints2d
        self.occlusion_margin = float(occlusion_margin)
        self.drop_people_out_of_view = drop_people_out_of_view
        self.files = sequence_files(self.seq_dir)
        self.body_dir = self.seq_dir / "hdPose3d_stage1_coco19"
        self.calib = {n: load_kinect_calibration(self.seq_dir, n, self.files) for n in self.nodes}
        self.cameras = {n: c.camera() for n, c in self.calib.items()}
        self._mm: dict[int, np.ndarray] = {}
        self._pid = os.getpid()
        self.report = new_report(
            self.seq_dir,
            dataset="panoptic",
            nodes=list(self.nodes),
            frames_total=0,
            people_read=0,
            people_dropped_out_of_view=0,
            head_from_face_fallback=0,
            joints_behind_camera=0,
            max_distortion_shift_px=0.0,
        )
        self._build_index(hd_index_offset, float(sync_tolerance_ms), require_color_sync)

    def _depth_path(self, node: int) -> Path:
        return self.seq_dir / "kinect_shared_depth" / f"KINECTNODE{node}" / "depthdata.dat"

    def _memmap(self, node: int) -> np.ndarray:
        if self._pid != os.getpid():
            self._mm, self._pid = {}, os.getpid()
        if node not in self._mm:
            self._mm[node] = open_depthdata(self._depth_path(node))
        return self._mm[node]

    def _build_index(self, offset: int, tol: float, color: bool) -> None:
        kp, sp = self.files["ksynctables"], self.files["synctables"]
        ksync = _load_json(kp)
        hd = _floats(
            _get(_load_json(sp), ["hd", "univ_time"], sp, "hd.univ_time list (ms)"),
            sp,
            "hd.univ_time",
            "a list of ms",
        )
        if hd.ndim != 1 or hd.size == 0:
            raise DataFormatError(f"{sp} ['hd']['univ_time']: is empty; expected a list of ms")
        if not self.body_dir.is_dir():
            raise DataFormatError(f"{self.body_dir}: no such folder (expected body3DScene JSONs)")
        bodies = {int(m.group(1)) for n in os.listdir(self.body_dir) if (m := _BODY_RE.match(n))}
        rep = self.report
        rows: list[np.ndarray] = []
        self._gaps: dict[int, np.ndarray] = {}
        self._univ: dict[int, np.ndarray] = {}
        for node in self.nodes:
            mm = self._memmap(node)
            name = f"KINECTNODE{node}"
            dt = _floats(
                _get(ksync, ["kinect", "depth", name, "univ_time"], kp, "depth univ_time (ms)"),
                kp,
                f"kinect.depth.{name}.univ_time",
                "a list of ms",
            )
            if dt.ndim != 1 or dt.size == 0:
                raise DataFormatError(
                    f"{kp} [kinect.depth.{name}.univ_time]: has {describe_array(dt)}, "
                    "expected a non-empty flat list of ms"
                )
            n_frames = mm.shape[0]
            rep["frames_total"] += n_frames
            if dt.size < n_frames:
                note_skip(rep, "depth frames without a univ_time", name, n_frames - dt.size)
            elif dt.size > n_frames:
                rep.setdefault("univ_times_without_depth_frame", {})[name] = int(dt.size - n_frames)
            dt = np.concatenate([dt[:n_frames], np.full(max(0, n_frames - dt.size), -1.0)])
            missing = dt <= 0
            note_skip(rep, "depth frames with univ_time <= 0 (not recorded)", name, missing.sum())
            hd_frame, gap = sync_depth_to_hd(dt, hd, offset, tol)
            far = (~missing) & (hd_frame < 0)
            note_skip(
                rep, f"depth frames farther than {tol:g} ms from any HD frame", name, far.sum()
            )
            ok = hd_frame >= 0
            if color:
                ok &= self._color_ok(ksync, kp, name, hd, hd_frame, dt, offset, rep)
            has_body = np.isin(hd_frame, np.fromiter(bodies, dtype=np.int64, count=len(bodies)))
            no_body = ok & ~has_body
            note_skip(
                rep,
                "depth frames whose HD frame has no body3DScene file",
                None if not no_body.any() else f"{name}:hd{int(hd_frame[no_body][0])}",
                no_body.sum(),
            )
            ok &= has_body
            idx = np.flatnonzero(ok)
            rows.append(np.stack([np.full(idx.size, node), idx, hd_frame[idx]], axis=1))
            self._gaps[node] = gap
            self._univ[node] = dt
        self.items = np.concatenate(rows).astype(np.int64) if rows else np.zeros((0, 3), np.int64)
        rep["frames_kept"] = int(len(self.items))
        if len(self.items) == 0:
            raise DataFormatError(
                f"{self.seq_dir}: empty sequence -- no depth frame of nodes {list(self.nodes)} "
                f"has a body3DScene file within the sync tolerance; skipped: {rep['skipped']}"
            )
        log.info(
            "Panoptic %s nodes %s: %d of %d depth frames kept",
            self.seq_name,
            list(self.nodes),
            len(self.items),
            rep["frames_total"],
        )
        log_report(rep, "Panoptic")

    def _color_ok(self, ksync, kp, name, hd, hd_frame, dt, offset, rep) -> np.ndarray:
        ct = _floats(
            _get(ksync, ["kinect", "color", name, "univ_time"], kp, "color univ_time (ms)"),
            kp,
            f"kinect.color.{name}.univ_time",
            "a list of ms",
        )
        ok = np.zeros(hd_frame.shape, bool)
        sel = np.flatnonzero(hd_frame >= 0)
        if ct.size and sel.size:
            t_hd = hd[hd_frame[sel] + offset]
            shifted = ct - COLOR_TIME_SHIFT_MS
            ci = np.abs(t_hd[:, None] - shifted[None, :]).argmin(axis=1)
            dist_c = np.abs(t_hd - shifted[ci])
            gap_dc = np.abs(dt[sel] - ct[ci])
            ok[sel] = (dist_c <= COLOR_TOLERANCE_MS) & (gap_dc <= DEPTH_COLOR_GAP_MS)
        bad = (hd_frame >= 0) & ~ok
        note_skip(rep, "depth frames failing the toolbox colour-sync checks", name, bad.sum())
        return ok

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_mm"] = {}
        return state

    # -- sequence protocol --------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.items)

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self[i]

    def __getitem__(self, index: int) -> Frame:
        i = int(index)
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(f"Panoptic index {index} out of range for {len(self)} frames")
        node, di, hd = (int(v) for v in self.items[i])
        return self._frame(node, di, hd)

    def body_path(self, hd_frame: int) -> Path:
        """``hdPose3d_stage1_coco19/body3DScene_<hd:08d>.json``."""
        return self.body_dir / f"body3DScene_{hd_frame:08d}.json"

    def _frame(self, node: int, di: int, hd: int) -> Frame:
        cal, cam = self.calib[node], self.cameras[node]
        depth = read_depth_frame(self._memmap(node), di)
        bpath = self.body_path(hd)
        j19, ids = _read_bodies(bpath)
        world, conf, head_src = coco19_to_joints15(j19, self.conf_threshold)
        xyz = cal.world_to_depth(world)  # (P, 15, 3) metres
        z = xyz[..., 2]
        front = z > 1e-6
        valid = (conf >= self.conf_threshold) & front
        check_joints_range(
            xyz, valid, f"{bpath} [bodies[].joints19]", units="centimetres (Panoptic's unit)"
        )
        safe = np.where(front[..., None], xyz, np.array([0.0, 0.0, 1.0]))
        uv = cal.project(safe, distort=self.distort_joints2d)
        if self.distort_joints2d and valid.any():
            shift = np.linalg.norm(uv - cal.project(safe, distort=False), axis=-1)[valid].max()
            self.report["max_distortion_shift_px"] = max(
                self.report["max_distortion_shift_px"], float(shift)
            )
        uv = np.where(front[..., None], uv, 0.0)
        inside = cam.contains(uv) & valid
        visible = inside & self._depth_agrees(depth, uv, z, inside)
        keep = np.ones(len(ids), bool)
        if self.drop_people_out_of_view:
            keep = inside.any(axis=1)
        people = [
            Person(
                joints3d=np.where(front[p, :, None], xyz[p], 0.0).astype(np.float32),
                joints2d=uv[p].astype(np.float32),
                visible=visible[p],
                valid=valid[p],
                person_id=int(ids[p]),
            )
            for p in np.flatnonzero(keep)
        ]
        rep = self.report
        rep["people_read"] += len(people)
        rep["people_dropped_out_of_view"] += int((~keep).sum())
        rep["head_from_face_fallback"] += int((head_src[keep] == 1).sum())
        rep["joints_behind_camera"] += int((~front[keep]).sum())
        meta = {
            "dataset": "panoptic",
            "seq": self.seq_name,
            "node": node,
            "depth_index": di,
            "hd_frame": hd,
            "univ_time": float(self._univ[node][di]),
            "dt_ms": float(self._gaps[node][di]),
            "source": str(self._depth_path(node)),
            "body_file": str(bpath),
            "dist_coeffs": cal.dist_depth.copy(),
            "confidence": conf[keep].astype(np.float32),
            "head_source": head_src[keep],
            "people_dropped_out_of_view": int((~keep).sum()),
        }
        return Frame(depth=depth, camera=cam, people=people, meta=meta)

    def _depth_agrees(self, depth: np.ndarray, uv: np.ndarray, z: np.ndarray, inside) -> np.ndarray:
        H, W = depth.shape
        u = np.clip(np.rint(uv[..., 0]).astype(np.int64), 0, W - 1)
        v = np.clip(np.rint(uv[..., 1]).astype(np.int64), 0, H - 1)
        d = depth[v, u]
        return inside & ((d <= 0) | (d >= z - self.occlusion_margin))

    def __repr__(self) -> str:
        return (
            f"PanopticKinectSequence({self.seq_name}, nodes={list(self.nodes)}, {len(self)} frames)"
        )


def read_residual_pose_mat(
    path: str | Path, camera: Camera | str | None = PANOPTIC_KINECT2, units: str = "auto"
) -> Frame:
    """Read one per-frame ``.mat`` of the official Residual Pose repository.

    Args:
        path: a file like ``depth_02_000000005014.mat`` with key ``depth``
            (424 rows x 512 columns, metres).
        camera: default the Panoptic Kinect preset (the repository's
            ``config/panoptic_config_file.json`` matrix).
        units: ``"auto"`` (float < 20 -> metres; integers -> mm; else an error),
            or ``"m"`` / ``"mm"``.

    Returns:
        Frame with no people; ``meta["dataset"] = "panoptic_mat"``.
    """
    frame = read_depth_file(path, units=units, camera=camera, key="depth")
    frame.meta["dataset"] = "panoptic_mat"
    return frame
