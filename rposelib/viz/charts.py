"""Charts of results: precision/recall curves, per-part bars, the pipeline's cost per stage."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from rposelib.metrics.pose2d import Pose2DReport
from rposelib.pipeline import STAGES
from rposelib.skeleton import BODY_PART_NAMES

__all__ = ["plot_precision_recall", "plot_parts", "plot_cost"]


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
    for i, (name, t) in enumerate(tables.items()):
        parts = t.ap_parts() if metric == "ap" else t.mpjpe_parts()
        ax.bar(x + (i - (n - 1) / 2) * w, [parts[p] for p in BODY_PART_NAMES], w, label=name)
    ax.set_xticks(x, BODY_PART_NAMES)
    if metric == "ap":
        ax.set_ylabel("AP@10cm (%)")
        ax.set_ylim(0, 100)
    else:
        ax.set_ylabel("MPJPE (cm)")
    ax.set_title(title)
    ax.legend(fontsize=8, ncol=n)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def plot_cost(rows: list[dict], path: str | None = None) -> plt.Figure:
    """Stacked bars of the per-stage time against the number of people."""

    fig, ax = plt.subplots(figsize=(7, 3.6))
    x = np.array([r["people"] for r in rows])
    bottom = np.zeros(len(rows))
    for stage, colour in zip(STAGES, ("#4c72b0", "#55a868", "#c44e52", "#8172b2"), strict=True):
        h = np.array([r[stage] for r in rows])
        ax.bar(x, h, bottom=bottom, color=colour, label=stage)
        bottom += h
    ax.set_xlabel("people in the frame")
    ax.set_ylabel("ms per frame (CPU, batch 1)")
    ax.set_title("Pipeline cost per stage against the number of people")
    ax.legend()
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
