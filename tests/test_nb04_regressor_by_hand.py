"""Notebook 04's readable versions of the regressor agree with the library's optimised paths.

The forward pass written out layer by layer (the notebook's ``forward_by_hand``) against
``PoseRegressor.predict``, and the smooth-L1 loss written with ``torch.where`` against
``rposelib.pose3d.train.regression_loss``; plus the zero-initialised output layer.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rposelib.errors import ConfigError
from rposelib.pose3d.regressor import build_regressor, fit_standardizer
from rposelib.pose3d.train import PairData, regression_loss


def forward_by_hand(net, lifted: np.ndarray) -> np.ndarray:
    """The notebook's forward pass: (N, J, 3) metres -> (N, J, 3) metres, float64."""
    W = {k: t.double() for k, t in net.state_dict().items()}
    x = torch.as_tensor(lifted, dtype=torch.float64)
    z = (x - W["in_mean"]) / W["in_std"]
    h = z.flatten(1) @ W["inp.weight"].T + W["inp.bias"]
    for b in range(net.config.num_blocks):
        p = f"blocks.{b}."
        a = h @ W[p + "fc.weight"].T + W[p + "fc.bias"]
        a = (a - W[p + "bn.running_mean"]) / torch.sqrt(W[p + "bn.running_var"] + 1e-5)
        h = h + torch.relu(a * W[p + "bn.weight"] + W[p + "bn.bias"])
    f = (h @ W["out.weight"].T + W["out.bias"]).reshape(x.shape)
    y = f + z if net.residual else f
    return (y * W["out_std"] + W["out_mean"]).numpy()


def _pairs(n: int = 64, seed: int = 0) -> PairData:
    rng = np.random.default_rng(seed)
    target = rng.normal(0.0, 0.3, (n, 15, 3)).astype(np.float32) + np.array([0.0, 0.0, 3.0])
    lifted = target - np.array([0.0, 0.0, 0.05]) + rng.normal(0, 0.02, target.shape)
    valid = rng.random((n, 15)) > 0.1
    return PairData(lifted, np.ones((n, 15)), target, valid)


def _trained_like(variant: str, pairs: PairData) -> torch.nn.Module:
    """A regressor with random (non-zero) weights and batch-norm statistics."""
    stats = fit_standardizer(pairs.lifted, pairs.target, pairs.valid, shared=variant != "creg")
    net = build_regressor(variant, width=32, stats=stats, seed=3)
    with torch.no_grad():
        torch.manual_seed(4)
        for blk in net.blocks:
            blk.bn.running_mean.normal_(0.0, 0.5)
            blk.bn.running_var.uniform_(0.5, 2.0)
            blk.bn.weight.uniform_(0.5, 1.5)
            blk.bn.bias.normal_(0.0, 0.1)
        net.out.weight.normal_(0.0, 0.05)
        net.out.bias.normal_(0.0, 0.05)
    return net.eval()


@pytest.mark.parametrize("variant", ["rpose", "rpose_noprior", "creg"])
def test_forward_by_hand_matches_predict(variant: str) -> None:
    pairs = _pairs()
    net = _trained_like(variant, pairs)
    assert net.blocks[0].bn.eps == 1e-5
    np.testing.assert_allclose(
        forward_by_hand(net, pairs.lifted), net.predict(pairs.lifted), atol=1e-5
    )


def test_residual_output_is_lifted_plus_scaled_correction() -> None:
    pairs = _pairs()
    net = _trained_like("rpose", pairs)
    z = torch.from_numpy(net.stats().standardize_input(pairs.lifted).astype(np.float32))
    with torch.no_grad():
        f = net(z) - z  # the network's standardised residual
    expect = pairs.lifted + net.stats().out_std * f.numpy()
    np.testing.assert_allclose(net.predict(pairs.lifted), expect, atol=1e-5)


def test_zero_initialised_output_layer() -> None:
    pairs = _pairs()
    shared = fit_standardizer(pairs.lifted, pairs.target, pairs.valid, shared=True)
    r = build_regressor("rpose", width=32, stats=shared, seed=0)
    np.testing.assert_allclose(r.predict(pairs.lifted), pairs.lifted, atol=1e-5)
    sep = fit_standardizer(pairs.lifted, pairs.target, pairs.valid, shared=False)
    c = build_regressor("creg", width=32, stats=sep, seed=0)
    out = c.predict(pairs.lifted)
    np.testing.assert_allclose(out, np.broadcast_to(sep.out_mean, out.shape), atol=1e-6)
    moved = build_regressor("rpose", width=32, stats=shared, seed=0, zero_init=False)
    assert np.abs(moved.predict(pairs.lifted) - pairs.lifted).max() > 1e-3
    with pytest.raises(ConfigError, match="shared"):
        build_regressor("rpose", width=32, stats=sep)


@pytest.mark.parametrize("beta", [0.05, 1.0])
def test_loss_by_hand_matches_regression_loss(beta: float) -> None:
    g = torch.Generator().manual_seed(0)
    pred = torch.randn(16, 15, 3, generator=g) * 0.2
    target = torch.randn(16, 15, 3, generator=g) * 0.2
    valid = torch.rand(16, 15, generator=g) > 0.2
    d = (pred - target).abs()
    per_coord = torch.where(d < beta, 0.5 * d**2 / beta, d - 0.5 * beta)
    hand = per_coord.sum(-1)[valid].mean()
    np.testing.assert_allclose(
        float(hand), float(regression_loss(pred, target, valid, beta)), rtol=1e-6
    )
