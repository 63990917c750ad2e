"""Skeletons on a matplotlib 3D axis (the static figures of notebooks 02-04)."""

from __future__ import annotations

import numpy as np

from rposelib.skeleton import LIMB_COLOURS, LIMBS, NUM_JOINTS

__all__ = ["plot_pose_3d"]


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
    equal: bool = False,
) -> None:
    """Draw one skeleton on a matplotlib 3D axis (camera frame, y down drawn as up).

    Axes: x to the right, z (depth) into the picture, -y up, so that people
    stand upright.

    Args:
        ax: a ``projection="3d"`` axis.
        joints: (J, 3) metres, camera frame.
        mask: (J,) bool, joints to draw (limbs need both ends); default all.
        colour: one colour for everything; default the skeleton's limb colours.
        label: legend label.
        marker: joint marker.
        lw: limb line width.
        limbs: draw the limbs (else joints only).
        equal: set equal axis scales (a cube around these joints).
    """
    p = np.asarray(joints, np.float64)
    m = np.ones(NUM_JOINTS, bool) if mask is None else np.asarray(mask, bool)
    X, Y, Z = p[:, 0], p[:, 2], -p[:, 1]
    if limbs:
        for li, (a, b) in enumerate(LIMBS):
            if m[a] and m[b]:
                c = colour if colour is not None else LIMB_COLOURS[li]
                ax.plot([X[a], X[b]], [Y[a], Y[b]], [Z[a], Z[b]], color=c, lw=lw)
    c = colour if colour is not None else "k"
    ax.scatter(X[m], Y[m], Z[m], color=c, marker=marker, s=18, label=label, depthshade=False)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_zlabel("-y (m)")
    if equal:
        lo, hi = p[m].min(0), p[m].max(0)
        c = (lo + hi) / 2
        h = max(float((hi - lo).max()) / 2, 0.05)
        ax.set_xlim(c[0] - h, c[0] + h)
        ax.set_ylim(c[2] - h, c[2] + h)
        ax.set_zlim(-c[1] - h, -c[1] + h)
        ax.set_box_aspect((1, 1, 1))
