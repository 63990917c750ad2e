"""Kinematic pose sampler: joint angles with limits, action families, forward kinematics.

A pose is a set of joint angles (degrees) per person. :func:`sample_pose_params`
draws them from *action families* similar to ITOP's and CMU Panoptic
Haggling's (standing, walking, waving, reaching, pointing, bending, squatting,
sitting-like, kicking, arms crossed, talking gestures), mirrored at random so
both sides act, then clips every angle to its anatomical limit
(:data:`ANGLE_LIMITS`). :func:`forward_kinematics` turns angles and a
:class:`~rposelib.synth.body.BodyShape` into the 15 joints in the body frame
(``x`` = the person's left, ``y`` = up, ``z`` = forward, origin between the
hips).

Angle conventions (degrees): ``*_flex`` > 0 moves a limb forward; ``*_abd`` > 0
moves it away from the midline; ``sh_introt`` > 0 turns the forearm towards the
midline; ``elbow``/``knee`` are flexions from straight; ``pel_pitch`` and
``chest_pitch`` > 0 lean forward. Per-side arrays have shape (P, 2) with
index 0 = right and 1 = left.
"""

from __future__ import annotations

import numpy as np

from rposelib import skeleton as sk
from rposelib.errors import ConfigError
from rposelib.synth.body import HIP_HALF_WIDTH, SHOULDER_DROP, BodyShape

__all__ = [
    "ACTIONS",
    "ANGLE_LIMITS",
    "sample_pose_params",
    "forward_kinematics",
]

#: The action families the sampler knows.
ACTIONS: tuple[str, ...] = (
    "standing",
    "walking",
    "waving",
    "reaching",
    "pointing",
    "bending",
    "squatting",
    "sitting",
    "kicking",
    "arms_crossed",
    "talking",
    "arms_out",
)

#: Anatomical limits (degrees) that every sampled angle is clipped to.
ANGLE_LIMITS: dict[str, tuple[float, float]] = {
    "pel_pitch": (-15.0, 85.0),
    "chest_pitch": (-15.0, 45.0),
    "chest_roll": (-25.0, 25.0),
    "chest_twist": (-40.0, 40.0),
    "head_pitch": (-40.0, 45.0),
    "head_yaw": (-60.0, 60.0),
    "sh_flex": (-50.0, 170.0),
    "sh_abd": (-5.0, 160.0),
    "sh_introt": (-70.0, 95.0),
    "elbow": (0.0, 150.0),
    "hip_flex": (-25.0, 125.0),
    "hip_abd": (-12.0, 45.0),
    "toe_out": (-10.0, 35.0),
    "knee": (0.0, 145.0),
}
_SCALAR = ("pel_pitch", "chest_pitch", "chest_roll", "chest_twist", "head_pitch", "head_yaw")
_SIDED = ("sh_flex", "sh_abd", "sh_introt", "elbow", "hip_flex", "hip_abd", "toe_out", "knee")
_R, _L = 0, 1


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _relaxed_arm(rng: np.random.Generator) -> dict[str, float]:
    return {
        "sh_flex": _u(rng, -10, 15),
        "sh_abd": _u(rng, 4, 18),
        "sh_introt": _u(rng, 0, 40),
        "elbow": _u(rng, 5, 30),
    }


def _standing_leg(rng: np.random.Generator) -> dict[str, float]:
    return {
        "hip_flex": _u(rng, -5, 8),
        "hip_abd": _u(rng, 0, 8),
        "toe_out": _u(rng, 0, 20),
        "knee": _u(rng, 0, 8),
        "flat": 1.0,
    }


