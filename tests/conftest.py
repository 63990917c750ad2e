"""Shared set-up of the test suite.

* ``tests/`` goes on the import path, so tests import their helpers as ``support.*``;
* one torch thread (the suite's numbers and timings do not depend on the
  machine's core count, and parallel BLAS on a 2-core CI box only adds noise);
* matplotlib draws off-screen (Agg) and Open3D prints no WebRTC banner.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import matplotlib
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
os.environ.setdefault("OPEN3D_DISABLE_WEB_VISUALIZER", "true")
matplotlib.use("Agg")
torch.set_num_threads(1)
