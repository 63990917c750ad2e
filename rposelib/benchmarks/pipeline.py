"""Cost of the end-to-end pipeline against the number of people in a frame.

The paper's selling point: the 3D stage (lifting, prior, regressor) works on
15 x 3 numbers per person, so an extra person costs almost nothing next to
the 2D CNN, which runs once per frame whatever the crowd. This benchmark
renders panoptic-like frames (Kinect v2, 512 x 424) with 1 to 8 people,
runs the shipped pipeline (MPM + grouping + lifting/prior + R-Pose) on them
frame by frame (batch 1, after a warm-up) and prints the time per stage.

Run: ``.venv/bin/python benchmarks/bench_pipeline.py [--quick]``.
"""

from __future__ import annotations

import argparse
import time

import matplotlib.pyplot as plt
import numpy as np
import torch

from rposelib.pipeline import STAGES, Pipeline
from rposelib.synth import generate


def cost_per_people(
    counts: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7, 8),
    frames_per_count: int = 8,
    variant: str = "rpose",
    seed: int = 11,
    threads: int = 2,
    pipeline: Pipeline | None = None,
) -> list[dict]:
    """Per-stage milliseconds per frame for frames holding each number of people.

    Args:
        counts: numbers of people to render.
        frames_per_count: frames averaged per count.
        variant: pipeline variant (see :data:`rposelib.pipeline.PIPELINE_VARIANTS`).
        seed: synthetic scene seed.
        threads: torch threads.
        pipeline: the pipeline to time (default: the shipped panoptic one of ``variant``).

    Returns:
        One dict per count: ``people`` (asked), ``found`` (mean people the
        pipeline returned), ``rendered`` (mean people actually placed), and the
        mean milliseconds of every stage plus ``total`` and ``3d`` (lifting + regressor).
    """

    torch.set_num_threads(threads)
    pipe = pipeline or Pipeline.from_pretrained(variant, setting="panoptic")
    rows = []
    for n in counts:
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


def format_table(rows: list[dict]) -> str:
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


def plot(rows: list[dict], path=None):
    """Stacked bars of the per-stage time against the number of people."""

    fig, ax = plt.subplots(figsize=(7, 3.6))
    x = np.array([r["people"] for r in rows])
    bottom = np.zeros(len(rows))
    for stage, colour in zip(STAGES, ("#4c72b0", "#55a868", "#c44e52", "#8172b2"), strict=True):
        h = np.array([r[stage] for r in rows])
        ax.bar(x, h, bottom=bottom, color=colour, label=stage)
        bottom += h
    ax.set_xlabel("people in the frame")
    ax.set_ylabel("ms per frame (CPU, batch 1)")
    ax.set_title("Pipeline cost per stage against the number of people")
    ax.legend()
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def run(quick: bool = False) -> str:
    counts = (1, 2, 4, 8) if quick else (1, 2, 3, 4, 5, 6, 7, 8)
    t0 = time.perf_counter()
    rows = cost_per_people(counts, frames_per_count=3 if quick else 8)
    return (
        format_table(rows) + f"\nCPU, torch threads 2, batch 1, panoptic-like 512x424 frames; "
        f"{time.perf_counter() - t0:.0f} s in all.\n"
    )


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    print(run(quick=ap.parse_args().quick))
