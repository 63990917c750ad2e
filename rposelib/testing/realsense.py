"""Write real RealSense recordings from depth arrays, without a camera.

:func:`write_realsense_recording` builds a librealsense *software device* (a
device whose frames come from Python), gives it one depth sensor with a
``z16`` stream of the given intrinsics and a read-only ``depth_units``
option, attaches librealsense's own recorder to it and pushes the frames
through the sensor. The result is a genuine recording that
:mod:`rposelib.datasets.realsense` (and the RealSense Viewer) plays back, so
the recording reader, ``rpose inspect`` and everything downstream can be
tested with known depth.

Format facts (pyrealsense2 2.59): the recorder writes rosbag2 in SQLite and
accepts only a file name ending in ``.db3`` (any other name raises), so a
requested ``x.bag`` is written as ``x.db3`` and that path is returned. Depth
is stored losslessly, so a round trip is exact up to the z16 quantisation of
``depth_scale`` (half a unit, 0.5 mm at the default 0.001 m); intrinsics are
stored as float32.
"""

from __future__ import annotations

import logging
import math
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from rposelib.camera import Camera
from rposelib.datasets.realsense import load_pyrealsense2
from rposelib.errors import ShapeError, ValueRangeError, describe_array
from rposelib.frames import Frame

__all__ = ["write_realsense_recording", "depth_to_z16"]

log = logging.getLogger(__name__)

#: Largest z16 value.
_Z16_MAX = np.iinfo(np.uint16).max


def depth_to_z16(depth: np.ndarray, depth_scale: float, shape: tuple[int, int]) -> np.ndarray:
    """Metres to z16 units (rounded), checked.

    Args:
        depth: (H, W) float metres, 0 = no reading; finite and >= 0.
        depth_scale: metres per unit.
        shape: the expected (H, W).

    Returns:
        (H, W) uint16 depth in units of ``depth_scale``.

    Raises:
        ShapeError: wrong shape or not floating point.
        ValueRangeError: NaN, inf, negative, or beyond ``65535 * depth_scale`` metres.
    """
    d = np.asarray(depth)
    if d.shape != tuple(shape):
        raise ShapeError(f"depth has {describe_array(d)}, expected (H, W) = {tuple(shape)}")
    if not np.issubdtype(d.dtype, np.floating):
        raise ShapeError(f"depth has {describe_array(d)}, expected float metres")
    if not np.all(np.isfinite(d)) or np.any(d < 0):
        raise ValueRangeError("depth contains NaN, inf or negative values; expected metres >= 0")
    units = np.rint(d.astype(np.float64) / depth_scale)
    if units.size and units.max() > _Z16_MAX:
        raise ValueRangeError(
            f"depth reaches {float(d.max()):.3f} m, beyond z16's {_Z16_MAX * depth_scale:.3f} m "
            f"at depth_scale {depth_scale:g} m per unit; use a larger depth_scale"
        )
    return units.astype(np.uint16)


def write_realsense_recording(
    frames_or_depths: Iterable[Frame | np.ndarray],
    path: str | Path,
    camera: Camera | None = None,
    *,
    fps: int = 30,
    depth_scale: float = 0.001,
) -> Path:
    """Record depth frames as a RealSense recording (rosbag2 ``.db3``).

    Frame ``i`` gets frame number ``i`` and timestamp ``i * 1000 / fps`` ms
    (hardware clock domain). The file is written under a temporary name in
    the same folder and moved into place once the recorder is closed, so
    ``path`` never holds a half-written recording; an existing file is replaced.

    Args:
        frames_or_depths: :class:`Frame` objects or (H, W) float arrays, metres
            (0 = no reading); at least one.
        path: where to write; a suffix other than ``.db3`` is replaced by
            ``.db3`` (the only name librealsense 2.59 records to).
        camera: the intrinsics (``camera.shape`` = (H, W)); ``None`` takes the
            first Frame's camera.
        fps: nominal frame rate of the stream, frames per second.
        depth_scale: metres per z16 unit, recorded as the ``depth_units`` option.

    Returns:
        The path of the recording written (suffix ``.db3``).

    Raises:
        ConfigError: pyrealsense2 is not installed.
        ShapeError, ValueRangeError: no frames, a depth of the wrong shape,
            NaN/negative depth, depth beyond the z16 range, bad fps or scale.
    """
    rs = load_pyrealsense2()
    if not (int(fps) == fps and fps > 0):
        raise ValueRangeError(f"fps must be a positive whole number, got {fps}")
    if not (depth_scale > 0 and math.isfinite(depth_scale)):
        raise ValueRangeError(f"depth_scale must be finite and > 0 metres, got {depth_scale}")
    items = list(frames_or_depths)
    if not items:
        raise ValueRangeError("write_realsense_recording needs at least one frame")
    if camera is None:
        if not isinstance(items[0], Frame):
            raise ValueRangeError("camera is required when depth arrays (not Frames) are given")
        camera = items[0].camera
    depths = [depth_to_z16(_depth_of(x), depth_scale, camera.shape) for x in items]
    out = Path(path)
    if out.suffix.lower() != ".db3":
        log.info("librealsense records only to .db3: writing %s", out.with_suffix(".db3"))
        out = out.with_suffix(".db3")
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=".db3", dir=out.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        _record(rs, tmp, depths, camera, int(fps), float(depth_scale))
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


def _depth_of(item: Frame | np.ndarray) -> np.ndarray:
    return item.depth if isinstance(item, Frame) else np.asarray(item)


def _record(
    rs: Any, path: Path, depths: list[np.ndarray], camera: Camera, fps: int, depth_scale: float
) -> None:
    """Push ``depths`` (z16) through a software device with a recorder attached.

    Everything librealsense holds lives in this function's frame, so the
    recorder (and with it the file) is closed when it returns.
    """
    device = rs.software_device()
    device.register_info(rs.camera_info.name, "rposelib software depth")
    device.register_info(rs.camera_info.serial_number, "rposelib-0")
    sensor = device.add_sensor("Depth")
    intr = rs.intrinsics()
    intr.width, intr.height = camera.width, camera.height
    intr.fx, intr.fy, intr.ppx, intr.ppy = camera.fx, camera.fy, camera.cx, camera.cy
    intr.model = rs.distortion.none
    intr.coeffs = [0.0] * 5
    stream = rs.video_stream()
    stream.type = rs.stream.depth
    stream.index = 0
    stream.uid = 0
    stream.width, stream.height = camera.width, camera.height
    stream.fps = fps
    stream.bpp = 2
    stream.fmt = rs.format.z16
    stream.intrinsics = intr
    profile = sensor.add_video_stream(stream).as_video_stream_profile()
    sensor.add_read_only_option(rs.option.depth_units, depth_scale)
    recorder = rs.recorder(str(path), device)
    sensor.open(profile)
    sensor.start(lambda frame: None)  # the recorder taps the sensor; nothing else listens
    try:
        for i, z16 in enumerate(depths):
            frame = rs.software_video_frame()
            frame.pixels = np.ascontiguousarray(z16)  # copied by librealsense
            frame.stride = 2 * camera.width
            frame.bpp = 2
            frame.timestamp = i * 1000.0 / fps
            frame.domain = rs.timestamp_domain.hardware_clock
            frame.frame_number = i
            frame.profile = profile
            frame.depth_units = depth_scale
            sensor.on_video_frame(frame)
    finally:
        sensor.stop()
        sensor.close()
        del recorder  # closing the recorder finishes the file
