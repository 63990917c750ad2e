"""A pipeline run over labelled frames, scored with the multi-person protocol.

:func:`evaluate_pipeline` runs :class:`rposelib.pipeline.Pipeline` over frames with
ground truth, matches its people to the true ones (Hungarian on mean joint distance
with a gate, :func:`rposelib.metrics.frame_errors`) and scores AP@10cm and MPJPE per
joint and body part. It lives on the experiments floor, not in the pipeline: the
inference path never imports the metrics.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from rposelib.metrics import PartTable, frame_errors
from rposelib.pipeline import STAGES, FrameResult, Pipeline
from rposelib.skeleton import NUM_JOINTS

__all__ = ["PipelineEvaluation", "evaluate_pipeline"]


@dataclass
class PipelineEvaluation:
    """A pipeline run over ground-truth frames, matched and scored.

    Attributes:
        table: AP@threshold and MPJPE per joint / body part (misses count in AP).
        report: matching counts (missed people, false detections).
        results: the pipeline's :class:`FrameResult` per frame.
        errors: (G, J) metres per ground-truth person (NaN rows: missed people).
        valid: (G, J) bool, labelled ground-truth joints.
        visible: (G, J) bool, ground-truth visibility of each joint.
        match: (G, 2) int64 ``(frame, person row in results[frame].people)``, -1 if missed.
        timings: summed seconds per stage over all batches.
    """

    table: object
    report: object
    results: list[FrameResult]
    errors: np.ndarray
    valid: np.ndarray
    visible: np.ndarray
    match: np.ndarray
    timings: dict[str, float]


def evaluate_pipeline(
    pipeline: Pipeline,
    frames: Sequence,
    batch_size: int = 8,
    threshold: float = 0.10,
    gate: float = 0.5,
    progress: bool = False,
    desc: str | None = None,
) -> PipelineEvaluation:
    """Run ``pipeline`` on frames with ground truth and score it (multi-person protocol).

    Args:
        pipeline: the pipeline.
        frames: :class:`rposelib.frames.Frame` objects (one camera per batch).
        batch_size: frames per :meth:`Pipeline.run` call.
        threshold: AP distance, metres.
        gate: person-matching gate, metres.
        progress: show a progress bar over the frames.
        desc: the bar's label (default ``"evaluate <variant>"``).
    """
    results: list[FrameResult] = []
    timings = dict.fromkeys(STAGES, 0.0)
    bar = tqdm(
        total=len(frames),
        desc=desc or f"evaluate {pipeline.variant}",
        unit="frame",
        disable=not progress,
        leave=False,
    )
    for s in range(0, len(frames), batch_size):
        chunk = frames[s : s + batch_size]
        results.extend(pipeline.run([f.depth for f in chunk], chunk[0].camera))
        for k in STAGES:
            timings[k] += pipeline.last_timings[k]
        bar.update(len(chunk))
    bar.close()
    err, val, match, rep = frame_errors(
        [r.joints3d() for r in results],
        [f.joints3d() for f in frames],
        [f.valid() for f in frames],
        gate,
    )
    visible = (
        np.concatenate([f.visible() for f in frames]) if frames else np.zeros((0, NUM_JOINTS), bool)
    )
    return PipelineEvaluation(
        table=PartTable.from_errors(err, val, threshold),
        report=rep,
        results=results,
        errors=err,
        valid=val,
        visible=visible,
        match=match,
        timings=timings,
    )
