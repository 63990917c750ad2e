"""Writers that save :class:`Frame` lists in the exact layouts of the real datasets.

They let synthetic data feed tools built for ITOP or CMU Panoptic, and give the
tests fixtures with known ground truth:

* :func:`write_itop` -- the ITOP h5 pair (``ITOP_<view>_<split>_depth_map.h5``
  and ``..._labels.h5``; keys and shapes as in :mod:`rposelib.datasets.itop`).
* :func:`write_panoptic_sequence` -- a Panoptic Kinoptic sequence folder:
  ``depthdata.dat`` bytes, ``kcalibration``/``ksynctables``/``synctables``/
  ``calibration`` JSON and ``hdPose3d_stage1_coco19/body3DScene_*.json``
  (layout as in :mod:`rposelib.datasets.panoptic`).
* :func:`write_utd_sequence` -- a UTD-MHAD sequence, ``aA_sS_tT_depth.mat``
  and ``aA_sS_tT_skeleton.mat`` as the release's MATLAB 5 files
  (:func:`write_utd_arrays` for raw arrays, :func:`write_mat5` for the file
  format; layout as in :mod:`rposelib.datasets.utd`).
* :func:`write_depth_npy`, :func:`write_depth_png`, :func:`write_depth_mat` --
  single files as :func:`rposelib.datasets.files.read_depth_file` reads them.
* :func:`simple_frames` -- small hand-made frames (stick people splatted into a
  depth image, known joints) for tests, seeded.

Formats' precision, which a round trip must respect: ITOP depth is float16
(spacing ~2 mm at 3 m), Panoptic, UTD-MHAD depth and PNG are whole millimetres; joints
are float32 metres in ITOP and full-precision JSON centimetres in Panoptic.
"""

from __future__ import annotations

import json
import struct
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path

import cv2
import h5py
import numpy as np
import scipy.io

from rposelib.camera import ITOP_XTION, Camera, get_camera
from rposelib.datasets.itop import camera_to_world, itop_paths
from rposelib.datasets.panoptic import (
    COCO19_NAMES,
    DEPTH_H,
    DEPTH_W,
    HD_INDEX_OFFSET,
    KinectCalibration,
)
from rposelib.datasets.utd import (
    DEPTH_KEY,
    DEPTH_SHAPE,
    SDK_JOINT_NAMES,
    SDK_TO_ITOP,
    SKELETON_KEY,
    SKELETON_LAG,
    camera_to_sdk,
    flip_depth,
    utd_name,
)
from rposelib.errors import ShapeError, ValueRangeError
from rposelib.frames import Frame, Person
from rposelib.skeleton import JOINT_INDEX, LIMB_ARRAY, NUM_JOINTS

__all__ = [
    "example_frames",
    "simple_frames",
    "write_itop",
    "write_panoptic_sequence",
    "make_kinect_calibration",
    "write_utd_sequence",
    "write_utd_arrays",
    "write_mat5",
    "write_depth_npy",
    "write_depth_png",
    "write_depth_mat",
]

#: A standing person, joints in metres, camera frame (y down), centred at the pelvis.
_TEMPLATE = {
    "Head": (0.0, -0.70, 0.0),
    "Neck": (0.0, -0.47, 0.0),
    "R_Shoulder": (-0.18, -0.45, 0.0),
    "L_Shoulder": (0.18, -0.45, 0.0),
    "R_Elbow": (-0.24, -0.17, 0.03),
    "L_Elbow": (0.24, -0.17, 0.03),
    "R_Hand": (-0.27, 0.11, -0.05),
    "L_Hand": (0.27, 0.11, -0.05),
    "Torso": (0.0, -0.23, 0.0),
    "R_Hip": (-0.10, 0.02, 0.0),
    "L_Hip": (0.10, 0.02, 0.0),
    "R_Knee": (-0.11, 0.49, 0.02),
    "L_Knee": (0.11, 0.49, 0.02),
    "R_Foot": (-0.12, 0.95, 0.0),
    "L_Foot": (0.12, 0.95, 0.0),
}
_TEMPLATE_ARR = np.asarray([_TEMPLATE[n] for n in sorted(_TEMPLATE, key=JOINT_INDEX.get)])


