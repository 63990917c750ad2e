"""CMU Panoptic Kinect: .dat bytes, calibration chain, sync, COCO-19 mapping, bad files."""

import json
import shutil

import numpy as np
import pytest
import torch

from rposelib.camera import PANOPTIC_KINECT2
from rposelib.datasets.panoptic import (
    COCO19_NAMES,
    FRAME_BYTES,
    PanopticKinectSequence,
    coco19_to_joints15,
    load_kinect_calibration,
    open_depthdata,
    read_residual_pose_mat,
    sequence_files,
    sync_depth_to_hd,
)
from rposelib.errors import DataFormatError
from rposelib.skeleton import HEAD, JOINT_INDEX, L_HAND, R_FOOT, TORSO
from rposelib.testing.layouts import (
    make_kinect_calibration,
    simple_frames,
    write_depth_mat,
    write_panoptic_sequence,
)

C = {n: i for i, n in enumerate(COCO19_NAMES)}


@pytest.fixture(scope="module")
def truth():
    frames = simple_frames(3, PANOPTIC_KINECT2, 3, seed=21)
    frames[1].people[0].valid[JOINT_INDEX["L_Elbow"]] = False  # a low-confidence joint
    return frames


@pytest.fixture()
def seq(tmp_path, truth):
    return write_panoptic_sequence(truth, tmp_path, "170407_fixture_a3", nodes=(1, 2))


def _mm(depth):
    return np.rint(depth * 1000.0).astype(np.float32) / np.float32(1000.0)


def _edit_json(path, fn):
    doc = json.loads(path.read_text())
    fn(doc)
    path.write_text(json.dumps(doc))


def test_layout_on_disk(seq, truth):
    names = {p.name for p in seq.iterdir()}
    assert {
        "kcalibration_170407_fixture_a3.json",
        "ksynctables_170407_fixture_a3.json",
        "synctables_170407_fixture_a3.json",
        "calibration_170407_fixture_a3.json",
        "kinect_shared_depth",
        "hdPose3d_stage1_coco19",
    } <= names
    dat = seq / "kinect_shared_depth" / "KINECTNODE1" / "depthdata.dat"
    assert dat.stat().st_size == 3 * FRAME_BYTES
    raw = np.fromfile(dat, dtype="<u2", count=512 * 424).reshape(424, 512)
    # stored mirrored: the toolbox flips each frame left-right after reading
    assert raw[10, 0] == np.rint(truth[0].depth[10, -1] * 1000)
    body = json.loads((seq / "hdPose3d_stage1_coco19" / "body3DScene_00000001.json").read_text())
    assert len(body["bodies"]) == 3 and len(body["bodies"][0]["joints19"]) == 76
    kcal = json.loads((seq / "kcalibration_170407_fixture_a3.json").read_text())
    assert len(kcal["sensors"]) == 10
    assert {
        "K_depth",
        "M_depth",
        "distCoeffs_depth",
        "K_color",
        "M_color",
        "M_world2sensor",
    } <= set(kcal["sensors"][0])


def test_round_trip_gives_back_the_truth(seq, truth):
    ds = PanopticKinectSequence(seq, nodes=(1,))
    assert len(ds) == 3 and ds.report["frames_kept"] == 3 and not ds.report["skipped"]
    for got, want in zip(ds, truth, strict=True):
        assert got.num_people == 3 and got.camera.shape == (424, 512)
        assert np.abs(got.joints3d() - want.joints3d()).max() < 1e-3  # within 1 mm
        np.testing.assert_array_equal(got.depth, _mm(want.depth))
        np.testing.assert_array_equal(got.valid(), want.valid())
        np.testing.assert_allclose(got.joints2d(), want.joints2d(), atol=1e-3)
        assert [p.person_id for p in got.people] == [0, 1, 2]
    f = ds[1]
    assert f.meta["hd_frame"] == 1 and f.meta["node"] == 1 and abs(f.meta["dt_ms"] - 3.0) < 1e-6
    assert not f.people[0].valid[JOINT_INDEX["L_Elbow"]]
    assert not f.people[0].visible[JOINT_INDEX["L_Elbow"]]
    assert f.camera.fx == pytest.approx(PANOPTIC_KINECT2.fx)
    # visibility heuristic agrees with the renderer's ownership test on most joints
    agree = np.mean([np.mean(g.visible() == w.visible()) for g, w in zip(ds, truth, strict=True)])
    assert agree > 0.8


