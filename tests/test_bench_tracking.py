"""rpose bench tracking on a tiny sequence: its pieces give sane numbers."""

from __future__ import annotations

import numpy as np

from rposelib.benchmarks.tracking import run_speed, sequence_run, track_and_score
from rposelib.pipeline import Pipeline
from rposelib.pose3d.tracking import TrackerConfig


def test_sequence_run_tracks_and_scores_a_short_sequence():
    pipe = Pipeline.from_pretrained(setting="itop")
    run = sequence_run(pipe, "itop", 8, seed=3, batch=4)
    assert len(run.poses) == len(run.gt_poses) == 8
    np.testing.assert_allclose(np.diff(run.times), 1 / 30, atol=1e-9)
    raw = track_and_score([run], TrackerConfig(smoothing=None))
    smooth = track_and_score([run], TrackerConfig())
    assert raw.person_frames == smooth.person_frames == sum(len(g) for g in run.gt_poses)
    assert raw.matched >= 0.5 * raw.person_frames  # the shipped pipeline finds the person
    assert smooth.jitter_cm < raw.jitter_cm and raw.mpjpe_cm < 15


def test_run_speed_times_rpose_run_on_a_recording():
    kind, fps, stage_ms, frames, backend = run_speed(4)
    assert frames == 4 and fps > 0 and backend
    assert set(stage_ms) >= {"cnn", "grouping", "lifting", "regressor", "tracking"}
    assert kind.startswith(("RealSense", ".npy"))
