"""Tests of the 2D overlays: depth colouring, skeletons, confidence maps, PAFs."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
import torch
from matplotlib.collections import LineCollection
from matplotlib.quiver import Quiver
from support.frames import stick_frame as demo_frame

from rposelib.errors import ShapeError, ValueRangeError
from rposelib.frames import Frame, Person
from rposelib.skeleton import (
    JOINT_NAMES,
    LIMB_ARRAY,
    NUM_JOINTS,
    NUM_LIMBS,
    PERSON_COLOURS,
    R_HIP,
    TORSO,
)
from rposelib.viz import (
    colourize_depth,
    draw_skeleton_2d,
    heatmap_overlay,
    plot_frame_2d,
    plot_heatmaps,
    plot_pafs,
)
from rposelib.viz.overlay import clip_segments, inside_image, resize_maps

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def frame():
    return demo_frame("itop", n_people=3, seed=0)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def test_colourize_depth_black_holes_and_order():
    d = np.tile(np.linspace(1.0, 4.0, 50, dtype=np.float32), (10, 1))
    d[0, :5] = 0.0
    rgb = colourize_depth(d, vmin=1.0, vmax=4.0)
    assert rgb.shape == (10, 50, 3) and rgb.dtype == np.float32
    assert np.all(rgb[0, :5] == 0.0)
    assert 0.0 <= rgb.min() and rgb.max() <= 1.0
    # viridis gets brighter with depth
    assert rgb[5, -1].sum() > rgb[5, 0].sum()
    auto = colourize_depth(d)
    assert auto.shape == rgb.shape
    blank = colourize_depth(np.zeros((4, 4), np.float32))
    assert np.all(blank == 0)
    with pytest.raises(ShapeError):
        colourize_depth(np.zeros(5))


def test_plot_frame_2d_one_colour_per_person(frame):
    pred = np.concatenate(
        [frame.joints2d() + 2.0, np.ones((frame.num_people, NUM_JOINTS, 1), np.float32)], axis=2
    )
    pred[0, 3, 2] = 0.0  # not detected: its two limbs are not drawn
    ax = plot_frame_2d(frame, pred2d=pred, title="t")
    lines = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert len(lines) == 2 * frame.num_people
    for i in range(frame.num_people):
        np.testing.assert_allclose(lines[i].get_colors()[0][:3], PERSON_COLOURS[i], atol=1e-6)
    assert len(lines[0].get_segments()) == NUM_LIMBS
    n_touching = int(np.sum((LIMB_ARRAY == 3).any(axis=1)))
    assert len(lines[frame.num_people].get_segments()) == NUM_LIMBS - n_touching
    labels = ax.get_legend_handles_labels()[1]
    assert labels[:3] == ["GT p0", "GT p1", "GT p2"] and "pred 0" in labels
    assert ax.get_title() == "t"
    with pytest.raises(ShapeError):
        plot_frame_2d(frame, pred2d=np.zeros((2, 5, 2)))


def test_draw_skeleton_hollow_for_occluded():
    _, ax = plt.subplots()
    j = np.stack([np.arange(NUM_JOINTS), np.arange(NUM_JOINTS)], 1).astype(np.float32)
    vis = np.ones(NUM_JOINTS, bool)
    vis[:4] = False
    draw_skeleton_2d(ax, j, vis, colour=(1, 0, 0))
    filled, hollow = ax.collections[1], ax.collections[2]
    assert len(filled.get_offsets()) == NUM_JOINTS - 4 and len(hollow.get_offsets()) == 4
    with pytest.raises(ShapeError):
        draw_skeleton_2d(ax, np.zeros((3, 2)))


def _gaussian_maps(frame, stride=4):
    h, w = frame.depth.shape[0] // stride, frame.depth.shape[1] // stride
    yy, xx = np.mgrid[0:h, 0:w]
    uv = (frame.joints2d()[0] - (stride - 1) / 2) / stride  # grid coordinates of person 0
    d2 = (xx[None] - uv[:, 0, None, None]) ** 2 + (yy[None] - uv[:, 1, None, None]) ** 2
    joints = np.exp(-d2 / 2.0).astype(np.float32)
    return np.concatenate([joints, 1 - joints.max(0, keepdims=True)]), uv


def test_heatmap_overlay_peaks_at_the_joint(frame):
    maps, _ = _gaussian_maps(frame)
    assert maps.shape[0] == NUM_JOINTS + 1
    up = resize_maps(maps[:NUM_JOINTS], frame.depth.shape)
    assert up.shape == (NUM_JOINTS, *frame.depth.shape)
    head = np.unravel_index(np.argmax(up[0]), up.shape[1:])
    np.testing.assert_allclose(head[::-1], frame.people[0].joints2d[0], atol=2.0)
    rgb = heatmap_overlay(frame.depth, maps)
    assert rgb.shape == (*frame.depth.shape, 3)
    v, u = np.round(frame.people[0].joints2d[0][::-1]).astype(int)
    change = np.abs(rgb - colourize_depth(frame.depth, cmap="gray")).sum(-1)
    assert change[v, u] > 0.3 and change[5, 5] < 0.01  # coloured at the head, grey far away
    with pytest.raises(ShapeError, match="15 or 16"):
        heatmap_overlay(frame.depth, maps[:3])


def test_plot_heatmaps_one_panel_per_joint(frame):
    maps, _ = _gaussian_maps(frame)
    fig = plot_heatmaps(maps, depth=frame.depth)
    titles = [a.get_title() for a in fig.axes if a.get_title()]
    assert titles == list(JOINT_NAMES)
    few = plot_heatmaps(maps, joints=[0, 6])
    assert [a.get_title() for a in few.axes if a.get_title()] == ["Head", "R_Hand"]
    with pytest.raises(ValueRangeError):
        plot_heatmaps(maps, joints=[99])


def test_plot_pafs_arrows_per_limb(frame):
    _, uv = _gaussian_maps(frame)
    h, w = frame.depth.shape[0] // 4, frame.depth.shape[1] // 4
    pafs = np.zeros((2 * NUM_LIMBS, h, w), np.float32)
    for li in (0, 5):  # unit vector along the limb on a small patch at its midpoint
        a, b = uv[LIMB_ARRAY[li, 0]], uv[LIMB_ARRAY[li, 1]]
        d = (b - a) / np.linalg.norm(b - a)
        x, y = np.round((a + b) / 2).astype(int)
        pafs[2 * li, y - 1 : y + 2, x - 1 : x + 2] = d[0]
        pafs[2 * li + 1, y - 1 : y + 2, x - 1 : x + 2] = d[1]
    ax = plot_pafs(pafs, depth=frame.depth)
    quivers = [c for c in ax.collections if isinstance(c, Quiver)]
    assert len(quivers) == 2 and all(len(q.U) == 9 for q in quivers)
    labels = ax.get_legend_handles_labels()[1]
    assert labels == ["Neck-Torso", "Neck-L_Shoulder"]
    # arrows sit on the limb midpoint in frame pixels (stride 4, cell centres)
    mid = (frame.joints2d()[0][LIMB_ARRAY[0, 0]] + frame.joints2d()[0][LIMB_ARRAY[0, 1]]) / 2
    np.testing.assert_allclose(quivers[0].XY.mean(0), mid, atol=4.0)
    grid = plot_pafs(pafs, limbs=[5])
    assert len([c for c in grid.collections if isinstance(c, Quiver)]) == 1
    with pytest.raises(ShapeError):
        plot_pafs(pafs[:3])
    with pytest.raises(ValueRangeError):
        plot_pafs(pafs, limbs=[NUM_LIMBS])


def test_overlays_agree_with_the_training_targets(frame):
    targets = pytest.importorskip("rposelib.pose2d.targets")
    stride = 4
    h, w = frame.depth.shape[0] // stride, frame.depth.shape[1] // stride
    joints = frame.joints2d()[None]  # (1, P, J, 2)
    heat, pafs = targets.make_targets(joints, np.ones(joints.shape[:3], bool), (h, w), stride)
    # the confidence peak of every joint lands on the joint in frame pixels
    up = resize_maps(heat[0, :NUM_JOINTS], frame.depth.shape)
    head = np.unravel_index(np.argmax(up[0]), up.shape[1:])
    assert np.min(np.linalg.norm(frame.joints2d()[:, 0] - head[::-1], axis=1)) < 2.5
    # PAF arrows of the spine point from Neck to Torso (downwards in the image)
    ax = plot_pafs(pafs[0], depth=frame.depth, limbs=[0])
    (q,) = [c for c in ax.collections if isinstance(c, Quiver)]
    assert len(q.U) > 0 and np.mean(q.V) > 0.9


# -- nothing is drawn beyond the image ---------------------------------------------------------


def _offsets_of_scatters(ax):
    """Positions of every scatter collection on ``ax`` (LineCollections excluded)."""
    return [c.get_offsets() for c in ax.collections if not isinstance(c, LineCollection)]


def _half_outside(frame, du: float = 0.0, dv: float = 0.0):
    """The frame's first person moved by (du, dv) pixels in the image (joints2d only)."""
    p = frame.people[0]
    moved = Person(p.joints3d, p.joints2d + np.float32([du, dv]), p.visible, valid=p.valid)
    return Frame(frame.depth, frame.camera, [moved], frame.meta)


