"""Speed of the synthetic generator (rposelib.synth), sensor model included.

Prints a table of frames per second per preset (wall clock and process CPU
time) and where the time goes, for every preset (the first world and the
realistic ``*_v2`` one). The CPU figure counts every thread of the process, so
it is a fair view of the cost on a shared machine; the wall figure is what a
user waits for one process, and the "2 processes" column is what ``rpose generate
--workers 2`` makes on such a CPU (frames sent back to the main process).
Targets (issues 2 and 15): >= 100 ITOP-like and >= 30 Panoptic-like frames/s on
a 2-core CPU.

Usage::

    .venv/bin/python -m rposelib.benchmarks.synth [--quick]
"""

from __future__ import annotations

import argparse
import os
import time

from rposelib.synth import PRESETS, make_frame
from rposelib.synth.generate import parallel_frames, pool_context

TARGETS = {"itop": 100.0, "panoptic": 30.0}


def _measure(preset: str, n: int, seed: int = 1) -> dict:
    """Time ``n`` frames of a preset; realistic presets are timed with their body pool built.

    The realistic world draws each person from a pool of identities whose rest
    meshes are built once per process (:func:`rposelib.synth.avatar.identity`);
    the first pass over the frames builds the identities they use (its time is
    reported as ``pool s``), the second is the steady state a long run sees.
    """
    make_frame(preset, seed, 10_000)  # warm up (imports, caches)
    pool = 0.0
    if PRESETS[preset].world == 2:
        t0 = time.perf_counter()
        for i in range(n):
            make_frame(preset, seed, i)
        pool = time.perf_counter() - t0
    stages: dict[str, float] = {}
    people = 0
    w0, c0 = time.perf_counter(), time.process_time()
    for i in range(n):
        f = make_frame(preset, seed, i, timings=stages)
        people += f.num_people
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return {"n": n, "wall": wall, "cpu": cpu, "stages": stages, "people": people, "pool": pool}


def _measure_parallel(preset: str, n: int, workers: int, seed: int = 1) -> float:
    """Frames/s of ``rpose generate --workers`` (:func:`parallel_frames`) on the frames
    :func:`_measure` just timed.

    Where ``fork`` exists the pool is forked after :func:`_measure` ran in this
    process, so its workers start with the body pool built, as the workers of a long
    ``rpose generate`` run soon are; each frame is sent back to this process.
    """
    with pool_context().Pool(workers) as pool:
        for _ in parallel_frames(preset, 2 * workers, seed + 1, workers, pool=pool):  # start up
            pass
        t0 = time.perf_counter()
        done = sum(1 for _ in parallel_frames(preset, n, seed, workers, pool=pool))
        return done / (time.perf_counter() - t0)


def run(quick: bool = False) -> str:
    """Measure both presets and return the table as text."""
    n = {"itop": 60, "panoptic": 30} if quick else {"itop": 400, "panoptic": 150}
    settings = {name: pre.setting for name, pre in PRESETS.items()}
    workers = min(2, os.cpu_count() or 1)  # the CPU the targets are set for has 2 cores
    try:
        load = "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    except OSError:  # pragma: no cover
        load = "load average n/a"
    lines = [
        f"rposelib.synth generator speed ({os.cpu_count()} CPUs, {load}; "
        "stage times are wall ms per frame)",
        "",
        "| preset | frames | people/frame | wall frames/s | CPU frames/s | "
        f"{workers} processes frames/s | target | "
        "scene+pose+mesh | background | raycast people | merge+visibility | sensor model | "
        "pool s |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for preset, setting in settings.items():
        r = _measure(preset, n[setting])
        par = _measure_parallel(preset, n[setting], workers) if workers > 1 else float("nan")
        st = {k: 1000 * v / r["n"] for k, v in r["stages"].items()}
        ms = st.get
        lines.append(
            f"| {preset} | {r['n']} | {r['people'] / r['n']:.1f} | {r['n'] / r['wall']:.1f} | "
            f"{r['n'] / r['cpu']:.1f} | {par:.1f} | {TARGETS[setting]:.0f} | "
            f"{ms('scene+pose+mesh', 0.0):.2f} | "
            f"{ms('background', 0.0):.2f} | {ms('raycast people', 0.0):.2f} | "
            f"{ms('merge+visibility', 0.0):.2f} | {ms('sensor model', 0.0):.2f} | "
            f"{r['pool']:.1f} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames")
    args = ap.parse_args()
    print(run(quick=args.quick))


if __name__ == "__main__":
    main()
