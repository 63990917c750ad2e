"""``rpose person-score``: fit the person score that rejects false people, for one detector.

The score (:mod:`rposelib.pose3d.person_score`) is a logistic regression on the
evidence that a detection the acceptance rule kept is a person (landmarks found,
2D scores, limb lengths against the prior, shoulder width, depth spread),
fitted on the detector's own detections of synthetic furnished scenes
(:data:`rposelib.experiments.person_score.TRAIN_MIX`) and thresholded to keep
``--recall`` of the true people. Example (the command behind
``data/prior/person_score.json``)::

    rpose person-score --seed 31 --out data/prior/person_score.json

``Pipeline.from_pretrained`` applies the shipped file only with the detector it
was fitted for (sha256 recorded in the file).
"""

from __future__ import annotations

import argparse

from rposelib.experiments.person_score import DEFAULT_PATH, fit_person_score
from rposelib.pose3d.person_score import FEATURE_NAMES


def _cmd(args: argparse.Namespace) -> int:
    score = fit_person_score(args.detector, seed=args.seed, recall=args.recall, out=args.out)
    prov = score.provenance
    print(
        f"wrote {args.out}: {prov['detections']} detections ({prov['people_detected']} people, "
        f"{prov['false_detections']} false); threshold {score.threshold:.3f} keeps "
        f"{prov['kept_people']} people and {prov['kept_false']} false"
    )
    for name, w in zip(FEATURE_NAMES, score.weights, strict=True):
        print(f"  {name:<14} {w:+.3f}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``rpose person-score``."""
    p = sub.add_parser(
        "person-score",
        help="fit the person score (false-person rejection) for a 2D detector",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--detector", default=None, help="detector checkpoint (default: shipped)")
    p.add_argument("--seed", type=int, default=31, help="seed of the synthetic frames")
    p.add_argument("--recall", type=float, default=0.98, help="share of the true people to keep")
    p.add_argument("--out", default=str(DEFAULT_PATH), help="JSON file to write")
    p.set_defaults(func=_cmd)
