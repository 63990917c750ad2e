"""Pinhole depth cameras: projection, lifting and the two sensors of the paper.

Camera frame: OpenCV convention, x right, y down, z forward, metres. A pixel
``(u, v)`` is measured in the full frame, ``u`` along the width and ``v`` along
the height, with ``(0, 0)`` the centre of the top-left pixel.

Projection ``u = fx * x / z + cx``, ``v = fy * y / z + cy``; lifting is its
inverse given the depth ``z``: ``x = z * (u - cx) / fx``, ``y = z * (v - cy) / fy``
(the paper's ``x̄ = Z · K⁻¹ · (u, v, 1)ᵀ``).

Notebook 00 (``notebooks/00_depth_data_tour.ipynb``) writes :meth:`Camera.project`,
:meth:`Camera.lift` and :meth:`Camera.depth_to_points` out by hand in numpy (the
formulas above, and a ``meshgrid`` of every pixel for the point cloud) and checks them
against these methods.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from rposelib.errors import ShapeError, ValueRangeError, describe_array

__all__ = [
    "Camera",
    "FOCAL_RANGE",
    "SIZE_RANGE",
    "PRINCIPAL_MARGIN",
    "ITOP_XTION",
    "PANOPTIC_KINECT2",
    "PRESETS",
    "get_camera",
]

#: Accepted focal lengths, pixels (depth sensors have a few hundred).
FOCAL_RANGE = (1.0, 100_000.0)
#: Accepted image width and height, pixels.
SIZE_RANGE = (4, 16_384)
#: The principal point must lie within this many image sizes of the image.
PRINCIPAL_MARGIN = 2.0


@dataclass(frozen=True)
class Camera:
    """Intrinsics of a pinhole depth camera.

    Attributes:
        fx, fy: focal lengths, pixels, within :data:`FOCAL_RANGE` (1..100000).
        cx, cy: principal point, pixels, within :data:`PRINCIPAL_MARGIN` (2) image
            sizes of the image (``-2 W <= cx <= 3 W``).
        width, height: image size, pixels, within :data:`SIZE_RANGE` (4..16384).
        name: a label, e.g. the sensor.

    Raises:
        ValueRangeError: a value that is not a finite number or is outside those
            ranges (an absurd camera, e.g. fx = 1e-30, would make every lifted
            point nonsense).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    name: str = "camera"

    def __post_init__(self) -> None:
        for key in ("fx", "fy", "cx", "cy"):
            raw = getattr(self, key)
            if isinstance(raw, bool) or not isinstance(raw, (int, float, np.integer, np.floating)):
                raise ValueRangeError(
                    f"Camera.{key} must be a number of pixels, got {type(raw).__name__} {raw!r}"
                )
            v = float(raw)
            if not math.isfinite(v):
                raise ValueRangeError(f"Camera.{key} must be finite, got {v}")
        for key in ("width", "height"):
            raw = getattr(self, key)
            if isinstance(raw, bool) or not isinstance(raw, (int, float, np.integer, np.floating)):
                raise ValueRangeError(
                    f"Camera.{key} must be a whole number of pixels, got "
                    f"{type(raw).__name__} {raw!r}"
                )
        if not (math.isfinite(float(self.width)) and math.isfinite(float(self.height))):
            raise ValueRangeError(f"Camera size must be finite, got {self.width}x{self.height}")
        if int(self.width) != self.width or int(self.height) != self.height:
            raise ValueRangeError(
                f"Camera size must be whole pixels, got {self.width}x{self.height}"
            )
        lo, hi = SIZE_RANGE
        if not (lo <= self.width <= hi and lo <= self.height <= hi):
            raise ValueRangeError(
                f"Camera size must be positive and within {lo}..{hi} pixels per side, got "
                f"width={self.width}, height={self.height}"
            )
        flo, fhi = FOCAL_RANGE
        if not (flo <= self.fx <= fhi and flo <= self.fy <= fhi):
            raise ValueRangeError(
                f"Camera focal lengths must be > 0 pixels, within {flo:g}..{fhi:g} px (a real "
                f"depth sensor's is a few hundred), got fx={self.fx}, fy={self.fy}"
            )
        m = PRINCIPAL_MARGIN
        for key, size in (("cx", self.width), ("cy", self.height)):
            v = float(getattr(self, key))
            if not -m * size <= v <= (m + 1) * size:
                raise ValueRangeError(
                    f"Camera.{key} = {v} px is far outside a {self.width}x{self.height} image; "
                    f"expected the principal point within {m:g} image sizes of it "
                    f"({-m * size:g}..{(m + 1) * size:g} px, normally near the centre)"
                )
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    # -- matrices --------------------------------------------------------------
    @property
    def K(self) -> np.ndarray:  # noqa: N802 (the usual name)
        """(3, 3) float64 intrinsic matrix."""
        return np.array(
            [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]], dtype=np.float64
        )

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(height, width)`` as numpy lays out a depth frame."""
        return (self.height, self.width)

    def to_dict(self) -> dict:
        """Plain dict of the intrinsics (for JSON and checkpoints)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Camera:
        """Inverse of :meth:`to_dict`."""
        keys = ("fx", "fy", "cx", "cy", "width", "height")
        if not isinstance(d, dict):
            raise ValueRangeError(f"camera must be a dict with keys {keys}, got {type(d).__name__}")
        missing = [k for k in keys if k not in d]
        if missing:
            raise ValueRangeError(f"camera dict lacks keys {missing}; expected {keys}")
        return cls(**{k: d[k] for k in (*keys, "name") if k in d})

    def scaled(self, factor: float) -> Camera:
        """The same camera for an image resized by ``factor`` (pixel-centre convention)."""
        if not factor > 0:
            raise ValueRangeError(f"scale factor must be > 0, got {factor}")
        return Camera(
            self.fx * factor,
            self.fy * factor,
            (self.cx + 0.5) * factor - 0.5,
            (self.cy + 0.5) * factor - 0.5,
            round(self.width * factor),
            round(self.height * factor),
            self.name,
        )

    # -- projection --------------------------------------------------------------
    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project camera-frame points to pixels.

        Args:
            points: (..., 3) metres, camera frame; ``z`` must be > 0 and finite.

        Returns:
            uv: (..., 2) float32 pixels of the full frame.
            z: (...,) float32 metres.
        """
        p = _as_points(points, "points", 3)
        z = p[..., 2]
        if np.any(z <= 0):
            bad = int(np.sum(z <= 0))
            raise ValueRangeError(
                f"cannot project {bad} point(s) with z <= 0 (behind the camera); "
                "expected z > 0 metres"
            )
        u = self.fx * p[..., 0] / z + self.cx
        v = self.fy * p[..., 1] / z + self.cy
        return np.stack([u, v], axis=-1).astype(np.float32), z.astype(np.float32)

    def lift(self, uv: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Back-project pixels with their depth to camera-frame points.

        Args:
            uv: (..., 2) pixels of the full frame.
            z: (...,) depth along the optical axis, metres.

        Returns:
            (..., 3) float32 metres, camera frame.
        """
        uv = _as_points(uv, "uv", 2)
        z = np.asarray(z, dtype=np.float64)
        if z.shape != uv.shape[:-1]:
            raise ShapeError(
                f"z has shape {z.shape}, expected {uv.shape[:-1]} to match uv {uv.shape}"
            )
        if not np.all(np.isfinite(z)):
            raise ValueRangeError("z contains NaN or inf; expected finite depths in metres")
        x = z * (uv[..., 0] - self.cx) / self.fx
        y = z * (uv[..., 1] - self.cy) / self.fy
        return np.stack([x, y, z], axis=-1).astype(np.float32)

    def pixel_rays(self) -> np.ndarray:
        """(H, W, 3) float32 rays ``((u - cx)/fx, (v - cy)/fy, 1)`` for every pixel."""
        v, u = np.mgrid[0 : self.height, 0 : self.width].astype(np.float32)
        return np.stack(
            [(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones_like(u)], axis=-1
        )

    def depth_to_points(self, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Back-project every valid pixel of a depth frame.

        Args:
            depth: (H, W) float32 metres, 0 = no reading.

        Returns:
            points: (N, 3) float32 metres, camera frame, for the N valid pixels, in
                row-major pixel order (row by row, left to right).
            pixels: (N, 2) int64 ``(v, u)`` row/column of each point.

        The same cloud by hand, with a ``meshgrid`` of every pixel, is built in
        notebook 00 (section "A point cloud by hand") and checked against this method.
        """
        depth = np.asarray(depth)
        if depth.shape != self.shape:
            raise ShapeError(
                f"depth has {describe_array(depth)}, expected (H, W) = {self.shape} for {self.name}"
            )
        valid = depth > 0
        vv, uu = np.nonzero(valid)
        z = depth[vv, uu].astype(np.float32)
        pts = np.stack(
            [z * (uu - self.cx) / self.fx, z * (vv - self.cy) / self.fy, z], axis=-1
        ).astype(np.float32)
        return pts, np.stack([vv, uu], axis=-1)

    def contains(self, uv: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """(...,) bool: which pixels lie inside the image (with an optional margin)."""
        uv = np.asarray(uv)
        return (
            (uv[..., 0] >= -0.5 + margin)
            & (uv[..., 0] <= self.width - 0.5 - margin)
            & (uv[..., 1] >= -0.5 + margin)
            & (uv[..., 1] <= self.height - 0.5 - margin)
        )


def _as_points(a: np.ndarray, name: str, dim: int) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim < 1 or arr.shape[-1] != dim:
        raise ShapeError(f"{name} has {describe_array(np.asarray(a))}, expected (..., {dim})")
    if not np.all(np.isfinite(arr)):
        raise ValueRangeError(f"{name} contains NaN or inf; expected finite values")
    return arr


#: ITOP's Asus Xtion (320x240, f = 285.71 px, c = (160, 120)).
ITOP_XTION = Camera(285.71, 285.71, 160.0, 120.0, 320, 240, "itop_xtion")
#: CMU Panoptic's Kinect v2 depth camera (512x424), typical intrinsics.
PANOPTIC_KINECT2 = Camera(364.85, 364.85, 249.18, 202.52, 512, 424, "panoptic_kinect2")

PRESETS: dict[str, Camera] = {"itop": ITOP_XTION, "panoptic": PANOPTIC_KINECT2}


def get_camera(name: str) -> Camera:
    """Camera preset by name (``"itop"`` or ``"panoptic"``)."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueRangeError(
            f"unknown camera preset {name!r}; expected one of {sorted(PRESETS)}"
        ) from None
