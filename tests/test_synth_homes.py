"""One home for each copy in the synthetic world (issue 32, item 2).

The depth devices share one base (:class:`rposelib.synth.devices.DepthDevice`:
the checks, the opening and the range cut of ``apply``; each device writes only
its physics), and the renderer casts rays into boxes through one routine
(:func:`rposelib.synth.render._ray_box`), used by the axis-aligned and the
oriented box casts alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from rposelib.camera import ITOP_XTION, Camera
from rposelib.errors import ShapeError, ValueRangeError
from rposelib.synth import render
from rposelib.synth.devices import (
    DEVICES,
    DepthDevice,
    StructuredLight,
    TimeOfFlight,
    get_device,
)
from rposelib.synth.sensor import quantize_mm

SMALL = Camera(fx=40.0, fy=40.0, cx=15.5, cy=11.5, width=32, height=24, name="small")


# --------------------------------------------------------------------------- the base device
@dataclass(frozen=True)
class _Ideal(DepthDevice):
    """A device that reads the clean depth as it is (the base's contract, nothing else)."""

    name: str = "ideal"
    min_range_m: float = 0.5
    max_range_m: float = 4.0
    jitter: tuple[tuple[str, float, float], ...] = (("max_range_m", 3.0, 3.5),)

    def _measure(self, z, hit, refl, rng, camera):
        return z.copy(), hit.copy()


@dataclass(frozen=True)
class _NoPhysics(DepthDevice):
    name: str = "none"
    min_range_m: float = 0.5
    max_range_m: float = 4.0
    jitter: tuple[tuple[str, float, float], ...] = ()


def test_every_device_is_a_depth_device_with_the_one_apply():
    assert issubclass(StructuredLight, DepthDevice)
    assert issubclass(TimeOfFlight, DepthDevice)
    for cls in (StructuredLight, TimeOfFlight):
        # the signature, checks, opening and range cut live in the base only
        assert "apply" not in vars(cls)
        assert "jittered" not in vars(cls)
        assert "_measure" in vars(cls)
    for name, dev in DEVICES.items():
        assert isinstance(dev, DepthDevice)
        assert get_device(name) is dev


def test_the_base_checks_cuts_the_range_and_rounds_to_millimetres():
    z = np.full(SMALL.shape, 2.00049, np.float32)
    z[:, :4] = 0.3  # nearer than min_range_m
    z[:, 4:8] = 4.5  # beyond max_range_m
    z[:, 8:10] = 0.0  # nothing hit
    out = _Ideal().apply(z, np.random.default_rng(0), SMALL)
    assert out.dtype == np.float32 and out.shape == SMALL.shape
    assert np.all(out[:, :10] == 0)
    np.testing.assert_array_equal(out[:, 10:], quantize_mm(z[:, 10:]))
    # float64 input is checked and turned into float32 metres first
    np.testing.assert_array_equal(
        _Ideal().apply(z.astype(np.float64), np.random.default_rng(0), SMALL), out
    )


def test_jittered_is_the_base_s_and_keeps_the_type():
    dev = _Ideal().jittered(np.random.default_rng(1))
    assert type(dev) is _Ideal
    assert 3.0 <= dev.max_range_m <= 3.5
    for base in DEVICES.values():
        j = base.jittered(np.random.default_rng(2))
        assert type(j) is type(base) and j.name == base.name
    with pytest.raises(ValueRangeError, match="rng"):
        _Ideal().jittered(np.random.RandomState(0))


def test_a_device_without_physics_says_so():
    z = np.full(SMALL.shape, 2.0, np.float32)
    with pytest.raises(NotImplementedError, match="_NoPhysics"):
        _NoPhysics().apply(z, np.random.default_rng(0), SMALL)


@pytest.mark.parametrize("dev", [_Ideal(), *DEVICES.values()], ids=lambda d: d.name)
def test_every_device_checks_its_inputs_the_same_way(dev):
    z = np.full(SMALL.shape, 2.0, np.float32)
    rng = np.random.default_rng(0)
    with pytest.raises(ShapeError, match=f"{dev.name}.apply: clean"):
        dev.apply(z[:, :-1], rng, SMALL)
    with pytest.raises(ValueRangeError, match=f"{dev.name}.apply: clean"):
        dev.apply(np.where(z > 0, np.nan, z).astype(np.float32), rng, SMALL)
    with pytest.raises(ShapeError, match=f"{dev.name}.apply: reflectance"):
        dev.apply(z, rng, SMALL, np.ones((2, 2), np.float32))
    with pytest.raises(ValueRangeError, match=f"{dev.name}.apply: rng"):
        dev.apply(z, 0, SMALL)
    with pytest.raises(ValueRangeError, match=f"{dev.name}.apply: camera"):
        dev.apply(z, rng, "small")


@pytest.mark.parametrize("name", sorted(DEVICES))
def test_every_device_reads_a_plain_wall_within_its_range(name):
    dev = DEVICES[name]
    z = np.full(SMALL.shape, 2.0, np.float32)
    out = dev.apply(z, np.random.default_rng(0), SMALL)
    assert out.dtype == np.float32 and out.shape == SMALL.shape
    read = out > 0
    assert read.mean() > 0.5
    assert np.all((out[read] >= dev.min_range_m) & (out[read] <= dev.max_range_m))
    np.testing.assert_array_equal(out, quantize_mm(out))  # whole millimetres


# --------------------------------------------------------------------------- one ray-box routine
def _slab_reference(dirs: np.ndarray, origin: np.ndarray, lo, hi) -> np.ndarray:
    """Entry parameter by brute force in float64: the smallest t > 0 on a face, inside the box."""
    dirs = dirs.astype(np.float64)
    best = np.full(dirs.shape[:-1], np.inf)
    inside = np.all((origin > lo) & (origin < hi))
    if inside:
        return best
    for k in range(3):
        for plane in (lo[k], hi[k]):
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (plane - origin[k]) / dirs[..., k]
            p = origin + t[..., None] * dirs
            others = [i for i in range(3) if i != k]
            on = np.all(
                (p[..., others] >= np.asarray(lo)[others] - 1e-9)
                & (p[..., others] <= np.asarray(hi)[others] + 1e-9),
                axis=-1,
            )
            ok = on & (t > 0) & np.isfinite(t)
            best = np.where(ok & (t < best), t, best)
    return best


def test_ray_box_is_the_slab_entry():
    rng = np.random.default_rng(0)
    lo, hi = np.array([-0.5, -0.2, 2.0]), np.array([0.4, 0.6, 3.0])
    origin = np.array([0.05, -0.1, 0.2])
    dirs = np.concatenate([rng.uniform(-0.4, 0.4, (400, 2)), np.ones((400, 1))], axis=1).astype(
        np.float32
    )
    got = render._ray_box(dirs.copy(), origin, lo, hi)
    want = _slab_reference(dirs, origin, lo, hi)
    assert got.dtype == np.float32 and got.shape == (400,)
    hit = np.isfinite(want)
    assert 50 < hit.sum() < 400  # some rays hit, some miss
    np.testing.assert_array_equal(np.isfinite(got), hit)
    np.testing.assert_allclose(got[hit], want[hit], rtol=1e-5)
    # a ray along an axis (zero components) and rays that start inside: no entry
    axis = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]], np.float32)
    np.testing.assert_allclose(render._ray_box(axis, np.zeros(3), lo, hi), [2.0, np.inf])
    assert np.all(np.isinf(render._ray_box(dirs.copy(), (lo + hi) / 2, lo, hi)))


