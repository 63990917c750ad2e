"""Straightforward per-person loops that the vectorised 3D stage replaces.

:mod:`rposelib.benchmarks.lifting` times :func:`rposelib.pose3d.lifting.lift`,
:func:`rposelib.pose3d.people.lift_people` and
:meth:`rposelib.pose3d.prior.LimbPrior.recover` against these loops (the way
the authors' inference script works: one person, one joint at a time), and
the tests use them as the readable oracle the vectorised code must agree with.
Nothing in the inference path imports this module.
"""

from __future__ import annotations

import numpy as np

from rposelib.camera import Camera
from rposelib.pose3d.lifting import LiftResult
from rposelib.pose3d.people import MIN_TRUNK_JOINTS
from rposelib.pose3d.prior import MIN_LIMB_LENGTH, LimbPrior, check_points
from rposelib.skeleton import (
    LIMB_ORDER,
    LIMBS,
    NECK,
    NUM_JOINTS,
    PARENT_LIMB,
    SPINE_LIMB,
    TORSO,
    TRUNK_JOINTS,
)

__all__ = ["lift_official_loop", "lift_reference", "lift_people_reference", "recover_reference"]


def lift_official_loop(
    keypoints2d: np.ndarray, depth: np.ndarray, camera: Camera
) -> list[list[list[float]]]:
    """The authors' lifting as their inference script does it: one person, one joint at a time.

    Each detected landmark reads the depth at its rounded pixel and is back-projected
    with ``X = (u - cx) / fx · Z``, ``Y = (v - cy) / fy · Z`` in Python floats; there is
    no hole filling and no input check (a hole lifts to the origin). This is the
    per-frame speed figure :func:`rposelib.pose3d.lifting.lift` is held to
    (:mod:`rposelib.benchmarks.lifting`), which does the window search, the person
    median and the checks on top.

    Args:
        keypoints2d: (P, J, 3) u, v pixels, score (0 = not detected).
        depth: (H, W) float32 metres.
        camera: the depth camera.

    Returns:
        Per person, per joint ``[X, Y, Z]`` metres (``[0, 0, 0]`` for missed joints).
    """
    cx, cy, fx, fy = camera.cx, camera.cy, camera.fx, camera.fy
    H, W = depth.shape
    people = []
    for person in keypoints2d:
        joints = []
        for u, v, score in person:
            x, y = int(round(float(u))), int(round(float(v)))
            if score > 0 and 0 <= x < W and 0 <= y < H:
                z = float(depth[y, x])
                joints.append([(x - cx) / fx * z, (y - cy) / fy * z, z])
            else:
                joints.append([0.0, 0.0, 0.0])
        people.append(joints)
    return people


