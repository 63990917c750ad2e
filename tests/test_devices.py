"""Device sensor models (rposelib.synth.devices): each artefact where its physics puts it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2, Camera
from rposelib.errors import ConfigError, ShapeError, ValueRangeError
from rposelib.synth.devices import (
    DEVICES,
    KINECT_V2_PANOPTIC,
    XTION_ITOP,
    StructuredLight,
    TimeOfFlight,
    get_device,
)
from rposelib.synth.sensor import quantize_mm

CAM_SL = ITOP_XTION  # 320x240, f = 285.71
CAM_TOF = PANOPTIC_KINECT2  # 512x424, f = 364.85


def quiet_sl(dev: StructuredLight = XTION_ITOP, **kw) -> StructuredLight:
    """The device without noise, bleed, mixing, dropouts or dead columns (geometry only)."""
    base = dict(
        sigma_disp_corr=0.0,
        sigma_disp_white=0.0,
        bleed_px=0.0,
        edge_mix_prob=0.0,
        signal_floor=1e-9,
        dead_cols_left=0,
        dead_cols_right=0,
    )
    base.update(kw)
    return replace(dev, **base)


def quiet_tof(**kw) -> TimeOfFlight:
    base = dict(sigma_ref_m=0.0, signal_floor=1e-9, multipath_gain=0.0)
    base.update(kw)
    return replace(KINECT_V2_PANOPTIC, **base)


def wall(cam: Camera, z: float) -> np.ndarray:
    return np.full(cam.shape, z, np.float32)


def box_in_front(cam: Camera, z_near: float, z_far: float, u0: int, u1: int, v0: int, v1: int):
    d = wall(cam, z_far)
    d[v0:v1, u0:u1] = z_near
    return d


# --------------------------------------------------------------------------- structured light
@pytest.mark.parametrize("side", [-1, 1])
def test_shadow_lies_on_one_side_with_the_baseline_width(side):
    z_near, z_far, u0, u1 = 1.5, 3.0, 120, 180
    clean = box_in_front(CAM_SL, z_near, z_far, u0, u1, 80, 160)
    dev = quiet_sl(projector_side=side)
    out = dev.apply(clean, np.random.default_rng(0), CAM_SL)
    rows = out[90:150]
    width = XTION_ITOP.baseline_m * CAM_SL.fx * (1 / z_near - 1 / z_far)  # 7.1 px
    left = (rows[:, u0 - 15 : u0] == 0).sum(axis=1)
    right = (rows[:, u1 : u1 + 15] == 0).sum(axis=1)
    inside = (rows[:, u0:u1] == 0).sum()
    shadowed, clear = (right, left) if side < 0 else (left, right)
    assert clear.max() == 0 and inside == 0
    assert np.all(np.abs(shadowed - width) <= 1.0), (shadowed.min(), shadowed.max(), width)
    # the public shadow mask says the same
    sh = dev.shadow(clean, CAM_SL)
    assert sh[90:150].sum(axis=1).max() == shadowed.max()
    # nothing outside the box's rows is shadowed
    assert (out[:78] == 0).sum() == 0 and (out[162:] == 0).sum() == 0


def test_block_matching_bleed_narrows_the_shadow_but_keeps_it_one_sided():
    z_near, z_far, u0, u1 = 1.2, 3.5, 120, 180
    clean = box_in_front(CAM_SL, z_near, z_far, u0, u1, 60, 180)
    width = XTION_ITOP.baseline_m * CAM_SL.fx * (1 / z_near - 1 / z_far)  # 11.7 px
    dev = quiet_sl(bleed_px=1.8)
    out = dev.apply(clean, np.random.default_rng(1), CAM_SL)
    rows = out[70:170]
    right = (rows[:, u1 : u1 + 20] == 0).sum(axis=1)
    left = (rows[:, u0 - 20 : u0] == 0).sum(axis=1)
    assert left.max() == 0
    assert width - 4.5 <= right.mean() <= width - 1.0
    # foreground bleeds onto the lit side: the box reads wider than it is
    grown = (np.abs(rows[:, u0 - 3 : u0] - z_near) < 0.05).mean()
    assert grown > 0.3
    # a narrow gap (1.8 px shadow) is filled completely, as on real ITOP people
    clean2 = box_in_front(CAM_SL, 3.0, 4.0, u0, u1, 60, 180)
    out2 = dev.apply(clean2, np.random.default_rng(2), CAM_SL)
    assert (out2[70:170, u1 : u1 + 10] == 0).mean() < 0.05


def test_disparity_quantisation_step_grows_with_z_squared():
    dev = quiet_sl()
    # a fine ramp (raster order) from 1 to 4.2 m: every disparity level is hit
    clean = np.linspace(1.0, 4.2, CAM_SL.width * CAM_SL.height, dtype=np.float32)
    clean = clean.reshape(CAM_SL.shape)
    out = dev.apply(clean, np.random.default_rng(0), CAM_SL)
    levels = np.unique(out[out > 0])
    steps = np.diff(levels)
    mids = 0.5 * (levels[1:] + levels[:-1])
    # expected: z**2 / (b * f_native * subpixel) with f_native = 2 fx
    expect = mids**2 / (0.075 * 2 * CAM_SL.fx * 8)
    sel = steps < 3 * expect  # consecutive levels only
    assert sel.mean() > 0.98
    np.testing.assert_allclose(steps[sel], expect[sel], rtol=0.1, atol=0.0011)
    near = steps[sel][np.abs(mids[sel] - 2.0) < 0.2].mean()
    far = steps[sel][np.abs(mids[sel] - 4.0) < 0.2].mean()
    assert 3.3 < far / near < 4.7


def test_structured_light_range_ends_at_the_device_limit():
    rng = np.random.default_rng(0)
    dev = quiet_sl()
    assert (dev.apply(wall(CAM_SL, 4.30), rng, CAM_SL) == 0).all()
    near = dev.apply(wall(CAM_SL, 4.20), rng, CAM_SL)
    assert (near > 0).mean() > 0.99 and near.max() <= XTION_ITOP.max_range_m
    assert (dev.apply(wall(CAM_SL, 0.3), rng, CAM_SL) == 0).all()
    # the default device also has its 3 dead columns on the left
    full = XTION_ITOP.apply(wall(CAM_SL, 2.5), rng, CAM_SL)
    assert (full[:, :3] == 0).all() and (full[:, 3:] > 0).mean() > 0.97


def test_structured_light_dropouts_follow_reflectance():
    clean = wall(CAM_SL, 3.0)
    refl = np.full(CAM_SL.shape, 0.7, np.float32)
    refl[:, :160] = 0.02  # a near-black absorbing surface
    out = XTION_ITOP.apply(clean, np.random.default_rng(0), CAM_SL, refl)
    dark, light = (out[:, 10:150] == 0).mean(), (out[:, 170:310] == 0).mean()
    assert dark > 0.5 and light < 0.02


# --------------------------------------------------------------------------- time of flight
def step_scene(cam: Camera, z_near: float, z_far: float) -> np.ndarray:
    d = wall(cam, z_far)
    d[:, : cam.width // 2] = z_near
    return d


def test_tof_flying_pixels_lie_between_the_surfaces():
    z_near, z_far = 1.5, 3.5
    clean = step_scene(CAM_TOF, z_near, z_far)
    # every boundary pixel mixed, no filter: mixed depths fill the gap
    raw = quiet_tof(mix_prob=1.0, filter_bg=0.0, filter_fg=0.0)
    out = raw.apply(clean, np.random.default_rng(0), CAM_TOF)
    mid = CAM_TOF.width // 2
    band = out[100:300, mid - 1 : mid + 1]
    between = (band > z_near + 0.05) & (band < z_far - 0.05)
    assert between.mean() > 0.8
    assert (out[100:300, : mid - 2] == np.float32(z_near)).all()
    # the default device filters most, but keeps some flying pixels at the jump only
    out = KINECT_V2_PANOPTIC.apply(clean, np.random.default_rng(1), CAM_TOF)
    fly = (out > z_near + 0.1) & (out < z_far - 0.1)
    cols = np.nonzero(fly)[1]
    assert len(cols) > 20 and np.all(np.abs(cols - mid + 0.5) < 3)
    # most pixels in the 2 px beyond the near surface are zeroed by the filter
    assert (out[150:250, mid : mid + 2] == 0).mean() > 0.6


def test_tof_dropouts_grow_towards_the_periphery():
    out = KINECT_V2_PANOPTIC.apply(wall(CAM_TOF, 3.0), np.random.default_rng(0), CAM_TOF)
    zero = out == 0
    centre = zero[162:242, 210:290].mean()
    ends = (slice(0, 50), slice(-50, None))
    corners = np.mean([zero[r, c].mean() for r in ends for c in ends])
    assert corners > centre + 0.3 and centre < 0.05


def test_tof_dropouts_and_noise_grow_on_dark_material():
    clean = wall(CAM_TOF, 3.0)
    refl = np.full(CAM_TOF.shape, 0.8, np.float32)
    refl[:, :256] = 0.03  # carbon-black cloth
    out = KINECT_V2_PANOPTIC.apply(clean, np.random.default_rng(0), CAM_TOF, refl)
    rows = slice(170, 240)
    dark, light = out[rows, 180:250], out[rows, 262:332]
    assert (dark == 0).mean() > (light == 0).mean() + 0.3
    assert np.std(dark[dark > 0]) > 2.0 * np.std(light[light > 0])


def test_tof_noise_grows_with_distance():
    rng = np.random.default_rng(0)
    dev = replace(KINECT_V2_PANOPTIC, signal_floor=1e-9)
    stds = []
    for z in (1.5, 3.0, 4.5):
        out = dev.apply(wall(CAM_TOF, z), rng, CAM_TOF)[170:240, 220:290]
        stds.append(np.std(out[out > 0]))
    assert stds[0] < stds[1] < stds[2] and stds[2] > 2.0 * stds[0]


def concave_corner(cam: Camera, height: float = 1.2, z_wall: float = 4.0) -> np.ndarray:
    """A floor (``height`` below the camera) meeting a fronto-parallel wall: a concave crease."""
    y = ((np.arange(cam.height) - cam.cy) / cam.fy).astype(np.float32)[:, None]
    with np.errstate(divide="ignore"):
        t_floor = np.where(y > 0, height / np.maximum(y, 1e-6), np.inf)
    return np.minimum(t_floor, z_wall).astype(np.float32) * np.ones((1, cam.width), np.float32)


def test_tof_multipath_biases_the_concave_corner_upward():
    clean = concave_corner(CAM_TOF)
    crease = int(round(CAM_TOF.cy + CAM_TOF.fy * 1.2 / 4.0))  # wall meets floor
    dev = quiet_tof(multipath_gain=0.6, illum_radius=10.0)
    conc = dev.concavity(clean)
    assert conc[crease - 2 : crease + 3, 100:400].mean() > 0.005
    assert np.abs(conc[crease - 60 : crease - 20]).max() == 0  # the wall is a plane
    out = dev.apply(clean, np.random.default_rng(0), CAM_TOF)
    diff = np.where(out > 0, out - clean, np.nan)
    near = np.nanmean(diff[crease - 3 : crease + 4, 100:400])
    far = np.nanmean(diff[crease - 60 : crease - 20, 100:400])
    assert near > 0.003 and abs(far) < 0.001


def test_tof_range_limit():
    rng = np.random.default_rng(0)
    dev = quiet_tof()
    assert (dev.apply(wall(CAM_TOF, 8.3), rng, CAM_TOF) == 0).all()
    assert (dev.apply(wall(CAM_TOF, 7.5), rng, CAM_TOF) > 0).mean() > 0.95
    # with the real signal floor, far walls fade: fewer readings at 7.5 m than at 3 m
    far = (KINECT_V2_PANOPTIC.apply(wall(CAM_TOF, 7.5), rng, CAM_TOF) > 0).mean()
    near = (KINECT_V2_PANOPTIC.apply(wall(CAM_TOF, 3.0), rng, CAM_TOF) > 0).mean()
    assert far < near - 0.2


# --------------------------------------------------------------------------- contract
@pytest.mark.parametrize("name", sorted(DEVICES))
def test_output_contract_and_determinism(name):
    dev = get_device(name)
    cam = CAM_TOF if isinstance(dev, TimeOfFlight) else CAM_SL
    clean = box_in_front(cam, 1.8, 3.2, 100, 200, 50, 200)
    clean[:20] = 0.0  # nothing hit
    refl = np.random.default_rng(5).uniform(0.05, 0.9, cam.shape).astype(np.float32)
    before = clean.copy()
    a = dev.apply(clean, np.random.default_rng([1, 2]), cam, refl)
    assert np.array_equal(clean, before)  # the input is not touched
    b = dev.apply(clean, np.random.default_rng([1, 2]), cam, refl)
    c = dev.apply(clean, np.random.default_rng([1, 3]), cam, refl)
    assert a.dtype == np.float32 and a.shape == cam.shape
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.isfinite(a).all() and (a >= 0).all()
    assert (a == 0).any() and (a > 0).mean() > 0.5
    assert np.array_equal(quantize_mm(a), a)  # whole millimetres
    assert (a[:18] == 0).all()
    # float64 input gives the same result
    d = dev.apply(clean.astype(np.float64), np.random.default_rng([1, 2]), cam, refl)
    assert np.array_equal(a, d)


@pytest.mark.parametrize("name", sorted(DEVICES))
def test_jittered_draws_within_the_table_ranges(name):
    dev = get_device(name)
    draws = [dev.jittered(np.random.default_rng(i)) for i in range(20)]
    assert draws[0] == dev.jittered(np.random.default_rng(0))
    for key, lo, hi in dev.jitter:
        vals = np.array([getattr(d, key) for d in draws], dtype=float)
        assert np.all((vals >= lo) & (vals <= hi)), key
        assert vals.std() > 0, key
    assert type(draws[0]) is type(dev) and draws[0].name == dev.name


def test_bad_inputs_name_the_argument():
    dev = XTION_ITOP
    rng = np.random.default_rng(0)
    clean = wall(CAM_SL, 2.0)
    with pytest.raises(ShapeError, match="reflectance"):
        dev.apply(clean, rng, CAM_SL, np.full((10, 10), 0.5, np.float32))
    with pytest.raises(ShapeError, match="reflectance"):
        dev.apply(clean, rng, CAM_SL, np.full(CAM_SL.shape, 1, np.uint8))
    with pytest.raises(ValueRangeError, match="reflectance"):
        dev.apply(clean, rng, CAM_SL, np.full(CAM_SL.shape, 1.5, np.float32))
    bad = clean.copy()
    bad[3, 4] = np.nan
    with pytest.raises(ValueRangeError, match="clean"):
        dev.apply(bad, rng, CAM_SL)
    with pytest.raises(ValueRangeError, match="clean"):
        KINECT_V2_PANOPTIC.apply(-wall(CAM_TOF, 1.0), rng, CAM_TOF)
    with pytest.raises(ShapeError, match="clean"):
        dev.apply(wall(CAM_TOF, 2.0), rng, CAM_SL)
    with pytest.raises(ShapeError, match="clean"):
        dev.apply(clean.astype(np.int32), rng, CAM_SL)
    with pytest.raises(ValueRangeError, match="rng"):
        dev.apply(clean, 0, CAM_SL)
    with pytest.raises(ConfigError, match="kinect_v2"):
        get_device("kinect_v3")
    with pytest.raises(ConfigError, match="projector_side"):
        replace(XTION_ITOP, projector_side=0)
    with pytest.raises(ConfigError, match="jitter"):
        replace(XTION_ITOP, jitter=(("no_such_field", 0.0, 1.0),))
