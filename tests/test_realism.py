"""Realism statistics (rposelib.synth.realism) on hand-built depth images with known answers,
reference-frame loading from tiny files in the real layouts, and the ``realism`` benchmark."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.io

from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2, Camera
from rposelib.errors import DataFormatError, RposeError, ShapeError
from rposelib.skeleton import JOINT_INDEX, NUM_JOINTS
from rposelib.synth.realism import (
    frame_statistics,
    image_statistics,
    is_background_removed,
    load_reference_frames,
    person_silhouette,
    person_statistics,
    summarise,
)

CAM = ITOP_XTION
Z_PERSON, Z_WALL = 2.0, 4.0
# the box person: rows R0..R1-1, columns C0..C1-1
R0, R1, C0, C1 = 40, 200, 100, 140


def _joints_in_box(r0=R0, r1=R1, c0=C0, c1=C1) -> np.ndarray:
    """(15, 2) pixels spread inside a box, in a human-like layout."""
    cu = 0.5 * (c0 + c1)
    du = 0.35 * (c1 - c0)
    f = lambda t: r0 + t * (r1 - 1 - r0)  # noqa: E731 (row at a fraction of the height)
    pos = {
        "Head": (cu, f(0.05)),
        "Neck": (cu, f(0.15)),
        "R_Shoulder": (cu - du, f(0.17)),
        "L_Shoulder": (cu + du, f(0.17)),
        "R_Elbow": (cu - du, f(0.33)),
        "L_Elbow": (cu + du, f(0.33)),
        "R_Hand": (cu - du, f(0.48)),
        "L_Hand": (cu + du, f(0.48)),
        "Torso": (cu, f(0.35)),
        "R_Hip": (cu - 0.5 * du, f(0.52)),
        "L_Hip": (cu + 0.5 * du, f(0.52)),
        "R_Knee": (cu - 0.5 * du, f(0.75)),
        "L_Knee": (cu + 0.5 * du, f(0.75)),
        "R_Foot": (cu - 0.5 * du, f(0.97)),
        "L_Foot": (cu + 0.5 * du, f(0.97)),
    }
    out = np.zeros((NUM_JOINTS, 2), np.float32)
    for name, uv in pos.items():
        out[JOINT_INDEX[name]] = uv
    return out


def _box_frame(ring: int = 0, noise_mm: float = 0.0, seed: int = 0) -> np.ndarray:
    d = np.full(CAM.shape, Z_WALL, np.float32)
    if ring:
        d[R0 - ring : R1 + ring, C0 - ring : C1 + ring] = 0.0
    person = np.full((R1 - R0, C1 - C0), Z_PERSON, np.float64)
    if noise_mm:
        person += np.random.default_rng(seed).normal(0.0, noise_mm / 1000.0, person.shape)
    d[R0:R1, C0:C1] = person
    return d


def _box_sil() -> np.ndarray:
    s = np.zeros(CAM.shape, bool)
    s[R0:R1, C0:C1] = True
    return s


def _lifted(j2: np.ndarray, z: float = Z_PERSON) -> np.ndarray:
    return CAM.lift(j2, np.full(NUM_JOINTS, z)) + np.array([0, 0, 0.1], np.float32)


# -- silhouette ---------------------------------------------------------------------------
@pytest.mark.parametrize("ring", [0, 1, 2])
def test_silhouette_of_a_box_person_is_the_box(ring):
    d = _box_frame(ring)
    sil = person_silhouette(d, CAM, _joints_in_box())
    assert np.array_equal(sil, _box_sil())


def test_silhouette_ignores_absent_joints_and_uses_scores():
    j = np.concatenate([_joints_in_box(), np.ones((NUM_JOINTS, 1), np.float32)], axis=1)
    j[0, :2] = (5.0, 5.0)  # a "head" on the wall ...
    j[0, 2] = 0.0  # ... that the detector did not find: ignored
    sil = person_silhouette(_box_frame(1), CAM, j)
    assert np.array_equal(sil, _box_sil())
    j[0, 2] = 0.9  # found: the seed is on the wall, 2 m behind the others: dropped
    assert np.array_equal(person_silhouette(_box_frame(1), CAM, j), _box_sil())


def test_occluded_joint_does_not_seed_its_occluder():
    d = _box_frame(1)
    d[100:110, 200:230] = 1.5  # an object in front, away from the person
    j2 = _joints_in_box()
    j2[JOINT_INDEX["R_Hand"]] = (215.0, 105.0)  # the hand hides behind it
    j3 = _lifted(j2)
    sil = person_silhouette(d, CAM, j2, joints3d=j3)
    assert not sil[100:110, 200:230].any()
    assert sil[R0:R1, C0:C1].all()


def test_silhouette_does_not_leak_along_mixed_pixels_into_a_door(monkeypatch):
    # a door 0.6 m behind the person, joined to it by a ramp of mixed pixels in 3 cm steps
    # (each under the 4 cm + 1% growth step): the skeleton gate keeps the door out
    d = _box_frame()
    ramp = np.linspace(Z_PERSON, Z_PERSON + 0.6, 21)[1:]
    d[R0:R1, C1 : C1 + 20] = ramp[None, :]
    d[R0:R1, C1 + 20 : C1 + 90] = Z_PERSON + 0.6
    sil = person_silhouette(d, CAM, _joints_in_box())
    # (a few rows of this noiseless L-shaped scene form a level plane with the ramp, which
    # the floor test takes out; only the door matters here)
    assert sil[R0:R1, C0:C1].mean() > 0.9
    assert not (sil & (d > Z_PERSON + 0.45)).any()
    import rposelib.synth.realism as realism  # the module, to lift the gate

    monkeypatch.setattr(realism, "SKELETON_GATE_M", np.inf)
    leaky = person_silhouette(d, CAM, _joints_in_box())
    assert (leaky & (d > Z_PERSON + 0.45)).sum() > 500


def test_silhouette_without_seeds_is_empty():
    d = np.zeros(CAM.shape, np.float32)
    assert not person_silhouette(d, CAM, _joints_in_box()).any()
    j = np.full((NUM_JOINTS, 2), np.nan)
    assert not person_silhouette(_box_frame(), CAM, j).any()


def test_silhouette_fills_holes():
    d = _box_frame(2)
    d[100:104, 115:120] = 0.0
    sil = person_silhouette(d, CAM, _joints_in_box())
    assert np.array_equal(sil, _box_sil())


def _floor_scene(cam: Camera, h_cam=1.2, z_front=3.0, half_w=0.2, top=-0.5, z_wall=5.0):
    """Depth of a box person (front face at z_front) standing on a floor (y = h_cam) before a wall.

    Returns depth, which pixels see the floor, and the person's joints (2D, 3D).
    """
    rays = cam.pixel_rays().astype(np.float64)
    xr, yr = rays[..., 0], rays[..., 1]
    depth = np.full(cam.shape, z_wall)
    floor_t = np.where(yr > 1e-9, h_cam / np.maximum(yr, 1e-9), np.inf)
    on_floor = floor_t < z_wall
    depth[on_floor] = floor_t[on_floor]
    x, y = xr * z_front, yr * z_front
    person = (np.abs(x) <= half_w) & (y >= top) & (y <= h_cam) & (z_front <= depth)
    depth[person] = z_front
    floor = on_floor & ~person
    j3 = np.zeros((NUM_JOINTS, 3))
    ys = {"Head": -0.4, "Neck": -0.25, "Torso": 0.1, "Hip": 0.35, "Knee": 0.75, "Foot": 1.16}
    for name, idx in JOINT_INDEX.items():
        part = name.split("_")[-1]
        yy = ys.get(part, {"Shoulder": -0.22, "Elbow": 0.05, "Hand": 0.3}.get(part))
        xx = 0.0 if "_" not in name else (-0.12 if name.startswith("R") else 0.12)
        j3[idx] = (xx, yy, z_front + 0.1)
    j2, _ = cam.project(j3)
    return depth.astype(np.float32), floor, person, j2, j3.astype(np.float32)


@pytest.mark.parametrize("cam", [ITOP_XTION, PANOPTIC_KINECT2])
def test_silhouette_does_not_leak_into_the_floor(cam):
    depth, floor, person, j2, j3 = _floor_scene(cam)
    for joints3d in (j3, None):
        sil = person_silhouette(depth, cam, j2, joints3d=joints3d)
        assert (sil & floor).sum() <= 0.01 * person.sum()
        assert (sil & person).sum() >= 0.95 * person.sum()


def test_background_removed_silhouette_is_the_seeded_nonzero_region():
    d = np.zeros(CAM.shape, np.float32)
    d[R0:R1, C0:C1] = Z_PERSON
    d[R0:R1, C0 + 10] = 3.5  # a depth jump inside the person: growing would stop there
    d[10:20, 10:20] = 2.0  # a stray blob without seeds
    j2 = _joints_in_box()
    assert is_background_removed(d, CAM, [j2])
    sil = person_silhouette(d, CAM, j2)
    assert np.array_equal(sil, _box_sil())
    grown = person_silhouette(d, CAM, j2, background_removed=False)
    assert grown.sum() < _box_sil().sum()
    assert not is_background_removed(_box_frame(1), CAM, [j2])


# -- per-person statistics --------------------------------------------------------------
def _band_area(w: int, h: int, k: int) -> int:
    return (w + 2 * k) * (h + 2 * k) - w * h


@pytest.mark.parametrize("ring", [0, 1, 2, 3])
def test_band_zero_of_a_known_ring(ring):
    d = _box_frame(ring)
    st = person_statistics(d, CAM, _box_sil(), _joints_in_box())
    w, h = C1 - C0, R1 - R0
    expect = _band_area(w, h, min(ring, 2)) / _band_area(w, h, 2)
    assert st["band_zero"] == pytest.approx(expect, abs=1e-12)


def test_holes_inside_known_count():
    d = _box_frame(2)
    d[100:104, 115:120] = 0.0  # 20 pixels
    d[150, 130] = 0.0  # 1 more
    sil = person_silhouette(d, CAM, _joints_in_box())
    st = person_statistics(d, CAM, sil, _joints_in_box())
    assert st["holes_inside"] == pytest.approx(21 / ((R1 - R0) * (C1 - C0)))


@pytest.mark.parametrize("sigma_mm", [2.0, 5.0])
def test_body_noise_of_known_std(sigma_mm):
    d = _box_frame(2, noise_mm=sigma_mm, seed=3)
    sil = person_silhouette(d, CAM, _joints_in_box())
    assert np.array_equal(sil, _box_sil())
    st = person_statistics(d, CAM, sil, _joints_in_box())
    # differences of two independent readings: sigma * sqrt(2)
    assert st["body_noise_mm"] == pytest.approx(sigma_mm * math.sqrt(2), rel=0.04)


def test_body_noise_ignores_a_step_and_a_slope():
    d = _box_frame(2)
    u = np.arange(C1 - C0)
    d[R0:R1, C0:C1] = (Z_PERSON + 0.001 * u)[None, :]  # slope 1 mm per pixel
    d[R0:R1, C0 + 20 :] += np.float32(0.05)  # a 5 cm step (> 30 mm): not noise
    st = person_statistics(d, CAM, _box_sil(), _joints_in_box())
    assert st["body_noise_mm"] < 0.05


def test_widths_in_metres_and_frontal_rule():
    d = _box_frame(1)
    d[R0 + 70 : R1, C0 : C0 + 5] = 0.0  # narrower at the hips: 35 px wide there
    j2 = _joints_in_box()
    sil = person_silhouette(d, CAM, j2)
    st = person_statistics(d, CAM, sil, j2)
    assert st["width_chest_m"] == pytest.approx((C1 - C0) * Z_PERSON / CAM.fx, rel=1e-6)
    assert st["width_hips_m"] == pytest.approx((C1 - C0 - 5) * Z_PERSON / CAM.fx, rel=1e-6)
    # frontal 3D joints: still measured
    j3 = _lifted(j2)
    st3 = person_statistics(d, CAM, sil, j2, j3)
    assert st3["width_chest_m"] == pytest.approx(st["width_chest_m"])
    # the same 2D shoulders, but 3D shoulders turned 60 degrees: the 2D width is foreshortened
    turned = j3.copy()
    half = 0.5 * float(
        np.linalg.norm(j3[JOINT_INDEX["R_Shoulder"]] - j3[JOINT_INDEX["L_Shoulder"]])
    )
    mid = 0.5 * (j3[JOINT_INDEX["R_Shoulder"]] + j3[JOINT_INDEX["L_Shoulder"]])
    r = 4 * half  # 3D length twice the seen one: cos = 0.5 < cos 40
    turned[JOINT_INDEX["R_Shoulder"]] = mid + np.array([-r / 4, 0, -r * math.sqrt(3) / 4])
    turned[JOINT_INDEX["L_Shoulder"]] = mid + np.array([r / 4, 0, r * math.sqrt(3) / 4])
    st_t = person_statistics(d, CAM, sil, j2, turned)
    assert math.isnan(st_t["width_chest_m"]) and math.isnan(st_t["width_hips_m"])


def test_person_statistics_of_an_empty_silhouette_are_nan():
    st = person_statistics(_box_frame(), CAM, np.zeros(CAM.shape, bool), _joints_in_box())
    assert all(math.isnan(v) for v in st.values())


def test_bad_inputs_raise():
    with pytest.raises(ShapeError, match="joints2d"):
        person_silhouette(_box_frame(), CAM, np.zeros((14, 2)))
    with pytest.raises(ShapeError, match="depth"):
        person_silhouette(np.zeros((10, 10), np.float32), CAM, _joints_in_box())
    with pytest.raises(ShapeError, match="silhouette"):
        person_statistics(_box_frame(), CAM, np.zeros((5, 5), bool), _joints_in_box())
    with pytest.raises(ShapeError, match="people_joints3d"):
        frame_statistics(_box_frame(), CAM, [_joints_in_box()], [])


# -- image statistics -----------------------------------------------------------------
def _flying_brute(d: np.ndarray) -> tuple[int, int]:
    """(flying, candidates) by the definition, with plain loops."""
    h, w = d.shape
    fly = cand = 0
    for v in range(h):
        for u in range(w):
            if d[v, u] <= 0:
                continue
            win = d[max(0, v - 2) : v + 3, max(0, u - 2) : u + 3]
            win = win[win > 0]
            lo, hi = win.min(), win.max()
            if hi - lo > 0.3:
                cand += 1
                fly += int(d[v, u] - lo > 0.1 and hi - d[v, u] > 0.1)
    return fly, cand


def test_flying_pixels_known_count():
    d = np.full((40, 60), 4.0, np.float32)
    d[:, :30] = 2.0
    d[5, 30] = d[15, 30] = d[25, 29] = 3.0  # mixed pixels on the edge
    d[35, 31] = 3.95  # close to the far side: not flying
    d[0, 0] = 0.0
    fly, cand = _flying_brute(d)
    assert fly == 3
    st = image_statistics(d, [])
    assert st["flying"] == pytest.approx(fly / cand)
    assert st["beyond_4p5"] == 0.0


def test_beyond_4p5_and_background_percentiles():
    d = _box_frame(1)
    d[:20, :] = 5.0  # 6,400 pixels beyond 4.5 m (9% of the background)
    valid = int((d > 0).sum())
    sil = _box_sil()
    st = image_statistics(d, [sil])
    assert st["beyond_4p5"] == pytest.approx(6400 / valid)
    assert st["bg_p5_m"] == pytest.approx(Z_WALL)  # the person (2 m) is not background
    assert st["bg_p95_m"] == pytest.approx(5.0)
    st_no = image_statistics(d, [])
    assert st_no["bg_p5_m"] == pytest.approx(Z_PERSON)


def test_image_statistics_of_an_empty_frame_are_nan():
    st = image_statistics(np.zeros((10, 10), np.float32), [])
    assert all(math.isnan(v) for v in st.values())


# -- frames and summaries ---------------------------------------------------------------
def test_frame_statistics_average_people_and_summarise():
    d = _box_frame(2)
    d[R0:R1, 200:220] = 2.5  # a second, narrower person (ring-less)
    j_a = _joints_in_box()
    j_b = _joints_in_box(c0=200, c1=220)
    st = frame_statistics(d, CAM, [j_a, j_b])
    assert st["people"] == 2.0 and st["background_removed"] == 0.0
    w_a = (C1 - C0) * Z_PERSON / CAM.fx
    w_b = 20 * 2.5 / CAM.fx
    assert st["width_chest_m"] == pytest.approx(0.5 * (w_a + w_b), rel=1e-6)
    assert 0.0 < st["band_zero"] < 1.0
    empty = frame_statistics(d, CAM, [])
    assert math.isnan(empty["band_zero"]) and empty["people"] == 0.0
    s = summarise([st, empty, {"extra": 1.0}])
    assert s["frames"] == 3.0
    assert s["band_zero"] == pytest.approx(st["band_zero"])
    assert s["people"] == pytest.approx(1.0)  # (2 + 0) / 2: missing in the third row
    assert s["extra"] == 1.0


def test_frame_statistics_on_background_removed_frames():
    d = np.zeros(CAM.shape, np.float32)
    d[R0:R1, C0:C1] = Z_PERSON
    st = frame_statistics(d, CAM, [_joints_in_box()])
    assert st["background_removed"] == 1.0
    assert math.isnan(st["band_zero"]) and math.isnan(st["bg_p5_m"])
    assert st["holes_inside"] == 0.0
    assert st["width_chest_m"] == pytest.approx((C1 - C0) * Z_PERSON / CAM.fx, rel=1e-6)


# -- reference frames ------------------------------------------------------------------
def _write_refs(folder, n_utd=6):
    folder.mkdir(parents=True, exist_ok=True)
    np.save(folder / "ITOP_a.npy", np.full(ITOP_XTION.shape, 2000, np.uint16))
    np.save(folder / "ITOP_b.npy", np.full(ITOP_XTION.shape, 2.5, np.float16))
    pan = np.full(PANOPTIC_KINECT2.shape, 3.0)
    pan[0, 0] = np.nan
    scipy.io.savemat(folder / "panoptic_x.mat", {"depth": pan})
    depth_mm = np.zeros((n_utd, *ITOP_XTION.shape), np.uint16)
    depth_mm[:, R0:R1, C0:C1] = 2000
    j3 = np.repeat(_lifted(_joints_in_box())[None], n_utd, axis=0).astype(np.float32)
    names = np.array([f"a{1 + i % 3}_s{1 + i // 3}_t1:{i}" for i in range(n_utd)])
    np.savez_compressed(folder / "utd_mhad_t.npz", depth_mm=depth_mm, joints3d=j3, frame=names)
    (folder / "README.md").write_text("not a frame")


def test_load_reference_frames_in_the_real_layouts(tmp_path):
    _write_refs(tmp_path / "real")
    refs = load_reference_frames(tmp_path / "real", utd_frames=4)
    by = {r.name: r for r in refs}
    assert by["ITOP_a.npy"].sensor == "xtion" and by["ITOP_a.npy"].camera == ITOP_XTION
    assert np.all(by["ITOP_a.npy"].depth == np.float32(2.0))
    assert np.all(by["ITOP_b.npy"].depth == np.float32(2.5))
    pan = by["panoptic_x.mat"]
    assert pan.sensor == "kinect_v2" and pan.camera == PANOPTIC_KINECT2
    assert pan.depth.dtype == np.float32 and pan.depth[0, 0] == 0 and pan.depth[1, 1] == 3.0
    assert pan.joints2d is None and not pan.background_removed
    utd = [r for r in refs if r.sensor == "kinect_v1"]
    assert len(utd) == 4
    # spread over (action, subject): four different groups first
    assert len({r.name.split(":")[1].rsplit("_", 1)[0] for r in utd}) == 4
    u = utd[0]
    assert u.background_removed and u.joints2d.shape == (1, NUM_JOINTS, 2)
    assert np.allclose(u.joints2d[0], ITOP_XTION.project(u.joints3d[0])[0])
    assert np.all(u.depth[R0:R1, C0:C1] == np.float32(2.0))
    # deterministic
    again = load_reference_frames(tmp_path / "real", utd_frames=4)
    assert [r.name for r in again] == [r.name for r in refs]


def test_missing_reference_folder_gives_nothing(tmp_path):
    assert load_reference_frames(tmp_path / "nope") == []


@pytest.mark.parametrize(
    "name, writer",
    [
        ("ITOP_bad.npy", lambda p: p.write_bytes(b"not an array")),
        ("ITOP_shape.npy", lambda p: np.save(p, np.zeros((10, 10), np.uint16))),
        ("ITOP_huge.npy", lambda p: np.save(p, np.full(ITOP_XTION.shape, 2000.0, np.float32))),
        ("panoptic_nokey.mat", lambda p: scipy.io.savemat(p, {"d": np.zeros((4, 4))})),
        ("panoptic_bad.mat", lambda p: p.write_bytes(b"garbage")),
        ("utd_bad.npz", lambda p: np.savez(p, depth_mm=np.zeros((2, 240, 320), np.uint16))),
        ("utd_broken.npz", lambda p: p.write_bytes(b"PK garbage")),
    ],
)
def test_bad_reference_file_names_the_file(tmp_path, name, writer):
    writer(tmp_path / name)
    with pytest.raises(RposeError, match=name.split(".")[0]) as info:
        load_reference_frames(tmp_path)
    assert isinstance(info.value, DataFormatError)


# -- the benchmark ----------------------------------------------------------------------
def test_benchmark_is_registered_and_targets():
    from rposelib.benchmarks import BENCHMARKS, realism

    assert BENCHMARKS["realism"] is realism
    wt = realism.within_target
    assert wt("band_zero", 0.01, 0.029) and not wt("band_zero", 0.01, 0.031)
    assert wt("band_zero", 0.5, 0.74) and not wt("band_zero", 0.5, 0.76)
    assert wt("body_noise_mm", 12.0, 8.1) and not wt("body_noise_mm", 12.0, 7.9)
    assert wt("width_chest_m", 0.40, 0.43) and not wt("width_chest_m", 0.40, 0.45)
    assert wt("flying", math.nan, 0.1) is None
    assert realism.sensor_of(ITOP_XTION) == "xtion"
    assert realism.sensor_of(PANOPTIC_KINECT2) == "kinect_v2"
    with pytest.raises(RposeError):
        realism.sensor_of(ITOP_XTION.scaled(0.5))


def test_benchmark_says_where_it_looked_when_the_folder_is_missing(tmp_path, monkeypatch):
    from rposelib.benchmarks import realism

    monkeypatch.setattr(realism, "PRESETS", {"itop": None})
    out = realism.run(quick=True, real=tmp_path / "absent", frames=2)
    assert f"looked for {tmp_path / 'absent'}" in out
    assert "| statistic | itop (2) |" in out
    assert "| Head |" in out


def test_frames_are_grouped_by_their_device():
    from rposelib.benchmarks import realism
    from rposelib.synth import make_frame

    # the realistic ITOP-like preset records its device per frame; the first world does not
    first = make_frame("itop", 0, 0)
    assert "device" not in first.meta
    assert realism.sensor_of_frame(first) == "xtion"
    seen = {realism.sensor_of_frame(make_frame("itop_v2", 0, i)) for i in range(12)}
    assert seen == {"xtion", "kinect_v1"}
    assert realism.sensor_of_frame(make_frame("panoptic_v2", 0, 0)) == "kinect_v2"
    odd = make_frame("itop_v2", 0, 0)
    odd.meta["device"] = "lidar"
    with pytest.raises(RposeError, match="'lidar'"):
        realism.sensor_of_frame(odd)


def test_a_preset_of_two_devices_gets_a_column_for_each(tmp_path, monkeypatch):
    from rposelib.benchmarks import realism

    widths = {"xtion": 0.55, "kinect_v1": 0.45}
    sensors = ["xtion", "kinect_v1", "xtion", "xtion"]

    def fake(name, n, detector, seed=realism.SEED):
        rows = [dict.fromkeys(realism.ROWS, math.nan) | {"people": 1.0} for _ in sensors]
        for r, s in zip(rows, sensors, strict=True):
            r["width_chest_m"] = widths[s]
        kps = [np.zeros((1, NUM_JOINTS, 3), np.float32) for _ in sensors]
        return rows, kps, list(sensors)

    monkeypatch.setattr(realism, "PRESETS", {"itop_v2": None})
    monkeypatch.setattr(realism, "measure_preset", fake)
    out = realism.run(quick=True, real=tmp_path / "absent", frames=4)
    header = next(line for line in out.splitlines() if line.startswith("| statistic |"))
    assert "itop_v2/xtion (3) |" in header and "itop_v2/kinect_v1 (1) |" in header
    assert header.index("itop_v2/xtion") < header.index("itop_v2/kinect_v1")
    chest = next(line for line in out.splitlines() if "at the chest" in line)
    assert "| 0.550 m | 0.450 m |" in chest
