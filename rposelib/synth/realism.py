"""Realism statistics: numbers that compare synthetic depth frames with real sensor frames.

Every statistic is computed by the same code on synthetic and on real frames,
so that a table of "real sensor vs synthetic preset" compares like with like.
The person silhouette that most statistics need comes from
:func:`person_silhouette`, grown from seed pixels at the person's 2D joints
(synthetic frames: ground-truth joints; labelled real frames: their labels;
unlabelled real frames: a 2D detector's keypoints, found by the caller).

Definitions (per person unless said otherwise; a value that cannot be measured
is ``nan``, never a made-up 0):

* ``band_zero``: share of pixels with depth 0 in the 2-px band just outside the
  silhouette S (S dilated with a 5x5 square, minus S, inside the image).
* ``holes_inside``: share of the pixels of S with depth 0.
* ``body_noise_mm``: standard deviation, millimetres, of the horizontal
  neighbour differences ``z[v, u+1] - z[v, u]`` over pairs where both pixels are
  in S, valid, and ``|difference| < 30 mm`` (at one pixel the surface slope
  mostly cancels; the cut keeps silhouette-internal edges out).
* ``width_chest_m`` / ``width_hips_m``: metric width of S along the chest row
  (the 2D point a quarter of the way from Neck to the hips' centre: the middle
  of Neck and an ITOP-style Torso, and the same height on Panoptic-style labels,
  whose Torso is the hips' centre) and the hip row (mean row of the two hips):
  the run of S pixels along that row that contains the column of the midpoint,
  times the median depth of the run's valid pixels divided by ``fx``. Only for
  people seen within +-40 degrees of frontal (2D shoulder distance, made metric
  at the shoulders' depth, against the 3D shoulder distance; when no 3D joints
  are known every person counts).
* ``beyond_4p5`` (image): share of the valid pixels with depth > 4.5 m.
* ``flying`` (image): among the valid pixels whose centred 5x5 window has a
  valid depth range (max - min) above 0.3 m, the share that lie more than 0.1 m
  from both the window's minimum and maximum (mixed "flying" pixels hang
  between a foreground and a background surface).
* ``bg_p5_m`` / ``bg_p95_m`` (image): 5th and 95th percentile of the valid
  depth outside every silhouette, metres.

The reference frames (real sensors, read-only, in ``../shared/real/`` of a
checkout; see its README) are read by :func:`load_reference_frames`.

Depth everywhere: (H, W) float32 metres, 0 = no reading; pixels (u, v) of the
full frame, u along the width; camera frame OpenCV (x right, y down, z forward).
"""

from __future__ import annotations

import math
import os
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.io
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2, Camera
from rposelib.errors import DataFormatError, RposeError, ShapeError, describe_array
from rposelib.frames import sanitize_depth
from rposelib.skeleton import (
    L_FOOT,
    L_HIP,
    L_KNEE,
    L_SHOULDER,
    LIMBS,
    NECK,
    NUM_JOINTS,
    R_FOOT,
    R_HIP,
    R_KNEE,
    R_SHOULDER,
)

__all__ = [
    "PERSON_KEYS",
    "IMAGE_KEYS",
    "STAT_KEYS",
    "BACKGROUND_KEYS",
    "is_background_removed",
    "ReferenceFrame",
    "person_silhouette",
    "person_statistics",
    "image_statistics",
    "frame_statistics",
    "summarise",
    "load_reference_frames",
    "reference_dir",
    "SENSORS",
    "with_zero_outline",
    "without_zero_outline",
]

#: Per-person statistics (averaged over the people of a frame).
PERSON_KEYS: tuple[str, ...] = (
    "band_zero",
    "holes_inside",
    "body_noise_mm",
    "width_chest_m",
    "width_hips_m",
)
#: Image-level statistics.
IMAGE_KEYS: tuple[str, ...] = ("beyond_4p5", "flying", "bg_p5_m", "bg_p95_m")
#: Every statistic :func:`frame_statistics` returns (plus ``people``, the count of people measured).
STAT_KEYS: tuple[str, ...] = PERSON_KEYS + IMAGE_KEYS

#: Statistics that describe the background; nan on background-removed frames.
BACKGROUND_KEYS: tuple[str, ...] = ("band_zero", "beyond_4p5", "flying", "bg_p5_m", "bg_p95_m")

#: Sensor names of :class:`ReferenceFrame`.
SENSORS: tuple[str, ...] = ("xtion", "kinect_v1", "kinect_v2")

# -- silhouette parameters ---------------------------------------------------------------
#: Neighbours join the region when their depths differ by less than this + GROW_REL * z (metres).
GROW_ABS_M = 0.04
GROW_REL = 0.01
#: Metric margin around the joints' bounding box, metres at the person's depth.
BOX_MARGIN_M = 0.25
#: The box ends this far below the lowest foot joint (the sole lies ~6-9 cm below the ankle).
FOOT_CUT_M = 0.08
#: Seeds snap to the nearest valid pixel within this many pixels of the joint.
SEED_RADIUS_PX = 2
#: With 3D joints known, a seed's surface depth must lie in [z_joint - FRONT, z_joint + BEHIND]:
#: the body surface is in front of the joint centre (up to a torso half-depth and a coat).
SEED_FRONT_M = 0.35
SEED_BEHIND_M = 0.10
#: Without 3D joints, seeds farther than this from the median seed depth are dropped.
SEED_SPREAD_M = 0.6
#: Skeleton gate: a pixel joins only when its 3D point lies within this distance of the
#: person's skeleton (bones between the seeded joints, each pushed SKELETON_DEPTH_M behind
#: its seed's surface depth), so a door or table that touches the person in depth through
#: mixed edge pixels does not leak in; loose coats, skirts and carried things stay within it.
SKELETON_GATE_M = 0.40
SKELETON_DEPTH_M = 0.10
#: Floor plane test: points within this distance of a floor plane never join the silhouette.
FLOOR_TOL_M = 0.03
#: A floor candidate plane's normal must be within this angle of the camera's y axis.
FLOOR_MAX_TILT_DEG = 40.0
#: Frontal view for widths: shoulders within +-40 degrees of the image plane.
FRONTAL_DEG = 40.0
#: Background-removed auto-detection: valid share of the pixels outside the person's box below this.
BG_REMOVED_MAX_SHARE = 0.005

