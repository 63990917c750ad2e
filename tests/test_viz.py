"""Tests of the 3D viewer, browsing helpers, fake predictions and HTML export."""

from __future__ import annotations

import json
import re

import numpy as np
import plotly.graph_objects as go
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from support.frames import stick_frame as demo_frame

from rposelib.config import REPO_ROOT
from rposelib.errors import ShapeError, ValueRangeError
from rposelib.skeleton import JOINT_NAMES, NUM_JOINTS, NUM_LIMBS
from rposelib.viz import (
    FrameBrowser,
    align_predictions,
    browse_figure,
    compare_variants,
    depth_point_cloud,
    export_html,
    fake_predictions,
    figure_nbytes,
    frame_figure,
    frustum_trace,
    load_test_frames,
    match_to_gt,
    per_joint_errors_cm,
    person_errors,
    pipeline_predictions,
    skeleton_traces,
    take_matched,
    worst_cases,
)
from rposelib.viz.browse import pick_comparison_case
from rposelib.viz.export import (
    NOJS_NOTE_CLASS,
    NOTEBOOK_RENDERERS,
    STATUS_ELEMENT_ID,
    inject_status_script,
    plotlyjs_bundle,
    use_notebook_renderer,
)

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def frame():
    return demo_frame("itop", n_people=2, seed=1)


@pytest.fixture(scope="module")
def frames():
    return [demo_frame("itop", 2, 1), demo_frame("panoptic", 3, 2), demo_frame("itop", 1, 3)]


def names(fig: go.Figure) -> list[str]:
    return [t.name for t in fig.data]


# -- point cloud -------------------------------------------------------------------


def test_point_cloud_is_float32_capped_and_on_the_depth(frame):
    full = depth_point_cloud(frame.depth, frame.camera, voxel_size=0, max_points=None)
    assert full.dtype == np.float32
    assert len(full) == int(np.sum(frame.depth > 0))
    vox = depth_point_cloud(frame.depth, frame.camera, voxel_size=0.05, max_points=None)
    assert 0 < len(vox) < len(full) / 4
    capped = depth_point_cloud(frame.depth, frame.camera, voxel_size=0.05, max_points=500)
    assert capped.shape == (500, 3) and capped.dtype == np.float32
    zs = frame.depth[frame.depth > 0]
    assert zs.min() - 0.05 <= capped[:, 2].min() and capped[:, 2].max() <= zs.max() + 0.05
    again = depth_point_cloud(frame.depth, frame.camera, voxel_size=0.05, max_points=500)
    np.testing.assert_array_equal(capped, again)  # seeded subset


def test_point_cloud_max_depth_and_empty(frame):
    near = depth_point_cloud(frame.depth, frame.camera, voxel_size=0, max_points=None, max_depth=4)
    assert near[:, 2].max() <= 4.0
    empty = depth_point_cloud(np.zeros_like(frame.depth), frame.camera)
    assert empty.shape == (0, 3)
    with pytest.raises(ShapeError, match="expected"):
        depth_point_cloud(frame.depth[:10], frame.camera)


# -- errors and skeleton traces -------------------------------------------------------


def test_per_joint_errors_cm():
    gt = np.zeros((2, NUM_JOINTS, 3), np.float32) + [0, 0, 2]
    pred = gt.copy()
    pred[0, :, 0] += 0.03
    pred[1, 4] = np.nan
    err = per_joint_errors_cm(pred, gt)
    assert err.shape == (2, NUM_JOINTS) and err.dtype == np.float32
    np.testing.assert_allclose(err[0], 3.0, atol=1e-4)
    assert np.isnan(err[1, 4]) and np.all(err[1, :4] == 0)
    with pytest.raises(ShapeError, match="expected equal shapes"):
        per_joint_errors_cm(pred[:1], gt)
    with pytest.raises(ShapeError, match=r"\(P, 15, 3\)"):
        per_joint_errors_cm(np.zeros((2, 14, 3)), np.zeros((2, 14, 3)))


