"""Intel RealSense depth: recordings (``.bag`` / ``.db3``) and live cameras as frame sources.

Both sources yield :class:`rposelib.frames.Frame` objects (depth ``(H, W)``
float32 metres, ``0`` = no reading, no people), so a RealSense camera feeds the
pipeline like any dataset. They need the optional extra
``pip install 'rposelib[realsense]'`` (``pyrealsense2``); without it every
entry point raises :class:`~rposelib.errors.ConfigError` saying so.

Recording formats (what librealsense's playback reads, chosen by file name):

* ``.db3`` -- a rosbag2 recording in SQLite, the format the recorder of
  librealsense 2.59 writes (its recorder refuses any other name). The tables
  ``topics`` and ``messages`` hold one message per frame under a topic such
  as ``/device_0/sensor_0/Depth_0/image/data/compressedDepth`` (the depth
  payload is lossless), so the number of depth frames is known before
  playback (:attr:`RealSenseRecording.frame_count`).
* ``.bag`` -- a ROS 1 bag (``#ROSBAG V2.0`` header), what the RealSense
  Viewer and librealsense up to 2.5x wrote. librealsense 2.59 still plays
  them; their frame count is not read here (``frame_count`` is ``None``).

librealsense picks the reader by the name alone: a ``.db3`` recording renamed
``.bag`` (or anything else) fails, so :class:`RealSenseRecording` checks the
first bytes and says which name the file needs.

Playback is not real time (``playback.set_real_time(False)``, set before the
pipeline starts), so no frame is dropped however slowly frames are consumed,
and only the depth stream is enabled. Every depth frame is yielded once, in
recording order. The end of the recording is the playback status turning
``stopped`` with no frame left to deliver; for ``.db3`` files the number of
frames played is then checked against the file's index, so a recording that
is damaged in the middle (librealsense stops there silently) raises instead
of ending short.

Units and intrinsics:

* Depth must be ``z16`` (16-bit integers); metres = value × the depth units
  of the frame (``depth_frame.get_units()``, the recorded ``depth_units``
  option of the sensor, 0.001 m on most D400 cameras), or × ``depth_scale``
  when the caller gives one. ``0`` stays ``0`` (no reading).
* The camera is the depth stream profile's intrinsics: ``fx, fy`` = focal
  lengths, ``cx, cy`` = ``ppx, ppy``, pixels, same pixel convention as
  :mod:`rposelib.camera`. librealsense stores them as float32, so they match
  the values a camera reported to about 1e-7 relative. The distortion model
  and coefficients go into ``frame.meta["distortion"]``; :class:`Camera` is
  pinhole, so non-zero coefficients (rare for depth: D400 depth is rectified)
  are logged as ignored and counted in the report.
"""

from __future__ import annotations

import logging
import math
import re
import sqlite3
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from rposelib.camera import Camera
from rposelib.datasets.files import new_report, note_skip
from rposelib.errors import ConfigError, DataFormatError, RposeError, ValueRangeError
from rposelib.frames import Frame

__all__ = [
    "RECORDING_SUFFIXES",
    "INSTALL_HINT",
    "NoCameraError",
    "RealSenseError",
    "RealSenseRecording",
    "is_recording_path",
    "load_pyrealsense2",
    "open_live",
    "read_realsense",
]

log = logging.getLogger(__name__)

#: File suffixes librealsense plays back: rosbag2/SQLite (2.59's recorder) and ROS 1 bags.
RECORDING_SUFFIXES = (".db3", ".bag")
#: How to install the optional dependency.
INSTALL_HINT = "pip install 'rposelib[realsense]'"

_SQLITE_MAGIC = b"SQLite format 3\x00"
_ROSBAG1_MAGIC = b"#ROSBAG V2.0"
#: A rosbag2 depth image topic: /device_<d>/sensor_<s>/Depth_<index>/image/data[/...].
_DEPTH_TOPIC = re.compile(r"^/device_\d+/sensor_\d+/Depth_(\d+)/image/data(?:/.*)?$")
#: How long one wait for the next frame lasts before the playback status is checked.
_POLL_MS = 100


