"""Interactive 3D views of a depth frame with plotly (works offline).

A figure shows, in the camera frame (OpenCV: x right, y down, z forward,
metres), the depth frame back-projected to a point cloud and voxel-downsampled
with Open3D, the ground-truth skeletons, predicted skeletons coloured by their
per-joint error, optional lifted 2D detections, and the camera frustum.

Every array handed to plotly is float32, which plotly serialises as base64
typed arrays (``{"dtype": "f4", "bdata": ...}``) instead of decimal text, and
the point cloud is capped at ``max_points``: a one-frame figure with 6000
points weighs well under 200 kB of JSON (:func:`figure_nbytes` measures it).

The traces, their checks and the scene settings are the helpers of
:mod:`rposelib.viz.traces`, shared with every other 3D viewer; this module
assembles them into the figure of one frame. Trace names are stable so that
tests and notebooks can find them:
``"point cloud"``, ``"frustum"``, ``"GT bones p0"``, ``"GT joints p0"``,
``"<label> bones p0"``, ``"<label> joints p0"``, ``"lifted p0"``, and for
predicted people matched to no one ``"false det bones q0"``, ``"false det joints q0"``.
A person with no prediction at all (missed) gets no prediction traces, so the
legend lists only what is drawn; the title says how many people were not found.

A frame without ground truth (a user's own depth frame), or a call with
``track_ids``, draws the predictions as the people of the frame instead
("free" predictions, not aligned with ``frame.people``): row ``r`` is named
``"track <id>"`` (joints, in the legend) and ``"track <id> bones"``, coloured by
:func:`rposelib.viz.overlay.track_colour` (the same track has the same colour in
every frame and figure), or, without track ids, ``"<label> <r>"`` /
``"<label> <r> bones"`` in the person colours. Hover text gives the joint's
name, its 2D score and whether the limb prior recovered it (hollow markers).

Open3D is imported lazily (:func:`depth_point_cloud`), after
``OPEN3D_DISABLE_WEB_VISUALIZER`` is set (unless the user set it), so that
importing it inside a Jupyter kernel does not start its WebRTC visualiser and
print its banner.
"""

from __future__ import annotations

import os
from types import ModuleType

import numpy as np
import plotly.graph_objects as go

from rposelib.camera import Camera
from rposelib.errors import ShapeError, ValueRangeError
from rposelib.frames import Frame
from rposelib.skeleton import JOINT_NAMES, NUM_JOINTS
from rposelib.viz.overlay import track_colour, track_id_array
from rposelib.viz.traces import (
    ERROR_COLORSCALE,
    as_poses,
    bone_polyline,
    frustum_trace,
    joint_flags,
    joint_scores,
    joints_box,
    lifted_trace,
    people_poses,
    per_joint_errors_cm,
    person_colour,
    point_cloud_trace,
    scene_layout,
    skeleton_traces,
)

#: The trace helpers (ERROR_COLORSCALE ... joint_flags) live in rposelib.viz.traces and are
#: importable from here, where they were first documented.
__all__ = [
    "ERROR_COLORSCALE",
    "as_poses",
    "bone_polyline",
    "depth_point_cloud",
    "per_joint_errors_cm",
    "skeleton_traces",
    "point_cloud_trace",
    "frustum_trace",
    "lifted_trace",
    "frame_figure",
    "scene_layout",
    "joints_box",
    "figure_nbytes",
    "person_colour",
    "track_colour",
    "joint_scores",
    "joint_flags",
]


def _open3d() -> ModuleType:
    """Import Open3D with its Jupyter web visualiser off (no WebRTC banner in notebooks)."""
    os.environ.setdefault("OPEN3D_DISABLE_WEB_VISUALIZER", "true")
    import open3d  # on use, after the switch above: a large library for one filter

    return open3d


