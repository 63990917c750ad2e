"""Charts of results: precision/recall curves, per-part bars, the pipeline's cost per stage,
the person-matching cost matrix.

Methods are drawn in their colour of :mod:`rposelib.viz.palette` (the same in every
notebook); a name the palette does not know gets a colour of matplotlib's cycle that no
method uses.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import to_hex

from rposelib.errors import ShapeError, describe_array
from rposelib.metrics.pose2d import Pose2DReport
from rposelib.pipeline import STAGES
from rposelib.skeleton import BODY_PART_NAMES
from rposelib.viz.palette import METHOD_COLOURS

__all__ = ["plot_precision_recall", "plot_parts", "plot_cost", "plot_cost_matrix", "STAGE_COLOURS"]

#: Colour of each pipeline stage in :func:`plot_cost`: four steps of the cividis map, so that
#: no stage looks like a method of :mod:`rposelib.viz.palette`.
STAGE_COLOURS = {
    "cnn": "#002b62",
    "grouping": "#666970",
    "lifting": "#aea371",
    "regressor": "#f3db42",
}
STAGE_LABELS = {
    "cnn": "2D CNN",
    "grouping": "grouping (PAFs)",
    "lifting": "lifting + prior",
    "regressor": "regressor",
}


def _method_colours(names: list[str]) -> list[str]:
    """The palette colour of each name; a name the palette does not know takes a colour of
    matplotlib's cycle that no method of the palette uses (so it is mistaken for none)."""
    taken = {to_hex(c) for c in METHOD_COLOURS.values()}
    spare = iter(
        to_hex(c)
        for c in plt.rcParams["axes.prop_cycle"].by_key()["color"]
        if to_hex(c) not in taken
    )
    return [METHOD_COLOURS[n] if n in METHOD_COLOURS else next(spare, "#c7c7c7") for n in names]


def plot_precision_recall(reports: dict[str, Pose2DReport], ax: Any = None) -> Any:
    """Precision/recall curves (swept over the score threshold), one per report.

    Args:
        reports: name -> :class:`Pose2DReport`.
        ax: matplotlib axes (default: a new figure).

    Returns:
        The axes; the best point (maximum F) of each curve is marked.
    """

    if ax is None:
        _, ax = plt.subplots(figsize=(4.5, 4))
    for name, rep in reports.items():
        (line,) = ax.plot(rep.recall, rep.precision, label=f"{name} (max F {rep.max_fscore:.3f})")
        i = int(np.argmax(rep.fscore))
        ax.plot(rep.recall[i], rep.precision[i], "o", color=line.get_color())
    ax.set_xlabel("recall")
    ax.set_ylabel("precision")
    ax.set_xlim(0, 1.02)
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    return ax


