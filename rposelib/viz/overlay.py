"""2D pictures: depth frames, skeletons, confidence maps and part affinity fields.

Matplotlib based (static, for notebooks and reports). Depth is colour-mapped
with missing readings (0) in black; people get the distinct colours of
:data:`rposelib.skeleton.PERSON_COLOURS`; ground truth is drawn solid,
predictions dashed.

Network maps live on a grid ``stride`` times coarser than the frame; cell
``(x, y)`` is centred on pixel ``(x * stride + (stride - 1) / 2, ...)`` (the
convention of :mod:`rposelib.pose2d.targets`), which is exactly how
``cv2.resize`` aligns pixel centres, so maps are resized to the frame with it.
PAFs have two channels per limb, ``2 l`` (x) and ``2 l + 1`` (y).

People tracked over time are coloured by their track id with
:func:`track_colour` (CSS, for plotly) / :func:`track_colour_bgr` (OpenCV), one
deterministic palette shared by the 3D viewer, the sequence browser and
:func:`overlay_image`, the fast OpenCV drawing meant for video frames.
"""

from __future__ import annotations

import colorsys
from collections.abc import Sequence

import cv2
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.colors import BoundaryNorm, ListedColormap

from rposelib.errors import ShapeError, ValueRangeError, describe_array
from rposelib.frames import Frame
from rposelib.skeleton import HEAD, JOINT_NAMES, LIMB_ARRAY, LIMB_NAMES, NUM_JOINTS, NUM_LIMBS
from rposelib.skeleton import PERSON_COLOURS as _PERSON_COLOURS

__all__ = [
    "colourize_depth",
    "draw_skeleton_2d",
    "inside_image",
    "clip_segments",
    "edge_markers",
    "plot_frame_2d",
    "plot_frames_grid",
    "resize_maps",
    "heatmap_overlay",
    "plot_heatmaps",
    "plot_pafs",
    "track_rgb",
    "track_colour",
    "track_colour_bgr",
    "track_id_array",
    "person_colour_bgr",
    "depth_to_bgr",
    "overlay_image",
]


def _depth(depth: np.ndarray) -> np.ndarray:
    d = np.asarray(depth)
    if d.ndim != 2:
        raise ShapeError(f"depth has {describe_array(d)}, expected (H, W) float32 metres")
    return d.astype(np.float32, copy=False)


def colourize_depth(
    depth: np.ndarray,
    vmin: float | None = None,
    vmax: float | None = None,
    cmap: str = "viridis",
) -> np.ndarray:
    """Colour-map a depth frame; pixels without a reading (0) are black.

    Args:
        depth: (H, W) float32 metres, 0 = no reading.
        vmin, vmax: depth range of the colour map, metres (default: 1st and
            99th percentile of the valid readings).
        cmap: matplotlib colour map name.

    Returns:
        (H, W, 3) float32 RGB in [0, 1].
    """
    d = _depth(depth)
    valid = d > 0
    if vmin is None or vmax is None:
        vals = d[valid]
        lo, hi = np.percentile(vals, [1, 99]) if vals.size else (0.0, 1.0)
        vmin = float(lo) if vmin is None else vmin
        vmax = float(hi) if vmax is None else vmax
    if not vmax > vmin:
        vmax = vmin + 1e-3
    t = np.clip((d - vmin) / (vmax - vmin), 0.0, 1.0)
    rgb = plt.get_cmap(cmap)(t)[..., :3].astype(np.float32)
    rgb[~valid] = 0.0
    return rgb


def _rgb(c) -> tuple[float, float, float]:
    a = np.asarray(c, dtype=np.float32).reshape(-1)[:3]
    return (float(a[0]), float(a[1]), float(a[2]))


def inside_image(uv: np.ndarray, image_shape: tuple[int, int]) -> np.ndarray:
    """Which pixel positions lie on the image (pixel centres at integers).

    Args:
        uv: (..., 2) pixels ``u, v``.
        image_shape: ``(H, W)`` of the image.

    Returns:
        (...,) bool, ``-0.5 <= u <= W - 0.5`` and ``-0.5 <= v <= H - 0.5`` (NaN is outside).
    """
    a = np.asarray(uv, dtype=np.float64)
    h, w = image_shape
    with np.errstate(invalid="ignore"):
        return (
            (a[..., 0] >= -0.5)
            & (a[..., 0] <= w - 0.5)
            & (a[..., 1] >= -0.5)
            & (a[..., 1] <= h - 0.5)
        )


