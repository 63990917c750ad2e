"""Frame and Person: the one record every data source yields.

A :class:`Frame` is a depth image with its camera and the people in it; a
:class:`Person` holds one person's ground truth. Synthetic generators, dataset
readers and the pipeline all speak this type.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rposelib.camera import Camera
from rposelib.errors import ShapeError, ValueRangeError, describe_array
from rposelib.skeleton import NUM_JOINTS

__all__ = ["Person", "Frame", "sanitize_depth", "label_mask"]


@dataclass
class Person:
    """Ground truth of one person in a frame.

    Attributes:
        joints3d: (J, 3) float32 metres, camera frame (anatomical joint centres).
        joints2d: (J, 2) float32 pixels of the full frame (projection of joints3d).
        visible: (J,) bool, the joint is seen by the sensor (not occluded by
            another body or by the person's own body, and inside the image).
        mask: (H, W) bool instance mask of the pixels this person covers, or None.
        valid: (J,) bool, the joint has a ground-truth label at all (datasets
            mark low-confidence labels invalid); all True for synthetic people.
        person_id: an identifier stable within a sequence (-1 if unknown).
    """

    joints3d: np.ndarray
    joints2d: np.ndarray
    visible: np.ndarray
    mask: np.ndarray | None = None
    valid: np.ndarray | None = None
    person_id: int = -1

    def __post_init__(self) -> None:
        self.joints3d = _check(self.joints3d, (NUM_JOINTS, 3), np.float32, "joints3d")
        self.joints2d = _check(self.joints2d, (NUM_JOINTS, 2), np.float32, "joints2d")
        self.visible = _check(self.visible, (NUM_JOINTS,), bool, "visible")
        if self.valid is None:
            self.valid = np.ones(NUM_JOINTS, dtype=bool)
        self.valid = _check(self.valid, (NUM_JOINTS,), bool, "valid")
        if self.mask is not None:
            m = np.asarray(self.mask)
            if m.ndim != 2:
                raise ShapeError(f"Person.mask has {describe_array(m)}, expected (H, W) bool")
            self.mask = m.astype(bool, copy=False)


@dataclass
class Frame:
    """One depth frame with its camera and people.

    Attributes:
        depth: (H, W) float32 metres, 0 = no reading (never NaN).
        camera: the intrinsics; ``camera.shape == depth.shape``.
        people: ground-truth people (may be empty).
        meta: free-form provenance (source, frame id, preset, ...).
    """

    depth: np.ndarray
    camera: Camera
    people: list[Person] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        d = np.asarray(self.depth)
        if d.ndim != 2:
            raise ShapeError(f"Frame.depth has {describe_array(d)}, expected (H, W) float32 metres")
        if d.shape != self.camera.shape:
            raise ShapeError(
                f"Frame.depth has shape {d.shape} but camera {self.camera.name!r} expects "
                f"(H, W) = {self.camera.shape}"
            )
        if not np.issubdtype(d.dtype, np.floating):
            raise ShapeError(
                f"Frame.depth has dtype {d.dtype}, expected float32 metres "
                "(convert millimetre integers with rposelib.datasets.files)"
            )
        d = d.astype(np.float32, copy=False)
        if not np.all(np.isfinite(d)) or np.any(d < 0):
            raise ValueRangeError(
                "Frame.depth contains NaN, inf or negative values; expected metres >= 0 "
                "(0 = no reading); clean it with rposelib.frames.sanitize_depth"
            )
        self.depth = d
        for p in self.people:
            if p.mask is not None and p.mask.shape != d.shape:
                raise ShapeError(
                    f"Person.mask has shape {p.mask.shape}, expected the frame's {d.shape}"
                )

    @property
    def num_people(self) -> int:
        return len(self.people)

    def joints3d(self) -> np.ndarray:
        """(P, J, 3) float32 metres, camera frame."""
        return _stack([p.joints3d for p in self.people], (NUM_JOINTS, 3), np.float32)

    def joints2d(self) -> np.ndarray:
        """(P, J, 2) float32 pixels."""
        return _stack([p.joints2d for p in self.people], (NUM_JOINTS, 2), np.float32)

    def visible(self) -> np.ndarray:
        """(P, J) bool."""
        return _stack([p.visible for p in self.people], (NUM_JOINTS,), bool)

    def valid(self) -> np.ndarray:
        """(P, J) bool."""
        return _stack([p.valid for p in self.people], (NUM_JOINTS,), bool)

    def instance_map(self) -> np.ndarray:
        """(H, W) int16 map: person index + 1 where a mask covers a pixel, 0 elsewhere."""
        out = np.zeros(self.depth.shape, dtype=np.int16)
        for i, p in enumerate(self.people):
            if p.mask is not None:
                out[p.mask] = i + 1
        return out


def sanitize_depth(depth: np.ndarray) -> tuple[np.ndarray, int]:
    """Turn NaN, inf and negative readings into 0 (no reading).

    Args:
        depth: (H, W) float array, metres.

    Returns:
        The cleaned (H, W) float32 copy and the number of pixels that were changed.
    """
    d = np.array(depth, dtype=np.float32, copy=True)
    bad = ~np.isfinite(d) | (d < 0)
    n = int(bad.sum())
    d[bad] = 0.0
    return d, n


def _check(a: Any, shape: tuple[int, ...], dtype: Any, name: str) -> np.ndarray:
    arr = np.asarray(a)
    if arr.shape != shape:
        raise ShapeError(f"Person.{name} has {describe_array(arr)}, expected shape {shape}")
    if dtype is bool:
        if arr.dtype != bool:
            raise ShapeError(f"Person.{name} has dtype {arr.dtype}, expected bool")
        return arr
    arr = arr.astype(dtype, copy=False)
    if not np.all(np.isfinite(arr)):
        raise ValueRangeError(f"Person.{name} contains NaN or inf; expected finite values")
    return arr


def _stack(items: list[np.ndarray], shape: tuple[int, ...], dtype: Any) -> np.ndarray:
    if not items:
        return np.zeros((0, *shape), dtype=dtype)
    return np.stack(items).astype(dtype, copy=False)


def label_mask(frame: Frame, label: str = "self") -> np.ndarray:
    """Which ground-truth joints are labelled for 2D training and scoring.

    Args:
        frame: a frame with people.
        label: the rule (the 2D targets of :mod:`rposelib.pose2d.targets` use
            ``"self"`` by default, the 2D metric scores ``"visible"`` joints):

            - ``"visible"``: valid and visible (the paper's wording);
            - ``"self"``: valid and either visible or hidden only by the
              person's own body (the pixel the joint projects to shows the
              same person, from the instance masks); joints hidden by other
              people or objects are not labelled. Without masks a
              single-person frame falls back to ``"valid"`` (no one else can
              hide a joint) and a multi-person frame to ``"visible"``;
            - ``"valid"``: every joint with a label, occluded ones too.

    Returns:
        (P, J) bool.
    """
    if label == "visible":
        return frame.valid() & frame.visible()
    if label == "valid":
        return frame.valid()
    if label == "self":
        valid, visible = frame.valid(), frame.visible()
        if any(p.mask is None for p in frame.people):
            return valid if frame.num_people <= 1 else valid & visible
        inst = frame.instance_map()
        h, w = inst.shape
        uv = np.floor(frame.joints2d() + 0.5).astype(np.int64)
        inside = (uv[..., 0] >= 0) & (uv[..., 0] < w) & (uv[..., 1] >= 0) & (uv[..., 1] < h)
        owner = inst[np.clip(uv[..., 1], 0, h - 1), np.clip(uv[..., 0], 0, w - 1)]
        own = inside & (owner == np.arange(1, frame.num_people + 1)[:, None])
        return valid & (visible | own)
    raise ValueRangeError(f"label must be 'visible', 'self' or 'valid', got {label!r}")
