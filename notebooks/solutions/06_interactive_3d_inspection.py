"""Solutions of the exercises of notebook 06 (interactive 3D skeleton inspection).

Each ``exercise_k()`` runs exercise k (small under the smoke switch) and asserts the
outcome the notebook tells the student to expect. Run them all with
``python notebooks/solutions/06_interactive_3d_inspection.py``.
"""

from __future__ import annotations

import functools

import numpy as np

from rposelib import skeleton as sk
from rposelib import viz
from rposelib.config import pick
from rposelib.skeleton import JOINT_NAMES
from rposelib.viz.browse import pick_comparison_case

# the notebook's parameters
N_FRAMES = pick(12, 3)
MAX_POINTS = pick(6000, 2000)
VOXEL_SIZE = 0.03
WORST_N = pick(5, 2)
NOISE_A_CM, NOISE_B_CM = 4.0, 10.0
SEED = 0


@functools.cache
def _panoptic():
    """The notebook's Panoptic-like frames and the two variants' predictions (as section 1)."""
    frames, _ = viz.load_test_frames("panoptic", N_FRAMES, seed=SEED)
    a, _ = viz.pipeline_predictions(frames, "rpose", setting="panoptic")
    b, _ = viz.pipeline_predictions(frames, "creg", setting="panoptic")
    if a is not None and b is not None:
        variants = {"R-Pose": a.joints3d, "C-Reg": b.joints3d}
    else:  # no shipped checkpoints: the notebook's stand-ins
        variants = {
            f"noise {NOISE_A_CM:g} cm": viz.fake_predictions(frames, NOISE_A_CM, seed=SEED),
            f"noise {NOISE_B_CM:g} cm": viz.fake_predictions(frames, NOISE_B_CM, seed=SEED + 1),
        }
    return frames, variants


def exercise_1() -> None:
    """The worst joint of the worst case, computed by hand."""
    frames, variants = _panoptic()
    preds = next(iter(variants.values()))
    worst = viz.worst_cases(frames, preds, n=WORST_N)[0]
    f, p = worst.frame, worst.person
    err = viz.per_joint_errors_cm(preds[f][p], frames[f].joints3d()[p])[0]
    err = np.where(frames[f].valid()[p], err, np.nan)  # labelled joints only, as person_errors
    j = int(np.nanargmax(err))
    print(
        f"frame {f} person {p}: worst joint {JOINT_NAMES[j]} {err[j]:.1f} cm, "
        f"MPJPE {np.nanmean(err):.1f} cm"
    )
    assert JOINT_NAMES[j] == worst.worst_joint
    assert np.isclose(err[j], worst.max_cm, rtol=1e-5)
    assert err[j] >= worst.mpjpe_cm
    fig = viz.frame_figure(frames[f], preds[f], person=p, max_points=500)
    assert "frustum" not in [t.name for t in fig.data]  # framed on the person


def exercise_2() -> None:
    """The "largest_gap" rule picks the person where the variants differ most."""
    frames, variants = _panoptic()
    names = list(variants)
    median = pick_comparison_case(frames, variants, rule="median")
    gap = pick_comparison_case(frames, variants, rule="largest_gap")

    def size(case):
        return abs(case.mpjpe_cm[names[0]] - case.mpjpe_cm[names[1]])

    errs = [viz.person_errors(frames, variants[k]) for k in names]
    both = [abs(a.mpjpe_cm - b.mpjpe_cm) for a, b in zip(*errs, strict=True) if a.found and b.found]
    print(
        f"gap of the median person {size(median):.1f} cm, largest gap {size(gap):.1f} cm "
        f"(frame {gap.frame} person {gap.person})"
    )
    assert size(gap) >= size(median)
    assert np.isclose(size(gap), max(both))
    fig = viz.compare_variants(
        frames[gap.frame],
        {k: v[gap.frame] for k, v in variants.items()},
        person=gap.person,
        max_points=500,
    )
    assert {t.scene for t in fig.data} == {"scene", "scene2"}