class RealSenseError(RposeError, RuntimeError):
    """A RealSense camera or librealsense failed while streaming."""


class NoCameraError(ConfigError):
    """No (matching) RealSense camera is connected."""


def load_pyrealsense2() -> Any:
    """The ``pyrealsense2`` module, or a :class:`ConfigError` saying how to install it."""
    try:
        # optional extra: imported on first use so rposelib works without librealsense
        import pyrealsense2 as rs
    except ImportError as exc:
        raise ConfigError(
            f"RealSense support needs pyrealsense2, which is not installed ({exc}); "
            f"install it with {INSTALL_HINT}"
        ) from exc
    return rs


def is_recording_path(path: str | Path) -> bool:
    """True if ``path`` has a RealSense recording suffix (``.db3`` or ``.bag``)."""
    return Path(path).suffix.lower() in RECORDING_SUFFIXES


# -- helpers shared by recordings and live cameras ------------------------------------------------
def _camera_from_profile(profile: Any, name: str) -> tuple[Camera, dict[str, Any]]:
    """Camera and distortion dict of a depth video stream profile."""
    intr = profile.as_video_stream_profile().get_intrinsics()
    cam = Camera(
        float(intr.fx),
        float(intr.fy),
        float(intr.ppx),
        float(intr.ppy),
        int(intr.width),
        int(intr.height),
        name,
    )
    model = str(intr.model).split(".")[-1]
    coeffs = [float(c) for c in intr.coeffs]
    return cam, {"model": model, "coeffs": coeffs}


def _device_label(rs: Any, device: Any) -> str:
    parts = ["realsense"]
    for info in (rs.camera_info.name, rs.camera_info.serial_number):
        if device.supports(info):
            parts.append(str(device.get_info(info)))
    return " ".join(parts)


def _sensor_depth_units(rs: Any, device: Any) -> float | None:
    """The ``depth_units`` option (metres per z16 unit) of the device's depth sensor, if any."""
    for sensor in device.query_sensors():
        if sensor.supports(rs.option.depth_units):
            value = float(sensor.get_option(rs.option.depth_units))
            if value > 0 and math.isfinite(value):
                return value
    return None


def _frame_units(depth_frame: Any, fallback: float | None, where: str) -> float:
    try:
        units = float(depth_frame.get_units())
    except RuntimeError:
        units = 0.0
    if not (units > 0 and math.isfinite(units)):
        if fallback is None:
            raise DataFormatError(
                f"{where}: the depth frames carry no depth units and the sensor has no "
                "depth_units option; pass depth_scale= (metres per z16 unit, e.g. 0.001)"
            )
        units = fallback
    return units


def _to_metres(depth_frame: Any, units: float, camera: Camera, where: str) -> np.ndarray:
    raw = np.asanyarray(depth_frame.get_data())
    if raw.shape != camera.shape or raw.dtype != np.uint16:
        raise DataFormatError(
            f"{where}: depth frame {depth_frame.get_frame_number()} has shape {raw.shape} "
            f"{raw.dtype}, expected {camera.shape} uint16 (z16) as its stream profile says"
        )
    return raw.astype(np.float32) * np.float32(units)


