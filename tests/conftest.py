"""Shared set-up of the test suite.

* ``tests/`` goes on the import path, so tests import their helpers as ``support.*``;
* one torch thread (the suite's numbers and timings do not depend on the
  machine's core count, and parallel BLAS on a 2-core CI box only adds noise);
* matplotlib draws off-screen (Agg) and Open3D prints no WebRTC banner;
* the fixture ``lifting_path`` runs a test on both paths of ``lift`` (the numba
  kernel and the numpy one).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import matplotlib
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
os.environ.setdefault("OPEN3D_DISABLE_WEB_VISUALIZER", "true")
matplotlib.use("Agg")
torch.set_num_threads(1)


@pytest.fixture(params=["compiled", "numpy"])
def lifting_path(request, monkeypatch):
    """The test runs on both paths of lift: the numba kernel (skipped without the numba
    extra) and the numpy one."""
    from rposelib.pose3d.lifting import NUMBA_ENV, compiled_lifting

    if request.param == "compiled":
        monkeypatch.setenv(NUMBA_ENV, "1")
        if not compiled_lifting():
            pytest.skip("numba is not installed (the numba extra)")
    else:
        monkeypatch.setenv(NUMBA_ENV, "0")
    return request.param
