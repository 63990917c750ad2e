"""Tests of rposelib.pose3d.analysis: the lifting-error measurements of notebook 02."""

from __future__ import annotations

import numpy as np
import pytest

from rposelib.camera import ITOP_XTION
from rposelib.errors import ShapeError, ValueRangeError
from rposelib.frames import Frame, Person
from rposelib.pose3d import analysis as A
from rposelib.pose3d.lifting import GroundTruthLift, LiftResult, lift_ground_truth
from rposelib.pose3d.pairs import LiftedSet
from rposelib.skeleton import NUM_JOINTS, TORSO
from rposelib.testing.layouts import simple_frames

J = NUM_JOINTS


@pytest.fixture(scope="module")
def frames() -> list[Frame]:
    return simple_frames(6, ITOP_XTION, people=1, seed=3)


def _gt_lift(gt: np.ndarray, lifted: np.ndarray, available=None, visible=None, source=None):
    n = gt.shape[0]
    ones = np.ones((n, J), bool)
    return GroundTruthLift(
        lifted=lifted.astype(np.float32),
        gt=gt.astype(np.float32),
        keypoints=np.zeros((n, J, 3), np.float32),
        detected=ones.copy(),
        available=ones.copy() if available is None else available,
        visible=ones.copy() if visible is None else visible,
        valid=ones.copy(),
        depth_source=np.ones((n, J), np.int8) if source is None else source,
        frame=np.arange(n),
    )


