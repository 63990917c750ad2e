"""Synthetic depth *sequences*: the same people moving through one scene over time.

``frames = generate_sequence("panoptic", 300, seed=3)`` renders ten seconds of
a Panoptic-like dome at 30 frames per second: the camera and surroundings are
drawn once, the people keep their bodies for the whole sequence, walk, turn,
stop to act, leave the field of view and are replaced by new people. Every
frame follows the contract of :func:`rposelib.synth.generate.make_frame` (same
sensor model, same visibility rule), with ``Person.person_id`` the person's
*track identity*.

**Determinism.** Everything is drawn from ``numpy.random.default_rng([seed,
...])`` streams keyed by what they decide (the scene, a planning step of one
slot, a person's body, a frame's sensor noise). The choreography is planned
causally, one step at a time in a fixed order, and never revised, so frame
``i`` depends only on ``(preset, seed, fps, people, i)``: the first 100 frames
of a 300-frame sequence are byte-identical to a 100-frame sequence.

**Cast.** The sequence has a fixed number of *slots* (the preset's number of
people, or ``people=``). At ``t = 0`` every slot holds a person standing in
view. A person stays for a *lifetime* (8-25 s for ``itop``, 10-40 s for
``panoptic``), then walks out of the field of view; after a gap (0.5-2.5 s,
resp. 1-5 s) a new person, with a new identity never used before, walks into
the slot's place from a point outside the field of view. Identities are
numbered in the order people first appear.

**Motion model** (all distances on the floor, metres; yaw about the vertical,
degrees, 0 = facing the camera):

* *Activities.* A person alternates between walking to a new place and
  standing to act. An action (from the preset's action weights, without
  walking and sitting, which would need a chair to appear) is a chain of 2-4
  key poses drawn with :func:`~rposelib.synth.poses.sample_pose_params`, one
  every 0.7-1.5 s (longer when the pose changes a lot, so that no angle moves
  faster than 80 degrees/s on average), between two copies of the
  person's *neutral* pose (the pose every walk starts and ends in). Angles
  are blended with the smoothstep ``3u^2 - 2u^3`` between consecutive keys:
  positions and velocities are continuous (C1), and since every blend is a
  convex combination of two poses within :data:`~rposelib.synth.poses.ANGLE_LIMITS`
  so is every frame.
* *Paths.* A walk follows a Catmull-Rom spline through 1-2 random places
  (entering and leaving: from or to a point whose whole body, a 0.4 m
  cylinder up to 2.1 m, projects outside the image). Paths stay inside the
  room (the dome's floor), out of the furniture and at least 0.6 m in front of
  the camera, and their curvature stays below 2.5 / m (turn radius >= 0.4 m).
  Before walking off, the person turns on the spot to the path's initial
  heading (at most 120 degrees/s, smoothstep); while walking, the yaw follows
  the path's heading, so people turn smoothly along curves. After a walk the
  person turns to face the group (Panoptic, as in haggling) or the camera
  (ITOP, within +-50 degrees), or somewhere at random.
* *Speed.* A cruise speed 0.5-1.4 m/s, reached and left with a smoothstep
  ramp of 0.8 s (shorter on short paths).
* *Gait.* The legs play a gait cycle whose phase advances at a constant
  cadence ``v / L`` (stride ``L`` = stature x (0.4 + 0.25 v/(m/s))); a leg is
  in stance for 60% of the cycle, the other leg half a cycle later. In stance
  the ankle moves straight back under the hip by ``S = 0.6 L`` over the
  stance, i.e. at the walking speed, so the planted foot does not slide (the
  stance length is capped at hip angles of +-22 degrees; at the fastest
  speeds the feet slip by at most a few millimetres per frame); the hip angle
  comes from two-link inverse kinematics with a knee flexion of 5 degrees
  plus 12 in mid-stance. In swing the knee flexes up to 60 degrees and the hip
  swings forward on a cubic Hermite curve whose end slopes follow the stance.
  The arms swing opposite to the legs (shoulder about -0.8 x the same-side
  hip angle), the pelvis leans 4 degrees forward. Stride and knee swing scale
  with the current speed over the cruise speed, so a walk starts and ends in
  the neutral pose; the phase is thus a function of the distance walked at
  cruise speed.
* *Floor.* As in :func:`make_frame`, the lowest point of each body surface is
  put on the floor, so the stance foot carries the body and the hips bob.
  While a person stands, the feet (weighted towards the lower one) stay where
  they are and the body moves over them.
* *People among people.* Planning a new walk or stand checks, every 0.1 s,
  that the person's place keeps 0.6 m from every other person planned so far
  (people whose plan ends earlier count as standing where it ends); a
  rejected plan is redrawn, and after 12 rejections the person stands still
  for 0.5 s. (The hips of someone bending or squatting move over the feet, so
  hips may come up to about 0.15 m nearer than that.) Paths cross, so people
  pass in front of one another and occlude each other.

Only the first-world presets (:data:`SEQUENCE_PRESETS`) have sequences; the
clutter of an ITOP-like room that stands less than 1.6 m from the camera is
left out so that people can walk in from the sides. The background (room,
dome) is rendered once per sequence.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field, replace

import numpy as np
from tqdm import tqdm

from rposelib import skeleton as sk
from rposelib.errors import ConfigError, ValueRangeError
from rposelib.frames import Frame, Person
from rposelib.synth.body import (
    BodyShape,
    body_primitives,
    joint_radii,
    lowest_points,
    primitive_mesh,
    sample_bodies,
)
from rposelib.synth.generate import MESH_GROUP, _with_people, compute_visibility
from rposelib.synth.poses import (
    ACTIONS,
    ANGLE_LIMITS,
    _rot,
    forward_kinematics,
    sample_pose_params,
)
from rposelib.synth.render import render_background, render_meshes, render_scene
from rposelib.synth.scene import ScenePreset, SceneSpec, get_preset, sample_scene

__all__ = [
    "SEQUENCE_PRESETS",
    "SENSOR_FPS",
    "MIN_GAP",
    "SPEED_RANGE",
    "SequenceState",
    "check_sequence_args",
    "generate_sequence",
    "iter_sequence",
    "iter_states",
    "sequence_states",
]

#: Presets that have sequences (the first world).
SEQUENCE_PRESETS: tuple[str, ...] = ("itop", "panoptic")
#: Frame rate of each preset's sensor, Hz (Asus Xtion and Kinect v2 stream depth at 30 Hz).
SENSOR_FPS: dict[str, float] = {"itop": 30.0, "panoptic": 30.0}
#: Least floor distance between two people's hips, metres.
MIN_GAP = 0.6
#: Range of the cruise walking speed, m/s.
SPEED_RANGE = (0.5, 1.4)

_TAG = 0x5E9  # first word of every random stream of a sequence, after the seed
_KEY_INTERVAL = (0.7, 1.5)  # seconds between key poses
_KEY_RATE = 80.0  # degrees per second, the fastest average angle change between keys
_TURN_RATE = 120.0  # degrees per second, turning on the spot
_RAMP = 0.8  # seconds to reach or leave the cruise speed
_MAX_CURVATURE = 2.5  # 1/m
_NEAR = 0.6  # metres, least distance of a person's hips in front of the camera
_BODY_RADIUS = 0.4  # metres, radius of the cylinder that must leave the image
_STANCE = 0.6  # share of the gait cycle a foot is on the floor
_HIP_MAX = 22.0  # degrees, the largest hip angle of the stance
_TRIES = 12
_CHECK_DT = 0.1  # seconds between the separation checks of a plan
_LIFETIME = {"itop": (8.0, 25.0), "panoptic": (10.0, 40.0)}
_GAP = {"itop": (0.5, 2.5), "panoptic": (1.0, 5.0)}
_WALK_SHARE = {"itop": 0.35, "panoptic": 0.45}
_SIDED = (
    "sh_flex",
    "sh_abd",
    "sh_introt",
    "elbow",
    "hip_flex",
    "hip_abd",
    "toe_out",
    "knee",
    "flat",
)


def _smooth(u: np.ndarray | float) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _wrap(deg: np.ndarray | float) -> np.ndarray:
    return (np.asarray(deg, dtype=np.float64) + 180.0) % 360.0 - 180.0


def _heading_yaw(d: np.ndarray) -> np.ndarray:
    """Yaw (degrees) of a person facing along room-frame floor directions ``d`` (..., 2)."""
    return np.rad2deg(np.arctan2(d[..., 0], d[..., 1]))


# -- the stage: where people may stand, walk, enter and leave -------------------------------------
@dataclass
class _Stage:
    """Floor geometry of one sequence's scene (room frame, ``xz`` = floor coordinates)."""

    pre: ScenePreset
    spec: SceneSpec
    kind: str  # "room" (ITOP-like) or "dome" (Panoptic-like)
    bounds: np.ndarray  # (2, 2) low/high corner of the walkable rectangle (room)
    centre: np.ndarray  # (2,) dome floor centre
    radius: float  # walkable radius of the dome floor
    obstacles: np.ndarray  # (B, 2, 2) inflated footprints (low, high) of the furniture
    home: np.ndarray  # (2,) ITOP-like: the place the first person stands at

    def walkable(self, xz: np.ndarray) -> np.ndarray:
        """(N,) bool: a person's hips may be above these (N, 2) floor points."""
        xz = np.asarray(xz, dtype=np.float64).reshape(-1, 2)
        ok = -xz[:, 1] >= _NEAR
        if self.kind == "room":
            ok &= np.all((xz >= self.bounds[0]) & (xz <= self.bounds[1]), axis=1)
        else:
            ok &= np.linalg.norm(xz - self.centre, axis=1) <= self.radius
        for lo, hi in self.obstacles:
            ok &= ~np.all((xz > lo) & (xz < hi), axis=1)
        return ok

    def _pixels_u(self, xz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Image column and depth of the body cylinders standing on (N, 2) floor points."""
        a = np.linspace(0, 2 * np.pi, 12, endpoint=False)
        ring = np.stack([np.cos(a), np.sin(a)], axis=-1) * _BODY_RADIUS
        heights = np.array([0.0, 1.0, 2.1])
        pts = np.zeros((len(xz), len(heights), len(a), 3))
        pts[..., 0] = xz[:, None, None, 0] + ring[None, None, :, 0]
        pts[..., 1] = heights[None, :, None]
        pts[..., 2] = xz[:, None, None, 1] + ring[None, None, :, 1]
        pc = (pts - self.spec.cam_pos) @ self.spec.rotation.T
        z = pc[..., 2].reshape(len(xz), -1)
        cam = self.pre.camera
        u = cam.fx * pc[..., 0].reshape(len(xz), -1) / np.maximum(z, 1e-6) + cam.cx
        return u, z

    def out_of_view(self, xz: np.ndarray) -> np.ndarray:
        """(N,) bool: a whole body standing there projects to the left or right of the image."""
        xz = np.asarray(xz, dtype=np.float64).reshape(-1, 2)
        u, z = self._pixels_u(xz)
        W = self.pre.camera.width
        front = np.all(z > 0.2, axis=1)
        return front & (np.all(u < -2, axis=1) | np.all(u > W + 2, axis=1))

    def in_view(self, xz: np.ndarray, margin: float) -> np.ndarray:
        """(N,) bool: the hips' vertical projects ``margin`` x width inside the image's sides."""
        xz = np.asarray(xz, dtype=np.float64).reshape(-1, 2)
        pc = np.stack([xz[:, 0], np.ones(len(xz)), xz[:, 1]], -1) - self.spec.cam_pos
        pc = pc @ self.spec.rotation.T
        cam = self.pre.camera
        u = cam.fx * pc[:, 0] / np.maximum(pc[:, 2], 1e-6) + cam.cx
        return (pc[:, 2] > 0.5) & (u > margin * cam.width) & (u < (1 - margin) * cam.width)

    def sample_place(self, rng: np.random.Generator) -> np.ndarray | None:
        """A floor point in view where a person may go and act (None if none was found)."""
        for _ in range(200):
            if self.kind == "dome":
                r = 1.7 * np.sqrt(rng.random())
                a = rng.uniform(0, 2 * np.pi)
                p = self.centre + r * np.array([np.cos(a), np.sin(a)])
                dist = float(np.hypot(*p))
                if not self.pre.distance[0] <= dist <= self.pre.distance[1]:
                    continue
            else:
                p = self.home + np.array([rng.uniform(-1.0, 1.0), rng.uniform(-0.9, 0.9)])
                if not 1.8 <= -p[1] <= -self.bounds[0, 1] - 0.3:  # before the back wall
                    continue
            if self.walkable(p)[0] and self.in_view(p, 0.12)[0]:
                return p
        return None

    def sample_offscreen(self, rng: np.random.Generator) -> np.ndarray | None:
        """A walkable floor point from which a whole person is outside the image."""
        if self.kind == "dome":
            r = self.radius * np.sqrt(rng.random(1024))
            a = rng.uniform(0, 2 * np.pi, 1024)
            cand = self.centre + np.stack([r * np.cos(a), r * np.sin(a)], -1)
        else:
            cand = rng.uniform(self.bounds[0], self.bounds[1], size=(1024, 2))
        ok = self.walkable(cand)
        ok[ok] = self.out_of_view(cand[ok])
        idx = np.flatnonzero(ok)
        return None if idx.size == 0 else cand[idx[0]]


def _make_stage(pre: ScenePreset, spec: SceneSpec) -> tuple[_Stage, SceneSpec]:
    """The floor geometry of a sampled scene (and the scene with the near clutter removed)."""
    R, C = spec.rotation, spec.cam_pos
    if pre.name == "itop":
        walls = {}
        for n_cam, d_cam in zip(spec.planes[:, :3], spec.planes[:, 3], strict=True):
            n = R.T @ n_cam
            d = float(d_cam + n @ C)
            axis = int(np.argmax(np.abs(n)))
            walls.setdefault(axis, []).append(d / n[axis])
        xs, zs = sorted(walls[0]), sorted(walls[2])
        left, right, back = xs[0], xs[-1], zs[0]
        # clutter nearer than 1.6 m would block the way in from the sides
        keep = spec.boxes[:, 1, 2] < -1.6
        spec = replace(spec, boxes=spec.boxes[keep])
        bounds = np.array([[left + 0.4, back + 0.4], [right - 0.4, -_NEAR]])
        obstacles = spec.boxes[:, :, [0, 2]] + np.array([[-0.35, -0.35], [0.35, 0.35]])
        home = spec.positions[0, [0, 2]]
        return _Stage(pre, spec, "room", bounds, np.zeros(2), 0.0, obstacles, home), spec
    sph = spec.spheres[0]
    centre = R.T @ sph[:3] + C
    floor_r = math.sqrt(max(sph[3] ** 2 - centre[1] ** 2, 0.0))
    stage = _Stage(
        pre,
        spec,
        "dome",
        np.zeros((2, 2)),
        centre[[0, 2]],
        floor_r - 0.25,
        np.zeros((0, 2, 2)),
        centre[[0, 2]],
    )
    return stage, spec


# -- segments of a plan ----------------------------------------------------------------------------
@dataclass
class _Stand:
    """Standing at ``pos``: turn from ``yaw0`` to ``yaw1``, then play key poses."""

    t0: float
    t1: float
    pos: np.ndarray  # (2,)
    yaw0: float
    yaw1: float
    t_turn: float
    action: str
    key_t: np.ndarray  # (K,) absolute times, key_t[0] = t0, key_t[-1] = t1
    keys: list[dict]  # K single-person angle dicts (key 0 and K-1 = the neutral pose)

    walking = False

    def where(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=np.float64)
        u = _smooth((t - self.t0) / self.t_turn) if self.t_turn > 0 else np.ones_like(t)
        yaw = self.yaw0 + _wrap(self.yaw1 - self.yaw0) * u
        return np.broadcast_to(self.pos, (*t.shape, 2)), yaw

    def pose(self, t: float, neutral: dict, person: _Track) -> dict:
        k = int(np.clip(np.searchsorted(self.key_t, t, side="right") - 1, 0, len(self.keys) - 2))
        a, b = self.key_t[k], self.key_t[k + 1]
        w = float(_smooth((t - a) / (b - a)))
        ka, kb = self.keys[k], self.keys[k + 1]
        return {key: (1 - w) * ka[key] + w * kb[key] for key in ka}


@dataclass
class _Walk:
    """Turning on the spot to the path's heading, then walking it."""

    t0: float
    t1: float
    yaw0: float
    t_turn: float
    s: np.ndarray  # (D,) arc length of the dense path samples
    xz: np.ndarray  # (D, 2)
    heading: np.ndarray  # (D,) yaw of the path's tangent, unwrapped, degrees
    speed: float  # cruise speed, m/s
    ramp: float  # seconds
    cadence: float  # strides per second
    phase0: float
    stride: float  # cruise stride length, metres
    action: str = "walking"

    walking = True

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def _progress(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Arc length, speed share (v / cruise) and walking time at absolute times ``t``."""
        tau = np.asarray(t, dtype=np.float64) - self.t0 - self.t_turn
        T = self.t1 - self.t0 - self.t_turn
        r, v, L = self.ramp, self.speed, self.length
        tau = np.clip(tau, 0.0, T)

        def ramp_s(x):
            x = np.clip(x / r, 0.0, 1.0)
            return v * r * (x**3 - x**4 / 2)

        s = np.where(
            tau < r,
            ramp_s(tau),
            np.where(tau > T - r, L - ramp_s(T - tau), v * r / 2 + v * (tau - r)),
        )
        amp = np.minimum(_smooth(tau / r), _smooth((T - tau) / r))
        return np.clip(s, 0.0, L), amp, tau

    def where(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=np.float64)
        s, _, _ = self._progress(t)
        xz = np.stack(
            [np.interp(s, self.s, self.xz[:, 0]), np.interp(s, self.s, self.xz[:, 1])], -1
        )
        head = np.interp(s, self.s, self.heading)
        u = _smooth((t - self.t0) / self.t_turn) if self.t_turn > 0 else np.ones_like(t)
        yaw = np.where(
            t < self.t0 + self.t_turn, self.yaw0 + _wrap(self.heading[0] - self.yaw0) * u, head
        )
        return xz, yaw

    def pose(self, t: float, neutral: dict, person: _Track) -> dict:
        _, amp, tau = self._progress(np.asarray(t))
        amp = float(amp)
        if t < self.t0 + self.t_turn or amp <= 0.0:
            return {k: v.copy() for k, v in neutral.items()}
        phase = self.phase0 + self.cadence * float(tau)
        return _gait(neutral, person, phase, amp, self.stride)


def _hermite(p0, m0, p1, m1, u):
    u2, u3 = u * u, u * u * u
    return (
        (2 * u3 - 3 * u2 + 1) * p0
        + (u3 - 2 * u2 + u) * m0
        + (-2 * u3 + 3 * u2) * p1
        + (u3 - u2) * m1
    )


def _gait(neutral: dict, person: _Track, phase: float, amp: float, stride: float) -> dict:
    """Joint angles of one person at gait ``phase`` (cycles) with speed share ``amp`` in [0, 1]."""
    a, b = person.thigh, person.shank
    ell = a + b
    S_max = 2 * ell * math.sin(math.radians(_HIP_MAX))
    S = amp * min(_STANCE * stride, S_max)
    out = {k: v.copy() for k, v in neutral.items()}
    phi = (phase + np.array([0.0, 0.5])) % 1.0  # right, left
    k0 = 5.0

    def leg_len(k):
        return np.sqrt(a * a + b * b + 2 * a * b * np.cos(np.radians(k)))

    def knee_lean(k):  # angle between the thigh and the hip-ankle line, degrees
        kr = np.radians(k)
        return np.degrees(np.arctan2(b * np.sin(kr), a + b * np.cos(kr)))

    stance = phi < _STANCE
    u_st = phi / _STANCE
    u_sw = (phi - _STANCE) / (1 - _STANCE)
    k_st = k0 + amp * 12.0 * np.sin(np.pi * u_st) ** 2
    k_sw = k0 + amp * 55.0 * np.sin(np.pi * np.clip(u_sw, 0, 1)) ** 2
    knee = np.where(stance, k_st, k_sw)
    g_st = np.degrees(np.arcsin(np.clip(S * (0.5 - u_st) / leg_len(k_st), -1, 1)))
    g_end = math.degrees(math.asin(min(S / 2 / leg_len(k0), 1.0)))
    # stance slope of the hip-ankle angle, degrees per unit of the swing's parameter
    slope = -math.degrees(S / _STANCE / leg_len(k0)) * (1 - _STANCE) * 0.5
    g_sw = _hermite(-g_end, slope, g_end, slope, np.clip(u_sw, 0, 1))
    gamma = np.where(stance, g_st, g_sw)
    hip = gamma + knee_lean(knee)
    out["hip_flex"] = neutral["hip_flex"] + (hip - knee_lean(k0))
    out["knee"] = neutral["knee"] + (knee - k0)
    out["flat"] = np.ones(2)
    # arms swing against the legs; the pelvis leans a little into the walk
    out["sh_flex"] = neutral["sh_flex"] - 0.8 * gamma
    out["elbow"] = neutral["elbow"] + amp * (8.0 + 12.0 * np.clip(gamma[::-1] / 25.0, 0, 1))
    out["pel_pitch"] = neutral["pel_pitch"] + 4.0 * amp
    out["head_yaw"] = neutral["head_yaw"] * (1.0 - 0.7 * amp)
    for key, (lo, hi) in ANGLE_LIMITS.items():
        out[key] = np.clip(out[key], lo, hi)
    return out


# -- people and their plans ------------------------------------------------------------------------
@dataclass
class _Track:
    """One person: identity, body, plan."""

    pid: int
    slot: int
    body: BodyShape  # one person
    neutral: dict  # single-person angles
    neutral_anchor: np.ndarray  # (2,) body-frame (x, z) of the feet in the neutral pose
    thigh: float
    shank: float
    birth: float
    lifetime: float
    segments: list = field(default_factory=list)
    death: float = math.inf
    exiting: bool = False

    @property
    def end(self) -> float:
        return self.segments[-1].t1 if self.segments else self.birth

    def last(self) -> tuple[np.ndarray, float]:
        """Floor point (2,) and yaw where the plan ends."""
        xz, yaw = self.segments[-1].where(np.array([self.segments[-1].t1]))
        return xz[0], float(yaw[0])

    def where(self, t: np.ndarray) -> np.ndarray:
        """(T, 2) planned floor points at times ``t``; NaN where the person is absent."""
        t = np.asarray(t, dtype=np.float64)
        out = np.full((len(t), 2), np.nan)
        for seg in self.segments:
            m = (t >= seg.t0) & (t < seg.t1)
            if m.any():
                out[m] = seg.where(t[m])[0]
        if self.segments:
            m = (t >= self.end) & (t < self.death)
            out[m] = self.last()[0]
        out[(t < self.birth) | (t >= self.death)] = np.nan
        return out

    def segment_at(self, t: float):
        for seg in self.segments:
            if seg.t0 <= t < seg.t1:
                return seg
        return None


def _one(params: dict) -> dict:
    """First person of a sampled angle dict, as scalars (P=1 stripped)."""
    return {k: np.asarray(v[0], dtype=np.float64) for k, v in params.items()}


def _stack(dicts: list[dict]) -> dict:
    return {k: np.stack([d[k] for d in dicts]) for k in dicts[0]}


def _feet_anchor(joints: np.ndarray) -> np.ndarray:
    """(P, 2) body-frame (x, z) of the feet, weighted towards the lower one."""
    feet = joints[:, [sk.R_FOOT, sk.L_FOOT]]
    y = feet[..., 1]
    w = np.exp(-(y - y.min(axis=1, keepdims=True)) / 0.03)
    w /= w.sum(axis=1, keepdims=True)
    return np.einsum("pk,pkc->pc", w, feet[..., [0, 2]])


class _Planner:
    """The choreography of a sequence, planned causally and lazily (see the module docstring)."""

    def __init__(self, pre: ScenePreset, stage: _Stage, seed: int):
        self.pre, self.stage, self.seed = pre, stage, seed
        self.setting = pre.name
        self.code = SEQUENCE_PRESETS.index(pre.name)
        w = {a: v for a, v in pre.action_weights.items() if a not in ("walking", "sitting")}
        self.actions = [a for a in ACTIONS if a in w]
        p = np.asarray([w[a] for a in self.actions])
        self.action_p = p / p.sum()
        self.tracks: list[_Track] = []
        spec = stage.spec
        n = len(spec.positions)
        self.slot_end = np.zeros(n)
        self.slot_steps = np.zeros(n, dtype=np.int64)
        self.slot_person: list[_Track | None] = [None] * n
        for k in range(n):
            tr = self._new_track(k, 0.0)
            pos, yaw = spec.positions[k, [0, 2]], float(spec.yaw_deg[k])
            tr.segments.append(self._stand_plan(self._rng(k, "start"), tr, 0.0, pos, yaw, yaw))
            self.slot_person[k] = tr
            self.slot_end[k] = tr.end

    # random streams
    def _rng(self, slot: int, what: str, k: int = 0) -> np.random.Generator:
        code = {"start": 0, "step": 1, "body": 2}[what]
        return np.random.default_rng([self.seed, _TAG, self.code, 3, code, slot, k])

    def _new_track(self, slot: int, t: float) -> _Track:
        pid = len(self.tracks)
        rng = np.random.default_rng([self.seed, _TAG, self.code, 2, pid])
        body = sample_bodies(rng, 1)
        neutral = _one(sample_pose_params(rng, ["standing"]))
        neutral.update(
            hip_flex=np.zeros(2),
            hip_abd=np.full(2, rng.uniform(2.0, 5.0)),
            toe_out=np.full(2, rng.uniform(3.0, 12.0)),
            knee=np.full(2, 5.0),
            flat=np.ones(2),
            sh_flex=np.full(2, rng.uniform(-5.0, 8.0)),
            sh_abd=np.full(2, rng.uniform(6.0, 12.0)),
            elbow=np.full(2, rng.uniform(8.0, 20.0)),
        )
        joints, _ = forward_kinematics(_stack([neutral]), body)
        lo, hi = _LIFETIME[self.setting]
        tr = _Track(
            pid=pid,
            slot=slot,
            body=body,
            neutral=neutral,
            neutral_anchor=_feet_anchor(joints)[0],
            thigh=float(body.length("Hip-Knee")[0]),
            shank=float(body.length("Knee-Foot")[0]),
            birth=t,
            lifetime=float(rng.uniform(lo, hi)),
        )
        self.tracks.append(tr)
        return tr

    def ensure(self, t: float) -> None:
        """Plan until every slot is planned beyond time ``t``."""
        while self.slot_end.min() <= t:
            self._step(int(np.argmin(self.slot_end)))

    def _step(self, k: int) -> None:
        rng = self._rng(k, "step", int(self.slot_steps[k]))
        self.slot_steps[k] += 1
        t = float(self.slot_end[k])
        tr = self.slot_person[k]
        if tr is None:  # an empty slot: someone walks in
            tr = self._new_track(k, t)
            seg = None
            for _ in range(_TRIES):
                start = self.stage.sample_offscreen(rng)
                goal = self.stage.sample_place(rng)
                if start is None or goal is None:
                    continue
                yaw0 = float(_heading_yaw(goal - start))
                seg = self._walk_plan(rng, tr, t, start, yaw0, [goal])
                if seg is not None:
                    break
            if seg is None:  # nobody can come in now: try again a little later
                self.tracks.pop()
                self.slot_end[k] = t + 0.5
                return
            tr.segments.append(seg)
            self.slot_person[k] = tr
            self.slot_end[k] = tr.end
            return
        if tr.exiting:  # gone: the slot waits, then someone new comes
            tr.death = t
            self.slot_person[k] = None
            self.slot_end[k] = t + rng.uniform(*_GAP[self.setting])
            return
        pos, yaw = tr.last()
        seg = None
        leave = t - tr.birth >= tr.lifetime
        walk = leave or rng.random() < _WALK_SHARE[self.setting]
        for _ in range(_TRIES if walk else 0):
            if leave:
                goal = self.stage.sample_offscreen(rng)
                goals = [] if goal is None else [goal]
            else:
                goals = [self.stage.sample_place(rng) for _ in range(int(rng.integers(1, 3)))]
            if not goals or any(g is None for g in goals):
                continue
            seg = self._walk_plan(rng, tr, t, pos, yaw, goals)
            if seg is not None:
                break
        if seg is not None:
            tr.exiting = leave
        else:
            seg = self._stand_plan(rng, tr, t, pos, yaw, self._facing(rng, tr, pos, yaw))
            if not self._clear(tr, seg):
                seg = self._stand_plan(rng, tr, t, pos, yaw, yaw, hold=0.5)
        tr.segments.append(seg)
        self.slot_end[k] = tr.end

    def _facing(self, rng: np.random.Generator, tr: _Track, pos: np.ndarray, yaw: float) -> float:
        """Which way a person turns to act: the group, the camera, or anywhere."""
        if self.stage.kind == "dome":
            others = [
                o.where(np.array([self.slot_end.min()]))[0] for o in self.tracks if o is not tr
            ]
            others = [o for o in others if np.all(np.isfinite(o))]
            if others and rng.random() < 0.6:
                d = np.mean(others, axis=0) - pos
                return float(_wrap(_heading_yaw(d) + rng.normal(0.0, 25.0)))
            return float(rng.uniform(-180.0, 180.0)) if rng.random() < 0.5 else yaw
        to_cam = float(_heading_yaw(-pos))
        return float(_wrap(to_cam + rng.uniform(-50.0, 50.0)))

    def _stand_plan(
        self,
        rng: np.random.Generator,
        tr: _Track,
        t: float,
        pos: np.ndarray,
        yaw0: float,
        yaw1: float,
        hold: float | None = None,
    ) -> _Stand:
        turn = abs(float(_wrap(yaw1 - yaw0)))
        t_turn = 0.0 if turn < 1.0 else max(0.4, turn / _TURN_RATE)
        n = tr.neutral
        if hold is not None:
            return _Stand(t, t + hold, pos, yaw0, yaw0, 0.0, "standing", np.array([t, t + hold]),
                          [n, n])  # fmt: skip
        action = self.actions[int(rng.choice(len(self.actions), p=self.action_p))]
        m = int(rng.integers(2, 5))
        keys = [n] + [_one(sample_pose_params(rng, [action])) for _ in range(m)] + [n]
        times = [t]
        for a, b in zip(keys[:-1], keys[1:], strict=True):
            change = max(float(np.max(np.abs(b[k] - a[k]))) for k in ANGLE_LIMITS)
            dt = max(rng.uniform(*_KEY_INTERVAL), change / _KEY_RATE)
            if len(times) == 1:
                dt = max(dt, t_turn)  # the first key is reached when the turn ends
            times.append(times[-1] + dt)
        key_t = np.asarray(times)
        return _Stand(t, float(key_t[-1]), np.asarray(pos, float), yaw0, yaw1, t_turn, action,
                      key_t, keys)  # fmt: skip

    def _walk_plan(
        self,
        rng: np.random.Generator,
        tr: _Track,
        t: float,
        start: np.ndarray,
        yaw0: float,
        goals: list[np.ndarray],
    ) -> _Walk | None:
        pts = np.vstack([start, *goals])
        if np.any(np.linalg.norm(np.diff(pts, axis=0), axis=1) < 0.5):
            return None
        path = _spline(pts)
        if path is None:
            return None
        s, xz, head = path
        inner = np.ones(len(xz), dtype=bool)
        if tr.exiting or not self.stage.walkable(start)[0]:
            inner[0] = False
        if not self.stage.walkable(xz[inner]).all():
            return None
        speed = float(rng.uniform(*SPEED_RANGE))
        stride = float(tr.body.stature[0] * (0.4 + 0.25 * speed))
        L = float(s[-1])
        ramp = min(_RAMP, L / speed)
        T = 2 * ramp + (L - speed * ramp) / speed
        turn = abs(float(_wrap(head[0] - yaw0)))
        t_turn = 0.0 if turn < 1.0 else max(0.4, turn / _TURN_RATE)
        seg = _Walk(
            t0=t,
            t1=t + t_turn + T,
            yaw0=yaw0,
            t_turn=t_turn,
            s=s,
            xz=xz,
            heading=head,
            speed=speed,
            ramp=ramp,
            cadence=speed / stride,
            phase0=float(rng.random()),
            stride=stride,
        )
        return seg if self._clear(tr, seg) else None

    def _clear(self, tr: _Track, seg) -> bool:
        """Whether ``seg`` keeps :data:`MIN_GAP` from everyone else planned so far."""
        times = np.arange(seg.t0, seg.t1 + _CHECK_DT, _CHECK_DT)
        mine = seg.where(times)[0]
        for other in self.tracks:
            if other is tr or other.death <= seg.t0 or not other.segments:
                continue
            theirs = other.where(times)
            d = np.linalg.norm(mine - theirs, axis=1)
            if np.any(d[np.isfinite(d)] < MIN_GAP):
                return False
        return True

    def alive(self, t: float) -> list[tuple[_Track, object]]:
        """The people present at ``t`` with the segment they are in (plan first with ensure)."""
        out = []
        for tr in self.tracks:
            if tr.birth <= t < tr.death:
                seg = tr.segment_at(t)
                if seg is not None:
                    out.append((tr, seg))
        return out


def _spline(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Dense samples of the Catmull-Rom spline through ``pts`` (N, 2); None if too curved.

    Returns:
        s (D,) arc length, metres; xz (D, 2) floor points; heading (D,) yaw
        of the tangent, unwrapped, degrees.
    """
    n = len(pts)
    tang = np.zeros_like(pts)
    tang[0] = pts[1] - pts[0]
    tang[-1] = pts[-1] - pts[-2]
    for i in range(1, n - 1):
        tang[i] = (pts[i + 1] - pts[i - 1]) / 2
    u = np.linspace(0.0, 1.0, 41)[:-1, None]
    xs, ds = [], []
    for i in range(n - 1):
        p0, p1, m0, m1 = pts[i], pts[i + 1], tang[i], tang[i + 1]
        xs.append(_hermite(p0, m0, p1, m1, u))
        u2 = u * u
        ds.append(
            (6 * u2 - 6 * u) * p0
            + (3 * u2 - 4 * u + 1) * m0
            + (-6 * u2 + 6 * u) * p1
            + (3 * u2 - 2 * u) * m1
        )
    xs.append(pts[-1:])
    ds.append(tang[-1:])
    xz = np.concatenate(xs)
    d = np.concatenate(ds)
    if np.any(np.linalg.norm(d, axis=1) < 1e-6):
        return None
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xz, axis=0), axis=1))])
    head = np.rad2deg(np.unwrap(np.arctan2(d[:, 0], d[:, 1])))
    curv = np.abs(np.diff(np.radians(head))) / np.maximum(np.diff(s), 1e-9)
    if np.any(curv > _MAX_CURVATURE):
        return None
    return s, xz, head