# -- hand-made frames -----------------------------------------------------------------------------
def simple_frames(
    n: int = 3,
    camera: Camera = ITOP_XTION,
    people: int = 1,
    seed: int = 0,
    background: float = 4.5,
    radius: float = 0.07,
) -> list[Frame]:
    """Small synthetic frames with known joints, for fixtures and tests.

    Each person is the template skeleton turned about the vertical axis, with
    random arm swing, placed 2-3.5 m from the camera; its limbs are splatted as
    points ``radius`` in front of the bone into a depth image whose background
    is a wall at ``background`` metres. Masks are the splatted pixels;
    ``visible`` is True where the joint's pixel belongs to that person.

    Args:
        n: frames. camera: intrinsics and image size. people: per frame.
        seed: same seed, same frames.

    Returns:
        list of Frame (depth float32 metres, people with all joints valid).
    """
    rng = np.random.default_rng(seed)
    H, W = camera.shape
    frames = []
    for i in range(n):
        depth = np.full((H, W), background, dtype=np.float32)
        owner = np.full((H, W), -1, dtype=np.int32)
        joints = []
        span = np.linspace(-0.4, 0.4, max(people, 1)) if people > 1 else np.zeros(1)
        for p in range(people):
            yaw = rng.uniform(-0.6, 0.6)
            c, s = np.cos(yaw), np.sin(yaw)
            R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
            j = _TEMPLATE_ARR.copy()
            for hand, elbow in (("R_Hand", "R_Elbow"), ("L_Hand", "L_Elbow")):
                j[JOINT_INDEX[hand], 2] += rng.uniform(-0.25, 0.1)
                j[JOINT_INDEX[hand], 1] += rng.uniform(-0.15, 0.05)
                j[JOINT_INDEX[elbow], 2] += rng.uniform(-0.1, 0.05)
            z0 = rng.uniform(2.2, 3.4) + 0.5 * p
            x0 = span[p] * z0 + rng.uniform(-0.1, 0.1)
            joints.append((j @ R.T + np.array([x0, 0.05, z0])).astype(np.float32))
        pts, who = [], []
        t = np.linspace(0.0, 1.0, 40)[:, None]
        for p, j in enumerate(joints):
            seg = j[LIMB_ARRAY[:, 0]][:, None] * (1 - t) + j[LIMB_ARRAY[:, 1]][:, None] * t
            seg = seg.reshape(-1, 3)
            blob = np.concatenate([seg, j], axis=0)
            off = rng.normal(0.0, radius / 2, size=(blob.shape[0], 8, 2))
            cloud = np.repeat(blob[:, None], 8, axis=1)
            cloud[..., :2] += off
            cloud[..., 2] -= radius
            pts.append(cloud.reshape(-1, 3))
            who.append(np.full(cloud.shape[0] * cloud.shape[1], p))
        P = np.concatenate(pts)
        who_a = np.concatenate(who)
        uv, z = camera.project(P)
        u = np.rint(uv[:, 0]).astype(int)
        v = np.rint(uv[:, 1]).astype(int)
        ok = (u >= 0) & (u < W) & (v >= 0) & (v < H)
        u, v, z, who_a = u[ok], v[ok], z[ok], who_a[ok]
        order = np.argsort(-z)  # far first, near last wins
        for dv, du in ((0, 0), (0, 1), (1, 0), (1, 1), (-1, 0), (0, -1)):
            vv = np.clip(v[order] + dv, 0, H - 1)
            uu = np.clip(u[order] + du, 0, W - 1)
            zz = z[order]
            closer = zz < depth[vv, uu]
            depth[vv[closer], uu[closer]] = zz[closer]
            owner[vv[closer], uu[closer]] = who_a[order][closer]
        persons = []
        for p, j in enumerate(joints):
            uvj, _ = camera.project(j)
            inside = camera.contains(uvj)
            ju = np.clip(np.rint(uvj[:, 0]).astype(int), 0, W - 1)
            jv = np.clip(np.rint(uvj[:, 1]).astype(int), 0, H - 1)
            vis = inside & (owner[jv, ju] == p)
            persons.append(
                Person(joints3d=j, joints2d=uvj, visible=vis, mask=owner == p, person_id=p)
            )
        frames.append(
            Frame(depth=depth, camera=camera, people=persons, meta={"source": "simple", "i": i})
        )
    return frames


def example_frames(preset: str = "itop", n: int = 3, seed: int = 0) -> list[Frame]:
    """Frames with known ground truth for a fixture: the synthetic generator when present.

    Uses :func:`rposelib.synth.generate` (``preset`` ``"itop"``: one person at
    the Xtion; ``"panoptic"``: 2-5 people at the Kinect v2) if that package is
    importable, else :func:`simple_frames` with the preset's camera (one person
    for ITOP, three for Panoptic). Seeded either way.
    """

    try:  # the synthetic renderer needs open3d, which a reader-only install may lack
        from rposelib.synth import generate
    except ImportError:
        people = 1 if preset == "itop" else 3
        return simple_frames(n, get_camera(preset), people, seed=seed)
    return generate(preset, n, seed)


