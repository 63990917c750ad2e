"""2D detectors on real depth: the sim-to-real gap of a pose CNN, in one table (issues 15 and 16).

For each detector checkpoint (default: the shipped ``data/pose2d/mpm_synth.pt``)
this prints:

* the 2D F-score (:func:`rposelib.metrics.pose2d.evaluate_2d_frames`, visible
  joints) on synthetic test frames of the first world (``itop``) and of the
  realistic one (``itop_v2``), seed 777, a stream no shipped model was trained on;
* the same F-score on real UTD-MHAD frames of subjects 3 and 4 (Kinect v1,
  labels from the Kinect SDK tracker, projected with the ITOP Xtion intrinsics;
  every joint counts as visible), overall and per body part;
* on the unlabelled real ITOP (Xtion) and CMU Panoptic (Kinect v2) frames, the
  people found with at least :data:`~rposelib.benchmarks.realism.MIN_JOINTS`
  joints against the people standing there (the reference folder's README).

The real frames are read from ``../shared/real/`` beside the checkout (or
``--real DIR``); without them only the synthetic columns are printed.

Usage::

    .venv/bin/python -m rposelib.benchmarks.real2d [--quick] [--real DIR] [--detector CKPT ...]
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rposelib import skeleton as sk
from rposelib.benchmarks.realism import MIN_JOINTS
from rposelib.experiments.real import KNOWN_PEOPLE, utd_test_frames
from rposelib.pose2d.detector import Detector
from rposelib.pose2d.train import evaluate_detector
from rposelib.synth import generate
from rposelib.synth.realism import load_reference_frames, reference_dir

#: Seed of the synthetic test streams.
SEED = 777
#: Synthetic test frames per preset (default run, --quick).
FRAMES = (60, 12)
#: Every k-th UTD-MHAD frame of subjects 3-4 (default run, --quick).
UTD_STRIDE = (2, 10)


def _parts(per_joint: np.ndarray) -> dict[str, float]:
    return {p: float(np.mean(per_joint[list(j)])) for p, j in sk.BODY_PARTS.items()}


def run(
    quick: bool = False,
    real: str | os.PathLike | None = None,
    detectors: Sequence[str | os.PathLike | None] | None = None,
    frames: int | None = None,
) -> str:
    """Measure the detectors and return the table as Markdown text.

    Args:
        quick: fewer frames.
        real: the folder of real frames (default :func:`~rposelib.synth.realism.reference_dir`).
        detectors: checkpoint paths; None = the shipped detector.
        frames: synthetic frames per preset instead of :data:`FRAMES`.
    """
    folder = Path(real) if real is not None else reference_dir()
    k = 1 if quick else 0
    n = FRAMES[k] if frames is None else int(frames)
    synth = {p: generate(p, n, seed=SEED) for p in ("itop", "itop_v2")}
    utd = utd_test_frames(folder, UTD_STRIDE[k])
    refs = [r for r in load_reference_frames(folder, utd_frames=0) if r.joints2d is None]
    if utd or refs:
        where = f"{folder}, {len(utd)} UTD-MHAD frames of subjects 3-4, {len(refs)} unlabelled"
    else:
        where = f"none found in {folder}; see ../shared/real/README.md for their sources"
    lines = [
        f"2D detectors on synthetic and real depth (synthetic seed {SEED}, "
        f"{n} frames per preset; real frames: {where})",
        "",
        "| detector | F itop | F itop_v2 | F UTD s3-4 | "
        + " | ".join(f"UTD {p}" for p in sk.BODY_PART_NAMES)
        + " | real people found / standing |",
        "|---|" + "---:|" * (4 + len(sk.BODY_PART_NAMES)),
    ]
    for path in detectors or [None]:
        det = Detector.from_checkpoint(path)
        f = {p: evaluate_detector(det, fr).max_fscore for p, fr in synth.items()}
        if utd:
            rep = evaluate_detector(det, utd)
            utd_f, parts = f"{rep.max_fscore:.3f}", _parts(rep.per_joint_fscore)
            part_cells = [f"{parts[p]:.2f}" for p in sk.BODY_PART_NAMES]
        else:
            utd_f, part_cells = "n/a", ["n/a"] * len(sk.BODY_PART_NAMES)
        found = []
        for r in refs:
            kps = det(r.depth)[0]
            n = sum(int((kp[:, 2] > 0).sum()) >= MIN_JOINTS for kp in kps)
            found.append(f"{n}/{KNOWN_PEOPLE.get(r.name, '?')}")
        name = str(path) if path is not None else "shipped (data/pose2d/mpm_synth.pt)"
        lines.append(
            f"| {name} | {f['itop']:.3f} | {f['itop_v2']:.3f} | {utd_f} | "
            + " | ".join(part_cells)
            + f" | {' '.join(found) or 'n/a'} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames")
    ap.add_argument("--real", default=None, help="folder of real frames (default ../shared/real)")
    ap.add_argument("--detector", nargs="*", default=None, help="detector checkpoints")
    args = ap.parse_args()
    print(run(quick=args.quick, real=args.real, detectors=args.detector))


if __name__ == "__main__":
    main()