def clip_segments(
    segments: np.ndarray, image_shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Clip 2D segments to the image rectangle (Liang-Barsky, vectorised).

    Args:
        segments: (S, 2, 2) pixels, ``segments[s] = [(u0, v0), (u1, v1)]``.
        image_shape: ``(H, W)``; the rectangle is ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``.

    Returns:
        clipped: (S', 2, 2) the parts of the segments that lie on the image.
        keep: (S,) bool, which input segments have a part on the image (``clipped``
            holds those, in order).
    """
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 2)
    h, w = image_shape
    p0, d = seg[:, 0], seg[:, 1] - seg[:, 0]
    lo = np.array([-0.5, -0.5])
    hi = np.array([w - 0.5, h - 0.5])
    t0 = np.zeros(len(seg))
    t1 = np.ones(len(seg))
    keep = np.ones(len(seg), bool)
    for k in range(2):  # u, then v: enter / leave parameters of the slab lo <= p <= hi
        dk = d[:, k]
        flat = dk == 0
        keep &= ~flat | ((p0[:, k] >= lo[k]) & (p0[:, k] <= hi[k]))
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (lo[k] - p0[:, k]) / dk
            tb = (hi[k] - p0[:, k]) / dk
        enter = np.where(flat, 0.0, np.minimum(ta, tb))
        leave = np.where(flat, 1.0, np.maximum(ta, tb))
        t0 = np.maximum(t0, enter)
        t1 = np.minimum(t1, leave)
    keep &= t0 <= t1
    out = np.stack([p0 + t0[:, None] * d, p0 + t1[:, None] * d], axis=1)[keep]
    return out.astype(np.float32), keep


def edge_markers(uv: np.ndarray, image_shape: tuple[int, int]) -> tuple[np.ndarray, list[str]]:
    """Border positions and arrow-head markers pointing to joints off the image.

    Args:
        uv: (K, 2) pixels of joints outside the image.
        image_shape: ``(H, W)``.

    Returns:
        (K, 2) positions clamped onto the image border, and K marker codes
        (``"<"``, ``">"``, ``"^"``, ``"v"``: the side the joint is beyond; up is
        the top row of the image).
    """
    h, w = image_shape
    lo = np.array([-0.5, -0.5])
    hi = np.array([w - 0.5, h - 0.5])
    pos = np.clip(uv, lo, hi)
    over = np.maximum(lo - uv, 0.0), np.maximum(uv - hi, 0.0)  # how far beyond each side
    beyond = np.stack([over[0][:, 0], over[1][:, 0], over[0][:, 1], over[1][:, 1]], axis=1)
    codes = np.array(["<", ">", "^", "v"])[np.argmax(beyond, axis=1)]
    return pos, [str(c) for c in codes]


def draw_skeleton_2d(
    ax: plt.Axes,
    joints2d: np.ndarray,
    visible: np.ndarray | None = None,
    colour=(1.0, 1.0, 1.0),
    label: str | None = None,
    linestyle: str = "-",
    linewidth: float = 2.0,
    markersize: float = 18.0,
    image_shape: tuple[int, int] | None = None,
    mark_outside: bool = True,
) -> int:
    """Draw one skeleton on ``ax`` (image coordinates).

    With ``image_shape`` nothing is drawn beyond the image: a joint that projects
    outside it is not drawn as a joint, its limbs are cut at the image border, and
    (with ``mark_outside``) a small arrow head on the border points towards it.

    Args:
        ax: matplotlib axes showing the frame.
        joints2d: (J, 2) or (J, 3) pixels ``u, v`` (a third column is a score;
            score 0 or NaN coordinates mean "not detected" and are skipped).
        visible: (J,) bool; invisible (occluded) joints are drawn hollow.
        colour: RGB in [0, 1].
        label: legend label.
        linestyle: bone line style (``"-"`` for GT, ``"--"`` for predictions).
        linewidth: bone width, points.
        markersize: joint marker area, points².
        image_shape: ``(H, W)`` of the image under the skeleton, or None (draw
            everything where it is, as before).
        mark_outside: draw the border arrow heads for joints outside the image.

    Returns:
        The number of (detected) joints outside the image, not drawn as joints
        (0 without ``image_shape``).
    """
    j = np.asarray(joints2d, dtype=np.float32)
    if j.shape not in ((NUM_JOINTS, 2), (NUM_JOINTS, 3)):
        raise ShapeError(
            f"joints2d has {describe_array(j)}, expected ({NUM_JOINTS}, 2) or ({NUM_JOINTS}, 3)"
        )
    ok = np.all(np.isfinite(j[:, :2]), axis=1)
    if j.shape[1] == 3:
        ok &= j[:, 2] > 0
    vis = np.ones(NUM_JOINTS, bool) if visible is None else np.asarray(visible, bool)
    col = _rgb(colour)
    both = ok[LIMB_ARRAY[:, 0]] & ok[LIMB_ARRAY[:, 1]]
    segs = np.stack([j[LIMB_ARRAY[:, 0], :2], j[LIMB_ARRAY[:, 1], :2]], axis=1)[both]
    on_image = ok.copy()
    if image_shape is not None:
        segs, _ = clip_segments(segs, image_shape)
        on_image &= inside_image(j[:, :2], image_shape)
    ax.add_collection(
        LineCollection(segs, colors=[col], linewidths=linewidth, linestyles=linestyle, label=label)
    )
    filled = on_image & vis
    hollow = on_image & ~vis
    ax.scatter(j[filled, 0], j[filled, 1], s=markersize, c=[col], edgecolors="k", linewidths=0.5)
    ax.scatter(j[hollow, 0], j[hollow, 1], s=markersize, facecolors="none", edgecolors=[col])
    off = ok & ~on_image
    if mark_outside and off.any() and image_shape is not None:
        pos, codes = edge_markers(j[off, :2].astype(np.float64), image_shape)
        for code in sorted(set(codes)):
            sel = np.asarray(codes) == code
            ax.scatter(
                pos[sel, 0],
                pos[sel, 1],
                s=markersize * 1.5,
                marker=code,
                c=[col],
                edgecolors="k",
                linewidths=0.5,
                clip_on=False,
            )
    return int(off.sum())


def plot_frame_2d(
    frame: Frame,
    pred2d: np.ndarray | None = None,
    ax: plt.Axes | None = None,
    cmap: str = "gray",
    show_gt: bool = True,
    title: str | None = None,
    legend: bool = True,
) -> plt.Axes:
    """A depth frame with every person's skeleton in its own colour.

    Nothing is drawn beyond the image: joints that project outside it are shown
    as arrow heads on the border (see :func:`draw_skeleton_2d`), counted in the
    legend (or, with ``legend=False``, in the title). Ground-truth joints without
    a label (``Person.valid`` False) are not drawn.

    Args:
        frame: the frame (depth, people).
        pred2d: (P, J, 2|3) predicted keypoints (u, v[, score]) drawn dashed,
            in any order (colours follow the row index), or None.
        ax: axes to draw on (default: a new figure).
        cmap: depth colour map (grey by default, so that every person's colour stands
            out; a coloured map hides the skeleton of the same hue).
        show_gt: draw the ground-truth skeletons (solid).
        title: axes title.
        legend: add a legend.

    Returns:
        The axes.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 6 * frame.depth.shape[0] / frame.depth.shape[1]))
    ax.imshow(colourize_depth(frame.depth, cmap=cmap), interpolation="nearest")
    shape = frame.depth.shape
    outside = 0
    if show_gt:
        for i, p in enumerate(frame.people):
            c = _PERSON_COLOURS[i % len(_PERSON_COLOURS)]
            j = np.where(p.valid[:, None], p.joints2d, np.nan)  # unlabelled joints: not drawn
            outside += draw_skeleton_2d(
                ax, j, p.visible & p.valid, c, label=f"GT p{i}", image_shape=shape
            )
    if pred2d is not None:
        pr = np.asarray(pred2d, dtype=np.float32)
        if pr.ndim != 3 or pr.shape[1] != NUM_JOINTS or pr.shape[2] not in (2, 3):
            raise ShapeError(
                f"pred2d has {describe_array(pr)}, expected (P, {NUM_JOINTS}, 2) or (P, J, 3)"
            )
        for i, p in enumerate(pr):
            c = _PERSON_COLOURS[i % len(_PERSON_COLOURS)]
            outside += draw_skeleton_2d(
                ax, p, None, c, label=f"pred {i}", linestyle="--", linewidth=1.5, image_shape=shape
            )
    note = f"{outside} joint{'s' if outside != 1 else ''} off the image"
    if outside and legend:  # a legend entry for the border arrow heads, with the count
        ax.scatter([], [], marker=">", c="w", edgecolors="k", label=note)
    elif outside:
        title = note if title is None else f"{title} ({note})"
    h, w = shape
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_axis_off()
    if title is not None:
        ax.set_title(title)
    if legend and (frame.people or pred2d is not None):
        ax.legend(loc="lower right", fontsize=7, framealpha=0.6)
    return ax


