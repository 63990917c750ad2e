"""What the method costs on this CPU: frames/s of the 2D CNNs, time per stage against crowd size.

The study's Table 1 analogue and cost-per-person figure, notebook 05 and the
benchmarks ``pose2d`` and ``pipeline`` (:mod:`rposelib.benchmarks`) share these
measurements.
"""

from __future__ import annotations

import time

import numpy as np
import torch
from tqdm.auto import tqdm

from rposelib.pipeline import STAGES, Pipeline
from rposelib.synth import generate

__all__ = [
    "PAPER_TABLE1",
    "CNN_SIZES",
    "cnn_fps",
    "cost_per_people",
    "format_cost_table",
]

#: Table 1 of the paper (GTX 1050, ITOP): parameters, frames/s and F-score per CNN.
PAPER_TABLE1 = {
    "mpm": {"name": "MPM", "params": "304.9 K", "fps": 84, "f": 0.96},
    "rpm": {"name": "RPM", "params": "2.84 M", "fps": 35, "f": 0.96},
    "hg": {"name": "HG", "params": "12.9 M", "fps": 18, "f": 0.97},
}
#: Input sizes (H, W) timed: the ITOP Xtion and the Kinect v2 depth.
CNN_SIZES = ((240, 320), (424, 512))


@torch.no_grad()
@torch.inference_mode()
def cnn_fps(model: torch.nn.Module, hw: tuple[int, int], repeats: int) -> float:
    """Frames/s of ``model`` on one (1, 1, H, W) input: 1 / median time of ``repeats``
    passes, after two warm-up passes (the first calls of a shape pay one-off setup)."""
    model.eval()
    x = torch.zeros(1, 1, *hw)
    model(x)
    model(x)
    times = []
    for _ in range(max(1, repeats)):
        t = time.perf_counter()
        model(x)
        times.append(time.perf_counter() - t)
    return 1.0 / float(np.median(times))


def cost_per_people(
    counts: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7, 8),
    frames_per_count: int = 8,
    variant: str = "rpose",
    seed: int = 11,
    threads: int = 2,
    pipeline: Pipeline | None = None,
    progress: bool = False,
) -> list[dict]:
    """Per-stage milliseconds per frame for frames holding each number of people.

    Args:
        counts: numbers of people to render.
        frames_per_count: frames averaged per count.
        variant: pipeline variant (see :data:`rposelib.pipeline.PIPELINE_VARIANTS`).
        seed: synthetic scene seed.
        threads: torch threads.
        pipeline: the pipeline to time (default: the shipped panoptic one of ``variant``).
        progress: show a progress bar over the people counts.

    Returns:
        One dict per count: ``people`` (asked), ``found`` (mean people the
        pipeline returned), ``rendered`` (mean people actually placed), and the
        mean milliseconds of every stage plus ``total`` and ``3d`` (lifting + regressor).
    """

    torch.set_num_threads(threads)
    pipe = pipeline or Pipeline.from_pretrained(variant, setting="panoptic")
    rows = []
    for n in tqdm(counts, desc="people per frame", disable=not progress, leave=False):
        frames = generate("panoptic", frames_per_count, seed + n, people=(n, n))
        cam = frames[0].camera
        pipe(frames[0].depth, cam)  # warm-up
        acc = dict.fromkeys(STAGES, 0.0)
        found = 0
        for f in frames:
            people = pipe(f.depth, cam)
            found += len(people)
            for k in STAGES:
                acc[k] += pipe.last_timings[k]
        ms = {k: 1000 * v / len(frames) for k, v in acc.items()}
        ms["3d"] = ms["lifting"] + ms["regressor"]
        ms["total"] = sum(ms[k] for k in STAGES)
        rows.append(
            {
                "people": n,
                "rendered": float(np.mean([f.num_people for f in frames])),
                "found": found / len(frames),
                **ms,
            }
        )
    return rows


def format_cost_table(rows: list[dict]) -> str:
    """The rows of :func:`cost_per_people` as a Markdown table."""
    head = (
        "| people asked | rendered | found | CNN ms | grouping ms | lifting+prior ms | "
        "regressor ms | 3D stage % of CNN | total ms |\n|---|---|---|---|---|---|---|---|---|\n"
    )
    body = "".join(
        f"| {r['people']} | {r['rendered']:.1f} | {r['found']:.1f} | {r['cnn']:.1f} | "
        f"{r['grouping']:.2f} | {r['lifting']:.2f} | {r['regressor']:.2f} | "
        f"{100 * r['3d'] / max(r['cnn'], 1e-9):.1f} | {r['total']:.1f} |\n"
        for r in rows
    )
    return head + body