# -- recordings ---------------------------------------------------------------------------------
class RealSenseRecording:
    """A RealSense recording played back as depth frames.

    Opening reads the header only (streams, intrinsics, depth units); each
    iteration plays the file from the start, not in real time, and stops at
    its end.

    Args:
        path: a ``.db3`` (rosbag2/SQLite) or ``.bag`` (ROS 1) recording.
        depth_scale: metres per z16 unit, to override what the recording says
            (``None``: the frames' depth units).
        stall_timeout_s: how long playback may deliver nothing while still
            playing before :class:`RealSenseError` is raised.

    Attributes:
        path: the file.
        format: ``"rosbag2 (.db3, SQLite)"`` or ``"ROS 1 bag (.bag)"``.
        camera: intrinsics of the depth stream (``camera.shape`` = (H, W)).
        distortion: ``{"model": str, "coeffs": [5 floats]}`` of the depth stream.
        depth_scale: metres per z16 unit from the recorded ``depth_units``
            option (or the override), ``None`` if the recording lacks it.
        fps: the depth stream's nominal frame rate, frames per second.
        duration_s: length of the recording, seconds (librealsense's playback duration).
        frame_count: number of depth frames in the file's index (``.db3``), else ``None``.
        streams: descriptions of every stream in the file (e.g. ``"Depth(0) 640x480 Z16 @30"``).
        report: the reader report of the last complete or partial playback
            (:func:`rposelib.datasets.files.new_report`): ``frames_read``,
            ``frame_number_resets`` and skip reasons.

    Raises:
        ConfigError: pyrealsense2 is not installed.
        DataFormatError: missing file, not a recording (or under the wrong
            suffix), unreadable or truncated, no depth stream, depth not z16.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        depth_scale: float | None = None,
        stall_timeout_s: float = 10.0,
    ) -> None:
        self.path = Path(path)
        if depth_scale is not None and not (depth_scale > 0 and math.isfinite(depth_scale)):
            raise ValueRangeError(
                f"depth_scale must be a finite number > 0 metres per unit, got {depth_scale}"
            )
        self._given_scale = None if depth_scale is None else float(depth_scale)
        self.stall_timeout_s = float(stall_timeout_s)
        self.format = _check_recording_file(self.path)
        self._rs = load_pyrealsense2()
        rs = self._rs
        cfg, pipe = self._config()
        try:
            resolved = cfg.resolve(rs.pipeline_wrapper(pipe))
        except RuntimeError as exc:
            raise DataFormatError(
                f"{self.path}: librealsense cannot open it as a {self.format} recording "
                f"(corrupt or truncated?): {exc}"
            ) from exc
        device = resolved.get_device()
        profiles = list(resolved.get_streams())
        self.streams = [_describe_profile(p) for p in profiles]
        depth = [p for p in profiles if p.stream_type() == rs.stream.depth]
        if not depth:
            raise DataFormatError(
                f"{self.path}: the recording has no depth stream; it holds {self.streams or 'none'}"
            )
        prof = depth[0]
        if len(depth) > 1:
            log.info("%s: %d depth streams, reading %s", self.path, len(depth), self.streams[0])
        if prof.format() != rs.format.z16:
            raise DataFormatError(
                f"{self.path}: the depth stream is {_describe_profile(prof)}, expected z16 "
                "(16-bit depth units); other depth formats (disparity, y16) are not metric"
            )
        self._profile_key = (prof.stream_index(), prof.fps())
        self.fps = float(prof.fps())
        self.camera, self.distortion = _camera_from_profile(prof, _device_label(rs, device))
        recorded = _sensor_depth_units(rs, device)
        self.depth_scale = self._given_scale if self._given_scale is not None else recorded
        self.duration_s = float(device.as_playback().get_duration().total_seconds())
        self.frame_count = _db3_depth_count(self.path, prof.stream_index())
        self.report = new_report(self.path, frames_total=self.frame_count, frames_read=0)
        del resolved, device, pipe, cfg

    def _config(self) -> tuple[Any, Any]:
        rs = self._rs
        cfg = rs.config()
        cfg.enable_device_from_file(str(self.path), repeat_playback=False)
        return cfg, rs.pipeline()

    def __repr__(self) -> str:
        c = self.camera
        return (
            f"RealSenseRecording({str(self.path)!r}, {c.width}x{c.height} @ {self.fps:g} fps, "
            f"frames={self.frame_count})"
        )

    def __iter__(self) -> Iterator[Frame]:
        return self.frames()

    def frames(self, max_frames: int | None = None) -> Iterator[Frame]:
        """Play the recording and yield its depth frames, in order, each once.

        Args:
            max_frames: stop after this many frames (``None``: all of them).

        Yields:
            Frame with ``depth`` (H, W) float32 metres (0 = no reading), the
            recording's camera, no people, and ``meta`` = {source
            ``"realsense"``, path, index (0-based position), frame_number,
            timestamp_ms, timestamp_domain, depth_units_m, units
            ``"z16"``, units_decision, camera_source ``"recording"``, distortion}.

        Raises:
            DataFormatError: the file ends before its index says (``.db3``).
            RealSenseError: playback stalls (nothing for ``stall_timeout_s``).
        """
        if max_frames is not None and max_frames < 0:
            raise ValueRangeError(f"max_frames must be >= 0 or None, got {max_frames}")
        rs = self._rs
        where = str(self.path)
        report = new_report(self.path, frames_total=self.frame_count, frames_read=0)
        report["frame_number_resets"] = 0
        self.report = report
        if max_frames == 0:
            return
        if any(c != 0.0 for c in self.distortion["coeffs"]):
            log.warning(
                "%s: depth stream has %s distortion %s; the pinhole Camera ignores it",
                where,
                self.distortion["model"],
                self.distortion["coeffs"],
            )
        cfg, pipe = self._config()
        index, fps = self._profile_key
        c = self.camera
        cfg.enable_stream(rs.stream.depth, index, c.width, c.height, rs.format.z16, fps)
        try:
            resolved = cfg.resolve(rs.pipeline_wrapper(pipe))
            # set before start, so not even the first frames are paced or dropped
            resolved.get_device().as_playback().set_real_time(False)
            started = pipe.start(cfg)
        except RuntimeError as exc:
            raise DataFormatError(f"{where}: librealsense cannot play it back: {exc}") from exc
        playback = started.get_device().as_playback()
        playback.set_real_time(False)
        decision = (
            f"given depth_scale {self._given_scale:g} m per unit"
            if self._given_scale is not None
            else "depth units recorded with each frame (the sensor's depth_units option)"
        )
        n = 0
        last_number: int | None = None
        idle_ms = 0
        try:
            while max_frames is None or n < max_frames:
                stopped_before = playback.current_status() == rs.playback_status.stopped
                ok, frameset = pipe.try_wait_for_frames(_POLL_MS)
                if not ok:
                    if stopped_before:
                        break  # stopped, and nothing arrived since: the end of the file
                    idle_ms += _POLL_MS
                    if idle_ms >= 1000.0 * self.stall_timeout_s:
                        raise RealSenseError(
                            f"{where}: playback delivered no frame for {self.stall_timeout_s:g} s "
                            f"after {n} frame(s) while still {playback.current_status()}"
                        )
                    continue
                idle_ms = 0
                df = frameset.get_depth_frame()
                if not df:
                    note_skip(report, "framesets without a depth frame")
                    continue
                number = int(df.get_frame_number())
                if last_number is not None and number <= last_number:
                    report["frame_number_resets"] += 1
                last_number = number
                units = (
                    self._given_scale
                    if self._given_scale is not None
                    else _frame_units(df, self.depth_scale, where)
                )
                depth = _to_metres(df, units, c, where)
                meta = {
                    "source": "realsense",
                    "path": where,
                    "format": self.format,
                    "index": n,
                    "frame_number": number,
                    "timestamp_ms": float(df.get_timestamp()),
                    "timestamp_domain": str(df.get_frame_timestamp_domain()).split(".")[-1],
                    "depth_units_m": units,
                    "units": "z16",
                    "units_decision": decision,
                    "camera_source": "recording",
                    "distortion": self.distortion,
                }
                del df, frameset  # hand the frame back to librealsense before yielding
                n += 1
                report["frames_read"] = n
                yield Frame(depth=depth, camera=c, people=[], meta=meta)
        finally:
            pipe.stop()
        if max_frames is None and self.frame_count is not None and n < self.frame_count:
            raise DataFormatError(
                f"{where}: playback ended after {n} of the {self.frame_count} depth frames the "
                "file's index lists; the recording is damaged"
            )
        if report["frame_number_resets"]:
            log.info("%s: frame numbers went back %d time(s)", where, report["frame_number_resets"])

    def read_all(self) -> list[Frame]:
        """Every frame of the recording, as a list (see :meth:`frames`)."""
        return list(self.frames())


def read_realsense(
    path: str | Path, *, max_frames: int | None = None, depth_scale: float | None = None
) -> Iterator[Frame]:
    """Depth frames of a RealSense recording (``.db3`` or ``.bag``), in order.

    The file is opened (and checked) when this is called, before the first
    frame is asked for.

    Args:
        path: the recording.
        max_frames: stop after this many frames (``None``: every frame).
        depth_scale: metres per z16 unit, overriding the recording's depth units.

    Returns:
        An iterator of Frame (depth (H, W) float32 metres, the recording's
        camera, no people; ``meta`` as in :meth:`RealSenseRecording.frames`).

    Raises:
        ConfigError: pyrealsense2 is not installed.
        DataFormatError: see :class:`RealSenseRecording`.
    """
    return RealSenseRecording(path, depth_scale=depth_scale).frames(max_frames)


def _check_recording_file(path: Path) -> str:
    """The recording format of ``path`` from its first bytes, or a DataFormatError."""
    if not path.exists():
        raise DataFormatError(f"{path}: no such file (expected a RealSense .db3 or .bag recording)")
    if not path.is_file():
        raise DataFormatError(f"{path}: not a file (expected a RealSense .db3 or .bag recording)")
    with open(path, "rb") as fh:
        head = fh.read(len(_SQLITE_MAGIC))
    suffix = path.suffix.lower()
    if head.startswith(_SQLITE_MAGIC):
        if suffix != ".db3":
            raise DataFormatError(
                f"{path}: is a rosbag2 (SQLite) recording, which librealsense plays only "
                f"under a .db3 name; rename it to {path.with_suffix('.db3').name}"
            )
        return "rosbag2 (.db3, SQLite)"
    if head.startswith(_ROSBAG1_MAGIC):
        if suffix != ".bag":
            raise DataFormatError(
                f"{path}: is a ROS 1 bag recording, which librealsense plays only under a "
                f".bag name; rename it to {path.with_suffix('.bag').name}"
            )
        return "ROS 1 bag (.bag)"
    raise DataFormatError(
        f"{path}: not a RealSense recording; expected a rosbag2 .db3 (SQLite, starts with "
        f"{_SQLITE_MAGIC[:15]!r}) or a ROS 1 .bag (starts with {_ROSBAG1_MAGIC!r}), "
        f"got first bytes {head!r}"
    )


def _db3_depth_count(path: Path, stream_index: int) -> int | None:
    """Depth messages of stream ``stream_index`` in a .db3 file's index, or None if unknown."""
    if path.suffix.lower() != ".db3":
        return None
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            topics = con.execute("SELECT id, name FROM topics").fetchall()
            ids = [
                i
                for i, name in topics
                if (m := _DEPTH_TOPIC.match(name)) and int(m[1]) == stream_index
            ]
            if len(ids) != 1:
                return None
            (count,) = con.execute(
                "SELECT COUNT(*) FROM messages WHERE topic_id = ?", ids
            ).fetchone()
        finally:
            con.close()
    except sqlite3.Error as exc:
        raise DataFormatError(f"{path}: its SQLite index cannot be read: {exc}") from exc
    return int(count)