def depth_point_cloud(
    depth: np.ndarray,
    camera: Camera,
    voxel_size: float = 0.03,
    max_points: int | None = 6000,
    max_depth: float | None = None,
    seed: int = 0,
) -> np.ndarray:
    """Back-project a depth frame and downsample it for display.

    The valid pixels are lifted with ``camera``, averaged per voxel of side
    ``voxel_size`` with Open3D's ``voxel_down_sample``, and, when more than
    ``max_points`` voxels remain, a seeded random subset is kept.

    Args:
        depth: (H, W) float32 metres, 0 = no reading.
        camera: intrinsics with ``camera.shape == depth.shape``.
        voxel_size: voxel side in metres (0 or None: no voxel averaging).
        max_points: largest number of points returned (None: no cap).
        max_depth: drop readings farther than this, metres (None: keep all).
        seed: seed of the random subset.

    Returns:
        (N, 3) float32 metres, camera frame, ``N <= max_points``.
    """
    depth = np.asarray(depth, dtype=np.float32)
    if max_depth is not None:
        depth = np.where(depth <= max_depth, depth, 0.0).astype(np.float32)
    pts, _ = camera.depth_to_points(depth)
    if voxel_size and len(pts):
        if voxel_size < 0:
            raise ValueRangeError(f"voxel_size must be >= 0 metres, got {voxel_size}")
        o3d = _open3d()
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts.astype(np.float64)))
        pts = np.asarray(pcd.voxel_down_sample(float(voxel_size)).points, dtype=np.float32)
    if max_points is not None and len(pts) > max_points:
        if max_points < 0:
            raise ValueRangeError(f"max_points must be >= 0, got {max_points}")
        keep = np.random.default_rng(seed).choice(len(pts), size=max_points, replace=False)
        pts = pts[np.sort(keep)]
    return np.ascontiguousarray(pts, dtype=np.float32)


