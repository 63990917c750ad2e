"""Joint definitions per dataset: which 15 points a synthetic person is labelled with.

The kinematic skeleton of :func:`rposelib.synth.poses.forward_kinematics` is
anatomical: a head centre, a neck, a mid-spine torso joint, hip, knee and ankle
centres, a hand point just past the wrist. The two datasets we imitate do not
label the same points, and a model is scored against the dataset's labels, so
each preset of the realistic world labels its people the way its dataset does:

* **ITOP** (Haque et al., ECCV 2016; labels refined from a tracker on the
  Xtion's point cloud) labels the kinematic joints as they are: Torso is the
  middle of the spine (Neck-Torso ~ 0.24 m, Torso-Hip ~ 0.26 m), Head the centre
  of the head, Hands the hand.
* **CMU Panoptic** (Joo et al., ICCV 2015 / TPAMI 2017) triangulates a
  19-keypoint skeleton from its many cameras; :mod:`rposelib.datasets.panoptic`
  maps it to ITOP-15 with **Torso = BodyCenter** (the middle of the hips, so
  Neck-Torso ~ 0.50 m and Torso-Hip ~ 0.10 m), **Head = the midpoint of the
  ears** (lower and further back than the head centre) and **Hands = wrists**.
  Its people, as fitted by the official Residual Pose prior on real Panoptic
  poses (``official_stats/panoptic_stats``), also have shorter limbs than
  ITOP's labels: shoulders 0.16 m from the neck, upper arms 0.27 m, forearms
  (to the wrist) 0.23 m, thighs 0.37 m and shins 0.38 m.

A :class:`JointDefinition` holds both halves: the mean *kinematic* limb lengths
that the preset's bodies are drawn around (so the labelled limbs come out at
the dataset's means) and the map from kinematic joints to labels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rposelib import skeleton as sk
from rposelib.errors import ConfigError
from rposelib.synth.body import HIP_HALF_WIDTH

__all__ = [
    "JointDefinition",
    "JOINT_DEFINITIONS",
    "get_joint_definition",
    "PANOPTIC_LABEL_LIMB_LENGTHS",
]

#: Mean limb lengths of real CMU Panoptic labels (metres, after the ITOP-15
#: mapping of rposelib.datasets.panoptic), as fitted by the official Residual
#: Pose prior on Panoptic training poses; left and right averaged.
PANOPTIC_LABEL_LIMB_LENGTHS: dict[str, float] = {
    "Neck-Head": 0.192,
    "Neck-Torso": 0.497,
    "Torso-Hip": 0.102,
    "Hip-Knee": 0.374,
    "Knee-Foot": 0.381,
    "Neck-Shoulder": 0.158,
    "Shoulder-Elbow": 0.269,
    "Elbow-Hand": 0.230,
}

#: How far the ear midpoint lies below (along the head's up axis) and behind
#: the head centre, at body scale 1, metres (the external ear canal sits about
#: level with the lower orbit, behind the skull's centre).
EAR_DROP = 0.025
EAR_BACK = 0.012
#: Distance from the wrist back to the kinematic hand point at scale 1, metres
#: (the hand primitive of the bodies starts this far before the hand joint).
WRIST_OFFSET = 0.02


@dataclass(frozen=True)
class JointDefinition:
    """Where a dataset puts its 15 labels, and the anatomy its people have.

    Attributes:
        name: ``"itop"`` or ``"panoptic"``.
        kinematic_lengths: mean kinematic limb-family lengths (metres) that
            bodies are drawn around (keys of
            :data:`rposelib.skeleton.ITOP_MEAN_LIMB_LENGTHS`).
        torso: ``"spine"`` (the kinematic torso joint) or ``"body_center"``
            (the midpoint of the hips).
        head: ``"centre"`` or ``"ears"`` (the midpoint of the ears).
        hands: ``"hand"`` or ``"wrist"``.
    """

    name: str
    kinematic_lengths: dict[str, float]
    torso: str = "spine"
    head: str = "centre"
    hands: str = "hand"

    def labels(
        self, joints: np.ndarray, frames: dict[str, np.ndarray], scale: np.ndarray
    ) -> np.ndarray:
        """The dataset's 15 labels of posed kinematic skeletons.

        Args:
            joints: (P, 15, 3) kinematic joints, metres, body frame (x left, y up,
                z forward), from :func:`~rposelib.synth.poses.forward_kinematics`.
            frames: its ``frames`` (``head`` (P, 3, 3), columns left, up, forward).
            scale: (P,) body scale factors.

        Returns:
            (P, 15, 3) float64 labels, same frame.
        """
        J = np.array(joints, dtype=np.float64, copy=True)
        s = np.asarray(scale, dtype=np.float64)[:, None]
        if self.torso == "body_center":
            J[:, sk.TORSO] = (joints[:, sk.L_HIP] + joints[:, sk.R_HIP]) / 2
        if self.head == "ears":
            head = frames["head"]
            J[:, sk.HEAD] = joints[:, sk.HEAD] - s * (
                EAR_DROP * head[:, :, 1] + EAR_BACK * head[:, :, 2]
            )
        if self.hands == "wrist":
            for el, ha in ((sk.R_ELBOW, sk.R_HAND), (sk.L_ELBOW, sk.L_HAND)):
                fa = joints[:, ha] - joints[:, el]
                fa /= np.maximum(np.linalg.norm(fa, axis=-1, keepdims=True), 1e-9)
                J[:, ha] = joints[:, ha] - s * WRIST_OFFSET * fa
        return J


def _panoptic_kinematics() -> dict[str, float]:
    """Kinematic lengths whose Panoptic-style labels average to the real Panoptic means."""
    m = PANOPTIC_LABEL_LIMB_LENGTHS
    ear = float(np.hypot(EAR_DROP, EAR_BACK))
    # the neck-to-hip-centre distance is the spine plus the pelvis height; keep
    # ITOP's spine and make the pelvis part up the rest (the hips are HIP_HALF_WIDTH apart
    # from the centre, see rposelib.synth.body)
    spine = sk.ITOP_MEAN_LIMB_LENGTHS["Neck-Torso"]
    pelvis_height = m["Neck-Torso"] - spine
    return {
        "Neck-Head": m["Neck-Head"] + 0.8 * ear,  # the ear point lies below the head centre
        "Neck-Torso": spine,
        "Torso-Hip": float(np.hypot(pelvis_height, HIP_HALF_WIDTH)),
        "Hip-Knee": m["Hip-Knee"],
        "Knee-Foot": m["Knee-Foot"],
        "Neck-Shoulder": m["Neck-Shoulder"],
        "Shoulder-Elbow": m["Shoulder-Elbow"],
        "Elbow-Hand": m["Elbow-Hand"] + WRIST_OFFSET,
    }


JOINT_DEFINITIONS: dict[str, JointDefinition] = {
    "itop": JointDefinition("itop", dict(sk.ITOP_MEAN_LIMB_LENGTHS)),
    "panoptic": JointDefinition(
        "panoptic", _panoptic_kinematics(), torso="body_center", head="ears", hands="wrist"
    ),
}


def get_joint_definition(name: str) -> JointDefinition:
    """The joint definition called ``name`` (``"itop"`` or ``"panoptic"``).

    Raises:
        ConfigError: unknown name.
    """
    try:
        return JOINT_DEFINITIONS[name]
    except KeyError:
        raise ConfigError(
            f"unknown joint definition {name!r}; expected one of {sorted(JOINT_DEFINITIONS)}"
        ) from None
