"""Tests of the real-depth 3D benchmark (rposelib.benchmarks.real3d) and offset-free errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from support.real import write_utd_npz

from rposelib.benchmarks import BENCHMARKS, real3d
from rposelib.errors import ConfigError, ShapeError
from rposelib.metrics import offset_free_errors
from rposelib.synth import generate


@settings(max_examples=30, deadline=None)
@given(
    arrays(np.float64, (6, 15, 3), elements=st.floats(-2, 2)),
    arrays(np.float64, (15, 3), elements=st.floats(-0.5, 0.5)),
)
def test_a_constant_offset_per_joint_is_removed_exactly(gt, offset) -> None:
    free, found = offset_free_errors(gt + offset, gt)
    np.testing.assert_allclose(found, offset, atol=1e-9)
    np.testing.assert_allclose(free, 0.0, atol=1e-9)


def test_missing_predictions_stay_missing_and_do_not_enter_the_offset() -> None:
    rng = np.random.default_rng(0)
    gt = rng.normal(size=(4, 15, 3))
    pred = gt + 0.1
    pred[1] = np.nan  # a missed person
    valid = np.ones((4, 15), bool)
    valid[2, 3] = False  # an unlabelled joint: its error must not shift the offset
    pred[2, 3] += 5.0
    free, off = offset_free_errors(pred, gt, valid)
    assert np.isnan(free[1]).all()
    np.testing.assert_allclose(off, 0.1, atol=1e-12)
    np.testing.assert_allclose(free[[0, 3]], 0.0, atol=1e-12)
    with pytest.raises(ShapeError):
        offset_free_errors(pred[:3], gt)


def test_real3d_scores_the_utd_subjects_and_names_every_variant(tmp_path) -> None:
    frames = generate("itop", 10, seed=31)
    write_utd_npz(tmp_path, frames)
    table = real3d.run(quick=True, real=tmp_path)
    assert "1 UTD-MHAD frames" in table  # --quick keeps every 10th of subjects 3-4
    rows = [r for r in table.splitlines() if r.startswith("| shipped |")]
    variants = [r.split("|")[2].strip() for r in rows[:5]]
    assert variants == ["Lifted only", "R-Pose", "R-Pose*", "R-Pose⁻", "C-Reg"]
    for r in rows[:5]:
        cells = [c.strip() for c in r.strip("|").split("|")]
        raw, free = float(cells[2]), float(cells[3])
        assert 0.0 <= raw <= 100.0 and 0.0 <= free <= 100.0
        assert cells[6].endswith("/1")
    assert "Hips" in table and "real2d" not in table
    assert "real3d" in BENCHMARKS


def test_real3d_without_real_frames_says_where_they_come_from(tmp_path) -> None:
    table = real3d.run(quick=True, real=tmp_path / "missing")
    assert "no real frames" in table and "README" in table


def test_models_specs_are_checked(tmp_path) -> None:
    m = real3d.parse_models("mine=shipped")
    assert m.label == "mine" and m.detector is None and m.regressors is None
    assert set(m.regressor_paths()) == {"rpose", "rpose_conf", "rpose_noprior", "creg"}
    with pytest.raises(ConfigError, match="no detector checkpoint"):
        real3d.parse_models(str(tmp_path / "nope.pt"))
    with pytest.raises(ConfigError, match="no regressor folder"):
        real3d.parse_models(f"shipped,{tmp_path / 'nowhere'}")
