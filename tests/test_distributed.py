"""Distributed training and parallel generation give what one process gives.

One ``torchrun --standalone --nproc_per_node 2`` run of this file (its ``worker``
mode, 2 CPU processes on gloo) takes one 2D-trainer step (through
:func:`rposelib.experiments.detectors.train_detector`, what ``rpose train2d`` calls)
and one regressor step, each rank with batch ``b``; the test takes the same steps
in one process with batch ``2b`` and compares the weights. ``rpose generate
--workers 2`` must write the same shards as ``--workers 1``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.distributed as dist
from torch import nn

from rposelib import distributed
from rposelib.checkpoints import load_checkpoint
from rposelib.cli import build_parser
from rposelib.cli.generate import run_generate
from rposelib.datasets.shards import frames_from_spec
from rposelib.experiments.detectors import train_detector
from rposelib.pose2d.train import TrainConfig, prepare_samples, train
from rposelib.pose3d.regressor import load_regressor
from rposelib.pose3d.train import PairData, train_regressor
from rposelib.pose3d.train import TrainConfig as RegConfig

B = 2  # per-rank batch
DATA = "itop_train"


def _cfg2d(batch: int) -> TrainConfig:
    return TrainConfig(
        arch="mpm",
        model={"num_stages": 1},
        epochs=1,
        batch_size=batch,
        steps_per_epoch=1,
        canvas=(64, 80),
        seed=3,
        threads=1,
    )


def _cfg3d(batch: int) -> RegConfig:
    return RegConfig(
        variant="rpose",
        width=32,
        num_blocks=1,
        dropout=0.0,
        epochs=1,
        batch_size=batch,
        seed=5,
        mirror=True,
    )


def _pairs() -> PairData:
    rng = np.random.default_rng(0)
    n, joints = 4 * B, 15
    target = rng.normal(0, 0.3, (n, joints, 3)).astype(np.float32) + [0, 0, 3]
    lifted = target + rng.normal(0, 0.05, target.shape).astype(np.float32)
    valid = rng.random((n, joints)) < 0.8
    return PairData(lifted, rng.random((n, joints)).astype(np.float32), target, valid)


def _worker(out: Path) -> None:
    """What each torchrun rank runs: one 2D step and one regressor epoch (2 steps)."""
    train_detector(_cfg2d(B), out / "ddp2d.pt", data=[DATA], progress=False)
    with distributed.session("cpu"):  # the group train_detector joined, still open
        train_regressor(_cfg3d(B), _pairs(), checkpoint=out / "ddp3d.pt", progress=False)


def _torchrun(out: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in distributed.ENV_VARS}
    env.update(OMP_NUM_THREADS="1", PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    cmd = [
        str(Path(sys.executable).with_name("torchrun")),
        "--standalone",
        "--nproc_per_node",
        "2",
        __file__,
        "worker",
        str(out),
    ]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240)


@pytest.fixture(scope="module")
def ddp_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ddp")
    res = _torchrun(out)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return out


def _assert_same(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor], lr: float) -> None:
    """Every tensor within 1e-5, but for a few of Adam's noise-driven weights.

    Adam's first step moves a weight by ``lr · g / (|g| + 1e-8)``: where a gradient
    is as small as the rounding of the sums (one batch's against two ranks' halves;
    a bias that batch norm cancels has only rounding for a gradient), the two runs
    move that weight differently, by at most ``2 lr``. Such weights may differ, up
    to 1 in 200; buffers (batch-norm statistics) may not.
    """
    assert a.keys() == b.keys()
    odd = total = 0
    for k in a:
        if not a[k].is_floating_point():
            assert torch.equal(a[k], b[k]), k
            continue
        diff = (a[k].double() - b[k].double()).abs()
        assert diff.max() <= 2 * lr + 1e-6, f"{k}: max |difference| {diff.max():.2e}"
        if "running" in k:
            assert diff.max() <= 1e-5, f"{k}: max |difference| {diff.max():.2e}"
        odd += int((diff > 1e-5).sum())
        total += a[k].numel()
    assert odd <= total / 200, f"{odd} of {total} weights differ by more than 1e-5"


def test_train2d_two_ranks_equal_one_process_double_batch(ddp_out: Path) -> None:
    ck = load_checkpoint(ddp_out / "ddp2d.pt", kind="pose2d")
    assert ck["trained_on"]["world_size"] == 2 and ck["trained_on"]["global_batch"] == 2 * B
    cfg = _cfg2d(2 * B)
    samples = prepare_samples(frames_from_spec(DATA), cfg.input_scale, cfg.label)
    model, hist = train(cfg, samples, progress=False, log=None, augment_streams=True)
    _assert_same(ck["state_dict"], model.state_dict(), cfg.lr)
    assert np.isclose(ck["extra"]["history"]["loss"][0], hist["loss"][0], atol=1e-5)


def test_regressor_two_ranks_equal_one_process_double_batch(ddp_out: Path) -> None:
    ref, hist = train_regressor(_cfg3d(2 * B), _pairs(), progress=False)
    got, ck = load_regressor(ddp_out / "ddp3d.pt", return_checkpoint=True)
    _assert_same(got.state_dict(), ref.state_dict(), _cfg3d(B).lr)
    assert np.isclose(ck["extra"]["history"][0]["train_loss"], hist[0]["train_loss"], atol=1e-5)


def _generate(out: Path, workers: int) -> int:
    args = build_parser().parse_args(
        ["generate", "--preset", "itop", "--frames", "5", "--seed", "4", "--shard-size", "2"]
        + ["--workers", str(workers), "--out", str(out), "--quiet"]
    )
    return run_generate(args)


def _members(path: Path) -> dict[str, tuple[int, int, bytes]]:
    """Each stored array of a shard: its CRC, compressed size and bytes."""
    with zipfile.ZipFile(path) as z:
        return {i.filename: (i.CRC, i.compress_size, z.read(i)) for i in z.infolist()}


def test_generate_two_workers_write_the_same_shards(tmp_path: Path) -> None:
    one, two = tmp_path / "one", tmp_path / "two"
    for out, workers in ((one, 1), (two, 2)):
        assert _generate(out, workers) == 0
    names = sorted(p.name for p in one.glob("*.npz"))
    assert names == sorted(p.name for p in two.glob("*.npz")) and len(names) == 3
    for name in [*names, "shard-manifest.json"]:
        # byte for byte: the shard writer fixes the zip members' time stamps
        assert (one / name).read_bytes() == (two / name).read_bytes(), name
    assert _members(one / names[0]) == _members(two / names[0])


if __name__ == "__main__" and len(sys.argv) == 3 and sys.argv[1] == "worker":
    _worker(Path(sys.argv[2]))


def test_sync_batchnorm_forward_backward_equal_batchnorm(tmp_path: Path) -> None:
    """In a one-rank group the hand-written layer gives BatchNorm2d's numbers (train mode)."""
    dist.init_process_group(
        "gloo", init_method=f"file://{tmp_path / 'store'}", rank=0, world_size=1
    )
    try:
        torch.manual_seed(0)
        ref = nn.BatchNorm2d(6)
        with torch.no_grad():
            ref.weight.uniform_(0.5, 2.0)
            ref.bias.uniform_(-1.0, 1.0)
        layer = distributed.convert_sync_batchnorm(nn.Sequential(nn.BatchNorm2d(6)))[0]
        layer.load_state_dict(ref.state_dict())
        assert isinstance(layer, distributed.SyncBatchNorm)
        x = (torch.randn(4, 6, 9, 11) * 3 + 5).requires_grad_()  # mean >> std: cancellation
        x2 = x.detach().clone().requires_grad_()
        g = torch.randn(4, 6, 9, 11)
        y, y2 = ref(x), layer(x2)
        (y * g).sum().backward()
        (y2 * g).sum().backward()
        torch.testing.assert_close(y2, y, rtol=0, atol=1e-5)
        torch.testing.assert_close(x2.grad, x.grad, rtol=0, atol=1e-5)
        for a, b in ((layer.weight.grad, ref.weight.grad), (layer.bias.grad, ref.bias.grad)):
            torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-4)
        for name in ("running_mean", "running_var"):
            torch.testing.assert_close(
                getattr(layer, name), getattr(ref, name), rtol=1e-5, atol=1e-6
            )
        layer.eval()
        torch.testing.assert_close(layer(x2), ref.eval()(x), rtol=0, atol=1e-5)
    finally:
        dist.destroy_process_group()
