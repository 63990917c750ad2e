"""3D poses on real depth: the pipeline on real Kinect v1, Xtion and Kinect v2 frames (issue 16).

For each model set (a 2D detector and a folder of regressors; default the
shipped ``data/pose2d/mpm_synth.pt`` and ``data/regressor/itop_*.pt``) this prints:

* on real UTD-MHAD frames of subjects 3 and 4 (Kinect v1, background removed,
  labels from the Kinect SDK tracker mapped to ITOP-15, see
  :mod:`rposelib.datasets.utd`): the multi-person protocol of
  :func:`rposelib.pipeline.evaluate_pipeline` (a person the pipeline misses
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
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rposelib import skeleton as sk
from rposelib.benchmarks.real2d import UTD_TEST_SUBJECTS, utd_test_frames
from rposelib.benchmarks.realism import KNOWN_PEOPLE
from rposelib.config import DATA_DIR
from rposelib.errors import ConfigError
from rposelib.frames import Frame
from rposelib.metrics.pose3d import PartTable, offset_free_errors
from rposelib.pipeline import Pipeline, evaluate_pipeline
from rposelib.pose2d.detector import Detector
from rposelib.pose3d.prior import LimbPrior
from rposelib.pose3d.regressor import VARIANT_LABELS, VARIANTS, load_regressor
from rposelib.synth.realism import load_reference_frames, reference_dir

os.environ.setdefault("OPEN3D_DISABLE_WEB_VISUALIZER", "true")

__all__ = ["ModelSet", "parse_models", "UTDScores", "score_utd", "reference_people", "run"]

#: Every k-th UTD-MHAD frame of subjects 3-4 (default run, --quick).
UTD_STRIDE = (2, 10)
#: AP distance, metres.
THRESHOLD = 0.10


@dataclass(frozen=True)
class ModelSet:
    """A 2D detector and the regressors run after it.

    Attributes:
        label: name in the tables.
        detector: detector checkpoint (None = the shipped MPM).
        regressors: folder of ``compact-<variant>.pt`` files (``rpose train3d``)
            with their ``prior.npz``, or of ``<setting>_<variant>.pt`` files
            (``data/regressor``, prior from ``data/prior``); None = the shipped ones.
        setting: ``"itop"`` or ``"panoptic"``, the shipped files' prefix.
    """

    label: str
    detector: Path | None = None
    regressors: Path | None = None
    setting: str = "itop"

    def regressor_paths(self) -> dict[str, Path]:
        """variant -> checkpoint path, for every variant found."""
        folder = self.regressors or DATA_DIR / "regressor"
        found = {}
        for v in VARIANTS:
            for name in (f"compact-{v}.pt", f"{self.setting}_{v}.pt"):
                if (folder / name).is_file():
                    found[v] = folder / name
                    break
        return found

    def prior_path(self) -> Path:
        """The limb prior the regressors were trained with."""
        if self.regressors is not None and (self.regressors / "prior.npz").is_file():
            return self.regressors / "prior.npz"
        return DATA_DIR / "prior" / f"{self.setting}_synth.npz"


def parse_models(text: str) -> ModelSet:
    """``[LABEL=]DETECTOR[,REGRESSOR_DIR]`` as a :class:`ModelSet` (checked to exist)."""
    label, _, rest = text.rpartition("=")
    det_text, _, reg_text = rest.partition(",")
    det = Path(det_text) if det_text and det_text != "shipped" else None
    reg = Path(reg_text) if reg_text else None
    if det is not None and not det.is_file():
        raise ConfigError(f"--models {text!r}: no detector checkpoint {det}")
    if reg is not None and not reg.is_dir():
        raise ConfigError(f"--models {text!r}: no regressor folder {reg}")
    return ModelSet(label or text, det, reg)


@dataclass
class UTDScores:
    """One variant's result on the UTD-MHAD test frames.

    Attributes:
        raw: per-joint AP / MPJPE against the labels as they are.
        offset_free: the same after removing each joint's mean offset.
        offsets: (J, 3) metres, the removed mean offsets (prediction - label).
        found: ground-truth people matched (of ``people``).
        people: ground-truth people.
        false: accepted people matched to no one.
    """

    raw: PartTable
    offset_free: PartTable
    offsets: np.ndarray
    found: int
    people: int
    false: int


def _pipelines(models: ModelSet) -> dict[str, Pipeline]:
    det = Detector.from_checkpoint(models.detector)
    prior = LimbPrior.load(models.prior_path())
    out = {"lifted": Pipeline(det, prior, None, "lifted")}
    for v, path in models.regressor_paths().items():
        reg, ck = load_regressor(path, variant=v, return_checkpoint=True)
        opts = (ck.get("trained_on") or {}).get("lift_options")
        out[v] = Pipeline(det, prior, reg, v, lift_options=opts)
    return out


def score_utd(pipeline: Pipeline, frames: Sequence[Frame]) -> UTDScores:
    """Run ``pipeline`` on labelled frames (one person each) and score it raw and offset-free."""
    ev = evaluate_pipeline(pipeline, frames, threshold=THRESHOLD)
    gt = np.concatenate([f.joints3d() for f in frames])
    pred = np.full(gt.shape, np.nan)
    for g, (f, row) in enumerate(ev.match):
        if row >= 0:
            pred[g] = ev.results[f].people[row].joints3d
    free, offsets = offset_free_errors(pred, gt, ev.valid)
    return UTDScores(
        raw=PartTable.from_errors(ev.errors, ev.valid, THRESHOLD),
        offset_free=PartTable.from_errors(free, ev.valid, THRESHOLD),
        offsets=offsets,
        found=ev.report.n_matched,
        people=ev.report.n_gt,
        false=ev.report.n_false,
    )


def reference_people(pipeline: Pipeline, refs: Sequence) -> list[tuple[str, int, int | None]]:
    """``(file, people accepted, people standing)`` on each unlabelled reference frame."""
    out = []
    for r in refs:
        found = len(pipeline(r.depth, r.camera))
        out.append((r.name, found, KNOWN_PEOPLE.get(r.name)))
    return out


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
        pipes = _pipelines(m)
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
