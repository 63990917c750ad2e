"""Training targets of the bottom-up 2D detector: confidence maps and PAFs.

The network sees a *canvas* (the depth frame resized by the detector's input
scale, maybe cropped or augmented) and answers on a grid ``stride`` times
coarser. Cell ``(x, y)`` of the grid is centred on canvas pixel
``(x * stride + (stride - 1) / 2, y * stride + (stride - 1) / 2)``;
:func:`canvas_to_grid` and :func:`grid_to_canvas` are the two directions of
that map, and both the targets and the decoder (:mod:`rposelib.pose2d.grouping`)
use them, so the two agree to a fraction of a pixel.

Targets (OpenPose's, Cao et al. 2017, as used by the paper's RPM / MPM / HG):

- **Confidence maps** ``(J + 1, h, w)``: channel ``j`` is the maximum over
  people of ``exp(-d² / 2σ²)`` around joint ``j``; the last channel is the
  background, ``1 - max_j(channel j)``.
- **Part affinity fields** ``(2 L, h, w)``: for limb ``l = (a, b)`` the channels
  ``2l, 2l+1`` hold the unit vector from ``a`` to ``b`` at every cell within
  ``paf_width`` cells of the segment (and between its ends); where several
  people's limbs overlap the vectors are averaged.

**Which joints get a peak.** The paper's 2D detector is trained on *visible*
landmarks; occluded ones are left to the limb prior. A bottom-up grouping,
though, needs connected chains: a hand can only join its person through its
elbow. We therefore use the rule ``label="self"`` by default
(:func:`rposelib.frames.label_mask`): a joint gets a peak when it is ``valid``
(has a label), inside the grid, and either ``visible`` or hidden *only by its
own body* (the pixel it projects to shows the same person, e.g. an elbow
behind its own forearm). Joints hidden by
another person or by an object get no peak, so they stay "missed" for the
limb prior as in the paper. ``label="visible"`` (strict) and
``label="valid"`` (every labelled joint) are available for experiments. A
limb's PAF is drawn only when both its ends are labelled. The 2D metric
(:mod:`rposelib.metrics.pose2d`) scores *visible* joints; predictions on other
ground-truth joints are "don't care".

Everything is vectorised over frames, people, joints and limbs (no Python loop
over pixels, joints or limbs). **The readable version**, one joint's confidence
map and one limb's PAF written person by person from the definitions above, is
in notebook ``notebooks/01_2d_pose_training.ipynb`` (section 2, "From
scratch"), which checks both against :func:`make_targets`;
``tests/test_nb01_readable.py`` checks the same on other frames.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rposelib.errors import ShapeError, ValueRangeError, describe_array
from rposelib.skeleton import LIMB_ARRAY, NUM_JOINTS, NUM_LIMBS

__all__ = [
    "canvas_to_grid",
    "grid_to_canvas",
    "pad_people",
    "confidence_maps",
    "part_affinity_fields",
    "make_targets",
]


def canvas_to_grid(uv: np.ndarray, stride: float) -> np.ndarray:
    """Canvas pixel coordinates -> output-grid coordinates.

    Args:
        uv: (..., 2) pixel coordinates of the network input (u along the width).
        stride: the network's output stride (canvas pixels per grid cell).

    Returns:
        (..., 2) float grid coordinates, ``(u - (stride - 1) / 2) / stride``.
    """
    return (np.asarray(uv, dtype=np.float64) - (stride - 1.0) / 2.0) / stride


def grid_to_canvas(xy: np.ndarray, stride: float) -> np.ndarray:
    """Output-grid coordinates -> canvas pixel coordinates (inverse of :func:`canvas_to_grid`)."""
    return np.asarray(xy, dtype=np.float64) * stride + (stride - 1.0) / 2.0


def pad_people(
    joints: Sequence[np.ndarray], labelled: Sequence[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Stack per-frame people arrays into one padded batch.

    Args:
        joints: B arrays (P_i, J, 2) of pixel coordinates.
        labelled: B arrays (P_i, J) bool.

    Returns:
        ``(joints (B, P, J, 2) float64, labelled (B, P, J) bool)`` with
        ``P = max P_i`` (at least 1); padding people are unlabelled.
    """
    if len(joints) != len(labelled):
        raise ShapeError(f"got {len(joints)} joint arrays but {len(labelled)} label arrays")
    b = len(joints)
    p = max([1] + [int(np.asarray(j).shape[0]) for j in joints])
    out = np.zeros((b, p, NUM_JOINTS, 2), dtype=np.float64)
    lab = np.zeros((b, p, NUM_JOINTS), dtype=bool)
    for i, (jo, la) in enumerate(zip(joints, labelled, strict=True)):
        jo = np.asarray(jo, dtype=np.float64)
        la = np.asarray(la, dtype=bool)
        if jo.ndim != 3 or jo.shape[1:] != (NUM_JOINTS, 2) or la.shape != jo.shape[:2]:
            raise ShapeError(
                f"frame {i}: joints {describe_array(jo)} / labels {describe_array(la)}, "
                f"expected (P, {NUM_JOINTS}, 2) and (P, {NUM_JOINTS})"
            )
        out[i, : len(jo)] = jo
        lab[i, : len(jo)] = la
    return out, lab


