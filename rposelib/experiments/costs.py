"""What the method costs on this CPU: frames/s of the 2D CNNs, time per stage against crowd size,
and the whole pipeline on every CNN backend side by side (:func:`backend_costs`).

The study's Table 1 analogue and cost-per-person figure, notebook 05 and the
benchmarks ``pose2d`` and ``pipeline`` (:mod:`rposelib.benchmarks`) share these
measurements.
"""

from __future__ import annotations

import time

import numpy as np
import torch
from tqdm import tqdm

from rposelib.config import inference_threads
from rposelib.pipeline import STAGES, Pipeline
from rposelib.pose2d.backends import available_backends
from rposelib.pose2d.detector import Detector
from rposelib.synth import generate

__all__ = [
    "PAPER_TABLE1",
    "CNN_SIZES",
    "cnn_fps",
    "cost_per_people",
    "format_cost_table",
    "BACKEND_SETTINGS",
    "backend_costs",
    "format_backend_table",
    "batched_costs",
    "format_batched_table",
]

#: The two workloads of the speed targets: (setting, people per frame, frames/s target).
BACKEND_SETTINGS = (("itop", 1, 100.0), ("panoptic", 4, 40.0))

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


def backend_costs(
    backends: tuple[str, ...] | None = None,
    settings: tuple[tuple[str, int, float], ...] = BACKEND_SETTINGS,
    frames: int = 20,
    threads: int | None = None,
    variant: str = "rpose",
    seed: int = 11,
    progress: bool = False,
    block: int = 10,
) -> list[dict]:
    """The whole pipeline at batch 1, one stream, flip test on, on every CNN backend.

    For each setting the shipped pipeline (:meth:`Pipeline.from_pretrained`) is
    rebuilt around a detector of each backend (same prior, regressor, lifting
    options and person score); the frames are run one at a time, in blocks of
    ``block`` consecutive frames per backend, the backends in turn on each block
    (so that a drift of the machine's speed hits them alike, while each backend
    streams as it would alone: switching backends on every frame, or an eager
    block just before, leaves the next one's caches cold, so each block starts with
    one untimed frame), after two warm-up frames each (TorchScript traces and ONNX
    Runtime plans a new shape on its first call).

    Args:
        backends: names (default: every one installed, eager first).
        settings: ``(setting, people per frame, target frames/s)``; ``"itop"`` frames
            are 320x240, ``"panoptic"`` ones 512x424.
        frames: timed frames per setting.
        threads: intra-op threads of torch and of ONNX Runtime (default
            :func:`rposelib.config.inference_threads`).
        variant: pipeline variant.
        seed: synthetic scene seed.
        progress: a progress bar over the frame blocks.
        block: consecutive frames per backend before the next backend's turn.

    Returns:
        One dict per (setting, backend): ``setting``, ``shape`` (H, W), ``people``,
        ``found`` (mean people returned), ``backend``, the median ms of every stage,
        ``total`` (median ms of a frame), ``fps`` (1000 / total), ``ratio`` (eager's
        total / this total), ``target`` and ``threads``.
    """
    names = backends or ("eager", *[b for b in reversed(available_backends()) if b != "eager"])
    threads = int(threads or inference_threads())
    torch.set_num_threads(threads)
    rows = []
    for setting, people, target in settings:
        base = Pipeline.from_pretrained(variant, setting)
        path = base.detector.meta["path"]
        pipes = {}
        for b in names:
            det = Detector.from_checkpoint(path, backend=b, threads=threads, flip_test=True)
            pipes[b] = Pipeline(
                det,
                base.prior,
                base.regressor,
                variant,
                lift_options=base.lift_options,
                person_score=base.person_score,
            )
        fs = generate(setting, frames + 2, seed, people=(people, people))
        cam = fs[0].camera
        for pipe in pipes.values():
            for f in fs[:2]:
                pipe(f.depth, cam)
        times = {b: {k: [] for k in (*STAGES, "total")} for b in names}
        found = dict.fromkeys(names, 0)
        timed = fs[2:]
        blocks = [timed[i : i + block] for i in range(0, len(timed), block)]
        for chunk in tqdm(blocks, desc=f"{setting} frames", disable=not progress, leave=False):
            for b, pipe in pipes.items():
                pipe(chunk[0].depth, cam)  # untimed: the block starts warm, as a stream runs
                for f in chunk:
                    found[b] += len(pipe(f.depth, cam))
                    t = pipe.last_timings
                    for k in STAGES:
                        times[b][k].append(1000 * t[k])
                    times[b]["total"].append(1000 * sum(t[k] for k in STAGES))
        eager_total = float(np.median(times[names[0]]["total"]))
        for b in names:
            ms = {k: float(np.median(v)) for k, v in times[b].items()}
            rows.append(
                {
                    "setting": setting,
                    "shape": tuple(cam.shape),
                    "people": people,
                    "found": found[b] / frames,
                    "backend": b,
                    **ms,
                    "fps": 1000.0 / ms["total"],
                    "ratio": eager_total / ms["total"],
                    "target": target,
                    "threads": threads,
                }
            )
    return rows


