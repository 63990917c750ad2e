"""Synthetic depth frames of people: the generator every notebook starts from.

``frame = make_frame(preset, seed, index)`` draws everything about frame
``index`` from its own random stream ``numpy.random.default_rng([seed, index])``,
so frame ``i`` depends only on ``(seed, i)``: generation can be split into
pieces or run in parallel and gives identical arrays.

Per frame: sample the scene (camera pose, surroundings, people's placement,
anthropometry and actions) → joint angles → forward kinematics → volumetric
bodies → put each body on the floor at its place and yaw → ray cast the clean
depth and the instance map → visibility of every joint → sensor model.

**Visibility rule.** A joint is *visible* when (1) its projection lies inside
the image, (2) the nearest rendered surface at its pixel (the pixel that
contains the projection, on the clean render) belongs to the same person, and
(3) that surface lies no more than ``r_j + VISIBILITY_MARGIN`` in front of the
joint, where ``r_j`` is the body radius around joint ``j``
(:func:`rposelib.synth.body.joint_radii`). A joint hidden by another person,
by the surroundings, or by a nearer part of its own body (an arm in front of
the torso, the far shoulder of a person seen from the side) is not visible.
Sensor holes do not change visibility: a visible joint may sit on a pixel with
no reading, as with a real sensor.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import multiprocessing
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import replace
from typing import Any

import cv2
import numpy as np
from tqdm import tqdm

from rposelib import skeleton as sk
from rposelib.errors import ValueRangeError
from rposelib.frames import Frame, Person
from rposelib.synth.avatar import identity, pose_vertices, stack_shapes
from rposelib.synth.body import (
    TEMPLATE_VERTICES,
    body_primitives,
    joint_radii,
    lowest_points,
    primitive_mesh,
)
from rposelib.synth.devices import get_device
from rposelib.synth.labels import JointDefinition, get_joint_definition
from rposelib.synth.poses import _rot, forward_kinematics, sample_pose_params
from rposelib.synth.render import (
    box_meshes,
    render_background,
    render_meshes,
    render_people,
    render_scene,
    render_surroundings,
)
from rposelib.synth.rooms import sample_room
from rposelib.synth.scene import ScenePreset, SceneSpec, get_preset, sample_scene

__all__ = [
    "generate",
    "iter_frames",
    "make_frame",
    "make_frame_and_render",
    "parallel_frames",
    "pool_context",
    "compute_visibility",
    "VISIBILITY_MARGIN",
]

#: Vertices per body primitive in the meshes (see :func:`rposelib.synth.body.template_mesh`).
MESH_GROUP = TEMPLATE_VERTICES
#: Extra depth tolerance of the visibility rule, metres.
VISIBILITY_MARGIN = 0.05


#: Most people one synthetic frame may be asked for (``people=`` option).
MAX_PEOPLE = 12


def check_generate_args(preset: str, n_frames: int, seed: int) -> None:
    get_preset(preset)
    if isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)):
        raise ValueRangeError(f"n_frames must be an integer, got {n_frames!r}")
    if n_frames <= 0:
        raise ValueRangeError(f"n_frames must be >= 1, got {n_frames}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueRangeError(f"seed must be a non-negative integer, got {seed!r}")


def compute_visibility(
    joints3d: np.ndarray,
    joints2d: np.ndarray,
    radii: np.ndarray,
    clean_depth: np.ndarray,
    instance: np.ndarray,
    margin: float = VISIBILITY_MARGIN,
) -> np.ndarray:
    """Per-joint visibility from the clean render (the rule in the module docstring).

    Args:
        joints3d: (P, J, 3) metres, camera frame.
        joints2d: (P, J, 2) pixels.
        radii: (P, J) body radius around each joint, metres.
        clean_depth: (H, W) float32 rendered depth before the sensor model, 0 = nothing.
        instance: (H, W) uint8 person index + 1, 0 = no person.
        margin: extra tolerance, metres.

    Returns:
        (P, J) bool.
    """
    P = joints3d.shape[0]
    H, W = clean_depth.shape
    u = np.floor(joints2d[..., 0] + 0.5).astype(np.int64)
    v = np.floor(joints2d[..., 1] + 0.5).astype(np.int64)
    inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
    uc = np.clip(u, 0, W - 1)
    vc = np.clip(v, 0, H - 1)
    owner = instance[vc, uc].astype(np.int64)
    surf = clean_depth[vc, uc]
    same = owner == (np.arange(P)[:, None] + 1)
    near_enough = surf >= joints3d[..., 2] - (radii + margin)
    return inside & same & near_enough


def _place(
    spec: SceneSpec, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Pose, dress and place the people of a scene; returns camera-frame joints and mesh."""
    n = spec.num_people
    params = sample_pose_params(rng, spec.actions)
    joints, frames = forward_kinematics(params, spec.bodies)
    prims = body_primitives(joints, frames, spec.bodies)
    low = lowest_points(prims, n)  # each body's lowest point goes onto the floor
    R_yaw = _rot(1, spec.yaw_deg)
    R_total = spec.rotation[None] @ R_yaw  # body -> camera
    t_room = spec.positions + np.stack([np.zeros(n), -low, np.zeros(n)], axis=-1)
    t_total = (t_room - spec.cam_pos) @ spec.rotation.T
    joints_cam = np.einsum("pij,pkj->pki", R_total, joints) + t_total[:, None, :]
    hips = (joints[:, sk.L_HIP] + joints[:, sk.R_HIP]) / 2
    hips_room = np.einsum("pij,pj->pi", R_yaw, hips) + t_room
    fwd_room = R_yaw[:, :, 2]
    verts_cam, tris, tri_owner = primitive_mesh(prims.transformed(R_total, t_total))
    seats = []
    for p in range(n):  # a stool under people who sit
        if spec.actions[p] == "sitting":
            top = hips_room[p, 1] - 0.11 * spec.bodies.scale[p]
            c = hips_room[p] - 0.06 * fwd_room[p]
            half = 0.19
            seats.append([[c[0] - half, 0.0, c[2] - half], [c[0] + half, top, c[2] + half]])
    extra = {"tri_owner": tri_owner, "params": params, "seats": np.asarray(seats).reshape(-1, 2, 3)}
    return joints_cam, verts_cam, tris, extra


