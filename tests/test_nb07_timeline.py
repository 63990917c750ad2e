"""Notebook 07's library parts: the identity timeline (rposelib.viz.timeline) and the
lag / jitter measures of a smoothing filter (rposelib.metrics.smoothing)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import to_rgb

from rposelib.errors import ShapeError, ValueRangeError
from rposelib.metrics.smoothing import ramp_lag_ms, ramp_signal, rest_jitter_cm
from rposelib.metrics.tracking import evaluate_tracking
from rposelib.pose3d.tracking import OneEuroFilter, OneEuroParams
from rposelib.skeleton import NUM_JOINTS
from rposelib.viz.overlay import UNTRACKED_RGB, track_rgb
from rposelib.viz.timeline import (
    MISSED,
    TENTATIVE,
    identity_timeline,
    plot_track_timeline,
)


def _pose(x: float) -> np.ndarray:
    p = np.zeros((NUM_JOINTS, 3))
    p[:, 0] = x
    p[:, 1] = np.linspace(-0.8, 0.8, NUM_JOINTS)
    p[:, 2] = 3.0
    return p


@pytest.fixture()
def swap_sequence():
    """Two people 1.5 m apart; the tracks swap in frame 3, person 1 is missed in frame 2,
    person 0's track is tentative in frame 0."""
    gt_poses, gt_ids, pred_poses, pred_ids = [], [], [], []
    for t in range(6):
        gt = np.stack([_pose(-0.75), _pose(0.75)])
        gt_poses.append(gt)
        gt_ids.append([10, 20])
        if t == 2:
            pred_poses.append(gt[:1] + 0.01)
            pred_ids.append([1])
        else:
            pred_poses.append(gt + 0.01)
            ids = [2, 1] if t >= 3 else [1, 2]
            pred_ids.append([-1, 2] if t == 0 else ids)
    return gt_poses, gt_ids, pred_poses, pred_ids


def test_timeline_records_tracks_tentative_and_missed(swap_sequence):
    tl = identity_timeline(*swap_sequence)
    assert tl.person_ids == [10, 20]
    np.testing.assert_array_equal(tl.tracks[0], [TENTATIVE, 1, 1, 2, 2, 2])
    np.testing.assert_array_equal(tl.tracks[1], [2, 2, MISSED, 1, 1, 1])
    assert tl.track_ids() == [1, 2]
    assert tl.switches() == [1, 1]
    # the same count as the tracking metrics
    assert evaluate_tracking(*swap_sequence).id_switches == sum(tl.switches())


def test_timeline_rejects_misaligned_inputs(swap_sequence):
    gt_poses, gt_ids, pred_poses, pred_ids = swap_sequence
    with pytest.raises(ShapeError, match="one entry per frame"):
        identity_timeline(gt_poses, gt_ids, pred_poses[:-1], pred_ids)
    with pytest.raises(ShapeError, match="frame 1"):
        identity_timeline(gt_poses, gt_ids, pred_poses, [[1, 2]] + [[1]] * 5)


def test_timeline_figure_uses_the_track_colours_and_has_a_legend(swap_sequence):
    tl = identity_timeline(*swap_sequence)
    ax = plot_track_timeline(tl, fps=30)
    bars = [c for c in ax.collections]
    colours = {tuple(np.round(b.get_facecolor()[0][:3], 6)) for b in bars}
    want = {tuple(np.round(track_rgb(i), 6)) for i in (1, 2)} | {tuple(np.round(UNTRACKED_RGB, 6))}
    assert colours == want
    # blank where missed: no bar of person 20 (row 1) covers frame 2
    row1 = [b for b in bars if abs(b.get_paths()[0].vertices[:, 1].mean() - 1.0) < 0.01]
    spans = [(p.vertices[:, 0].min(), p.vertices[:, 0].max()) for b in row1 for p in b.get_paths()]
    assert not any(lo < 2.0 < hi for lo, hi in spans)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["track 1", "track 2", "tentative (id -1)", "missed (blank)"]
    patches = ax.get_legend().get_patches()
    assert np.allclose(to_rgb(patches[0].get_facecolor()), track_rgb(1))
    # the legend stands right of the axes (covers no bar)
    ax.figure.canvas.draw()
    leg = ax.get_legend().get_window_extent()
    assert leg.x0 >= ax.get_window_extent().x1
    assert ax.get_xlabel() == "frame" and [t.get_text() for t in ax.get_yticklabels()] == [
        "person 10",
        "person 20",
    ]
    plt.close(ax.figure)


def test_ramp_signal_and_measures():
    s = ramp_signal(fps=30, still_s=2.0, move_s=3.0, speed_mps=1.0, noise_m=0.0)
    assert len(s.time_s) == 150 and s.truth[:60].max() == 0.0
    np.testing.assert_allclose(np.diff(s.truth[61:]), 1.0 / 30)
    # a perfect filter: no jitter, no lag; a copy delayed by 3 frames lags 100 ms
    assert rest_jitter_cm(s, s.truth) == 0.0 and ramp_lag_ms(s, s.truth) == 0.0
    late = np.concatenate([np.zeros(3), s.truth[:-3]])
    assert ramp_lag_ms(s, late) == pytest.approx(100.0)
    noisy = ramp_signal(noise_m=0.01, seed=1)
    # |n1 - 2 n2 + n3| of white noise has mean sqrt(6) sigma sqrt(2 / pi) = 1.95 sigma
    assert rest_jitter_cm(noisy, noisy.noisy) == pytest.approx(1.95, rel=0.25)
    with pytest.raises(ShapeError):
        rest_jitter_cm(s, s.truth[:-1])
    with pytest.raises(ValueRangeError):
        ramp_signal(speed_mps=0.0)


def test_one_euro_trades_lag_for_jitter_on_the_ramp():
    s = ramp_signal(noise_m=0.01, seed=0)

    def run(beta):
        f = OneEuroFilter(OneEuroParams(min_cutoff_hz=1.0, beta=beta))
        y = np.array([f(np.array([[x, 0.0, 0.0]]), s.dt)[0, 0] for x in s.noisy])
        return rest_jitter_cm(s, y), ramp_lag_ms(s, y)

    (j0, l0), (j1, l1) = run(0.0), run(5.0)
    assert l1 < l0 and j1 > j0
    assert j0 < rest_jitter_cm(s, s.noisy) / 5  # it does filter
