"""The identity timeline of a tracked sequence: which track each true person got, frame by frame.

The timeline itself is a metric, computed in :mod:`rposelib.metrics.tracking`
(:func:`identity_timeline`, :class:`TrackTimeline`, re-exported here): one row
per ground-truth person, one column per frame; each cell is the track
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

from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Patch

from rposelib.metrics.tracking import MISSED, TENTATIVE, TrackTimeline, identity_timeline
from rposelib.viz.overlay import track_rgb

__all__ = ["MISSED", "TENTATIVE", "TrackTimeline", "identity_timeline", "plot_track_timeline"]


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