def _sample_one(rng: np.random.Generator, action: str) -> dict:
    """Angles of one person doing ``action``; side 0 is the 'acting' side before mirroring."""
    body = {
        "pel_pitch": _u(rng, -3, 6),
        "chest_pitch": _u(rng, -5, 10),
        "chest_roll": _u(rng, -5, 5),
        "chest_twist": _u(rng, -10, 10),
        "head_pitch": _u(rng, -15, 20),
        "head_yaw": _u(rng, -30, 30),
    }
    arms = [_relaxed_arm(rng), _relaxed_arm(rng)]
    legs = [_standing_leg(rng), _standing_leg(rng)]
    if action == "standing":
        pass
    elif action == "walking":
        phase = _u(rng, 0, 2 * np.pi)
        amp = _u(rng, 15, 30)
        sw = np.sin(phase)
        for k, sg in ((0, 1.0), (1, -1.0)):
            legs[k]["hip_flex"] = sg * amp * sw
            legs[k]["knee"] = 5 + 50 * max(0.0, sg * np.sin(phase + 1.2))
            legs[k]["flat"] = 1.0 if sg * sw < 0.3 else 0.0
            arms[k]["sh_flex"] = -0.8 * sg * amp * sw + _u(rng, -5, 5)
            arms[k]["elbow"] = _u(rng, 10, 40)
        body["pel_pitch"] = _u(rng, 0, 8)
    elif action == "waving":
        arms[0] = {
            "sh_flex": _u(rng, 0, 50),
            "sh_abd": _u(rng, 70, 130),
            "sh_introt": _u(rng, -65, -25),
            "elbow": _u(rng, 40, 110),
        }
        if rng.random() < 0.25:  # both hands
            arms[1] = dict(arms[0])
            arms[1]["elbow"] = _u(rng, 40, 110)
    elif action == "reaching":
        for k in (0, 1) if rng.random() < 0.4 else (0,):
            arms[k] = {
                "sh_flex": _u(rng, 55, 125),
                "sh_abd": _u(rng, -5, 30),
                "sh_introt": _u(rng, -10, 20),
                "elbow": _u(rng, 0, 30),
            }
        body["chest_pitch"] = _u(rng, 0, 25)
    elif action == "pointing":
        arms[0] = {
            "sh_flex": _u(rng, 50, 100),
            "sh_abd": _u(rng, 0, 70),
            "sh_introt": _u(rng, -10, 10),
            "elbow": _u(rng, 0, 15),
        }
        body["head_yaw"] = _u(rng, -40, 5)
    elif action == "bending":
        body["pel_pitch"] = _u(rng, 30, 80)
        body["chest_pitch"] = _u(rng, 0, 20)
        hang = body["pel_pitch"] + body["chest_pitch"]
        for k in (0, 1):
            arms[k]["sh_flex"] = hang + _u(rng, -20, 10)
            arms[k]["elbow"] = _u(rng, 0, 40)
            legs[k]["knee"] = _u(rng, 0, 20)
            legs[k]["hip_flex"] = _u(rng, -8, 5)
        body["head_pitch"] = _u(rng, -30, 10)
    elif action == "squatting":
        body["pel_pitch"] = _u(rng, 15, 45)
        for k in (0, 1):
            legs[k]["hip_flex"] = _u(rng, 70, 105)
            legs[k]["knee"] = legs[k]["hip_flex"] + _u(rng, 15, 40)
            legs[k]["hip_abd"] = _u(rng, 5, 25)
            legs[k]["toe_out"] = _u(rng, 5, 30)
            arms[k]["sh_flex"] = _u(rng, 20, 90)
            arms[k]["elbow"] = _u(rng, 0, 70)
    elif action == "sitting":
        body["pel_pitch"] = _u(rng, -10, 12)
        for k in (0, 1):
            legs[k]["hip_flex"] = _u(rng, 70, 95)
            legs[k]["knee"] = legs[k]["hip_flex"] + _u(rng, -10, 15)
            legs[k]["hip_abd"] = _u(rng, 0, 20)
            arms[k]["sh_flex"] = _u(rng, 10, 45)
            arms[k]["elbow"] = _u(rng, 40, 95)
    elif action == "kicking":
        legs[0] = {
            "hip_flex": _u(rng, 30, 85),
            "hip_abd": _u(rng, 0, 15),
            "toe_out": _u(rng, -5, 10),
            "knee": _u(rng, 0, 50),
            "flat": 0.0,
        }
        legs[1]["hip_flex"] = _u(rng, -10, 5)
        for k in (0, 1):
            arms[k]["sh_abd"] = _u(rng, 20, 60)
            arms[k]["elbow"] = _u(rng, 10, 60)
        body["pel_pitch"] = _u(rng, -10, 5)
    elif action == "arms_crossed":
        for k in (0, 1):
            arms[k] = {
                "sh_flex": _u(rng, 10, 35),
                "sh_abd": _u(rng, 2, 15),
                "sh_introt": _u(rng, 65, 90),
                "elbow": _u(rng, 95, 130),
            }
    elif action == "talking":
        for k in (0, 1):
            arms[k] = {
                "sh_flex": _u(rng, 5, 45),
                "sh_abd": _u(rng, 5, 30),
                "sh_introt": _u(rng, 0, 45),
                "elbow": _u(rng, 50, 110),
            }
        body["head_yaw"] = _u(rng, -40, 40)
    elif action == "arms_out":
        # both arms held out from the body, as in ITOP's recordings (both real reference
        # frames show it): abducted in the frontal plane, elbows nearly straight
        for k in (0, 1):
            arms[k] = {
                "sh_flex": _u(rng, -10, 30),
                "sh_abd": _u(rng, 30, 90),
                "sh_introt": _u(rng, -20, 20),
                "elbow": _u(rng, 0, 35),
            }
    else:  # pragma: no cover - guarded by sample_pose_params
        raise ConfigError(f"unknown action {action!r}; expected one of {ACTIONS}")
    if rng.random() < 0.5:  # mirror: the acting side becomes the left one
        arms = arms[::-1]
        legs = legs[::-1]
        for key in ("chest_roll", "chest_twist", "head_yaw"):
            body[key] = -body[key]
    out = dict(body)
    for key in ("sh_flex", "sh_abd", "sh_introt", "elbow"):
        out[key] = [arms[0][key], arms[1][key]]
    for key in ("hip_flex", "hip_abd", "toe_out", "knee", "flat"):
        out[key] = [legs[0][key], legs[1][key]]
    return out


