"""Browsing many frames: per-person errors, worst cases, sliders and side-by-side variants.

* :func:`person_errors` / :func:`worst_cases` rank (frame, person) pairs by MPJPE
  (people with no prediction at all are *missed*: ``PersonError.found`` is False,
  and ``worst_cases`` leaves them out unless asked).
* :func:`pick_comparison_case` picks the person to compare variants on by a
  stated rule (the median case, or where two variants differ most).
* :func:`browse_figure` puts several views in one plotly figure with a slider
  (or a dropdown) that switches between them; it needs no Python kernel, so
  it keeps working in exported HTML.
* :class:`FrameBrowser` is an ipywidgets panel (frame slider, person and
  variant dropdowns) that redraws a :func:`~rposelib.viz.viewer3d.frame_figure`.
* :func:`compare_variants` shows two or more predictions of the same person
  side by side, one 3D scene each, with the same viewpoint.
* :func:`align_predictions` (with :func:`match_to_gt` and :func:`take_matched`)
  turns a pose estimator's unordered people into arrays aligned with the
  ground-truth people (Hungarian matching).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import plotly.graph_objects as go
import plotly.io as pio
from plotly.subplots import make_subplots

from rposelib.errors import ShapeError, ValueRangeError
from rposelib.frames import Frame
from rposelib.metrics import match_people
from rposelib.skeleton import JOINT_NAMES, NUM_JOINTS
from rposelib.viz.traces import (
    as_poses,
    joints_box,
    people_poses,
    per_joint_errors_cm,
    scene_layout,
)
from rposelib.viz.viewer3d import frame_figure

__all__ = [
    "PersonError",
    "person_errors",
    "worst_cases",
    "ComparisonCase",
    "pick_comparison_case",
    "align_predictions",
    "match_to_gt",
    "take_matched",
    "unmatched_rows",
    "browse_figure",
    "compare_variants",
    "FrameBrowser",
]


@dataclass(frozen=True)
class PersonError:
    """Error summary of one ground-truth person.

    Attributes:
        frame: frame index.
        person: person index in ``frames[frame].people``.
        mpjpe_cm: mean per-joint error over predicted, labelled joints, cm
            (``inf`` when nothing was predicted for this person).
        max_cm: largest joint error, cm (``inf`` when nothing was predicted).
        worst_joint: name of the joint with the largest error ("" if none).
        n_missing: labelled joints without a prediction.
    """

    frame: int
    person: int
    mpjpe_cm: float
    max_cm: float
    worst_joint: str
    n_missing: int

    @property
    def found(self) -> bool:
        """True when at least one labelled joint of this person was predicted."""
        return bool(np.isfinite(self.mpjpe_cm))

    @property
    def label(self) -> str:
        """Short text, e.g. ``"f3 p1: 12.4 cm"`` (``"f3 p1: missed"`` when not found)."""
        err = f"{self.mpjpe_cm:.1f} cm" if self.found else "missed"
        return f"f{self.frame} p{self.person}: {err}"


def _check_preds(frames: Sequence[Frame], preds: Sequence[np.ndarray]) -> list[np.ndarray]:
    if len(preds) != len(frames):
        raise ShapeError(f"got {len(preds)} prediction arrays for {len(frames)} frames")
    out = []
    for i, (f, p) in enumerate(zip(frames, preds, strict=True)):
        arr = people_poses(p, f"preds[{i}]")
        if len(arr) != f.num_people:
            raise ShapeError(
                f"preds[{i}] has {len(arr)} people but frame {i} has {f.num_people}; expected "
                "predictions aligned with frame.people (see align_predictions)"
            )
        out.append(arr)
    return out


def person_errors(frames: Sequence[Frame], preds: Sequence[np.ndarray]) -> list[PersonError]:
    """Per-person error summaries.

    Args:
        frames: F frames with ground truth.
        preds: F arrays (P_i, J, 3) metres aligned with ``frames[i].people``;
            NaN joints are missing predictions.

    Returns:
        One :class:`PersonError` per ground-truth person, in frame then person order.
    """
    preds = _check_preds(frames, preds)
    out: list[PersonError] = []
    for fi, (frame, pred) in enumerate(zip(frames, preds, strict=True)):
        if frame.num_people == 0:
            continue
        err = per_joint_errors_cm(pred, frame.joints3d())  # (P, J)
        err = np.where(frame.valid(), err, np.nan)
        for pi in range(len(err)):
            e = err[pi]
            n_missing = int(np.sum(frame.valid()[pi] & ~np.isfinite(e)))
            if np.any(np.isfinite(e)):
                j = int(np.nanargmax(e))
                out.append(
                    PersonError(
                        fi, pi, float(np.nanmean(e)), float(e[j]), JOINT_NAMES[j], n_missing
                    )
                )
            else:
                out.append(PersonError(fi, pi, float("inf"), float("inf"), "", n_missing))
    return out


def worst_cases(
    frames: Sequence[Frame],
    preds: Sequence[np.ndarray],
    n: int = 5,
    by: str = "mpjpe",
    include_missing: bool = False,
) -> list[PersonError]:
    """The ``n`` people with the largest error, worst first.

    Missed people (no predicted joint at all) have no error to rank; list them
    with ``[e for e in person_errors(frames, preds) if not e.found]``.

    Args:
        frames: F frames with ground truth.
        preds: F arrays (P_i, J, 3) aligned with the people (NaN: missing).
        n: how many.
        by: ``"mpjpe"`` (mean joint error) or ``"max"`` (largest joint error).
        include_missing: also rank missed people (their error is ``inf``, so
            they come first); by default they are left out.

    Returns:
        Up to ``n`` :class:`PersonError`, largest error first.
    """
    if n < 0:
        raise ValueRangeError(f"n must be >= 0, got {n}")
    if by not in ("mpjpe", "max"):
        raise ValueRangeError(f"by must be 'mpjpe' or 'max', got {by!r}")
    errs = person_errors(frames, preds)
    if not include_missing:
        errs = [e for e in errs if e.found]
    key = (lambda e: e.mpjpe_cm) if by == "mpjpe" else (lambda e: e.max_cm)
    return sorted(errs, key=key, reverse=True)[:n]


@dataclass(frozen=True)
class ComparisonCase:
    """The person :func:`pick_comparison_case` chose.

    Attributes:
        frame: frame index.
        person: person index in ``frames[frame].people``.
        mpjpe_cm: variant name -> that variant's MPJPE for this person, cm.
        rule: the rule that chose it.
        n_candidates: how many people every variant found (the pool it chose from).
    """

    frame: int
    person: int
    mpjpe_cm: dict[str, float]
    rule: str
    n_candidates: int


#: Rules of :func:`pick_comparison_case`.
COMPARISON_RULES: tuple[str, ...] = ("median", "largest_gap")


def pick_comparison_case(
    frames: Sequence[Frame],
    variants: Mapping[str, Sequence[np.ndarray]],
    rule: str = "median",
) -> ComparisonCase:
    """Choose the person to show variants side by side on, by a stated rule.

    Only people that every variant found (``PersonError.found``) are candidates.

    * ``"median"``: the candidate whose MPJPE under the *first* variant is the
      median of the candidates' (the lower middle one for an even count): a
      typical case, not a hand-picked one.
    * ``"largest_gap"``: the candidate where the first two variants' MPJPE
      differ most (either way round).

    Ties go to the earlier (frame, person).

    Args:
        frames: F frames with ground truth.
        variants: name -> F arrays (P_i, J, 3) metres aligned with the people.
        rule: one of :data:`COMPARISON_RULES`.

    Returns:
        A :class:`ComparisonCase`.

    Raises:
        ValueRangeError: for an unknown rule, too few variants, or when no
            person is found by every variant.
    """
    if rule not in COMPARISON_RULES:
        raise ValueRangeError(f"rule must be one of {COMPARISON_RULES}, got {rule!r}")
    names = list(variants)
    need = 2 if rule == "largest_gap" else 1
    if len(names) < need:
        raise ValueRangeError(f"rule {rule!r} needs at least {need} variant(s), got {names}")
    errs = {k: person_errors(frames, variants[k]) for k in names}
    first = errs[names[0]]
    cands = [i for i in range(len(first)) if all(errs[k][i].found for k in names)]
    if not cands:
        raise ValueRangeError(f"no person is found by every variant of {names}; nothing to compare")
    if rule == "median":
        ranked = sorted(cands, key=lambda i: (first[i].mpjpe_cm, i))
        pick = ranked[(len(ranked) - 1) // 2]
    else:
        second = errs[names[1]]
        pick = max(cands, key=lambda i: (abs(first[i].mpjpe_cm - second[i].mpjpe_cm), -i))
    return ComparisonCase(
        frame=first[pick].frame,
        person=first[pick].person,
        mpjpe_cm={k: errs[k][pick].mpjpe_cm for k in names},
        rule=rule,
        n_candidates=len(cands),
    )


def match_to_gt(
    frames: Sequence[Frame], people3d: Sequence[np.ndarray], gate: float = 0.5
) -> tuple[list[np.ndarray], list[int]]:
    """Which predicted person matches each ground-truth person, frame by frame.

    Uses :func:`rposelib.metrics.match_people` (Hungarian on mean joint distance).

    Args:
        frames: F frames with ground truth.
        people3d: F arrays (P_i, J, 3) metres in any order (a pose estimator's output).
        gate: largest mean joint distance of a match, metres.

    Returns:
        ``(index, n_unmatched)``: F int64 arrays (G_i,) with the prediction row
        matched to each ground-truth person (-1: nobody), and per frame the
        number of predictions matched to no one (false detections).
    """

    if len(people3d) != len(frames):
        raise ShapeError(f"got {len(people3d)} prediction arrays for {len(frames)} frames")
    index, unmatched = [], []
    for i, (frame, p) in enumerate(zip(frames, people3d, strict=True)):
        p = people_poses(p, f"people3d[{i}]")
        idx = np.full(frame.num_people, -1, dtype=np.int64)
        m = match_people(p, frame.joints3d(), gt_valid=frame.valid(), gate=gate)
        if len(m.pairs):
            idx[m.pairs[:, 1]] = m.pairs[:, 0]
        index.append(idx)
        unmatched.append(len(m.unmatched_pred))
    return index, unmatched


def take_matched(arrays: Sequence[np.ndarray], index: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Reorder per-frame (P_i, J, C) arrays by :func:`match_to_gt` indices (NaN rows for -1).

    Returns:
        F float32 arrays (G_i, J, C).
    """
    out = []
    for a, idx in zip(arrays, index, strict=True):
        a = np.asarray(a, dtype=np.float32)
        if a.ndim != 3:  # an empty output, e.g. shape (0,)
            a = a.reshape(-1, NUM_JOINTS, 3)
        r = np.full((len(idx), *a.shape[1:]), np.nan, dtype=np.float32)
        ok = idx >= 0
        r[ok] = a[idx[ok]]
        out.append(r)
    return out


def unmatched_rows(arrays: Sequence[np.ndarray], index: Sequence[np.ndarray]) -> list[np.ndarray]:
    """The rows of per-frame (P_i, J, 3) arrays that :func:`match_to_gt` matched to no one.

    Returns:
        F float32 arrays (Q_i, J, 3): the false detections of each frame.
    """
    out = []
    for a, idx in zip(arrays, index, strict=True):
        a = np.asarray(a, dtype=np.float32)
        if a.ndim != 3:
            a = a.reshape(-1, NUM_JOINTS, 3)
        keep = np.ones(len(a), bool)
        keep[idx[idx >= 0]] = False
        out.append(a[keep])
    return out


def align_predictions(
    frames: Sequence[Frame], people3d: Sequence[np.ndarray], gate: float = 0.5
) -> tuple[list[np.ndarray], list[int]]:
    """Align unordered predicted people with the ground-truth people of each frame.

    Args:
        frames: F frames with ground truth.
        people3d: F arrays (P_i, J, 3) metres in any order (a pose estimator's output).
        gate: largest mean joint distance of a match, metres.

    Returns:
        ``(aligned, n_unmatched)``: F arrays (G_i, J, 3) float32 metres, row ``g``
        the prediction matched to person ``g`` (NaN where nobody matched), and
        per frame the number of predictions matched to no one (false detections).
    """
    index, unmatched = match_to_gt(frames, people3d, gate)
    return take_matched(people3d, index), unmatched


def browse_figure(
    frames: Sequence[Frame],
    preds: Sequence[np.ndarray] | None = None,
    items: Sequence[tuple[int, int | None]] | None = None,
    control: str = "slider",
    pred_label: str = "pred",
    max_points: int = 2500,
    voxel_size: float = 0.04,
    **view_kwargs,
) -> go.Figure:
    """Several views in one figure, switched by a slider or a dropdown.

    Every view is a :func:`~rposelib.viz.viewer3d.frame_figure`; all their
    traces are stacked in one figure and the control toggles which are visible
    (so the figure works without a kernel, e.g. in exported HTML). Keep the
    number of views and ``max_points`` modest: the JSON grows linearly.

    Args:
        frames: the frames.
        preds: F arrays (P_i, J, 3) aligned with the people, or None (GT only).
        items: views as ``(frame index, person index or None for all)``; default
            one view per frame with all its people. Pass
            ``[(e.frame, e.person) for e in worst_cases(...)]`` for the worst N.
        control: ``"slider"`` or ``"dropdown"``.
        pred_label: legend label of the predictions: the variant's name (e.g.
            ``"R-Pose"``), which the legend and hover texts show.
        max_points, voxel_size: point cloud downsampling per view.
        **view_kwargs: passed on to ``frame_figure``.

    Returns:
        A ``go.Figure`` with ``layout.sliders`` (or ``layout.updatemenus``) of
        ``len(items)`` steps; ``layout.meta["views"]`` holds the step labels and
        ``layout.meta["trace_view"]`` the view index of every trace. Each step
        also sets the scene's axis ranges to its view's (a one-person view is
        framed on that person, see ``frame_figure``).
    """
    if control not in ("slider", "dropdown"):
        raise ValueRangeError(f"control must be 'slider' or 'dropdown', got {control!r}")
    if preds is not None:
        preds = _check_preds(frames, preds)
    if items is None:
        items = [(i, None) for i in range(len(frames))]
    items = list(items)
    if not items:
        raise ValueRangeError("browse_figure needs at least one view (items is empty)")
    for fi, _ in items:
        if not 0 <= fi < len(frames):
            raise ValueRangeError(f"frame index {fi} out of range; there are {len(frames)} frames")

    traces: list = []
    owner: list[int] = []
    titles: list[str] = []
    labels: list[str] = []
    scenes: list[dict] = []
    for v, (fi, pi) in enumerate(items):
        f = frame_figure(
            frames[fi],
            None if preds is None else preds[fi],
            person=pi,
            pred_label=pred_label,
            max_points=max_points,
            voxel_size=voxel_size,
            **view_kwargs,
        )
        traces += list(f.data)
        owner += [v] * len(f.data)
        titles.append(f"view {v + 1}/{len(items)}: {f.layout.title.text}")
        labels.append(f"f{fi}" + ("" if pi is None else f" p{pi}"))
        scenes.append(scene_layout(_view_box(f)))
    owner_arr = np.asarray(owner)
    for t, o in zip(traces, owner, strict=True):
        t.visible = bool(o == 0)
    fig = go.Figure(traces)
    steps = [
        dict(
            label=labels[v],
            method="update",
            args=[
                {"visible": (owner_arr == v).tolist()},
                {"title.text": titles[v], **_scene_relayout(scenes[v])},
            ],
        )
        for v in range(len(items))
    ]
    fig.update_layout(
        title=dict(text=titles[0], font=dict(size=14)),
        scene=scenes[0],
        height=view_kwargs.get("height", 560),
        margin=dict(l=0, r=0, t=40, b=0),
        template="plotly_white",
        legend=dict(
            x=0.0,
            y=0.98,
            xanchor="left",
            yanchor="top",
            bgcolor="rgba(255,255,255,0.6)",
            itemsizing="constant",
        ),
        meta=dict(views=labels, trace_view=owner),
    )
    if control == "slider":
        fig.update_layout(
            sliders=[
                dict(active=0, steps=steps, currentvalue=dict(prefix="view: "), pad=dict(t=10))
            ]
        )
    else:
        fig.update_layout(
            updatemenus=[dict(buttons=steps, active=0, direction="down", x=0.0, y=1.0)]
        )
    return fig


def _view_box(fig: go.Figure) -> tuple[np.ndarray, np.ndarray] | None:
    """The scene box of a ``frame_figure``: its fixed ranges, else its data's extent."""
    sc = fig.layout.scene
    axes = (sc.xaxis.range, sc.yaxis.range, sc.zaxis.range)
    if all(r is not None for r in axes):
        return np.array([r[0] for r in axes]), np.array([r[1] for r in axes])
    xyz = [
        np.stack([np.asarray(t[a], dtype=np.float64) for a in "xyz"], axis=1)
        for t in fig.data
        if t.x is not None and len(t.x)
    ]
    try:
        lo, hi = joints_box(*xyz, margin=0.05)
    except ValueRangeError:  # nothing drawn: let plotly choose
        return None
    return lo, hi


def _scene_relayout(scene: dict) -> dict[str, Any]:
    """``Plotly.relayout`` keys that give the scene the ranges of ``scene`` (or autorange)."""
    if "range" not in scene["xaxis"]:
        out: dict[str, Any] = {f"scene.{a}axis.autorange": True for a in "xyz"}
        return out | {"scene.aspectmode": "data"}
    out = {f"scene.{a}axis.range": scene[f"{a}axis"]["range"] for a in "xyz"}
    return out | {"scene.aspectmode": "manual", "scene.aspectratio": scene["aspectratio"]}


def compare_variants(
    frame: Frame,
    variants: Mapping[str, np.ndarray],
    person: int = 0,
    lifted: np.ndarray | None = None,
    max_points: int = 3000,
    voxel_size: float = 0.02,
    error_cmax_cm: float = 20.0,
    height: int = 480,
) -> go.Figure:
    """The same person under several predictions, one 3D scene per variant.

    Args:
        frame: the frame.
        variants: name -> (P, J, 3) metres predictions aligned with ``frame.people``.
        person: which person to show.
        lifted: (P, J, 3) metres, the lifted 2D detections aligned with
            ``frame.people`` (the regressors' common input), drawn in every
            scene as ``"lifted p<person>"``; or None.
        max_points, voxel_size: point cloud downsampling (cropped around the person).
        error_cmax_cm: error at the red end of the shared colour scale, cm.
        height: figure height, px.

    Returns:
        A ``go.Figure`` with one scene per variant (``scene``, ``scene2``, ...),
        all with the same viewpoint and the same axis ranges (framed on the
        person's ground truth and every variant's prediction); subplot titles
        give each variant's MPJPE.
    """
    if not variants:
        raise ValueRangeError("compare_variants needs at least one variant")
    names = list(variants)
    n = len(names)
    errs = {}
    for name in names:
        p = as_poses(variants[name], f"variants[{name!r}]")
        if len(p) != frame.num_people:
            raise ShapeError(
                f"variant {name!r} has {len(p)} people but the frame has {frame.num_people}"
            )
        e = per_joint_errors_cm(p[person], frame.joints3d()[person])
        errs[name] = float(np.nanmean(e)) if np.isfinite(e).any() else float("nan")
    fig = make_subplots(
        rows=1,
        cols=n,
        specs=[[{"type": "scene"}] * n],
        subplot_titles=[
            f"{k}: MPJPE {errs[k]:.1f} cm" if np.isfinite(errs[k]) else f"{k}: not found"
            for k in names
        ],
        horizontal_spacing=0.02,
    )
    views = [
        frame_figure(
            frame,
            variants[name],
            person=person,
            lifted=lifted,
            pred_label=name,
            max_points=max_points,
            voxel_size=voxel_size,
            error_cmax_cm=error_cmax_cm,
            show_frustum=False,
        )
        for name in names
    ]
    boxes = [b for b in (_view_box(v) for v in views) if b is not None]
    box = (
        (np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0))
        if boxes
        else None
    )
    for c, (name, view) in enumerate(zip(names, views, strict=True), start=1):
        for t in view.data:
            if c > 1 and getattr(t.marker, "showscale", None):
                t.marker.showscale = False
            if not t.name.startswith(name):
                t.legendgroup = t.legendgroup or t.name  # one legend entry hides it everywhere
                if c > 1:
                    t.showlegend = False  # the cloud and GT are in the first scene's legend
            fig.add_trace(t, row=1, col=c)
    scene = scene_layout(box)
    fig.update_layout(
        {("scene" if c == 1 else f"scene{c}"): scene for c in range(1, n + 1)},
        height=height,
        margin=dict(l=0, r=0, t=75, b=0),  # room for the title above the subplot titles
        template="plotly_white",
        legend=dict(orientation="h", y=0.0, x=0.0, yanchor="top"),
        title=dict(
            text=f"person {person}: " + " vs ".join(names),
            font=dict(size=14),
            y=0.98,
            yanchor="top",
        ),
    )
    return fig