#: Minimum number of neighbour pairs for a noise value.
_MIN_PAIRS = 20


def _check_depth(depth: np.ndarray, camera: Camera | None = None) -> np.ndarray:
    d = np.asarray(depth)
    if d.ndim != 2 or not np.issubdtype(d.dtype, np.floating):
        raise ShapeError(f"depth has {describe_array(d)}, expected (H, W) float32 metres")
    if camera is not None and d.shape != camera.shape:
        raise ShapeError(
            f"depth has shape {d.shape} but camera {camera.name!r} expects {camera.shape}"
        )
    return d.astype(np.float32, copy=False)


def _check_joints2d(joints2d: np.ndarray) -> np.ndarray:
    """(J, 2|3) -> (J, 2) float64 with NaN for joints that are absent (score <= 0 or not finite)."""
    j = np.asarray(joints2d, dtype=np.float64)
    if j.ndim != 2 or j.shape[0] != NUM_JOINTS or j.shape[1] not in (2, 3):
        raise ShapeError(
            f"joints2d has {describe_array(np.asarray(joints2d))}, expected ({NUM_JOINTS}, 2) "
            f"pixels or ({NUM_JOINTS}, 3) u, v, score"
        )
    uv = j[:, :2].copy()
    bad = ~np.all(np.isfinite(uv), axis=1)
    if j.shape[1] == 3:
        bad |= ~(j[:, 2] > 0)
    uv[bad] = np.nan
    return uv


def _check_joints3d(joints3d: np.ndarray | None) -> np.ndarray | None:
    if joints3d is None:
        return None
    j = np.asarray(joints3d, dtype=np.float64)
    if j.shape != (NUM_JOINTS, 3):
        raise ShapeError(
            f"joints3d has {describe_array(np.asarray(joints3d))}, expected ({NUM_JOINTS}, 3) "
            "metres, camera frame"
        )
    return j


