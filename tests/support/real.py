"""Stand-ins for the real reference files of ../shared/real/ (tests never read the real ones)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rposelib.frames import Frame


def write_utd_npz(folder: Path, frames: Sequence[Frame], subjects: Sequence[int] = (3, 4)) -> Path:
    """A file in the layout of ``utd_mhad_s1-4.npz`` (see ../shared/real/README.md).

    ``depth_mm`` (N, 240, 320) uint16, ``joints3d`` (N, 15, 3) float32 metres,
    ``frame`` ids ``aA_sS_t1:k`` cycling through ``subjects``.
    """
    path = Path(folder) / "utd_mhad_s1-4.npz"
    np.savez(
        path,
        depth_mm=np.stack([np.rint(f.depth * 1000).astype(np.uint16) for f in frames]),
        joints3d=np.stack([f.people[0].joints3d for f in frames]).astype(np.float32),
        frame=np.array(
            [f"a1_s{subjects[i % len(subjects)]}_t1:{i + 1}" for i in range(len(frames))]
        ),
    )
    return path