def test_skeleton_traces_bones_joints_and_hover(frame):
    gt = frame.people[0].joints3d
    err = np.arange(NUM_JOINTS, dtype=np.float32)
    err[3] = np.nan
    bones, joints = skeleton_traces(gt + 0.01, "R-Pose", 0, errors_cm=err, show_colorbar=True)
    assert bones.name == "R-Pose bones p0" and joints.name == "R-Pose joints p0"
    assert bones.mode == "lines" and joints.mode == "markers"
    # one polyline: parent, child, NaN gap for each of the 14 limbs
    x = np.asarray(bones.x)
    assert len(x) == 3 * NUM_LIMBS and np.isnan(x[2::3]).all() and np.isfinite(x[0::3]).all()
    assert np.asarray(joints.x).dtype == np.float32 and len(joints.x) == NUM_JOINTS
    assert len(joints.text) == NUM_JOINTS
    for j, text in enumerate(joints.text):
        assert JOINT_NAMES[j] in text
    assert "error 2.0 cm" in joints.text[2]
    assert "error: missing" in joints.text[3]
    assert joints.marker.cmin == 0 and joints.marker.showscale
    gt_bones, gt_joints = skeleton_traces(gt, "GT", 1)
    assert gt_bones.name == "GT bones p1" and "error" not in gt_joints.text[0]
    with pytest.raises(ShapeError):
        skeleton_traces(gt, errors_cm=np.zeros(3))


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(0, 500, allow_nan=False), min_size=NUM_JOINTS, max_size=NUM_JOINTS))
def test_hover_text_shows_each_error_rounded(errors):
    gt = np.zeros((NUM_JOINTS, 3), np.float32) + [0, 0, 2]
    _, joints = skeleton_traces(gt, "pred", 0, errors_cm=np.asarray(errors))
    for j, e in enumerate(errors):
        assert f"{JOINT_NAMES[j]}<br>error {np.float32(e):.1f} cm" in joints.text[j]


def test_frustum_corners_lie_on_the_image_corners(frame):
    t = frustum_trace(frame.camera, depth=2.0)
    pts = np.stack([t.x, t.y, t.z], axis=1).astype(np.float64)
    far = pts[np.isfinite(pts).all(1) & (pts[:, 2] > 0)]
    np.testing.assert_allclose(far[:, 2], 2.0)
    uv, _ = frame.camera.project(far)
    assert np.allclose(np.abs(uv[:, 0] - (frame.camera.width - 1) / 2), frame.camera.width / 2)
    with pytest.raises(ValueRangeError):
        frustum_trace(frame.camera, depth=0)


# -- frame figures --------------------------------------------------------------------


def test_frame_figure_traces_all_people(frame):
    pred = fake_predictions([frame], noise_cm=5, seed=0)[0]
    fig = frame_figure(frame, pred)
    expected = ["point cloud", "frustum"]
    for i in range(2):
        expected += [f"GT bones p{i}", f"GT joints p{i}", f"pred bones p{i}", f"pred joints p{i}"]
    assert names(fig) == expected
    err = per_joint_errors_cm(pred, frame.joints3d())
    hover = fig.data[names(fig).index("pred joints p1")].text
    assert f"Head<br>error {err[1, 0]:.1f} cm" in hover[0]
    scales = [t.marker.showscale for t in fig.data if t.name.startswith("pred joints")]
    assert scales == [True, False]  # one colour bar
    assert "MPJPE" in fig.layout.title.text
    assert fig.layout.scene.camera.up.y == -1  # camera frame: y down


def test_frame_figure_one_person_and_layers(frame):
    pred = fake_predictions([frame], noise_cm=5, seed=0)[0]
    lifted = frame.joints3d() + 0.02
    fig = frame_figure(frame, pred, person=1, lifted=lifted, show_frustum=False)
    assert names(fig) == ["point cloud", "GT bones p1", "GT joints p1", "pred bones p1"] + [
        "pred joints p1",
        "lifted p1",
    ]
    # the cloud is cropped around person 1
    cloud = fig.data[0]
    x = np.asarray(cloud.x)
    gx = frame.people[1].joints3d[:, 0]
    assert x.min() >= gx.min() - 0.51 and x.max() <= gx.max() + 0.51
    gt_only = frame_figure(frame, show_points=False, show_frustum=False)
    assert names(gt_only) == ["GT bones p0", "GT joints p0", "GT bones p1", "GT joints p1"]


def _ranges(scene) -> np.ndarray:
    return np.array([scene.xaxis.range, scene.yaxis.range, scene.zaxis.range], dtype=float)


