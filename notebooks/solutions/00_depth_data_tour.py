"""Solutions to the exercises of notebook 00 (``notebooks/00_depth_data_tour.ipynb``).

Each ``exercise_k()`` runs one exercise on the notebook's data (fewer frames under
the smoke switch, ``RPOSE_SMOKE=1``) and asserts the outcome the notebook says to
expect. Run them all with ``python notebooks/solutions/00_depth_data_tour.py``.
"""

from __future__ import annotations

import dataclasses
import tempfile
from functools import cache
from pathlib import Path

import numpy as np
from scipy import ndimage

from rposelib.camera import ITOP_XTION, Camera
from rposelib.config import pick
from rposelib.datasets.files import read_depth_file
from rposelib.frames import Frame
from rposelib.synth import generate

SEED = 2020  # the notebook's seed
N_ITOP = pick(400, 40)  # the notebook's frame counts
N_PANOPTIC = pick(150, 16)


@cache
def _frames(preset: str, n: int) -> tuple[Frame, ...]:
    return tuple(generate(preset, n, seed=SEED))


def cloud_by_hand(depth: np.ndarray, cam: Camera) -> np.ndarray:
    """(N, 3) metres: every valid pixel lifted, row by row (the notebook's meshgrid cell)."""
    H, W = depth.shape
    U, V = np.meshgrid(np.arange(W), np.arange(H))
    valid = depth > 0
    Z = depth[valid].astype(np.float64)
    return np.column_stack([Z * (U[valid] - cam.cx) / cam.fx, Z * (V[valid] - cam.cy) / cam.fy, Z])


def exercise_1() -> None:
    """Twice the focal lengths: the same valid pixels, z unchanged, x and y halved."""
    depth = _frames("itop", 1)[0].depth
    zoom = dataclasses.replace(ITOP_XTION, fx=2 * ITOP_XTION.fx, fy=2 * ITOP_XTION.fy)
    base, base_lib = cloud_by_hand(depth, ITOP_XTION), ITOP_XTION.depth_to_points(depth)[0]
    zoomed, zoomed_lib = cloud_by_hand(depth, zoom), zoom.depth_to_points(depth)[0]
    np.testing.assert_allclose(zoomed, zoomed_lib, atol=1e-6)
    np.testing.assert_allclose(base, base_lib, atol=1e-6)
    assert zoomed.shape == base.shape  # the same pixels are valid
    np.testing.assert_array_equal(zoomed[:, 2], base[:, 2])  # z unchanged
    np.testing.assert_allclose(zoomed[:, :2], base[:, :2] / 2, atol=1e-12)  # x, y halved
    width = np.ptp(base[:, 0]), np.ptp(zoomed[:, 0])
    print(f"exercise 1: cloud width {width[0]:.2f} m -> {width[1]:.2f} m with 2x the focal length")


def exercise_2() -> None:
    """uint16 millimetres: 1000x too large as metres; /1000 and read_depth_file give metres."""
    depth = _frames("itop", 1)[0].depth
    mm = np.round(1000 * depth).astype(np.uint16)
    metres = ITOP_XTION.depth_to_points(depth)[0]
    as_metres = ITOP_XTION.depth_to_points(mm.astype(np.float32))[0]  # (a) the units forgotten
    divided = ITOP_XTION.depth_to_points((mm / 1000).astype(np.float32))[0]  # (b)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "frame_mm.npy"
        np.save(path, mm)
        frame = read_depth_file(path)  # (c)
    read = ITOP_XTION.depth_to_points(frame.depth)[0]
    np.testing.assert_allclose(as_metres, 1000 * metres, rtol=1e-3, atol=0.6)
    assert np.median(as_metres[:, 2]) > 1000  # a scene kilometres away
    for cloud in (divided, read):
        assert cloud.shape == metres.shape
        assert np.abs(cloud - metres).max() <= 0.0005 * 1.01  # half a millimetre, plus float32
    assert frame.meta["units"] == "mm", frame.meta
    print(
        f"exercise 2: median depth {np.median(as_metres[:, 2]):.0f} 'm' as metres, "
        f"{np.median(read[:, 2]):.3f} m read as millimetres ({frame.meta['units_decision']})"
    )


def _hole_shares(frames: tuple[Frame, ...]) -> tuple[float, float]:
    """Mean share of zero pixels over the image and in the 2-px band outside the people."""
    whole, band = [], []
    for f in frames:
        mask = f.instance_map() > 0
        ring = ndimage.binary_dilation(mask, iterations=2) & ~mask
        whole.append(float((f.depth == 0).mean()))
        band.append(float((f.depth[ring] == 0).mean()))
    return float(np.mean(whole)), float(np.mean(band))


def exercise_3() -> None:
    """The band just outside people is mostly holes; Panoptic-like frames have more holes."""
    shares = {
        "itop": _hole_shares(_frames("itop", N_ITOP)),
        "panoptic": _hole_shares(_frames("panoptic", N_PANOPTIC)),
    }
    for name, (whole, band) in shares.items():
        print(f"exercise 3: {name:8s} holes {whole:.1%} of the image, {band:.1%} of the band")
        assert band > 0.5 and band > 4 * whole, (name, whole, band)
    assert shares["panoptic"][0] > shares["itop"][0], shares


def exercise_4() -> None:
    """Lifting the rounded pixel: z exact, x and y off by at most sqrt(2) z / (2 f)."""
    frames = _frames("itop", N_ITOP)
    joints = np.concatenate([f.joints3d() for f in frames]).reshape(-1, 3)
    uv, z = ITOP_XTION.project(joints)
    back = ITOP_XTION.lift(np.round(uv), z)
    err = np.linalg.norm(back - joints, axis=1)
    bound = np.sqrt(2) * z / (2 * ITOP_XTION.fx)
    assert np.abs(back[:, 2] - joints[:, 2]).max() < 1e-6  # z is exact
    assert np.all(err <= bound * 1.001 + 1e-6), float((err / bound).max())
    assert err.max() > 0.5 * bound.max()  # the bound is reached, not just respected
    bound_3m = np.sqrt(2) * 3.0 / (2 * ITOP_XTION.fx)
    assert round(100 * bound_3m, 2) == 0.74, bound_3m  # the notebook's "0.74 cm at 3 m"
    exact = ITOP_XTION.lift(uv, z)
    assert np.abs(exact - joints).max() < 1e-4  # the sub-pixel (u, v) has no such error
    print(
        f"exercise 4: rounded pixels miss by up to {100 * err.max():.2f} cm "
        f"(bound at 3 m: {100 * bound_3m:.2f} cm)"
    )


if __name__ == "__main__":
    exercise_1()
    exercise_2()
    exercise_3()
    exercise_4()
