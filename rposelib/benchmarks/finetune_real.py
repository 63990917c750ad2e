"""Fine-tuning on real labelled frames: a learning curve on UTD-MHAD (issue 16, part 4).

The synthetic-only models (a 2D detector and an ITOP-setting R-Pose regressor;
default the shipped ones) are fine-tuned on N real UTD-MHAD frames of subjects
1 and 2 (Kinect v1, labels from the Kinect SDK tracker; N frames spread evenly
over the 607 frames of those subjects in ``utd_mhad_s1-4.npz``, so every action
is represented), both stages:

* 2D: ``rpose train2d --init DETECTOR --data "utd_mhad_s1-4.npz#subjects=1,2&frames=N"``
  (:func:`rposelib.experiments.detectors.train_detector`), a fixed number of steps
  whatever N, labels = every tracked joint, then the base detector's grouping
  thresholds and flip test;
* 3D: ``rpose train3d --init REGRESSORS --data ...`` on the fine-tuned detector's
  detections (:func:`rposelib.experiments.regressors.finetune_regressors`).

Each row is then scored on subjects 3 and 4 (every second frame), raw and
offset-free, as :mod:`rposelib.benchmarks.real3d` does; N = 0 is the
synthetic-only pair. The release holds 8 subjects; the reference file has 4,
so the curve ends at the 607 frames of subjects 1-2 (the issue's 1,000-frame
point needs the full release: pass its folder with ``--utd``).

Usage::

    .venv/bin/python -m rposelib.benchmarks.finetune_real [--quick] [--sizes 0 100 300 607] \\
        [--detector CKPT] [--regressors DIR] [--steps 300] [--out build/finetune]
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Sequence
from pathlib import Path

from rposelib import skeleton as sk
from rposelib.checkpoints import load_checkpoint, save_checkpoint
from rposelib.config import BUILD_DIR, DATA_DIR
from rposelib.experiments.detectors import train_detector
from rposelib.experiments.real import UTD_TEST_SUBJECTS, score_utd, utd_test_frames
from rposelib.experiments.regressors import finetune_regressors, regressor_files
from rposelib.pipeline import Pipeline
from rposelib.pose2d.detector import DEFAULT_CHECKPOINT, Detector
from rposelib.pose2d.train import TrainConfig
from rposelib.pose3d.prior import LimbPrior
from rposelib.pose3d.regressor import load_regressor
from rposelib.synth.realism import reference_dir

__all__ = ["SIZES", "TRAIN_SUBJECTS", "finetune_detector", "run"]

#: Real training frames per row (default run, --quick).
SIZES = ((0, 100, 300, 607), (0, 100))
#: Subjects fine-tuned on (3-4 are the test subjects).
TRAIN_SUBJECTS = (1, 2)
#: 2D fine-tuning steps per row (default run, --quick).
STEPS = (300, 40)


def finetune_detector(
    base: str | Path, spec: str, out: Path, steps: int, seed: int = 0, threads: int = 1
) -> Path:
    """Fine-tune ``base`` on the frames of ``spec`` for ``steps`` steps; returns a detector
    file with the base's grouping thresholds and flip test."""
    base_det = Detector.from_checkpoint(base)
    per_epoch = 50
    cfg = TrainConfig(
        arch=str(load_checkpoint(base, kind="pose2d")["config"]["model"]["arch"]),
        epochs=max(1, -(-steps // per_epoch)),
        steps_per_epoch=min(per_epoch, steps),
        batch_size=6,
        lr=2e-4,
        canvas=(160, 192),
        input_scale=base_det.input_scale,
        label="valid",
        seed=seed,
        threads=threads,
        pos_weight=5.0,
    )
    raw = out.with_name(out.stem + "-raw.pt")
    train_detector(cfg, raw, data=[spec], init=base, progress=False, command=f"finetune {spec}")
    ck = load_checkpoint(raw, kind="pose2d")
    config = dict(ck["config"])
    config["grouping"] = base_det.params.to_dict()
    config["flip_test"] = base_det.flip_test
    prov = dict(ck.get("trained_on") or {})
    prov["grouping_from"] = str(base)
    save_checkpoint(
        out, ck["model"], config, ck["state_dict"], trained_on=prov, extra={}, kind="pose2d"
    )
    return out


def run(
    quick: bool = False,
    real: str | os.PathLike | None = None,
    sizes: Sequence[int] | None = None,
    detector: str | os.PathLike | None = None,
    regressors: str | os.PathLike | None = None,
    steps: int | None = None,
    out: str | os.PathLike = BUILD_DIR / "finetune",
    setting: str = "itop",
) -> str:
    """Run the learning curve and return its table as Markdown text."""
    folder = Path(real) if real is not None else reference_dir()
    npz = folder / "utd_mhad_s1-4.npz"
    if not npz.is_file():
        return (
            f"Fine-tuning on real frames: no utd_mhad_s1-4.npz in {folder}; see "
            "../shared/real/README.md for its source"
        )
    k = 1 if quick else 0
    sizes = list(sizes if sizes is not None else SIZES[k])
    steps = int(steps if steps is not None else STEPS[k])
    det_path = Path(detector) if detector is not None else DATA_DIR / DEFAULT_CHECKPOINT
    reg_dir = Path(regressors) if regressors is not None else DATA_DIR / "regressor"
    reg_paths, prior_path = regressor_files(reg_dir, setting)
    if "rpose" not in reg_paths:
        return f"Fine-tuning on real frames: no R-Pose regressor in {reg_dir}"
    prior = LimbPrior.load(prior_path)
    test = utd_test_frames(folder, 2 if not quick else 10)
    out = Path(out)
    subj = ",".join(map(str, TRAIN_SUBJECTS))
    lines = [
        f"Fine-tuning on real UTD-MHAD frames of subjects {subj} (2D: {steps} steps; 3D: 20 "
        f"epochs), tested on {len(test)} frames of subjects "
        f"{'-'.join(map(str, UTD_TEST_SUBJECTS))}; base detector {det_path.name}, base "
        f"regressors {reg_dir}",
        "",
        "| real frames | mAP@10cm raw | offset-free | people found | "
        + " | ".join(sk.BODY_PART_NAMES)
        + " (offset-free) | minutes |",
        "|---:|---:|---:|---:|" + "---:|" * len(sk.BODY_PART_NAMES) + "---:|",
    ]
    for n in sizes:
        t0 = time.perf_counter()
        if n == 0:
            det_n, reg_n = det_path, reg_paths["rpose"]
        else:
            spec = f"{npz}#subjects={subj}&frames={n}"
            det_n = finetune_detector(det_path, spec, out / f"mpm_utd{n}.pt", steps)
            reg_n = finetune_regressors(
                reg_dir,
                [spec],
                variants=("rpose",),
                setting=setting,
                detector=str(det_n),
                epochs=20,
                out=out / f"regressor_utd{n}",
            )["rpose"]
        reg, ck = load_regressor(reg_n, variant="rpose", return_checkpoint=True)
        opts = (ck.get("trained_on") or {}).get("lift_options")
        pipe = Pipeline(Detector.from_checkpoint(det_n), prior, reg, "rpose", lift_options=opts)
        s = score_utd(pipe, test)
        parts = s.offset_free.ap_parts()
        lines.append(
            f"| {n} | {s.raw.mAP:.1f} | {s.offset_free.mAP:.1f} | {s.found}/{s.people} | "
            + " | ".join(f"{parts[p]:.0f}" for p in sk.BODY_PART_NAMES)
            + f" | {(time.perf_counter() - t0) / 60:.1f} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="sizes 0 and 100, 40 steps")
    ap.add_argument("--real", default=None, help="folder of real frames (default ../shared/real)")
    ap.add_argument("--sizes", type=int, nargs="*", default=None, help="real training frames")
    ap.add_argument("--detector", default=None, help="base detector (default: shipped)")
    ap.add_argument("--regressors", default=None, help="base regressor folder (default: shipped)")
    ap.add_argument("--steps", type=int, default=None, help="2D fine-tuning steps per row")
    ap.add_argument("--out", default=str(BUILD_DIR / "finetune"), help="where models go")
    args = ap.parse_args()
    print(
        run(
            quick=args.quick,
            real=args.real,
            sizes=args.sizes,
            detector=args.detector,
            regressors=args.regressors,
            steps=args.steps,
            out=args.out,
        )
    )


if __name__ == "__main__":
    main()