def frame_figure(
    frame: Frame,
    pred: np.ndarray | None = None,
    person: int | None = None,
    lifted: np.ndarray | None = None,
    false_detections: np.ndarray | None = None,
    pred_label: str = "pred",
    show_gt: bool = True,
    show_points: bool = True,
    show_frustum: bool | None = None,
    voxel_size: float = 0.03,
    max_points: int | None = 6000,
    error_cmax_cm: float = 20.0,
    crop_margin: float | None = 0.5,
    fit_margin: float | None = 0.3,
    frustum_depth: float = 0.5,
    title: str | None = None,
    height: int = 520,
    *,
    track_ids: np.ndarray | list[int] | None = None,
    scores: np.ndarray | None = None,
    recovered: np.ndarray | None = None,
) -> go.Figure:
    """One depth frame in 3D: point cloud, GT and predicted skeletons, frustum.

    A view of one person (``person`` given, or a frame that holds one person) is
    framed on that person: the scene's axis ranges are the box around their
    ground truth, prediction, lifted points (and false detections, drawn in the
    all-people view) plus ``fit_margin`` (the cloud
    beyond is clipped), and the camera frustum, which would otherwise stretch
    the scene to the camera and shrink the person, is left out unless
    ``show_frustum=True``.

    Predictions without ground truth: when the frame has no people (a user's own
    depth frame) or ``track_ids`` is given, ``pred`` is not aligned with
    ``frame.people`` but *is* the people to draw ("free" predictions, any
    number P): each row gets its own colour, by track id when ``track_ids`` is
    given (:func:`rposelib.viz.overlay.track_colour`, the same in every frame)
    and by row otherwise, with traces named ``"track <id>"`` / ``"track <id>
    bones"`` (or ``"<pred_label> <r>"`` / ``"<pred_label> <r> bones"``). There
    are no errors to colour by; ground-truth people, if the frame has any, are
    drawn in dark grey, and ``person`` (a row of ``pred``) is only allowed on a
    frame without ground truth. With ground truth and no ``track_ids`` the
    behaviour is the aligned one above.

    Args:
        frame: the frame (its depth, camera and ground-truth people, possibly none).
        pred: (P, J, 3) metres, predictions aligned with ``frame.people``
            (row ``i`` is the prediction for person ``i``; NaN rows/joints are
            missing predictions), or free predictions (see above), or None.
        person: show only this person (index into ``frame.people``, or into
            ``pred`` for free predictions), or None for all.
        lifted: (P, J, 3) metres, lifted 2D detections aligned the same way, or None.
        false_detections: (Q, J, 3) metres, predicted people matched to no one
            (drawn grey as ``"false det bones q<k>"`` / ``"false det joints q<k>"``
            in the all-people view), or None.
        pred_label: legend label of the predictions (the variant's name, e.g. ``"R-Pose"``).
        show_gt, show_points: which layers to draw.
        show_frustum: draw the camera frustum (None: only in views of several people).
        voxel_size, max_points: point cloud downsampling (see :func:`depth_point_cloud`).
        error_cmax_cm: error at the red end of the colour scale, cm.
        crop_margin: keep only cloud points within this many metres of the
            bounding box of the people shown (None: the whole cloud).
        fit_margin: in a one-person view, metres of margin around the person's
            skeletons that the scene shows (None: plotly fits all the data,
            frustum included).
        frustum_depth: depth of the frustum's far rectangle, metres.
        title: figure title.
        height: figure height, px.
        track_ids: (P,) integer track ids of the rows of ``pred`` (stable over
            frames, e.g. the pipeline's tracker): makes the predictions free and
            colours and names them by track; None: by row.
        scores: (P, J) float32 2D scores in [0, 1] of the rows of ``pred``
            (0 = not detected), shown on hover, or None.
        recovered: (P, J) bool, joints of ``pred`` the limb prior filled in
            (hollow markers, said on hover), or None.

    Returns:
        A ``go.Figure`` whose traces are named as described in the module docstring.

    Raises:
        ShapeError: an array argument has the wrong shape (the message names it).
        ValueRangeError: ``person`` is out of range, or given with free
            predictions on a frame that has ground truth.
    """
    n = len(frame.people)
    free = pred is not None and (track_ids is not None or (n == 0 and np.size(pred) > 0))
    if pred is not None:
        pred = people_poses(pred, "pred")
    elif track_ids is not None or scores is not None or recovered is not None:
        raise ValueRangeError("track_ids, scores and recovered describe pred, but pred is None")
    p = 0 if pred is None else len(pred)
    ids = None if track_ids is None else track_id_array(track_ids, p, "track_ids")
    if scores is not None:
        scores = joint_scores(scores, p, "scores")
    if recovered is not None:
        recovered = joint_flags(recovered, p, "recovered")
    if free:
        assert pred is not None
        return _free_figure(
            frame,
            pred,
            ids,
            scores,
            recovered,
            person=person,
            lifted=lifted,
            false_detections=false_detections,
            pred_label=pred_label,
            show_gt=show_gt,
            show_points=show_points,
            show_frustum=show_frustum,
            voxel_size=voxel_size,
            max_points=max_points,
            crop_margin=crop_margin,
            fit_margin=fit_margin,
            frustum_depth=frustum_depth,
            title=title,
            height=height,
        )
    gt = frame.joints3d()
    valid = frame.valid()
    if pred is not None and len(pred) != n:
        raise ShapeError(
            f"pred has {len(pred)} people but the frame has {n}; expected predictions "
            "aligned with frame.people (use rposelib.viz.align_predictions), or pass "
            "track_ids to draw them as they are"
        )
    if lifted is not None:
        lifted = as_poses(lifted, "lifted")
        if len(lifted) != n:
            raise ShapeError(f"lifted has {len(lifted)} people but the frame has {n}")
    if person is not None and not 0 <= person < n:
        raise ValueRangeError(f"person {person} out of range; the frame has {n} people")
    people = list(range(n)) if person is None else [person]
    single = people[0] if len(people) == 1 else None  # the one person this view shows
    if show_frustum is None:
        show_frustum = single is None
    # (P,) bool: people with at least one predicted joint (a missed person gets no traces)
    found = np.ones(n, bool) if pred is None else np.any(np.isfinite(pred), axis=(1, 2))

    traces: list[go.Scatter3d] = []
    if show_points:
        pts = depth_point_cloud(frame.depth, frame.camera, voxel_size, None, None)
        if n and crop_margin is not None and len(pts):
            shown = gt[people].reshape(-1, 3)
            lo, hi = shown.min(0) - crop_margin, shown.max(0) + crop_margin
            pts = pts[np.all((pts >= lo) & (pts <= hi), axis=1)]
        if max_points is not None and len(pts) > max_points:
            keep = np.random.default_rng(0).choice(len(pts), size=max_points, replace=False)
            pts = pts[np.sort(keep)]
        traces.append(point_cloud_trace(pts))
    if show_frustum:
        traces.append(frustum_trace(frame.camera, depth=frustum_depth))
    errors = per_joint_errors_cm(pred, gt) if pred is not None and n else None
    first_colourbar = True
    for i in people:
        if show_gt:
            traces += skeleton_traces(gt[i], "GT", i, valid=valid[i], marker_size=2.5)
        if pred is not None and found[i]:
            traces += skeleton_traces(
                pred[i],
                pred_label,
                i,
                colour=person_colour(i, 0.55),
                errors_cm=errors[i],
                error_cmax_cm=error_cmax_cm,
                valid=valid[i],
                dash="dash",
                show_colorbar=first_colourbar,
                scores=None if scores is None else scores[i],
                recovered=None if recovered is None else recovered[i],
            )
            first_colourbar = False
        if lifted is not None and np.any(np.isfinite(lifted[i])):
            traces.append(lifted_trace(lifted[i], i))
    if person is None:
        traces += _false_detection_traces(false_detections)
    fig = go.Figure(traces)
    if title is None:  # MPJPE over labelled joints, as rposelib.viz.browse.person_errors
        title = _default_title(
            frame,
            person,
            None if errors is None else np.where(valid, errors, np.nan),
            None if pred is None else found,
            pred_label,
        )
    box = None
    if single is not None and fit_margin is not None:
        box = joints_box(
            gt[single],
            None if pred is None else pred[single],
            None if lifted is None else lifted[single],
            None if person is not None else false_detections,  # drawn only with everyone
            margin=fit_margin,
        )
    return _finish_layout(fig, title, box, height)


