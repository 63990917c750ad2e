"""The figures of notebook 06 (interactive 3D inspection), built with the library as the
notebook builds them, and the properties its views rely on: trace names, sizes, framing,
the worst-case and side-by-side browsers, the offline HTML export.

The frames are the notebook's (the tiny test sets); the predictions are ground truth plus
noise with one person missed, so the tests need no pipeline and run in seconds.
"""

from __future__ import annotations

import numpy as np
import pytest

from rposelib import viz
from rposelib.frames import Frame
from rposelib.skeleton import JOINT_NAMES
from rposelib.viz.browse import pick_comparison_case
from rposelib.viz.export import use_notebook_renderer

N_FRAMES = 3
MAX_POINTS = 2000
VOXEL_SIZE = 0.03
ERROR_CMAX_CM = 20.0
A, B = "R-Pose", "C-Reg"


def names(fig) -> list[str]:
    return [t.name for t in fig.data]


def drawn(trace) -> bool:
    """A trace with at least one finite point shows something."""
    return bool(np.isfinite(np.asarray(trace.x, dtype=float)).any())


@pytest.fixture(scope="module")
def data() -> dict[str, list[Frame]]:
    return {p: viz.load_test_frames(p, N_FRAMES, seed=0)[0] for p in ("itop", "panoptic")}


@pytest.fixture(scope="module")
def variants(data) -> dict[str, list[np.ndarray]]:
    """Two variants on the Panoptic-like frames; variant A misses the last person of frame 1."""
    frames = data["panoptic"]
    a = viz.fake_predictions(frames, 4.0, seed=0)
    b = viz.fake_predictions(frames, 10.0, seed=1)
    a[1][-1] = np.nan
    return {A: a, B: b}


@pytest.fixture(scope="module")
def fig_frame(data, variants):
    use_notebook_renderer()
    frame = data["panoptic"][0]
    false_dets = frame.joints3d()[:1] + np.array([1.0, 0.0, 0.0], np.float32)
    fig = viz.frame_figure(
        frame,
        variants[A][0],
        pred_label=A,
        max_points=MAX_POINTS,
        voxel_size=VOXEL_SIZE,
        error_cmax_cm=ERROR_CMAX_CM,
        false_detections=false_dets,
    )
    return fig, frame, variants[A][0], false_dets


def test_the_frames_hold_one_and_several_people(data):
    assert all(f.num_people == 1 for f in data["itop"])
    assert max(f.num_people for f in data["panoptic"]) > 1


def test_one_frame_view_draws_cloud_frustum_people_and_false_detections(fig_frame):
    fig, frame, pred, false_dets = fig_frame
    n_people = frame.num_people
    n_found = int(np.isfinite(pred).any(axis=(1, 2)).sum())
    assert names(fig)[:2] == ["point cloud", "frustum"]
    assert len(fig.data) == 2 + 2 * n_people + 2 * n_found + 2 * len(false_dets)
    assert len(fig.data[0].x) <= MAX_POINTS
    pred_joints = [t for t in fig.data if t.name.startswith(f"{A} joints")]
    assert len(pred_joints) == n_found and all(drawn(t) for t in pred_joints)
    hover = pred_joints[0].text
    assert len(hover) == len(JOINT_NAMES) and "Head" in hover[0] and " cm" in "".join(hover)
    assert "false det joints q0" in names(fig)
    assert "text/html" in fig._repr_mimebundle_()  # kept in a static HTML copy


def test_figure_size_grows_with_the_point_cap_and_stays_small(fig_frame):
    fig, frame, pred, _ = fig_frame
    sizes = {}
    for cap in (1000, 3000):
        f = viz.frame_figure(frame, pred, max_points=cap, voxel_size=VOXEL_SIZE, crop_margin=None)
        assert len(f.data[0].x) <= cap
        sizes[cap] = viz.figure_nbytes(f)
    assert sizes[1000] < sizes[3000]
    assert viz.figure_nbytes(fig) < 300_000


def test_error_colours_are_the_joint_errors(fig_frame):
    fig, frame, pred, _ = fig_frame
    trace = next(t for t in fig.data if t.name == f"{A} joints p0")
    err = np.linalg.norm(pred[0] - frame.joints3d()[0], axis=1) * 100
    np.testing.assert_allclose(np.asarray(trace.marker.color, float), err, rtol=1e-5)
    assert (trace.marker.cmin, trace.marker.cmax) == (0.0, ERROR_CMAX_CM)


def test_voxel_averaging_matches_a_numpy_mean_per_voxel(data):
    frame = data["panoptic"][0]
    p = frame.camera.depth_to_points(frame.depth)[0].astype(np.float64)
    origin = p.min(axis=0) - VOXEL_SIZE / 2
    cell = np.floor((p - origin) / VOXEL_SIZE).astype(np.int64)
    voxels, inv, counts = np.unique(cell, axis=0, return_inverse=True, return_counts=True)
    mean = np.zeros((len(voxels), 3))
    np.add.at(mean, inv.ravel(), p)
    mean /= counts[:, None]
    lib = viz.depth_point_cloud(frame.depth, frame.camera, voxel_size=VOXEL_SIZE, max_points=None)
    lib_cell = np.floor((lib - origin) / VOXEL_SIZE).astype(np.int64)
    order = np.lexsort(lib_cell.T[::-1])
    np.testing.assert_array_equal(lib_cell[order], voxels)
    np.testing.assert_allclose(lib[order], mean, atol=1e-5)


