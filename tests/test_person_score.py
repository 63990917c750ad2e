"""Tests of the person score (rposelib.pose3d.person_score) and its use in the pipeline."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rposelib import pipeline as pipeline_mod
from rposelib import skeleton as sk
from rposelib.errors import CheckpointError, ShapeError, ValueRangeError
from rposelib.experiments.person_score import (
    detection_counts,
    labelled_detections,
    scoring_lengths,
)
from rposelib.pipeline import Pipeline, file_sha256
from rposelib.pose2d.detector import Detector
from rposelib.pose3d.person_score import FEATURE_NAMES, PersonScore, person_features
from rposelib.pose3d.prior import LimbPrior
from rposelib.synth import generate

F = len(FEATURE_NAMES)


@pytest.fixture(scope="module")
def lengths():
    return scoring_lengths()


@pytest.fixture(scope="module")
def gt_person():
    return generate("itop", 1, seed=41)[0].people[0].joints3d.astype(np.float64)


def test_a_true_pose_has_plausible_limbs_and_shoulders(gt_person, lengths) -> None:
    f = person_features(gt_person[None], np.ones((1, 15), bool), np.ones((1, 15)), lengths)[0]
    got = dict(zip(FEATURE_NAMES, f, strict=True))
    assert got["joints"] == 1.0 and got["limbs"] == 1.0 and got["mean_score"] == 1.0
    assert got["plausible"] == 1.0
    assert 0.6 < got["shoulders"] < 1.4 and got["has_shoulders"] == 1.0
    assert 0.0 <= got["depth_spread"] < 1.0


def test_a_strip_of_wall_is_no_person(gt_person, lengths) -> None:
    """Landmarks grouped along a wall's edge: all in one column, stretched."""
    strip = gt_person.copy()
    strip[:, 0] = strip[0, 0]  # no width
    strip[:, 2] = strip[0, 2]  # no depth
    strip[:, 1] = strip[0, 1] + 2.5 * (strip[:, 1] - strip[0, 1])  # limbs far too long
    f = person_features(strip[None], np.ones((1, 15), bool), np.full((1, 15), 0.5), lengths)[0]
    got = dict(zip(FEATURE_NAMES, f, strict=True))
    assert got["plausible"] < 0.5 and got["shoulders"] < 0.1


def test_features_ignore_joints_that_are_not_available(gt_person, lengths) -> None:
    av = np.ones((1, 15), bool)
    av[0, [sk.L_HAND, sk.R_FOOT]] = False
    moved = gt_person.copy()
    moved[[sk.L_HAND, sk.R_FOOT]] += 50.0  # garbage where nothing was lifted
    a = person_features(gt_person[None], av, np.ones((1, 15)), lengths)
    b = person_features(moved[None], av, np.ones((1, 15)), lengths)
    np.testing.assert_array_equal(a, b)
    assert a[0, 0] == pytest.approx(13 / 15)


def test_features_check_shapes(lengths) -> None:
    with pytest.raises(ShapeError, match="points"):
        person_features(np.zeros((2, 14, 3)), np.ones((2, 14), bool), np.ones((2, 14)), lengths)
    with pytest.raises(ShapeError, match="available"):
        person_features(np.zeros((2, 15, 3)), np.ones((1, 15), bool), np.ones((2, 15)), lengths)
    assert person_features(
        np.zeros((0, 15, 3)), np.zeros((0, 15), bool), np.zeros((0, 15)), lengths
    ).shape == (0, F)


