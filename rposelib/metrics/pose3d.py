"""3D pose metrics: AP@k, MPJPE, per-part tables and multi-person matching.

The paper (Section IV) reports, per landmark, the average precision at 10 cm
(a prediction is correct when it lies within 10 cm of the ground truth) and the
mean per-joint position error in centimetres; mAP and mMPJPE average them over
the 15 landmarks (not over the 9 body-part rows of a table). Table 2 groups the
landmarks in body parts, left and right averaged (:data:`rposelib.skeleton.BODY_PARTS`).

AP@k here is a *hit rate over ground-truth joints*: the share of labelled joints
whose matched prediction lies within k. A ground-truth person nobody predicted
counts as misses; a false detection (a prediction matched to no one) does not
lower it, and is only counted (:class:`MultiPersonReport`). The readable versions
of the person matching and of AP@10cm, a few lines each, are built by hand in
notebook 05 (``notebooks/05_multi_person_evaluation.ipynb``, sections "Matching
predictions to people" and "AP@10cm by hand") and checked there against
:func:`match_people` and :meth:`PartTable.from_errors`.

Conventions:
    * poses are ``(N, J, 3)`` metres in the camera frame;
    * a *missing* prediction (a person or joint the method did not output) is
      NaN: it counts as a miss in AP and is left out of MPJPE (the number of
      such entries is kept in :attr:`PartTable.missing`);
    * ground-truth entries with ``valid == False`` are ignored by both.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from rposelib.errors import ShapeError, ValueRangeError, describe_array
from rposelib.skeleton import BODY_PART_NAMES, BODY_PARTS, JOINT_NAMES, NUM_JOINTS

__all__ = [
    "joint_errors",
    "offset_free_errors",
    "PartTable",
    "evaluate_poses",
    "Matching",
    "match_people",
    "MultiPersonReport",
    "evaluate_frames",
    "frame_errors",
    "part_means",
    "tables_to_markdown",
]


def _poses(a: np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1:] != (NUM_JOINTS, 3):
        raise ShapeError(
            f"{name} has {describe_array(np.asarray(a))}, expected (N, {NUM_JOINTS}, 3) metres"
        )
    return arr


def joint_errors(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Euclidean distance per joint.

    Args:
        pred: (N, J, 3) metres; NaN marks a missing prediction.
        gt: (N, J, 3) metres.

    Returns:
        (N, J) float64 metres (NaN where ``pred`` is missing).
    """
    p, g = _poses(pred, "pred"), _poses(gt, "gt")
    if p.shape != g.shape:
        raise ShapeError(f"pred has shape {p.shape} but gt has {g.shape}; expected equal shapes")
    if not np.all(np.isfinite(g)):
        raise ValueRangeError("gt contains NaN or inf; mark unlabelled joints with valid=False")
    return np.linalg.norm(p - g, axis=-1)


