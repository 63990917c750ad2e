"""Fitting and measuring the person score (issue 16, false people).

:func:`labelled_detections` runs a pipeline's 2D stage, lifting and acceptance
rule on synthetic frames with ground truth and labels every accepted detection:
a person when it matches a ground-truth person in 2D
(:func:`rposelib.metrics.pose2d.match_people_2d`, the 2D protocol's gate), a
false person otherwise. :func:`fit_person_score` fits
:class:`rposelib.pose3d.person_score.PersonScore` on them; :func:`detection_counts`
gives precision and recall of person detection with and without a score.

The realistic world's furnished rooms (presets ``itop_v2`` and
``panoptic_v2@itop``: chairs, sofas, shelves, boxes, desks, doors, occluders;
Panoptic-like frames with props) are where the false people come from.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rposelib.config import DATA_DIR
from rposelib.frames import Frame
from rposelib.metrics.pose2d import match_people_2d
from rposelib.pipeline import Pipeline, file_sha256
from rposelib.pose2d.detector import Detector
from rposelib.pose3d.person_score import PersonScore, limb_length_stats, person_features
from rposelib.pose3d.prior import LimbPrior
from rposelib.synth import generate, get_preset

__all__ = [
    "DEFAULT_PATH",
    "TRAIN_MIX",
    "LabelledDetections",
    "labelled_detections",
    "synthetic_detections",
    "scoring_lengths",
    "fit_person_score",
    "detection_counts",
]

#: Where the pipeline looks for the shipped person score.
DEFAULT_PATH = DATA_DIR / "prior" / "person_score.json"
#: Synthetic frames the shipped score is fitted on: (preset, frames).
TRAIN_MIX: tuple[tuple[str, int], ...] = (
    ("itop_v2", 160),
    ("panoptic_v2@itop", 80),
    ("itop", 40),
    ("panoptic", 20),
)


@dataclass
class LabelledDetections:
    """Accepted detections with their features and labels.

    Attributes:
        features: (N, F) :func:`~rposelib.pose3d.person_score.person_features`.
        labels: (N,) bool, the detection matches a ground-truth person.
        people: ground-truth people in the frames (at least one visible joint).
        frames: frames processed.
    """

    features: np.ndarray
    labels: np.ndarray
    people: int
    frames: int

    @staticmethod
    def concat(parts: Sequence[LabelledDetections]) -> LabelledDetections:
        return LabelledDetections(
            np.concatenate([p.features for p in parts]),
            np.concatenate([p.labels for p in parts]),
            sum(p.people for p in parts),
            sum(p.frames for p in parts),
        )


def labelled_detections(
    detector: Detector,
    prior: LimbPrior,
    frames: Sequence[Frame],
    lengths: tuple[np.ndarray, np.ndarray] | None = None,
    batch_size: int = 8,
) -> LabelledDetections:
    """Features and person / not-person labels of every detection the acceptance rule keeps.

    Args:
        detector: the 2D detector.
        prior: the limb prior of the setting (the pipeline's fills).
        frames: frames with ground-truth people (one camera per batch of ``batch_size``).
        lengths: limb lengths of the features (default :func:`scoring_lengths`).
        batch_size: frames per pipeline call.
    """
    lengths = scoring_lengths() if lengths is None else lengths
    pipe = Pipeline(detector, prior, None, "lifted")
    feats, labels, people = [], [], 0
    for s in range(0, len(frames), batch_size):
        chunk = frames[s : s + batch_size]
        results = pipe.run([f.depth for f in chunk], chunk[0].camera)
        for f, r in zip(chunk, results, strict=True):
            gt = [p for p in f.people if p.visible.any()]
            people += len(gt)
            if not r.people:
                continue
            pts = np.stack([p.lifted for p in r.people])
            av = np.stack([~p.recovered for p in r.people])
            sc = np.stack([p.scores for p in r.people])
            feats.append(person_features(pts, av, sc, lengths))
            lab = np.zeros(len(r.people), bool)
            if gt:
                pred = np.concatenate([np.stack([p.joints2d for p in r.people]), sc[..., None]], -1)
                pairs = match_people_2d(
                    pred,
                    np.stack([p.joints2d for p in gt]),
                    np.stack([p.visible for p in gt]),
                )
                lab[pairs[:, 0]] = True
            labels.append(lab)
    f = np.concatenate(feats) if feats else np.zeros((0, 8))
    y = np.concatenate(labels) if labels else np.zeros(0, bool)
    return LabelledDetections(f, y, people, len(frames))


def scoring_lengths() -> tuple[np.ndarray, np.ndarray]:
    """The limb lengths every person score is fitted against: the shipped ITOP prior's.

    One set for both settings, so one score serves the ITOP-like and the
    Panoptic-like pipeline (the 2D CNN finds ITOP's landmarks in both).
    """
    return limb_length_stats(LimbPrior.load(DATA_DIR / "prior" / "itop_synth.npz"))


def _prior_for(preset: str) -> LimbPrior:
    setting = get_preset(preset).setting or preset
    path = DATA_DIR / "prior" / f"{'panoptic' if setting == 'panoptic' else 'itop'}_synth.npz"
    return LimbPrior.load(path)


def synthetic_detections(
    detector: Detector, mix: Sequence[tuple[str, int]], seed: int
) -> LabelledDetections:
    """:func:`labelled_detections` on ``generate(preset, n, seed)`` for every ``(preset, n)``."""
    parts = []
    for preset, n in mix:
        frames = generate(preset, int(n), seed=seed)
        parts.append(labelled_detections(detector, _prior_for(preset), frames))
    return LabelledDetections.concat(parts)


def fit_person_score(
    detector: str | Path | None | Sequence[str | Path | None] = None,
    mix: Sequence[tuple[str, int]] = TRAIN_MIX,
    seed: int = 31,
    recall: float = 0.98,
    out: str | Path | None = None,
) -> PersonScore:
    """Fit the person score on the detections of one or more detectors (synthetic frames).

    A well-trained detector makes few false people on the fitting frames (a few in
    several hundred detections), too few to learn what clutter looks like; pooling
    the detections of several detectors of the same architecture (e.g. the shipped
    one and its predecessor) gives the score the negatives it needs. The score is
    recorded as fitted for each of them (``provenance["detector_sha256"]``, a list).

    Args:
        detector: detector checkpoint(s) (None = the shipped MPM).
        mix: ``(preset, frames)`` to fit on.
        seed: seed of the frames (the benchmark's test frames use another).
        recall: share of the true people (pooled) the threshold keeps on the fitting frames.
        out: write the score there as JSON.
    """
    many = isinstance(detector, (list, tuple))
    paths = list(detector) if many else [detector]  # type: ignore[list-item]
    parts, names, shas, counts = [], [], [], []
    for d in paths:
        det = Detector.from_checkpoint(d)
        det_path = Path(det.meta["path"])
        data = synthetic_detections(det, mix, seed)
        parts.append(data)
        names.append(det_path.name)
        shas.append(file_sha256(det_path))
        counts.append(
            {
                "detector": det_path.name,
                "detections": int(len(data.labels)),
                "false_detections": int((~data.labels).sum()),
            }
        )
    data = LabelledDetections.concat(parts)
    given = " ".join(str(d) for d in paths if d is not None) or names[0]
    prov = {
        "detector": names,
        "detector_sha256": shas,
        "frames": [[p, int(n)] for p, n in mix],
        "seed": int(seed),
        "recall_target": recall,
        "per_detector": counts,
        "detections": int(len(data.labels)),
        "people_detected": int(data.labels.sum()),
        "false_detections": int((~data.labels).sum()),
        "command": f"rpose person-score --detector {given} --seed {seed} --recall {recall}",
    }
    score = PersonScore.fit(
        data.features, data.labels, scoring_lengths(), recall=recall, provenance=prov
    )
    keep = score.accept(data.features)[0]
    score.provenance["kept_people"] = int((keep & data.labels).sum())
    score.provenance["kept_false"] = int((keep & ~data.labels).sum())
    if out is not None:
        score.save(out)
    return score


def detection_counts(data: LabelledDetections, score: PersonScore | None = None) -> dict:
    """Precision and recall of person detection, with ``score`` applied when given.

    Recall counts the ground-truth people found (matched detections) over all
    ground-truth people with a visible joint, so people the 2D stage never
    found count as misses either way.
    """
    keep = np.ones(len(data.labels), bool) if score is None else score.accept(data.features)[0]
    tp = int((keep & data.labels).sum())
    fp = int((keep & ~data.labels).sum())
    return {
        "true": tp,
        "false": fp,
        "people": data.people,
        "precision": tp / max(tp + fp, 1),
        "recall": tp / max(data.people, 1),
    }