def _display_output(fig: go.Figure) -> dict[str, Any]:
    """``fig`` as one ``display_data`` entry of an ipywidgets ``Output.outputs`` tuple.

    The MIME bundle of plotly's default renderer (in the notebooks the one
    :func:`rposelib.viz.export.use_notebook_renderer` sets: plotly's JSON MIME
    type plus offline HTML); plotly's own JSON MIME type where that renderer has
    none (e.g. ``"browser"``), so the panel never ends up empty.
    """

    data = fig._repr_mimebundle_()
    if not data:
        data = pio.renderers["plotly_mimetype"].to_mimebundle(fig.to_dict())
    return {"output_type": "display_data", "data": data, "metadata": {}}


class FrameBrowser:
    """An ipywidgets panel: frame slider, person and variant dropdowns, a 3D view.

    Needs a running kernel (Jupyter); for a kernel-free browser use
    :func:`browse_figure`. ``browser.widget`` is the panel to display;
    ``browser.figure`` is the figure shown last.

    The figure goes into the panel's ``Output`` widget by setting the widget's
    ``outputs`` state, not by ``with output: display(...)``. The context-manager
    form makes a headless client (nbclient, which executes the notebooks in
    ``rpose reproduce`` and nbval) answer each captured display with a
    ``comm_msg`` on the shell channel while the cell is still running; with
    ipykernel 7 that intermittently left the client waiting for an
    ``execute_reply`` that never came (notebook 06 stalled for minutes).

    Args:
        frames: the frames.
        variants: name -> F prediction arrays aligned with the people (may be empty).
        **view_kwargs: passed on to ``frame_figure``.
    """

    def __init__(
        self,
        frames: Sequence[Frame],
        variants: Mapping[str, Sequence[np.ndarray]] | None = None,
        **view_kwargs,
    ) -> None:
        import ipywidgets as w  # on use: it loads the Jupyter widget machinery

        if not frames:
            raise ValueRangeError("FrameBrowser needs at least one frame")
        self.frames = list(frames)
        self.variants = {k: _check_preds(self.frames, v) for k, v in (variants or {}).items()}
        self.view_kwargs = view_kwargs
        self.frame_slider = w.IntSlider(0, 0, len(self.frames) - 1, description="frame")
        self.person_dd = w.Dropdown(description="person")
        self.variant_dd = w.Dropdown(options=["(GT only)", *self.variants], description="variant")
        if self.variants:
            self.variant_dd.value = next(iter(self.variants))
        self.out = w.Output()
        self.figure: go.Figure | None = None
        self._set_people()
        self.frame_slider.observe(self._on_frame, names="value")
        self.person_dd.observe(lambda _: self.redraw(), names="value")
        self.variant_dd.observe(lambda _: self.redraw(), names="value")
        self.widget = w.VBox(
            [w.HBox([self.frame_slider, self.person_dd, self.variant_dd]), self.out]
        )
        self.redraw()

    def _set_people(self) -> None:
        n = self.frames[self.frame_slider.value].num_people
        self.person_dd.options = [("all", -1)] + [(f"person {i}", i) for i in range(n)]
        self.person_dd.value = -1

    def _on_frame(self, _change) -> None:
        self._set_people()
        self.redraw()

    def redraw(self) -> go.Figure:
        """Rebuild the figure for the current selection and show it in the panel."""
        fi = self.frame_slider.value
        pi = self.person_dd.value
        name = self.variant_dd.value
        pred = self.variants[name][fi] if name in self.variants else None
        self.figure = frame_figure(
            self.frames[fi],
            pred,
            person=None if pi in (-1, None) else pi,
            pred_label=name if pred is not None else "pred",
            **self.view_kwargs,
        )
        self.out.outputs = (_display_output(self.figure),)
        return self.figure