def test_clip_segments_cuts_at_the_image_border():
    shape = (10, 20)  # H, W: the image spans u in [-0.5, 19.5], v in [-0.5, 9.5]
    segs = np.array(
        [
            [[2, 2], [5, 5]],  # inside: unchanged
            [[-10, 5], [10, 5]],  # enters from the left
            [[5, 3], [5, 30]],  # leaves at the bottom
            [[30, 1], [40, 1]],  # outside: dropped
            [[-5, -5], [25, 15]],  # crosses the whole image
            [[25, 2], [25, 8]],  # vertical, outside
        ],
        np.float32,
    )
    out, keep = clip_segments(segs, shape)
    np.testing.assert_array_equal(keep, [True, True, True, False, True, False])
    np.testing.assert_allclose(out[0], segs[0])
    np.testing.assert_allclose(out[1], [[-0.5, 5], [10, 5]])
    np.testing.assert_allclose(out[2], [[5, 3], [5, 9.5]])
    assert np.all(inside_image(out.reshape(-1, 2) * (1 - 1e-6) + 1e-7, shape))
    empty, k = clip_segments(np.zeros((0, 2, 2)), shape)
    assert empty.shape == (0, 2, 2) and k.shape == (0,)


def test_draw_skeleton_skips_and_marks_joints_outside_the_image():
    _, ax = plt.subplots()
    shape = (50, 60)
    j = np.stack([np.linspace(5, 55, NUM_JOINTS), np.full(NUM_JOINTS, 25.0)], 1)
    j[0] = (-12.0, 25.0)  # left of the image
    j[1] = (30.0, 80.0)  # below it
    j[2] = (np.nan, np.nan)  # not detected: neither drawn nor counted
    n_out = draw_skeleton_2d(ax, j.astype(np.float32), colour=(1, 0, 0), image_shape=shape)
    assert n_out == 2
    lines, filled, hollow, *marks = ax.collections
    assert len(filled.get_offsets()) == NUM_JOINTS - 3 and len(hollow.get_offsets()) == 0
    assert np.all(inside_image(np.asarray(filled.get_offsets()), shape))
    # every bone ends on the image
    segs = np.concatenate(lines.get_segments()) if lines.get_segments() else np.zeros((0, 2))
    assert np.all(segs[:, 0] >= -0.5 - 1e-4) and np.all(segs[:, 1] <= shape[0] - 0.5 + 1e-4)
    # one arrow head per joint off the image, on the border
    pos = np.concatenate([m.get_offsets() for m in marks])
    assert len(pos) == 2
    np.testing.assert_allclose(sorted(map(tuple, pos)), [(-0.5, 25.0), (30.0, 49.5)])
    # without image_shape: drawn where they are (the old behaviour), nothing counted
    _, ax2 = plt.subplots()
    assert draw_skeleton_2d(ax2, j.astype(np.float32)) == 0
    assert len(ax2.collections[1].get_offsets()) == NUM_JOINTS - 1


