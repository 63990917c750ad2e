"""RealSense recordings and live cameras, without hardware.

Recordings are written by librealsense itself (a software device with its
recorder attached, :mod:`rposelib.testing.realsense`) and played back by
:mod:`rposelib.datasets.realsense`; the live path is tested where no camera
is connected (this machine).
"""

import sys

import numpy as np
import pytest

pytest.importorskip("pyrealsense2")

from rposelib.camera import ITOP_XTION, Camera  # noqa: E402
from rposelib.datasets import realsense as rsmod  # noqa: E402
from rposelib.datasets.inspect import format_summary, inspect_path  # noqa: E402
from rposelib.datasets.realsense import (  # noqa: E402
    NoCameraError,
    RealSenseRecording,
    load_pyrealsense2,
    open_live,
    read_realsense,
)
from rposelib.errors import ConfigError, DataFormatError, RposeError, ValueRangeError  # noqa: E402
from rposelib.testing.layouts import simple_frames  # noqa: E402
from rposelib.testing.realsense import write_realsense_recording  # noqa: E402

CAMERA = ITOP_XTION.scaled(0.25)  # 80x60, fx = 71.4275: small and fast
N = 7


@pytest.fixture(scope="module")
def frames():
    return simple_frames(N, CAMERA, 1, seed=5)


@pytest.fixture(scope="module")
def recording(frames, tmp_path_factory):
    return write_realsense_recording(frames, tmp_path_factory.mktemp("rs") / "walk.db3", fps=15)


def test_round_trip_every_frame_in_order(frames, recording):
    got = list(read_realsense(recording))
    assert len(got) == N
    assert [f.meta["index"] for f in got] == list(range(N))
    assert [f.meta["frame_number"] for f in got] == list(range(N))
    stamps = np.array([f.meta["timestamp_ms"] for f in got])
    assert np.all(np.diff(stamps) > 0)
    np.testing.assert_allclose(stamps, np.arange(N) * 1000.0 / 15, atol=1e-3)
    for want, f in zip(frames, got, strict=True):
        assert f.depth.dtype == np.float32 and f.depth.shape == CAMERA.shape
        np.testing.assert_allclose(f.depth, want.depth, atol=0.0005 + 1e-6)
        assert np.array_equal(f.depth > 0, want.depth > 0)
        assert f.people == []
        assert f.meta["source"] == "realsense" and f.meta["camera_source"] == "recording"
        assert f.meta["path"] == str(recording)
        assert f.meta["depth_units_m"] == pytest.approx(0.001, rel=1e-6)
    cam = got[0].camera
    for key in ("fx", "fy", "cx", "cy"):
        assert getattr(cam, key) == pytest.approx(getattr(CAMERA, key), rel=1e-6)
    assert (cam.width, cam.height) == (CAMERA.width, CAMERA.height)
    assert cam.name.startswith("realsense")


def test_recording_header_and_repeatable_iteration(recording):
    rec = RealSenseRecording(recording)
    assert rec.frame_count == N and rec.fps == 15
    assert rec.depth_scale == pytest.approx(0.001, rel=1e-6)
    assert rec.distortion == {"model": "none", "coeffs": [0.0] * 5}
    assert rec.streams == ["Depth 80x60 z16 @15"]
    assert rec.format.startswith("rosbag2")
    first = [f.meta["frame_number"] for f in rec]
    again = [f.meta["frame_number"] for f in rec.frames(max_frames=3)]
    assert first == list(range(N)) and again == [0, 1, 2]
    assert rec.report["frames_read"] == 3


def test_depth_scale_and_zero_readings(tmp_path):
    rng = np.random.default_rng(1)
    depths = [rng.uniform(0.3, 6.0, CAMERA.shape).astype(np.float32) for _ in range(3)]
    depths[1][:10, :20] = 0.0
    path = write_realsense_recording(depths, tmp_path / "fine", CAMERA, depth_scale=0.0001)
    assert path == tmp_path / "fine.db3" and path.is_file()
    got = list(read_realsense(path))
    assert len(got) == 3
    for want, f in zip(depths, got, strict=True):
        np.testing.assert_allclose(f.depth, want, atol=0.00005 + 1e-6)
    assert np.all(got[1].depth[:10, :20] == 0)
    assert got[0].meta["depth_units_m"] == pytest.approx(0.0001, rel=1e-6)
    # an explicit scale overrides what the file says
    scaled = next(read_realsense(path, depth_scale=0.001))
    np.testing.assert_allclose(scaled.depth, got[0].depth * 10, rtol=1e-5)


def test_writer_asked_for_bag_writes_db3(frames, tmp_path):
    path = write_realsense_recording(frames[:2], tmp_path / "clip.bag")
    assert path.suffix == ".db3" and path.is_file()
    assert not (tmp_path / "clip.bag").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.db3"]  # no temp file left
    assert len(list(read_realsense(path))) == 2


def test_writer_refuses_bad_depth(tmp_path):
    with pytest.raises(ValueRangeError, match="beyond z16"):
        write_realsense_recording([np.full(CAMERA.shape, 70.0)], tmp_path / "x.db3", CAMERA)
    with pytest.raises(RposeError, match="expected"):
        write_realsense_recording([np.zeros((3, 3))], tmp_path / "x.db3", CAMERA)
    with pytest.raises(ValueRangeError, match="camera is required"):
        write_realsense_recording([np.zeros(CAMERA.shape)], tmp_path / "x.db3")
    assert not (tmp_path / "x.db3").exists()


