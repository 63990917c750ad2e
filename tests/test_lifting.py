"""Lifting 2D landmarks to 3D, missing-depth recovery, acceptance rule, dummy fill."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rposelib import skeleton as sk
from rposelib.benchmarks.baselines import lift_reference
from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2, Camera
from rposelib.errors import ConfigError, RposeError, ShapeError, ValueRangeError
from rposelib.pose3d.lifting import lift
from rposelib.pose3d.people import (
    DUMMY_VALUE,
    RECOVERED_CONFIDENCE,
    accept_people,
    dummy_fill,
    lift_people,
)
from rposelib.pose3d.prior import LimbPrior

J = sk.NUM_JOINTS
CAM = ITOP_XTION


@pytest.fixture(autouse=True)
def _both_lifting_paths(lifting_path):
    """Every test here runs on both paths of lift (the conftest's ``lifting_path``)."""
    return lifting_path


def toy_poses(n: int, seed: int = 0, z: tuple[float, float] = (2.0, 4.0)) -> np.ndarray:
    """(n, J, 3) upright people in the camera frame (y down), ITOP-like sizes."""
    rng = np.random.default_rng(seed)
    base = np.zeros((J, 3))
    base[sk.HEAD] = (0, -0.75, 0)
    base[sk.NECK] = (0, -0.52, 0)
    base[sk.R_SHOULDER], base[sk.L_SHOULDER] = (-0.18, -0.50, 0), (0.18, -0.50, 0)
    base[sk.R_ELBOW], base[sk.L_ELBOW] = (-0.22, -0.20, 0.02), (0.22, -0.20, 0.02)
    base[sk.R_HAND], base[sk.L_HAND] = (-0.24, 0.08, -0.05), (0.24, 0.08, -0.05)
    base[sk.TORSO] = (0, -0.28, 0)
    base[sk.R_HIP], base[sk.L_HIP] = (-0.12, -0.05, 0), (0.12, -0.05, 0)
    base[sk.R_KNEE], base[sk.L_KNEE] = (-0.13, 0.42, -0.02), (0.13, 0.42, -0.02)
    base[sk.R_FOOT], base[sk.L_FOOT] = (-0.14, 0.88, 0), (0.14, 0.88, 0)
    scale = rng.uniform(0.85, 1.15, (n, 1, 1))
    p = base[None] * scale + rng.normal(0, 0.02, (n, J, 3))
    p[:, :, 2] += rng.uniform(*z, (n, 1))
    p[:, :, 0] += rng.uniform(-0.4, 0.4, (n, 1))
    return p.astype(np.float32)


def plane_depth(cam: Camera, z: float = 2.5) -> np.ndarray:
    return np.full(cam.shape, z, np.float32)


def keypoints_of(points: np.ndarray, cam: Camera, score: float = 1.0) -> np.ndarray:
    uv, _ = cam.project(points)
    s = np.full((*uv.shape[:-1], 1), score, np.float32)
    return np.concatenate([uv, s], axis=-1)


def paint(depth: np.ndarray, points: np.ndarray, cam: Camera) -> np.ndarray:
    """Write each point's z at its nearest pixel."""
    uv, z = cam.project(points.reshape(-1, 3))
    ui, vi = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
    ok = (ui >= 0) & (ui < cam.width) & (vi >= 0) & (vi < cam.height)
    depth[vi[ok], ui[ok]] = z[ok]
    return depth


@pytest.fixture(scope="module")
def prior() -> LimbPrior:
    return LimbPrior.fit(toy_poses(600, seed=1), source="toy")


# -- exact inversion -------------------------------------------------------------------------
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    cam=st.sampled_from([ITOP_XTION, PANOPTIC_KINECT2]),
    P=st.integers(1, 3),
)
def test_lift_inverts_projection_exactly(seed: int, cam: Camera, P: int) -> None:
    rng = np.random.default_rng(seed)
    # joints anywhere inside the image at 0.5-8 m, on distinct pixels
    n = P * J
    flat = rng.choice(cam.width * cam.height, size=n, replace=False)
    u = flat % cam.width + rng.uniform(-0.49, 0.49, n)
    v = flat // cam.width + rng.uniform(-0.49, 0.49, n)
    z = rng.uniform(0.5, 8.0, n)
    pts = cam.lift(np.stack([u, v], -1), z).reshape(P, J, 3)
    depth = paint(np.zeros(cam.shape, np.float32), pts, cam)
    kp = keypoints_of(pts, cam)
    res = lift(kp, depth, cam)
    assert res.points.dtype == np.float32 and res.points.shape == (P, J, 3)
    np.testing.assert_allclose(res.points, pts, rtol=2e-6, atol=2e-6)
    assert res.detected.all() and not res.depth_recovered.any() and not res.depth_failed.any()
    assert (res.depth_source == 1).all()