def test_second_node_sees_the_same_world_bodies(seq, truth):
    ds = PanopticKinectSequence(seq, nodes=(1, 2))
    assert len(ds) == 6 and ds.items[:, 0].tolist() == [1, 1, 1, 2, 2, 2]
    c1 = load_kinect_calibration(seq, 1)
    c2 = load_kinect_calibration(seq, 2)
    want = c2.world_to_depth(c1.depth_to_world(truth[0].joints3d().astype(np.float64)))
    got = ds[3]
    assert got.meta["node"] == 2 and got.camera.name == "panoptic_kinect_node2"
    front = want[..., 2] > 0
    assert np.abs(got.joints3d()[front] - want[front]).max() < 1e-3


def test_calibration_chain_matches_the_toolbox_matrices(seq):
    cal = load_kinect_calibration(seq, 1)
    # toolbox: T_kinectLocal2PanopticWorld = inv(T_world2color) * S(100) * inv(M_color)
    T_w2c = np.eye(4)
    T_w2c[:3, :3], T_w2c[:3, 3] = cal.R_world2color, cal.t_world2color
    S = np.diag([100.0, 100.0, 100.0, 1.0])
    T_local2world = np.linalg.inv(T_w2c) @ S @ np.linalg.inv(cal.M_color)
    # unproject.m: point_local = inv([M_depth; 0 0 0 1]) * point_depth
    p_depth = np.array([0.3, -0.2, 2.5, 1.0])
    world = T_local2world @ np.linalg.inv(cal.M_depth) @ p_depth
    np.testing.assert_allclose(cal.depth_to_world(p_depth[:3]), world[:3], atol=1e-9)
    np.testing.assert_allclose(cal.world_to_depth(world[:3]), p_depth[:3], atol=1e-9)


def test_distortion_places_joints2d_like_opencv(tmp_path, truth):
    import cv2

    dist = (0.09, -0.27, 0.001, -0.002, 0.09)
    seq = write_panoptic_sequence(truth[:1], tmp_path, "170000_dist", dist_depth=dist)
    ds = PanopticKinectSequence(seq)
    f = ds[0]
    j3 = f.joints3d().reshape(-1, 3).astype(np.float64)
    ref, _ = cv2.projectPoints(j3, np.zeros(3), np.zeros(3), f.camera.K, np.asarray(dist))
    np.testing.assert_allclose(f.joints2d().reshape(-1, 2), ref.reshape(-1, 2), atol=1e-3)
    np.testing.assert_allclose(f.meta["dist_coeffs"], dist)
    assert ds.report["max_distortion_shift_px"] > 0.1
    pin = PanopticKinectSequence(seq, distort_joints2d=False)[0]
    np.testing.assert_allclose(pin.joints2d(), pin.camera.project(pin.joints3d())[0], atol=1e-3)
    assert np.abs(f.joints3d() - truth[0].joints3d()).max() < 1e-3


def test_depthdata_is_memory_mapped_and_flipped(seq, truth):
    mm = open_depthdata(seq / "kinect_shared_depth" / "KINECTNODE1" / "depthdata.dat")
    assert isinstance(mm, np.memmap) and mm.shape == (3, 424, 512) and mm.dtype == np.uint16
    ds = PanopticKinectSequence(seq)
    assert isinstance(ds._memmap(1), np.memmap)
    np.testing.assert_array_equal(ds[2].depth, _mm(truth[2].depth))