def _clouds(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pos = rng.normal(1.0, 0.3, (n, F))
    neg = rng.normal(-1.0, 0.3, (n, F))
    return np.concatenate([pos, neg]), np.r_[np.ones(n, bool), np.zeros(n, bool)]


def test_fit_separates_people_from_clutter_and_keeps_the_recall(lengths) -> None:
    x, y = _clouds(200)
    ps = PersonScore.fit(x, y, lengths, recall=0.99)
    keep, s = ps.accept(x)
    assert keep[y].mean() >= 0.99
    assert keep[~y].mean() < 0.05
    assert np.all((s >= 0) & (s <= 1))
    assert 0.0 <= ps.threshold <= 0.5


@settings(max_examples=20, deadline=None)
@given(st.floats(0.5, 1.0))
def test_the_threshold_keeps_at_least_the_recall_asked_for(recall: float) -> None:
    x, y = _clouds(60, seed=3)
    x[:, 0] += np.random.default_rng(1).normal(0, 1.5, len(x))  # overlap a little
    ps = PersonScore.fit(x, y, scoring_lengths(), recall=recall)
    assert ps.accept(x[y])[0].mean() >= recall - 1e-9


def test_fit_needs_both_classes(lengths) -> None:
    x, _ = _clouds(10)
    with pytest.raises(ValueRangeError, match="both people and non-people"):
        PersonScore.fit(x, np.ones(len(x), bool), lengths)


def test_save_load_round_trip_and_damaged_files(tmp_path, lengths) -> None:
    x, y = _clouds(50)
    ps = PersonScore.fit(x, y, lengths, provenance={"seed": 1})
    path = ps.save(tmp_path / "score.json")
    back = PersonScore.load(path)
    np.testing.assert_allclose(back(x), ps(x))
    assert back.threshold == ps.threshold and back.provenance == {"seed": 1}
    d = json.loads(path.read_text())
    bad = tmp_path / "bad.json"
    for change, match in (
        ({"format": "other"}, "format"),
        ({"weights": [1.0]}, "weights"),
        ({"features": ["a"]}, "features"),
        ({"threshold": 7}, "threshold"),
    ):
        bad.write_text(json.dumps({**d, **change}))
        with pytest.raises(CheckpointError, match=match) as err:
            PersonScore.load(bad)
        assert "bad.json" in str(err.value)
    bad.write_text("{not json")
    with pytest.raises(CheckpointError, match="bad.json"):
        PersonScore.load(bad)
    del d["lengths"]
    bad.write_text(json.dumps(d))
    with pytest.raises(CheckpointError, match="lengths"):
        PersonScore.load(bad)


def _rejects_all(lengths) -> PersonScore:
    return PersonScore(np.zeros(F), -50.0, np.zeros(F), np.ones(F), *lengths, threshold=0.5)


@pytest.fixture(scope="module")
def frame():
    return generate("itop", 1, seed=17)[0]


def test_the_pipeline_drops_people_below_the_score_and_says_why(frame, lengths) -> None:
    det = Detector.from_checkpoint()
    plain = Pipeline(det, LimbPrior.default(), None, "lifted")
    scored = Pipeline(det, LimbPrior.default(), None, "lifted", person_score=_rejects_all(lengths))
    a = plain.run(frame.depth, frame.camera)[0]
    b = scored.run(frame.depth, frame.camera)[0]
    assert len(a.people) >= 1 and b.people == []
    assert b.num_detections == a.num_detections
    reasons = [r for _, r in b.rejected]
    assert sum("person score" in r for r in reasons) == len(a.people)
    keep_all = PersonScore(np.zeros(F), 50.0, np.zeros(F), np.ones(F), *lengths, threshold=0.5)
    c = Pipeline(det, LimbPrior.default(), None, "lifted", person_score=keep_all)
    got = c.run(frame.depth, frame.camera)[0]
    np.testing.assert_array_equal(got.joints3d(), a.joints3d())
    with pytest.raises(Exception, match="PersonScore"):
        Pipeline(det, LimbPrior.default(), None, "lifted", person_score="data/x.json")


def test_from_pretrained_uses_the_shipped_score_only_with_its_detector(
    tmp_path, monkeypatch, frame, lengths
) -> None:
    ps = _rejects_all(lengths)
    path = tmp_path / "person_score.json"
    monkeypatch.setattr(pipeline_mod, "DEFAULT_PERSON_SCORE", path)
    det_path = pipeline_mod.default_paths("itop", "lifted")["detector"]
    ps.provenance = {"detector_sha256": "0" * 64}
    ps.save(path)
    assert Pipeline.from_pretrained("lifted").person_score is None  # fitted for another one
    ps.provenance = {"detector_sha256": ["1" * 64, file_sha256(det_path)]}  # pooled fit
    ps.save(path)
    pipe = Pipeline.from_pretrained("lifted")
    assert pipe.person_score is not None
    assert pipe(frame.depth, frame.camera) == []
    assert Pipeline.from_pretrained("lifted", person_score=None).person_score is None
    assert Pipeline.from_pretrained("lifted", person_score=path).person_score is not None


def test_labelled_detections_label_the_true_people(frame) -> None:
    det = Detector.from_checkpoint()
    frames = generate("itop", 3, seed=23)
    data = labelled_detections(det, LimbPrior.default(), frames)
    assert data.features.shape == (len(data.labels), F)
    assert data.people == 3 and data.frames == 3
    assert data.labels.sum() >= 2  # the shipped MPM finds these synthetic people
    c = detection_counts(data)
    assert c["true"] == int(data.labels.sum()) and 0 < c["recall"] <= 1


def test_the_people_benchmark_counts_with_and_without_the_score(tmp_path, monkeypatch) -> None:
    from rposelib.benchmarks import BENCHMARKS, people

    monkeypatch.setattr(people, "TEST_MIX", ((("itop", 2),), (("itop", 2),)))
    ref = generate("itop", 1, seed=26)[0]  # a stand-in for a real ITOP frame
    np.save(tmp_path / "ITOP_train_000000000053.npy", np.rint(ref.depth * 1000).astype(np.uint16))
    table = people.run(quick=True, real=tmp_path)
    rows = [r for r in table.splitlines() if r.startswith("| mpm_synth.pt")]
    assert [r.split("|")[2].strip() for r in rows] == ["acceptance rule", "+ person score"]
    for r in rows:
        cells = [c.strip() for c in r.strip("|").split("|")]
        assert 0 <= float(cells[3]) <= 1 and 0 <= float(cells[4]) <= 1
        assert cells[6].endswith("/1")
    assert "people" in BENCHMARKS
