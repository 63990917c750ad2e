"""Solutions to the exercises of notebook 01_2d_pose_training.ipynb.

Each ``exercise_k()`` runs one exercise (small under the smoke switch ``RPOSE_SMOKE``, read
through :func:`rposelib.config.pick`) and asserts the outcome the notebook tells the student
to expect. Run them all with ``.venv/bin/python notebooks/solutions/01_2d_pose_training.py``.
"""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

import rposelib  # noqa: F401  (first: it sets OMP_WAIT_POLICY before torch loads)

# isort: split
import numpy as np
import torch

from rposelib import skeleton as sk
from rposelib.checkpoints import save_checkpoint
from rposelib.config import DATA_DIR, pick
from rposelib.datasets.shards import load_tiny
from rposelib.experiments.synthetic import synth_frames
from rposelib.frames import label_mask
from rposelib.metrics.pose2d import evaluate_2d_frames
from rposelib.pose2d.detector import Detector, resize_depth
from rposelib.pose2d.grouping import LimbCandidates, Peaks, group, match_limbs
from rposelib.pose2d.models import build_model, model_config
from rposelib.pose2d.targets import make_targets, pad_people
from rposelib.pose2d.train import TrainConfig, evaluate_detector, prepare_samples, train

CHECKPOINT = DATA_DIR / "pose2d" / "mpm_synth.pt"
INPUT_SCALE = 0.5  # the notebook's
STRIDE = 8


