"""Real depth frames in the study and the benchmarks: loading, scoring, pictures (issue 16).

The shared core of ``rpose bench real3d``, ``rpose bench people``, ``rpose bench
finetune_real`` and the "real frames" section of ``rpose reproduce``:

* :func:`utd_test_frames`: the UTD-MHAD test subjects 3-4 of the reference file
  ``utd_mhad_s1-4.npz`` (subjects 1-2 are for fine-tuning);
* :func:`score_utd`: a pipeline on labelled real frames, scored raw and
  offset-free (:func:`rposelib.metrics.pose3d.offset_free_errors`);
* :func:`reference_people`: the people accepted on the unlabelled real frames
  against :data:`KNOWN_PEOPLE`, the people standing there;
* :func:`real_frames_section`: all of it for the shipped pipeline, as a report
  section with an overlay picture.

The real frames are never copied into the project: they are read from
``../shared/real/`` (:func:`rposelib.synth.realism.reference_dir`) or a folder
given by the caller.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from rposelib import skeleton as sk
from rposelib.config import DATA_DIR
from rposelib.datasets.utd import load_mapped_npz
from rposelib.errors import ConfigError
from rposelib.experiments.evaluation import evaluate_pipeline
from rposelib.experiments.regressors import regressor_files
from rposelib.frames import Frame
from rposelib.metrics.pose3d import PartTable, offset_free_errors
from rposelib.pipeline import Pipeline, default_person_score
from rposelib.pose2d.detector import DEFAULT_CHECKPOINT, Detector
from rposelib.pose3d.prior import LimbPrior
from rposelib.pose3d.regressor import VARIANT_LABELS, load_regressor
from rposelib.synth.labels import PANOPTIC_LABEL_LIMB_LENGTHS
from rposelib.synth.realism import load_reference_frames
from rposelib.viz.overlay import plot_frames_grid

__all__ = [
    "KNOWN_PEOPLE",
    "UTD_TEST_SUBJECTS",
    "THRESHOLD",
    "REFERENCE_LENGTHS",
    "LIMB_FAMILIES",
    "family_lengths",
    "limb_length_errors",
    "utd_test_frames",
    "ModelSet",
    "parse_models",
    "UTDScores",
    "model_pipelines",
    "score_utd",
    "reference_people",
    "real_frames_section",
]

#: People in the unlabelled reference frames, from the reference folder's README.md ("1 person",
#: "3 people").
KNOWN_PEOPLE = {
    "ITOP_train_000000000053.npy": 1,
    "ITOP_side_00_02254.npy": 1,
    "panoptic_depth_02_000000005014.mat": 3,
    "panoptic_pose3_depth_02_000000000326.mat": 1,
}
#: The UTD-MHAD subjects scored (1-2 are kept for fine-tuning).
UTD_TEST_SUBJECTS = (3, 4)
#: AP distance, metres.
THRESHOLD = 0.10


#: Reference mean limb length (metres) per family, by setting: ITOP's means, and the
#: official Residual Pose prior fitted on real Panoptic poses (Panoptic's joint definitions).
REFERENCE_LENGTHS: dict[str, dict[str, float]] = {
    "itop": dict(sk.ITOP_MEAN_LIMB_LENGTHS),
    "panoptic": dict(PANOPTIC_LABEL_LIMB_LENGTHS),
    "panoptic_v2": dict(PANOPTIC_LABEL_LIMB_LENGTHS),
}
#: The limb families, side-free (``rposelib.skeleton.limb_family`` names).
LIMB_FAMILIES: tuple[str, ...] = tuple(sk.ITOP_MEAN_LIMB_LENGTHS)


def family_lengths(people: Sequence[np.ndarray]) -> dict[str, float]:
    """Mean length (metres) per limb family over people (15, 3) and both sides (nan if none).

    Args:
        people: (15, 3) metres per person; non-finite joints leave their limbs out.
    """
    if not people:
        return dict.fromkeys(LIMB_FAMILIES, float("nan"))
    lengths = sk.limb_lengths(np.asarray(people, dtype=np.float64))  # (P, L)
    out = {}
    for fam in LIMB_FAMILIES:
        cols = [k for k in range(sk.NUM_LIMBS) if sk.limb_family(k) == fam]
        vals = lengths[:, cols].ravel()
        vals = vals[np.isfinite(vals)]
        out[fam] = float(vals.mean()) if len(vals) else float("nan")
    return out


def limb_length_errors(lengths: dict[str, float], setting: str) -> dict[str, float]:
    """Relative error (length / reference - 1) per limb family, and its mean absolute
    value (key ``"mean_abs"``), of :func:`family_lengths` ``lengths`` against
    :data:`REFERENCE_LENGTHS` of ``setting``."""
    ref = REFERENCE_LENGTHS[setting]
    out = {f: lengths[f] / ref[f] - 1.0 for f in LIMB_FAMILIES}
    vals = [abs(v) for v in out.values() if np.isfinite(v)]
    out["mean_abs"] = float(np.mean(vals)) if vals else float("nan")
    return out


def utd_test_frames(folder: str | os.PathLike, stride: int) -> list[Frame]:
    """Every ``stride``-th UTD-MHAD frame of subjects 3-4 from ``folder/utd_mhad_s1-4.npz``.

    Depth (240, 320) float32 metres; one person whose ``joints2d`` are the 3D
    labels projected with :data:`~rposelib.camera.ITOP_XTION`; every tracked
    joint counts as visible (the tracker labels them all). Returns [] when the
    file is missing.
    """
    path = Path(folder) / "utd_mhad_s1-4.npz"
    if not path.is_file():
        return []
    frames = load_mapped_npz(path, subjects=UTD_TEST_SUBJECTS)[::stride]
    for f in frames:
        f.people[0].visible = f.people[0].valid.copy()
    return frames


@dataclass(frozen=True)
class ModelSet:
    """A 2D detector and the regressors run after it.

    Attributes:
        label: name in the tables.
        detector: detector checkpoint (None = the shipped MPM).
        regressors: folder of ``compact-<variant>.pt`` files (``rpose train3d``)
            with their ``prior.npz``, or of ``<setting>_<variant>.pt`` files
            (``data/regressor``, prior from ``data/prior``); None = the shipped ones.
        setting: one of :data:`~rposelib.pipeline.PIPELINE_SETTINGS`, the shipped files' prefix.
    """

    label: str
    detector: Path | None = None
    regressors: Path | None = None
    setting: str = "itop"

    def files(self) -> tuple[dict[str, Path], Path]:
        """``(variant -> checkpoint path, prior path)``, see :func:`regressor_files`."""
        return regressor_files(self.regressors or DATA_DIR / "regressor", self.setting)

    def regressor_paths(self) -> dict[str, Path]:
        """variant -> checkpoint path, for every variant found."""
        return self.files()[0]

    def prior_path(self) -> Path:
        """The limb prior the regressors were trained with."""
        return self.files()[1]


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


def model_pipelines(models: ModelSet, **kwargs: Any) -> dict[str, Pipeline]:
    """``"lifted"`` and every regressor variant of ``models`` as pipelines sharing one detector.

    ``kwargs`` go to every :class:`Pipeline` (e.g. ``person_score``).
    """
    det = Detector.from_checkpoint(models.detector)
    prior = LimbPrior.load(models.prior_path())
    out = {"lifted": Pipeline(det, prior, None, "lifted", **kwargs)}
    for v, path in models.regressor_paths().items():
        reg, ck = load_regressor(path, variant=v, return_checkpoint=True)
        opts = (ck.get("trained_on") or {}).get("lift_options")
        out[v] = Pipeline(det, prior, reg, v, lift_options=opts, **kwargs)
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


def _setting_of(camera) -> str:
    return "panoptic" if camera.width == 512 else "itop"


def real_frames_section(
    folder: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    stride: int = 2,
    detector: str | os.PathLike | None = None,
) -> tuple[str, dict[str, Any]]:
    """The "real frames" section of the report, with the shipped pipeline.

    On UTD-MHAD subjects 3-4 (every ``stride``-th frame): AP@10cm raw and
    offset-free of the lifted-only baseline and every shipped ITOP-setting
    regressor, per part for R-Pose, people found and false people; on the
    unlabelled ITOP and Panoptic frames: the people accepted (the setting's
    shipped pipeline, person score as :meth:`Pipeline.from_pretrained` applies it)
    against the people standing there; an overlay picture ``real_frames.png`` in
    ``out_dir`` (the reference frames and two UTD-MHAD frames, ground truth solid,
    predictions dashed).

    Returns:
        ``(markdown, results)``; ``("", {})`` when ``folder`` holds none of the files.
    """
    folder = Path(folder)
    utd = utd_test_frames(folder, stride)
    refs = [r for r in load_reference_frames(folder, utd_frames=0) if r.joints2d is None]
    if not utd and not refs:
        return "", {}
    det_path = Path(detector) if detector is not None else DATA_DIR / DEFAULT_CHECKPOINT
    score = default_person_score(det_path)
    results: dict[str, Any] = {"folder": str(folder), "detector": det_path.name}
    md = [
        f"Real sensor frames from `{folder}` (never copied into the project), the shipped "
        f"models (detector `{det_path.name}`, person score "
        f"{'on' if score is not None else 'off'}). UTD-MHAD labels come from the Kinect SDK "
        "tracker, whose joint definitions differ from ITOP's: *offset-free* removes each "
        "joint's mean offset (fitted on these frames, so an upper bound of a fixed "
        "correction).\n",
    ]
    pics: list[tuple[Frame, np.ndarray | None, str]] = []
    if utd:
        pipes = model_pipelines(ModelSet("shipped", detector), person_score=score)
        rows = [
            f"| variant | mAP@10cm raw | offset-free | people found (of {len(utd)}) | false |",
            "|---|---:|---:|---:|---:|",
        ]
        results["utd"] = {}
        for v, pipe in pipes.items():
            s = score_utd(pipe, utd)
            results["utd"][v] = {
                "raw": s.raw.as_dict(),
                "offset_free": s.offset_free.as_dict(),
                "offsets_m": s.offsets,
                "found": s.found,
                "false": s.false,
            }
            rows.append(
                f"| {VARIANT_LABELS.get(v, 'Lifted only')} | {s.raw.mAP:.1f} | "
                f"{s.offset_free.mAP:.1f} | {s.found} | {s.false} |"
            )
            if v == "rpose":
                raw, free = s.raw.ap_parts(), s.offset_free.ap_parts()
                parts = [
                    "| part | " + " | ".join(sk.BODY_PART_NAMES) + " |",
                    "|---|" + "---:|" * len(sk.BODY_PART_NAMES),
                    "| R-Pose raw | "
                    + " | ".join(f"{raw[p]:.0f}" for p in sk.BODY_PART_NAMES)
                    + " |",
                    "| R-Pose offset-free | "
                    + " | ".join(f"{free[p]:.0f}" for p in sk.BODY_PART_NAMES)
                    + " |",
                ]
                for f in (utd[0], utd[len(utd) // 2]):
                    found = pipe(f.depth, f.camera)
                    kp = np.stack([p.joints2d for p in found]) if found else None
                    pics.append((f, kp, f"UTD {f.meta['id']} (solid: tracker)"))
        md.append(
            f"### UTD-MHAD subjects {'-'.join(map(str, UTD_TEST_SUBJECTS))} (Kinect v1, "
            f"{len(utd)} frames)\n\n" + "\n".join(rows) + "\n\n" + "\n".join(parts) + "\n"
        )
    if refs:
        # panoptic_v2: the realistic-world regressors, measured on the Kinect v2 frames'
        # limbs beside the first world's (same detector, so the same people are accepted)
        settings = ("itop", "panoptic", "panoptic_v2")
        pipes = {s: Pipeline.from_pretrained("rpose", s, detector=det_path) for s in settings}
        rows = ["| frame | sensor | accepted | standing |", "|---|---|---:|---:|"]
        results["reference"] = {}
        joints: dict[str, list[np.ndarray]] = {s: [] for s in settings}
        for r in refs:
            setting = _setting_of(r.camera)
            people = pipes[setting](r.depth, r.camera)  # once: counted, drawn and measured
            name, found, standing = r.name, len(people), KNOWN_PEOPLE.get(r.name)
            results["reference"][name] = {"accepted": found, "standing": standing}
            rows.append(f"| {name} | {r.sensor} | {found} | {standing} |")
            joints[setting] += [p.joints3d for p in people]
            if setting == "panoptic":
                joints["panoptic_v2"] += [
                    p.joints3d for p in pipes["panoptic_v2"](r.depth, r.camera)
                ]
            kp = np.stack([p.joints2d for p in people]) if people else None
            frame = Frame(depth=r.depth, camera=r.camera, people=[])
            pics.append((frame, kp, f"{Path(name).stem}: {found} / {standing}"))
        false = sum(
            max(v["accepted"] - (v["standing"] or 0), 0) for v in results["reference"].values()
        )
        results["reference_false_people"] = false
        errs = {s: limb_length_errors(family_lengths(j), s) for s, j in joints.items() if j}
        results["reference_limb_errors"] = errs
        limbs = [
            "| setting | people | " + " | ".join(LIMB_FAMILIES) + " | mean abs. |",
            "|---|---:|" + "---:|" * (len(LIMB_FAMILIES) + 1),
        ] + [
            f"| {s} | {len(joints[s])} | "
            + " | ".join(f"{100 * e[f]:+.0f}%" for f in LIMB_FAMILIES)
            + f" | {100 * e['mean_abs']:.1f}% |"
            for s, e in errs.items()
        ]
        md.append(
            "### Unlabelled ITOP (Xtion) and CMU Panoptic (Kinect v2) frames\n\n"
            + "\n".join(rows)
            + f"\n\nFalse people: {false}.\n\n"
            "Limb lengths of the accepted people against each setting's label lengths "
            "(ITOP's means; the official prior fitted on real Panoptic poses, whose joints "
            "follow Panoptic's definitions), relative error (`rpose bench real_limbs`). "
            "`panoptic_v2` is the setting trained on the realistic world, whose joints "
            "follow Panoptic's definitions:\n\n" + "\n".join(limbs) + "\n"
        )
    fig = plot_frames_grid([p[0] for p in pics], [p[1] for p in pics], [p[2] for p in pics])
    out = Path(out_dir) / "real_frames.png"
    fig.savefig(out, dpi=80)
    plt.close(fig)
    md.append("![](real_frames.png)\n")
    return "\n".join(md), results
