"""Solutions to the exercises of notebook 02 (``notebooks/02_lifting_error_analysis.ipynb``).

Each ``exercise_k()`` runs one exercise on the notebook's data (fewer frames under
the smoke switch, ``RPOSE_SMOKE=1``) and asserts the outcome the notebook says to
expect. Run them all with ``python notebooks/solutions/02_lifting_error_analysis.py``.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from rposelib import skeleton as sk
from rposelib.camera import Camera
from rposelib.config import pick
from rposelib.frames import Frame
from rposelib.pose3d import analysis
from rposelib.pose3d.lifting import (
    LiftOptions,
    LiftResult,
    ground_truth_keypoints,
    lift,
    lift_ground_truth,
)
from rposelib.synth import generate

# the notebook's parameters
N_FRAMES = pick(400, 40)
SEED = 2024
WINDOW = 5
PLAIN = LiftOptions(window=WINDOW, max_gap=None)


@cache
def _frames() -> tuple[Frame, ...]:
    return tuple(generate("itop", N_FRAMES, SEED))


def lift_by_hand(
    kp: np.ndarray,
    depth: np.ndarray,
    cam: Camera,
    window: int = PLAIN.window,
    max_window: int = PLAIN.max_window,
    stat=np.mean,
) -> tuple[np.ndarray, np.ndarray]:
    """The notebook's ``lift_by_hand`` with the window statistic as a parameter.

    Returns (J, 3) points (metres) and (J,) depth-source codes of one person.
    """
    H, W = depth.shape
    Z = np.zeros(len(kp))
    source = np.zeros(len(kp), np.int8)
    for j, (u, v, score) in enumerate(kp):
        if score <= 0:
            continue
        ui, vi = int(np.rint(u)), int(np.rint(v))
        if 0 <= ui < W and 0 <= vi < H and depth[vi, ui] > 0:
            Z[j], source[j] = depth[vi, ui], 1
            continue
        r = window // 2
        while True:
            win = depth[max(vi - r, 0) : max(vi + r + 1, 0), max(ui - r, 0) : max(ui + r + 1, 0)]
            if (win > 0).any():
                Z[j], source[j] = stat(win[win > 0]), 2 if r == window // 2 else 3
                break
            if r >= max_window // 2:
                break
            r = min(max(r, 1) * 2, max_window // 2)
    missing = (kp[:, 2] > 0) & (Z == 0)
    if missing.any() and (Z > 0).any():
        Z[missing], source[missing] = np.median(Z[Z > 0]), 4
    uv1 = np.column_stack([kp[:, :2], np.ones(len(kp))])
    return Z[:, None] * (uv1 @ np.linalg.inv(cam.K).T), source


def _ray_split_by_hand(res, j: int, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint ``j``'s lifting errors on the people ``mask[:, j]``: along / across the ray (m)."""
    m = mask[:, j]
    e = res.error[m, j]  # (n, 3) lifted - true, metres
    gt = res.gt[m, j].astype(np.float64)
    r = gt / np.linalg.norm(gt, axis=1, keepdims=True)  # unit rays through the true joints
    along = np.einsum("nk,nk->n", e, r)  # signed, negative: nearer to the camera
    across = np.linalg.norm(e - along[:, None] * r, axis=1)
    return along, across


def exercise_1() -> None:
    """The Torso's error, split by hand along / across its viewing ray, is section 4's."""
    frames = list(_frames())
    j = sk.TORSO
    g = lift_ground_truth(frames, window=WINDOW)
    ok = analysis.direct_visible(g)
    along, across = _ray_split_by_hand(g, j, ok)
    np.testing.assert_allclose(along, analysis.split_along_ray(g).along[ok[:, j], j], atol=1e-9)
    bar = analysis.mean_by_joint(analysis.depth_offset(g), ok)[j]  # section 4's figure
    print(
        f"exercise 1: exact 2D, {len(along)} torsos: -along {100 * -along.mean():.2f} cm "
        f"(figure's bar {100 * bar:.2f} cm), max across {1000 * across.max():.4f} mm"
    )
    assert across.max() < 1e-3  # on the joint's own ray
    assert (along < 0).all()  # between the camera and the joint
    assert bar <= -along.mean() < 1.05 * bar, (-along.mean(), bar)  # the tilted ray: a bit longer

    g15 = lift_ground_truth(frames, analysis.pixel_noise_source(1.5)(frames), window=WINDOW)
    along15, across15 = _ray_split_by_hand(g15, j, analysis.direct_visible(g15))
    print(
        f"exercise 1: 1.5 px noise: |along| {100 * np.abs(along15).mean():.2f} cm, "
        f"across {100 * across15.mean():.2f} cm"
    )
    assert 0.005 < across15.mean() < 0.03, across15.mean()
    assert across15.mean() < 0.25 * np.abs(along15).mean()


