"""False people: person detection with and without the person score (issue 16).

For each detector (default the shipped MPM) and its person score (default the
shipped ``data/prior/person_score.json`` when it was fitted for that detector,
else one fitted here on :data:`rposelib.experiments.person_score.TRAIN_MIX`,
seed 31), this prints:

* precision and recall of person detection on synthetic test frames of the
  realistic world with furniture, occluders and props (seed 4242, a stream
  the score never saw): a detection the acceptance rule keeps is a true person
  when it matches a ground-truth person in 2D; recall counts every
  ground-truth person with a visible joint;
* the people accepted on the unlabelled real ITOP (Xtion) and CMU Panoptic
  (Kinect v2) frames of ``../shared/real/`` against the people standing there.

Both with the paper's acceptance rule alone and with the person score after it.

Usage::

    .venv/bin/python -m rposelib.benchmarks.people [--quick] [--real DIR] \\
        [--detector CKPT ...] [--score JSON]
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path

from rposelib.config import DATA_DIR
from rposelib.experiments.person_score import (
    detection_counts,
    fit_person_score,
    synthetic_detections,
)
from rposelib.experiments.real import KNOWN_PEOPLE, reference_people
from rposelib.pipeline import Pipeline, default_person_score
from rposelib.pose2d.detector import DEFAULT_CHECKPOINT, Detector
from rposelib.pose3d.person_score import PersonScore
from rposelib.pose3d.prior import LimbPrior
from rposelib.synth.realism import load_reference_frames, reference_dir

__all__ = ["TEST_SEED", "TEST_MIX", "score_for", "run"]

#: Seed of the synthetic test frames (the shipped score is fitted on seed 31).
TEST_SEED = 4242
#: Synthetic test frames (default run, --quick): (preset, frames).
TEST_MIX = (
    (("itop_v2", 60), ("panoptic_v2@itop", 40)),
    (("itop_v2", 12), ("panoptic_v2@itop", 6)),
)


def score_for(detector: str | os.PathLike | None, score: str | os.PathLike | None) -> PersonScore:
    """The person score to measure: ``score`` if given, the shipped one when it was fitted
    for ``detector``, else one fitted now (seed 31)."""
    if score is not None:
        return PersonScore.load(score)
    path = Path(detector) if detector is not None else DATA_DIR / DEFAULT_CHECKPOINT
    return default_person_score(path) or fit_person_score(path)


def run(
    quick: bool = False,
    real: str | os.PathLike | None = None,
    detectors: Sequence[str | os.PathLike | None] | None = None,
    score: str | os.PathLike | None = None,
) -> str:
    """Measure person detection with and without the score; the table as Markdown.

    Args:
        quick: fewer synthetic test frames.
        real: folder of real frames (default :func:`~rposelib.synth.realism.reference_dir`).
        detectors: detector checkpoints (None = the shipped one).
        score: a person-score JSON to use for every detector (default: see :func:`score_for`).
    """
    folder = Path(real) if real is not None else reference_dir()
    mix = TEST_MIX[1 if quick else 0]
    refs = [r for r in load_reference_frames(folder, utd_frames=0) if r.joints2d is None]
    real_note = (
        f"{len(refs)} real frames from {folder}"
        if refs
        else f"no real frames in {folder} (see ../shared/real/README.md)"
    )
    lines = [
        "Person detection with the paper's acceptance rule alone and with the person score "
        f"(synthetic test: {', '.join(f'{p}:{n}' for p, n in mix)}, seed {TEST_SEED}; "
        f"{real_note})",
        "",
        "| detector | rule | threshold | precision | recall | false people (synthetic) | "
        "real frames: accepted / standing | real false people |",
        "|---|---|---:|---:|---:|---:|---|---:|",
    ]
    prior = {
        "itop": LimbPrior.load(DATA_DIR / "prior" / "itop_synth.npz"),
        "panoptic": LimbPrior.load(DATA_DIR / "prior" / "panoptic_synth.npz"),
    }
    for path in detectors or [None]:
        det = Detector.from_checkpoint(path)
        ps = score_for(path, score)
        data = synthetic_detections(det, mix, TEST_SEED)
        name = Path(det.meta["path"]).name
        for label, s in (("acceptance rule", None), ("+ person score", ps)):
            c = detection_counts(data, s)
            cells, false = [], 0
            if refs:
                for r in refs:
                    setting = "panoptic" if r.camera.width == 512 else "itop"
                    pipe = Pipeline(det, prior[setting], None, "lifted", person_score=s)
                    ((_, found, standing),) = reference_people(pipe, [r])
                    cells.append(f"{found}/{standing if standing is not None else '?'}")
                    false += max(found - KNOWN_PEOPLE.get(r.name, found), 0)
            thr = f"{s.threshold:.3f}" if s is not None else "-"
            lines.append(
                f"| {name} | {label} | {thr} | {c['precision']:.3f} | {c['recall']:.3f} | "
                f"{c['false']} | {' '.join(cells) or 'n/a'} | {false if refs else 'n/a'} |"
            )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer synthetic test frames")
    ap.add_argument("--real", default=None, help="folder of real frames (default ../shared/real)")
    ap.add_argument("--detector", nargs="*", default=None, help="detector checkpoints")
    ap.add_argument("--score", default=None, help="person-score JSON (default: see score_for)")
    args = ap.parse_args()
    print(run(quick=args.quick, real=args.real, detectors=args.detector, score=args.score))


if __name__ == "__main__":
    main()