def test_lift_formula_matches_camera_lift() -> None:
    kp = np.zeros((1, J, 3), np.float32)
    kp[0, :, 0] = np.linspace(10, 300, J)
    kp[0, :, 1] = np.linspace(5, 230, J)
    kp[0, :, 2] = 0.8
    depth = np.random.default_rng(0).uniform(1, 5, CAM.shape).astype(np.float32)
    res = lift(kp, depth, CAM)
    z = depth[np.rint(kp[0, :, 1]).astype(int), np.rint(kp[0, :, 0]).astype(int)]
    np.testing.assert_allclose(res.points[0], CAM.lift(kp[0, :, :2], z), rtol=1e-6)
    np.testing.assert_allclose(res.depth[0], z)


# -- missing depth -----------------------------------------------------------------------------
def _one_person_on_plane(z: float = 2.5) -> tuple[np.ndarray, np.ndarray]:
    pts = toy_poses(1, seed=3, z=(z, z))
    pts[..., 2] = z
    return keypoints_of(pts, CAM), plane_depth(CAM, z)


def test_small_hole_filled_by_window_mean() -> None:
    kp, depth = _one_person_on_plane(2.5)
    u, v = np.rint(kp[0, sk.L_HAND, :2]).astype(int)
    depth[v - 1 : v + 2, u - 1 : u + 2] = 0.0  # 3x3 hole, window 5 sees its border
    depth[v + 2, u - 2 : u + 3] = 3.5  # one row of the window reads farther
    res = lift(kp, depth, CAM, window=5)
    assert res.depth_recovered[0, sk.L_HAND] and res.depth_source[0, sk.L_HAND] == 2
    assert res.depth_recovered.sum() == 1
    expected = (2.5 * 11 + 3.5 * 5) / 16  # 16 valid border pixels of the 5x5 window
    assert res.depth[0, sk.L_HAND] == pytest.approx(expected, rel=1e-6)
    np.testing.assert_allclose(
        res.points[0, sk.L_HAND, :2] / res.depth[0, sk.L_HAND],
        CAM.lift(kp[0, sk.L_HAND, :2], np.float32(1.0))[:2],
        rtol=1e-5,
    )


def test_big_hole_widens_then_person_median() -> None:
    kp, depth = _one_person_on_plane(3.0)
    u, v = np.rint(kp[0, sk.R_FOOT, :2]).astype(int)
    depth[max(v - 6, 0) : v + 7, max(u - 6, 0) : u + 7] = 0.0  # 13x13 hole
    res = lift(kp, depth, CAM, window=5, max_window=21)
    assert res.depth_source[0, sk.R_FOOT] == 3  # widened window
    assert res.depth[0, sk.R_FOOT] == pytest.approx(3.0)
    # a hole larger than max_window falls back to the person's median depth
    depth2 = plane_depth(CAM, 0.0)
    depth2[np.rint(kp[0, :, 1]).astype(int), np.rint(kp[0, :, 0]).astype(int)] = np.linspace(
        2.0, 3.4, J
    )
    u, v = np.rint(kp[0, sk.HEAD, :2]).astype(int)
    depth2[v, u] = 0.0
    res2 = lift(kp, depth2, CAM, window=3, max_window=3)
    others = np.delete(np.linspace(2.0, 3.4, J), sk.HEAD)
    # the 3x3 window may catch a neighbouring joint's pixel; if not, the median
    if res2.depth_source[0, sk.HEAD] == 4:
        assert res2.depth[0, sk.HEAD] == pytest.approx(np.median(others), rel=1e-6)
    assert res2.depth_recovered[0, sk.HEAD] and not res2.depth_failed.any()


