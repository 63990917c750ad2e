"""The Table 1 benchmark's equal training budget, by steps or by wall-clock minutes."""

from __future__ import annotations

import pytest
import torch

from rposelib.benchmarks import pose2d as pose2d_bench


@pytest.fixture(scope="module")
def bench():
    return pose2d_bench


@pytest.fixture(autouse=True)
def one_thread():
    """One torch thread: two threads per core of a busy machine can make a step 30x slower."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_step_budget_runs_exactly_that_many_steps(bench) -> None:
    res = bench.train_budget("mpm", steps=3, train_n=2, test_n=1)
    assert res["steps"] == 3
    assert 0.0 <= res["itop"] <= 1.0 and 0.0 <= res["panoptic"] <= 1.0


def test_time_budget_stops_on_the_clock(bench) -> None:
    res = bench.train_budget("mpm", steps=1, train_n=2, test_n=1, minutes=0.1)
    # 6 s of training: more than the one step `steps` would allow, and stopped on time
    assert res["steps"] > 1
    assert res["minutes"] < 0.1 + 0.5
