"""The compiled z-buffer of the realistic world's meshes (numba).

Imported only when ``numba`` is installed (the ``numba`` extra);
:func:`rposelib.synth.render.render_people` casts rays with Embree otherwise, or
when ``RPOSE_NUMBA=0``.

Why a rasterizer: a realistic frame's people and furniture are a few thousand
small triangles, each covering a handful of pixels. Casting one ray per pixel
(Embree) first builds a bounding-volume hierarchy of the whole scene, every frame,
and then walks it per ray; drawing each triangle into a depth buffer visits only
the pixels it covers, with no hierarchy to build.

What it computes is what the ray caster computes. The ray of pixel ``(u, v)``
(column, row; integer coordinates are pixel centres) has direction
``((u - cx)/fx, (v - cy)/fy, 1)``, so its hit distance along that direction is
the hit's ``z``. A pixel belongs to a triangle when its centre lies inside the
triangle's projection (edges included, either winding: there is no back-face
culling, as with the ray caster); the triangle's plane gives ``1/z`` as an affine
function of ``(u, v)``, so ``z`` at the centre is exact up to rounding
(float64 arithmetic, stored in float32). The nearest triangle wins; at equal
depth the one drawn first stays. Triangles that reach behind the plane
``z = NEAR`` are clipped against it first (Sutherland-Hodgman), so a box the
camera stands next to is drawn as the ray caster sees it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: near clipping plane, metres (nothing the scenes place is closer to the camera)
NEAR = 1e-3


@njit(cache=True, nogil=True)
def _draw(  # pragma: no cover - compiled
    px, py, pz, n, fx, fy, cx, cy, tri_owner, tri_refl, depth, owner, refl
):
    """Fan-draw one convex polygon (``n`` camera-frame vertices, all in front of NEAR)."""
    H, W = depth.shape
    for k in range(1, n - 1):
        x0, y0, z0 = px[0], py[0], pz[0]
        x1, y1, z1 = px[k], py[k], pz[k]
        x2, y2, z2 = px[k + 1], py[k + 1], pz[k + 1]
        u0, v0 = x0 / z0 * fx + cx, y0 / z0 * fy + cy
        u1, v1 = x1 / z1 * fx + cx, y1 / z1 * fy + cy
        u2, v2 = x2 / z2 * fx + cx, y2 / z2 * fy + cy
        area = (u1 - u0) * (v2 - v0) - (u2 - u0) * (v1 - v0)
        if abs(area) < 1e-12:
            continue
        umin = int(np.ceil(min(u0, min(u1, u2))))
        umax = int(np.floor(max(u0, max(u1, u2))))
        vmin = int(np.ceil(min(v0, min(v1, v2))))
        vmax = int(np.floor(max(v0, max(v1, v2))))
        if umin < 0:
            umin = 0
        if vmin < 0:
            vmin = 0
        if umax > W - 1:
            umax = W - 1
        if vmax > H - 1:
            vmax = H - 1
        if umin > umax or vmin > vmax:
            continue
        inv = 1.0 / area
        iz0, iz1, iz2 = 1.0 / z0, 1.0 / z1, 1.0 / z2
        for v in range(vmin, vmax + 1):
            fv = float(v)
            for u in range(umin, umax + 1):
                fu = float(u)
                # barycentric weights of the pixel centre (signed areas over the whole)
                b0 = ((u1 - fu) * (v2 - fv) - (u2 - fu) * (v1 - fv)) * inv
                b1 = ((u2 - fu) * (v0 - fv) - (u0 - fu) * (v2 - fv)) * inv
                b2 = 1.0 - b0 - b1
                if b0 < 0.0 or b1 < 0.0 or b2 < 0.0:
                    continue
                z = 1.0 / (b0 * iz0 + b1 * iz1 + b2 * iz2)
                if z < depth[v, u]:
                    depth[v, u] = z
                    owner[v, u] = tri_owner
                    refl[v, u] = tri_refl


@njit(cache=True, nogil=True)
def rasterize(  # pragma: no cover - compiled
    verts, tris, tri_owner, tri_refl, fx, fy, cx, cy, depth, owner, refl
):
    """Draw triangles into a z-buffer, in place.

    Args:
        verts: (V, 3) float32 metres, camera frame.
        tris: (T, 3) int64 vertex indices.
        tri_owner: (T,) int16 owner written where a triangle is nearest.
        tri_refl: (T,) float32 reflectance written likewise.
        fx, fy, cx, cy: intrinsics, pixels.
        depth: (H, W) float32 z buffer (``inf`` = nothing yet), updated.
        owner: (H, W) int16, updated. refl: (H, W) float32, updated.
    """
    px = np.empty(4)
    py = np.empty(4)
    pz = np.empty(4)
    for t in range(tris.shape[0]):
        ia, ib, ic = tris[t, 0], tris[t, 1], tris[t, 2]
        za, zb, zc = float(verts[ia, 2]), float(verts[ib, 2]), float(verts[ic, 2])
        if za > NEAR and zb > NEAR and zc > NEAR:
            for j, i in enumerate((ia, ib, ic)):
                px[j] = verts[i, 0]
                py[j] = verts[i, 1]
                pz[j] = verts[i, 2]
            _draw(px, py, pz, 3, fx, fy, cx, cy, tri_owner[t], tri_refl[t], depth, owner, refl)
            continue
        if za <= NEAR and zb <= NEAR and zc <= NEAR:
            continue
        # clip against z = NEAR: keep the inside part, 3 or 4 vertices
        n = 0
        idx = (ia, ib, ic)
        for j in range(3):
            p, q = idx[j], idx[(j + 1) % 3]
            zp, zq = float(verts[p, 2]), float(verts[q, 2])
            if zp > NEAR:
                px[n], py[n], pz[n] = verts[p, 0], verts[p, 1], zp
                n += 1
            if (zp > NEAR) != (zq > NEAR):
                s = (NEAR - zp) / (zq - zp)
                px[n] = verts[p, 0] + s * (verts[q, 0] - verts[p, 0])
                py[n] = verts[p, 1] + s * (verts[q, 1] - verts[p, 1])
                pz[n] = NEAR
                n += 1
        _draw(px, py, pz, n, fx, fy, cx, cy, tri_owner[t], tri_refl[t], depth, owner, refl)
