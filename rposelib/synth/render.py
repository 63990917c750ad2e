"""Ray casting of synthetic scenes.

First world: people are triangle meshes (see
:func:`rposelib.synth.body.primitive_mesh`) cast with Open3D's
``RaycastingScene`` (Embree), only over the image window their meshes project
to. Realistic world (:func:`render_people`): the people's and the furniture's
meshes are drawn into a z-buffer by the compiled rasterizer of
:mod:`rposelib.synth._raster` when numba is installed (Embree otherwise; both
give the nearest surface along each pixel's ray). The surroundings (planes,
boxes, the dome sphere) are cast analytically in numpy over the whole image.
The two are merged per pixel by the nearest hit.

Depth here is the ``z`` coordinate in the camera frame (rays are
``((u - cx)/fx, (v - cy)/fy, 1)``, so the ray parameter equals ``z``).
"""

from __future__ import annotations

import functools
import os
from typing import Any

import numpy as np

os.environ.setdefault("OPEN3D_DISABLE_WEB_VISUALIZER", "true")
import open3d as o3d
import open3d.core as o3c

from rposelib.camera import Camera
from rposelib.config import compiled_kernel

__all__ = [
    "camera_rays",
    "box_meshes",
    "render_background",
    "render_meshes",
    "render_people",
    "render_scene",
    "render_surroundings",
]


@functools.lru_cache(maxsize=8)
def camera_rays(camera: Camera) -> np.ndarray:
    """(H, W, 6) float32 rays (origin 0, direction ``(x, y, 1)``) of every pixel (cached)."""
    d = camera.pixel_rays()
    rays = np.concatenate([np.zeros_like(d), d], axis=-1).astype(np.float32)
    rays.setflags(write=False)
    return rays


def render_background(
    camera: Camera,
    planes: np.ndarray,
    spheres: np.ndarray,
    boxes: np.ndarray,
    rotation: np.ndarray,
    cam_pos: np.ndarray,
) -> np.ndarray:
    """Depth of the surroundings.

    Args:
        camera: intrinsics.
        planes: (K, 4) camera-frame planes ``n . p = d``.
        spheres: (S, 4) camera-frame spheres that enclose the camera (centre, radius).
        boxes: (B, 2, 3) room-frame axis-aligned boxes (low, high corners).
        rotation, cam_pos: room -> camera pose (``p_cam = R (p_room - C)``).

    Returns:
        (H, W) float32 depth ``z``, metres; ``inf`` where nothing is hit.
    """
    d = camera_rays(camera)[..., 3:]
    H, W = camera.shape
    xs = ((np.arange(W) - camera.cx) / camera.fx).astype(np.float32)
    ys = ((np.arange(H) - camera.cy) / camera.fy).astype(np.float32)
    # planes: inverse depth n . (x, y, 1) / d is linear in (x, y); the nearest
    # plane in front is the largest positive inverse depth
    inv = np.zeros((H, W), dtype=np.float32)
    for nx, ny, nz, dist in np.asarray(planes, dtype=np.float64):
        if dist == 0:
            continue
        row = (xs * np.float32(nx / dist))[None, :]
        col = (ys * np.float32(ny / dist) + np.float32(nz / dist))[:, None]
        np.maximum(inv, row + col, out=inv)
    with np.errstate(divide="ignore"):
        out = np.where(inv > 0, np.float32(1.0) / inv, np.float32(np.inf)).astype(np.float32)
    for cx, cy, cz, r in np.asarray(spheres, dtype=np.float64):
        # |t d - c|^2 = r^2 with the camera inside: the far root
        a = (xs * xs)[None, :] + (ys * ys + np.float32(1.0))[:, None]
        b = (xs * np.float32(cx))[None, :] + (ys * np.float32(cy) + np.float32(cz))[:, None]
        c = np.float32(cx * cx + cy * cy + cz * cz - r * r)
        disc = np.maximum(b * b - a * c, np.float32(0.0))
        t = (b + np.sqrt(disc)) / a
        np.minimum(out, np.where(t > 0, t, np.float32(np.inf)), out=out)
    if len(boxes):
        R = np.asarray(rotation, dtype=np.float64)
        C = np.asarray(cam_pos, dtype=np.float64)
        for lo, hi in np.asarray(boxes, dtype=np.float64):
            window = _box_window_points(camera, _box_corners(lo, hi), R, C)
            if window is None:
                continue
            v0, v1, u0, u1 = window
            dr = d[v0:v1, u0:u1] @ R.astype(np.float32)  # room-frame directions
            sub = out[v0:v1, u0:u1]
            np.minimum(sub, _ray_box(dr, C, lo, hi), out=sub)
    return out