def _seeds(
    depth: np.ndarray, uv: np.ndarray, joints3d: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Seed pixels of one person.

    Each present joint inside the image snaps to the nearest-to-camera valid
    pixel within :data:`SEED_RADIUS_PX` (the body is in front of what lies
    behind it). With 3D joints, a seed whose surface depth is not just in front
    of its joint centre is dropped (the joint is occluded: the pixel shows the
    occluder); without, seeds far from the median seed depth are dropped.

    Returns:
        rows, cols: (S,) int64 seed pixels; z: (S,) float64 their depths, metres;
        joints: (S,) int64 the joint each seed belongs to.
    """
    h, w = depth.shape
    r = SEED_RADIUS_PX
    rows, cols, zs, ids = [], [], [], []
    for j in range(NUM_JOINTS):
        if not np.all(np.isfinite(uv[j])):
            continue
        u, v = int(round(uv[j, 0])), int(round(uv[j, 1]))
        if not (0 <= u < w and 0 <= v < h):
            continue
        v0, v1, u0, u1 = max(0, v - r), min(h, v + r + 1), max(0, u - r), min(w, u + r + 1)
        win = depth[v0:v1, u0:u1]
        if not np.any(win > 0):
            continue
        if depth[v, u] > 0:
            vv, uu, z = v, u, float(depth[v, u])
        else:
            masked = np.where(win > 0, win, np.inf)
            k = int(np.argmin(masked))
            vv, uu = v0 + k // win.shape[1], u0 + k % win.shape[1]
            z = float(depth[vv, uu])
        if joints3d is not None:
            zj = joints3d[j, 2]
            if not (zj - SEED_FRONT_M <= z <= zj + SEED_BEHIND_M):
                continue
        rows.append(vv)
        cols.append(uu)
        zs.append(z)
        ids.append(j)
    rows_a, cols_a, z_a = np.array(rows, np.int64), np.array(cols, np.int64), np.array(zs)
    ids_a = np.array(ids, np.int64)
    if joints3d is None and len(z_a):
        keep = np.abs(z_a - np.median(z_a)) <= SEED_SPREAD_M
        rows_a, cols_a, z_a, ids_a = rows_a[keep], cols_a[keep], z_a[keep], ids_a[keep]
    return rows_a, cols_a, z_a, ids_a


def _skeleton_distance(
    points: np.ndarray, uv: np.ndarray, joints: np.ndarray, zs: np.ndarray, camera: Camera
) -> np.ndarray:
    """Distance (m) of each 3D point to the person's skeleton seen from its seeds.

    The skeleton is the same on every kind of frame: each seeded joint is
    back-projected from its 2D position at its seed's surface depth plus
    :data:`SKELETON_DEPTH_M` (from the body's surface to the bone), and the
    bones of :data:`rposelib.skeleton.LIMBS` join the joints seeded at both ends
    (a joint without a seeded neighbour counts as a point).

    Args:
        points: (..., 3) float64 metres, camera frame.
        uv: (15, 2) joint pixels; joints: (S,) seeded joint ids; zs: (S,) their depths, metres.
        camera: intrinsics.

    Returns:
        (...) float64 metres.
    """
    centre = np.full((NUM_JOINTS, 3), np.nan)
    z = zs + SKELETON_DEPTH_M
    centre[joints, 0] = (uv[joints, 0] - camera.cx) / camera.fx * z
    centre[joints, 1] = (uv[joints, 1] - camera.cy) / camera.fy * z
    centre[joints, 2] = z
    seeded = np.zeros(NUM_JOINTS, dtype=bool)
    seeded[joints] = True
    segs = [(a, b) for a, b in LIMBS if seeded[a] and seeded[b]]
    lone = [j for j in joints if not any(j in ab for ab in segs)]
    segs += [(j, j) for j in lone]
    a = centre[[p for p, _ in segs]]
    ab = centre[[q for _, q in segs]] - a
    flat = points.reshape(-1, 3)
    best = np.full(len(flat), np.inf)
    for k in range(len(segs)):
        rel = flat - a[k]
        den = float(ab[k] @ ab[k])
        t = np.clip(rel @ ab[k] / den, 0.0, 1.0) if den > 1e-12 else np.zeros(len(flat))
        np.minimum(best, np.linalg.norm(rel - t[:, None] * ab[k], axis=1), out=best)
    return best.reshape(points.shape[:-1])


def _person_box(
    uv: np.ndarray, camera: Camera, z_person: float, shape: tuple[int, int]
) -> tuple[int, int, int, int]:
    """(v0, v1, u0, u1) half-open box: joints' bbox grown by BOX_MARGIN_M, cut below the feet."""
    h, w = shape
    ok = np.all(np.isfinite(uv), axis=1)
    mu = BOX_MARGIN_M * camera.fx / z_person
    mv = BOX_MARGIN_M * camera.fy / z_person
    u0 = int(math.floor(np.min(uv[ok, 0]) - mu))
    u1 = int(math.ceil(np.max(uv[ok, 0]) + mu)) + 1
    v0 = int(math.floor(np.min(uv[ok, 1]) - mv))
    v1 = int(math.ceil(np.max(uv[ok, 1]) + mv)) + 1
    feet = [f for f in (R_FOOT, L_FOOT) if ok[f]]
    if feet:
        v_cut = float(np.max(uv[feet, 1])) + FOOT_CUT_M * camera.fy / z_person
        v1 = min(v1, int(math.ceil(v_cut)) + 1)
    return max(0, v0), min(h, v1), max(0, u0), min(w, u1)


def _floor_mask(
    points: np.ndarray, valid: np.ndarray, rows_from: int, rng_seed: int = 0
) -> np.ndarray | None:
    """Pixels of the box that lie on a floor-like plane (RANSAC), or None when there is none.

    Candidate points are the valid pixels of the box at or below ``rows_from``
    (the lower legs and what is around them). A plane counts as a floor when its
    normal is within :data:`FLOOR_MAX_TILT_DEG` of the camera's y axis and it
    holds at least 20% of the candidates (and 50 points); legs are vertical and
    never pass the normal test. Deterministic (fixed RNG seed).

    Args:
        points: (h, w, 3) float64 metres, the box's back-projected pixels.
        valid: (h, w) bool.
        rows_from: first box row of the candidate region.

    Returns:
        (h, w) bool: valid pixels within :data:`FLOOR_TOL_M` of the floor plane.
    """
    cand = valid.copy()
    cand[: max(0, rows_from)] = False
    pts = points[cand]
    if len(pts) < 50:
        return None
    rng = np.random.default_rng(rng_seed)
    sub = pts if len(pts) <= 4000 else pts[rng.choice(len(pts), 4000, replace=False)]
    tri = sub[rng.integers(0, len(sub), size=(96, 3))]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1)
    good = norm > 1e-9
    if not np.any(good):
        return None
    n = n[good] / norm[good, None]
    d = -np.einsum("ij,ij->i", n, tri[good, 0])
    upright = np.abs(n[:, 1]) >= math.cos(math.radians(FLOOR_MAX_TILT_DEG))
    if not np.any(upright):
        return None
    n, d = n[upright], d[upright]
    dist = np.abs(sub @ n.T + d)  # (N, K)
    count = (dist < FLOOR_TOL_M).sum(axis=0)
    best = int(np.argmax(count))
    if count[best] < max(50 * len(sub) / len(pts), 0.2 * len(sub)):
        return None
    # refine on its inliers (least squares), then mark every valid box pixel near it
    inl = sub[dist[:, best] < FLOOR_TOL_M]
    c = inl.mean(axis=0)
    _, _, vt = np.linalg.svd(inl - c, full_matrices=False)
    normal = vt[-1]
    if abs(normal[1]) < math.cos(math.radians(FLOOR_MAX_TILT_DEG)):
        normal = n[best]
        c = -d[best] * normal
    full = np.abs((points - c) @ normal) < FLOOR_TOL_M
    return full & valid


def _few_valid_outside(valid: np.ndarray, boxes: list[tuple[int, int, int, int]]) -> bool:
    """True when fewer than BG_REMOVED_MAX_SHARE of the pixels outside every box are valid."""
    outside = np.ones(valid.shape, dtype=bool)
    for v0, v1, u0, u1 in boxes:
        outside[v0:v1, u0:u1] = False
    n_out = int(outside.sum())
    return n_out == 0 or int(valid[outside].sum()) < BG_REMOVED_MAX_SHARE * n_out


def is_background_removed(
    depth: np.ndarray,
    camera: Camera,
    people_joints2d: list[np.ndarray] | np.ndarray,
    people_joints3d: list[np.ndarray] | np.ndarray | None = None,
) -> bool:
    """Whether only the people have readings (the background was removed, as in UTD-MHAD).

    True when fewer than 0.5% of the pixels outside every person's box (the
    box of :func:`person_silhouette`) are valid; False for a frame without
    people that has any valid pixel.

    Args:
        depth: (H, W) float32 metres.
        camera: its intrinsics.
        people_joints2d: one (15, 2) or (15, 3) array per person.
        people_joints3d: one (15, 3) array per person, or None.
    """
    d = _check_depth(depth, camera)
    j2 = list(people_joints2d)
    j3 = [None] * len(j2) if people_joints3d is None else list(people_joints3d)
    boxes = []
    for a, b in zip(j2, j3, strict=True):
        uv = _check_joints2d(a)
        _, _, zs, _ = _seeds(d, uv, _check_joints3d(b))
        if len(zs):
            boxes.append(_person_box(uv, camera, float(np.median(zs)), d.shape))
    return _few_valid_outside(d > 0, boxes)


def person_silhouette(
    depth: np.ndarray,
    camera: Camera,
    joints2d: np.ndarray,
    *,
    background_removed: bool | None = None,
    joints3d: np.ndarray | None = None,
) -> np.ndarray:
    """One person's silhouette S, the same rule on synthetic and on real frames.

    Rule: seeds at the person's 2D joints (snapped to a valid pixel within 2 px;
    with ``joints3d``, a seed whose depth is not just in front of its joint
    centre is dropped, so an occluded joint does not seed its occluder); region
    grown over valid pixels joining 4-neighbours whose depths differ by less
    than 4 cm + 1% of z; growth limited to the joints' bounding box grown by
    25 cm (metric, at the person's median seed depth) on each side and cut 8 cm
    below the lowest foot joint; pixels on a floor-like plane found by RANSAC
    in the lower part of the box (normal within 40 degrees of the camera's y
    axis) never join, so a floor that touches the feet does not leak in; nor do
    pixels farther than 40 cm from the person's skeleton (its seeded joints,
    back-projected 10 cm behind their surface, joined by the bones), so that a
    door or table bridged to the person by mixed edge pixels stays out; then
    holes filled (``scipy.ndimage.binary_fill_holes``), so that zero pixels
    enclosed by the body count as silhouette.

    On background-removed frames (only people have readings, e.g. UTD-MHAD),
    S is the nonzero region (4-connected components) holding a seed, holes
    filled.

    Args:
        depth: (H, W) float32 metres, 0 = no reading.
        camera: intrinsics of ``depth``.
        joints2d: (15, 2) pixels, or (15, 3) u, v, score (score 0 = absent);
            absent or non-finite joints are ignored.
        background_removed: True/False, or None to decide from the frame: True
            when fewer than 0.5% of the pixels outside the person's box are valid.
        joints3d: (15, 3) metres, camera frame, or None (seed depth check).

    Returns:
        (H, W) bool; all False when no seed pixel is found.
    """
    d = _check_depth(depth, camera)
    uv = _check_joints2d(joints2d)
    j3 = _check_joints3d(joints3d)
    h, w = d.shape
    out = np.zeros((h, w), dtype=bool)
    rows, cols, zs, seeded = _seeds(d, uv, j3)
    if len(rows) == 0:
        return out
    z_person = float(np.median(zs))
    v0, v1, u0, u1 = _person_box(uv, camera, z_person, (h, w))
    valid = d > 0
    if background_removed is None:
        background_removed = _few_valid_outside(valid, [(v0, v1, u0, u1)])
    if background_removed:
        lab, _ = ndimage.label(valid)
        ids = np.unique(lab[rows, cols])
        ids = ids[ids > 0]
        return ndimage.binary_fill_holes(np.isin(lab, ids))

    box = d[v0:v1, u0:u1].astype(np.float64)
    bh, bw = box.shape
    bvalid = box > 0
    # back-project the box (for the floor test)
    vv, uu = np.mgrid[v0:v1, u0:u1]
    pts = np.stack(
        [box * (uu - camera.cx) / camera.fx, box * (vv - camera.cy) / camera.fy, box], axis=-1
    )
    knees = [k for k in (R_KNEE, L_KNEE) if np.all(np.isfinite(uv[k]))]
    if knees:
        from_row = int(np.min(uv[knees, 1])) - v0
    else:
        from_row = int(0.65 * bh)
    floor = _floor_mask(pts, bvalid, from_row)
    grow = bvalid if floor is None else bvalid & ~floor
    grow &= _skeleton_distance(pts, uv, seeded, zs, camera) < SKELETON_GATE_M
    # seeds that sit on the floor plane still seed (they are the feet's soles)
    grow[rows - v0, cols - u0] = bvalid[rows - v0, cols - u0]

    idx = np.arange(bh * bw).reshape(bh, bw)
    thr_h = GROW_ABS_M + GROW_REL * 0.5 * (box[:, 1:] + box[:, :-1])
    eh = grow[:, 1:] & grow[:, :-1] & (np.abs(box[:, 1:] - box[:, :-1]) < thr_h)
    thr_v = GROW_ABS_M + GROW_REL * 0.5 * (box[1:] + box[:-1])
    ev = grow[1:] & grow[:-1] & (np.abs(box[1:] - box[:-1]) < thr_v)
    a = np.concatenate([idx[:, :-1][eh], idx[:-1][ev]])
    b = np.concatenate([idx[:, 1:][eh], idx[1:][ev]])
    graph = coo_matrix((np.ones(len(a), np.int8), (a, b)), shape=(bh * bw, bh * bw))
    _, lab = connected_components(graph, directed=False)
    lab = lab.reshape(bh, bw)
    seed_labels = np.unique(lab[rows - v0, cols - u0])
    region = np.isin(lab, seed_labels) & grow
    region[rows - v0, cols - u0] = True
    out[v0:v1, u0:u1] = region
    return ndimage.binary_fill_holes(out)


def _run_width(sil: np.ndarray, depth: np.ndarray, row: float, col: float, fx: float) -> float:
    """Metric width (m) of the run of S along ``row`` that contains ``col`` (nan if none)."""
    h, w = sil.shape
    r, c = int(round(row)), int(round(col))
    if not (0 <= r < h and 0 <= c < w):
        return math.nan
    line = sil[r]
    if not line[c]:
        return math.nan
    left = c
    while left > 0 and line[left - 1]:
        left -= 1
    right = c
    while right < w - 1 and line[right + 1]:
        right += 1
    zs = depth[r, left : right + 1]
    zs = zs[zs > 0]
    if len(zs) == 0:
        return math.nan
    return float((right - left + 1) * np.median(zs) / fx)


def _frontal(uv: np.ndarray, joints3d: np.ndarray | None, camera: Camera) -> bool:
    """Shoulders within +-FRONTAL_DEG of the image plane (always True without 3D joints)."""
    if joints3d is None:
        return True
    s3 = joints3d[R_SHOULDER] - joints3d[L_SHOULDER]
    l3 = float(np.linalg.norm(s3))
    if not (l3 > 1e-6) or not np.all(np.isfinite(uv[[R_SHOULDER, L_SHOULDER]])):
        return False
    z = 0.5 * (joints3d[R_SHOULDER, 2] + joints3d[L_SHOULDER, 2])
    du = (uv[R_SHOULDER, 0] - uv[L_SHOULDER, 0]) * z / camera.fx
    dv = (uv[R_SHOULDER, 1] - uv[L_SHOULDER, 1]) * z / camera.fy
    return math.hypot(du, dv) / l3 >= math.cos(math.radians(FRONTAL_DEG))


def person_statistics(
    depth: np.ndarray,
    camera: Camera,
    silhouette: np.ndarray,
    joints2d: np.ndarray,
    joints3d: np.ndarray | None = None,
) -> dict[str, float]:
    """Per-person statistics of one silhouette (definitions in the module docstring).

    Args:
        depth: (H, W) float32 metres, 0 = no reading.
        camera: intrinsics (``fx`` turns pixel runs into metres).
        silhouette: (H, W) bool, from :func:`person_silhouette`.
        joints2d: (15, 2) pixels or (15, 3) u, v, score (score 0 = absent).
        joints3d: (15, 3) metres or None; with it, widths count only for people
            seen within +-40 degrees of frontal.

    Returns:
        ``band_zero`` (share 0..1), ``holes_inside`` (share), ``body_noise_mm``
        (mm), ``width_chest_m``, ``width_hips_m`` (metres); nan where not
        measurable (empty silhouette, too few pairs, joint missing, not frontal).
    """
    d = _check_depth(depth, camera)
    sil = np.asarray(silhouette, dtype=bool)
    if sil.shape != d.shape:
        raise ShapeError(f"silhouette has shape {sil.shape}, expected the depth's {d.shape}")
    uv = _check_joints2d(joints2d)
    j3 = _check_joints3d(joints3d)
    nan = math.nan
    res = dict.fromkeys(PERSON_KEYS, nan)
    if not sil.any():
        return res
    valid = d > 0
    band = ndimage.binary_dilation(sil, structure=np.ones((5, 5), bool)) & ~sil
    if band.any():
        res["band_zero"] = float(np.mean(~valid[band]))
    res["holes_inside"] = float(np.mean(~valid[sil]))
    both = sil[:, 1:] & sil[:, :-1] & valid[:, 1:] & valid[:, :-1]
    diff = (d[:, 1:].astype(np.float64) - d[:, :-1])[both]
    diff = diff[np.abs(diff) < 0.030]
    if len(diff) >= _MIN_PAIRS:
        res["body_noise_mm"] = float(np.std(diff) * 1000.0)
    if _frontal(uv, j3, camera):
        if np.all(np.isfinite(uv[[NECK, R_HIP, L_HIP]])):
            # a quarter of the way from the neck to the hips' centre: the chest
            # whatever the dataset calls Torso (ITOP: mid-spine; Panoptic: the hips' centre)
            mid = 0.75 * uv[NECK] + 0.125 * (uv[R_HIP] + uv[L_HIP])
            res["width_chest_m"] = _run_width(sil, d, mid[1], mid[0], camera.fx)
        if np.all(np.isfinite(uv[[R_HIP, L_HIP]])):
            mid = 0.5 * (uv[R_HIP] + uv[L_HIP])
            res["width_hips_m"] = _run_width(sil, d, mid[1], mid[0], camera.fx)
    return res


def _window_minmax(depth: np.ndarray, size: int = 5) -> tuple[np.ndarray, np.ndarray]:
    valid = depth > 0
    big = np.float32(np.finfo(np.float32).max)
    lo = ndimage.minimum_filter(np.where(valid, depth, big), size=size, mode="constant", cval=big)
    hi = ndimage.maximum_filter(np.where(valid, depth, 0), size=size, mode="constant", cval=0)
    return lo, hi


def image_statistics(depth: np.ndarray, silhouettes: list[np.ndarray]) -> dict[str, float]:
    """Image-level statistics (definitions in the module docstring).

    Args:
        depth: (H, W) float32 metres, 0 = no reading.
        silhouettes: the people's (H, W) bool silhouettes (may be empty).

    Returns:
        ``beyond_4p5`` (share of valid pixels with depth > 4.5 m), ``flying``
        (share of flying pixels among valid pixels at > 0.3 m jumps),
        ``bg_p5_m`` and ``bg_p95_m`` (metres, valid depth outside every
        silhouette); nan where there is nothing to measure.
    """
    d = _check_depth(depth)
    valid = d > 0
    res = dict.fromkeys(IMAGE_KEYS, math.nan)
    n_valid = int(valid.sum())
    if n_valid == 0:
        return res
    res["beyond_4p5"] = float((d > 4.5).sum() / n_valid)
    lo, hi = _window_minmax(d)
    jump = valid & (hi - lo > 0.3)
    if jump.any():
        flying = jump & (d - lo > 0.1) & (hi - d > 0.1)
        res["flying"] = float(flying.sum() / jump.sum())
    people = np.zeros(d.shape, dtype=bool)
    for s in silhouettes:
        s = np.asarray(s, dtype=bool)
        if s.shape != d.shape:
            raise ShapeError(f"silhouette has shape {s.shape}, expected the depth's {d.shape}")
        people |= s
    bg = d[valid & ~people]
    if len(bg):
        res["bg_p5_m"] = float(np.percentile(bg, 5))
        res["bg_p95_m"] = float(np.percentile(bg, 95))
    return res


def frame_statistics(
    depth: np.ndarray,
    camera: Camera,
    people_joints2d: list[np.ndarray] | np.ndarray,
    people_joints3d: list[np.ndarray] | np.ndarray | None = None,
    *,
    background_removed: bool | None = None,
) -> dict[str, float]:
    """All statistics of one frame: per-person ones averaged over its people, image-level ones.

    Args:
        depth: (H, W) float32 metres.
        camera: its intrinsics.
        people_joints2d: one (15, 2) or (15, 3) array per person (seeds).
        people_joints3d: one (15, 3) array per person, or None.
        background_removed: True/False, or None to decide with
            :func:`is_background_removed`; passed to :func:`person_silhouette`.

    Returns:
        :data:`STAT_KEYS` plus ``people`` (how many people were given) and
        ``background_removed`` (1.0 or 0.0); the per-person keys are nan-aware
        means over people (nan if none). On a background-removed frame the
        keys of :data:`BACKGROUND_KEYS` are nan (they describe the background).
    """
    d = _check_depth(depth, camera)
    j2 = list(people_joints2d)
    j3 = [None] * len(j2) if people_joints3d is None else list(people_joints3d)
    if len(j3) != len(j2):
        raise ShapeError(f"people_joints3d has {len(j3)} people but people_joints2d has {len(j2)}")
    if background_removed is None:
        background_removed = bool(j2) and is_background_removed(d, camera, j2, j3)
    sils, rows = [], []
    for a, b in zip(j2, j3, strict=True):
        s = person_silhouette(d, camera, a, background_removed=background_removed, joints3d=b)
        sils.append(s)
        rows.append(person_statistics(d, camera, s, a, b))
    out = {k: _nanmean([r[k] for r in rows]) for k in PERSON_KEYS}
    out.update(image_statistics(d, sils))
    if background_removed:
        # nothing but people has readings: there is no outline, no background and no jump
        # to a background to measure, so these are not comparable with a full frame
        for k in BACKGROUND_KEYS:
            out[k] = math.nan
    out["people"] = float(len(j2))
    out["background_removed"] = float(background_removed)
    return out


def _nanmean(values: list[float]) -> float:
    a = np.asarray([v for v in values if v is not None], dtype=np.float64)
    a = a[np.isfinite(a)]
    return float(a.mean()) if len(a) else math.nan


def summarise(rows: list[dict[str, float]]) -> dict[str, float]:
    """Nan-aware mean of every key over rows (a key missing from a row counts as nan).

    Returns:
        key -> mean of the finite values (nan when none), plus ``frames`` (len(rows)).
    """
    keys: list[str] = []
    for r in rows:
        keys.extend(k for k in r if k not in keys)
    out = {k: _nanmean([r.get(k, math.nan) for r in rows]) for k in keys}
    out["frames"] = float(len(rows))
    return out


# -- reference frames ------------------------------------------------------------------
@dataclass
class ReferenceFrame:
    """One real sensor frame for the realism benchmark.

    Attributes:
        name: file name (and frame id for UTD-MHAD).
        sensor: ``"xtion"`` (ITOP), ``"kinect_v1"`` (UTD-MHAD) or ``"kinect_v2"`` (CMU Panoptic).
        depth: (H, W) float32 metres, 0 = no reading.
        camera: intrinsics (ITOP Xtion for 320x240 frames, Panoptic Kinect v2 for 512x424).
        joints2d: (P, 15, 2) float32 pixels, or None when the frame has no labels.
        joints3d: (P, 15, 3) float32 metres, camera frame, or None.
        background_removed: True when only the people have readings (UTD-MHAD).
    """

    name: str
    sensor: str
    depth: np.ndarray
    camera: Camera
    joints2d: np.ndarray | None = None
    joints3d: np.ndarray | None = None
    background_removed: bool = False


#: How many UTD-MHAD frames :func:`load_reference_frames` keeps by default.
UTD_FRAMES = 40


def _fail(path: Path, why: str) -> DataFormatError:
    return DataFormatError(f"{path}: {why}")


def _finish_depth(raw: np.ndarray, path: Path, shape: tuple[int, int], mm: bool) -> np.ndarray:
    if raw.shape != shape:
        raise _fail(path, f"has {describe_array(raw)}, expected (H, W) = {shape}")
    d = raw.astype(np.float32)
    if mm:
        d = d / np.float32(1000.0)
    d, _ = sanitize_depth(d)
    return d


def _read_itop_npy(path: Path) -> ReferenceFrame:
    """ITOP .npy: uint16 millimetres or float (float16) metres, 240x320."""
    try:
        raw = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise _fail(path, f"not a readable .npy array ({exc})") from exc
    if np.issubdtype(raw.dtype, np.integer):
        mm = True
    elif np.issubdtype(raw.dtype, np.floating):
        finite = raw[np.isfinite(raw)]
        if finite.size and float(finite.max()) >= 20.0:
            raise _fail(path, f"float depth with max {float(finite.max()):.4g}: expected metres")
        mm = False
    else:
        raise _fail(path, f"has {describe_array(raw)}, expected uint16 mm or float metres")
    d = _finish_depth(raw, path, ITOP_XTION.shape, mm)
    return ReferenceFrame(path.name, "xtion", d, ITOP_XTION)


def _read_panoptic_mat(path: Path) -> ReferenceFrame:
    """CMU Panoptic .mat: key ``depth``, float64 metres, 424x512."""
    try:
        mat = scipy.io.loadmat(path)
    except (ValueError, OSError, NotImplementedError, TypeError) as exc:
        raise _fail(path, f"not a readable MATLAB .mat file ({exc})") from exc
    if "depth" not in mat:
        keys = sorted(k for k in mat if not k.startswith("__"))
        raise _fail(path, f"missing key 'depth'; found keys {keys}")
    raw = np.asarray(mat["depth"])
    if not np.issubdtype(raw.dtype, np.number):
        raise _fail(path, f"key 'depth' has {describe_array(raw)}, expected float metres")
    mm = bool(np.issubdtype(raw.dtype, np.integer))
    d = _finish_depth(raw, path, PANOPTIC_KINECT2.shape, mm)
    return ReferenceFrame(path.name, "kinect_v2", d, PANOPTIC_KINECT2)


def _utd_order(frames: np.ndarray) -> list[int]:
    """Indices of a deterministic spread of UTD frames: round-robin over (action, subject)."""
    groups: dict[tuple[int, int], list[int]] = {}
    for i, f in enumerate(frames):
        m = re.match(r"a(\d+)_s(\d+)_", str(f))
        key = (int(m.group(1)), int(m.group(2))) if m else (0, 0)
        groups.setdefault(key, []).append(i)
    keys = sorted(groups)
    order: list[int] = []
    depth_k = 0
    while len(order) < len(frames):
        for k in keys:
            g = groups[k]
            # the middle frames of a sequence first (the action is under way), then the rest
            centre = (len(g) - 1) / 2
            mid = sorted(range(len(g)), key=lambda t, c=centre: abs(t - c))
            if depth_k < len(g):
                order.append(g[mid[depth_k]])
        depth_k += 1
    return order


def _read_utd_npz(path: Path, n_frames: int) -> list[ReferenceFrame]:
    """UTD-MHAD npz: ``depth_mm`` (N, 240, 320) uint16, ``joints3d`` (N, 15, 3), ``frame`` (N,)."""
    try:
        z = np.load(path, allow_pickle=False)
        files = set(z.files)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise _fail(path, f"not a readable .npz archive ({exc})") from exc
    missing = {"depth_mm", "joints3d", "frame"} - files
    if missing:
        raise _fail(path, f"missing arrays {sorted(missing)}; found {sorted(files)}")
    try:
        depth_mm, j3, names = z["depth_mm"], z["joints3d"], z["frame"]
    except (ValueError, OSError, zipfile.BadZipFile) as exc:
        raise _fail(path, f"cannot read its arrays ({exc})") from exc
    n = len(depth_mm)
    if depth_mm.ndim != 3 or depth_mm.shape[1:] != ITOP_XTION.shape:
        raise _fail(path, f"depth_mm has {describe_array(depth_mm)}, expected (N, 240, 320)")
    if not np.issubdtype(depth_mm.dtype, np.integer):
        raise _fail(path, f"depth_mm has {describe_array(depth_mm)}, expected uint16 millimetres")
    if j3.shape != (n, NUM_JOINTS, 3) or len(names) != n:
        raise _fail(
            path,
            f"joints3d has {describe_array(j3)} and frame has {len(names)} entries, expected "
            f"({n}, {NUM_JOINTS}, 3) and {n}",
        )
    out = []
    for i in _utd_order(names)[:n_frames]:
        d = _finish_depth(depth_mm[i], path, ITOP_XTION.shape, True)
        joints = j3[i].astype(np.float64)
        if not np.all(np.isfinite(joints)) or np.any(joints[:, 2] <= 0):
            continue
        uv, _ = ITOP_XTION.project(joints)
        out.append(
            ReferenceFrame(
                f"{path.name}:{names[i]}",
                "kinect_v1",
                d,
                ITOP_XTION,
                joints2d=uv[None].astype(np.float32),
                joints3d=joints[None].astype(np.float32),
                background_removed=True,
            )
        )
    return out


def reference_dir() -> Path:
    """Where the real reference frames are looked for.

    ``$RPOSE_REAL_DIR`` when set, else ``../shared/real`` beside the checkout
    (the folder may be missing: :func:`load_reference_frames` then gives ``[]``).
    """
    env = os.environ.get("RPOSE_REAL_DIR")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3] / "shared" / "real"


