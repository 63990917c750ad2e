"""People over time: identity switches, MPJPE, jitter on synthetic sequences; `rpose run` speed.

For each setting (4-person Panoptic-like sequences, one-person ITOP-like
sequences; :func:`rposelib.synth.sequence.iter_sequence`), the shipped
pipeline runs once per frame; the :class:`~rposelib.pose3d.tracking.Tracker`
then links its people with and without One-Euro smoothing, and
:func:`rposelib.metrics.tracking.evaluate_tracking` scores each against the
sequences' ground-truth identities. Targets (issue 17): < 1 identity switch
per 100 person-frames on the 4-person sequences; smoothing lowers the jitter
by >= 50% and raises MPJPE by <= 0.3 cm.

The second table times ``rpose run`` end to end (reading, pipeline, tracking
and every output written) on a synthetic ITOP-like sequence stored as a
RealSense recording (a ``.npy`` stack when pyrealsense2 is missing).

Usage::

    .venv/bin/python -m rposelib.benchmarks.tracking [--quick] [--frames N] [--seeds 1 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from rposelib.config import inference_threads
from rposelib.datasets.sources import open_source
from rposelib.errors import ConfigError
from rposelib.metrics.tracking import TrackingReport, evaluate_tracking
from rposelib.pipeline import Pipeline
from rposelib.pose3d.tracking import Tracker, TrackerConfig
from rposelib.runner import run_source
from rposelib.synth.sequence import iter_sequence
from rposelib.testing.realsense import write_realsense_recording

__all__ = ["SequenceRun", "sequence_run", "track_and_score", "run_speed", "run"]

#: (label, preset, people per sequence, pipeline setting).
SETTINGS = (
    ("Panoptic-like, 4 people", "panoptic", (4, 4), "panoptic"),
    ("ITOP-like, 1 person", "itop", None, "itop"),
)


@dataclass
class SequenceRun:
    """One sequence and the pipeline's per-frame people on it (before tracking).

    Attributes:
        gt_poses, gt_ids, gt_valid: per frame (G, J, 3) metres, (G,) identities, (G, J) bool.
        poses: per frame (P, J, 3) metres, the pipeline's people.
        times: (T,) seconds.
    """

    gt_poses: list[np.ndarray]
    gt_ids: list[np.ndarray]
    gt_valid: list[np.ndarray]
    poses: list[np.ndarray]
    times: np.ndarray


def sequence_run(
    pipe: Pipeline,
    preset: str,
    n_frames: int,
    seed: int,
    people: tuple[int, int] | None = None,
    batch: int = 4,
) -> SequenceRun:
    """Render a sequence and run the pipeline over it (no tracking yet)."""
    gt_p, gt_i, gt_v, poses, times, buf = [], [], [], [], [], []

    def flush() -> None:
        for f, res in zip(buf, pipe.run([f.depth for f in buf], buf[0].camera), strict=True):
            gt_p.append(f.joints3d())
            gt_i.append(np.array([p.person_id for p in f.people], np.int64))
            gt_v.append(f.valid())
            poses.append(res.joints3d())
            times.append(float(f.meta["time_s"]))
        buf.clear()

    for f in iter_sequence(preset, n_frames, seed, people=people):
        buf.append(f)
        if len(buf) == batch:
            flush()
    if buf:
        flush()
    return SequenceRun(gt_p, gt_i, gt_v, poses, np.asarray(times))


def track_and_score(runs: Sequence[SequenceRun], config: TrackerConfig) -> TrackingReport:
    """Track every run with ``config`` and score them together (frames concatenated)."""
    gp, gi, gv, pp, pi = [], [], [], [], []
    for k, r in enumerate(runs):
        tracker = Tracker(config)
        for t, poses in enumerate(r.poses):
            upd = tracker.update(poses, float(r.times[t]))
            pp.append(upd.poses)
            # identities of different sequences never meet: offset them
            pi.append(np.where(upd.track_ids >= 0, upd.track_ids + 100_000 * k, -1))
            gp.append(r.gt_poses[t])
            gi.append(r.gt_ids[t] + 100_000 * k)
            gv.append(r.gt_valid[t])
        # a gap of one empty frame between runs keeps their jitter triples apart
        gp.append(np.zeros((0, 15, 3)))
        gi.append(np.zeros(0, np.int64))
        gv.append(np.zeros((0, 15), bool))
        pp.append(np.zeros((0, 15, 3)))
        pi.append(np.zeros(0, np.int64))
    return evaluate_tracking(gp, gi, pp, pi, gt_valid=gv)


def run_speed(n_frames: int, seed: int = 3) -> tuple[str, float, dict[str, float], int, str]:
    """Time ``rpose run`` (every output) on an ITOP-like synthetic sequence stored as a recording.

    Returns:
        (the input kind, frames/s overall, ms per frame per stage, frames, the CNN backend).
    """
    frames = list(iter_sequence("itop", n_frames, seed))
    pipe = Pipeline.from_pretrained()
    with tempfile.TemporaryDirectory() as tmp:
        try:
            path = write_realsense_recording(frames, Path(tmp) / "seq.db3", fps=30)
            kind = "RealSense .db3 recording"
        except ConfigError:  # pyrealsense2 (the realsense extra) is not installed
            path = Path(tmp) / "seq.npy"
            np.save(path, np.stack([np.round(f.depth * 1000).astype(np.uint16) for f in frames]))
            kind = ".npy stack (pyrealsense2 missing)"
        t0 = time.perf_counter()
        summary = run_source(pipe, open_source(path), Path(tmp) / "out", progress=False)
        dt = time.perf_counter() - t0
    return kind, summary.frames / dt, summary.stage_ms, summary.frames, pipe.detector.backend


def run(quick: bool = False, frames: int | None = None, seeds: Sequence[int] | None = None) -> str:
    """Both tables as Markdown.

    Args:
        quick: shorter sequences and one seed.
        frames: frames per sequence (default 300, quick 45).
        seeds: sequence seeds (default (3, 4), quick (3,)); the tracker's defaults
            were chosen on seeds 1 and 2.
    """
    torch.set_num_threads(1)
    n = frames or (45 if quick else 300)
    seeds = tuple(seeds or ((3,) if quick else (3, 4)))
    smooth = TrackerConfig()
    raw = TrackerConfig(smoothing=None)
    lines = [
        f"Tracking on synthetic sequences ({n} frames at 30 fps, seeds {list(seeds)}; the shipped "
        f"pipeline; tracker defaults: gate {smooth.gate_m} m, min_hits {smooth.min_hits}, "
        f"max_misses {smooth.max_misses}; One-Euro min_cutoff {smooth.smoothing.min_cutoff_hz} Hz, "
        f"beta {smooth.smoothing.beta})",
        "",
        "| sequences | smoothing | person-frames | matched | id switches | per 100 "
        "person-frames | MPJPE cm | jitter cm/frame² | GT jitter | jitter change | MPJPE change |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for label, preset, people, setting in SETTINGS:
        pipe = Pipeline.from_pretrained(setting=setting)
        runs = [sequence_run(pipe, preset, n, s, people) for s in seeds]
        r0 = track_and_score(runs, raw)
        r1 = track_and_score(runs, smooth)
        for name, r in (("none", r0), ("One-Euro", r1)):
            dj = f"{100 * (r.jitter_cm / r0.jitter_cm - 1):+.0f}%" if name != "none" else "-"
            dm = f"{r.mpjpe_cm - r0.mpjpe_cm:+.2f}" if name != "none" else "-"
            lines.append(
                f"| {label} | {name} | {r.person_frames} | {r.matched} | {r.id_switches} | "
                f"{r.switches_per_100:.2f} | {r.mpjpe_cm:.2f} | {r.jitter_cm:.3f} | "
                f"{r.gt_jitter_cm:.3f} | {dj} | {dm} |"
            )
    kind, fps, stage_ms, nf, backend = run_speed(60 if quick else 300)
    lines += [
        "",
        f"`rpose run` end to end on a {nf}-frame ITOP-like synthetic sequence ({kind}; every "
        f"output written: JSON Lines, CSV, overlay video, 3D browser); CNN backend {backend} "
        f"({inference_threads()} threads), torch 1 thread",
        "",
        "| frames/s overall | " + " | ".join(f"{k} ms/frame" for k in stage_ms) + " |",
        "|---:|" + "---:|" * len(stage_ms),
        f"| {fps:.1f} | " + " | ".join(f"{v:.2f}" for v in stage_ms.values()) + " |",
    ]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter sequences, one seed")
    ap.add_argument("--frames", type=int, default=None, help="frames per sequence")
    ap.add_argument("--seeds", type=int, nargs="*", default=None, help="sequence seeds")
    args = ap.parse_args()
    print(run(quick=args.quick, frames=args.frames, seeds=args.seeds))


if __name__ == "__main__":
    main()