def test_outside_image_uses_person_median() -> None:
    kp, depth = _one_person_on_plane(2.0)
    kp[0, sk.L_FOOT, :2] = (-200.0, 900.0)
    res = lift(kp, depth, CAM, max_window=9)
    assert res.depth_source[0, sk.L_FOOT] == 4 and res.depth_recovered[0, sk.L_FOOT]
    assert res.depth[0, sk.L_FOOT] == pytest.approx(2.0)


def test_no_depth_at_all_fails_cleanly() -> None:
    kp, _ = _one_person_on_plane(2.0)
    res = lift(kp, np.zeros(CAM.shape, np.float32), CAM)
    assert res.depth_failed.all() and not res.depth_recovered.any()
    assert np.isfinite(res.points).all() and (res.points == 0).all()
    assert not res.available.any()


def test_window_metres_scales_with_distance() -> None:
    for z, expect_found in ((1.0, True), (6.0, False)):
        kp, depth = _one_person_on_plane(z)
        u, v = np.rint(kp[0, sk.TORSO, :2]).astype(int)
        depth[v - 4 : v + 5, u - 4 : u + 5] = 0.0  # 9x9 hole
        # 0.1 m at 1 m is ~29 px (finds the border); at 6 m it is ~5 px (does not)
        res = lift(kp, depth, CAM, window_metres=0.1, max_window=31)
        assert (res.depth_source[0, sk.TORSO] == 2) == expect_found


def test_max_gap_rejects_background_readings() -> None:
    kp, depth = _one_person_on_plane(2.0)
    u, v = np.rint(kp[0, sk.R_HAND, :2]).astype(int)
    depth[v, u] = 6.0  # the hand's pixel hits the wall behind
    plain = lift(kp, depth, CAM)
    assert plain.depth[0, sk.R_HAND] == pytest.approx(6.0)
    gated = lift(kp, depth, CAM, max_gap=0.8)
    assert gated.depth_recovered[0, sk.R_HAND]
    assert gated.depth[0, sk.R_HAND] == pytest.approx(2.0)


