"""The compiled lifting kernel gives the numpy path's floats, bit for bit, and its errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rposelib.benchmarks.lifting import _workload
from rposelib.camera import ITOP_XTION
from rposelib.errors import ValueRangeError
from rposelib.pose3d.lifting import NUMBA_ENV, LiftResult, compiled_lifting, lift

CAM = ITOP_XTION
FIELDS = ("points", "depth", "depth_source", "depth_failed", "depth_recovered", "detected")
OPTIONS = [
    {},
    {"max_gap": 0.5},
    {"max_gap": 0.05},
    {"window_metres": 0.1},
    {"window_metres": 0.08, "max_gap": 0.4},
    {"window": 3, "max_window": 9},
    {"window": 1, "max_window": 1},
]

pytestmark = pytest.mark.skipif(not compiled_lifting(), reason="numba is not installed")


def both(monkeypatch, *args, **kw) -> tuple[LiftResult, LiftResult]:
    monkeypatch.setenv(NUMBA_ENV, "1")
    a = lift(*args, **kw)
    monkeypatch.setenv(NUMBA_ENV, "0")
    b = lift(*args, **kw)
    monkeypatch.setenv(NUMBA_ENV, "1")
    return a, b


def assert_same(a: LiftResult, b: LiftResult) -> None:
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.shape == y.shape and x.dtype == y.dtype, f
        np.testing.assert_array_equal(x, y, err_msg=f)


def frames(seed: int):
    """4-person frames with holes, a large hole, landmarks outside and far outside the image."""
    _, kp, depth, fi = _workload(4 * 4, 4, seed=seed, per_frame=4)
    u, v = np.rint(kp[0, 3, :2]).astype(int)
    depth[0, max(v - 6, 0) : v + 7, max(u - 6, 0) : u + 7] = 0.0  # widened windows
    kp[5, 5, :2] = (-3.0, 250.0)  # outside: windows cross the border, then the median
    kp[9, 6, :2] = (1e20, -1e20)  # far outside
    depth[3] = 0.0  # a frame without any reading: depth fails
    return kp, depth, fi


@pytest.mark.parametrize("kw", OPTIONS, ids=lambda kw: ",".join(f"{k}={v}" for k, v in kw.items()))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kernel_equals_numpy_per_frame_and_batched(monkeypatch, seed, kw):
    kp, depth, fi = frames(seed)
    for f in range(4):
        assert_same(*both(monkeypatch, kp[4 * f : 4 * f + 4], depth[f], CAM, **kw))
    assert_same(*both(monkeypatch, kp, depth, CAM, frame_index=fi, **kw))
    res = lift(kp, depth, CAM, frame_index=fi, **kw)
    codes = set(np.unique(res.depth_source).tolist())
    assert 1 in codes and codes & {2, 3, 4} and res.depth_failed[12:].any()  # holes recovered


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    seed=st.integers(0, 2**31 - 1),
    holes=st.floats(0.0, 0.9),
    gap=st.sampled_from([None, 0.1, 0.5, 2.0]),
    metres=st.sampled_from([None, 0.05, 0.3]),
)
def test_kernel_equals_numpy_on_random_frames(monkeypatch, seed, holes, gap, metres):
    """Random people, noisy depth with a share of holes, landmarks spread past the borders."""
    rng = np.random.default_rng(seed)
    P = int(rng.integers(0, 6))
    kp = np.zeros((P, 15, 3), np.float32)
    kp[..., 0] = rng.uniform(-20, CAM.width + 20, (P, 15))
    kp[..., 1] = rng.uniform(-20, CAM.height + 20, (P, 15))
    kp[..., 2] = rng.uniform(0, 1, (P, 15)) * (rng.random((P, 15)) > 0.2)
    depth = rng.uniform(0.5, 6.0, CAM.shape).astype(np.float32)
    depth[rng.random(CAM.shape) < holes] = 0.0
    kw = {"max_gap": gap, "window_metres": metres}
    assert_same(*both(monkeypatch, kp, depth, CAM, **kw))


@pytest.mark.parametrize("value", [np.nan, np.inf, -1.0])
def test_kernel_raises_on_bad_depth_it_reads(value):
    kp, depth, _ = frames(0)
    kp, depth = kp[:4], depth[0].copy()
    u, v = np.rint(kp[0, 1, :2]).astype(int)
    bad = depth.copy()
    bad[v, u] = value  # under a landmark
    with pytest.raises(ValueRangeError, match="sanitize_depth"):
        lift(kp, bad, CAM)
    bad = depth.copy()
    bad[v, u] = 0.0
    bad[v + 1, u - 2] = value  # in the hole's first window
    with pytest.raises(ValueRangeError, match="sanitize_depth"):
        lift(kp, bad, CAM)


def test_env_switch_turns_the_kernel_off(monkeypatch):
    monkeypatch.setenv(NUMBA_ENV, "0")
    assert not compiled_lifting()
    monkeypatch.setenv(NUMBA_ENV, "1")
    assert compiled_lifting()