def _describe_profile(p: Any) -> str:
    """``"Depth 640x480 z16 @30"`` for a stream profile."""
    fmt = str(p.format()).split(".")[-1]
    size = ""
    if p.is_video_stream_profile():
        v = p.as_video_stream_profile()
        size = f" {v.width()}x{v.height()}"
    return f"{p.stream_name()}{size} {fmt} @{p.fps()}"


# -- live cameras --------------------------------------------------------------------------------
def open_live(
    *,
    width: int | None = None,
    height: int | None = None,
    fps: int = 30,
    serial: str | None = None,
    timeout_s: float = 5.0,
    max_frames: int | None = None,
) -> Iterator[Frame]:
    """Stream depth frames from a connected RealSense camera.

    The camera is checked and started when this is called; frames come as
    the camera delivers them (real time: a slow consumer gets the newest
    frames, librealsense drops the others). Stop by closing the iterator
    (``it.close()``, or leaving the ``for`` loop and dropping it).

    Args:
        width, height: depth resolution, pixels (``None``: the camera's default).
        fps: frames per second the stream is asked for.
        serial: serial number of the camera to use (``None``: the first one).
        timeout_s: seconds to wait for each frame before :class:`RealSenseError`.
        max_frames: stop after this many frames (``None``: until closed).

    Returns:
        An iterator of Frame (depth (H, W) float32 metres, 0 = no reading; the
        stream's intrinsics; no people; ``meta`` = {source ``"realsense"``,
        serial, index, frame_number, timestamp_ms, timestamp_domain,
        depth_units_m, units ``"z16"``, units_decision, camera_source
        ``"device"``, distortion}).

    Raises:
        ConfigError: pyrealsense2 is not installed.
        NoCameraError: no RealSense camera is connected, or none with ``serial``.
        RealSenseError: the camera cannot stream that mode, or stops sending frames.
    """
    for key, value in (("width", width), ("height", height)):
        if value is not None and not (int(value) == value and value > 0):
            raise ValueRangeError(f"{key} must be a positive whole number of pixels, got {value}")
    if not (int(fps) == fps and fps > 0):
        raise ValueRangeError(f"fps must be a positive whole number, got {fps}")
    rs = load_pyrealsense2()
    devices = list(rs.context().query_devices())
    if not devices:
        raise NoCameraError(
            "no RealSense camera is connected (librealsense found no device); plug one into "
            "a USB 3 port and check that `rs-enumerate-devices` lists it"
        )
    serials = [
        str(d.get_info(rs.camera_info.serial_number))
        for d in devices
        if d.supports(rs.camera_info.serial_number)
    ]
    if serial is not None and str(serial) not in serials:
        raise NoCameraError(
            f"no RealSense camera with serial {serial!r} is connected; connected: {serials} "
            "(`rs-enumerate-devices` lists them)"
        )
    cfg = rs.config()
    if serial is not None:
        cfg.enable_device(str(serial))
    cfg.enable_stream(rs.stream.depth, int(width or 0), int(height or 0), rs.format.z16, int(fps))
    pipe = rs.pipeline()
    try:
        started = pipe.start(cfg)
    except RuntimeError as exc:
        mode = f"{width or 'any'}x{height or 'any'} z16 @ {fps} fps"
        raise RealSenseError(
            f"RealSense camera {serial or serials[:1]} cannot stream depth {mode}: {exc}"
        ) from exc
    return _live_frames(rs, pipe, started, timeout_s, max_frames)


