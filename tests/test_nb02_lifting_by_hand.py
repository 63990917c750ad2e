"""Notebook 02's ``lift_by_hand`` (the readable version that ``lift``'s docstring names)
gives the same points and depth sources as :func:`rposelib.pose3d.lifting.lift`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from support.notebook_code import notebook_function

from rposelib import skeleton as sk
from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2, Camera
from rposelib.pose3d.lifting import LiftOptions, lift

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK = ROOT / "notebooks" / "02_lifting_error_analysis.ipynb"
J = sk.NUM_JOINTS


@pytest.fixture(scope="module")
def lift_by_hand():
    """The function defined in the notebook's cell, compiled on its own."""
    return notebook_function(
        NOTEBOOK, "lift_by_hand", {"np": np, "PLAIN": LiftOptions(max_gap=None)}
    )


def _scene(cam: Camera, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A noisy depth image with random and large holes, and keypoints of 6 people on it."""
    rng = np.random.default_rng(seed)
    depth = rng.uniform(2.0, 4.5, cam.shape).astype(np.float32)
    depth[rng.random(cam.shape) < 0.4] = 0.0  # scattered holes
    depth[40:90, 60:140] = 0.0  # a hole wider than the widest window
    P = 6
    kp = np.zeros((P, J, 3), np.float32)
    kp[..., 0] = rng.uniform(-15, cam.width + 15, (P, J))  # some off the image
    kp[..., 1] = rng.uniform(-15, cam.height + 15, (P, J))
    kp[..., 2] = (rng.random((P, J)) > 0.15).astype(np.float32)  # some not detected
    kp[0, :, 0], kp[0, :, 1] = rng.uniform(70, 130, J), rng.uniform(50, 80, J)  # in the hole
    kp[1, :, 0], kp[1, :, 1] = 1e4, 1e4  # far off the image: nothing to read (failed)
    return depth, kp


@pytest.mark.parametrize("cam", [ITOP_XTION, PANOPTIC_KINECT2], ids=lambda c: c.name)
@pytest.mark.parametrize(("window", "max_window"), [(1, 21), (3, 15), (5, 21), (5, 5), (8, 33)])
def test_lift_by_hand_matches_lift(lift_by_hand, lifting_path, cam, window, max_window) -> None:
    for seed in range(3):
        depth, kp = _scene(cam, seed)
        res = lift(kp, depth, cam, window=window, max_window=max_window, max_gap=None)
        sources = []
        for p in range(len(kp)):
            points, source = lift_by_hand(kp[p], depth, cam, window=window, max_window=max_window)
            ok = res.available[p]
            np.testing.assert_allclose(points[ok], res.points[p][ok], rtol=1e-6, atol=1e-5)
            np.testing.assert_array_equal(source, res.depth_source[p])
            sources.append(source)
        codes = set(np.concatenate(sources).tolist())
        assert {0, 1}.issubset(codes) and codes & {2, 3}, codes  # none, direct and windows seen
        assert res.depth_failed[1].any()


def test_a_hole_under_a_landmark_is_filled_not_zero(lift_by_hand) -> None:
    """The notebook's point: Z = 0 would lift to the camera's centre; the fallback does not."""
    cam = ITOP_XTION
    depth = np.full(cam.shape, 3.0, np.float32)
    kp = np.zeros((J, 3), np.float32)
    kp[:, 0], kp[:, 1], kp[:, 2] = np.linspace(100, 220, J), 120.0, 1.0
    for side, code in ((3, 2), (7, 3), (25, 4)):
        d = depth.copy()
        d[120 - side // 2 : 120 + side // 2 + 1, 160 - side // 2 : 160 + side // 2 + 1] = 0.0
        kp_h = kp.copy()
        kp_h[sk.TORSO, :2] = (160.0, 120.0)
        points, source = lift_by_hand(kp_h, d, cam)
        assert source[sk.TORSO] == code, (side, source[sk.TORSO])
        assert points[sk.TORSO, 2] == pytest.approx(3.0)
        res = lift(kp_h[None], d, cam, **LiftOptions.plain().as_kwargs())
        assert res.depth_source[0, sk.TORSO] == code
