"""Clothed, skinned synthetic people: implicit bodies meshed once, posed by linear blend skinning.

This is how parametric body models (SCAPE, SMPL) are used, built here from
scratch: every *identity* gets a rest-pose triangle mesh once, with per-vertex
skinning weights; every frame then poses that mesh by linear blend skinning
(LBS) from the joints and part frames of
:func:`rposelib.synth.poses.forward_kinematics`. The old capsule bodies of
:mod:`rposelib.synth.body` are untouched (the shipped models were trained on
them); this module only borrows :class:`~rposelib.synth.body.BodyShape` and
:func:`~rposelib.synth.body.sample_bodies` for stature and limb lengths.

**Identity (once).** Anthropometry beyond stature and build is drawn per person:
sex-dependent chest, waist and hip breadths and depths, bust, belly, shoulder
(deltoid) breadth, buttocks, limb girth and head size. The rounded figures are
the ANSUR II survey's means at the ITOP-mean stature (Gordon et al., *2012
Anthropometric Survey of U.S. Army Personnel*, 2014: bideltoid breadth about
0.49 m in men and 0.43 m in women, chest breadth about 0.32 / 0.29 m, hip breadth
about 0.35 / 0.37 m, chest depth about 0.25 m), scaled with the person's
stature. The pelvis ellipsoid is narrower than that hip breadth because the tops
of the thighs and the smooth union add to it; its half-width was set so that
the rest meshes' hip width, clothes included, averages about 0.39 m (the
first version's 0.43 m made the synthetic people 10-20% wider at the hips than
the people of the real reference frames, see ``rpose bench realism``).
Joints stay exactly where forward kinematics puts them; only the soft
tissue around them changes. The body is an implicit surface: the polynomial
smooth minimum (Quilez's ``smin``) of the signed distances of about 30 parts
(tapered round cones with elliptical cross-sections, and ellipsoids) around the
rest-pose bones. Clothing, hair and carried things are further components of
the same field: garments are offset copies of the parts they cover (a few mm for
tight clothes, 2-5 cm for loose ones and coats), cut by planes at their hems;
skirts, dresses and coat tails are elliptical cones from the waist; hair is an
offset cap cut at the hairline plus a curtain, bun or ponytail; bags,
backpacks, phones, cups and boxes are rounded boxes and cylinders. The field is
sampled on a :data:`GRID_STEP` grid (each component only inside its own
bounding box), turned into a mesh with :func:`skimage.measure.marching_cubes`
(Lewiner et al. 2003), Taubin-smoothed (Taubin 1995) and simplified by quadric
error decimation (Garland & Heckbert 1997) with Open3D to about
:data:`TARGET_TRIANGLES` triangles. The result is checked to be edge- and
vertex-manifold (closed, watertight); otherwise a coarser target is tried.

**Rest pose.** Forward kinematics of a neutral stance with the arms abducted
:data:`REST_ARM_ABDUCTION` degrees (an A-pose, so that arms and trunk stay
apart) and the legs slightly apart (:data:`REST_HIP_ABDUCTION`).

**Skinning.** 15 bones (:data:`BONES`). A vertex's weight on a bone is the sum
over the components attached to that bone of ``exp(-(d_i - d_min) / tau)``,
with ``d_i`` the vertex's signed distance to component ``i`` and ``d_min`` the
smallest of them (the falloff :data:`SKIN_TAU`), so weights change smoothly
across joints where two parts meet. Some components spread their share over two
bones along an axis (abdomen: pelvis to chest; neck and long hair: chest to
head), skirts, dresses and coat tails over the pelvis and the thigh on the
vertex's side (more thigh toward the hem), and rigid things (bags, phones,
boxes) give weight 1 to their bone. The top 4 bones are kept and renormalised.

**Posing.** Bone transforms come from the rest and posed joints and frames:
pelvis, chest and head rotate with the ``pelvis``, ``chest`` and ``head``
frames about the hip midpoint, the torso joint and the neck; an upper arm is
the chest's rotation followed by the smallest rotation taking the carried rest
segment onto the posed one (its twist follows the chest; the forearm and hand
likewise follow the upper arm, a thigh the upright body frame, a shin its
thigh); a foot's frame is built from ``foot_dir`` and the shin. Each bone's
transform maps its rest joint onto the posed joint, so the joints stay inside
the posed surface.

**Near-infrared reflectance** (time-of-flight sensors work at 830-860 nm): skin
0.45-0.6 (skin reflects strongly in the near infrared whatever its visible
colour; Anderson & Parrish 1981), hair 0.1-0.35 (melanin absorbs less at 850 nm
than in the visible), garments a mixture of a few dark ones (carbon-black dyes,
0.06-0.15, one garment in ten: most textile dyes, dark ones included, are
bright in the near infrared) and ordinary fabrics (0.2-0.8),
shoes 0.05-0.5, bags 0.05-0.6, phones 0.05-0.15, cups 0.3-0.8, cardboard boxes
0.45-0.7. Material labels per vertex are :data:`PARTS`.

**Body radius per joint** (for the visibility rule of
:mod:`rposelib.synth.generate`): rays are cast from each rest joint in
:data:`RADIUS_DIRECTIONS` directions within ``±RADIUS_ELEVATION_DEG`` of the
horizontal; the radius is the :data:`RADIUS_PERCENTILE`-th percentile of the
distances at which they leave the surface (clothing and hair included).

Frames: body frame, ``x`` = the person's left, ``y`` = up, ``z`` = forward,
metres, origin between the hips (as in :mod:`rposelib.synth.poses`).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

os.environ.setdefault("OPEN3D_DISABLE_WEB_VISUALIZER", "true")
import open3d as o3d
import open3d.core as o3c
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from skimage.measure import marching_cubes

from rposelib import skeleton as sk
from rposelib.errors import ShapeError, ValueRangeError
from rposelib.synth.body import MEAN_STATURE, BodyShape, _cross, sample_bodies
from rposelib.synth.labels import get_joint_definition
from rposelib.synth.poses import forward_kinematics

__all__ = [
    "Outfit",
    "Identity",
    "TOPS",
    "BOTTOMS",
    "SHOES",
    "HAIRS",
    "ITEMS",
    "PARTS",
    "BONES",
    "sample_outfit",
    "sample_identity",
    "identity",
    "stack_shapes",
    "rest_pose_params",
    "bone_transforms",
    "pose_vertices",
    "frontal_width",
    "width_heights",
]

#: Upper garments: ``tight`` (T-shirt or jumper, short or long sleeves, 6-12 mm),
#: ``loose`` (loose shirt or hoodie, 2-4 cm), ``coat`` (3-5 cm, long sleeves,
#: tails to mid-thigh), ``dress`` (a fitted bodice and a skirt to about the knee;
#: it sets ``bottom`` to ``"skirt"`` in the dress's fabric).
TOPS: tuple[str, ...] = ("tight", "loose", "coat", "dress")
#: Lower garments: ``trousers`` (fitted, to the ankle), ``wide_trousers`` (2-3 cm
#: off the thigh, flared to the ankle), ``shorts`` (to 40-65% of the thigh),
#: ``skirt`` (an elliptical cone from the waist to 75-120% of the thigh length).
BOTTOMS: tuple[str, ...] = ("trousers", "wide_trousers", "shorts", "skirt")
#: Footwear: ``sneakers`` (thick sole), ``boots`` (up the shin 12-25 cm), ``flats``.
SHOES: tuple[str, ...] = ("sneakers", "boots", "flats")
#: Hair: ``short`` (a 1-2 cm cap), ``long`` (cap plus a curtain to the shoulders),
#: ``bun`` (cap plus a bun at the back of the head), ``ponytail`` (cap plus a tail).
HAIRS: tuple[str, ...] = ("short", "long", "bun", "ponytail")
#: Things worn or held: ``shoulder_bag`` (at one hip), ``handbag`` (hanging from a
#: hand), ``backpack``, ``phone`` (in a hand), ``cup`` (in a hand), ``box`` (a
#: carton held in front of the belly, rigid with the chest).
ITEMS: tuple[str, ...] = ("shoulder_bag", "handbag", "backpack", "phone", "cup", "box")

#: Material / part labels of the vertices (``Identity.part``), index = label.
PARTS: tuple[str, ...] = (
    "skin",  # 0
    "hair",  # 1
    "top",  # 2 tight or loose top
    "coat",  # 3
    "dress",  # 4 bodice and skirt of a dress
    "bottom",  # 5 trousers, shorts, skirt
    "shoes",  # 6
    "bag",  # 7 shoulder bag or handbag
    "backpack",  # 8
    "phone",  # 9
    "cup",  # 10
    "box",  # 11
)
_P = {name: i for i, name in enumerate(PARTS)}

#: Skinning bones (``Identity.bone_index`` values index this tuple).
BONES: tuple[str, ...] = (
    "pelvis",
    "chest",
    "head",
    "r_upper_arm",
    "l_upper_arm",
    "r_forearm",
    "l_forearm",
    "r_hand",
    "l_hand",
    "r_thigh",
    "l_thigh",
    "r_shin",
    "l_shin",
    "r_foot",
    "l_foot",
)
_B = {name: i for i, name in enumerate(BONES)}
NUM_BONES = len(BONES)

#: Grid step of the implicit surface sampling, metres.
GRID_STEP = 0.018
#: Triangles of the decimated mesh.
TARGET_TRIANGLES = 3000  # a person spans at most ~250 px; more triangles only cost BVH builds
#: Shoulder abduction of the rest pose, degrees (A-pose).
REST_ARM_ABDUCTION = 35.0
#: Hip abduction of the rest pose, degrees (a small gap between the thighs).
REST_HIP_ABDUCTION = 4.0
#: Skinning falloff ``tau`` of the component distances, metres.
SKIN_TAU = 0.02
#: Number of ray directions for the body radii.
RADIUS_DIRECTIONS = 240
#: Elevation band of those directions around the horizontal, degrees.
RADIUS_ELEVATION_DEG = 35.0
#: Percentile of the exit distances that is the body radius of a joint.
RADIUS_PERCENTILE = 60.0


@dataclass(frozen=True)
class Outfit:
    """What a person wears and carries.

    Attributes:
        top: one of :data:`TOPS`.
        bottom: one of :data:`BOTTOMS` (``"skirt"`` when ``top == "dress"``).
        shoes: one of :data:`SHOES`.
        hair: one of :data:`HAIRS`.
        items: a sorted tuple of distinct names from :data:`ITEMS` (may be empty).
    """

    top: str
    bottom: str
    shoes: str
    hair: str
    items: tuple[str, ...]

    def __post_init__(self) -> None:
        for name, value, options in (
            ("top", self.top, TOPS),
            ("bottom", self.bottom, BOTTOMS),
            ("shoes", self.shoes, SHOES),
            ("hair", self.hair, HAIRS),
        ):
            if value not in options:
                raise ValueRangeError(f"Outfit.{name} = {value!r}; expected one of {options}")
        for item in self.items:
            if item not in ITEMS:
                raise ValueRangeError(f"Outfit item {item!r}; expected names from {ITEMS}")
        if len(set(self.items)) != len(self.items):
            raise ValueRangeError(f"Outfit items repeat: {self.items!r}")
        if self.top == "dress" and self.bottom != "skirt":
            raise ValueRangeError(f"a dress has bottom 'skirt', got {self.bottom!r}")
        hands = sum(i in self.items for i in ("handbag", "phone", "cup"))
        if hands > 2 or ("box" in self.items and hands > 0):
            raise ValueRangeError(
                f"Outfit items {self.items!r} need more than two hands "
                "(handbag, phone and cup take one hand each, a box takes both)"
            )


@dataclass
class Identity:
    """One synthetic person: rest-pose mesh, skinning, materials, radii.

    Attributes:
        shape: P=1 :class:`~rposelib.synth.body.BodyShape` to call
            :func:`~rposelib.synth.poses.forward_kinematics` with.
        outfit: what the person wears and carries.
        rest_joints: (15, 3) float64 rest-pose joints, metres, body frame.
        vertices: (V, 3) float32 rest-pose vertices, metres, body frame.
        triangles: (T, 3) int32 vertex indices, outward (counter-clockwise) faces.
        bone_index: (V, 4) int16 indices into :data:`BONES`.
        bone_weight: (V, 4) float32, rows sum to 1.
        reflectance: (V,) float32 near-infrared reflectance in [0, 1].
        part: (V,) uint8 material labels, indices into :data:`PARTS`.
        radii: (15,) float64 body radius around each joint, metres.
        rest_frames: the rest pose's ``pelvis``, ``chest``, ``head`` (1, 3, 3) and
            ``foot_dir`` (1, 2, 3) from forward kinematics.
        traits: anthropometry drawn for this person (``female`` 0/1, breadths in
            metres, ``belly`` and ``bust`` in [0, 1], ...).
    """

    shape: BodyShape
    outfit: Outfit
    rest_joints: np.ndarray
    vertices: np.ndarray
    triangles: np.ndarray
    bone_index: np.ndarray
    bone_weight: np.ndarray
    reflectance: np.ndarray
    part: np.ndarray
    radii: np.ndarray
    rest_frames: dict[str, np.ndarray] = field(default_factory=dict)
    traits: dict[str, float] = field(default_factory=dict)


# --------------------------------------------------------------------------- components


@dataclass
class _Comp:
    """One component of the implicit field (private).

    Geometry: points go to local coordinates ``q = R^T (p - a)`` and are divided
    by ``scale``; there a round cone runs along ``z`` from 0 to ``length`` with
    radii ``r0``, ``r1`` (``kind == "cone"``; an ellipsoid is a cone of length 0,
    radius 1 and the semi-axes as ``scale``), or a box of half extents ``half``
    with rounding ``r0`` is centred at 0 (``kind == "box"``). The distance is
    multiplied by ``min(scale)`` (exact for round cones, a bound otherwise: only
    the zero set matters). ``zcut`` keeps ``zlo <= q_z <= zhi`` (local, unscaled);
    ``cuts`` keep ``n . p <= o`` (body frame).
    """

    kind: str
    a: np.ndarray
    R: np.ndarray
    length: float
    r0: float
    r1: float
    scale: np.ndarray
    k: float
    label: int
    weight: tuple
    half: np.ndarray | None = None
    zcut: tuple[float, float] | None = None
    cuts: list[tuple[np.ndarray, float]] = field(default_factory=list)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Body-frame axis-aligned box that contains the component (plus its blend)."""
        if self.kind == "box":
            ext = self.half + self.r0
            corners = (
                np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * ext
            )
        else:
            r = max(self.r0, self.r1)
            zs = (0.0, self.length * self.scale[2])
            corners = np.array(
                [
                    [sx * r * self.scale[0], sy * r * self.scale[1], z + sz * r * self.scale[2]]
                    for sx in (-1, 1)
                    for sy in (-1, 1)
                    for sz in (-1, 1)
                    for z in zs
                ]
            )
        world = corners @ self.R.T + self.a
        pad = self.k + 2 * GRID_STEP
        return world.min(axis=0) - pad, world.max(axis=0) + pad

    def sdf(self, p: np.ndarray) -> np.ndarray:
        """(M,) signed distance of body-frame points ``p`` (M, 3), metres (negative inside)."""
        q = (p - self.a) @ self.R
        if self.kind == "box":
            qb = np.abs(q) - self.half
            out = np.linalg.norm(np.maximum(qb, 0.0), axis=-1) + np.minimum(qb.max(axis=-1), 0.0)
            d = out - self.r0
        else:
            qs = q / self.scale
            x = np.sqrt(qs[:, 0] ** 2 + qs[:, 1] ** 2)
            z = qs[:, 2]
            L = self.length
            if L < 1e-9:
                d = np.sqrt(x * x + z * z) - max(self.r0, self.r1)
            else:
                b = np.clip((self.r0 - self.r1) / L, -0.999, 0.999)
                a = np.sqrt(1.0 - b * b)
                kk = -b * x + a * z
                d0 = np.sqrt(x * x + z * z) - self.r0
                d1 = np.sqrt(x * x + (z - L) ** 2) - self.r1
                ds = a * x + b * z - self.r0
                d = np.where(kk < 0, d0, np.where(kk > a * L, d1, ds))
            d = d * float(self.scale.min())
        if self.zcut is not None:
            zlo, zhi = self.zcut
            d = np.maximum(d, np.maximum(q[:, 2] - zhi, zlo - q[:, 2]))
        for n, o in self.cuts:
            d = np.maximum(d, p @ n - o)
        return d


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _frame(axis: np.ndarray, x_hint: np.ndarray) -> np.ndarray:
    """(3, 3) rotation: column z = ``axis``, column x = ``x_hint`` made orthogonal, y = z × x."""
    z = _unit(np.asarray(axis, dtype=np.float64))
    x = np.asarray(x_hint, dtype=np.float64) - np.dot(x_hint, z) * z
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, [0.0, 0.0, 1.0])
        if np.linalg.norm(x) < 1e-6:
            x = np.cross(z, [1.0, 0.0, 0.0])
    x = _unit(x)
    return np.stack([x, np.cross(z, x), z], axis=-1)


