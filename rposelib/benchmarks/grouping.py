"""Speed of the PAF grouping (peaks, limb scores, matching, assembly) per frame.

Workload: synthetic frames of both presets, one ITOP-style 320x240 frame with
one person and Kinect-style 512x424 frames with exactly 4 people. The maps
are (a) the exact targets of the ground truth, on the detector's grid
(input scale 0.5, stride 8) and on the full-resolution grid (scale 1, stride
8), and (b) when the pretrained MPM is available, its real (noisier) outputs.
Targets (issue 4): <= 5 ms per 320x240 single-person frame and <= 20 ms per
512x424 frame with 4 people.

Run: ``.venv/bin/python -m rposelib.benchmarks.grouping [--quick]``.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from rposelib.frames import label_mask
from rposelib.pose2d.detector import Detector
from rposelib.pose2d.grouping import group
from rposelib.pose2d.targets import make_targets, pad_people
from rposelib.synth import make_frame

TARGET_MS = {"itop": 5.0, "panoptic": 20.0}


def _frames(preset: str, n: int, people: int | None):

    out, i = [], 0
    while len(out) < n and i < 400:
        f = make_frame(preset, 4242, i)
        i += 1
        if people is None or f.num_people == people:
            out.append(f)
    return out


def _gt_maps(frame, scale: float, stride: int = 8):
    h, w = frame.depth.shape
    hs, ws = round(h * scale), round(w * scale)
    grid = ((hs + stride - 1) // stride, (ws + stride - 1) // stride)
    jb, lb = pad_people([frame.joints2d() * scale], [label_mask(frame, "self")])
    heat, pafs = make_targets(jb, lb, grid, stride)
    return heat[0], pafs[0]


def _time(fn, repeats: int) -> np.ndarray:
    fn()  # warm-up
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return np.asarray(ts) * 1e3


def run(quick: bool = False) -> str:
    """The table as text (quick: fewer frames and repeats)."""
    n_frames, repeats = (3, 5) if quick else (10, 20)
    rows = []
    sets = {"itop": _frames("itop", n_frames, 1), "panoptic": _frames("panoptic", n_frames, 4)}
    for preset, frames in sets.items():
        shape = frames[0].depth.shape
        for scale in (0.5, 1.0):
            maps = [_gt_maps(f, scale) for f in frames]
            ms = np.concatenate(
                [_time(lambda m=m, s=scale: group(m[0], m[1], 8, s), repeats) for m in maps]
            )
            rows.append((preset, shape, f"ground-truth maps, scale {scale}", maps[0][0].shape[1:],
                         np.mean([f.num_people for f in frames]), ms))  # fmt: skip
    try:
        det = Detector.from_checkpoint()
        for preset, frames in sets.items():
            heat, pafs = det.predict_maps(np.stack([f.depth for f in frames]))
            ms = np.concatenate(
                [
                    _time(lambda h=h, p=p: group(h, p, det.stride, det.input_scale), repeats)
                    for h, p in zip(heat, pafs, strict=True)
                ]
            )
            rows.append((preset, frames[0].depth.shape, "pretrained MPM outputs",
                         heat.shape[2:], np.mean([f.num_people for f in frames]), ms))  # fmt: skip
    except Exception as exc:  # noqa: BLE001 - the checkpoint is optional here
        rows.append(("-", "-", f"pretrained MPM unavailable ({type(exc).__name__})", "-", 0, None))
    lines = [
        f"PAF grouping, ms per frame ({platform.processor() or platform.machine()}, "
        f"numpy {np.__version__})",
        "",
        "| frames | size | maps | grid | people | mean ms | median ms | p95 ms | target |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for preset, shape, what, grid, people, ms in rows:
        if ms is None:
            lines.append(f"| {preset} | {shape} | {what} | {grid} | - | - | - | - | - |")
            continue
        target = TARGET_MS[preset]
        ok = "ok" if np.median(ms) <= target else "MISSED"
        lines.append(
            f"| {preset} | {shape[1]}x{shape[0]} | {what} | {grid[1]}x{grid[0]} | {people:.0f} "
            f"| {ms.mean():.2f} | {np.median(ms):.2f} | {np.percentile(ms, 95):.2f} "
            f"| <= {target:.0f} ms {ok} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    print(run(quick=ap.parse_args().quick))