def test_missing_file(tmp_path):
    with pytest.raises(DataFormatError, match="no such file"):
        read_realsense(tmp_path / "nope.db3")


@pytest.mark.parametrize("name", ["garbage.db3", "garbage.bag", "empty.db3"])
def test_not_a_recording(tmp_path, name):
    path = tmp_path / name
    data = b"" if name.startswith("empty") else np.random.default_rng(2).bytes(4096)
    path.write_bytes(data)
    with pytest.raises(DataFormatError, match="not a RealSense recording") as err:
        read_realsense(path)
    assert str(path) in str(err.value)


def test_truncated_recording(recording, tmp_path):
    data = recording.read_bytes()
    path = tmp_path / "half.db3"
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DataFormatError, match="corrupt or truncated") as err:
        list(read_realsense(path))
    assert str(path) in str(err.value)


def test_recording_under_the_wrong_name(recording, tmp_path):
    path = tmp_path / "walk.bag"
    path.write_bytes(recording.read_bytes())
    with pytest.raises(DataFormatError, match=r"rename it to walk\.db3"):
        read_realsense(path)


def test_playback_ending_short_of_the_index_raises(recording, monkeypatch):
    # librealsense stops silently where a .db3 is damaged; the index count catches it
    monkeypatch.setattr(rsmod, "_db3_depth_count", lambda path, index: N + 2)
    got = []
    with pytest.raises(DataFormatError, match=f"after {N} of the {N + 2} depth frames"):
        for f in read_realsense(recording):
            got.append(f)
    assert len(got) == N


def _software_recording(path, stream, fmt, bpp):
    """A recording of one non-depth or non-z16 stream, through librealsense directly."""
    rs = load_pyrealsense2()
    dev = rs.software_device()
    sensor = dev.add_sensor("Other")
    intr = rs.intrinsics()
    intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy = 8, 6, 5.0, 5.0, 3.5, 2.5
    vs = rs.video_stream()
    vs.type, vs.fmt, vs.bpp, vs.index, vs.uid = stream, fmt, bpp, 0, 0
    vs.width, vs.height, vs.fps, vs.intrinsics = 8, 6, 30, intr
    prof = sensor.add_video_stream(vs).as_video_stream_profile()
    rec = rs.recorder(str(path), dev)
    sensor.open(prof)
    sensor.start(lambda f: None)
    frame = rs.software_video_frame()
    frame.pixels = np.zeros((6, 8 * bpp), np.uint8)
    frame.stride, frame.bpp, frame.timestamp, frame.frame_number = 8 * bpp, bpp, 0.0, 0
    frame.domain, frame.profile = rs.timestamp_domain.hardware_clock, prof
    sensor.on_video_frame(frame)
    sensor.stop()
    sensor.close()
    del rec


def test_no_depth_stream_and_not_z16(tmp_path):
    rs = load_pyrealsense2()
    colour = tmp_path / "colour.db3"
    _software_recording(colour, rs.stream.color, rs.format.rgb8, 3)
    with pytest.raises(DataFormatError, match="no depth stream; it holds"):
        read_realsense(colour)
    y16 = tmp_path / "y16.db3"
    _software_recording(y16, rs.stream.depth, rs.format.y16, 2)
    with pytest.raises(DataFormatError, match="expected z16"):
        read_realsense(y16)


def test_inspect_recording(recording, monkeypatch):
    s = inspect_path(recording, max_frames=3)
    assert s["frames"] == N and s["depth"]["frames_read"] == 3 and s["people"] == 0
    text = format_summary(s)
    assert "RealSense recording, rosbag2" in text and f"frames:        {N}" in text
    assert "recording:     15 fps nominal" in text and "depth units 0.001 m" in text
    # without an index count (as for .bag files) the depths are still thinned evenly
    monkeypatch.setattr(rsmod, "_db3_depth_count", lambda path, index: None)
    s = inspect_path(recording, max_frames=2)
    assert s["frames"] == N and s["depth"]["frames_read"] == 2


def test_open_live_without_a_camera():
    rs = load_pyrealsense2()
    if len(rs.context().query_devices()) > 0:
        pytest.skip("a RealSense camera is connected")
    with pytest.raises(NoCameraError, match="no RealSense camera is connected") as err:
        open_live(width=640, height=480)
    assert "rs-enumerate-devices" in str(err.value)
    assert isinstance(err.value, ConfigError)


def test_missing_pyrealsense2_says_how_to_install(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)  # import now raises ImportError
    with pytest.raises(ConfigError, match=r"pip install 'rposelib\[realsense\]'"):
        load_pyrealsense2()
    with pytest.raises(ConfigError, match="pyrealsense2"):
        open_live()
    path = tmp_path / "x.db3"
    path.write_bytes(b"SQLite format 3\x00" + bytes(100))
    with pytest.raises(ConfigError, match="realsense"):
        read_realsense(path)
    with pytest.raises(ConfigError, match="realsense"):
        write_realsense_recording([np.zeros((6, 8))], path, Camera(5, 5, 3, 2, 8, 6))
