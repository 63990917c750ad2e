"""Cost of the end-to-end pipeline against the number of people in a frame.

The paper's selling point: the 3D stage (lifting, prior, regressor) works on
15 x 3 numbers per person, so an extra person costs almost nothing next to
the 2D CNN, which runs once per frame whatever the crowd. This benchmark
renders panoptic-like frames (Kinect v2, 512 x 424) with 1 to 8 people,
runs the shipped pipeline (MPM + grouping + lifting/prior + R-Pose) on them
frame by frame (batch 1, after a warm-up) and prints the time per stage.

A third table runs the offline (batched) mode, 8 frames per call, against batch 1
on the same frames: frames/s and the CPU cores it keeps busy.

A second table puts every installed CNN backend (eager, channels-last,
TorchScript, ONNX Runtime: :mod:`rposelib.pose2d.backends`) side by side on the
speed targets' workloads: the whole pipeline at batch 1, one stream, flip test
on, on 320x240 ITOP-like frames with 1 person and 512x424 Panoptic-like frames
with 4 people, per-stage median ms, frames/s, the ratio to the eager path and
the targets (>= 100 and >= 40 frames/s).

Run: ``rpose bench pipeline [--quick]``. The measurements are
:func:`rposelib.experiments.costs.backend_costs` and
:func:`rposelib.experiments.costs.cost_per_people`.
"""

from __future__ import annotations

import argparse
import os
import time

import torch

from rposelib.config import inference_threads
from rposelib.experiments.costs import (
    backend_costs,
    batched_costs,
    cost_per_people,
    format_backend_table,
    format_batched_table,
    format_cost_table,
)


def run(quick: bool = False) -> str:
    """Both tables as Markdown text; ``quick`` times fewer frames and crowd sizes."""
    t0 = time.perf_counter()
    threads = inference_threads()
    rows = backend_costs(frames=5 if quick else 30, threads=threads)
    wait = os.environ.get("OMP_WAIT_POLICY", "unset")
    text = (
        "Every CNN backend, whole pipeline (R-Pose), batch 1, one stream, flip test on\n\n"
        + format_backend_table(rows)
        + f"\nCPU, {threads} intra-op thread(s) (torch and ONNX Runtime), OMP_WAIT_POLICY "
        f"{wait}; medians of {5 if quick else 30} frames per row, the backends in turn on "
        "blocks of 10 frames (each after one untimed frame).\n\n"
    )
    n_off = 16 if quick else 64
    text += (
        "Offline (batched) mode against batch 1, the default backend, flip test on\n\n"
        + format_batched_table(batched_costs(frames=n_off, batch=8, threads=threads))
        + f"\n{n_off} frames per row; CPU cores busy = process CPU time / wall time "
        f"({os.cpu_count()} cores seen).\n\n"
    )
    counts = (1, 4) if quick else (1, 2, 3, 4, 5, 6, 7, 8)
    rows = cost_per_people(counts, frames_per_count=2 if quick else 8, threads=threads)
    return (
        text
        + "Cost against crowd size (the default backend)\n\n"
        + format_cost_table(rows)
        + f"\nCPU, torch threads {torch.get_num_threads()}, batch 1, panoptic-like 512x424 "
        f"frames; {time.perf_counter() - t0:.0f} s in all.\n"
    )


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    print(run(quick=ap.parse_args().quick))
