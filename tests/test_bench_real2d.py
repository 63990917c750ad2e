"""Tests of rposelib.benchmarks.real2d on stand-ins for the real reference files."""

from __future__ import annotations

import numpy as np
import pytest
from support.real import write_utd_npz

from rposelib.benchmarks import BENCHMARKS, real2d
from rposelib.errors import DataFormatError
from rposelib.synth import generate


def test_real2d_scores_the_utd_subjects_it_finds(tmp_path) -> None:
    frames = generate("itop", 4, seed=31)
    write_utd_npz(tmp_path, frames)
    got = real2d.utd_test_frames(tmp_path, stride=1)
    assert len(got) == 4
    np.testing.assert_allclose(got[0].people[0].joints2d, frames[0].people[0].joints2d, atol=0.01)
    table = real2d.run(quick=True, real=tmp_path, frames=2)
    assert "1 UTD-MHAD frames" in table and "shipped" in table  # --quick keeps every 10th
    row = [line for line in table.splitlines() if line.startswith("| shipped")][0]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert all(0.0 <= float(c) <= 1.0 for c in cells[1:4]), row
    assert "real2d" in BENCHMARKS


def test_real2d_without_real_frames_says_where_they_come_from(tmp_path) -> None:
    table = real2d.run(quick=True, real=tmp_path / "missing", frames=2)
    assert "none found" in table and "README" in table and "| n/a |" in table


def test_real2d_names_a_broken_utd_file(tmp_path) -> None:
    np.savez(tmp_path / "utd_mhad_s1-4.npz", depth=np.zeros((1, 240, 320), np.uint16))
    with pytest.raises(DataFormatError, match="utd_mhad_s1-4.npz"):
        real2d.utd_test_frames(tmp_path, stride=1)