def sample_pose_params(
    rng: np.random.Generator, actions: list[str] | tuple[str, ...]
) -> dict[str, np.ndarray]:
    """Draw joint angles for one person per action.

    Args:
        rng: the random generator.
        actions: P action names from :data:`ACTIONS`.

    Returns:
        dict of angle arrays in degrees, clipped to :data:`ANGLE_LIMITS`:
        scalar angles (P,), per-side angles (P, 2) (0 = right, 1 = left), and
        ``flat`` (P, 2) float, 1 where the foot is planted flat.
    """
    for a in actions:
        if a not in ACTIONS:
            raise ConfigError(f"unknown action {a!r}; expected one of {ACTIONS}")
    people = [_sample_one(rng, a) for a in actions]
    out: dict[str, np.ndarray] = {}
    for key in (*_SCALAR, *_SIDED, "flat"):
        arr = np.asarray([p[key] for p in people], dtype=np.float64)
        if key in ANGLE_LIMITS:
            lo, hi = ANGLE_LIMITS[key]
            arr = np.clip(arr, lo, hi)
        out[key] = arr.reshape(len(people), *(() if key in _SCALAR else (2,)))
    return out


def _rot(axis: int, deg: np.ndarray) -> np.ndarray:
    """(P, 3, 3) rotations about a coordinate axis by ``deg`` degrees (right-hand rule)."""
    a = np.deg2rad(np.asarray(deg, dtype=np.float64))
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((*a.shape, 3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[..., axis, axis] = 1.0
    R[..., i, i] = c
    R[..., j, j] = c
    R[..., i, j] = -s
    R[..., j, i] = s
    return R


def _apply(R: np.ndarray, v) -> np.ndarray:
    return np.einsum("pij,j->pi", R, np.asarray(v, dtype=np.float64))


_DOWN = (0.0, -1.0, 0.0)


def forward_kinematics(
    params: dict[str, np.ndarray], shape: BodyShape
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Joints of P posed people in the body frame.

    The pelvis leans by ``pel_pitch``; the chest adds ``chest_pitch``, roll and
    twist; arms hang from the chest frame, legs from the upright (yaw-only)
    frame, so hip angles are measured against the vertical.

    Args:
        params: angles from :func:`sample_pose_params`.
        shape: the people's anthropometry (P people).

    Returns:
        joints: (P, J, 3) float64 metres, body frame (``x`` left, ``y`` up,
            ``z`` forward), origin between the hips.
        frames: ``pelvis``, ``chest``, ``head`` (P, 3, 3) rotations (columns =
            the part's left, up, forward axes) and ``foot_dir`` (P, 2, 3).
    """
    P = shape.num_people
    s = shape.scale
    J = np.zeros((P, sk.NUM_JOINTS, 3))
    L = shape.length
    hw = HIP_HALF_WIDTH * s
    th = np.sqrt(np.maximum(L("Torso-Hip") ** 2 - hw**2, 1e-6))
    sd = SHOULDER_DROP * s
    sw = np.sqrt(np.maximum(L("Neck-Shoulder") ** 2 - sd**2, 1e-6))

    R_pel = _rot(0, params["pel_pitch"])
    R_ch = (
        R_pel
        @ _rot(0, params["chest_pitch"])
        @ _rot(2, params["chest_roll"])
        @ _rot(1, params["chest_twist"])
    )
    R_head = R_ch @ _rot(1, params["head_yaw"]) @ _rot(0, params["head_pitch"])
    x_p, y_p = R_pel[:, :, 0], R_pel[:, :, 1]
    x_c, y_c = R_ch[:, :, 0], R_ch[:, :, 1]

    J[:, sk.R_HIP] = -hw[:, None] * x_p
    J[:, sk.L_HIP] = hw[:, None] * x_p
    J[:, sk.TORSO] = th[:, None] * y_p
    J[:, sk.NECK] = J[:, sk.TORSO] + L("Neck-Torso")[:, None] * y_c
    head_dir = _apply(R_head, (0.0, 1.0, 0.12))
    head_dir /= np.linalg.norm(head_dir, axis=-1, keepdims=True)
    J[:, sk.HEAD] = J[:, sk.NECK] + L("Neck-Head")[:, None] * head_dir
    foot_dir = np.zeros((P, 2, 3))
    sides = (
        (_R, -1.0, sk.R_SHOULDER, sk.R_ELBOW, sk.R_HAND, sk.R_HIP, sk.R_KNEE, sk.R_FOOT),
        (_L, 1.0, sk.L_SHOULDER, sk.L_ELBOW, sk.L_HAND, sk.L_HIP, sk.L_KNEE, sk.L_FOOT),
    )
    for k, sg, sh, el, ha, hp, kn, ft in sides:
        J[:, sh] = J[:, sk.NECK] + sg * sw[:, None] * x_c - sd[:, None] * y_c
        R_ua = (
            R_ch
            @ _rot(2, sg * params["sh_abd"][:, k])
            @ _rot(0, -params["sh_flex"][:, k])
            @ _rot(1, -sg * params["sh_introt"][:, k])
        )
        J[:, el] = J[:, sh] + L("Shoulder-Elbow")[:, None] * _apply(R_ua, _DOWN)
        R_fa = R_ua @ _rot(0, -params["elbow"][:, k])
        J[:, ha] = J[:, el] + L("Elbow-Hand")[:, None] * _apply(R_fa, _DOWN)

        R_leg = (
            _rot(2, sg * params["hip_abd"][:, k])
            @ _rot(0, -params["hip_flex"][:, k])
            @ _rot(1, sg * params["toe_out"][:, k])
        )
        J[:, kn] = J[:, hp] + L("Hip-Knee")[:, None] * _apply(R_leg, _DOWN)
        R_shin = R_leg @ _rot(0, params["knee"][:, k])
        J[:, ft] = J[:, kn] + L("Knee-Foot")[:, None] * _apply(R_shin, _DOWN)
        flat_dir = _apply(R_leg, (0.0, 0.0, 1.0))
        flat_dir[:, 1] = 0.0
        pointed = _apply(R_shin, (0.0, -0.35, 1.0))
        fdir = np.where(params["flat"][:, k, None] > 0.5, flat_dir, pointed)
        foot_dir[:, k] = fdir / np.linalg.norm(fdir, axis=-1, keepdims=True)
    frames = {"pelvis": R_pel, "chest": R_ch, "head": R_head, "foot_dir": foot_dir}
    return J, frames