_I3 = np.eye(3)
_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])
_Z = np.array([0.0, 0.0, 1.0])


def _cone(a, b, r0, r1, k, label, weight, aspect=1.0, x_hint=_X, **kw) -> _Comp:
    """Round cone from ``a`` to ``b`` with radii ``r0``/``r1`` (metres, along ``x_hint``);
    the cross-section is ``aspect`` times as thick across."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    R = _frame(b - a, x_hint)
    return _Comp(
        "cone", a, R, float(np.linalg.norm(b - a)), float(r0), float(r1),
        np.array([1.0, aspect, 1.0]), k, label, weight, **kw,
    )  # fmt: skip


def _ellipsoid(c, semi, k, label, weight, R=_I3, **kw) -> _Comp:
    """Ellipsoid at ``c`` with semi-axes ``semi`` along the columns of ``R``."""
    return _Comp(
        "cone", np.asarray(c, dtype=np.float64), np.asarray(R, dtype=np.float64), 0.0, 1.0, 1.0,
        np.asarray(semi, dtype=np.float64), k, label, weight, **kw,
    )  # fmt: skip


def _box(c, half, rounding, k, label, weight, R=_I3) -> _Comp:
    return _Comp(
        "box", np.asarray(c, dtype=np.float64), np.asarray(R, dtype=np.float64), 0.0,
        float(rounding), float(rounding), np.ones(3), k, label, weight,
        half=np.asarray(half, dtype=np.float64) - rounding,
    )  # fmt: skip


def _offset(c: _Comp, dr: float, label: int, k: float, weight: tuple | None = None, **kw) -> _Comp:
    """A copy of component ``c`` thickened by ``dr`` metres (a garment layer)."""
    if c.length < 1e-9 and c.kind == "cone":  # ellipsoid: grow the semi-axes
        scale, r0, r1 = c.scale + dr, c.r0, c.r1
    else:
        scale, r0, r1 = c.scale, c.r0 + dr, c.r1 + dr
    return _Comp(
        c.kind, c.a, c.R, c.length, r0, r1, scale, k, label,
        c.weight if weight is None else weight,
        half=c.half, zcut=kw.get("zcut", c.zcut), cuts=list(kw.get("cuts", c.cuts)),
    )  # fmt: skip


def _cut_along(c: _Comp, frac_lo: float, frac_hi: float) -> tuple[float, float]:
    """``zcut`` keeping the fraction ``[frac_lo, frac_hi]`` of a cone's length (ends open)."""
    lo = -1.0 if frac_lo <= 0 else frac_lo * c.length
    hi = 1e3 if frac_hi >= 1 else frac_hi * c.length
    return lo, hi


