"""Volumetric synthetic bodies: anthropometry, body primitives and their meshes.

A body is a union of *swept ellipsoids* ("primitives"): an ellipsoid whose two
halves are pulled apart along its local ``z`` axis by a cylinder-like section,
with its own cross-section radii at each end. With ``half_length = 0`` it is an
ellipsoid (head, chest, pelvis); with equal round ends it is a capsule
(limbs, tapered from one end to the other).

Frames used here (all right-handed, metres):

* **body frame**: ``x`` = the person's left, ``y`` = up, ``z`` = the person's
  forward direction; the origin is the middle of the hips before the body is
  placed on the floor.

The ground-truth joints are anatomical joint centres: every joint lies inside
the primitives built around it (the head joint is the centre of the head
ellipsoid, the torso joint the centre of the abdomen, the hand joint near the
wrist end of the hand, the foot joint at the ankle), so a depth surface point at
a joint's pixel lies a body radius in front of the joint, as in real data.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.stats import truncnorm

from rposelib import skeleton as sk
from rposelib.errors import ConfigError

__all__ = [
    "BodyShape",
    "Primitives",
    "MEAN_STATURE",
    "sample_bodies",
    "body_primitives",
    "primitive_mesh",
    "lowest_points",
    "template_mesh",
    "joint_radii",
]

#: Limb families and the ITOP mean lengths the synthetic bodies are scaled to.
_FAMILIES: tuple[str, ...] = tuple(sk.ITOP_MEAN_LIMB_LENGTHS)

#: Lateral half distance between the hip joints at scale 1, metres.
HIP_HALF_WIDTH = 0.095
#: Vertical drop of the shoulder joints below the neck joint at scale 1, metres.
SHOULDER_DROP = 0.03
#: Height of the ankle (foot joint) above the sole at scale 1, metres.
ANKLE_HEIGHT = 0.075
#: Height of the top of the head above the head joint at scale 1, metres.
HEAD_TOP = 0.11


def _nominal_stature(means: dict[str, float] | None = None) -> float:
    """Standing height of the scale-1 body (sole to top of head), metres.

    Args:
        means: kinematic limb-family lengths; None = ITOP's means.
    """
    m = sk.ITOP_MEAN_LIMB_LENGTHS if means is None else means
    pelvis_to_torso = np.sqrt(m["Torso-Hip"] ** 2 - HIP_HALF_WIDTH**2)
    return float(
        ANKLE_HEIGHT
        + m["Knee-Foot"]
        + m["Hip-Knee"]
        + pelvis_to_torso
        + m["Neck-Torso"]
        + m["Neck-Head"]
        + HEAD_TOP
    )


#: Stature of the body whose limbs have exactly ITOP's mean lengths (about 1.81 m).
#: Statures are drawn around it so that the mean limb lengths match ITOP's.
MEAN_STATURE: float = _nominal_stature()
#: Range of statures, metres.
STATURE_RANGE: tuple[float, float] = (1.50, 1.95)
#: Standard deviation of the stature distribution (truncated normal), metres.
STATURE_STD = 0.085


def _location_for_mean(mean: float, std: float, lo: float, hi: float) -> float:
    """Location of a normal law truncated to [lo, hi] whose mean is ``mean`` (bisection)."""

    def tmean(mu: float) -> float:
        return float(truncnorm.mean((lo - mu) / std, (hi - mu) / std, loc=mu, scale=std))

    a, b = lo, hi + 3 * std
    for _ in range(60):
        m = (a + b) / 2
        if tmean(m) < mean:
            a = m
        else:
            b = m
    return (a + b) / 2


#: Location of the truncated normal law of statures, chosen so that the mean
#: stature (and so the mean limb length) equals :data:`MEAN_STATURE`.
STATURE_LOC: float = _location_for_mean(MEAN_STATURE, STATURE_STD, *STATURE_RANGE)
#: Standard deviation of the per-limb length factor around the stature scale.
LIMB_JITTER = 0.035


@dataclass
class BodyShape:
    """Anthropometry of P people (arrays over people).

    Attributes:
        stature: (P,) float64, standing height, metres (1.50-1.95).
        build: (P,) float64 in [0, 1], 0 = slim, 1 = heavy.
        lengths: (P, F) float64 limb-family lengths, metres, in the order of
            :data:`rposelib.skeleton.ITOP_MEAN_LIMB_LENGTHS`.
        scale: (P,) float64 stature / :data:`MEAN_STATURE`.
    """

    stature: np.ndarray
    build: np.ndarray
    lengths: np.ndarray
    scale: np.ndarray

    def length(self, family: str) -> np.ndarray:
        """(P,) length of one limb family, metres (e.g. ``"Hip-Knee"``)."""
        return self.lengths[:, _FAMILIES.index(family)]

    @property
    def num_people(self) -> int:
        return int(self.stature.shape[0])


@functools.lru_cache(maxsize=8)
def _stature_law(means: tuple[tuple[str, float], ...]) -> tuple[float, float]:
    """(mean stature, truncated-normal location) of bodies drawn around ``means``."""
    mean = _nominal_stature(dict(means))
    return mean, _location_for_mean(mean, STATURE_STD, *STATURE_RANGE)


def sample_bodies(
    rng: np.random.Generator, n: int, means: dict[str, float] | None = None
) -> BodyShape:
    """Draw ``n`` body shapes.

    Statures follow a normal law truncated to :data:`STATURE_RANGE` whose mean
    is the stature of the body with exactly the mean limb lengths
    (:data:`MEAN_STATURE` for ITOP's, location :data:`STATURE_LOC`); every limb
    is its mean length times the stature scale times a per-family factor
    ``~ N(1, LIMB_JITTER)`` (the same on both sides), so limb lengths average to
    the means.

    Args:
        rng: the random generator.
        n: number of people.
        means: mean kinematic limb-family lengths, metres (the keys of
            :data:`rposelib.skeleton.ITOP_MEAN_LIMB_LENGTHS`); None = ITOP's.
    """
    if means is None:
        mean_stature, loc = MEAN_STATURE, STATURE_LOC
        table = sk.ITOP_MEAN_LIMB_LENGTHS
    else:
        missing = sorted(set(_FAMILIES) - set(means))
        if missing:
            raise ConfigError(f"sample_bodies: means lacks the limb families {missing}")
        table = means
        mean_stature, loc = _stature_law(tuple(sorted((k, float(means[k])) for k in _FAMILIES)))
    lo, hi = STATURE_RANGE
    stature = np.empty(n)
    for i in range(n):  # rejection sampling of a truncated normal (n is tiny)
        while True:
            s = rng.normal(loc, STATURE_STD)
            if lo <= s <= hi:
                stature[i] = s
                break
    build = rng.beta(2.0, 2.0, size=n)
    scale = stature / mean_stature
    base = np.asarray([table[f] for f in _FAMILIES])
    jitter = np.clip(rng.normal(1.0, LIMB_JITTER, size=(n, len(_FAMILIES))), 0.9, 1.1)
    lengths = base[None, :] * scale[:, None] * jitter
    return BodyShape(stature=stature, build=build, lengths=lengths, scale=scale)


@dataclass
class Primitives:
    """N swept ellipsoids in one frame of reference.

    Attributes:
        centre: (N, 3) float64 centres, metres.
        rotation: (N, 3, 3) float64; column ``k`` is the primitive's local axis
            ``k`` (local ``z`` is the sweep axis).
        half_length: (N,) float64 half length of the swept section, metres.
        radii: (N, 2, 3) float64 semi-axes ``(rx, ry, rz)`` of the lower
            (``-z``) and upper (``+z``) halves, metres.
        owner: (N,) int64 index of the person each primitive belongs to.
        joint: (N,) int64 the joint the primitive is attached to (for radii).
    """

    centre: np.ndarray
    rotation: np.ndarray
    half_length: np.ndarray
    radii: np.ndarray
    owner: np.ndarray
    joint: np.ndarray

    def __len__(self) -> int:
        return int(self.centre.shape[0])

    def contains(self, points: np.ndarray, owner: np.ndarray | None = None) -> np.ndarray:
        """Which points lie inside at least one primitive (of their owner, if given).

        Args:
            points: (M, 3) metres, the primitives' frame.
            owner: (M,) person index per point; None tests against every primitive.

        Returns:
            (M,) bool.
        """
        pts = np.asarray(points, dtype=np.float64)
        if owner is None:
            sel = np.broadcast_to(np.arange(len(self)), (pts.shape[0], len(self)))
        else:
            # the primitives of each point's owner (owners hold equal, consecutive runs)
            owner = np.asarray(owner, dtype=np.int64)
            counts = np.bincount(self.owner)
            n_per = int(counts.max())
            if np.any(counts != n_per) or np.any(np.diff(self.owner) < 0):
                raise ValueError(
                    "contains(owner=...) needs the same number of primitives per person"
                )
            sel = owner[:, None] * n_per + np.arange(n_per)[None, :]
        R = self.rotation[sel]  # (M, K, 3, 3)
        q = np.einsum("mkji,mkj->mki", R, pts[:, None, :] - self.centre[sel])
        h = self.half_length[sel]
        r0, r1 = self.radii[sel, 0], self.radii[sel, 1]
        t = np.clip((q[..., 2] + h) / np.maximum(2 * h, 1e-12), 0.0, 1.0)[..., None]
        rmid = r0 + (r1 - r0) * t
        upper = q[..., 2] > h
        lower = q[..., 2] < -h
        rr = np.where(upper[..., None], r1, np.where(lower[..., None], r0, rmid))
        dz = np.where(upper, q[..., 2] - h, np.where(lower, q[..., 2] + h, 0.0))
        val = (q[..., 0] / rr[..., 0]) ** 2 + (q[..., 1] / rr[..., 1]) ** 2 + (dz / rr[..., 2]) ** 2
        return (val <= 1.0).any(axis=1)

    def transformed(self, rotation: np.ndarray, translation: np.ndarray) -> Primitives:
        """Primitives under ``x -> rotation @ x + translation`` per owner.

        Args:
            rotation: (P, 3, 3) per person.
            translation: (P, 3) per person, metres.
        """
        R = rotation[self.owner]
        return Primitives(
            centre=np.einsum("nij,nj->ni", R, self.centre) + translation[self.owner],
            rotation=R @ self.rotation,
            half_length=self.half_length,
            radii=self.radii,
            owner=self.owner,
            joint=self.joint,
        )


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (faster than numpy.cross for small arrays)."""
    return np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


def _frame_from_axis(axis: np.ndarray, up_hint: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations whose z column is ``axis`` and y column follows ``up_hint``."""
    z = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    y = up_hint - np.sum(up_hint * z, axis=-1, keepdims=True) * z
    ny = np.linalg.norm(y, axis=-1, keepdims=True)
    if np.any(ny <= 1e-6):  # the axis is parallel to the hint: use another hint
        alt = _cross(z, np.broadcast_to(np.array([1.0, 0.0, 0.0]), z.shape))
        alt2 = _cross(z, np.broadcast_to(np.array([0.0, 0.0, 1.0]), z.shape))
        alt = np.where(np.linalg.norm(alt, axis=-1, keepdims=True) > 1e-6, alt, alt2)
        alt = alt / np.linalg.norm(alt, axis=-1, keepdims=True)
        y = np.where(ny > 1e-6, y / np.maximum(ny, 1e-12), alt)
    else:
        y = y / ny
    x = _cross(y, z)
    return np.stack([x, y, z], axis=-1)


def body_primitives(
    joints: np.ndarray, frames: dict[str, np.ndarray], shape: BodyShape
) -> Primitives:
    """Build the volumetric body of P people around their posed joints.

    Args:
        joints: (P, J, 3) float64 joint centres, metres, body frame.
        frames: orientations from :func:`rposelib.synth.poses.forward_kinematics`:
            ``pelvis``, ``chest``, ``head`` (P, 3, 3) rotations (columns = the
            part's left, up, forward axes) and ``foot_dir`` (P, 2, 3) unit
            vectors (right foot, left foot), body frame.
        shape: the people's anthropometry.

    Returns:
        The primitives of all people (about 19 per person), body frame.
    """
    P = joints.shape[0]
    s = shape.scale
    b = shape.build
    fw = 0.92 + 0.2 * b  # trunk width factor
    fd = 0.85 + 0.5 * b  # trunk depth factor (belly)
    fl = 0.88 + 0.35 * b  # limb girth factor

    cen: list[np.ndarray] = []
    rot: list[np.ndarray] = []
    half: list[np.ndarray] = []
    rad: list[np.ndarray] = []
    jnt: list[int] = []
    caps: list[tuple] = []

    def ell(c, R, rx, ry, rz, joint):
        # ellipsoid with semi-axes rx, ry, rz along the part frame's (left, up,
        # forward); primitive local axes: x = forward, y = left, z = up (proper rotation)
        cen.append(c)
        rot.append(np.stack([R[:, :, 2], R[:, :, 0], R[:, :, 1]], axis=-1))
        half.append(np.zeros(P))
        r = np.stack([rz, rx, ry], axis=-1)
        rad.append(np.stack([r, r], axis=1))
        jnt.append(joint)

    def capsule(a, bpt, ra, rb, joint, flat=1.0, hint=None):
        # collected, then framed all at once below
        caps.append((a, bpt, ra * np.ones(P), rb * np.ones(P), joint, flat, hint))

    J = joints
    pel, chest, head = frames["pelvis"], frames["chest"], frames["head"]
    up_c = chest[:, :, 1]
    fwd_c = chest[:, :, 2]
    up_p = pel[:, :, 1]

    # head, neck
    ell(J[:, sk.HEAD] + 0.012 * s[:, None] * head[:, :, 2], head,
        0.075 * s, 0.105 * s, 0.095 * s, sk.HEAD)  # fmt: skip
    neck_top = J[:, sk.HEAD] - 0.07 * s[:, None] * head[:, :, 1]
    capsule(J[:, sk.NECK], neck_top, 0.052 * s * fl, 0.048 * s * fl, sk.NECK, hint=fwd_c)
    # trunk: chest, abdomen, pelvis
    ell(J[:, sk.NECK] - 0.10 * s[:, None] * up_c + 0.005 * s[:, None] * fwd_c, chest,
        0.165 * s * fw, 0.155 * s, 0.105 * s * fd, sk.NECK)  # fmt: skip
    ell(J[:, sk.TORSO] + 0.01 * s[:, None] * fwd_c * b[:, None], chest,
        0.14 * s * fw, 0.14 * s, 0.10 * s * fd * (1 + 0.12 * b), sk.TORSO)  # fmt: skip
    pelvis_c = (J[:, sk.L_HIP] + J[:, sk.R_HIP]) / 2 + 0.015 * s[:, None] * up_p
    ell(pelvis_c, pel, 0.165 * s * fw, 0.115 * s, 0.105 * s * fd, sk.L_HIP)
    # arms
    for sh, el, ha in (
        (sk.R_SHOULDER, sk.R_ELBOW, sk.R_HAND),
        (sk.L_SHOULDER, sk.L_ELBOW, sk.L_HAND),
    ):
        ell(J[:, sh] - 0.01 * s[:, None] * up_c, chest,
            0.058 * s * fl, 0.055 * s * fl, 0.058 * s * fl, sh)  # fmt: skip
        capsule(J[:, sh], J[:, el], 0.050 * s * fl, 0.040 * s * fl, sh, hint=fwd_c)
        capsule(J[:, el], J[:, ha], 0.040 * s * fl, 0.030 * s * fl, el, hint=fwd_c)
        fa = J[:, ha] - J[:, el]
        fa = fa / np.linalg.norm(fa, axis=-1, keepdims=True)
        capsule(J[:, ha] - 0.02 * s[:, None] * fa, J[:, ha] + 0.075 * s[:, None] * fa,
                0.035 * s, 0.03 * s, ha, flat=0.6, hint=fwd_c)  # fmt: skip
    # legs
    for k, (hp, kn, ft) in enumerate(
        ((sk.R_HIP, sk.R_KNEE, sk.R_FOOT), (sk.L_HIP, sk.L_KNEE, sk.L_FOOT))
    ):
        capsule(J[:, hp], J[:, kn], 0.085 * s * fl, 0.055 * s * fl, hp, hint=fwd_c)
        capsule(J[:, kn], J[:, ft], 0.055 * s * fl, 0.040 * s * fl, kn, hint=fwd_c)
        fdir = frames["foot_dir"][:, k]
        shin = J[:, ft] - J[:, kn]
        shin = shin / np.linalg.norm(shin, axis=-1, keepdims=True)
        down = shin  # the sole lies below the ankle along the shin
        heel = J[:, ft] - 0.045 * s[:, None] * fdir + 0.035 * s[:, None] * down
        toe = J[:, ft] + 0.15 * s[:, None] * fdir + 0.045 * s[:, None] * down
        capsule(heel, toe, 0.040 * s, 0.028 * s, ft, flat=0.85, hint=-shin)
    a = np.stack([c[0] for c in caps])  # (C, P, 3)
    bb = np.stack([c[1] for c in caps])
    hint = np.stack([c[6] for c in caps])
    axis = bb - a
    R = _frame_from_axis(axis.reshape(-1, 3), hint.reshape(-1, 3)).reshape(len(caps), P, 3, 3)
    ra = np.stack([c[2] for c in caps])  # (C, P)
    rb = np.stack([c[3] for c in caps])
    flat = np.asarray([c[5] for c in caps])[:, None]
    r0 = np.stack([ra, ra * flat, ra], axis=-1)
    r1 = np.stack([rb, rb * flat, rb], axis=-1)
    centre = np.concatenate([np.stack(cen), (a + bb) / 2])  # (N_per, P, 3)
    rotation = np.concatenate([np.stack(rot), R])
    half_length = np.concatenate([np.stack(half), np.linalg.norm(axis, axis=-1) / 2])
    radii = np.concatenate([np.stack(rad, axis=0), np.stack([r0, r1], axis=2)])
    joint = np.asarray(jnt + [c[4] for c in caps], dtype=np.int64)
    n_per = centre.shape[0]
    return Primitives(
        centre=centre.transpose(1, 0, 2).reshape(-1, 3),
        rotation=rotation.transpose(1, 0, 2, 3).reshape(-1, 3, 3),
        half_length=half_length.T.reshape(-1),
        radii=radii.transpose(1, 0, 2, 3).reshape(-1, 2, 3),
        owner=np.repeat(np.arange(P, dtype=np.int64), n_per),
        joint=np.tile(joint, P),
    )


def joint_radii(shape: BodyShape) -> np.ndarray:
    """(P, J) float64 body radius around each joint, metres.

    The largest semi-axis of the primitives that enclose the joint; the
    visibility rule allows the visible surface to lie up to this far (plus a
    margin) in front of the joint.
    """
    s = shape.scale[:, None]
    b = shape.build[:, None]
    fw = 0.92 + 0.2 * b
    fd = 0.85 + 0.5 * b
    fl = 0.88 + 0.35 * b
    r = np.zeros((shape.num_people, sk.NUM_JOINTS))
    r[:, [sk.HEAD]] = 0.105 * s
    r[:, [sk.NECK]] = np.maximum(0.155 * s, 0.165 * s * fw)
    r[:, [sk.R_SHOULDER, sk.L_SHOULDER]] = 0.06 * s * fl
    r[:, [sk.R_ELBOW, sk.L_ELBOW]] = 0.045 * s * fl
    r[:, [sk.R_HAND, sk.L_HAND]] = 0.045 * s
    r[:, [sk.TORSO]] = np.maximum(0.14 * s * fw, 0.10 * s * fd * 1.12)
    r[:, [sk.R_HIP, sk.L_HIP]] = 0.165 * s * fw
    r[:, [sk.R_KNEE, sk.L_KNEE]] = 0.06 * s * fl
    r[:, [sk.R_FOOT, sk.L_FOOT]] = 0.06 * s
    return r


def template_mesh(n_lat: int = 3, n_lon: int = 12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit sphere split at its equator (the equator ring is doubled), single-vertex poles.

    Args:
        n_lat: latitude steps per hemisphere.
        n_lon: longitude steps.

    Returns:
        vertices: (V, 3) float64 on the unit sphere: the south pole, the rings
            from south to north (the equator twice: lower then upper half),
            the north pole.
        upper: (V,) bool, the vertex belongs to the upper (+z) half.
        triangles: (T, 3) int64, outward facing.
    """
    lat_lo = np.linspace(-np.pi / 2, 0.0, n_lat + 1)[1:]
    lat_hi = np.linspace(0.0, np.pi / 2, n_lat + 1)[:-1]
    lat = np.concatenate([lat_lo, lat_hi])
    n_rings = lat.shape[0]
    lon = np.linspace(0.0, 2 * np.pi, n_lon, endpoint=False)
    la, lo = np.meshgrid(lat, lon, indexing="ij")
    rings = np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], axis=-1)
    verts = np.concatenate([[[0.0, 0.0, -1.0]], rings.reshape(-1, 3), [[0.0, 0.0, 1.0]]])
    upper = np.concatenate([[False], np.repeat(np.arange(n_rings) >= n_lat, n_lon), [True]])
    ring = lambda i, j: 1 + i * n_lon + (j % n_lon)  # noqa: E731
    j = np.arange(n_lon)
    tris = [np.stack([np.zeros(n_lon, int), ring(0, j + 1), ring(0, j)], -1)]  # south fan
    for i in range(n_rings - 1):
        a, b, c, d = ring(i, j), ring(i, j + 1), ring(i + 1, j), ring(i + 1, j + 1)
        tris += [np.stack([a, b, d], -1), np.stack([a, d, c], -1)]
    north = verts.shape[0] - 1
    tris.append(
        np.stack([ring(n_rings - 1, j), ring(n_rings - 1, j + 1), np.full(n_lon, north)], -1)
    )
    return verts, upper, np.concatenate(tris).astype(np.int64)


_TEMPLATE = template_mesh()
#: Vertices of each primitive's mesh (consecutive in :func:`primitive_mesh`'s output).
TEMPLATE_VERTICES: int = int(_TEMPLATE[0].shape[0])


def lowest_points(prims: Primitives, num_people: int) -> np.ndarray:
    """(P,) lowest ``y`` of each person's body surface (y up), metres.

    Exact for the swept ellipsoids up to the rounding of their halves: the
    extreme of a primitive along ``y`` is at one of its two end ellipsoids.
    """
    R = prims.rotation
    h = prims.half_length
    low = np.full(num_people, np.inf)
    for k, sign in ((0, -1.0), (1, 1.0)):
        end_y = prims.centre[:, 1] + sign * h * R[:, 1, 2]
        extent = np.linalg.norm(prims.radii[:, k, :] * R[:, 1, :], axis=-1)
        np.minimum.at(low, prims.owner, end_y - extent)
    return low


def primitive_mesh(prims: Primitives) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangle mesh of all primitives (vectorised).

    Returns:
        vertices: (N * V, 3) float32, same frame as the primitives.
        triangles: (N * T, 3) uint32.
        tri_owner: (N * T,) int64 person index of each triangle.
    """
    V, upper, T = _TEMPLATE
    n = len(prims)
    r = np.where(upper[None, :, None], prims.radii[:, 1:2, :], prims.radii[:, 0:1, :])  # (N,V,3)
    local = V[None] * r
    local[..., 2] += np.where(upper, 1.0, -1.0)[None] * prims.half_length[:, None]
    world = np.matmul(local, prims.rotation.transpose(0, 2, 1)) + prims.centre[:, None, :]
    tris = T[None] + (np.arange(n) * V.shape[0])[:, None, None]
    tri_owner = np.repeat(prims.owner, T.shape[0])
    return (
        world.reshape(-1, 3).astype(np.float32),
        tris.reshape(-1, 3).astype(np.uint32),
        tri_owner,
    )