def _box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(8, 3) float64 corners of the axis-aligned box ``lo``-``hi``, x-major (x, then y, then z)."""
    return np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )


def _ray_box(dirs: np.ndarray, origin: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Ray parameter of the entry into an axis-aligned box (slab test), ``inf`` where missed.

    Args:
        dirs: (..., 3) float32 ray directions in the box's frame (overwritten:
            components under 1e-9 in size become 1e-9).
        origin: (3,) the rays' common origin in the box's frame.
        lo, hi: (3,) float64 low and high corners of the box.

    Returns:
        (...) float32 ``t`` of the nearest entry in front of the origin (``t > 0``),
        ``inf`` where the ray misses the box or starts inside it.
    """
    dirs[np.abs(dirs) < 1e-9] = 1e-9
    inv = np.float32(1.0) / dirs
    tn = tf = None
    for k in range(3):
        t1 = np.float32(lo[k] - origin[k]) * inv[..., k]
        t2 = np.float32(hi[k] - origin[k]) * inv[..., k]
        near, far = np.minimum(t1, t2), np.maximum(t1, t2)
        tn = near if tn is None else np.maximum(tn, near)
        tf = far if tf is None else np.minimum(tf, far)
    hit = (tn <= tf) & (tn > 0)
    return np.where(hit, tn, np.float32(np.inf))


def _window(camera: Camera, uv: np.ndarray) -> tuple[int, int, int, int] | None:
    u0 = int(max(np.floor(uv[:, 0].min()) - 1, 0))
    u1 = int(min(np.ceil(uv[:, 0].max()) + 2, camera.width))
    v0 = int(max(np.floor(uv[:, 1].min()) - 1, 0))
    v1 = int(min(np.ceil(uv[:, 1].max()) + 2, camera.height))
    if u1 <= u0 or v1 <= v0:
        return None
    return v0, v1, u0, u1


def render_meshes(
    camera: Camera,
    vertices: np.ndarray,
    triangles: np.ndarray,
    tri_owner: np.ndarray,
    group_size: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Cast the people's meshes.

    Only the pixels inside the projected bounding rectangles of the meshes'
    convex parts are cast (all pixels of the meshes' common window when
    ``group_size`` is None).

    Args:
        camera: intrinsics.
        vertices: (V, 3) float32 camera frame, metres, all with ``z > 0``.
        triangles: (T, 3) uint32.
        tri_owner: (T,) int person index of each triangle.
        group_size: the vertices come in consecutive groups of this many,
            each the vertices of one convex part (a body primitive).

    Returns:
        depth: (H, W) float32 ``z`` of the nearest hit, ``inf`` where none.
        owner: (H, W) int16 person index of the hit, -1 where none.
    """
    H, W = camera.shape
    depth = np.full((H, W), np.inf, dtype=np.float32)
    owner = np.full((H, W), -1, dtype=np.int16)
    if len(triangles) == 0:
        return depth, owner
    uv = vertices[:, :2] / vertices[:, 2:3] * np.float32([camera.fx, camera.fy]) + np.float32(
        [camera.cx, camera.cy]
    )
    if group_size:
        g = uv.reshape(-1, group_size, 2)
        lo = np.floor(g.min(axis=1)).astype(np.int64)
        hi = np.ceil(g.max(axis=1)).astype(np.int64) + 1
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, [W, H])
        cover = np.zeros((H, W), dtype=bool)
        for (u0, v0), (u1, v1) in zip(lo.tolist(), hi.tolist(), strict=True):
            if u1 > u0 and v1 > v0:
                cover[v0:v1, u0:u1] = True
        idx = np.flatnonzero(cover)
    else:
        window = _window(camera, uv)
        if window is None:
            return depth, owner
        v0, v1, u0, u1 = window
        vv, uu = np.mgrid[v0:v1, u0:u1]
        idx = (vv * W + uu).ravel()
    if idx.size == 0:
        return depth, owner
    idx_hit, t, prim = _cast_triangles(camera, idx, vertices, triangles)
    depth.ravel()[idx_hit] = t
    owner.ravel()[idx_hit] = np.asarray(tri_owner, dtype=np.int16)[prim]
    return depth, owner


def _cast_triangles(
    camera: Camera, idx: np.ndarray, vertices: np.ndarray, triangles: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cast the rays of the flat pixel indices ``idx`` into a triangle mesh with Embree.

    Args:
        camera: intrinsics.
        idx: (N,) int64 flat pixel indices (``v * W + u``).
        vertices: (V, 3) float32 camera frame, metres; triangles: (T, 3) int.

    Returns:
        idx_hit: (M,) the pixels whose ray hits; t: (M,) float32 ``z`` of the
        nearest hit; prim: (M,) uint32 index of the triangle hit.
    """
    rays = camera_rays(camera).reshape(-1, 6)[idx]
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3c.Tensor.from_numpy(np.ascontiguousarray(vertices, dtype=np.float32)),
        o3c.Tensor.from_numpy(np.ascontiguousarray(triangles, dtype=np.uint32)),
    )
    ans = scene.cast_rays(o3c.Tensor.from_numpy(rays))
    t = ans["t_hit"].numpy()
    prim = ans["primitive_ids"].numpy()
    hit = np.isfinite(t)
    return idx[hit], t[hit], prim[hit]