def test_one_person_view_is_framed_on_the_person(frame):
    pred = fake_predictions([frame], noise_cm=5, seed=0)[0]
    lifted = frame.joints3d() + [0, 0, -0.4]  # in front of the body
    view = frame_figure(frame, pred, person=1, lifted=lifted, max_points=500)
    assert "frustum" not in names(view)  # the frustum is opt-in in a one-person view
    r = _ranges(view.layout.scene)  # (3, 2): lo, hi per axis
    pts = np.concatenate([frame.joints3d()[1], pred[1], lifted[1]])
    np.testing.assert_allclose(r[:, 0], pts.min(0) - 0.3, atol=1e-3)
    np.testing.assert_allclose(r[:, 1], pts.max(0) + 0.3, atol=1e-3)
    assert view.layout.scene.aspectmode == "manual"
    ratio = view.layout.scene.aspectratio
    ext = r[:, 1] - r[:, 0]
    np.testing.assert_allclose([ratio.x, ratio.y, ratio.z], ext / ext.max(), atol=1e-3)
    assert view.layout.scene.camera.up.y == -1
    with_frustum = frame_figure(frame, pred, person=1, show_frustum=True, max_points=100)
    assert "frustum" in names(with_frustum)
    loose = frame_figure(frame, pred, person=1, fit_margin=None, max_points=100)
    assert loose.layout.scene.xaxis.range is None and loose.layout.scene.aspectmode == "data"
    everyone = frame_figure(frame, pred, max_points=100)
    assert "frustum" in names(everyone) and everyone.layout.scene.xaxis.range is None
    # a frame that holds one person is a one-person view too
    alone = demo_frame("itop", 1, seed=3)
    solo = frame_figure(alone, max_points=100)
    assert "frustum" not in names(solo) and solo.layout.scene.xaxis.range is not None
    assert "all people" in solo.layout.title.text
    solo_cam = frame_figure(alone, max_points=100, show_frustum=True, fit_margin=None)
    assert "frustum" in names(solo_cam) and solo_cam.layout.scene.xaxis.range is None


def test_frame_figure_bad_input(frame):
    with pytest.raises(ShapeError, match="aligned with frame.people"):
        frame_figure(frame, np.zeros((3, NUM_JOINTS, 3)))
    with pytest.raises(ValueRangeError, match="out of range"):
        frame_figure(frame, person=5)
    with pytest.raises(ShapeError):
        frame_figure(frame, lifted=np.zeros((1, NUM_JOINTS, 3)))


def test_figure_json_is_small_and_uses_float32_typed_arrays(frame):
    pred = fake_predictions([frame], noise_cm=5, seed=0)[0]
    fig = frame_figure(frame, pred, max_points=3000, crop_margin=None)
    data = json.loads(fig.to_json())["data"]
    cloud = data[0]
    assert cloud["x"]["dtype"] == "f4" and "bdata" in cloud["x"]  # base64 float32, not text
    assert len(fig.data[0].x) == 3000
    size = figure_nbytes(fig)
    # 3000 points x 4 arrays x 4 bytes x 4/3 (base64) = 64 kB, plus skeletons and layout
    assert 60_000 < size < 120_000, size
    bigger = figure_nbytes(frame_figure(frame, pred, max_points=6000, crop_margin=None))
    assert bigger > size + 50_000


# -- fake predictions --------------------------------------------------------------------


def test_fake_predictions_contract(frames):
    a = fake_predictions(frames, noise_cm=4, seed=3)
    b = fake_predictions(frames, noise_cm=4, seed=3)
    c = fake_predictions(frames, noise_cm=4, seed=4)
    assert [p.shape for p in a] == [(f.num_people, NUM_JOINTS, 3) for f in frames]
    assert all(p.dtype == np.float32 for p in a)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], c[0])
    zero = fake_predictions(frames, noise_cm=0, seed=0)
    np.testing.assert_allclose(zero[1], frames[1].joints3d())
    with pytest.raises(ValueRangeError):
        fake_predictions(frames, noise_cm=-1)
    with pytest.raises(ValueRangeError):
        fake_predictions(frames, miss_rate=1.0)


def test_fake_predictions_error_size_and_misses():
    many = [demo_frame("itop", 1, s) for s in range(3)] * 100
    pred = fake_predictions(many, noise_cm=5, seed=0, person_spread=0)
    gt = np.concatenate([f.joints3d() for f in many])
    err = per_joint_errors_cm(np.concatenate(pred), gt)
    # trunk joints (weight 1): RMS 3D error = noise_cm
    rms_torso = np.sqrt(np.mean(err[:, JOINT_NAMES.index("Torso")] ** 2))
    assert 4.5 < rms_torso < 5.5
    hands = np.sqrt(np.mean(err[:, JOINT_NAMES.index("R_Hand")] ** 2))
    assert 9 < hands < 11
    missed = fake_predictions(many, noise_cm=5, seed=0, miss_rate=0.2)
    frac = np.mean(np.isnan(np.concatenate(missed)[..., 0]))
    assert 0.17 < frac < 0.23