def _false_detection_traces(false_detections: np.ndarray | None) -> list[go.Scatter3d]:
    """Grey skeletons of predicted people matched to no one (``"false det ... q<k>"``)."""
    traces: list[go.Scatter3d] = []
    if false_detections is None or not np.size(false_detections):
        return traces
    for k, q in enumerate(as_poses(false_detections, "false_detections")):
        bones, joints = skeleton_traces(q, "false det", k, colour="rgba(110,110,110,0.9)")
        bones.name, joints.name = f"false det bones q{k}", f"false det joints q{k}"
        joints.text = [t.replace(f"false det p{k}", f"false detection q{k}") for t in joints.text]
        traces += [bones, joints]
    return traces


def _finish_layout(
    fig: go.Figure, title: str, box: tuple[np.ndarray, np.ndarray] | None, height: int
) -> go.Figure:
    fig.update_layout(
        title=dict(text=title, font=dict(size=14)),
        scene=scene_layout(box),
        height=height,
        margin=dict(l=0, r=0, t=40, b=0),
        legend=dict(itemsizing="constant", orientation="h", y=0.0, x=0.0, yanchor="top"),
        template="plotly_white",
    )
    return fig


def _cloud(
    frame: Frame,
    shown: np.ndarray,
    voxel_size: float,
    max_points: int | None,
    crop_margin: float | None,
) -> np.ndarray:
    """The frame's point cloud, cropped to ``crop_margin`` around ``shown`` (K, 3), capped."""
    pts = depth_point_cloud(frame.depth, frame.camera, voxel_size, None, None)
    shown = shown[np.all(np.isfinite(shown), axis=1)]
    if len(shown) and crop_margin is not None and len(pts):
        lo, hi = shown.min(0) - crop_margin, shown.max(0) + crop_margin
        pts = pts[np.all((pts >= lo) & (pts <= hi), axis=1)]
    if max_points is not None and len(pts) > max_points:
        keep = np.random.default_rng(0).choice(len(pts), size=max_points, replace=False)
        pts = pts[np.sort(keep)]
    return pts