def lift_reference(
    keypoints2d: np.ndarray,
    depth: np.ndarray,
    camera: Camera,
    *,
    window: int = 5,
    max_window: int = 21,
    max_gap: float | None = None,
) -> LiftResult:
    """Per-person, per-joint Python loop version of :func:`lift` (pixel windows only).

    Slow on purpose: it is the readable reference the vectorised code is
    tested and benchmarked against. With ``max_gap`` (metres) a reading farther
    than that from the person's median direct reading is a hole, in the direct
    readings (the median is then taken again without them) and in the windows.
    """
    kp = np.asarray(keypoints2d, dtype=np.float64)
    d = np.asarray(depth)
    H, W = d.shape
    P, J = kp.shape[:2]
    points = np.zeros((P, J, 3), np.float32)
    det = kp[..., 2] > 0
    rec = np.zeros((P, J), bool)
    failed = np.zeros((P, J), bool)
    zs = np.zeros((P, J), np.float32)
    src = np.zeros((P, J), np.int8)
    for p in range(P):
        zp = [0.0] * J
        pix = [(0, 0)] * J
        for j in range(J):
            if not det[p, j]:
                continue
            ui, vi = int(np.rint(np.float32(kp[p, j, 0]))), int(np.rint(np.float32(kp[p, j, 1])))
            pix[j] = (ui, vi)
            if 0 <= ui < W and 0 <= vi < H and d[vi, ui] > 0:
                zp[j] = d[vi, ui]
                src[p, j] = 1
        med = None  # the person's median direct reading (max_gap only)
        if max_gap is not None:
            direct = [zp[j] for j in range(J) if zp[j] > 0]
            if direct:
                m = np.float32(np.median(np.asarray(direct, np.float32)))
                for j in range(J):
                    if zp[j] > 0 and abs(zp[j] - m) > np.float32(max_gap):
                        zp[j], src[p, j] = 0.0, 0
                kept = [zp[j] for j in range(J) if zp[j] > 0]
                med = np.float32(np.median(np.asarray(kept, np.float32))) if kept else None
        for j in range(J):
            if not det[p, j] or zp[j] > 0:
                continue
            ui, vi = pix[j]
            r0 = window // 2
            step = 0
            while True:
                r = min(r0 if step == 0 else max(r0, 1) * 2**step, max_window // 2)
                vals = [
                    float(d[y, x])
                    for y in range(vi - r, vi + r + 1)
                    for x in range(ui - r, ui + r + 1)
                    if 0 <= y < H
                    and 0 <= x < W
                    and d[y, x] > 0
                    and (med is None or abs(d[y, x] - med) <= np.float32(max_gap))
                ]
                if vals:
                    zp[j] = sum(vals) / len(vals)
                    src[p, j] = 2 if step == 0 else 3
                    break
                if r >= max_window // 2:
                    break
                step += 1
        have = [np.float32(zp[j]) for j in range(J) if zp[j] > 0]
        med_all = float(np.median(np.asarray(have, np.float32))) if have else 0.0
        for j in range(J):
            if not det[p, j]:
                continue
            if zp[j] <= 0:
                if med_all > 0:
                    zp[j] = med_all
                    src[p, j] = 4
                else:
                    failed[p, j] = True
                    continue
            rec[p, j] = src[p, j] >= 2
            u, v, z = kp[p, j, 0], kp[p, j, 1], zp[j]
            points[p, j] = (z * (u - camera.cx) / camera.fx, z * (v - camera.cy) / camera.fy, z)
            zs[p, j] = z
    return LiftResult(points, det, rec, failed, zs, src)


def lift_people_reference(
    keypoints2d: np.ndarray,
    depth: np.ndarray,
    camera: Camera,
    prior: LimbPrior,
    **lift_kwargs,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-person loop version of ``lift_people(mode="prior")``.

    Returns:
        points: (K, J, 3) float32 of the accepted people; indices: (K,) int64.
    """
    res = lift_reference(keypoints2d, depth, camera, **lift_kwargs)
    out, idx = [], []
    for p in range(res.num_people):
        av = res.detected[p] & ~res.depth_failed[p]
        n_trunk = sum(bool(av[j]) for j in TRUNK_JOINTS)
        if not (av[NECK] and av[TORSO] and n_trunk >= MIN_TRUNK_JOINTS):
            continue
        pts, _ = recover_reference(res.points[p : p + 1], av[None], prior)
        out.append(pts[0])
        idx.append(p)
    if not out:
        return np.zeros((0, NUM_JOINTS, 3), np.float32), np.zeros(0, np.int64)
    return np.stack(out).astype(np.float32), np.asarray(idx, np.int64)


def recover_reference(
    points: np.ndarray, detected: np.ndarray, prior: LimbPrior
) -> tuple[np.ndarray, np.ndarray]:
    """Straightforward per-person loop version of :meth:`LimbPrior.recover`.

    Solves the conditional Gaussian for each missed joint with
    :func:`numpy.linalg.solve`; kept readable as the reference for tests and
    the speed benchmark.
    """
    pts_in, det = check_points(points, detected)
    pts_in = pts_in.astype(np.float64)
    P = pts_in.shape[0]
    out = np.zeros((P, NUM_JOINTS, 3))
    recovered = np.zeros((P, NUM_JOINTS), bool)
    for p in range(P):
        x = np.where(det[p][:, None], pts_in[p], 0.0)
        have = det[p].copy()
        a0, b0 = LIMBS[SPINE_LIMB]
        m = prior.limb_mean[SPINE_LIMB]
        sv = m[:3] / max(np.linalg.norm(m[:3]), 1e-9) * max(m[3], 1e-3)
        if have[a0] and not have[b0]:
            x[b0] = x[a0] + sv
            have[b0] = recovered[p, b0] = True
        elif have[b0] and not have[a0]:
            x[a0] = x[b0] - sv
            have[a0] = recovered[p, a0] = True
        for li in LIMB_ORDER[1:]:
            a, b = LIMBS[li]
            if have[b] or not have[a]:
                continue
            pa, pb = LIMBS[PARENT_LIMB[li]]
            pv = x[pb] - x[pa]
            pl = float(np.linalg.norm(pv))
            if have[pa] and have[pb] and pl > MIN_LIMB_LENGTH:
                fp = np.concatenate([pv / pl, [pl]])
                S = prior.pair_cov[li]
                mu = prior.pair_mean[li, 4:] + S[4:, :4] @ np.linalg.solve(
                    S[:4, :4], fp - prior.pair_mean[li, :4]
                )
            else:
                mu = prior.limb_mean[li].copy()
            n = float(np.linalg.norm(mu[:3]))
            if n > 1e-6:
                d = mu[:3] / n
            else:
                md = prior.limb_mean[li, :3]
                d = md / max(np.linalg.norm(md), 1e-9)
            length = max(float(mu[3]), 0.1 * float(prior.limb_mean[li, 3]))
            x[b] = x[a] + d * length
            have[b] = recovered[p, b] = True
        x[~have] = 0.0
        x[det[p]] = pts_in[p][det[p]]
        out[p] = x
    return out.astype(np.float32), recovered