# -- errors, worst cases, alignment ------------------------------------------------------


def test_person_errors_and_worst_cases(frames):
    preds = [f.joints3d().copy() for f in frames]
    preds[0][1] += [0.10, 0, 0]  # 10 cm
    preds[1][2] += [0, 0.04, 0]  # 4 cm
    preds[1][0, 5] += [0, 0, 0.30]  # one joint off by 30 cm
    preds[2][0] = np.nan  # nothing predicted
    errs = person_errors(frames, preds)
    assert [(e.frame, e.person) for e in errs] == [(0, 0), (0, 1), (1, 0), (1, 1), (1, 2), (2, 0)]
    by = {(e.frame, e.person): e for e in errs}
    assert by[(0, 1)].mpjpe_cm == pytest.approx(10.0, abs=1e-3)
    assert by[(1, 0)].max_cm == pytest.approx(30.0, abs=1e-3)
    assert by[(1, 0)].worst_joint == JOINT_NAMES[5]
    assert by[(2, 0)].mpjpe_cm == float("inf") and by[(2, 0)].n_missing == NUM_JOINTS
    # found people ranked worst first; the missed one is listed apart
    worst = worst_cases(frames, preds, n=3)
    assert [(e.frame, e.person) for e in worst] == [(0, 1), (1, 2), (1, 0)]
    assert all(e.found for e in worst) and worst[0].label == "f0 p1: 10.0 cm"
    missed = [e for e in errs if not e.found]
    assert [(e.frame, e.person) for e in missed] == [(2, 0)] and missed[0].label == "f2 p0: missed"
    with_missing = worst_cases(frames, preds, n=3, include_missing=True)
    assert [(e.frame, e.person) for e in with_missing] == [(2, 0), (0, 1), (1, 2)]
    assert [(e.frame, e.person) for e in worst_cases(frames, preds, 2, by="max")] == [
        (1, 0),
        (0, 1),
    ]
    with pytest.raises(ShapeError, match="aligned"):
        person_errors(frames, [p[:1] for p in preds])
    with pytest.raises(ValueRangeError):
        worst_cases(frames, preds, by="median")


def test_align_predictions_reorders_and_counts_false_detections(frames):
    gt = frames[1].joints3d()
    far = gt[:1] + [5.0, 0, 0]  # nobody there: a false detection
    shuffled = np.concatenate([gt[[2, 0]] + 0.01, far])  # person 1 missed
    aligned, unmatched = align_predictions(frames[1:2], [shuffled])
    assert unmatched == [1]
    np.testing.assert_allclose(aligned[0][0], gt[0] + 0.01, atol=1e-6)
    np.testing.assert_allclose(aligned[0][2], gt[2] + 0.01, atol=1e-6)
    assert np.isnan(aligned[0][1]).all()
    empty, n = align_predictions(frames[:1], [np.zeros((0, NUM_JOINTS, 3))])
    assert n == [0] and empty[0].shape == (2, NUM_JOINTS, 3) and np.isnan(empty[0]).all()


# -- browsing --------------------------------------------------------------------------


def test_browse_figure_slider_switches_views(frames):
    preds = fake_predictions(frames, noise_cm=5, seed=0)
    items = [(0, None), (1, 2), (2, 0)]
    fig = browse_figure(frames, preds, items=items, max_points=500)
    steps = fig.layout.sliders[0].steps
    assert len(steps) == 3 and [s.label for s in steps] == ["f0", "f1 p2", "f2 p0"]
    owner = np.asarray(fig.layout.meta["trace_view"])
    assert len(owner) == len(fig.data)
    for v, step in enumerate(steps):
        vis = np.asarray(step.args[0]["visible"])
        assert np.array_equal(vis, owner == v)
        shown = [fig.data[i].name for i in np.flatnonzero(vis)]
        assert "point cloud" in shown
        if v == 1:
            assert "pred joints p2" in shown and "GT joints p0" not in shown
    assert [bool(t.visible) for t in fig.data] == list(owner == 0)
    dd = browse_figure(frames, None, control="dropdown", max_points=200)
    assert len(dd.layout.updatemenus[0].buttons) == len(frames) and not dd.layout.sliders
    with pytest.raises(ValueRangeError):
        browse_figure(frames, preds, items=[])
    with pytest.raises(ValueRangeError):
        browse_figure(frames, preds, items=[(7, None)])


