"""Furnished rooms for the realistic presets (``itop_v2``, ``panoptic_v2``).

Everything that surrounds the people of one frame of the realistic world:
where the camera stands and how it is tilted, the room's planes (floor, walls,
ceiling) or the Panoptic dome, furniture and clutter built from oriented boxes
(tables, chairs, sofas, shelves, cardboard boxes, monitors, doors), where the
people stand and which way they face, whether the frame's background was
removed (as in UTD-MHAD, whose Kinect SDK kept only the tracked person) and
how the person is framed (ITOP's front view often cuts the feet or the lower
legs at the image's bottom edge).

Ranges (metres, degrees) and where they come from:

* **ITOP-like rooms** (the real ITOP frames in ``../shared/real`` and the ITOP
  paper's description of its recording: an Asus Xtion on a tripod in offices
  and living rooms): the camera 0.7-2.1 m high and aimed at the person's body
  with +-5 degrees of error; the person 2.4-3.4 m away (2.0-2.8 m in the
  cropped framings, where the camera is tilted so that the image's bottom edge
  meets the person 0.15-0.5 m above the floor); furniture 1-4 m from the
  camera, beside the person and, in a third of the frames, between the camera
  and the person (a desk or a chair hiding the legs); the back wall 3.2-4.05 m
  from the camera, at least 0.4 m behind the person and never beyond 4.1 m,
  within the Xtion's 4.24 m range (the real ITOP frames' 95th depth percentile
  is 4.1 m; a wall at the range's end dissolves into dropouts all around the
  person, which the real frames do not show).
* **Panoptic-like dome** (the CMU Panoptic Studio: a geodesic dome of 5.49 m
  diameter whose panels hold cameras and speakers): a sphere of radius
  2.75-2.95 m whose centre is 1.3-1.6 m above the floor, the Kinect v2 on its
  wall 0.9-1.5 m high, nearly level (aimed 0.8-1.2 m high across the dome,
  +-2 degrees): the floor planes of the two real Panoptic frames put their
  Kinect at 1.05 m with 2-3 degrees of downward tilt, and a third of their
  pixels lie beyond 4.5 m. In half of the frames a few props (chairs, tables,
  boxes) that the Panoptic sequences bring in.
* **Reflectance** (near-infrared albedo, for the time-of-flight dropouts and the
  structured-light pattern's contrast): painted walls and the dome's panels 0.5-0.85, floors
  0.2-0.6, wood 0.2-0.6, fabric 0.1-0.5, black monitors and metal 0.03-0.12.

Frames: the room frame of :mod:`rposelib.synth.scene` (``X`` right, ``Y`` up,
``Z`` toward the camera, floor at ``Y = 0``). A furniture piece is a set of
boxes, each given by its low and high corners in the piece's own frame and the
piece's yaw about the vertical through its centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rposelib.synth.scene import (
    ScenePreset,
    _actions,
    _plane_to_camera,
    _sphere_to_camera,
    camera_pose,
    dome_people,
)

__all__ = [
    "FURNITURE",
    "Room",
    "furniture_boxes",
    "sample_room",
]

#: The furniture kinds :func:`furniture_boxes` builds.
FURNITURE: tuple[str, ...] = (
    "table",
    "chair",
    "sofa",
    "shelf",
    "boxes",
    "monitor_desk",
    "cupboard",
    "door",
)


@dataclass
class Room:
    """Everything random about one realistic frame except the people's poses.

    Attributes:
        rotation: (3, 3) room -> camera rotation; cam_pos (3,) camera position, metres.
        planes: (K, 4) camera-frame planes ``n . p = d``; plane_reflectance (K,).
        spheres: (S, 4) camera-frame spheres enclosing the camera; sphere_reflectance (S,).
        boxes: (B, 2, 3) box corners in each box's own frame (centred on ``box_centre``).
        box_centre: (B, 3) room-frame centres; box_yaw: (B,) degrees about ``Y``;
        box_reflectance: (B,).
        furniture: names of the pieces placed (one per piece).
        positions: (P, 3) floor points under the people's pelvis, room frame.
        yaw_deg: (P,) yaw of each person (0 = facing the camera).
        actions: P action names.
        identities: (P,) identity index of each person in the body pool.
        tilt_deg: downward tilt of the camera.
        background_removed: only people keep readings (UTD-MHAD style).
        framing: ``"full"`` or ``"cropped"`` (feet or lower legs leave the image).
        device: the sensor's name in :data:`rposelib.synth.devices.DEVICES`.
    """

    rotation: np.ndarray
    cam_pos: np.ndarray
    planes: np.ndarray
    plane_reflectance: np.ndarray
    spheres: np.ndarray
    sphere_reflectance: np.ndarray
    boxes: np.ndarray
    box_centre: np.ndarray
    box_yaw: np.ndarray
    box_reflectance: np.ndarray
    furniture: list[str]
    positions: np.ndarray
    yaw_deg: np.ndarray
    actions: list[str]
    identities: np.ndarray
    tilt_deg: float
    background_removed: bool
    framing: str
    device: str
    extra: dict = field(default_factory=dict)

    @property
    def num_people(self) -> int:
        return len(self.actions)


class _Pieces:
    """Collects the boxes of furniture pieces (each piece: one yaw, one centre)."""

    def __init__(self) -> None:
        self.boxes: list[np.ndarray] = []
        self.centre: list[np.ndarray] = []
        self.yaw: list[float] = []
        self.refl: list[float] = []
        self.names: list[str] = []

    def add(
        self,
        name: str,
        parts: list[tuple[tuple[float, float, float], tuple[float, float, float]]],
        centre: np.ndarray,
        yaw: float,
        reflectance: float | list[float],
    ) -> None:
        """Add a piece: ``parts`` are (low, high) corners relative to ``centre`` (room axes)."""
        refl = np.broadcast_to(np.asarray(reflectance, dtype=np.float64), (len(parts),))
        for (lo, hi), r in zip(parts, refl, strict=True):
            self.boxes.append(np.asarray([lo, hi], dtype=np.float64))
            self.centre.append(np.asarray(centre, dtype=np.float64))
            self.yaw.append(float(yaw))
            self.refl.append(float(r))
        self.names.append(name)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n = len(self.boxes)
        return (
            np.asarray(self.boxes).reshape(n, 2, 3),
            np.asarray(self.centre).reshape(n, 3),
            np.asarray(self.yaw).reshape(n),
            np.asarray(self.refl).reshape(n),
        )


def _legs(w: float, d: float, h: float, t: float) -> list:
    """Four square legs of side ``t`` under a ``w`` x ``d`` top at height ``h``."""
    out = []
    for sx in (-1, 1):
        for sz in (-1, 1):
            x, z = sx * (w / 2 - t / 2), sz * (d / 2 - t / 2)
            out.append(((x - t / 2, 0.0, z - t / 2), (x + t / 2, h, z + t / 2)))
    return out


def furniture_boxes(kind: str, rng: np.random.Generator) -> tuple[list, float, list[float]]:
    """The boxes of one piece of furniture, in its own frame (floor at y = 0, centred).

    Args:
        kind: one of :data:`FURNITURE`.
        rng: the random generator.

    Returns:
        parts: list of ``((x0, y0, z0), (x1, y1, z1))`` corners, metres.
        footprint: radius of the piece's footprint on the floor, metres.
        reflectance: one near-infrared albedo per part.
    """
    u = rng.uniform
    wood = u(0.2, 0.6)
    if kind == "table":
        w, d, h, t = u(0.8, 1.6), u(0.6, 0.9), u(0.70, 0.77), u(0.04, 0.07)
        parts = [((-w / 2, h - 0.03, -d / 2), (w / 2, h, d / 2))] + _legs(w, d, h - 0.03, t)
        refl = [wood] * 5
    elif kind == "chair":
        w, h, t = u(0.40, 0.50), u(0.42, 0.48), u(0.03, 0.05)
        back = u(0.35, 0.5)
        parts = [((-w / 2, h - 0.05, -w / 2), (w / 2, h, w / 2))] + _legs(w, w, h - 0.05, t)
        parts.append(((-w / 2, h, w / 2 - 0.05), (w / 2, h + back, w / 2)))
        refl = [u(0.08, 0.5)] * 6
        d = w
    elif kind == "sofa":
        w, d = u(1.5, 2.2), u(0.8, 0.95)
        seat, top, arm = u(0.40, 0.46), u(0.75, 0.9), u(0.12, 0.2)
        parts = [
            ((-w / 2, 0.0, -d / 2), (w / 2, seat, d / 2)),
            ((-w / 2, 0.0, d / 2 - 0.2), (w / 2, top, d / 2)),
            ((-w / 2, 0.0, -d / 2), (-w / 2 + arm, seat + 0.2, d / 2)),
            ((w / 2 - arm, 0.0, -d / 2), (w / 2, seat + 0.2, d / 2)),
        ]
        refl = [u(0.1, 0.5)] * 4
    elif kind == "shelf":
        w, d, h = u(0.6, 1.2), u(0.3, 0.45), u(1.0, 2.0)
        t = 0.02
        parts = [
            ((-w / 2, 0.0, -d / 2), (-w / 2 + t, h, d / 2)),
            ((w / 2 - t, 0.0, -d / 2), (w / 2, h, d / 2)),
            ((-w / 2, 0.0, d / 2 - t), (w / 2, h, d / 2)),
        ]
        n = int(rng.integers(3, 6))
        for y in np.linspace(0.02, h - t, n):
            parts.append(((-w / 2, y, -d / 2), (w / 2, y + t, d / 2)))
            # books or boxes on the board, set back by a random depth
            if y < h - 0.2 and rng.random() < 0.7:
                bw, bh = u(0.2, w - 0.1), u(0.12, 0.28)
                x0 = u(-w / 2 + t, w / 2 - t - bw)
                parts.append(((x0, y + t, u(-d / 2, 0.0)), (x0 + bw, y + t + bh, d / 2 - t)))
        refl = [wood] * len(parts)
    elif kind == "boxes":
        parts, y = [], 0.0
        w0 = u(0.3, 0.7)
        for _ in range(int(rng.integers(1, 4))):
            w, h, d = w0 * u(0.7, 1.0), u(0.2, 0.5), w0 * u(0.7, 1.0)
            dx = u(-0.05, 0.05)
            parts.append(((dx - w / 2, y, -d / 2), (dx + w / 2, y + h, d / 2)))
            y += h
        refl = [u(0.3, 0.6)] * len(parts)
        w = d = w0
    elif kind == "monitor_desk":
        w, d, h = u(1.0, 1.6), u(0.6, 0.8), u(0.70, 0.76)
        parts = [((-w / 2, h - 0.03, -d / 2), (w / 2, h, d / 2))] + _legs(w, d, h - 0.03, 0.05)
        refl = [wood] * 5
        sw, sh = u(0.45, 0.65), u(0.30, 0.42)
        x = u(-w / 2 + sw / 2, w / 2 - sw / 2)
        parts.append(((x - 0.03, h, 0.05), (x + 0.03, h + 0.12, 0.1)))
        parts.append(((x - sw / 2, h + 0.1, 0.05), (x + sw / 2, h + 0.1 + sh, 0.08)))
        refl += [u(0.03, 0.12)] * 2  # black plastic and glass: little NIR comes back
    elif kind == "cupboard":
        w, d, h = u(0.5, 1.2), u(0.4, 0.7), u(0.8, 2.0)
        parts = [((-w / 2, 0.0, -d / 2), (w / 2, h, d / 2))]
        refl = [u(0.2, 0.8)]
    elif kind == "door":
        w, h = u(0.8, 0.95), u(2.0, 2.1)
        opened = u(0.0, 80.0) if rng.random() < 0.4 else 0.0
        parts = [((-w / 2, 0.0, -0.02), (w / 2, h, 0.02))]
        refl = [u(0.2, 0.8)]
        d = 0.04 + w * np.sin(np.deg2rad(opened))
    else:  # pragma: no cover - callers pick from FURNITURE
        raise ValueError(f"unknown furniture {kind!r}")
    footprint = float(np.hypot(w, d) / 2)
    return parts, footprint, list(refl)


def _aim_tilt(h: float, dist: float, aim: float, rng: np.random.Generator) -> float:
    """Downward tilt (degrees) of a camera at height ``h`` aimed at height ``aim`` ``dist`` away."""
    return float(np.rad2deg(np.arctan2(h - aim, dist)) + rng.normal(0.0, 2.5))


def _sample_itop(preset: ScenePreset, rng: np.random.Generator) -> Room:
    u = rng.uniform
    cropped = rng.random() < preset.crop_feet
    device = _device(preset, rng)
    removed = rng.random() < dict(preset.background_removed).get(device, 0.0)
    if cropped:
        # the image's bottom edge meets the person 0.15-0.5 m above the floor:
        # the feet or the shins leave the image
        dist = u(2.0, 2.8)
        h = u(0.9, 1.6)
        cut = u(0.15, 0.5)
        half_fov = np.arctan2(preset.camera.height - preset.camera.cy, preset.camera.fy)
        tilt = float(np.rad2deg(np.arctan2(h - cut, dist) - half_fov))
    else:
        dist = u(preset.distance[0], preset.distance[1])
        h = u(0.7, 2.1)
        tilt = _aim_tilt(h, dist, u(0.75, 1.05), rng)
    R, C = camera_pose(h, tilt)
    x = u(-0.3, 0.3) * dist / 3.0
    # the back wall: real ITOP rooms end within the Xtion's 4.24 m range (their
    # 95th depth percentile is about 4.1 m), at least 0.4 m behind the person and
    # no farther than 4.1 m, so that it does not dissolve into range-end dropouts
    back = min(max(dist + u(0.4, 0.7), u(3.2, 4.05)), 4.1)
    left, right = -u(1.5, 3.5), u(1.5, 3.5)
    ceiling = u(2.5, 3.2)
    planes = [
        _plane_to_camera([0, 1, 0], 0.0, R, C),
        _plane_to_camera([0, 1, 0], ceiling, R, C),
        _plane_to_camera([0, 0, 1], -back, R, C),
        _plane_to_camera([1, 0, 0], left, R, C),
        _plane_to_camera([1, 0, 0], right, R, C),
    ]
    wall = u(0.5, 0.85)
    plane_refl = [u(0.2, 0.6), u(0.6, 0.9), wall, wall * u(0.9, 1.1), wall * u(0.9, 1.1)]
    pieces = _Pieces()
    person = np.array([x, 0.0, -dist])
    taken: list[tuple[np.ndarray, float]] = [(person, 0.45)]
    actions = _actions(rng, preset, 1)
    # furniture beside and behind the person
    for _ in range(int(rng.integers(1, 6))):
        kind = str(rng.choice(FURNITURE))
        parts, foot, refl = furniture_boxes(kind, rng)
        for _try in range(20):
            if kind in ("door", "cupboard", "shelf") and rng.random() < 0.7:
                # against a wall, facing into the room
                side = rng.integers(0, 3)
                if side == 0:
                    c = np.array([u(left + foot, right - foot), 0.0, -back + 0.25])
                    yaw = 0.0
                else:
                    wx = left if side == 1 else right
                    c = np.array([wx - np.sign(wx) * 0.25, 0.0, -u(1.0, back - 0.3)])
                    yaw = 90.0 if side == 1 else -90.0
            else:
                c = np.array([u(left + foot, right - foot), 0.0, -u(1.0, min(back, 4.0) - foot)])
                yaw = u(-180.0, 180.0)
            if _clear(c, foot, taken) and not _in_corridor(c, foot, person, C):
                pieces.add(kind, parts, c, yaw, refl)
                taken.append((c, foot))
                break
    # an occluder between the camera and the person in a third of the frames
    if not removed and rng.random() < 0.33 and dist > 1.8:
        kind = str(rng.choice(["table", "chair", "boxes", "monitor_desk", "sofa"]))
        parts, foot, refl = furniture_boxes(kind, rng)
        gap = u(0.35, 0.9) + foot
        if dist - gap > 0.9:
            c = person + np.array([u(-0.3, 0.3), 0.0, gap])
            pieces.add(kind, parts, c, u(-30.0, 30.0), refl)
    boxes, centre, yaw_b, refl_b = pieces.arrays()
    return Room(
        rotation=R,
        cam_pos=C,
        planes=np.asarray(planes),
        plane_reflectance=np.asarray(plane_refl),
        spheres=np.zeros((0, 4)),
        sphere_reflectance=np.zeros(0),
        boxes=boxes,
        box_centre=centre,
        box_yaw=yaw_b,
        box_reflectance=refl_b,
        furniture=pieces.names,
        positions=person[None],
        yaw_deg=np.array([u(-70.0, 70.0)]),
        actions=actions,
        identities=rng.integers(0, preset.identity_pool, size=1),
        tilt_deg=tilt,
        background_removed=removed,
        framing="cropped" if cropped else "full",
        device=device,
    )


def _clear(c: np.ndarray, foot: float, taken: list[tuple[np.ndarray, float]]) -> bool:
    """Whether a piece of footprint radius ``foot`` at ``c`` keeps clear of every taken
    ``(centre, radius)`` on the floor plane (x, z). Scalar arithmetic: it runs for every try
    of every piece, where small-array numpy calls cost more than the sums."""
    cx, cz = float(c[0]), float(c[2])
    return all(np.hypot(cx - float(q[0]), cz - float(q[2])) > foot + r for q, r in taken)


def _in_corridor(c: np.ndarray, foot: float, person: np.ndarray, cam: np.ndarray) -> bool:
    """Whether a piece at ``c`` would stand between the camera and the person (floor plane)."""
    ax, az = float(cam[0]), float(cam[2])
    abx, abz = float(person[0]) - ax, float(person[2]) - az
    cx, cz = float(c[0]) - ax, float(c[2]) - az
    t = min(max((cx * abx + cz * abz) / (abx * abx + abz * abz), 0.0), 1.0)
    gap = math.hypot(cx - t * abx, cz - t * abz)
    return t < 1.0 and gap < foot + 0.35


def _device(preset: ScenePreset, rng: np.random.Generator) -> str:
    names = [n for n, _ in preset.devices]
    w = np.asarray([w for _, w in preset.devices], dtype=np.float64)
    return names[int(rng.choice(len(names), p=w / w.sum()))]


def _sample_panoptic(preset: ScenePreset, rng: np.random.Generator) -> Room:
    u = rng.uniform
    device = _device(preset, rng)
    removed = rng.random() < dict(preset.background_removed).get(device, 0.0)
    radius = u(2.75, 2.95)
    centre_h = u(1.3, 1.6)  # the studio: a 5.5-5.9 m sphere, its floor 1.3-1.6 m below the centre
    # the Kinects of the Panoptic Studio look across the dome from about 1 m up, nearly
    # level: the floor planes of the real reference frames put node 2 at 1.05-1.06 m with
    # 2-3 degrees of downward tilt, and about a third of their pixels lie beyond 4.5 m
    h = u(0.9, 1.5)
    horiz = np.sqrt(radius**2 - (h - centre_h) ** 2) - u(0.15, 0.35)
    tilt = float(np.rad2deg(np.arctan2(h - u(0.8, 1.2), horiz)) + u(-2.0, 2.0))
    R, C = camera_pose(h, tilt)
    centre = np.array([0.0, centre_h, -horiz])
    planes = [_plane_to_camera([0, 1, 0], 0.0, R, C)]
    spheres = [_sphere_to_camera(centre, radius, R, C)]
    positions, yaw = dome_people(preset, rng, centre, centre_h, min_gap=0.65)
    n = len(positions)
    actions = _actions(rng, preset, n)
    pieces = _Pieces()
    taken = [(p, 0.45) for p in positions]
    if rng.random() < 0.5:
        for _ in range(int(rng.integers(1, 4))):
            kind = str(rng.choice(["chair", "table", "boxes", "boxes", "cupboard"]))
            parts, foot, refl = furniture_boxes(kind, rng)
            for _try in range(20):
                r = u(0.3, radius - foot - 0.2)
                a = u(0, 2 * np.pi)
                c = centre + np.array([r * np.cos(a), -centre_h, r * np.sin(a)])
                if np.hypot(c[0], c[2]) < 1.0:
                    continue
                if _clear(c, foot, taken):
                    pieces.add(kind, parts, c, u(-180.0, 180.0), refl)
                    taken.append((c, foot))
                    break
    boxes, bcentre, yaw_b, refl_b = pieces.arrays()
    return Room(
        rotation=R,
        cam_pos=C,
        planes=np.asarray(planes),
        plane_reflectance=np.asarray([u(0.2, 0.5)]),
        spheres=np.asarray(spheres),
        sphere_reflectance=np.asarray([u(0.5, 0.85)]),  # the dome's light panels
        boxes=boxes,
        box_centre=bcentre,
        box_yaw=yaw_b,
        box_reflectance=refl_b,
        furniture=pieces.names,
        positions=positions,
        yaw_deg=yaw,
        actions=actions,
        identities=rng.integers(0, preset.identity_pool, size=n),
        tilt_deg=tilt,
        background_removed=removed,
        framing="full",
        device=device,
    )


def sample_room(preset: ScenePreset, rng: np.random.Generator) -> Room:
    """Draw the camera, the surroundings and the people's placement of one realistic frame."""
    if preset.setting == "itop":
        return _sample_itop(preset, rng)
    return _sample_panoptic(preset, rng)
