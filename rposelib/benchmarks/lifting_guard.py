"""The lifting guard ``max_gap``: R-Pose accuracy with and without it.

A detected joint whose pixel lands just off the body reads the wall behind the
person or another person in front: a depth error of metres that the residual
regressor cannot undo. ``rposelib.pose3d.lifting.lift(max_gap=...)`` treats a reading
more than ``max_gap`` metres from the person's median depth as a hole, so the
window search or the limb prior fills that joint instead. The paper has no such
guard; ``rposelib.pose3d.lifting.LiftOptions()`` (the default) turns it on.

For each ``max_gap`` (``none`` = the paper's plain lifting) this script lifts the
same detections of the synthetic train / val / test frames of
``rposelib.pose3d.train.prepare_synth_experiment`` (seeds 11 / 12 / 13 + 7919·k), trains
the R-Pose regressor in the compact setting and prints the test AP@10cm per body
part. The 2D detections are made once and kept in ``--cache`` (keyed by the
detector file's sha256 and the frame counts).

Run: ``.venv/bin/python -m rposelib.benchmarks.lifting_guard --preset panoptic
--frames 1500 150 200 --gaps none 0.3 0.4 0.5 0.8 [--out FILE]``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from rposelib.config import BUILD_DIR
from rposelib.experiments.synthetic import SPLIT_SEEDS, synth_chunks
from rposelib.metrics import tables_to_markdown
from rposelib.pose3d.lifting import LiftOptions
from rposelib.pose3d.pairs import LiftedSet, build_lifted_set, find_detector, make_source
from rposelib.pose3d.prior import shipped_prior
from rposelib.pose3d.train import (
    COMPACT,
    PairData,
    evaluate_lifted_set,
    predict_lifted_set,
    train_regressor,
    with_overrides,
)


def split_frames(preset: str, split: str, n: int) -> list[list]:
    """The frames of one split, chunk by chunk (the streams of the training pairs)."""
    return list(synth_chunks(preset, n, SPLIT_SEEDS[split]))


def save_detections(path: Path, kps: dict[str, list[list[np.ndarray]]]) -> Path:
    """Write per-split, per-chunk, per-frame keypoints as one ``.npz`` (no pickle), atomically.

    Array ``"{split}/{chunk}/{frame}"`` holds that frame's (P, J, 3) float32
    keypoints; ``"layout"`` is JSON ``{split: [frames per chunk]}``.
    """
    arrays = {
        f"{s}/{c}/{f}": np.asarray(kp, dtype=np.float32)
        for s, chunks in kps.items()
        for c, chunk in enumerate(chunks)
        for f, kp in enumerate(chunk)
    }
    layout = {s: [len(chunk) for chunk in chunks] for s, chunks in kps.items()}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, layout=np.asarray(json.dumps(layout)), **arrays)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def load_detections(path: Path) -> dict[str, list[list[np.ndarray]]] | None:
    """Keypoints written by :func:`save_detections`, or None when the file is unreadable."""
    try:
        with np.load(path, allow_pickle=False) as z:
            layout = json.loads(str(z["layout"]))
            return {
                s: [[z[f"{s}/{c}/{f}"] for f in range(n)] for c, n in enumerate(counts)]
                for s, counts in layout.items()
            }
    except Exception as exc:  # noqa: BLE001 - any damage means: detect again
        print(f"cached detections {path} are unreadable ({type(exc).__name__}); detecting again")
        return None


def detections(preset: str, frames: dict[str, list[list]], cache: Path, source) -> dict:
    """Per split, per chunk, the detector's keypoints (cached as ``.npz``)."""
    det = find_detector()
    digest = hashlib.sha256(det.read_bytes()).hexdigest()[:12] if det else "none"
    sizes = "-".join(str(sum(len(c) for c in frames[s])) for s in ("train", "val", "test"))
    path = cache / f"guard-kp-{preset}-{sizes}-{digest}.npz"
    if path.is_file():
        kps = load_detections(path)
        if kps is not None:
            return kps
    kps = {s: [source(c) for c in chunks] for s, chunks in frames.items()}
    save_detections(path, kps)
    return kps


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="panoptic", choices=("itop", "panoptic"))
    p.add_argument("--frames", type=int, nargs=3, default=(1500, 150, 200))
    p.add_argument("--gaps", nargs="+", default=["none", "0.3", "0.5", "0.8"])
    p.add_argument("--epochs", type=int, default=None, help="regressor epochs (default compact)")
    p.add_argument("--width", type=int, default=None, help="regressor width (default compact)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--cache", default=str(BUILD_DIR / "pairs"))
    p.add_argument("--out", default=None, help="also write the table to this file")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    n = dict(zip(("train", "val", "test"), args.frames, strict=True))
    frames = {s: split_frames(args.preset, s, k) for s, k in n.items()}
    source = make_source("auto")
    prior = shipped_prior(args.preset)
    kps = detections(args.preset, frames, Path(args.cache), source)
    cfg = replace(with_overrides(COMPACT, epochs=args.epochs, width=args.width), variant="rpose")
    tables, people = {}, []
    for gap in args.gaps:
        opts = LiftOptions.plain() if gap == "none" else LiftOptions(max_gap=float(gap))
        sets = {
            s: LiftedSet.concatenate(
                [
                    build_lifted_set(
                        c, source, prior, "prior", progress=False, keypoints=k, lift_options=opts
                    )
                    for c, k in zip(frames[s], kps[s], strict=True)
                ]
            )
            for s in n
        }
        model, _ = train_regressor(
            cfg,
            PairData.from_lifted_set(sets["train"]),
            PairData.from_lifted_set(sets["val"]),
            progress=False,
        )
        test = sets["test"]
        label = "plain" if gap == "none" else f"max_gap {gap} m"
        tables[f"lifted, {label}"] = evaluate_lifted_set(test)[0]
        tables[f"R-Pose, {label}"] = evaluate_lifted_set(test, predict_lifted_set(model, test))[0]
        people.append(
            f"{label}: {len(test)} people lifted, {int((test.match >= 0).sum())} matched "
            f"of {len(test.gt)}"
        )
        print(f"{label}: R-Pose mAP {tables[f'R-Pose, {label}'].mAP:.2f}", flush=True)
    text = (
        f"### Lifting guard, {args.preset}-style frames "
        f"({n['train']} / {n['val']} / {n['test']} train / val / test; 2D source "
        f"{source.name}; R-Pose, {cfg.setting} setting, {cfg.epochs} epochs)\n\n"
        + tables_to_markdown(tables, "ap")
        + "\n"
        + "\n".join(f"- {line}" for line in people)
        + f"\n\n({time.perf_counter() - t0:.0f} s, {args.threads} thread(s))\n"
    )
    print(text)
    if args.out:
        Path(args.out).write_text(text)
    assert all(np.isfinite(t.mAP) for t in tables.values())


if __name__ == "__main__":
    main()