def test_browse_worst_cases(frames):
    preds = fake_predictions(frames, noise_cm=5, seed=0)
    preds[1][0] = np.nan  # a missed person is not a worst case
    worst = worst_cases(frames, preds, n=2)
    assert all(e.found for e in worst) and (1, 0) not in [(e.frame, e.person) for e in worst]
    items = [(e.frame, e.person) for e in worst]
    fig = browse_figure(frames, preds, items=items, pred_label="R-Pose", max_points=300)
    assert fig.layout.meta["views"] == [f"f{e.frame} p{e.person}" for e in worst]
    assert f"MPJPE {worst[0].mpjpe_cm:.1f} cm" in fig.layout.title.text
    owner = np.asarray(fig.layout.meta["trace_view"])
    for v, (fi, pi) in enumerate(items):
        shown = [fig.data[i] for i in np.flatnonzero(owner == v)]
        # the legend is named after the variant, and every prediction it lists is drawn
        assert f"R-Pose joints p{pi}" in [t.name for t in shown]
        assert not any(t.name.startswith("pred") for t in shown)
        for t in shown:
            assert np.isfinite(np.asarray(t.x, dtype=float)).any(), t.name
        # each step frames its person: the scene ranges hold their GT and prediction
        layout = fig.layout.sliders[0].steps[v].args[1]
        box = np.array([layout[f"scene.{a}axis.range"] for a in "xyz"])
        pts = np.concatenate([frames[fi].joints3d()[pi], preds[fi][pi]])
        assert np.all(box[:, 0] < pts.min(0)) and np.all(pts.max(0) < box[:, 1])
        assert layout["scene.aspectmode"] == "manual"
    np.testing.assert_allclose(_ranges(fig.layout.scene), np.array(_step_box(fig, 0)))


def _step_box(fig: go.Figure, v: int) -> list[list[float]]:
    layout = fig.layout.sliders[0].steps[v].args[1]
    return [layout[f"scene.{a}axis.range"] for a in "xyz"]


def test_browse_figure_all_people_views_fit_their_data(frames):
    fig = browse_figure(frames, None, max_points=200)
    for v in range(len(frames)):
        box = np.array(_step_box(fig, v))
        xyz = [
            np.stack([np.asarray(t[a], dtype=float) for a in "xyz"], 1)
            for t, o in zip(fig.data, fig.layout.meta["trace_view"], strict=True)
            if o == v
        ]
        pts = np.concatenate(xyz)
        pts = pts[np.isfinite(pts).all(1)]
        assert np.all(box[:, 0] <= pts.min(0)) and np.all(pts.max(0) <= box[:, 1])


def test_compare_variants_side_by_side(frame):
    a = fake_predictions([frame], noise_cm=3, seed=0)[0]
    b = fake_predictions([frame], noise_cm=12, seed=1)[0]
    fig = compare_variants(frame, {"R-Pose": a, "C-Reg": b}, person=1, max_points=400)
    assert fig.layout.scene is not None and fig.layout.scene2 is not None
    assert "scene3" not in fig.layout.to_plotly_json()
    assert {t.scene for t in fig.data} == {"scene", "scene2"}
    n = names(fig)
    assert "R-Pose joints p1" in n and "C-Reg joints p1" in n and "GT joints p0" not in n
    lifted = frame.joints3d() + [0, 0, -0.05]
    with_lifted = compare_variants(frame, {"R-Pose": a, "C-Reg": b}, person=1, lifted=lifted)
    lifted_traces = [t for t in with_lifted.data if t.name == "lifted p1"]
    assert [t.scene for t in lifted_traces] == ["scene", "scene2"]
    assert [bool(t.showlegend is not False) for t in lifted_traces] == [True, False]
    titles = [a.text for a in fig.layout.annotations]
    ea = np.nanmean(per_joint_errors_cm(a[1], frame.joints3d()[1]))
    assert titles[0] == f"R-Pose: MPJPE {ea:.1f} cm" and titles[1].startswith("C-Reg: MPJPE")
    assert sum(bool(t.marker.showscale) for t in fig.data if t.mode == "markers") == 1
    assert fig.layout.scene.camera == fig.layout.scene2.camera
    # both scenes show the same box, framed on the person and both predictions
    np.testing.assert_allclose(_ranges(fig.layout.scene), _ranges(fig.layout.scene2))
    far = b.copy()
    far[1] += [0.8, 0, 0]  # a prediction on a neighbour's points
    wide = compare_variants(frame, {"R-Pose": a, "C-Reg": far}, person=1, max_points=100)
    assert _ranges(wide.layout.scene)[0, 1] >= far[1][:, 0].max()
    np.testing.assert_allclose(_ranges(wide.layout.scene), _ranges(wide.layout.scene2))
    with pytest.raises(ShapeError):
        compare_variants(frame, {"x": a[:1]})
    with pytest.raises(ValueRangeError):
        compare_variants(frame, {})