def _free_figure(
    frame: Frame,
    pred: np.ndarray,
    ids: np.ndarray | None,
    scores: np.ndarray | None,
    recovered: np.ndarray | None,
    *,
    person: int | None,
    lifted: np.ndarray | None,
    false_detections: np.ndarray | None,
    pred_label: str,
    show_gt: bool,
    show_points: bool,
    show_frustum: bool | None,
    voxel_size: float,
    max_points: int | None,
    crop_margin: float | None,
    fit_margin: float | None,
    frustum_depth: float,
    title: str | None,
    height: int,
) -> go.Figure:
    """:func:`frame_figure` for free predictions (the rows of ``pred`` are the people)."""
    p, n = len(pred), len(frame.people)
    if lifted is not None:
        lifted = as_poses(lifted, "lifted")
        if len(lifted) != p:
            raise ShapeError(
                f"lifted has {len(lifted)} people but pred has {p}; "
                "expected one row per row of pred"
            )
    if person is not None:
        if n:
            raise ValueRangeError(
                "person selects one of frame.people, but with track_ids the predictions are "
                "not aligned with them; leave person out, or align the predictions "
                "(rposelib.viz.align_predictions) and leave track_ids out"
            )
        if not 0 <= person < p:
            raise ValueRangeError(f"person {person} out of range; pred has {p} people")
    found = np.any(np.isfinite(pred), axis=(1, 2))  # (P,) rows with a joint to draw
    rows = [r for r in (range(p) if person is None else [person]) if found[r]]
    single = rows[0] if len(rows) == 1 and not n else None  # the one person this view shows
    if show_frustum is None:
        show_frustum = single is None
    gt = frame.joints3d() if n and show_gt else np.zeros((0, NUM_JOINTS, 3), np.float32)
    names = (
        [f"track {t}" for t in ids] if ids is not None else [f"{pred_label} {r}" for r in range(p)]
    )

    traces: list[go.Scatter3d] = []
    if show_points:
        shown = np.concatenate([pred[rows].reshape(-1, 3), gt.reshape(-1, 3)])
        traces.append(point_cloud_trace(_cloud(frame, shown, voxel_size, max_points, crop_margin)))
    if show_frustum:
        traces.append(frustum_trace(frame.camera, depth=frustum_depth))
    valid = frame.valid()
    for i in range(len(gt)):  # ground truth, if any, in grey: the colours belong to the tracks
        traces += skeleton_traces(
            gt[i], "GT", i, colour="rgba(70,70,70,0.8)", valid=valid[i], marker_size=2.5
        )
    for r in rows:
        colour = track_colour(int(ids[r])) if ids is not None else person_colour(r)
        traces += skeleton_traces(
            pred[r],
            pred_label,
            r,
            colour=colour,
            scores=None if scores is None else scores[r],
            recovered=None if recovered is None else recovered[r],
            name=names[r],
        )
        if lifted is not None and np.any(np.isfinite(lifted[r])):
            lt = lifted_trace(lifted[r], r)
            lt.marker.color = colour
            lt.text = [f"{names[r]} lifted<br>{j}" for j in JOINT_NAMES]
            traces.append(lt)
    if person is None:
        traces += _false_detection_traces(false_detections)
    fig = go.Figure(traces)
    if title is None:
        title = f"frame {_frame_name(frame)}".strip()
        if person is not None:
            title += f" — {names[person]}"
        else:
            what = "tracks " + ", ".join(str(int(ids[r])) for r in rows) if ids is not None else ""
            title += f" — {len(rows)} {'person' if len(rows) == 1 else 'people'} ({pred_label})"
            title += f": {what}" if what and rows else ""
    box = None
    if single is not None and fit_margin is not None:
        box = joints_box(
            pred[single], None if lifted is None else lifted[single], margin=fit_margin
        )
    return _finish_layout(fig, title, box, height)


def _frame_name(frame: Frame) -> str:
    """The frame's id from its meta (``frame_id``, ``id`` or preset #index), or ``""``."""
    meta = frame.meta
    name = meta.get("frame_id", meta.get("id", ""))
    if name == "" and "index" in meta:
        name = f"{meta.get('preset', '')} #{meta['index']}".strip()
    return str(name)


def _default_title(
    frame: Frame,
    person: int | None,
    errors: np.ndarray | None,
    found: np.ndarray | None = None,
    pred_label: str = "pred",
) -> str:
    name = _frame_name(frame)
    t = f"frame {name}" if name != "" else "frame"
    t += " — all people" if person is None else f" — person {person}"
    if errors is not None and errors.size:
        sel = errors if person is None else errors[person : person + 1]
        if np.any(np.isfinite(sel)):
            t += f" — MPJPE {float(np.nanmean(sel)):.1f} cm"
    if found is not None and len(found):
        if person is not None and not found[person]:
            t += f" — not found by {pred_label}"
        elif person is None and not found.all():
            t += f" — {int((~found).sum())} of {len(found)} not found by {pred_label}"
    return t


def figure_nbytes(fig: go.Figure) -> int:
    """Size in bytes of the figure's JSON (what a notebook output or HTML embeds)."""
    return len(fig.to_json().encode("utf-8"))
