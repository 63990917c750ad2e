"""Skeletons on a matplotlib 3D axis (the static figures of notebooks 02-04)."""

from __future__ import annotations

import numpy as np
from matplotlib.ticker import MaxNLocator

from rposelib.errors import ShapeError, ValueRangeError, describe_array
from rposelib.skeleton import LIMB_COLOURS, LIMBS, NUM_JOINTS

__all__ = ["plot_pose_3d", "style_axes_3d"]

#: Limb rules of :func:`plot_pose_3d`: draw a limb when both its joints are in the
#: mask, or when its child joint (the second of the pair in ``LIMBS``) is.
LIMB_RULES = ("both", "child")


def style_axes_3d(ax, nbins: int = 4, fontsize: float = 7.0) -> None:
    """Readable ticks on a small 3D axis: few ticks, small labels, padded axis titles.

    Matplotlib's default puts up to nine ticks on each 3D axis, whose labels run
    into each other (and into the axis title) on the narrow depth axis of a
    subplot.

    Args:
        ax: a ``projection="3d"`` axis.
        nbins: at most this many tick intervals per axis.
        fontsize: tick label size, points (axis titles get one point more).
    """
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(nbins=nbins, min_n_ticks=2))
        axis.label.set_fontsize(fontsize + 1)
        axis.labelpad = 2
    ax.tick_params(axis="both", which="major", labelsize=fontsize, pad=1)
    ax.tick_params(axis="z", which="major", labelsize=fontsize, pad=4)


def plot_pose_3d(
    ax,
    joints: np.ndarray,
    *,
    mask: np.ndarray | None = None,
    colour: str | None = None,
    label: str | None = None,
    marker: str = "o",
    lw: float = 1.5,
    limbs: bool = True,
    limb_rule: str = "both",
    equal: bool = False,
    nbins: int = 4,
) -> None:
    """Draw one skeleton on a matplotlib 3D axis (camera frame, y down drawn as up).

    Axes: x to the right, z (depth) into the picture, -y up, so that people
    stand upright. The axis gets few ticks and small labels
    (:func:`style_axes_3d`) so that subplots stay legible.

    Args:
        ax: a ``projection="3d"`` axis.
        joints: (J, 3) metres, camera frame.
        mask: (J,) bool, joints to draw; default all.
        colour: one colour for everything; default the skeleton's limb colours.
        label: legend label.
        marker: joint marker.
        lw: limb line width.
        limbs: draw the limbs (else joints only).
        limb_rule: which limbs to draw: ``"both"`` (both joints in ``mask``) or
            ``"child"`` (the limb's child joint is in ``mask``: the limbs that hang
            the masked joints from their parents, e.g. joints recovered by the
            limb prior).
        equal: set equal axis scales (a cube around these joints).
        nbins: at most this many tick intervals per axis.
    """
    p = np.asarray(joints, np.float64)
    if p.shape != (NUM_JOINTS, 3):
        raise ShapeError(f"joints has {describe_array(p)}, expected ({NUM_JOINTS}, 3) metres")
    if limb_rule not in LIMB_RULES:
        raise ValueRangeError(f"limb_rule must be one of {LIMB_RULES}, got {limb_rule!r}")
    m = np.ones(NUM_JOINTS, bool) if mask is None else np.asarray(mask, bool)
    X, Y, Z = p[:, 0], p[:, 2], -p[:, 1]
    if limbs:
        for li, (a, b) in enumerate(LIMBS):
            if m[b] and (m[a] or limb_rule == "child"):
                c = colour if colour is not None else LIMB_COLOURS[li]
                ax.plot([X[a], X[b]], [Y[a], Y[b]], [Z[a], Z[b]], color=c, lw=lw)
    c = colour if colour is not None else "k"
    ax.scatter(X[m], Y[m], Z[m], color=c, marker=marker, s=18, label=label, depthshade=False)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_zlabel("-y (m)")
    if equal and m.any():
        lo, hi = p[m].min(0), p[m].max(0)
        c = (lo + hi) / 2
        h = max(float((hi - lo).max()) / 2, 0.05)
        ax.set_xlim(c[0] - h, c[0] + h)
        ax.set_ylim(c[2] - h, c[2] + h)
        ax.set_zlim(-c[1] - h, -c[1] + h)
        ax.set_box_aspect((1, 1, 1))
    style_axes_3d(ax, nbins=nbins)