def test_truncated_and_empty_dat_raise(seq):
    dat = seq / "kinect_shared_depth" / "KINECTNODE1" / "depthdata.dat"
    with open(dat, "r+b") as f:
        f.truncate(2 * FRAME_BYTES + 100)
    with pytest.raises(DataFormatError, match=r"depthdata.dat: has 868452 bytes, not a whole"):
        PanopticKinectSequence(seq)
    dat.write_bytes(b"")
    with pytest.raises(DataFormatError, match="is empty"):
        open_depthdata(dat)
    with pytest.raises(DataFormatError, match="no such file"):
        open_depthdata(seq / "nope.dat")


def test_sync_rule():
    hd = np.array([900.0, 1000.0, 1033.4, 1066.7, 1100.1])  # offset 1: frame h at hd[h + 1]
    d = np.array([1003.0, 1050.0, 1016.0, 1017.5, -1.0, 1101.0, 1200.0])
    frame, dt = sync_depth_to_hd(d, hd, hd_index_offset=1, tolerance_ms=17.0)
    assert frame.tolist() == [0, 1, 0, 1, -1, 3, -1]
    np.testing.assert_allclose(dt[:2], [3.0, 16.6])
    assert np.isnan(dt[4]) and np.isnan(dt[6])
    frame0, _ = sync_depth_to_hd(d, hd, hd_index_offset=0)
    assert frame0[0] == 1  # the offset shifts the HD frame numbers
    assert sync_depth_to_hd(d, hd[:1], hd_index_offset=1)[0].tolist() == [-1] * 7


def test_unsynced_frames_are_skipped_and_reported(seq):
    files = sequence_files(seq)

    def edit(doc):
        t = doc["kinect"]["depth"]["KINECTNODE1"]["univ_time"]
        t[0] = -1.0
        t[2] += 25.0

    _edit_json(files["ksynctables"], edit)
    ds = PanopticKinectSequence(seq)
    assert len(ds) == 1 and ds.items[0].tolist() == [1, 1, 1]
    sk = ds.report["skipped"]
    assert sk["depth frames with univ_time <= 0 (not recorded)"] == 1
    assert sk["depth frames farther than 17 ms from any HD frame"] == 1
    (seq / "hdPose3d_stage1_coco19" / "body3DScene_00000001.json").unlink()
    with pytest.raises(DataFormatError, match="empty sequence"):
        PanopticKinectSequence(seq)


def test_missing_body_file_is_reported(seq):
    (seq / "hdPose3d_stage1_coco19" / "body3DScene_00000002.json").unlink()
    ds = PanopticKinectSequence(seq)
    assert len(ds) == 2
    assert ds.report["skipped"]["depth frames whose HD frame has no body3DScene file"] == 1
    assert ds.report["skipped_examples"]["depth frames whose HD frame has no body3DScene file"] == [
        "KINECTNODE1:hd2"
    ]


def test_colour_sync_checks(seq):
    assert len(PanopticKinectSequence(seq, require_color_sync=True)) == 3
    files = sequence_files(seq)

    def edit(doc):
        doc["kinect"]["color"]["KINECTNODE1"]["univ_time"][1] += 10.0

    _edit_json(files["ksynctables"], edit)
    ds = PanopticKinectSequence(seq, require_color_sync=True)
    assert len(ds) == 2
    assert ds.report["skipped"]["depth frames failing the toolbox colour-sync checks"] == 1


def test_coco19_mapping():
    rng = np.random.default_rng(0)
    j19 = np.concatenate([rng.normal(size=(2, 19, 3)), np.full((2, 19, 1), 0.9)], axis=-1)
    joints, conf, src = coco19_to_joints15(j19)
    np.testing.assert_array_equal(joints[:, TORSO], j19[:, C["BodyCenter"], :3])
    np.testing.assert_array_equal(joints[:, L_HAND], j19[:, C["lWrist"], :3])
    np.testing.assert_array_equal(joints[:, R_FOOT], j19[:, C["rAnkle"], :3])
    np.testing.assert_allclose(joints[:, HEAD], j19[:, [C["lEar"], C["rEar"]], :3].mean(1))
    assert src.tolist() == [2, 2]
    # person 1 loses an ear: head from the confident face points
    j19[1, C["rEar"], 3] = 0.05
    j19[1, C["lWrist"], 3] = 0.02
    joints, conf, src = coco19_to_joints15(j19)
    face = [C["Nose"], C["lEye"], C["rEye"], C["lEar"]]
    np.testing.assert_allclose(joints[1, HEAD], j19[1, face, :3].mean(0))
    assert src.tolist() == [2, 1] and conf[1, L_HAND] == pytest.approx(0.02)
    j19[1, [C["Nose"], C["lEye"], C["rEye"], C["lEar"]], 3] = 0.0
    _, conf, src = coco19_to_joints15(j19)
    assert src[1] == 0 and conf[1, HEAD] == 0