# --------------------------------------------------------------------------- sampling


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def sample_outfit(rng: np.random.Generator, female: bool) -> Outfit:
    """Draw clothes, hair and carried things (probabilities depend on sex).

    Args:
        rng: the random generator.
        female: the person's sex (dresses, skirts, long and tied hair are more
            likely for women).
    """
    f = bool(female)
    top = str(rng.choice(TOPS, p=[0.3, 0.3, 0.25, 0.15] if f else [0.38, 0.34, 0.26, 0.02]))
    if top == "dress":
        bottom = "skirt"
    else:
        p_bot = [0.45, 0.2, 0.12, 0.23] if f else [0.55, 0.25, 0.18, 0.02]
        bottom = str(rng.choice(BOTTOMS, p=p_bot))
    shoes = str(rng.choice(SHOES, p=[0.45, 0.25, 0.3] if f else [0.6, 0.25, 0.15]))
    hair = str(rng.choice(HAIRS, p=[0.25, 0.4, 0.15, 0.2] if f else [0.82, 0.1, 0.03, 0.05]))
    n_items = int(rng.choice(3, p=[0.45, 0.35, 0.2]))
    items: list[str] = []
    w = np.array([0.2, 0.16, 0.2, 0.18, 0.14, 0.12])
    for _ in range(20):
        if len(items) >= n_items:
            break
        cand = str(rng.choice(ITEMS, p=w / w.sum()))
        trial = sorted({*items, cand})
        hands = sum(i in trial for i in ("handbag", "phone", "cup"))
        if cand in items or hands > 2 or ("box" in trial and hands > 0):
            continue
        items = trial
    return Outfit(top, bottom, shoes, hair, tuple(sorted(items)))


def rest_pose_params() -> dict[str, np.ndarray]:
    """Angles (degrees) of the rest pose for one person, the layout of
    :func:`rposelib.synth.poses.sample_pose_params`: upright, arms abducted
    :data:`REST_ARM_ABDUCTION`, legs :data:`REST_HIP_ABDUCTION` apart, feet flat."""
    z1 = np.zeros(1)
    z2 = np.zeros((1, 2))
    return {
        "pel_pitch": z1.copy(),
        "chest_pitch": z1.copy(),
        "chest_roll": z1.copy(),
        "chest_twist": z1.copy(),
        "head_pitch": z1.copy(),
        "head_yaw": z1.copy(),
        "sh_flex": z2.copy(),
        "sh_abd": np.full((1, 2), REST_ARM_ABDUCTION),
        "sh_introt": z2.copy(),
        "elbow": z2.copy(),
        "hip_flex": z2.copy(),
        "hip_abd": np.full((1, 2), REST_HIP_ABDUCTION),
        "toe_out": np.full((1, 2), 6.0),
        "knee": z2.copy(),
        "flat": np.ones((1, 2)),
    }


def _traits(rng: np.random.Generator, shape: BodyShape) -> dict[str, float]:
    """Anthropometry at scale 1 (multiplied by the stature scale later); see the module doc."""
    stature = float(shape.stature[0])
    p_f = float(np.clip(0.5 + (MEAN_STATURE - stature) / 0.15 * 0.4, 0.12, 0.88))
    fem = float(rng.random() < p_f)
    m = 1.0 - fem
    b = float(shape.build[0])
    n = lambda sd: float(np.clip(rng.normal(1.0, sd), 1 - 2.5 * sd, 1 + 2.5 * sd))  # noqa: E731
    girth = (0.88 + 0.3 * b) * n(0.04)
    return {
        "female": fem,
        "build": b,
        "girth": girth,
        "chest_hw": (0.160 * m + 0.146 * fem) * (0.93 + 0.17 * b) * n(0.04),
        "chest_hd": (0.100 * m + 0.090 * fem) * (0.9 + 0.25 * b) * n(0.05),
        "bust": fem * _u(rng, 0.15, 1.0),
        "waist_hw": (0.140 * m + 0.125 * fem) * (0.88 + 0.3 * b) * n(0.05),
        "waist_hd": (0.095 * m + 0.085 * fem) * (0.88 + 0.3 * b) * n(0.05),
        "belly": float(np.clip(b * _u(rng, 0.0, 1.2) + 0.1 * m, 0.0, 1.0)),
        "hip_hw": (0.132 * m + 0.146 * fem) * (0.93 + 0.17 * b) * n(0.04),
        "hip_hd": (0.100 * m + 0.108 * fem) * (0.9 + 0.2 * b) * n(0.05),
        "buttock_r": (0.070 * m + 0.079 * fem) * (0.9 + 0.2 * b) * n(0.05),
        "deltoid_r": (0.058 * m + 0.050 * fem) * girth,
        "deltoid_out": (0.012 * m + 0.004 * fem) * n(0.5),
        "neck_r": (0.056 * m + 0.048 * fem) * girth,
        "head": (1.0 * m + 0.96 * fem) * n(0.03),
        "arm_r": (0.047 * m + 0.043 * fem) * girth,
        "thigh_r": (0.073 * m + 0.079 * fem) * girth,
        "calf_r": (0.054 * m + 0.050 * fem) * girth,
        "foot_len": (0.265 * m + 0.245 * fem) * n(0.03),
    }