# -- states and frames -----------------------------------------------------------------------------
@dataclass
class SequenceState:
    """Where everyone present is at one frame time, before rendering.

    Attributes:
        index: frame number; time_s: ``index / fps``, seconds.
        track_ids: (K,) int64 identity of each person present (in the room,
            in view or not).
        actions: K action names (``"walking"`` while walking or turning to walk).
        params: joint angles, degrees, as :func:`~rposelib.synth.poses.sample_pose_params`
            returns them for K people.
        bodies: the K people's anthropometry.
        positions: (K, 3) room-frame floor points under the body origin (between the hips).
        yaw_deg: (K,) yaw, degrees (0 = facing the camera).
        joints_room: (K, J, 3) float64 joints, room frame (``Y`` up, floor at 0).
        speed: (K,) current walking speed, m/s (0 when standing).
        rotation: (3, 3) room -> camera rotation; cam_pos: (3,) camera position, metres.
    """

    index: int
    time_s: float
    track_ids: np.ndarray
    actions: list[str]
    params: dict
    bodies: BodyShape
    positions: np.ndarray
    yaw_deg: np.ndarray
    joints_room: np.ndarray
    speed: np.ndarray
    rotation: np.ndarray
    cam_pos: np.ndarray
    _prims: object = None

    @property
    def num_people(self) -> int:
        return len(self.actions)

    def joints_camera(self) -> np.ndarray:
        """(K, J, 3) float64 joints in the camera frame, metres (OpenCV axes)."""
        return (self.joints_room - self.cam_pos) @ self.rotation.T