def _people(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (rng.normal(0, 0.3, (n, J, 3)) + [0.2, -0.1, 3.0]).astype(np.float64)


def test_error_along_the_ray_is_all_of_it_when_the_point_slides_on_the_ray():
    gt = _people(4)
    lifted = gt * 0.97  # on the same ray, 3 % nearer to the camera
    res = _gt_lift(gt, lifted)
    split = A.split_along_ray(res)
    np.testing.assert_allclose(split.along, -0.03 * np.linalg.norm(gt, axis=-1), atol=1e-5)
    np.testing.assert_allclose(split.across, 0.0, atol=1e-5)
    assert split.share_along == pytest.approx(1.0)
    assert split.mean_abs_along == pytest.approx(np.abs(split.along).mean())
    # the surface lies in front of the joint: a positive depth offset
    assert np.all(A.depth_offset(res) > 0)


def test_a_lateral_shift_is_across_the_ray():
    gt = np.zeros((1, J, 3))
    gt[..., 2] = 3.0  # every joint on the optical axis
    lifted = gt.copy()
    lifted[..., 0] += 0.02  # 2 cm to the right, perpendicular to the ray
    lifted[..., 2] -= 0.05  # 5 cm nearer, along it
    split = A.split_along_ray(_gt_lift(gt, lifted))
    np.testing.assert_allclose(split.along, -0.05, atol=1e-6)
    np.testing.assert_allclose(split.across, 0.02, atol=1e-6)
    assert split.share_along == pytest.approx(25 / 29)


def test_split_leaves_out_joints_that_were_not_lifted_and_checks_the_mask():
    gt = _people(3, seed=1)
    lifted = gt * 0.9
    avail = np.ones((3, J), bool)
    avail[0, :5] = False
    res = _gt_lift(gt, lifted, available=avail)
    split = A.split_along_ray(res, mask=np.ones((3, J), bool))
    assert split.mask.sum() == 3 * J - 5
    assert np.isfinite(split.mean_abs_along)
    empty = A.split_along_ray(res, mask=np.zeros((3, J), bool))
    assert np.isnan(empty.mean_abs_along) and np.isnan(empty.share_along)
    with pytest.raises(ShapeError):
        A.split_along_ray(res, mask=np.ones((2, J), bool))


def test_direct_visible_selects_visible_directly_read_joints():
    gt = _people(2)
    vis = np.ones((2, J), bool)
    vis[0, 0] = False
    src = np.ones((2, J), np.int8)
    src[1, 3] = 2  # window mean
    m = A.direct_visible(_gt_lift(gt, gt, visible=vis, source=src))
    assert m.sum() == 2 * J - 2 and not m[0, 0] and not m[1, 3]


def test_mean_by_joint_masks_nans_and_empty_joints():
    v = np.arange(3 * J, dtype=np.float64).reshape(3, J)
    v[0, 1] = np.nan
    mask = np.ones((3, J), bool)
    mask[:, 2] = False
    out = A.mean_by_joint(v, mask)
    assert out.shape == (J,)
    assert out[0] == pytest.approx(v[:, 0].mean())
    assert out[1] == pytest.approx(v[1:, 1].mean())  # the NaN is left out
    assert np.isnan(out[2])  # nothing selected
    np.testing.assert_allclose(A.mean_by_joint(v)[3:], v[:, 3:].mean(0))
    with pytest.raises(ShapeError):
        A.mean_by_joint(np.zeros((3, 4)))
    with pytest.raises(ShapeError):
        A.mean_by_joint(v, np.ones((2, J), bool))


def test_pixel_noise_source_keeps_every_joint_with_score_one(frames):
    exact = A.pixel_noise_source(0.0)(frames)
    for fr, kp in zip(frames, exact, strict=True):
        inside = fr.camera.contains(fr.joints2d(), margin=0.5)
        np.testing.assert_allclose(kp[..., :2][inside], fr.joints2d()[inside], atol=1e-4)
        np.testing.assert_array_equal(kp[..., 2], np.where(inside, 1.0, 0.0))
    noisy = A.pixel_noise_source(2.0, seed=4)(frames)
    kp = np.concatenate(noisy)
    d = (kp[..., :2] - np.concatenate([f.joints2d() for f in frames]))[kp[..., 2] > 0]
    assert 1.5 < d.std() < 2.5
    with pytest.raises(ValueRangeError):
        A.pixel_noise_source(-1.0)


def test_lift_errors_are_nan_where_nothing_was_lifted(frames):
    g = lift_ground_truth(frames)
    e = A.lift_errors(g)
    assert e.shape == (len(g), J)
    assert np.all(np.isnan(e[~g.available])) and np.all(np.isfinite(e[g.available]))


def test_noise_sweep_rows_and_growth(frames):
    rows = A.noise_sweep(frames, (0.0, 6.0), (None, 0.5), progress=False)
    assert [(r.pixel_sigma, r.max_gap) for r in rows] == [
        (0.0, None),
        (0.0, 0.5),
        (6.0, None),
        (6.0, 0.5),
    ]
    for r in rows:
        assert r.per_joint_cm.shape == (J,)
        assert 0 < r.median_cm <= r.p95_cm
    # exact 2D lands on the splatted surface, a few cm in front of the bone
    assert 1.0 < rows[0].median_cm < 15.0
    # large noise reads the wall behind the stick people: much worse without the guard
    assert rows[2].mean_cm > rows[0].mean_cm
    assert rows[3].mean_cm < rows[2].mean_cm


def test_punch_holes_covers_the_fraction_and_is_deterministic(frames):
    same, zero0 = A.punch_holes(frames, 0.0)
    for a, b in zip(same, frames, strict=True):
        np.testing.assert_array_equal(a.depth, b.depth)
    base = np.array([(f.depth == 0).mean() for f in frames])
    np.testing.assert_allclose(zero0, base)
    holed, zero = A.punch_holes(frames, 0.3, seed=5)
    new = zero - base
    assert np.all(np.abs(new - 0.3 * (1 - base)) < 0.05), new
    again, _ = A.punch_holes(frames, 0.3, seed=5)
    np.testing.assert_array_equal(holed[2].depth, again[2].depth)
    other, _ = A.punch_holes(frames, 0.3, seed=6)
    assert not np.array_equal(holed[2].depth, other[2].depth)
    assert holed[0].people is frames[0].people and np.all(frames[0].depth > 0)
    for bad in (-0.1, 1.0):
        with pytest.raises(ValueRangeError):
            A.punch_holes(frames, bad)
    with pytest.raises(ValueRangeError):
        A.punch_holes(frames, 0.1, blob=0)


def test_hole_sweep_recovers_more_depth_with_more_holes(frames):
    rows = A.hole_sweep(frames, (0.0, 0.2, 0.5), progress=False)
    assert [r.fraction for r in rows] == [0.0, 0.2, 0.5]
    shares = [r.recovered_share for r in rows]
    assert shares[0] < shares[1] < shares[2]
    zeros = [r.zero_pixels for r in rows]
    assert zeros[0] < zeros[1] < zeros[2]
    assert all(np.isfinite(r.mean_cm) for r in rows)


def test_errors_by_depth_source_counts_every_lifted_joint(frames):
    holed, _ = A.punch_holes(frames, 0.3, seed=1)
    g = lift_ground_truth(holed)
    table = A.errors_by_depth_source(g)
    assert set(table) <= set(LiftResult.DEPTH_SOURCES[1:]) and "direct" in table
    assert sum(n for n, _ in table.values()) == int(g.available.sum())
    names = list(LiftResult.DEPTH_SOURCES)
    assert list(table) == sorted(table, key=names.index)
    e = A.lift_errors(g)
    direct = g.available & (g.depth_source == 1)
    assert table["direct"][1] == pytest.approx(np.nanmean(e[direct]) * 100)


class _Projections:
    """A deterministic per-frame keypoint source that counts its calls."""

    name = "projections"

    def __init__(self) -> None:
        self.calls = 0

    def config(self) -> dict:
        return {}

    def __call__(self, frames):
        self.calls += 1
        return [
            np.concatenate([f.joints2d(), np.ones((f.num_people, J, 1), np.float32)], -1)
            for f in frames
        ]


def test_keypoints_with_progress_is_the_same_as_one_call(frames):
    src = _Projections()
    whole = src(frames)
    for chunk in (1, 4, 100):
        src.calls = 0
        got = A.keypoints_with_progress(src, frames, chunk=chunk, progress=False)
        assert src.calls == -(-len(frames) // chunk)
        for a, b in zip(got, whole, strict=True):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueRangeError):
        A.keypoints_with_progress(src, frames, chunk=0)

    class Short(_Projections):
        def __call__(self, frames):
            return super().__call__(frames)[:-1]

    with pytest.raises(ShapeError):
        A.keypoints_with_progress(Short(), frames, chunk=3, progress=False)


def test_matched_lift_errors_takes_matched_people_and_lifted_joints():
    gt = _people(3, seed=2).astype(np.float32)
    lifted = np.stack([gt[2] + [0.0, 0.0, 0.1], gt[0], gt[1] + 5.0]).astype(np.float32)
    rec = np.zeros((3, J), bool)
    rec[0, 4] = True
    valid = np.ones((3, J), bool)
    valid[2, 5] = False
    ls = LiftedSet(
        lifted=lifted,
        conf=np.ones((3, J), np.float32),
        detected=~rec,
        recovered=rec,
        frame=np.zeros(3, np.int64),
        match=np.array([2, 0, -1]),
        gt=gt,
        gt_valid=valid,
        gt_frame=np.zeros(3, np.int64),
        n_frames=1,
        info={},
    )
    err, lifted_mask = A.matched_lift_errors(ls)
    assert err.shape == (2, J) and lifted_mask.shape == (2, J)
    np.testing.assert_allclose(err[0], 0.1, atol=1e-6)
    np.testing.assert_allclose(err[1], 0.0, atol=1e-6)
    assert not lifted_mask[0, 4] and not lifted_mask[0, 5] and lifted_mask[1].all()


def test_surface_slice_is_the_persons_pixels_near_the_joint_row(frames):
    fr = frames[0]
    pts = A.surface_slice(fr, 0, TORSO, half_rows=1)
    assert pts.ndim == 2 and pts.shape[1] == 3 and len(pts) > 0
    uv, _ = fr.camera.project(pts)
    row = round(float(fr.people[0].joints2d[TORSO, 1]))
    assert np.all(np.abs(np.round(uv[:, 1]) - row) <= 1)
    # the surface is in front of the torso joint
    assert np.median(pts[:, 2]) < fr.people[0].joints3d[TORSO, 2]
    p = fr.people[0]
    bare = Frame(fr.depth, fr.camera, [Person(p.joints3d, p.joints2d, p.visible)])
    with pytest.raises(ValueRangeError):
        A.surface_slice(bare, 0, TORSO)
    with pytest.raises(ValueRangeError):
        A.person_points(fr, 3)


def test_person_points_are_the_masked_pixels(frames):
    fr = frames[1]
    pts, pix = A.person_points(fr, 0)
    mask = fr.people[0].mask & (fr.depth > 0)
    assert len(pts) == int(mask.sum()) and pix.shape == (len(pts), 2)
    assert np.all(fr.people[0].mask[pix[:, 0], pix[:, 1]])
    np.testing.assert_allclose(pts[:, 2], fr.depth[pix[:, 0], pix[:, 1]])