def _neck_cells_above_half(frames, sigma: float) -> int:
    """Grid cells of the Neck target maps above 0.5, summed over frames."""
    total = 0
    for f in frames:
        h, w = resize_depth(f.depth, INPUT_SCALE).shape
        grid = ((h + STRIDE - 1) // STRIDE, (w + STRIDE - 1) // STRIDE)
        jb, lb = pad_people([f.joints2d() * INPUT_SCALE], [label_mask(f, "self")])
        heat, _ = make_targets(jb, lb, grid, STRIDE, sigma=sigma)
        total += int((heat[0, sk.NECK] > 0.5).sum())
    return total


def exercise_1() -> None:
    """Heatmap sigma: sigma 2 gives about four times the cells above 0.5 of sigma 1."""
    frames = load_tiny("panoptic_test")[: pick(32, 4)]
    n1 = _neck_cells_above_half(frames, 1.0)
    n2 = _neck_cells_above_half(frames, 2.0)
    ratio = n2 / n1
    print(f"Neck cells above 0.5: sigma 1 -> {n1}, sigma 2 -> {n2} (x{ratio:.2f})")
    assert 3.0 <= ratio <= 5.0, ratio  # area grows with sigma squared


def _start_checkpoint(folder: Path, seed: int = 0) -> Path:
    """The notebook's starting point: the shipped extractor and a new one-stage head."""
    shipped = Detector.from_checkpoint(CHECKPOINT, backend="eager")
    start = build_model("mpm", seed=seed, num_stages=1)
    start.features.load_state_dict(shipped.model.features.state_dict())
    config = {"model": model_config(start), "input_scale": INPUT_SCALE}
    return save_checkpoint(folder / "start.pt", "mpm", config, start.state_dict(), kind="pose2d")


def _confidence_at_joints(det: Detector, frames) -> float:
    """Mean predicted confidence at the visible ground-truth joints (frames of any sizes)."""
    values = []
    for f in frames:
        (conf,) = det.joint_confidences(f.depth[None], [f.joints2d()])
        values.append(conf[label_mask(f, "visible")])
    return float(np.nanmean(np.concatenate(values)))


def exercise_2() -> None:
    """Positive weight: plain MSE (1) leaves weaker joint peaks and a lower F than 5 does."""
    torch.set_num_threads(1)
    presets = pick(("itop", "panoptic"), ("itop",))
    samples = []
    for k, preset in enumerate(presets):
        frames = synth_frames(preset, pick(150, 12), 2000 + k, progress=False)
        samples += prepare_samples(frames, INPUT_SCALE)
    held_out = {p: list(synth_frames(p, pick(15, 4), 3000, progress=False)) for p in presets}
    result = {}
    with tempfile.TemporaryDirectory() as tmp:
        init = _start_checkpoint(Path(tmp))
        for pos_weight in (1.0, 5.0):
            cfg = TrainConfig(
                arch="mpm",
                epochs=pick(6, 2),
                steps_per_epoch=pick(30, 3),
                batch_size=pick(8, 4),
                canvas=pick((96, 128), (64, 64)),
                input_scale=INPUT_SCALE,
                lr=2e-3,
                seed=0,
                threads=1,
                pos_weight=pos_weight,
                val_every=100,  # validate at the end only
            )
            model, _ = train(cfg, samples, None, init=init, progress=False, log=None)
            det = Detector(model, INPUT_SCALE)
            frames = [f for fs in held_out.values() for f in fs]
            f_max = {
                p: round(evaluate_detector(det, fs).max_fscore, 3) for p, fs in held_out.items()
            }
            result[pos_weight] = (_confidence_at_joints(det, frames), f_max)
            print(f"POS_WEIGHT {pos_weight}: confidence at the joints {result[pos_weight][0]:.3f},"
                  f" max F {f_max}")  # fmt: skip
    (c1, f1), (c5, f5) = result[1.0], result[5.0]
    assert c5 > 1.15 * c1, (c1, c5)  # at least 15 % more confidence at the joints
    if pick(True, False):  # full mode: the weaker maps cost detections too
        assert all(f5[p] > f1[p] for p in presets), (f1, f5)


def exercise_3() -> None:
    """PAF threshold: F flat up to 0.5, more than 0.1 lower at 0.9, with fewer candidates."""
    frames = sorted(load_tiny("panoptic_test"), key=lambda f: -f.num_people)[: pick(32, 4)]
    det = Detector.from_checkpoint(CHECKPOINT)
    maps = [det.predict_maps(f.depth[None]) for f in frames]
    found = {}
    for threshold in (det.params.paf_threshold, 0.5, 0.9):
        params = dataclasses.replace(det.params, paf_threshold=threshold)
        preds, accepted = [], 0
        for i, (heat, pafs) in enumerate(maps):
            kp, steps = group(heat[0], pafs[0], det.stride, det.input_scale, params, True)
            preds.append(kp)
            if i == 0:  # the busiest frame
                accepted = sum(int(np.isfinite(c.score).sum()) for c in steps["limbs"])
        found[threshold] = (accepted, evaluate_2d_frames(preds, frames).max_fscore)
        print(f"paf_threshold {threshold}: {accepted} accepted candidates on the busiest frame, "
              f"max F {found[threshold][1]:.3f}")  # fmt: skip
    (n0, f0), (_, f5), (n9, f9) = found.values()
    assert abs(f5 - f0) < 0.05, found  # the true limbs' PAFs agree far above 0.5
    assert f9 < f0 - 0.1 and n9 < n0, found


def greedy_match(s: np.ndarray) -> list[tuple[int, int]]:
    """The notebook's greedy matching: accepted pairs by descending score, each peak once."""
    pairs, used_a, used_b = [], set(), set()
    for k in np.argsort(-s, axis=None, kind="stable"):
        ia, ib = np.unravel_index(k, s.shape)
        if np.isfinite(s[ia, ib]) and ia not in used_a and ib not in used_b:
            pairs.append((int(ia), int(ib)))
            used_a.add(ia)
            used_b.add(ib)
    return sorted(pairs)


def exercise_4() -> None:
    """Greedy takes (0, 0) and (1, 1), total 1.0; the library's assignment (0, 1), (1, 0), 1.5."""
    scores = np.array([[0.9, 0.8], [0.7, 0.1]])
    limb = sk.SPINE_LIMB
    ja, jb = sk.LIMBS[limb]
    joint = np.sort(np.array([ja, ja, jb, jb]))  # two peaks of each end, sorted by joint
    peaks = Peaks(
        joint=joint,
        xy=np.zeros((4, 2)),
        score=np.ones(4, np.float32),
        start=np.searchsorted(joint, np.arange(sk.NUM_JOINTS + 1)),
    )
    (cand,) = match_limbs([LimbCandidates(limb, scores.copy())], peaks)
    first = np.array([peaks.start[ja], peaks.start[jb]])
    library = sorted(map(tuple, (cand.matches[:, :2].astype(int) - first).tolist()))
    greedy = greedy_match(scores)
    total = {"greedy": sum(scores[p] for p in greedy), "library": sum(scores[p] for p in library)}
    print("greedy", greedy, "library", library, "totals", total)
    assert greedy == [(0, 0), (1, 1)] and library == [(0, 1), (1, 0)], (greedy, library)
    np.testing.assert_allclose([total["greedy"], total["library"]], [1.0, 1.5])


if __name__ == "__main__":
    exercise_1()
    exercise_2()
    exercise_3()
    exercise_4()