def test_pick_comparison_case_follows_its_rule(frames):
    gt = [f.joints3d() for f in frames]  # 2 + 3 + 1 people
    offsets_a = [[0.02, 0.10], [0.05, 0.01, 0.08], [0.03]]  # metres, per person
    offsets_b = [[0.03, 0.11], [0.30, 0.02, 0.09], [0.04]]

    def shifted(offsets):  # every joint of person p moved by offsets[f][p] metres along x
        return [
            g + np.asarray(o, np.float32)[:, None, None] * np.array([1, 0, 0], np.float32)
            for g, o in zip(gt, offsets, strict=True)
        ]

    a, b = shifted(offsets_a), shifted(offsets_b)
    b[0][1] = np.nan  # C-Reg missed f0 p1: not a candidate
    variants = {"R-Pose": a, "C-Reg": b}
    med = pick_comparison_case(frames, variants, rule="median")
    # candidates' R-Pose errors: 2, 5, 1, 8, 3 cm -> sorted 1, 2, 3, 5, 8 -> median 3 (f2 p0)
    assert (med.frame, med.person, med.n_candidates) == (2, 0, 5)
    assert med.mpjpe_cm["R-Pose"] == pytest.approx(3.0, abs=1e-3)
    assert med.mpjpe_cm["C-Reg"] == pytest.approx(4.0, abs=1e-3) and med.rule == "median"
    gap = pick_comparison_case(frames, variants, rule="largest_gap")
    assert (gap.frame, gap.person) == (1, 0)  # 5 cm vs 30 cm
    even = pick_comparison_case(frames[:1], {"R-Pose": a[:1]})  # 2 and 10 cm: lower middle
    assert (even.frame, even.person) == (0, 0)
    with pytest.raises(ValueRangeError, match="rule"):
        pick_comparison_case(frames, variants, rule="best")
    with pytest.raises(ValueRangeError, match="at least 2"):
        pick_comparison_case(frames, {"R-Pose": a}, rule="largest_gap")
    nobody = [np.full_like(g, np.nan) for g in gt]
    with pytest.raises(ValueRangeError, match="no person is found"):
        pick_comparison_case(frames, {"R-Pose": a, "C-Reg": nobody})


def test_notebook_renderer_stores_offline_html_and_plotly_json(frame, monkeypatch):
    import plotly.io as pio

    monkeypatch.setattr(pio.renderers, "default", pio.renderers.default)  # restored afterwards
    assert use_notebook_renderer() == NOTEBOOK_RENDERERS == pio.renderers.default
    assert use_notebook_renderer() == NOTEBOOK_RENDERERS  # calling it twice is harmless
    bundle = frame_figure(frame, max_points=100)._repr_mimebundle_()
    assert set(bundle) == {"application/vnd.plotly.v1+json", "text/html"}
    html = bundle["text/html"]
    (div_id,) = re.findall(r'<div id="([0-9a-f-]+)" class="plotly-graph-div"', html)
    assert re.search(rf'Plotly\.newPlot\(\s*"{div_id}"', html)
    assert f'class="{NOJS_NOTE_CLASS}"' in html and "needs JavaScript" in html
    assert "http://" not in html and "https://" not in html  # no CDN: works offline
    assert "plotly.js v" not in html  # plotly.js comes once per notebook, not per figure
    js = plotlyjs_bundle()
    assert js["text/html"].startswith("<script>") and "plotly.js v" in js["text/html"][:2000]
    assert "window.Plotly = Plotly" in js["text/html"] and "https://" not in js["text/html"][:500]


