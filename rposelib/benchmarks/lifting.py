"""Speed of lifting + acceptance + limb-prior recovery, vectorised vs a per-person loop.

Workload: ITOP-sized depth frames (320x240) with sensor holes, people whose 2D
landmarks are the projections of their joints plus 1.5 px noise, and exactly
3 missed landmarks per person (score 0, drawn among head, elbows, hands,
knees and feet), so every person needs the prior. Targets (issue 5):
>= 100,000 people/s batched, <= 0.5 ms for one frame of 4 people; (issue 20)
lifting one frame of 4 people, with the ``max_gap`` guard and the hole filling, at
least as fast as the authors' per-joint loop without either, in the same run.
The batched rows use lift's default path (the compiled kernel when numba is
installed); the per-frame lifting rows show the compiled and the numpy path.

Run: ``.venv/bin/python -m rposelib.benchmarks.lifting [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from rposelib import skeleton as sk
from rposelib.benchmarks.baselines import (
    lift_official_loop,
    lift_people_reference,
    lift_reference,
    recover_reference,
)
from rposelib.camera import ITOP_XTION
from rposelib.pose3d.lifting import NUMBA_ENV, compiled_lifting, lift
from rposelib.pose3d.people import lift_people
from rposelib.pose3d.prior import LimbPrior

CAM = ITOP_XTION
J = sk.NUM_JOINTS
TARGET_PEOPLE_PER_S = 100_000
TARGET_FRAME_MS = 0.5
#: issue 20: lifting one frame at least as fast as the authors' per-joint loop
#: (:func:`rposelib.benchmarks.baselines.lift_official_loop`, no hole filling), measured
#: in the same run on the same frames of 4 people
TARGET_LIFT_VS_OFFICIAL = 1.0
#: joints that may be missed (the trunk stays, so every person is accepted)
MISSABLE = np.array(
    [sk.HEAD, sk.L_ELBOW, sk.R_ELBOW, sk.L_HAND, sk.R_HAND, sk.L_KNEE, sk.R_KNEE]
    + [sk.L_FOOT, sk.R_FOOT]
)


def _poses(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, J, 3) upright people 2-5 m in front of the camera, sizes and arms varied."""
    base = np.zeros((J, 3))
    base[sk.HEAD], base[sk.NECK], base[sk.TORSO] = (0, -0.75, 0), (0, -0.52, 0), (0, -0.28, 0)
    for r, l, p in (
        (sk.R_SHOULDER, sk.L_SHOULDER, (0.18, -0.50, 0)),
        (sk.R_ELBOW, sk.L_ELBOW, (0.22, -0.20, 0.02)),
        (sk.R_HAND, sk.L_HAND, (0.24, 0.08, -0.05)),
        (sk.R_HIP, sk.L_HIP, (0.12, -0.05, 0)),
        (sk.R_KNEE, sk.L_KNEE, (0.13, 0.42, -0.02)),
        (sk.R_FOOT, sk.L_FOOT, (0.14, 0.88, 0)),
    ):
        base[l] = p
        base[r] = (-p[0], p[1], p[2])
    p = base[None] * rng.uniform(0.85, 1.15, (n, 1, 1)) + rng.normal(0, 0.04, (n, J, 3))
    p[:, :, 2] += rng.uniform(2.0, 5.0, (n, 1))
    p[:, :, 0] += rng.uniform(-0.6, 0.6, (n, 1))
    return p.astype(np.float32)