def test_both_box_casts_share_the_routine(monkeypatch):
    """The axis-aligned and the oriented box casts go through the one ``_ray_box``."""
    calls = []
    real = render._ray_box

    def spy(dirs, origin, lo, hi):
        calls.append(dirs.shape)
        return real(dirs, origin, lo, hi)

    monkeypatch.setattr(render, "_ray_box", spy)
    R, C = np.eye(3), np.array([0.5, 1.25, -2.0])  # exact in float32: both casts agree exactly
    lo_hi = np.array([[[-0.5, 0.0, 1.0], [1.5, 2.0, 2.5]]])
    empty = np.zeros((0, 4))
    aligned = render.render_background(ITOP_XTION, empty, empty, lo_hi, R, C)
    oriented, refl = render.render_surroundings(
        ITOP_XTION, empty, np.zeros(0), empty, np.zeros(0),
        lo_hi, np.zeros((1, 3)), np.zeros(1), np.array([0.4]), R, C,
    )  # fmt: skip
    assert len(calls) == 2
    assert np.isfinite(aligned).mean() > 0.05
    np.testing.assert_array_equal(aligned, oriented)
    np.testing.assert_array_equal(refl, np.where(np.isfinite(oriented), np.float32(0.4), 0))


def test_corner_window():
    H, W = ITOP_XTION.shape
    box = np.array([[x, y, z] for x in (-0.1, 0.1) for y in (-0.1, 0.1) for z in (2.0, 2.2)])
    v0, v1, u0, u1 = render._corner_window(ITOP_XTION, box)
    assert 0 < u0 < ITOP_XTION.cx < u1 < W and 0 < v0 < ITOP_XTION.cy < v1 < H
    behind = box * [1, 1, -1]
    assert render._corner_window(ITOP_XTION, behind) is None
    near = box.copy()
    near[0, 2] = 0.01
    assert render._corner_window(ITOP_XTION, near) == (0, H, 0, W)


def test_both_embree_casts_share_the_routine(monkeypatch):
    """The first world's mesh cast and the realistic world's fallback share ``_cast_triangles``."""
    calls = []
    real = render._cast_triangles

    def spy(camera, idx, vertices, triangles):
        calls.append(len(idx))
        return real(camera, idx, vertices, triangles)

    monkeypatch.setattr(render, "_cast_triangles", spy)
    monkeypatch.setattr(render, "_rasterizer", lambda: None)  # the Embree fallback
    R, C = np.eye(3), np.zeros(3)
    lo_hi = np.array([[[-0.3, -0.4, -0.2], [0.3, 0.4, 0.2]]])
    v, t, r = render.box_meshes(lo_hi, np.array([[0.1, 0.0, 2.5]]), [30.0], [0.6], R, C)
    depth_a, owner_a = render.render_meshes(ITOP_XTION, v, t.astype(np.uint32), np.zeros(len(t)))
    depth_b, owner_b, refl_b = render.render_people(ITOP_XTION, [(v, t, r)])
    assert len(calls) == 2
    hit = np.isfinite(depth_a)
    assert 0.02 < hit.mean() < 0.9
    np.testing.assert_array_equal(depth_a, depth_b)
    np.testing.assert_array_equal(owner_a, owner_b)
    np.testing.assert_array_equal(owner_b, np.where(hit, 0, -1))
    np.testing.assert_array_equal(refl_b, np.where(hit, np.float32(0.6), 0))