def _reflectances(rng: np.random.Generator, outfit: Outfit) -> np.ndarray:
    """(len(PARTS),) near-infrared reflectance per material of one person (module doc)."""

    def fabric() -> float:
        return _u(rng, 0.06, 0.15) if rng.random() < 0.1 else _u(rng, 0.2, 0.8)

    r = np.zeros(len(PARTS))
    r[_P["skin"]] = _u(rng, 0.45, 0.6)
    r[_P["hair"]] = _u(rng, 0.1, 0.35)
    for name in ("top", "coat", "dress", "bottom"):
        r[_P[name]] = fabric()
    r[_P["shoes"]] = _u(rng, 0.05, 0.5)
    r[_P["bag"]] = _u(rng, 0.05, 0.6)
    r[_P["backpack"]] = _u(rng, 0.05, 0.6)
    r[_P["phone"]] = _u(rng, 0.05, 0.15)
    r[_P["cup"]] = _u(rng, 0.3, 0.8)
    r[_P["box"]] = _u(rng, 0.45, 0.7)
    return r


# --------------------------------------------------------------------------- the body


def _components(
    J: np.ndarray, frames: dict[str, np.ndarray], t: dict[str, float], s: float,
    outfit: Outfit, rng: np.random.Generator,
) -> list[_Comp]:  # fmt: skip
    """All components of one person in the rest pose (body frame, metres)."""
    S = _P["skin"]
    out: list[_Comp] = []
    add = out.append
    bone = lambda name: ("bone", _B[name])  # noqa: E731
    head_f = frames["head"][0]
    g = t["girth"]
    mid_hip = (J[sk.L_HIP] + J[sk.R_HIP]) / 2
    y_hip = mid_hip[1]

    # ---- head and neck
    hc = J[sk.HEAD] + 0.012 * s * head_f[:, 2]
    hsemi = np.array([0.075, 0.105, 0.095]) * s * t["head"]
    head = _ellipsoid(hc, hsemi, 0.02, S, bone("head"), R=head_f)
    add(head)
    neck_top = J[sk.HEAD] - 0.06 * s * head_f[:, 1]
    neck_w = ("blend", _B["chest"], _B["head"], J[sk.NECK], neck_top)
    neck = _cone(J[sk.NECK] - [0, 0.03 * s, 0.01 * s], neck_top, t["neck_r"] * s,
                 0.9 * t["neck_r"] * s, 0.03, S, neck_w)  # fmt: skip
    add(neck)

    # ---- trunk
    chest_c = J[sk.NECK] + np.array([0.0, -0.115 * s, -0.005 * s])
    chest = _ellipsoid(chest_c, np.array([t["chest_hw"], 0.15, t["chest_hd"]]) * s, 0.04, S,
                       bone("chest"))  # fmt: skip
    add(chest)
    belly = t["belly"]
    abd_c = J[sk.TORSO] + np.array([0.0, -0.01 * s, (0.008 + 0.025 * belly) * s])
    abd_w = ("blend", _B["pelvis"], _B["chest"], J[sk.TORSO] - [0, 0.09 * s, 0],
             J[sk.TORSO] + [0, 0.07 * s, 0])  # fmt: skip
    abd = _ellipsoid(abd_c, np.array([t["waist_hw"], 0.15, t["waist_hd"] + 0.05 * belly]) * s,
                     0.05, S, abd_w)  # fmt: skip
    add(abd)
    pel_c = mid_hip + np.array([0.0, 0.035 * s, -0.01 * s])
    pel_w = ("blend", _B["pelvis"], _B["chest"], J[sk.TORSO] - [0, 0.06 * s, 0],
             J[sk.TORSO] + [0, 0.14 * s, 0])  # fmt: skip
    pelvis = _ellipsoid(pel_c, np.array([t["hip_hw"], 0.125, t["hip_hd"]]) * s, 0.04, S, pel_w)
    add(pelvis)
    buttocks = []
    for sg in (-1.0, 1.0):
        c = mid_hip + np.array([sg * 0.06 * s, -0.035 * s, -(t["hip_hd"] - 0.06) * s])
        buttocks.append(_ellipsoid(c, np.array([1.0, 0.95, 0.85]) * t["buttock_r"] * s, 0.04,
                                   S, bone("pelvis")))  # fmt: skip
    out += buttocks
    busts = []
    if t["bust"] > 0:
        for sg in (-1.0, 1.0):
            r = (0.038 + 0.026 * t["bust"]) * s
            c = chest_c + np.array([sg * 0.075 * s, -0.035 * s,
                                    t["chest_hd"] * s - 0.45 * r + 0.01 * s])  # fmt: skip
            busts.append(_ellipsoid(c, np.array([r, 0.9 * r, 0.85 * r]), 0.03, S, bone("chest")))
    out += busts

    # ---- arms
    arm = {}
    for side, sg, SH, EL, HA in (("r", -1.0, sk.R_SHOULDER, sk.R_ELBOW, sk.R_HAND),
                                 ("l", 1.0, sk.L_SHOULDER, sk.L_ELBOW, sk.L_HAND)):  # fmt: skip
        delt = _ellipsoid(J[SH] + np.array([sg * t["deltoid_out"] * s, -0.008 * s, 0.0]),
                          np.array([1.0, 1.05, 1.0]) * t["deltoid_r"] * s, 0.03, S,
                          ("blend", _B["chest"], _B[f"{side}_upper_arm"],
                           J[SH] - sg * 0.04 * s * _X, J[SH] + sg * 0.05 * s * _X))  # fmt: skip
        trap = _cone(J[sk.NECK] + np.array([0.0, -0.01 * s, -0.015 * s]), J[SH] - [0, 0, 0.005 * s],
                     0.05 * s * g, 0.045 * s * g, 0.04, S, bone("chest"), aspect=0.9)  # fmt: skip
        upper = _cone(J[SH], J[EL], t["arm_r"] * s, 0.8 * t["arm_r"] * s, 0.02, S,
                      bone(f"{side}_upper_arm"))  # fmt: skip
        fdir = _unit(J[HA] - J[EL])
        fore = _cone(J[EL], J[HA] - 0.01 * s * fdir, 0.8 * t["arm_r"] * s, 0.56 * t["arm_r"] * s,
                     0.02, S, bone(f"{side}_forearm"))  # fmt: skip
        # the hand: flat across the palm (palm faces the thigh in the rest pose)
        lateral = sg * _X
        hand = _cone(J[HA] - 0.02 * s * fdir, J[HA] + 0.085 * s * fdir, 0.034 * s * g,
                     0.03 * s * g, 0.012, S, bone(f"{side}_hand"), aspect=0.62,
                     x_hint=np.cross(fdir, lateral))  # fmt: skip
        arm[side] = {"delt": delt, "trap": trap, "upper": upper, "fore": fore, "hand": hand,
                     "fdir": fdir, "lateral": lateral}  # fmt: skip
        out += [delt, trap, upper, fore, hand]

    # ---- legs
    leg = {}
    for k_side, (side, sg, HP, KN, FT) in enumerate(
        (("r", -1.0, sk.R_HIP, sk.R_KNEE, sk.R_FOOT), ("l", 1.0, sk.L_HIP, sk.L_KNEE, sk.L_FOOT))
    ):
        thigh = _cone(J[HP] + np.array([sg * 0.005 * s, 0.02 * s, -0.01 * s]), J[KN],
                      t["thigh_r"] * s, 0.6 * t["thigh_r"] * s, 0.03, S,
                      bone(f"{side}_thigh"))  # fmt: skip
        knee_r = 0.6 * t["thigh_r"] * s
        shin_dir = _unit(J[FT] - J[KN])
        calf = _cone(J[KN] + 0.06 * s * shin_dir - 0.012 * s * _Z,
                     J[KN] + 0.26 * s * shin_dir - 0.008 * s * _Z, t["calf_r"] * s,
                     0.75 * t["calf_r"] * s, 0.04, S, bone(f"{side}_shin"))  # fmt: skip
        shin = _cone(J[KN], J[FT], 0.92 * knee_r, 0.038 * s * g, 0.02, S, bone(f"{side}_shin"))
        fd = frames["foot_dir"][0, k_side]
        lat = np.cross(_Y, fd)
        heel = J[FT] - 0.045 * s * fd - 0.04 * s * _Y
        toe = J[FT] + (t["foot_len"] - 0.07) * s * fd - 0.05 * s * _Y
        foot = _cone(heel, toe, 0.037 * s, 0.03 * s, 0.02, S, bone(f"{side}_foot"), aspect=0.75,
                     x_hint=lat)  # fmt: skip
        leg[side] = {"thigh": thigh, "shin": shin, "calf": calf, "foot": foot, "fd": fd,
                     "lat": lat, "sg": sg}  # fmt: skip
        out += [thigh, calf, shin, foot]

    # ---- clothing
    top = outfit.top
    top_label = {"tight": _P["top"], "loose": _P["top"], "coat": _P["coat"], "dress": _P["dress"]}[
        top
    ]
    if top in ("tight", "dress"):
        th, kg = _u(rng, 0.006, 0.012), 0.02
    elif top == "loose":
        th, kg = _u(rng, 0.02, 0.035), 0.05
    else:
        th, kg = _u(rng, 0.03, 0.05), 0.05
    hem_y = y_hip + (0.02 if top == "loose" else 0.06) * s
    trunk_cut = [(-_Y, -hem_y)]  # keep y >= hem
    for c in (chest, *busts):
        add(_offset(c, th, top_label, kg))
    add(_offset(abd, th, top_label, kg, cuts=trunk_cut))
    if top == "loose":  # the loose hem hangs straight down over the belly and hips
        semi = np.array([t["waist_hw"] + 0.03, 0.16, t["waist_hd"] + 0.05 * belly + 0.03]) * s
        add(_ellipsoid(abd_c - [0, 0.06 * s, 0], semi, kg, top_label, abd_w, cuts=trunk_cut))
    if top == "coat":  # collar
        add(_offset(neck, 0.02, top_label, 0.03, zcut=_cut_along(neck, 0.0, 0.45)))
    sleeve = {"tight": rng.choice([0.45, 1.0, 2.0], p=[0.4, 0.1, 0.5]),
              "loose": rng.choice([0.5, 2.0]), "coat": 2.0,
              "dress": rng.choice([0.0, 0.35])}[top]  # fmt: skip
    # sleeve: fraction of the upper arm covered, 2.0 = down to the wrist
    for side in ("r", "l"):
        a = arm[side]
        add(_offset(a["trap"], th, top_label, kg))
        if sleeve > 0:
            add(_offset(a["delt"], th, top_label, kg))
            frac = min(float(sleeve), 1.0)
            add(_offset(a["upper"], 0.7 * th if top != "tight" else th, top_label, kg,
                        zcut=_cut_along(a["upper"], 0.0, frac)))  # fmt: skip
            if sleeve > 1.5:
                add(_offset(a["fore"], 0.6 * th, top_label, 0.015,
                            zcut=_cut_along(a["fore"], 0.0, 0.93)))  # fmt: skip
    # lower garments
    bottom = outfit.bottom
    b_label = _P["dress"] if top == "dress" else _P["bottom"]
    if bottom in ("trousers", "shorts", "wide_trousers"):
        tb = {"trousers": _u(rng, 0.008, 0.015), "shorts": _u(rng, 0.01, 0.02),
              "wide_trousers": _u(rng, 0.02, 0.03)}[bottom]  # fmt: skip
        waist_cut = [(_Y, y_hip + 0.14 * s)]
        add(_offset(pelvis, tb, b_label, 0.03, cuts=waist_cut))
        for c in buttocks:
            add(_offset(c, tb, b_label, 0.03))
        end = _u(rng, 0.4, 0.65) if bottom == "shorts" else 1.0
        for side in ("r", "l"):
            lg = leg[side]
            add(_offset(lg["thigh"], tb, b_label, 0.02, zcut=_cut_along(lg["thigh"], 0.0, end)))
            if bottom == "shorts":
                continue
            if bottom == "wide_trousers":
                kn, ft = lg["shin"].a, lg["shin"].a + lg["shin"].R[:, 2] * lg["shin"].length
                flare = _u(rng, 0.065, 0.09) * s
                add(_cone(kn, ft + 0.05 * s * (ft - kn) / np.linalg.norm(ft - kn),
                          lg["thigh"].r1 + tb, flare, 0.02, b_label, lg["shin"].weight,
                          zcut=(-1.0, lg["shin"].length - 0.03 * s)))  # fmt: skip
            else:
                add(_offset(lg["calf"], tb, b_label, 0.02))
                add(_offset(lg["shin"], tb, b_label, 0.02,
                            zcut=(-1.0, lg["shin"].length - 0.035 * s)))  # fmt: skip
    tails = []
    if bottom == "skirt":
        tails.append((b_label, _u(rng, 0.75, 1.2), _u(rng, 0.015, 0.05), y_hip + 0.13 * s))
    if top == "coat":
        tails.append((top_label, _u(rng, 0.45, 0.7), th + 0.02, float(J[sk.TORSO][1]) - 0.04 * s))
    knee_y = float(J[sk.L_KNEE][1])
    knee_x = float(abs(J[sk.L_KNEE][0]))
    for label, frac, flare, y_top in tails:
        y_bot = y_hip + frac * (knee_y - y_hip)
        hw_top = t["waist_hw"] * s + (th + 0.005 if label != b_label else 0.015 * s)
        thigh_r_at = (t["thigh_r"] * s) * (1 - 0.4 * frac)
        lat_at = 0.095 * s + frac * (knee_x - 0.095 * s)
        hw_bot = max(lat_at + thigh_r_at + flare, t["hip_hw"] * s + flare)
        # cone from the waist (y_top) to the hem (y_bot), extended then cut flat at both ends
        a = np.array([0.0, y_top + 0.15, -0.01 * s])
        bpt = np.array([0.0, y_bot - 0.15, -0.01 * s])
        slope = (hw_bot - hw_top) / (y_top - y_bot)
        r_a, r_b = hw_top - 0.15 * slope, hw_bot + 0.15 * slope
        depth = np.clip((t["hip_hd"] * s + 0.02) / hw_top, 0.55, 0.9)
        tw = ("skirt", _B["pelvis"], np.array([0.0, y_top, 0.0]), np.array([0.0, y_bot, 0.0]))
        add(_cone(a, bpt, r_a, max(r_b, 0.01), 0.03, label, tw, aspect=depth,
                  zcut=(0.15, 0.15 + (y_top - y_bot))))  # fmt: skip
    # shoes
    ts = {"sneakers": 0.014, "boots": 0.012, "flats": 0.007}[outfit.shoes]
    for side in ("r", "l"):
        lg = leg[side]
        add(_offset(lg["foot"], ts, _P["shoes"], 0.015))
        if outfit.shoes == "sneakers":  # the sole sticks out a little all round
            add(_offset(lg["foot"], ts + 0.008, _P["shoes"], 0.01,
                        cuts=[(_Y, float(lg["foot"].a[1]) - 0.015 * s)]))  # fmt: skip
        if outfit.shoes == "boots":
            up = _u(rng, 0.12, 0.25) * s / lg["shin"].length
            add(_offset(lg["shin"], 0.012, _P["shoes"], 0.015,
                        zcut=_cut_along(lg["shin"], 1.0 - up, 1.0)))  # fmt: skip
    # hair: a cap behind the face, cut at the hairline (higher at the front)
    H = _P["hair"]
    hair_t = _u(rng, 0.01, 0.022) * s
    up_h, fw_h = head_f[:, 1], head_f[:, 2]
    n_line = _unit(-up_h + 0.55 * fw_h)  # keep n . p <= o : above a tilted hairline
    o_line = float(n_line @ (hc - 0.035 * s * up_h))
    cap = _ellipsoid(hc + s * (0.012 * up_h - 0.02 * fw_h), hsemi + hair_t, 0.012, H,
                     bone("head"), R=head_f, cuts=[(n_line, o_line)])  # fmt: skip
    add(cap)
    if outfit.hair == "long":
        lh = _u(rng, 0.06, 0.14) * s  # how far below the neck joint
        c0 = hc - 0.04 * s * fw_h
        c1 = J[sk.NECK] - [0.0, lh, 0.0] - (t["chest_hd"] * s * 0.55) * _Z
        w = ("blend", _B["head"], _B["chest"], hc, c1)
        add(_cone(c0, c1, 0.085 * s, 0.1 * s, 0.015, H, w, aspect=0.45,
                  x_hint=_X, cuts=[(-fw_h, -float(fw_h @ hc) + 0.02 * s)]))  # fmt: skip
    elif outfit.hair == "bun":
        add(_ellipsoid(hc + s * (0.06 * up_h - 0.095 * fw_h), np.full(3, 0.042 * s), 0.015, H,
                       bone("head")))  # fmt: skip
    elif outfit.hair == "ponytail":
        a = hc + s * (0.03 * up_h - 0.1 * fw_h)
        b = a + s * (-0.17 * up_h - 0.05 * fw_h)
        add(_cone(a, b, 0.032 * s, 0.02 * s, 0.015, H, bone("head")))
    # ---- things held or worn
    free = ["r", "l"]
    rng.shuffle(free)
    for item in outfit.items:
        if item == "backpack":
            c = chest_c + np.array([0.0, -0.03 * s, -(t["chest_hd"] * s + 0.085)])
            add(_box(c, np.array([0.15, 0.21, 0.075]) * s, 0.03, 0.02, _P["backpack"],
                     ("rigid", _B["chest"])))  # fmt: skip
        elif item == "shoulder_bag":
            sg = rng.choice([-1.0, 1.0])
            c = mid_hip + np.array([sg * (t["hip_hw"] * s + 0.045), -0.02 * s, 0.01])
            add(_box(c, np.array([0.04, 0.11, 0.14]) * s, 0.02, 0.02, _P["bag"],
                     ("rigid", _B["pelvis"])))  # fmt: skip
        elif item == "box":
            front = (t["waist_hd"] + 0.05 * belly + 0.13) * s + 0.01
            c = abd_c + np.array([0.0, -0.02 * s, front])
            add(_box(c, np.array([0.18, 0.13, 0.13]) * s, 0.01, 0.02, _P["box"],
                     ("rigid", _B["chest"])))  # fmt: skip
        else:  # in a hand
            side = free.pop()
            a = arm[side]
            hb = _B[f"{side}_hand"]
            hj = J[sk.R_HAND if side == "r" else sk.L_HAND]
            fd, lat = a["fdir"], a["lateral"]
            palm = np.cross(fd, np.cross(fd, lat))  # towards the body midline
            palm = _unit(palm) * (1 if palm @ lat < 0 else -1)
            if item == "phone":
                c = hj + 0.07 * s * fd + 0.035 * s * palm
                R = np.stack([np.cross(palm, fd), palm, fd], axis=-1)
                add(_box(c, np.array([0.036, 0.011, 0.072]), 0.004, 0.008, _P["phone"],
                         ("rigid", hb), R=R))  # fmt: skip
            elif item == "cup":
                ax = _unit(np.cross(palm, fd))
                c = hj + 0.06 * s * fd + 0.055 * palm
                add(_cone(c - 0.06 * ax, c + 0.06 * ax, 0.037, 0.042, 0.008, _P["cup"],
                          ("rigid", hb), zcut=(0.005, 0.115)))  # fmt: skip
            elif item == "handbag":
                top_pt = hj + 0.06 * s * fd
                c = top_pt + 0.2 * fd
                add(_cone(hj, top_pt + 0.08 * fd, 0.016, 0.016, 0.008, _P["bag"], ("rigid", hb)))
                R = _frame(fd, np.cross(_Z, fd) if abs(fd @ _Z) < 0.9 else _X)
                add(_box(c, np.array([0.14, 0.055, 0.11]), 0.02, 0.01, _P["bag"], ("rigid", hb),
                         R=R))  # fmt: skip
    return out