def render_scene(
    camera: Camera,
    background: np.ndarray,
    people_depth: np.ndarray,
    people_owner: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Merge the people over the background.

    Returns:
        depth: (H, W) float32 clean depth, metres, 0 where nothing is hit.
        instance: (H, W) uint8, person index + 1 where a person is the nearest surface, else 0.
    """
    front = people_depth < background
    depth = np.where(front, people_depth, background)
    depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
    instance = np.where(front, people_owner + 1, 0).astype(np.uint8)
    return depth, instance


def render_surroundings(
    camera: Camera,
    planes: np.ndarray,
    plane_reflectance: np.ndarray,
    spheres: np.ndarray,
    sphere_reflectance: np.ndarray,
    boxes: np.ndarray,
    box_centre: np.ndarray,
    box_yaw: np.ndarray,
    box_reflectance: np.ndarray,
    rotation: np.ndarray,
    cam_pos: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Depth and near-infrared reflectance of the surroundings of a realistic frame.

    Planes and spheres as in :func:`render_background`; boxes are *oriented*:
    each is given by its corners in its own frame, centred on ``box_centre``
    and turned by ``box_yaw`` about the room's vertical.

    Args:
        camera: intrinsics.
        planes: (K, 4) camera-frame planes; plane_reflectance (K,).
        spheres: (S, 4) camera-frame spheres enclosing the camera; sphere_reflectance (S,).
        boxes: (B, 2, 3) low/high corners relative to the centre, metres.
        box_centre: (B, 3) room frame; box_yaw (B,) degrees; box_reflectance (B,).
        rotation, cam_pos: room -> camera pose (``p_cam = R (p_room - C)``).

    Returns:
        depth: (H, W) float32 ``z``, metres, ``inf`` where nothing is hit.
        reflectance: (H, W) float32 albedo of the surface hit, 0 where none.
    """
    d = camera_rays(camera)[..., 3:]
    H, W = camera.shape
    xs = ((np.arange(W) - camera.cx) / camera.fx).astype(np.float32)
    ys = ((np.arange(H) - camera.cy) / camera.fy).astype(np.float32)
    inv = np.zeros((H, W), dtype=np.float32)
    refl = np.zeros((H, W), dtype=np.float32)
    for (nx, ny, nz, dist), r in zip(
        np.asarray(planes, dtype=np.float64), plane_reflectance, strict=True
    ):
        if dist == 0:
            continue
        cand = (xs * np.float32(nx / dist))[None, :] + (
            ys * np.float32(ny / dist) + np.float32(nz / dist)
        )[:, None]
        np.copyto(refl, np.float32(r), where=cand > inv)
        np.maximum(inv, cand, out=inv)
    with np.errstate(divide="ignore"):
        out = np.where(inv > 0, np.float32(1.0) / inv, np.float32(np.inf)).astype(np.float32)
    refl[~np.isfinite(out)] = 0.0
    a = (xs * xs)[None, :] + (ys * ys + np.float32(1.0))[:, None]
    for (cx, cy, cz, rad), r in zip(
        np.asarray(spheres, dtype=np.float64), sphere_reflectance, strict=True
    ):
        b = (xs * np.float32(cx))[None, :] + (ys * np.float32(cy) + np.float32(cz))[:, None]
        c = np.float32(cx * cx + cy * cy + cz * cz - rad * rad)
        t = (b + np.sqrt(np.maximum(b * b - a * c, np.float32(0.0)))) / a
        t = np.where(t > 0, t, np.float32(np.inf))
        better = t < out
        np.copyto(out, t, where=better)
        np.copyto(refl, np.float32(r), where=better)
    R = np.asarray(rotation, dtype=np.float64)
    C = np.asarray(cam_pos, dtype=np.float64)
    for (lo, hi), centre, yaw, r in zip(
        np.asarray(boxes, dtype=np.float64),
        np.asarray(box_centre, dtype=np.float64),
        np.asarray(box_yaw, dtype=np.float64),
        box_reflectance,
        strict=True,
    ):
        c, s = np.cos(np.deg2rad(yaw)), np.sin(np.deg2rad(yaw))
        # box frame -> room frame: rotation about Y by yaw
        Ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        window = _box_window_points(camera, _box_corners(lo, hi) @ Ry.T + centre, R, C)
        if window is None:
            continue
        v0, v1, u0, u1 = window
        # ray directions and the camera centre in the box frame
        M = (Ry.T @ R.T).astype(np.float32)  # camera -> box frame for directions
        db = d[v0:v1, u0:u1] @ M.T
        ob = (Ry.T @ (C - centre)).astype(np.float32)
        t = _ray_box(db, ob, lo, hi)
        sub, subr = out[v0:v1, u0:u1], refl[v0:v1, u0:u1]
        better = t < sub
        sub[better] = t[better]
        subr[better] = r
    return out, refl


def _box_window_points(camera: Camera, corners: np.ndarray, R, C):
    """Image window of room-frame corner points (the whole image when one is near the camera)."""
    return _corner_window(camera, (corners - C) @ R.T)


def _corner_window(camera: Camera, pc: np.ndarray) -> tuple[int, int, int, int] | None:
    """Image window ``(v0, v1, u0, u1)`` of camera-frame corners ``pc`` (N, 3) float64.

    None when all lie behind the camera; the whole image when one lies within 5 cm of its plane.
    """
    if np.all(pc[:, 2] <= 0):
        return None
    if np.any(pc[:, 2] <= 0.05):
        return 0, camera.height, 0, camera.width
    uv = pc[:, :2] / pc[:, 2:3] * [camera.fx, camera.fy] + [camera.cx, camera.cy]
    return _window(camera, uv)


#: The 12 triangles of a box whose 8 corners are ordered x-major (x, then y, then z).
_BOX_TRIANGLES = np.array(
    [
        [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5],  # x low, x high
        [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],  # y low, y high
        [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],  # z low, z high
    ],
    dtype=np.int64,
)  # fmt: skip


def box_meshes(
    boxes: np.ndarray,
    box_centre: np.ndarray,
    box_yaw: np.ndarray,
    box_reflectance: np.ndarray,
    rotation: np.ndarray,
    cam_pos: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangle meshes of oriented boxes in the camera frame (as in :func:`render_surroundings`).

    Returns:
        vertices: (8 B, 3) float32 metres, camera frame; triangles (12 B, 3) int64;
        triangle reflectance (12 B,) float32.
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 2, 3)
    n = b.shape[0]
    sel = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)])  # (8, 3)
    corners = np.stack([b[:, sel[:, k], k] for k in range(3)], axis=-1)  # (B, 8, 3)
    yaw = np.deg2rad(np.asarray(box_yaw, dtype=np.float64))
    c, s = np.cos(yaw), np.sin(yaw)
    Ry = np.zeros((n, 3, 3))
    Ry[:, 0, 0], Ry[:, 0, 2], Ry[:, 1, 1], Ry[:, 2, 0], Ry[:, 2, 2] = c, s, 1.0, -s, c
    room = (
        np.einsum("bij,bkj->bki", Ry, corners) + np.asarray(box_centre, dtype=np.float64)[:, None]
    )
    cam = (room - np.asarray(cam_pos, dtype=np.float64)) @ np.asarray(rotation, dtype=np.float64).T
    tris = (_BOX_TRIANGLES[None] + 8 * np.arange(n)[:, None, None]).reshape(-1, 3)
    refl = np.repeat(np.asarray(box_reflectance, dtype=np.float32), 12)
    return cam.reshape(-1, 3).astype(np.float32), tris, refl


