"""People from lifted landmarks: the acceptance rule, missed-joint fills, ``lift_people``.

Section II-B of the paper. After :func:`rposelib.pose3d.lifting.lift` has put
each detected landmark in 3D, a person is *accepted* when Neck, Torso and at
least :data:`MIN_TRUNK_JOINTS` of the shoulders and hips are available
(:func:`accept_people`). The joints an accepted person misses are then filled:
by the limb prior (:meth:`rposelib.pose3d.prior.LimbPrior.recover`, R-Pose and
R-Pose*) or by a constant dummy value (:func:`dummy_fill`, R-Pose⁻).
:func:`lift_people` does all three steps and is what the pairs, the regressor
and the pipeline call. :func:`simulate_missed` drops joints on purpose, to
study the fills (notebook 03).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rposelib.camera import Camera
from rposelib.errors import ConfigError, ShapeError, ValueRangeError, describe_array
from rposelib.pose3d.lifting import lift
from rposelib.pose3d.prior import LimbPrior
from rposelib.skeleton import JOINT_NAMES, NECK, NUM_JOINTS, SPINE_JOINTS, TORSO, TRUNK_JOINTS

__all__ = [
    "LiftedPeople",
    "accept_people",
    "dummy_fill",
    "lift_people",
    "simulate_missed",
    "DUMMY_VALUE",
    "RECOVERED_CONFIDENCE",
    "MIN_TRUNK_JOINTS",
    "LIMB_END_JOINTS",
]


#: The R-Pose⁻ dummy value: a missed joint is put at the camera origin
#: ``(0, 0, 0)``. This is what the authors' inference code produces for a
#: landmark that was not detected (its keypoint is ``(0, 0)`` with no depth,
#: which lifts to the origin), and it is what
#: :func:`rposelib.pose3d.lifting.lift` writes for
#: undetected joints. After standardisation it is a far-off, constant input
#: that the regressor can recognise as "missing", but the residual network
#: then has to regress the whole joint position, which is why R-Pose⁻ loses
#: accuracy when many joints are missed (multi-person scenes).
DUMMY_VALUE: float = 0.0

#: Confidence given to joints recovered by the limb prior in the R-Pose*
#: input (the paper's σ = 0.1).
RECOVERED_CONFIDENCE: float = 0.1

#: The acceptance rule needs Neck and Torso plus this many of the shoulders and hips.
MIN_TRUNK_JOINTS: int = 2
_TRUNK = np.asarray(TRUNK_JOINTS, np.int64)


@dataclass
class LiftedPeople:
    """Lifted, accepted and completed people of one frame (or a batch of frames).

    Attributes:
        points: (K, J, 3) float32 metres, camera frame, for the K accepted
            people; missed joints are filled (by the prior or the dummy value).
        indices: (K,) int64, the row of each accepted person in the input
            ``keypoints2d``.
        detected: (K, J) bool, the 2D landmark was detected (score > 0).
        depth_recovered: (K, J) bool, detected, depth taken from the neighbourhood.
        depth_failed: (K, J) bool, detected but no depth found (then filled as missed).
        recovered: (K, J) bool, missed joints (not detected, or no depth) that
            were filled: by the limb prior in ``mode="prior"``, by the dummy
            value in ``mode="dummy"``.
        confidence: (K, J) float32, the 2D score for lifted joints,
            :data:`RECOVERED_CONFIDENCE` for prior-recovered joints and 0 for
            dummy-filled ones (the 4th input column of R-Pose*).
        reasons: list of P entries, ``None`` for accepted people, else why the
            person was rejected.
        mode: ``"prior"`` or ``"dummy"``.
        frame_index: (K,) int64 frame of each accepted person (all 0 for one frame).
    """

    points: np.ndarray
    indices: np.ndarray
    detected: np.ndarray
    depth_recovered: np.ndarray
    depth_failed: np.ndarray
    recovered: np.ndarray
    confidence: np.ndarray
    reasons: list[str | None] = field(default_factory=list)
    mode: str = "prior"
    frame_index: np.ndarray | None = None

    @property
    def num_people(self) -> int:
        """Number K of accepted people."""
        return int(self.points.shape[0])

    @property
    def rejected(self) -> list[tuple[int, str]]:
        """``(input row, reason)`` of every rejected person."""
        return [(i, r) for i, r in enumerate(self.reasons) if r is not None]

    def features(self, with_confidence: bool = False) -> np.ndarray:
        """Regressor input: (K, J, 3) points, or (K, J, 4) with the confidence column."""
        if not with_confidence:
            return self.points
        return np.concatenate([self.points, self.confidence[..., None]], axis=-1).astype(np.float32)


def accept_people(detected: np.ndarray) -> tuple[np.ndarray, list[str | None]]:
    """The paper's rule: keep a person with Neck and Torso and at least two of the
    shoulders and hips.

    Args:
        detected: (P, J) bool, landmarks available (detected, and with depth
            when called after lifting).

    Returns:
        keep: (P,) bool.
        reasons: P entries, ``None`` for kept people, else a sentence naming
            what is missing, e.g. ``"missing Neck; only 1 of R_Shoulder, ... (needs 2)"``.
    """
    det = np.asarray(detected)
    if det.ndim != 2 or det.shape[1] != NUM_JOINTS or det.dtype != bool:
        raise ShapeError(f"detected has {describe_array(det)}, expected (P, {NUM_JOINTS}) bool")
    n_trunk = det[:, _TRUNK].sum(axis=1)
    keep = det[:, NECK] & det[:, TORSO] & (n_trunk >= MIN_TRUNK_JOINTS)
    reasons: list[str | None] = [None] * det.shape[0]
    if keep.all():
        return keep, reasons
    trunk_names = ", ".join(JOINT_NAMES[j] for j in TRUNK_JOINTS)
    for p in np.nonzero(~keep)[0]:
        parts = []
        if det[p].sum() == 0:
            reasons[p] = "no landmark detected"
            continue
        missing = [JOINT_NAMES[j] for j in (NECK, TORSO) if not det[p, j]]
        if missing:
            parts.append("missing " + " and ".join(missing))
        if n_trunk[p] < MIN_TRUNK_JOINTS:
            parts.append(f"only {int(n_trunk[p])} of {trunk_names} (needs {MIN_TRUNK_JOINTS})")
        reasons[p] = "; ".join(parts)
    return keep, reasons


def dummy_fill(
    points: np.ndarray, detected: np.ndarray, value: float = DUMMY_VALUE
) -> tuple[np.ndarray, np.ndarray]:
    """The R-Pose⁻ variant: missed joints get a constant dummy value.

    Args:
        points: (P, J, 3) metres; values at missed joints are ignored (may be NaN).
        detected: (P, J) bool, joints to keep.
        value: the dummy coordinate, default :data:`DUMMY_VALUE` = 0 (the
            camera origin, as the authors' code produces for missed landmarks).

    Returns:
        poses: (P, J, 3) float32 with missed joints at ``(value, value, value)``.
        filled: (P, J) bool, the joints that were filled (``~detected``).
    """
    pts = np.asarray(points)
    det = np.asarray(detected)
    if pts.ndim != 3 or pts.shape[-1] != 3 or det.shape != pts.shape[:2] or det.dtype != bool:
        raise ShapeError(
            f"points {describe_array(pts)} / detected {describe_array(det)}; expected "
            "(P, J, 3) and (P, J) bool"
        )
    if not math.isfinite(value):
        raise ValueRangeError(f"dummy value must be finite, got {value}")
    out = np.where(det[..., None], pts, np.float32(value)).astype(np.float32)
    if not np.isfinite(out).all():
        raise ValueRangeError("points contain NaN or inf at detected joints")
    return out, ~det


def lift_people(
    keypoints2d: np.ndarray,
    depth: np.ndarray,
    camera: Camera,
    prior: LimbPrior | None = None,
    mode: str = "prior",
    *,
    recovered_confidence: float = RECOVERED_CONFIDENCE,
    dummy_value: float = DUMMY_VALUE,
    **lift_kwargs,
) -> LiftedPeople:
    """Lift, apply the acceptance rule and fill missed joints: the regressor's input.

    A joint counts as *missed* when it was not detected in 2D or when no depth
    could be found for it (``depth_failed``). The acceptance rule is applied to
    the available joints; accepted people then get their missed joints filled.

    Args:
        keypoints2d: (P, J, 3) u, v, score (score 0 = not detected).
        depth: (H, W) float32 metres (or (F, H, W) with ``frame_index=`` in ``lift_kwargs``).
        camera: the depth camera.
        prior: the fitted limb prior; required for ``mode="prior"``.
        mode: ``"prior"`` (R-Pose / R-Pose*) or ``"dummy"`` (R-Pose⁻).
        recovered_confidence: confidence of prior-recovered joints (R-Pose*).
        dummy_value: the fill of ``mode="dummy"`` (see :data:`DUMMY_VALUE`).
        **lift_kwargs: passed to :func:`lift` (window, max_window, window_metres,
            max_gap, frame_index).

    Returns:
        :class:`LiftedPeople` for the accepted people, with the reasons for the rejected.
    """
    if mode not in ("prior", "dummy"):
        raise ConfigError(f"unknown lift_people mode {mode!r}; expected 'prior' or 'dummy'")
    if mode == "prior" and prior is None:
        raise ConfigError("lift_people(mode='prior') needs a fitted LimbPrior (prior=...)")
    res = lift(keypoints2d, depth, camera, **lift_kwargs)
    avail = res.available
    keep, reasons = accept_people(avail)
    everyone = bool(keep.all())
    if not everyone:
        for p in np.nonzero(~keep & res.detected.any(axis=1) & ~avail.any(axis=1))[0]:
            reasons[p] = "no valid depth on any detected landmark"
    idx = np.arange(keep.size, dtype=np.int64) if everyone else np.flatnonzero(keep)
    pts = res.points if everyone else res.points[idx]
    av = avail if everyone else avail[idx]
    if mode == "prior":
        pts, filled = prior.recover(pts, av)  # type: ignore[union-attr]
        filled_conf = recovered_confidence
    else:
        pts, filled = dummy_fill(pts, av, dummy_value)
        filled_conf = 0.0
    score = np.asarray(keypoints2d)[:, :, 2]
    score = score if everyone else score[idx]
    conf = np.where(av, score, np.float32(filled_conf) * filled).astype(np.float32)
    fi = lift_kwargs.get("frame_index")
    if fi is None:
        frame_index = np.zeros(idx.size, dtype=np.int64)
    else:
        frame_index = np.asarray(fi, np.int64) if everyone else np.asarray(fi, np.int64)[idx]
    return LiftedPeople(
        points=pts,
        indices=idx,
        detected=res.detected if everyone else res.detected[idx],
        depth_recovered=res.depth_recovered if everyone else res.depth_recovered[idx],
        depth_failed=res.depth_failed if everyone else res.depth_failed[idx],
        recovered=filled,
        confidence=conf,
        reasons=reasons,
        mode=mode,
        frame_index=frame_index,
    )


#: Joints that :func:`simulate_missed` drops at random by default: every joint but
#: the spine and the four trunk joints, so that people stay acceptable.
LIMB_END_JOINTS: tuple[int, ...] = tuple(
    j for j in range(NUM_JOINTS) if j not in (*SPINE_JOINTS, *TRUNK_JOINTS)
)


def simulate_missed(
    available: np.ndarray,
    mode: str = "random",
    *,
    n_missed: int = 3,
    visible: np.ndarray | None = None,
    joints: tuple[int, ...] = LIMB_END_JOINTS,
    seed: int = 0,
) -> np.ndarray:
    """Simulate missed detections.

    Args:
        available: (N, J) bool, joints present before the simulation.
        mode: ``"random"``: each person loses ``n_missed`` joints drawn
            uniformly from ``joints`` (fewer if fewer are available);
            ``"occlusion"``: the joints that are not ``visible`` are lost.
        n_missed: joints dropped per person in ``"random"`` mode.
        visible: (N, J) bool, required for ``"occlusion"``.
        joints: the joints that may be dropped in ``"random"`` mode.
        seed: random seed.

    Returns:
        (N, J) bool, the joints still detected.
    """
    av = np.asarray(available, bool)
    if av.ndim != 2 or av.shape[1] != NUM_JOINTS:
        raise ShapeError(f"available has {describe_array(av)}, expected (N, {NUM_JOINTS}) bool")
    if mode == "occlusion":
        if visible is None or np.asarray(visible).shape != av.shape:
            raise ShapeError(f"mode='occlusion' needs visible of shape {av.shape}")
        return av & np.asarray(visible, bool)
    if mode != "random":
        raise ValueRangeError(f"mode must be 'random' or 'occlusion', got {mode!r}")
    rng = np.random.default_rng(seed)
    pool = np.asarray(joints, np.int64)
    # a random priority per (person, candidate); unavailable candidates go last
    key = rng.random((av.shape[0], pool.size)) + ~av[:, pool] * 2.0
    order = np.argsort(key, axis=1)[:, : int(n_missed)]
    chosen = pool[order]
    ok = np.take_along_axis(av[:, pool], order, axis=1)
    out = av.copy()
    rows = np.repeat(np.arange(av.shape[0]), order.shape[1]).reshape(order.shape)
    out[rows[ok], chosen[ok]] = False
    return out
