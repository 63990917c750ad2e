"""UTD-MHAD reader (rposelib.datasets.utd): layout, conventions, lag, bad files, inspect.

Every test but the last two writes its own fixtures in the release's MAT-file
layout (rposelib.testing.layouts.write_utd_*); the last two compare against the
real files of ``../shared/real/`` and skip when that folder is absent.
"""

from __future__ import annotations

import pickle
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from rposelib.camera import ITOP_XTION
from rposelib.cli import main
from rposelib.datasets.inspect import inspect_path
from rposelib.datasets.shards import frames_from_spec
from rposelib.datasets.utd import (
    ITOP_FROM_SDK,
    SDK_JOINT_NAMES,
    SDK_TO_ITOP,
    UTD_ACTIONS,
    UTDDataset,
    flip_depth,
    parse_utd_name,
    read_utd_depth,
    utd_partner,
)
from rposelib.errors import DataFormatError, RposeError, ValueRangeError
from rposelib.skeleton import JOINT_INDEX, JOINT_NAMES
from rposelib.testing.layouts import (
    simple_frames,
    write_mat5,
    write_utd_arrays,
    write_utd_sequence,
)

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "real"
H, W = 240, 320


def _raw_sequence(T: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Raw (mirrored) arrays: a box of readings per frame, a random SDK skeleton (float32 values).

    Depth frame t holds 2000 + 10 t mm in its box; skeleton frame t has every Z = 2 + 0.01 t
    (markers for the lag test).
    """
    rng = np.random.default_rng(seed)
    d = np.zeros((H, W, T), np.uint16)
    s = np.zeros((20, 3, T), np.float64)
    for t in range(T):
        u0 = 40 + 7 * t
        d[60:180, u0 : u0 + 30, t] = 2000 + 10 * t
        xy = rng.uniform(-0.5, 0.5, size=(20, 2)).astype(np.float32)
        s[:, :2, t] = xy
        s[:, 2, t] = np.float32(2.0 + 0.01 * t)
    return d, s


# -- the mapping -----------------------------------------------------------------------------
def test_joint_mapping_follows_the_named_rule():
    special = {"Head": "head", "Neck": "shoulder_center", "Torso": "spine"}
    for name in JOINT_NAMES:
        side = {"R": "right", "L": "left"}.get(name.split("_")[0])
        part = name.split("_")[-1].lower()
        part = {"foot": "ankle"}.get(part, part)  # Feet = ankle, Hands = hand
        want = special.get(name, f"{side}_{part}")
        assert ITOP_FROM_SDK[name] == want
        assert SDK_JOINT_NAMES[SDK_TO_ITOP[JOINT_INDEX[name]]] == want
    assert len(SDK_JOINT_NAMES) == 20 and len(set(SDK_TO_ITOP.tolist())) == 15
    assert len(UTD_ACTIONS) == 27
    assert parse_utd_name("a12_s3_t4_depth.mat") == (12, 3, 4, "depth")
    assert parse_utd_name("a1_s1_t1_rgb.avi") is None


def test_raw_arrays_map_by_name_axes_and_lag(tmp_path):
    T = 5
    d, s = _raw_sequence(T)
    write_utd_arrays(tmp_path, d, s, action=3, subject=2, trial=4)
    ds = UTDDataset.from_folder(tmp_path)
    assert len(ds) == T - 1
    for i in range(len(ds)):
        f = ds[i]
        p = f.people[0]
        # the one-frame lag: frame i = depth frame i + 1 with skeleton frame i
        assert f.meta["depth_frame"] == i + 1 and f.meta["skeleton_frame"] == i
        assert np.unique(f.depth[f.depth > 0]).tolist() == [np.float32((2000 + 10 * (i + 1)) / 1e3)]
        np.testing.assert_array_equal(p.joints3d[:, 2], np.float32(2.0 + 0.01 * i))
        # axes: (x, y, z) = (-X, -Y, Z) of the joint of the same name
        for name in ("Head", "Neck", "Torso", "R_Hand", "L_Foot", "R_Shoulder"):
            X, Y, Z = s[SDK_JOINT_NAMES.index(ITOP_FROM_SDK[name]), :, i]
            np.testing.assert_array_equal(p.joints3d[JOINT_INDEX[name]], np.float32([-X, -Y, Z]))
        # depth: out[:, u] = raw[:, 320 - u]
        np.testing.assert_array_equal(f.depth[:, 1:], d[:, :0:-1, i + 1] / np.float32(1000))
        assert not f.depth[:, 0].any()
        uv, _ = ITOP_XTION.project(p.joints3d)
        np.testing.assert_allclose(p.joints2d, uv, atol=1e-4)
        assert np.array_equal(p.mask, f.depth > 0) and p.valid.all() and p.person_id == 2
        assert f.meta["source"] == "utd_mhad" and f.meta["id"] == f"a3_s2_t4:{i + 1}"
        assert (f.meta["action"], f.meta["subject"], f.meta["trial"]) == (3, 2, 4)
    rep = ds.report["skipped"]
    assert rep["first depth frame of each sequence (no skeleton: the tracker lags one frame)"] == 1
    assert rep["last skeleton frame of each sequence (its depth frame would be frame T)"] == 1


def test_flip_keeps_depth_and_joints_together(tmp_path):
    """A joint drawn where the Kinect SDK projects it stays on its pixel after the reader's flip."""
    T = 3
    f_sdk = ITOP_XTION.fx
    d = np.zeros((H, W, T), np.uint16)
    s = np.zeros((20, 3, T), np.float64)
    s[:, 2, :] = 2.5
    s[:, 0, :] = np.linspace(-0.8, 0.8, 20)[:, None]  # person's joints spread left-right
    for t in range(1, T):
        for j in range(20):
            u_raw = int(round(160 + f_sdk * s[j, 0, t - 1] / 2.5))  # SDK mapping, mirrored image
            d[120, u_raw, t] = 2500
    write_utd_arrays(tmp_path, d, s)
    for f in UTDDataset.from_folder(tmp_path):
        p = f.people[0]
        u = np.rint(p.joints2d[:, 0]).astype(int)
        assert (f.depth[120, u] == np.float32(2.5)).all()
        # a joint on the raw (mirrored) image's right, SDK X > 0, ends on the image's left
        sdk_x = s[SDK_TO_ITOP, 0, f.meta["skeleton_frame"]]
        assert ((p.joints2d[:, 0] < 160) == (sdk_x > 0)).all()
    assert flip_depth(flip_depth(d[:, :, 1]))[:, 1:].tolist() == d[:, 1:, 1].tolist()


def test_round_trip_and_real_mat_layout(tmp_path):
    frames = simple_frames(4, ITOP_XTION, 1, seed=5)
    dpath, spath = write_utd_sequence(frames, tmp_path, action=27, subject=8, trial=3)
    assert (dpath.name, spath.name) == ("a27_s8_t3_depth.mat", "a27_s8_t3_skeleton.mat")
    # the release's layout: MATLAB 5, class double, depth stored as uint16, skeleton as double
    for path, key, stored, T in ((dpath, "d_depth", 4, 5), (spath, "d_skel", 9, 5)):
        b = path.read_bytes()
        assert b.startswith(b"MATLAB 5.0 MAT-file, Platform: PCWIN64") and b[124:128] == b"\0\x01IM"
        assert struct.unpack("<I", b[128:132])[0] == 15  # miCOMPRESSED
        inner = zlib.decompress(b[136:])
        assert inner[8:24] == struct.pack("<IIII", 6, 8, 6, 0)  # array flags: class double
        ((name, shape, cls),) = scipy.io.whosmat(path)
        assert name == key and cls == "double" and shape[-1] == T
        sub = inner[24 + 8 + 16 + 16 :]
        assert struct.unpack("<I", sub[:4])[0] == stored
    assert scipy.io.loadmat(dpath)["d_depth"].dtype == np.uint16
    assert scipy.io.loadmat(spath)["d_skel"].dtype == np.float64
    ds = UTDDataset.from_file(spath)
    assert len(ds) == 4
    for f, g in zip(frames, ds, strict=True):
        want = np.rint(f.depth * 1000.0) / 1000.0
        want[:, 0] = 0.0
        np.testing.assert_allclose(g.depth, want, atol=1e-6)
        np.testing.assert_array_equal(g.people[0].joints3d, f.people[0].joints3d)
        np.testing.assert_allclose(g.people[0].joints2d, f.people[0].joints2d, atol=2e-3)
    # cheap accessors, subsets, pickling
    np.testing.assert_array_equal(ds.joints3d(), np.stack([f.joints3d()[0] for f in frames]))
    sub = ds[[3, 1]]
    assert len(sub) == 2 and sub[0].meta["depth_frame"] == 4 and sub[-1].meta["id"] == "a27_s8_t3:2"
    again = pickle.loads(pickle.dumps(ds))
    assert np.array_equal(again[2].depth, ds[2].depth)
    with pytest.raises(IndexError):
        ds[4]


def test_folder_layout_filters_and_partners(tmp_path):
    T = 3
    d, s = _raw_sequence(T)
    for a, subj in ((1, 1), (1, 2), (5, 3), (5, 4)):
        write_utd_arrays(tmp_path / "tmp", d, s, a, subj, 1)
    for p in sorted((tmp_path / "tmp").iterdir()):  # the release's Depth/ and Skeleton/ folders
        kind = "Depth" if p.name.endswith("_depth.mat") else "Skeleton"
        (tmp_path / kind).mkdir(exist_ok=True)
        p.rename(tmp_path / kind / p.name)
    ds = UTDDataset.from_folder(tmp_path)
    assert len(ds) == 4 * (T - 1) and ds.sequence_keys() == [
        (1, 1, 1),
        (1, 2, 1),
        (5, 3, 1),
        (5, 4, 1),
    ]
    ds = UTDDataset.from_folder(tmp_path, subjects=[2, 3])
    assert sorted(set(ds.subjects().tolist())) == [2, 3]
    ds = UTDDataset.from_folder(tmp_path, actions=[5], subjects=[4])
    assert ds.sequence_keys() == [(5, 4, 1)] and ds.report["sequences_filtered_out"] == 3
    assert utd_partner(tmp_path / "Depth" / "a5_s4_t1_depth.mat").parent.name == "Skeleton"
    with pytest.raises(ValueRangeError, match=r"subjects must be in 1\.\.8, got \[9\]"):
        UTDDataset.from_folder(tmp_path, subjects=[9])
    with pytest.raises(DataFormatError, match="none of its 4 UTD-MHAD sequences"):
        UTDDataset.from_folder(tmp_path, actions=[2])
    frames = frames_from_spec(tmp_path)
    assert len(frames) == 8 and frames[0].meta["dataset"] == "utd_mhad"


# -- bad files -----------------------------------------------------------------------------------
def _write_bad(tmp_path, case):
    T = 3
    d, s = _raw_sequence(T)
    kw = {}
    if case == "missing depth key":
        kw["depth_key"] = "depth"
    elif case == "missing skeleton key":
        kw["skeleton_key"] = "skel"
    elif case == "depth shape":
        d = np.zeros((240, 321, T), np.uint16)
    elif case == "depth single frame":
        d, s = d[:, :, :1], s[:, :, :1]
    elif case == "skeleton shape":
        s = s[:15]
    elif case == "depth dtype":
        d = d.astype(np.float64) / 1000.0  # metres, not whole millimetres
    elif case == "skeleton dtype":
        s = np.rint(s * 1000).astype(np.int32)
    elif case == "mismatched T":
        s = np.concatenate([s, s[:, :, -1:]], axis=2)
    dp, sp = write_utd_arrays(tmp_path, d, s, **kw)
    if case == "zero-byte depth":
        dp.write_bytes(b"")
    elif case == "zero-byte skeleton":
        sp.write_bytes(b"")
    elif case == "truncated depth":
        dp.write_bytes(dp.read_bytes()[:300])
    elif case == "hdf5 depth":
        dp.write_bytes(b"MATLAB 7.3 MAT-file, Platform: GLNXA64".ljust(512, b" "))
    elif case == "depth without skeleton":
        sp.unlink()
    return dp, sp


BAD = {
    "missing depth key": ("a1_s1_t1_depth.mat", r"missing key 'd_depth'; found keys \['depth'\]"),
    "missing skeleton key": (
        "a1_s1_t1_skeleton.mat",
        r"missing key 'd_skel'; found keys \['skel'\]",
    ),
    "depth shape": (
        "a1_s1_t1_depth.mat",
        r"\[d_depth\]: has shape \(240, 321, 3\).*expected \(240, 320, T\)",
    ),
    "depth single frame": (
        "a1_s1_t1_depth.mat",
        r"\[d_depth\]: has shape \(240, 320\) \(a single frame\)",
    ),
    "skeleton shape": (
        "a1_s1_t1_skeleton.mat",
        r"\[d_skel\]: has shape \(15, 3, 3\).*expected \(20, 3, T\)",
    ),
    "depth dtype": (
        "a1_s1_t1_depth.mat",
        r"\[d_depth\]: has dtype float64; expected uint16 millimetres",
    ),
    "skeleton dtype": ("a1_s1_t1_skeleton.mat", r"\[d_skel\]: has dtype int32; expected float"),
    "mismatched T": ("a1_s1_t1_skeleton.mat", r"\[d_depth\] has 3 frames but .*\[d_skel\] has 4"),
    "zero-byte depth": ("a1_s1_t1_depth.mat", r"empty file \(0 bytes\); expected a MATLAB 5"),
    "zero-byte skeleton": ("a1_s1_t1_skeleton.mat", r"empty file \(0 bytes\); expected a MATLAB 5"),
    "truncated depth": ("a1_s1_t1_depth.mat", r"truncated \(300 bytes"),
    "hdf5 depth": ("a1_s1_t1_depth.mat", r"MATLAB 7.3 \(HDF5\)"),
    "depth without skeleton": (
        "a1_s1_t1_depth.mat",
        r"skeleton file a1_s1_t1_skeleton.mat is missing",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_files_raise_naming_file_key_and_expectation(tmp_path, case):
    name, pattern = BAD[case]
    dp, sp = _write_bad(tmp_path, case)
    with pytest.raises(RposeError, match=pattern) as info:
        UTDDataset.from_folder(tmp_path)
    assert isinstance(info.value, DataFormatError) and name in str(info.value)
    if case != "depth without skeleton":  # the same error when the pair is given directly
        with pytest.raises(DataFormatError, match=pattern):
            UTDDataset.from_pair(dp, sp)
    else:
        with pytest.raises(
            DataFormatError, match="its skeleton file a1_s1_t1_skeleton.mat is missing"
        ):
            UTDDataset.from_file(dp)


def test_unpaired_files_are_skipped_on_request_and_bad_joints_marked(tmp_path):
    d, s = _raw_sequence(4)
    s[SDK_JOINT_NAMES.index("left_hand"), :, 1] = 0.0  # the SDK's untracked joint
    s[SDK_JOINT_NAMES.index("head"), 0, 2] = np.nan
    write_utd_arrays(tmp_path, d, s, 1, 1, 1)
    write_utd_arrays(tmp_path, d, s, 2, 1, 1)[1].unlink()
    with pytest.raises(DataFormatError, match="a2_s1_t1_depth.mat: its skeleton file"):
        UTDDataset.from_folder(tmp_path)
    ds = UTDDataset.from_folder(tmp_path, strict=False)
    assert len(ds) == 3
    assert ds.report["skipped"]["depth files without their skeleton file"] == 1
    assert ds.report["skipped"]["joints not finite or Z <= 0 (marked not valid)"] == 2
    p1, p2 = ds[1].people[0], ds[2].people[0]
    assert not p1.valid[JOINT_INDEX["L_Hand"]] and p1.valid.sum() == 14
    assert not p2.valid[JOINT_INDEX["Head"]] and not p2.visible[JOINT_INDEX["Head"]]
    assert np.isfinite(p2.joints3d).all() and (p2.joints3d[JOINT_INDEX["Head"]] == 0).all()
    d2 = tmp_path / "a1_s1_t1_depth.mat"
    d2.write_bytes(d2.read_bytes()[:200])
    with pytest.raises(DataFormatError, match="a1_s1_t1_depth.mat: truncated"):
        read_utd_depth(d2)


# -- rpose inspect -------------------------------------------------------------------------------
def test_rpose_inspect_folder_and_file(tmp_path, capsys):
    frames = simple_frames(3, ITOP_XTION, 1, seed=2)
    dp, sp = write_utd_sequence(frames, tmp_path, 4, 2, 1)
    write_utd_sequence(frames[:2], tmp_path, 5, 3, 2)
    assert main(["inspect", str(tmp_path)]) == 0  # rposelib.cli.main is `rpose`
    out = capsys.readouterr().out
    assert "layout:        UTD-MHAD (Kinect v1)" in out and "frames:        5" in out
    assert "sequences:     2 (actions 4-5, subjects 2-3, trials 1-2)" in out
    assert "valid joints:  75 of 75 (100.0%)" in out and "camera:        itop_xtion" in out
    assert "2  first depth frame of each sequence" in out
    assert main(["inspect", str(dp)]) == 0
    out = capsys.readouterr().out
    assert "frames:        3" in out and "a4_s2_t1_skeleton.mat" in out
    assert inspect_path(sp)["frames"] == 3


# -- the real files (skipped without ../shared/real) ------------------------------------------
def _need_real(*names: str) -> None:
    missing = [n for n in names if not (REAL / n).exists()]
    if missing:
        pytest.skip(f"real UTD-MHAD reference files absent: {[str(REAL / n) for n in missing]}")


def test_reader_matches_the_mapped_reference_frames():
    _need_real(
        "utd_original/a1_s1_t1_depth.mat",
        "utd_original/a27_s2_t1_skeleton.mat",
        "utd_mhad_s1-4.npz",
    )
    ds = UTDDataset.from_folder(REAL / "utd_original")
    pos = {fid: i for i, fid in enumerate(ds.ids)}
    with np.load(REAL / "utd_mhad_s1-4.npz") as z:
        ref_ids, depth_mm, joints = z["frame"], z["depth_mm"], z["joints3d"]
    matched, d_err, j_err = 0, 0.0, 0.0
    for k, fid in enumerate(ref_ids):
        if str(fid) not in pos:
            continue
        f = ds[pos[str(fid)]]
        matched += 1
        np.testing.assert_array_equal(f.depth, depth_mm[k].astype(np.float32) / np.float32(1000))
        d_err = max(d_err, float(np.abs(f.depth - depth_mm[k] / 1000.0).max()))
        j_err = max(j_err, float(np.abs(f.people[0].joints3d - joints[k]).max()))
    assert matched == 19  # a1_s1_t1 and a27_s2_t1 frames of the reference set
    assert d_err < 1e-6 and j_err < 1e-3, (d_err, j_err)


def test_writer_reproduces_the_real_file_layout(tmp_path):
    _need_real("utd_original/a1_s1_t1_depth.mat", "utd_original/a1_s1_t1_skeleton.mat")
    for kind, key in (("depth", "d_depth"), ("skeleton", "d_skel")):
        real = (REAL / "utd_original" / f"a1_s1_t1_{kind}.mat").read_bytes()
        arr = scipy.io.loadmat(REAL / "utd_original" / f"a1_s1_t1_{kind}.mat")[key]
        created = real[:116].decode("ascii").rstrip().split("Created on: ")[1]
        ours = write_mat5(tmp_path / f"{kind}.mat", {key: arr}, created=created).read_bytes()
        assert ours[: 136 - 4] == real[: 136 - 4]  # header and the compressed element's type
        assert zlib.decompress(ours[136:]) == zlib.decompress(real[136:])  # same bytes inside
