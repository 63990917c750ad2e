"""2D pose metrics: precision / recall over a range of radii and the maximum F-score.

The protocol of Martinez-Gonzalez et al. (IROS 2018), used by the paper for
its 2D detectors:

1. In every frame, predicted people are matched one-to-one to ground-truth
   people (Hungarian assignment, :func:`match_people_2d`) on the mean
   normalised distance of the joints both have; pairs farther than ``gate``
   (in units of the ground-truth height) are not matched.
2. A predicted joint with score ``>= t`` is a **true positive** at radius
   ``r`` when it belongs to a matched person and lies within ``r · h`` pixels
   of that person's ground-truth joint, ``h`` being the height of the
   ground-truth bounding box; otherwise it is a **false positive**. Every
   labelled ground-truth joint not hit by a true positive is a **false
   negative**.
3. Precision and recall are computed over all joints and frames for each
   radius in ``radii`` (fractions of ``h``) and averaged over the radii; the
   score threshold ``t`` sweeps the precision/recall curve and the summary is
   the **maximum F-score** ``max_t 2PR / (P + R)``.

Choices the paper leaves open (documented here, used everywhere):

- ``h`` is the height of the box around the person's *labelled-or-not valid*
  ground-truth joints (head centre to lowest foot for a standing person),
  floored at 1 pixel.
- The radii are ``0.05, 0.075, 0.10, 0.125, 0.15`` × ``h`` (10 % on average,
  about a head's half-height).
- Unlabelled ground-truth joints (occluded joints under the "visible" rule of
  :mod:`rposelib.pose2d.targets`, or joints without a label) are *don't care*:
  a prediction there is neither a true nor a false positive.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from rposelib.errors import ShapeError, describe_array
from rposelib.frames import label_mask
from rposelib.skeleton import JOINT_NAMES, NUM_JOINTS

__all__ = [
    "DEFAULT_RADII",
    "Pose2DReport",
    "bbox_heights",
    "match_people_2d",
    "evaluate_2d",
    "evaluate_2d_frames",
]

#: Radii of the protocol, fractions of the ground-truth bounding-box height.
DEFAULT_RADII: tuple[float, ...] = (0.05, 0.075, 0.10, 0.125, 0.15)
#: Score thresholds swept for the precision/recall curve (0 means "score > 0").
DEFAULT_THRESHOLDS: np.ndarray = np.round(np.linspace(0.0, 0.99, 100), 4)


@dataclass
class Pose2DReport:
    """Result of :func:`evaluate_2d`.

    Attributes:
        thresholds: (T,) score thresholds.
        radii: (R,) radii, fractions of the ground-truth height.
        precision, recall, fscore: (T,) averaged over radii.
        precision_by_radius, recall_by_radius: (R, T).
        max_fscore: maximum of ``fscore``.
        best_threshold: the threshold where it is reached.
        per_joint_fscore: (J,) F-score of each joint at ``best_threshold``.
        n_frames, n_gt_people, n_pred_people, n_matched: counts.
        n_gt_joints: labelled ground-truth joints (the recall denominator).
    """

    thresholds: np.ndarray
    radii: np.ndarray
    precision: np.ndarray
    recall: np.ndarray
    fscore: np.ndarray
    precision_by_radius: np.ndarray
    recall_by_radius: np.ndarray
    max_fscore: float
    best_threshold: float
    per_joint_fscore: np.ndarray
    n_frames: int = 0
    n_gt_people: int = 0
    n_pred_people: int = 0
    n_matched: int = 0
    n_gt_joints: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> str:
        """One line: max F-score, P and R at the best threshold, counts."""
        i = int(np.argmax(self.fscore))
        return (
            f"max F = {self.max_fscore:.3f} (P {self.precision[i]:.3f}, R {self.recall[i]:.3f} "
            f"at score >= {self.best_threshold:.2f}); {self.n_frames} frames, "
            f"{self.n_matched}/{self.n_gt_people} people matched, "
            f"{self.n_pred_people - self.n_matched} unmatched predictions"
        )

    def per_joint_table(self) -> str:
        """Markdown table of the per-joint F-score at the best threshold."""
        head = "| joint | F |\n|---|---|\n"
        return head + "\n".join(
            f"| {n} | {f:.3f} |" for n, f in zip(JOINT_NAMES, self.per_joint_fscore, strict=True)
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python summary (for JSON and checkpoints)."""
        return {
            "max_fscore": float(self.max_fscore),
            "best_threshold": float(self.best_threshold),
            "radii": [float(r) for r in self.radii],
            "per_joint_fscore": [float(f) for f in self.per_joint_fscore],
            "n_frames": self.n_frames,
            "n_gt_people": self.n_gt_people,
            "n_pred_people": self.n_pred_people,
            "n_matched": self.n_matched,
            "n_gt_joints": self.n_gt_joints,
        }


