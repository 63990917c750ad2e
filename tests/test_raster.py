"""The compiled rasterizer of the realistic world against the Embree ray caster."""

from __future__ import annotations

import sys

import numpy as np
import open3d as o3d
import pytest

from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2
from rposelib.config import NUMBA_ENV
from rposelib.synth import render
from rposelib.synth.generate import make_frame_and_render

pytest.importorskip("numba")


def _sphere(centre, radius: float, owner_refl: float = 0.5):
    m = o3d.geometry.TriangleMesh.create_sphere(radius=radius, resolution=24)
    v = (np.asarray(m.vertices) + np.asarray(centre)).astype(np.float32)
    t = np.asarray(m.triangles, dtype=np.int64)
    return v, t, np.full(len(t), owner_refl, np.float32)


def _boxes(rng, n: int, near: bool = False):
    """Oriented boxes in front of a camera at 1.2 m looking along -z (room frame)."""
    lo = rng.uniform([-2.0, 0.0, -4.0], [1.5, 1.0, -1.0], size=(n, 3))
    boxes = np.stack([lo, lo + rng.uniform(0.1, 0.8, size=(n, 3))], axis=1)
    centre = np.zeros((n, 3))
    if near:  # a box the camera stands inside the corner of: corners behind the camera
        boxes[0] = [[-0.3, 0.8, -1.0], [0.4, 1.5, 0.6]]
    yaw = rng.uniform(-180, 180, size=n)
    refl = rng.uniform(0.1, 0.9, size=n)
    R = np.diag([1.0, -1.0, -1.0])  # room (y up, camera looks along -z) -> camera (y down, z fwd)
    return render.box_meshes(boxes, centre, yaw, refl, R, np.array([0.0, 1.2, 0.0]))


def _both(camera, meshes, solids, monkeypatch):
    monkeypatch.setenv(NUMBA_ENV, "0")
    ref = render.render_people(camera, meshes, solids)
    monkeypatch.setenv(NUMBA_ENV, "1")
    assert render._rasterizer() is not None
    got = render.render_people(camera, meshes, solids)
    return ref, got


def _agree(ref, got, max_dz=1e-4, max_px=3):
    (dr, orr, rr), (dg, og, rg) = ref, got
    assert dg.dtype == np.float32 and og.dtype == np.int16 and rg.dtype == np.float32
    hr, hg = np.isfinite(dr), np.isfinite(dg)
    assert int((hr != hg).sum()) <= max_px
    both = hr & hg
    assert both.sum() > 100
    assert np.abs(dr[both] - dg[both]).max() < max_dz
    assert int((orr[both] != og[both]).sum()) <= max_px
    assert int((rr[both] != rg[both]).sum()) <= max_px


@pytest.mark.parametrize("camera", [ITOP_XTION, PANOPTIC_KINECT2])
def test_rasterizer_draws_what_the_ray_caster_sees(camera, monkeypatch):
    rng = np.random.default_rng(3)
    meshes = [_sphere([-0.4, 0.1, 2.5], 0.3, 0.4), _sphere([0.1, 0.0, 2.8], 0.45, 0.7)]
    solids = _boxes(rng, 6)
    _agree(*_both(camera, meshes, solids, monkeypatch))


def test_rasterizer_clips_a_box_that_reaches_behind_the_camera(monkeypatch):
    rng = np.random.default_rng(4)
    solids = _boxes(rng, 3, near=True)
    assert (solids[0][:8, 2] < 0).any() and (solids[0][:8, 2] > 0).any()
    ref, got = _both(ITOP_XTION, [_sphere([0.0, 0.0, 3.0], 0.3)], solids, monkeypatch)
    _agree(ref, got)
    assert np.isfinite(got[0]).mean() > 0.2  # the near box fills much of the image


def test_rasterizer_without_anything_in_view(monkeypatch):
    behind = _sphere([0.0, 0.0, -3.0], 0.3)
    ref, got = _both(ITOP_XTION, [behind], None, monkeypatch)
    assert not np.isfinite(got[0]).any() and (got[1] == -1).all() and (got[2] == 0).all()
    assert not np.isfinite(ref[0]).any()


@pytest.mark.parametrize("preset", ["itop_v2", "panoptic_v2"])
def test_realistic_frames_render_alike_on_both_paths(preset, monkeypatch):
    calls = []
    orig = render.render_people

    def spy(camera, meshes, solids=None):
        calls.append(_both(camera, meshes, solids, monkeypatch))
        return calls[-1][1]

    generate = sys.modules["rposelib.synth.generate"]  # the module, not the function
    monkeypatch.setattr(generate, "render_people", spy)
    for i in range(3):
        make_frame_and_render(preset, 11, i)
    monkeypatch.setattr(generate, "render_people", orig)
    assert len(calls) == 3
    for ref, got in calls:
        _agree(ref, got)