# -- ITOP -----------------------------------------------------------------------------------------
def write_itop(
    frames: Sequence[Frame],
    out_dir: str | Path,
    split: str = "test",
    view: str = "side",
    *,
    ids: Sequence[str] | None = None,
    is_valid: Sequence[bool] | None = None,
) -> tuple[Path, Path]:
    """Write frames as an ITOP h5 pair, in the real layout.

    Keys and dtypes written: depth file ``id`` (N,) ``S8`` bytes like
    ``b"00_00000"`` and ``data`` (N, 240, 320) float16 metres (chunked per
    frame); labels file ``id``, ``is_valid`` (N,) int32, ``visible_joints``
    (N, 15) int32, ``image_coordinates`` (N, 15, 2) int32 (rounded
    ``joints2d``), ``real_world_coordinates`` (N, 15, 3) float32 metres with
    y up (camera y flipped), ``segmentation`` (N, 240, 320) int8: the index of
    the nearest joint (by image distance) on the person's mask, -1 elsewhere
    (all -1 when the person has no mask). (ITOP documents shapes, not label
    dtypes; these are this writer's choices.)

    Args:
        frames: frames of the ITOP camera size (240x320), each with exactly one
            person (or none: then ``is_valid`` is 0 and the labels are zeros).
        out_dir: folder to write into (created).
        split, view: used in the file names.
        ids: frame ids (default ``f"{person_id:02d}_{i:05d}"``).
        is_valid: per-frame flags (default 1 for frames with a person).

    Returns:
        (depth_map.h5 path, labels.h5 path).
    """

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    dpath, lpath = itop_paths(out_dir, split, view)
    n = len(frames)
    if n == 0:
        raise ValueRangeError("write_itop needs at least one frame")
    H, W = frames[0].camera.shape
    if (H, W) != ITOP_XTION.shape:
        raise ShapeError(f"ITOP frames are {ITOP_XTION.shape}, got camera shape {(H, W)}")
    J = NUM_JOINTS
    data = np.zeros((n, H, W), np.float16)
    valid = np.zeros(n, np.int32)
    vis = np.zeros((n, J), np.int32)
    img = np.zeros((n, J, 2), np.int32)
    world = np.zeros((n, J, 3), np.float32)
    seg = np.full((n, H, W), -1, np.int8)
    out_ids = []
    for i, f in enumerate(frames):
        if f.camera.shape != (H, W):
            raise ShapeError(f"frame {i} has camera shape {f.camera.shape}, expected {(H, W)}")
        if f.num_people > 1:
            raise ValueRangeError(f"frame {i} has {f.num_people} people; ITOP frames hold one")
        data[i] = f.depth.astype(np.float16)
        pid = 0
        if f.num_people == 1:
            p = f.people[0]
            pid = max(p.person_id, 0)
            valid[i] = 1
            vis[i] = p.visible
            img[i] = np.rint(p.joints2d).astype(np.int32)
            world[i] = camera_to_world(p.joints3d)
            if p.mask is not None:
                seg[i] = _part_labels(p.mask, p.joints2d)
        out_ids.append(ids[i] if ids is not None else f"{pid:02d}_{i:05d}")
    if is_valid is not None:
        valid = np.asarray(is_valid).astype(np.int32)
    id_bytes = np.asarray([s.encode("ascii") for s in out_ids], dtype="S8")
    with h5py.File(dpath, "w") as fd:
        fd.create_dataset("id", data=id_bytes)
        fd.create_dataset("data", data=data, chunks=(1, H, W))
    with h5py.File(lpath, "w") as fl:
        fl.create_dataset("id", data=id_bytes)
        fl.create_dataset("is_valid", data=valid)
        fl.create_dataset("visible_joints", data=vis)
        fl.create_dataset("image_coordinates", data=img)
        fl.create_dataset("real_world_coordinates", data=world)
        fl.create_dataset("segmentation", data=seg, chunks=(1, H, W))
    return dpath, lpath


def _part_labels(mask: np.ndarray, joints2d: np.ndarray) -> np.ndarray:
    vv, uu = np.nonzero(mask)
    out = np.full(mask.shape, -1, np.int8)
    if vv.size:
        d = (uu[:, None] - joints2d[None, :, 0]) ** 2 + (vv[:, None] - joints2d[None, :, 1]) ** 2
        out[vv, uu] = np.argmin(d, axis=1).astype(np.int8)
    return out


