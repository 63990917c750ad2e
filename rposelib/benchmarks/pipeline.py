"""Cost of the end-to-end pipeline against the number of people in a frame.

The paper's selling point: the 3D stage (lifting, prior, regressor) works on
15 x 3 numbers per person, so an extra person costs almost nothing next to
the 2D CNN, which runs once per frame whatever the crowd. This benchmark
renders panoptic-like frames (Kinect v2, 512 x 424) with 1 to 8 people,
runs the shipped pipeline (MPM + grouping + lifting/prior + R-Pose) on them
frame by frame (batch 1, after a warm-up) and prints the time per stage.

Run: ``rpose bench pipeline [--quick]``. The measurement is
:func:`rposelib.experiments.costs.cost_per_people`.
"""

from __future__ import annotations

import argparse
import time

from rposelib.experiments.costs import cost_per_people, format_cost_table


def run(quick: bool = False) -> str:
    counts = (1, 2, 4, 8) if quick else (1, 2, 3, 4, 5, 6, 7, 8)
    t0 = time.perf_counter()
    rows = cost_per_people(counts, frames_per_count=3 if quick else 8)
    return (
        format_cost_table(rows) + f"\nCPU, torch threads 2, batch 1, panoptic-like 512x424 frames; "
        f"{time.perf_counter() - t0:.0f} s in all.\n"
    )


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    print(run(quick=ap.parse_args().quick))
