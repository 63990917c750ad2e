"""2D protocol: TP/FP/FN within radii of the GT height, PR curves, max F-score, matching."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rposelib.errors import ShapeError
from rposelib.metrics.pose2d import (
    DEFAULT_RADII,
    bbox_heights,
    evaluate_2d,
    match_people_2d,
)
from rposelib.skeleton import NUM_JOINTS
from rposelib.viz.charts import plot_precision_recall

BODY = np.array(
    [
        [0, -90], [0, -60], [-25, -55], [25, -55], [-35, -25], [35, -25], [-40, 5],
        [40, 5], [0, 0], [-15, 10], [15, 10], [-18, 55], [18, 55], [-20, 95], [20, 95],
    ],
    dtype=np.float64,
)  # fmt: skip
HEIGHT = 185.0  # BODY's joint-box height


def gt_people(centres):
    return np.stack([BODY + np.asarray(c, float) for c in centres])


def as_pred(gt, score=0.9):
    return np.concatenate([gt, np.full(gt.shape[:2] + (1,), score)], axis=-1)


def test_bbox_height():
    h = bbox_heights(gt_people([(100, 100)]))
    np.testing.assert_allclose(h, [HEIGHT])
    valid = np.ones((1, NUM_JOINTS), bool)
    valid[0, -2:] = False  # without the feet
    assert bbox_heights(gt_people([(100, 100)]), valid)[0] < HEIGHT
    assert bbox_heights(np.zeros((1, NUM_JOINTS, 2)))[0] == 1.0


def test_perfect_predictions_score_one():
    gt = [gt_people([(100, 120)]), gt_people([(100, 120), (300, 120)])]
    masks = [np.ones(g.shape[:2], bool) for g in gt]
    rep = evaluate_2d([as_pred(g) for g in gt], gt, masks)
    assert rep.max_fscore == pytest.approx(1.0)
    assert rep.n_matched == rep.n_gt_people == 3
    assert rep.n_gt_joints == 3 * NUM_JOINTS
    np.testing.assert_allclose(rep.per_joint_fscore, 1.0)
    assert rep.precision.shape == rep.recall.shape == rep.thresholds.shape
    assert "max F = 1.000" in rep.summary()


def test_no_predictions_score_zero():
    gt = [gt_people([(100, 120)])]
    rep = evaluate_2d([np.zeros((0, NUM_JOINTS, 3))], gt, [np.ones((1, NUM_JOINTS), bool)])
    assert rep.max_fscore == 0.0
    np.testing.assert_allclose(rep.recall, 0.0)


def test_offset_between_radii_counts_for_the_larger_radii_only():
    gt = gt_people([(100, 120)])
    pred = as_pred(gt)
    pred[..., 0] += 0.09 * HEIGHT  # between 0.075 h and 0.10 h
    rep = evaluate_2d([pred], [gt], [np.ones((1, NUM_JOINTS), bool)])
    hit = np.asarray(DEFAULT_RADII) > 0.09
    np.testing.assert_allclose(rep.recall_by_radius[:, 0], hit.astype(float))
    expect = hit.mean()
    assert rep.max_fscore == pytest.approx(expect)


def test_extra_person_lowers_precision_only():
    gt = gt_people([(100, 120)])
    pred = np.concatenate([as_pred(gt), as_pred(gt_people([(300, 120)]), 0.5)])
    rep = evaluate_2d([pred], [gt], [np.ones((1, NUM_JOINTS), bool)])
    # at thresholds below 0.5 the ghost is a false positive ...
    assert rep.precision[0] == pytest.approx(0.5)
    assert rep.recall[0] == pytest.approx(1.0)
    # ... and above 0.5 it is gone, so the maximum F is 1
    assert rep.max_fscore == pytest.approx(1.0)
    assert rep.best_threshold > 0.5
    assert rep.n_pred_people == 2 and rep.n_matched == 1


def test_unlabelled_gt_joints_are_dont_care():
    gt = gt_people([(100, 120)])
    mask = np.ones((1, NUM_JOINTS), bool)
    mask[0, :3] = False
    pred = as_pred(gt)
    pred[0, :3, 0] += 60  # wrong, but on unlabelled joints
    rep = evaluate_2d([pred], [gt], [mask])
    assert rep.max_fscore == pytest.approx(1.0)
    assert rep.n_gt_joints == NUM_JOINTS - 3


def test_missed_joints_lower_recall():
    gt = gt_people([(100, 120)])
    pred = as_pred(gt)
    pred[0, :5] = 0.0  # not detected
    rep = evaluate_2d([pred], [gt], [np.ones((1, NUM_JOINTS), bool)])
    i = int(np.argmax(rep.fscore))
    assert rep.precision[i] == pytest.approx(1.0)
    assert rep.recall[i] == pytest.approx(10 / 15)
    assert rep.per_joint_fscore[0] == 0.0 and rep.per_joint_fscore[10] == 1.0


def test_matching_pairs_people_and_gates_far_ones():
    gt = gt_people([(100, 120), (300, 120)])
    mask = np.ones(gt.shape[:2], bool)
    pred = as_pred(gt[::-1])
    pairs = match_people_2d(pred, gt, mask)
    assert sorted(map(tuple, pairs.tolist())) == [(0, 1), (1, 0)]
    far = as_pred(gt_people([(1000, 120)]))
    assert len(match_people_2d(far, gt, mask)) == 0


@given(st.permutations(range(3)), st.floats(0.0, 0.2))
@settings(max_examples=25, deadline=None)
def test_people_order_does_not_matter(perm, shift):
    gt = gt_people([(100, 120), (300, 120), (500, 120)])
    pred = as_pred(gt)
    pred[..., 0] += shift * HEIGHT
    masks = [np.ones(gt.shape[:2], bool)]
    a = evaluate_2d([pred], [gt], masks)
    b = evaluate_2d([pred[list(perm)]], [gt], masks)
    np.testing.assert_allclose(a.fscore, b.fscore)


def test_bad_shapes():
    gt = gt_people([(100, 120)])
    mask = np.ones((1, NUM_JOINTS), bool)
    with pytest.raises(ShapeError, match="predictions"):
        evaluate_2d([np.zeros((1, NUM_JOINTS, 2))], [gt], [mask])
    with pytest.raises(ShapeError, match="ground truth"):
        evaluate_2d([as_pred(gt)], [gt[..., :1]], [mask])
    with pytest.raises(ShapeError, match="mask"):
        evaluate_2d([as_pred(gt)], [gt], [mask[:, :3]])
    with pytest.raises(ShapeError, match="same number"):
        evaluate_2d([as_pred(gt)], [gt, gt], [mask])


def test_precision_recall_plot_and_table():
    gt = [gt_people([(100, 120)])]
    rep = evaluate_2d([as_pred(gt[0])], gt, [np.ones((1, NUM_JOINTS), bool)])
    ax = plot_precision_recall({"toy": rep})
    assert len(ax.lines) == 2 and "toy" in ax.get_legend().get_texts()[0].get_text()
    assert rep.per_joint_table().count("\n") == NUM_JOINTS + 1
    assert rep.to_dict()["max_fscore"] == pytest.approx(1.0)
