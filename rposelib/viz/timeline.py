"""The identity timeline of a tracked sequence: which track each true person got, frame by frame.

One row per ground-truth person, one column per frame; each cell is the track
identity the tracker gave the prediction matched to that person
(:func:`rposelib.metrics.match_people`, Hungarian on the mean joint distance
with a gate), :data:`TENTATIVE` (``-1``) when it was matched to a track not yet
confirmed, or :data:`MISSED` (``-2``) when no prediction matched. A row of one
colour is a person tracked without an identity switch; a change of colour
inside a row is a switch.

:func:`plot_track_timeline` draws each track in its track colour,
:func:`rposelib.viz.overlay.track_rgb`, the colour the same track has in the
overlay video (``rpose run``'s ``overlay.mp4``) and in the 3D views
(``frame_figure(..., track_ids=...)``, ``sequence_figure``), tentative tracks in
the untracked grey, missed frames blank, with a legend beside the axes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Patch

from rposelib.errors import ShapeError
from rposelib.metrics.pose3d import match_people
from rposelib.viz.overlay import track_rgb

__all__ = ["MISSED", "TENTATIVE", "TrackTimeline", "identity_timeline", "plot_track_timeline"]

#: Cell value of a frame where the person was matched to a tentative track (no identity yet).
TENTATIVE = -1
#: Cell value of a frame where no prediction matched the person.
MISSED = -2


@dataclass(frozen=True)
class TrackTimeline:
    """Track identity per ground-truth person and frame.

    Attributes:
        person_ids: (G,) the ground-truth identities, one per row, ascending.
        tracks: (G, T) int64: the track id matched to person ``person_ids[g]`` in
            frame ``t``, :data:`TENTATIVE` or :data:`MISSED`.
    """

    person_ids: list[int]
    tracks: np.ndarray

    def track_ids(self) -> list[int]:
        """The confirmed track ids that appear, ascending."""
        return sorted(int(i) for i in np.unique(self.tracks) if i >= 0)

    def switches(self) -> list[int]:
        """Identity switches per person (row): changes from one confirmed id to another.

        Missed and tentative frames do not reset the last identity, as in
        :func:`rposelib.metrics.tracking.evaluate_tracking`.
        """
        out = []
        for row in self.tracks:
            ids = row[row >= 0]
            out.append(int(np.count_nonzero(ids[1:] != ids[:-1])))
        return out


def identity_timeline(
    gt_poses: Sequence[np.ndarray],
    gt_ids: Sequence[Sequence[int]],
    pred_poses: Sequence[np.ndarray],
    pred_ids: Sequence[Sequence[int]],
    gt_valid: Sequence[np.ndarray] | None = None,
    gate: float = 0.5,
) -> TrackTimeline:
    """Match the predictions to the ground truth in every frame and record the track ids.

    Args:
        gt_poses: per frame (G_t, J, 3) metres.
        gt_ids: per frame (G_t,) ground-truth identities.
        pred_poses: per frame (P_t, J, 3) metres.
        pred_ids: per frame (P_t,) track ids (``-1`` = tentative).
        gt_valid: per frame (G_t, J) bool, labelled joints (default all).
        gate: largest mean joint distance of a match, metres.

    Returns:
        A :class:`TrackTimeline` with one row per distinct ground-truth identity.

    Raises:
        ShapeError: the sequences differ in length, or a frame's ids do not
            match its number of people.
    """
    n = len(gt_poses)
    if not (len(gt_ids) == len(pred_poses) == len(pred_ids) == n):
        raise ShapeError(
            f"gt_poses, gt_ids, pred_poses, pred_ids must have one entry per frame; got "
            f"{n}, {len(gt_ids)}, {len(pred_poses)}, {len(pred_ids)}"
        )
    gids = [np.asarray(g, dtype=np.int64).reshape(-1) for g in gt_ids]
    pids = [np.asarray(p, dtype=np.int64).reshape(-1) for p in pred_ids]
    for t in range(n):
        if len(gids[t]) != len(gt_poses[t]) or len(pids[t]) != len(pred_poses[t]):
            raise ShapeError(
                f"frame {t}: {len(gids[t])} ground-truth ids for {len(gt_poses[t])} people and "
                f"{len(pids[t])} track ids for {len(pred_poses[t])} predictions; expected equal"
            )
    people = sorted({int(i) for g in gids for i in g})
    row = {pid: r for r, pid in enumerate(people)}
    tracks = np.full((len(people), n), MISSED, dtype=np.int64)
    for t in range(n):
        if not len(gids[t]) or not len(pids[t]):
            continue
        valid = None if gt_valid is None else gt_valid[t]
        m = match_people(pred_poses[t], gt_poses[t], gt_valid=valid, gate=gate)
        for r, c in m.pairs:
            tracks[row[int(gids[t][c])], t] = max(int(pids[t][r]), TENTATIVE)
    return TrackTimeline(people, tracks)


def _runs(row: np.ndarray) -> list[tuple[int, int, int]]:
    """(value, first frame, length) of each run of equal values in a row."""
    edges = np.flatnonzero(np.diff(row)) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [len(row)]])
    return [(int(row[s]), int(s), int(e - s)) for s, e in zip(starts, ends, strict=True)]


def plot_track_timeline(
    timeline: TrackTimeline,
    ax: Any = None,
    fps: float | None = None,
    title: str | None = None,
) -> Any:
    """Draw the timeline: one bar per person, coloured by track id, with a legend.

    Each run of frames with the same track is one bar segment in
    :func:`rposelib.viz.overlay.track_rgb` of that id (the video's and the 3D
    views' colour), tentative frames in the untracked grey, missed frames left
    blank. The legend (one entry per track, then "tentative" when there is any)
    stands to the right of the axes, so it covers no bar.

    Args:
        timeline: from :func:`identity_timeline`.
        ax: a matplotlib Axes (None: a new figure sized to the rows).
        fps: frames per second; when given, a top axis shows the time in seconds.
        title: axes title (None: a default naming the switches).

    Returns:
        The matplotlib Axes.
    """
    g, n = timeline.tracks.shape
    if ax is None:
        _, ax = plt.subplots(figsize=(10, 0.9 + 0.45 * max(g, 1)))
    for r, row in enumerate(timeline.tracks):
        for value, start, length in _runs(row):
            if value == MISSED:
                continue
            ax.broken_barh(
                [(start - 0.5, length)], (r - 0.4, 0.8), facecolors=[track_rgb(value)], lw=0
            )
    ax.set_xlim(-0.5, n - 0.5)
    ax.set_ylim(g - 0.5, -0.5)  # first person on top
    ax.set_yticks(range(g), [f"person {i}" for i in timeline.person_ids])
    ax.set_xlabel("frame")
    if fps:
        top = ax.secondary_xaxis("top", functions=(lambda f: f / fps, lambda s: s * fps))
        top.set_xlabel("time (s)")
    handles = [Patch(color=track_rgb(i), label=f"track {i}") for i in timeline.track_ids()]
    if np.any(timeline.tracks == TENTATIVE):
        handles.append(Patch(color=track_rgb(TENTATIVE), label="tentative (id -1)"))
    if np.any(timeline.tracks == MISSED):
        handles.append(Patch(facecolor="white", edgecolor="0.6", label="missed (blank)"))
    ax.legend(
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        borderaxespad=0.0,
        frameon=False,
        fontsize="small",
    )
    if title is None:
        title = f"track identity of each ground-truth person ({sum(timeline.switches())} switches)"
    ax.set_title(title)
    return ax