def test_library_modules_disable_the_open3d_web_visualiser_before_importing_it():
    """Every module that imports open3d sets OPEN3D_DISABLE_WEB_VISUALIZER first (no banner)."""
    importing = []
    for path in sorted((REPO_ROOT / "rposelib").rglob("*.py")):
        src = path.read_text()
        hits = [m.start() for m in re.finditer(r"^\s*(import open3d|from open3d)", src, re.M)]
        if not hits:
            continue
        importing.append(path.name)
        guard = src.find('os.environ.setdefault("OPEN3D_DISABLE_WEB_VISUALIZER"')
        assert 0 <= guard < min(hits), f"{path} imports open3d before disabling its web visualiser"
    assert "viewer3d.py" in importing and "render.py" in importing


def test_frame_browser_widget_redraws(frames, monkeypatch):
    import plotly.io as pio

    monkeypatch.setattr(pio.renderers, "default", pio.renderers.default)  # restored afterwards
    use_notebook_renderer()  # as notebook 06 sets it
    preds = {"noisy": fake_predictions(frames, 5, 0)}
    b = FrameBrowser(frames, preds, max_points=200)
    assert len(b.figure.data) == 2 + 4 * 2
    b.frame_slider.value = 1
    assert [o[1] for o in b.person_dd.options] == [-1, 0, 1, 2]
    assert "noisy joints p2" in names(b.figure)
    b.person_dd.value = 2
    assert "GT joints p0" not in names(b.figure) and "noisy joints p2" in names(b.figure)
    b.variant_dd.value = "(GT only)"
    assert not any("noisy" in n for n in names(b.figure))
    # the panel holds exactly the figure shown last, as widget state (no capture context)
    (shown,) = b.out.outputs
    assert shown["output_type"] == "display_data"
    bundle = shown["data"]["application/vnd.plotly.v1+json"]
    assert [t["name"] for t in bundle["data"]] == names(b.figure)
    monkeypatch.setattr(pio.renderers, "default", "browser")  # a renderer without a bundle
    b.redraw()
    assert "application/vnd.plotly.v1+json" in b.out.outputs[0]["data"]


# -- export ----------------------------------------------------------------------------


def test_export_html_is_self_contained(tmp_path, frame):
    fig = frame_figure(frame, max_points=300)
    path = export_html(fig, tmp_path / "sub" / "view.html", title="a <view>")
    html = path.read_text()
    assert path.stat().st_size > 3_000_000  # plotly.js is embedded
    assert "cdn.plot.ly" not in html.split("<body>")[0] and 'src="http' not in html
    assert "<title>a &lt;view&gt;</title>" in html
    assert STATUS_ELEMENT_ID not in html
    hooked = export_html(fig, tmp_path / "hooked.html", test_hooks=True).read_text()
    assert hooked.index(STATUS_ELEMENT_ID) < hooked.index("plotly.js v")  # hook runs first
    with pytest.raises(ValueRangeError, match="<head>"):
        inject_status_script("<html><body></body></html>")


# -- sources ---------------------------------------------------------------------------


def test_take_matched_and_match_to_gt(frames):
    gt = frames[1].joints3d()
    preds = [np.zeros((0, NUM_JOINTS, 3)), gt[[1, 0]], np.zeros((0,))]
    index, n_false = match_to_gt(frames, preds)
    assert [i.tolist() for i in index] == [[-1, -1], [1, 0, -1], [-1]] and n_false == [0, 0, 0]
    scores = [np.zeros((0, NUM_JOINTS, 1)), np.arange(2 * NUM_JOINTS).reshape(2, -1, 1), []]
    taken = take_matched(scores, index)
    assert taken[1].shape == (3, NUM_JOINTS, 1) and taken[1][0, 0, 0] == NUM_JOINTS
    assert np.isnan(taken[1][2]).all() and taken[2].shape == (1, NUM_JOINTS, 3)


def test_sources_fall_back_and_say_why(monkeypatch, tmp_path):
    frames, source = load_test_frames("itop", 2, seed=0)
    assert len(frames) == 2 and frames[0].camera.name.startswith("itop") and source
    with pytest.raises(ValueRangeError):
        load_test_frames("itop", 0)
    pipeline = pytest.importorskip("rposelib.pipeline")
    monkeypatch.setattr(pipeline, "DATA_DIR", tmp_path)
    pred, why = pipeline_predictions(frames, "rpose", "itop")
    assert pred is None and "missing" in why and str(tmp_path) in why


