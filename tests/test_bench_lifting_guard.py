"""The lifting-guard benchmark runs end to end on a few frames and caches its detections."""

from __future__ import annotations

import torch

from rposelib.benchmarks import lifting_guard as mod


def test_bench_lifting_guard_smoke(tmp_path, capsys):
    before = torch.get_num_threads()
    try:
        argv = ["--preset", "itop", "--frames", "6", "3", "4", "--gaps", "none", "0.5",
                "--epochs", "1", "--width", "16", "--cache", str(tmp_path), "--out",
                str(tmp_path / "t.md")]  # fmt: skip
        mod.main(argv)
        text = (tmp_path / "t.md").read_text()
        assert "R-Pose, plain" in text and "R-Pose, max_gap 0.5 m" in text
        assert "lifted, plain" in text and "matched" in text
        assert len(list(tmp_path.glob("guard-kp-itop-6-3-4-*.npz"))) == 1
        mod.main(argv)  # the second run reads the cached detections
        assert len(list(tmp_path.glob("guard-kp-*.npz"))) == 1
    finally:
        torch.set_num_threads(before)
    assert "R-Pose mAP" in capsys.readouterr().out