def _torso_sources(frame: Frame, options: LiftOptions, sides) -> dict[int, str]:
    kp = ground_truth_keypoints([frame])[0][:1]
    ut, vt = np.rint(kp[0, sk.TORSO, :2]).astype(int)
    out = {}
    for s in sides:
        d = frame.depth.copy()
        d[vt - s // 2 : vt + s // 2 + 1, ut - s // 2 : ut + s // 2 + 1] = 0.0
        res = lift(kp, d, frame.camera, **options.as_kwargs())
        out[s] = LiftResult.DEPTH_SOURCES[res.depth_source[0, sk.TORSO]]
    return out


def exercise_2() -> None:
    """Holes < 5 px: window; 5-19 px: wide window; >= 21 px: person median (no widening: >= 5)."""
    frame = _frames()[0]
    sides = range(1, 26, 2)
    plain = _torso_sources(frame, PLAIN, sides)
    narrow = _torso_sources(
        frame, LiftOptions(window=WINDOW, max_window=WINDOW, max_gap=None), sides
    )
    print("exercise 2:", plain)
    for s in sides:
        expect = "window" if s < WINDOW else "wide window" if s < PLAIN.max_window else None
        assert plain[s] == (expect or "person median"), (s, plain[s])
        assert narrow[s] == ("window" if s < WINDOW else "person median"), (s, narrow[s])
    # and a naive Z = 0 would put the holed torso at the camera's centre, metres away
    assert np.linalg.norm(frame.people[0].joints3d[sk.TORSO]) > 1.5


def exercise_3() -> None:
    """Tighter max_gap: more recovered joints; the error falls, then rises again."""
    frames = list(_frames())
    kps = analysis.pixel_noise_source(4.0)(frames)
    gaps = (None, 1.0, 0.5, 0.2, 0.1, 0.05)
    mean_cm, recovered = {}, {}
    for g in gaps:
        res = lift_ground_truth(frames, kps, window=WINDOW, max_gap=g)
        e = analysis.lift_errors(res)[res.available]
        mean_cm[g] = float(e.mean() * 100)
        recovered[g] = float((res.depth_source[res.available] >= 2).mean())
        print(f"exercise 3: max_gap {g!s:>5}: {mean_cm[g]:5.1f} cm, {recovered[g]:.1%} recovered")
    shares = [recovered[g] for g in gaps]
    assert all(a <= b for a, b in zip(shares, shares[1:], strict=False)), shares
    assert mean_cm[0.5] < 2 / 3 * mean_cm[None], mean_cm
    assert mean_cm[0.05] > mean_cm[0.5], mean_cm
    best = min(mean_cm, key=mean_cm.get)
    assert mean_cm[0.5] < 1.1 * mean_cm[best], (best, mean_cm)  # near the bottom


def exercise_4() -> None:
    """The window median's typical depth error is < 0.6 x the window mean's on noisy 2D."""
    frames = _frames()
    kps = analysis.pixel_noise_source(2.0)(list(frames))
    errors: dict[str, list[float]] = {"mean": [], "median": []}
    for f, kp in zip(frames, kps, strict=True):
        for p in range(len(kp)):
            z_true = f.people[p].joints3d[:, 2]
            for name, stat in (("mean", np.mean), ("median", np.median)):
                points, source = lift_by_hand(kp[p], f.depth, f.camera, stat=stat)
                first = source == 2
                errors[name] += list(np.abs(points[first, 2] - z_true[first]))
    typical = {k: round(100 * float(np.median(v)), 2) for k, v in errors.items()}
    n = len(errors["mean"])
    print(f"exercise 4: {n} window-filled landmarks, typical depth error (cm):", typical)
    assert n >= 20, n
    assert typical["median"] < 0.6 * typical["mean"], typical
    # the mean version is the library's
    kp0 = kps[0]
    res = lift(kp0, frames[0].depth, frames[0].camera, **PLAIN.as_kwargs())
    mine = lift_by_hand(kp0[0], frames[0].depth, frames[0].camera)[0]
    ok = res.available[0]
    np.testing.assert_allclose(mine[ok], res.points[0][ok], atol=1e-5)


if __name__ == "__main__":
    exercise_1()
    exercise_2()
    exercise_3()
    exercise_4()