def test_low_confidence_and_head_fallback_in_the_dataset(seq):
    body = seq / "hdPose3d_stage1_coco19" / "body3DScene_00000000.json"

    def edit(doc):
        j = doc["bodies"][0]["joints19"]
        j[4 * C["rEar"] + 3] = 0.01
        j[4 * C["lKnee"] + 3] = 0.09

    _edit_json(body, edit)
    ds = PanopticKinectSequence(seq)
    f = ds[0]
    assert not f.people[0].valid[JOINT_INDEX["L_Knee"]] and f.people[0].valid[HEAD]
    assert f.meta["head_source"].tolist() == [1, 2, 2]
    assert ds.report["head_from_face_fallback"] == 1
    assert PanopticKinectSequence(seq, conf_threshold=0.005)[0].people[0].valid.all()


def test_people_out_of_view_are_dropped_and_counted(seq):
    body = seq / "hdPose3d_stage1_coco19" / "body3DScene_00000000.json"
    cal = load_kinect_calibration(seq, 1)
    behind = cal.depth_to_world(np.tile([0.0, 0.0, -2.0], (19, 1)))

    def edit(doc):
        j19 = np.concatenate([behind, np.full((19, 1), 0.9)], axis=1)
        doc["bodies"].append({"id": 7, "joints19": j19.ravel().tolist()})

    _edit_json(body, edit)
    ds = PanopticKinectSequence(seq)
    f = ds[0]
    assert f.num_people == 3 and f.meta["people_dropped_out_of_view"] == 1
    assert ds.report["people_dropped_out_of_view"] == 1
    g = PanopticKinectSequence(seq, drop_people_out_of_view=False)[0]
    assert g.num_people == 4 and not g.people[3].valid.any()
    assert np.isfinite(g.joints3d()).all() and np.isfinite(g.joints2d()).all()


def test_bad_json_cases_raise(seq):
    body = seq / "hdPose3d_stage1_coco19" / "body3DScene_00000001.json"
    good = body.read_text()

    def nan(doc):
        doc["bodies"][1]["joints19"][5] = float("nan")

    _edit_json(body, nan)
    ds = PanopticKinectSequence(seq)
    with pytest.raises(
        DataFormatError, match=r"body3DScene_00000001.json \[bodies\[1\].joints19\]"
    ):
        ds[1]
    body.write_text(good)
    _edit_json(body, lambda d: d["bodies"][0].update(joints19=[0.0] * 75))
    with pytest.raises(DataFormatError, match="expected 76 numbers"):
        ds[1]
    body.write_text("{not json")
    with pytest.raises(DataFormatError, match="not valid JSON"):
        ds[1]
    body.write_text(json.dumps({"univTime": 1.0}))
    with pytest.raises(DataFormatError, match=r"missing key \['bodies'\]"):
        ds[1]


def test_bad_calibration_raises(seq):
    files = sequence_files(seq)
    _edit_json(files["kcalibration"], lambda d: d["sensors"][0].pop("K_depth"))
    with pytest.raises(DataFormatError, match=r"kcalibration_170407_fixture_a3.json: missing key"):
        PanopticKinectSequence(seq)
    files["kcalibration"].unlink()
    with pytest.raises(DataFormatError, match="missing kcalibration file"):
        PanopticKinectSequence(seq)


