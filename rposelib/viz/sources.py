"""Where the frames and predictions shown by the viewers come from.

* :func:`load_test_frames` — the embedded tiny test set of a preset
  (``data/synth/<preset>_test``, generated from its recipe on first use) when it can be
  had, else freshly generated synthetic frames (:func:`rposelib.synth.generate`).
* :func:`pipeline_predictions` — the trained pipeline's people, aligned with
  the ground truth, when its shipped checkpoints exist; otherwise ``None``
  plus the reason, so a notebook can fall back to
  :func:`rposelib.viz.fake.fake_predictions` and say so.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rposelib.datasets.shards import load_tiny
from rposelib.errors import ValueRangeError
from rposelib.frames import Frame
from rposelib.pipeline import Pipeline, default_paths
from rposelib.synth import generate
from rposelib.viz.browse import match_to_gt, take_matched, unmatched_rows

__all__ = ["load_test_frames", "PipelinePredictions", "pipeline_predictions"]


def load_test_frames(preset: str, n_frames: int, seed: int = 0) -> tuple[list[Frame], str]:
    """Test frames of a preset (``"itop"`` or ``"panoptic"``).

    Args:
        preset: synthetic preset / setting name.
        n_frames: how many frames (the first ``n_frames`` of the tiny test set,
            or all of it when it holds fewer).
        seed: seed for generated frames (used only without the tiny set).

    Returns:
        ``(frames, source)``, ``source`` saying where they came from.
    """
    if n_frames < 1:
        raise ValueRangeError(f"n_frames must be >= 1, got {n_frames}")
    try:
        frames = load_tiny(f"{preset}_test")[:n_frames]
        if frames:
            return frames, f"tiny test set {preset}_test (first {len(frames)} frames)"
    except Exception:  # noqa: BLE001 - any failure means "not shipped": generate instead
        pass

    return generate(preset, n_frames, seed=seed), f"synth.generate({preset!r}, {n_frames}, {seed})"


@dataclass
class PipelinePredictions:
    """Pipeline output aligned with the ground-truth people.

    Attributes:
        joints3d: F arrays (G_i, J, 3) float32 metres (NaN: person not found).
        lifted: F arrays (G_i, J, 3) float32 metres, the regressor inputs (NaN likewise).
        false_detections: per frame, the number of predicted people matched to no one.
        variant: the pipeline variant.
        unmatched: F arrays (Q_i, J, 3) float32 metres, those false detections
            (pass them to ``frame_figure(..., false_detections=...)``).
    """

    joints3d: list[np.ndarray]
    lifted: list[np.ndarray]
    false_detections: list[int]
    variant: str
    unmatched: list[np.ndarray] | None = None


def pipeline_predictions(
    frames: Sequence[Frame], variant: str = "rpose", setting: str = "itop", gate: float = 0.5
) -> tuple[PipelinePredictions | None, str]:
    """Run the shipped pipeline on ``frames`` if it is available.

    Args:
        frames: frames of one camera.
        variant: pipeline variant (``"rpose"``, ``"creg"``, ...).
        setting: which shipped checkpoints (one of :data:`~rposelib.pipeline.PIPELINE_SETTINGS`).
        gate: matching gate, metres (see :func:`rposelib.viz.browse.align_predictions`).

    Returns:
        ``(predictions, message)``: ``predictions`` is None when one of the
        pipeline's checkpoints is missing, and ``message`` says which.
    """
    try:
        paths = default_paths(setting, variant)
    except Exception as e:  # noqa: BLE001
        return None, f"no checkpoints for {setting}/{variant}: {e}"
    missing = [str(p) for p in paths.values() if not p.is_file()]
    if missing:
        return None, f"pipeline checkpoints missing: {', '.join(missing)}"

    pipe = Pipeline.from_pretrained(variant=variant, setting=setting)
    if not frames:
        return PipelinePredictions([], [], [], variant), "no frames"
    results: list = [None] * len(frames)
    for cam in dict.fromkeys(f.camera for f in frames):  # one batch per camera
        idx = [i for i, f in enumerate(frames) if f.camera == cam]
        for i, r in zip(idx, pipe.run([frames[i].depth for i in idx], cam), strict=True):
            results[i] = r
    people = [r.joints3d() for r in results]
    index, n_false = match_to_gt(frames, people, gate)
    return (
        PipelinePredictions(
            take_matched(people, index),
            take_matched([r.lifted() for r in results], index),
            n_false,
            variant,
            unmatched_rows(people, index),
        ),
        f"pipeline {variant!r} with the shipped {setting} checkpoints",
    )
