"""Single depth files: .npy (mm / m), .mat (key depth), 16-bit PNG; explicit or checked units."""

import numpy as np
import pytest
import scipy.io
from hypothesis import given, settings
from hypothesis import strategies as st

from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2, Camera
from rposelib.datasets.files import read_depth_file
from rposelib.errors import DataFormatError
from rposelib.testing.layouts import (
    simple_frames,
    write_depth_mat,
    write_depth_npy,
    write_depth_png,
)


@pytest.fixture(scope="module")
def itop_depth():
    return simple_frames(1, ITOP_XTION, 1, seed=3)[0].depth


def _mm(depth):
    return np.rint(depth * 1000.0).astype(np.float32) / np.float32(1000.0)


def test_npy_uint16_mm_auto(tmp_path, itop_depth):
    p = write_depth_npy(tmp_path / "f.npy", itop_depth, units="mm")
    assert np.load(p).dtype == np.uint16
    f = read_depth_file(p)
    assert f.camera == ITOP_XTION and f.depth.dtype == np.float32
    np.testing.assert_array_equal(f.depth, _mm(itop_depth))
    assert f.meta["units"] == "mm" and "integer" in f.meta["units_decision"]
    assert "chosen by image size" in f.meta["camera_source"]


def test_npy_float_metres_auto_and_explicit(tmp_path, itop_depth):
    p = write_depth_npy(tmp_path / "f.npy", itop_depth, units="m")
    f = read_depth_file(p, camera="itop")
    np.testing.assert_array_equal(f.depth, itop_depth)
    assert f.meta["units"] == "m" and f.meta["camera_source"] == "given"
    g = read_depth_file(p, units="m", camera=ITOP_XTION)
    np.testing.assert_array_equal(g.depth, itop_depth)


def test_float_millimetres_need_explicit_units(tmp_path, itop_depth):
    p = tmp_path / "mmfloat.npy"
    np.save(p, (itop_depth * 1000).astype(np.float32))
    with pytest.raises(DataFormatError, match="ambiguous.*units='mm'"):
        read_depth_file(p)
    f = read_depth_file(p, units="mm")
    np.testing.assert_allclose(f.depth, itop_depth, atol=1e-6)


def test_integer_in_metres_is_refused(tmp_path, itop_depth):
    p = write_depth_npy(tmp_path / "f.npy", itop_depth, units="mm")
    with pytest.raises(DataFormatError, match="integer dtype uint16 but units='m'"):
        read_depth_file(p, units="m")


def test_mat_key_depth_metres(tmp_path):
    d = simple_frames(1, PANOPTIC_KINECT2, 2, seed=4)[0].depth
    p = write_depth_mat(tmp_path / "depth_02_000000000001.mat", d)
    f = read_depth_file(p)
    assert f.camera == PANOPTIC_KINECT2
    np.testing.assert_array_equal(f.depth, d)
    q = tmp_path / "other.mat"
    scipy.io.savemat(q, {"img": d})
    with pytest.raises(DataFormatError, match=r"missing key 'depth'; found keys \['img'\]"):
        read_depth_file(q)
    assert read_depth_file(q, key="img").depth.shape == (424, 512)


def test_png_16bit_mm(tmp_path, itop_depth):
    p = write_depth_png(tmp_path / "f.png", itop_depth)
    f = read_depth_file(p)
    np.testing.assert_array_equal(f.depth, _mm(itop_depth))
    with pytest.raises(DataFormatError, match="holds millimetres"):
        read_depth_file(p, units="m")


def test_8bit_png_is_not_depth(tmp_path):
    import cv2

    p = tmp_path / "gray.png"
    cv2.imwrite(str(p), np.zeros((240, 320), np.uint8))
    with pytest.raises(DataFormatError, match="16-bit"):
        read_depth_file(p)


def test_shape_and_camera_errors(tmp_path):
    p = tmp_path / "odd.npy"
    np.save(p, np.full((10, 12), 1500, np.uint16))
    with pytest.raises(DataFormatError, match=r"shape \(10, 12\) and no camera"):
        read_depth_file(p)
    cam = Camera(10.0, 10.0, 6.0, 5.0, 12, 10, "tiny")
    assert read_depth_file(p, camera=cam).camera == cam
    with pytest.raises(DataFormatError, match="expects"):
        read_depth_file(p, camera="itop")
    q = tmp_path / "vol.npy"
    np.save(q, np.ones((2, 240, 320), np.uint16))
    with pytest.raises(DataFormatError, match="expected a 2D"):
        read_depth_file(q)
    r = tmp_path / "x.tiff"
    r.write_bytes(b"")
    with pytest.raises(DataFormatError, match="unknown depth file suffix"):
        read_depth_file(r)
    with pytest.raises(DataFormatError, match="no such file"):
        read_depth_file(tmp_path / "nope.npy")
    bad = tmp_path / "bad.npy"
    bad.write_bytes(b"not numpy")
    with pytest.raises(DataFormatError, match="not a readable .npy"):
        read_depth_file(bad)


def test_nan_and_negative_are_zeroed_and_reported(tmp_path, itop_depth):
    d = itop_depth.copy()
    d[0, :3] = np.nan
    d[1, 0] = -1.0
    p = tmp_path / "nan.npy"
    np.save(p, d)
    f = read_depth_file(p)
    assert f.depth[0, 0] == 0 and f.depth[1, 0] == 0 and np.isfinite(f.depth).all()
    assert f.meta["report"]["pixels_sanitized"] == 4
    assert sum(f.meta["report"]["skipped"].values()) == 4


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_uint16_round_trip_is_exact(seed):
    import tempfile
    from pathlib import Path

    rng = np.random.default_rng(seed)
    mm = rng.integers(0, 65535, size=(8, 6), dtype=np.uint16)
    cam = Camera(5.0, 5.0, 2.5, 3.5, 6, 8)
    with tempfile.TemporaryDirectory() as t:
        p = Path(t) / "d.npy"
        np.save(p, mm)
        f = read_depth_file(p, camera=cam)
    np.testing.assert_array_equal(f.depth, mm.astype(np.float32) / np.float32(1000.0))
