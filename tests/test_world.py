"""Tests of the realistic synthetic world: rooms, oriented boxes, labels, the v2 presets."""

from __future__ import annotations

import numpy as np
import pytest

from rposelib import skeleton as sk
from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2
from rposelib.errors import ConfigError
from rposelib.synth import generate, get_preset, make_frame
from rposelib.synth.body import sample_bodies
from rposelib.synth.generate import make_frame_and_render
from rposelib.synth.labels import (
    JOINT_DEFINITIONS,
    PANOPTIC_LABEL_LIMB_LENGTHS,
    get_joint_definition,
)
from rposelib.synth.poses import ACTIONS, forward_kinematics, sample_pose_params
from rposelib.synth.render import render_background, render_surroundings
from rposelib.synth.rooms import FURNITURE, furniture_boxes, sample_room
from rposelib.synth.scene import PRESETS, camera_pose, sample_scene

# -- oriented boxes and reflectance ---------------------------------------------------------------


def _room_pose():
    R, C = camera_pose(1.2, 5.0)
    floor = np.concatenate([R @ np.array([0.0, 1.0, 0.0]), [0.0 - np.array([0, 1, 0]) @ C]])
    wall = np.concatenate([R @ np.array([0.0, 0.0, 1.0]), [-5.0 - np.array([0, 0, 1]) @ C]])
    return R, C, np.stack([floor, wall])


def test_surroundings_match_the_axis_aligned_caster_at_yaw_zero() -> None:
    R, C, planes = _room_pose()
    lo_hi = np.array([[[-0.8, 0.0, -3.4], [0.2, 1.1, -2.6]], [[0.5, 0.0, -4.0], [1.5, 1.8, -3.5]]])
    old = render_background(ITOP_XTION, planes, np.zeros((0, 4)), lo_hi, R, C)
    centre = lo_hi.mean(axis=1)
    local = lo_hi - centre[:, None, :]
    new, refl = render_surroundings(
        ITOP_XTION,
        planes,
        np.array([0.3, 0.7]),
        np.zeros((0, 4)),
        np.zeros(0),
        local,
        centre,
        np.zeros(2),
        np.array([0.1, 0.9]),
        R,
        C,
    )
    finite = np.isfinite(old)
    np.testing.assert_array_equal(finite, np.isfinite(new))
    np.testing.assert_allclose(new[finite], old[finite], atol=2e-5)
    # reflectance follows the surface hit: the boxes' albedos appear, floor and wall too
    assert {0.1, 0.3, 0.7, 0.9} <= {round(float(v), 3) for v in np.unique(refl)}
    assert np.all(refl[~finite] == 0)


def test_a_turned_box_shows_its_corner_nearest() -> None:
    R, C = camera_pose(1.0, 0.0)
    box = np.array([[[-0.5, 0.0, -0.5], [0.5, 2.0, 0.5]]])
    centre = np.array([[0.0, 0.0, -3.0]])
    args = (np.zeros((0, 4)), np.zeros(0), np.zeros((0, 4)), np.zeros(0), box, centre)
    flat, _ = render_surroundings(ITOP_XTION, *args, np.array([0.0]), np.ones(1), R, C)
    turned, _ = render_surroundings(ITOP_XTION, *args, np.array([45.0]), np.ones(1), R, C)
    row = 120
    assert np.nanmin(flat[row]) == pytest.approx(2.5, abs=1e-3)  # the face at z = 2.5
    assert np.nanmin(turned[row]) == pytest.approx(3.0 - 0.5 * np.sqrt(2), abs=5e-3)  # the edge
    # the turned box is wider in the image
    assert np.isfinite(turned[row]).sum() > np.isfinite(flat[row]).sum()


