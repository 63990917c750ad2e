"""Metrics: 3D (AP@k, MPJPE, per-part tables, person matching) and 2D (precision/recall).

The 3D metrics live in :mod:`rposelib.metrics.pose3d` and are re-exported here;
the 2D protocol lives in :mod:`rposelib.metrics.pose2d`.
"""

from rposelib.metrics.pose2d import (
    DEFAULT_RADII,
    Pose2DReport,
    bbox_heights,
    evaluate_2d,
    evaluate_2d_frames,
    match_people_2d,
)
from rposelib.metrics.pose3d import (
    Matching,
    MultiPersonReport,
    PartTable,
    evaluate_frames,
    evaluate_poses,
    frame_errors,
    joint_errors,
    match_people,
    offset_free_errors,
    part_means,
    tables_to_markdown,
)

__all__ = [
    "DEFAULT_RADII",
    "Pose2DReport",
    "bbox_heights",
    "evaluate_2d",
    "evaluate_2d_frames",
    "match_people_2d",
    "Matching",
    "MultiPersonReport",
    "PartTable",
    "evaluate_frames",
    "evaluate_poses",
    "frame_errors",
    "offset_free_errors",
    "joint_errors",
    "match_people",
    "part_means",
    "tables_to_markdown",
]
