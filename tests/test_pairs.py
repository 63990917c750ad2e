"""Lifted training pairs: keypoint sources, lifting, matching, caching."""

from __future__ import annotations

import numpy as np
import pytest

from rposelib.camera import ITOP_XTION
from rposelib.errors import ConfigError, DataFormatError
from rposelib.experiments.synthetic import synth_lifted_sets
from rposelib.frames import Frame, Person
from rposelib.pose3d.lifting import LiftOptions
from rposelib.pose3d.pairs import (
    DetectorSource,
    LiftedSet,
    NoisyGroundTruth2D,
    build_lifted_set,
    cached_lifted_set,
    frames_fingerprint,
)
from rposelib.pose3d.prior import LimbPrior
from rposelib.skeleton import NUM_JOINTS

J = NUM_JOINTS
# a standing person facing the camera (camera frame: x right, y down), metres
TEMPLATE = np.array(
    [
        [0.0, -0.72, 0], [0.0, -0.50, 0], [-0.18, -0.48, 0], [0.18, -0.48, 0],
        [-0.22, -0.20, 0], [0.22, -0.20, 0], [-0.24, 0.08, 0], [0.24, 0.08, 0],
        [0.0, -0.26, 0], [-0.10, 0.0, 0], [0.10, 0.0, 0], [-0.10, 0.45, 0],
        [0.10, 0.45, 0], [-0.10, 0.90, 0], [0.10, 0.90, 0],
    ],
    dtype=np.float32,
)  # fmt: skip


def _person(rng: np.random.Generator) -> np.ndarray:
    root = rng.uniform([-0.8, 0.0, 2.8], [0.8, 0.3, 4.0])
    return (TEMPLATE + root + rng.normal(size=(J, 3)) * 0.02).astype(np.float32)


def _frame(people: list[np.ndarray]) -> Frame:
    cam = ITOP_XTION
    depth = np.full(cam.shape, 6.0, np.float32)
    vv, uu = np.mgrid[0 : cam.height, 0 : cam.width]
    persons = []
    for j3 in people:
        uv, z = cam.project(j3)
        for (u, v), zz in zip(uv, z, strict=True):  # a blob of surface around each joint
            depth[(uu - u) ** 2 + (vv - v) ** 2 <= 64] = zz - 0.08
        persons.append(Person(j3, uv, np.ones(J, bool)))
    return Frame(depth, cam, persons)


def _frames(n: int, seed: int = 0, per_frame: int = 1) -> list[Frame]:
    rng = np.random.default_rng(seed)
    return [_frame([_person(rng) for _ in range(per_frame)]) for _ in range(n)]


@pytest.fixture(scope="module")
def prior() -> LimbPrior:
    rng = np.random.default_rng(5)
    return LimbPrior.fit(np.stack([_person(rng) for _ in range(200)]))


def test_noisy_source_is_deterministic_and_drops_occluded() -> None:
    frames = _frames(4)
    for f in frames:
        f.people[0].visible[[6, 7]] = False  # hands occluded
    src = NoisyGroundTruth2D(drop_occluded=1.0, drop_visible=0.0, seed=3)
    a, b = src(frames), src(frames)
    assert len(a) == 4 and a[0].shape == (1, J, 3) and a[0].dtype == np.float32
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    for k in a:
        assert np.all(k[0, [6, 7], 2] == 0) and np.all(k[0, :6, 2] > 0)
    c = NoisyGroundTruth2D(drop_occluded=1.0, drop_visible=0.0, seed=4)(frames)
    assert not np.array_equal(a[0], c[0])


def test_build_lifted_set_matches_people(prior) -> None:
    frames = _frames(6, seed=1, per_frame=2)
    src = NoisyGroundTruth2D(pixel_sigma=0.5, drop_occluded=0.0, drop_visible=0.1, seed=0)
    ls = build_lifted_set(frames, src, prior, progress=False)
    assert ls.n_frames == 6 and len(ls.gt) == 12
    assert len(ls) >= 8 and (ls.match >= 0).sum() >= 8
    lifted, conf, target, valid = ls.pairs()
    assert lifted.shape == target.shape == (len(lifted), J, 3)
    assert np.isfinite(lifted).all() and valid.all()
    # lifted points lie on the surface: about 8 cm in front of the joints
    dz = (target - lifted)[..., 2][~ls.recovered[ls.match >= 0]]
    assert abs(np.median(dz) - 0.08) < 0.02
    # recovered joints carry confidence 0.1, detected ones their 2D score
    assert np.allclose(ls.conf[ls.recovered], 0.1)
    preds, gts, gvs = ls.per_frame()
    assert len(preds) == len(gts) == len(gvs) == 6 and sum(len(g) for g in gts) == 12


def test_dummy_mode_fills_origin(prior) -> None:
    frames = _frames(4, seed=2)
    src = NoisyGroundTruth2D(drop_visible=0.3, seed=1)
    ls = build_lifted_set(frames, src, None, mode="dummy", progress=False)
    assert ls.recovered.any()
    np.testing.assert_array_equal(ls.lifted[ls.recovered], 0.0)
    assert (ls.match >= 0).all()


def test_detector_source_plugs_in(prior) -> None:
    frames = _frames(5, seed=3)
    truth = NoisyGroundTruth2D(pixel_sigma=0.0, drop_occluded=0.0, drop_visible=0.0)(frames)
    calls = []

    def fake_detector(depth: np.ndarray) -> list[np.ndarray]:
        calls.append(depth.shape)
        idx = [int(np.argmin([np.abs(f.depth - d).sum() for f in frames])) for d in depth]
        return [truth[i] for i in idx]

    src = DetectorSource(fake_detector, name="fake", identity="x", batch_size=2)
    ls = build_lifted_set(frames, src, prior, progress=False)
    assert calls == [(2, 240, 320), (2, 240, 320), (1, 240, 320)]
    assert (ls.match >= 0).sum() == 5
    assert ls.info["source_config"] == {"name": "fake", "identity": "x"}


