"""The pieces every 3D viewer is built from: plotly traces, their checks, the scene.

:func:`~rposelib.viz.viewer3d.frame_figure` (one frame),
:func:`~rposelib.viz.sequence.sequence_figure` (a sequence over time) and the
browsers of :mod:`rposelib.viz.browse` draw with these helpers, in the camera
frame (OpenCV: x right, y down, z forward, metres):

* checks of the arrays a viewer is given: :func:`as_poses` ((P, J, 3) float32),
  :func:`people_poses` (the same, an empty array meaning no one),
  :func:`joint_scores`, :func:`joint_flags`; :func:`per_joint_errors_cm`;
* skeletons: :func:`bone_polyline` (one NaN-separated polyline of the limbs),
  :func:`skeleton_traces` (bones and joints, joints coloured by their error on
  :data:`ERROR_COLORSCALE`), :func:`joint_hover_texts`, :func:`person_colour`;
* other traces: :func:`point_cloud_trace`, :func:`frustum_trace`,
  :func:`lifted_trace`; :func:`xyz_mm`, the coordinates of a millimetre scene;
* the scene: :func:`scene_layout` (y down, true proportions), :func:`joints_box`.

Every array handed to plotly is float32 (or int16), which plotly serialises as
base64 typed arrays instead of decimal text. Trace names are those listed in
:mod:`rposelib.viz.viewer3d`.
"""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go

from rposelib.camera import Camera
from rposelib.errors import ShapeError, ValueRangeError, describe_array
from rposelib.skeleton import JOINT_NAMES, LIMB_ARRAY, NUM_JOINTS, PERSON_COLOURS

__all__ = [
    "ERROR_COLORSCALE",
    "MM_PER_M",
    "as_poses",
    "bone_polyline",
    "frustum_trace",
    "joint_flags",
    "joint_hover_texts",
    "joint_scores",
    "joints_box",
    "lifted_trace",
    "people_poses",
    "per_joint_errors_cm",
    "person_colour",
    "point_cloud_trace",
    "scene_layout",
    "skeleton_traces",
    "xyz_mm",
]

#: Green (small error) -> yellow -> red (large error) for per-joint errors in cm.
ERROR_COLORSCALE: list[list] = [
    [0.0, "rgb(26,152,80)"],
    [0.5, "rgb(254,224,139)"],
    [1.0, "rgb(215,48,39)"],
]


def person_colour(index: int, alpha: float = 1.0) -> str:
    """CSS colour of person ``index`` from :data:`rposelib.skeleton.PERSON_COLOURS`."""
    r, g, b = (PERSON_COLOURS[index % len(PERSON_COLOURS)] * 255).round().astype(int)
    return f"rgba({r},{g},{b},{alpha})"


def as_poses(a: np.ndarray, name: str) -> np.ndarray:
    """(P, J, 3) float32 from (J, 3) or (P, J, 3); NaN allowed (missing joints).

    Raises:
        ShapeError: any other shape (the message names the argument ``name``).
    """
    arr = np.asarray(a, dtype=np.float32)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1:] != (NUM_JOINTS, 3):
        raise ShapeError(
            f"{name} has {describe_array(np.asarray(a))}, "
            f"expected (P, {NUM_JOINTS}, 3) or ({NUM_JOINTS}, 3) metres"
        )
    return arr


def people_poses(a: np.ndarray, name: str) -> np.ndarray:
    """:func:`as_poses` of one time step's people, where an empty array means no one: (0, J, 3)."""
    return as_poses(a, name) if np.size(a) else np.zeros((0, NUM_JOINTS, 3), np.float32)