def _sample_field(comps: Sequence[_Comp], step: float) -> tuple[np.ndarray, np.ndarray]:
    """Sample the smooth union of the components on a grid (each only inside its box).

    Returns:
        field: (Nx, Ny, Nz) float32 signed distance, metres (clamped far away).
        origin: (3,) body-frame position of voxel (0, 0, 0).
    """
    boxes = [c.bounds() for c in comps]
    lo = np.min([b[0] for b in boxes], axis=0) - 2 * step
    hi = np.max([b[1] for b in boxes], axis=0) + 2 * step
    n = np.ceil((hi - lo) / step).astype(int) + 1
    far = np.float32(0.08)
    F = np.full(tuple(n), far, dtype=np.float32)
    axes = [lo[i] + step * np.arange(n[i]) for i in range(3)]
    for c, (blo, bhi) in zip(comps, boxes, strict=True):
        i0 = np.clip(np.floor((blo - lo) / step).astype(int), 0, n - 1)
        i1 = np.clip(np.ceil((bhi - lo) / step).astype(int) + 1, 1, n)
        xs, ys, zs = (axes[i][i0[i] : i1[i]] for i in range(3))
        P = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3)
        d = c.sdf(P).astype(np.float32).reshape(len(xs), len(ys), len(zs))
        sub = F[i0[0] : i1[0], i0[1] : i1[1], i0[2] : i1[2]]
        k = np.float32(max(c.k, 1e-4))
        h = np.maximum(k - np.abs(sub - d), 0.0) / k
        sub[...] = np.minimum(sub, d) - h * h * k * np.float32(0.25)
    np.minimum(F, far, out=F)
    return F, lo