def _live_frames(
    rs: Any, pipe: Any, started: Any, timeout_s: float, max_frames: int | None
) -> Iterator[Frame]:
    try:
        device = started.get_device()
        prof = started.get_stream(rs.stream.depth)
        camera, distortion = _camera_from_profile(prof, _device_label(rs, device))
        fallback = _sensor_depth_units(rs, device)
        serial = (
            str(device.get_info(rs.camera_info.serial_number))
            if device.supports(rs.camera_info.serial_number)
            else None
        )
        where = f"RealSense camera {serial}"
        n = 0
        while max_frames is None or n < max_frames:
            try:
                frameset = pipe.wait_for_frames(int(1000 * timeout_s))
            except RuntimeError as exc:
                raise RealSenseError(
                    f"{where}: no frame within {timeout_s:g} s after {n} frame(s): {exc}"
                ) from exc
            df = frameset.get_depth_frame()
            if not df:
                continue
            units = _frame_units(df, fallback, where)
            meta = {
                "source": "realsense",
                "serial": serial,
                "index": n,
                "frame_number": int(df.get_frame_number()),
                "timestamp_ms": float(df.get_timestamp()),
                "timestamp_domain": str(df.get_frame_timestamp_domain()).split(".")[-1],
                "depth_units_m": units,
                "units": "z16",
                "units_decision": "depth units of each frame (the camera's depth_units option)",
                "camera_source": "device",
                "distortion": distortion,
            }
            depth = _to_metres(df, units, camera, where)
            del df, frameset
            n += 1
            yield Frame(depth=depth, camera=camera, people=[], meta=meta)
    finally:
        pipe.stop()
