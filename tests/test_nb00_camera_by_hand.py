"""Notebook 00: the point cloud by hand equals ``Camera.depth_to_points``, and the realism
table shows full labels and ``n/a`` for what was not measured."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rposelib.benchmarks.realism import ROWS, statistics_table
from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2, Camera
from rposelib.errors import ConfigError


@pytest.mark.parametrize("cam", [ITOP_XTION, PANOPTIC_KINECT2], ids=lambda c: c.name)
def test_meshgrid_cloud_matches_depth_to_points(cam: Camera) -> None:
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 8.0, cam.shape).astype(np.float32)
    depth[rng.random(cam.shape) < 0.3] = 0.0
    H, W = depth.shape
    U, V = np.meshgrid(np.arange(W), np.arange(H))
    valid = depth > 0
    Z = depth[valid]
    cloud = np.column_stack([Z * (U[valid] - cam.cx) / cam.fx, Z * (V[valid] - cam.cy) / cam.fy, Z])
    points, pixels = cam.depth_to_points(depth)
    np.testing.assert_allclose(cloud, points, atol=1e-6)
    np.testing.assert_array_equal(pixels, np.column_stack([V[valid], U[valid]]))
    # and each point projects back to its pixel
    uv, z = cam.project(points)
    np.testing.assert_allclose(uv, pixels[:, ::-1], atol=2e-3)
    np.testing.assert_allclose(z, Z)


def _stats(value: float) -> dict[str, float]:
    return dict.fromkeys(ROWS, value)


def test_statistics_table_has_full_labels_and_na() -> None:
    columns = {"itop": _stats(0.25), "real kinect_v1": _stats(math.nan)}
    columns["real kinect_v1"]["holes_inside"] = 0.0097
    text = statistics_table(columns, ["itop", "real kinect_v1"])
    lines = text.splitlines()
    assert lines[0] == "| statistic | itop | real kinect_v1 |"
    assert len(lines) == 2 + len(ROWS)
    for (label, _), line in zip(ROWS.values(), lines[2:], strict=True):
        assert line.startswith(f"| {label} |")  # never truncated
    assert "nan" not in text
    band = lines[2 + list(ROWS).index("band_zero")]
    assert band.endswith("| 25.0% | n/a |"), band
    assert "| 0.97% |" in lines[2 + list(ROWS).index("holes_inside")]
    assert "| 0.250 m |" in lines[2 + list(ROWS).index("width_hips_m")]
    assert "| 0.2 mm |" in lines[2 + list(ROWS).index("body_noise_mm")]


def test_statistics_table_names_a_missing_column() -> None:
    with pytest.raises(ConfigError, match="panoptic"):
        statistics_table({"itop": _stats(0.1)}, ["itop", "panoptic"])
