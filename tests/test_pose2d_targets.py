"""Targets of the 2D detector: confidence maps, PAFs, coordinate maps, label rules."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import maximum_filter

from rposelib.camera import ITOP_XTION
from rposelib.errors import ShapeError, ValueRangeError
from rposelib.frames import Frame, Person, label_mask
from rposelib.pose2d.targets import canvas_to_grid, grid_to_canvas, make_targets, pad_people
from rposelib.skeleton import LIMBS, NECK, NUM_JOINTS, NUM_LIMBS, TORSO

#: a standing person in pixels, centred on the origin, about 190 px tall
BODY = np.array(
    [
        [0, -90], [0, -60], [-25, -55], [25, -55], [-35, -25], [35, -25], [-40, 5],
        [40, 5], [0, 0], [-15, 10], [15, 10], [-18, 55], [18, 55], [-20, 95], [20, 95],
    ],
    dtype=np.float64,
)  # fmt: skip


def person_at(cx: float, cy: float, scale: float = 1.0) -> np.ndarray:
    return BODY * scale + np.array([cx, cy])


def test_coordinate_maps_are_inverse_and_match_cell_centres():
    uv = np.array([[3.5, 3.5], [0.0, 0.0], [11.5, 19.5]])
    g = canvas_to_grid(uv, 8)
    np.testing.assert_allclose(g[0], [0.0, 0.0])  # centre of cell 0 is pixel 3.5
    np.testing.assert_allclose(grid_to_canvas(g, 8), uv)


@given(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.sampled_from([1, 2, 4, 8, 16]))
@settings(max_examples=40, deadline=None)
def test_coordinate_round_trip_property(u, v, s):
    uv = np.array([u, v])
    np.testing.assert_allclose(grid_to_canvas(canvas_to_grid(uv, s), s), uv, atol=1e-9)


def test_confidence_map_peaks_at_joints_and_background_is_complement():
    j = person_at(80, 64, 0.5)[None, None]  # (1, 1, J, 2), canvas 160x128
    lab = np.ones((1, 1, NUM_JOINTS), bool)
    heat, pafs = make_targets(j, lab, (16, 20), stride=8)
    assert heat.shape == (1, NUM_JOINTS + 1, 16, 20) and heat.dtype == np.float32
    assert pafs.shape == (1, 2 * NUM_LIMBS, 16, 20) and pafs.dtype == np.float32
    g = canvas_to_grid(j[0, 0], 8)
    for k in range(NUM_JOINTS):
        y, x = np.unravel_index(np.argmax(heat[0, k]), heat.shape[2:])
        assert abs(x - g[k, 0]) <= 0.5 + 1e-6 and abs(y - g[k, 1]) <= 0.5 + 1e-6
    assert heat.min() >= 0 and heat.max() <= 1
    np.testing.assert_allclose(heat[0, -1], 1 - heat[0, :-1].max(axis=0), atol=1e-6)


def test_unlabelled_joint_gets_no_peak_and_its_limbs_no_field():
    j = person_at(80, 64, 0.5)[None, None]
    lab = np.ones((1, 1, NUM_JOINTS), bool)
    lab[0, 0, TORSO] = False
    heat, pafs = make_targets(j, lab, (16, 20), stride=8)
    assert heat[0, TORSO].max() == 0
    for li, (a, b) in enumerate(LIMBS):
        mag = np.abs(pafs[0, 2 * li : 2 * li + 2]).max()
        assert (mag == 0) == (TORSO in (a, b))


def test_paf_is_unit_vector_along_limb_and_zero_far_away():
    j = np.zeros((1, 1, NUM_JOINTS, 2))
    j[0, 0] = [300, 300]  # everything else far outside
    j[0, 0, NECK] = [3.5, 3.5 + 8 * 2]  # cell (0, 2)
    j[0, 0, TORSO] = [3.5 + 8 * 10, 3.5 + 8 * 2]  # cell (10, 2): horizontal limb
    lab = np.zeros((1, 1, NUM_JOINTS), bool)
    lab[0, 0, [NECK, TORSO]] = True
    _, pafs = make_targets(j, lab, (8, 16), stride=8)
    spine = LIMBS.index((NECK, TORSO))
    fx, fy = pafs[0, 2 * spine], pafs[0, 2 * spine + 1]
    np.testing.assert_allclose(fx[2, 0:11], 1.0)
    np.testing.assert_allclose(fy[2, 0:11], 0.0)
    assert fx[6].max() == 0 and fx[2, 13:].max() == 0
    others = [c for c in range(2 * NUM_LIMBS) if c not in (2 * spine, 2 * spine + 1)]
    assert np.abs(pafs[0, others]).max() == 0


def test_overlapping_opposite_limbs_average():
    j = np.zeros((1, 2, NUM_JOINTS, 2))
    lab = np.zeros((1, 2, NUM_JOINTS), bool)
    lab[0, :, [NECK, TORSO]] = True
    j[0, 0, NECK], j[0, 0, TORSO] = [3.5, 19.5], [83.5, 19.5]
    j[0, 1, NECK], j[0, 1, TORSO] = [83.5, 19.5], [3.5, 19.5]
    _, pafs = make_targets(j, lab, (8, 16), stride=8)
    np.testing.assert_allclose(pafs[0, 0, 2, 2:9], 0.0, atol=1e-6)


def test_batch_with_different_numbers_of_people():
    one = person_at(80, 64, 0.5)[None]
    three = np.stack([person_at(40 + 40 * i, 64, 0.4) for i in range(3)])
    jb, lb = pad_people([one, three, np.zeros((0, NUM_JOINTS, 2))],
                        [np.ones((1, NUM_JOINTS), bool), np.ones((3, NUM_JOINTS), bool),
                         np.zeros((0, NUM_JOINTS), bool)])  # fmt: skip
    assert jb.shape == (3, 3, NUM_JOINTS, 2) and lb.shape == (3, 3, NUM_JOINTS)
    assert not lb[0, 1:].any() and not lb[2].any()
    heat, pafs = make_targets(jb, lb, (16, 20), stride=8)
    assert heat.shape[0] == 3
    assert heat[2, :-1].max() == 0 and np.all(heat[2, -1] == 1) and pafs[2].max() == 0
    # batching does not change a frame's targets
    h0, p0 = make_targets(jb[:1, :1], lb[:1, :1], (16, 20), stride=8)
    np.testing.assert_allclose(heat[:1], h0)
    np.testing.assert_allclose(pafs[:1], p0)
    # three separate people give three peaks of the head channel
    h = heat[1, 0]
    local_max = h == maximum_filter(h, size=3)
    assert ((h > 0.5) & local_max).sum() == 3


def test_joints_outside_the_grid_get_no_peak():
    j = person_at(80, 64, 0.5)[None, None].copy()
    j[0, 0, 0] = [-100, -100]
    heat, _ = make_targets(j, np.ones((1, 1, NUM_JOINTS), bool), (16, 20), stride=8)
    assert heat[0, 0].max() < 1e-6


def test_bad_inputs_raise_clear_errors():
    lab = np.ones((1, 1, NUM_JOINTS), bool)
    with pytest.raises(ShapeError, match="expected"):
        make_targets(np.zeros((1, NUM_JOINTS, 2)), lab, (4, 4), 8)
    with pytest.raises(ShapeError, match="labelled"):
        make_targets(np.zeros((1, 1, NUM_JOINTS, 2)), lab[0], (4, 4), 8)
    with pytest.raises(ValueRangeError, match="NaN"):
        make_targets(np.full((1, 1, NUM_JOINTS, 2), np.nan), lab, (4, 4), 8)
    with pytest.raises(ValueRangeError, match="stride"):
        make_targets(np.zeros((1, 1, NUM_JOINTS, 2)), lab, (4, 4), 0)
    with pytest.raises(ValueRangeError, match="sigma"):
        make_targets(np.zeros((1, 1, NUM_JOINTS, 2)), lab, (4, 4), 8, sigma=0)
    with pytest.raises(ShapeError):
        pad_people([np.zeros((1, 3, 2))], [np.ones((1, 3), bool)])


def _frame_with_occlusion() -> Frame:
    """Two people; person 1's torso is behind person 0 and its head behind itself."""
    cam = ITOP_XTION
    inst = np.zeros(cam.shape, np.int16)
    j0 = person_at(100, 120).astype(np.float32)
    j1 = person_at(220, 120).astype(np.float32)
    j1[TORSO] = j0[TORSO]  # projects onto person 0
    m0 = np.zeros(cam.shape, bool)
    m0[20:220, 60:140] = True
    m1 = np.zeros(cam.shape, bool)
    m1[20:220, 180:260] = True
    inst[m0] = 1
    vis0 = np.ones(NUM_JOINTS, bool)
    vis1 = np.ones(NUM_JOINTS, bool)
    vis1[TORSO] = False
    vis1[0] = False  # self-occluded head: its pixel shows person 1
    people = [
        Person(np.zeros((NUM_JOINTS, 3)), j0, vis0, mask=m0),
        Person(np.zeros((NUM_JOINTS, 3)), j1, vis1, mask=m1),
    ]
    return Frame(np.full(cam.shape, 3.0, np.float32), cam, people)


def test_label_rules():
    f = _frame_with_occlusion()
    vis = label_mask(f, "visible")
    own = label_mask(f, "self")
    val = label_mask(f, "valid")
    assert vis.shape == (2, NUM_JOINTS)
    assert not vis[1, TORSO] and not vis[1, 0]
    assert own[1, 0] and not own[1, TORSO]  # self-occluded kept, hidden by others dropped
    assert val.all()
    # without masks: multi-person frames fall back to the strict rule
    for p in f.people:
        p.mask = None
    np.testing.assert_array_equal(label_mask(f, "self"), vis)
    with pytest.raises(ValueRangeError, match="label"):
        label_mask(f, "all")