def load_reference_frames(
    folder: str | Path, *, utd_frames: int = UTD_FRAMES
) -> list[ReferenceFrame]:
    """The real frames of ``folder`` (the layout of ``../shared/real/``, see its README).

    Reads, in sorted order: ``ITOP_*.npy`` (Asus Xtion, 240x320, uint16 mm or
    float metres), ``panoptic*.mat`` (Kinect v2, key ``depth``, metres,
    424x512; camera :data:`~rposelib.camera.PANOPTIC_KINECT2`) and
    ``utd_mhad*.npz`` (Kinect v1, background removed, 3D labels in the OpenCV
    camera frame; ``utd_frames`` frames spread round-robin over (action,
    subject), middle of each sequence first; the labels are projected with the
    ITOP Xtion intrinsics, which the README says match UTD's to 0.03%).
    Other files are ignored.

    Args:
        folder: the folder; a missing folder gives ``[]``.
        utd_frames: how many UTD-MHAD frames to keep.

    Returns:
        list of :class:`ReferenceFrame`.

    Raises:
        DataFormatError: a matching file that cannot be read or has the wrong
            layout (the message names the file).
    """
    folder = Path(folder)
    if not folder.is_dir():
        return []
    out: list[ReferenceFrame] = []
    for p in sorted(folder.iterdir()):
        if not p.is_file():
            continue
        name = p.name.lower()
        try:
            if name.startswith("itop") and name.endswith(".npy"):
                out.append(_read_itop_npy(p))
            elif name.startswith("panoptic") and name.endswith(".mat"):
                out.append(_read_panoptic_mat(p))
            elif name.startswith("utd") and name.endswith(".npz"):
                out.extend(_read_utd_npz(p, utd_frames))
        except RposeError:
            raise
        except Exception as exc:  # any other reader failure still names the file
            why = f"cannot be read as a reference frame ({type(exc).__name__}: {exc})"
            raise _fail(p, why) from exc
    return out