def _rasterizer() -> Any:
    """:func:`rposelib.synth._raster.rasterize`, or None (see :func:`compiled_kernel`)."""
    return compiled_kernel("rposelib.synth._raster", "rasterize")


def _cover_boxes(camera: Camera, box_vertices: np.ndarray, cover: np.ndarray) -> None:
    """Mark in ``cover`` the image windows of boxes (8 corners each; all when one is close)."""
    for corners in np.asarray(box_vertices, dtype=np.float64).reshape(-1, 8, 3):
        window = _corner_window(camera, corners)
        if window is not None:
            v0, v1, u0, u1 = window
            cover[v0:v1, u0:u1] = True


def render_people(
    camera: Camera,
    meshes: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    solids: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Draw the people's meshes (and the furniture's) of a realistic frame.

    With numba, the triangles are drawn into a z-buffer by the compiled
    rasterizer of :mod:`rposelib.synth._raster`; without it (or with
    ``RPOSE_NUMBA=0``) rays are cast with Embree through the pixels inside the
    projected bounding rectangles of the people and of the solids' boxes. Both
    give the depth of the nearest surface along each pixel's ray.

    Args:
        camera: intrinsics.
        meshes: per person ``(vertices (V, 3) float32 camera frame, metres, z > 0,
            triangles (T, 3) int, triangle reflectance (T,) float32)``.
        solids: optional surroundings in the same form (from :func:`box_meshes`),
            hit with owner -1.

    Returns:
        depth: (H, W) float32 ``z`` of the nearest hit, ``inf`` where none.
        owner: (H, W) int16 person index of the hit, -1 where none or a solid.
        reflectance: (H, W) float32 albedo of the triangle hit, 0 where none.
    """
    H, W = camera.shape
    depth = np.full((H, W), np.inf, dtype=np.float32)
    owner = np.full((H, W), -1, dtype=np.int16)
    refl = np.zeros((H, W), dtype=np.float32)
    has_solids = solids is not None and len(solids[1]) > 0
    if not meshes and not has_solids:
        return depth, owner, refl
    raster = _rasterizer()
    cover = None if raster is not None else np.zeros((H, W), dtype=bool)
    verts, tris, tri_owner, tri_refl = [], [], [], []
    offset = 0
    if has_solids:
        sv, st, sr = solids
        if cover is not None:
            _cover_boxes(camera, sv, cover)
        verts.append(np.asarray(sv, dtype=np.float32))
        tris.append(np.asarray(st, dtype=np.int64))
        tri_owner.append(np.full(len(st), -1, dtype=np.int16))
        tri_refl.append(np.asarray(sr, dtype=np.float32))
        offset = len(sv)
    for p, (v, t, r) in enumerate(meshes):
        v = np.asarray(v, dtype=np.float32)
        front = v[:, 2] > 1e-3
        if not front.any():
            continue
        if cover is not None:
            uv = v[front, :2] / v[front, 2:3] * np.float32([camera.fx, camera.fy]) + np.float32(
                [camera.cx, camera.cy]
            )
            window = _window(camera, uv)
            if window is not None:
                v0, v1, u0, u1 = window
                cover[v0:v1, u0:u1] = True
        verts.append(v)
        tris.append(np.asarray(t, dtype=np.int64) + offset)
        tri_owner.append(np.full(len(t), p, dtype=np.int16))
        tri_refl.append(np.asarray(r, dtype=np.float32))
        offset += len(v)
    if not verts:
        return depth, owner, refl
    all_tris = np.concatenate(tris)
    if raster is not None:
        raster(
            np.ascontiguousarray(np.concatenate(verts)),
            np.ascontiguousarray(all_tris),
            np.concatenate(tri_owner),
            np.concatenate(tri_refl),
            float(camera.fx),
            float(camera.fy),
            float(camera.cx),
            float(camera.cy),
            depth,
            owner,
            refl,
        )
        return depth, owner, refl
    idx = np.flatnonzero(cover)
    if idx.size == 0:
        return depth, owner, refl
    ih, t_hit, prim = _cast_triangles(camera, idx, np.concatenate(verts), all_tris)
    ph = prim.astype(np.int64)
    depth.ravel()[ih] = t_hit
    owner.ravel()[ih] = np.concatenate(tri_owner)[ph]
    refl.ravel()[ih] = np.concatenate(tri_refl)[ph]
    return depth, owner, refl