def test_pipeline_predictions_aligns_the_pipeline_output(monkeypatch, tmp_path, frames):
    pipeline = pytest.importorskip("rposelib.pipeline")
    ckpt = tmp_path / "x.pt"
    ckpt.write_bytes(b"stub")
    calls = []

    class StubResult:
        def __init__(self, j):
            self._j = j

        def joints3d(self):
            return self._j

        def lifted(self):
            return self._j + 0.05

    class StubPipeline:
        def run(self, depths, camera):
            calls.append((len(depths), camera.name))
            gts = [f.joints3d() for f in frames if f.camera == camera]
            out = [g[::-1] + 0.01 for g in gts]  # reversed order, 1 cm off
            out[0] = np.concatenate([out[0], out[0][:1] + [4.0, 0, 0]])  # + a false detection
            return [StubResult(o) for o in out]

    monkeypatch.setattr(pipeline, "default_paths", lambda s, v: {"detector": ckpt})
    monkeypatch.setattr(
        pipeline.Pipeline, "from_pretrained", classmethod(lambda *a, **k: StubPipeline())
    )
    pred, why = pipeline_predictions(frames, "creg", "panoptic")
    assert pred is not None and "creg" in why and pred.variant == "creg"
    assert sorted(calls) == [(1, "panoptic_kinect2"), (2, "itop_xtion")]  # one batch per camera
    for f, j, lft in zip(frames, pred.joints3d, pred.lifted, strict=True):
        np.testing.assert_allclose(j, f.joints3d() + 0.01, atol=1e-6)
        np.testing.assert_allclose(lft, f.joints3d() + 0.06, atol=1e-6)
    assert pred.false_detections == [1, 1, 0]
    assert [len(u) for u in pred.unmatched] == [1, 1, 0]
    np.testing.assert_allclose(pred.unmatched[1][0], frames[1].joints3d()[-1] + [4.01, 0.01, 0.01])
    fig = frame_figure(frames[1], pred.joints3d[1], false_detections=pred.unmatched[1])
    assert names(fig)[-2:] == ["false det bones q0", "false det joints q0"]
    assert "false detection q0<br>Head" in fig.data[-1].text[0]
    one = frame_figure(frames[1], pred.joints3d[1], person=0, false_detections=pred.unmatched[1])
    assert not any(n.startswith("false det") for n in names(one))


def test_missing_people_in_worst_cases_and_comparisons(frame):
    pred = frame.joints3d() + 0.02
    pred[1] = np.nan
    assert [e.person for e in worst_cases([frame], [pred], n=2)] == [0]
    worst = worst_cases([frame], [pred], n=2, include_missing=True)
    assert worst[0].person == 1 and worst[0].mpjpe_cm == float("inf") and not worst[0].found
    fig = compare_variants(frame, {"a": pred, "b": pred + 0.01}, person=1, max_points=100)
    assert [a.text for a in fig.layout.annotations] == ["a: not found", "b: not found"]
    # a missed person gets no prediction traces: the legend lists only what is drawn
    view = frame_figure(frame, pred, person=1, max_points=100, pred_label="R-Pose")
    assert not any(n.startswith("R-Pose") for n in names(view))
    assert "MPJPE" not in view.layout.title.text
    assert "not found by R-Pose" in view.layout.title.text
    both = frame_figure(frame, pred, max_points=100, pred_label="R-Pose")
    assert "R-Pose joints p0" in names(both) and "R-Pose joints p1" not in names(both)
    assert "1 of 2 not found by R-Pose" in both.layout.title.text
    # a partly predicted person keeps its traces; the missing joints say so on hover
    part = pred.copy()
    part[0, 3] = np.nan
    view = frame_figure(frame, part, person=0, max_points=100)
    assert "error: missing" in view.data[names(view).index("pred joints p0")].text[3]


def test_unlabelled_joints_are_left_out_of_the_mpjpe():
    f = demo_frame("itop", 1, seed=5)
    f.people[0].valid[0] = False  # the head has no label
    pred = f.joints3d() + [0.02, 0, 0]
    pred[0, 0] += [1.0, 0, 0]  # a wild head that must not count
    (e,) = person_errors([f], [pred])
    assert e.mpjpe_cm == pytest.approx(2.0, abs=1e-3) and e.worst_joint != "Head"
    fig = frame_figure(f, pred, max_points=100)
    assert "MPJPE 2.0 cm" in fig.layout.title.text
    assert "(no label)" in fig.data[names(fig).index("pred joints p0")].text[0]
