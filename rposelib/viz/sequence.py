"""A sequence of depth frames with tracked people, as one animated plotly figure.

:func:`sequence_figure` draws, per time step, the frame's down-sampled point
cloud and every tracked person's skeleton coloured by track id
(:func:`rposelib.viz.overlay.track_colour`, the colours of :func:`frame_figure`
and :func:`overlay_image`), plus the last ``trail_s`` seconds of each track's
torso as a line. A time slider and play / pause buttons step through plotly
animation frames; the axis ranges are fixed to the box around the whole
sequence, so the view does not jump from frame to frame.

The figure keeps one trace per track and layer for the whole sequence (a track
absent at a time step has empty data there), so the legend lists every track
once and a frame only carries what changes: coordinates, the hover text of the
joints, and the cloud's depth shading quantised to uint8. To keep long
sequences small the scene's coordinates are **millimetres** (the cloud as int16
typed arrays, 2 bytes a coordinate; skeletons as float32, whose NaN gaps
separate the bones), while the axis ticks are labelled in metres and the hover
text names joints, not coordinates: 100 frames of 3000 points weigh about
3.5 MB of JSON (:func:`rposelib.viz.figure_nbytes`; float32 metres would take
twice that). :func:`rposelib.viz.export_html` writes the figure to one
self-contained HTML file.

Trace names: ``"point cloud"``, then per track ``"track <id>"`` (joints, the
legend entry), ``"track <id> bones"`` and ``"track <id> trail"``; people with a
negative track id (not tracked) share the grey ``"untracked <k>"`` traces, and
without ``track_ids`` people are drawn by row as ``"person <r>"``.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
import plotly.graph_objects as go
from tqdm import tqdm

from rposelib.camera import Camera
from rposelib.errors import ShapeError, ValueRangeError, describe_array
from rposelib.frames import Frame
from rposelib.skeleton import TORSO
from rposelib.viz.overlay import UNTRACKED_RGB, track_colour, track_id_array
from rposelib.viz.traces import (
    MM_PER_M,
    bone_polyline,
    joint_flags,
    joint_hover_texts,
    joint_scores,
    people_poses,
    person_colour,
    scene_layout,
    xyz_mm,
)
from rposelib.viz.viewer3d import depth_point_cloud

__all__ = ["sequence_figure"]

#: Grey shading of the point cloud, near (dark) to far (light).
_CLOUD_COLORSCALE = [[0.0, "rgb(35,35,35)"], [1.0, "rgb(190,190,190)"]]

_UNTRACKED_CSS = "rgba({},{},{},0.9)".format(*(int(round(c * 255)) for c in UNTRACKED_RGB))

_EMPTY = np.zeros(0, np.float32)

#: Farthest cloud coordinate that int16 millimetres hold, metres (points beyond are dropped).
_INT16_M = 32.767


def _depths(depths: Sequence[np.ndarray | Frame] | np.ndarray, camera: Camera | None):
    """(list of (H, W) float32 depth frames, camera) from frames or arrays."""
    items = list(depths)
    if not items:
        raise ValueRangeError("sequence_figure needs at least one frame, got none")
    if isinstance(items[0], Frame):
        camera = camera or items[0].camera
        out = [np.asarray(f.depth, np.float32) for f in items]
    else:
        out = [np.asarray(d, np.float32) for d in items]
    if camera is None:
        raise ValueRangeError("camera is None; pass the depth frames' Camera (or Frame objects)")
    for t, d in enumerate(out):
        if d.shape != camera.shape:
            raise ShapeError(
                f"depths[{t}] has {describe_array(d)}, expected {camera.shape} (H, W) metres "
                f"for camera {camera.name}"
            )
    return out, camera


def _per_step(seq: Sequence | None, n: int, name: str) -> list:
    if seq is None:
        return [None] * n
    seq = list(seq)
    if len(seq) != n:
        raise ShapeError(f"{name} has {len(seq)} time steps, expected {n} (one per depth frame)")
    return seq


def _slots(ids: np.ndarray | None, p: int) -> list[tuple[str, int]]:
    """The trace group of each person of one time step: a track, an untracked slot, or a row."""
    if ids is None:
        return [("row", r) for r in range(p)]
    out, k = [], 0
    for t in ids:
        if t >= 0:
            out.append(("track", int(t)))
        else:
            out.append(("untracked", k))
            k += 1
    return out


def _slot_style(slot: tuple[str, int]) -> tuple[str, str, str]:
    """(name, legend group, colour) of a trace group."""
    kind, v = slot
    if kind == "track":
        return f"track {v}", f"track {v}", track_colour(v)
    if kind == "untracked":
        return f"untracked {v}", "untracked", _UNTRACKED_CSS
    return f"person {v}", f"person {v}", person_colour(v)


def _metre_ticks(lo: float, hi: float, target: int = 6) -> dict:
    """Settings of a millimetre axis from ``lo`` to ``hi`` metres, its ticks labelled in metres."""
    span = hi - lo
    step = next((st for st in (0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 5.0) if span / st <= target), 10.0)
    ticks = np.arange(np.ceil(lo / step) * step, hi + 1e-9, step)
    return dict(
        range=[round(lo * MM_PER_M, 1), round(hi * MM_PER_M, 1)],
        tickvals=[round(float(t) * MM_PER_M, 1) for t in ticks],
        ticktext=[f"{float(t):g}" for t in np.round(ticks, 3)],
    )


def _scene(box: tuple[np.ndarray, np.ndarray]) -> dict:
    """:func:`scene_layout` of ``box`` (metres) for the millimetre scene, ticks in metres."""
    scene = scene_layout(box)
    for axis, a, b in zip("xyz", box[0], box[1], strict=True):
        scene[f"{axis}axis"].update(_metre_ticks(float(a), float(b)))
    return scene


def sequence_figure(
    depths: Sequence[np.ndarray | Frame] | np.ndarray,
    camera: Camera | None,
    poses: Sequence[np.ndarray],
    track_ids: Sequence[np.ndarray | Sequence[int]] | None = None,
    scores: Sequence[np.ndarray] | None = None,
    *,
    recovered: Sequence[np.ndarray] | None = None,
    fps: float = 15.0,
    trail_s: float | None = 1.0,
    max_points: int | None = 3000,
    voxel_size: float = 0.05,
    max_depth: float | None = None,
    title: str | None = None,
    height: int = 600,
    seed: int = 0,
    progress: bool = True,
) -> go.Figure:
    """An animated 3D view of a depth sequence and its tracked people.

    Args:
        depths: T depth frames, (H, W) float32 metres (0 = no reading), as a
            list, a (T, H, W) array, or a list of :class:`Frame` (their ground
            truth, if any, is not drawn).
        camera: the frames' intrinsics (None: the first Frame's camera).
        poses: per time step t, (P_t, J, 3) float32 metres, camera frame (NaN:
            missing joint; P_t may be 0).
        track_ids: per time step, (P_t,) integer track ids, stable over time
            (negative: not tracked, drawn grey), or None (people drawn by row,
            without trails).
        scores: per time step, (P_t, J) float32 2D scores in [0, 1] (0 = not
            detected), shown on hover, or None.
        recovered: per time step, (P_t, J) bool, joints the limb prior filled
            in (said on hover), or None.
        fps: frame rate of the sequence, frames per second: playback speed,
            slider labels (seconds) and trail length.
        trail_s: seconds of each track's torso path drawn behind it (0 or None:
            no trails).
        max_points: most cloud points per frame (None: no cap); with
            ``voxel_size`` this sets the figure's size (about 10 bytes of JSON per
            point and frame).
        voxel_size: voxel side of the cloud down-sampling, metres.
        max_depth: drop depth readings farther than this, metres (None: keep all;
            cloud points beyond 32.7 m, which int16 millimetres cannot hold, are
            dropped with a warning that counts them).
        title: figure title (default: frame and track counts).
        height: figure height, px.
        seed: seed of the random subset of cloud points.
        progress: show a progress bar while the frames are built.

    Returns:
        A ``go.Figure`` with T animation frames named ``"0"`` ... ``"T-1"``, a
        slider with T steps and play / pause buttons; traces named as in the
        module docstring.

    Raises:
        ShapeError: a per-step array has the wrong shape, or a list has the wrong
            number of time steps (the message names the argument and step).
        ValueRangeError: no frames, no camera, a bad ``fps``, or a track id
            twice in one time step.
    """
    clouds_depth, camera = _depths(depths, camera)
    n_t = len(clouds_depth)
    if not fps > 0:
        raise ValueRangeError(f"fps must be > 0 frames per second, got {fps}")
    pose_list = _per_step(poses, n_t, "poses")
    id_list = _per_step(track_ids, n_t, "track_ids")
    score_list = _per_step(scores, n_t, "scores")
    rec_list = _per_step(recovered, n_t, "recovered")
    steps = []  # per t: list of (slot, joints (J, 3), scores | None, recovered | None)
    for t in range(n_t):
        pt = people_poses(pose_list[t], f"poses[{t}]")
        p = len(pt)
        ids = None if track_ids is None else track_id_array(id_list[t], p, f"track_ids[{t}]")
        sc = None if score_list[t] is None else joint_scores(score_list[t], p, f"scores[{t}]")
        rc = None if rec_list[t] is None else joint_flags(rec_list[t], p, f"recovered[{t}]")
        if ids is not None:
            tracked = ids[ids >= 0]
            if len(np.unique(tracked)) != len(tracked):
                raise ValueRangeError(
                    f"track_ids[{t}] = {ids.tolist()} holds a track id twice; expected each "
                    "track at most once per time step"
                )
        steps.append(
            [
                (slot, pt[r], None if sc is None else sc[r], None if rc is None else rc[r])
                for r, slot in enumerate(_slots(ids, p))
            ]
        )
    slots = sorted({s for people in steps for s, *_ in people}, key=lambda s: (s[0] != "track", s))
    trail_n = int(round(trail_s * fps)) if trail_s and track_ids is not None else 0
    # torso path of each track over time: (T, 3), NaN where absent (untracked people: no trail)
    torso = {s: np.full((n_t, 3), np.nan, np.float32) for s in slots if s[0] == "track"}
    for t, people in enumerate(steps):
        for s, j, _, _ in people:
            if s in torso:
                torso[s][t] = j[TORSO]

    clouds = []
    dropped = 0
    for t in tqdm(range(n_t), desc="point clouds", disable=not progress or n_t < 20, leave=False):
        pts = depth_point_cloud(
            clouds_depth[t], camera, voxel_size, max_points, max_depth, seed + t
        )
        far = np.any(np.abs(pts) >= _INT16_M, axis=1)  # beyond what int16 millimetres hold
        dropped += int(far.sum())
        clouds.append(pts[~far])
    if dropped:
        warnings.warn(
            f"sequence_figure dropped {dropped} cloud points farther than {_INT16_M} m",
            stacklevel=2,
        )
    box = _sequence_box(clouds, steps)
    zlo, zhi = float(box[0][2]), float(box[1][2])

    def cloud_data(pts: np.ndarray) -> dict:
        shade = np.round((pts[:, 2] - zlo) / max(zhi - zlo, 1e-6) * 255.0)
        colour = np.clip(shade, 0, 255).astype(np.uint8)
        return dict(**xyz_mm(pts, np.int16), marker=dict(color=colour))

    def frame_data(t: int) -> list[dict]:
        data = [cloud_data(clouds[t])]
        here = {s: (j, sc, rc) for s, j, sc, rc in steps[t]}
        for s in slots:
            name = _slot_style(s)[0]
            if s in here:
                j, sc, rc = here[s]
                data.append(xyz_mm(bone_polyline(j)))
                data.append(
                    dict(
                        **xyz_mm(j),
                        text=joint_hover_texts(
                            name, scores=sc, recovered=rc, mark_undetected=False
                        ),
                    )
                )
            else:
                data.append(xyz_mm(_EMPTY))
                data.append(dict(**xyz_mm(_EMPTY), text=[]))
            if trail_n and s in torso:
                data.append(xyz_mm(torso[s][max(0, t - trail_n) : t + 1]))
        return data

    traces: list[go.Scatter3d] = [
        go.Scatter3d(
            mode="markers",
            marker=dict(size=1.5, colorscale=_CLOUD_COLORSCALE, cmin=0, cmax=255, opacity=0.7),
            name="point cloud",
            hoverinfo="skip",
        )
    ]
    for s in slots:
        name, group, colour = _slot_style(s)
        first_of_group = s[0] != "untracked" or s[1] == 0
        traces.append(
            go.Scatter3d(
                mode="lines",
                line=dict(color=colour, width=5),
                name=f"{name} bones",
                legendgroup=group,
                showlegend=False,
                hoverinfo="skip",
                connectgaps=False,
            )
        )
        traces.append(
            go.Scatter3d(
                mode="markers",
                marker=dict(size=3.5, color=colour),
                name=name if s[0] != "untracked" else "untracked",
                legendgroup=group,
                showlegend=first_of_group,
                hovertemplate="%{text}<extra></extra>",
            )
        )
        if trail_n and s in torso:
            traces.append(
                go.Scatter3d(
                    mode="lines",
                    line=dict(color=colour, width=3, dash="dot"),
                    name=f"{name} trail",
                    legendgroup=group,
                    showlegend=False,
                    hoverinfo="skip",
                    connectgaps=False,
                )
            )
    fig = go.Figure(traces)
    for trace, d in zip(fig.data, frame_data(0), strict=True):
        trace.update(d)
    indices = list(range(len(traces)))
    fig.frames = [dict(data=frame_data(t), name=str(t), traces=indices) for t in range(n_t)]
    if title is None:
        n_tracks = sum(s[0] == "track" for s in slots)
        title = f"{n_t} frames at {fps:g} fps"
        title += f" — {n_tracks} tracks" if track_ids is not None else ""
    frame_ms = 1000.0 / fps
    play = dict(
        frame=dict(duration=frame_ms, redraw=True),
        fromcurrent=True,
        mode="immediate",
        transition=dict(duration=0),
    )
    still = dict(frame=dict(duration=0, redraw=True), mode="immediate", transition=dict(duration=0))
    fig.update_layout(
        title=dict(text=title, font=dict(size=14), y=0.98, yanchor="top"),
        scene=_scene(box),
        height=height,
        margin=dict(l=0, r=0, t=70, b=0),
        legend=dict(itemsizing="constant", orientation="h", y=1.0, x=0.0, yanchor="bottom"),
        template="plotly_white",
        updatemenus=[
            dict(
                type="buttons",
                direction="left",
                x=0.0,
                y=0.0,
                xanchor="left",
                yanchor="top",
                pad=dict(t=30, r=10),
                showactive=False,
                buttons=[
                    dict(label="▶ play", method="animate", args=[None, play]),
                    dict(
                        label="❚❚ pause",
                        method="animate",
                        args=[[None], dict(still, frame=dict(duration=0, redraw=False))],
                    ),
                ],
            )
        ],
        sliders=[
            dict(
                active=0,
                x=0.16,
                y=0.0,
                len=0.84,
                xanchor="left",
                yanchor="top",
                pad=dict(t=20, b=10),
                currentvalue=dict(prefix="t = ", suffix=" s", visible=True),
                steps=[
                    dict(label=f"{t / fps:.2f}", method="animate", args=[[str(t)], still])
                    for t in range(n_t)
                ],
            )
        ],
    )
    return fig


def _sequence_box(
    clouds: list[np.ndarray], steps: list[list[tuple]], margin: float = 0.1
) -> tuple[np.ndarray, np.ndarray]:
    """Box (lo, hi), two (3,) float64 arrays in metres, around every cloud and joint."""
    pts = [c for c in clouds if len(c)]
    pts += [np.asarray([j for _, j, _, _ in people]).reshape(-1, 3) for people in steps if people]
    allp = np.concatenate(pts).astype(np.float64) if pts else np.zeros((0, 3))
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    if not len(allp):  # nothing to show: a unit box in front of the camera
        return np.array([-1.0, -1.0, 0.0]), np.array([1.0, 1.0, 2.0])
    lo, hi = allp.min(0) - margin, allp.max(0) + margin
    return lo, np.maximum(hi, lo + 1e-3)