def _mesh(comps: Sequence[_Comp], target: int) -> tuple[np.ndarray, np.ndarray]:
    """Watertight decimated rest mesh of the components: (V, 3) float64, (T, 3) int32."""
    F, origin = _sample_field(comps, GRID_STEP)
    verts, faces, _, _ = marching_cubes(F, level=0.0, spacing=(GRID_STEP,) * 3)
    verts = verts + origin
    # skimage's default ("descent") winding makes the faces of this field (negative
    # inside) counter-clockwise seen from outside: normals point outward
    faces = _drop_specks(faces.astype(np.int32), verts.shape[0])
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(verts.astype(np.float64)),
        o3d.utility.Vector3iVector(faces),
    )
    mesh.remove_unreferenced_vertices()
    mesh = mesh.filter_smooth_taubin(number_of_iterations=6)
    for tgt in (target, int(target * 0.85), int(target * 1.15), int(target * 0.7)):
        m = mesh.simplify_quadric_decimation(target_number_of_triangles=tgt)
        m.remove_degenerate_triangles()
        m.remove_duplicated_triangles()
        m.remove_unreferenced_vertices()
        if m.is_edge_manifold(allow_boundary_edges=False) and m.is_vertex_manifold():
            return np.asarray(m.vertices), np.asarray(m.triangles, dtype=np.int32)
    # the dense marching-cubes mesh is closed: fall back to it
    return np.asarray(mesh.vertices), np.asarray(mesh.triangles, dtype=np.int32)


def _drop_specks(faces: np.ndarray, n_verts: int, min_triangles: int = 40) -> np.ndarray:
    """Faces of the connected components with at least ``min_triangles`` triangles."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]]])
    g = coo_matrix((np.ones(len(e), dtype=np.int8), (e[:, 0], e[:, 1])), shape=(n_verts,) * 2)
    _, comp = connected_components(g, directed=False)
    tri_comp = comp[faces[:, 0]]
    size = np.bincount(tri_comp)
    return faces[size[tri_comp] >= min_triangles]


def _skin(comps: Sequence[_Comp], verts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Skinning weights and part labels of the vertices (module doc).

    Returns:
        bone_index (V, 4) int16, bone_weight (V, 4) float32, label (V,) uint8.
    """
    V = verts.shape[0]
    D = np.stack([c.sdf(verts) for c in comps], axis=1)  # (V, N)
    nearest = D.argmin(axis=1)
    labels = np.asarray([c.label for c in comps], dtype=np.uint8)[nearest]
    score = np.exp(-np.maximum(D - D.min(axis=1, keepdims=True), 0.0) / SKIN_TAU)
    W = np.zeros((V, NUM_BONES))
    for i, c in enumerate(comps):
        w = score[:, i]
        kind = c.weight[0]
        if kind in ("bone", "rigid"):
            W[:, c.weight[1]] += w
        elif kind == "blend":
            _, b0, b1, p0, p1 = c.weight
            ax = p1 - p0
            f = np.clip((verts - p0) @ ax / (ax @ ax), 0.0, 1.0)
            f = f * f * (3 - 2 * f)
            W[:, b0] += w * (1 - f)
            W[:, b1] += w * f
        elif kind == "skirt":
            _, b0, p0, p1 = c.weight
            ax = p1 - p0
            f = np.clip((verts - p0) @ ax / (ax @ ax), 0.0, 1.0)
            left = 1.0 / (1.0 + np.exp(-verts[:, 0] / 0.03))
            W[:, b0] += w * (1 - f)
            W[:, _B["l_thigh"]] += w * f * left
            W[:, _B["r_thigh"]] += w * f * (1 - left)
    # rigid things move with their bone only
    rigid = np.asarray([c.weight[0] == "rigid" for c in comps])[nearest]
    if rigid.any():
        rb = np.asarray([c.weight[1] if c.weight[0] == "rigid" else 0 for c in comps])[nearest]
        W[rigid] = 0.0
        W[rigid, rb[rigid]] = 1.0
    order = np.argsort(-W, axis=1)[:, :4]
    w4 = np.take_along_axis(W, order, axis=1)
    w4 = np.where(w4 >= 0.01 * w4[:, :1], w4, 0.0)
    w4 = w4 / w4.sum(axis=1, keepdims=True)
    return order.astype(np.int16), w4.astype(np.float32), labels