def exercise_3() -> None:
    """Per joint and per part, on the people both variants found: who wins, what is hardest."""
    frames, variants = _panoptic()
    names = list(variants)
    valid = np.concatenate([f.valid() for f in frames])  # (N, J) labelled joints
    errs = {k: viz.person_errors(frames, v) for k, v in variants.items()}
    both = np.array([all(errs[k][i].found for k in names) for i in range(len(valid))])
    rows, per_joint = {}, {}
    for k, v in variants.items():
        e = np.concatenate(
            [viz.per_joint_errors_cm(p, f.joints3d()) for f, p in zip(frames, v, strict=True)]
        )
        rows[k] = np.where(valid, e, np.nan)[both]  # (people both found, J) cm
        # the rows are person_errors' people, in its order: their means are its MPJPEs
        mpjpe = [x.mpjpe_cm for x, ok in zip(errs[k], both, strict=True) if ok]
        np.testing.assert_allclose(np.nanmean(rows[k], axis=1), mpjpe, rtol=1e-5)
        per_joint[k] = np.nanmean(rows[k], axis=0)  # (J,) cm
    a, b = (per_joint[k] for k in names)
    wins = [JOINT_NAMES[j] for j in np.flatnonzero(a < b)]
    parts = {
        k: {part: float(np.mean(pj[list(js)])) for part, js in sk.BODY_PARTS.items()}
        for k, pj in per_joint.items()
    }
    ranked = {k: sorted(v, key=v.get, reverse=True) for k, v in parts.items()}
    print(f"{int(both.sum())} people both found; {names[0]} lower on {len(wins)} of 15 joints")
    for k in names:
        hardest = ", ".join(f"{n} {parts[k][n]:.1f}" for n in ranked[k][:4])
        print(f"  {k:14s} hardest parts (cm): {hardest}")

    # the person whose hands differ most between the variants, side by side
    hands = [sk.R_HAND, sk.L_HAND]
    hand_gap = np.abs(np.nanmean(rows[names[0]][:, hands] - rows[names[1]][:, hands], axis=1))
    case = [x for x, ok in zip(errs[names[0]], both, strict=True) if ok][int(np.argmax(hand_gap))]
    print(
        f"  hands differ most ({hand_gap.max():.1f} cm) at frame {case.frame} person {case.person}"
    )
    fig = viz.compare_variants(
        frames[case.frame],
        {k: v[case.frame] for k, v in variants.items()},
        person=case.person,
        max_points=500,
    )
    assert {t.scene for t in fig.data} == {"scene", "scene2"}

    if pick(True, False) and "R-Pose" in variants:  # full size, with the pipeline
        assert len(wins) >= 10 and {"R_Hand", "L_Hand"} <= set(wins), wins
        assert all(r[0] == "Hands" for r in ranked.values()), ranked
        assert ranked["R-Pose"][1] == "Elbows", ranked  # second, as in the paper's Table 2
        elbow_gap = parts["R-Pose"]["Elbows"] - parts["R-Pose"]["Feet"]
        assert 0 < elbow_gap < 2, elbow_gap  # but less than 2 cm ahead of the feet
        assert per_joint["R-Pose"][sk.L_ELBOW] < per_joint["R-Pose"][sk.R_FOOT]  # one elbow behind


def exercise_4() -> None:
    """Twice the voxel side: about four times fewer points (a little less)."""
    frames, _ = viz.load_test_frames("panoptic", 1, seed=SEED)
    f = frames[0]
    n = {
        v: len(viz.depth_point_cloud(f.depth, f.camera, voxel_size=v, max_points=None))
        for v in (VOXEL_SIZE, 2 * VOXEL_SIZE)
    }
    ratio = n[VOXEL_SIZE] / n[2 * VOXEL_SIZE]
    print(
        f"{n[VOXEL_SIZE]} points at {VOXEL_SIZE} m, {n[2 * VOXEL_SIZE]} at {2 * VOXEL_SIZE} m: "
        f"{ratio:.2f} times fewer"
    )
    assert 2.5 < ratio < 4.0, ratio


if __name__ == "__main__":
    for k in range(1, 5):
        print(f"-- exercise {k}")
        globals()[f"exercise_{k}"]()
    print("all exercises pass")