# -- Panoptic -------------------------------------------------------------------------------------
def _rotation(rng: np.random.Generator, max_angle: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    a = rng.uniform(-max_angle, max_angle)
    Kx = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(a) * Kx + (1 - np.cos(a)) * Kx @ Kx


def _rigid(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, t
    return M


def make_kinect_calibration(
    node: int,
    camera: Camera,
    dist_depth: Sequence[float] = (0.0, 0.0, 0.0, 0.0, 0.0),
    seed: int = 0,
) -> KinectCalibration:
    """A plausible random calibration chain for one Kinect node (seeded by ``seed`` and node).

    The node looks roughly towards the dome centre from ~2.5 m; ``M_depth`` and
    ``M_color`` are small rigid offsets (a few centimetres, a few degrees), as
    between the depth and colour sensors of one Kinect.
    """
    rng = np.random.default_rng([seed, node])
    az = 2 * np.pi * (node - 1) / 10.0
    # colour camera: z axis towards the centre, y axis down (Panoptic world y is down)
    zc = -np.array([np.sin(az), 0.0, np.cos(az)])
    yc = np.array([0.0, 1.0, 0.0])
    xc = np.cross(yc, zc)
    R_cw = np.stack([xc, yc, zc])  # rows: camera axes in world
    R = _rotation(rng, 0.05) @ R_cw
    centre_cm = -250.0 * zc + np.array([0.0, -120.0, 0.0])
    t = -R @ centre_cm
    M_color = _rigid(_rotation(rng, 0.03), rng.uniform(-0.06, 0.06, 3))
    M_depth = _rigid(_rotation(rng, 0.02), rng.uniform(-0.03, 0.03, 3))
    return KinectCalibration(
        node=node,
        K_depth=camera.K,
        dist_depth=np.asarray(dist_depth, dtype=np.float64),
        M_depth=M_depth,
        M_color=M_color,
        R_world2color=R,
        t_world2color=t,
    )


def _coco19(joints_cm: np.ndarray, valid: np.ndarray, conf_hi: float, conf_lo: float) -> np.ndarray:
    """(15, 3) world cm + (15,) validity -> (19, 4) joints19 whose mapping gives them back."""
    j = {name: joints_cm[i] for name, i in JOINT_INDEX.items()}
    out = np.zeros((19, 4))
    idx = {n: i for i, n in enumerate(COCO19_NAMES)}
    pairs = {
        "Neck": "Neck",
        "BodyCenter": "Torso",
        "lShoulder": "L_Shoulder",
        "lElbow": "L_Elbow",
        "lWrist": "L_Hand",
        "lHip": "L_Hip",
        "lKnee": "L_Knee",
        "lAnkle": "L_Foot",
        "rShoulder": "R_Shoulder",
        "rElbow": "R_Elbow",
        "rWrist": "R_Hand",
        "rHip": "R_Hip",
        "rKnee": "R_Knee",
        "rAnkle": "R_Foot",
    }
    for coco, ours in pairs.items():
        out[idx[coco], :3] = j[ours]
        out[idx[coco], 3] = conf_hi if valid[JOINT_INDEX[ours]] else conf_lo
    lat = j["L_Shoulder"] - j["R_Shoulder"]
    lat = lat / max(np.linalg.norm(lat), 1e-9)
    up = j["Head"] - j["Neck"]
    fwd = np.cross(lat, up)
    fwd = fwd / max(np.linalg.norm(fwd), 1e-9)
    head = j["Head"]
    face = {
        "lEar": head + 8.0 * lat,
        "rEar": head - 8.0 * lat,
        "lEye": head + 3.0 * lat + 8.0 * fwd,
        "rEye": head - 3.0 * lat + 8.0 * fwd,
        "Nose": head + 10.0 * fwd + 0.2 * up,
    }
    hc = conf_hi if valid[JOINT_INDEX["Head"]] else conf_lo
    for name, p in face.items():
        out[idx[name], :3] = p
        out[idx[name], 3] = hc
    return out


def write_panoptic_sequence(
    frames: Sequence[Frame],
    out_dir: str | Path,
    seq_name: str = "170000_fixture",
    *,
    nodes: Sequence[int] = (1,),
    dist_depth: Sequence[float] = (0.0, 0.0, 0.0, 0.0, 0.0),
    seed: int = 0,
    conf_valid: float = 0.8,
    conf_invalid: float = 0.05,
    depth_delay_ms: float = 3.0,
) -> Path:
    """Write frames as a Panoptic Kinoptic sequence folder, in the real layout.

    Frame ``i`` becomes HD frame ``i`` (``body3DScene_<i:08d>.json``) and depth
    frame ``i`` of every node in ``nodes``; its people are taken to the
    Panoptic world (centimetres) through the calibration of ``nodes[0]``, so
    that node reads them back exactly; other nodes get the same depth images
    (a fixture, not a consistent scene) and see the same world bodies through
    their own calibration. Depth is stored as whole millimetres, flipped
    left-right (the reader flips it back). Joint confidences are
    ``conf_valid`` for valid joints and ``conf_invalid`` otherwise; the face
    points are placed so that the ears' midpoint is the Head.

    Times (ms): HD frame h at ``1000 + h * 1001/30``; ``synctables.hd.univ_time``
    has :data:`~rposelib.datasets.panoptic.HD_INDEX_OFFSET` leading entries so
    that frame h sits at index ``h + offset``; depth frame i at the HD time plus
    ``depth_delay_ms``; colour at the depth time (passes the toolbox checks).

    Args:
        frames: frames of 512x424 cameras (their K becomes ``K_depth``).
        out_dir: parent folder; the sequence folder ``out_dir/seq_name`` is created.
        seq_name: the sequence name (used in the file names).
        nodes: which KINECTNODE folders to write.
        dist_depth: ``distCoeffs_depth`` to write (5 numbers).
        seed: for the calibrations.

    Returns:
        The sequence folder.
    """
    if not frames:
        raise ValueRangeError("write_panoptic_sequence needs at least one frame")
    cam = frames[0].camera
    if cam.shape != (DEPTH_H, DEPTH_W):
        raise ShapeError(f"Panoptic Kinect frames are {(DEPTH_H, DEPTH_W)}, got {cam.shape}")
    seq = Path(out_dir) / seq_name
    (seq / "hdPose3d_stage1_coco19").mkdir(parents=True, exist_ok=True)
    cals = {
        k: make_kinect_calibration(k, cam, dist_depth if k in nodes else (0,) * 5, seed)
        for k in range(1, 11)
    }
    ref = cals[nodes[0]]
    n = len(frames)
    period = 1001.0 / 30.0
    hd_t = 1000.0 + period * np.arange(n)
    hd_univ = np.concatenate([1000.0 - period * np.arange(HD_INDEX_OFFSET, 0, -1), hd_t])
    depth_t = hd_t + depth_delay_ms

    # depth
    for k in nodes:
        ddir = seq / "kinect_shared_depth" / f"KINECTNODE{k}"
        ddir.mkdir(parents=True, exist_ok=True)
        with open(ddir / "depthdata.dat", "wb") as fh:
            for f in frames:
                if f.camera.shape != (DEPTH_H, DEPTH_W):
                    raise ShapeError(f"frame camera shape {f.camera.shape}, expected (424, 512)")
                mm = np.clip(np.rint(f.depth * 1000.0), 0, 65535).astype("<u2")
                fh.write(np.ascontiguousarray(mm[:, ::-1]).tobytes())
    # bodies
    for h, f in enumerate(frames):
        bodies = []
        for p in f.people:
            world = ref.depth_to_world(p.joints3d.astype(np.float64))
            j19 = _coco19(world, p.valid, conf_valid, conf_invalid)
            bodies.append({"id": int(p.person_id), "joints19": [float(v) for v in j19.ravel()]})
        doc = {"version": 0.7, "univTime": float(hd_t[h]), "fpsType": "hd_29_97", "bodies": bodies}
        _dump(seq / "hdPose3d_stage1_coco19" / f"body3DScene_{h:08d}.json", doc)
    # calibration JSONs
    ref_local_from_world = None
    sensors = []
    for k in range(1, 11):
        c = cals[k]
        T_w2c = _rigid(c.R_world2color, c.t_world2color / 100.0)  # world (m) -> colour (m)
        local_from_world = c.M_color @ T_w2c
        if ref_local_from_world is None:
            ref_local_from_world = local_from_world
        world2sensor = local_from_world @ np.linalg.inv(ref_local_from_world)
        sensors.append(
            {
                "K_depth": c.K_depth.tolist(),
                "distCoeffs_depth": c.dist_depth.tolist(),
                "M_depth": c.M_depth.tolist(),
                "K_color": [[1050.0, 0.0, 960.0], [0.0, 1050.0, 540.0], [0.0, 0.0, 1.0]],
                "distCoeffs_color": [0.0, 0.0, 0.0, 0.0, 0.0],
                "M_color": c.M_color.tolist(),
                "M_world2sensor": world2sensor.tolist(),
                "domeCenter": (local_from_world @ np.array([0.0, 0.0, 0.0, 1.0]))[:3].tolist(),
            }
        )
    _dump(seq / f"kcalibration_{seq_name}.json", {"sensors": sensors})
    cameras = [
        {
            "name": "00_00",
            "type": "hd",
            "resolution": [1920, 1080],
            "panel": 0,
            "node": 0,
            "K": [[1400.0, 0.0, 960.0], [0.0, 1400.0, 540.0], [0.0, 0.0, 1.0]],
            "distCoef": [0.0, 0.0, 0.0, 0.0, 0.0],
            "R": np.eye(3).tolist(),
            "t": [[0.0], [0.0], [300.0]],
        }
    ]
    for k in range(1, 11):
        c = cals[k]
        cameras.append(
            {
                "name": f"50_{k:02d}",
                "type": "kinect-color",
                "resolution": [1920, 1080],
                "panel": 50,
                "node": k,
                "K": [[1050.0, 0.0, 960.0], [0.0, 1050.0, 540.0], [0.0, 0.0, 1.0]],
                "distCoef": [0.0, 0.0, 0.0, 0.0, 0.0],
                "R": c.R_world2color.tolist(),
                "t": [[float(v)] for v in c.t_world2color],
            }
        )
    _dump(seq / f"calibration_{seq_name}.json", {"calibDataSource": "fixture", "cameras": cameras})
    ksync = {
        "kinect": {
            "depth": {f"KINECTNODE{k}": {"univ_time": depth_t.tolist()} for k in nodes},
            "color": {f"KINECTNODE{k}": {"univ_time": depth_t.tolist()} for k in nodes},
        }
    }
    _dump(seq / f"ksynctables_{seq_name}.json", ksync)
    vga_t = 1000.0 + 40.0 * np.arange(int(n * period / 40.0) + 1)
    _dump(
        seq / f"synctables_{seq_name}.json",
        {"hd": {"univ_time": hd_univ.tolist()}, "vga": {"univ_time": vga_t.tolist()}},
    )
    return seq


def _dump(path: Path, doc: dict) -> None:
    with open(path, "w", encoding="utf-8") as f:
        json.dump(doc, f)


# -- UTD-MHAD ------------------------------------------------------------------------------------
#: MAT-file v5 codes (MathWorks "MAT-File Format"): numpy dtype -> (miTYPE of the data, mxCLASS).
_MAT5_TYPES = {
    np.dtype(np.int8): (1, 8),
    np.dtype(np.uint8): (2, 9),
    np.dtype(np.int16): (3, 10),
    np.dtype(np.uint16): (4, 11),
    np.dtype(np.int32): (5, 12),
    np.dtype(np.uint32): (6, 13),
    np.dtype(np.float32): (7, 7),
    np.dtype(np.float64): (9, 6),
    np.dtype(np.int64): (12, 14),
    np.dtype(np.uint64): (13, 15),
}
_MX_DOUBLE = 6
#: The header timestamp the fixtures write (fixed, so the files are reproducible).
MAT5_CREATED = "Thu Jan  1 00:00:00 2015"


def _mat5_element(mi_type: int, data: bytes) -> bytes:
    return struct.pack("<II", mi_type, len(data)) + data + b"\0" * ((-len(data)) % 8)


def write_mat5(
    path: str | Path,
    variables: Mapping[str, np.ndarray],
    *,
    as_double: bool = True,
    platform: str = "PCWIN64",
    created: str = MAT5_CREATED,
) -> Path:
    """Write a MATLAB 5 MAT-file the way MATLAB's ``save`` writes the UTD-MHAD release.

    Layout (MathWorks "MAT-File Format", version 5): a 128-byte header (text
    ``MATLAB 5.0 MAT-file, Platform: <platform>, Created on: <created>``
    padded with spaces to 116 bytes, 8 zero bytes of subsystem offset, version
    0x0100, endian mark ``IM``), then per variable one zlib-compressed
    (``miCOMPRESSED``, level 6) ``miMATRIX`` element: array flags, dimensions
    (``int32``), name, real part. The real part is stored in the array's own
    numpy type; with ``as_double`` the array's MATLAB class is ``double``
    whatever that type is. That is what the release's files hold: ``d_depth``
    is a ``double`` array stored as ``uint16`` (MATLAB keeps whole numbers in
    the smallest integer type) and ``d_skel`` a ``double`` array stored as
    double. ``scipy.io.loadmat`` returns the stored type. Data are written in
    MATLAB's column-major order.

    Args:
        path: the file to write.
        variables: name -> numeric array (any shape; as MATLAB does, a 1D array
            is written as a 1xN row and trailing singleton dimensions beyond
            the second are dropped, so (240, 320, 1) is stored as (240, 320)).
        as_double: class ``double`` (True, the release) or the class of the
            stored type (False).

    Returns:
        ``path``.
    """
    path = Path(path)
    text = f"MATLAB 5.0 MAT-file, Platform: {platform}, Created on: {created}".encode("ascii")
    if len(text) > 116:
        raise ValueRangeError(f"MAT-file header text is {len(text)} bytes, at most 116 fit")
    out = [text.ljust(116, b" ") + b"\0" * 8 + struct.pack("<H", 0x0100) + b"IM"]
    for name, value in variables.items():
        a = np.asarray(value)
        if a.ndim < 2:
            a = a.reshape(1, -1)
        while a.ndim > 2 and a.shape[-1] == 1:  # MATLAB drops trailing singleton dimensions
            a = a[..., 0]
        if a.dtype == bool:
            a = a.astype(np.uint8)
        if a.dtype.newbyteorder("<") not in _MAT5_TYPES:
            raise ValueRangeError(
                f"write_mat5: variable {name!r} has dtype {a.dtype}; expected a numeric type "
                f"({sorted(str(d) for d in _MAT5_TYPES)})"
            )
        mi_type, mx_class = _MAT5_TYPES[a.dtype.newbyteorder("<")]
        if as_double:
            mx_class = _MX_DOUBLE
        body = (
            _mat5_element(6, struct.pack("<II", mx_class, 0))
            + _mat5_element(5, struct.pack(f"<{a.ndim}i", *a.shape))
            + _mat5_element(1, name.encode("ascii"))
            + _mat5_element(mi_type, a.astype(a.dtype.newbyteorder("<")).tobytes(order="F"))
        )
        matrix = struct.pack("<II", 14, len(body)) + body
        packed = zlib.compress(matrix, 6)
        out.append(struct.pack("<II", 15, len(packed)) + packed)
    path.write_bytes(b"".join(out))
    return path


def write_utd_arrays(
    out_dir: str | Path,
    d_depth: np.ndarray,
    d_skel: np.ndarray,
    action: int = 1,
    subject: int = 1,
    trial: int = 1,
    *,
    depth_key: str = DEPTH_KEY,
    skeleton_key: str = SKELETON_KEY,
) -> tuple[Path, Path]:
    """Write raw UTD-MHAD arrays, as given, to ``aA_sS_tT_{depth,skeleton}.mat`` in ``out_dir``.

    No check or conversion: ``d_depth`` should be (240, 320, T) uint16
    millimetres (raw: mirrored, as the Kinect v1 delivers it) and ``d_skel``
    (20, 3, T) float64 metres in the Kinect SDK order and axes, but any array
    is written, so that tests can make bad files. Both are MATLAB ``double``
    variables in the release's layout (:func:`write_mat5`).

    Returns:
        (depth path, skeleton path).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    dpath = out_dir / utd_name(action, subject, trial, "depth")
    spath = out_dir / utd_name(action, subject, trial, "skeleton")
    write_mat5(dpath, {depth_key: d_depth})
    write_mat5(spath, {skeleton_key: d_skel})
    return dpath, spath


def sdk_skeleton(joints3d: np.ndarray) -> np.ndarray:
    """ITOP-15 camera-frame joints (15, 3) -> a plausible 20-joint Kinect SDK skeleton (20, 3).

    The 15 mapped joints are exact (:func:`rposelib.datasets.utd.camera_to_sdk`
    of them, float32 values as the SDK gives); the five SDK joints ITOP has no
    counterpart for are made up: hip_center the mid-hip point, wrists 80% of
    the way from elbow to hand, feet 8 cm in front of (towards the camera) and
    4 cm below the ankles. The reader ignores those five.
    """
    j = np.asarray(joints3d, dtype=np.float32)
    if j.shape != (NUM_JOINTS, 3):
        raise ShapeError(f"joints3d has shape {j.shape}, expected ({NUM_JOINTS}, 3)")
    idx = JOINT_INDEX
    extra = {
        "hip_center": 0.5 * (j[idx["R_Hip"]] + j[idx["L_Hip"]]),
        "left_wrist": 0.2 * j[idx["L_Elbow"]] + 0.8 * j[idx["L_Hand"]],
        "right_wrist": 0.2 * j[idx["R_Elbow"]] + 0.8 * j[idx["R_Hand"]],
        "left_foot": j[idx["L_Foot"]] + np.array([0.0, 0.04, -0.08]),
        "right_foot": j[idx["R_Foot"]] + np.array([0.0, 0.04, -0.08]),
    }
    out = np.zeros((len(SDK_JOINT_NAMES), 3), np.float32)
    out[SDK_TO_ITOP] = j
    for name, p in extra.items():
        out[SDK_JOINT_NAMES.index(name)] = p
    return camera_to_sdk(out)


def write_utd_sequence(
    frames: Sequence[Frame],
    out_dir: str | Path,
    action: int = 1,
    subject: int = 1,
    trial: int = 1,
) -> tuple[Path, Path]:
    """Write frames as one UTD-MHAD sequence, in the release's layout.

    The inverse of :class:`rposelib.datasets.utd.UTDDataset`: ``n`` frames
    become a sequence of ``T = n + 1`` depth and skeleton frames, because the
    skeleton lags the depth by one frame. Frame ``i``'s depth (whole
    millimetres, flipped back to the Kinect's mirrored view with
    :func:`~rposelib.datasets.utd.flip_depth`) is depth frame ``i + 1`` and its
    joints (:func:`sdk_skeleton`) are skeleton frame ``i``; the two unpaired
    slots repeat a neighbour (depth frame 0 = frame 0's depth, skeleton frame
    ``n`` = frame ``n - 1``'s joints; the reader drops both). Reading the
    files back gives the frames' joints exactly (float32) and their depth
    rounded to millimetres with column 0 set to 0 (it has no source column
    after the flip).

    Args:
        frames: 240x320 frames with exactly one person each.
        out_dir: folder to write into (created).
        action, subject, trial: used in the file names.

    Returns:
        (``aA_sS_tT_depth.mat``, ``aA_sS_tT_skeleton.mat``) paths.
    """
    n = len(frames)
    if n == 0:
        raise ValueRangeError("write_utd_sequence needs at least one frame")
    T = n + SKELETON_LAG
    H, W = DEPTH_SHAPE
    d_depth = np.zeros((H, W, T), np.uint16)
    d_skel = np.zeros((len(SDK_JOINT_NAMES), 3, T), np.float64)
    for i, f in enumerate(frames):
        if f.camera.shape != DEPTH_SHAPE:
            raise ShapeError(f"frame {i} has camera shape {f.camera.shape}, expected {DEPTH_SHAPE}")
        if f.num_people != 1:
            raise ValueRangeError(
                f"frame {i} has {f.num_people} people; a UTD-MHAD frame holds exactly one"
            )
        mm = np.clip(np.rint(f.depth.astype(np.float64) * 1000.0), 0, 65535).astype(np.uint16)
        d_depth[:, :, i + SKELETON_LAG] = flip_depth(mm)
        d_skel[:, :, i] = sdk_skeleton(f.people[0].joints3d).astype(np.float64)
    d_depth[:, :, :SKELETON_LAG] = d_depth[:, :, SKELETON_LAG : SKELETON_LAG + 1]
    d_skel[:, :, n:] = d_skel[:, :, n - 1 : n]
    return write_utd_arrays(out_dir, d_depth, d_skel, action, subject, trial)


# -- single files ---------------------------------------------------------------------------------
def write_depth_npy(path: str | Path, depth: np.ndarray, units: str = "mm") -> Path:
    """Save (H, W) metres as ``.npy``: uint16 millimetres (``units="mm"``) or float32 metres."""
    path = Path(path)
    if units == "mm":
        np.save(path, np.clip(np.rint(np.asarray(depth) * 1000.0), 0, 65535).astype(np.uint16))
    elif units == "m":
        np.save(path, np.asarray(depth, dtype=np.float32))
    else:
        raise ValueRangeError(f"units must be 'mm' or 'm', got {units!r}")
    return path


def write_depth_png(path: str | Path, depth: np.ndarray) -> Path:
    """Save (H, W) metres as a 16-bit PNG of millimetres."""

    path = Path(path)
    mm = np.clip(np.rint(np.asarray(depth) * 1000.0), 0, 65535).astype(np.uint16)
    if not cv2.imwrite(str(path), mm):
        raise ValueRangeError(f"OpenCV could not write {path}")
    return path


def write_depth_mat(path: str | Path, depth: np.ndarray, key: str = "depth") -> Path:
    """Save (H, W) metres as a MATLAB ``.mat`` with one float variable ``key`` (metres)."""

    path = Path(path)
    scipy.io.savemat(path, {key: np.asarray(depth, dtype=np.float64)})
    return path