def _fibonacci_band(n: int, max_elev_deg: float) -> np.ndarray:
    """(n, 3) unit directions spread evenly over the band ``|elevation| <= max_elev_deg``."""
    zmax = np.sin(np.deg2rad(max_elev_deg))
    i = np.arange(n) + 0.5
    y = zmax * (2 * i / n - 1)
    phi = i * np.pi * (3 - np.sqrt(5))
    r = np.sqrt(1 - y * y)
    return np.stack([r * np.cos(phi), y, r * np.sin(phi)], axis=-1)


def _radii(verts: np.ndarray, tris: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """(15,) body radius per joint: a percentile of the ray exit distances (module doc)."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3c.Tensor.from_numpy(np.ascontiguousarray(verts, dtype=np.float32)),
        o3c.Tensor.from_numpy(np.ascontiguousarray(tris, dtype=np.uint32)),
    )
    dirs = _fibonacci_band(RADIUS_DIRECTIONS, RADIUS_ELEVATION_DEG)
    J = joints.shape[0]
    rays = np.concatenate(
        [np.repeat(joints, len(dirs), axis=0), np.tile(dirs, (J, 1))], axis=1
    ).astype(np.float32)
    t = scene.cast_rays(o3c.Tensor.from_numpy(rays))["t_hit"].numpy().reshape(J, len(dirs))
    t = np.where(np.isfinite(t), t, np.nan)
    return np.nanpercentile(t, RADIUS_PERCENTILE, axis=1).astype(np.float64)


def sample_identity(
    rng: np.random.Generator,
    outfit: Outfit | None = None,
    means: dict[str, float] | None = None,
) -> Identity:
    """Draw one person: anthropometry, outfit, rest mesh, skinning, materials, radii.

    Args:
        rng: the random generator (about 60 draws are taken from it).
        outfit: wear this instead of a drawn outfit (the draws are still taken,
            so the rest of the person is the same as with the drawn one).
        means: mean kinematic limb lengths the body is drawn around (see
            :func:`rposelib.synth.body.sample_bodies`); None = ITOP's.

    Returns:
        The :class:`Identity` (about 2,500 vertices and 5,000 triangles).
    """
    shape = sample_bodies(rng, 1, means)
    traits = _traits(rng, shape)
    drawn = sample_outfit(rng, traits["female"] > 0.5)
    if outfit is None:
        outfit = drawn
    elif not isinstance(outfit, Outfit):
        raise ValueRangeError(f"outfit must be an Outfit or None, got {type(outfit).__name__}")
    refl = _reflectances(rng, outfit)
    joints, frames = forward_kinematics(rest_pose_params(), shape)
    J = joints[0]
    s = float(shape.scale[0])
    comps = _components(J, frames, traits, s, outfit, rng)
    verts, tris = _mesh(comps, TARGET_TRIANGLES)
    bone_index, bone_weight, part = _skin(comps, verts)
    radii = _radii(verts, tris, J)
    traits.update(_widths(verts, tris, bone_index, J))
    return Identity(
        shape=shape,
        outfit=outfit,
        rest_joints=J.copy(),
        vertices=verts.astype(np.float32),
        triangles=tris.astype(np.int32),
        bone_index=bone_index,
        bone_weight=bone_weight,
        reflectance=refl[part].astype(np.float32),
        part=part,
        radii=radii,
        rest_frames={k: v.copy() for k, v in frames.items()},
        traits=traits,
    )


def frontal_width(
    vertices: np.ndarray, triangles: np.ndarray, height: float, step: float = 0.002
) -> float:
    """Width of a mesh's frontal silhouette at one height, metres.

    Rays parallel to ``-z`` (looking at the person's front) are cast along ``x``
    at ``y = height``; the width is the extent of the run of hits around the
    run nearest ``x = 0`` (gaps up to 1 cm bridged).

    Args:
        vertices: (V, 3) metres, body frame.
        triangles: (T, 3) vertex indices.
        height: ``y`` of the cut, metres.
        step: ray spacing, metres.
    """
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3c.Tensor.from_numpy(np.ascontiguousarray(vertices, dtype=np.float32)),
        o3c.Tensor.from_numpy(np.ascontiguousarray(triangles, dtype=np.uint32)),
    )
    xs = np.arange(-1.2, 1.2, step)
    rays = np.zeros((xs.size, 6), dtype=np.float32)
    rays[:, 0], rays[:, 1], rays[:, 2], rays[:, 5] = xs, height, 3.0, -1.0
    hit = np.isfinite(scene.cast_rays(o3c.Tensor.from_numpy(rays))["t_hit"].numpy())
    if not hit.any():
        return 0.0
    xh = xs[hit]
    c = int(np.argmin(np.abs(xh)))
    gap = np.diff(xh) > 0.01 + step
    lo = c
    while lo > 0 and not gap[lo - 1]:
        lo -= 1
    hi = c
    while hi < xh.size - 1 and not gap[hi]:
        hi += 1
    return float(xh[hi] - xh[lo] + step)


def width_heights(joints: np.ndarray) -> tuple[float, float]:
    """Heights (``y``, metres, body frame) where chest and hip widths are measured:
    the chest 40% of the way from the neck to the torso joint (armpit level), the
    hips at the hip joints (the greater trochanters)."""
    j = np.asarray(joints, dtype=np.float64)
    chest = j[sk.NECK, 1] + 0.4 * (j[sk.TORSO, 1] - j[sk.NECK, 1])
    hips = 0.5 * (j[sk.L_HIP, 1] + j[sk.R_HIP, 1])
    return float(chest), float(hips)


def _widths(verts: np.ndarray, tris: np.ndarray, bone_index: np.ndarray,
            J: np.ndarray) -> dict[str, float]:  # fmt: skip
    """Trunk breadth (arms left out) of the rest mesh at the chest and the hips, metres."""
    limbs = {_B[f"{s}_{p}"] for s in "rl" for p in ("upper_arm", "forearm", "hand")}
    trunk = ~np.isin(bone_index[:, 0], list(limbs))
    keep = trunk[tris].all(axis=1)
    yc, yh = width_heights(J)
    return {
        "chest_width_m": frontal_width(verts, tris[keep], yc),
        "hip_width_m": frontal_width(verts, tris[keep], yh),
    }


@functools.lru_cache(maxsize=1024)
def identity(seed: int, index: int, joints: str = "itop") -> Identity:
    """Identity ``index`` of the stream ``seed`` (cached; treat it as read-only).

    Deterministic: drawn from ``numpy.random.default_rng([seed, 7919, index])``.

    Args:
        seed, index: non-negative integers.
        joints: the joint definition (:mod:`rposelib.synth.labels`) whose
            anatomy the body follows: ``"itop"`` (ITOP's mean limbs) or
            ``"panoptic"`` (the kinematic limbs whose Panoptic-style labels
            have real Panoptic's mean lengths).
    """
    for name, value in (("seed", seed), ("index", index)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueRangeError(f"{name} must be a non-negative integer, got {value!r}")
    jdef = get_joint_definition(joints)
    means = None if jdef.name == "itop" else jdef.kinematic_lengths
    person = sample_identity(np.random.default_rng([int(seed), 7919, int(index)]), means=means)
    for arr in (person.rest_joints, person.vertices, person.triangles, person.bone_index,
                person.bone_weight, person.reflectance, person.part, person.radii):  # fmt: skip
        arr.setflags(write=False)  # shared by every caller of the cache
    return person


def stack_shapes(identities: Sequence[Identity]) -> BodyShape:
    """The P people's anthropometry as one BodyShape (for forward kinematics)."""
    if len(identities) == 0:
        raise ValueRangeError("stack_shapes needs at least one identity, got none")
    sh = [i.shape for i in identities]
    return BodyShape(
        stature=np.concatenate([s.stature for s in sh]),
        build=np.concatenate([s.build for s in sh]),
        lengths=np.concatenate([s.lengths for s in sh]),
        scale=np.concatenate([s.scale for s in sh]),
    )


# --------------------------------------------------------------------------- posing


def _swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 3, 3) smallest rotations taking unit vectors ``a`` onto ``b`` (..., 3).

    ``R = c I + [v]x + v v^T / (1 + c)`` with ``v = a x b``, ``c = a . b``
    (Rodrigues' formula; ``1 + c`` is floored where ``b`` is nearly ``-a``).
    """
    v = _cross(a, b)
    c = np.sum(a * b, axis=-1)
    f = 1.0 / np.maximum(1.0 + c, 1e-6)
    R = v[..., :, None] * v[..., None, :] * f[..., None, None]
    R[..., 0, 0] += c
    R[..., 1, 1] += c
    R[..., 2, 2] += c
    R[..., 0, 1] -= v[..., 2]
    R[..., 0, 2] += v[..., 1]
    R[..., 1, 0] += v[..., 2]
    R[..., 1, 2] -= v[..., 0]
    R[..., 2, 0] -= v[..., 1]
    R[..., 2, 1] += v[..., 0]
    return R


def _foot_frame(foot_dir: np.ndarray, shin_dir: np.ndarray) -> np.ndarray:
    """(..., 3, 3) foot frames: z = foot direction, y towards the knee (made orthogonal)."""
    z = _unit(foot_dir)
    y = _unit(-shin_dir + np.sum(shin_dir * z, axis=-1, keepdims=True) * z)
    return np.stack([_cross(y, z), y, z], axis=-1)


_SIDES = np.array(
    [
        [sk.R_SHOULDER, sk.R_ELBOW, sk.R_HAND, sk.R_HIP, sk.R_KNEE, sk.R_FOOT],
        [sk.L_SHOULDER, sk.L_ELBOW, sk.L_HAND, sk.L_HIP, sk.L_KNEE, sk.L_FOOT],
    ]
)  # (side, [shoulder, elbow, hand, hip, knee, foot])
#: Per side (right, left): bones upper arm, forearm, hand, thigh, shin, foot.
_SIDE_BONES = np.array(
    [[_B[f"{s}_{p}"] for p in ("upper_arm", "forearm", "hand", "thigh", "shin", "foot")]
     for s in "rl"]
)  # fmt: skip


def _mv(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R @ v`` over leading axes: R (..., 3, 3), v (..., 3)."""
    return np.sum(R * v[..., None, :], axis=-1)


def bone_transforms(
    rest_joints: np.ndarray,
    rest_frames: dict[str, np.ndarray],
    joints: np.ndarray,
    frames: dict[str, np.ndarray],
) -> np.ndarray:
    """Per-bone rigid transforms from the rest pose to the posed one (module doc).

    Args:
        rest_joints: (P, 15, 3) rest joints, metres, body frame.
        rest_frames: the rest ``pelvis``, ``chest``, ``head`` (P, 3, 3) and ``foot_dir`` (P, 2, 3).
        joints: (P, 15, 3) posed joints.
        frames: the posed frames, same layout.

    Returns:
        (P, 15, 3, 4) float64 ``[R | t]`` per bone (order :data:`BONES`): a rest point
        ``x`` goes to ``R x + t``.
    """
    P = joints.shape[0]
    J0, J1 = rest_joints, joints
    R = np.empty((P, NUM_BONES, 3, 3))
    O0 = np.empty((P, NUM_BONES, 3))  # rest pivot of each bone
    O1 = np.empty((P, NUM_BONES, 3))  # posed pivot
    for name, frame, pivot0, pivot1 in (
        ("pelvis", "pelvis", (J0[:, sk.L_HIP] + J0[:, sk.R_HIP]) / 2,
         (J1[:, sk.L_HIP] + J1[:, sk.R_HIP]) / 2),
        ("chest", "chest", J0[:, sk.TORSO], J1[:, sk.TORSO]),
        ("head", "head", J0[:, sk.NECK], J1[:, sk.NECK]),
    ):  # fmt: skip
        b = _B[name]
        R[:, b] = frames[frame] @ np.swapaxes(rest_frames[frame], -1, -2)
        O0[:, b], O1[:, b] = pivot0, pivot1
    S0, S1 = J0[:, _SIDES], J1[:, _SIDES]  # (P, 2, 6, 3)

    def seg(i: int, j: int) -> tuple[np.ndarray, np.ndarray]:
        return _unit(S0[:, :, j] - S0[:, :, i]), _unit(S1[:, :, j] - S1[:, :, i])

    R_ch = np.broadcast_to(R[:, _B["chest"], None], (P, 2, 3, 3))
    d0, d1 = seg(0, 1)
    R_ua = _swing(_mv(R_ch, d0), d1) @ R_ch
    d0, d1 = seg(1, 2)
    R_fa = _swing(_mv(R_ua, d0), d1) @ R_ua
    d0, d1 = seg(3, 4)
    R_th = _swing(d0, d1)
    d0, d1 = seg(4, 5)
    R_sh = _swing(_mv(R_th, d0), d1) @ R_th
    F0 = _foot_frame(rest_frames["foot_dir"], d0)
    F1 = _foot_frame(frames["foot_dir"], d1)
    R_ft = F1 @ np.swapaxes(F0, -1, -2)
    side_R = np.stack([R_ua, R_fa, R_fa, R_th, R_sh, R_ft], axis=2)  # (P, 2, 6, 3, 3)
    pivots = [0, 1, 1, 3, 4, 5]  # the hand turns with the forearm about the elbow
    R[:, _SIDE_BONES] = side_R
    O0[:, _SIDE_BONES] = S0[:, :, pivots]
    O1[:, _SIDE_BONES] = S1[:, :, pivots]
    t = O1 - _mv(R, O0)
    return np.concatenate([R, t[..., None]], axis=-1)


def pose_vertices(
    identities: Sequence[Identity], joints: np.ndarray, frames: dict[str, np.ndarray]
) -> list[np.ndarray]:
    """Pose P people's meshes by linear blend skinning.

    Args:
        identities: the P people.
        joints: (P, 15, 3) posed joints from
            :func:`~rposelib.synth.poses.forward_kinematics` called with
            :func:`stack_shapes` of the identities, metres, body frame.
        frames: its ``pelvis``, ``chest``, ``head`` (P, 3, 3) and ``foot_dir`` (P, 2, 3).

    Returns:
        P arrays (V_p, 3) float32, posed vertices, metres, body frame (the
        triangles are ``identities[p].triangles``).
    """
    P = len(identities)
    joints = np.asarray(joints, dtype=np.float64)
    if joints.shape != (P, sk.NUM_JOINTS, 3):
        raise ShapeError(f"joints must have shape ({P}, {sk.NUM_JOINTS}, 3), got {joints.shape}")
    want = {"pelvis": (P, 3, 3), "chest": (P, 3, 3), "head": (P, 3, 3), "foot_dir": (P, 2, 3)}
    for key, shp in want.items():
        if key not in frames or np.shape(frames[key]) != shp:
            got = np.shape(frames[key]) if key in frames else "missing"
            raise ShapeError(f"frames[{key!r}] must have shape {shp}, got {got}")
    if P == 0:
        return []
    rest_j = np.stack([i.rest_joints for i in identities])
    rest_f = {k: np.concatenate([i.rest_frames[k] for i in identities]) for k in want}
    T = bone_transforms(rest_j, rest_f, joints, frames).astype(np.float32)  # (P, B, 3, 4)
    counts = [i.vertices.shape[0] for i in identities]
    V = np.concatenate([i.vertices for i in identities])
    owner = np.repeat(np.arange(P), counts)
    idx = np.concatenate([i.bone_index for i in identities]).astype(np.int64)
    w = np.concatenate([i.bone_weight for i in identities])
    gi = owner[:, None] * NUM_BONES + idx  # (ΣV, 4)
    Tf = T.reshape(-1, 12)
    M = w[:, 0, None] * Tf[gi[:, 0]]  # (ΣV, 12) blended [R | t], row-major
    for k in range(1, gi.shape[1]):
        M += w[:, k, None] * Tf[gi[:, k]]
    x, y, z = V[:, 0, None], V[:, 1, None], V[:, 2, None]
    out = M[:, 0:12:4] * x + M[:, 1:12:4] * y + M[:, 2:12:4] * z + M[:, 3:12:4]
    return np.split(out.astype(np.float32, copy=False), np.cumsum(counts)[:-1])
