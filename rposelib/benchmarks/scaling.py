"""Scaling out: ``torchrun`` with 2 processes against 1 for train2d, and ``generate --workers``.

``rpose bench scaling`` times, on this machine:

- train2d: the training loop of :func:`rposelib.pose2d.train.train` (MPM, one
  stage) in one process and under ``torchrun --standalone --nproc_per_node 2``
  (gloo on CPU), each process with one torch thread and the same per-rank batch,
  so the 2-process run does twice the work per step; frames/s = canvases trained
  per second of the loop (process start and data preparation excluded); with batch
  norm synchronised over the ranks (the default) and per rank (``--local-bn``).
- generate: ``rpose generate --workers 1`` and ``--workers 2`` (rendering and shard
  writing, the command's own clock).

On a machine whose cores other jobs share the ratio says what the spare cores
give, not what the code can do.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rposelib.camera import ITOP_XTION
from rposelib.distributed import ENV_VARS, info
from rposelib.pose2d.train import TrainConfig, prepare_samples, train
from rposelib.testing.layouts import simple_frames

__all__ = ["run", "train2d_throughput", "generate_throughput"]

_TORCHRUN = Path(sys.executable).with_name("torchrun")


def _settings(quick: bool) -> dict[str, Any]:
    if quick:
        return {"steps": 4, "batch": 2, "canvas": (64, 80), "frames": 8}
    return {"steps": 10, "batch": 16, "canvas": (128, 160), "frames": 400}


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ENV_VARS}
    env.update(OMP_NUM_THREADS="1", PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    return env


def _worker(quick: bool, sync_bn: bool = True) -> None:
    """One rank's timed loop; rank 0 prints ``{"frames_per_s": ...}`` as JSON."""
    s = _settings(quick)
    cfg = TrainConfig(
        model={"num_stages": 1},
        epochs=1,
        batch_size=s["batch"],
        steps_per_epoch=s["steps"],
        canvas=s["canvas"],
        threads=1,
        sync_bn=sync_bn,
    )
    samples = prepare_samples(simple_frames(16, ITOP_XTION, 1, seed=0), cfg.input_scale)
    where = info()
    _, hist = train(cfg, samples, progress=False, log=None)
    if where.is_main:
        frames = s["steps"] * s["batch"] * where.world_size
        print(json.dumps({"frames_per_s": frames / hist["seconds"][0]}))


def train2d_throughput(processes: int, quick: bool = False, sync_bn: bool = True) -> float:
    """Canvases per second of the train2d loop with ``processes`` torchrun ranks.

    ``sync_bn``: batch norm synchronised over the ranks (the default of ``rpose
    train2d``) or per rank (``--local-bn``).
    """
    cmd = [str(_TORCHRUN), "--standalone", "--nproc_per_node", str(processes)]
    cmd += ["-m", "rposelib.benchmarks.scaling", "worker", "quick" if quick else "full"]
    cmd += ["sync" if sync_bn else "local"]
    res = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=900)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith('{"frames_per_s"')]
    if res.returncode != 0 or not lines:
        raise RuntimeError(f"torchrun failed ({res.returncode}): {res.stderr[-2000:]}")
    return float(json.loads(lines[-1])["frames_per_s"])


def generate_throughput(workers: int, quick: bool = False) -> float:
    """Frames per second of ``rpose generate --workers N`` (its own clock)."""
    n = _settings(quick)["frames"]
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "rposelib.cli", "generate", "--preset", "itop"]
        cmd += ["--frames", str(n), "--workers", str(workers), "--out", tmp, "--quiet"]
        t0 = time.perf_counter()
        res = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=900)
        wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise RuntimeError(f"rpose generate failed: {res.stderr[-2000:]}")
    m = re.search(r"MB, ([0-9.]+) s", res.stdout)
    return n / (float(m.group(1)) if m and float(m.group(1)) > 0 else wall)


def run(quick: bool = False) -> str:
    """The 2-process against 1-process table (Markdown)."""
    t1 = train2d_throughput(1, quick)
    t2 = train2d_throughput(2, quick)
    t2_local = train2d_throughput(2, quick, sync_bn=False)
    g1, g2 = generate_throughput(1, quick), generate_throughput(2, quick)
    s = _settings(quick)
    what = f"MPM 1 stage, canvas {s['canvas'][0]}x{s['canvas'][1]}, batch {s['batch']} per rank"
    rows = [
        "| work | 1 process | 2 processes | ratio |",
        "|---|---|---|---|",
        f"| train2d ({what}, batch norm synchronised), frames/s | {t1:.1f} | {t2:.1f} | "
        f"{t2 / t1:.2f}× |",
        f"| train2d ({what}, `--local-bn`), frames/s | {t1:.1f} | {t2_local:.1f} | "
        f"{t2_local / t1:.2f}× |",
        f"| generate itop ({s['frames']} frames), frames/s | {g1:.2f} | {g2:.2f} | "
        f"{g2 / g1:.2f}× |",
    ]
    note = (
        f"\n{os.cpu_count()} CPU core(s) seen; one torch thread per process; "
        "torchrun --standalone, gloo. Synchronised batch norm makes two small collectives "
        "per layer and step (the 1-stage MPM has 40 layers); `--local-bn` only DDP's "
        "gradient buckets. generate: the workers render the frames and compress the shards, "
        "the main process orders them and writes the manifest."
    )
    return "\n".join(rows) + note


if __name__ == "__main__" and len(sys.argv) == 4 and sys.argv[1] == "worker":
    _worker(sys.argv[2] == "quick", sync_bn=sys.argv[3] == "sync")
elif __name__ == "__main__":
    print(run(quick="--quick" in sys.argv))