def test_plot_frame_2d_draws_nothing_beyond_the_image(frame):
    h, w = frame.depth.shape
    torso_u = frame.people[0].joints2d[TORSO, 0]
    moved = _half_outside(frame, du=-torso_u)  # the person's left half off the image
    n_off = int((moved.people[0].joints2d[:, 0] < -0.5).sum())
    assert 0 < n_off < NUM_JOINTS
    ax = plot_frame_2d(moved)
    for offs in _offsets_of_scatters(ax):
        offs = np.asarray(offs)
        if len(offs):
            assert np.all(offs[:, 0] >= -0.5 - 1e-4) and np.all(offs[:, 0] <= w - 0.5 + 1e-4)
    assert ax.get_xlim() == (-0.5, w - 0.5)
    labels = ax.get_legend_handles_labels()[1]
    assert f"{n_off} joints off the image" in labels
    # without a legend, the title says so
    ax2 = plot_frame_2d(moved, legend=False, title="t")
    assert ax2.get_title() == f"t ({n_off} joints off the image)"
    inside = plot_frame_2d(frame)
    assert not any("off the image" in s for s in inside.get_legend_handles_labels()[1])


def test_synth_show_frame_draws_nothing_beyond_the_image(frame):
    from rposelib.viz import frame_plots as plots

    h, w = frame.depth.shape
    hip_v = frame.people[0].joints2d[R_HIP, 1]
    moved = _half_outside(frame, dv=h - 1 - hip_v)  # the legs below the image
    n_off = int((moved.people[0].joints2d[:, 1] > h - 0.5).sum())
    assert 0 < n_off < NUM_JOINTS
    _, ax = plt.subplots()
    plots.show_frame(ax, moved, title="t")
    assert ax.get_title() == f"t ({n_off} joints off the image)"
    assert ax.get_xlim() == (-0.5, w - 0.5) and ax.get_ylim() == (h - 0.5, -0.5)
    offs = np.concatenate([np.asarray(o) for o in _offsets_of_scatters(ax) if len(o)])
    assert np.all(offs[:, 1] <= h - 0.5 + 1e-4)
    assert plots.draw_skeleton2d(ax, moved.people[0].joints2d, image_shape=(h, w)) == n_off