def test_vectorised_matches_reference_on_holes() -> None:
    rng = np.random.default_rng(7)
    pts = toy_poses(12, seed=7)
    depth = paint(plane_depth(CAM, 4.5), pts, CAM)
    depth[rng.random(CAM.shape) < 0.4] = 0.0  # 40 % random holes
    depth[100:140, 100:200] = 0.0  # and a big one
    kp = keypoints_of(pts, CAM)
    kp[rng.random((12, J)) < 0.2, 2] = 0.0
    kp[3, :, 0] += 400  # one person off the image
    a = lift(kp, depth, CAM, window=3, max_window=15)
    b = lift_reference(kp, depth, CAM, window=3, max_window=15)
    np.testing.assert_allclose(a.points, b.points, rtol=1e-5, atol=1e-6)
    for f in ("detected", "depth_recovered", "depth_failed", "depth_source"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert a.depth_recovered.any() and a.depth_failed.any()


def test_batched_frames_match_per_frame_calls() -> None:
    pts = toy_poses(6, seed=11)
    frames = np.stack([paint(plane_depth(CAM, 3.0 + i), pts, CAM) for i in range(3)])
    frames[:, ::3, ::2] = 0.0
    kp = keypoints_of(pts, CAM)
    fi = np.array([0, 2, 1, 1, 0, 2])
    batched = lift(kp, frames, CAM, frame_index=fi)
    for p in range(6):
        single = lift(kp[p : p + 1], frames[fi[p]], CAM)
        np.testing.assert_array_equal(batched.points[p], single.points[0])
    with pytest.raises(ShapeError, match="frame_index"):
        lift(kp, frames, CAM)
    with pytest.raises(ValueRangeError, match="frame_index"):
        lift(kp, frames, CAM, frame_index=fi + 3)


# -- bad input ---------------------------------------------------------------------------------
def test_bad_inputs_raise_clear_errors() -> None:
    kp, depth = _one_person_on_plane()
    with pytest.raises(ShapeError, match=r"\(P, J, 3\)"):
        lift(kp[0], depth, CAM)
    with pytest.raises(ShapeError, match="camera"):
        lift(kp, depth[:100], CAM)
    with pytest.raises(ShapeError, match="dtype"):
        lift(kp, depth.astype(np.uint16), CAM)
    u, v = np.rint(kp[0, sk.NECK, :2]).astype(int)
    for value in (np.nan, np.inf, -1.0):
        bad = depth.copy()
        bad[v, u] = value  # under a landmark
        with pytest.raises(ValueRangeError, match="sanitize_depth"):
            lift(kp, bad, CAM)
    k2 = kp.copy()
    k2[0, 3, 2] = np.nan
    with pytest.raises(ValueRangeError, match="scores"):
        lift(k2, depth, CAM)
    k3 = kp.copy()
    k3[0, 3, 0] = np.nan
    with pytest.raises(ValueRangeError, match="person 0 joint 3"):
        lift(k3, depth, CAM)
    with pytest.raises(ValueRangeError, match="window"):
        lift(kp, depth, CAM, window=0)
    with pytest.raises(ValueRangeError, match="max_window"):
        lift(kp, depth, CAM, window=7, max_window=5)


def test_nan_pixels_of_missed_landmarks_are_ignored() -> None:
    kp, depth = _one_person_on_plane()
    kp[0, [4, 6], :2] = np.nan
    kp[0, [4, 6], 2] = 0.0
    res = lift(kp, depth, CAM)
    assert np.isfinite(res.points).all()
    assert not res.detected[0, [4, 6]].any()
    assert (res.points[0, [4, 6]] == DUMMY_VALUE).all()


def test_empty_input() -> None:
    res = lift(np.zeros((0, J, 3), np.float32), plane_depth(CAM), CAM)
    assert res.points.shape == (0, J, 3) and res.detected.shape == (0, J)


# -- acceptance rule ---------------------------------------------------------------------------
def _det(missing: tuple[int, ...]) -> np.ndarray:
    d = np.ones(J, bool)
    d[list(missing)] = False
    return d


@pytest.mark.parametrize(
    "missing, keep, words",
    [
        ((), True, None),
        ((sk.HEAD, sk.L_HAND, sk.R_FOOT), True, None),
        ((sk.R_SHOULDER, sk.L_SHOULDER), True, None),  # both hips remain
        ((sk.R_SHOULDER, sk.L_SHOULDER, sk.R_HIP), False, "only 1"),
        ((sk.R_SHOULDER, sk.L_SHOULDER, sk.R_HIP, sk.L_HIP), False, "only 0"),
        ((sk.NECK,), False, "missing Neck"),
        ((sk.TORSO,), False, "missing Torso"),
        ((sk.NECK, sk.TORSO), False, "missing Neck and Torso"),
        (tuple(range(J)), False, "no landmark"),
    ],
)
def test_acceptance_rule(missing, keep, words) -> None:
    k, reasons = accept_people(_det(missing)[None])
    assert bool(k[0]) is keep
    if keep:
        assert reasons[0] is None
    else:
        assert words in reasons[0]


def test_acceptance_rule_vectorised_and_checked() -> None:
    rng = np.random.default_rng(0)
    det = rng.random((500, J)) < 0.7
    keep, reasons = accept_people(det)
    trunk = det[:, list(sk.TRUNK_JOINTS)].sum(1)
    np.testing.assert_array_equal(keep, det[:, sk.NECK] & det[:, sk.TORSO] & (trunk >= 2))
    assert [r is None for r in reasons] == keep.tolist()
    with pytest.raises(ShapeError):
        accept_people(det.astype(int))


# -- dummy fill and lift_people ----------------------------------------------------------------
def test_dummy_fill() -> None:
    pts = toy_poses(3)
    det = np.ones((3, J), bool)
    det[1, sk.L_HAND] = False
    pts[1, sk.L_HAND] = np.nan
    out, filled = dummy_fill(pts, det)
    assert (out[1, sk.L_HAND] == 0).all() and filled.sum() == 1
    np.testing.assert_array_equal(out[det], pts[det])
    with pytest.raises(ValueRangeError):
        dummy_fill(pts, np.ones((3, J), bool))


def test_lift_people_prior_and_dummy(prior) -> None:
    pts = toy_poses(5, seed=5)
    depth = paint(plane_depth(CAM, 6.0), pts, CAM)
    kp = keypoints_of(pts, CAM, score=0.9)
    kp[0, [sk.L_HAND, sk.R_KNEE], 2] = 0.0  # two missed joints
    kp[1, [sk.NECK], 2] = 0.0  # rejected
    kp[2, :, 2] = 0.0  # nobody
    u, v = np.rint(kp[3, sk.HEAD, :2]).astype(int)
    depth[v - 20 : v + 21, u - 20 : u + 21] = 0.0  # head in a big hole: median depth
    lp = lift_people(kp, depth, CAM, prior)
    assert lp.num_people == 3 and lp.indices.tolist() == [0, 3, 4]
    assert lp.reasons[0] is None and "Neck" in lp.reasons[1] and "no landmark" in lp.reasons[2]
    assert [i for i, _ in lp.rejected] == [1, 2]
    assert lp.recovered[0, [sk.L_HAND, sk.R_KNEE]].all() and lp.recovered.sum() == 2
    assert lp.depth_recovered[1, sk.HEAD]
    np.testing.assert_allclose(lp.confidence[0, sk.L_HAND], RECOVERED_CONFIDENCE)
    np.testing.assert_allclose(lp.confidence[0, sk.NECK], 0.9)
    err = np.linalg.norm(lp.points[0] - pts[0], axis=-1)
    assert err[sk.L_HAND] < 0.12 and err[sk.R_KNEE] < 0.12
    assert np.isfinite(lp.points).all() and lp.features(True).shape == (3, J, 4)
    dm = lift_people(kp, depth, CAM, None, mode="dummy")
    np.testing.assert_array_equal(dm.points[0, sk.L_HAND], 0.0)
    assert dm.confidence[0, sk.L_HAND] == 0.0 and dm.recovered.sum() == 2
    with pytest.raises(ConfigError):
        lift_people(kp, depth, CAM, None, mode="prior")
    with pytest.raises(ConfigError):
        lift_people(kp, depth, CAM, prior, mode="nearest")


def test_lift_people_person_without_depth_is_rejected(prior) -> None:
    pts = toy_poses(2, seed=2)
    depth = plane_depth(CAM, 3.0)
    kp = keypoints_of(pts, CAM)
    kp[1, :, 0] += 1000  # entirely off the image: no depth anywhere
    lp = lift_people(kp, depth, CAM, prior)
    assert lp.indices.tolist() == [0]
    assert "no valid depth" in lp.reasons[1]
    assert issubclass(ValueRangeError, RposeError)


# -- analysis helpers --------------------------------------------------------------------------
def _frames(n: int, seed: int = 0):
    from rposelib.frames import Frame, Person

    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        pts = toy_poses(1 + i % 2, seed=seed + i, z=(3.0, 4.0))
        pts[1:, :, 0] += 0.5  # keep the second person apart
        depth = paint(plane_depth(CAM, 6.0), pts, CAM)
        people = []
        for p in pts:
            uv, _ = CAM.project(p)
            vis = rng.random(J) > 0.2
            people.append(Person(joints3d=p, joints2d=uv, visible=vis))
        out.append(Frame(depth=depth, camera=CAM, people=people))
    return out


def test_lift_ground_truth_aligns_people_with_their_truth() -> None:
    from rposelib.pose3d.lifting import ground_truth_keypoints, lift_ground_truth

    frames = _frames(4)
    kps = ground_truth_keypoints(frames)
    assert [k.shape[0] for k in kps] == [1, 2, 1, 2]
    g = lift_ground_truth(frames)
    assert len(g) == 6 and g.frame.tolist() == [0, 1, 1, 2, 3, 3]
    # the depth was painted at the joints: the lifted pose is the true pose
    assert g.available.all()
    np.testing.assert_allclose(g.lifted, g.gt, atol=2e-4)
    np.testing.assert_array_equal(g.visible, np.concatenate([f.visible() for f in frames]))
    assert np.nanmax(np.abs(g.error)) < 2e-4
    kps[1][0, sk.L_HAND, 2] = 0.0
    g2 = lift_ground_truth(frames, kps)
    assert not g2.available[1, sk.L_HAND] and np.isnan(g2.error[1, sk.L_HAND]).all()
    with pytest.raises(ShapeError, match="frame 2"):
        lift_ground_truth(frames, [kps[0], kps[1], kps[3], kps[2]])


def test_bad_depth_in_a_search_window_raises() -> None:
    """Only the pixels lifting reads are checked, but every one of them is."""
    kp, depth = _one_person_on_plane()
    u, v = np.rint(kp[0, sk.L_HAND, :2]).astype(int)
    depth[v, u] = 0.0  # a hole: the 5x5 window around it is read
    depth[v + 2, u - 2] = np.nan
    with pytest.raises(ValueRangeError, match="sanitize_depth"):
        lift(kp, depth, CAM)
    depth[v + 2, u - 2] = 2.5
    far = depth.copy()
    far[0, 0] = np.nan  # a pixel no landmark reads: not scanned (the frame's loader cleans)
    np.testing.assert_array_equal(lift(kp, far, CAM).points, lift(kp, depth, CAM).points)


def test_window_at_the_image_border_matches_reference() -> None:
    """Windows that cross the image border take the masked path; same result."""
    kp, depth = _one_person_on_plane(3.0)
    kp[0, sk.HEAD, :2] = (1.2, 0.6)  # top-left corner
    kp[0, sk.R_HAND, :2] = (CAM.width - 1.4, 100.0)  # right edge
    for j in (sk.HEAD, sk.R_HAND):
        u, v = np.rint(kp[0, j, :2]).astype(int)
        depth[max(v - 3, 0) : v + 4, max(u - 3, 0) : u + 4] = 0.0
        depth[max(v - 5, 0), max(u - 5, 0) : u + 6] = 3.3  # found by the widened window
    a = lift(kp, depth, CAM)
    b = lift_reference(kp, depth, CAM)
    assert (a.depth_source[0, [sk.HEAD, sk.R_HAND]] >= 2).all() and (a.depth_source == 3).any()
    np.testing.assert_allclose(a.points, b.points, rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(a.depth_source, b.depth_source)


@pytest.mark.parametrize("max_gap", [None, 0.4, 0.8])
def test_vectorised_matches_reference_with_max_gap(max_gap) -> None:
    rng = np.random.default_rng(5)
    pts = toy_poses(10, seed=5)
    depth = paint(plane_depth(CAM, 5.0), pts, CAM)
    depth[rng.random(CAM.shape) < 0.35] = 0.0
    depth[80:120, 140:200] = 0.0
    kp = keypoints_of(pts, CAM)
    kp[..., :2] += rng.normal(0, 2.0, kp[..., :2].shape)  # some landmarks hit the wall
    kp[rng.random((10, J)) < 0.15, 2] = 0.0
    a = lift(kp, depth, CAM, max_gap=max_gap)
    b = lift_reference(kp, depth, CAM, max_gap=max_gap)
    np.testing.assert_allclose(a.points, b.points, rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(a.depth_source, b.depth_source)
    np.testing.assert_array_equal(a.depth_failed, b.depth_failed)
    assert (a.depth_source == 2).any() and (a.depth_source == 1).any()


def test_widening_path_matches_reference() -> None:
    rng = np.random.default_rng(8)
    pts = toy_poses(8, seed=8)
    depth = paint(plane_depth(CAM, 4.5), pts, CAM)
    depth[rng.random(CAM.shape) < 0.5] = 0.0
    depth[90:150, 120:200] = 0.0
    kp = keypoints_of(pts, CAM)
    a = lift(kp, depth, CAM, window=3, max_window=15)
    b = lift_reference(kp, depth, CAM, window=3, max_window=15)
    np.testing.assert_allclose(a.points, b.points, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(a.depth_source, b.depth_source)