def _state(planner: _Planner, index: int, fps: float) -> SequenceState:
    t = index / fps
    spec = planner.stage.spec
    planner.ensure(t)
    alive = planner.alive(t)
    K = len(alive)
    if K == 0:
        empty = BodyShape(
            np.zeros(0), np.zeros(0), np.zeros((0, len(sk.ITOP_MEAN_LIMB_LENGTHS))), np.zeros(0)
        )
        params = {k: np.zeros((0, 2) if k in _SIDED else (0,)) for k in ANGLE_LIMITS}
        params["flat"] = np.zeros((0, 2))
        return SequenceState(index, t, np.zeros(0, np.int64), [], params, empty,
                             np.zeros((0, 3)), np.zeros(0), np.zeros((0, sk.NUM_JOINTS, 3)),
                             np.zeros(0), spec.rotation, spec.cam_pos)  # fmt: skip
    poses, xz, yaw, speed = [], np.zeros((K, 2)), np.zeros(K), np.zeros(K)
    for i, (tr, seg) in enumerate(alive):
        poses.append(seg.pose(t, tr.neutral, tr))
        p, y = seg.where(np.array([t]))
        xz[i], yaw[i] = p[0], y[0]
        if seg.walking:
            speed[i] = seg.speed * float(seg._progress(np.array(t))[1])
    params = _stack(poses)
    bodies = BodyShape(
        stature=np.concatenate([tr.body.stature for tr, _ in alive]),
        build=np.concatenate([tr.body.build for tr, _ in alive]),
        lengths=np.concatenate([tr.body.lengths for tr, _ in alive]),
        scale=np.concatenate([tr.body.scale for tr, _ in alive]),
    )
    joints, frames = forward_kinematics(params, bodies)
    prims = body_primitives(joints, frames, bodies)
    low = lowest_points(prims, K)
    # standing people keep their feet where they are; walking ones are carried by the gait
    standing = np.array([not seg.walking for _, seg in alive])
    off = np.where(
        standing[:, None],
        _feet_anchor(joints) - np.stack([tr.neutral_anchor for tr, _ in alive]),
        0,
    )
    R_yaw = _rot(1, yaw)
    off_room = np.einsum("pij,pj->pi", R_yaw, np.stack([off[:, 0], np.zeros(K), off[:, 1]], -1))
    positions = np.stack([xz[:, 0] - off_room[:, 0], np.zeros(K), xz[:, 1] - off_room[:, 2]], -1)
    t_room = positions + np.stack([np.zeros(K), -low, np.zeros(K)], -1)
    joints_room = np.einsum("pij,pkj->pki", R_yaw, joints) + t_room[:, None, :]
    return SequenceState(
        index=index,
        time_s=t,
        track_ids=np.array([tr.pid for tr, _ in alive], dtype=np.int64),
        actions=[seg.action for _, seg in alive],
        params=params,
        bodies=bodies,
        positions=positions,
        yaw_deg=_wrap(yaw),
        joints_room=joints_room,
        speed=speed,
        rotation=spec.rotation,
        cam_pos=spec.cam_pos,
        _prims=(prims, R_yaw, t_room),
    )