def test_save_load_concatenate_and_cache(tmp_path, prior) -> None:
    frames = _frames(3, seed=4)
    src = NoisyGroundTruth2D(seed=2)
    built = []

    def build() -> LiftedSet:
        built.append(1)
        return build_lifted_set(frames, src, prior, progress=False)

    key = {"frames": frames_fingerprint(frames), "source": src.config()}
    a, pa = cached_lifted_set(tmp_path, key, build)
    b, pb = cached_lifted_set(tmp_path, key, build)
    assert built == [1] and pa == pb and pa.suffix == ".npz"
    np.testing.assert_array_equal(a.lifted, b.lifted)
    _, pc = cached_lifted_set(tmp_path, {**key, "source": {"seed": 9}}, build)
    assert pc != pa and built == [1, 1]
    both = LiftedSet.concatenate([a, b])
    assert both.n_frames == 6 and len(both.gt) == 2 * len(a.gt)
    assert set(both.match[len(a) :]) <= set(range(len(a.gt), 2 * len(a.gt)))
    (tmp_path / "bad.npz").write_bytes(b"nope")
    with pytest.raises(DataFormatError, match="bad.npz"):
        LiftedSet.load(tmp_path / "bad.npz")


def test_fingerprint_changes_with_content() -> None:
    f1, f2 = _frames(2, seed=0), _frames(2, seed=1)
    assert frames_fingerprint(f1) == frames_fingerprint(_frames(2, seed=0))
    assert frames_fingerprint(f1) != frames_fingerprint(f2)


def test_noisy_gt_source_accepts_integer_drop_rates():
    from rposelib.pose3d.pairs import NoisyGroundTruth2D
    from rposelib.synth import generate

    frames = generate("itop", 2, seed=9)
    kps = NoisyGroundTruth2D(drop_occluded=0, drop_visible=0, seed=0)(frames)
    assert len(kps) == 2 and all(k.shape[1:] == (15, 3) for k in kps)


def test_lift_options_guard_a_reading_off_the_person(prior) -> None:
    frames = _frames(2, seed=6)
    src = NoisyGroundTruth2D(pixel_sigma=0.0, drop_occluded=0.0, drop_visible=0.0)
    kps = src(frames)
    for k in kps:
        k[0, 6, 0] -= 30.0  # the right hand's keypoint slips off the body onto the wall
    plain = build_lifted_set(
        frames, src, prior, progress=False, keypoints=kps, lift_options=LiftOptions.plain()
    )
    guarded = build_lifted_set(frames, src, prior, progress=False, keypoints=kps)
    assert plain.info["lift_options"] == LiftOptions.plain().as_kwargs()
    assert guarded.info["lift_options"] == LiftOptions().as_kwargs()
    assert LiftOptions().max_gap == 0.5
    body = np.median(plain.lifted[:, [0, 1, 8], 2], axis=1)  # head, neck, torso
    # plain lifting reads the wall 6 m away; the guard keeps the hand near the person
    assert np.all(plain.lifted[:, 6, 2] > 5.5)
    assert np.all(np.abs(guarded.lifted[:, 6, 2] - body) < 0.5)
    # the other joints are untouched
    np.testing.assert_array_equal(plain.lifted[:, :6], guarded.lifted[:, :6])
    with pytest.raises(ConfigError, match="max_gapp"):
        build_lifted_set(frames, src, prior, keypoints=kps, lift_options={"max_gapp": 1.0})


def test_synth_lifted_sets_cache_per_lift_options(tmp_path, prior) -> None:
    src = NoisyGroundTruth2D(seed=0)
    kw = dict(source=src, prior=prior, modes=("prior",), cache_dir=tmp_path, progress=False)
    a = synth_lifted_sets("itop", 2, 5, lift_options=LiftOptions.plain(), **kw)["prior"]
    b = synth_lifted_sets("itop", 2, 5, **kw)["prior"]
    assert len(list(tmp_path.glob("itop-prior-2-*.npz"))) == 2
    assert a.info["key"]["lift_options"]["max_gap"] is None
    assert b.info["key"]["lift_options"] == LiftOptions().as_kwargs()
    # a recorded dict is read as the keyword arguments given to lift(): {} is plain
    c = synth_lifted_sets("itop", 2, 5, lift_options={}, **kw)["prior"]
    np.testing.assert_array_equal(c.lifted, a.lifted)
    again = synth_lifted_sets("itop", 2, 5, **kw)["prior"]  # a load, not a rebuild
    np.testing.assert_array_equal(again.lifted, b.lifted)


def test_find_detector_prefers_the_shipped_file_to_other_mpm_checkpoints(tmp_path) -> None:
    from rposelib.pose2d.detector import DEFAULT_CHECKPOINT
    from rposelib.pose3d.pairs import find_detector

    assert find_detector(tmp_path) is None
    (tmp_path / "pose2d").mkdir()
    (tmp_path / "pose2d" / "mpm_a_finetune.pt").write_bytes(b"x")
    assert find_detector(tmp_path) == tmp_path / "pose2d" / "mpm_a_finetune.pt"
    (tmp_path / DEFAULT_CHECKPOINT).write_bytes(b"x")  # sorts after the fine-tune by name
    assert find_detector(tmp_path) == tmp_path / DEFAULT_CHECKPOINT