def _row_start(r: dict) -> str:
    """The cells a row of either table starts with: frames, people (found), backend."""
    return (
        f"| {r['setting']} {r['shape'][1]}x{r['shape'][0]} | {r['people']} "
        f"({r['found']:.1f} found) | {r['backend']} "
    )


def _stage_cells(r: dict) -> str:
    """The per-stage milliseconds of a row: CNN, grouping, lifting+prior, regressor."""
    return " | ".join(f"{r[k]:.2f}" for k in STAGES)


def format_backend_table(rows: list[dict]) -> str:
    """The rows of :func:`backend_costs` as a Markdown table (ratio: to the first backend)."""
    head = (
        "| frames | people | backend | CNN ms | grouping ms | lifting+prior ms | regressor ms "
        "| total ms | frames/s | vs eager | target frames/s | met |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    body = "".join(
        f"{_row_start(r)}| {_stage_cells(r)} | {r['total']:.2f} | {r['fps']:.1f} "
        f"| {r['ratio']:.2f}x | {r['target']:g} | {'yes' if r['fps'] >= r['target'] else 'no'} |\n"
        for r in rows
    )
    return head + body


@torch.inference_mode()
def batched_costs(
    settings: tuple[tuple[str, int, float], ...] = BACKEND_SETTINGS,
    frames: int = 32,
    batch: int = 8,
    threads: int | None = None,
    variant: str = "rpose",
    seed: int = 12,
) -> list[dict]:
    """Offline throughput: the shipped pipeline on ``batch`` frames per call against 1.

    The default backend (the fastest installed, :meth:`Pipeline.from_pretrained`),
    flip test on. Both modes run the same frames in the same run, after a warm-up
    call each. With ONNX Runtime a batch's CNN inputs (frames and mirrors) are cut
    across single-threaded sessions that run at once (:mod:`rposelib.pose2d.backends`),
    so the CNN, most of a frame's time, keeps every intra-op thread's core busy;
    ``cores`` is the process CPU time over the wall time of the timed calls.

    Returns:
        One dict per (setting, mode): ``setting``, ``shape``, ``people``, ``batch``,
        ``backend``, ``fps``, ``cores``, the ms per frame of every stage and ``total``,
        ``found`` (people per frame), and ``same`` (True when the batched mode found
        the same people per frame as batch 1).
    """
    threads = int(threads or inference_threads())
    torch.set_num_threads(threads)
    rows = []
    for setting, people, _target in settings:
        pipe = Pipeline.from_pretrained(variant, setting)
        fs = generate(setting, frames, seed, people=(people, people))
        cam = fs[0].camera
        depth = np.stack([f.depth for f in fs])
        found: dict[int, list[int]] = {}
        for b in (1, batch):
            pipe.run(depth[:b], cam)  # warm-up: plans this batch's shapes
            stage = dict.fromkeys(STAGES, 0.0)
            counts: list[int] = []
            w0, c0 = time.perf_counter(), time.process_time()
            for s in range(0, frames, b):
                res = pipe.run(depth[s : s + b], cam)
                counts += [len(r.people) for r in res]
                for k in STAGES:
                    stage[k] += pipe.last_timings[k]
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            found[b] = counts
            rows.append(
                {
                    "setting": setting,
                    "shape": tuple(cam.shape),
                    "people": people,
                    "batch": b,
                    "backend": pipe.detector.backend,
                    "fps": frames / wall,
                    "cores": cpu / wall,
                    **{k: 1000 * v / frames for k, v in stage.items()},
                    "total": 1000 * wall / frames,
                    "found": float(np.mean(counts)),
                    "same": True,
                }
            )
        rows[-1]["same"] = found[batch] == found[1]
    return rows


def format_batched_table(rows: list[dict]) -> str:
    """The rows of :func:`batched_costs` as a Markdown table."""
    head = (
        "| frames | people | backend | frames per call | CNN ms | grouping ms | "
        "lifting+prior ms | regressor ms | ms per frame | frames/s | CPU cores busy | "
        "same people as batch 1 |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    body = "".join(
        f"{_row_start(r)}| {r['batch']} | {_stage_cells(r)} | {r['total']:.2f} "
        f"| {r['fps']:.1f} | {r['cores']:.2f} | {'yes' if r['same'] else 'no'} |\n"
        for r in rows
    )
    return head + body
