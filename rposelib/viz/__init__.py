"""Pictures of depth frames and poses: 2D overlays, interactive 3D views, HTML export.

* :mod:`rposelib.viz.overlay` — matplotlib: colour-mapped depth, skeletons of
  several people, confidence maps and PAFs; the track palette; a fast OpenCV
  overlay for video frames.
* :mod:`rposelib.viz.viewer3d` — plotly: point cloud, GT / predicted skeletons
  with per-joint error colouring and hover text, lifted points, camera frustum.
* :mod:`rposelib.viz.sequence` — plotly: a depth sequence with tracked people,
  animated with a time slider.
* :mod:`rposelib.viz.browse` — worst cases, slider / dropdown browsers,
  variants side by side.
* :mod:`rposelib.viz.export` — self-contained HTML (plotly.js embedded).
* :mod:`rposelib.viz.skeleton3d` — matplotlib: a skeleton on a 3D axis.
* :mod:`rposelib.viz.sources` — test frames (tiny set or synth) and the
  pipeline's predictions when its checkpoints exist.
* :mod:`rposelib.viz.fake` — ground truth plus noise standing in for
  predictions (never a result).
* :mod:`rposelib.viz.palette` — one colour per method in every figure.
* :mod:`rposelib.viz.timeline` — matplotlib: the identity timeline of tracked
  people, in the track colours.
"""

from rposelib.viz.browse import (
    ComparisonCase,
    FrameBrowser,
    PersonError,
    align_predictions,
    browse_figure,
    compare_variants,
    match_to_gt,
    person_errors,
    pick_comparison_case,
    take_matched,
    unmatched_rows,
    worst_cases,
)
from rposelib.viz.export import export_html, use_notebook_renderer
from rposelib.viz.fake import fake_predictions
from rposelib.viz.overlay import (
    colourize_depth,
    draw_skeleton_2d,
    heatmap_overlay,
    overlay_image,
    plot_frame_2d,
    plot_frames_grid,
    plot_heatmaps,
    plot_pafs,
    track_colour,
    track_colour_bgr,
)
from rposelib.viz.sequence import sequence_figure
from rposelib.viz.sources import load_test_frames, pipeline_predictions
from rposelib.viz.viewer3d import (
    depth_point_cloud,
    figure_nbytes,
    frame_figure,
    frustum_trace,
    per_joint_errors_cm,
    skeleton_traces,
)

__all__ = [
    "ComparisonCase",
    "FrameBrowser",
    "PersonError",
    "align_predictions",
    "browse_figure",
    "colourize_depth",
    "compare_variants",
    "depth_point_cloud",
    "draw_skeleton_2d",
    "export_html",
    "fake_predictions",
    "figure_nbytes",
    "frame_figure",
    "frustum_trace",
    "heatmap_overlay",
    "load_test_frames",
    "overlay_image",
    "match_to_gt",
    "pipeline_predictions",
    "take_matched",
    "unmatched_rows",
    "per_joint_errors_cm",
    "person_errors",
    "pick_comparison_case",
    "use_notebook_renderer",
    "plot_frame_2d",
    "plot_frames_grid",
    "plot_heatmaps",
    "plot_pafs",
    "sequence_figure",
    "skeleton_traces",
    "track_colour",
    "track_colour_bgr",
    "worst_cases",
]