@pytest.mark.parametrize("kind", FURNITURE)
def test_furniture_pieces_stand_on_the_floor(kind: str) -> None:
    rng = np.random.default_rng(0)
    for _ in range(5):
        parts, foot, refl = furniture_boxes(kind, rng)
        lo = np.array([p[0] for p in parts])
        hi = np.array([p[1] for p in parts])
        assert np.all(hi > lo)
        assert lo[:, 1].min() == pytest.approx(0.0, abs=1e-9)
        assert 0.05 < foot < 1.6 and hi[:, 1].max() < 2.3
        assert len(refl) == len(parts) and all(0.0 < r < 1.0 for r in refl)


def test_rooms_are_deterministic_and_within_their_ranges() -> None:
    pre = get_preset("itop_v2")
    rooms = [sample_room(pre, np.random.default_rng([5, i])) for i in range(60)]
    again = sample_room(pre, np.random.default_rng([5, 3]))
    np.testing.assert_array_equal(again.boxes, rooms[3].boxes)
    assert again.device == rooms[3].device and again.furniture == rooms[3].furniture
    assert {r.framing for r in rooms} == {"full", "cropped"}
    assert any(r.background_removed for r in rooms) and not all(r.background_removed for r in rooms)
    assert {r.device for r in rooms} == {"xtion", "kinect_v1"}
    for r in rooms:
        assert 0.7 <= r.cam_pos[1] <= 2.1
        d = np.hypot(r.positions[0, 0], r.positions[0, 2])
        assert 1.7 <= d <= 3.6
        # no piece stands on the person's footprint (except an occluder in front)
        for c in r.box_centre:
            assert np.hypot(*(c - r.positions[0])[[0, 2]]) > 0.35
    assert sum(len(r.furniture) for r in rooms) > 60
    pan = get_preset("panoptic_v2")
    room = sample_room(pan, np.random.default_rng([1, 2]))
    assert room.spheres.shape == (1, 4) and room.device == "kinect_v2"
    with pytest.raises(ConfigError, match="world-2"):
        sample_scene(pan, np.random.default_rng(0))


# -- labels ---------------------------------------------------------------------------------------


def _label_limbs(definition: str, n: int = 400) -> dict[str, float]:
    jdef = get_joint_definition(definition)
    rng = np.random.default_rng(7)
    shapes = sample_bodies(rng, n, jdef.kinematic_lengths)
    params = sample_pose_params(rng, ["standing"] * n)
    joints, frames = forward_kinematics(params, shapes)
    lab = jdef.labels(joints, frames, shapes.scale)
    lengths = sk.limb_lengths(lab)
    out = {}
    for family in sk.ITOP_MEAN_LIMB_LENGTHS:
        idx = [i for i in range(sk.NUM_LIMBS) if sk.limb_family(i) == family]
        out[family] = float(lengths[:, idx].mean())
    return out


def test_panoptic_labels_have_real_panoptic_limb_lengths() -> None:
    got = _label_limbs("panoptic")
    for family, ref in PANOPTIC_LABEL_LIMB_LENGTHS.items():
        assert got[family] == pytest.approx(ref, rel=0.08), family
    # the old panoptic preset used ITOP's anatomy: 44% off on average; the new one is close
    err = np.mean([abs(got[f] / r - 1) for f, r in PANOPTIC_LABEL_LIMB_LENGTHS.items()])
    assert err < 0.04


def test_itop_labels_are_the_kinematic_joints() -> None:
    got = _label_limbs("itop")
    for family, ref in sk.ITOP_MEAN_LIMB_LENGTHS.items():
        assert got[family] == pytest.approx(ref, rel=0.05), family


