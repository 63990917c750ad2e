"""``rpose person-score``: fit the person score that rejects false people, for one detector.

The score (:mod:`rposelib.pose3d.person_score`) is a logistic regression on the
evidence that a detection the acceptance rule kept is a person (landmarks found,
2D scores, limb lengths against the prior, shoulder width, depth spread),
fitted on the detections of synthetic furnished scenes
(:data:`rposelib.experiments.person_score.TRAIN_MIX`) of one or more detectors
(pooled: a good detector makes too few false people to learn from alone) and
thresholded to keep ``--recall`` of the true people. Example::

    rpose person-score --detector data/pose2d/mpm_synth.pt OLD.pt --seed 31 \
        --out data/prior/person_score.json

``Pipeline.from_pretrained`` applies the shipped file only with a detector it
was fitted for (their sha256 are recorded in the file).
"""

from __future__ import annotations

import argparse

from rposelib.cli.args import existing_file, float_in, output_file, seed
from rposelib.cli.commands import add_command
from rposelib.experiments.person_score import DEFAULT_PATH, fit_person_score
from rposelib.pose3d.person_score import FEATURE_NAMES


def _cmd(args: argparse.Namespace) -> int:
    dets = args.detector or [None]
    score = fit_person_score(dets, seed=args.seed, recall=args.recall, out=args.out)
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
    add_arguments(add_command(sub, "person-score"))


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Fill the parser of ``rpose person-score``."""
    p.description = __doc__
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument(
        "--detector",
        nargs="*",
        type=existing_file,
        default=[],
        help="detector checkpoint(s) whose detections are pooled (default: the shipped one)",
    )
    p.add_argument("--seed", type=seed, default=31, help="seed of the synthetic frames")
    p.add_argument(
        "--recall",
        type=float_in(0.0, 1.0, lo_open=True),
        default=0.98,
        help="share of the true people to keep, in (0, 1]",
    )
    p.add_argument("--out", type=output_file, default=str(DEFAULT_PATH), help="JSON file to write")
    p.set_defaults(func=_cmd)