def _workload(n_people: int, n_frames: int, seed: int = 0, per_frame: int | None = None):
    """Keypoints (3 missed each), frames with holes, and each person's frame.

    ``per_frame``: put people ``k * per_frame ...`` in frame ``k`` (else at random).
    """
    rng = np.random.default_rng(seed)
    poses = _poses(n_people, rng)
    uv, z = CAM.project(poses)
    kp = np.concatenate([uv + rng.normal(0, 1.5, uv.shape), np.ones((n_people, J, 1))], -1)
    kp = kp.astype(np.float32)
    miss = np.argsort(rng.random((n_people, MISSABLE.size)), axis=1)[:, :3]
    kp[np.arange(n_people)[:, None], MISSABLE[miss], 2] = 0.0
    # frames: a wall at 6 m, the people's depth painted in 7x7 blobs, 3 % dropout holes
    frame_index = (
        rng.integers(0, n_frames, n_people)
        if per_frame is None
        else np.minimum(np.arange(n_people) // per_frame, n_frames - 1)
    )
    depth = np.full((n_frames, *CAM.shape), 6.0, np.float32)
    ui = np.clip(np.rint(uv[..., 0]).astype(int), 0, CAM.width - 1)
    vi = np.clip(np.rint(uv[..., 1]).astype(int), 0, CAM.height - 1)
    for dv in range(-3, 4):
        for du in range(-3, 4):
            depth[
                frame_index[:, None],
                np.clip(vi + dv, 0, CAM.height - 1),
                np.clip(ui + du, 0, CAM.width - 1),
            ] = z - 0.05
    depth[rng.random(depth.shape) < 0.03] = 0.0
    return poses, kp, depth, frame_index


def _official_row(label: str, rate: float, official: float) -> tuple[str, ...]:
    """A table row: lift's people/s on one frame against the authors' loop's."""
    ok = rate / official >= TARGET_LIFT_VS_OFFICIAL
    return (
        f"lift only, one frame of 4 people, {label} (vs the authors' loop)",
        f"{rate:,.0f} people/s",
        f"{official:,.0f} people/s",
        f"{rate / official:,.2f}x",
        f">= {TARGET_LIFT_VS_OFFICIAL:g}x",
        "yes" if ok else "NO",
    )


def _best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def run(quick: bool = False) -> str:
    """Run the benchmark and return its table (markdown) as text."""
    n_batch = 20_000 if quick else 100_000
    n_ref = 500 if quick else 2_000
    n_frames = 16 if quick else 32
    poses, kp, depth, fi = _workload(n_batch, n_frames)
    prior = LimbPrior.fit(_poses(4000, np.random.default_rng(1)), source="bench toy poses")

    # warm up and check the two implementations agree
    def loop(n: int) -> list:
        return [lift_people_reference(kp[i : i + 1], depth[fi[i]], CAM, prior) for i in range(n)]

    lp = lift_people(kp[:n_ref], depth, CAM, prior, frame_index=fi[:n_ref])
    ref = loop(n_ref)
    ref_pts = np.concatenate([r[0] for r in ref])
    ref_idx = np.asarray([i for i, r in enumerate(ref) if len(r[1])])
    agree = np.array_equal(lp.indices, ref_idx) and np.allclose(lp.points, ref_pts, atol=1e-4)
    recovered = int(lp.recovered.sum())

    rows = []
    # batched lift + accept + recover
    t_vec = _best(lambda: lift_people(kp, depth, CAM, prior, frame_index=fi), 3)
    t_ref = _best(lambda: loop(n_ref), 1)
    rate_vec, rate_ref = n_batch / t_vec, n_ref / t_ref
    rows.append(
        (
            f"lift+accept+recover, batched ({n_batch:,} people)",
            f"{rate_vec:,.0f} people/s",
            f"{rate_ref:,.0f} people/s",
            f"{rate_vec / rate_ref:,.0f}x",
            f">= {TARGET_PEOPLE_PER_S:,} people/s",
            "yes" if rate_vec >= TARGET_PEOPLE_PER_S else "NO",
        )
    )
    # the two halves separately
    t_l = _best(lambda: lift(kp, depth, CAM, frame_index=fi), 3)
    t_lr = _best(
        lambda: [lift_reference(kp[i : i + 1], depth[fi[i]], CAM) for i in range(n_ref)], 1
    )
    rows.append(
        (
            "  lift only",
            f"{n_batch / t_l:,.0f} people/s",
            f"{n_ref / t_lr:,.0f} people/s",
            f"{(n_batch / t_l) / (n_ref / t_lr):,.0f}x",
            "",
            "",
        )
    )
    res = lift(kp, depth, CAM, frame_index=fi)
    pts, av = res.points, res.available
    t_r = _best(lambda: prior.recover(pts, av), 3)
    t_rr = _best(lambda: recover_reference(pts[:n_ref], av[:n_ref], prior), 1)
    rows.append(
        (
            "  recover only",
            f"{n_batch / t_r:,.0f} people/s",
            f"{n_ref / t_rr:,.0f} people/s",
            f"{(n_batch / t_r) / (n_ref / t_rr):,.0f}x",
            "",
            "",
        )
    )
    # one frame of 4 people: 32 different frames, each timed in batches of 10 calls
    _, kf, df, _ = _workload(4 * 32, 32, seed=2, per_frame=4)
    frames4 = [(kf[4 * i : 4 * i + 4], df[i]) for i in range(32)]

    def per_call(fn, calls: int, repeat: int = 3) -> tuple[float, float]:
        """(median over frames, best frame) of the per-call time of each frame.

        A frame's time is the best of ``repeat`` batches of ``calls`` calls
        (timeit's rule: the minimum filters out the other processes of a
        shared machine; the median over frames keeps the frame-to-frame cost).
        """
        per = []
        for k4, d4 in frames4:
            best = np.inf
            for _ in range(repeat):
                t = time.perf_counter()
                for _ in range(calls):
                    fn(k4, d4)
                best = min(best, (time.perf_counter() - t) / calls)
            per.append(best)
        return float(np.median(per)), float(np.min(per))

    reps = 3 if quick else 5
    t4, t4_best = per_call(lambda k, d: lift_people(k, d, CAM, prior), reps)
    t4r, t4r_best = per_call(lambda k, d: lift_people_reference(k, d, CAM, prior), 1)
    rows.append(
        (
            "one frame of 4 people (median of 32 frames)",
            f"{t4 * 1e3:.3f} ms",
            f"{t4r * 1e3:.3f} ms",
            f"{t4r / t4:,.1f}x",
            f"<= {TARGET_FRAME_MS} ms",
            "yes" if t4 * 1e3 <= TARGET_FRAME_MS else "NO",
        )
    )
    rows.append(
        (
            "  best frame",
            f"{t4_best * 1e3:.3f} ms",
            f"{t4r_best * 1e3:.3f} ms",
            f"{t4r_best / t4_best:,.1f}x",
            "",
            "",
        )
    )

    # lift only, one frame of 4 people: people/s per frame against the authors' loop,
    # on both paths of lift (the numba kernel when installed, the numpy one)
    t_off, _ = per_call(lambda k, d: lift_official_loop(k, d, CAM), reps)
    paths = [("compiled", "1")] if compiled_lifting() else []
    paths.append(("numpy", "0"))
    saved = os.environ.get(NUMBA_ENV)
    for path, env in paths:
        os.environ[NUMBA_ENV] = env
        for label, kw in (("plain", {}), ("max_gap 0.5 m", {"max_gap": 0.5})):
            t_one, _ = per_call(lambda k, d, kw=kw: lift(k, d, CAM, **kw), reps)
            rows.append(_official_row(f"{path}, {label}", 4 / t_one, 4 / t_off))
    if saved is None:
        os.environ.pop(NUMBA_ENV, None)
    else:
        os.environ[NUMBA_ENV] = saved
    if not compiled_lifting():
        note = "(numba is not installed: no compiled rows; pip install 'rposelib[numba]')"
        rows.append((note, "", "", "", "", ""))

    head = ("case", "vectorised", "per-person loop", "speed-up", "target", "met")
    lines = [
        f"Lifting + limb prior on {platform.processor() or platform.machine()}, "
        f"{CAM.width}x{CAM.height} frames, 3 missed joints per person "
        f"({recovered} recovered in the check set; vectorised == loop: {agree}); "
        f"lift's default path: {'compiled (numba)' if compiled_lifting() else 'numpy'}",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "|".join("---" for _ in head) + "|",
    ]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller workloads")
    print(run(quick=ap.parse_args().quick))


if __name__ == "__main__":
    main()
