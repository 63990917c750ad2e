"""The grouping search of the 2D training side: thresholds picked on validation frames.

:func:`tune_grouping` runs a trained :class:`rposelib.pose2d.detector.Detector`'s
CNN once per frame and repeats only the grouping (:mod:`rposelib.pose2d.grouping`)
for each combination of a grid, scored by the mean 2D F-score
(:mod:`rposelib.metrics.pose2d`). Publishing a detector
(:func:`rposelib.experiments.detectors.publish_detector`) stores the thresholds it
picks in the checkpoint; the inference modules only read them back.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from rposelib.metrics.pose2d import evaluate_2d_frames
from rposelib.pose2d.detector import Detector
from rposelib.pose2d.grouping import GroupingParams, group

__all__ = ["tune_grouping"]


def tune_grouping(
    detector: Detector,
    frames: Sequence[Any],
    grid: dict[str, Sequence[Any]] | None = None,
) -> tuple[GroupingParams, list[tuple[dict[str, Any], float]]]:
    """Pick the grouping thresholds that maximise the mean 2D F-score on validation frames.

    The CNN runs once per frame; only the grouping is repeated for each
    combination of ``grid`` (default: peak threshold, PAF agreement fraction
    and minimum parts). Use validation frames, never the test frames.

    Args:
        detector: the detector (its current ``params`` are the starting point).
        frames: validation :class:`rposelib.frames.Frame` objects (any sizes;
            frames of each distinct source are weighted equally through the mean
            over ``frame.meta["preset"]`` groups).
        grid: parameter name -> candidate values.

    Returns:
        ``(best params, [(params dict, mean F), ...])`` for every combination.
    """

    grid = grid or {
        "peak_threshold": (0.05, 0.1, 0.2),
        "min_sample_fraction": (0.6, 0.8),
        "min_parts": (3, 4, 5),
    }
    groups: dict[str, list[Any]] = {}
    for f in frames:
        groups.setdefault(str(f.meta.get("preset", f.camera.name)), []).append(f)
    maps = {k: [detector.predict_maps(f.depth[None]) for f in fs] for k, fs in groups.items()}
    results = []
    best, best_f = detector.params, -1.0
    keys = list(grid)
    for combo in itertools.product(*(grid[k] for k in keys)):
        params = replace(detector.params, **dict(zip(keys, combo, strict=True)))
        scores = []
        for k, fs in groups.items():
            preds = [
                group(h[0], p[0], detector.stride, detector.input_scale, params) for h, p in maps[k]
            ]
            scores.append(evaluate_2d_frames(preds, fs).max_fscore)
        mean_f = float(np.mean(scores))
        results.append((dict(zip(keys, combo, strict=True)), mean_f))
        if mean_f > best_f:
            best, best_f = params, mean_f
    return best, results