def bbox_heights(joints2d: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Height of each ground-truth person's joint bounding box.

    Args:
        joints2d: (G, J, 2) pixels.
        valid: (G, J) bool, the joints with a label (default all).

    Returns:
        (G,) float64 pixels, at least 1.
    """
    joints2d = np.asarray(joints2d, dtype=np.float64)
    if joints2d.ndim != 3 or joints2d.shape[1:] != (NUM_JOINTS, 2):
        raise ShapeError(f"joints2d has {describe_array(joints2d)}, expected (G, J, 2) pixels")
    if valid is None:
        valid = np.ones(joints2d.shape[:2], dtype=bool)
    v = joints2d[..., 1]
    top = np.where(valid, v, np.inf).min(axis=1)
    bottom = np.where(valid, v, -np.inf).max(axis=1)
    h = np.where(np.isfinite(top) & np.isfinite(bottom), bottom - top, 0.0)
    return np.maximum(h, 1.0)


def _check_frame(
    pred: np.ndarray, gt: np.ndarray, mask: np.ndarray, i: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pred = np.asarray(pred, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    mask = np.asarray(mask, dtype=bool)
    if pred.ndim != 3 or pred.shape[1:] != (NUM_JOINTS, 3):
        raise ShapeError(
            f"frame {i}: predictions have {describe_array(pred)}, expected (P, J, 3) u, v, score"
        )
    if gt.ndim != 3 or gt.shape[1:] != (NUM_JOINTS, 2):
        raise ShapeError(
            f"frame {i}: ground truth has {describe_array(gt)}, expected (G, J, 2) pixels"
        )
    if mask.shape != gt.shape[:2]:
        raise ShapeError(
            f"frame {i}: ground-truth mask has {describe_array(mask)}, expected {gt.shape[:2]}"
        )
    return pred, gt, mask


def _normalised_dist(pred: np.ndarray, gt: np.ndarray, heights: np.ndarray) -> np.ndarray:
    """(P, G, J) distance of predicted to ground-truth joints over the GT height."""
    d = np.linalg.norm(pred[:, None, :, :2] - gt[None, :, :, :2], axis=-1)
    return d / heights[None, :, None]


def match_people_2d(
    pred: np.ndarray,
    gt: np.ndarray,
    gt_mask: np.ndarray,
    heights: np.ndarray | None = None,
    gate: float = 0.5,
) -> np.ndarray:
    """One-to-one matching of predicted to ground-truth people in one frame.

    Args:
        pred: (P, J, 3) u, v pixels, score (0 = not detected).
        gt: (G, J, 2) pixels.
        gt_mask: (G, J) bool labelled ground-truth joints.
        heights: (G,) ground-truth heights (default :func:`bbox_heights` of ``gt``).
        gate: largest accepted mean normalised distance.

    Returns:
        (M, 2) int64 pairs ``(pred index, gt index)``.
    """
    pred, gt, gt_mask = _check_frame(pred, gt, gt_mask, 0)
    if len(pred) == 0 or len(gt) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if heights is None:
        heights = bbox_heights(gt, gt_mask)
    dn = np.minimum(_normalised_dist(pred, gt, heights), 1.0)
    common = (pred[:, None, :, 2] > 0) & gt_mask[None]
    n = common.sum(-1)
    cost = np.where(n > 0, (dn * common).sum(-1) / np.maximum(n, 1), np.inf)
    big = 1e6
    rows, cols = linear_sum_assignment(np.where(np.isfinite(cost), cost, big))
    keep = cost[rows, cols] <= gate
    return np.stack([rows[keep], cols[keep]], axis=1).astype(np.int64)


def evaluate_2d(
    preds: Sequence[np.ndarray],
    gts: Sequence[np.ndarray],
    gt_masks: Sequence[np.ndarray],
    heights: Sequence[np.ndarray] | None = None,
    radii: Sequence[float] = DEFAULT_RADII,
    gate: float = 0.5,
    thresholds: np.ndarray | None = None,
) -> Pose2DReport:
    """The 2D protocol over a set of frames (see the module docstring).

    Args:
        preds: per frame (P_i, J, 3) u, v full-frame pixels, score in [0, 1].
        gts: per frame (G_i, J, 2) ground-truth pixels.
        gt_masks: per frame (G_i, J) bool, the labelled ground-truth joints.
        heights: per frame (G_i,) bounding-box heights (default from ``gts``,
            using all of ``gt_masks``' joints; pass them to use valid-but-occluded
            joints too).
        radii: fractions of the height.
        gate: people-matching gate (mean normalised distance).
        thresholds: score thresholds of the curve (default 0, 0.01, ..., 0.99).

    Returns:
        A :class:`Pose2DReport`.
    """
    if not (len(preds) == len(gts) == len(gt_masks)):
        raise ShapeError(
            f"got {len(preds)} prediction frames, {len(gts)} ground-truth frames and "
            f"{len(gt_masks)} masks; expected the same number"
        )
    radii_a = np.asarray(radii, dtype=np.float64)
    thr = DEFAULT_THRESHOLDS if thresholds is None else np.asarray(thresholds, dtype=np.float64)
    scores: list[np.ndarray] = []
    dists: list[np.ndarray] = []
    joints: list[np.ndarray] = []
    n_gt_joint = np.zeros(NUM_JOINTS, dtype=np.int64)
    n_gt_people = n_pred_people = n_matched = 0
    for i, (pred, gt, mask) in enumerate(zip(preds, gts, gt_masks, strict=True)):
        pred, gt, mask = _check_frame(pred, gt, mask, i)
        h = bbox_heights(gt, mask) if heights is None else np.asarray(heights[i], np.float64)
        n_gt_joint += mask.sum(axis=0)
        n_gt_people += len(gt)
        n_pred_people += len(pred)
        pairs = match_people_2d(pred, gt, mask, h, gate)
        n_matched += len(pairs)
        det = pred[..., 2] > 0  # (P, J)
        dn = np.full(pred.shape[:2], np.inf)  # FP unless matched
        care = det.copy()
        if len(pairs):
            p, g = pairs[:, 0], pairs[:, 1]
            d = np.linalg.norm(pred[p, :, :2] - gt[g], axis=-1) / h[g][:, None]
            dn[p] = np.where(mask[g], d, np.inf)
            care[p] &= mask[g]  # predictions on unlabelled GT joints: don't care
        jj = np.broadcast_to(np.arange(NUM_JOINTS), pred.shape[:2])
        scores.append(pred[..., 2][care])
        dists.append(dn[care])
        joints.append(jj[care])
    score = np.concatenate(scores) if scores else np.zeros(0)
    dist = np.concatenate(dists) if dists else np.zeros(0)
    joint = np.concatenate(joints) if joints else np.zeros(0, dtype=np.int64)

    def curves(sel: np.ndarray, n_gt: int) -> tuple[np.ndarray, np.ndarray]:
        s, d = score[sel], dist[sel]
        order = np.argsort(-s, kind="stable")
        s, d = s[order], d[order]
        # number of predictions with score >= t (t = 0 means score > 0)
        n_at = np.searchsorted(-s, -np.maximum(thr, 1e-12), side="right")
        hits = d[None, :] <= radii_a[:, None]  # (R, N)
        cum = np.concatenate([np.zeros((len(radii_a), 1)), np.cumsum(hits, axis=1)], axis=1)
        tp = cum[:, n_at]  # (R, T)
        prec = np.where(n_at > 0, tp / np.maximum(n_at, 1), 1.0)
        rec = tp / max(n_gt, 1)
        return prec, rec

    prec_r, rec_r = curves(np.ones(len(score), dtype=bool), int(n_gt_joint.sum()))
    prec, rec = prec_r.mean(0), rec_r.mean(0)
    f = np.where(prec + rec > 0, 2 * prec * rec / np.maximum(prec + rec, 1e-12), 0.0)
    best = int(np.argmax(f))
    per_joint = np.zeros(NUM_JOINTS)
    for j in range(NUM_JOINTS):
        pj, rj = curves(joint == j, int(n_gt_joint[j]))
        pj, rj = pj[:, best].mean(), rj[:, best].mean()
        per_joint[j] = 2 * pj * rj / (pj + rj) if pj + rj > 0 else 0.0
    return Pose2DReport(
        thresholds=thr,
        radii=radii_a,
        precision=prec,
        recall=rec,
        fscore=f,
        precision_by_radius=prec_r,
        recall_by_radius=rec_r,
        max_fscore=float(f[best]),
        best_threshold=float(thr[best]),
        per_joint_fscore=per_joint,
        n_frames=len(preds),
        n_gt_people=n_gt_people,
        n_pred_people=n_pred_people,
        n_matched=n_matched,
        n_gt_joints=int(n_gt_joint.sum()),
    )


def evaluate_2d_frames(
    preds: Sequence[np.ndarray],
    frames: Sequence[Any],
    label: str = "visible",
    **kwargs: Any,
) -> Pose2DReport:
    """:func:`evaluate_2d` against :class:`rposelib.frames.Frame` ground truth.

    Args:
        preds: per frame (P_i, J, 3) keypoints2d.
        frames: the frames (their people's ``joints2d``, ``valid``, ``visible``).
        label: which ground-truth joints are scored, ``"visible"`` (valid and
            visible, the default, as the detector is trained) or ``"valid"``.
        **kwargs: passed to :func:`evaluate_2d` (radii, gate, thresholds).

    The bounding-box height uses every valid joint, visible or not.
    """

    gts = [f.joints2d() for f in frames]
    masks = [label_mask(f, label) for f in frames]
    heights = [bbox_heights(f.joints2d(), f.valid()) for f in frames]
    return evaluate_2d(preds, gts, masks, heights=heights, **kwargs)
