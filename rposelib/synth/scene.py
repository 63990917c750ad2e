"""Scene presets: where the camera stands, what surrounds the people, where they stand.

Two presets:

* ``itop`` — ITOP's front view: an Asus Xtion (320x240) at 0.9-1.5 m height,
  tilted down a little, one person 2-4.5 m away facing the camera within about
  +-60 degrees of yaw, a floor, a back wall, side walls, a ceiling and 1-4
  boxes of side clutter (cupboards, tables, shelves).
* ``panoptic`` — CMU Panoptic's Kinect v2 (512x424) on the inside of a dome
  (a sphere of radius 2.7-3.0 m cut by the floor), looking down at its centre;
  2-5 people 1.5-4.5 m away at any yaw, often occluding each other; the far
  side of the dome lies past the sensor's range, so it shows far-range holes.

Room frame (right-handed, metres): ``X`` to the camera's right, ``Y`` up,
``Z`` towards the camera (the camera looks along ``-Z``), floor at ``Y = 0``,
camera at ``(0, h, 0)``. A person at yaw 0 faces the camera.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2, Camera
from rposelib.errors import ConfigError
from rposelib.synth.body import BodyShape, sample_bodies
from rposelib.synth.labels import JOINT_DEFINITIONS
from rposelib.synth.poses import ACTIONS
from rposelib.synth.sensor import KINECT_V2, XTION, SensorModel

__all__ = ["ScenePreset", "SceneSpec", "PRESETS", "get_preset", "sample_scene", "camera_pose"]


@dataclass(frozen=True)
class ScenePreset:
    """Fixed properties of a preset.

    Attributes:
        name: ``"itop"`` or ``"panoptic"``.
        camera: the sensor's intrinsics.
        sensor: the sensor's noise model.
        people: (min, max) number of people per frame.
        distance: (min, max) distance of a person from the camera along the floor, metres.
        action_weights: relative frequency of each action of :data:`ACTIONS`.
        world: 1 = the first synthetic world (capsule bodies, the sensor models
            of :mod:`rposelib.synth.sensor`: what the shipped models were
            trained on); 2 = the realistic world (skinned clothed bodies of
            :mod:`rposelib.synth.avatar`, device models of
            :mod:`rposelib.synth.devices`, furnished rooms of
            :mod:`rposelib.synth.rooms`, per-dataset labels of
            :mod:`rposelib.synth.labels`).
        setting: ``"itop"`` or ``"panoptic"``: the camera and dataset the preset imitates.
        devices: world 2, ``(device name, weight)`` pairs drawn per frame.
        joints: world 2, the joint definition of the labels (``"itop"``, ``"panoptic"``).
        background_removed: world 2, ``(device, share)`` pairs: the share of
            that device's frames where only people keep readings (UTD-MHAD's
            Kinect v1 recordings come with the background removed, ITOP's
            Xtion ones with it).
        crop_feet: world 2, share of frames framed so that the feet or shins
            leave the image at the bottom.
        identity_pool: world 2, number of distinct body identities per seed.
    """

    name: str
    camera: Camera
    sensor: SensorModel | None
    people: tuple[int, int]
    distance: tuple[float, float]
    action_weights: dict[str, float] = field(default_factory=dict)
    world: int = 1
    setting: str = ""
    devices: tuple[tuple[str, float], ...] = ()
    joints: str = "itop"
    background_removed: tuple[tuple[str, float], ...] = ()
    crop_feet: float = 0.0
    identity_pool: int = 0

    def __post_init__(self) -> None:
        if not self.setting:
            object.__setattr__(self, "setting", self.name)


_ITOP_ACTIONS = {
    "standing": 1.0,
    "walking": 1.2,
    "waving": 1.0,
    "reaching": 1.0,
    "pointing": 0.8,
    "bending": 0.8,
    "squatting": 0.7,
    "sitting": 0.6,
    "kicking": 0.7,
    "arms_crossed": 0.7,
    "talking": 1.0,
}
#: The realistic ITOP-like world adds arms held out, frequent in ITOP's own recordings.
_ITOP_V2_ACTIONS = {**_ITOP_ACTIONS, "arms_out": 3.0}
_PANOPTIC_ACTIONS = {
    "standing": 1.5,
    "walking": 1.0,
    "waving": 0.6,
    "reaching": 0.8,
    "pointing": 1.0,
    "bending": 0.4,
    "squatting": 0.3,
    "sitting": 0.3,
    "kicking": 0.3,
    "arms_crossed": 1.0,
    "talking": 2.5,
}

PRESETS: dict[str, ScenePreset] = {
    "itop": ScenePreset("itop", ITOP_XTION, XTION, (1, 1), (2.0, 4.5), _ITOP_ACTIONS),
    "panoptic": ScenePreset(
        "panoptic", PANOPTIC_KINECT2, KINECT_V2, (2, 5), (1.5, 4.5), _PANOPTIC_ACTIONS
    ),
    "itop_v2": ScenePreset(
        "itop_v2",
        ITOP_XTION,
        None,
        (1, 1),
        (2.4, 3.4),
        _ITOP_V2_ACTIONS,
        world=2,
        setting="itop",
        devices=(("xtion", 0.75), ("kinect_v1", 0.25)),
        joints="itop",
        background_removed=(("xtion", 0.05), ("kinect_v1", 0.8)),
        crop_feet=0.3,
        identity_pool=256,
    ),
    "panoptic_v2": ScenePreset(
        "panoptic_v2",
        PANOPTIC_KINECT2,
        None,
        (1, 5),
        (1.5, 4.5),
        _PANOPTIC_ACTIONS,
        world=2,
        setting="panoptic",
        devices=(("kinect_v2", 1.0),),
        joints="panoptic",
        background_removed=(("kinect_v2", 0.0),),
        crop_feet=0.0,
        identity_pool=256,
    ),
}


def get_preset(name: str) -> ScenePreset:
    """The preset called ``name``; raises ConfigError for an unknown one.

    ``"NAME@JOINTS"`` is the realistic-world preset ``NAME`` with its labels in
    another joint definition of :data:`rposelib.synth.labels.JOINT_DEFINITIONS`,
    e.g. ``"panoptic_v2@itop"``: Panoptic-like scenes labelled with ITOP's
    anatomy, so that one 2D CNN learns one set of landmarks from both settings
    (the 3D regressors of each setting then learn its own labels' definition).
    """
    if isinstance(name, str) and "@" in name:
        base, _, joints = name.partition("@")
        pre = get_preset(base)
        if pre.world != 2:
            raise ConfigError(
                f"preset {name!r}: only realistic-world presets take @JOINTS; {base!r} is "
                f"world {pre.world}, its labels are ITOP's"
            )
        if joints not in JOINT_DEFINITIONS:
            raise ConfigError(
                f"preset {name!r}: unknown joint definition {joints!r}; expected one of "
                f"{sorted(JOINT_DEFINITIONS)}"
            )
        return replace(pre, name=name, joints=joints)
    try:
        return PRESETS[name]
    except (KeyError, TypeError):
        raise ConfigError(
            f"unknown synthetic preset {name!r}; expected one of {sorted(PRESETS)} "
            "(or a realistic one as NAME@JOINTS, e.g. panoptic_v2@itop)"
        ) from None


@dataclass
class SceneSpec:
    """Everything random about one frame except the people's poses.

    Attributes:
        preset: the preset.
        rotation: (3, 3) room -> camera rotation.
        cam_pos: (3,) camera position in the room, metres.
        planes: (K, 4) planes in the *camera* frame, ``n . p = d`` as (nx, ny, nz, d).
        boxes: (B, 2, 3) axis-aligned boxes in the *room* frame (low, high corners).
        spheres: (S, 4) spheres enclosing the camera, camera frame (cx, cy, cz, r).
        positions: (P, 3) floor points under the people's pelvis, room frame.
        yaw_deg: (P,) yaw of each person about the vertical (0 = facing the camera).
        actions: P action names.
        bodies: the people's anthropometry.
        tilt_deg: downward tilt of the camera, degrees.
    """

    preset: ScenePreset
    rotation: np.ndarray
    cam_pos: np.ndarray
    planes: np.ndarray
    boxes: np.ndarray
    spheres: np.ndarray
    positions: np.ndarray
    yaw_deg: np.ndarray
    actions: list[str]
    bodies: BodyShape
    tilt_deg: float

    @property
    def num_people(self) -> int:
        return len(self.actions)


def camera_pose(height: float, tilt_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotation room -> camera and position of a camera looking along ``-Z``, tilted down.

    Args:
        height: camera height above the floor, metres.
        tilt_deg: downward tilt, degrees.

    Returns:
        rotation (3, 3) with ``p_cam = rotation @ (p_room - position)``, and position (3,).
    """
    t = np.deg2rad(tilt_deg)
    right = np.array([1.0, 0.0, 0.0])
    down = np.array([0.0, -np.cos(t), np.sin(t)])
    forward = np.array([0.0, -np.sin(t), -np.cos(t)])
    return np.stack([right, down, forward]), np.array([0.0, height, 0.0])


def _plane_to_camera(n_room, d_room, R, C) -> np.ndarray:
    n_room = np.asarray(n_room, dtype=np.float64)
    return np.concatenate([R @ n_room, [d_room - n_room @ C]])


def _sphere_to_camera(c_room, r, R, C) -> np.ndarray:
    return np.concatenate([R @ (np.asarray(c_room, dtype=np.float64) - C), [r]])


def _actions(rng: np.random.Generator, preset: ScenePreset, n: int) -> list[str]:
    w = np.asarray([preset.action_weights.get(a, 0.0) for a in ACTIONS])
    idx = rng.choice(len(ACTIONS), size=n, p=w / w.sum())
    return [ACTIONS[i] for i in idx]


def sample_scene(preset: ScenePreset, rng: np.random.Generator) -> SceneSpec:
    """Draw the camera, the surroundings and the people's placement of one frame."""
    if preset.world != 1:
        raise ConfigError(
            f"sample_scene draws world-1 scenes; {preset.name!r} is a world-{preset.world} "
            "preset (see rposelib.synth.rooms.sample_room)"
        )
    if preset.name == "itop":
        return _itop(preset, rng)
    if preset.name == "panoptic":
        return _panoptic(preset, rng)
    raise ConfigError(f"unknown synthetic preset {preset.name!r}")  # pragma: no cover


def _itop(preset: ScenePreset, rng: np.random.Generator) -> SceneSpec:
    h = rng.uniform(0.9, 1.5)
    tilt = rng.uniform(0.0, 10.0)
    R, C = camera_pose(h, tilt)
    dist = rng.uniform(*preset.distance)
    x = rng.uniform(-0.35, 0.35) * dist / 3.0
    back = rng.uniform(dist + 0.8, max(dist + 1.0, min(dist + 3.0, 6.8)))
    left = -rng.uniform(1.6, 3.5)
    right = rng.uniform(1.6, 3.5)
    ceiling = rng.uniform(2.6, 3.2)
    planes = [
        _plane_to_camera([0, 1, 0], 0.0, R, C),  # floor
        _plane_to_camera([0, 1, 0], ceiling, R, C),  # ceiling
        _plane_to_camera([0, 0, 1], -back, R, C),  # back wall
        _plane_to_camera([1, 0, 0], left, R, C),  # left wall
        _plane_to_camera([1, 0, 0], right, R, C),  # right wall
    ]
    boxes = []
    for _ in range(int(rng.integers(1, 5))):
        side = -1.0 if rng.random() < 0.5 else 1.0
        w, hb, d = rng.uniform(0.3, 1.2), rng.uniform(0.4, 2.0), rng.uniform(0.3, 1.0)
        wall = left if side < 0 else right
        lo_x = 0.9 + w / 2 + abs(x)
        hi_x = abs(wall) - w / 2 - 0.05
        cx = side * (rng.uniform(lo_x, hi_x) if hi_x > lo_x else lo_x)
        cz = -rng.uniform(1.5, back - d / 2)
        boxes.append([[cx - w / 2, 0.0, cz - d / 2], [cx + w / 2, hb, cz + d / 2]])
    bodies = sample_bodies(rng, 1)
    return SceneSpec(
        preset=preset,
        rotation=R,
        cam_pos=C,
        planes=np.asarray(planes),
        boxes=np.asarray(boxes).reshape(-1, 2, 3),
        spheres=np.zeros((0, 4)),
        positions=np.array([[x, 0.0, -dist]]),
        yaw_deg=np.array([rng.uniform(-60.0, 60.0)]),
        actions=_actions(rng, preset, 1),
        bodies=bodies,
        tilt_deg=float(tilt),
    )


def dome_people(
    preset: ScenePreset,
    rng: np.random.Generator,
    centre: np.ndarray,
    centre_h: float,
    min_gap: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Where the people of a Panoptic-like dome frame stand and which way they face.

    Draws the number of people, then floor points within 1.7 m of the dome's
    centre, inside the preset's distance range and the camera's horizontal view,
    at least ``min_gap`` metres apart; 60% of the people face the group (as in
    the haggling sequences), the others any way.

    Args:
        preset: the preset (people, distance, camera).
        rng: the random generator.
        centre: (3,) the dome sphere's centre, room frame; centre_h its height.
        min_gap: least distance between two people, metres.

    Returns:
        positions (P, 3) room-frame floor points and yaw_deg (P,) in [-180, 180).
    """
    n = int(rng.integers(preset.people[0], preset.people[1] + 1))
    half_fov = np.arctan2(preset.camera.width / 2, preset.camera.fx) - np.deg2rad(7.0)
    pos: list[np.ndarray] = []
    tries = 0
    while len(pos) < n and tries < 20000:
        tries += 1
        r = 1.7 * np.sqrt(rng.random())
        a = rng.uniform(0, 2 * np.pi)
        p = centre + np.array([r * np.cos(a), -centre_h, r * np.sin(a)])
        dist = np.hypot(p[0], p[2])
        if not (preset.distance[0] <= dist <= preset.distance[1]):
            continue
        if abs(np.arctan2(p[0], -p[2])) > half_fov:
            continue
        if any(np.hypot(*(p - q)[[0, 2]]) < min_gap for q in pos):
            continue
        pos.append(p)
    positions = np.asarray(pos).reshape(-1, 3)
    n = len(pos)
    group = positions.mean(axis=0) if n else centre
    yaw = np.empty(n)
    for i in range(n):
        if rng.random() < 0.6:  # face the group, as in haggling
            d = group - positions[i]
            yaw[i] = np.rad2deg(np.arctan2(d[0], d[2])) + rng.normal(0, 25.0)
        else:
            yaw[i] = rng.uniform(-180.0, 180.0)
    return positions, (yaw + 180.0) % 360.0 - 180.0


def _panoptic(preset: ScenePreset, rng: np.random.Generator) -> SceneSpec:
    radius = rng.uniform(2.7, 3.0)
    centre_h = rng.uniform(0.8, 1.2)  # height of the sphere centre above the floor
    h = rng.uniform(1.3, 2.3)
    horiz = np.sqrt(radius**2 - (h - centre_h) ** 2) - rng.uniform(0.15, 0.35)
    tilt = np.rad2deg(np.arctan2(h - 1.0, horiz)) + rng.uniform(-3.0, 3.0)
    R, C = camera_pose(h, tilt)
    centre = np.array([0.0, centre_h, -horiz])
    planes = [_plane_to_camera([0, 1, 0], 0.0, R, C)]
    spheres = [_sphere_to_camera(centre, radius, R, C)]
    positions, yaw = dome_people(preset, rng, centre, centre_h, min_gap=0.6)
    n = len(positions)
    bodies = sample_bodies(rng, n)
    return SceneSpec(
        preset=preset,
        rotation=R,
        cam_pos=C,
        planes=np.asarray(planes),
        boxes=np.zeros((0, 2, 3)),
        spheres=np.asarray(spheres),
        positions=positions,
        yaw_deg=yaw,
        actions=_actions(rng, preset, n),
        bodies=bodies,
        tilt_deg=float(tilt),
    )