def test_panoptic_torso_is_the_hip_centre_and_head_the_ears() -> None:
    jdef = JOINT_DEFINITIONS["panoptic"]
    rng = np.random.default_rng(1)
    shapes = sample_bodies(rng, 3, jdef.kinematic_lengths)
    joints, frames = forward_kinematics(sample_pose_params(rng, list(ACTIONS[:3])), shapes)
    lab = jdef.labels(joints, frames, shapes.scale)
    np.testing.assert_allclose(lab[:, sk.TORSO], (joints[:, sk.L_HIP] + joints[:, sk.R_HIP]) / 2)
    # the ear midpoint lies below the head centre, the wrist before the hand
    up = frames["head"][:, :, 1]
    assert np.all(np.sum((lab[:, sk.HEAD] - joints[:, sk.HEAD]) * up, axis=-1) < 0)
    for el, ha in ((sk.R_ELBOW, sk.R_HAND), (sk.L_ELBOW, sk.L_HAND)):
        assert np.all(
            np.linalg.norm(lab[:, ha] - lab[:, el], axis=-1)
            < np.linalg.norm(joints[:, ha] - joints[:, el], axis=-1)
        )
    with pytest.raises(ConfigError, match="itop"):
        get_joint_definition("coco")


# -- the realistic presets end to end -------------------------------------------------------------


@pytest.fixture(scope="module")
def itop_v2():
    return [make_frame_and_render("itop_v2", 4, i) for i in range(8)]


def test_v2_frames_keep_the_frame_contract(itop_v2) -> None:
    for frame, _clean, instance in itop_v2:
        assert frame.depth.dtype == np.float32 and frame.depth.shape == (240, 320)
        assert np.all(np.isfinite(frame.depth)) and frame.depth.min() >= 0
        np.testing.assert_array_equal(np.rint(frame.depth * 1000) / 1000, frame.depth)
        assert frame.camera == ITOP_XTION and frame.num_people == 1
        assert frame.meta["world"] == 2 and frame.meta["device"] in ("xtion", "kinect_v1")
        p = frame.people[0]
        assert p.joints3d.shape == (15, 3) and p.visible.dtype == bool
        assert p.mask.sum() > 200
        if frame.meta["background_removed"]:
            assert (
                np.all(frame.depth[instance == 0][::7] == 0)
                or ((frame.depth > 0) & (instance == 0)).mean() < 0.01
            )


def test_v2_frames_are_deterministic() -> None:
    a = make_frame("itop_v2", 9, 3)
    b = make_frame("itop_v2", 9, 3)
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_array_equal(a.people[0].joints3d, b.people[0].joints3d)
    c = make_frame("itop_v2", 10, 3)
    assert not np.array_equal(a.depth, c.depth)


def test_v2_cropped_framings_lose_the_feet() -> None:
    frames = generate("itop_v2", 24, seed=2)
    cropped = [f for f in frames if f.meta["framing"] == "cropped"]
    full = [f for f in frames if f.meta["framing"] == "full"]
    assert cropped and full
    out = [not f.people[0].visible[[sk.R_FOOT, sk.L_FOOT]].any() for f in cropped]
    assert np.mean(out) >= 0.5
    seen = [f.people[0].visible[[sk.R_FOOT, sk.L_FOOT]].any() for f in full]
    assert np.mean(seen) >= 0.5


def test_panoptic_v2_labels_follow_panoptic() -> None:
    f = make_frame("panoptic_v2", 1, 0)
    assert f.camera == PANOPTIC_KINECT2 and f.meta["joints"] == "panoptic"
    for p in f.people:
        j = p.joints3d
        np.testing.assert_allclose(j[sk.TORSO], (j[sk.L_HIP] + j[sk.R_HIP]) / 2, atol=1e-5)


def test_rpose_generate_writes_realistic_frames(tmp_path) -> None:
    from rposelib.cli import main
    from rposelib.datasets.shards import load_frames

    out = tmp_path / "v2"
    main(["generate", "--preset", "panoptic_v2", "--frames", "2", "--seed", "6", "--out", str(out)])
    back = load_frames(out)
    assert len(back) == 2
    for i, f in enumerate(back):
        ref = make_frame("panoptic_v2", 6, i)
        np.testing.assert_array_equal(f.depth, ref.depth)
        np.testing.assert_array_equal(f.joints3d(), ref.joints3d())
        assert f.meta["device"] == "kinect_v2" and f.meta["outfit"] == ref.meta["outfit"]