def plot_frames_grid(
    frames: Sequence[Frame],
    preds: Sequence[np.ndarray | None],
    titles: Sequence[str] | None = None,
    ncols: int = 3,
    width: float = 4.0,
    cmap: str = "gray",
) -> plt.Figure:
    """Several frames side by side, each with its ground truth (solid) and predictions (dashed).

    Frames of different sizes share the grid (each axes keeps its image's aspect).

    Args:
        frames: the frames (a frame without people shows only the predictions).
        preds: per frame, (P, J, 2|3) keypoints or None.
        titles: per frame, a title (default none).
        ncols: columns of the grid.
        width: inches per column.
        cmap: depth colour map (see :func:`plot_frame_2d`).

    Returns:
        The figure.
    """
    if len(preds) != len(frames) or (titles is not None and len(titles) != len(frames)):
        raise ShapeError(
            f"{len(frames)} frames, {len(preds)} predictions, "
            f"{'no' if titles is None else len(titles)} titles: expected one of each per frame"
        )
    n = max(len(frames), 1)
    ncols = max(1, min(int(ncols), n))
    nrows = -(-n // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(width * ncols, 0.8 * width * nrows))
    axes = np.atleast_1d(axes).ravel()
    for i, ax in enumerate(axes):
        if i >= len(frames):
            ax.set_axis_off()
            continue
        plot_frame_2d(
            frames[i],
            preds[i],
            ax=ax,
            cmap=cmap,
            title=None if titles is None else titles[i],
            legend=False,
        )
        ax.title.set_fontsize(8)
    fig.tight_layout()
    return fig


def resize_maps(maps: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Resize (C, h, w) network maps to ``size = (H, W)`` (pixel-centre aligned).

    Returns:
        (C, H, W) float32.
    """
    m = np.asarray(maps, dtype=np.float32)
    if m.ndim != 3:
        raise ShapeError(f"maps have {describe_array(m)}, expected (C, h, w)")
    hh, ww = size
    out = np.empty((m.shape[0], hh, ww), np.float32)
    for c in range(m.shape[0]):  # a handful of channels, each resized by OpenCV in C
        out[c] = cv2.resize(m[c], (ww, hh), interpolation=cv2.INTER_LINEAR)
    return out


def _joint_channels(heatmaps: np.ndarray) -> np.ndarray:
    hm = np.asarray(heatmaps, dtype=np.float32)
    if hm.ndim != 3 or hm.shape[0] not in (NUM_JOINTS, NUM_JOINTS + 1):
        raise ShapeError(
            f"heatmaps have {describe_array(hm)}, expected ({NUM_JOINTS} or "
            f"{NUM_JOINTS + 1}, h, w) (joints, then optionally the background)"
        )
    return hm[:NUM_JOINTS]


def heatmap_overlay(
    depth: np.ndarray, heatmaps: np.ndarray, alpha: float = 0.6, cmap: str = "hot"
) -> np.ndarray:
    """The maximum over joint confidence maps blended over the grey depth frame.

    Args:
        depth: (H, W) float32 metres.
        heatmaps: (J, h, w) or (J + 1, h, w) confidence maps (the background
            channel, if present, is ignored), on a grid covering the frame.
        alpha: opacity of the maps at confidence 1.
        cmap: colour map of the confidences.

    Returns:
        (H, W, 3) float32 RGB in [0, 1].
    """
    d = _depth(depth)
    hm = resize_maps(_joint_channels(heatmaps), d.shape).max(axis=0)
    hm = np.clip(hm, 0.0, 1.0)
    grey = colourize_depth(d, cmap="gray")
    heat = plt.get_cmap(cmap)(hm)[..., :3].astype(np.float32)
    a = (alpha * hm)[..., None]
    return (1 - a) * grey + a * heat


def plot_heatmaps(
    heatmaps: np.ndarray,
    depth: np.ndarray | None = None,
    joints: Sequence[int] | None = None,
    ncols: int = 5,
    panel_size: float = 2.2,
    colorbar: bool = True,
) -> plt.Figure:
    """One panel per joint confidence map (optionally over the depth frame).

    Args:
        heatmaps: (J, h, w) or (J + 1, h, w) confidence maps.
        depth: (H, W) float32 metres to draw under each map, or None.
        joints: joint indices to show (default all J).
        ncols: panels per row.
        panel_size: inches per panel.
        colorbar: add one colorbar for all panels (the ``hot`` scale of the
            confidence, 0 to 1; over the depth frame it is the colour at full opacity).

    Returns:
        The matplotlib figure.
    """
    hm = _joint_channels(heatmaps)
    joints = list(range(NUM_JOINTS)) if joints is None else list(joints)
    if not joints or any(not 0 <= j < NUM_JOINTS for j in joints):
        raise ValueRangeError(f"joints must be indices in [0, {NUM_JOINTS}), got {joints}")
    nrows = int(np.ceil(len(joints) / ncols))
    ncols = min(ncols, len(joints))
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(panel_size * ncols, panel_size * nrows), squeeze=False
    )
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, j in zip(axes.ravel(), joints, strict=False):
        if depth is not None:
            ax.imshow(heatmap_overlay(depth, hm[j : j + 1].repeat(NUM_JOINTS, 0)))
        else:
            ax.imshow(hm[j], cmap="hot", vmin=0.0, vmax=1.0)
        ax.set_title(JOINT_NAMES[j], fontsize=8)
    fig.tight_layout()
    if colorbar:  # after tight_layout, which does not know colorbars spanning several axes
        scale = plt.cm.ScalarMappable(norm=plt.Normalize(0.0, 1.0), cmap="hot")
        fig.colorbar(scale, ax=axes.ravel().tolist(), shrink=0.8, label="confidence")
    return fig


def plot_pafs(
    pafs: np.ndarray,
    depth: np.ndarray | None = None,
    limbs: Sequence[int] | None = None,
    ax: plt.Axes | None = None,
    step: int = 1,
    min_norm: float = 0.2,
    colorbar: bool = False,
) -> plt.Axes:
    """Part affinity fields as arrows, one colour per limb.

    Args:
        pafs: (2 L, h, w) fields, channels ``2 l`` (x) and ``2 l + 1`` (y) of limb ``l``.
        depth: (H, W) float32 metres to draw under the arrows (arrows are then
            placed at the grid cell centres in frame pixels), or None (grid units).
        limbs: limb indices to draw (default all L).
        ax: axes to draw on (default: a new figure).
        step: draw every ``step``-th grid cell.
        min_norm: skip cells whose vector is shorter than this.
        colorbar: add a colorbar beside ``ax`` that names the limb of each arrow
            colour (one band per limb of ``limbs``).

    Returns:
        The axes.
    """
    pf = np.asarray(pafs, dtype=np.float32)
    if pf.ndim != 3 or pf.shape[0] != 2 * NUM_LIMBS:
        raise ShapeError(f"pafs have {describe_array(pf)}, expected ({2 * NUM_LIMBS}, h, w)")
    limbs = list(range(NUM_LIMBS)) if limbs is None else list(limbs)
    if any(not 0 <= li < NUM_LIMBS for li in limbs):
        raise ValueRangeError(f"limbs must be indices in [0, {NUM_LIMBS}), got {limbs}")
    if step < 1:
        raise ValueRangeError(f"step must be >= 1, got {step}")
    _, h, w = pf.shape
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 6 * h / w))
    if depth is not None:
        d = _depth(depth)
        ax.imshow(colourize_depth(d, cmap="gray"), interpolation="nearest")
        sx, sy = d.shape[1] / w, d.shape[0] / h
    else:
        sx = sy = 1.0
    yy, xx = np.mgrid[0:h:step, 0:w:step]
    cx = xx * sx + (sx - 1) / 2
    cy = yy * sy + (sy - 1) / 2
    colours = plt.get_cmap("tab20")(np.linspace(0, 1, NUM_LIMBS, endpoint=False))
    for li in limbs:
        u = pf[2 * li, ::step, ::step]
        v = pf[2 * li + 1, ::step, ::step]
        keep = np.hypot(u, v) >= min_norm
        if not keep.any():
            continue
        ax.quiver(
            cx[keep],
            cy[keep],
            u[keep],
            v[keep],
            color=colours[li],
            angles="xy",
            scale_units="xy",
            scale=1.0 / (1.5 * max(sx, 1.0)),
            width=0.004,
            label=LIMB_NAMES[li],
        )
    if depth is None:
        ax.set_xlim(-0.5, w - 0.5)
        ax.set_ylim(h - 0.5, -0.5)
    ax.set_axis_off()
    if colorbar and limbs:
        bands = ListedColormap(colours[limbs])
        norm = BoundaryNorm(np.arange(len(limbs) + 1) - 0.5, len(limbs))
        cb = ax.figure.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=bands), ax=ax)
        cb.set_ticks(np.arange(len(limbs)), labels=[LIMB_NAMES[li] for li in limbs])
        cb.ax.tick_params(labelsize=6, length=0)
        cb.ax.invert_yaxis()  # the first limb on top
    return ax


# -- colours of tracked people -----------------------------------------------------------

#: Step of the hue between consecutive track ids (the golden ratio's fractional part):
#: neighbouring ids are 137.5 degrees apart and any few ids spread over the colour wheel.
_GOLDEN = 0.6180339887498949

#: RGB in [0, 1] of people without a track (negative track id).
UNTRACKED_RGB: tuple[float, float, float] = (0.55, 0.55, 0.55)


def _track_id(track_id: object) -> int:
    try:
        t = int(track_id)  # type: ignore[call-overload]
        exact = t == track_id
    except (TypeError, ValueError, OverflowError):
        exact = False
    if not exact:
        raise ValueRangeError(f"track id must be an integer, got {track_id!r}")
    return t


def track_rgb(track_id: int) -> tuple[float, float, float]:
    """Colour of a track id, RGB in [0, 1] (deterministic, the same in every frame and figure).

    The hue advances by the golden ratio per id, so neighbouring ids get clearly
    different hues (137.5 degrees apart; ids up to 7 apart at least 30 degrees);
    the brightness alternates between odd and even ids and the saturation cycles
    over 3 levels every second id, which separates the pairs of ids whose hues
    come close (5, 8, 13, 21 or 34 apart). Negative ids (no track) are grey,
    :data:`UNTRACKED_RGB`.

    Args:
        track_id: the track id (an integer; ``-1`` = untracked).

    Returns:
        ``(r, g, b)`` floats in [0, 1].
    """
    t = _track_id(track_id)
    if t < 0:
        return UNTRACKED_RGB
    hue = (0.58 + t * _GOLDEN) % 1.0
    sat = (0.9, 0.6, 0.4)[(t // 2) % 3]
    val = (1.0, 0.8)[t % 2]
    r, g, b = colorsys.hsv_to_rgb(hue, sat, val)
    return (r, g, b)


def track_colour(track_id: int, alpha: float = 1.0) -> str:
    """CSS colour ``"rgba(r,g,b,a)"`` of a track id (plotly), see :func:`track_rgb`."""
    r, g, b = (int(round(c * 255)) for c in track_rgb(track_id))
    return f"rgba({r},{g},{b},{alpha})"


def track_colour_bgr(track_id: int) -> tuple[int, int, int]:
    """OpenCV colour ``(b, g, r)`` in 0..255 of a track id, see :func:`track_rgb`."""
    r, g, b = (int(round(c * 255)) for c in track_rgb(track_id))
    return (b, g, r)


def person_colour_bgr(index: int) -> tuple[int, int, int]:
    """OpenCV colour ``(b, g, r)`` of person ``index`` (untracked people, by row index).

    The colours of :data:`rposelib.skeleton.PERSON_COLOURS`, as in :func:`plot_frame_2d`.
    """
    r, g, b = (_PERSON_COLOURS[index % len(_PERSON_COLOURS)] * 255).round().astype(int)
    return (int(b), int(g), int(r))


# -- fast OpenCV overlay (video frames) -------------------------------------------------

#: Fixed-point bits of the sub-pixel coordinates handed to OpenCV's drawing functions.
_SHIFT = 4
_LUTS: dict[int, np.ndarray] = {}


def _colour_lut(colormap: int) -> np.ndarray:
    """(256, 1, 3) uint8 BGR table of an OpenCV colour map whose entry 0 is black (no reading)."""
    lut = _LUTS.get(colormap)
    if lut is None:
        lut = cv2.applyColorMap(np.arange(256, dtype=np.uint8).reshape(256, 1), colormap)
        lut[0] = 0
        _LUTS[colormap] = lut
    return lut


def depth_to_bgr(
    depth: np.ndarray,
    vmin: float | None = None,
    vmax: float | None = None,
    colormap: int = cv2.COLORMAP_VIRIDIS,
) -> np.ndarray:
    """Colour-map a depth frame with OpenCV (fast; for video frames).

    Args:
        depth: (H, W) float32 metres, 0 = no reading (NaN, inf and negative
            values are drawn as no reading, black).
        vmin, vmax: depth range of the colour map, metres (default: 1st and 99th
            percentile of the valid readings of every 4th row and column; pass
            fixed values for a video, so the colours do not flicker).
        colormap: an OpenCV colour map (``cv2.COLORMAP_*``).

    Returns:
        (H, W, 3) uint8 BGR; pixels without a reading are black.
    """
    d = _depth(depth)
    if vmin is None or vmax is None:
        sub = d[::4, ::4]
        vals = sub[(sub > 0) & np.isfinite(sub)]
        lo, hi = np.percentile(vals, [1, 99]) if vals.size else (0.0, 1.0)
        vmin = float(lo) if vmin is None else vmin
        vmax = float(hi) if vmax is None else vmax
    if not vmax > vmin:
        vmax = vmin + 1e-3
    # valid readings -> 1..255, no reading -> 0 (the LUT's black entry)
    t = (d - np.float32(vmin)) * np.float32(254.0 / (vmax - vmin)) + np.float32(1.0)
    np.clip(t, 1.0, 255.0, out=t)
    u8 = cv2.convertScaleAbs(t)  # rounds; NaN becomes 0
    with np.errstate(invalid="ignore"):
        np.multiply(u8, d > 0, out=u8)
    return cv2.applyColorMap(u8, _colour_lut(colormap))


def _overlay_inputs(
    joints2d: np.ndarray, track_ids: np.ndarray | None, scores: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    j = np.asarray(joints2d, dtype=np.float64)
    if j.ndim == 2 and j.shape[0] == 0:
        j = j.reshape(0, NUM_JOINTS, 2)
    if j.ndim != 3 or j.shape[1] != NUM_JOINTS or j.shape[2] not in (2, 3):
        raise ShapeError(
            f"joints2d has {describe_array(np.asarray(joints2d))}, expected "
            f"(P, {NUM_JOINTS}, 2) pixels u, v (or (P, {NUM_JOINTS}, 3) with a score column)"
        )
    p = len(j)
    if scores is None and j.shape[2] == 3:
        scores = j[:, :, 2]
    if scores is not None:
        sc = np.asarray(scores)
        if sc.shape != (p, NUM_JOINTS):
            raise ShapeError(
                f"scores has {describe_array(sc)}, expected ({p}, {NUM_JOINTS}) in [0, 1] "
                "(one per joint of each person in joints2d)"
            )
        scores = sc.astype(np.float32, copy=False)
    ids = None
    if track_ids is not None:
        ids = track_id_array(track_ids, p)
    return j[:, :, :2], ids, scores


def track_id_array(track_ids: object, p: int, name: str = "track_ids") -> np.ndarray:
    """Check and convert track ids.

    Args:
        track_ids: array-like of P integers (an empty list is fine for P = 0).
        p: the number of people they belong to.
        name: the argument's name, for the error message.

    Returns:
        (P,) int64.

    Raises:
        ShapeError: not P integers (the message names ``name`` and the shape).
    """
    a = np.asarray(track_ids)
    if a.shape != (p,) or not (
        np.issubdtype(a.dtype, np.integer) or (a.size == 0 and a.dtype.kind in "fb")
    ):
        raise ShapeError(
            f"{name} has {describe_array(a)}, expected ({p},) integers (one track id per person)"
        )
    return a.astype(np.int64)


def overlay_image(
    depth: np.ndarray,
    joints2d: np.ndarray,
    track_ids: np.ndarray | Sequence[int] | None = None,
    scores: np.ndarray | None = None,
    *,
    vmin: float | None = None,
    vmax: float | None = None,
    text: str | None = None,
    colormap: int = cv2.COLORMAP_BONE,
    labels: bool = True,
) -> np.ndarray:
    """The depth frame with every person's skeleton, drawn by OpenCV (for videos).

    Fast enough to run per frame while writing a video with ``cv2.VideoWriter``
    (well under 2 ms for 320x240, see ``tests/test_viz_tracks.py``). Bones are
    drawn anti-aliased with sub-pixel precision and a dark outline; a person is
    coloured by track id (:func:`track_colour_bgr`, the palette of the 3D views)
    or, without ``track_ids``, by row (:func:`person_colour_bgr`). A joint with
    score 0 (not detected; e.g. filled in by the limb prior) is drawn hollow and
    its bones thin. NaN joints are left out; joints outside the image are not
    drawn and their bones are cut at the border. The track id is written beside
    the head (or the highest joint on the image).

    Args:
        depth: (H, W) float32 metres, 0 = no reading.
        joints2d: (P, J, 2) pixels ``u, v`` of the full frame (or (P, J, 3),
            whose third column is the score when ``scores`` is None); P may be 0.
        track_ids: (P,) integer track ids, or None (colour by row).
        scores: (P, J) float32 in [0, 1], 0 = not detected, or None (all detected).
        vmin, vmax: depth range of the colour map, metres (see :func:`depth_to_bgr`;
            fix both for a video).
        text: one line written at the top left (e.g. ``"frame 12  30.0 fps"``), or None.
        colormap: OpenCV colour map of the depth (``cv2.COLORMAP_*``; the default,
            bone, near dark and far light, lets the coloured skeletons stand out).
        labels: write the track ids (or row indices) beside the heads.

    Returns:
        (H, W, 3) uint8 BGR image (a new array).

    Raises:
        ShapeError: ``depth`` is not (H, W), or ``joints2d``, ``track_ids`` or
            ``scores`` do not have the shapes above.
    """
    img = depth_to_bgr(depth, vmin, vmax, colormap)
    j, ids, sc = _overlay_inputs(joints2d, track_ids, scores)
    h, w = img.shape[:2]
    n_people = len(j)
    if not n_people and not text:
        return img
    s = max(w, h) / 320.0  # drawing scale: 1 at ITOP's 320x240
    thick = max(1, int(round(2 * s)))
    thin = max(1, thick // 2)
    dot = max(3, int(round(5 * s)))  # joint diameter, px
    font = 0.45 * s
    one = 1 << _SHIFT
    black = (0, 0, 0)
    finite = np.all(np.isfinite(j), axis=-1)  # (P, J)
    detected = finite if sc is None else finite & (sc > 0)  # NaN score: not detected
    on_image = finite & inside_image(j, (h, w))
    # bones of everyone, clipped to the image in one go: (S, 2, 2) fixed-point pixels
    a, b = LIMB_ARRAY[:, 0], LIMB_ARRAY[:, 1]
    drawn = (finite[:, a] & finite[:, b]).ravel()  # (P * L,)
    seg = np.stack([j[:, a], j[:, b]], axis=2).reshape(-1, 2, 2)[drawn]
    flat = np.flatnonzero(drawn)
    out = ~(on_image[:, a] & on_image[:, b]).ravel()[flat]  # bones that leave the image
    if out.any():  # cut them at the border (which also keeps the fixed point in int32)
        cut, keep = clip_segments(seg[out], (h, w))
        seg = np.concatenate([seg[~out], cut])
        flat = np.concatenate([flat[~out], flat[out][keep]])
    bone_person = flat // len(LIMB_ARRAY)
    bone_strong = (detected[:, a] & detected[:, b]).ravel()[flat]
    bones = np.round(seg * one).astype(np.int32)
    # joints as zero-length polylines (round dots: one OpenCV call per colour, not per joint)
    uv = np.round(np.where(on_image[..., None], j, 0.0) * one).astype(np.int32)  # (P, J, 2)
    dots = np.repeat(uv[:, :, None], 2, axis=2)  # (P, J, 2, 2)
    filled = on_image & detected
    hollow = on_image & ~detected

    def lines(sel: np.ndarray, colour, t: int, line_type: int = cv2.LINE_AA) -> None:
        if len(sel):
            cv2.polylines(img, list(sel), False, colour, t, line_type, _SHIFT)

    # dark outlines under everyone (not anti-aliased: the coloured strokes cover their edges)
    lines(bones[~bone_strong], black, thin + 2, cv2.LINE_8)
    lines(bones[bone_strong], black, thick + 2, cv2.LINE_8)
    lines(dots[filled], black, dot + 2, cv2.LINE_8)
    for i in range(n_people):  # people: a few OpenCV calls each
        colour = track_colour_bgr(int(ids[i])) if ids is not None else person_colour_bgr(i)
        mine = bone_person == i
        lines(bones[mine & ~bone_strong], colour, thin)
        lines(bones[mine & bone_strong], colour, thick)
        lines(dots[i][filled[i]], colour, dot, cv2.LINE_8)  # (anti-aliased dots cost 3x)
        for k in np.flatnonzero(hollow[i]):  # rare: joints not detected
            c = (int(uv[i, k, 0]), int(uv[i, k, 1]))
            cv2.circle(img, c, (dot // 2) * one, colour, 1, cv2.LINE_AA, _SHIFT)
        if labels and on_image[i].any():
            top = np.where(on_image[i], j[i, :, 1], np.inf)
            k = HEAD if on_image[i, HEAD] else int(np.argmin(top))
            label = str(int(ids[i])) if ids is not None else str(i)
            (tw, th), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, font, 1)
            x = int(min(max(j[i, k, 0] + dot, 0), max(w - tw - 1, 0)))
            y = int(min(max(j[i, k, 1] - dot, th + 1), h - 2))
            _text(img, label, (x, y), font, colour)
    if text:  # white on a dark box at the top left
        (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, font, 1)
        pad = max(2, int(round(2 * s)))
        cv2.rectangle(img, (0, 0), (tw + 2 * pad, th + base + 2 * pad), black, -1)
        cv2.putText(
            img, text, (pad, pad + th), cv2.FONT_HERSHEY_SIMPLEX, font, (255, 255, 255), 1,
            cv2.LINE_AA,
        )  # fmt: skip
    return img


def _text(img: np.ndarray, s: str, org: tuple[int, int], scale: float, colour) -> None:
    """Text with a thin dark outline, readable on any depth colour."""
    f = cv2.FONT_HERSHEY_SIMPLEX
    cv2.putText(img, s, org, f, scale, (0, 0, 0), 2, cv2.LINE_AA)
    cv2.putText(img, s, org, f, scale, colour, 1, cv2.LINE_AA)