def make_frame(
    preset: str,
    seed: int,
    index: int,
    *,
    timings: dict | None = None,
    people: tuple[int, int] | None = None,
) -> Frame:
    """Frame ``index`` of the stream ``(preset, seed)``.

    Args:
        preset: ``"itop"`` or ``"panoptic"``.
        seed: non-negative integer.
        index: frame index, >= 0.
        timings: if given, seconds spent per stage are added to it (for benchmarks).
        people: ``(min, max)`` people per frame instead of the preset's (e.g.
            ``(8, 8)`` for a crowd); the scene places as many as fit, so check
            ``frame.num_people``.

    Returns:
        A :class:`~rposelib.frames.Frame` with depth (H, W) float32 metres
        (mm-quantised, 0 = no reading), the preset's camera, one
        :class:`~rposelib.frames.Person` per person (joints3d camera frame,
        joints2d, visible, mask, person_id = index in the frame) and meta
        ``{"source": "synth", "preset", "seed", "index", "actions", ...}``.
    """
    return make_frame_and_render(preset, seed, index, timings=timings, people=people)[0]


def _with_people(pre: ScenePreset, people: tuple[int, int] | None) -> ScenePreset:
    if people is None:
        return pre
    try:
        lo, hi = (int(v) for v in people)
    except (TypeError, ValueError):
        raise ValueRangeError(
            f"people must be a (min, max) pair of integers, got {people!r}"
        ) from None
    if not 1 <= lo <= hi <= MAX_PEOPLE:
        raise ValueRangeError(
            f"people must satisfy 1 <= min <= max <= {MAX_PEOPLE}, got {people!r}"
        )
    if pre.people == (1, 1) and (lo, hi) != (1, 1):
        raise ValueRangeError(
            f"the {pre.name!r} preset places exactly one person; people={people!r} needs a "
            "multi-person preset such as 'panoptic'"
        )
    return replace(pre, people=(lo, hi))


