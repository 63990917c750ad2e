"""Stand-in predictions: ground truth plus noise (NOT the output of any model).

Notebook 06 and the viewer tests need predicted skeletons before (or without)
the trained pipeline. :func:`fake_predictions` perturbs the ground-truth joints
with seeded Gaussian noise whose size varies between people and grows towards
the extremities, so that error colouring and "worst N" selection have
something to show. Never report numbers computed from these as results.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rposelib.errors import ValueRangeError
from rposelib.frames import Frame
from rposelib.skeleton import (
    L_ELBOW,
    L_FOOT,
    L_HAND,
    L_KNEE,
    NUM_JOINTS,
    R_ELBOW,
    R_FOOT,
    R_HAND,
    R_KNEE,
)

__all__ = ["fake_predictions", "JOINT_NOISE_WEIGHTS"]

#: Relative noise per joint: hands and feet x2, elbows and knees x1.5, others x1.
JOINT_NOISE_WEIGHTS: np.ndarray = np.ones(NUM_JOINTS, dtype=np.float32)
JOINT_NOISE_WEIGHTS[[R_ELBOW, L_ELBOW, R_KNEE, L_KNEE]] = 1.5
JOINT_NOISE_WEIGHTS[[R_HAND, L_HAND, R_FOOT, L_FOOT]] = 2.0


def fake_predictions(
    frames: Sequence[Frame],
    noise_cm: float = 5.0,
    seed: int = 0,
    person_spread: float = 0.5,
    miss_rate: float = 0.0,
) -> list[np.ndarray]:
    """Ground truth plus noise, standing in for a pose estimator's output.

    Each joint moves by isotropic Gaussian noise with per-axis standard
    deviation ``noise_cm / sqrt(3) * w_j * s_p`` centimetres, so that its mean
    squared 3D error is ``(noise_cm * w_j * s_p)^2``; ``w_j`` is
    :data:`JOINT_NOISE_WEIGHTS` and ``s_p`` a per-person scale drawn from a
    log-normal with ``sigma = person_spread`` (some people come out much worse
    than others). With ``miss_rate > 0`` that fraction of joints is NaN
    (a missing prediction).

    Args:
        frames: the frames whose ground truth is perturbed.
        noise_cm: RMS 3D error of a trunk joint of a typical person, cm (>= 0).
        seed: random seed; the same seed gives the same predictions.
        person_spread: log-normal sigma of the per-person scale (0: all equal).
        miss_rate: fraction of joints replaced by NaN, in [0, 1).

    Returns:
        One (P_i, J, 3) float32 array per frame, metres, camera frame, aligned
        with ``frames[i].people``.
    """
    if not noise_cm >= 0:
        raise ValueRangeError(f"noise_cm must be >= 0 cm, got {noise_cm}")
    if not 0 <= miss_rate < 1:
        raise ValueRangeError(f"miss_rate must be in [0, 1), got {miss_rate}")
    if not person_spread >= 0:
        raise ValueRangeError(f"person_spread must be >= 0, got {person_spread}")
    rng = np.random.default_rng(seed)
    out: list[np.ndarray] = []
    for frame in frames:
        gt = frame.joints3d()
        p = len(gt)
        scale = rng.lognormal(0.0, person_spread, size=(p, 1, 1)) if person_spread else 1.0
        sigma = noise_cm / 100.0 / np.sqrt(3.0) * JOINT_NOISE_WEIGHTS[None, :, None] * scale
        pred = gt + rng.normal(size=gt.shape) * sigma
        if miss_rate > 0:
            pred[rng.random((p, NUM_JOINTS)) < miss_rate] = np.nan
        out.append(pred.astype(np.float32))
    return out
