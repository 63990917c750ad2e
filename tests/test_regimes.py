"""The fair residual-vs-coordinate experiment (rposelib.experiments.regimes), on tiny sizes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rposelib.errors import ConfigError, ShapeError, ValueRangeError
from rposelib.experiments import regimes as rg
from rposelib.pose3d.pairs import LiftedSet
from rposelib.synth.generate import make_frame


def test_band_contains_half_open_and_validates() -> None:
    b = rg.Band(2.0, 3.0)
    assert b.contains(np.array([1.99, 2.0, 2.5, 3.0])).tolist() == [False, True, True, False]
    assert str(b) == "2-3 m"
    for near, far in ((3.0, 2.0), (-1.0, 1.0), (1.0, math.inf)):
        with pytest.raises(ValueRangeError):
            rg.Band(near, far)
    with pytest.raises(ValueRangeError, match="overlaps"):
        rg.RegimeBands(rg.Band(2.0, 3.0), rg.Band(2.5, 4.0))
    bands = rg.BANDS["itop"]
    assert bands.band("seen") == bands.train and bands.band("unseen") == bands.unseen
    with pytest.raises(ConfigError):
        bands.band("elsewhere")


@pytest.mark.parametrize("preset", ["itop", "panoptic"])
def test_scene_distances_are_the_rendered_frames(preset: str) -> None:
    d = rg.scene_distances(preset, 5, 3)
    fr = make_frame(preset, 5, 3)
    np.testing.assert_allclose(d, fr.meta["distance_m"], atol=1e-4)
    np.testing.assert_allclose(rg.person_distances([fr]), fr.meta["distance_m"])


def test_scene_distances_refuse_realistic_world() -> None:
    with pytest.raises(ConfigError, match="world-1"):
        rg.scene_distances("itop_v2", 0, 0)


def test_frames_in_bands_selects_and_shares_frames() -> None:
    near, far = rg.Band(2.0, 3.0), rg.Band(3.5, 4.5)
    a, b = rg.frames_in_bands("itop", 3, 7, [near, far])
    assert len(a) == len(b) == 3
    assert all(near.contains(f.meta["distance_m"]).all() for f in a)
    assert all(far.contains(f.meta["distance_m"]).all() for f in b)
    idx = [f.meta["index"] for f in a]
    assert idx == sorted(idx)
    # every index skipped before the last one taken had nobody in the band
    skipped = set(range(idx[-1])) - set(idx)
    assert not any(near.contains(rg.scene_distances("itop", 7, i)).any() for i in skipped)
    (same,) = rg.frames_in_bands("itop", 3, 7, [near])
    assert [f.meta["index"] for f in same] == idx
    with pytest.raises(ValueRangeError, match="max_scan"):
        rg.frames_in_bands("itop", 2, 7, [rg.Band(10.0, 11.0)], max_scan=20)


def _toy_set() -> LiftedSet:
    J = 15
    gt = np.arange(4 * J * 3, dtype=np.float32).reshape(4, J, 3)
    # lifted people: gt 0, a false detection, gt 2, gt 3
    match = np.array([0, -1, 2, 3])
    lifted = gt[[0, 0, 2, 3]] + 0.01
    return LiftedSet(
        lifted=lifted,
        conf=np.ones((4, J), np.float32),
        detected=np.ones((4, J), bool),
        recovered=np.zeros((4, J), bool),
        frame=np.array([0, 0, 1, 1]),
        match=match,
        gt=gt,
        gt_valid=np.ones((4, J), bool),
        gt_frame=np.array([0, 0, 1, 1]),
        n_frames=2,
        info={},
    )


def test_people_in_band_keeps_matched_people_and_renumbers() -> None:
    ls = _toy_set()
    out = rg.people_in_band(ls, np.array([2.5, 2.6, 4.0, 2.1]), rg.Band(2.0, 3.0))
    assert len(out.gt) == 3 and out.gt_frame.tolist() == [0, 0, 1]
    assert out.match.tolist() == [0, 2]  # gt 0 and gt 3 (now 2); false detection dropped
    np.testing.assert_array_equal(out.gt[out.match], ls.gt[[0, 3]])
    np.testing.assert_array_equal(out.lifted, ls.lifted[[0, 3]])
    assert out.n_frames == 2 and out.info["n_gt"] == 3
    with pytest.raises(ShapeError):
        rg.people_in_band(ls, np.zeros(3), rg.Band(2.0, 3.0))


def test_steps_to_epochs() -> None:
    assert rg.steps_to_epochs(600, 50, 128) == 600
    assert rg.steps_to_epochs(600, 1280, 128) == 60
    assert rg.steps_to_epochs(5, 10_000, 128) == 1


@pytest.mark.parametrize(
    ("preset", "sizes", "n_test"), [("itop", (6, 12), 6), ("panoptic", (3,), 3)]
)
def test_regime_study_runs_and_reports(preset: str, sizes: tuple[int, ...], n_test: int) -> None:
    res = rg.regime_study(preset, sizes, n_test, width=16, steps=6, progress=False)
    methods = ["Lifted only", "R-Pose", "R-Pose⁻", "C-Reg"]
    assert res.methods == methods and res.train_sizes == list(sizes)
    assert len(res.rows) == len(sizes) * 2 * len(methods)
    for r in res.rows:
        assert 0.0 <= r["mAP"] <= 100.0 and np.isfinite(r["mMPJPE"]) and r["n_pairs"] >= 1
    # the lifted baseline does not depend on the training size
    base = res.curve("unseen", "Lifted only")
    assert np.allclose(base, base[0])
    assert res.info["n_test_people"]["unseen"] >= n_test
    md = res.to_markdown()
    assert "C-Reg, unseen" in md and "mMPJPE" in md
    assert md.count("\n| ") >= 2 * (len(sizes) + 1)
    assert res.value("seen", sizes[0], "R-Pose") == res.curve("seen", "R-Pose")[0]
    with pytest.raises(ConfigError):
        res.value("seen", 999, "R-Pose")


def test_regime_study_refuses_bad_arguments() -> None:
    with pytest.raises(ConfigError):
        rg.regime_study("itop", (10,), variants=("nope",))
    with pytest.raises(ValueRangeError):
        rg.regime_study("itop", (1,))
    with pytest.raises(ConfigError, match="bands"):
        rg.regime_study("itop_v2", (10,))