def _check_batch(joints: np.ndarray, labelled: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    joints = np.asarray(joints, dtype=np.float64)
    labelled = np.asarray(labelled, dtype=bool)
    if joints.ndim != 4 or joints.shape[2:] != (NUM_JOINTS, 2):
        raise ShapeError(
            f"joints has {describe_array(joints)}, expected (B, P, {NUM_JOINTS}, 2) pixels"
        )
    if labelled.shape != joints.shape[:3]:
        raise ShapeError(
            f"labelled has {describe_array(labelled)}, expected (B, P, J) = {joints.shape[:3]}"
        )
    if not np.all(np.isfinite(joints[labelled])):
        raise ValueRangeError("labelled joints contain NaN or inf coordinates")
    return joints, labelled


def confidence_maps(
    grid_xy: np.ndarray,
    labelled: np.ndarray,
    shape: tuple[int, int],
    sigma: float = 1.0,
) -> np.ndarray:
    """Gaussian confidence maps plus a background channel.

    Args:
        grid_xy: (B, P, J, 2) joint positions in grid coordinates.
        labelled: (B, P, J) bool, which joints get a peak.
        shape: grid ``(h, w)``.
        sigma: Gaussian standard deviation in grid cells.

    Returns:
        (B, J + 1, h, w) float32 in [0, 1]; the last channel is the background.
    """
    if sigma <= 0:
        raise ValueRangeError(f"sigma must be > 0 grid cells, got {sigma}")
    h, w = int(shape[0]), int(shape[1])
    b, p, j, _ = grid_xy.shape
    xs = np.arange(w, dtype=np.float32)
    ys = np.arange(h, dtype=np.float32)
    gx = grid_xy[..., 0].astype(np.float32)
    gy = grid_xy[..., 1].astype(np.float32)
    inv = np.float32(-0.5 / sigma**2)
    # separable Gaussian: (B, P, J, w) and (B, P, J, h)
    ex = np.exp(inv * (xs - gx[..., None]) ** 2)
    ey = np.exp(inv * (ys - gy[..., None]) ** 2)
    ex *= labelled[..., None]
    maps = np.einsum("bpjy,bpjx->bpjyx", ey, ex, optimize=False)
    heat = maps.max(axis=1) if p > 0 else np.zeros((b, j, h, w), np.float32)
    out = np.empty((b, j + 1, h, w), dtype=np.float32)
    out[:, :j] = heat
    out[:, j] = 1.0 - heat.max(axis=1)
    return out


def part_affinity_fields(
    grid_xy: np.ndarray,
    labelled: np.ndarray,
    shape: tuple[int, int],
    paf_width: float = 1.0,
) -> np.ndarray:
    """Part affinity fields of every limb in :data:`rposelib.skeleton.LIMBS`.

    Args:
        grid_xy: (B, P, J, 2) joint positions in grid coordinates.
        labelled: (B, P, J) bool; a limb is drawn when both ends are labelled.
        shape: grid ``(h, w)``.
        paf_width: half-width of the field around the segment, grid cells.

    Returns:
        (B, 2 L, h, w) float32: channels ``2l, 2l+1`` are the (x, y) components
        of limb ``l``'s unit vector, averaged where people overlap.
    """
    if paf_width <= 0:
        raise ValueRangeError(f"paf_width must be > 0 grid cells, got {paf_width}")
    h, w = int(shape[0]), int(shape[1])
    b, p = grid_xy.shape[:2]
    a = grid_xy[:, :, LIMB_ARRAY[:, 0]].astype(np.float32)  # (B, P, L, 2)
    e = grid_xy[:, :, LIMB_ARRAY[:, 1]].astype(np.float32)
    on = labelled[:, :, LIMB_ARRAY[:, 0]] & labelled[:, :, LIMB_ARRAY[:, 1]]
    vec = e - a
    length = np.linalg.norm(vec, axis=-1)  # (B, P, L)
    on &= length > 1e-6
    unit = vec / np.maximum(length, 1e-6)[..., None]
    xs = np.arange(w, dtype=np.float32)
    ys = np.arange(h, dtype=np.float32)
    # offsets of every cell from the limb start: (B, P, L, h, w)
    dx = xs[None, None, None, None, :] - a[..., 0, None, None]
    dy = ys[None, None, None, :, None] - a[..., 1, None, None]
    along = dx * unit[..., 0, None, None] + dy * unit[..., 1, None, None]
    across = np.abs(dx * unit[..., 1, None, None] - dy * unit[..., 0, None, None])
    inside = (
        (along >= -paf_width)
        & (along <= length[..., None, None] + paf_width)
        & (across <= paf_width)
        & on[..., None, None]
    )
    count = inside.sum(axis=1)  # (B, L, h, w)
    fx = np.einsum("bplyx,bpl->blyx", inside.astype(np.float32), unit[..., 0])
    fy = np.einsum("bplyx,bpl->blyx", inside.astype(np.float32), unit[..., 1])
    denom = np.maximum(count, 1).astype(np.float32)
    out = np.empty((b, 2 * NUM_LIMBS, h, w), dtype=np.float32)
    out[:, 0::2] = fx / denom
    out[:, 1::2] = fy / denom
    if p == 0:
        out[:] = 0.0
    return out


def make_targets(
    joints: np.ndarray,
    labelled: np.ndarray,
    shape: tuple[int, int],
    stride: float,
    sigma: float = 1.0,
    paf_width: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Confidence maps and PAFs for a batch of canvases.

    Args:
        joints: (B, P, J, 2) canvas pixel coordinates (pad with
            :func:`pad_people` for frames with different numbers of people).
        labelled: (B, P, J) bool, joints that get a peak (see the module docstring).
        shape: output grid ``(h, w)`` (the network's output size).
        stride: canvas pixels per grid cell.
        sigma: Gaussian standard deviation, grid cells.
        paf_width: PAF half-width, grid cells.

    Returns:
        ``heatmaps (B, J + 1, h, w) float32`` and ``pafs (B, 2 L, h, w) float32``.
        Joints more than half a cell outside the grid get no peak (and no limb).
    """
    joints, labelled = _check_batch(joints, labelled)
    if stride <= 0:
        raise ValueRangeError(f"stride must be > 0, got {stride}")
    h, w = int(shape[0]), int(shape[1])
    if h <= 0 or w <= 0:
        raise ValueRangeError(f"grid shape must be positive, got {shape}")
    g = canvas_to_grid(np.where(labelled[..., None], joints, 0.0), stride)
    margin = 0.5
    inside = (
        (g[..., 0] >= -margin)
        & (g[..., 0] <= w - 1 + margin)
        & (g[..., 1] >= -margin)
        & (g[..., 1] <= h - 1 + margin)
    )
    lab = labelled & inside
    heat = confidence_maps(g, lab, (h, w), sigma)
    # limbs may leave the grid partly: draw them when both ends are labelled
    # and inside the grid's neighbourhood
    pafs = part_affinity_fields(g, lab, (h, w), paf_width)
    return heat, pafs