def make_frame_and_render(
    preset: str,
    seed: int,
    index: int,
    *,
    timings: dict | None = None,
    people: tuple[int, int] | None = None,
) -> tuple[Frame, np.ndarray, np.ndarray]:
    """:func:`make_frame` plus the clean render the sensor model started from.

    Returns:
        frame: exactly ``make_frame(preset, seed, index)``.
        clean_depth: (H, W) float32 metres, the ray-cast depth before the
            sensor model (0 where nothing is hit).
        instance: (H, W) uint8, person index + 1 of the nearest surface, 0 = none
            (the map the visibility rule reads).
    """
    pre = _with_people(get_preset(preset), people)
    for name, value in (("seed", seed), ("index", index)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueRangeError(f"{name} must be a non-negative integer, got {value!r}")
    if pre.world == 2:
        return _make_realistic(pre, int(seed), int(index), _Clock(timings))
    clock = _Clock(timings)
    rng = np.random.default_rng([int(seed), int(index)])
    spec = sample_scene(pre, rng)
    cam = pre.camera
    joints_cam, verts_cam, tris, extra = _place(spec, rng)
    clock("scene+pose+mesh")
    boxes = np.concatenate([spec.boxes, extra["seats"]])
    bg = render_background(cam, spec.planes, spec.spheres, boxes, spec.rotation, spec.cam_pos)
    clock("background")
    pd, po = render_meshes(cam, verts_cam, tris, extra["tri_owner"], group_size=MESH_GROUP)
    clock("raycast people")
    clean, instance = render_scene(cam, bg, pd, po)
    uv, _ = cam.project(joints_cam)
    radii = joint_radii(spec.bodies)
    vis = compute_visibility(joints_cam, uv, radii, clean, instance)
    clock("merge+visibility")
    depth = pre.sensor.apply(clean, rng, cam.fx)
    clock("sensor model")
    people = _people(joints_cam, uv, vis, instance)
    meta = {
        "source": "synth",
        "preset": preset,
        "seed": int(seed),
        "index": int(index),
        "actions": list(spec.actions),
        "yaw_deg": [round(float(y), 2) for y in spec.yaw_deg],
        "distance_m": [round(float(np.hypot(x, z)), 4) for x, _, z in spec.positions],
        "stature_m": [round(float(s), 4) for s in spec.bodies.stature],
        "build": [round(float(b), 4) for b in spec.bodies.build],
        "camera_height_m": round(float(spec.cam_pos[1]), 4),
        "camera_tilt_deg": round(float(spec.tilt_deg), 3),
    }
    frame = Frame(depth=depth, camera=cam, people=people, meta=meta)
    clock("frame")
    return frame, clean, instance


def _make_realistic(
    pre: ScenePreset, seed: int, index: int, clock: _Clock
) -> tuple[Frame, np.ndarray, np.ndarray]:
    """Frame ``index`` of a realistic (world 2) preset; see :func:`make_frame_and_render`."""
    rng = np.random.default_rng([seed, index])
    room = sample_room(pre, rng)
    cam = pre.camera
    jdef = get_joint_definition(pre.joints)
    n = room.num_people
    ids = [identity(seed, int(k), pre.joints) for k in room.identities]
    params = sample_pose_params(rng, room.actions)
    if n:
        shapes = stack_shapes(ids)
        joints, frames = forward_kinematics(params, shapes)
        posed = pose_vertices(ids, joints, frames)
        labels = jdef.labels(joints, frames, shapes.scale)
    else:
        shapes, joints, frames, posed = None, np.zeros((0, sk.NUM_JOINTS, 3)), {}, []
        labels = joints
    R_yaw = _rot(1, room.yaw_deg)
    R_total = room.rotation[None] @ R_yaw  # body -> camera
    low = np.array([float(v[:, 1].min()) for v in posed]).reshape(n)
    t_room = room.positions + np.stack([np.zeros(n), -low, np.zeros(n)], axis=-1)
    t_total = (t_room - room.cam_pos) @ room.rotation.T
    joints_cam = np.einsum("pij,pkj->pki", R_total, labels) + t_total[:, None, :]
    meshes = []
    for p in range(n):
        v = posed[p] @ R_total[p].T.astype(np.float32) + t_total[p].astype(np.float32)
        tri = ids[p].triangles
        meshes.append((v, tri, ids[p].reflectance[tri].mean(axis=1)))
    # a seat under the people who sit (room frame, turned with the person)
    boxes, centres, yaws, refl = room.boxes, room.box_centre, room.box_yaw, room.box_reflectance
    seats = []
    for p in range(n):
        if room.actions[p] == "sitting":
            hips = (joints[p, sk.L_HIP] + joints[p, sk.R_HIP]) / 2
            hips_room = R_yaw[p] @ hips + t_room[p]
            top = hips_room[1] - 0.11 * shapes.scale[p]
            back = -0.06 * R_yaw[p][:, 2]
            seats.append((hips_room + back, float(room.yaw_deg[p]), top))
    if seats:
        seat_boxes = np.array([[[-0.2, 0.0, -0.2], [0.2, top, 0.2]] for _, _, top in seats])
        boxes = np.concatenate([boxes, seat_boxes])
        centres = np.concatenate([centres, [c * [1, 0, 1] for c, _, _ in seats]])
        yaws = np.concatenate([yaws, [y for _, y, _ in seats]])
        refl = np.concatenate([refl, rng.uniform(0.1, 0.5, size=len(seats))])
    clock("scene+pose+mesh")
    # planes and spheres analytically; furniture and people drawn together (render_people)
    empty = np.zeros((0, 2, 3))
    bg, bg_refl = render_surroundings(
        cam,
        room.planes,
        room.plane_reflectance,
        room.spheres,
        room.sphere_reflectance,
        empty,
        empty[:, 0],
        empty[:, 0, 0],
        empty[:, 0, 0],
        room.rotation,
        room.cam_pos,
    )
    solids = box_meshes(boxes, centres, yaws, refl, room.rotation, room.cam_pos)
    clock("background")
    pd, po, pr = render_people(cam, meshes, solids)
    clock("raycast people")
    # a solid nearer than the room's planes is part of the background
    solid = (po < 0) & (pd < bg)
    bg = np.where(solid, pd, bg)
    bg_refl = np.where(solid, pr, bg_refl)
    pd = np.where(po >= 0, pd, np.float32(np.inf)).astype(np.float32)
    clean, instance = render_scene(cam, bg, pd, po)
    reflectance = np.where(instance > 0, pr, bg_refl).astype(np.float32)
    uv, _ = cam.project(joints_cam)
    radii = np.stack([label_radii(i.radii, jdef) for i in ids]) if n else np.zeros((0, 15))
    vis = compute_visibility(joints_cam, uv, radii, clean, instance)
    clock("merge+visibility")
    device = get_device(room.device).jittered(rng)
    depth = device.apply(clean, rng, cam, reflectance)
    if room.background_removed:
        # the SDK's player mask: the people's pixels, give or take a pixel at the edges
        keep = instance > 0
        grown = cv2.dilate(keep.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        keep |= grown & (rng.random(keep.shape, dtype=np.float32) < 0.5)
        depth = np.where(keep, depth, np.float32(0.0))
    clock("sensor model")
    persons = _people(joints_cam, uv, vis, instance)
    meta = {
        "source": "synth",
        "preset": pre.name,
        "seed": seed,
        "index": index,
        "world": 2,
        "actions": list(room.actions),
        "yaw_deg": [round(float(y), 2) for y in room.yaw_deg],
        "distance_m": [round(float(np.hypot(x, z)), 4) for x, _, z in room.positions],
        "stature_m": [round(float(i.shape.stature[0]), 4) for i in ids],
        "build": [round(float(i.shape.build[0]), 4) for i in ids],
        "identity": [int(k) for k in room.identities],
        "outfit": [{**dataclasses.asdict(i.outfit), "items": list(i.outfit.items)} for i in ids],
        "camera_height_m": round(float(room.cam_pos[1]), 4),
        "camera_tilt_deg": round(float(room.tilt_deg), 3),
        "device": room.device,
        "background_removed": bool(room.background_removed),
        "framing": room.framing,
        "furniture": list(room.furniture),
        "joints": pre.joints,
    }
    frame = Frame(depth=depth, camera=cam, people=persons, meta=meta)
    clock("frame")
    return frame, clean, instance


def label_radii(radii: np.ndarray, jdef: JointDefinition) -> np.ndarray:
    """(15,) body radius around each *label* of ``jdef`` from the kinematic joints' radii."""
    r = np.array(radii, dtype=np.float64, copy=True)
    if jdef.torso == "body_center":
        r[sk.TORSO] = max(r[sk.TORSO], r[sk.L_HIP], r[sk.R_HIP])
    return r


def _people(
    joints_cam: np.ndarray, uv: np.ndarray, vis: np.ndarray, instance: np.ndarray
) -> list[Person]:
    """One :class:`Person` per row of ``joints_cam`` (P, J, 3), its mask from ``instance``."""
    return [
        Person(
            joints3d=joints_cam[p].astype(np.float32),
            joints2d=uv[p],
            visible=vis[p],
            mask=instance == p + 1,
            person_id=p,
        )
        for p in range(joints_cam.shape[0])
    ]


class _Clock:
    """Adds the seconds since the previous call to ``timings[stage]`` (no-op without a dict)."""

    def __init__(self, timings: dict | None):
        self.timings = timings
        self.t = time.perf_counter() if timings is not None else 0.0

    def __call__(self, stage: str) -> None:
        if self.timings is None:
            return
        now = time.perf_counter()
        self.timings[stage] = self.timings.get(stage, 0.0) + now - self.t
        self.t = now


def iter_frames(
    preset: str,
    n_frames: int,
    seed: int,
    start: int = 0,
    *,
    people: tuple[int, int] | None = None,
) -> Iterator[Frame]:
    """Yield frames ``start .. start + n_frames - 1`` of the stream ``(preset, seed)``.

    ``people`` overrides the preset's number of people (see :func:`make_frame`).

    Raises:
        ConfigError: unknown preset.
        ValueRangeError: ``n_frames < 1`` or a bad seed.
    """
    check_generate_args(preset, n_frames, seed)
    for i in range(int(start), int(start) + int(n_frames)):
        yield make_frame(preset, seed, i, people=people)


def generate(
    preset: str,
    n_frames: int,
    seed: int,
    *,
    progress: bool = False,
    people: tuple[int, int] | None = None,
) -> list[Frame]:
    """Generate ``n_frames`` synthetic frames.

    Args:
        preset: ``"itop"`` (one person in front of an Asus Xtion) or
            ``"panoptic"`` (2-5 people at a Kinect v2 in the dome).
        n_frames: number of frames, >= 1.
        seed: non-negative integer; the same seed gives identical frames.
        progress: show a tqdm progress bar.
        people: ``(min, max)`` people per frame instead of the preset's
            (see :func:`make_frame`).

    Returns:
        The frames, in index order.

    Raises:
        ConfigError: unknown preset.
        ValueRangeError: ``n_frames < 1`` or a bad seed.
    """
    check_generate_args(preset, n_frames, seed)
    it = iter_frames(preset, n_frames, seed, people=people)
    if progress:
        it = tqdm(it, total=n_frames, desc=f"synth {preset}", unit="frame")
    return list(it)


def _render(job: tuple[str, int, int]) -> Frame:
    """Frame ``i`` of the stream ``(preset, seed)``: ``job = (preset, seed, i)``."""
    preset, seed, i = job
    return make_frame(preset, seed, i)


def pool_context() -> multiprocessing.context.BaseContext:
    """``fork`` where there is one (workers start at once, nothing to re-import), else spawn."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def parallel_frames(
    preset: str, n_frames: int, seed: int, workers: int, start: int = 0, pool: Any = None
) -> Iterator[Frame]:
    """Frames ``start .. n_frames - 1`` of ``(preset, seed)`` rendered by ``workers`` processes.

    The same frames, in the same order, as :func:`iter_frames` (``rpose generate --workers``);
    at most four frames per worker are rendered ahead of the consumer, so memory stays
    small and work the consumer gives the same pool (``pool``: e.g. the shard
    encoding of :func:`rposelib.datasets.shards.write_shards`) is not queued behind
    the whole set.
    """
    check_generate_args(preset, n_frames, seed)
    start = int(start)
    if not 0 <= start <= int(n_frames):
        raise ValueRangeError(f"start must be in [0, {n_frames}], got {start}")
    if start == int(n_frames):
        return
    if workers <= 1 and pool is None:
        yield from iter_frames(preset, int(n_frames) - start, seed, start=start)
        return
    jobs = ((preset, int(seed), i) for i in range(start, int(n_frames)))
    with contextlib.ExitStack() as stack:
        if pool is None:
            pool = stack.enter_context(pool_context().Pool(workers))
        ahead: deque[Any] = deque(
            pool.apply_async(_render, (j,)) for j in itertools.islice(jobs, 4 * workers)
        )
        while ahead:
            frame = ahead.popleft().get()
            job = next(jobs, None)
            if job is not None:
                ahead.append(pool.apply_async(_render, (job,)))
            yield frame
