"""Table 1 analogue: the three 2D CNNs (MPM, RPM, HG) on this CPU.

For each architecture: parameters (ours, for 15 joints and 14 limbs, and the
paper's), CPU frames/s of the CNN alone at 320x240 (ITOP) and 512x424
(Kinect v2) inputs, batch 1, after a warm-up, with the current torch thread
count; and, unless ``--quick``, the 2D F-score (:mod:`rposelib.metrics.pose2d`)
each one reaches on held-out synthetic frames of both presets after the same
small training budget (same frames, same number of steps and batch size,
same augmentation and seed). The paper's FPS were measured on a GTX 1050 and
its F-scores after full training on ITOP; compare the ordering, not the values.

Run: ``.venv/bin/python -m rposelib.benchmarks.pose2d [--quick] [--steps N | --minutes M]
[--out FILE]`` (``--minutes``: the equal budget is M minutes of training each, which
on a CPU gives the small MPM many more steps than RPM or HG);
``--pretrained [--fresh N]`` instead prints the F-scores of the committed
pretrained MPM on the tiny test sets and on N freshly generated frames per preset.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np
import torch

from rposelib.datasets.shards import load_tiny
from rposelib.experiments.costs import CNN_SIZES, PAPER_TABLE1, cnn_fps
from rposelib.experiments.synthetic import synth_frames
from rposelib.pose2d.detector import Detector
from rposelib.pose2d.models import build_model, count_parameters
from rposelib.pose2d.train import TrainConfig, evaluate_detector, prepare_samples, train


def train_budget(
    arch: str, steps: int, train_n: int, test_n: int, seed: int = 0, minutes: float | None = None
) -> dict:
    """F-score per preset of ``arch`` after ``steps`` steps (batch 8) on synthetic frames.

    With ``minutes``, the budget is wall-clock time instead: the network trains for
    that long (learning rate decayed over the time) and ``steps`` is ignored.
    Returns ``{"minutes", "steps", "itop", "panoptic"}``.
    """

    samples = []
    for k, preset in enumerate(("itop", "panoptic")):
        samples += prepare_samples(synth_frames(preset, train_n, 2000 + k, progress=False), 0.5)
    if minutes:
        budget = dict(epochs=10**6, steps_per_epoch=None, max_minutes=minutes)
    else:  # an epoch is at most one pass over the frames: split `steps` into whole epochs
        fits = [d for d in range(1, steps + 1) if steps % d == 0 and d * 8 <= max(8, len(samples))]
        per_epoch = max(fits)
        budget = dict(epochs=steps // per_epoch, steps_per_epoch=per_epoch)
    cfg = TrainConfig(
        arch=arch, batch_size=8, canvas=(96, 128), seed=seed, threads=torch.get_num_threads(),
        decay_start=0.6, **budget,
    )  # fmt: skip
    t = time.perf_counter()
    model, hist = train(cfg, samples, None, progress=False, log=None)
    det = Detector(model, cfg.input_scale)
    out = {"minutes": (time.perf_counter() - t) / 60, "steps": len(hist["step_loss"])}
    for preset in ("itop", "panoptic"):
        frames = list(synth_frames(preset, test_n, 3000, progress=False))
        out[preset] = evaluate_detector(det, frames).max_fscore
    return out


def evaluate_pretrained(path: str | None = None, fresh: int = 200, seed: int = 777) -> str:
    """Maximum F-score of a pretrained detector on the tiny test sets and on fresh frames.

    Args:
        path: checkpoint (default: the committed ``data/pose2d/mpm_synth.pt``).
        fresh: freshly generated synthetic test frames per preset.
        seed: their generator seed (disjoint from the training seeds 1000+).
    """

    det = Detector.from_checkpoint(path)
    lines = [
        f"Pretrained detector {det.meta['path']} (input scale {det.input_scale})",
        "",
        "| test set | frames | people | max F | P | R | best score threshold |",
        "|---|---|---|---|---|---|---|",
    ]
    sets = []
    for preset in ("itop", "panoptic"):
        try:
            sets.append((f"data/synth/{preset}_test (tiny)", load_tiny(f"{preset}_test")))
        except Exception as exc:  # noqa: BLE001 - report and go on with the fresh frames
            lines.append(f"| {preset}_test | unavailable ({type(exc).__name__}) | | | | | |")
        if fresh:
            frames = list(synth_frames(preset, fresh, seed, progress=False))
            sets.append((f"{preset} fresh (seed {seed})", frames))
    for name, frames in sets:
        rep = evaluate_detector(det, frames)
        i = int(np.argmax(rep.fscore))
        lines.append(
            f"| {name} | {len(frames)} | {rep.n_gt_people} | {rep.max_fscore:.3f} "
            f"| {rep.precision[i]:.3f} | {rep.recall[i]:.3f} | {rep.best_threshold:.2f} |"
        )
    return "\n".join(lines)


def run(
    quick: bool = False,
    steps: int = 150,
    train_n: int = 150,
    test_n: int = 30,
    minutes: float | None = None,
) -> str:
    """The table as text; ``quick`` skips the training columns and times fewer passes.

    ``minutes`` makes the equal training budget wall-clock time instead of steps.
    """
    repeats = 5 if quick else 10
    rows = []
    for arch in ("mpm", "rpm", "hg"):
        model = build_model(arch, seed=0)
        fps = [cnn_fps(model, hw, repeats) for hw in CNN_SIZES]
        res = None if quick else train_budget(arch, steps, train_n, test_n, minutes=minutes)
        rows.append((arch, count_parameters(model), fps, res))
    lines = [
        f"Table 1 analogue on this CPU ({platform.machine()}, torch {torch.__version__}, "
        f"{torch.get_num_threads()} thread(s))",
        "",
        "| CNN | params (ours) | params (paper) | FPS 320x240 | FPS 512x424 | FPS (paper, GPU) "
        "| F itop | F panoptic | train min | train steps |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for arch, n, fps, res in rows:
        p = PAPER_TABLE1[arch]
        f_i = f"{res['itop']:.3f}" if res else "-"
        f_p = f"{res['panoptic']:.3f}" if res else "-"
        mins = f"{res['minutes']:.1f}" if res else "-"
        n_steps = str(res["steps"]) if res else "-"
        lines.append(
            f"| {p['name']} | {n / 1e6:.3f} M | {p['params']} | {fps[0]:.1f} | {fps[1]:.1f} "
            f"| {p['fps']} | {f_i} | {f_p} | {mins} | {n_steps} |"
        )
    if not quick:
        budget = f"{minutes:g} minutes of training each" if minutes else f"{steps} steps each"
        lines += [
            "",
            f"Equal training budget: {budget}, in steps of 8 canvases 96x128 (input scale "
            f"0.5) on {train_n} + {train_n} synthetic frames (itop + panoptic), same frames, "
            f"augmentation and seed (0), {torch.get_num_threads()} thread(s); F = maximum "
            f"F-score on {test_n} + {test_n} held-out synthetic frames (seed 3000).",
        ]
    return "\n".join(lines)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="parameters and speed only")
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument(
        "--minutes", type=float, default=None, help="equal wall-clock budget instead of steps"
    )
    ap.add_argument("--train-frames", type=int, default=150)
    ap.add_argument("--test-frames", type=int, default=30)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--out", default=None, help="also write the table to this file")
    ap.add_argument(
        "--pretrained", action="store_true", help="F-scores of the committed pretrained MPM"
    )
    ap.add_argument("--fresh", type=int, default=200, help="fresh test frames per preset")
    a = ap.parse_args()
    if a.threads:
        torch.set_num_threads(a.threads)
    if a.pretrained:
        table = evaluate_pretrained(fresh=a.fresh)
    else:
        table = run(a.quick, a.steps, a.train_frames, a.test_frames, a.minutes)
    print(table)
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(table + "\n")
