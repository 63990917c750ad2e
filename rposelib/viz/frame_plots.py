"""Small matplotlib helpers for depth frames: depth images, 2D skeletons, point clouds.

Simple on purpose (notebook 00 uses them); :mod:`rposelib.viz.overlay` has the full
2D overlays and :mod:`rposelib.viz.viewer3d` the interactive 3D views.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from rposelib import skeleton as sk
from rposelib.frames import Frame
from rposelib.viz.overlay import edge_markers, inside_image

__all__ = ["show_depth", "draw_skeleton2d", "show_frame", "show_instances", "plot_cloud3d"]


def show_depth(ax, depth: np.ndarray, vmax: float = 7.0, cmap: str = "viridis"):
    """Depth image in metres; pixels without a reading are drawn black.

    Returns:
        The matplotlib image (for a colour bar).
    """

    cm = plt.get_cmap(cmap).with_extremes(bad="black")
    im = ax.imshow(np.ma.masked_equal(depth, 0.0), cmap=cm, vmin=0.0, vmax=vmax)
    ax.set_xticks([])
    ax.set_yticks([])
    return im


def draw_skeleton2d(
    ax,
    joints2d: np.ndarray,
    visible: np.ndarray | None = None,
    lw: float = 1.5,
    image_shape: tuple[int, int] | None = None,
) -> int:
    """Limbs (right warm, left cool) and joints (filled = visible, hollow = not visible).

    With ``image_shape`` nothing is drawn beyond the image: the axes are limited to
    it (limbs are cut at its border), and a joint that projects outside it is drawn
    as a white arrow head on the border, pointing towards where it is.

    Args:
        ax: matplotlib axes showing the image.
        joints2d: (J, 2) pixels.
        visible: (J,) bool or None (all visible).
        lw: limb line width, points.
        image_shape: ``(H, W)`` of the image under the skeleton, or None (draw
            every joint where it is).

    Returns:
        The number of joints outside the image (0 without ``image_shape``).
    """
    uv = np.asarray(joints2d, dtype=np.float64)[:, :2]
    vis = np.ones(sk.NUM_JOINTS, bool) if visible is None else np.asarray(visible, bool)
    on = np.ones(sk.NUM_JOINTS, bool)
    if image_shape is not None:
        h, w = image_shape
        on = inside_image(uv, image_shape)
        ax.set_xlim(-0.5, w - 0.5)
        ax.set_ylim(h - 0.5, -0.5)
        ax.set_autoscale_on(False)
    for li, (a, b) in enumerate(sk.LIMBS):
        ax.plot(uv[[a, b], 0], uv[[a, b], 1], "-", color=sk.LIMB_COLOURS[li], lw=lw)
    face = on & vis
    ax.scatter(*uv[face].T, s=14, c=sk.JOINT_COLOURS[face], edgecolors="white", linewidths=0.5)
    ax.scatter(*uv[on & ~vis].T, s=14, facecolors="none", edgecolors="white", linewidths=0.8)
    if image_shape is not None and not on.all():
        pos, codes = edge_markers(uv[~on], image_shape)
        codes = np.asarray(codes)
        for code in np.unique(codes):
            sel = codes == code
            ax.scatter(
                *pos[sel].T,
                s=30,
                marker=str(code),
                c="white",
                edgecolors="k",
                linewidths=0.5,
                clip_on=False,
            )
    return int((~on).sum())


def show_frame(ax, frame: Frame, vmax: float = 7.0, title: str | None = None):
    """Depth image of a frame with every person's 2D skeleton.

    Joints outside the image are not drawn; a white arrow head on the border
    points towards each of them, and the title (or an empty one) counts them.
    """
    im = show_depth(ax, frame.depth, vmax=vmax)
    outside = 0
    for p in frame.people:
        outside += draw_skeleton2d(ax, p.joints2d, p.visible, image_shape=frame.depth.shape)
    if outside:
        note = f"{outside} joint{'s' if outside > 1 else ''} off the image"
        title = note if title is None else f"{title} ({note})"
    if title is not None:
        ax.set_title(title, fontsize=8)
    return im


def show_instances(ax, frame: Frame):
    """The instance map: one colour per person, background white."""
    inst = frame.instance_map()
    rgb = np.ones((*inst.shape, 3), np.float32)
    for i in range(frame.num_people):
        rgb[inst == i + 1] = sk.PERSON_COLOURS[i % len(sk.PERSON_COLOURS)]
    ax.imshow(rgb)
    ax.set_xticks([])
    ax.set_yticks([])


def plot_cloud3d(ax, frame: Frame, max_points: int = 6000, seed: int = 0, max_depth: float = 6.0):
    """Back-projected point cloud (grey) with every person's 3D skeleton.

    Plotted with the camera's ``z`` (forward) as the horizontal depth axis and
    ``-y`` up, so the view looks like the scene seen from the side of the camera.

    Args:
        ax: a matplotlib 3D axes (``projection="3d"``).
        frame: the frame.
        max_points: random subsample of the cloud for speed.
        seed: subsampling seed.
        max_depth: points farther than this are left out, metres.
    """
    pts, _ = frame.camera.depth_to_points(frame.depth)
    pts = pts[pts[:, 2] < max_depth]
    if len(pts) > max_points:
        pts = pts[np.random.default_rng(seed).choice(len(pts), max_points, replace=False)]
    ax.scatter(pts[:, 0], pts[:, 2], -pts[:, 1], s=0.3, c="0.55", alpha=0.5)
    for i, p in enumerate(frame.people):
        j = p.joints3d
        col = sk.PERSON_COLOURS[i % len(sk.PERSON_COLOURS)]
        for a, b in sk.LIMBS:
            ax.plot(j[[a, b], 0], j[[a, b], 2], -j[[a, b], 1], "-", color=col, lw=2)
        ax.scatter(j[:, 0], j[:, 2], -j[:, 1], s=10, color=col)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_zlabel("-y (m)")