def _people_union(masks: np.ndarray | list[np.ndarray], shape: tuple[int, ...]) -> np.ndarray:
    union = np.zeros(shape, bool)
    for m in masks:
        m = np.asarray(m, dtype=bool)
        if m.shape != shape:
            raise ShapeError(f"person mask has {describe_array(m)}, expected the depth's {shape}")
        union |= m
    return union


def with_zero_outline(
    depth: np.ndarray, masks: np.ndarray | list[np.ndarray], width: int = 1
) -> np.ndarray:
    """The depth with a ``width``-px zero outline just outside the people's silhouettes.

    The artefact of the first synthetic world's sensor model (every silhouette ringed
    by zeros) that no real sensor makes: a model that keys on it changes its
    confidences when it is added (issue 16's outline test).

    Args:
        depth: (H, W) float32 metres, 0 = no reading.
        masks: the people's (H, W) bool masks (a list or a (P, H, W) array).
        width: outline width, pixels (8-connected dilation steps).

    Returns:
        (H, W) float32 copy; pixels within ``width`` px outside the union of the
        masks set to 0, the people's own pixels untouched.
    """
    depth = np.asarray(depth, dtype=np.float32)
    if depth.ndim != 2:
        raise ShapeError(f"depth has {describe_array(depth)}, expected (H, W) float32 metres")
    union = _people_union(masks, depth.shape)
    ring = ndimage.binary_dilation(union, np.ones((3, 3), bool), iterations=int(width)) & ~union
    out = depth.copy()
    out[ring] = 0.0
    return out


