"""3D poses on real depth: the pipeline on real Kinect v1, Xtion and Kinect v2 frames (issue 16).

For each model set (a 2D detector and a folder of regressors; default the
shipped ``data/pose2d/mpm_synth.pt`` and ``data/regressor/itop_*.pt``) this prints:

* on real UTD-MHAD frames of subjects 3 and 4 (Kinect v1, background removed,
  labels from the Kinect SDK tracker mapped to ITOP-15, see
  :mod:`rposelib.datasets.utd`): the multi-person protocol of
  :func:`rposelib.experiments.evaluation.evaluate_pipeline` (a person the pipeline misses
  counts as missed joints), R-Pose mAP@10cm **raw** and **offset-free** (each
  joint's mean offset between prediction and label removed,
  :func:`rposelib.metrics.pose3d.offset_free_errors`: the tracker's joint
  definitions differ from ITOP's, above all at the hips and feet), for the
  lifted-only baseline and every regressor variant found; per body part for
  R-Pose; the people found and the false people;
* on the unlabelled real ITOP (Xtion) and CMU Panoptic (Kinect v2) frames: the
  people the pipeline accepts against the people standing there (the reference
  folder's README), so a person accepted on furniture or on the floor shows as
  one too many.

The pipelines apply the shipped person score where ``Pipeline.from_pretrained``
would: with the detector it was fitted for.

The offset is fitted on the very frames it is removed from, so the offset-free
number is an upper bound of what a fixed correction would give; it is printed
beside the raw one, never instead.

The real frames are read from ``../shared/real/`` beside the checkout (or
``--real DIR``); without them the benchmark says where they come from.

Usage::

    .venv/bin/python -m rposelib.benchmarks.real3d [--quick] [--real DIR] \\
        [--models [LABEL=]DETECTOR[,REGRESSOR_DIR] ...]
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path

from rposelib import skeleton as sk
from rposelib.config import DATA_DIR
from rposelib.experiments.real import (
    THRESHOLD,
    UTD_TEST_SUBJECTS,
    ModelSet,
    model_pipelines,
    parse_models,
    reference_people,
    score_utd,
    utd_test_frames,
)
from rposelib.pipeline import default_person_score
from rposelib.pose2d.detector import DEFAULT_CHECKPOINT
from rposelib.pose3d.regressor import VARIANT_LABELS
from rposelib.synth.realism import load_reference_frames, reference_dir

__all__ = ["UTD_STRIDE", "run"]

#: Every k-th UTD-MHAD frame of subjects 3-4 (default run, --quick).
UTD_STRIDE = (2, 10)


def _cell(found: int, standing: int | None) -> str:
    if standing is None:
        return f"{found}/?"
    extra = f" ({found - standing} false)" if found > standing else ""
    return f"{found}/{standing}{extra}"


def run(
    quick: bool = False,
    real: str | os.PathLike | None = None,
    models: Sequence[ModelSet | str] | None = None,
) -> str:
    """Measure every model set and return the tables as Markdown text.

    Args:
        quick: every 10th UTD-MHAD test frame instead of every 2nd.
        real: the folder of real frames (default :func:`~rposelib.synth.realism.reference_dir`).
        models: model sets (or their ``--models`` text); None = the shipped models.
    """
    folder = Path(real) if real is not None else reference_dir()
    sets = [m if isinstance(m, ModelSet) else parse_models(m) for m in models or []]
    sets = sets or [ModelSet("shipped")]
    utd = utd_test_frames(folder, UTD_STRIDE[1 if quick else 0])
    refs = [r for r in load_reference_frames(folder, utd_frames=0) if r.joints2d is None]
    if not utd and not refs:
        return (
            f"3D poses on real depth: no real frames found in {folder}; see "
            "../shared/real/README.md for their sources (UTD-MHAD, ITOP, CMU Panoptic)"
        )
    subjects = "-".join(map(str, UTD_TEST_SUBJECTS))
    head = [
        f"3D poses on real depth ({folder}): {len(utd)} UTD-MHAD frames of subjects {subjects} "
        f"(Kinect v1, tracker labels), {len(refs)} unlabelled ITOP / Panoptic frames",
        "",
    ]
    main = [
        f"| models | variant | mAP@{round(THRESHOLD * 100)}cm raw | offset-free | "
        "mMPJPE cm raw | offset-free | people found | false people |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    parts = [
        "",
        "R-Pose per body part, AP@10cm raw / offset-free:",
        "",
        "| models | " + " | ".join(sk.BODY_PART_NAMES) + " |",
        "|---|" + "---:|" * len(sk.BODY_PART_NAMES),
    ]
    people = [
        "",
        "People accepted on the unlabelled real frames (accepted / standing):",
        "",
        "| models | " + " | ".join(r.name for r in refs) + " |",
        "|---|" + "---:|" * len(refs),
    ]
    for m in sets:
        det_path = m.detector or DATA_DIR / DEFAULT_CHECKPOINT
        pipes = model_pipelines(m, person_score=default_person_score(det_path))
        if utd:
            for v, pipe in pipes.items():
                s = score_utd(pipe, utd)
                main.append(
                    f"| {m.label} | {VARIANT_LABELS.get(v, 'lifted only')} | {s.raw.mAP:.1f} | "
                    f"{s.offset_free.mAP:.1f} | {s.raw.mMPJPE:.1f} | {s.offset_free.mMPJPE:.1f} | "
                    f"{s.found}/{s.people} | {s.false} |"
                )
                if v == "rpose":
                    raw, free = s.raw.ap_parts(), s.offset_free.ap_parts()
                    parts.append(
                        f"| {m.label} | "
                        + " | ".join(f"{raw[p]:.0f} / {free[p]:.0f}" for p in sk.BODY_PART_NAMES)
                        + " |"
                    )
        if refs:
            cells = [_cell(f, n) for _, f, n in reference_people(pipes["lifted"], refs)]
            people.append(f"| {m.label} | " + " | ".join(cells) + " |")
    out = head
    if utd:
        out += main + parts
    else:
        out.append(f"(no utd_mhad_s1-4.npz in {folder})")
    if refs:
        out += people
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="every 10th UTD-MHAD test frame")
    ap.add_argument("--real", default=None, help="folder of real frames (default ../shared/real)")
    ap.add_argument(
        "--models",
        nargs="*",
        default=None,
        help="[LABEL=]DETECTOR[,REGRESSOR_DIR] ('shipped' = data/pose2d/mpm_synth.pt)",
    )
    args = ap.parse_args()
    print(run(quick=args.quick, real=args.real, models=args.models))


if __name__ == "__main__":
    main()