def per_joint_errors_cm(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Euclidean error per joint in centimetres.

    Args:
        pred: (P, J, 3) or (J, 3) metres; NaN marks a missing prediction.
        gt: same shape, metres.

    Returns:
        (P, J) float32 centimetres (NaN where ``pred`` is missing).
    """
    p, g = as_poses(pred, "pred"), as_poses(gt, "gt")
    if p.shape != g.shape:
        raise ShapeError(f"pred has shape {p.shape} but gt has {g.shape}; expected equal shapes")
    return (np.linalg.norm(p - g, axis=-1) * 100.0).astype(np.float32)


def bone_polyline(joints: np.ndarray) -> np.ndarray:
    """One polyline of a skeleton's bones, for a plotly lines trace.

    Args:
        joints: (J, 3) metres.

    Returns:
        (3 * L, 3) float32: parent, child and a NaN gap for every limb.
    """
    segs = np.full((len(LIMB_ARRAY), 3, 3), np.nan, dtype=np.float32)
    segs[:, 0] = joints[LIMB_ARRAY[:, 0]]
    segs[:, 1] = joints[LIMB_ARRAY[:, 1]]
    return segs.reshape(-1, 3)


def _per_joint(a: object, p: int, name: str, kinds: str, what: str) -> np.ndarray:
    """``a`` as an array after checking it is (p, J) of a dtype kind in ``kinds``, or ShapeError."""
    arr = np.asarray(a)
    if arr.shape != (p, NUM_JOINTS) or arr.dtype.kind not in kinds:
        raise ShapeError(
            f"{name} has {describe_array(arr)}, expected ({p}, {NUM_JOINTS}) {what} "
            "(one per joint of each predicted person)"
        )
    return arr


def joint_scores(scores: object, p: int, name: str = "scores") -> np.ndarray:
    """Check per-joint scores: (P, J) float32 in [0, 1] (0 = not detected), or ShapeError."""
    return _per_joint(scores, p, name, "fiub", "scores in [0, 1]").astype(np.float32)


def joint_flags(flags: object, p: int, name: str = "recovered") -> np.ndarray:
    """Check per-joint flags: (P, J) bool, or ShapeError."""
    return _per_joint(flags, p, name, "biu", "bool").astype(bool)


def joint_hover_texts(
    header: str,
    errors_cm: np.ndarray | None = None,
    valid: np.ndarray | None = None,
    scores: np.ndarray | None = None,
    recovered: np.ndarray | None = None,
    *,
    mark_undetected: bool = True,
) -> list[str]:
    """One hover string per joint: ``header``, the joint's name and what is known of it.

    Args:
        header: first line, e.g. ``"GT p0"`` or ``"track 3"``.
        errors_cm: (J,) per-joint error in cm (NaN: missing), or None.
        valid: (J,) bool ground-truth labels (an unlabelled joint says so), or None.
        scores: (J,) 2D scores in [0, 1], or None.
        recovered: (J,) bool, joints the limb prior filled in, or None.
        mark_undetected: add ``" (not detected)"`` after a score that is not > 0.

    Returns:
        J strings, lines joined by ``<br>``.
    """
    out = []
    for j, name in enumerate(JOINT_NAMES):
        t = f"{header}<br>{name}"
        if errors_cm is not None:
            e = float(errors_cm[j])
            t += "<br>error: missing" if not np.isfinite(e) else f"<br>error {e:.1f} cm"
        if scores is not None:
            sc = float(scores[j])
            t += f"<br>score {sc:.2f}" + (
                " (not detected)" if mark_undetected and not sc > 0 else ""
            )
        if recovered is not None and recovered[j]:
            t += "<br>recovered by the limb prior"
        if valid is not None and not valid[j]:
            t += "<br>(no label)"
        out.append(t)
    return out


#: Scene units per metre of a millimetre scene (:func:`xyz_mm`; ``sequence_figure``'s).
MM_PER_M = 1000.0


def xyz_mm(points: np.ndarray, dtype: type = np.float32) -> dict:
    """Plotly x, y, z of (N, 3) metres as millimetres of ``dtype`` (float32, or int16: rounded).

    Returns:
        ``dict(type="scatter3d", x=..., y=..., z=...)``, each a (N,) ``dtype`` array.
    """
    p = np.asarray(points, dtype=np.float32).reshape(-1, 3) * np.float32(MM_PER_M)
    if dtype is not np.float32:
        p = np.round(p)
    p = p.astype(dtype)
    return dict(type="scatter3d", x=p[:, 0].copy(), y=p[:, 1].copy(), z=p[:, 2].copy())


def skeleton_traces(
    joints3d: np.ndarray,
    label: str = "GT",
    person: int = 0,
    colour: str | None = None,
    errors_cm: np.ndarray | None = None,
    error_cmax_cm: float = 20.0,
    valid: np.ndarray | None = None,
    dash: str = "solid",
    show_colorbar: bool = False,
    marker_size: float = 3.5,
    *,
    scores: np.ndarray | None = None,
    recovered: np.ndarray | None = None,
    name: str | None = None,
) -> list[go.Scatter3d]:
    """Bones and joints of one skeleton as two plotly traces.

    Args:
        joints3d: (J, 3) metres, camera frame; NaN joints are left out.
        label: legend label, e.g. ``"GT"`` or ``"pred"``.
        person: person index (used in names and for the default colour).
        colour: CSS colour of the bones (default: the person's colour).
        errors_cm: (J,) per-joint error in cm; when given, joint markers are
            coloured by it on :data:`ERROR_COLORSCALE` from 0 to ``error_cmax_cm``
            and the hover text shows it.
        error_cmax_cm: error at the red end of the colour scale, cm.
        valid: (J,) bool ground-truth labels (unlabelled joints say so on hover).
        dash: line dash of the bones (``"solid"``, ``"dash"``, ...).
        show_colorbar: draw the error colour bar (once per figure).
        marker_size: joint marker size, px.
        scores: (J,) float32 2D scores in [0, 1] (0 = not detected), shown on hover.
        recovered: (J,) bool, joints the limb prior filled in: hollow markers,
            and said on hover.
        name: name of the skeleton (e.g. ``"track 3"``): the traces are then
            named ``name`` (joints, the legend entry) and ``"<name> bones"``,
            and the hover text starts with it.

    Returns:
        ``[bones, joints]``: a lines trace named ``"<label> bones p<person>"``
        and a markers trace named ``"<label> joints p<person>"`` (or, with
        ``name``, ``"<name> bones"`` and ``name``) whose ``text`` holds one
        hover string per joint (joint name, error in cm, score, recovered).
    """
    j3 = as_poses(joints3d, "joints3d")[0]
    valid = np.ones(NUM_JOINTS, bool) if valid is None else np.asarray(valid, bool)
    if valid.shape != (NUM_JOINTS,):
        raise ShapeError(f"valid has shape {valid.shape}, expected ({NUM_JOINTS},)")
    if errors_cm is not None:
        errors_cm = np.asarray(errors_cm, dtype=np.float32).reshape(-1)
        if errors_cm.shape != (NUM_JOINTS,):
            raise ShapeError(f"errors_cm has shape {errors_cm.shape}, expected ({NUM_JOINTS},)")
    if scores is not None:
        scores = joint_scores(np.reshape(scores, (1, -1)), 1, "scores")[0]
    if recovered is not None:
        recovered = joint_flags(np.reshape(recovered, (1, -1)), 1, "recovered")[0]
    colour = colour or person_colour(person)
    group = f"{label} p{person}" if name is None else name
    poly = bone_polyline(j3)
    bones = go.Scatter3d(
        x=poly[:, 0],
        y=poly[:, 1],
        z=poly[:, 2],
        mode="lines",
        line=dict(color=colour, width=5, dash=dash),
        name=f"{label} bones p{person}" if name is None else f"{name} bones",
        legendgroup=group,
        showlegend=False,
        hoverinfo="skip",
        connectgaps=False,
    )
    if errors_cm is not None:
        marker = dict(
            size=marker_size,
            color=np.nan_to_num(errors_cm, nan=error_cmax_cm).astype(np.float32),
            colorscale=ERROR_COLORSCALE,
            cmin=0.0,
            cmax=float(error_cmax_cm),
            showscale=show_colorbar,
            colorbar=dict(title=dict(text="error (cm)"), thickness=12, len=0.6),
            line=dict(color=colour, width=1),
        )
    else:
        marker = dict(size=marker_size, color=colour)
    if recovered is not None and recovered.any():
        marker["symbol"] = np.where(recovered, "circle-open", "circle").tolist()
    joints = go.Scatter3d(
        x=j3[:, 0],
        y=j3[:, 1],
        z=j3[:, 2],
        mode="markers",
        marker=marker,
        name=f"{label} joints p{person}" if name is None else name,
        legendgroup=group,
        text=joint_hover_texts(
            f"{label} p{person}" if name is None else name, errors_cm, valid, scores, recovered
        ),
        hovertemplate="%{text}<extra></extra>",
    )
    return [bones, joints]


def point_cloud_trace(points: np.ndarray, size: float = 1.5) -> go.Scatter3d:
    """The point cloud, (N, 3) float32 metres, coloured by depth (grey scale)."""
    pts = np.asarray(points, dtype=np.float32)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ShapeError(f"points has {describe_array(pts)}, expected (N, 3) metres")
    return go.Scatter3d(
        x=pts[:, 0],
        y=pts[:, 1],
        z=pts[:, 2],
        mode="markers",
        marker=dict(
            size=size,
            color=pts[:, 2],
            colorscale=[[0.0, "rgb(35,35,35)"], [1.0, "rgb(185,185,185)"]],
            opacity=0.7,
        ),
        name="point cloud",
        hoverinfo="skip",
    )


def frustum_trace(camera: Camera, depth: float = 1.0) -> go.Scatter3d:
    """Camera frustum: the optical centre joined to the image corners at ``depth`` metres."""
    if not depth > 0:
        raise ValueRangeError(f"frustum depth must be > 0 metres, got {depth}")
    w, h = camera.width - 0.5, camera.height - 0.5
    corners_uv = np.array([[-0.5, -0.5], [w, -0.5], [w, h], [-0.5, h]], dtype=np.float64)
    c = camera.lift(corners_uv, np.full(4, depth))
    o = np.zeros(3, np.float32)
    nan = np.full(3, np.nan, np.float32)
    path = [o, c[0], nan, o, c[1], nan, o, c[2], nan, o, c[3], nan, c[0], c[1], c[2], c[3], c[0]]
    p = np.asarray(path, dtype=np.float32)
    return go.Scatter3d(
        x=p[:, 0],
        y=p[:, 1],
        z=p[:, 2],
        mode="lines",
        line=dict(color="rgba(90,90,90,0.8)", width=2),
        name="frustum",
        hoverinfo="skip",
        connectgaps=False,
    )


def lifted_trace(points: np.ndarray, person: int = 0) -> go.Scatter3d:
    """Lifted 2D detections of one person, (J, 3) metres (NaN: not detected), as crosses."""
    p = as_poses(points, "lifted")[0]
    return go.Scatter3d(
        x=p[:, 0],
        y=p[:, 1],
        z=p[:, 2],
        mode="markers",
        marker=dict(size=3, symbol="x", color=person_colour(person, 0.9)),
        name=f"lifted p{person}",
        text=[f"lifted p{person}<br>{n}" for n in JOINT_NAMES],
        hovertemplate="%{text}<extra></extra>",
    )


def scene_layout(box: tuple[np.ndarray, np.ndarray] | None = None) -> dict:
    """Scene settings for the camera frame.

    y points down, so ``up`` is -y and the view looks along +z from behind (and
    a little above) the camera.

    Args:
        box: ``(lo, hi)``, two (3,) arrays in metres: fix the axis ranges to this
            box (what lies outside is clipped) with true proportions; None lets
            plotly fit the ranges to all the data.

    Returns:
        A dict for ``fig.update_layout(scene=...)``.
    """
    scene = dict(
        xaxis=dict(title=dict(text="x (m)")),
        yaxis=dict(title=dict(text="y (m)")),
        zaxis=dict(title=dict(text="z (m)")),
        aspectmode="data",
        camera=dict(up=dict(x=0, y=-1, z=0), eye=dict(x=0.3, y=-0.45, z=-1.25)),
    )
    if box is not None:
        lo, hi = (np.asarray(b, dtype=np.float64).reshape(3) for b in box)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
            raise ValueRangeError(f"box must hold finite lo < hi per axis, got lo={lo}, hi={hi}")
        ext = hi - lo
        ratio = ext / ext.max()
        for axis, a, b in zip("xyz", lo, hi, strict=True):
            scene[f"{axis}axis"]["range"] = [round(float(a), 4), round(float(b), 4)]
        scene["aspectmode"] = "manual"
        scene["aspectratio"] = {k: round(float(r), 4) for k, r in zip("xyz", ratio, strict=True)}
    return scene


def joints_box(*joints: np.ndarray | None, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box of the finite points among the given arrays, grown by ``margin``.

    Args:
        *joints: arrays (..., 3) metres (None and NaN entries are ignored).
        margin: metres added on every side.

    Returns:
        ``(lo, hi)``, two (3,) float64 arrays, metres.

    Raises:
        ValueRangeError: when no array holds a finite point.
    """
    pts = [np.asarray(j, dtype=np.float64).reshape(-1, 3) for j in joints if j is not None]
    pts = [p[np.all(np.isfinite(p), axis=1)] for p in pts]
    allp = np.concatenate(pts) if pts else np.zeros((0, 3))
    if not len(allp):
        raise ValueRangeError("joints_box got no finite point")
    return allp.min(0) - margin, allp.max(0) + margin