def test_box_meshes_cast_like_the_analytic_boxes() -> None:
    from rposelib.synth.render import box_meshes, render_people

    R, C = camera_pose(1.3, 8.0)
    rng = np.random.default_rng(3)
    boxes, centres, yaws = [], [], []
    for kind in ("table", "chair", "shelf"):
        parts, _, _ = furniture_boxes(kind, rng)
        c = np.array([rng.uniform(-1, 1), 0.0, -rng.uniform(2.0, 3.5)])
        y = rng.uniform(-90, 90)
        for lo, hi in parts:
            boxes.append([lo, hi])
            centres.append(c)
            yaws.append(y)
    boxes, centres, yaws = np.array(boxes), np.array(centres), np.array(yaws)
    refl = np.linspace(0.1, 0.9, len(boxes))
    none = (np.zeros((0, 4)), np.zeros(0), np.zeros((0, 4)), np.zeros(0))
    ana, ana_r = render_surroundings(ITOP_XTION, *none, boxes, centres, yaws, refl, R, C)
    solids = box_meshes(boxes, centres, yaws, refl, R, C)
    emb, owner, emb_r = render_people(ITOP_XTION, [], solids)
    hit = np.isfinite(ana)
    assert hit.mean() > 0.05
    agree = np.isfinite(emb) == hit
    assert agree.mean() > 0.995  # edge pixels may differ by the ray-triangle rounding
    both = hit & np.isfinite(emb)
    assert np.median(np.abs(emb[both] - ana[both])) < 1e-4
    # touching parts (a shelf's boards and sides) tie; either albedo is right there
    assert np.mean(np.abs(emb_r[both] - ana_r[both]) < 1e-6) > 0.95
    assert np.all(owner == -1)


def test_a_realistic_preset_takes_another_joint_definition() -> None:
    from rposelib.synth import get_preset

    pre = get_preset("panoptic_v2@itop")
    assert pre.joints == "itop" and pre.setting == "panoptic" and pre.name == "panoptic_v2@itop"
    assert get_preset("panoptic_v2").joints == "panoptic"
    with pytest.raises(ConfigError, match="world 1"):
        get_preset("itop@panoptic")
    with pytest.raises(ConfigError, match="unknown joint definition 'coco'"):
        get_preset("itop_v2@coco")
    with pytest.raises(ConfigError, match="NAME@JOINTS"):
        get_preset("nope")


def test_realistic_pair_streams_are_one_seed_cut_in_chunks() -> None:
    from rposelib.experiments.synthetic import synth_chunks

    chunks = list(synth_chunks("itop_v2", 3, seed=8, chunk=2))
    assert [len(c) for c in chunks] == [2, 1]
    whole = generate("itop_v2", 3, seed=8)
    for a, b in zip([f for c in chunks for f in c], whole, strict=True):
        np.testing.assert_array_equal(a.depth, b.depth)


def test_the_pair_cache_key_covers_the_generator_and_the_lifting() -> None:
    from rposelib.pose3d import pairs

    names = {p.relative_to(p.parents[1]).as_posix() for p in pairs.fingerprint_files()}
    needed = {"synth/generate.py", "synth/avatar.py", "pose3d/lifting.py", "pose3d/people.py"}
    assert needed <= names
    assert all(p.is_file() for p in pairs.fingerprint_files())


def test_arms_out_is_drawn_only_in_the_realistic_itop_world():
    assert PRESETS["itop_v2"].action_weights["arms_out"] > 0
    for name in ("itop", "panoptic", "panoptic_v2"):  # the first world stays as it was
        assert PRESETS[name].action_weights.get("arms_out", 0.0) == 0.0
    p = sample_pose_params(np.random.default_rng(0), ["arms_out"] * 20)
    assert (p["sh_abd"] >= 30).all() and (p["sh_abd"] <= 90).all()
    assert (p["elbow"] <= 35).all()