def check_sequence_args(preset: str, n_frames: int, seed: int, fps: float | None = None) -> float:
    """Check the arguments of a sequence; returns the frame rate it will use.

    Raises:
        ConfigError: unknown preset, or one without sequences.
        ValueRangeError: ``n_frames < 1``, ``fps <= 0`` or a bad seed.
    """
    return _check_args(preset, n_frames, seed, fps)[1]


def _check_args(
    preset: str, n_frames: int, seed: int, fps: float | None
) -> tuple[ScenePreset, float]:
    pre = get_preset(preset)
    if pre.name not in SEQUENCE_PRESETS:
        raise ConfigError(
            f"preset {preset!r} has no sequences: only the first-world presets "
            f"{list(SEQUENCE_PRESETS)} do (the realistic world renders single frames, "
            "see rposelib.synth.generate.make_frame)"
        )
    if isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)):
        raise ValueRangeError(f"n_frames must be an integer, got {n_frames!r}")
    if n_frames < 1:
        raise ValueRangeError(f"n_frames must be >= 1, got {n_frames}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueRangeError(f"seed must be a non-negative integer, got {seed!r}")
    if fps is None:
        fps = SENSOR_FPS[pre.name]
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        raise ValueRangeError(
            f"fps must be a positive number of frames per second, got {fps!r}"
        ) from None
    if not (math.isfinite(fps) and fps > 0):
        raise ValueRangeError(f"fps must be a positive number of frames per second, got {fps!r}")
    return pre, fps


def _setup(
    pre: ScenePreset, seed: int, people: tuple[int, int] | None
) -> tuple[_Planner, SceneSpec]:
    pre = _with_people(pre, people)
    spec = sample_scene(
        pre, np.random.default_rng([int(seed), _TAG, SEQUENCE_PRESETS.index(pre.name), 0])
    )
    stage, spec = _make_stage(pre, spec)
    return _Planner(pre, stage, int(seed)), spec


def iter_states(
    preset: str,
    n_frames: int,
    seed: int,
    *,
    fps: float | None = None,
    people: tuple[int, int] | None = None,
) -> Iterator[SequenceState]:
    """The people of frames ``0 .. n_frames - 1`` of a sequence, without rendering.

    Cheap (no ray casting, no sensor model): for looking at trajectories,
    identities and poses of long sequences. Frame ``i`` of
    :func:`iter_sequence` with the same arguments shows exactly these people.

    Args: as :func:`generate_sequence`.

    Yields:
        One :class:`SequenceState` per frame.
    """
    pre, fps = _check_args(preset, n_frames, seed, fps)
    planner, _ = _setup(pre, seed, people)
    for i in range(int(n_frames)):
        yield _state(planner, i, fps)


def sequence_states(
    preset: str,
    n_frames: int,
    seed: int,
    *,
    fps: float | None = None,
    people: tuple[int, int] | None = None,
) -> list[SequenceState]:
    """:func:`iter_states` as a list."""
    return list(iter_states(preset, n_frames, seed, fps=fps, people=people))


def iter_sequence(
    preset: str,
    n_frames: int,
    seed: int,
    *,
    fps: float | None = None,
    people: tuple[int, int] | None = None,
    progress: bool = False,
) -> Iterator[Frame]:
    """Yield the frames of a sequence one by one (see :func:`generate_sequence`).

    Only the current frame is held in memory, so long sequences can be streamed
    to shards.
    """
    pre, fps = _check_args(preset, n_frames, seed, fps)
    planner, spec = _setup(pre, seed, people)
    cam = pre.camera
    bg = render_background(cam, spec.planes, spec.spheres, spec.boxes, spec.rotation, spec.cam_pos)
    n_slots = len(planner.slot_end)
    it = range(int(n_frames))
    if progress:
        it = tqdm(it, desc=f"sequence {preset}", unit="frame")
    for i in it:
        state = _state(planner, i, fps)
        yield _render(pre, spec, bg, state, int(seed), i, fps, n_slots)


def _render(
    pre: ScenePreset,
    spec: SceneSpec,
    bg: np.ndarray,
    state: SequenceState,
    seed: int,
    index: int,
    fps: float,
    n_slots: int,
) -> Frame:
    """Ray cast, visibility and sensor model of one state (the steps of ``make_frame``)."""
    cam = pre.camera
    K = state.num_people
    R, C = spec.rotation, spec.cam_pos
    if K:
        prims, R_yaw, t_room = state._prims
        R_total = R[None] @ R_yaw  # body -> camera
        t_total = (t_room - C) @ R.T
        body = np.einsum("pji,pkj->pki", R_yaw, state.joints_room - t_room[:, None])
        joints_cam = np.einsum("pij,pkj->pki", R_total, body) + t_total[:, None]
        cam_prims = prims.transformed(R_total, t_total)
        verts, tris, owner = primitive_mesh(cam_prims)
        # people are planned to stay in front of the camera; a body that would
        # reach behind it (it never should) is not drawn
        zmin = np.full(K, np.inf)
        np.minimum.at(zmin, np.repeat(cam_prims.owner, MESH_GROUP), verts[:, 2])
        drawn = zmin > 0.05
    else:
        joints_cam = np.zeros((0, sk.NUM_JOINTS, 3))
        drawn = np.zeros(0, dtype=bool)
    idx = np.flatnonzero(drawn)
    if idx.size == K and K:
        pd, po = render_meshes(cam, verts, tris, owner, group_size=MESH_GROUP)
    elif idx.size:
        keep = drawn[cam_prims.owner]
        remap = np.full(K, -1)
        remap[idx] = np.arange(idx.size)
        sub = replace(
            cam_prims,
            centre=cam_prims.centre[keep],
            rotation=cam_prims.rotation[keep],
            half_length=cam_prims.half_length[keep],
            radii=cam_prims.radii[keep],
            owner=remap[cam_prims.owner[keep]],
            joint=cam_prims.joint[keep],
        )
        verts, tris, owner = primitive_mesh(sub)
        pd, po = render_meshes(cam, verts, tris, owner, group_size=MESH_GROUP)
    else:
        pd = np.full(cam.shape, np.inf, dtype=np.float32)
        po = np.full(cam.shape, -1, dtype=np.int16)
    clean, instance = render_scene(cam, bg, pd, po)
    jc = joints_cam[idx]
    if idx.size:
        uv, _ = cam.project(jc)
        radii = joint_radii(_take(state.bodies, idx))
        vis = compute_visibility(jc, uv, radii, clean, instance)
    else:
        uv = np.zeros((0, sk.NUM_JOINTS, 2), np.float32)
        vis = np.zeros((0, sk.NUM_JOINTS), bool)
    rng = np.random.default_rng([seed, _TAG, SEQUENCE_PRESETS.index(pre.name), 1, index])
    depth = pre.sensor.apply(clean, rng, cam.fx)
    H, W = cam.shape
    ui = np.floor(uv[..., 0] + 0.5)
    vi = np.floor(uv[..., 1] + 0.5)
    inside = (ui >= 0) & (ui < W) & (vi >= 0) & (vi < H)
    listed = np.flatnonzero(inside.any(axis=1))
    people = [
        Person(
            joints3d=jc[r].astype(np.float32),
            joints2d=uv[r],
            visible=vis[r],
            mask=instance == r + 1,
            person_id=int(state.track_ids[idx[r]]),
        )
        for r in listed
    ]
    sel = idx[listed]
    meta = {
        "source": "synth",
        "preset": pre.name,
        "seed": seed,
        "index": index,
        "sequence": True,
        "fps": fps,
        "time_s": state.time_s,
        "track_ids": [int(state.track_ids[k]) for k in sel],
        "actions": [state.actions[k] for k in sel],
        "yaw_deg": [round(float(state.yaw_deg[k]), 2) for k in sel],
        "distance_m": [round(float(np.hypot(*state.positions[k, [0, 2]])), 4) for k in sel],
        "speed_mps": [round(float(state.speed[k]), 3) for k in sel],
        "stature_m": [round(float(state.bodies.stature[k]), 4) for k in sel],
        "build": [round(float(state.bodies.build[k]), 4) for k in sel],
        "present_ids": [int(v) for v in state.track_ids],
        "slots": n_slots,
        "camera_height_m": round(float(C[1]), 4),
        "camera_tilt_deg": round(float(spec.tilt_deg), 3),
    }
    return Frame(depth=depth, camera=cam, people=people, meta=meta)


def _take(b: BodyShape, idx: np.ndarray) -> BodyShape:
    return BodyShape(b.stature[idx], b.build[idx], b.lengths[idx], b.scale[idx])


def generate_sequence(
    preset: str,
    n_frames: int,
    seed: int,
    *,
    fps: float | None = None,
    people: tuple[int, int] | None = None,
    progress: bool = False,
) -> list[Frame]:
    """Render a synthetic sequence: the same people moving through one scene.

    Args:
        preset: a preset of :data:`SEQUENCE_PRESETS` (``"itop"``: one person at
            a time in front of an Asus Xtion; ``"panoptic"``: 2-5 people in the
            dome at a Kinect v2).
        n_frames: number of frames, >= 1.
        seed: non-negative integer; the same seed gives byte-identical frames,
            and frame ``i`` does not depend on ``n_frames``.
        fps: frames per second (default :data:`SENSOR_FPS` of the preset, 30);
            the motion is planned in seconds, so ``fps`` only samples it.
        people: ``(min, max)`` number of people (slots) instead of the preset's.
        progress: show a tqdm progress bar.

    Returns:
        ``n_frames`` :class:`~rposelib.frames.Frame` in time order: depth (H, W)
        float32 metres (0 = no reading), the preset's camera, one
        :class:`~rposelib.frames.Person` per person with at least one joint
        inside the image (``person_id`` = track identity) and ``meta`` with
        ``source, preset, seed, index, sequence=True, fps, time_s, track_ids,
        actions, yaw_deg, distance_m, speed_mps, stature_m, build,
        present_ids, slots, camera_height_m, camera_tilt_deg``.

    Raises:
        ConfigError: unknown preset, or one without sequences.
        ValueRangeError: ``n_frames < 1``, ``fps <= 0``, a bad seed or ``people``.
    """
    return list(iter_sequence(preset, n_frames, seed, fps=fps, people=people, progress=progress))