def without_zero_outline(
    depth: np.ndarray, masks: np.ndarray | list[np.ndarray], width: int = 2, reach: int = 4
) -> np.ndarray:
    """The depth with the zeros just outside the people's silhouettes filled.

    Each zero pixel within ``width`` px outside the people takes the depth of the
    nearest valid background pixel (not a person's) within ``reach`` px; where
    there is none (a background-removed frame) it stays 0. The inverse of
    :func:`with_zero_outline` as far as the frame allows.

    Args:
        depth: (H, W) float32 metres, 0 = no reading.
        masks: the people's (H, W) bool masks.
        width: band width outside the silhouettes, pixels.
        reach: how far to look for a background reading, pixels.

    Returns:
        (H, W) float32 copy.
    """
    depth = np.asarray(depth, dtype=np.float32)
    if depth.ndim != 2:
        raise ShapeError(f"depth has {describe_array(depth)}, expected (H, W) float32 metres")
    union = _people_union(masks, depth.shape)
    band = ndimage.binary_dilation(union, np.ones((3, 3), bool), iterations=int(width)) & ~union
    holes = band & ~(depth > 0)
    background = (depth > 0) & ~union
    out = depth.copy()
    if not holes.any() or not background.any():
        return out
    dist, (iv, iu) = ndimage.distance_transform_edt(~background, return_indices=True)
    fill = holes & (dist <= reach)
    out[fill] = depth[iv[fill], iu[fill]]
    return out