def offset_free_errors(
    pred: np.ndarray, gt: np.ndarray, valid: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint errors after removing each joint's mean offset from the predictions.

    When the labels' joint definitions differ from the model's (a tracker's hip
    or ankle is not where ITOP's annotators put it), part of every joint's error
    is a constant offset. Scoring ``pred - mean(pred - gt)`` shows what is left:
    how well the model follows the person. The offset is fitted on the same
    poses it is removed from, so report it beside the raw error, never instead.

    Args:
        pred: (N, J, 3) metres; NaN rows or joints are missing predictions.
        gt: (N, J, 3) metres.
        valid: (N, J) bool, ground-truth joints to use (default all).

    Returns:
        errors: (N, J) float64 metres (NaN where ``pred`` is missing).
        offsets: (J, 3) float64 metres, the mean of ``pred - gt`` per joint over the
            valid joints with a prediction (0 for a joint with none).
    """
    p, g = _poses(pred, "pred"), _poses(gt, "gt")
    if p.shape != g.shape:
        raise ShapeError(f"pred has shape {p.shape} but gt has {g.shape}; expected equal shapes")
    m = _mask(valid, len(g), "valid") & np.all(np.isfinite(p), axis=-1)
    d = np.where(m[..., None], p - g, 0.0)
    counts = m.sum(axis=0)
    offsets = d.sum(axis=0) / np.maximum(counts, 1)[:, None]
    return joint_errors(p - offsets[None], g), offsets


@dataclass
class PartTable:
    """Per-joint and per-part AP@k and MPJPE of one method.

    Attributes:
        ap: (J,) AP@threshold per joint, percent.
        mpjpe_cm: (J,) MPJPE per joint, centimetres (NaN when no joint was predicted).
        count: (J,) number of valid ground-truth joints evaluated.
        missing: (J,) how many of them had no prediction.
        threshold: the AP distance threshold, metres.
    """

    ap: np.ndarray
    mpjpe_cm: np.ndarray
    count: np.ndarray
    missing: np.ndarray
    threshold: float = 0.10

    @classmethod
    def from_errors(
        cls, errors: np.ndarray, valid: np.ndarray | None = None, threshold: float = 0.10
    ) -> PartTable:
        """Build the table from per-joint errors.

        AP per joint is ``100 * (valid joints with error < threshold) / (valid joints)``;
        a missing prediction (NaN) is a miss. This is the vectorised form of the
        per-frame loop written out in notebook 05 ("AP@10cm by hand").

        Args:
            errors: (N, J) metres, NaN = missing prediction.
            valid: (N, J) bool, ground truth present (default all).
            threshold: AP distance, metres.
        """
        err = np.asarray(errors, dtype=np.float64)
        if err.ndim != 2 or err.shape[1] != NUM_JOINTS:
            raise ShapeError(f"errors has {describe_array(err)}, expected (N, {NUM_JOINTS})")
        if not threshold > 0:
            raise ValueRangeError(f"threshold must be > 0 metres, got {threshold}")
        v = np.ones(err.shape, bool) if valid is None else np.asarray(valid, dtype=bool)
        if v.shape != err.shape:
            raise ShapeError(f"valid has shape {v.shape}, expected {err.shape}")
        predicted = np.isfinite(err) & v
        hit = predicted & (np.nan_to_num(err, nan=np.inf) < threshold)
        count = v.sum(0)
        with np.errstate(invalid="ignore", divide="ignore"):
            ap = 100.0 * hit.sum(0) / count
            mpjpe = 100.0 * np.where(predicted, np.nan_to_num(err), 0).sum(0) / predicted.sum(0)
        return cls(
            ap=ap,
            mpjpe_cm=mpjpe,
            count=count,
            missing=(v & ~predicted).sum(0),
            threshold=float(threshold),
        )

    # -- summaries -----------------------------------------------------------
    @property
    def mAP(self) -> float:  # noqa: N802 (the paper's name)
        """Mean AP over the landmarks, percent."""
        return float(np.nanmean(self.ap))

    @property
    def mMPJPE(self) -> float:  # noqa: N802
        """Mean MPJPE over the landmarks, centimetres."""
        return float(np.nanmean(self.mpjpe_cm))

    def ap_parts(self) -> dict[str, float]:
        """AP per body part (left and right averaged), percent."""
        return {n: float(np.nanmean(self.ap[list(js)])) for n, js in BODY_PARTS.items()}

    def mpjpe_parts(self) -> dict[str, float]:
        """MPJPE per body part (left and right averaged), centimetres."""
        return {n: float(np.nanmean(self.mpjpe_cm[list(js)])) for n, js in BODY_PARTS.items()}

    def rows(self) -> list[tuple[str, float, float]]:
        """``(part, AP %, MPJPE cm)`` rows, then ``("mean", mAP, mMPJPE)``."""
        ap, mp = self.ap_parts(), self.mpjpe_parts()
        return [(n, ap[n], mp[n]) for n in BODY_PART_NAMES] + [("mean", self.mAP, self.mMPJPE)]

    def joint_rows(self) -> list[tuple[str, float, float]]:
        """``(joint, AP %, MPJPE cm)`` for every landmark."""
        return [
            (JOINT_NAMES[j], float(self.ap[j]), float(self.mpjpe_cm[j])) for j in range(NUM_JOINTS)
        ]

    def to_markdown(self, title: str = "") -> str:
        """A markdown table of the per-part AP and MPJPE."""
        thr = round(self.threshold * 100)
        head = f"| part | AP@{thr}cm | MPJPE cm |\n|---|---|---|\n"
        body = "".join(f"| {n} | {a:.2f} | {m:.2f} |\n" for n, a, m in self.rows())
        return (f"**{title}**\n\n" if title else "") + head + body

    def as_dict(self) -> dict:
        """Plain-Python summary (for JSON reports)."""
        return {
            "threshold_m": self.threshold,
            "mAP": self.mAP,
            "mMPJPE_cm": self.mMPJPE,
            "ap_parts": self.ap_parts(),
            "mpjpe_parts_cm": self.mpjpe_parts(),
            "ap_joints": dict(zip(JOINT_NAMES, map(float, self.ap), strict=True)),
            "mpjpe_joints_cm": dict(zip(JOINT_NAMES, map(float, self.mpjpe_cm), strict=True)),
            "count": int(self.count.sum()),
            "missing": int(self.missing.sum()),
        }


def evaluate_poses(
    pred: np.ndarray,
    gt: np.ndarray,
    valid: np.ndarray | None = None,
    threshold: float = 0.10,
) -> PartTable:
    """AP@threshold and MPJPE of paired poses (one prediction per ground truth).

    Args:
        pred: (N, J, 3) metres; NaN rows or joints are missing predictions.
        gt: (N, J, 3) metres.
        valid: (N, J) bool, ground-truth joints to evaluate (default all).
        threshold: AP distance, metres (the paper's 10 cm).
    """
    return PartTable.from_errors(joint_errors(pred, gt), valid, threshold)


def part_means(errors: np.ndarray, mask: np.ndarray) -> dict[str, float]:
    """Mean error per body part over the selected entries, centimetres.

    Args:
        errors: (N, J) metres (NaN entries are ignored).
        mask: (N, J) bool, the entries to average (e.g. visible and labelled joints).

    Returns:
        part -> mean error in cm (NaN for a part with no selected entry).
    """
    err = np.asarray(errors, dtype=np.float64)
    m = np.asarray(mask, dtype=bool)
    if err.shape != m.shape or err.ndim != 2 or err.shape[1] != NUM_JOINTS:
        raise ShapeError(f"errors {err.shape} and mask {m.shape} must both be (N, {NUM_JOINTS})")
    m = m & np.isfinite(err)
    out = {}
    for name, js in BODY_PARTS.items():
        sel = m[:, list(js)]
        out[name] = float(100.0 * err[:, list(js)][sel].mean()) if sel.any() else float("nan")
    return out


def tables_to_markdown(tables: Mapping[str, PartTable], metric: str = "ap", digits: int = 2) -> str:
    """Several methods side by side, body parts as rows (the paper's Table 2 layout).

    Args:
        tables: method name -> its :class:`PartTable`.
        metric: ``"ap"`` (percent) or ``"mpjpe"`` (centimetres).
        digits: decimals.
    """
    if metric not in ("ap", "mpjpe"):
        raise ValueRangeError(f"metric must be 'ap' or 'mpjpe', got {metric!r}")
    names = list(tables)
    thr = round(next(iter(tables.values())).threshold * 100) if tables else 10
    label = f"AP@{thr}cm (%)" if metric == "ap" else "MPJPE (cm)"
    out = [f"| {label} | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    parts = {n: (t.ap_parts() if metric == "ap" else t.mpjpe_parts()) for n, t in tables.items()}
    for part in BODY_PART_NAMES:
        out.append(
            f"| {part} | " + " | ".join(f"{parts[n][part]:.{digits}f}" for n in names) + " |"
        )
    means = {n: (t.mAP if metric == "ap" else t.mMPJPE) for n, t in tables.items()}
    key = "mAP" if metric == "ap" else "mMPJPE"
    out.append(f"| **{key}** | " + " | ".join(f"**{means[n]:.{digits}f}**" for n in names) + " |")
    return "\n".join(out) + "\n"


# -- multi-person ------------------------------------------------------------------


@dataclass
class Matching:
    """Result of :func:`match_people` for one frame.

    Attributes:
        pairs: (M, 2) int64 ``(pred index, gt index)``.
        cost: (M,) float64 mean joint distance of each pair, metres.
        unmatched_pred: (P - M,) int64 predictions matched to no one (false detections).
        unmatched_gt: (G - M,) int64 ground-truth people nobody predicted (misses).
    """

    pairs: np.ndarray
    cost: np.ndarray
    unmatched_pred: np.ndarray
    unmatched_gt: np.ndarray


def _mask(m: np.ndarray | None, n: int, name: str) -> np.ndarray:
    if m is None:
        return np.ones((n, NUM_JOINTS), bool)
    arr = np.asarray(m, dtype=bool)
    if arr.shape != (n, NUM_JOINTS):
        raise ShapeError(f"{name} has shape {arr.shape}, expected ({n}, {NUM_JOINTS})")
    return arr


def match_people(
    pred: np.ndarray,
    gt: np.ndarray,
    pred_valid: np.ndarray | None = None,
    gt_valid: np.ndarray | None = None,
    gate: float = 0.5,
) -> Matching:
    """Match predicted to ground-truth people (Hungarian on mean joint distance).

    The cost of a pair is the mean distance over the joints valid in both; a
    pair with no common joint, or whose cost exceeds ``gate``, cannot match.
    Among the pairings of the allowed pairs, :func:`scipy.optimize.linear_sum_assignment`
    picks one with the most pairs and, among those, the least total cost (gated pairs
    enter it at a prohibitive cost and are dropped afterwards). Notebook 05 builds the
    same matching by hand, in a few lines, and checks that it finds the same pairs.

    Args:
        pred: (P, J, 3) metres (NaN joints count as not valid).
        gt: (G, J, 3) metres.
        pred_valid: (P, J) bool, joints the method output (default: finite ones).
        gt_valid: (G, J) bool, labelled joints (default all).
        gate: largest mean distance of a match, metres.
    """
    p = np.asarray(pred, dtype=np.float64).reshape(-1, NUM_JOINTS, 3)
    g = np.asarray(gt, dtype=np.float64).reshape(-1, NUM_JOINTS, 3)
    if not gate > 0:
        raise ValueRangeError(f"gate must be > 0 metres, got {gate}")
    pv = _mask(pred_valid, len(p), "pred_valid") & np.isfinite(p).all(-1)
    gv = _mask(gt_valid, len(g), "gt_valid") & np.isfinite(g).all(-1)
    empty = np.zeros(0, np.int64)
    if len(p) == 0 or len(g) == 0:
        return Matching(
            np.zeros((0, 2), np.int64), np.zeros(0), np.arange(len(p)), np.arange(len(g))
        )
    d = np.linalg.norm(np.nan_to_num(p)[:, None] - np.nan_to_num(g)[None], axis=-1)  # (P, G, J)
    both = pv[:, None] & gv[None]
    n = both.sum(-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cost = np.where(n > 0, (d * both).sum(-1) / n, np.inf)
    big = 1e6
    rows, cols = linear_sum_assignment(np.where(cost <= gate, cost, big))
    ok = cost[rows, cols] <= gate
    rows, cols = rows[ok], cols[ok]
    pairs = (
        np.stack([rows, cols], axis=1).astype(np.int64) if len(rows) else np.zeros((0, 2), np.int64)
    )
    return Matching(
        pairs=pairs,
        cost=cost[rows, cols] if len(rows) else np.zeros(0),
        unmatched_pred=np.setdiff1d(np.arange(len(p)), rows).astype(np.int64) if len(p) else empty,
        unmatched_gt=np.setdiff1d(np.arange(len(g)), cols).astype(np.int64),
    )


@dataclass
class MultiPersonReport:
    """Counts from a multi-person evaluation.

    Attributes:
        n_frames, n_gt, n_pred, n_matched: totals.
        n_missed: ground-truth people with no matched prediction (their joints
            count as misses in AP).
        n_false: predictions matched to no ground truth (false detections).
        per_frame: one dict per frame with the same counts.
    """

    n_frames: int = 0
    n_gt: int = 0
    n_pred: int = 0
    n_matched: int = 0
    n_missed: int = 0
    n_false: int = 0
    per_frame: list[dict] = field(default_factory=list)

    def summary(self) -> str:
        return (
            f"{self.n_frames} frames, {self.n_gt} people, {self.n_pred} predictions: "
            f"{self.n_matched} matched, {self.n_missed} missed, {self.n_false} false detections"
        )


def frame_errors(
    preds: Sequence[np.ndarray],
    gts: Sequence[np.ndarray],
    gt_valid: Sequence[np.ndarray] | None = None,
    gate: float = 0.5,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, MultiPersonReport]:
    """Per-joint errors of every ground-truth person after matching, frame by frame.

    Args:
        preds: per frame, (P_i, J, 3) metres.
        gts: per frame, (G_i, J, 3) metres.
        gt_valid: per frame, (G_i, J) bool (default all).
        gate: matching gate, metres.

    Returns:
        errors: (G, J) float64 metres for the G ground-truth people of all
            frames in order; NaN rows for people nobody predicted.
        valid: (G, J) bool, the ground-truth joints to evaluate.
        pred_index: (G, 2) int64 ``(frame, prediction row)`` of each person's
            match, ``(frame, -1)`` when missed.
        report: the matching counts.
    """
    if len(preds) != len(gts):
        raise ShapeError(f"got {len(preds)} prediction frames but {len(gts)} ground-truth frames")
    if gt_valid is not None and len(gt_valid) != len(gts):
        raise ShapeError(f"gt_valid has {len(gt_valid)} frames, expected {len(gts)}")
    errs, valids, index = [], [], []
    rep = MultiPersonReport()
    for i, (p, g) in enumerate(zip(preds, gts, strict=True)):
        p = np.asarray(p, dtype=np.float64).reshape(-1, NUM_JOINTS, 3)
        g = _poses(g, f"gts[{i}]") if len(np.asarray(g)) else np.zeros((0, NUM_JOINTS, 3))
        gv = _mask(None if gt_valid is None else gt_valid[i], len(g), f"gt_valid[{i}]")
        m = match_people(p, g, gt_valid=gv, gate=gate)
        e = np.full((len(g), NUM_JOINTS), np.nan)
        idx = np.stack([np.full(len(g), i), np.full(len(g), -1)], axis=1).astype(np.int64)
        if len(m.pairs):
            e[m.pairs[:, 1]] = np.linalg.norm(p[m.pairs[:, 0]] - g[m.pairs[:, 1]], axis=-1)
            idx[m.pairs[:, 1], 1] = m.pairs[:, 0]
        errs.append(e)
        valids.append(gv)
        index.append(idx)
        frame = {
            "gt": len(g),
            "pred": len(p),
            "matched": len(m.pairs),
            "missed": len(m.unmatched_gt),
            "false": len(m.unmatched_pred),
        }
        rep.per_frame.append(frame)
        rep.n_frames += 1
        rep.n_gt += frame["gt"]
        rep.n_pred += frame["pred"]
        rep.n_matched += frame["matched"]
        rep.n_missed += frame["missed"]
        rep.n_false += frame["false"]
    err = np.concatenate(errs) if errs else np.zeros((0, NUM_JOINTS))
    val = np.concatenate(valids) if valids else np.zeros((0, NUM_JOINTS), bool)
    ind = np.concatenate(index) if index else np.zeros((0, 2), np.int64)
    return err, val, ind, rep


def evaluate_frames(
    preds: Sequence[np.ndarray],
    gts: Sequence[np.ndarray],
    gt_valid: Sequence[np.ndarray] | None = None,
    threshold: float = 0.10,
    gate: float = 0.5,
) -> tuple[PartTable, MultiPersonReport]:
    """Multi-person AP@threshold and MPJPE over frames.

    Each frame's predictions are matched to its ground truth with
    :func:`match_people`; an unmatched ground-truth person counts as missed
    joints in AP (and is left out of MPJPE); unmatched predictions are counted
    in the report as false detections.

    Args:
        preds: per frame, (P_i, J, 3) metres.
        gts: per frame, (G_i, J, 3) metres.
        gt_valid: per frame, (G_i, J) bool (default all).
        threshold: AP distance, metres.
        gate: matching gate, metres.
    """
    err, val, _, rep = frame_errors(preds, gts, gt_valid, gate)
    return PartTable.from_errors(err, val, threshold), rep
