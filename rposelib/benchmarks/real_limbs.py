"""3D limb lengths of the people found on the real reference frames (issues 15 and 16).

The unlabelled real ITOP (Xtion) and CMU Panoptic (Kinect v2) frames of
``../shared/real/`` have no 3D labels, but their people's limb lengths are known
on average: a pipeline whose skeletons come out with the wrong lengths there
misreads real depth (or follows another dataset's joint definitions). For each
model set and setting this prints the mean length per limb family of the people
R-Pose accepts, against the setting's reference:

* ITOP frames: ITOP's mean limb lengths (:data:`rposelib.skeleton.ITOP_MEAN_LIMB_LENGTHS`);
* Panoptic frames: the official Residual Pose prior fitted on real Panoptic poses
  (:data:`rposelib.synth.labels.PANOPTIC_LABEL_LIMB_LENGTHS`), whose joints follow
  Panoptic's definitions (BodyCenter torso, ear-midpoint head).

and the mean absolute relative error over the eight families. The ``panoptic_v2`` setting
(regressors trained on the realistic world, Panoptic's joint definitions) is measured on
the Panoptic frames against the same reference. Model sets are
``[LABEL=]DETECTOR[,REGRESSOR_DIR]`` (``shipped`` = the shipped detector; a folder
of ``rpose train3d`` checkpoints or of shipped ones), each given for one setting.

Usage::

    .venv/bin/python -m rposelib.benchmarks.real_limbs [--real DIR] \\
        [--itop MODELS ...] [--panoptic MODELS ...] [--panoptic-v2 MODELS ...]
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from rposelib.config import DATA_DIR
from rposelib.errors import ConfigError
from rposelib.experiments.real import (
    LIMB_FAMILIES,
    REFERENCE_LENGTHS,
    ModelSet,
    family_lengths,
    limb_length_errors,
    model_pipelines,
    parse_models,
)
from rposelib.pipeline import default_person_score
from rposelib.pose2d.detector import DEFAULT_CHECKPOINT
from rposelib.synth.realism import load_reference_frames, reference_dir

__all__ = ["run"]

#: Which real sensor group each setting's frames come from.
SENSOR_OF = {"itop": "xtion", "panoptic": "kinect_v2", "panoptic_v2": "kinect_v2"}


def _people(models: ModelSet, frames: Sequence) -> list[np.ndarray]:
    """The joints (15, 3) of every person R-Pose accepts on ``frames`` (person score as shipped)."""
    score = default_person_score(models.detector or DATA_DIR / DEFAULT_CHECKPOINT)
    pipe = model_pipelines(models, person_score=score)["rpose"]
    return [p.joints3d for f in frames for p in pipe(f.depth, f.camera)]


def run(
    quick: bool = False,
    real: str | os.PathLike | None = None,
    itop: Sequence[str] = ("shipped",),
    panoptic: Sequence[str] = ("shipped",),
    panoptic_v2: Sequence[str] = ("shipped",),
) -> str:
    """Measure every model set on its setting's real frames; returns the tables as Markdown.

    ``quick`` changes nothing (four frames are quick); it is the benchmarks' common signature.
    """
    folder = Path(real) if real is not None else reference_dir()
    if not folder.is_dir():
        return (
            f"no real reference frames: {folder} does not exist (see ../shared/real/README.md "
            "of a checkout for what goes there, or pass --real DIR)"
        )
    refs = load_reference_frames(folder, utd_frames=0)
    lines = [
        f"Real frames: {folder}. R-Pose; the shipped person score where it was fitted for "
        "the detector. People accepted per setting in the column heads.",
        "",
    ]
    groups = (("itop", itop), ("panoptic", panoptic), ("panoptic_v2", panoptic_v2))
    for setting, texts in groups:
        frames = [r for r in refs if r.sensor == SENSOR_OF[setting]]
        if not frames or not texts:
            continue
        ref = REFERENCE_LENGTHS[setting]
        results = []
        for text in texts:
            models = replace(parse_models(text), setting=setting)
            people = _people(models, frames)
            got = family_lengths(people)
            results.append((models.label, len(people), got, limb_length_errors(got, setting)))
        lines += [
            f"### {setting} setting: {len(frames)} real frames",
            "",
            "| limb | reference m | "
            + " | ".join(f"{label} ({n} people)" for label, n, _, _ in results)
            + " |",
            "|---|---:|" + "---:|" * len(results),
        ]
        for fam in LIMB_FAMILIES:
            cells = [f"{got[fam]:.3f} ({100 * err[fam]:+.0f}%)" for _, _, got, err in results]
            lines.append(f"| {fam} | {ref[fam]:.3f} | " + " | ".join(cells) + " |")
        lines.append(
            "| **mean abs. error** | | "
            + " | ".join(f"**{100 * err['mean_abs']:.1f}%**" for _, _, _, err in results)
            + " |"
        )
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--real", default=None, help="folder of real reference frames")
    ap.add_argument("--itop", nargs="*", default=["shipped"], help="model sets, ITOP setting")
    ap.add_argument(
        "--panoptic", nargs="*", default=["shipped"], help="model sets, Panoptic setting"
    )
    ap.add_argument(
        "--panoptic-v2",
        nargs="*",
        default=["shipped"],
        help="model sets, panoptic_v2 setting (the realistic world, Panoptic's joints)",
    )
    args = ap.parse_args()
    try:
        print(
            run(
                real=args.real, itop=args.itop, panoptic=args.panoptic, panoptic_v2=args.panoptic_v2
            )
        )
    except ConfigError as e:
        raise SystemExit(f"rpose bench real_limbs: {e}") from None


if __name__ == "__main__":
    main()
