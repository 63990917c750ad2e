"""PAF grouping: peaks, limb scores, matching, assembly, full-frame coordinates."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from rposelib.errors import ShapeError, ValueRangeError
from rposelib.pose2d.grouping import (
    GroupingParams,
    find_peaks,
    group,
    match_limbs,
    score_limbs,
    steps_in_pixels,
)
from rposelib.pose2d.targets import make_targets
from rposelib.skeleton import L_HAND, NUM_JOINTS, NUM_LIMBS, R_HAND

BODY = np.array(
    [
        [0, -90], [0, -60], [-25, -55], [25, -55], [-35, -25], [35, -25], [-40, 5],
        [40, 5], [0, 0], [-15, 10], [15, 10], [-18, 55], [18, 55], [-20, 95], [20, 95],
    ],
    dtype=np.float64,
)  # fmt: skip


def people(centres, scale=1.0):
    return np.stack([BODY * scale + np.asarray(c, float) for c in centres])


def maps_for(joints, canvas_hw, stride=8, labelled=None):
    lab = np.ones(joints.shape[:2], bool) if labelled is None else labelled
    h = (canvas_hw[0] + stride - 1) // stride
    w = (canvas_hw[1] + stride - 1) // stride
    heat, pafs = make_targets(joints[None], lab[None], (h, w), stride)
    return heat[0], pafs[0]


def match_order(pred, gt):
    cost = np.linalg.norm(pred[:, None, :, :2] - gt[None], axis=-1).mean(-1)
    r, c = linear_sum_assignment(cost)
    return r, c


def test_single_person_recovered_within_a_pixel():
    gt = people([(160, 120)])
    heat, pafs = maps_for(gt, (240, 320))
    kp = group(heat, pafs, stride=8)
    assert kp.shape == (1, NUM_JOINTS, 3) and kp.dtype == np.float32
    np.testing.assert_allclose(kp[0, :, :2], gt[0], atol=1.0)
    assert np.all((kp[..., 2] > 0) & (kp[..., 2] <= 1))


def test_four_people_full_frame_coordinates_with_input_scale():
    gt = people([(80, 212), (197, 212), (314, 212), (431, 212)], scale=1.1)  # 512x424 frame
    scale = 0.5
    heat, pafs = maps_for(gt * scale, (212, 256))
    kp = group(heat, pafs, stride=8, scale=scale)
    assert kp.shape == (4, NUM_JOINTS, 3)
    r, c = match_order(kp, gt)
    err = np.linalg.norm(kp[r, :, :2] - gt[c], axis=-1)
    assert np.median(err) < 2.0 and err.max() < 6.0


def test_people_are_sorted_by_score_and_min_parts_drops_fragments():
    gt = people([(80, 120), (240, 120)])
    lab = np.ones(gt.shape[:2], bool)
    lab[1, 4:] = False  # second person: head, neck, shoulders only (4 parts)
    heat, pafs = maps_for(gt, (240, 320), labelled=lab)
    kp = group(heat, pafs, 8, params=GroupingParams(min_parts=4))
    assert len(kp) == 2
    assert (kp[0, :, 2] > 0).sum() == NUM_JOINTS and (kp[1, :, 2] > 0).sum() == 4
    kp5 = group(heat, pafs, 8, params=GroupingParams(min_parts=5))
    assert len(kp5) == 1


def test_missing_joints_have_zero_score_and_zero_coordinates():
    gt = people([(160, 120)])
    lab = np.ones(gt.shape[:2], bool)
    lab[0, [R_HAND, L_HAND]] = False
    heat, pafs = maps_for(gt, (240, 320), labelled=lab)
    kp = group(heat, pafs, 8)
    assert np.all(kp[0, [R_HAND, L_HAND]] == 0)
    assert (kp[0, :, 2] > 0).sum() == NUM_JOINTS - 2


def test_empty_maps_give_no_people():
    heat = np.zeros((NUM_JOINTS + 1, 30, 40), np.float32)
    pafs = np.zeros((2 * NUM_LIMBS, 30, 40), np.float32)
    kp = group(heat, pafs, 8)
    assert kp.shape == (0, NUM_JOINTS, 3) and kp.dtype == np.float32


def test_limb_without_field_is_not_connected():
    gt = people([(160, 120)])
    heat, pafs = maps_for(gt, (240, 320))
    pafs[:] = 0.0
    kp = group(heat, pafs, 8)
    assert len(kp) == 0


def test_steps_are_exposed_for_inspection():
    gt = people([(90, 120), (230, 120)], scale=0.9)
    heat, pafs = maps_for(gt, (240, 320))
    kp, steps = group(heat, pafs, 8, return_steps=True)
    peaks = steps["peaks"]
    assert np.all(np.diff(peaks.start) == 2)  # two peaks per joint
    assert len(steps["limbs"]) == NUM_LIMBS
    assert all(len(c.matches) == 2 for c in steps["limbs"])
    assert steps["people"].shape == (2, NUM_JOINTS)


def test_find_peaks_nms_keeps_one_peak_per_blob():
    heat = np.zeros((NUM_JOINTS, 20, 20), np.float32)
    yy, xx = np.mgrid[:20, :20]
    heat[3] = np.exp(-((xx - 5.3) ** 2 + (yy - 7.0) ** 2) / 2.0)
    peaks = find_peaks(heat, GroupingParams())
    assert len(peaks.joint) == 1 and peaks.joint[0] == 3
    np.testing.assert_allclose(peaks.xy[0], [5.3, 7.0], atol=0.2)


def test_score_and_match_on_crossing_candidates():
    gt = people([(80, 120), (240, 120)])
    heat, pafs = maps_for(gt, (240, 320))
    peaks = find_peaks(heat)
    cands = match_limbs(score_limbs(pafs, peaks), peaks)
    for c in cands:
        a, b = c.matches[:, 0].astype(int), c.matches[:, 1].astype(int)
        # each match joins peaks of the same person (same side of the image)
        assert np.all((peaks.xy[a, 0] < 20) == (peaks.xy[b, 0] < 20))


def test_bad_inputs():
    with pytest.raises(ShapeError, match="heatmaps"):
        group(np.zeros((3, 10, 10)), np.zeros((2 * NUM_LIMBS, 10, 10)), 8)
    with pytest.raises(ShapeError, match="pafs"):
        group(np.zeros((NUM_JOINTS + 1, 10, 10)), np.zeros((2 * NUM_LIMBS, 9, 10)), 8)
    with pytest.raises(ValueRangeError):
        group(np.zeros((NUM_JOINTS + 1, 10, 10)), np.zeros((2 * NUM_LIMBS, 10, 10)), 0)


def test_steps_in_pixels_match_keypoints():
    gt = people([(90, 120), (230, 120)], scale=0.9)
    heat, pafs = maps_for(gt * 0.5, (120, 160))
    kp, steps = group(heat, pafs, 8, scale=0.5, return_steps=True)
    px = steps_in_pixels(steps, 8, 0.5)
    assert px["peaks_uv"].shape == (2 * NUM_JOINTS, 2)
    assert px["matches"].shape == (2 * NUM_LIMBS, 6)
    assert len(px["candidates"]) >= len(px["matches"])
    # every keypoint is one of the peaks, in the same full-frame pixels
    d = np.linalg.norm(kp[..., None, :2] - px["peaks_uv"][None, None], axis=-1).min(-1)
    assert d.max() < 1e-4