def plot_parts(tables: dict, title: str, path: Path | None = None, metric: str = "ap", ax=None):
    """Per-part bars of every method (AP@10cm in % or MPJPE in cm); returns the figure.

    Args:
        tables: method name -> :class:`rposelib.metrics.PartTable`.
        title: the axes title.
        path: also save the figure there (PNG).
        metric: ``"ap"`` or ``"mpjpe"``.
        ax: draw into these axes (default: a new figure).
    """

    fig, ax = (ax.figure, ax) if ax is not None else plt.subplots(figsize=(9, 3.6))
    n = len(tables)
    w = 0.8 / max(n, 1)
    x = np.arange(len(BODY_PART_NAMES))
    colours = _method_colours(list(tables))
    for i, ((name, t), c) in enumerate(zip(tables.items(), colours, strict=True)):
        parts = t.ap_parts() if metric == "ap" else t.mpjpe_parts()
        ax.bar(
            x + (i - (n - 1) / 2) * w, [parts[p] for p in BODY_PART_NAMES], w, label=name, color=c
        )
    ax.set_xticks(x, BODY_PART_NAMES)
    if metric == "ap":
        thr = round(next(iter(tables.values())).threshold * 100) if tables else 10
        ax.set_ylabel(f"AP@{thr}cm (%)")
        ax.set_ylim(0, 100)
    else:
        ax.set_ylabel("MPJPE (cm)")
    ax.set_title(title)
    # beside the axes, so that it covers no bar
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def plot_cost(rows: list[dict], path: str | None = None) -> plt.Figure:
    """Stacked bars of the per-stage time against the number of people.

    One bar per row of :func:`rposelib.experiments.costs.cost_per_people`, side by side
    whatever the counts (``(1, 2, 4, 8)`` leaves no empty slot), labelled with the number
    of people asked for; the legend sits beside the axes.

    Args:
        rows: dicts with ``people`` and the milliseconds of every stage of
            :data:`rposelib.pipeline.STAGES`.
        path: also save the figure there (PNG).
    """

    fig, ax = plt.subplots(figsize=(8, 3.6))
    x = np.arange(len(rows))
    bottom = np.zeros(len(rows))
    for stage in STAGES:
        h = np.array([r[stage] for r in rows], dtype=float)
        ax.bar(x, h, 0.7, bottom=bottom, color=STAGE_COLOURS[stage], label=STAGE_LABELS[stage])
        bottom += h
    ax.set_xticks(x, [str(r["people"]) for r in rows])
    ax.set_xlabel("people in the frame")
    ax.set_ylabel("ms per frame (CPU, batch 1)")
    ax.set_title("Pipeline cost per stage against the number of people")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def plot_cost_matrix(
    cost: np.ndarray,
    pairs: np.ndarray | None = None,
    gate: float | None = None,
    vmax: float = 1.0,
    ax: Any = None,
) -> Any:
    """The person-matching cost matrix: one cell per (prediction, ground-truth person).

    Cells a match is allowed for are coloured by cost, from 0 to the gate (or ``vmax``
    without a gate), with a colorbar in metres; cells above the gate, which cannot match,
    are light grey; every cell carries its cost in metres, in black or white after the
    cell's brightness so that every number reads ("n/a": no joint in common, infinite
    cost). The chosen pairs are framed.

    Args:
        cost: (P, G) float metres, mean joint distance (inf = no common joint).
        pairs: (M, 2) int ``(prediction, ground-truth person)`` chosen by the matching.
        gate: the matching gate, metres (None: colour up to ``vmax``, no grey cells).
        vmax: the cost at which the colour map saturates without a gate, metres.
        ax: matplotlib axes (default: a new figure sized to the matrix).

    Returns:
        The axes.
    """
    c = np.asarray(cost, dtype=float)
    if c.ndim != 2:
        raise ShapeError(f"cost has {describe_array(c)}, expected (P, G) metres")
    n_pred, n_gt = c.shape
    if ax is None:
        _, ax = plt.subplots(figsize=(2.4 + 0.9 * max(n_gt, 1), 1.3 + 0.6 * max(n_pred, 1)))
    top = float(gate) if gate is not None else float(vmax)
    grey = np.array([0.88, 0.88, 0.88])
    cmap = plt.get_cmap("viridis").with_extremes(over=grey, bad=grey)
    if c.size:
        shown = np.where(np.isfinite(c), c, np.nan)
        if gate is None:
            shown = np.minimum(shown, top)
    else:  # nobody predicted (or nobody to find): an empty row
        shown = np.full((max(n_pred, 1), max(n_gt, 1)), np.nan)
    im = ax.imshow(shown, cmap=cmap, vmin=0.0, vmax=top, aspect="auto")
    for (r, k), v in np.ndenumerate(c):
        rgb = np.asarray(cmap(v / top) if np.isfinite(v) else grey)[:3]
        dark = float(rgb @ np.array([0.299, 0.587, 0.114])) < 0.5
        text = f"{v:.2f}" if np.isfinite(v) else "n/a"
        ax.text(k, r, text, ha="center", va="center", fontsize=9, color="w" if dark else "k")
    for r, k in np.asarray(pairs if pairs is not None else np.zeros((0, 2)), dtype=int):
        ax.add_patch(plt.Rectangle((k - 0.5, r - 0.5), 1, 1, fill=False, lw=3, ec="#ff00ff"))
    ax.set_xticks(np.arange(n_gt))
    ax.set_yticks(np.arange(n_pred))
    ax.set_xlabel("ground-truth person")
    ax.set_ylabel("prediction")
    note = f"grey: above the {gate:g} m gate, cannot match" if gate is not None else ""
    ax.set_title("framed: the pairs matched" + (f"; {note}" if note else ""), fontsize=10)
    cb = ax.figure.colorbar(im, ax=ax, fraction=0.05, pad=0.03, extend="max")
    cb.set_label("mean joint distance (m)")
    return ax