def test_one_person_view_is_framed_on_the_person(data):
    frame = data["itop"][0]
    pred = viz.fake_predictions([frame], 4.0, seed=0)[0]
    fig = viz.frame_figure(frame, pred[0], person=0, pred_label=A, max_points=MAX_POINTS)
    gt0 = frame.joints3d()[0]
    assert "frustum" not in names(fig)
    ranges = np.array([fig.layout.scene[f"{a}axis"].range for a in "xyz"])
    assert np.all(ranges[:, 0] < gt0.min(0)) and np.all(gt0.max(0) < ranges[:, 1])
    cloud = np.stack([np.asarray(fig.data[0][a]) for a in "xyz"], axis=1)
    assert np.all(cloud >= gt0.min(0) - 0.5 - 1e-4) and np.all(cloud <= gt0.max(0) + 0.5 + 1e-4)


def test_worst_cases_rank_found_people_and_keep_the_missed_apart(data, variants):
    frames, preds = data["panoptic"], variants[A]
    errors = viz.person_errors(frames, preds)
    missed = [e for e in errors if not e.found]
    worst = viz.worst_cases(frames, preds, n=2)
    assert len(missed) == 1 and missed[0].frame == 1
    assert worst and all(e.found for e in worst)
    assert [e.mpjpe_cm for e in worst] == sorted((e.mpjpe_cm for e in worst), reverse=True)
    assert len(worst) == min(2, len(errors) - len(missed))
    assert all(np.isnan(preds[e.frame][e.person]).all() for e in missed)


def test_worst_case_browser_has_one_view_per_case_named_after_the_variant(data, variants):
    frames, preds = data["panoptic"], variants[A]
    worst = viz.worst_cases(frames, preds, n=2)
    fig = viz.browse_figure(
        frames, preds, items=[(e.frame, e.person) for e in worst], pred_label=A, max_points=500
    )
    assert len(fig.layout.sliders[0].steps) == len(worst)
    views = np.asarray(fig.layout.meta["trace_view"])
    for v, e in enumerate(worst):
        shown = [fig.data[i] for i in np.flatnonzero(views == v)]
        assert f"{A} joints p{e.person}" in [t.name for t in shown]
        assert all(drawn(t) for t in shown)
    itop = data["itop"]
    fig_all = viz.browse_figure(
        itop, viz.fake_predictions(itop, 4.0, seed=0), pred_label=A, max_points=300
    )
    assert len(fig_all.layout.sliders[0].steps) == len(itop)
    assert not any(t.name.startswith("pred ") for t in fig.data + fig_all.data)
    assert any(t.name.startswith(f"{A} joints") for t in fig_all.data)


def test_side_by_side_shows_the_person_the_rule_picks(data, variants):
    frames = data["panoptic"]
    case = pick_comparison_case(frames, variants, rule="median")
    both = [
        (a, b)
        for a, b in zip(
            viz.person_errors(frames, variants[A]),
            viz.person_errors(frames, variants[B]),
            strict=True,
        )
        if a.found and b.found
    ]
    assert case.n_candidates == len(both)
    ranked = sorted(a.mpjpe_cm for a, _ in both)
    assert case.mpjpe_cm[A] == ranked[(len(ranked) - 1) // 2]
    fi, pi = case.frame, case.person
    fig = viz.compare_variants(
        frames[fi], {k: v[fi] for k, v in variants.items()}, person=pi, max_points=500
    )
    assert "scene2" in fig.layout and {t.scene for t in fig.data} == {"scene", "scene2"}
    assert f"{A} joints p{pi}" in names(fig) and f"{B} joints p{pi}" in names(fig)


def test_exported_view_is_self_contained(fig_frame, tmp_path):
    fig = fig_frame[0]
    out = viz.export_html(fig, tmp_path / "06_view.html", title="frame 0")
    assert out.stat().st_size > 3_000_000
    assert "plotly.js v" in out.read_text()[:100_000]


def test_real_frame_views(data):
    """The real-frames section: a cloud with the label and the prediction; a 2D grid."""
    frame = data["itop"][0]
    pred = viz.fake_predictions([frame], 4.0, seed=0)[0]
    fig = viz.frame_figure(frame, pred, pred_label="R-Pose", max_points=MAX_POINTS)
    assert "point cloud" in names(fig)
    assert any(t.name.startswith("R-Pose joints") and drawn(t) for t in fig.data)
    own = [Frame(depth=f.depth, camera=f.camera, people=[]) for f in data["panoptic"][:2]]
    grid = viz.plot_frames_grid(own, [None, None], ["a", "b"], ncols=2)
    assert len([a for a in grid.axes if a.images]) == 2
