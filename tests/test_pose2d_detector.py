"""Detector: batching, full-frame coordinates, checkpoint round trip, evaluation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2
from rposelib.checkpoints import save_checkpoint
from rposelib.errors import CheckpointError, ShapeError
from rposelib.frames import Frame, label_mask
from rposelib.metrics.pose2d import evaluate_2d_frames
from rposelib.pose2d.detector import Detector, resize_depth
from rposelib.pose2d.models import PoseCNN, build_model, model_config
from rposelib.pose2d.targets import make_targets, pad_people
from rposelib.pose2d.tuning import tune_grouping
from rposelib.skeleton import NUM_JOINTS
from rposelib.testing.layouts import simple_frames


class OracleCNN(PoseCNN):
    """Returns the ground-truth targets of a frame, whatever the input (stride 8)."""

    arch = "oracle"
    stride = 8
    input_multiple = 8

    def __init__(self, frame: Frame, scale: float):
        super().__init__()
        h, w = resize_depth(frame.depth, scale).shape
        grid = ((h + 7) // 8, (w + 7) // 8)
        jb, lb = pad_people([frame.joints2d() * scale], [label_mask(frame, "self")])
        heat, pafs = make_targets(jb, lb, grid, 8)
        self.heat = torch.from_numpy(heat)
        self.pafs = torch.from_numpy(pafs)
        self.dummy = torch.nn.Parameter(torch.zeros(()))

    def forward_padded(self, x):
        b = x.shape[0]
        return [(self.heat.expand(b, -1, -1, -1), self.pafs.expand(b, -1, -1, -1))]


@pytest.mark.parametrize("camera,people", [(ITOP_XTION, 1), (PANOPTIC_KINECT2, 3)])
def test_oracle_maps_give_full_frame_keypoints(camera, people):
    frame = simple_frames(1, camera, people, seed=2)[0]
    det = Detector(OracleCNN(frame, 0.5), input_scale=0.5)
    out = det(frame.depth)
    assert isinstance(out, list) and len(out) == 1
    kp = out[0]
    assert kp.dtype == np.float32 and kp.shape[1:] == (NUM_JOINTS, 3)
    assert len(kp) == people
    rep = evaluate_2d_frames(out, [frame])
    assert rep.max_fscore > 0.95


def test_batched_input_and_list_input():
    frames = simple_frames(3, ITOP_XTION, 1, seed=0)
    det = Detector(OracleCNN(frames[0], 0.5), input_scale=0.5, batch_size=2)
    stack = np.stack([f.depth for f in frames])
    a = det(stack)
    b = det([f.depth for f in frames])
    assert len(a) == len(b) == 3
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    c = det.detect_frames(frames)
    assert len(c) == 3


def test_real_model_runs_on_both_sensors():
    det = Detector(build_model("mpm", seed=0), input_scale=0.5)
    for cam in (ITOP_XTION, PANOPTIC_KINECT2):
        depth = np.full(cam.shape, 3.0, np.float32)
        heat, pafs = det.predict_maps(depth[None])
        assert heat.shape[:2] == (1, NUM_JOINTS + 1) and pafs.shape[1] == 28
        kps = det(depth)
        assert len(kps) == 1 and kps[0].shape[1:] == (NUM_JOINTS, 3)


def test_checkpoint_round_trip(tmp_path):
    model = build_model("mpm", seed=3)
    det = Detector(model, input_scale=0.5)
    path = save_checkpoint(
        tmp_path / "m.pt", "mpm", det.config(), model.state_dict(), kind="pose2d"
    )
    det2 = Detector.from_checkpoint(path)
    assert det2.input_scale == 0.5 and det2.params == det.params
    assert model_config(det2.model) == model_config(model)
    x = np.random.default_rng(0).uniform(0.5, 5, (1, 48, 64)).astype(np.float32)
    h1, p1 = det.predict_maps(x)
    h2, p2 = det2.predict_maps(x)
    np.testing.assert_allclose(h1, h2, atol=1e-6)
    np.testing.assert_allclose(p1, p2, atol=1e-6)
    with pytest.raises(CheckpointError):
        Detector.from_checkpoint(tmp_path / "missing.pt")
    bad = save_checkpoint(tmp_path / "r.pt", "x", {}, {}, kind="regressor")
    with pytest.raises(CheckpointError, match="pose2d"):
        Detector.from_checkpoint(bad)


def test_bad_input():
    det = Detector(build_model("mpm", seed=0))
    with pytest.raises(ShapeError, match="float32"):
        det(np.zeros((10, 10), np.uint16))
    with pytest.raises(ShapeError, match=r"\(H, W\)"):
        det(np.zeros((1, 1, 10, 10), np.float32))
    with pytest.raises(ShapeError):
        Detector(torch.nn.Linear(2, 2))


def test_tune_grouping_picks_from_the_grid():
    frame = simple_frames(1, PANOPTIC_KINECT2, 2, seed=5)[0]
    frame.meta["preset"] = "panoptic"
    det = Detector(OracleCNN(frame, 0.5), input_scale=0.5)
    best, table = tune_grouping(det, [frame], {"min_parts": (4, 16)})
    assert [p["min_parts"] for p, _ in table] == [4, 16]
    assert table[0][1] > 0.9 and table[1][1] == 0.0  # nobody has 16 parts
    assert best.min_parts == 4


def test_flip_test_maps_are_mirror_equivariant():
    from rposelib.skeleton import FLIP_PERM, LIMB_FLIP_PERM

    det = Detector(build_model("mpm", seed=1), input_scale=0.5, flip_test=True)
    x = np.random.default_rng(0).uniform(0.5, 5, (1, 48, 64)).astype(np.float32)
    h1, p1 = det.predict_maps(x)
    h2, p2 = det.predict_maps(np.ascontiguousarray(x[..., ::-1]))
    perm = np.r_[FLIP_PERM, len(FLIP_PERM)]
    np.testing.assert_allclose(h2, h1[:, perm, :, ::-1], atol=1e-5)
    lp = np.stack([2 * LIMB_FLIP_PERM, 2 * LIMB_FLIP_PERM + 1], axis=1).ravel()
    mirrored = p1[:, lp, :, ::-1].copy()
    mirrored[:, 0::2] *= -1
    np.testing.assert_allclose(p2, mirrored, atol=1e-5)
    assert Detector(build_model("mpm"), flip_test=True).config()["flip_test"] is True
