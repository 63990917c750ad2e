"""The tracker, the One-Euro filter and the tracking metrics, on known trajectories."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rposelib.errors import ShapeError, ValueRangeError
from rposelib.metrics.tracking import evaluate_tracking
from rposelib.pose3d.tracking import OneEuroFilter, OneEuroParams, Tracker, TrackerConfig
from rposelib.skeleton import NUM_JOINTS

FPS = 30.0


def _body(x: float, z: float) -> np.ndarray:
    """(J, 3) a rough standing pose with its torso at (x, 0, z)."""
    rng = np.random.default_rng(0)
    offsets = rng.uniform(-0.3, 0.3, size=(NUM_JOINTS, 3)) * [1.0, 3.0, 0.3]
    return offsets + [x, 0.0, z]


def _crossing(n: int, noise: float = 0.0, seed: int = 1) -> list[np.ndarray]:
    """Two people walking past each other at 1.2 m/s, 0.6 m apart in depth."""
    rng = np.random.default_rng(seed)
    out = []
    for t in range(n):
        x = -1.5 + 1.2 * t / FPS
        a = _body(x, 3.0)
        b = _body(-x, 3.6)
        poses = np.stack([a, b]) + rng.normal(0, noise, size=(2, NUM_JOINTS, 3))
        out.append(poses[rng.permutation(2)] if t % 2 else poses)
    return out


def _gt_ids(frames: list[np.ndarray]) -> list[list[int]]:
    """Identities by depth: the nearer person (3.0 m) is 0, the farther (3.6 m) is 1."""
    return [[0 if p[k, :, 2].mean() < 3.3 else 1 for k in range(len(p))] for p in frames]


def test_ids_survive_crossing_paths():
    frames = _crossing(75, noise=0.01)
    tracker = Tracker(TrackerConfig(smoothing=None))
    ids = [tracker.update(p, t / FPS).track_ids for t, p in enumerate(frames)]
    gt = _gt_ids(frames)
    rep = evaluate_tracking(frames, gt, frames, ids)
    assert rep.id_switches == 0
    assert rep.pred_tracks == 2
    # the same person keeps the same id in every confirmed frame
    for g in (0, 1):
        seen = {int(i[k]) for i, gg in zip(ids, gt, strict=True) for k in range(2) if gg[k] == g}
        assert len(seen - {-1}) == 1


def test_births_after_min_hits_and_deaths_after_max_misses():
    cfg = TrackerConfig(min_hits=3, max_misses=2, smoothing=None)
    tracker = Tracker(cfg)
    pose = _body(0.0, 3.0)[None]
    got = [tracker.update(pose, t / FPS) for t in range(4)]
    assert [int(g.track_ids[0]) for g in got] == [-1, -1, 1, 1]
    assert got[2].new_tracks == [1]
    empty = np.zeros((0, NUM_JOINTS, 3))
    ended = [tracker.update(empty, (4 + k) / FPS).ended_tracks for k in range(3)]
    assert ended == [[], [], [1]]
    # a person who comes back after the track died gets a new id, never a reused one
    back = [tracker.update(pose, (7 + k) / FPS) for k in range(3)]
    assert int(back[-1].track_ids[0]) == 2


def test_a_missed_frame_keeps_the_identity():
    tracker = Tracker(TrackerConfig(min_hits=1, max_misses=5, smoothing=None))
    frames = _crossing(40)
    ids = []
    for t, p in enumerate(frames):
        if t in (10, 11, 12):
            p = p[:1]  # one person missed for 3 frames
        ids.append(tracker.update(p, t / FPS).track_ids)
    rep = evaluate_tracking(
        [f if t not in (10, 11, 12) else f[:1] for t, f in enumerate(frames)],
        [g if t not in (10, 11, 12) else g[:1] for t, g in enumerate(_gt_ids(frames))],
        [f if t not in (10, 11, 12) else f[:1] for t, f in enumerate(frames)],
        ids,
    )
    assert rep.id_switches == 0 and rep.pred_tracks == 2


def test_a_one_frame_false_person_never_gets_an_identity():
    tracker = Tracker(TrackerConfig(min_hits=2, smoothing=None))
    real = _body(0.0, 3.0)
    for t in range(6):
        poses = [real]
        if t == 3:
            poses.append(_body(2.0, 5.0))  # furniture, one frame
        out = tracker.update(np.stack(poses), t / FPS)
    assert tracker.active_ids == [1]
    assert out.track_ids.tolist() == [1]


def test_smoothing_lowers_jitter_of_a_noisy_still_pose():
    rng = np.random.default_rng(3)
    truth = _body(0.2, 3.0)
    frames = [truth[None] + rng.normal(0, 0.02, size=(1, NUM_JOINTS, 3)) for _ in range(90)]
    ids = [[0]] * len(frames)
    raw_t = Tracker(TrackerConfig(min_hits=1, smoothing=None))
    sm_t = Tracker(TrackerConfig(min_hits=1))
    raw = [raw_t.update(f, t / FPS) for t, f in enumerate(frames)]
    sm = [sm_t.update(f, t / FPS) for t, f in enumerate(frames)]
    gt = [truth[None]] * len(frames)
    r_raw = evaluate_tracking(gt, ids, [u.poses for u in raw], [u.track_ids for u in raw])
    r_sm = evaluate_tracking(gt, ids, [u.poses for u in sm], [u.track_ids for u in sm])
    assert r_sm.jitter_cm < 0.5 * r_raw.jitter_cm
    assert r_sm.mpjpe_cm < r_raw.mpjpe_cm


@settings(max_examples=25, deadline=None)
@given(
    value=st.floats(-5, 5),
    cutoff=st.floats(0.1, 10),
    beta=st.floats(0, 20),
    n=st.integers(1, 20),
)
def test_one_euro_leaves_a_constant_signal_unchanged(value, cutoff, beta, n):
    f = OneEuroFilter(OneEuroParams(min_cutoff_hz=cutoff, beta=beta))
    pose = np.full((NUM_JOINTS, 3), value)
    for _ in range(n):
        out = f(pose, 1 / FPS)
    np.testing.assert_allclose(out, pose, atol=1e-12)


def test_one_euro_follows_a_step_and_stays_between_old_and_new():
    f = OneEuroFilter(OneEuroParams(min_cutoff_hz=1.0, beta=0.0))
    a, b = np.zeros((NUM_JOINTS, 3)), np.ones((NUM_JOINTS, 3))
    f(a, 1 / FPS)
    outs = [f(b, 1 / FPS)[0, 0] for _ in range(200)]
    assert all(0 < o <= 1 for o in outs)
    assert np.all(np.diff(outs) >= 0) and np.all(np.diff(outs[:20]) > 0) and outs[-1] > 0.99


def test_tracker_bad_inputs_name_what_was_wrong():
    tracker = Tracker()
    with pytest.raises(ShapeError, match=r"\(P, 15, 3\)"):
        tracker.update(np.zeros((2, 14, 3)), 0.0)
    with pytest.raises(ValueRangeError, match="NaN"):
        tracker.update(np.full((1, NUM_JOINTS, 3), np.nan), 0.0)
    tracker.update(np.zeros((0, NUM_JOINTS, 3)), 1.0)
    with pytest.raises(ValueRangeError, match="increase"):
        tracker.update(np.zeros((0, NUM_JOINTS, 3)), 1.0)
    with pytest.raises(ValueRangeError, match="gate_m"):
        TrackerConfig(gate_m=0)
    with pytest.raises(ValueRangeError, match="min_hits"):
        TrackerConfig(min_hits=0)
    with pytest.raises(ValueRangeError, match="min_cutoff_hz"):
        OneEuroParams(min_cutoff_hz=-1)


def test_evaluate_tracking_counts_a_swap_as_switches():
    a, b = _body(0, 3)[None], _body(1, 3)[None]
    gt = [np.concatenate([a, b])] * 4
    gt_ids = [[7, 8]] * 4
    pred_ids = [[1, 2], [1, 2], [2, 1], [2, 1]]  # swapped at frame 2
    rep = evaluate_tracking(gt, gt_ids, gt, pred_ids)
    assert rep.id_switches == 2
    assert rep.switches_per_100 == pytest.approx(100 * 2 / 8)
    assert rep.mpjpe_cm == 0 and rep.false_people == 0 and rep.gt_tracks == 2
    with pytest.raises(ShapeError, match="one entry per frame"):
        evaluate_tracking(gt, gt_ids[:3], gt, pred_ids)