def test_bad_calibration_values_raise(seq):
    files = sequence_files(seq)
    _edit_json(files["kcalibration"], lambda d: d["sensors"][1].update(M_color=[[1, 0], [0, 1]]))
    with pytest.raises(DataFormatError, match=r"sensors\[1\].M_color\]: has shape \(2, 2\)"):
        PanopticKinectSequence(seq, nodes=(2,))
    _edit_json(files["kcalibration"], lambda d: d["sensors"][1].update(M_color=[["a"] * 4] * 4))
    with pytest.raises(DataFormatError, match=r"M_color\]: not a numeric array"):
        PanopticKinectSequence(seq, nodes=(2,))
    _edit_json(files["calibration"], lambda d: d["cameras"].pop(1))  # 50_01
    with pytest.raises(DataFormatError, match="no camera named '50_01'"):
        PanopticKinectSequence(seq, nodes=(1,))
    with pytest.raises(DataFormatError, match="no such folder"):
        PanopticKinectSequence(seq / "missing")


def test_missing_node_folder_raises(seq):
    shutil.rmtree(seq / "kinect_shared_depth" / "KINECTNODE2")
    with pytest.raises(DataFormatError, match="KINECTNODE2/depthdata.dat: no such file"):
        PanopticKinectSequence(seq, nodes=(1, 2))


def test_torch_dataloader(seq):
    ds = PanopticKinectSequence(seq)
    batches = list(torch.utils.data.DataLoader(ds, batch_size=2, collate_fn=list))
    assert [len(b) for b in batches] == [2, 1]
    assert ds[-1].meta["hd_frame"] == 2
    with pytest.raises(IndexError):
        ds[3]


def test_residual_pose_mat_reader(tmp_path, truth):
    p = write_depth_mat(tmp_path / "depth_02_000000005014.mat", truth[0].depth)
    f = read_residual_pose_mat(p)
    assert f.camera == PANOPTIC_KINECT2 and f.meta["dataset"] == "panoptic_mat"
    np.testing.assert_array_equal(f.depth, truth[0].depth)
    q = write_depth_mat(tmp_path / "wrong.mat", truth[0].depth.T)
    with pytest.raises(DataFormatError, match=r"shape \(512, 424\) but camera"):
        read_residual_pose_mat(q)


def test_calibration_helper_is_seeded():
    a = make_kinect_calibration(3, PANOPTIC_KINECT2, seed=5)
    b = make_kinect_calibration(3, PANOPTIC_KINECT2, seed=5)
    np.testing.assert_array_equal(a.M_depth, b.M_depth)
    np.testing.assert_allclose(a.R_world2color @ a.R_world2color.T, np.eye(3), atol=1e-12)


def test_round_trip_of_synthetic_generator_frames(tmp_path):
    synth = pytest.importorskip("rposelib.synth")
    frames = synth.generate("panoptic", 2, seed=5)
    ds = PanopticKinectSequence(write_panoptic_sequence(frames, tmp_path))
    assert len(ds) == 2
    for got, want in zip(ds, frames, strict=True):
        assert got.num_people == want.num_people
        assert np.abs(got.joints3d() - want.joints3d()).max() < 1e-3
        np.testing.assert_array_equal(got.depth, _mm(want.depth))
        np.testing.assert_allclose(got.joints2d(), want.joints2d(), atol=1e-3)


def test_visibility_heuristic(seq):
    ds = PanopticKinectSequence(seq, occlusion_margin=0.3)
    depth = np.full((424, 512), 3.0, np.float32)
    depth[:, 300:] = 0.0  # no reading on the right
    uv = np.array([[[100.0, 100.0], [100.0, 100.0], [400.0, 100.0], [600.0, 100.0]]])
    z = np.array([[3.1, 3.5, 9.0, 3.0]])
    inside = np.array([[True, True, True, False]])
    vis = ds._depth_agrees(depth, uv, z, inside)
    # surface 0.1 m in front: seen; 0.5 m in front: occluded; hole: unknown -> seen; outside: not
    assert vis.tolist() == [[True, False, True, False]]
